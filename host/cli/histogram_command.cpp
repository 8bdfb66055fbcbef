// tinviz histogram: one plot per channel, its histogram with the opacity curve over it.
#include <filesystem>
#include <memory>

#include <fmt/format.h>

#include "host/cli/commands.h"

namespace tinviz::cli {

namespace {

struct HistogramOptions {
    InputOptions input;
    std::string out_dir;
    std::string scene_file;
    HistogramPlotOptions plot;
};

void run(const HistogramOptions& o) {
    // Everything that can fail on input is checked before anything is written.
    Scene scene = !o.scene_file.empty() ? loadScene(o.scene_file) : startingScene(inputSpec(o.input));
    // The plots show the data the curves classify: pre-processed as the scene says (with the
    // reference implementation, which the kernels match bit for bit, so that plotting needs
    // no OpenCL device), before the windows are resolved from it.
    SessionOptions options;
    options.backend.kind = BackendKind::Reference;
    Session session(loadInput(inputSpec(o.input)), std::move(scene), options);
    const std::vector<Image> plots = session.histogramPlots(o.plot);

    std::filesystem::create_directories(o.out_dir);
    std::vector<std::pair<std::string, const Image*>> files;
    for (std::size_t c = 0; c < plots.size(); ++c)
        files.emplace_back(fmt::format("{}/histogram-{}.png", o.out_dir, c), &plots[c]);
    writeImagesAtomically(files);
    fmt::print("plotted the histograms of {} channel(s) at {}x{}{} -> {}\n", plots.size(), o.plot.width,
               o.plot.height, o.plot.log_counts ? " (log counts)" : "", o.out_dir);
}

}  // namespace

void addHistogramCommand(CLI::App& app) {
    auto opts = std::make_shared<HistogramOptions>();
    CLI::App* cmd = app.add_subcommand(
        "histogram", "Plot each channel's histogram with its opacity curve: histogram-<i>.png");
    addInputOptions(*cmd, opts->input);
    cmd->add_option("-o,--output", opts->out_dir, "Output folder")->required();
    cmd->add_option("--scene", opts->scene_file, "Scene file (JSON): channels' windows, colours and transfer functions");
    cmd->add_flag("--log", opts->plot.log_counts, "Counts on a log scale (background peaks dwarf structures)");
    cmd->add_option("--width", opts->plot.width, "Plot width in pixels")->check(CLI::Range(160, 16384))->capture_default_str();
    cmd->add_option("--height", opts->plot.height, "Plot height in pixels")->check(CLI::Range(100, 16384))->capture_default_str();
    cmd->callback([opts] { run(*opts); });
}

}  // namespace tinviz::cli
