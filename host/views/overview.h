#pragma once
// The overview view, as in the paper's tool: where the viewer is. The volume seen from a fixed
// camera outside it, with its bounding box and the viewer's viewing pyramid (eye, frustum
// edges, image-plane rectangle) drawn over it in contrasting colours.
#include "host/scene/camera.h"
#include "host/io/image_io.h"

namespace tinviz {

// A camera outside everything: it frames the volume's box [0, extent] together with the
// viewer's eye, looking obliquely so that the pyramid's depth is visible.
Camera overviewCamera(const Vec3& extent_um, const Camera& viewer, int width, int height);

// Draws the box and the viewer's pyramid (`viewer_aspect` = its width / height) over
// `rendered`, an image seen through `overview`.
Image drawOverview(const Image& rendered, const Camera& overview, const Vec3& extent_um, const Camera& viewer,
                   double viewer_aspect);

}  // namespace tinviz
