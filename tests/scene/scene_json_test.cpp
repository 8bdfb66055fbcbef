// Scenes written back as scene files (every field survives parseScene, floats included) and the
// PATCH merge of docs/viewer.md (channels element by element, null removes, arrays and
// transfers replace, camera alternatives displace each other, errors name the field).
#include "host/scene/scene_json.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <string>

#include "host/error.h"

namespace tinviz {
namespace {

using nlohmann::json;

// Writes, parses back, and reports both JSON forms when the scenes differ.
void expectRoundTrip(const Scene& scene) {
    const json written = sceneToJson(scene);
    const Scene back = parseScene(written.dump(), "round-trip");
    EXPECT_TRUE(back == scene) << "wrote " << written.dump(2) << "\nread back as " << sceneToJson(back).dump(2);
}

// A scene with every field set, and each of the transfer and colour forms once.
Scene fullScene() {
    Scene s;
    ChannelSettings dna;
    dna.name = "DNA";
    dna.color = Rgb{0.3f, 0.5f, 1.0f};
    dna.window = std::array<double, 2>{600, 4000};
    dna.auto_window_percentiles = {1.0, 99.5};
    dna.transfer = RampTransfer{0.15, 0.9, 0.4};
    dna.preprocess = {MedianStep{3, false}, MedianStep{5, true}, StretchStep{0.5, 99.9}, EqualizeStep{},
                      ThresholdStep{120}};
    dna.visible = false;
    ChannelSettings puncta;
    puncta.name = "puncta";
    puncta.color_ramp = {{2000, Rgb{1.0f, 0.3f, 0.1f}}, {4000.5, Rgb{0.1f, 0.7f, 0.333f}}, {6000, Rgb{1, 1, 0.6f}}};
    puncta.window = std::array<double, 2>{0, 8256};
    puncta.bezier = {{2000, 0}, {2000, 0.5}, {8256, 0.9}};  // a step at 2000
    puncta.preprocess = {MedianStep{3, false}, ThresholdStep{2000}};
    ChannelSettings plain;  // a ramp with its data-dependent `from`
    plain.transfer.max_opacity = 0.7;
    s.channels = {dna, puncta, plain};
    s.camera.eye = Vec3{11, 11.5, -40};
    s.camera.look_at = Vec3{11, 11, 10.25};
    s.camera.up = Vec3{0, -1, 0.1};
    s.camera.fov_deg = 35.5;
    s.lighting = LightingSettings{false, 0.1, 0.6, 0.45, 64};
    s.render.width = 640;
    s.render.height = 360;
    s.render.step_um = 0.125;
    s.render.opacity_unit_um = 0.3;
    s.render.classification = Classification::Pre;
    s.render.termination_tau = 0.01;
    s.render.jitter = true;
    s.render.sampling = Sampling::Adaptive;
    s.render.adaptive_tolerance = 0.04;
    s.render.lod = true;
    s.render.lod_bias = -0.5;
    s.render.stored_levels = false;
    s.render.background = Rgb{0.1f, 0.2f, 0.3f};
    return s;
}

std::string errorOf(const std::function<void()>& f) {
    try {
        f();
    } catch (const Error& e) {
        return e.what();
    }
    return "";
}

// The scene that `patch` (JSON text) makes of `scene`, validated as the viewer validates it.
Scene patched(const Scene& scene, const char* patch) {
    return parseScene(mergeScenePatch(sceneToJson(scene), json::parse(patch), "PATCH").dump(), "merged");
}

TEST(SceneJson, FullSceneRoundTrips) {
    const Scene s = fullScene();
    expectRoundTrip(s);

    const json j = sceneToJson(s);
    // Floats are written as their shortest decimal, not as double(0.3f) = 0.30000001192092896.
    EXPECT_EQ(j["channels"][0]["color"], json::parse("[0.3, 0.5, 1.0]"));
    EXPECT_EQ(j["background"], json::parse("[0.1, 0.2, 0.3]"));
    EXPECT_EQ(j["channels"][0]["transfer"], json::parse(R"({"ramp": [0.15, 0.9], "max_opacity": 0.4})"));
    EXPECT_EQ(j["channels"][0]["preprocess"],
              json::parse(R"([{"median": 3}, {"median3d": 5}, {"stretch": [0.5, 99.9]}, {"equalize": true},
                              {"threshold": 120}])"));
    EXPECT_EQ(j["channels"][1]["transfer"], json::parse(R"({"bezier": [[2000, 0], [2000, 0.5], [8256, 0.9]]})"));
    EXPECT_EQ(j["channels"][1]["color_ramp"][1], json::parse("[4000.5, [0.1, 0.7, 0.333]]"));
    EXPECT_EQ(j["channels"][2], json::parse(R"({"auto_window": [0.5, 99.8], "transfer": {"max_opacity": 0.7},
                                                "visible": true})"));
    EXPECT_EQ(j["render"], json::parse(R"({"width": 640, "height": 360, "step_um": 0.125, "opacity_unit_um": 0.3,
                                           "classification": "pre", "early_termination": 0.01, "jitter": true,
                                           "sampling": "adaptive", "adaptive_tolerance": 0.04, "lod": "on",
                                           "lod_bias": -0.5, "stored_levels": "off", "mode": "composite"})"));
    EXPECT_EQ(j["lighting"], json::parse(R"({"shading": false, "ambient": 0.1, "diffuse": 0.6, "specular": 0.45,
                                             "shininess": 64})"));
}

TEST(SceneJson, CameraWithDirectionAndEyeDistanceRoundTrips) {
    Scene s;
    s.camera.direction = Vec3{0.25, -0.5, 1};
    s.camera.eye_distance_px = 955.4;
    s.render.classification = Classification::Post;
    s.render.termination_tau = 0;  // exact: 0 must survive, not read as "unset"
    expectRoundTrip(s);
    EXPECT_EQ(sceneToJson(s)["camera"], json::parse(R"({"direction": [0.25, -0.5, 1], "eye_distance_px": 955.4})"));
}

TEST(SceneJson, DefaultSceneRoundTripsAndWritesTheDefaultsExplicitly) {
    expectRoundTrip(Scene{});
    EXPECT_EQ(sceneToJson(Scene{}), json::parse(R"({
        "channels": [],
        "camera": {},
        "lighting": {"shading": true, "ambient": 0.3, "diffuse": 0.7, "specular": 0.25, "shininess": 20},
        "render": {"width": 512, "height": 512, "classification": "post", "early_termination": 0.001953125,
                   "jitter": false, "sampling": "exact", "adaptive_tolerance": 0.02, "lod": "off", "lod_bias": 0,
                   "stored_levels": "on", "mode": "composite"},
        "background": [0, 0, 0]})"));
    Scene one_channel;
    one_channel.channels.emplace_back();
    expectRoundTrip(one_channel);
    EXPECT_EQ(sceneToJson(one_channel)["channels"][0],
              json::parse(R"({"auto_window": [0.5, 99.8], "transfer": {"max_opacity": 0.5}, "visible": true})"));
}

TEST(SceneJson, DocsExampleRoundTrips) {
    const auto root = std::filesystem::path(__FILE__).parent_path().parent_path().parent_path();  // tests/scene/..
    const auto file = root / "docs/images/mesc-cleaned-scene.json";
    if (!std::filesystem::exists(file)) GTEST_SKIP() << file << " not found";
    const Scene s = loadScene(file.string());
    ASSERT_EQ(s.channels.size(), 3u);
    EXPECT_EQ(s.channels[2].bezier.size(), 3u);
    EXPECT_EQ(s.channels[2].color_ramp.size(), 2u);
    expectRoundTrip(s);
}

TEST(SceneJson, OutputParsesWithoutUnknownFieldsInEveryForm) {
    // parseScene refuses unknown fields and ramp fields beside a curve: whatever the writer
    // emits, indented or not, must pass it.
    Scene s = fullScene();
    s.camera = CameraSettings{};
    s.camera.direction = Vec3{1, 0, 0};
    s.camera.eye_distance_px = 100;
    for (const Scene& scene : {fullScene(), s, Scene{}}) {
        EXPECT_NO_THROW(parseScene(sceneToJson(scene).dump(2), "indented"));
        EXPECT_NO_THROW(parseScene(sceneToJson(scene).dump(), "compact"));
    }
}

TEST(SceneJson, PipelineToJsonIsTheInverseOfParsePipeline) {
    const json steps = json::parse(
        R"([{"median": 15}, {"median3d": 7}, {"stretch": [0, 100]}, {"equalize": true}, {"threshold": 65535}])");
    const Pipeline p = parsePipeline(steps, "preprocess", "test");
    ASSERT_EQ(p.size(), 5u);
    EXPECT_EQ(pipelineToJson(p), steps);
    EXPECT_EQ(pipelineToJson({}), json::array());
    // `"stretch": true` means the default percentiles and is written as them.
    EXPECT_EQ(pipelineToJson(parsePipeline(json::parse(R"([{"stretch": true}])"), "preprocess", "test")),
              json::parse(R"([{"stretch": [0.5, 99.8]}])"));
}

TEST(SceneMerge, ChannelColourPatchChangesOnlyThatChannel) {
    const Scene s = fullScene();
    Scene expected = s;
    expected.channels[2].color = Rgb{1, 0, 0};
    const Scene got = patched(s, R"({"channels": [{}, {}, {"color": [1, 0, 0]}]})");
    EXPECT_TRUE(got == expected) << sceneToJson(got).dump(2);
    // A patch shorter than the channel list and `{}` elements leave the rest alone.
    EXPECT_TRUE(patched(s, R"({"channels": [{}]})") == s);
    EXPECT_TRUE(patched(s, R"({})") == s);
}

TEST(SceneMerge, ObjectsMergeFieldByField) {
    const Scene s = fullScene();
    Scene expected = s;
    expected.render.width = 100;
    expected.lighting.shading = true;
    expected.channels[0].name = "chromatin";
    const Scene got =
        patched(s, R"({"render": {"width": 100}, "lighting": {"shading": "on"}, "channels": [{"name": "chromatin"}]})");
    EXPECT_TRUE(got == expected) << sceneToJson(got).dump(2);
}

TEST(SceneMerge, NullRemovesAField) {
    const Scene s = fullScene();
    ASSERT_TRUE(s.channels[0].window);
    const Scene got = patched(s, R"({"channels": [{"window": null, "name": null}], "render": {"step_um": null},
                                     "camera": {"up": null}})");
    EXPECT_FALSE(got.channels[0].window);
    EXPECT_FALSE(got.channels[0].name);
    EXPECT_FALSE(got.render.step_um);
    EXPECT_FALSE(got.camera.up);
    EXPECT_EQ(got.render.opacity_unit_um, 0.3);
    EXPECT_EQ(got.camera.eye, (Vec3{11, 11.5, -40}));
    EXPECT_EQ(got.channels[0].color, (Rgb{0.3f, 0.5f, 1.0f}));
    // Whole objects too: back to the defaults.
    const Scene reset = patched(s, R"({"camera": null, "lighting": null, "channels": [{"transfer": null}]})");
    EXPECT_TRUE(reset.camera == CameraSettings{});
    EXPECT_TRUE(reset.lighting == LightingSettings{});
    EXPECT_TRUE(reset.channels[0].transfer == RampTransfer{});
    EXPECT_TRUE(reset.channels[0].preprocess == s.channels[0].preprocess);
}

TEST(SceneMerge, ArraysReplace) {
    const Scene s = fullScene();
    const Scene got = patched(s, R"({"channels": [{"preprocess": [{"threshold": 5}]},
                                                  {"transfer": {"bezier": [[0, 0], [8256, 1]]}}],
                                     "background": [1, 1, 1]})");
    ASSERT_EQ(got.channels[0].preprocess.size(), 1u);
    EXPECT_TRUE(got.channels[0].preprocess[0] == PreprocessStep{ThresholdStep{5}});
    EXPECT_EQ(got.channels[1].bezier, (std::vector<ControlPoint>{{0, 0}, {8256, 1}}));
    EXPECT_EQ(got.render.background, (Rgb{1, 1, 1}));
    // `[]` and null both mean "back to raw".
    EXPECT_TRUE(patched(s, R"({"channels": [{"preprocess": []}]})").channels[0].preprocess.empty());
    EXPECT_TRUE(patched(s, R"({"channels": [{"preprocess": null}]})").channels[0].preprocess.empty());
}

TEST(SceneMerge, TransferIsReplacedAsAWhole) {
    const Scene s = fullScene();  // channel 0 has a ramp, channel 1 a curve
    const json patch = json::parse(R"({"channels": [{"transfer": {"bezier": [[600, 0], [4000, 0.8]]}},
                                                    {"transfer": {"ramp": [0.2, 0.8]}}]})");
    const json merged = mergeScenePatch(sceneToJson(s), patch, "PATCH");
    EXPECT_EQ(merged["channels"][0]["transfer"], json::parse(R"({"bezier": [[600, 0], [4000, 0.8]]})"));
    EXPECT_EQ(merged["channels"][1]["transfer"], json::parse(R"({"ramp": [0.2, 0.8]})"));
    const Scene got = parseScene(merged.dump(), "merged");
    EXPECT_EQ(got.channels[0].bezier, (std::vector<ControlPoint>{{600, 0}, {4000, 0.8}}));
    EXPECT_TRUE(got.channels[0].transfer == RampTransfer{});
    EXPECT_TRUE(got.channels[1].bezier.empty());
    EXPECT_TRUE(got.channels[1].transfer == (RampTransfer{0.2, 0.8, 0.5}));
    // Nulls inside a replacing transfer are dropped, not handed to parseScene.
    EXPECT_EQ(mergeScenePatch(sceneToJson(s), json::parse(R"({"channels": [{"transfer": {"max_opacity": 0.9,
                                                                               "ramp": null}}]})"),
                              "PATCH")["channels"][0]["transfer"],
              json::parse(R"({"max_opacity": 0.9})"));
}

TEST(SceneMerge, CameraAlternativesDisplaceEachOther) {
    const Scene s = fullScene();  // look_at and fov_deg
    const Scene swapped = patched(s, R"({"camera": {"direction": [0, 0, 1], "eye_distance_px": 800}})");
    EXPECT_FALSE(swapped.camera.look_at);
    EXPECT_FALSE(swapped.camera.fov_deg);
    EXPECT_EQ(swapped.camera.direction, (Vec3{0, 0, 1}));
    EXPECT_EQ(swapped.camera.eye_distance_px, 800);
    EXPECT_EQ(swapped.camera.eye, s.camera.eye);
    EXPECT_EQ(swapped.camera.up, s.camera.up);

    const Scene back = patched(swapped, R"({"camera": {"look_at": [1, 2, 3], "fov_deg": 20}})");
    EXPECT_FALSE(back.camera.direction);
    EXPECT_FALSE(back.camera.eye_distance_px);
    EXPECT_EQ(back.camera.look_at, (Vec3{1, 2, 3}));
    EXPECT_EQ(back.camera.fov_deg, 20);

    // Removing one alternative keeps the other; giving both is left for parseScene to refuse.
    EXPECT_EQ(patched(s, R"({"camera": {"direction": null}})").camera.look_at, s.camera.look_at);
    const json both = mergeScenePatch(sceneToJson(s), json::parse(R"({"camera": {"look_at": [0, 0, 0],
                                                                                  "direction": [0, 0, 1]}})"),
                                      "PATCH");
    EXPECT_NE(errorOf([&] { parseScene(both.dump(), "merged"); }).find("give look_at or direction, not both"),
              std::string::npos);
}

TEST(SceneMerge, LongerPatchExtendsTheChannels) {
    Scene s;
    s.channels.emplace_back();
    s.channels[0].name = "DNA";
    const Scene got = patched(s, R"({"channels": [{}, {}, {"name": "extra", "color": [0, 1, 1]}]})");
    ASSERT_EQ(got.channels.size(), 3u);
    EXPECT_EQ(got.channels[0].name, "DNA");
    EXPECT_TRUE(got.channels[1] == ChannelSettings{});
    ChannelSettings extra;
    extra.name = "extra";
    extra.color = Rgb{0, 1, 1};
    EXPECT_TRUE(got.channels[2] == extra);
    // Onto a scene JSON without channels at all.
    const json merged = mergeScenePatch(json::object(), json::parse(R"({"channels": [{"visible": false}]})"), "PATCH");
    EXPECT_EQ(merged, json::parse(R"({"channels": [{"visible": false}]})"));
}

TEST(SceneMerge, TheMergedSceneIsValidatedByParseSceneNotByTheMerge) {
    const json merged =
        mergeScenePatch(sceneToJson(fullScene()), json::parse(R"({"channels": [{"colour": [1, 0, 0]}]})"), "PATCH");
    EXPECT_EQ(errorOf([&] { parseScene(merged.dump(), "scene"); }), "scene: channels[0].colour: unknown field");
}

TEST(SceneMerge, ErrorsNameTheField) {
    const json current = sceneToJson(fullScene());
    auto mergeError = [&](const char* patch) {
        return errorOf([&] { mergeScenePatch(current, json::parse(patch), "PATCH /api/scene"); });
    };
    EXPECT_EQ(mergeError("[1, 2]"), "PATCH /api/scene: expected a JSON object, not array");
    EXPECT_EQ(mergeError("null"), "PATCH /api/scene: expected a JSON object, not null");
    EXPECT_EQ(mergeError(R"({"channels": {"0": {}}})"),
              "PATCH /api/scene: channels: expected an array of channel objects");
    const std::string element = mergeError(R"({"channels": [{}, 5]})");
    EXPECT_NE(element.find("PATCH /api/scene: channels[1]: expected an object"), std::string::npos) << element;
    EXPECT_NE(mergeError(R"({"channels": [[]]})").find("channels[0]"), std::string::npos);
}

TEST(SceneJson, AdaptiveSamplingRoundTripsAndBadValuesNameTheField) {
    Scene s;
    s.render.sampling = Sampling::Adaptive;
    s.render.adaptive_tolerance = 0.05;
    expectRoundTrip(s);
    EXPECT_EQ(sceneToJson(s)["render"]["sampling"], "adaptive");
    EXPECT_EQ(sceneToJson(s)["render"]["adaptive_tolerance"], 0.05);
    EXPECT_EQ(sceneToJson(Scene{})["render"]["sampling"], "exact");
    const Scene parsed = parseScene(R"({"render": {"sampling": "adaptive", "adaptive_tolerance": 0}})", "s.json");
    EXPECT_EQ(parsed.render.sampling, Sampling::Adaptive);
    EXPECT_EQ(parsed.render.adaptive_tolerance, 0.0);
    EXPECT_EQ(parseScene(R"({"render": {"sampling": "exact"}})", "s.json").render.sampling, Sampling::Exact);

    EXPECT_EQ(errorOf([] { parseScene(R"({"render": {"sampling": "fast"}})", "s.json"); }),
              "s.json: render.sampling: expected \"exact\" or \"adaptive\", got \"fast\"");
    EXPECT_EQ(errorOf([] { parseScene(R"({"render": {"sampling": 4}})", "s.json"); }),
              "s.json: render.sampling: expected a string");
    EXPECT_EQ(errorOf([] { parseScene(R"({"render": {"adaptive_tolerance": 1.5}})", "s.json"); }),
              "s.json: render.adaptive_tolerance: 1.5 is outside [0, 1]");
    EXPECT_EQ(errorOf([] { parseScene(R"({"render": {"adaptive_tolerance": "small"}})", "s.json"); }),
              "s.json: render.adaptive_tolerance: expected a number");
    EXPECT_EQ(errorOf([] { parseScene(R"({"render": {"adaptive_tolerence": 0.1}})", "s.json"); }),
              "s.json: render.adaptive_tolerence: unknown field");
}

TEST(SceneJson, ModesAndClippingRoundTripAndBadValuesNameTheField) {
    Scene s;
    s.render.mode = RenderMode::Mip;
    s.render.crop = std::array<double, 6>{1, 2, 3, 10.5, 20, 30};
    s.render.clip_planes = {{Vec3{1, 2, 3}, Vec3{0, 0, 1}}, {Vec3{4, 5, 6}, Vec3{-1, 0.5, 0}}};
    ChannelSettings iso;
    iso.mode = RenderMode::Iso;
    iso.iso_value = 1234.5;
    s.channels = {iso, ChannelSettings{}};
    expectRoundTrip(s);
    const json written = sceneToJson(s);
    EXPECT_EQ(written["render"]["mode"], "mip");
    EXPECT_EQ(written["channels"][0]["mode"], "iso");
    EXPECT_EQ(written["channels"][0]["iso_value"], 1234.5);
    EXPECT_FALSE(written["channels"][1].contains("mode")) << "an unset mode follows the scene's";
    EXPECT_EQ(written["render"]["clip_planes"][1]["normal"], json::array({-1, 0.5, 0}));
    EXPECT_EQ(sceneToJson(Scene{})["render"]["mode"], "composite");

    EXPECT_EQ(errorOf([] { parseScene(R"({"render": {"mode": "maximum"}})", "s.json"); }),
              "s.json: render.mode: \"maximum\": expected composite, mip, additive or iso");
    EXPECT_EQ(errorOf([] { parseScene(R"({"channels": [{"mode": "iso", "iso_value": "high"}]})", "s.json"); }),
              "s.json: channels[0].iso_value: expected a number");
    EXPECT_EQ(errorOf([] { parseScene(R"({"render": {"crop": [0, 0, 0, 1, 1]}})", "s.json"); }),
              "s.json: render.crop: expected an array of 6 numbers");
    EXPECT_EQ(errorOf([] { parseScene(R"({"render": {"clip_planes": [{"point": [0, 0, 0]}]}})", "s.json"); }),
              "s.json: render.clip_planes[0].normal: missing (a plane needs a point and a normal)");
    EXPECT_EQ(errorOf([] { parseScene(R"({"render": {"clip_planes": [{"point": [0, 0, 0], "normal": [0, 0, 1], "side": 1}]}})",
                                      "s.json"); }),
              "s.json: render.clip_planes[0].side: unknown field");
    EXPECT_EQ(errorOf([] {
                  parseScene(R"({"render": {"clip_planes": [{"point": [0,0,0], "normal": [0,0,1]}, {"point": [0,0,0], "normal": [0,0,1]},
                      {"point": [0,0,0], "normal": [0,0,1]}, {"point": [0,0,0], "normal": [0,0,1]}, {"point": [0,0,0], "normal": [0,0,1]}]}})",
                             "s.json");
              }),
              "s.json: render.clip_planes: 5 planes: at most 4 are allowed");
}

}  // namespace
TEST(SceneJson, LevelOfDetailIsOnOrOffWithABoundedBias) {
    const Scene parsed = parseScene(R"({"render": {"lod": "on", "lod_bias": 1.5}})", "s.json");
    EXPECT_TRUE(parsed.render.lod);
    EXPECT_EQ(parsed.render.lod_bias, 1.5);
    EXPECT_FALSE(parseScene(R"({"render": {"lod": "off"}})", "s.json").render.lod);
    EXPECT_EQ(errorOf([] { parseScene(R"({"render": {"lod": "yes"}})", "s.json"); }),
              "s.json: render.lod: expected \"on\" or \"off\", got \"yes\"");
    EXPECT_NE(errorOf([] { parseScene(R"({"render": {"lod": true}})", "s.json"); }).find("s.json: render.lod"),
              std::string::npos);
    EXPECT_NE(errorOf([] { parseScene(R"({"render": {"lod_bias": 5}})", "s.json"); }).find("s.json: render.lod_bias"),
              std::string::npos);
    EXPECT_TRUE(Scene{}.render.stored_levels);
    EXPECT_FALSE(parseScene(R"({"render": {"stored_levels": "off"}})", "s.json").render.stored_levels);
    EXPECT_EQ(errorOf([] { parseScene(R"({"render": {"stored_levels": "built"}})", "s.json"); }),
              "s.json: render.stored_levels: expected \"on\" or \"off\", got \"built\"");
}

}  // namespace tinviz
