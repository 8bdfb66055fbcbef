// tinviz bench: frame times of both backends on the demo phantom and the real stacks.
#include <cstdlib>
#include <memory>

#include "bench/frame_benchmark.h"
#include "host/cli/commands.h"

namespace tinviz::cli {

void addBenchCommand(CLI::App& app) {
    auto o = std::make_shared<FrameBenchmarkOptions>();
    auto no_cache = std::make_shared<bool>(false);
    CLI::App* cmd = app.add_subcommand(
        "bench", "Time 512x512 shaded frames: reference vs OpenCL, and each acceleration switched off");
    cmd->add_option("--frames", o->frames, "OpenCL frames per configuration (median)")->capture_default_str()
        ->check(CLI::Range(1, 1000));
    cmd->add_option("--reference-frames", o->reference_frames, "Reference frames (median)")->capture_default_str()
        ->check(CLI::Range(1, 100));
    cmd->add_option("--width", o->width, "Frame width")->capture_default_str()->check(CLI::Range(1, 16384));
    cmd->add_option("--height", o->height, "Frame height")->capture_default_str()->check(CLI::Range(1, 16384));
    cmd->add_option("--device", o->device, "OpenCL device: N, NAME, cpu or gpu (see tinviz devices)");
    cmd->add_option("--specimens", o->specimens, "Which of phantom, mesc, coloc")->delimiter(',')
        ->allow_extra_args(false)->capture_default_str();
    cmd->add_option("--data", o->data_dir, "Folder with the real stacks")->capture_default_str();
    cmd->add_option("--sampling", o->sampling, "Sampling of the reference, opencl and 'no X' columns")
        ->check(CLI::IsMember({"exact", "adaptive"}))->capture_default_str();
    cmd->add_option("--adaptive-tolerance", o->adaptive_tolerance, "Tolerance of the adaptive column")
        ->capture_default_str()->check(CLI::Range(0.0, 1.0));
    cmd->add_flag("--no-cache", *no_cache, "Compile the kernels afresh, to time the first-frame compile");
    cmd->add_flag("--layouts", o->layout_sweep, "Instead: compare brick edges and channel layouts (OpenCL only)");
    cmd->callback([o, no_cache] {
        if (*no_cache) {
            setenv("TINVIZ_KERNEL_CACHE", "off", 1);
            setenv("POCL_KERNEL_CACHE", "0", 1);  // PoCL keeps compiled kernels of its own
        }
        if (o->layout_sweep) runLayoutSweep(*o);
        else runFrameBenchmark(*o);
    });
}

}  // namespace tinviz::cli
