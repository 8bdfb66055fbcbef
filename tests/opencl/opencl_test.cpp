// Conformance of the OpenCL kernels with the reference caster, and the OpenCL host layer.
// The device comes from TINVIZ_TEST_DEVICE (same syntax as --device; default: tinviz's
// default choice) and is printed. Without any OpenCL platform the tests skip, by name.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <set>

#include <fmt/format.h>

#include "host/accel/acceleration.h"
#include "host/accel/pyramid.h"
#include "host/error.h"
#include "host/opencl/brick_cache.h"
#include "host/opencl/devices.h"
#include "host/opencl/opencl_renderer.h"
#include "host/opencl/program_cache.h"
#include "host/sampling/adaptive_sampling.h"
#include "host/scene/phantom.h"
#include "host/io/stack_loader.h"
#include "reference/reference_caster.h"
#include "tests/support/image_compare.h"
#include "tests/support/test_opencl.h"
#include "tests/support/test_volumes.h"

namespace {

namespace fs = std::filesystem;
using namespace tinviz;

using test::openClUnavailable;
using test::testDevice;

#define REQUIRE_OPENCL()                                                                                  \
    if (const std::string why = openClUnavailable(); !why.empty())                                       \
    GTEST_SKIP() << "no OpenCL device: " << why

std::string data(const char* file) { return std::string(TINVIZ_SHARED_DATA_DIR) + "/" + file; }

// A synthetic volume with `channels` channels of overlapping blobs, for channel counts the
// real data lacks.
Volume blobs(int channels, SampleType type) {
    Volume v;
    v.size = {37, 29, 17};  // deliberately not multiples of the brick edge
    v.spacing_um = {0.3, 0.3, 0.9};
    v.sample_type = type;
    const double peak = type == SampleType::UInt8 ? 250 : 4000;
    for (int c = 0; c < channels; ++c) {
        Channel ch;
        ch.name = fmt::format("blob{}", c);
        ch.voxels.resize(v.voxelCount());
        const double cx = 8 + 3.0 * c, cy = 10 + 2.0 * (c % 3), cz = 8 - c % 2;
        for (int z = 0; z < v.size[2]; ++z)
            for (int y = 0; y < v.size[1]; ++y)
                for (int x = 0; x < v.size[0]; ++x) {
                    const double d2 = (x - cx) * (x - cx) + (y - cy) * (y - cy) + 4 * (z - cz) * (z - cz);
                    const double plateau = x > 30 && y > 20 ? 0.5 : 0.0;  // a flat block: homogeneous cells
                    ch.voxels[v.index(x, y, z)] = std::uint16_t(peak * std::max(plateau, std::exp(-d2 / 30)));
                }
        v.channels.push_back(std::move(ch));
    }
    return v;
}

// A scene of `channels` channels, each with `window` and an opacity ramp from 0 to `top`
// over it, at width × height pixels.
Scene rampScene(int channels, std::array<double, 2> window, double top, int width, int height) {
    Scene scene;
    scene.render.width = width;
    scene.render.height = height;
    for (int c = 0; c < channels; ++c) {
        ChannelSettings ch;
        ch.window = window;
        ch.transfer = {0.0, 1.0, top};
        scene.channels.push_back(ch);
    }
    return scene;
}

struct Specimen {
    std::string name;
    Volume volume;
    Scene scene;
};

// The specimens of the matrix, loaded once.
const Specimen* specimen(const std::string& name) {
    static std::map<std::string, std::unique_ptr<Specimen>> cache;
    auto it = cache.find(name);
    if (it != cache.end()) return it->second.get();
    auto s = std::make_unique<Specimen>();
    s->name = name;
    if (name == "phantom") {
        PhantomOptions o;
        o.size = {96, 96, 24};
        o.spacing_um = {0.5, 0.5, 1.6};
        s->volume = makePhantom(o);
        s->scene = phantomScene();
    } else if (name == "mesc") {
        if (!fs::exists(data("mesc-spindle-3ch.tif"))) return nullptr;
        s->volume = loadStacks({data("mesc-spindle-3ch.tif")}).volume;
    } else if (name == "coloc") {
        if (!fs::exists(data("coloc-green.tif"))) return nullptr;
        s->volume = loadStacks({data("coloc-green.tif"), data("coloc-red.tif")}).volume;
    } else if (name == "blobs1" || name == "blobs5") {
        const int channels = name == "blobs1" ? 1 : 5;
        s->volume = blobs(channels, channels == 1 ? SampleType::UInt8 : SampleType::UInt16);
        // The blobs' tails, not only their cores, must be seen from the grazing camera.
        for (int c = 0; c < channels; ++c) {
            ChannelSettings ch;
            ch.transfer = {0.05, 1.0, 0.5};
            s->scene.channels.push_back(ch);
        }
    }
    return (cache[name] = std::move(s)).get();
}

OpenClRenderer& rendererFor(const std::string& name, const Volume& volume, RayKernel kernel = RayKernel::PerRay) {
    static std::map<std::pair<std::string, RayKernel>, std::unique_ptr<OpenClRenderer>> cache;
    auto& r = cache[{name, kernel}];
    if (!r) {
        OpenClOptions o;
        o.device = testDevice();
        o.kernel = kernel;
        r = std::make_unique<OpenClRenderer>(volume, o);
    }
    return *r;
}

// Far: far enough, with level of detail, that every sample lies on one coarser level (the
// packet kernel's single-level variant casts it; eyeOnOneLevel).
enum class View { Outside, Grazing, Inside, Far };

struct Case {
    std::string specimen;
    View view;
    Classification classification;
    bool shading;
    Sampling sampling = Sampling::Exact;
    RayKernel kernel = RayKernel::PerRay;  // both kernels are held to the reference
    RenderMode mode = RenderMode::Composite;
    bool clipped = false;  // a crop box and two planes cut the volume
    bool lod = false;      // level of detail on (docs/level-of-detail.md)
    double lod_bias = 0;
};

std::string caseName(const Case& c);

// Readable test parameters in gtest's output, instead of a byte dump.
void PrintTo(const Case& c, std::ostream* os) { *os << caseName(c); }

std::string caseName(const Case& c) {
    const char* views[] = {"outside", "grazing", "inside", "far"};
    return fmt::format("{}_{}_{}_{}{}{}{}{}{}", c.specimen, views[int(c.view)],
                       c.classification == Classification::Post ? "post" : "pre", c.shading ? "shaded" : "flat",
                       c.mode == RenderMode::Composite ? "" : std::string("_") + renderModeName(c.mode),
                       c.clipped ? "_clipped" : "", c.sampling == Sampling::Adaptive ? "_adaptive" : "",
                       c.lod ? (c.lod_bias != 0 ? fmt::format("_lod{:g}", c.lod_bias) : std::string("_lod")) : "",
                       c.kernel == RayKernel::Packet ? "_packet" : "");
}

// An eye from which every sample of the setup's frame lies on one level L ≥ 1 of its pyramid:
// the box's nearest point 1.2 × L's start away (tz_lod_starts: t_L = lod_scale · 2^L / θ), its
// farthest corner before L + 1's; L the finest level for which the box fits between the two.
// Looks at the box's centre from in front of its z = 0 face; 0 levels where none fits.
struct OneLevelView {
    Vec3 eye;
    int level = 0;
};
OneLevelView eyeOnOneLevel(const RenderSetup& setup, const Volume& volume) {
    const auto e = volume.extentUm();
    const double theta = tz_pixel_angle(&setup.camera), diagonal = std::hypot(e[0], e[1], e[2]);
    for (int level = 1; level + 1 < setup.params.lod_levels; ++level) {
        const double start = setup.params.lod_scale_um * double(1 << level) / theta;
        if (1.2 * start + diagonal < 1.9 * start) return {Vec3{0.6 * e[0], 0.45 * e[1], -1.2 * start}, level};
    }
    return {};
}

RenderSetup setupFor(const Specimen& s, const Case& c) {
    Scene scene = s.scene;
    scene.render.width = 61;  // not multiples of any work-group size
    scene.render.height = 47;
    scene.render.classification = c.classification;
    scene.lighting.shading = c.shading;
    scene.render.sampling = c.sampling;
    scene.render.mode = c.mode;
    scene.render.lod = c.lod;
    scene.render.lod_bias = c.lod_bias;
    const auto e = s.volume.extentUm();
    if (c.clipped) {
        // A crop box inside the volume, a plane through its middle at a slant, and one that
        // removes a corner: every way a ray's interval can be narrowed.
        scene.render.crop = std::array<double, 6>{0.1 * e[0], 0.05 * e[1], 0.1 * e[2], 0.95 * e[0], 0.9 * e[1], 0.85 * e[2]};
        scene.render.clip_planes = {{Vec3{0.5 * e[0], 0.5 * e[1], 0.5 * e[2]}, Vec3{1, 0.3, -0.2}},
                                    {Vec3{0.9 * e[0], 0.9 * e[1], 0.5 * e[2]}, Vec3{-1, -1, 0}}};
    }
    if (c.view == View::Grazing) {
        // Eye level with the top face, looking across it: rays graze the box.
        scene.camera.eye = Vec3{-0.5 * e[0], 0.5 * e[1], 0.98 * e[2]};
        scene.camera.look_at = Vec3{e[0], 0.5 * e[1], 0.98 * e[2]};
        scene.camera.up = Vec3{0, 0, -1};
        scene.camera.fov_deg = 40;
    } else if (c.view == View::Inside) {
        scene.camera.eye = Vec3{0.45 * e[0], 0.4 * e[1], 0.5 * e[2]};
        scene.camera.look_at = Vec3{0.9 * e[0], 0.8 * e[1], 0.6 * e[2]};
        scene.camera.fov_deg = 75;
    } else if (c.view == View::Far) {
        scene.camera.fov_deg = 8;
        scene.camera.look_at = Vec3{0.5 * e[0], 0.5 * e[1], 0.5 * e[2]};
        scene.camera.eye = eyeOnOneLevel(resolveScene(scene, s.volume), s.volume).eye;
    }
    return resolveScene(scene, s.volume);
}

void expectConforms(const RenderResult& reference, const RenderResult& result, const std::string& name) {
    ASSERT_EQ(reference.channels.size(), result.channels.size());
    for (std::size_t l = 0; l < reference.channels.size(); ++l) {
        const auto c = test::compareImages(reference.channels[l], result.channels[l], fmt::format("{}_c{}", name, l));
        EXPECT_TRUE(c.passed) << c.report;
    }
    const auto c = test::compareImages(reference.combined, result.combined, name + "_combined");
    EXPECT_TRUE(c.passed) << c.report;
}

class Conformance : public testing::TestWithParam<Case> {};

TEST_P(Conformance, OpenClMatchesTheReference) {
    REQUIRE_OPENCL();
    const Case& c = GetParam();
    const Specimen* s = specimen(c.specimen);
    if (!s) GTEST_SKIP() << "real stacks not found in " << TINVIZ_SHARED_DATA_DIR;
    const RenderSetup setup = setupFor(*s, c);
    const RenderResult reference = renderReference(s->volume, setup);
    double energy = 0;
    for (float v : reference.combined.rgb) energy += v;
    ASSERT_GT(energy, 1.0) << "the reference rendered nothing: the scene tests nothing";
    if (c.lod) {
        // The case must reach coarser levels, or it tests level 0 only.
        ASSERT_GT(setup.params.lod_levels, 1);
        RenderSetup off = setup;
        off.params.lod_levels = 1;
        const RenderResult finest = renderReference(s->volume, off);
        double difference = 0;
        for (std::size_t i = 0; i < finest.combined.rgb.size(); ++i)
            difference = std::max(difference, double(std::abs(finest.combined.rgb[i] - reference.combined.rgb[i])));
        ASSERT_GT(difference, 1e-3) << "level of detail changed nothing: no ray reached a coarser level";
    }

    OpenClRenderer& renderer = rendererFor(c.specimen, s->volume, c.kernel);
    ASSERT_EQ(renderer.kernel(), c.kernel);
    constexpr unsigned kAll = TZ_SKIP_EMPTY_SPACE | TZ_HOMOGENEOUS_CELLS | TZ_EARLY_TERMINATION;
    renderer.setAccelerations(kAll);
    const RenderResult accelerated = renderer.render(setup);
    expectConforms(reference, accelerated, caseName(c));
    if (c.view == View::Far) {  // the case is there for frames on one coarser level
        const FrameTimes& frame = renderer.lastFrame();
        ASSERT_GT(eyeOnOneLevel(setup, s->volume).level, 0) << "no level fits the box";
        EXPECT_GT(frame.first_level, 0);
        EXPECT_EQ(frame.first_level, frame.levels_reached - 1) << "the samples lie on more than one level";
    }
    // Adaptive sampling: the same refinement (host/sampling) on both casts' results.
    if (c.sampling == Sampling::Adaptive) {
        EXPECT_LT(accelerated.rays_cast, reference.rays_cast + reference.rays_cast / 20)
            << "the two casters refined differently";
        EXPECT_GT(accelerated.rays_cast, reference.rays_cast - reference.rays_cast / 20)
            << "the two casters refined differently";
        return;
    }
    // Each acceleration alone switched off must not change the image either.
    for (unsigned off : {TZ_SKIP_EMPTY_SPACE, TZ_HOMOGENEOUS_CELLS, TZ_EARLY_TERMINATION}) {
        renderer.setAccelerations(kAll & ~off);
        const RenderResult without = renderer.render(setup);
        expectConforms(accelerated, without, fmt::format("{}_without{}", caseName(c), off));
    }
}

std::vector<Case> matrix() {
    std::vector<Case> cases;
    for (const char* s : {"phantom", "mesc", "coloc", "blobs1", "blobs5"})
        for (View v : {View::Outside, View::Grazing, View::Inside})
            for (Classification k : {Classification::Post, Classification::Pre})
                for (bool shading : {true, false})
                    for (Sampling m : {Sampling::Exact, Sampling::Adaptive})
                        for (RayKernel kernel : {RayKernel::PerRay, RayKernel::Packet})
                            cases.push_back({s, v, k, shading, m, kernel});
    // The other render modes (post-classified: MIP and iso have no pre-classified meaning),
    // and every mode clipped; adaptive sampling once per mode, on its material test.
    for (const char* s : {"phantom", "mesc", "coloc", "blobs1", "blobs5"})
        for (RayKernel kernel : {RayKernel::PerRay, RayKernel::Packet}) {
            for (RenderMode mode : {RenderMode::Mip, RenderMode::Additive, RenderMode::Iso}) {
                for (View v : {View::Outside, View::Grazing, View::Inside})
                    cases.push_back({s, v, Classification::Post, true, Sampling::Exact, kernel, mode});
                cases.push_back({s, View::Outside, Classification::Post, true, Sampling::Adaptive, kernel, mode});
            }
            for (RenderMode mode : {RenderMode::Composite, RenderMode::Mip, RenderMode::Additive, RenderMode::Iso})
                for (View v : {View::Outside, View::Inside})
                    cases.push_back({s, v, Classification::Post, true, Sampling::Exact, kernel, mode, true});
        }
    // Level of detail on: every view, both classifications, every mode (MIP over the maximum
    // pyramid), clipped, adaptive. At 61×47 pixels the footprint reaches two voxels only far
    // from these small volumes: a bias of 2 starts the levels 4× nearer, so every case reaches
    // the coarser levels (the test asserts that it does); bias 0 once where it already does.
    for (const char* s : {"phantom", "mesc", "coloc", "blobs1", "blobs5"})
        for (RayKernel kernel : {RayKernel::PerRay, RayKernel::Packet}) {
            const auto lod = [&](View v, Classification k, bool shading, Sampling m, RenderMode mode, bool clipped,
                                 double bias = 2) {
                cases.push_back({s, v, k, shading, m, kernel, mode, clipped, true, bias});
            };
            const Classification post = Classification::Post;
            for (View v : {View::Outside, View::Grazing, View::Inside})
                lod(v, post, true, Sampling::Exact, RenderMode::Composite, false);
            lod(View::Outside, Classification::Pre, false, Sampling::Exact, RenderMode::Composite, false);
            // MIP inside: the maximum is met near the eye; the largest bias moves the coarser
            // levels in front of it. Iso inside meets its surface at level 0 even then: grazing.
            for (RenderMode mode : {RenderMode::Mip, RenderMode::Additive, RenderMode::Iso})
                for (View v : {View::Outside, mode == RenderMode::Iso ? View::Grazing : View::Inside})
                    lod(v, post, true, Sampling::Exact, mode, false,
                        v == View::Inside && mode == RenderMode::Mip ? kMaxLodBias : 2);
            lod(View::Outside, post, true, Sampling::Exact, RenderMode::Composite, true);
            lod(View::Outside, post, true, Sampling::Adaptive, RenderMode::Composite, false);
            // From far away every sample lies on one coarser level: every mode, clipped,
            // pre-classified, adaptive (bias 0: the levels where they start by default).
            for (RenderMode mode : {RenderMode::Composite, RenderMode::Mip, RenderMode::Additive, RenderMode::Iso})
                lod(View::Far, post, true, Sampling::Exact, mode, false, 0);
            lod(View::Far, post, true, Sampling::Exact, RenderMode::Composite, true, 0);
            lod(View::Far, Classification::Pre, false, Sampling::Exact, RenderMode::Composite, false, 0);
            lod(View::Far, post, true, Sampling::Adaptive, RenderMode::Composite, false, 0);
            // The bias the others use: 0 where it reaches the coarser levels here, else 3 (coloc's
            // sparse puncta, averaged at bias 3, fall below its transfer function: 1).
            const std::string name = s;
            lod(View::Outside, post, true, Sampling::Exact, RenderMode::Composite, false,
                name.starts_with("blobs") ? 3 : name == "coloc" ? 1 : 0);
        }
    return cases;
}

INSTANTIATE_TEST_SUITE_P(Matrix, Conformance, testing::ValuesIn(matrix()),
                         [](const testing::TestParamInfo<Case>& param) { return caseName(param.param); });

// ---- Adaptive sampling against exact sampling (host/sampling/adaptive_sampling.h) ----

// Issue 9's bound: >= 99 % of the pixels within 2/255 of exact, none beyond 16/255, in every
// channel image and in the combined image. TINVIZ_ADAPTIVE_TOLERANCE overrides the default
// (the measurement behind it in docs/decisions.md).
void expectWithinTheAdaptiveBound(const Volume& volume, RenderSetup setup, const std::string& name, OpenClRenderer& r) {
    if (const char* t = std::getenv("TINVIZ_ADAPTIVE_TOLERANCE"); t && *t) setup.adaptive_tolerance = std::stof(t);
    setup.sampling = Sampling::Exact;
    r.setAccelerations(TZ_SKIP_EMPTY_SPACE | TZ_HOMOGENEOUS_CELLS | TZ_EARLY_TERMINATION);
    const RenderResult exact = r.render(setup);
    setup.sampling = Sampling::Adaptive;
    const RenderResult adaptive = r.render(setup);
    (void)volume;
    const double pixels = double(setup.camera.width) * setup.camera.height;
    std::string line = fmt::format("{:<34} rays/px {:.3f}", name, double(adaptive.rays_cast) / pixels);
    for (std::size_t l = 0; l <= exact.channels.size(); ++l) {
        const bool combined = l == exact.channels.size();
        const PixelDifference e = combined ? pixelDifference(exact.combined, adaptive.combined)
                                           : pixelDifference(exact.channels[l], adaptive.channels[l]);
        line += fmt::format(" | {}: {:.4f} {:.4f} {:.4f} max {:.1f}", combined ? "comb" : fmt::format("c{}", l),
                            e.within1, e.within2, e.within8, e.worst);
        EXPECT_GE(e.within2, 0.99) << name << (combined ? " combined" : fmt::format(" channel {}", l));
        EXPECT_LE(e.worst, 16.0) << name << (combined ? " combined" : fmt::format(" channel {}", l));
    }
    // Shares of pixels within 1/255, 2/255 and 8/255, and the worst error in 1/255.
    fmt::print("{}\n", line);
}

TEST(AdaptiveSampling, ErrorAgainstExactIsWithinTheBoundOnTheMatrixScenes) {
    REQUIRE_OPENCL();
    for (const char* name : {"phantom", "mesc", "coloc", "blobs1", "blobs5"}) {
        const Specimen* s = specimen(name);
        if (!s) {
            fmt::print("{}: skipped, real stacks not found in {}\n", name, TINVIZ_SHARED_DATA_DIR);
            continue;
        }
        for (View v : {View::Outside, View::Grazing, View::Inside})
            for (Classification k : {Classification::Post, Classification::Pre})
                for (bool shading : {true, false}) {
                    const Case c{name, v, k, shading};
                    expectWithinTheAdaptiveBound(s->volume, setupFor(*s, c), caseName(c), rendererFor(name, s->volume));
                }
    }
}

TEST(AdaptiveSampling, ErrorAgainstExactIsWithinTheBoundOnTheRealStacksAt512) {
    REQUIRE_OPENCL();
    for (const char* name : {"phantom", "mesc", "coloc"}) {
        const Specimen* s = specimen(name);
        if (!s) GTEST_SKIP() << "real stacks not found in " << TINVIZ_SHARED_DATA_DIR;
        // The default view and an oblique one, at full size.
        for (int view = 0; view < 2; ++view) {
            Scene scene = s->scene;
            const auto e = s->volume.extentUm();
            if (view > 0) {
                const double a = view == 1 ? 0.7 : 2.3;
                scene.camera.look_at = Vec3{0.5 * e[0], 0.5 * e[1], 0.5 * e[2]};
                const double r = 1.6 * std::max({e[0], e[1], e[2]});
                scene.camera.eye = Vec3{0.5 * e[0] + r * std::sin(a), 0.5 * e[1] + 0.5 * r, 0.5 * e[2] + r * std::cos(a)};
            }
            expectWithinTheAdaptiveBound(s->volume, resolveScene(scene, s->volume), fmt::format("{}_512_view{}", name, view),
                                         rendererFor(name, s->volume));
        }
    }
}

// Uniform noise in every voxel: no two neighbouring rays agree.
Volume noise(int channels) {
    Volume v;
    v.size = {23, 19, 11};
    v.spacing_um = {0.4, 0.4, 0.8};
    v.sample_type = SampleType::UInt8;
    std::uint32_t state = 12345;
    for (int c = 0; c < channels; ++c) {
        Channel ch;
        ch.name = fmt::format("noise{}", c);
        ch.voxels.resize(v.voxelCount());
        for (auto& x : ch.voxels) {
            state = state * 1664525u + 1013904223u;
            x = std::uint16_t(state >> 24);
        }
        v.channels.push_back(std::move(ch));
    }
    return v;
}

TEST(AdaptiveSampling, WhereEverythingIsRefinedItEqualsExact) {
    const Volume v = noise(2);
    Scene scene = rampScene(2, {0, 255}, 0.3, 37, 29);
    const auto e = v.extentUm();
    scene.camera.eye = Vec3{0.5 * e[0], 0.5 * e[1], 0.3 * e[2]};  // inside: every ray meets noise
    scene.camera.look_at = Vec3{0.5 * e[0], 0.5 * e[1], e[2]};
    scene.camera.fov_deg = 60;
    scene.render.adaptive_tolerance = 0;
    RenderSetup setup = resolveScene(scene, v);
    const RenderResult exact = renderReference(v, setup);
    setup.sampling = Sampling::Adaptive;
    const RenderResult adaptive = renderReference(v, setup);
    EXPECT_EQ(adaptive.rays_cast, 37 * 29) << "tolerance 0 on noise must refine every block";
    for (int l = 0; l < 2; ++l) EXPECT_EQ(adaptive.channels[l].rgb, exact.channels[l].rgb) << "channel " << l;
    EXPECT_EQ(adaptive.combined.rgb, exact.combined.rgb);

    REQUIRE_OPENCL();
    OpenClOptions o;
    o.device = testDevice();
    OpenClRenderer r(v, o);
    const RenderResult kernel_adaptive = r.render(setup);
    EXPECT_EQ(kernel_adaptive.rays_cast, 37 * 29);
    expectConforms(adaptive, kernel_adaptive, "noise_adaptive");
    setup.sampling = Sampling::Exact;
    const RenderResult kernel_exact = r.render(setup);
    // The same kernel casting the same rays, listed or as a 2-D range: the same bits.
    for (int l = 0; l < 2; ++l) EXPECT_EQ(kernel_adaptive.channels[l].rgb, kernel_exact.channels[l].rgb) << l;
    EXPECT_EQ(kernel_adaptive.combined.rgb, kernel_exact.combined.rgb);
}

TEST(AdaptiveSampling, AnEmptySceneCastsOnlyTheCoarseGrid) {
    const Specimen* s = specimen("phantom");
    Scene scene = s->scene;
    scene.render.width = 61;
    scene.render.height = 47;
    for (auto& ch : scene.channels) ch.visible = false;
    scene.render.background = {0.1f, 0.2f, 0.3f};
    scene.render.sampling = Sampling::Adaptive;
    const RenderSetup setup = resolveScene(scene, s->volume);
    // x: 0, 4, ..., 60 (16 columns); y: 0, 4, ..., 44 and the last row 46 (13 rows).
    EXPECT_EQ(adaptiveCoarseRayCount(61, 47), 16 * 13);
    const RenderResult reference = renderReference(s->volume, setup);
    EXPECT_EQ(reference.rays_cast, 16 * 13);
    const auto expectBackground = [](const RenderResult& result) {
        for (std::size_t i = 0; i < result.combined.rgb.size(); i += 3) {
            ASSERT_EQ(result.combined.rgb[i], 0.1f) << "pixel " << i / 3;
            ASSERT_EQ(result.combined.rgb[i + 1], 0.2f) << "pixel " << i / 3;
            ASSERT_EQ(result.combined.rgb[i + 2], 0.3f) << "pixel " << i / 3;
        }
    };
    expectBackground(reference);
    REQUIRE_OPENCL();
    const RenderResult kernel = rendererFor("phantom", s->volume).render(setup);
    EXPECT_EQ(kernel.rays_cast, 16 * 13);
    expectBackground(kernel);
}

// The material footprint (materialFootprint): the union of the occupied 8×8×8 groups' screen
// rectangles, each one pixel wider; a group off the frame adds nothing, one that reaches past
// its edge is cut there.
TEST(AdaptiveSampling, TheMaterialFootprintIsTheUnionOfTheOccupiedGroupsRectangles) {
    const std::array<int, 3> cells{64, 64, 16};
    const float spacing[3] = {1.0f, 1.0f, 1.0f};
    const auto footprint = [&](std::initializer_list<std::array<int, 3>> occupied, double eye_z) {
        std::vector<std::uint8_t> masks(static_cast<std::size_t>(cells[0] * cells[1] * cells[2]), 0);
        for (const auto& c : occupied) masks[(std::size_t(c[2]) * cells[1] + c[1]) * cells[0] + c[0]] = 1;
        const Camera view = Camera::lookAt({32, 32, eye_z}, {32, 32, 8}, {0, -1, 0}, 30, "test");
        const TzCamera camera = viewingPyramid(view, 61, 47);
        return materialFootprint(masks, cells, spacing, camera);
    };
    const auto count = [](const std::vector<std::uint8_t>& m) { return std::count(m.begin(), m.end(), 1); };
    const auto a = footprint({{10, 20, 4}}, -100), b = footprint({{40, 30, 12}}, -100);
    const auto edge = footprint({{40, 60, 4}}, -100);  // its group reaches past the frame's bottom
    ASSERT_GT(count(a), 0);
    ASSERT_GT(count(b), 0);
    ASSERT_GT(count(edge), 0);
    EXPECT_LT(count(a), 61 * 47 / 4);
    const auto both = footprint({{10, 20, 4}, {40, 30, 12}, {40, 60, 4}}, -100);
    for (std::size_t i = 0; i < both.size(); ++i)
        ASSERT_EQ(both[i], a[i] | b[i] | edge[i]) << "pixel " << i % 61 << "," << i / 61;
    // The edge group's rectangle reaches the last row: the cut rectangle, not nothing.
    EXPECT_TRUE(std::any_of(edge.end() - 61, edge.end(), [](std::uint8_t v) { return v == 1; }));
    // Closer, groups project wholly below the frame, and wholly right of it.
    EXPECT_EQ(count(footprint({{40, 62, 4}}, -20)), 0);
    EXPECT_EQ(count(footprint({{60, 32, 4}}, -20)), 0);
    // The rectangle is one: its rows are intervals, and its extent a rectangle's.
    int x0 = 61, x1 = -1, y0 = 47, y1 = -1;
    for (int y = 0; y < 47; ++y)
        for (int x = 0; x < 61; ++x)
            if (a[std::size_t(y) * 61 + x]) {
                x0 = std::min(x0, x), x1 = std::max(x1, x);
                y0 = std::min(y0, y), y1 = std::max(y1, y);
            }
    EXPECT_EQ(count(a), (x1 - x0 + 1) * (y1 - y0 + 1));
}

// ---- The bound on any refinement (perfectRefinement, renderListed; the bench's adaptive_bound) ----

// A synthetic exact frame: one channel image and the combined image, both `value(x, y)`.
RenderResult syntheticFrame(int w, int h, const std::function<float(int, int)>& value) {
    RenderResult r;
    r.channels.assign(1, Image(w, h));
    r.combined = Image(w, h);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
            for (int c = 0; c < 3; ++c) r.channels[0].pixel(x, y)[c] = r.combined.pixel(x, y)[c] = value(x, y);
    return r;
}

// A caster that "casts" a pixel by reading it from `exact`.
CastPixels castFrom(const RenderResult& exact) {
    return [&exact](PixelBatch& batch) {
        const std::size_t n = batch.size();
        for (std::size_t i = 0; i < n; ++i) {
            const int x = PixelBatch::x(batch.pixels[i]), y = PixelBatch::y(batch.pixels[i]);
            for (std::size_t l = 0; l < exact.channels.size(); ++l)
                std::copy_n(exact.channels[l].pixel(x, y), 3, &batch.channel_rgb[(l * n + i) * 3]);
            std::copy_n(exact.combined.pixel(x, y), 3, &batch.combined[i * 3]);
            batch.opacity[i] = 1;
        }
    };
}

TEST(AdaptiveBound, ASmoothFrameNeedsOnlyTheCoarseGrid) {
    // Bilinear in x and y: the corners' interpolation reproduces it to float rounding.
    const RenderResult exact =
        syntheticFrame(37, 29, [](int x, int y) { return 0.1f + 0.01f * float(x) + 0.02f * float(y); });
    const auto pixels = perfectRefinement(exact);
    EXPECT_EQ(std::int64_t(pixels.size()), adaptiveCoarseRayCount(37, 29));
    const RenderResult listed = renderListed(37, 29, 1, pixels, castFrom(exact));
    EXPECT_EQ(listed.rays_cast, adaptiveCoarseRayCount(37, 29));
    EXPECT_LT(pixelDifference(exact.combined, listed.combined).worst, 0.01);
}

TEST(AdaptiveBound, APunctumBetweenTheCornersHasItsBlockCast) {
    // One bright pixel inside the block with corners (4, 4) and (8, 8): 255/255 off if
    // interpolated, beyond the bound's worst, so its 21 pixels besides the corners are cast.
    const RenderResult exact = syntheticFrame(37, 29, [](int x, int y) { return x == 6 && y == 5 ? 1.0f : 0.0f; });
    const auto pixels = perfectRefinement(exact);
    EXPECT_EQ(std::int64_t(pixels.size()), adaptiveCoarseRayCount(37, 29) + 21);
    EXPECT_NE(std::find(pixels.begin(), pixels.end(), PixelBatch::pack(6, 5)), pixels.end());
    const RenderResult listed = renderListed(37, 29, 1, pixels, castFrom(exact));
    EXPECT_EQ(listed.combined.rgb, exact.combined.rgb) << "the punctum's block cast, the rest exactly 0";
}

TEST(AdaptiveBound, PixelsBetweenTwoAndSixteenOffAreInterpolatedUpToOnePercent) {
    // 37 × 29 pixels: 9 × 7 blocks; the 1 % the bound lets lie beyond 2/255 is 10.73 pixels.
    // Thirty blocks of one checkerboard colour (they share corners only) each hold one pixel
    // 10/255 off at its centre: ten of them are interpolated, twenty cast.
    std::set<std::pair<int, int>> offsets;
    for (int by = 0; by < 7; ++by)
        for (int bx = 0; bx < 9; ++bx)
            if ((bx + by) % 2 == 0 && offsets.size() < 30) offsets.insert({4 * bx + 2, 4 * by + 2});
    ASSERT_EQ(offsets.size(), 30u);
    const RenderResult exact =
        syntheticFrame(37, 29, [&](int x, int y) { return offsets.count({x, y}) ? 10.0f / 255 : 0.0f; });
    const auto pixels = perfectRefinement(exact);
    EXPECT_EQ(std::int64_t(pixels.size()), adaptiveCoarseRayCount(37, 29) + 20 * 21);
    const RenderResult listed = renderListed(37, 29, 1, pixels, castFrom(exact));
    const PixelDifference d = pixelDifference(exact.combined, listed.combined);
    EXPECT_NEAR(d.within2 * 37 * 29, 37 * 29 - 10, 1e-6) << "ten pixels 10/255 off";
    EXPECT_NEAR(d.worst, 10.0, 1e-4);
    EXPECT_GE(d.within2, 0.99);
}

TEST(AdaptiveBound, AListWithoutTheCoarseGridIsRefused) {
    const RenderResult exact = syntheticFrame(9, 9, [](int, int) { return 0.5f; });
    std::vector<std::uint32_t> pixels = perfectRefinement(exact);
    pixels.erase(std::find(pixels.begin(), pixels.end(), PixelBatch::pack(4, 4)));
    try {
        renderListed(9, 9, 1, pixels, castFrom(exact));
        FAIL() << "a list without the coarse grid's pixel (4, 4) was rendered";
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "renderListed: the list lacks the coarse grid's pixel (4, 4)");
    }
}

// On the real stacks at 512², through the OpenCL renderer: the bound's frames meet issue 9's
// bound against exact, cast at most what Levoy's refinement casts, and their cast pixels are
// the exact frame's bit for bit.
TEST(AdaptiveBound, OnTheRealStacksItMeetsTheBoundAndCastsNoMoreThanTheRefinement) {
    REQUIRE_OPENCL();
    for (const char* name : {"phantom", "mesc", "coloc"}) {
        const Specimen* s = specimen(name);
        if (!s) GTEST_SKIP() << "real stacks not found in " << TINVIZ_SHARED_DATA_DIR;
        OpenClRenderer& r = rendererFor(name, s->volume, RayKernel::Packet);
        RenderSetup setup = resolveScene(s->scene, s->volume);
        const RenderResult exact = r.render(setup);
        setup.sampling = Sampling::Adaptive;
        const RenderResult adaptive = r.render(setup);
        const auto pixels = perfectRefinement(exact);
        setup.adaptive_pixels = std::make_shared<const std::vector<std::uint32_t>>(pixels);
        const RenderResult bound = r.render(setup);
        EXPECT_EQ(bound.rays_cast, std::int64_t(pixels.size())) << name;
        EXPECT_LE(bound.rays_cast, adaptive.rays_cast) << name;
        for (std::size_t l = 0; l <= exact.channels.size(); ++l) {
            const Image& e = l < exact.channels.size() ? exact.channels[l] : exact.combined;
            const Image& b = l < exact.channels.size() ? bound.channels[l] : bound.combined;
            const PixelDifference d = pixelDifference(e, b);
            EXPECT_GE(d.within2, 0.99) << name << " image " << l;
            EXPECT_LE(d.worst, 16.0) << name << " image " << l;
            for (std::uint32_t p : pixels) {
                const int x = PixelBatch::x(p), y = PixelBatch::y(p);
                for (int c = 0; c < 3; ++c)
                    ASSERT_EQ(b.pixel(x, y)[c], e.pixel(x, y)[c]) << name << " image " << l << " pixel " << x << "," << y;
            }
        }
        fmt::print("{}: rays/px exact-knowing bound {:.3f}, refinement {:.3f}\n", name,
                   double(bound.rays_cast) / (512.0 * 512.0), double(adaptive.rays_cast) / (512.0 * 512.0));
        // The reference renders the same list to the same frame (within the conformance tolerance).
        if (std::string(name) == "coloc") {
            RenderSetup small = setup;
            small.camera = viewingPyramid(setup.view, 64, 48);
            RenderSetup small_exact = small;
            small_exact.sampling = Sampling::Exact;
            small.adaptive_pixels = std::make_shared<const std::vector<std::uint32_t>>(
                perfectRefinement(renderReference(s->volume, small_exact)));
            expectConforms(renderReference(s->volume, small), r.render(small), "coloc_adaptive_bound");
        }
    }
}

// Level of detail off is the volume alone, bit for bit, also once the pyramid is on the device.
TEST(OpenClRenderer, LevelOfDetailOffIgnoresTheUploadedPyramid) {
    REQUIRE_OPENCL();
    const Specimen* s = specimen("phantom");
    Case c{"phantom", View::Outside, Classification::Post, true};
    const RenderSetup off = setupFor(*s, c);
    c.lod = true;
    const RenderSetup on = setupFor(*s, c);
    ASSERT_GT(on.params.lod_levels, 1);
    for (RayKernel kernel : {RayKernel::PerRay, RayKernel::Packet}) {
        OpenClOptions o;
        o.device = testDevice();
        o.kernel = kernel;
        OpenClRenderer renderer(s->volume, o);
        const RenderResult before = renderer.render(off);
        const RenderResult coarse = renderer.render(on);
        const RenderResult after = renderer.render(off);
        EXPECT_NE(before.combined.rgb, coarse.combined.rgb) << rayKernelName(kernel);
        EXPECT_EQ(before.combined.rgb, after.combined.rgb) << rayKernelName(kernel);
        for (std::size_t l = 0; l < before.channels.size(); ++l)
            EXPECT_EQ(before.channels[l].rgb, after.channels[l].rgb) << rayKernelName(kernel) << " channel " << l;
    }
}

// A level-of-detail frame whose rays all stay on level 0 (lodLevelsReached) is the frame with
// level of detail off, bit for bit, also where the packet kernel's single-level variant casts
// it and only level 0 is classified; one whose rays reach coarser levels is not.
TEST(OpenClRenderer, LevelOfDetailFramesThatStayOnLevelZeroAreTheFramesWithoutIt) {
    REQUIRE_OPENCL();
    const Specimen* s = specimen("phantom");
    const auto e = s->volume.extentUm();
    for (RayKernel kernel : {RayKernel::PerRay, RayKernel::Packet}) {
        OpenClOptions o;
        o.device = testDevice();
        o.kernel = kernel;
        OpenClRenderer renderer(s->volume, o);
        struct Viewpoint {
            const char* name;
            Vec3 eye;
            int width;
            bool stays_on_level_0;
        };
        for (const Viewpoint& view : {Viewpoint{"inside", Vec3{0.45 * e[0], 0.4 * e[1], 0.5 * e[2]}, 320, true},
                                 Viewpoint{"outside", Vec3{0.5 * e[0], 0.5 * e[1], -2.5 * e[0]}, 61, false}}) {
            const std::string what = fmt::format("{} kernel, {}", rayKernelName(kernel), view.name);
            Scene scene = s->scene;
            scene.render.width = view.width;
            scene.render.height = view.width * 3 / 4;
            scene.camera.eye = view.eye;
            scene.camera.look_at = Vec3{0.6 * e[0], 0.55 * e[1], 0.5 * e[2]};
            scene.camera.fov_deg = 50;
            const RenderSetup off = resolveScene(scene, s->volume);
            scene.render.lod = true;
            const RenderSetup on = resolveScene(scene, s->volume);
            ASSERT_GT(on.params.lod_levels, 1) << what;
            const RenderResult without = renderer.render(off);
            const RenderResult with = renderer.render(on);
            EXPECT_EQ(renderer.lastFrame().levels_reached == 1, view.stays_on_level_0) << what;
            if (view.stays_on_level_0) {
                EXPECT_EQ(with.combined.rgb, without.combined.rgb) << what;
                for (std::size_t l = 0; l < with.channels.size(); ++l)
                    EXPECT_EQ(with.channels[l].rgb, without.channels[l].rgb) << what << " channel " << l;
            } else {
                EXPECT_NE(with.combined.rgb, without.combined.rgb) << what << ": no ray reached a coarser level";
            }
            double energy = 0;
            for (float x : without.combined.rgb) energy += x;
            EXPECT_GT(energy, 1.0) << what << ": an empty frame proves nothing";
        }
    }
}

void expectSameFrame(const RenderResult& a, const RenderResult& b, const std::string& what) {
    ASSERT_EQ(a.channels.size(), b.channels.size()) << what;
    for (std::size_t l = 0; l < a.channels.size(); ++l) EXPECT_EQ(a.channels[l].rgb, b.channels[l].rgb) << what << " channel " << l;
    EXPECT_EQ(a.combined.rgb, b.combined.rgb) << what;
}

// A specimen at 96×72 with level of detail on, looking at its centre through a narrow field of
// view: the scene, the eye from which every sample lies on one coarser level L
// (eyeOnOneLevel), and a nearer eye from which level L starts mid-box.
struct FarLodView {
    Scene scene;
    OneLevelView far;
    Vec3 nearer;
};
FarLodView farLodView(const Specimen& s) {
    const auto e = s.volume.extentUm();
    FarLodView v;
    v.scene = s.scene;
    v.scene.render.width = 96;
    v.scene.render.height = 72;
    v.scene.render.lod = true;
    v.scene.camera.fov_deg = 8;
    v.scene.camera.look_at = Vec3{0.5 * e[0], 0.5 * e[1], 0.5 * e[2]};
    v.far = eyeOnOneLevel(resolveScene(v.scene, s.volume), s.volume);
    const double start = -v.far.eye[2] / 1.2;  // level L's start
    v.nearer = Vec3{0.6 * e[0], 0.45 * e[1], -(start - 0.5 * e[2])};
    return v;
}

// A level-of-detail frame whose samples all lie on one coarser level (lodFirstLevel ==
// lodLevelsReached − 1) is cast by the packet kernel's single-level variant from that level's
// grid: the multi-level variant's frame bit for bit, in every mode, clipped, jittered, with
// and without the accelerations. A view whose samples span two levels keeps the multi-level
// variant.
TEST(OpenClRenderer, LevelOfDetailFramesOnOneCoarserLevelAreTheMultiLevelKernelsFrames) {
    REQUIRE_OPENCL();
    const Specimen* s = specimen("phantom");
    const auto e = s->volume.extentUm();
    OpenClOptions o;
    o.device = testDevice();
    o.kernel = RayKernel::Packet;
    OpenClRenderer one_level(s->volume, o);
    o.single_level_frames = false;
    OpenClRenderer multi_level(s->volume, o);
    const FarLodView views = farLodView(*s);
    const Scene& scene = views.scene;
    const OneLevelView& far = views.far;
    ASSERT_GT(far.level, 0) << "no level of the phantom fits between two levels' starts";
    struct Variant {
        const char* name;
        RenderMode mode;
        bool clipped, jitter;
        unsigned accelerations;
    };
    constexpr unsigned kAll = TZ_SKIP_EMPTY_SPACE | TZ_HOMOGENEOUS_CELLS | TZ_EARLY_TERMINATION;
    for (const Variant& v : {Variant{"composite", RenderMode::Composite, false, false, kAll},
                             Variant{"composite, jittered", RenderMode::Composite, false, true, kAll},
                             Variant{"composite, no accelerations", RenderMode::Composite, false, true, 0u},
                             Variant{"MIP", RenderMode::Mip, false, true, kAll},
                             Variant{"additive", RenderMode::Additive, false, false, kAll},
                             Variant{"iso", RenderMode::Iso, false, true, kAll},
                             Variant{"composite, clipped", RenderMode::Composite, true, true, kAll}}) {
        Scene view = scene;
        view.camera.eye = far.eye;
        view.render.mode = v.mode;
        view.render.jitter = v.jitter;
        if (v.clipped) {
            view.render.crop = std::array<double, 6>{0.1 * e[0], 0.05 * e[1], 0.2 * e[2], 0.95 * e[0], 0.9 * e[1], 0.85 * e[2]};
            view.render.clip_planes = {{Vec3{0.5 * e[0], 0.5 * e[1], 0.5 * e[2]}, Vec3{1, 0.3, -0.2}}};
        }
        const RenderSetup setup = resolveScene(view, s->volume);
        one_level.setAccelerations(v.accelerations);
        multi_level.setAccelerations(v.accelerations);
        const RenderResult single = one_level.render(setup);
        const FrameTimes frame = one_level.lastFrame();
        const RenderResult multi = multi_level.render(setup);
        EXPECT_EQ(frame.first_level, far.level) << v.name;
        EXPECT_EQ(frame.levels_reached, far.level + 1) << v.name;
        EXPECT_EQ(single.combined.rgb, multi.combined.rgb) << v.name;
        for (std::size_t l = 0; l < single.channels.size(); ++l)
            EXPECT_EQ(single.channels[l].rgb, multi.channels[l].rgb) << v.name << " channel " << l;
        double energy = 0;
        for (float x : single.combined.rgb) energy += x;
        EXPECT_GT(energy, 1.0) << v.name << ": an empty frame proves nothing";
    }
    // Nearer, the box spans two levels' starts: the multi-level variant casts it.
    Scene nearer = scene;
    nearer.camera.eye = views.nearer;
    one_level.setAccelerations(kAll);
    one_level.render(resolveScene(nearer, s->volume));
    EXPECT_EQ(one_level.lastFrame().first_level, far.level - 1);
    EXPECT_EQ(one_level.lastFrame().levels_reached, far.level + 1);
}

// After a change of transfer function a frame classifies the levels its samples can lie on,
// from lodFirstLevel up: a view from afar leaves level 0 (the largest) alone, and its frame is
// the frame of a renderer that classified every level. A nearer view classifies the finer
// level it then reads; adaptive sampling always level 0 (its refinement reads level 0).
TEST(OpenClRenderer, AViewFromAfarClassifiesOnlyTheLevelsItReads) {
    REQUIRE_OPENCL();
    const Specimen* s = specimen("phantom");
    OpenClOptions o;
    o.device = testDevice();
    o.kernel = RayKernel::Packet;
    OpenClRenderer renderer(s->volume, o);
    const FarLodView view = farLodView(*s);
    Scene scene = view.scene;
    const OneLevelView& far = view.far;
    ASSERT_GT(far.level, 0);
    scene.camera.eye = far.eye;
    renderer.render(resolveScene(scene, s->volume));
    // Another transfer function (other entries transparent): the far frame classifies level L alone.
    for (auto& channel : scene.channels) channel.transfer.from = 0.35;
    const RenderSetup changed = resolveScene(scene, s->volume);
    const RenderResult frame = renderer.render(changed);
    EXPECT_EQ(renderer.lastFrame().levels_classified, 1u << far.level);
    OpenClRenderer fresh(s->volume, o);
    const RenderResult all = fresh.render(changed);
    EXPECT_EQ(frame.combined.rgb, all.combined.rgb);
    for (std::size_t l = 0; l < frame.channels.size(); ++l) EXPECT_EQ(frame.channels[l].rgb, all.channels[l].rgb) << l;
    // Nearer, where level L starts mid-box: level L − 1 too, L kept.
    Scene nearer = scene;
    nearer.camera.eye = view.nearer;
    renderer.render(resolveScene(nearer, s->volume));
    EXPECT_EQ(renderer.lastFrame().first_level, far.level - 1);
    EXPECT_EQ(renderer.lastFrame().levels_classified, 1u << (far.level - 1));
    // The same classification again: nothing to classify.
    renderer.render(changed);
    EXPECT_EQ(renderer.lastFrame().levels_classified, 0u);
    // Adaptive sampling from afar: level 0 as well.
    scene.render.sampling = Sampling::Adaptive;
    for (auto& channel : scene.channels) channel.transfer.from = 0.25;
    renderer.render(resolveScene(scene, s->volume));
    EXPECT_TRUE(renderer.lastFrame().levels_classified & 1u);
}

// The channel masks and the distance field depend on where the opacity tables are zero, not
// on their values: a change of opacity that keeps the transparent entries transparent keeps
// them (nothing classified, the frame a fresh renderer's bit for bit); one that makes other
// entries transparent, or moves the window, classifies again.
TEST(OpenClRenderer, AChangeOfOpacityThatKeepsTheTransparentEntriesKeepsTheClassification) {
    REQUIRE_OPENCL();
    const Specimen* s = specimen("phantom");
    for (RayKernel kernel : {RayKernel::PerRay, RayKernel::Packet}) {
        const std::string k = rayKernelName(kernel);
        OpenClOptions o;
        o.device = testDevice();
        o.kernel = kernel;
        OpenClRenderer renderer(s->volume, o);
        Scene scene = s->scene;
        scene.render.width = 96;
        scene.render.height = 72;
        const RenderResult first = renderer.render(resolveScene(scene, s->volume));
        EXPECT_EQ(renderer.lastFrame().levels_classified, 1u) << k;
        const auto expectFreshFrame = [&](const Scene& changed, std::uint32_t classified, const std::string& what) {
            const RenderSetup setup = resolveScene(changed, s->volume);
            const RenderResult frame = renderer.render(setup);
            EXPECT_EQ(renderer.lastFrame().levels_classified, classified) << k << " " << what;
            OpenClRenderer fresh(s->volume, o);
            expectSameFrame(fresh.render(setup), frame, k + " " + what);
            return frame;
        };
        Scene higher = scene;
        for (auto& channel : higher.channels) channel.transfer.max_opacity = 0.9;
        const RenderResult opaque = expectFreshFrame(higher, 0u, "max_opacity 0.9");
        EXPECT_NE(opaque.combined.rgb, first.combined.rgb) << k << ": the opacity made no difference";
        Scene later = higher;
        for (auto& channel : later.channels) channel.transfer.from = 0.6;
        expectFreshFrame(later, 1u, "from 0.6");
        Scene windowed = later;
        windowed.channels[0].window = std::array<double, 2>{10, 9000};
        expectFreshFrame(windowed, 1u, "another window");
    }
}

TEST(OpenClRenderer, EveryVolumeLayoutGivesTheSameImage) {
    REQUIRE_OPENCL();
    // Brick edges that do and do not divide the volume, channels interleaved or in planes.
    const Specimen* s = specimen("blobs5");
    const RenderSetup setup = setupFor(*s, {"blobs5", View::Inside, Classification::Post, true});
    const RenderResult reference = renderReference(s->volume, setup);
    for (RayKernel kernel : {RayKernel::PerRay, RayKernel::Packet})
        for (int edge : {4, 8, 12})
            for (bool interleaved : {true, false}) {
                OpenClOptions o;
                o.device = testDevice();
                o.brick_edge = edge;
                o.interleave_channels = interleaved;
                o.kernel = kernel;
                OpenClRenderer renderer(s->volume, o);
                expectConforms(reference, renderer.render(setup),
                               fmt::format("layout_C{}_{}_{}", edge, interleaved ? "interleaved" : "planar",
                                           rayKernelName(kernel)));
            }
}

// The packet kernel reads all of a voxel's channels as one to four 32-bit words (1 to 8
// channels of 8 or 16 bits): every word count, a full and a partly used last word, against the
// reference, from inside and from outside the volume.
TEST(OpenClRenderer, ThePacketKernelReadsVoxelsOfEveryWidth) {
    REQUIRE_OPENCL();
    const std::vector<std::pair<int, SampleType>> widths = {
        {4, SampleType::UInt8}, {5, SampleType::UInt8}, {8, SampleType::UInt8}, {1, SampleType::UInt16},
        {2, SampleType::UInt16}, {3, SampleType::UInt16}, {5, SampleType::UInt16}, {8, SampleType::UInt16}};
    for (const auto& [channels, type] : widths) {
        Specimen s{"blobs", blobs(channels, type), {}};
        for (int c = 0; c < channels; ++c) {
            ChannelSettings ch;
            ch.transfer = {0.05, 1.0, 0.5};
            s.scene.channels.push_back(ch);
        }
        OpenClOptions o;
        o.device = testDevice();
        o.kernel = RayKernel::Packet;
        OpenClRenderer renderer(s.volume, o);
        for (View view : {View::Outside, View::Inside}) {
            const RenderSetup setup = setupFor(s, {"blobs", view, Classification::Post, true});
            const RenderResult reference = renderReference(s.volume, setup);
            double brightest = 0;
            for (float v : reference.combined.rgb) brightest = std::max(brightest, double(v));
            ASSERT_GT(brightest, 0.1) << "the blobs must show";
            expectConforms(reference, renderer.render(setup),
                           fmt::format("width_{}x{}_{}", channels, sampleTypeName(type), view == View::Inside ? "inside" : "outside"));
        }
    }
}

// A packet is 4 × 2 pixels: images whose sizes are not multiples of it (or of a work-group)
// still get every pixel, once. One renderer, the largest image first, so that a pixel left out
// of a smaller frame would keep the larger frame's value (image buffers only grow).
TEST(OpenClRenderer, ThePacketKernelCastsEveryPixelOfImagesOfAnySize) {
    REQUIRE_OPENCL();
    const Specimen* s = specimen("blobs1");
    OpenClRenderer& renderer = rendererFor("blobs1", s->volume, RayKernel::Packet);
    for (const auto& [w, h] : std::vector<std::pair<int, int>>{{61, 47}, {17, 9}, {9, 17}, {5, 3}, {3, 2}, {1, 1}}) {
        Scene scene = s->scene;
        scene.render.width = w;
        scene.render.height = h;
        const auto e = s->volume.extentUm();
        scene.camera.eye = Vec3{0.3 * e[0] + w, 0.4 * e[1] - h, -2.5 * e[2]};  // a camera per size
        scene.camera.look_at = Vec3{0.5 * e[0], 0.5 * e[1], 0.5 * e[2]};
        scene.render.background = {0.01f * float(w), 0.2f, 0.01f * float(h)};  // and a background
        const RenderSetup setup = resolveScene(scene, s->volume);
        expectConforms(renderReference(s->volume, setup), renderer.render(setup), fmt::format("packet_{}x{}", w, h));
    }
}

// Packets of 8 and of 16 rays (TZ_LANES) cast the same frames bit for bit: a lane computes what
// its ray alone would, whatever its neighbours (the packet jumps only over free cells, which add
// nothing). Every mode, pre-classified, adaptive, clipped, jittered, level of detail over several
// levels and from one coarser level; 8-bit, 16-bit and five-channel voxels (one, two and three
// words a voxel). The conformance matrix holds the device's choice to the reference.
TEST(OpenClRenderer, PacketsOfEightAndOfSixteenRaysCastTheSameFrames) {
    REQUIRE_OPENCL();
    for (const char* name : {"phantom", "blobs1", "blobs5"}) {
        const Specimen* s = specimen(name);
        OpenClOptions o;
        o.device = testDevice();
        o.kernel = RayKernel::Packet;
        o.packet_lanes = 8;
        OpenClRenderer eight(s->volume, o);
        o.packet_lanes = 16;
        OpenClRenderer sixteen(s->volume, o);
        ASSERT_EQ(eight.raysPerWorkItem(), 8);
        ASSERT_EQ(sixteen.raysPerWorkItem(), 16);
        const Classification post = Classification::Post;
        std::vector<Case> cases;
        for (View v : {View::Outside, View::Grazing, View::Inside})
            for (RenderMode m : {RenderMode::Composite, RenderMode::Mip, RenderMode::Additive, RenderMode::Iso})
                cases.push_back({name, v, post, true, Sampling::Exact, RayKernel::Packet, m});
        cases.push_back({name, View::Outside, Classification::Pre, false, Sampling::Exact, RayKernel::Packet});
        cases.push_back({name, View::Outside, post, true, Sampling::Adaptive, RayKernel::Packet});
        cases.push_back({name, View::Inside, post, true, Sampling::Exact, RayKernel::Packet, RenderMode::Composite, true});
        cases.push_back({name, View::Outside, post, true, Sampling::Exact, RayKernel::Packet, RenderMode::Composite, false,
                         true, 2});
        cases.push_back({name, View::Far, post, true, Sampling::Exact, RayKernel::Packet, RenderMode::Composite, false,
                         true, 0});
        for (const Case& c : cases)
            for (bool jitter : {false, true}) {
                RenderSetup setup = setupFor(*s, c);
                setup.params.jitter = jitter ? 1 : 0;
                const std::string what = caseName(c) + (jitter ? "_jittered" : "");
                const RenderResult a = eight.render(setup);
                const RenderResult b = sixteen.render(setup);
                if (c.lod) {
                    EXPECT_GT(eight.lastFrame().levels_reached, 1) << what;
                    EXPECT_EQ(sixteen.lastFrame().levels_reached, eight.lastFrame().levels_reached) << what;
                }
                expectSameFrame(a, b, what);
                double energy = 0;
                for (float x : a.combined.rgb) energy += x;
                EXPECT_GT(energy, 1.0) << what << ": an empty frame proves nothing";
            }
    }
}

TEST(OpenClRenderer, TheKernelIsChosenByDeviceType) {
    REQUIRE_OPENCL();
    // Auto: packets where the work-items of a group run as a loop on one core (CPU devices),
    // one ray per work-item where the hardware runs them in SIMD.
    const Specimen* s = specimen("blobs1");
    OpenClOptions o;
    o.device = testDevice();
    OpenClRenderer renderer(s->volume, o);
    const bool cpu = (renderer.device().device.getInfo<CL_DEVICE_TYPE>() & CL_DEVICE_TYPE_CPU) != 0;
    EXPECT_EQ(renderer.kernel(), cpu ? RayKernel::Packet : RayKernel::PerRay) << renderer.device().name;
    // A packet's rays: 16 where the device's floats are 16 wide (AVX-512), else 8.
    const bool wide = renderer.device().device.getInfo<CL_DEVICE_PREFERRED_VECTOR_WIDTH_FLOAT>() >= 16;
    EXPECT_EQ(renderer.raysPerWorkItem(), !cpu ? 1 : wide ? 16 : 8) << renderer.device().name;
    o.packet_lanes = 12;
    try {
        OpenClRenderer twelve(s->volume, o);
        if (cpu) ADD_FAILURE() << "packets of 12 rays were accepted";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("packet lanes 12: expected 8 or 16"), std::string::npos) << e.what();
    }
    // The developers' switch overrides the option, and a value that is not 8 or 16 is refused.
    o.packet_lanes = 0;
    setenv("TINVIZ_PACKET_LANES", "8", 1);
    if (cpu) {
        EXPECT_EQ(OpenClRenderer(s->volume, o).raysPerWorkItem(), 8);
    }
    setenv("TINVIZ_PACKET_LANES", "16x", 1);
    try {
        OpenClRenderer garbled(s->volume, o);
        if (cpu) ADD_FAILURE() << "TINVIZ_PACKET_LANES=16x was accepted";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("TINVIZ_PACKET_LANES=16x: expected 8 or 16"), std::string::npos) << e.what();
    }
    unsetenv("TINVIZ_PACKET_LANES");
    EXPECT_EQ(parseRayKernel("packet"), RayKernel::Packet);
    EXPECT_EQ(parseRayKernel("ray"), RayKernel::PerRay);
    try {
        parseRayKernel("simd");
        ADD_FAILURE() << "an unknown kernel name was accepted";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("expected auto, ray or packet"), std::string::npos) << e.what();
    }
}

TEST(OpenClRenderer, BezierCurvesAndColourRampsMatchTheReference) {
    REQUIRE_OPENCL();
    const Specimen* s = specimen("mesc");
    if (!s) GTEST_SKIP() << "real stacks not found in " << TINVIZ_SHARED_DATA_DIR;
    for (Classification k : {Classification::Post, Classification::Pre}) {
        Scene scene = s->scene;
        scene.channels.resize(3);
        scene.channels[0].window = std::array<double, 2>{600, 7400};
        scene.channels[0].bezier = {{600, 0}, {1500, 0}, {2500, 0.6}, {7400, 0.9}};
        scene.channels[1].window = std::array<double, 2>{500, 5900};
        scene.channels[1].bezier = {{500, 0}, {1200, 0}, {1200, 0.3}, {5900, 0.8}};  // a step at 1200
        scene.channels[2].window = std::array<double, 2>{540, 8300};
        scene.channels[2].color_ramp = {{1500, Rgb{1, 0.2f, 0}}, {4000, Rgb{0.2f, 1, 1}}};
        scene.render.width = 61;
        scene.render.height = 47;
        scene.render.classification = k;
        const RenderSetup setup = resolveScene(scene, s->volume);
        ASSERT_EQ(setup.params.channels[2].color_ramp, 1);
        const RenderResult reference = renderReference(s->volume, setup);
        for (RayKernel kernel : {RayKernel::PerRay, RayKernel::Packet}) {
            const RenderResult result = rendererFor("mesc", s->volume, kernel).render(setup);
            expectConforms(reference, result,
                           fmt::format("mesc_bezier_ramp_{}_{}", k == Classification::Post ? "post" : "pre",
                                       rayKernelName(kernel)));
        }
    }
}

TEST(OpenClRenderer, HidingAChannelWithItsCurveFreesItsSpace) {
    REQUIRE_OPENCL();
    const Specimen* s = specimen("phantom");
    Scene scene = s->scene;
    scene.render.width = 64;
    scene.render.height = 48;
    const RenderSetup visible = resolveScene(scene, s->volume);
    // A Bezier curve that is zero everywhere hides the vesicles (channel 1) entirely.
    const float low = visible.params.channels[1].window_low, high = visible.params.channels[1].window_high;
    scene.channels[1].bezier = {{low, 0.0}, {high, 0.0}};
    const RenderSetup hidden = resolveScene(scene, s->volume);

    const auto masks_visible = occupiedCells(s->volume, visible), masks_hidden = occupiedCells(s->volume, hidden);
    CellGrid grid;
    for (int a = 0; a < 3; ++a) grid.cells[a] = s->volume.size[a] - 1;
    const auto unit = float(std::min({s->volume.spacing_um[0], s->volume.spacing_um[1], s->volume.spacing_um[2]}));
    const auto free_visible = distanceField(masks_visible, grid, s->volume.spacing_um, unit);
    const auto free_hidden = distanceField(masks_hidden, grid, s->volume.spacing_um, unit);
    std::size_t vesicle_cells = 0, skippable_visible = 0, skippable_hidden = 0;
    for (std::size_t c = 0; c < masks_hidden.size(); ++c) {
        EXPECT_EQ(masks_hidden[c] & 2u, 0u) << "a hidden channel occupies cell " << c;
        vesicle_cells += (masks_visible[c] & 2u) != 0;
        skippable_visible += free_visible[c] > 0;
        skippable_hidden += free_hidden[c] > 0;
    }
    EXPECT_GT(vesicle_cells, 1000u);
    EXPECT_GT(skippable_hidden, skippable_visible) << "hiding the vesicles must free the space they held";

    // The renderer notices the new classification, rebuilds, and still matches the reference.
    OpenClRenderer& r = rendererFor("phantom", s->volume);
    r.setAccelerations(TZ_SKIP_EMPTY_SPACE | TZ_HOMOGENEOUS_CELLS | TZ_EARLY_TERMINATION);
    r.render(visible);
    const RenderResult result = r.render(hidden);
    EXPECT_GT(r.lastFrame().classify_ms, 0.0);
    expectConforms(renderReference(s->volume, hidden), result, "phantom_vesicles_hidden");
    double vesicle_light = 0;
    for (float x : result.channels[1].rgb) vesicle_light += x;
    EXPECT_EQ(vesicle_light, 0.0) << "the hidden channel's image must be black";
}

// A classification other than the setup's: channel `l`'s opacity zero below the middle of its table.
RenderSetup withLowerHalfTransparent(RenderSetup setup, int l) {
    const TzChannelParams& ch = setup.params.channels[l];
    for (int e = 0; e < ch.lut_size / 2; ++e) {
        setup.unit_tables[std::size_t(ch.lut_offset + e)] = 0.0f;
        setup.tables[std::size_t(ch.lut_offset + e)] = 0.0f;
    }
    return setup;
}

// RenderSetup::defer_classification (the viewer's previews): a frame whose classification the
// renderer does not hold is cast without skipping instead of classifying first, and a frame of
// more levels than are classified reads placeholders for the others; either way the frame is the
// one a fully classified renderer casts, bit for bit.
TEST(OpenClRenderer, FramesThatDeferTheClassificationAreTheSameFrames) {
    REQUIRE_OPENCL();
    const Specimen* s = specimen("phantom");
    Case c{"phantom", View::Inside, Classification::Post, true};
    const RenderSetup b1 = setupFor(*s, c);
    c.lod = true;
    c.lod_bias = 2;  // at 61×47 pixels the coarser levels start near enough to be read (the matrix's lod2)
    const RenderSetup b_lod = setupFor(*s, c);
    ASSERT_GT(b_lod.params.lod_levels, 1);
    // a shows less than b: skipping by a's classification would leave out some of b's samples.
    const RenderSetup a1 = withLowerHalfTransparent(b1, 1), a_lod = withLowerHalfTransparent(b_lod, 1);
    const auto deferring = [](RenderSetup setup) {
        setup.defer_classification = true;
        return setup;
    };
    for (RayKernel kernel : {RayKernel::PerRay, RayKernel::Packet}) {
        const std::string k = rayKernelName(kernel);
        OpenClOptions o;
        o.device = testDevice();
        o.kernel = kernel;
        OpenClRenderer fresh(s->volume, o);  // classifies every frame it is given
        const RenderResult want_b1 = fresh.render(b1), want_b_lod = fresh.render(b_lod);
        EXPECT_NE(want_b1.combined.rgb, fresh.render(a1).combined.rgb) << k << ": the two classifications look alike";
        EXPECT_NE(want_b1.combined.rgb, want_b_lod.combined.rgb) << k << ": no ray reads a coarser level";

        OpenClRenderer r(s->volume, o);
        // Nothing classified yet: the frame classifies whatever it was told.
        r.render(deferring(a1));
        EXPECT_GT(r.lastFrame().classify_ms, 0.0) << k;
        EXPECT_FALSE(r.lastFrame().classification_deferred) << k;
        // Another classification: cast without skipping, the same frame.
        expectSameFrame(want_b1, r.render(deferring(b1)), k + " deferred");
        EXPECT_TRUE(r.lastFrame().classification_deferred) << k;
        EXPECT_EQ(r.lastFrame().classify_ms, 0.0) << k;
        // Not deferring, it classifies level 0.
        expectSameFrame(want_b1, r.render(b1), k + " classified");
        EXPECT_GT(r.lastFrame().classify_ms, 0.0) << k;
        // The coarser levels built by a deferring frame: level 0's classification outlives the
        // rebuild (level 0 is the volume in both), the new levels read placeholders.
        expectSameFrame(want_b_lod, r.render(deferring(b_lod)), k + " levels just built");
        EXPECT_FALSE(r.lastFrame().classification_deferred) << k;
        EXPECT_EQ(r.lastFrame().classify_ms, 0.0) << k;
        // ... so that level 0's frame needs no classification after it.
        expectSameFrame(want_b1, r.render(b1), k + " level 0 kept through the rebuild");
        EXPECT_EQ(r.lastFrame().levels_classified, 0u) << k;
        // Classified under a, then b classified for level 0 alone.
        r.render(a_lod);
        r.render(b1);
        EXPECT_GT(r.lastFrame().classify_ms, 0.0) << k;
        // A deferring frame of every level reads placeholders for levels 1 on.
        expectSameFrame(want_b_lod, r.render(deferring(b_lod)), k + " levels 1 on unclassified");
        EXPECT_EQ(r.lastFrame().classify_ms, 0.0) << k;
        EXPECT_FALSE(r.lastFrame().classification_deferred) << k;
        // One that does not defer classifies them, and is the same frame.
        expectSameFrame(want_b_lod, r.render(b_lod), k + " every level classified");
        EXPECT_GT(r.lastFrame().classify_ms, 0.0) << k;
        r.render(b_lod);
        EXPECT_EQ(r.lastFrame().classify_ms, 0.0) << k << ": nothing left to classify";
        // Adaptive sampling needs the classification (its footprint): it classifies.
        RenderSetup adaptive = deferring(a1);
        adaptive.sampling = Sampling::Adaptive;
        r.render(adaptive);
        EXPECT_FALSE(r.lastFrame().classification_deferred) << k;
        EXPECT_GT(r.lastFrame().classify_ms, 0.0) << k;
    }
}

TEST(OpenClRenderer, SkippingHelpsAndKeepsTheImage) {
    REQUIRE_OPENCL();
    // A transfer function that hides the vesicles and DNA leaves only the membrane; hiding
    // everything makes the whole volume skippable and the image pure background.
    const Specimen* s = specimen("phantom");
    Scene scene = s->scene;
    scene.render.width = scene.render.height = 32;
    for (auto& ch : scene.channels) ch.visible = false;
    scene.render.background = {0.1f, 0.2f, 0.3f};
    const RenderSetup setup = resolveScene(scene, s->volume);
    OpenClRenderer& r = rendererFor("phantom", s->volume);
    r.setAccelerations(TZ_SKIP_EMPTY_SPACE);
    const RenderResult result = r.render(setup);
    for (std::size_t i = 0; i < result.combined.rgb.size(); i += 3) {
        ASSERT_FLOAT_EQ(result.combined.rgb[i], 0.1f);
        ASSERT_FLOAT_EQ(result.combined.rgb[i + 2], 0.3f);
    }
    EXPECT_GT(r.lastFrame().classify_ms, 0.0) << "changing the transfer functions must rebuild the distance field";
}

TEST(OpenClHost, DevicesAreListedAndChosen) {
    REQUIRE_OPENCL();
    const auto devices = listDevices();
    ASSERT_FALSE(devices.empty());
    for (const auto& d : devices) {
        EXPECT_FALSE(d.name.empty());
        EXPECT_GT(d.compute_units, 0u);
        EXPECT_GT(d.max_allocation, 0u);
    }
    EXPECT_EQ(selectDevice("0").name, devices[0].name);
    EXPECT_EQ(selectDevice(devices[0].name.substr(0, 4)).index, 0);
    try {
        selectDevice("no-such-device-anywhere");
        FAIL() << "an unknown device was accepted";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("valid devices: 0 = "), std::string::npos) << e.what();
    }
    EXPECT_THROW(selectDevice("99"), Error);
}

TEST(OpenClHost, KernelSourcesAreCompleteAndBuildErrorsCarryTheLog) {
    REQUIRE_OPENCL();
    const std::string source = kernelSource("raycast.cl");
    EXPECT_EQ(source.find("#include \"tinviz_shared.h\""), std::string::npos);
    EXPECT_NE(source.find("tz_composite_sample"), std::string::npos);
    const DeviceInfo device = selectDevice(testDevice());
    cl::Context context(device.device);
    try {
        buildProgram(context, device, "raycast.cl", "-DTZ_CHANNELS=3 -DTZ_SAMPLE_T=no_such_type");
        FAIL() << "a broken build succeeded";
    } catch (const Error& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find("raycast.cl"), std::string::npos);
        EXPECT_NE(what.find("-DTZ_SAMPLE_T=no_such_type"), std::string::npos);
        EXPECT_NE(what.find("build log:"), std::string::npos);
        EXPECT_NE(what.find("no_such_type"), what.rfind("-DTZ_SAMPLE_T=no_such_type")) << "no log text";
    }
}

// Every kernel variant the host builds compiles without a warning (PoCL's compiler printed
// seven for the packet kernel's float16 shuffles until 2026-12-24).
TEST(OpenClHost, EveryKernelVariantBuildsWithoutWarnings) {
    REQUIRE_OPENCL();
    setenv("TINVIZ_KERNEL_CACHE", "off", 1);
    const DeviceInfo device = selectDevice(testDevice());
    cl::Context context(device.device);
    const std::string packet = " -DTZ_LANES=8 -DTZ_PACKET_COLUMNS=4";
    std::vector<std::pair<std::string, std::string>> builds = {
        {"raycast.cl", "-DTZ_CHANNELS=3 -DTZ_SAMPLE_T=uchar"},
        {"raycast.cl", "-DTZ_CHANNELS=2 -DTZ_SAMPLE_T=ushort -DTZ_BRICK_CACHE=1"},
        {"raycast_packet.cl", "-DTZ_CHANNELS=3 -DTZ_SAMPLE_T=ushort" + packet + " -DTZ_LOD=0"},
        {"raycast_packet.cl", "-DTZ_CHANNELS=1 -DTZ_SAMPLE_T=uchar" + packet + " -DTZ_LOD=1"},
        {"raycast_packet.cl", "-DTZ_CHANNELS=4 -DTZ_SAMPLE_T=uchar" + packet + " -DTZ_LOD=0 -DTZ_BRICK_CACHE=1"},
        {"preprocess.cl", ""},
    };
    // Packets of 16 where the host takes them (a float16 is one register; elsewhere PoCL warns
    // that such arguments change the ABI).
    if (device.device.getInfo<CL_DEVICE_PREFERRED_VECTOR_WIDTH_FLOAT>() >= 16) {
        const std::string packet16 = " -DTZ_LANES=16 -DTZ_PACKET_COLUMNS=4";
        builds.push_back({"raycast_packet.cl", "-DTZ_CHANNELS=3 -DTZ_SAMPLE_T=ushort" + packet16 + " -DTZ_LOD=0"});
        builds.push_back({"raycast_packet.cl", "-DTZ_CHANNELS=5 -DTZ_SAMPLE_T=uchar" + packet16 + " -DTZ_LOD=1"});
        builds.push_back(
            {"raycast_packet.cl", "-DTZ_CHANNELS=2 -DTZ_SAMPLE_T=uchar" + packet16 + " -DTZ_LOD=0 -DTZ_BRICK_CACHE=1"});
    }
    for (const auto& [file, options] : builds) {
        const BuiltProgram built = buildProgram(context, device, file, "-cl-std=CL1.2 " + options);
        EXPECT_FALSE(built.from_cache);
        EXPECT_EQ(built.warnings, "") << file << " " << options;
    }
    unsetenv("TINVIZ_KERNEL_CACHE");
}

TEST(OpenClHost, ProgramCacheIsUsedAndCorruptEntriesAreRebuilt) {
    REQUIRE_OPENCL();
    const fs::path dir = fs::path(TINVIZ_TEST_TMP_DIR) / "program-cache";
    fs::remove_all(dir);
    setenv("TINVIZ_KERNEL_CACHE", dir.c_str(), 1);
    const DeviceInfo device = selectDevice(testDevice());
    cl::Context context(device.device);
    const std::string options = "-DTZ_CHANNELS=2 -DTZ_SAMPLE_T=uchar";
    const BuiltProgram first = buildProgram(context, device, "raycast.cl", options);
    EXPECT_FALSE(first.from_cache);
    const BuiltProgram second = buildProgram(context, device, "raycast.cl", options);
    EXPECT_TRUE(second.from_cache);
    // Corrupt every entry: the next build must notice, rebuild and still work.
    int entries = 0;
    for (const auto& e : fs::directory_iterator(dir)) {
        std::ofstream(e.path(), std::ios::binary | std::ios::trunc) << "garbage";
        ++entries;
    }
    EXPECT_EQ(entries, 1);
    const BuiltProgram third = buildProgram(context, device, "raycast.cl", options);
    EXPECT_FALSE(third.from_cache);
    cl::Kernel kernel(third.program, "tz_raycast");
    EXPECT_EQ(kernel.getInfo<CL_KERNEL_NUM_ARGS>(), 16u);  // 13, and adaptive sampling's pixel list
    unsetenv("TINVIZ_KERNEL_CACHE");
}

// Larger than the device (issue 12 part 3, first step): a volume over the device budget is
// rendered from the finest pyramid level that fits. With x and y odd and z not halved, level 1
// spans the same box as the volume, so the frame must be, bit for bit, the frame of level 1
// given as the volume itself, with the same explicit step, opacity unit and windows.
TEST(OpenClRenderer, AVolumeOverTheDeviceBudgetRendersFromTheLevelThatFits) {
    REQUIRE_OPENCL();
    const Volume v = blobs(3, SampleType::UInt16);  // 37×29×17 at 0.3×0.3×0.9 µm
    Scene scene = rampScene(3, {100, 4000}, 0.4, 45, 31);
    scene.render.step_um = 0.2;
    scene.render.opacity_unit_um = 0.3;
    scene.lighting.shading = true;
    const auto e = v.extentUm();
    scene.camera.eye = Vec3{0.4 * e[0], 0.45 * e[1], 0.5 * e[2]};  // inside, as biologists look
    scene.camera.look_at = Vec3{0.9 * e[0], 0.8 * e[1], 0.6 * e[2]};
    scene.camera.fov_deg = 70;
    for (RenderMode mode : {RenderMode::Composite, RenderMode::Mip}) {
        scene.render.mode = mode;
        const RenderSetup setup = resolveScene(scene, v);
        const Volume level1 = coarsenVolume(v, lodReductions(setup));
        ASSERT_EQ(level1.size, (std::array<int, 3>{19, 15, 17}));
        const RenderSetup level1_setup = resolveScene(scene, level1);
        for (RayKernel kernel : {RayKernel::PerRay, RayKernel::Packet}) {
            const std::string what = fmt::format("{} {}", renderModeName(mode), rayKernelName(kernel));
            OpenClOptions o;
            o.device = testDevice();
            o.kernel = kernel;
            const RenderResult full = OpenClRenderer(v, o).render(setup);
            const RenderResult expected = OpenClRenderer(level1, o).render(level1_setup);
            // The volume takes about 218 KiB on the device with its masks and distance field,
            // level 1 64 KiB.
            o.device_budget_bytes = 100 * 1024;
            o.brick_cache = false;  // the level that fits alone (the cache: the tests below)
            OpenClRenderer capped(v, o);
            EXPECT_EQ(capped.finestLevel(), 1) << what;
            const RenderResult result = capped.render(setup);
            EXPECT_EQ(capped.finestLevel(), 1) << what;
            for (int l = 0; l < 3; ++l) EXPECT_EQ(result.channels[l].rgb, expected.channels[l].rgb) << what << " " << l;
            EXPECT_EQ(result.combined.rgb, expected.combined.rgb) << what;
            EXPECT_NE(result.combined.rgb, full.combined.rgb) << what << ": the full volume's frame";
            // A budget the volume fits changes nothing.
            o.device_budget_bytes = 1024 * 1024;
            OpenClRenderer roomy(v, o);
            EXPECT_EQ(roomy.render(setup).combined.rgb, full.combined.rgb) << what;
            EXPECT_EQ(roomy.finestLevel(), 0) << what;
        }
    }
    // Level of detail on: the levels below the one that fits.
    scene.render.mode = RenderMode::Composite;
    scene.render.lod = true;
    const RenderSetup lod = resolveScene(scene, v);
    ASSERT_EQ(lod.params.lod_levels, 4);
    OpenClOptions o;
    o.device = testDevice();
    o.device_budget_bytes = 100 * 1024;
    OpenClRenderer capped(v, o);
    const RenderResult coarse = capped.render(lod);
    EXPECT_EQ(capped.finestLevel(), 1);
    double energy = 0;
    for (float x : coarse.combined.rgb) energy += x;
    EXPECT_GT(energy, 1.0) << "level of detail over the budget rendered nothing";
}

// The layouts and kernels the bricked-voxel tests run: channels, sample type, interleaved or
// planar channels, the kernel.
struct BrickedVariant {
    int channels;
    SampleType type;
    bool interleave;
    RayKernel kernel;
    std::string name() const {
        return fmt::format("{} channel(s) {} {} {}", channels, sampleTypeName(type), interleave ? "interleaved" : "planes",
                           rayKernelName(kernel));
    }
};
const BrickedVariant kBrickedVariants[] = {{3, SampleType::UInt16, true, RayKernel::Packet},
                                           {2, SampleType::UInt8, true, RayKernel::PerRay},
                                           {3, SampleType::UInt16, false, RayKernel::PerRay},
                                           {1, SampleType::UInt8, false, RayKernel::Packet}};

// blobs() shaded from above a corner, ramps from 2 % of the sample type's range.
Scene shadedBlobsScene(const Volume& v, const BrickedVariant& variant) {
    const double peak = variant.type == SampleType::UInt8 ? 250 : 4000;
    Scene scene = rampScene(variant.channels, {0.02 * peak, peak}, 0.4, 45, 31);
    scene.render.step_um = 0.2;
    scene.lighting.shading = true;
    const auto e = v.extentUm();
    scene.camera.eye = Vec3{0.5 * e[0], -1.2 * e[1], 1.5 * e[2]};
    scene.camera.look_at = Vec3{0.5 * e[0], 0.5 * e[1], 0.5 * e[2]};
    return scene;
}

// Frames that read the bricks in every way: the first; another classification and mode (read
// from the bricks where the loaded voxels were given back); iso surfaces; level of detail, its
// levels from near the eye (bias 2), and then other reductions (rebuilds: the voxels filled
// again from the bricks, the pyramid built, level 0 bricked again); the first frame again.
std::vector<std::pair<std::string, RenderSetup>> framesThatReadTheBricks(const Volume& v,
                                                                         const BrickedVariant& variant) {
    const double peak = variant.type == SampleType::UInt8 ? 250 : 4000;
    const Scene scene = shadedBlobsScene(v, variant);
    std::vector<std::pair<std::string, RenderSetup>> frames{{"first", resolveScene(scene, v)}};
    Scene other = scene;
    for (ChannelSettings& ch : other.channels) {
        ch.window = {0.2 * peak, 0.7 * peak};
        ch.transfer = {0.1, 0.6, 0.8};
    }
    other.render.mode = RenderMode::Mip;
    frames.emplace_back("reclassified mip", resolveScene(other, v));
    Scene iso = scene;
    iso.render.mode = RenderMode::Iso;
    frames.emplace_back("iso", resolveScene(iso, v));
    Scene lod = scene;
    lod.render.lod = true;
    lod.render.lod_bias = 2;
    frames.emplace_back("lod", resolveScene(lod, v));
    lod.render.mode = RenderMode::Mip;
    frames.emplace_back("lod mip", resolveScene(lod, v));
    frames.emplace_back("first again", frames.front().second);
    return frames;
}

OpenClOptions brickedOptions(const BrickedVariant& variant) {
    OpenClOptions o;
    o.device = testDevice();
    o.kernel = variant.kernel;
    o.interleave_channels = variant.interleave;
    return o;
}

// Every channel image and the combined one bit for bit, and something in the frame.
void expectTheSameFrame(const RenderResult& result, const RenderResult& expected, const std::string& what) {
    ASSERT_EQ(result.channels.size(), expected.channels.size()) << what;
    for (std::size_t l = 0; l < expected.channels.size(); ++l)
        EXPECT_EQ(result.channels[l].rgb, expected.channels[l].rgb) << what << ", channel " << l;
    EXPECT_EQ(result.combined.rgb, expected.combined.rgb) << what;
    EXPECT_GT(*std::max_element(expected.combined.rgb.begin(), expected.combined.rgb.end()), 0.05f)
        << what << ": a frame with nothing in it";
}

// One copy of the voxels (issue 12 part 2): a renderer allowed to give the loaded voxels back
// does so on a CPU device as it bricks them, renders every frame it rendered before, and fills
// the voxels again exactly.
TEST(OpenClRenderer, GivingTheLoadedVoxelsBackKeepsEveryFrameAndTheyComeBackExactly) {
    REQUIRE_OPENCL();
    for (const BrickedVariant& variant : kBrickedVariants) {
        const std::string what = variant.name();
        const Volume original = blobs(variant.channels, variant.type);
        Volume released = original;
        const auto frames = framesThatReadTheBricks(original, variant);
        const OpenClOptions o = brickedOptions(variant);
        OpenClRenderer keeping(original, o);
        OpenClRenderer giving(released, o);
        giving.allowReleasingVoxels(released);
        const bool cpu = (giving.device().device.getInfo<CL_DEVICE_TYPE>() & CL_DEVICE_TYPE_CPU) != 0;
        for (const auto& [name, setup] : frames) {
            expectTheSameFrame(giving.render(setup), keeping.render(setup), what + ", " + name);
            // On a CPU device the bricks are the only copy; elsewhere they live on the device.
            EXPECT_EQ(giving.voxelsReleased(), cpu) << what << ", " << name;
            for (const Channel& channel : released.channels)
                EXPECT_EQ(channel.voxels.size(), cpu ? 0u : original.voxelCount()) << what << ", " << name;
        }
        giving.restoreVoxels();
        EXPECT_FALSE(giving.voxelsReleased()) << what;
        for (int l = 0; l < variant.channels; ++l)
            EXPECT_EQ(released.channels[std::size_t(l)].voxels, original.channels[std::size_t(l)].voxels) << what << " " << l;
        // Filled again, the volume is what the renderer reads once more, until it bricks again:
        // a rebuild from the volume (average reductions again) gives them back once more.
        EXPECT_EQ(giving.render(frames[2].second).combined.rgb, keeping.render(frames[2].second).combined.rgb) << what;
        EXPECT_FALSE(giving.voxelsReleased()) << what;
        EXPECT_EQ(released.channels[0].voxels, original.channels[0].voxels) << what;
        EXPECT_EQ(giving.render(frames[3].second).combined.rgb, keeping.render(frames[3].second).combined.rgb) << what;
        EXPECT_EQ(giving.voxelsReleased(), cpu) << what;
    }
}

// Block summaries (OpenClOptions::block_summaries): where a block of 8³ cells lies wholly in
// the dilated set, the packet kernel's single-level variant takes its cells' masks as the
// block's union and reads no cell bytes. A fog of noise at its ramp's start in half the volume
// (every cell's mask differs, every distance 0) and blobs in the other half (distances > 0):
// every frame is bit for bit the frame that reads each cell's bytes.
TEST(OpenClRenderer, BlockSummariesChangeNoFrame) {
    REQUIRE_OPENCL();
    for (const SampleType type : {SampleType::UInt16, SampleType::UInt8}) {
        Volume v;
        v.size = {75, 67, 41};
        v.spacing_um = {0.25, 0.25, 0.6};
        v.sample_type = type;
        const double peak = type == SampleType::UInt8 ? 250 : 4000;
        std::uint32_t seed = 12345;
        for (int c = 0; c < 3; ++c) {
            Channel ch;
            ch.name = fmt::format("c{}", c);
            ch.voxels.resize(v.voxelCount());
            for (int z = 0; z < v.size[2]; ++z)
                for (int y = 0; y < v.size[1]; ++y)
                    for (int x = 0; x < v.size[0]; ++x) {
                        seed = seed * 1664525u + 1013904223u;
                        const double noise = double(seed >> 8) / double(1u << 24);
                        const double fog = c == 0 && x < 36 ? 0.2 + 0.16 * noise : 0.0;
                        const double dx = x - 50 - 6 * c, dy = y - 30 - 5 * c, dz = 2.5 * (z - 20);
                        const double blob = std::exp(-(dx * dx + dy * dy + dz * dz) / 40);
                        ch.voxels[v.index(x, y, z)] = std::uint16_t(peak * std::max(fog, blob));
                    }
            v.channels.push_back(std::move(ch));
        }
        Scene scene = rampScene(3, {0.1 * peak, peak}, 0.5, 61, 47);
        // The ramps start inside the window (from the window's start, every value reads the
        // ramp's second entry and may show), at 0.28 peak: inside the fog's range.
        for (ChannelSettings& ch : scene.channels) ch.transfer.from = 0.2;
        scene.render.step_um = 0.15;
        scene.lighting.shading = true;
        const auto e = v.extentUm();
        scene.camera.eye = Vec3{0.4 * e[0], -1.1 * e[1], 2.2 * e[2]};
        scene.camera.look_at = Vec3{0.5 * e[0], 0.5 * e[1], 0.5 * e[2]};
        std::vector<std::pair<std::string, Scene>> scenes{{"composite", scene}};
        for (RenderMode mode : {RenderMode::Mip, RenderMode::Additive, RenderMode::Iso}) {
            Scene other = scene;
            other.render.mode = mode;
            for (ChannelSettings& ch : other.channels) ch.iso_value = 0.3 * peak;  // inside the fog's range
            scenes.emplace_back(renderModeName(mode), other);
        }
        Scene pre = scene;
        pre.render.classification = Classification::Pre;
        scenes.emplace_back("pre-classified", pre);
        // Level of detail near (levels 0 and up classified), then from afar: that frame is cast
        // on one coarser level, whose own summaries it must read, not level 0's.
        Scene near = scene;
        near.render.lod = true;
        near.render.lod_bias = 2;
        scenes.emplace_back("near, level of detail", near);
        Scene far = scene;
        far.camera.eye = Vec3{0.5 * e[0], 0.5 * e[1], -1.9 * e[2]};
        far.render.lod = true;
        far.render.lod_bias = 2;
        scenes.emplace_back("far, one coarser level", far);

        OpenClOptions o;
        o.device = testDevice();
        o.kernel = RayKernel::Packet;
        o.block_summary_min_bytes = 1;  // this small volume's levels too
        OpenClRenderer summarised(v, o);
        o.block_summaries = false;
        OpenClRenderer cell_by_cell(v, o);
        for (const auto& [name, sc] : scenes) {
            const std::string what = fmt::format("{}, {}", sampleTypeName(type), name);
            const RenderSetup setup = resolveScene(sc, v);
            expectTheSameFrame(summarised.render(setup), cell_by_cell.render(setup), what);
            const FrameTimes& frame = summarised.lastFrame();
            EXPECT_GT(frame.uniform_blocks, 0u) << what << ": no block is wholly inside the dilated set";
            EXPECT_LT(frame.uniform_blocks, frame.summary_blocks) << what << ": every block is";
            EXPECT_EQ(cell_by_cell.lastFrame().uniform_blocks, 0u) << what;
            if (name == std::string("far, one coarser level")) {
                EXPECT_GT(frame.first_level, 0) << what;
            }
        }
    }
}

// The kernels address samples with unsigned 32-bit offsets (a 2048×2048×171×3 stack has 2.2·10^9
// bricked samples). A small volume placed past 2^31 in the voxel buffer (the pages before it are
// never touched) renders every frame as at offset 0: both kernels, both layouts, lod's levels
// after it, iso surfaces' bisection, rows read back from the bricks, and a brick cache's stand-in.
TEST(OpenClRenderer, SamplesPastTwoToTheThirtyFirstAreAddressedAsAnyOthers) {
    REQUIRE_OPENCL();
    // Each layout, and the first through a brick cache (a budget that leaves level 0 off).
    std::vector<std::pair<BrickedVariant, std::uint64_t>> variants;
    for (const BrickedVariant& variant : kBrickedVariants) variants.emplace_back(variant, 0);
    variants.emplace_back(kBrickedVariants[0], 100 * 1024);
    for (const auto& [variant, budget] : variants) {
        const std::string what = variant.name() + (budget ? ", through a brick cache" : "");
        const Volume original = blobs(variant.channels, variant.type);
        Volume released = original;
        const auto frames = framesThatReadTheBricks(original, variant);
        OpenClOptions o = brickedOptions(variant);
        o.device_budget_bytes = budget;
        OpenClRenderer at_zero(original, o);
        o.leading_voxel_samples = 0xc0000000ull;  // 3 · 2^30
        OpenClRenderer past(released, o);
        past.allowReleasingVoxels(released);
        const bool cached = budget != 0;
        for (const auto& [name, setup] : frames) {
            expectTheSameFrame(past.render(setup), at_zero.render(setup), what + ", " + name);
            EXPECT_EQ(past.finestLevel(), at_zero.finestLevel()) << what << ", " << name;
            EXPECT_EQ(past.brickCache() != nullptr, at_zero.brickCache() != nullptr) << what << ", " << name;
            if (!cached) {
                EXPECT_EQ(past.finestLevel(), 0) << what << ", " << name;
            }
        }
        if (cached) {
            EXPECT_GT(past.finestLevel(), 0) << what << ": the budget left level 0 off the device";
        }
    }
}

TEST(OpenClRenderer, TheLoadedVoxelsStayWhereTheBricksAreNotAllOfLevelZero) {
    REQUIRE_OPENCL();
    const Volume original = blobs(3, SampleType::UInt16);
    Scene scene = rampScene(3, {100, 4000}, 0.4, 45, 31);
    const RenderSetup setup = resolveScene(scene, original);
    for (const bool cache : {false, true}) {
        Volume v = original;
        OpenClOptions o;
        o.device = testDevice();
        o.device_budget_bytes = 100 * 1024;  // level 1 fits, level 0 does not (test above)
        o.brick_cache = cache;
        OpenClRenderer capped(v, o);
        capped.allowReleasingVoxels(v);
        const RenderResult result = capped.render(setup);
        EXPECT_GT(capped.finestLevel(), 0);
        EXPECT_FALSE(capped.voxelsReleased()) << "cache " << cache;
        for (int l = 0; l < 3; ++l)
            EXPECT_EQ(v.channels[std::size_t(l)].voxels, original.channels[std::size_t(l)].voxels) << "cache " << cache;
    }
    Volume v = original;
    OpenClOptions o;
    o.device = testDevice();
    OpenClRenderer r(v, o);
    const Volume other = original;
    EXPECT_THROW(r.allowReleasingVoxels(const_cast<Volume&>(other)), Error);
}

// A volume of whole 16-cell bricks (128×96×48 cells), 3 channels: blobs spread through it, a
// flat block (homogeneous cells) and empty space (bricks to skip), at 0.3×0.3×0.9 µm.
Volume brickCacheVolume(int channels = 3, SampleType type = SampleType::UInt16) {
    const double peak = type == SampleType::UInt8 ? 250 : 4000;
    return test::makeVolume({129, 97, 49}, {0.3, 0.3, 0.9}, channels,
                      [peak](int c, int x, int y, int z) {
                          double value = x > 100 && y > 70 && z < 20 ? 0.5 : 0.0;
                          for (int b = 0; b < 6; ++b) {
                              const double cx = 12 + 19.0 * b + 4 * c, cy = 15 + 13.0 * ((b + c) % 5),
                                           cz = 8 + 7.0 * ((b * 2 + c) % 5);
                              const double d2 = (x - cx) * (x - cx) + (y - cy) * (y - cy) + 9 * (z - cz) * (z - cz);
                              value = std::max(value, std::exp(-d2 / 40));
                          }
                          return int(peak * value);
                      },
                      type);
}

double meanDifference(const Image& a, const Image& b) {
    double sum = 0;
    for (std::size_t i = 0; i < a.rgb.size(); ++i) sum += std::fabs(a.rgb[i] - b.rgb[i]);
    return sum / double(a.rgb.size());
}

// Larger than the device, with the brick cache (issue 12 part 3): once every brick a frame
// wants is resident, the frame is the uncapped frame bit for bit, whichever mode, camera and
// accelerations; the same view again needs no loads.
TEST(OpenClRenderer, TheBrickCacheRendersTheUncappedFrameOnceEveryWantedBrickIsResident) {
    REQUIRE_OPENCL();
    const Volume v = brickCacheVolume();
    Scene scene = rampScene(3, {300, 4000}, 0.5, 48, 40);
    // Opacity from a tenth into the window: the blobs' tails and the zeros are transparent, so
    // bricks far from the blobs are empty (a ramp from the window's bottom reaches every cell).
    for (ChannelSettings& ch : scene.channels) ch.transfer.from = 0.1;
    scene.render.step_um = 0.2;
    scene.render.opacity_unit_um = 0.3;
    scene.lighting.shading = true;
    const auto e = v.extentUm();
    struct Viewpoint {
        const char* name;
        Vec3 eye, look_at;
    };
    const Viewpoint views[] = {{"inside", {0.3 * e[0], 0.4 * e[1], 0.5 * e[2]}, {0.9 * e[0], 0.7 * e[1], 0.6 * e[2]}},
                          {"outside", {0.5 * e[0], -1.2 * e[1], 1.5 * e[2]}, {0.5 * e[0], 0.5 * e[1], 0.5 * e[2]}}};
    // The per-ray kernel, and packets of 8 and of 16 rays.
    for (const auto& [kernel, lanes] : {std::pair{RayKernel::PerRay, 0}, {RayKernel::Packet, 8}, {RayKernel::Packet, 16}})
    for (const Viewpoint& view : views)
        for (RenderMode mode : {RenderMode::Composite, RenderMode::Mip, RenderMode::Additive})
            for (unsigned accelerations : {0xffu, 0u}) {
                const std::string what = fmt::format("{} kernel ({} lanes), {}, {}, accelerations {}", rayKernelName(kernel),
                                                     lanes, view.name, renderModeName(mode), accelerations ? "on" : "off");
                scene.camera.eye = view.eye;
                scene.camera.look_at = view.look_at;
                scene.camera.fov_deg = 70;
                scene.render.mode = mode;
                const RenderSetup setup = resolveScene(scene, v);
                OpenClOptions o;
                o.device = testDevice();
                o.kernel = kernel;
                o.packet_lanes = lanes;
                OpenClRenderer uncapped(v, o);
                uncapped.setAccelerations(accelerations ? o.accelerations : 0u);
                const RenderResult full = uncapped.render(setup);
                EXPECT_EQ(uncapped.brickCache(), nullptr) << what;
                // The volume needs about 6.0 MB with its masks and field: 5.6 MB leave level 0
                // off the device but hold all 144 bricks' slots (4.2 MB) beside level 2.
                o.device_budget_bytes = 5600 * 1000;
                OpenClRenderer capped(v, o);
                capped.setAccelerations(accelerations ? o.accelerations : 0u);
                const RenderResult result = capped.render(setup);
                const BrickCacheStats* stats = capped.brickCache();
                ASSERT_NE(stats, nullptr) << what;
                EXPECT_EQ(capped.kernel(), kernel) << what;
                EXPECT_EQ(stats->bricks, 144u) << what;
                EXPECT_GE(stats->slots, 144u) << what;
                EXPECT_GT(capped.finestLevel(), 0) << what;
                // Every brick that shows was loaded before the first pass: one pass.
                EXPECT_EQ(stats->passes, 1) << what;
                EXPECT_GT(stats->wanted, 0u) << what;
                EXPECT_EQ(stats->missed, 0u) << what;
                for (int l = 0; l < 3; ++l) EXPECT_EQ(result.channels[l].rgb, full.channels[l].rgb) << what << " " << l;
                EXPECT_EQ(result.combined.rgb, full.combined.rgb) << what;
                // Slots filled through a staging area (a GPU's way) instead of in place: the same.
                if (accelerations && mode == RenderMode::Composite) {
                    OpenClOptions staged = o;
                    staged.brick_cache_fill_in_place = false;
                    OpenClRenderer through_staging(v, staged);
                    EXPECT_EQ(through_staging.render(setup).combined.rgb, full.combined.rgb) << what << ", staged";
                }
                // The same view again: everything it wants is there.
                const RenderResult again = capped.render(setup);
                EXPECT_EQ(stats->passes, 1) << what;
                EXPECT_EQ(stats->missed, 0u) << what;
                EXPECT_EQ(stats->loaded, 0u) << what;
                EXPECT_EQ(again.combined.rgb, full.combined.rgb) << what;
                // Empty space is not loaded: with skipping on, fewer bricks than all are wanted.
                if (accelerations && mode == RenderMode::Composite) {
                    EXPECT_LT(stats->wanted, stats->bricks) << what;
                }
            }
}

// The same for 8-bit samples, other channel counts and channels kept in planes (the stand-in
// level's layout; slots are always interleaved).
TEST(OpenClRenderer, TheBrickCacheIsExactForEightBitSamplesAndChannelPlanes) {
    REQUIRE_OPENCL();
    struct Variant {
        int channels;
        bool interleave;
        std::uint64_t budget;  // under the volume's need, over the stand-in and every slot
    };
    for (RayKernel kernel : {RayKernel::PerRay, RayKernel::Packet})
    for (const Variant& variant : {Variant{1, true, 1900 * 1000}, Variant{2, false, 2600 * 1000}}) {
        const Volume v = brickCacheVolume(variant.channels, SampleType::UInt8);
        Scene scene = rampScene(variant.channels, {20, 250}, 0.5, 40, 32);
        for (ChannelSettings& ch : scene.channels) ch.transfer.from = 0.1;
        scene.render.step_um = 0.2;
        scene.lighting.shading = true;
        const auto e = v.extentUm();
        scene.camera.eye = Vec3{0.3 * e[0], 0.4 * e[1], 0.5 * e[2]};
        scene.camera.look_at = Vec3{0.9 * e[0], 0.7 * e[1], 0.6 * e[2]};
        scene.camera.fov_deg = 70;
        for (RenderMode mode : {RenderMode::Composite, RenderMode::Mip}) {
            const std::string what = fmt::format("{} kernel, {} channel(s), {}, {}", rayKernelName(kernel),
                                                 variant.channels, variant.interleave ? "interleaved" : "planes",
                                                 renderModeName(mode));
            scene.render.mode = mode;
            const RenderSetup setup = resolveScene(scene, v);
            OpenClOptions o;
            o.device = testDevice();
            o.kernel = kernel;
            o.interleave_channels = variant.interleave;
            const RenderResult full = OpenClRenderer(v, o).render(setup);
            o.device_budget_bytes = variant.budget;
            OpenClRenderer capped(v, o);
            const RenderResult result = capped.render(setup);
            const BrickCacheStats* stats = capped.brickCache();
            ASSERT_NE(stats, nullptr) << what;
            EXPECT_GE(stats->slots, stats->bricks) << what;
            EXPECT_GT(capped.finestLevel(), 0) << what;
            EXPECT_EQ(stats->missed, 0u) << what;
            for (int l = 0; l < variant.channels; ++l)
                EXPECT_EQ(result.channels[l].rgb, full.channels[l].rgb) << what << " " << l;
            EXPECT_EQ(result.combined.rgb, full.combined.rgb) << what;
            double energy = 0;
            for (float x : full.combined.rgb) energy += x;
            EXPECT_GT(energy, 1.0) << what << ": an empty frame proves nothing";
        }
    }
}

// On the shared stacks, capped against uncapped (issue 12 §3's test), with their default
// scenes at 96×80: coloc at 3 MiB holds every brick and gives the uncapped frame bit for bit;
// mesc at 2 MiB holds under half of its bricks and comes closer to the uncapped frame than the
// level that fits the same budget.
TEST(OpenClRenderer, TheBrickCacheOnTheSharedStacks) {
    REQUIRE_OPENCL();
    const Specimen* coloc = specimen("coloc");
    const Specimen* mesc = specimen("mesc");
    if (!coloc || !mesc) GTEST_SKIP() << "real stacks not found in " << TINVIZ_SHARED_DATA_DIR;
    const auto frames = [](const Specimen& s, std::uint64_t budget, bool cache) {
        Scene scene = s.scene;
        scene.render.width = 96;
        scene.render.height = 80;
        const RenderSetup setup = resolveScene(scene, s.volume);
        OpenClOptions o;
        o.device = testDevice();
        o.kernel = RayKernel::PerRay;
        o.device_budget_bytes = budget;
        o.brick_cache = cache;
        OpenClRenderer renderer(s.volume, o);
        RenderResult result = renderer.render(setup);
        const BrickCacheStats* stats = renderer.brickCache();
        return std::make_pair(std::move(result), stats ? std::optional<BrickCacheStats>(*stats) : std::nullopt);
    };
    const auto [coloc_full, coloc_full_stats] = frames(*coloc, 0, true);
    EXPECT_FALSE(coloc_full_stats);
    const auto [coloc_capped, coloc_stats] = frames(*coloc, 3 << 20, true);
    ASSERT_TRUE(coloc_stats);
    EXPECT_EQ(coloc_stats->slots, coloc_stats->bricks);
    EXPECT_EQ(coloc_stats->missed, 0u);
    for (int l = 0; l < 2; ++l) EXPECT_EQ(coloc_capped.channels[l].rgb, coloc_full.channels[l].rgb) << l;
    EXPECT_EQ(coloc_capped.combined.rgb, coloc_full.combined.rgb);

    const auto [mesc_full, mesc_full_stats] = frames(*mesc, 0, true);
    const auto [mesc_cached, mesc_stats] = frames(*mesc, 2 << 20, true);
    const auto [mesc_level, mesc_level_stats] = frames(*mesc, 2 << 20, false);
    ASSERT_TRUE(mesc_stats);
    EXPECT_FALSE(mesc_level_stats);
    EXPECT_LT(2 * mesc_stats->slots, mesc_stats->bricks);
    EXPECT_GT(mesc_stats->missed, 0u);
    const double cached_error = meanDifference(mesc_cached.combined, mesc_full.combined);
    const double level_error = meanDifference(mesc_level.combined, mesc_full.combined);
    EXPECT_GT(cached_error, 0.0);
    EXPECT_LT(cached_error, 0.8 * level_error);
}

// A cache too small for what the frame wants: it fills every slot, nearest the eye first, and
// the frame lies between the level that stands in and the full-resolution one.
TEST(OpenClRenderer, ABrickCacheTooSmallForTheFrameIsFullWhereItCanBe) {
    REQUIRE_OPENCL();
    const Volume v = brickCacheVolume();
    Scene scene = rampScene(3, {300, 4000}, 0.5, 48, 40);
    scene.render.step_um = 0.2;
    scene.lighting.shading = true;
    const auto e = v.extentUm();
    scene.camera.eye = Vec3{0.5 * e[0], -1.2 * e[1], 1.5 * e[2]};
    scene.camera.look_at = Vec3{0.5 * e[0], 0.5 * e[1], 0.5 * e[2]};
    const RenderSetup setup = resolveScene(scene, v);
    OpenClOptions o;
    o.device = testDevice();
    const RenderResult full = OpenClRenderer(v, o).render(setup);
    o.device_budget_bytes = 1500 * 1000;
    OpenClRenderer capped(v, o);
    const RenderResult result = capped.render(setup);
    // Its stand-in's masks, not its distance field (cached frames do not jump by it).
    EXPECT_EQ(capped.lastFrame().levels_classified, 1u);
    EXPECT_EQ(capped.lastFrame().distance_fields_computed, 0u);
    const BrickCacheStats* stats = capped.brickCache();
    ASSERT_NE(stats, nullptr);
    EXPECT_LT(stats->slots, stats->wanted);
    EXPECT_EQ(stats->resident, stats->slots) << "a slot was left empty";
    EXPECT_EQ(stats->missed, stats->wanted - stats->slots);
    // The level standing in, alone (no cache), with the same budget.
    o.brick_cache = false;
    o.device_budget_bytes = 1500 * 1000 / 4;
    OpenClRenderer stand_in(v, o);
    const RenderResult coarse = stand_in.render(setup);
    EXPECT_EQ(stand_in.finestLevel(), capped.finestLevel());
    const double cached_error = meanDifference(result.combined, full.combined);
    const double coarse_error = meanDifference(coarse.combined, full.combined);
    EXPECT_GT(cached_error, 0.0) << "a cache smaller than the frame cannot give the full frame";
    EXPECT_LT(cached_error, 0.8 * coarse_error) << "the cached bricks did not bring the frame closer";
    // After another view, forgetting the cache gives what a new renderer gives (animations
    // call it before each frame, so that a resumed run renders the same pixels).
    Scene other = scene;
    other.camera.eye = Vec3{1.6 * e[0], 0.5 * e[1], 0.2 * e[2]};
    capped.render(resolveScene(other, v));
    capped.forgetCachedBricks();
    EXPECT_EQ(capped.render(setup).combined.rgb, result.combined.rgb);
    // A level-of-detail frame (the viewer's previews) renders from the stand-in alone, without
    // setting the levels up again; the next frame goes through the cache as before.
    Scene preview = scene;
    preview.render.lod = true;
    const RenderResult lod = capped.render(resolveScene(preview, v));
    EXPECT_EQ(capped.brickCache(), nullptr);
    EXPECT_GT(meanDifference(lod.combined, full.combined), 0.0);
    // It jumps by the stand-in's field: computed now, under the same classification.
    EXPECT_EQ(capped.lastFrame().levels_classified, 0u);
    EXPECT_EQ(capped.lastFrame().distance_fields_computed, 1u);
    // The cached frame with the field there is the frame without it.
    EXPECT_EQ(capped.render(setup).combined.rgb, result.combined.rgb);
    EXPECT_NE(capped.brickCache(), nullptr);
    EXPECT_EQ(capped.lastFrame().distance_fields_computed, 0u);
    // The level-of-detail frame again: nothing to compute, and the same frame.
    EXPECT_EQ(capped.render(resolveScene(preview, v)).combined.rgb, lod.combined.rgb);
    EXPECT_EQ(capped.lastFrame().distance_fields_computed, 0u);
    // A stand-in's field computed under a classification that shows only the blobs' cores, then
    // one that shows more, seen from a corner: the cached frame reads none of the field that
    // said those cells were free space, and is a fresh renderer's frame (a stale field there
    // changes it, checked).
    Scene across = scene;
    across.camera.eye = Vec3{-0.3 * e[0], -0.3 * e[1], 1.3 * e[2]};
    across.camera.look_at = Vec3{0.9 * e[0], 0.85 * e[1], 0.2 * e[2]};
    for (ChannelSettings& ch : across.channels) ch.transfer.from = 0.1;  // (from 0, every cell may show)
    Scene cores = across;
    for (ChannelSettings& ch : cores.channels) ch.window = std::array<double, 2>{2500, 4000};
    Scene cores_preview = cores;
    cores_preview.render.lod = true;
    OpenClOptions cached_options = o;
    cached_options.brick_cache = true;
    cached_options.device_budget_bytes = 1500 * 1000;
    OpenClRenderer r(v, cached_options);
    r.render(resolveScene(cores, v));
    r.render(resolveScene(cores_preview, v));
    EXPECT_EQ(r.lastFrame().distance_fields_computed, 1u);
    r.forgetCachedBricks();
    const RenderSetup across_setup = resolveScene(across, v);
    const RenderResult across_frame = r.render(across_setup);
    EXPECT_EQ(r.lastFrame().levels_classified, 1u);
    ASSERT_NE(r.brickCache(), nullptr);
    EXPECT_GT(r.brickCache()->missed, 0u);
    OpenClRenderer fresh(v, cached_options);
    const RenderResult fresh_frame = fresh.render(across_setup);
    EXPECT_EQ(across_frame.combined.rgb, fresh_frame.combined.rgb);
    // A budget whose slots would hold under a third of the bricks that show: no cache, the
    // level that fits the whole budget, as with the cache off.
    o.brick_cache = true;
    o.device_budget_bytes = 600 * 1000;
    OpenClRenderer tight(v, o);
    const RenderResult tight_frame = tight.render(setup);
    EXPECT_EQ(tight.brickCache(), nullptr);
    o.brick_cache = false;
    OpenClRenderer tight_uncached(v, o);
    EXPECT_EQ(tight_frame.combined.rgb, tight_uncached.render(setup).combined.rgb);
    EXPECT_EQ(tight.finestLevel(), tight_uncached.finestLevel());
    // With the cache off, the whole budget goes to the level that fits (finer than the stand-in).
    o.device_budget_bytes = 1500 * 1000;
    OpenClRenderer uncached(v, o);
    uncached.render(setup);
    EXPECT_EQ(uncached.brickCache(), nullptr);
    EXPECT_LE(uncached.finestLevel(), capped.finestLevel());
}

TEST(OpenClHost, AVolumeNoLevelOfWhichFitsIsAClearError) {
    REQUIRE_OPENCL();
    // A buffer cap below even the coarsest level stands in for a tiny device: the renderer must
    // refuse with the sizes, not crash or fail inside the driver.
    OpenClOptions o;
    o.device = testDevice();
    o.max_buffer_bytes = 4 * 1024;
    const Volume v = blobs(5, SampleType::UInt16);  // coarsest level 5×4×17 padded 8×8×24 × 5 × 2 bytes
    try {
        OpenClRenderer r(v, o);
        FAIL() << "an oversized volume was accepted";
    } catch (const Error& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find("on the device even at its coarsest level"), std::string::npos) << what;
        EXPECT_NE(what.find("per buffer"), std::string::npos) << what;
        EXPECT_NE(what.find("use --backend reference, or crop the volume"), std::string::npos) << what;
        EXPECT_EQ(what.find('\n'), std::string::npos) << "one line: " << what;
    }
    // The budget refuses the same way.
    o.max_buffer_bytes = 0;
    o.device_budget_bytes = 1024;
    EXPECT_THROW(OpenClRenderer(v, o), Error);
}

}  // namespace
