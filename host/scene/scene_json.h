#pragma once
// Scenes back to JSON, and partial scenes merged into whole ones: what the viewer needs to
// answer `GET /api/scene` and `PATCH /api/scene` (docs/viewer.md) in the scene-file format of
// docs/scene-format.md, so that what it hands out loads with `tinviz render --scene`.
#include <string>

#include <nlohmann/json.hpp>

#include "host/preprocess/preprocess.h"
#include "host/scene/scene.h"

namespace tinviz {

// The scene as a scene file: parseScene(sceneToJson(s).dump(), ...) gives back `s`. Unset
// optionals are left out, everything else is written; see scene_json.cpp for the two
// settings the format cannot express (and that are therefore lost).
nlohmann::json sceneToJson(const Scene& scene);

// A pipeline as a scene file's "preprocess" array, the inverse of parsePipeline.
nlohmann::json pipelineToJson(const Pipeline& pipeline);

// `patch` (a partial scene) merged into `current` by the PATCH rules of docs/viewer.md: objects
// merge, null removes a field, `channels` merges element by element, other arrays and
// `channels[i].transfer` replace, and camera alternatives (look_at/direction,
// fov_deg/eye_distance_px) displace each other. The result is not validated: run parseScene on
// it. Throws tinviz::Error naming `origin` and the field for a patch that is not an object, or
// `channels` that is not an array of objects.
nlohmann::json mergeScenePatch(const nlohmann::json& current, const nlohmann::json& patch, const std::string& origin);

}  // namespace tinviz
