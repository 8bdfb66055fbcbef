// Render modes and clipping (issue 11): what each mode computes, checked against values worked
// out here — a maximum projection computed from the voxels, an additive sum, a surface's
// radius — and clipping's three promises (a crop box around everything changes nothing, one
// around nothing leaves the background, a plane through the middle removes one half). Both
// casters are held to each; the conformance matrix (opencl_test.cpp) holds the kernels to the
// reference in every mode, clipped and not.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <numeric>

#include <fmt/format.h>

#include "host/error.h"
#include "host/io/stack_loader.h"
#include "host/opencl/opencl_renderer.h"
#include "reference/reference_caster.h"
#include "tests/support/test_opencl.h"
#include "tests/support/test_volumes.h"

namespace tinviz {
namespace {

namespace fs = std::filesystem;

// A ball in every channel, centred in an odd-sized volume (so it is mirror-symmetric about the
// volume's middle planes), falling off linearly from 200 at the centre to 0 at radius R.
constexpr double kBallRadius = 7.0;  // voxels
Volume ball(int channels = 1) {
    return test::makeVolume({25, 25, 25}, {0.4, 0.4, 0.4}, channels, [](int c, int x, int y, int z) {
        const double r = std::sqrt(double((x - 12) * (x - 12) + (y - 12) * (y - 12) + (z - 12) * (z - 12)));
        return int(std::lround(std::max(0.0, 200.0 * (1 - r / kBallRadius)) * (c == 0 ? 1.0 : 0.7)));
    });
}

// Looking along +z from far away through a tiny field of view: rays are nearly parallel, and
// the image spans `span_um` at the volume's middle.
Scene parallelView(const Volume& v, int width, int height, double span_um) {
    const auto e = v.extentUm();
    Scene s;
    s.render.width = width;
    s.render.height = height;
    s.render.termination_tau = 0;
    const double distance = 1e4;
    s.camera.eye = Vec3{0.5 * e[0], 0.5 * e[1], 0.5 * e[2] - distance};
    s.camera.look_at = Vec3{0.5 * e[0], 0.5 * e[1], 0.5 * e[2]};
    s.camera.fov_deg = 2 * std::atan(0.5 * span_um / distance) * 180 / M_PI;
    for (int c = 0; c < int(v.channels.size()); ++c) {
        ChannelSettings ch;
        ch.window = std::array<double, 2>{0, 255};
        ch.transfer.from = 0.0;  // every value above the window's bottom counts
        s.channels.push_back(ch);
    }
    return s;
}

// Renders with the reference and, where OpenCL is available, the packet and per-ray kernels.
std::vector<std::pair<std::string, RenderResult>> renderAll(const Volume& v, const RenderSetup& setup) {
    std::vector<std::pair<std::string, RenderResult>> out;
    out.emplace_back("reference", renderReference(v, setup));
    if (test::openClUnavailable().empty())
        for (RayKernel k : {RayKernel::PerRay, RayKernel::Packet}) {
            OpenClOptions o;
            o.device = test::testDevice();
            o.kernel = k;
            OpenClRenderer renderer(v, o);
            out.emplace_back(std::string("opencl ") + rayKernelName(k), renderer.render(setup));
        }
    return out;
}

int litPixels(const Image& image, int x0, int x1) {
    int n = 0;
    for (int y = 0; y < image.height; ++y)
        for (int x = x0; x < x1; ++x) {
            const float* p = image.pixel(x, y);
            n += p[0] + p[1] + p[2] > 1e-3f ? 1 : 0;
        }
    return n;
}

TEST(Clipping, ACropBoxHoldingTheWholeVolumeChangesNothing) {
    const Volume v = ball(2);
    Scene s = parallelView(v, 40, 36, 12);
    s.camera.fov_deg = 40;  // perspective: rays cross the box's faces at every angle
    s.camera.eye = Vec3{-3, -2, -8};
    const RenderSetup plain = resolveScene(s, v);
    s.render.crop = std::array<double, 6>{-5, -5, -5, 50, 50, 50};
    const RenderSetup cropped = resolveScene(s, v);
    const auto a = renderAll(v, plain), b = renderAll(v, cropped);
    for (std::size_t i = 0; i < a.size(); ++i) {
        EXPECT_EQ(a[i].second.combined.rgb, b[i].second.combined.rgb) << a[i].first;
        for (int c = 0; c < 2; ++c) EXPECT_EQ(a[i].second.channels[c].rgb, b[i].second.channels[c].rgb) << a[i].first;
        EXPECT_GT(litPixels(a[i].second.combined, 0, 40), 100) << a[i].first << ": the frame shows nothing";
    }
}

TEST(Clipping, ACropBoxHoldingNothingGivesTheBackground) {
    const Volume v = ball();
    Scene s = parallelView(v, 32, 32, 12);
    s.render.background = {0.1f, 0.2f, 0.3f};
    s.render.crop = std::array<double, 6>{20, 20, 20, 30, 30, 30};  // beyond the volume's 9.6 µm
    for (const auto& [name, result] : renderAll(v, resolveScene(s, v)))
        for (std::size_t i = 0; i < result.combined.rgb.size(); i += 3) {
            ASSERT_FLOAT_EQ(result.combined.rgb[i], 0.1f) << name;
            ASSERT_FLOAT_EQ(result.combined.rgb[i + 1], 0.2f) << name;
            ASSERT_FLOAT_EQ(result.combined.rgb[i + 2], 0.3f) << name;
        }
}

TEST(Clipping, APlaneThroughTheMiddleRemovesExactlyOneHalf) {
    const Volume v = ball();
    const auto e = v.extentUm();
    for (RenderMode mode : {RenderMode::Composite, RenderMode::Mip, RenderMode::Iso}) {
        Scene s = parallelView(v, 48, 48, 10);
        s.render.mode = mode;
        s.channels[0].iso_value = 40;  // a surface at 0.8 of the ball's radius
        const auto whole = renderAll(v, resolveScene(s, v));
        s.render.clip_planes = {{Vec3{0.5 * e[0], 0.5 * e[1], 0.5 * e[2]}, Vec3{1, 0, 0}}};  // keeps x ≥ middle
        const auto half = renderAll(v, resolveScene(s, v));
        for (std::size_t i = 0; i < whole.size(); ++i) {
            const std::string what = fmt::format("{} {}", whole[i].first, renderModeName(mode));
            const Image& w = whole[i].second.combined;
            const Image& h = half[i].second.combined;
            const int left = litPixels(w, 0, 24), right = litPixels(w, 24, 48);
            ASSERT_GT(right, 100) << what;
            EXPECT_EQ(left, right) << what << ": the ball and the view are symmetric";
            EXPECT_EQ(litPixels(h, 0, 24), 0) << what << ": the removed half still shows";
            EXPECT_EQ(litPixels(h, 24, 48), right) << what;
            // The kept half's rays never cross the plane: the same samples, the same pixels.
            for (int y = 0; y < 48; ++y)
                for (int x = 24; x < 48; ++x)
                    for (int c = 0; c < 3; ++c) ASSERT_EQ(h.pixel(x, y)[c], w.pixel(x, y)[c]) << what;
        }
    }
}

TEST(RenderModes, AdditiveSumsColourTimesOpacityOverTheSamples) {
    // A uniform volume: every sample has the same opacity, so the sum is samples × α × colour.
    const Volume v = test::makeVolume({9, 9, 9}, {0.5, 0.5, 0.5}, 1, [](int, int, int, int) { return 100; });
    Scene s = parallelView(v, 8, 8, 2);
    s.render.mode = RenderMode::Additive;
    s.channels[0].color = Rgb{1.0f, 0.5f, 0.25f};
    const RenderSetup setup = resolveScene(s, v);
    const float origin[3] = {2.0f, 2.0f, -5.0f}, dir[3] = {0, 0, 1};
    const RayResult ray = castReferenceRay(v, setup, origin, dir);
    const float alpha = tz_lookup(setup.tables.data() + setup.params.channels[0].lut_offset, setup.params.channels[0].lut_size,
                                  tz_window(100.0f, 0.0f, 255.0f));
    ASSERT_GT(alpha, 0.0f);
    ASSERT_EQ(ray.samples, 17);  // z from 0 to 4 µm in steps of 0.25 µm
    EXPECT_NEAR(ray.composite[0], 17 * alpha * 1.0f, 1e-5);
    EXPECT_NEAR(ray.composite[1], 17 * alpha * 0.5f, 1e-5);
    EXPECT_NEAR(ray.composite[2], 17 * alpha * 0.25f, 1e-5);
    EXPECT_FLOAT_EQ(ray.tau[0], 1.0f) << "additive does not occlude";
}

TEST(RenderModes, IsoSurfaceOfABallHasTheRadiusOfItsValue) {
    // The ball falls off linearly: value 100 lies at half its radius.
    const Volume v = ball();
    Scene s = parallelView(v, 64, 64, 8);  // 0.125 µm per pixel
    s.render.mode = RenderMode::Iso;
    s.channels[0].iso_value = 100;
    const double radius_um = 0.5 * kBallRadius * 0.4;
    const double expected = M_PI * radius_um * radius_um / (0.125 * 0.125);
    for (const auto& [name, result] : renderAll(v, resolveScene(s, v))) {
        const int lit = litPixels(result.channels[0], 0, 64);
        EXPECT_NEAR(lit, expected, 0.06 * expected) << name;  // a pixel ring of the silhouette
        // The surface is shaded: brightest where it faces the eye (the disc's centre).
        EXPECT_GT(result.channels[0].pixel(32, 32)[0], result.channels[0].pixel(32 + 5, 32)[0]) << name;
    }
}

TEST(RenderModes, MipCountsOnlyWhatTheOpacityTableShows) {
    // Two balls: a bright one (200 at its centre) and a dim one (at most 90). A ramp starting at
    // 100/255 hides the dim one completely; the bright one's maximum is its centre's value.
    const Volume v = test::makeVolume({31, 15, 15}, {0.4, 0.4, 0.4}, 1, [](int, int x, int y, int z) {
        const auto bump = [&](int cx, double peak) {
            const double r = std::sqrt(double((x - cx) * (x - cx) + (y - 7) * (y - 7) + (z - 7) * (z - 7)));
            return std::max(0.0, peak * (1 - r / 6));
        };
        return int(std::lround(std::max(bump(8, 200), bump(22, 90))));
    });
    // 0.4 µm pixels, odd counts: the middle pixel's ray runs through the middle voxel column,
    // and the bright ball's centre column (voxel 8) is pixel 23's.
    Scene s = parallelView(v, 61, 31, 12.4);
    s.render.mode = RenderMode::Mip;
    s.channels[0].transfer.from = 100.0 / 255;
    s.channels[0].color = Rgb{0, 1, 0};
    for (const auto& [name, result] : renderAll(v, resolveScene(s, v))) {
        const Image& image = result.channels[0];
        EXPECT_EQ(litPixels(image, 31, 61), 0) << name << ": the dim ball is below the table's ramp";
        float brightest = 0;
        for (int y = 0; y < 30; ++y)
            for (int x = 0; x < 30; ++x) brightest = std::max(brightest, image.pixel(x, y)[1]);
        EXPECT_NEAR(brightest, 200.0 / 255, 0.01) << name;
        EXPECT_EQ(result.combined.rgb, image.rgb) << name << ": one channel: the combined image is its image";
    }
}

TEST(RenderModes, MipCombinesChannelsByTheirComponentMaximum) {
    const Volume v = ball(2);
    Scene s = parallelView(v, 32, 32, 10);
    s.render.mode = RenderMode::Mip;
    s.channels[0].color = Rgb{1, 1, 0};
    s.channels[1].color = Rgb{0, 1, 1};  // the green component overlaps
    for (const auto& [name, result] : renderAll(v, resolveScene(s, v))) {
        for (std::size_t i = 0; i < result.combined.rgb.size(); ++i)
            ASSERT_FLOAT_EQ(result.combined.rgb[i], std::max(result.channels[0].rgb[i], result.channels[1].rgb[i])) << name;
        EXPECT_GT(litPixels(result.combined, 0, 32), 100) << name;
    }
}

TEST(RenderModes, PreClassificationRefusesMipAndIsoByName) {
    const Volume v = ball();
    Scene s = parallelView(v, 8, 8, 10);
    s.render.classification = Classification::Pre;
    s.render.mode = RenderMode::Additive;
    EXPECT_NO_THROW(resolveScene(s, v));
    for (RenderMode mode : {RenderMode::Mip, RenderMode::Iso}) {
        s.channels[0].mode = mode;
        try {
            resolveScene(s, v);
            ADD_FAILURE() << renderModeName(mode) << " with pre-classification was accepted";
        } catch (const Error& e) {
            EXPECT_NE(std::string(e.what()).find(std::string("mode ") + renderModeName(mode) + " has no meaning with pre-classification"),
                      std::string::npos)
                << e.what();
            EXPECT_NE(std::string(e.what()).find("channel 0"), std::string::npos) << e.what();
        }
    }
}

// The outside oracle (issue 11 §3): seen from far along z through a tiny field of view, a MIP
// channel image is the maximum projection along z of the windowed channel, which this test
// computes from the voxels (bilinear in x and y at each pixel's centre, the maximum over the
// sections).
double correlation(const std::vector<double>& a, const std::vector<double>& b) {
    const double n = double(a.size());
    const double ma = std::accumulate(a.begin(), a.end(), 0.0) / n, mb = std::accumulate(b.begin(), b.end(), 0.0) / n;
    double sab = 0, saa = 0, sbb = 0;
    for (std::size_t i = 0; i < a.size(); ++i) {
        sab += (a[i] - ma) * (b[i] - mb);
        saa += (a[i] - ma) * (a[i] - ma);
        sbb += (b[i] - mb) * (b[i] - mb);
    }
    return sab / std::sqrt(saa * sbb);
}

TEST(RenderModes, MipOfRealStacksIsTheirMaximumProjectionAlongZ) {
    if (const std::string why = test::openClUnavailable(); !why.empty()) GTEST_SKIP() << why;
    const std::string dir = TINVIZ_SHARED_DATA_DIR;
    const std::vector<std::vector<std::string>> stacks = {{dir + "/mesc-spindle-3ch.tif"},
                                                          {dir + "/coloc-green.tif", dir + "/coloc-red.tif"}};
    int checked = 0;
    for (const auto& files : stacks) {
        if (!fs::exists(files[0])) continue;
        const Volume v = loadStacks(files).volume;
        const auto e = v.extentUm();
        const int w = 2 * v.size[0], h = int(std::lround(2.0 * v.size[0] * e[1] / e[0]));
        Scene s = parallelView(v, w, h, e[1]);
        s.render.mode = RenderMode::Mip;
        s.render.width = w;
        s.render.height = h;
        for (auto& ch : s.channels) ch.window.reset();  // the data's own windows
        const RenderSetup setup = resolveScene(s, v);
        OpenClOptions o;
        o.device = test::testDevice();
        OpenClRenderer renderer(v, o);
        const RenderResult result = renderer.render(setup);
        for (int c = 0; c < int(v.channels.size()); ++c) {
            const TzChannelParams& ch = setup.params.channels[c];
            const int strongest = int(std::max_element(ch.color, ch.color + 3) - ch.color);
            std::vector<double> rendered, projected;
            for (int py = 0; py < h; ++py)
                for (int px = 0; px < w; ++px) {
                    // The pixel's centre on the volume's middle section, in voxel units.
                    const double x = (0.5 * e[0] + ((px + 0.5) / w - 0.5) * e[1] * w / h) / v.spacing_um[0];
                    const double y = (0.5 * e[1] + ((py + 0.5) / h - 0.5) * e[1]) / v.spacing_um[1];
                    if (x < 0 || y < 0 || x > v.size[0] - 1 || y > v.size[1] - 1) continue;
                    const int i = std::min(int(x), v.size[0] - 2), j = std::min(int(y), v.size[1] - 2);
                    const double fx = x - i, fy = y - j;
                    double top = 0;
                    for (int z = 0; z < v.size[2]; ++z) {
                        const auto at = [&](int a, int b) { return double(v.at(c, a, b, z)); };
                        const double value = (1 - fy) * ((1 - fx) * at(i, j) + fx * at(i + 1, j)) +
                                             fy * ((1 - fx) * at(i, j + 1) + fx * at(i + 1, j + 1));
                        top = std::max(top, std::clamp((value - ch.window_low) / (ch.window_high - ch.window_low), 0.0, 1.0));
                    }
                    projected.push_back(top);
                    rendered.push_back(result.channels[c].pixel(px, py)[strongest] / ch.color[strongest]);
                }
            ASSERT_GT(projected.size(), std::size_t(w * h / 2));
            const double r = correlation(rendered, projected);
            EXPECT_GE(r, 0.99) << files[0] << " channel " << c;
            RecordProperty(fmt::format("correlation_{}_{}", fs::path(files[0]).stem().string(), c), fmt::format("{:.4f}", r));
            ++checked;
        }
    }
    if (checked == 0) GTEST_SKIP() << "real stacks not found in " << dir;
}

}  // namespace
}  // namespace tinviz
