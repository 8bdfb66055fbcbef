#include "bench/frame_benchmark.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <memory>
#include <numbers>
#include <tuple>

#include <fmt/chrono.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "host/accel/pyramid.h"
#include "host/error.h"
#include "host/opencl/opencl_renderer.h"
#include "host/sampling/adaptive_sampling.h"
#include "host/scene/phantom.h"
#include "host/io/stack_loader.h"
#include "reference/reference_caster.h"

namespace tinviz {

namespace {

double median(std::vector<double> v) {
    if (v.empty()) return 0;
    std::sort(v.begin(), v.end());
    const std::size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double msSince(std::chrono::steady_clock::time_point start) {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}

CameraRecord record(const Camera& c, const Vec3& look_at, const Vec3& up, double angle_deg) {
    return {c.eye, look_at, up, c.fov_deg, angle_deg};
}

// The specimens' built-in orbit: 36 frames per turn, framing the whole box, elevated a little.
CameraRecord framedOrbitCamera(const Volume& volume, int f, int width, int height) {
    const auto e = volume.extentUm();
    const double angle = 2 * std::numbers::pi * f / 36;
    const Vec3 extent{e[0], e[1], e[2]}, up{0, -1, 0};
    const Camera c = frameBox(extent, {std::sin(angle), 0.5, std::cos(angle)}, up, 30, width, height);
    return record(c, 0.5 * extent, up, 360.0 * f / 36);
}

RenderSetup atCamera(RenderSetup setup, const CameraRecord& c) {
    setup.view = Camera::lookAt(c.eye, c.look_at, c.up, c.fov_deg, "bench camera");
    setup.camera = viewingPyramid(setup.view, setup.camera.width, setup.camera.height);
    return setup;
}

OpenClOptions rendererOptions(const FrameBenchmarkOptions& o, RayKernel kernel, bool single_level_frames = true) {
    OpenClOptions cl;
    cl.device = o.device;
    cl.kernel = kernel;
    cl.packet_lanes = o.packet_lanes;
    cl.single_level_frames = single_level_frames;
    return cl;
}

// The renderer of one specimen, its first frame rendered (the caller times both); and, made
// when a configuration asks for a kernel the first one does not run or for the multi-level
// kernel's frames, one per other kernel and choice.
struct WarmRenderer {
    const Volume& volume;
    const FrameBenchmarkOptions& options;
    RenderSetup first_frame;
    BenchmarkResult& result;  // notes the device and the packet kernel's lanes
    OpenClRenderer renderer;
    struct Other {
        bool single_level_frames;
        std::unique_ptr<OpenClRenderer> renderer;
    };
    std::vector<Other> others;

    WarmRenderer(const Volume& v, const FrameBenchmarkOptions& o, const RenderSetup& first, BenchmarkResult& r)
        : volume(v), options(o), first_frame(first), result(r), renderer(v, rendererOptions(o, o.kernel)) {
        if (result.device.empty()) {
            result.device = renderer.device().name;
            result.platform = renderer.device().platform;
        }
        noteLanes(renderer);
        // First frame: program build (or cache load), classification, upload, lazy driver work.
        renderer.render(first);
    }

    OpenClRenderer& forConfiguration(const Configuration& c) {
        const RayKernel kernel = !c.kernel || *c.kernel == RayKernel::Auto ? renderer.kernel() : *c.kernel;
        if (kernel == renderer.kernel() && c.single_level_frames) return renderer;
        for (Other& r : others)
            if (r.renderer->kernel() == kernel && r.single_level_frames == c.single_level_frames) return *r.renderer;
        others.push_back({c.single_level_frames, std::make_unique<OpenClRenderer>(
                                                     volume, rendererOptions(options, kernel, c.single_level_frames))});
        others.back().renderer->render(first_frame);
        noteLanes(*others.back().renderer);
        return *others.back().renderer;
    }

    void noteLanes(const OpenClRenderer& r) {
        if (r.kernel() == RayKernel::Packet) result.packet_lanes = r.raysPerWorkItem();
    }
};

// The sampling a configuration renders with: its own, else the bench's --sampling.
Sampling samplingOf(const Configuration& c, const FrameBenchmarkOptions& o) {
    return c.sampling.value_or(o.sampling == "adaptive" ? Sampling::Adaptive : Sampling::Exact);
}

// The reference's frames of one configuration: the first reference_frames cameras.
ConfigurationResult measureReference(const Configuration& c, const Volume& volume, const RenderSetup& base,
                                     const std::vector<CameraRecord>& cameras, const FrameBenchmarkOptions& o) {
    ConfigurationResult r;
    r.configuration = &c;
    const double pixels = double(base.camera.width) * base.camera.height;
    r.sampling = samplingOf(c, o);
    const std::size_t n = std::min(cameras.size(), std::size_t(o.reference_frames));
    for (std::size_t f = 0; f < n; ++f) {
        RenderSetup setup = atCamera(base, cameras[f]);
        setup.sampling = r.sampling;
        const auto start = std::chrono::steady_clock::now();
        const RenderResult frame = renderReference(volume, setup);
        r.frame_ms.push_back(msSince(start));
        r.rays_per_pixel.push_back(double(frame.rays_cast) / pixels);
    }
    return r;
}

// The OpenCL configurations' frames, interleaved: camera by camera, every configuration renders
// its frame before the next camera. The machine's load drifts over a run (other processes
// come and go); interleaving spreads the drift over all columns alike, so the ratios between
// columns stay meaningful where sequential runs of each column measured different loads.
void measureOpenCl(const std::vector<const Configuration*>& configurations, WarmRenderer& warm,
                   const RenderSetup& base, const std::vector<CameraRecord>& cameras,
                   const std::vector<CameraRecord>& warmup, const FrameBenchmarkOptions& o,
                   std::vector<ConfigurationResult>& results, SpecimenResult& specimen) {
    const double pixels = double(base.camera.width) * base.camera.height;
    const auto render = [&](const Configuration& c, ConfigurationResult& r, const CameraRecord& camera) {
        OpenClRenderer& renderer = warm.forConfiguration(c);
        r.kernel = renderer.kernel();
        r.sampling = samplingOf(c, o);
        RenderSetup setup = atCamera(base, camera);
        setup.sampling = r.sampling;
        if (c.lod) setup.params.lod_levels = *c.lod ? lodLevelCount(warm.volume.size) : 1;
        renderer.setAccelerations(c.accelerations);
        if (c.perfect_refinement) {
            RenderSetup exact = setup;
            exact.sampling = Sampling::Exact;
            setup.adaptive_pixels =
                std::make_shared<const std::vector<std::uint32_t>>(perfectRefinement(renderer.render(exact)));
        }
        RenderResult frame = renderer.render(setup);
        renderer.setAccelerations(kAllAccelerations);
        return std::tuple{frame.rays_cast, renderer.lastFrame(), std::move(frame.combined), setup.params.lod_levels};
    };
    std::optional<Image> first_opencl, first_lod;
    int opencl_levels = 0, lod_levels = 0;
    std::vector<ConfigurationResult*> opencl;
    for (std::size_t i = 0; i < configurations.size(); ++i)
        if (configurations[i]->caster == Caster::OpenCl) opencl.push_back(&results[i]);
    for (ConfigurationResult* r : opencl)
        for (const CameraRecord& w : warmup) render(*r->configuration, *r, w);
    for (const CameraRecord& camera : cameras)
        for (ConfigurationResult* r : opencl) {
            auto [rays, times, combined, levels] = render(*r->configuration, *r, camera);
            r->frame_ms.push_back(times.frame_ms);
            r->kernel_ms.push_back(times.kernel_ms);
            r->rays_per_pixel.push_back(double(rays) / pixels);
            const std::string_view key = r->configuration->key;
            if (&camera == &cameras.front() && key == "opencl") first_opencl = std::move(combined), opencl_levels = levels;
            if (&camera == &cameras.front() && key == "lod") first_lod = std::move(combined), lod_levels = levels;
        }
    if (first_opencl && first_lod && opencl_levels != lod_levels)
        specimen.lod_difference = pixelDifference(*first_opencl, *first_lod);
}

std::vector<const Configuration*> chosenConfigurations(const FrameBenchmarkOptions& o, bool orbit) {
    std::vector<const Configuration*> chosen;
    if (o.configurations.empty()) {
        if (orbit) chosen.push_back(findConfiguration("opencl"));
        else
            for (const Configuration& c : kConfigurations)
                if (c.in_default_table) chosen.push_back(&c);
        return chosen;
    }
    // In kConfigurations order, whatever order the flag gave.
    for (const Configuration& c : kConfigurations)
        if (std::find(o.configurations.begin(), o.configurations.end(), c.key) != o.configurations.end())
            chosen.push_back(&c);
    for (const std::string& key : o.configurations)
        if (!findConfiguration(key))
            throw Error(fmt::format("bench: --configurations: unknown configuration {} ({})", key,
                                    fmt::join(configurationKeys(), ", ")));
    return chosen;
}

BenchmarkResult startResult(const FrameBenchmarkOptions& o, const char* mode, bool orbit) {
    BenchmarkResult result;
    result.mode = mode;
    result.date_utc = fmt::format("{:%Y-%m-%dT%H:%M:%SZ}", fmt::gmtime(std::time(nullptr)));
    result.frames = o.frames;
    result.reference_frames = o.reference_frames;
    result.warmup_frames = o.warmup_frames;
    result.sampling = o.sampling;
    result.adaptive_tolerance = o.adaptive_tolerance;
    result.configurations = chosenConfigurations(o, orbit);
    return result;
}

SpecimenResult describe(const std::string& name, const Volume& v) {
    SpecimenResult s;
    s.name = name;
    s.size = v.size;
    s.channels = int(v.channels.size());
    s.sample_type = sampleTypeName(v.sample_type);
    s.spacing_um = v.spacing_um;
    return s;
}

// Renders every chosen configuration of one specimen into `s`.
// The first frame is timed apart (set-up, program, upload) at camera `first`.
void measureSpecimen(const Volume& volume, const RenderSetup& base, const CameraRecord& first,
                     const std::vector<CameraRecord>& warmup, const FrameBenchmarkOptions& o, BenchmarkResult& result,
                     SpecimenResult& s) {
    const auto setup_start = std::chrono::steady_clock::now();
    WarmRenderer warm(volume, o, atCamera(base, first), result);
    s.first_frame_ms = msSince(setup_start);
    s.program_build_ms = warm.renderer.programBuildMs();
    s.program_from_cache = warm.renderer.programFromCache();
    for (const Configuration* c : result.configurations) {
        s.results.push_back(c->caster == Caster::Reference ? measureReference(*c, volume, base, s.cameras, o)
                                                           : ConfigurationResult{});
        s.results.back().configuration = c;
    }
    measureOpenCl(result.configurations, warm, base, s.cameras, warmup, o, s.results, s);
    for (ConfigurationResult& r : s.results) {
        r.median_ms = median(r.frame_ms);
        r.median_kernel_ms = median(r.kernel_ms);
        r.median_rays_per_pixel = median(r.rays_per_pixel);
    }
}

struct Specimen {
    Volume volume;
    Scene scene;
};

std::optional<Specimen> loadSpecimen(const std::string& name, const std::string& data_dir, BenchmarkResult& result) {
    Specimen s;
    if (name == "phantom") {
        s.volume = makePhantom();
        s.scene = phantomScene();
        return s;
    }
    // The large specimens: the phantom at 0.2 × 0.2 × 0.5 µm (the synthetic stacks), and
    // large256 the box of large1024 at a quarter of its resolution, so that those two compare
    // frame cost against resolution alone.
    const auto large = [&](std::array<int, 3> size, std::array<double, 3> spacing) {
        PhantomOptions po;
        po.size = size;
        po.spacing_um = spacing;
        s.volume = makePhantom(po);
        s.scene = phantomScene();
        return s;
    };
    if (name == "large256") return large({256, 256, 25}, {0.8, 0.8, 2.0});
    if (name == "large512") return large({512, 512, 128}, {0.2, 0.2, 0.5});
    if (name == "large1024") return large({1024, 1024, 100}, {0.2, 0.2, 0.5});
    std::vector<std::string> files;
    if (name == "mesc") files = {data_dir + "/mesc-spindle-3ch.tif"};
    else if (name == "coloc") files = {data_dir + "/coloc-green.tif", data_dir + "/coloc-red.tif"};
    else throw Error("bench: unknown specimen " + name + " (phantom, mesc, coloc, large256, large512, large1024)");
    for (const auto& f : files)
        if (!std::filesystem::exists(f)) {
            result.skipped.emplace_back(name, f + " not found");
            return std::nullopt;
        }
    s.volume = loadStacks(files).volume;
    return s;
}

// The benchmark's frame: the specimen's scene at the requested size, shading on.
RenderSetup benchmarkSetup(Scene scene, const Volume& volume, const FrameBenchmarkOptions& o) {
    scene.render.width = o.width.value_or(512);
    scene.render.height = o.height.value_or(512);
    scene.lighting.shading = true;
    scene.render.adaptive_tolerance = o.adaptive_tolerance;
    if (o.mode) scene.render.mode = *o.mode;
    if (o.lod) scene.render.lod = *o.lod;
    if (o.lod_bias) scene.render.lod_bias = *o.lod_bias;
    return resolveScene(scene, volume);
}

template <typename Render>
double medianFrameMs(int frames, Render&& render) {
    std::vector<double> ms;
    for (int f = 0; f < frames; ++f) ms.push_back(render(f));
    return median(ms);
}

nlohmann::ordered_json vec(const Vec3& v) { return {v[0], v[1], v[2]}; }

}  // namespace

const Configuration* findConfiguration(const std::string& key) {
    for (const Configuration& c : kConfigurations)
        if (key == c.key) return &c;
    return nullptr;
}

std::vector<std::string> configurationKeys() {
    std::vector<std::string> keys;
    for (const Configuration& c : kConfigurations) keys.emplace_back(c.key);
    return keys;
}

std::vector<CameraRecord> orbitCameras(const Vec3& centre, double radius_um, double elevation_deg, double fov_deg,
                                       int count) {
    if (count < 1) throw Error("bench: --orbit needs at least one camera");
    if (!(std::fabs(elevation_deg) < 90))
        throw Error(fmt::format("bench: --orbit-elevation {:g}: must lie strictly between -90 and 90 degrees",
                                elevation_deg));
    if (!(radius_um > 0)) throw Error("bench: the scene's eye sits at the volume's centre: no orbit radius");
    const double phi = elevation_deg * std::numbers::pi / 180;
    std::vector<CameraRecord> cameras;
    for (int k = 0; k < count; ++k) {
        const double angle_deg = 360.0 * k / count, theta = angle_deg * std::numbers::pi / 180;
        const Vec3 offset{std::cos(phi) * std::sin(theta), -std::sin(phi), -std::cos(phi) * std::cos(theta)};
        cameras.push_back({centre + radius_um * offset, centre, {0, -1, 0}, fov_deg, angle_deg});
    }
    return cameras;
}

std::string SpecimenResult::description() const {
    return fmt::format("{} {}x{}x{}x{}ch {}", name, size[0], size[1], size[2], channels, sample_type);
}

const ConfigurationResult* SpecimenResult::find(const char* key) const {
    for (const ConfigurationResult& r : results)
        if (std::string_view(r.configuration->key) == key) return &r;
    return nullptr;
}

std::optional<double> SpecimenResult::ratio() const {
    const ConfigurationResult *ref = find("reference"), *cl = find("opencl");
    if (!ref || !cl || !(cl->median_ms > 0)) return std::nullopt;
    return ref->median_ms / cl->median_ms;
}

std::optional<double> SpecimenResult::vsOpenCl(const ConfigurationResult& r) const {
    const ConfigurationResult* cl = find("opencl");
    if (!cl || !(cl->median_ms > 0)) return std::nullopt;
    return r.median_ms / cl->median_ms;
}

BenchmarkResult runFrameBenchmark(const FrameBenchmarkOptions& o, const SpecimenDone& done) {
    BenchmarkResult result = startResult(o, "specimens", false);
    result.width = o.width.value_or(512);
    result.height = o.height.value_or(512);
    for (const std::string& name : o.specimens) {
        auto specimen = loadSpecimen(name, o.data_dir, result);
        if (!specimen) continue;
        const Volume& volume = specimen->volume;
        SpecimenResult s = describe(name, volume);
        // Timed frames 1..frames of the 36-frame turn, warm-up frames from its far side.
        std::vector<CameraRecord> warmup;
        for (int f = 0; f < o.frames; ++f) s.cameras.push_back(framedOrbitCamera(volume, f + 1, result.width, result.height));
        for (int f = 0; f < o.warmup_frames; ++f)
            warmup.push_back(framedOrbitCamera(volume, 18 + f, result.width, result.height));
        measureSpecimen(volume, benchmarkSetup(specimen->scene, volume, o),
                        framedOrbitCamera(volume, 0, result.width, result.height), warmup, o, result, s);
        result.specimens.push_back(std::move(s));
        if (done) done(result, result.specimens.back());
    }
    return result;
}

BenchmarkResult runOrbitBenchmark(const std::string& name, const Volume& volume, const Scene& given,
                                  const FrameBenchmarkOptions& o, const SpecimenDone& done) {
    BenchmarkResult result = startResult(o, "orbit", true);
    Scene scene = given;
    if (o.width) scene.render.width = *o.width;
    if (o.height) scene.render.height = *o.height;
    scene.render.adaptive_tolerance = o.adaptive_tolerance;
    if (o.mode) scene.render.mode = *o.mode;
    if (o.lod) scene.render.lod = *o.lod;
    if (o.lod_bias) scene.render.lod_bias = *o.lod_bias;
    const RenderSetup base = resolveScene(scene, volume);
    result.width = base.camera.width;
    result.height = base.camera.height;
    result.frames = o.orbit_cameras;

    SpecimenResult s = describe(name, volume);
    const auto e = volume.extentUm();
    const Vec3 centre = 0.5 * Vec3{e[0], e[1], e[2]};
    s.orbit_centre_um = centre;
    s.orbit_radius_um = length(base.view.eye - centre);
    s.orbit_elevation_deg = o.orbit_elevation_deg;
    s.cameras = orbitCameras(centre, s.orbit_radius_um, o.orbit_elevation_deg, base.view.fov_deg, o.orbit_cameras);
    std::vector<CameraRecord> warmup;
    for (int f = 0; f < o.warmup_frames; ++f) warmup.push_back(s.cameras[std::size_t(f) % s.cameras.size()]);
    measureSpecimen(volume, base, s.cameras.front(), warmup, o, result, s);
    result.specimens.push_back(std::move(s));
    if (done) done(result, result.specimens.back());
    return result;
}

void printTableHeader(const BenchmarkResult& r) {
    const bool orbit = r.mode == "orbit";
    const std::string lanes = r.packet_lanes > 0 ? fmt::format(", packets of {} rays", r.packet_lanes) : "";
    fmt::print("device: {} ({}){}, {}x{} frames, {}; OpenCL: {} after {} warm-up frames\n", r.device, r.platform,
               lanes, r.width, r.height, orbit ? "the scene's shading, --orbit cameras" : "shading on, orbiting camera",
               orbit ? fmt::format("one frame per camera, median of {}", r.frames)
                     : fmt::format("median of {} frames", r.frames),
               r.warmup_frames);
    fmt::print("{:<30}", "specimen");
    for (const Configuration* c : r.configurations) fmt::print(" {:>15}", c->column);
    fmt::print(" {:>8} {:>10} {:>10} {:>8} {:>10}\n", "ratio", "first ms", "build ms", "rays/px", "kernel ms");
}

void printTableRow(const BenchmarkResult& r, const SpecimenResult& s) {
    fmt::print("{:<30}", s.description());
    for (const ConfigurationResult& c : s.results) {
        const auto vs = s.vsOpenCl(c);
        const std::string_view key = c.configuration->key;
        if (key == "reference" || key == "opencl" || !vs) fmt::print(" {:>15.1f}", c.median_ms);
        else fmt::print(" {:>15}", fmt::format("{:.1f} ({:.2f}x)", c.median_ms, *vs));
    }
    const auto ratio = s.ratio();
    fmt::print(" {:>8} {:>10.0f} {:>10.0f}", ratio ? fmt::format("{:.1f}x", *ratio) : "-", s.first_frame_ms,
               s.program_build_ms);
    // Rays per pixel and kernel time of the adaptive column (else of the first OpenCL one).
    const ConfigurationResult* shown = s.find("adaptive");
    if (!shown) shown = s.find("opencl");
    if (shown) fmt::print(" {:>8.3f} {:>10.1f}\n", shown->median_rays_per_pixel, shown->median_kernel_ms);
    else fmt::print(" {:>8} {:>10}\n", "-", "-");
    if (const ConfigurationResult* bound = s.find("adaptive_bound")) {
        const ConfigurationResult* exact = s.find("opencl");
        fmt::print("  adaptive bound: {:.3f} rays/px, kernel {:.1f} ms (the exact frame's: {})\n",
                   bound->median_rays_per_pixel, bound->median_kernel_ms,
                   exact ? fmt::format("{:.1f} ms", exact->median_kernel_ms) : "-");
    }
    if (const auto& d = s.lod_difference)
        fmt::print("  lod vs opencl, first frame: pixels within 1/255 {:.4f}, 2/255 {:.4f}, 4/255 {:.4f}, 8/255 {:.4f}; "
                   "worst {:.0f}/255\n",
                   d->within1, d->within2, d->within4, d->within8, d->worst);
    if (r.mode == "orbit") {
        for (std::size_t k = 0; k < s.cameras.size(); ++k) {
            const CameraRecord& c = s.cameras[k];
            fmt::print("  camera {:>2} θ={:>6.1f}° eye ({:.3f}, {:.3f}, {:.3f}):", k, c.angle_deg, c.eye[0], c.eye[1],
                       c.eye[2]);
            for (const ConfigurationResult& res : s.results)
                if (k < res.frame_ms.size()) fmt::print(" {} {:.1f} ms", res.configuration->key, res.frame_ms[k]);
            fmt::print("\n");
        }
    }
    std::fflush(stdout);
}

void printTableNotes(const BenchmarkResult& r) {
    for (const auto& [name, why] : r.skipped) fmt::print("{}: skipped, {}\n", name, why);
    fmt::print("ratio = reference / opencl; the other columns: OpenCL ms (time vs the opencl column); 'no X': only X "
               "off.\n"
               "first ms = renderer set-up + first frame; build ms = program compile, or cache load if cached.\n"
               "adaptive ms: OpenCL with adaptive sampling at tolerance {}; rays/px its median rays cast per pixel, "
               "kernel ms the\n"
               "kernel time of its passes (the rest: host decisions, footprint, transfers).\n"
               "lod ms: OpenCL with level of detail on (docs/level-of-detail.md); lod multi-level (only with "
               "--configurations):\n"
               "the same, frames on one coarser level through the multi-level kernel.\n"
               "adaptive bound (only with --configurations): adaptive frames casting what a perfect refinement\n"
               "would, knowing each camera's exact frame: about the least any refinement of the 4x4 grid casts\n"
               "at issue 9's error bound.\n",
               r.adaptive_tolerance);
}

std::string benchmarkJson(const BenchmarkResult& r) {
    using json = nlohmann::ordered_json;
    const auto samplingName = [](Sampling s) { return s == Sampling::Adaptive ? "adaptive" : "exact"; };
    json doc;
    doc["tinviz_bench"] = 1;  // the document's version
    doc["mode"] = r.mode;
    doc["date"] = r.date_utc;
    doc["device"] = {{"name", r.device}, {"platform", r.platform}};
    if (r.packet_lanes > 0) doc["device"]["packet_lanes"] = r.packet_lanes;
    doc["width"] = r.width;
    doc["height"] = r.height;
    doc["frames"] = r.frames;
    doc["reference_frames"] = r.reference_frames;
    doc["warmup_frames"] = r.warmup_frames;
    doc["sampling"] = r.sampling;
    doc["adaptive_tolerance"] = r.adaptive_tolerance;
    json configs = json::array();
    for (const Configuration* c : r.configurations) {
        json j = {{"key", c->key}, {"column", c->column}};
        if (c->caster == Caster::Reference) {
            j["caster"] = "reference";  // one thread; no skipping structures, early termination as the scene says
        } else {
            j["caster"] = "opencl";
            j["skip_empty_space"] = (c->accelerations & TZ_SKIP_EMPTY_SPACE) != 0;
            j["homogeneous_cells"] = (c->accelerations & TZ_HOMOGENEOUS_CELLS) != 0;
            j["early_termination"] = (c->accelerations & TZ_EARLY_TERMINATION) != 0;
            j["kernel"] = rayKernelName(c->kernel.value_or(RayKernel::Auto));  // auto: --kernel, else the device's
            j["lod"] = c->lod ? json(*c->lod) : json(nullptr);  // null: --lod, else the scene's
            j["single_level_frames"] = c->single_level_frames;
            j["perfect_refinement"] = c->perfect_refinement;  // the adaptive_bound column
        }
        j["sampling"] = c->sampling ? json(samplingName(*c->sampling)) : json(r.sampling);
        configs.push_back(j);
    }
    doc["configurations"] = configs;
    json specimens = json::array();
    for (const SpecimenResult& s : r.specimens) {
        json j;
        j["name"] = s.name;
        j["size"] = s.size;
        j["channels"] = s.channels;
        j["sample_type"] = s.sample_type;
        j["spacing_um"] = s.spacing_um;
        j["first_frame_ms"] = s.first_frame_ms;
        j["program_build_ms"] = s.program_build_ms;
        j["program_from_cache"] = s.program_from_cache;
        if (s.orbit_centre_um)
            j["orbit"] = {{"centre_um", *s.orbit_centre_um},
                          {"radius_um", s.orbit_radius_um},
                          {"elevation_deg", s.orbit_elevation_deg},
                          {"cameras", s.cameras.size()}};
        json cameras = json::array();
        for (const CameraRecord& c : s.cameras)
            cameras.push_back({{"angle_deg", c.angle_deg},
                               {"eye", vec(c.eye)},
                               {"look_at", vec(c.look_at)},
                               {"up", vec(c.up)},
                               {"fov_deg", c.fov_deg}});
        j["cameras"] = cameras;
        json results = json::object();
        for (const ConfigurationResult& c : s.results) {
            json e;
            e["sampling"] = samplingName(c.sampling);
            if (c.configuration->caster == Caster::OpenCl) e["kernel"] = rayKernelName(c.kernel);
            e["median_ms"] = c.median_ms;
            e["frame_ms"] = c.frame_ms;
            if (!c.kernel_ms.empty()) {
                e["median_kernel_ms"] = c.median_kernel_ms;
                e["kernel_ms"] = c.kernel_ms;
            }
            e["median_rays_per_pixel"] = c.median_rays_per_pixel;
            e["rays_per_pixel"] = c.rays_per_pixel;
            const auto vs = s.vsOpenCl(c);
            e["vs_opencl"] = vs ? json(*vs) : json(nullptr);
            results[c.configuration->key] = e;
        }
        j["results"] = results;
        if (const auto& d = s.lod_difference)
            j["lod_difference"] = {{"within_1", d->within1}, {"within_2", d->within2}, {"within_4", d->within4},
                                   {"within_8", d->within8}, {"worst", d->worst}};
        const auto ratio = s.ratio();
        j["ratio"] = ratio ? json(*ratio) : json(nullptr);  // reference / opencl
        const ConfigurationResult* adaptive = s.find("adaptive");
        j["adaptive_rays_per_pixel"] = adaptive ? json(adaptive->median_rays_per_pixel) : json(nullptr);
        specimens.push_back(j);
    }
    doc["specimens"] = specimens;
    json skipped = json::array();
    for (const auto& [name, why] : r.skipped) skipped.push_back({{"name", name}, {"reason", why}});
    doc["skipped"] = skipped;
    return doc.dump(2) + "\n";
}

void runLayoutSweep(const FrameBenchmarkOptions& o) {
    const int edges[] = {4, 8, 16, 32};
    const int w = o.width.value_or(512), h = o.height.value_or(512);
    fmt::print("OpenCL ms per {}x{} shaded frame (median of {}), by brick edge and channel layout\n", w, h, o.frames);
    fmt::print("{:<30}", "specimen");
    for (int edge : edges) fmt::print(" {:>10} {:>10}", fmt::format("C={} int.", edge), fmt::format("C={} plan.", edge));
    fmt::print("\n");
    BenchmarkResult skipped;
    for (const std::string& name : o.specimens) {
        auto specimen = loadSpecimen(name, o.data_dir, skipped);
        if (!specimen) continue;
        const RenderSetup base = benchmarkSetup(specimen->scene, specimen->volume, o);
        const auto camera = [&](int f) { return framedOrbitCamera(specimen->volume, f, w, h); };
        fmt::print("{:<30}", describe(name, specimen->volume).description());
        for (int edge : edges)
            for (bool interleaved : {true, false}) {
                OpenClOptions cl_options;
                cl_options.device = o.device;
                cl_options.brick_edge = edge;
                cl_options.interleave_channels = interleaved;
                OpenClRenderer renderer(specimen->volume, cl_options);
                renderer.render(atCamera(base, camera(0)));
                const double ms = medianFrameMs(o.frames, [&](int f) {
                    renderer.render(atCamera(base, camera(f + 1)));
                    return renderer.lastFrame().kernel_ms;
                });
                fmt::print(" {:>10.1f}", ms);
                std::fflush(stdout);
            }
        fmt::print("\n");
    }
    for (const auto& [name, why] : skipped.skipped) fmt::print("{}: skipped, {}\n", name, why);
}

}  // namespace tinviz
