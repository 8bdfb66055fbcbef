#pragma once
// The overview view, as in the paper's tool: where the viewer is. The volume seen from a fixed
// camera outside it, with its bounding box and the viewer's viewing pyramid (eye, frustum
// edges, image-plane rectangle) drawn over it in contrasting colours, and the clipping: the
// crop box (where it is not the volume's box) and each clipping plane, as its polygon within
// the volume's box.
#include <vector>

#include "host/scene/camera.h"
#include "host/io/image_io.h"
#include "tinviz_shared.h"

namespace tinviz {

// A camera outside everything: it frames the volume's box [0, extent] together with the
// viewer's eye, looking obliquely so that the pyramid's depth is visible.
Camera overviewCamera(const Vec3& extent_um, const Camera& viewer, int width, int height);

// The colours of the clipping in the overview: the crop box's edges, and the planes' outlines
// (their insides get a quarter of it over the image, the rest of the pixel kept).
inline constexpr std::array<float, 3> kOverviewCropColour{1.0f, 0.35f, 0.85f};
inline constexpr std::array<float, 3> kOverviewPlaneColour{0.2f, 0.85f, 1.0f};
inline constexpr float kOverviewPlaneFill = 0.25f;

// The polygon where the plane n·p + d = 0 (plane = {nx, ny, nz, d}) cuts the box [lo, hi], its
// corners in order around it; empty where the plane misses the box or only touches it.
std::vector<Vec3> planeInBox(const float plane[4], const Vec3& lo, const Vec3& hi);

// Draws the box, the viewer's pyramid (`viewer_aspect` = its width / height) and the clipping
// that `clipping` holds (its crop_min/crop_max and clip_planes, as resolveScene made them)
// over `rendered`, an image seen through `overview`.
Image drawOverview(const Image& rendered, const Camera& overview, const Vec3& extent_um, const Camera& viewer,
                   double viewer_aspect, const TzRenderParams& clipping);

}  // namespace tinviz
