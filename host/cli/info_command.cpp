// tinviz info: what a stack holds — channels, size, sample type, spacing, statistics.
#include <memory>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "host/cli/commands.h"

namespace tinviz::cli {

namespace {

struct InfoOptions {
    InputOptions input;
    bool json = false;
};

void run(const InfoOptions& o) {
    const LoadedStacks loaded = loadInputs(o.input);
    const Volume& v = loaded.volume;
    const std::vector<double> percents{0.5, 1, 50, 99, 99.8};
    std::vector<ChannelStats> stats;
    for (int c = 0; c < int(v.channels.size()); ++c) stats.push_back(channelStats(v, c, percents));

    if (o.json) {
        nlohmann::ordered_json j;
        j["channels"] = v.channels.size();
        j["size"] = {v.size[0], v.size[1], v.size[2]};
        j["dtype"] = sampleTypeName(v.sample_type);
        j["spacing_um"] = {v.spacing_um[0], v.spacing_um[1], v.spacing_um[2]};
        for (const auto& in : loaded.inputs)
            j["inputs"].push_back({{"path", in.path}, {"format", in.format}, {"channels", in.channel_count},
                                   {"spacing_from_file", in.spacing_from_file}});
        for (std::size_t c = 0; c < stats.size(); ++c) {
            nlohmann::ordered_json s{{"name", v.channels[c].name}, {"min", stats[c].min},
                                     {"max", stats[c].max}, {"mean", stats[c].mean}};
            for (const auto& [p, value] : stats[c].percentiles) s["percentiles"][fmt::format("{:g}", p)] = value;
            j["stats"].push_back(s);
        }
        fmt::print("{}\n", j.dump(2));
        return;
    }
    fmt::print("channels: {}\nsize:     {} x {} x {} (X x Y x Z)\ndtype:    {}\n", v.channels.size(), v.size[0],
               v.size[1], v.size[2], sampleTypeName(v.sample_type));
    fmt::print("spacing:  {:g} x {:g} x {:g} µm (anisotropy z/x {:.2f})\n", v.spacing_um[0], v.spacing_um[1],
               v.spacing_um[2], v.spacing_um[2] / v.spacing_um[0]);
    for (const auto& in : loaded.inputs)
        fmt::print("input:    {} ({}, {} channel(s){})\n", in.path, in.format, in.channel_count,
                   in.spacing_from_file ? "" : ", no spacing recorded");
    for (std::size_t c = 0; c < stats.size(); ++c) {
        fmt::print("c{} {:<16} min {:>5}  max {:>5}  mean {:9.2f}", c, v.channels[c].name, stats[c].min,
                   stats[c].max, stats[c].mean);
        for (const auto& [p, value] : stats[c].percentiles) fmt::print("  p{:g} {:g}", p, value);
        fmt::print("\n");
    }
}

}  // namespace

void addInfoCommand(CLI::App& app) {
    auto opts = std::make_shared<InfoOptions>();
    CLI::App* cmd = app.add_subcommand("info", "Describe stacks: channels, size, sample type, spacing, statistics");
    addInputOptions(*cmd, opts->input);
    cmd->add_flag("--json", opts->json, "Print JSON (channels, size, dtype, spacing_um, stats)");
    cmd->callback([opts] { run(*opts); });
}

}  // namespace tinviz::cli
