// Clipping moved by key frames (host/scene/clip_settings.h): interpolated values at a frame
// between keys are exactly the path's linear interpolation, what the path leaves out keeps
// the scene's value, and bad values are refused naming the key frame and the field.
#include <gtest/gtest.h>

#include <string>

#include <fmt/format.h>

#include "host/error.h"
#include "host/scene/clip_settings.h"

namespace {

using namespace tinviz;

const std::array<double, 3> kExtent{40, 30, 20};

// A path of fixed cameras whose key frames carry the given settings objects (JSON text).
CameraPath pathWith(const std::vector<std::pair<int, std::string>>& keys) {
    std::string json = R"({"keyframes": [)";
    for (std::size_t i = 0; i < keys.size(); ++i)
        json += fmt::format(R"({}{{"frame": {}, "eye": [20, 15, -60], "look_at": [20, 15, 10], "settings": {}}})",
                            i ? "," : "", keys[i].first, keys[i].second);
    json += "]}";
    return CameraPath::parse(json, "path.json");
}

std::string errorOf(const CameraPath& path, const RenderSettings& render) {
    try {
        checkClippingSettings(path, render, kExtent, "path.json");
    } catch (const Error& e) {
        return e.what();
    }
    return "";
}

TEST(ClipSettings, MidFrameValuesAreTheLinearInterpolationOfTheKeys) {
    const CameraPath path = pathWith({{0, R"({"clip.0.px": 2, "clip.0.py": 0, "clip.0.pz": 0,
                                             "clip.0.nx": 1, "clip.0.ny": 0, "clip.0.nz": 0, "crop.z1": 20})"},
                                      {10, R"({"clip.0.px": 37, "crop.z1": 8})"}});
    RenderSettings scene;  // no crop, no planes: the path supplies them
    ASSERT_EQ(errorOf(path, scene), "");
    ASSERT_TRUE(pathMovesClipping(path));
    // Frame 4 of 0..10: u = 0.4, the path's own linear blend (1 − u)·a + u·b.
    const double u = 4.0 / 10.0;
    const RenderSettings r = withClippingSettings(scene, path.settingsAt(4), kExtent);
    ASSERT_EQ(r.clip_planes.size(), 1u);
    EXPECT_EQ(r.clip_planes[0].point[0], (1 - u) * 2 + u * 37);
    EXPECT_EQ(r.clip_planes[0].point[1], 0.0);
    EXPECT_EQ(r.clip_planes[0].normal[0], 1.0);  // unchanged between the keys, so exactly 1
    ASSERT_TRUE(r.crop.has_value());
    // Crop components no key names are the volume's box; z1 moves from 20 to 8.
    const std::array<double, 6> crop{0, 0, 0, 40, 30, (1 - u) * 20 + u * 8};
    EXPECT_EQ(*r.crop, crop);

    // Resolved as the casters read it: the plane x = px keeps x > px, n·p + d with d = −px.
    TzRenderParams p{};
    resolveClipping(r, kExtent, p);
    EXPECT_EQ(p.clip_plane_count, 1);
    EXPECT_EQ(p.clip_planes[0][0], 1.0f);
    EXPECT_EQ(p.clip_planes[0][3], float(-((1 - u) * 2 + u * 37)));
    EXPECT_EQ(p.crop_max[2], float((1 - u) * 20 + u * 8));

    // At and beyond the last key the values are the last key's.
    EXPECT_EQ(withClippingSettings(scene, path.settingsAt(10), kExtent).clip_planes[0].point[0], 37.0);
}

TEST(ClipSettings, WhatThePathLeavesOutKeepsTheScenesValue) {
    RenderSettings scene;
    scene.crop = std::array<double, 6>{1, 2, 3, 30, 25, 15};
    scene.clip_planes = {{{0, 0, 10}, {0, 0, -1}}, {{5, 5, 5}, {0, 1, 0}}};
    const CameraPath path = pathWith({{0, R"({"clip.1.py": 5, "crop.x1": 30})"}, {4, R"({"clip.1.py": 25, "crop.x1": 10})"}});
    ASSERT_EQ(errorOf(path, scene), "");
    const RenderSettings r = withClippingSettings(scene, path.settingsAt(2), kExtent);
    ASSERT_EQ(r.clip_planes.size(), 2u);
    EXPECT_EQ(r.clip_planes[0], scene.clip_planes[0]);  // plane 0 untouched
    const ClipPlane moved{{5, 0.5 * 5 + 0.5 * 25, 5}, {0, 1, 0}};
    EXPECT_EQ(r.clip_planes[1], moved);
    const std::array<double, 6> crop{1, 2, 3, 0.5 * 30 + 0.5 * 10, 25, 15};
    EXPECT_EQ(*r.crop, crop);

    // A path without clipping settings changes nothing.
    const CameraPath plain = pathWith({{0, R"({"opacity.0": 1})"}, {4, R"({"opacity.0": 0})"}});
    EXPECT_FALSE(pathMovesClipping(plain));
    EXPECT_EQ(withClippingSettings(scene, plain.settingsAt(2), kExtent), scene);
}

TEST(ClipSettings, BadValuesNameTheKeyFrameAndTheField) {
    RenderSettings scene;
    scene.clip_planes = {{{0, 0, 10}, {0, 0, 1}}};
    EXPECT_EQ(errorOf(pathWith({{0, R"({"crop.x0": 5})"}, {3, R"({"crop.x0": 45})"}}), scene),
              "path.json: key frame 1: crop.x0 = 45 must be below crop.x1 = 40");
    EXPECT_EQ(errorOf(pathWith({{0, R"({"clip.0.nz": 1})"}, {3, R"({"clip.0.nz": 0})"}}), scene),
              "path.json: key frame 1: clip.0: the normal (clip.0.nx, .ny, .nz) = (0, 0, 0) has zero length");
    // n → −n passes through zero length between the keys, though both ends are fine.
    EXPECT_EQ(errorOf(pathWith({{0, R"({"clip.0.nz": 1})"}, {3, R"({"clip.0.nz": -2})"}}), scene),
              "path.json: key frames 0 and 1: clip.0: the normal turns from (0, 0, 1) to the opposite direction "
              "(0, 0, -2) and passes through zero length between them; add a key frame in between where it points "
              "sideways");
    // Turning by 90° is fine.
    EXPECT_EQ(errorOf(pathWith({{0, R"({"clip.0.nz": 1})"}, {3, R"({"clip.0.nx": 1, "clip.0.nz": 0})"}}), scene), "");
    // A plane the scene does not have needs all six components.
    EXPECT_EQ(errorOf(pathWith({{0, R"({"clip.1.px": 1, "clip.1.py": 0, "clip.1.pz": 0, "clip.1.nx": 1,
                                       "clip.1.ny": 0})"},
                                {3, "{}"}}),
                      scene),
              "path.json: setting \"clip.1.nz\" is missing: the scene has 1 clipping plane (render.clip_planes), so "
              "the path must give all six components of plane 1 (clip.1.px ... clip.1.nz)");
    EXPECT_EQ(errorOf(pathWith({{0, R"({"clip.4.px": 1})"}, {3, "{}"}}), scene),
              "path.json: setting \"clip.4.px\": expected clip.<plane>.px, .py, .pz (a point, µm) or .nx, .ny, .nz "
              "(the normal), the plane a number from 0 to 3");
    EXPECT_EQ(errorOf(pathWith({{0, R"({"clip.0.qx": 1})"}, {3, "{}"}}), scene),
              "path.json: setting \"clip.0.qx\": expected clip.<plane>.px, .py, .pz (a point, µm) or .nx, .ny, .nz "
              "(the normal), the plane a number from 0 to 3");
    EXPECT_EQ(errorOf(pathWith({{0, R"({"crop.w0": 1})"}, {3, "{}"}}), scene),
              "path.json: setting \"crop.w0\": expected crop.x0, crop.y0, crop.z0, crop.x1, crop.y1 or crop.z1 (the "
              "crop box's corners, µm)");
}

}  // namespace
