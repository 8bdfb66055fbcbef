// Analytic tests of the scalar reference caster: closed forms it must reproduce.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "tests/support/test_volumes.h"
#include "host/error.h"
#include "host/scene/scene.h"
#include "reference/reference_caster.h"

namespace {

using namespace tinviz;

using test::makeVolume;

// A scene whose classification is exact: window [0, 100], opacity ramping linearly from 0 at
// value 0 to max_opacity at 100, no shading, exact (no early termination). Values that are
// multiples of 20 fall on table nodes (f = v · 2.55), where the step-corrected table is exact.
Scene linearScene(int channels, double max_opacity, double step_um) {
    Scene s;
    for (int c = 0; c < channels; ++c) {
        ChannelSettings ch;
        ch.window = std::array<double, 2>{0, 100};
        ch.transfer = {0.0, 1.0, max_opacity};
        ch.color = Rgb{1.0f, 0.5f, 0.25f};
        s.channels.push_back(ch);
    }
    s.lighting.shading = false;
    s.render.step_um = step_um;
    s.render.opacity_unit_um = 1.0;
    s.render.termination_tau = 0;
    s.render.width = s.render.height = 8;
    return s;
}

RayResult castAlongZ(const Volume& v, const RenderSetup& setup, float x, float y, float z0 = -5) {
    const float origin[3] = {x, y, z0}, dir[3] = {0, 0, 1};
    return castReferenceRay(v, setup, origin, dir);
}

TEST(ReferenceCaster, ConstantSlabHasClosedFormTransmittance) {
    // 11 sections 1 µm apart: the ray crosses 10 µm of material with unit opacity a = 0.5·0.4.
    const Volume v = makeVolume({4, 4, 11}, {1, 1, 1}, 1, [](int, int, int, int) { return 40; });
    const double a = 0.2;
    for (double step : {1.0, 0.5, 0.25, 0.1}) {
        const RenderSetup setup = resolveScene(linearScene(1, 0.5, step), v);
        const RayResult ray = castAlongZ(v, setup, 1.5f, 1.5f);
        ASSERT_TRUE(ray.hit);
        const int n = int(std::floor(10.0 / step + 1e-6)) + 1;  // samples at 0, step, …, 10
        EXPECT_EQ(ray.samples, n) << "step " << step;
        const double alpha = 1 - std::pow(1 - a, step);          // step-corrected opacity
        const double discrete = std::pow(1 - alpha, n);          // 1 − opacity = (1 − α)^n
        EXPECT_NEAR(ray.tau[0], discrete, 1e-5 * discrete + 1e-6) << "step " << step;
        // The continuous form over the sampled length n·step (each sample stands for one step).
        const double continuous = std::exp(std::log(1 - a) * n * step);
        EXPECT_NEAR(ray.tau[0], continuous, 1e-5) << "step " << step;
        // Unshaded colour through a constant slab: colour · (1 − Tau) + background · Tau.
        EXPECT_NEAR(ray.composite[0], 1.0 * (1 - discrete), 1e-5);
        EXPECT_NEAR(ray.composite[1], 0.5 * (1 - discrete), 1e-5);
        // As the step shrinks, the result approaches the true slab transmittance (1−a)^10.
        EXPECT_NEAR(ray.tau[0], std::pow(1 - a, 10), std::log(1 / (1 - a)) * step * 1.01);
    }
}

TEST(ReferenceCaster, AnisotropicSpacingLivesInPhysicalSpace) {
    // Sections 4 µm apart: 5 sections make a 16 µm thick slab.
    const Volume v = makeVolume({3, 3, 5}, {0.5, 0.5, 4}, 1, [](int, int, int, int) { return 40; });
    const RenderSetup setup = resolveScene(linearScene(1, 0.25, 0.5), v);
    const RayResult ray = castAlongZ(v, setup, 0.5f, 0.5f, -3);
    EXPECT_FLOAT_EQ(ray.first_t, 3.0f);
    EXPECT_EQ(ray.samples, 33);  // 0, 0.5, …, 16
    EXPECT_NEAR(ray.tau[0], std::pow(0.9, 33 * 0.5), 1e-5);
}

TEST(ReferenceCaster, CameraInsideTheVolumeStartsAtTheEye) {
    const Volume v = makeVolume({4, 4, 21}, {1, 1, 1}, 1, [](int, int, int, int) { return 40; });
    const RenderSetup setup = resolveScene(linearScene(1, 0.5, 0.5), v);
    const RayResult ray = castAlongZ(v, setup, 1.5f, 1.5f, 12.25f);
    ASSERT_TRUE(ray.hit);
    EXPECT_EQ(ray.first_t, 0.0f);
    EXPECT_EQ(ray.samples, 16);  // t = 0 … 7.5 inside the remaining 7.75 µm
    EXPECT_NEAR(ray.tau[0], std::pow(0.8, 16 * 0.5), 1e-5);
    // Looking away from the box from outside sees nothing at all.
    const RayResult away = castAlongZ(v, setup, 1.5f, 1.5f, 25);
    EXPECT_FALSE(away.hit);
    EXPECT_EQ(away.samples, 0);
}

TEST(ReferenceCaster, BackgroundShowsThroughEmptySpaceWithMinimumTau) {
    // Channel 0 is a constant slab, channel 1 is empty (classified transparent).
    const Volume v = makeVolume({4, 4, 11}, {1, 1, 1}, 2, [](int c, int, int, int) { return c == 0 ? 40 : 0; });
    Scene s = linearScene(2, 0.5, 0.5);
    s.render.background = {0.2f, 0.4f, 0.6f};
    const RenderSetup setup = resolveScene(s, v);
    const RayResult ray = castAlongZ(v, setup, 1.5f, 1.5f);
    EXPECT_FLOAT_EQ(ray.tau[1], 1.0f);
    const float tau0 = ray.tau[0];
    const float bg[3] = {0.2f, 0.4f, 0.6f}, colour[3] = {1.0f, 0.5f, 0.25f};
    for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(ray.composite[3 + c], bg[c], 1e-6f);                       // E7, Tau = 1
        EXPECT_NEAR(ray.composite[c], colour[c] * (1 - tau0) + bg[c] * tau0, 1e-5f);
        EXPECT_NEAR(ray.combined[c], colour[c] * (1 - tau0) + bg[c] * tau0, 1e-5f);  // E8: min Tau
    }
    // A ray that misses the volume is pure background in every image.
    const float origin[3] = {-10, 1, -5}, dir[3] = {0, 0, 1};
    const RayResult miss = castReferenceRay(v, setup, origin, dir);
    for (int c = 0; c < 3; ++c) {
        EXPECT_FLOAT_EQ(miss.combined[c], bg[c]);
        EXPECT_FLOAT_EQ(miss.composite[c], bg[c]);
    }
}

TEST(ReferenceCaster, EarlyTerminationStopsOnlyWhenInvisible) {
    const Volume v = makeVolume({4, 4, 41}, {1, 1, 1}, 1, [](int, int, int, int) { return 100; });
    Scene s = linearScene(1, 0.5, 0.5);
    const RayResult exact = castAlongZ(v, resolveScene(s, v), 1.5f, 1.5f);
    s.render.termination_tau = 0.01;
    const RayResult early = castAlongZ(v, resolveScene(s, v), 1.5f, 1.5f);
    EXPECT_EQ(exact.samples, 81);
    // (1 − α)^k < 0.01 with 1 − α = 0.5^0.5 first holds at k = 14.
    EXPECT_EQ(early.samples, 14);
    EXPECT_LT(early.tau[0], 0.01f);
    EXPECT_NEAR(early.composite[0], exact.composite[0], 0.01);
}

TEST(ReferenceCaster, PreAndPostClassificationAgreeOnLinearDataAndDifferOnSteps) {
    // Values rise linearly along x; a linear transfer function commutes with interpolation.
    // (Step = opacity unit, so the step correction leaves the linear table linear.)
    const Volume v = makeVolume({11, 3, 3}, {1, 1, 1}, 1, [](int, int x, int, int) { return 10 * x; });
    Scene s = linearScene(1, 0.6, 1.0);
    for (float x : {0.3f, 2.5f, 7.75f}) {
        s.render.classification = Classification::Post;
        const RayResult post = castAlongZ(v, resolveScene(s, v), x, 1.0f);
        s.render.classification = Classification::Pre;
        const RayResult pre = castAlongZ(v, resolveScene(s, v), x, 1.0f);
        EXPECT_NEAR(pre.tau[0], post.tau[0], 1e-5) << "x " << x;
    }
    // A step at value 48 (a threshold; off the table's nodes, which the table's linear
    // interpolation would blur by one entry): post-classification is sharp, pre blends the
    // vertices' opacities.
    s.channels[0].transfer = {0.48, 0.48, 0.6};
    s.render.classification = Classification::Post;
    const RayResult post = castAlongZ(v, resolveScene(s, v), 4.5f, 1.0f);  // value 45: below
    s.render.classification = Classification::Pre;
    const RayResult pre = castAlongZ(v, resolveScene(s, v), 4.5f, 1.0f);   // half of vertex 5's
    EXPECT_FLOAT_EQ(post.tau[0], 1.0f);
    EXPECT_NEAR(pre.tau[0], std::pow(1 - 0.3, 3), 1e-5);  // 3 samples over 2 µm
}

TEST(ReferenceCaster, PhongShadingFollowsTheGradient) {
    // Values rise along x: the gradient is along x everywhere.
    const Volume v = makeVolume({11, 5, 5}, {1, 1, 1}, 1, [](int, int x, int, int) { return 40 + 2 * x; });
    Scene s = linearScene(1, 0.5, 0.5);
    s.lighting = {true, 0.2, 0.6, 0.3, 8};
    const RenderSetup setup = resolveScene(s, v);
    // Ray along z: perpendicular to the gradient, so only ambient light.
    const RayResult side = castAlongZ(v, setup, 5.0f, 2.0f);
    EXPECT_NEAR(side.composite[0], 1.0 * 0.2 * (1 - side.tau[0]), 1e-5);
    EXPECT_NEAR(side.composite[2], 0.25 * 0.2 * (1 - side.tau[0]), 1e-5);
    // Ray along −x: facing the lamp, full diffuse and specular.
    const float origin[3] = {12, 2, 2}, dir[3] = {-1, 0, 0};
    const RayResult head_on = castReferenceRay(v, setup, origin, dir);
    EXPECT_NEAR(head_on.composite[0], (1.0 * 0.8 + 0.3) * (1 - head_on.tau[0]), 1e-5);
    EXPECT_NEAR(head_on.composite[2], (0.25 * 0.8 + 0.3) * (1 - head_on.tau[0]), 1e-5);
}

TEST(ReferenceCaster, ColourRampColoursBySampleValue) {
    const Volume v = makeVolume({4, 4, 11}, {1, 1, 1}, 1, [](int, int, int, int) { return 40; });
    Scene s = linearScene(1, 0.5, 0.5);
    s.channels[0].color.reset();
    s.channels[0].color_ramp = {{0.0, Rgb{1, 0, 0}}, {100.0, Rgb{0, 0, 1}}};
    const RenderSetup setup = resolveScene(s, v);
    ASSERT_EQ(setup.params.channels[0].color_ramp, 1);
    const RayResult ray = castAlongZ(v, setup, 1.5f, 1.5f);
    const double opacity = 1 - ray.tau[0];
    EXPECT_GT(opacity, 0.5);
    EXPECT_NEAR(ray.composite[0], 0.6 * opacity, 1e-5);  // 40 % of the way from red to blue
    EXPECT_NEAR(ray.composite[1], 0.0, 1e-6);
    EXPECT_NEAR(ray.composite[2], 0.4 * opacity, 1e-5);
}

TEST(ReferenceCaster, EachChannelImageIsTheChannelRenderedAlone) {
    // Four channels with different structures; channel l of the joint render must equal a
    // render of channel l alone.
    auto value = [](int c, int x, int y, int z) {
        return (x * (c + 1) + y * (3 - c) + z * 7 + c * 13) % 101;
    };
    const Volume joint = makeVolume({9, 8, 7}, {0.5, 0.6, 1.5}, 4, value, SampleType::UInt16);
    Scene s = linearScene(4, 0.7, 0.2);
    s.lighting.shading = true;
    s.render.width = 24;
    s.render.height = 20;
    for (int c = 0; c < 4; ++c) s.channels[c].color = defaultChannelColor(c);
    const RenderResult all = renderReference(joint, resolveScene(s, joint));
    for (int c = 0; c < 4; ++c) {
        const Volume alone = makeVolume({9, 8, 7}, {0.5, 0.6, 1.5}, 1,
                                        [&](int, int x, int y, int z) { return value(c, x, y, z); },
                                        SampleType::UInt16);
        Scene sc = s;
        sc.channels = {s.channels[c]};
        const RenderResult single = renderReference(alone, resolveScene(sc, alone));
        ASSERT_EQ(all.channels[c].rgb.size(), single.channels[0].rgb.size());
        for (std::size_t i = 0; i < single.channels[0].rgb.size(); ++i)
            ASSERT_FLOAT_EQ(all.channels[c].rgb[i], single.channels[0].rgb[i]) << "channel " << c << " value " << i;
        double sum = 0;
        for (float x : single.channels[0].rgb) sum += x;
        EXPECT_GT(sum, 1.0) << "channel " << c << " rendered black";
    }
}

TEST(Scene, JsonErrorsNameTheFieldOrPosition) {
    try {
        parseScene("{\n  \"render\": {\"width\": 512,\n  }\n}", "s.json");
        FAIL() << "no error";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("s.json: JSON syntax error at line 3"), std::string::npos) << e.what();
    }
    try {
        parseScene(R"({"channels": [{}, {"color": [1, 2, 0]}]})", "s.json");
        FAIL() << "no error";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("channels[1].color"), std::string::npos) << e.what();
    }
    EXPECT_THROW(parseScene(R"({"camera": {"eyes": [0, 0, 0]}})", "s.json"), Error);
    EXPECT_THROW(parseScene(R"({"render": {"classification": "middle"}})", "s.json"), Error);
    EXPECT_THROW(parseScene(R"({"channels": [{"color_ramp": [[10, [1, 0, 0]], [5, [0, 1, 0]]]}]})", "s.json"), Error);
    EXPECT_THROW(parseScene(R"({"channels": [{"transfer": {"bezier": [[1, 0], [2]]}}]})", "s.json"), Error);
    const Scene ok = parseScene(R"({"channels": [{"color": [0, 1, 0], "window": [10, 200],
        "transfer": {"ramp": [0.2, 0.8], "max_opacity": 0.3}}], "lighting": {"shading": "off"},
        "render": {"width": 64, "classification": "pre"}, "background": [0.1, 0.1, 0.1]})",
                                  "s.json");
    ASSERT_EQ(ok.channels.size(), 1u);
    EXPECT_EQ((*ok.channels[0].window)[1], 200);
    EXPECT_EQ(ok.channels[0].transfer.from, 0.2);
    EXPECT_FALSE(parseScene("{}", "s.json").channels.size());
    EXPECT_FALSE(ok.lighting.shading);
    EXPECT_EQ(ok.render.width, 64);
    EXPECT_EQ(ok.render.classification, Classification::Pre);
}

}  // namespace
