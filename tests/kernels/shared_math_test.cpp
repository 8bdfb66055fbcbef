// Analytic tests of the maths in kernels/tinviz_shared.h, which the reference and the kernels
// share: a bug here would be invisible to a kernel-versus-reference comparison.
#include <gtest/gtest.h>

#include <algorithm>
#include <cfenv>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include "tinviz_shared.h"

namespace {

// Vertex local coordinates in the paper's labels v0..v7.
constexpr float kVertex[8][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1},
                                 {1, 0, 1}, {0, 1, 1}, {1, 1, 0}, {1, 1, 1}};
constexpr float kValues[8] = {0.1f, 0.9f, 0.35f, 0.6f, 0.05f, 0.75f, 0.5f, 0.2f};

TEST(Trilinear, ReproducesVertexValues) {
    for (int n = 0; n < 8; ++n)
        EXPECT_FLOAT_EQ(tz_trilinear(kValues, kVertex[n][0], kVertex[n][1], kVertex[n][2]), kValues[n])
            << "vertex v" << n;
}

TEST(Trilinear, IsLinearAlongEveryEdge) {
    // The 12 edges as vertex pairs (a, b) that differ in one coordinate.
    const int edges[12][2] = {{0, 1}, {2, 6}, {3, 4}, {5, 7}, {0, 2}, {1, 6},
                              {3, 5}, {4, 7}, {0, 3}, {1, 4}, {2, 5}, {6, 7}};
    for (const auto& e : edges) {
        for (float t : {0.0f, 0.25f, 0.5f, 0.8f, 1.0f}) {
            float p[3];
            for (int a = 0; a < 3; ++a) p[a] = kVertex[e[0]][a] * (1 - t) + kVertex[e[1]][a] * t;
            const float expected = kValues[e[0]] * (1 - t) + kValues[e[1]] * t;
            EXPECT_NEAR(tz_trilinear(kValues, p[0], p[1], p[2]), expected, 1e-6f)
                << "edge v" << e[0] << "-v" << e[1] << " t=" << t;
        }
    }
}

TEST(Trilinear, AnalyticGradientMatchesFiniteDifferences) {
    // The field is linear along each axis for fixed other coordinates, so central differences
    // are exact up to rounding.
    const float h = 1e-3f;
    for (float x : {0.1f, 0.5f, 0.77f})
        for (float y : {0.2f, 0.63f})
            for (float z : {0.05f, 0.5f, 0.9f}) {
                float g[3];
                tz_trilinear_gradient(kValues, x, y, z, g);
                const float fd[3] = {
                    (tz_trilinear(kValues, x + h, y, z) - tz_trilinear(kValues, x - h, y, z)) / (2 * h),
                    (tz_trilinear(kValues, x, y + h, z) - tz_trilinear(kValues, x, y - h, z)) / (2 * h),
                    (tz_trilinear(kValues, x, y, z + h) - tz_trilinear(kValues, x, y, z - h)) / (2 * h)};
                for (int a = 0; a < 3; ++a)
                    EXPECT_NEAR(g[a], fd[a], 2e-3f) << "axis " << a << " at " << x << "," << y << "," << z;
            }
}

TEST(Trilinear, HomogeneousCellHasNoGradient) {
    const float v[8] = {3, 3, 3, 3, 3, 3, 3, 3};
    float g[3];
    tz_trilinear_gradient(v, 0.3f, 0.6f, 0.2f, g);
    EXPECT_EQ(g[0], 0.0f);
    EXPECT_EQ(g[1], 0.0f);
    EXPECT_EQ(g[2], 0.0f);
}

TEST(RayBox, HitFromOutsideInsideAndMiss) {
    const float box[3] = {10, 20, 30};
    float t0, t1;
    const float outside[3] = {5, 10, -10}, along_z[3] = {0, 0, 1};
    ASSERT_TRUE(tz_intersect_box(outside, along_z, box, &t0, &t1));
    EXPECT_FLOAT_EQ(t0, 10);
    EXPECT_FLOAT_EQ(t1, 40);

    const float inside[3] = {5, 10, 12};
    ASSERT_TRUE(tz_intersect_box(inside, along_z, box, &t0, &t1));
    EXPECT_LT(t0, 0);  // the caller starts at the eye
    EXPECT_FLOAT_EQ(t1, 18);

    const float beside[3] = {-1, 10, -10};
    EXPECT_FALSE(tz_intersect_box(beside, along_z, box, &t0, &t1));

    const float diagonal[3] = {1 / std::sqrt(3.0f), 1 / std::sqrt(3.0f), 1 / std::sqrt(3.0f)};
    const float corner[3] = {-1, -1, -1};
    ASSERT_TRUE(tz_intersect_box(corner, diagonal, box, &t0, &t1));
    EXPECT_NEAR(t0, std::sqrt(3.0f), 1e-5f);
    EXPECT_NEAR(t1, 11 * std::sqrt(3.0f), 1e-4f);  // leaves through x = 10
}

TEST(Classification, WindowAndTableLookup) {
    EXPECT_FLOAT_EQ(tz_window(150, 100, 200), 0.5f);
    EXPECT_FLOAT_EQ(tz_window(50, 100, 200), 0.0f);
    EXPECT_FLOAT_EQ(tz_window(250, 100, 200), 1.0f);
    const float table[5] = {0.0f, 0.1f, 0.4f, 0.5f, 1.0f};
    EXPECT_FLOAT_EQ(tz_lookup(table, 5, 0.0f), 0.0f);
    EXPECT_FLOAT_EQ(tz_lookup(table, 5, 0.5f), 0.4f);    // a node
    EXPECT_FLOAT_EQ(tz_lookup(table, 5, 0.625f), 0.45f); // halfway between nodes 2 and 3
    EXPECT_FLOAT_EQ(tz_lookup(table, 5, 1.0f), 1.0f);
}

TEST(Classification, OpacityCorrectionForStepLength) {
    // Two half steps must transmit what one full step does.
    const float a = 0.3f;
    const float half = tz_correct_opacity(a, 0.5f);
    EXPECT_NEAR((1 - half) * (1 - half), 1 - a, 1e-6f);
    EXPECT_FLOAT_EQ(tz_correct_opacity(a, 1.0f), a);
    EXPECT_EQ(tz_correct_opacity(0.0f, 0.7f), 0.0f);
    EXPECT_EQ(tz_correct_opacity(1.0f, 0.7f), 1.0f);
}

TEST(Shading, LightAtTheEye) {
    const float dir[3] = {0, 0, 1};
    float factor, spec;
    const float facing[3] = {0, 0, -5};  // gradient along the ray: surface faces the lamp
    tz_phong(facing, dir, 0.2f, 0.7f, 0.4f, 10, 0.0f, &factor, &spec);
    EXPECT_FLOAT_EQ(factor, 0.9f);
    EXPECT_FLOAT_EQ(spec, 0.4f);
    const float grazing[3] = {3, 0, 0};  // surface seen edge-on
    tz_phong(grazing, dir, 0.2f, 0.7f, 0.4f, 10, 0.0f, &factor, &spec);
    EXPECT_FLOAT_EQ(factor, 0.2f);
    EXPECT_FLOAT_EQ(spec, 0.0f);
    const float oblique[3] = {1, 0, 1};  // 45°
    tz_phong(oblique, dir, 0.2f, 0.7f, 0.4f, 2, 0.0f, &factor, &spec);
    EXPECT_NEAR(factor, 0.2f + 0.7f / std::sqrt(2.0f), 1e-6f);
    EXPECT_NEAR(spec, 0.4f * 0.5f, 1e-6f);
    const float none[3] = {0, 0, 0};  // homogeneous: full diffuse, no highlight
    tz_phong(none, dir, 0.2f, 0.7f, 0.4f, 2, 0.0f, &factor, &spec);
    EXPECT_FLOAT_EQ(factor, 0.9f);
    EXPECT_FLOAT_EQ(spec, 0.0f);
}

TEST(Shading, IntegerPowerBySquaring) {
    for (int n : {0, 1, 2, 5, 20, 64, 255})
        for (float x : {0.0f, 0.3f, 0.9f, 1.0f})
            EXPECT_NEAR(tz_pow_int(x, n), std::pow(x, float(n)), 1e-6f * (1 + std::pow(x, float(n)))) << x << "^" << n;
}

// Below TzRenderParams.specular_floor the highlight is 0; from it up, tz_pow_int and the term
// never pass through a subnormal float (the floating-point underflow flag stays clear), and
// the floor is the first cos θ where that holds.
TEST(Shading, TheSpecularFloorIsWhereTheHighlightIsANormalFloat) {
    const float smallest = std::numeric_limits<float>::min();
    for (const auto& [specular, n] : std::vector<std::pair<float, int>>{
             {0.25f, 20}, {0.4f, 10}, {1.0f, 1}, {1.0f, 255}, {0.01f, 64}, {3.0f, 30}, {0.5f, 3}}) {
        SCOPED_TRACE(testing::Message() << "specular " << specular << ", shininess " << n);
        const float floor = tz_specular_floor(specular, n);
        ASSERT_GT(floor, 0.0f);
        ASSERT_LT(floor, 1.0f);
        EXPECT_GE(tz_pow_int(floor, n), smallest);
        EXPECT_GE(specular * tz_pow_int(floor, n), smallest);
        const float below = std::nextafter(floor, 0.0f);
        EXPECT_TRUE(tz_pow_int(below, n) < smallest || specular * tz_pow_int(below, n) < smallest);
        for (int i = 0; i <= 2000; ++i) {
            volatile float x = i == 0 ? floor : floor + (1.0f - floor) * float(i) / 2000.0f;
            std::feclearexcept(FE_ALL_EXCEPT);
            volatile float term = specular * tz_pow_int(x, n);
            const bool underflow = std::fetestexcept(FE_UNDERFLOW) != 0;
            EXPECT_FALSE(underflow) << "x " << float(x) << ", term " << float(term);
            if (underflow) break;
        }
        // Gradients at cos θ just under and just over the floor (1 % off: tz_phong's cos θ is
        // rounded on the way).
        const float dir[3] = {0, 0, 1};
        const float under = 0.99f * floor, over = std::min(1.0f, 1.01f * floor);
        const float grazing[3] = {std::sqrt(1 - under * under), 0, -under};
        const float lit[3] = {std::sqrt(1 - over * over), 0, -over};
        float factor, spec;
        tz_phong(grazing, dir, 0.3f, 0.7f, specular, n, floor, &factor, &spec);
        EXPECT_EQ(spec, 0.0f);
        EXPECT_NEAR(factor, 0.3f + 0.7f * under, 1e-6f);  // the diffuse term is not floored
        tz_phong(lit, dir, 0.3f, 0.7f, specular, n, 0.0f, &factor, &spec);
        const float unfloored = spec;
        tz_phong(lit, dir, 0.3f, 0.7f, specular, n, floor, &factor, &spec);
        EXPECT_GE(spec, smallest);
        EXPECT_EQ(spec, unfloored);  // above the floor: the term as without one
    }
    EXPECT_EQ(tz_specular_floor(0.0f, 20), 2.0f);  // no highlight at all
    EXPECT_EQ(tz_specular_floor(0.25f, 0), 0.0f);  // cos θ^0 = 1 everywhere
}

// tz_sample_rgb, the colour both the reference and the one-ray kernel give a sample: the
// channel's colour (constant or from its ramp) times tz_phong's factor plus its highlight, or
// the colour alone without a gradient.
TEST(Shading, ASamplesColourIsTheChannelsColourLitByPhong) {
    TzRenderParams params{};
    params.ambient = 0.3f;
    params.diffuse = 0.6f;
    params.specular = 0.25f;
    params.shininess = 4;
    params.specular_floor = tz_specular_floor(params.specular, params.shininess);
    TzChannelParams& ch = params.channels[0];
    ch.color[0] = 1.0f, ch.color[1] = 0.5f, ch.color[2] = 0.0f;
    ch.lut_size = 2;
    const float ramp[6] = {0.0f, 0.0f, 1.0f, 1.0f, 1.0f, 0.0f};  // blue at 0, yellow at 1
    const float dir[3] = {0, 0, 1};
    const float oblique[3] = {0, 3, -3};  // cos θ = 1/√2
    float factor, spec, rgb[3];
    tz_phong(oblique, dir, 0.3f, 0.6f, 0.25f, 4, params.specular_floor, &factor, &spec);
    EXPECT_NEAR(factor, 0.3f + 0.6f / std::sqrt(2.0f), 1e-6f);
    EXPECT_NEAR(spec, 0.25f * 0.25f, 1e-6f);
    tz_sample_rgb(&params, &ch, ramp, 0.7f, oblique, dir, rgb);
    EXPECT_FLOAT_EQ(rgb[0], 1.0f * factor + spec);
    EXPECT_FLOAT_EQ(rgb[1], 0.5f * factor + spec);
    EXPECT_FLOAT_EQ(rgb[2], spec);  // the highlight is white
    tz_sample_rgb(&params, &ch, ramp, 0.7f, nullptr, dir, rgb);  // unlit: the colour itself
    EXPECT_EQ(rgb[0], 1.0f);
    EXPECT_EQ(rgb[1], 0.5f);
    EXPECT_EQ(rgb[2], 0.0f);
    ch.color_ramp = 1;  // the ramp's colour at u = 0.25: 3/4 blue, 1/4 yellow
    tz_sample_rgb(&params, &ch, ramp, 0.25f, nullptr, dir, rgb);
    EXPECT_FLOAT_EQ(rgb[0], 0.25f);
    EXPECT_FLOAT_EQ(rgb[1], 0.25f);
    EXPECT_FLOAT_EQ(rgb[2], 0.75f);
}

TEST(Compositing, OneChannelCombinedEqualsChannel) {
    float tau[TZ_MAX_CHANNELS] = {1}, composite[3 * TZ_MAX_CHANNELS] = {}, combined[3] = {};
    const float rgb[3 * TZ_MAX_CHANNELS] = {1.0f, 0.5f, 0.25f};
    for (float a : {0.2f, 0.5f, 0.1f}) {
        const float alpha[TZ_MAX_CHANNELS] = {a};
        tz_composite_sample(1, alpha, rgb, tau, composite, combined);
    }
    const float expected_tau = 0.8f * 0.5f * 0.9f;
    EXPECT_FLOAT_EQ(tau[0], expected_tau);
    for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(composite[c], rgb[c] * (1 - expected_tau), 1e-6f);
        EXPECT_FLOAT_EQ(combined[c], composite[c]);
    }
}

TEST(Compositing, CombinedWeighsChannelsByTheirShareOfMaterial) {
    float tau[TZ_MAX_CHANNELS] = {1, 1}, composite[3 * TZ_MAX_CHANNELS] = {}, combined[3] = {};
    const float rgb[3 * TZ_MAX_CHANNELS] = {1, 0, 0, 0, 1, 0};
    const float alpha[TZ_MAX_CHANNELS] = {0.3f, 0.1f};
    tz_composite_sample(2, alpha, rgb, tau, composite, combined);
    // Percentage = 0.75 and 0.25: Intensity · Tau · Percentage.
    EXPECT_FLOAT_EQ(combined[0], 0.3f * 0.75f);
    EXPECT_FLOAT_EQ(combined[1], 0.1f * 0.25f);
    EXPECT_FLOAT_EQ(combined[2], 0.0f);
    EXPECT_FLOAT_EQ(composite[0], 0.3f);
    EXPECT_FLOAT_EQ(composite[3 + 1], 0.1f);
    EXPECT_FLOAT_EQ(tau[0], 0.7f);
    EXPECT_FLOAT_EQ(tau[1], 0.9f);

    // E7/E8: each channel sees the background through its own Tau, the combined image
    // through the smallest.
    const float bg[3] = {0.5f, 0.5f, 0.5f};
    tz_composite_background(2, bg, tau, composite, combined);
    EXPECT_FLOAT_EQ(composite[0], 0.3f + 0.5f * 0.7f);
    EXPECT_FLOAT_EQ(composite[4], 0.1f + 0.5f * 0.9f);
    EXPECT_FLOAT_EQ(combined[2], 0.5f * 0.7f);
}

}  // namespace

// ---- Level of detail (tz_lod_*) ----

namespace lod {

// A camera whose pixel spans 0.01 rad: height 100, tan(fov/2) = 0.5.
TzCamera cameraWithPixelAngle() {
    TzCamera c{};
    c.up[1] = 0.5f;
    c.height = 100;
    return c;
}

TEST(LevelOfDetail, PixelAngleIsTheFieldOfViewOverTheRows) {
    const TzCamera c = cameraWithPixelAngle();
    EXPECT_FLOAT_EQ(tz_pixel_angle(&c), 0.01f);
}

TEST(LevelOfDetail, CoarserLevelsAreSampledAtTheirOwnVoxelSpacing) {
    // Level 0 at the scene's step (half its spacing); level l ≥ 1 at its spacing, 2^(l+1) steps.
    EXPECT_EQ(tz_lod_shift(0), 0);
    EXPECT_EQ(tz_lod_shift(1), 2);
    EXPECT_EQ(tz_lod_shift(2), 3);
    EXPECT_EQ(tz_lod_shift(5), 6);
}

TEST(LevelOfDetail, LevelsStartWhereTheFootprintDoublesOnTheirGrid) {
    // Footprint t · 0.01 reaches 2^l · 0.2 µm at t = 40, 80, 160 µm; the step is 0.1 µm and the
    // ray starts at 5 µm: level 1 (every 4th k) from k = 352 (k = 350 is t = 40, rounded up to a
    // multiple of 4), level 2 (every 8th) from k = 752 (750 rounded up), level 3 (every 16th)
    // from k = 1552 (1550 rounded up).
    tz_int32 K[TZ_MAX_LOD_LEVELS];
    tz_lod_starts(4, 0.2f, 0.01f, 5.0f, 0.1f, 0, K);
    EXPECT_EQ(K[0], 0);
    EXPECT_EQ(K[1], 352);
    EXPECT_EQ(K[2], 752);
    EXPECT_EQ(K[3], 1552);
    EXPECT_EQ(K[4], TZ_LOD_NEVER);  // only 4 levels
    for (int l = 1; l < 4; ++l) EXPECT_EQ(K[l] % (1 << tz_lod_shift(l)), 0) << "level " << l;
    EXPECT_EQ(tz_lod_level(K, 4, 351), 0);
    EXPECT_EQ(tz_lod_level(K, 4, 352), 1);
    EXPECT_EQ(tz_lod_level(K, 4, 5000), 3);
    // One level: level of detail off, every k at level 0.
    tz_int32 off[TZ_MAX_LOD_LEVELS];
    tz_lod_starts(1, 0.2f, 0.01f, 5.0f, 0.1f, 7, off);
    EXPECT_EQ(off[0], 7);
    EXPECT_EQ(off[1], TZ_LOD_NEVER);
    EXPECT_EQ(tz_lod_level(off, 1, 100000), 0);
    EXPECT_EQ(tz_lod_next(off, 1, 12345), 12345);
}

TEST(LevelOfDetail, AnEyeInsideStartsAtTheFinestLevelAndAClippedStartSkipsLevels) {
    tz_int32 K[TZ_MAX_LOD_LEVELS];
    tz_lod_starts(3, 0.2f, 0.01f, 0.0f, 0.1f, 0, K);
    EXPECT_EQ(K[1], 400);
    EXPECT_EQ(K[2], 800);
    // The first sample (clipping) beyond level 2's start: the ray begins on level 2, at the
    // first multiple of 8 from there; the finer levels take no sample.
    tz_lod_starts(3, 0.2f, 0.01f, 0.0f, 0.1f, 1001, K);
    EXPECT_EQ(K[0], 1008);
    EXPECT_EQ(K[1], 1008);
    EXPECT_EQ(K[2], 1008);
    EXPECT_EQ(tz_lod_level(K, 3, K[0]), 2);
    // Between level 1's start (k = 400) and level 2's (k = 800): it begins on level 1, at the
    // first multiple of 4.
    tz_lod_starts(3, 0.2f, 0.01f, 0.0f, 0.1f, 401, K);
    EXPECT_EQ(K[0], 404);
    EXPECT_EQ(K[1], 404);
    EXPECT_EQ(K[2], 800);
    EXPECT_EQ(tz_lod_level(K, 3, 404), 1);
    EXPECT_EQ(tz_lod_level(K, 3, 800), 2);
    // Exactly at level 1's start: level 1 from there, nothing finer.
    tz_lod_starts(3, 0.2f, 0.01f, 0.0f, 0.1f, 400, K);
    EXPECT_EQ(K[0], 400);
    EXPECT_EQ(tz_lod_level(K, 3, 400), 1);
    // A ray entering the volume beyond level 1's start (t_start 50 µm, level 1 at 40): the same,
    // from its own first sample; level 2 (80 µm) from k = 304 (300 rounded up to a multiple of 8).
    tz_lod_starts(3, 0.2f, 0.01f, 50.0f, 0.1f, 3, K);
    EXPECT_EQ(K[0], 4);
    EXPECT_EQ(K[1], 4);
    EXPECT_EQ(K[2], 304);
}

TEST(LevelOfDetail, NextAndStepBeforeFollowTheSampleSet) {
    tz_int32 K[TZ_MAX_LOD_LEVELS] = {3, 12, 24, TZ_LOD_NEVER, TZ_LOD_NEVER, TZ_LOD_NEVER};
    // The set: 3..11 by 1, 12..20 by 4, 24, 32, ... by 8.
    EXPECT_EQ(tz_lod_next(K, 3, 5), 5);
    EXPECT_EQ(tz_lod_next(K, 3, 13), 16);
    EXPECT_EQ(tz_lod_next(K, 3, 21), 24);
    EXPECT_EQ(tz_lod_next(K, 3, 25), 32);
    // Walking the set by each element's step visits exactly what tz_lod_next finds.
    int k = K[0];
    for (int i = 0; i < 20; ++i) {
        const int next = k + (1 << tz_lod_shift(tz_lod_level(K, 3, k)));
        EXPECT_EQ(tz_lod_next(K, 3, k + 1), next) << "after " << k;
        EXPECT_FLOAT_EQ(tz_lod_step_before(K, 3, next, 0.5f), 0.5f * float(next - k)) << "before " << next;
        k = next;
    }
    EXPECT_EQ(k, 24 + 8 * 8);  // 9 steps on level 0, 3 on level 1, then 8 of 8 on level 2
}

TEST(LevelOfDetail, AJumpStopsAtTheNextLevelsStart) {
    tz_int32 K[TZ_MAX_LOD_LEVELS] = {0, 12, 24, TZ_LOD_NEVER, TZ_LOD_NEVER, TZ_LOD_NEVER};
    EXPECT_EQ(tz_lod_jump(K, 3, 0, 2, 3), 6);    // within level 0: 3 samples left out
    EXPECT_EQ(tz_lod_jump(K, 3, 0, 2, 30), 12);  // not past level 1's start
    EXPECT_EQ(tz_lod_jump(K, 3, 1, 12, 1), 20);  // level 1: one sample (4 steps) left out
    EXPECT_EQ(tz_lod_jump(K, 3, 1, 12, 9), 24);
    EXPECT_EQ(tz_lod_jump(K, 3, 2, 24, 9), 104);  // the last level goes on, 8 steps a sample
    EXPECT_EQ(tz_lod_jump(K, 1, 0, 2, 30), 33);   // one level: as before level of detail
}

TEST(LevelOfDetail, OpacityOfALongerStepIsTheStepCorrection) {
    const int steps_per_sample[] = {1, 4, 8, 16};  // levels 0 to 3
    for (float a : {0.0f, 0.01f, 0.3f, 0.9f, 1.0f})
        for (int level = 0; level < 4; ++level) {
            const float expected = 1.0f - std::pow(1.0f - a, float(steps_per_sample[level]));
            EXPECT_NEAR(tz_lod_alpha(a, level), expected, 1e-6f) << "a " << a << " level " << level;
        }
    EXPECT_EQ(tz_lod_alpha(0.37f, 0), 0.37f);  // level 0 leaves the table's value alone
}

}  // namespace lod
