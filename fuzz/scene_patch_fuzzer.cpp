// Fuzzes what the viewer does with a `PATCH /api/scene` body (host/viewer/viewer.cpp,
// Viewer::patchScene), minus the HTTP server and the render worker: parse the body, merge it
// into the current scene's JSON, parse the result as a scene and resolve it. The HTTP routing
// itself (cpp-httplib) cannot be reached without a socket; its own parameter checks are small.
#include <spdlog/spdlog.h>

#include <cstdint>
#include <string>

#include "fuzz/fuzz_volume.h"
#include "host/error.h"
#include "host/scene/json_input.h"
#include "host/scene/scene.h"
#include "host/scene/scene_json.h"

namespace {

// The viewer's scene after a few edits: channels with each transfer and colour form, so that
// patches have something to merge into element by element.
const nlohmann::json& currentScene() {
    static const nlohmann::json scene = tinviz::sceneToJson(tinviz::parseScene(R"({
      "channels": [
        {"name": "DNA", "color": [0.3, 0.5, 1.0], "window": [0, 65535],
         "preprocess": [{"median": 3}], "transfer": {"bezier": [[12000, 0], [30000, 0.6], [65535, 0.8]]}},
        {"name": "actin", "color_ramp": [[0, [1, 0, 0]], [40000, [1, 1, 0]]], "transfer": {"ramp": [0.15, 1.0], "max_opacity": 0.5}}
      ],
      "camera": {"eye": [0.7, 0.5, -10], "look_at": [0.7, 0.5, 0.9], "up": [0, -1, 0], "fov_deg": 30},
      "render": {"width": 64, "height": 48}
    })", "fuzz-current.json"));
    return scene;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
    spdlog::set_level(spdlog::level::off);
    currentScene();
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const std::string body(reinterpret_cast<const char*>(data), size);
    try {
        const nlohmann::json patch = tinviz::parseJson(body, "request body");
        const nlohmann::json merged = tinviz::mergeScenePatch(currentScene(), patch, "scene");
        const tinviz::Scene next = tinviz::parseScene(merged.dump(), "scene");
        tinviz::resolveScene(next, tinviz::fuzz::smallVolume(), &tinviz::fuzz::smallVolumeHistograms());
    } catch (const tinviz::Error&) {
    }
    return 0;
}
