// tinviz: multicolour confocal stacks seen in 3-D.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <memory>
#include <sstream>

#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "host/cli/commands.h"
#include "host/error.h"
#include "host/overview.h"
#include "host/phantom.h"
#include "host/preprocess.h"
#include "reference/reference_caster.h"

namespace tinviz::cli {

void addInputOptions(CLI::App& command, InputOptions& options) {
    command.add_option("inputs", options.paths,
                       "Stacks: multi-page TIFFs (one channel each), ImageJ hyperstacks, OME-TIFFs, "
                       "or folders / glob patterns of numbered sections");
    command.add_option("--spacing", options.spacing, "Voxel spacing X,Y,Z in µm (overrides the files)");
    command.add_flag("--demo", options.demo,
                     "Use the built-in synthetic three-channel phantom instead of files");
}

std::array<double, 3> threeNumbers(const std::string& text, const char* flag) {
    std::array<double, 3> v{};
    std::istringstream in(text);
    std::string item;
    int n = 0;
    while (std::getline(in, item, ',')) {
        std::size_t used = 0;
        double x = 0;
        try {
            x = std::stod(item, &used);
        } catch (const std::exception&) {
            used = 0;
        }
        if (n == 3 || used == 0 || used != item.size() || !std::isfinite(x))
            throw Error(fmt::format("{} {}: expected three comma-separated numbers X,Y,Z", flag, text));
        v[n++] = x;
    }
    if (n != 3) throw Error(fmt::format("{} {}: expected three comma-separated numbers X,Y,Z", flag, text));
    return v;
}

LoadedStacks loadInputs(const InputOptions& options) {
    if (options.demo == !options.paths.empty())
        throw Error(options.demo ? "give either input files or --demo, not both"
                                 : "no input: give one or more stacks, or --demo");
    if (options.demo) {
        LoadedStacks loaded;
        PhantomOptions phantom;
        if (!options.spacing.empty()) {
            const auto s = threeNumbers(options.spacing, "--spacing");
            phantom.spacing_um = s;
        }
        loaded.volume = makePhantom(phantom);
        loaded.inputs.push_back({"demo", "phantom", 3, true});
        return loaded;
    }
    LoadOptions load;
    if (!options.spacing.empty()) {
        const auto s = threeNumbers(options.spacing, "--spacing");
        for (double x : s)
            if (!(x > 0)) throw Error("--spacing: every spacing must be positive");
        load.spacing_um = s;
    }
    return loadStacks(options.paths, load);
}

FrameRenderer::FrameRenderer(const Volume& volume, const std::string& backend, const std::string& device)
    : volume_(volume) {
    if (backend == "opencl") {
        OpenClOptions options;
        options.device = device;
        opencl_ = std::make_unique<OpenClRenderer>(volume, options);
    }
}

FrameRenderer::~FrameRenderer() = default;

RenderResult FrameRenderer::render(const RenderSetup& setup) {
    if (opencl_) {
        RenderResult result = opencl_->render(setup);
        last_ms_ = opencl_->lastFrame().frame_ms;
        return result;
    }
    const auto start = std::chrono::steady_clock::now();
    RenderResult result = renderReference(volume_, setup);
    last_ms_ = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    return result;
}

std::string FrameRenderer::describe() const {
    if (!opencl_) return "the reference backend";
    return fmt::format("OpenCL on {} (program {} in {:.0f} ms)", opencl_->device().name,
                       opencl_->programFromCache() ? "loaded from cache" : "compiled", opencl_->programBuildMs());
}

Image mosaicOf(const RenderResult& result, const RenderSetup& setup, const Image* overview) {
    std::vector<const Image*> views;
    std::vector<std::string> labels;
    for (int c = 0; c < setup.channel_count(); ++c) {
        views.push_back(&result.channels[c]);
        labels.push_back(fmt::format("{}: {}", c, setup.channel_names[c]));
    }
    views.push_back(&result.combined);
    labels.push_back("combined");
    if (overview) {
        views.push_back(overview);
        labels.push_back("overview");
    }
    return mosaic(views, labels);
}

Image overviewOf(FrameRenderer& renderer, const Volume& volume, const RenderSetup& setup) {
    const auto e = volume.extentUm();
    const Vec3 extent{e[0], e[1], e[2]};
    const int w = setup.camera.width, h = setup.camera.height;
    RenderSetup outside = setup;
    outside.view = overviewCamera(extent, setup.view, w, h);
    outside.camera = viewingPyramid(outside.view, w, h);
    const RenderResult seen = renderer.render(outside);
    return drawOverview(seen.combined, outside.view, extent, setup.view, double(w) / h);
}

void preprocessForScene(Volume& volume, const Scene& scene, const std::string& backend, const std::string& device) {
    std::unique_ptr<OpenClPreprocessor> kernels;
    for (int c = 0; c < int(scene.channels.size()) && c < int(volume.channels.size()); ++c) {
        const Pipeline& pipeline = scene.channels[std::size_t(c)].preprocess;
        if (pipeline.empty()) continue;
        if (backend != "opencl") {
            preprocessReference(volume, c, pipeline);
            continue;
        }
        if (!kernels) kernels = std::make_unique<OpenClPreprocessor>(device);
        kernels->apply(volume, c, pipeline);
    }
}

}  // namespace tinviz::cli

int main(int argc, char** argv) {
    auto logger = spdlog::stderr_color_mt("tinviz");
    logger->set_pattern("tinviz: %l: %v");
    spdlog::set_default_logger(logger);

    CLI::App app{"tinviz: multicolour laser-confocal stacks in 3-D, all channels at once"};
    app.require_subcommand(1);
    app.set_version_flag("--version", "tinviz 0.1.0");
    tinviz::cli::addRenderCommand(app);
    tinviz::cli::addInfoCommand(app);
    tinviz::cli::addHistogramCommand(app);
    tinviz::cli::addPreprocessCommand(app);
    tinviz::cli::addAnimateCommand(app);
    tinviz::cli::addDevicesCommand(app);
    tinviz::cli::addBenchCommand(app);
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        // Help and version are "errors" with exit code 0 that print to stdout.
        if (e.get_exit_code() == 0) return app.exit(e);
        std::fprintf(stderr, "tinviz: error: %s\n", e.what());
        return 2;
    } catch (const tinviz::Error& e) {
        std::fprintf(stderr, "tinviz: error: %s\n", e.what());
        return 1;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "tinviz: error: %s\n", e.what());
        return 1;
    }
    return 0;
}
