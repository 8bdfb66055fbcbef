#pragma once
// The perspective camera: the paper's viewing pyramid. The eye sits at the apex, the image
// plane at its base; the field of view (or, equivalently, the eye distance in pixels) sets
// the pyramid's angle. The eye may be anywhere, inside the volume included.
#include <array>
#include <optional>

#include "tinviz_shared.h"

namespace tinviz {

using Vec3 = std::array<double, 3>;

Vec3 operator+(const Vec3& a, const Vec3& b);
Vec3 operator-(const Vec3& a, const Vec3& b);
Vec3 operator*(double s, const Vec3& a);
double dot(const Vec3& a, const Vec3& b);
Vec3 cross(const Vec3& a, const Vec3& b);
double length(const Vec3& a);
Vec3 normalize(const Vec3& a);

struct Camera {
    Vec3 eye{0, 0, 0};       // µm
    Vec3 forward{0, 0, 1};   // unit view direction, eye → image-plane centre
    Vec3 up{0, -1, 0};       // unit, orthogonal to forward; image rows run along −up
    double fov_deg = 30;     // vertical field of view

    // Throws tinviz::Error (naming `what`) when target == eye or up is parallel to the view.
    static Camera lookAt(const Vec3& eye, const Vec3& target, const Vec3& up, double fov_deg,
                         const char* what = "camera");
    Vec3 right() const { return cross(forward, up); }
};

// The fov of a pyramid whose image plane, `height_px` tall, lies `eye_distance_px` from the eye.
double fovFromEyeDistance(double eye_distance_px, int height_px);

// A camera that looks at the centre of the box [0, extent] along `view_dir` from far enough
// that the box's bounding sphere fills the narrower side of the image.
Camera frameBox(const Vec3& extent_um, const Vec3& view_dir, const Vec3& up, double fov_deg,
                int width, int height);

// The per-frame ray template the casters use.
TzCamera viewingPyramid(const Camera& camera, int width, int height);

}  // namespace tinviz
