// tinviz: multicolour confocal stacks seen in 3-D.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <memory>
#include <sstream>

#include <fmt/format.h>

#include <CLI/CLI.hpp>

#include "host/cli/commands.h"
#include "host/error.h"
#include "host/stderr_log.h"
#include "host/session/load_progress.h"

namespace tinviz::cli {

void addInputOptions(CLI::App& command, InputOptions& options) {
    command.add_option("inputs", options.paths,
                       "Stacks: multi-page TIFFs (one channel each), ImageJ hyperstacks, OME-TIFFs, "
                       "or folders / glob patterns of numbered sections");
    command.add_option("--spacing", options.spacing, "Voxel spacing X,Y,Z in µm (overrides the files)");
    command.add_flag("--demo", options.demo,
                     "Use the built-in synthetic three-channel phantom instead of files");
    command.add_option("--demo-size", options.demo_size,
                       "With --demo: the phantom's size X,Y,Z in voxels (default 256,256,64), e.g. 1024,1024,100 "
                       "with --spacing 0.2,0.2,0.5 for a large stack made in memory");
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

InputSpec inputSpec(const InputOptions& options) {
    InputSpec spec;
    spec.paths = options.paths;
    spec.demo = options.demo;
    spec.progress = stderrLoadProgress();
    if (!options.spacing.empty()) spec.spacing_um = threeNumbers(options.spacing, "--spacing");
    if (!options.demo_size.empty()) {
        if (!options.demo) throw Error("--demo-size: only with --demo");
        const auto n = threeNumbers(options.demo_size, "--demo-size");
        std::array<int, 3> size{};
        for (int a = 0; a < 3; ++a) {
            if (!(n[a] >= 2 && n[a] <= 4096 && n[a] == std::floor(n[a])))
                throw Error(fmt::format("--demo-size {}: each of X, Y, Z must be a whole number from 2 to 4096",
                                        options.demo_size));
            size[a] = int(n[a]);
        }
        if (double(size[0]) * size[1] * size[2] > 2e9)
            throw Error(fmt::format("--demo-size {}: at most 2·10^9 voxels", options.demo_size));
        spec.demo_size = size;
    }
    return spec;
}

void addBackendOptions(CLI::App& command, BackendOptions& options) {
    command.add_option("--backend", options.backend,
                       "Renderer: opencl (the kernels, on --device) or reference (scalar, one thread)")
        ->check(CLI::IsMember({"opencl", "reference"}))
        ->capture_default_str();
    command.add_option("--device", options.device,
                       "OpenCL device: N, a name substring, cpu or gpu (default: first GPU, else CPU; see tinviz "
                       "devices)");
    command.add_option("--kernel", options.ray_kernel,
                       "OpenCL ray casting kernel: packet (rays in SIMD lanes, for CPUs), ray (one ray per "
                       "work-item, for GPUs) or auto (packet on CPU devices)")
        ->check(CLI::IsMember({"auto", "ray", "packet"}))
        ->capture_default_str();
}

void addDeviceBudgetOption(CLI::App& command, BackendOptions& options) {
    command.add_option("--device-budget", options.device_budget_mib,
                       "OpenCL device memory the volume may take, in MiB (default: all of the device's); a volume "
                       "over it renders from the finest pyramid level that fits, and says so")
        ->check(CLI::Range(1.0, 1e9));
    command.add_option("--brick-cache", options.brick_cache,
                       "A volume over the device's memory (or --device-budget): on renders level 0 from a cache of "
                       "its bricks on the device, the pyramid level that fits standing in where a brick is not "
                       "resident (lod off, no iso channel); off renders all of it from the level that fits")
        ->check(CLI::IsMember({"on", "off"}))
        ->capture_default_str();
}

BackendChoice backendChoice(const BackendOptions& options) {
    return BackendChoice{parseBackendKind(options.backend), options.device, options.ray_kernel,
                         options.device_budget_mib, options.brick_cache == "on"};
}

void addSamplingOptions(CLI::App& command, SamplingOptions& options) {
    command.add_option("--sampling", options.sampling,
                       "exact: one ray per pixel; adaptive: a ray every 4th pixel, refined where neighbours "
                       "differ, interpolated elsewhere")
        ->check(CLI::IsMember({"exact", "adaptive"}));
    command.add_option("--adaptive-tolerance", options.tolerance,
                       fmt::format("Adaptive sampling: refine where corner rays differ by more than this per "
                                   "colour component (default {})",
                                   kDefaultAdaptiveTolerance))
        ->check(CLI::Range(0.0, 1.0));
    command.add_option("--lod", options.lod,
                       "Level of detail: on: far samples read coarser levels of a pyramid with longer steps, as a "
                       "pixel's footprint grows (docs/level-of-detail.md); off: the volume itself everywhere")
        ->check(CLI::IsMember({"on", "off"}));
    command.add_option("--lod-bias", options.lod_bias,
                       "Level of detail: levels start 2^B times nearer (B > 0: coarser sooner, faster; default 0)")
        ->check(CLI::Range(-kMaxLodBias, kMaxLodBias));
    command.add_option("--stored-levels", options.stored_levels,
                       "Level of detail: on (default): an OME-Zarr store's own levels stand in for the pyramid's "
                       "where they fit; off: every level is built from the volume (docs/ome-zarr.md)")
        ->check(CLI::IsMember({"on", "off"}));
}

void addModeOptions(CLI::App& command, ModeOptions& options) {
    command.add_option("--mode", options.mode,
                       "Render mode of every channel: composite (the method's), mip (maximum intensity), additive "
                       "or iso (surface at channels[i].iso_value); a scene's channels[i].mode overrides it")
        ->check(CLI::IsMember({"composite", "mip", "additive", "iso"}));
    command.add_option("--crop", options.crop, "Crop box X0,Y0,Z0,X1,Y1,Z1 in µm: samples outside it are empty");
    command.add_option("--clip", options.clip,
                       "Clipping plane PX,PY,PZ,NX,NY,NZ (a point and a normal, µm): the side the normal points to "
                       "is kept; repeatable, at most 4")
        ->allow_extra_args(false);  // one token per flag, so a following input file is not swallowed
}

// "A,B,C,..." as exactly n numbers, naming the flag when it is not.
std::vector<double> numberList(const std::string& text, std::size_t n, const char* flag) {
    std::vector<double> values;
    std::size_t start = 0;
    for (;;) {
        const std::size_t comma = text.find(',', start);
        const std::string part = text.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
        char* end = nullptr;
        const double v = std::strtod(part.c_str(), &end);
        if (part.empty() || end != part.c_str() + part.size() || !std::isfinite(v))
            throw Error(fmt::format("{} {}: expected {} comma-separated numbers", flag, text, n));
        values.push_back(v);
        if (comma == std::string::npos) break;
        start = comma + 1;
    }
    if (values.size() != n) throw Error(fmt::format("{} {}: expected {} comma-separated numbers, got {}", flag, text, n, values.size()));
    return values;
}

void applyModeOptions(const ModeOptions& options, Scene& scene) {
    if (!options.mode.empty()) scene.render.mode = parseRenderMode(options.mode, "--mode");
    if (!options.crop.empty()) {
        const auto c = numberList(options.crop, 6, "--crop");
        scene.render.crop = std::array<double, 6>{c[0], c[1], c[2], c[3], c[4], c[5]};
    }
    if (!options.clip.empty()) {
        if (options.clip.size() > TZ_MAX_CLIP_PLANES)
            throw Error(fmt::format("--clip: {} planes given: at most {} are allowed", options.clip.size(), TZ_MAX_CLIP_PLANES));
        scene.render.clip_planes.clear();
        for (const std::string& text : options.clip) {
            const auto c = numberList(text, 6, "--clip");
            if (!(c[3] != 0 || c[4] != 0 || c[5] != 0)) throw Error(fmt::format("--clip {}: the normal NX,NY,NZ is zero", text));
            scene.render.clip_planes.push_back({Vec3{c[0], c[1], c[2]}, Vec3{c[3], c[4], c[5]}});
        }
    }
}

void applySamplingOptions(const SamplingOptions& options, Scene& scene) {
    if (!options.sampling.empty())
        scene.render.sampling = options.sampling == "adaptive" ? Sampling::Adaptive : Sampling::Exact;
    if (options.tolerance) scene.render.adaptive_tolerance = *options.tolerance;
    if (!options.lod.empty()) scene.render.lod = options.lod == "on";
    if (options.lod_bias) scene.render.lod_bias = *options.lod_bias;
    if (!options.stored_levels.empty()) scene.render.stored_levels = options.stored_levels == "on";
}

}  // namespace tinviz::cli

int main(int argc, char** argv) {
    tinviz::logToStderr();  // SPDLOG_LEVEL=debug: e.g. every viewer request with its time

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
    tinviz::cli::addViewCommand(app);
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
