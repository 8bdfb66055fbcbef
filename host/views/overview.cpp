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

std::vector<Vec3> planeInBox(const float plane[4], const Vec3& lo, const Vec3& hi) {
    const Vec3 n{plane[0], plane[1], plane[2]};
    const double d = plane[3];
    const auto corner = [&](int c) { return Vec3{c & 1 ? hi[0] : lo[0], c & 2 ? hi[1] : lo[1], c & 4 ? hi[2] : lo[2]}; };
    // The plane's crossings of the box's 12 edges (a corner on the plane counts once per edge
    // it ends, hence the duplicates removed below); a convex box cut by a plane is a convex
    // polygon with these points as corners.
    std::vector<Vec3> points;
    for (int c = 0; c < 8; ++c)
        for (int axis = 0; axis < 3; ++axis) {
            if (c & (1 << axis)) continue;
            const Vec3 a = corner(c), b = corner(c | (1 << axis));
            const double fa = dot(n, a) + d, fb = dot(n, b) + d;
            if (fa == 0) points.push_back(a);
            if (fb == 0) points.push_back(b);
            if ((fa < 0 && fb > 0) || (fa > 0 && fb < 0)) points.push_back(a + (fa / (fa - fb)) * (b - a));
        }
    const double scale = length(hi - lo);
    std::vector<Vec3> unique;
    for (const Vec3& p : points)
        if (std::none_of(unique.begin(), unique.end(), [&](const Vec3& q) { return length(p - q) <= 1e-9 * scale; }))
            unique.push_back(p);
    if (unique.size() < 3) return {};
    // Ordered by angle about their centroid, in a basis (u, v) of the plane.
    Vec3 centroid{0, 0, 0};
    for (const Vec3& p : unique) centroid = centroid + p;
    centroid = (1.0 / double(unique.size())) * centroid;
    const Vec3 un = normalize(n);
    const Vec3 helper = std::abs(un[0]) < 0.9 ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
    const Vec3 u = normalize(cross(un, helper)), v = cross(un, u);
    std::sort(unique.begin(), unique.end(), [&](const Vec3& a, const Vec3& b) {
        return std::atan2(dot(a - centroid, v), dot(a - centroid, u)) < std::atan2(dot(b - centroid, v), dot(b - centroid, u));
    });
    return unique;
}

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
                   double viewer_aspect, const TzRenderParams& clipping) {
    Image out = rendered;
    const double tv = tanHalf(overview.fov_deg), th = tv * out.width / out.height;
    const Vec3 right = overview.right();
    // Image coordinates (pixel units, x right, y down) of a point, unrounded.
    auto projectExact = [&](const Vec3& p) -> std::optional<std::array<double, 2>> {
        const Vec3 d = p - overview.eye;
        const double z = dot(d, overview.forward);
        if (z <= 1e-6) return std::nullopt;  // behind the overview camera: not drawn
        const double x = dot(d, right) / (z * th), y = dot(d, overview.up) / (z * tv);
        return std::array<double, 2>{(x + 1) / 2 * out.width, (1 - y) / 2 * out.height};
    };
    auto project = [&](const Vec3& p) -> std::optional<std::array<int, 2>> {
        const auto q = projectExact(p);
        if (!q) return std::nullopt;
        return std::array<int, 2>{int(std::lround((*q)[0])), int(std::lround((*q)[1]))};
    };

    // The planes' insides first, blended into the image by hand (the canvas only draws lines
    // and boxes), so that the outlines drawn after them stay crisp. The polygon is convex, so
    // a pixel centre lies inside where it is on the same side of every edge.
    const Vec3 origin{0, 0, 0};
    std::vector<std::vector<Vec3>> polygons;
    for (int i = 0; i < clipping.clip_plane_count && i < TZ_MAX_CLIP_PLANES; ++i) {
        const std::vector<Vec3> polygon = planeInBox(clipping.clip_planes[i], origin, extent_um);
        std::vector<std::array<double, 2>> projected;
        for (const Vec3& p : polygon)
            if (const auto q = projectExact(p)) projected.push_back(*q);
        if (projected.size() < 3 || projected.size() != polygon.size()) continue;
        double x_lo = out.width, x_hi = 0, y_lo = out.height, y_hi = 0;
        for (const auto& q : projected) {
            x_lo = std::min(x_lo, q[0]), x_hi = std::max(x_hi, q[0]);
            y_lo = std::min(y_lo, q[1]), y_hi = std::max(y_hi, q[1]);
        }
        // Clamped before the conversion: a corner near the overview camera's plane projects far off.
        const int x0 = int(std::floor(std::clamp(x_lo, 0.0, double(out.width - 1))));
        const int x1 = int(std::ceil(std::clamp(x_hi, 0.0, double(out.width - 1))));
        const int y0 = int(std::floor(std::clamp(y_lo, 0.0, double(out.height - 1))));
        const int y1 = int(std::ceil(std::clamp(y_hi, 0.0, double(out.height - 1))));
        for (int y = y0; y <= y1; ++y)
            for (int x = x0; x <= x1; ++x) {
                const double px = x + 0.5, py = y + 0.5;
                bool positive = false, negative = false;
                for (std::size_t k = 0; k < projected.size(); ++k) {
                    const auto& a = projected[k];
                    const auto& b = projected[(k + 1) % projected.size()];
                    const double side = (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0]);
                    positive = positive || side > 0;
                    negative = negative || side < 0;
                }
                if (positive && negative) continue;
                float* pixel = out.pixel(x, y);
                for (int c = 0; c < 3; ++c)
                    pixel[c] = (1 - kOverviewPlaneFill) * pixel[c] + kOverviewPlaneFill * kOverviewPlaneColour[std::size_t(c)];
            }
        polygons.push_back(polygon);
    }

    const std::unique_ptr<OiioCanvas> canvas = oiioModule().canvas(out);  // OpenImageIO's line and box rules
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

    // The crop box, where it cuts anything off (resolveScene gives a box equal to the volume's
    // when there is no crop, and an empty one at −1 when the crop holds nothing).
    const Vec3 crop_lo{clipping.crop_min[0], clipping.crop_min[1], clipping.crop_min[2]};
    const Vec3 crop_hi{clipping.crop_max[0], clipping.crop_max[1], clipping.crop_max[2]};
    bool crop_proper = true, crop_cuts = false;
    for (int a = 0; a < 3; ++a) {
        crop_proper = crop_proper && crop_lo[a] < crop_hi[a];
        crop_cuts = crop_cuts || crop_lo[a] > 0 || crop_hi[a] < float(extent_um[a]);
    }
    if (crop_proper && crop_cuts)
        for (int corner = 0; corner < 8; ++corner)
            for (int axis = 0; axis < 3; ++axis) {
                if (corner & (1 << axis)) continue;
                const auto at = [&](int c) {
                    return Vec3{c & 1 ? crop_hi[0] : crop_lo[0], c & 2 ? crop_hi[1] : crop_lo[1],
                                c & 4 ? crop_hi[2] : crop_lo[2]};
                };
                line(at(corner), at(corner | (1 << axis)), kOverviewCropColour);
            }

    // Each plane's outline. Which side is kept needs no mark: the volume under the overview is
    // rendered with the same clipping, so the removed side is missing from it.
    for (const std::vector<Vec3>& polygon : polygons)
        for (std::size_t k = 0; k < polygon.size(); ++k)
            line(polygon[k], polygon[(k + 1) % polygon.size()], kOverviewPlaneColour);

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
