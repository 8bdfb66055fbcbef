// tinviz preprocess: median, contrast stretching, equalisation and thresholding of stacks,
// written back as one ImageJ hyperstack that Fiji and tinviz read with the spacing intact.
#include <chrono>
#include <cmath>
#include <filesystem>
#include <memory>
#include <optional>
#include <sstream>

#include <fmt/format.h>

#include "host/cli/commands.h"
#include "host/error.h"
#include "host/preprocess/preprocess.h"
#include "host/io/tiff_writer.h"

namespace tinviz::cli {

namespace {

struct PreprocessOptions {
    InputOptions input;
    std::string output;
    std::optional<int> median, median3d;
    std::string stretch;  // "LO,HI", one token for the same reason as --spacing
    bool equalize = false;
    std::optional<long long> threshold;
    int channel = -1;
    BackendOptions backend;
};

StretchStep stretchFlag(const std::string& text) {
    const std::string problem = fmt::format("--stretch {}: expected two percentiles LO,HI with 0 <= LO < HI <= 100 "
                                            "(e.g. 0.5,99.8)",
                                            text);
    double p[2] = {0, 0};
    std::istringstream in(text);
    std::string item;
    int n = 0;
    while (std::getline(in, item, ',')) {
        std::size_t used = 0;
        try {
            if (n < 2) p[n] = std::stod(item, &used);
        } catch (const std::exception&) {
            used = 0;
        }
        if (n == 2 || used == 0 || used != item.size() || !std::isfinite(p[n])) throw Error(problem);
        ++n;
    }
    if (n != 2 || !(p[0] >= 0 && p[0] < p[1] && p[1] <= 100)) throw Error(problem);
    return StretchStep{p[0], p[1]};
}

// The steps in the one fixed order the help text promises, validated before any input is read.
Pipeline pipelineFrom(const PreprocessOptions& o) {
    Pipeline pipeline;
    // Room for all five steps up front: growing the vector of variants inline made gcc 12
    // report a false -Wstringop-overflow in the reallocation.
    pipeline.reserve(5);
    if (const auto k = o.median) {
        if (*k < 3 || *k > kMaxMedianSize2d || *k % 2 == 0)
            throw Error(fmt::format("--median {}: not an odd size from 3 to {}", *k, kMaxMedianSize2d));
        pipeline.push_back(MedianStep{*k, false});
    }
    if (const auto k = o.median3d) {
        if (*k < 3 || *k > kMaxMedianSize3d || *k % 2 == 0)
            throw Error(fmt::format("--median3d {}: not an odd size from 3 to {}", *k, kMaxMedianSize3d));
        pipeline.push_back(MedianStep{*k, true});
    }
    if (!o.stretch.empty()) pipeline.push_back(stretchFlag(o.stretch));
    if (o.equalize) pipeline.push_back(EqualizeStep{});
    if (const auto t = o.threshold) {
        if (*t < 0 || *t > 65535) throw Error(fmt::format("--threshold {}: not a data value from 0 to 65535", *t));
        pipeline.push_back(ThresholdStep{std::uint32_t(*t)});
    }
    if (pipeline.empty())
        throw Error("nothing to do: give at least one of --median, --median3d, --stretch, --equalize, --threshold");
    return pipeline;
}

std::string describe(const Pipeline& pipeline) {
    std::string text;
    for (const auto& step : pipeline) {
        if (!text.empty()) text += ", ";
        if (const auto* m = std::get_if<MedianStep>(&step))
            text += fmt::format("median{} {}", m->three_d ? "3d" : "", m->k);
        else if (const auto* s = std::get_if<StretchStep>(&step))
            text += fmt::format("stretch {:g}-{:g} %", s->low_percent, s->high_percent);
        else if (std::holds_alternative<EqualizeStep>(step))
            text += "equalize";
        else if (const auto* t = std::get_if<ThresholdStep>(&step))
            text += fmt::format("threshold {}", t->level);
    }
    return text;
}

void run(const PreprocessOptions& o) {
    const Pipeline pipeline = pipelineFrom(o);
    const std::filesystem::path out(o.output);
    const std::string ext = out.extension().string();
    if (ext != ".tif" && ext != ".tiff" && ext != ".TIF" && ext != ".TIFF")
        throw Error(fmt::format("-o {}: the output is an ImageJ hyperstack; name it .tif or .tiff", o.output));

    LoadedStacks loaded = loadInput(inputSpec(o.input));
    Volume& volume = loaded.volume;
    const int channels = int(volume.channels.size());
    if (o.channel >= channels)
        throw Error(fmt::format("--channel {}: the input has {} channel(s), numbered from 0 to {}", o.channel, channels,
                                channels - 1));
    if (o.threshold && *o.threshold > std::int64_t(sampleTypeMax(volume.sample_type)))
        throw Error(fmt::format("--threshold {}: above the largest {} value {}", *o.threshold,
                                sampleTypeName(volume.sample_type), sampleTypeMax(volume.sample_type)));

    const auto start = std::chrono::steady_clock::now();
    const BackendChoice choice = backendChoice(o.backend);
    const std::string backend = choice.kind == BackendKind::OpenCl ? "OpenCL" : "reference";
    const std::unique_ptr<Backend> steps = makeBackend(volume, choice);
    for (int c = 0; c < channels; ++c)
        if (o.channel < 0 || c == o.channel) steps->preprocess(volume, c, pipeline);
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    writeImageJHyperstack(volume, o.output);
    fmt::print("pre-processed {} of {} channel(s) of {}x{}x{} {} ({}) with the {} backend in {:.1f} ms -> {}\n",
               o.channel >= 0 ? 1 : channels, channels, volume.size[0], volume.size[1], volume.size[2],
               sampleTypeName(volume.sample_type), describe(pipeline), backend, ms, o.output);
}

}  // namespace

void addPreprocessCommand(CLI::App& app) {
    auto opts = std::make_shared<PreprocessOptions>();
    CLI::App* cmd = app.add_subcommand(
        "preprocess",
        "Median filter, contrast stretching, histogram equalisation and thresholding, per channel, written as one "
        "ImageJ hyperstack (same sample type and spacing as the input). The steps given always run in this order: "
        "median, median3d, stretch, equalize, threshold.");
    addInputOptions(*cmd, opts->input);
    cmd->add_option("-o,--output", opts->output, "Output ImageJ hyperstack (.tif)")->required();
    cmd->add_option("--median", opts->median,
                    fmt::format("Median over a KxK window in each section (K odd, 3 to {}); edges replicated",
                                kMaxMedianSize2d));
    cmd->add_option("--median3d", opts->median3d,
                    fmt::format("Median over a KxKxK window (K odd, 3 to {}); edges replicated", kMaxMedianSize3d));
    cmd->add_option("--stretch", opts->stretch,
                    "Contrast stretching: map the LO,HI percentiles (e.g. 0.5,99.8) onto the full range, clamping");
    cmd->add_flag("--equalize", opts->equalize, "Histogram equalisation through the cumulative histogram");
    cmd->add_option("--threshold", opts->threshold, "Set data values below T to 0");
    cmd->add_option("--channel", opts->channel, "Process only channel I (0-based); the others are copied unchanged")
        ->check(CLI::NonNegativeNumber);
    addBackendOptions(*cmd, opts->backend);
    cmd->callback([opts] { run(*opts); });
}

}  // namespace tinviz::cli
