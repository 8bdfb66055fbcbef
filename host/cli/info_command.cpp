// tinviz info: what a stack holds — channels, size, sample type, spacing, statistics.
#include <memory>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "host/cli/commands.h"
#include "host/session/volume_info.h"

namespace tinviz::cli {

namespace {

struct InfoOptions {
    InputOptions input;
    bool json = false;
};

void run(const InfoOptions& o) {
    const LoadedStacks loaded = loadInput(inputSpec(o.input));
    const Volume& v = loaded.volume;
    if (o.json) {
        const auto j = volumeInfoJson(v, loaded.inputs);
        fmt::print("{}\n", j.dump(2));
        return;
    }
    std::vector<ChannelStats> stats;
    for (int c = 0; c < int(v.channels.size()); ++c) stats.push_back(channelStats(v, c, infoPercentiles()));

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
        // Stored values are what windows and statistics are in; say what they stand for.
        if (const auto& source = v.channels[c].source)
            fmt::print("   values mapped from {} {:g}..{:g} onto 0..65535\n", source->type, source->min, source->max);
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
