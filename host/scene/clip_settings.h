#pragma once
// Clipping moved by key frames (issue 11 §2): a camera path's key-frame `settings` may carry
// the crop box and the clipping planes as plain numbers, interpolated like every other
// setting, and animate applies them to the scene's render.crop / render.clip_planes per frame.
//
//   "crop.x0" "crop.y0" "crop.z0" "crop.x1" "crop.y1" "crop.z1"   the box's corners (µm)
//   "clip.<i>.px" "clip.<i>.py" "clip.<i>.pz"                      a point of plane i (µm)
//   "clip.<i>.nx" "clip.<i>.ny" "clip.<i>.nz"                      its normal (the kept side)
//
// A component no key frame names keeps the scene's value: the scene's crop box (or the
// volume's box where the scene has none), the scene's plane i. A plane beyond the scene's
// planes has no such value, so the path must name all six of its components.
#include <array>
#include <map>
#include <string>

#include "host/scene/camera_path.h"
#include "host/scene/scene.h"

namespace tinviz {

// Whether a setting name belongs to the clipping ("crop." or "clip."), checked or not.
bool isClippingSetting(const std::string& name);

// Whether any key frame of the path moves the clipping.
bool pathMovesClipping(const CameraPath& path);

// Checks every clipping setting of the path against the scene's render settings, before
// anything is rendered: names, plane numbers, and at every key frame a crop box whose lower
// corner lies below its upper one and planes with non-zero normals, which also hold between
// key frames (where a normal would turn through zero length between two keys, the error says
// so). Errors start with `source` (the path file) and name the key frame and the field:
// "path.json: key frame 2: crop.x0 = 30 must be below crop.x1 = 20".
void checkClippingSettings(const CameraPath& path, const RenderSettings& scene_render,
                           const std::array<double, 3>& extent_um, const std::string& source);

// The scene's render settings with one frame's clipping settings applied (names checked by
// checkClippingSettings).
RenderSettings withClippingSettings(const RenderSettings& scene_render, const std::map<std::string, double>& settings,
                                    const std::array<double, 3>& extent_um);

}  // namespace tinviz
