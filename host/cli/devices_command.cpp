// tinviz devices: every OpenCL platform and device, numbered as --device takes them.
#include <memory>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "host/cli/commands.h"
#include "host/opencl/devices.h"

namespace tinviz::cli {

void addDevicesCommand(CLI::App& app) {
    auto json = std::make_shared<bool>(false);
    CLI::App* cmd = app.add_subcommand("devices", "List OpenCL platforms and devices (the numbers --device takes)");
    cmd->add_flag("--json", *json, "Print JSON");
    cmd->callback([json] {
        const auto devices = listDevices();
        const DeviceInfo chosen = selectDevice("");
        if (*json) {
            nlohmann::ordered_json out = nlohmann::ordered_json::array();
            for (const auto& d : devices)
                out.push_back({{"index", d.index}, {"platform", d.platform}, {"name", d.name}, {"type", d.type},
                               {"version", d.version}, {"driver", d.driver_version},
                               {"compute_units", d.compute_units}, {"global_memory_bytes", d.global_memory},
                               {"max_allocation_bytes", d.max_allocation}, {"image_support", d.image_support},
                               {"default", d.index == chosen.index}});
            fmt::print("{}\n", out.dump(2));
            return;
        }
        for (const auto& d : devices) {
            fmt::print("{}{}: {} {} — {}\n", d.index, d.index == chosen.index ? "*" : " ", d.type, d.name, d.platform);
            fmt::print("    {}, driver {}; {} compute units; {:.0f} MiB global memory, {:.0f} MiB max allocation; "
                       "images {}\n",
                       d.version, d.driver_version, d.compute_units, double(d.global_memory) / (1 << 20),
                       double(d.max_allocation) / (1 << 20), d.image_support ? "yes" : "no");
        }
        fmt::print("* = the default device (first GPU, else first CPU); choose another with --device N|NAME|cpu|gpu\n");
    });
}

}  // namespace tinviz::cli
