#include "bench/frame_benchmark.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <numbers>

#include <fmt/format.h>

#include "host/error.h"
#include "host/opencl/opencl_renderer.h"
#include "host/scene/phantom.h"
#include "host/io/stack_loader.h"
#include "reference/reference_caster.h"

namespace tinviz {

namespace {

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    const std::size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Frame f of an orbit around the specimen: 36 frames per turn, elevated a little.
RenderSetup orbitFrame(RenderSetup setup, const Volume& volume, int f) {
    const auto e = volume.extentUm();
    const double angle = 2 * std::numbers::pi * f / 36;
    setup.view = frameBox({e[0], e[1], e[2]}, {std::sin(angle), 0.5, std::cos(angle)}, {0, -1, 0}, 30,
                          setup.camera.width, setup.camera.height);
    setup.camera = viewingPyramid(setup.view, setup.camera.width, setup.camera.height);
    return setup;
}

struct Specimen {
    std::string name, description;
    Volume volume;
    Scene scene;
};

std::optional<Specimen> loadSpecimen(const std::string& name, const std::string& data_dir) {
    Specimen s;
    s.name = name;
    if (name == "phantom") {
        s.volume = makePhantom();
        s.scene = phantomScene();
    } else {
        std::vector<std::string> files;
        if (name == "mesc") files = {data_dir + "/mesc-spindle-3ch.tif"};
        else if (name == "coloc") files = {data_dir + "/coloc-green.tif", data_dir + "/coloc-red.tif"};
        else throw Error("bench: unknown specimen " + name + " (phantom, mesc, coloc)");
        for (const auto& f : files)
            if (!std::filesystem::exists(f)) {
                fmt::print("{}: skipped, {} not found\n", name, f);
                return std::nullopt;
            }
        s.volume = loadStacks(files).volume;
    }
    const auto& v = s.volume;
    s.description = fmt::format("{} {}x{}x{}x{}ch {}", name, v.size[0], v.size[1], v.size[2], v.channels.size(),
                                sampleTypeName(v.sample_type));
    return s;
}

// The benchmark's frame: the specimen's scene at the requested size, shading on.
RenderSetup benchmarkSetup(const Specimen& specimen, const FrameBenchmarkOptions& o) {
    Scene scene = specimen.scene;
    scene.render.width = o.width;
    scene.render.height = o.height;
    scene.lighting.shading = true;
    scene.render.sampling = o.sampling == "adaptive" ? Sampling::Adaptive : Sampling::Exact;
    scene.render.adaptive_tolerance = o.adaptive_tolerance;
    return resolveScene(scene, specimen.volume);
}

template <typename Render>
double medianFrameMs(int frames, Render&& render) {
    std::vector<double> ms;
    for (int f = 0; f < frames; ++f) ms.push_back(render(f));
    return median(ms);
}

}  // namespace

void runFrameBenchmark(const FrameBenchmarkOptions& o) {
    constexpr unsigned kAll = TZ_SKIP_EMPTY_SPACE | TZ_HOMOGENEOUS_CELLS | TZ_EARLY_TERMINATION;
    struct Switch {
        const char* name;
        unsigned bit;
    };
    const Switch switches[] = {{"no skipping", TZ_SKIP_EMPTY_SPACE},
                               {"no homogeneous", TZ_HOMOGENEOUS_CELLS},
                               {"no early term.", TZ_EARLY_TERMINATION}};
    bool header = false;
    for (const std::string& name : o.specimens) {
        auto specimen = loadSpecimen(name, o.data_dir);
        if (!specimen) continue;
        const Volume& volume = specimen->volume;
        const RenderSetup base = benchmarkSetup(*specimen, o);

        OpenClOptions cl_options;
        cl_options.device = o.device;
        const auto setup_start = std::chrono::steady_clock::now();
        OpenClRenderer renderer(volume, cl_options);
        const double setup_ms =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - setup_start).count();
        if (!header) {
            fmt::print("device: {} ({}), {}x{} frames, shading on, orbiting camera; OpenCL: median of {} frames\n",
                       renderer.device().name, renderer.device().platform, o.width, o.height, o.frames);
            fmt::print("{:<30} {:>12} {:>12} {:>8} {:>10} {:>10}", "specimen", "reference ms", "opencl ms", "ratio",
                       "first ms", "build ms");
            for (const auto& s : switches) fmt::print(" {:>15}", s.name);
            fmt::print(" {:>15} {:>8} {:>10}\n", "adaptive ms", "rays/px", "kernel ms");
            header = true;
        }
        // First frame: program build (or cache load), classification, upload, lazy driver work.
        const auto first_start = std::chrono::steady_clock::now();
        renderer.render(orbitFrame(base, volume, 0));
        const double first_ms = setup_ms + std::chrono::duration<double, std::milli>(
                                               std::chrono::steady_clock::now() - first_start).count();

        auto openClMs = [&](unsigned accelerations) {
            renderer.setAccelerations(accelerations);
            for (int f = 0; f < 2; ++f) renderer.render(orbitFrame(base, volume, 18 + f));  // warm-up
            return medianFrameMs(o.frames, [&](int f) {
                renderer.render(orbitFrame(base, volume, f + 1));
                return renderer.lastFrame().frame_ms;
            });
        };
        const double opencl_ms = openClMs(kAll);
        std::vector<double> without;
        for (const auto& s : switches) without.push_back(openClMs(kAll & ~s.bit));
        // Adaptive sampling at the bench's tolerance, all accelerations on, and the rays it cast.
        RenderSetup adaptive = base;
        adaptive.sampling = Sampling::Adaptive;
        renderer.setAccelerations(kAll);
        for (int f = 0; f < 2; ++f) renderer.render(orbitFrame(adaptive, volume, 18 + f));  // warm-up
        std::vector<double> rays_per_pixel, adaptive_kernel_ms;
        const double adaptive_ms = medianFrameMs(o.frames, [&](int f) {
            const RenderResult r = renderer.render(orbitFrame(adaptive, volume, f + 1));
            rays_per_pixel.push_back(double(r.rays_cast) / (double(o.width) * o.height));
            adaptive_kernel_ms.push_back(renderer.lastFrame().kernel_ms);
            return renderer.lastFrame().frame_ms;
        });
        const double reference_ms = medianFrameMs(o.reference_frames, [&](int f) {
            const RenderSetup setup = orbitFrame(base, volume, f + 1);
            const auto start = std::chrono::steady_clock::now();
            renderReference(volume, setup);
            return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
        });

        fmt::print("{:<30} {:>12.0f} {:>12.1f} {:>7.1f}x {:>10.0f} {:>10.0f}", specimen->description, reference_ms,
                   opencl_ms, reference_ms / opencl_ms, first_ms, renderer.programBuildMs());
        for (double ms : without) fmt::print(" {:>8.1f} ({:.1f}x)", ms, ms / opencl_ms);
        fmt::print(" {:>8.1f} ({:.2f}x) {:>8.3f} {:>10.1f}\n", adaptive_ms, adaptive_ms / opencl_ms, median(rays_per_pixel),
                   median(adaptive_kernel_ms));
        std::fflush(stdout);
    }
    fmt::print("ratio = reference / opencl; each 'no X' column: OpenCL ms with only X off (slowdown vs all on).\n"
               "first ms = renderer set-up + first frame; build ms = program compile, or cache load if cached.\n"
               "adaptive ms: OpenCL with adaptive sampling at tolerance {} (time vs the opencl column), rays/px its "
               "median rays cast per pixel, kernel ms the\n"
               "kernel time of its passes (the rest: host decisions, footprint, transfers).\n",
               o.adaptive_tolerance);
}

void runLayoutSweep(const FrameBenchmarkOptions& o) {
    const int edges[] = {4, 8, 16, 32};
    fmt::print("OpenCL ms per {}x{} shaded frame (median of {}), by brick edge and channel layout\n", o.width,
               o.height, o.frames);
    fmt::print("{:<30}", "specimen");
    for (int edge : edges) fmt::print(" {:>10} {:>10}", fmt::format("C={} int.", edge), fmt::format("C={} plan.", edge));
    fmt::print("\n");
    for (const std::string& name : o.specimens) {
        auto specimen = loadSpecimen(name, o.data_dir);
        if (!specimen) continue;
        const RenderSetup base = benchmarkSetup(*specimen, o);
        fmt::print("{:<30}", specimen->description);
        for (int edge : edges)
            for (bool interleaved : {true, false}) {
                OpenClOptions cl_options;
                cl_options.device = o.device;
                cl_options.brick_edge = edge;
                cl_options.interleave_channels = interleaved;
                OpenClRenderer renderer(specimen->volume, cl_options);
                renderer.render(orbitFrame(base, specimen->volume, 0));
                const double ms = medianFrameMs(o.frames, [&](int f) {
                    renderer.render(orbitFrame(base, specimen->volume, f + 1));
                    return renderer.lastFrame().kernel_ms;
                });
                fmt::print(" {:>10.1f}", ms);
                std::fflush(stdout);
            }
        fmt::print("\n");
    }
}

}  // namespace tinviz
