// Jittered sampling (issue 9 §3): each ray's first sample offset by a per-pixel hash in
// [0, step), identical in both casters.
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "host/opencl/opencl_renderer.h"
#include "reference/reference_caster.h"
#include "tests/support/image_compare.h"
#include "tests/support/test_opencl.h"
#include "tests/support/test_volumes.h"

namespace tinviz {
namespace {

// A soft ball per channel (uint8), the eye outside looking at its centre.
Volume balls() {
    return test::makeVolume({33, 29, 15}, {0.25, 0.25, 0.75}, 2, [](int c, int x, int y, int z) {
        const double d2 = (x - 14 - 4 * c) * (x - 14 - 4 * c) + (y - 14) * (y - 14) + 9.0 * (z - 7) * (z - 7);
        return int(240 * std::exp(-d2 / 60));
    });
}

Scene scene(bool jitter) {
    Scene s;
    s.render.width = 72;
    s.render.height = 64;
    s.render.jitter = jitter;
    s.render.termination_tau = 0;
    s.camera.eye = Vec3{4, 3, -12};
    s.camera.look_at = Vec3{4, 3.5, 5};
    for (int c = 0; c < 2; ++c) {
        ChannelSettings ch;
        ch.window = std::array<double, 2>{0, 255};
        ch.transfer.from = 0.2;
        ch.transfer.max_opacity = 0.6;
        s.channels.push_back(ch);
    }
    return s;
}

TEST(Jitter, OffsetsAreDeterministicUniformAndBelowOneStep) {
    double sum = 0, lo = 1, hi = 0;
    std::set<float> distinct;
    int neighbours_equal = 0;
    for (int y = 0; y < 256; ++y)
        for (int x = 0; x < 256; ++x) {
            const float j = tz_jitter(x, y);
            ASSERT_GE(j, 0.0f);
            ASSERT_LT(j, 1.0f);
            ASSERT_EQ(j, tz_jitter(x, y));
            sum += j;
            lo = std::min(lo, double(j));
            hi = std::max(hi, double(j));
            distinct.insert(j);
            neighbours_equal += j == tz_jitter(x + 1, y);
        }
    const double n = 256.0 * 256.0;
    EXPECT_NEAR(sum / n, 0.5, 0.01);  // uniform: the mean of 65536 draws is 0.5 ± 0.001
    EXPECT_LT(lo, 0.001);
    EXPECT_GT(hi, 0.999);
    EXPECT_GT(double(distinct.size()), 0.99 * n);
    EXPECT_EQ(neighbours_equal, 0);
}

TEST(Jitter, TheReferenceMovesTheFirstSampleByTheOffsetOfTheStep) {
    const Volume v = balls();
    const RenderSetup setup = resolveScene(scene(false), v);
    const float origin[3] = {4, 3.5f, -10};
    const float dir[3] = {0, 0, 1};
    const RayResult plain = castReferenceRay(v, setup, origin, dir);
    const RayResult moved = castReferenceRay(v, setup, origin, dir, 0.25f);
    ASSERT_TRUE(plain.hit);
    EXPECT_FLOAT_EQ(plain.first_t, 10.0f);  // the box's face z = 0
    EXPECT_FLOAT_EQ(moved.first_t, 10.0f + 0.25f * setup.params.step_um);
}

TEST(Jitter, OpenClMatchesTheReferenceAndChangesOnlySamplingNoise) {
    if (const std::string why = test::openClUnavailable(); !why.empty()) GTEST_SKIP() << why;
    const Volume v = balls();
    OpenClOptions options;
    options.device = test::testDevice();
    OpenClRenderer renderer(v, options);
    const RenderSetup jittered = resolveScene(scene(true), v);
    EXPECT_EQ(jittered.params.jitter, 1);
    const RenderResult kernel = renderer.render(jittered);
    const RenderResult reference = renderReference(v, jittered);
    for (int c = 0; c < 2; ++c) {
        const auto cmp = test::compareImages(reference.channels[std::size_t(c)], kernel.channels[std::size_t(c)],
                                             "jitter_channel_" + std::to_string(c));
        EXPECT_TRUE(cmp.passed) << cmp.report;
    }
    const auto cmp = test::compareImages(reference.combined, kernel.combined, "jitter_combined");
    EXPECT_TRUE(cmp.passed) << cmp.report;

    // Reproducible: the same frame twice is the same image.
    EXPECT_EQ(renderer.render(jittered).combined.rgb, kernel.combined.rgb);
    // Against unjittered sampling the image moves by sampling noise only: every pixel changes
    // a little or not at all, and some do change.
    const RenderResult plain = renderer.render(resolveScene(scene(false), v));
    double worst = 0, total = 0;
    for (std::size_t i = 0; i < plain.combined.rgb.size(); ++i) {
        const double d = std::abs(plain.combined.rgb[i] - kernel.combined.rgb[i]);
        worst = std::max(worst, d);
        total += d;
    }
    EXPECT_GT(total, 0.0);
    EXPECT_LT(worst, 12.0 / 255);
    EXPECT_LT(total / double(plain.combined.rgb.size()), 1.0 / 255);
}

}  // namespace
}  // namespace tinviz
