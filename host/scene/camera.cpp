#include "host/scene/camera.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "host/error.h"

namespace tinviz {

Vec3 operator+(const Vec3& a, const Vec3& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
Vec3 operator-(const Vec3& a, const Vec3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec3 operator*(double s, const Vec3& a) { return {s * a[0], s * a[1], s * a[2]}; }
double dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec3 cross(const Vec3& a, const Vec3& b) {
    return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double length(const Vec3& a) { return std::sqrt(dot(a, a)); }
Vec3 normalize(const Vec3& a) { return (1.0 / length(a)) * a; }

static double radians(double deg) { return deg * std::numbers::pi / 180.0; }

Camera Camera::lookAt(const Vec3& eye, const Vec3& target, const Vec3& up, double fov_deg,
                      const char* what) {
    const Vec3 view = target - eye;
    if (!(length(view) > 1e-9))
        throw Error(std::string(what) + ": look-at point equals the eye position");
    if (!(length(up) > 1e-12)) throw Error(std::string(what) + ": up vector has zero length");
    if (!(fov_deg > 0 && fov_deg < 180))
        throw Error(std::string(what) + ": fov must lie strictly between 0 and 180 degrees");
    Camera c;
    c.eye = eye;
    c.forward = normalize(view);
    // Gram–Schmidt: keep the user's up as close as possible while making it orthogonal.
    const Vec3 ortho = up - dot(up, c.forward) * c.forward;
    if (!(length(ortho) > 1e-9 * length(up)))
        throw Error(std::string(what) + ": up vector is parallel to the view direction");
    c.up = normalize(ortho);
    c.fov_deg = fov_deg;
    return c;
}

double fovFromEyeDistance(double eye_distance_px, int height_px) {
    return 2.0 * std::atan(0.5 * height_px / eye_distance_px) * 180.0 / std::numbers::pi;
}

Camera frameBox(const Vec3& extent_um, const Vec3& view_dir, const Vec3& up, double fov_deg,
                int width, int height) {
    const Vec3 centre = 0.5 * extent_um;
    const double radius = 0.5 * length(extent_um);
    // The narrower of the two fields of view decides how far back the eye must be.
    const double half_v = radians(fov_deg) / 2;
    const double half_h = std::atan(std::tan(half_v) * width / height);
    const double distance = radius / std::sin(std::min(half_v, half_h));
    const Vec3 eye = centre - distance * normalize(view_dir);
    return Camera::lookAt(eye, centre, up, fov_deg);
}

TzCamera viewingPyramid(const Camera& camera, int width, int height) {
    TzCamera p{};
    const double tan_v = std::tan(radians(camera.fov_deg) / 2);
    const double tan_h = tan_v * width / height;
    const Vec3 right = camera.right();
    for (int a = 0; a < 3; ++a) {
        p.eye[a] = float(camera.eye[a]);
        p.forward[a] = float(camera.forward[a]);
        p.right[a] = float(right[a] * tan_h);
        p.up[a] = float(camera.up[a] * tan_v);
    }
    p.width = width;
    p.height = height;
    return p;
}

}  // namespace tinviz
