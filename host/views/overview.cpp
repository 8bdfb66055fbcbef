#include "host/views/overview.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>
#include <vector>

#include "host/oiio/oiio_module.h"

namespace tinviz {

namespace {

double tanHalf(double fov_deg) { return std::tan(fov_deg * std::numbers::pi / 360.0); }

// The viewer's pyramid: its apex and the four corners of an image plane in front of it.
std::vector<Vec3> pyramidCorners(const Camera& viewer, double aspect, double depth) {
    const double tv = tanHalf(viewer.fov_deg), th = tv * aspect;
    const Vec3 centre = viewer.eye + depth * viewer.forward, right = viewer.right();
    std::vector<Vec3> corners;
    for (const auto& [sx, sy] : {std::pair{-1, 1}, std::pair{1, 1}, std::pair{1, -1}, std::pair{-1, -1}})
        corners.push_back(centre + (depth * th * sx) * right + (depth * tv * sy) * viewer.up);
    return corners;
}

}  // namespace

Camera overviewCamera(const Vec3& extent_um, const Camera& viewer, int width, int height) {
    // The bounding sphere of the box's corners and the viewer's eye.
    Vec3 lo{0, 0, 0}, hi = extent_um;
    for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], viewer.eye[a]), hi[a] = std::max(hi[a], viewer.eye[a]);
    const Vec3 centre = 0.5 * (lo + hi);
    const double radius = 0.5 * length(hi - lo) + 1e-6;
    const double half_v = 35 * std::numbers::pi / 360;  // the overview's 35° fov
    const double half = std::min(half_v, std::atan(std::tan(half_v) * width / height));
    const Vec3 direction = normalize(Vec3{-0.55, 0.45, 0.7});
    return Camera::lookAt(centre - (radius / std::sin(half)) * direction, centre, {0, -1, 0}, 35, "overview camera");
}

Image drawOverview(const Image& rendered, const Camera& overview, const Vec3& extent_um, const Camera& viewer,
                   double viewer_aspect) {
    Image out = rendered;
    const std::unique_ptr<OiioCanvas> canvas = oiioModule().canvas(out);  // OpenImageIO's line and box rules
    const double tv = tanHalf(overview.fov_deg), th = tv * out.width / out.height;
    const Vec3 right = overview.right();
    auto project = [&](const Vec3& p) -> std::optional<std::array<int, 2>> {
        const Vec3 d = p - overview.eye;
        const double z = dot(d, overview.forward);
        if (z <= 1e-6) return std::nullopt;  // behind the overview camera: not drawn
        const double x = dot(d, right) / (z * th), y = dot(d, overview.up) / (z * tv);
        return std::array<int, 2>{int(std::lround((x + 1) / 2 * out.width)), int(std::lround((1 - y) / 2 * out.height))};
    };
    auto line = [&](const Vec3& a, const Vec3& b, const Rgb& colour) {
        const auto pa = project(a), pb = project(b);
        if (pa && pb) canvas->drawLine((*pa)[0], (*pa)[1], (*pb)[0], (*pb)[1], colour, false);
    };

    const Rgb box_colour{0.6f, 0.6f, 0.6f};
    for (int corner = 0; corner < 8; ++corner)
        for (int axis = 0; axis < 3; ++axis) {
            if (corner & (1 << axis)) continue;  // each edge once, from its lower end
            const auto at = [&](int c) {
                return Vec3{c & 1 ? extent_um[0] : 0, c & 2 ? extent_um[1] : 0, c & 4 ? extent_um[2] : 0};
            };
            line(at(corner), at(corner | (1 << axis)), box_colour);
        }

    // The pyramid in yellow, its image plane a fifth of the box's diagonal in front of the eye.
    const Rgb pyramid_colour{1.0f, 0.85f, 0.1f};
    const auto corners = pyramidCorners(viewer, viewer_aspect, 0.2 * length(extent_um));
    for (std::size_t i = 0; i < 4; ++i) {
        line(viewer.eye, corners[i], pyramid_colour);
        line(corners[i], corners[(i + 1) % 4], pyramid_colour);
    }
    if (const auto eye = project(viewer.eye)) {
        canvas->drawBox((*eye)[0] - 3, (*eye)[1] - 3, (*eye)[0] + 3, (*eye)[1] + 3, {1.0f, 0.2f, 0.2f}, true);
    }
    return out;
}

}  // namespace tinviz
