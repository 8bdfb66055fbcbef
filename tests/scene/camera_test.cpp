#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "host/scene/camera.h"
#include "host/error.h"

namespace {

using namespace tinviz;

double angleDeg(const float a[3], const Vec3& b) {
    const Vec3 av{a[0], a[1], a[2]};
    return std::acos(std::clamp(dot(normalize(av), normalize(b)), -1.0, 1.0)) * 180 / std::numbers::pi;
}

TEST(Camera, CornerRaysOfASquareImageWithNinetyDegrees) {
    const Camera cam = Camera::lookAt({0, 0, 0}, {0, 0, 1}, {0, -1, 0}, 90);
    const TzCamera p = viewingPyramid(cam, 64, 64);
    float dir[3];
    // The image's top-left corner: left is −x, up is −y, so (−1, −1, 1) normalised.
    tz_ray_direction(&p, 0, 0, dir);
    const float s = 1 / std::sqrt(3.0f);
    EXPECT_NEAR(dir[0], -s, 1e-6f);
    EXPECT_NEAR(dir[1], -s, 1e-6f);
    EXPECT_NEAR(dir[2], s, 1e-6f);
    tz_ray_direction(&p, 64, 64, dir);  // bottom-right
    EXPECT_NEAR(dir[0], s, 1e-6f);
    EXPECT_NEAR(dir[1], s, 1e-6f);
    tz_ray_direction(&p, 32, 0, dir);  // top edge centre: half the fov above the axis
    EXPECT_NEAR(angleDeg(dir, {0, 0, 1}), 45, 1e-4);
    tz_ray_direction(&p, 32, 32, dir);
    EXPECT_NEAR(angleDeg(dir, {0, 0, 1}), 0, 1e-3);
}

TEST(Camera, FovIsVerticalAndAspectWidensTheHorizontal) {
    const Camera cam = Camera::lookAt({1, 2, 3}, {1, 2, 13}, {0, -1, 0}, 40);
    const TzCamera p = viewingPyramid(cam, 300, 100);
    float dir[3];
    tz_ray_direction(&p, 150, 0, dir);
    EXPECT_NEAR(angleDeg(dir, {0, 0, 1}), 20, 1e-4);
    tz_ray_direction(&p, 0, 50, dir);
    const double expected_h = std::atan(3 * std::tan(20 * std::numbers::pi / 180)) * 180 / std::numbers::pi;
    EXPECT_NEAR(angleDeg(dir, {0, 0, 1}), expected_h, 1e-4);
}

TEST(Camera, EyeDistanceGivesTheFov) {
    EXPECT_NEAR(fovFromEyeDistance(256, 512), 90, 1e-9);
    EXPECT_NEAR(fovFromEyeDistance(512 / (2 * std::tan(15 * std::numbers::pi / 180)), 512), 30, 1e-9);
}

TEST(Camera, UpIsMadeOrthogonalAndBadInputIsRefused) {
    const Camera cam = Camera::lookAt({0, 0, 0}, {0, 0, 5}, {0, -1, 1}, 30);
    EXPECT_NEAR(dot(cam.up, cam.forward), 0, 1e-12);
    EXPECT_NEAR(cam.up[1], -1, 1e-12);
    EXPECT_THROW(Camera::lookAt({1, 1, 1}, {1, 1, 1}, {0, 1, 0}, 30), Error);
    EXPECT_THROW(Camera::lookAt({0, 0, 0}, {0, 0, 1}, {0, 0, 2}, 30), Error);
    EXPECT_THROW(Camera::lookAt({0, 0, 0}, {0, 0, 1}, {0, 0, 0}, 30), Error);
    EXPECT_THROW(Camera::lookAt({0, 0, 0}, {0, 0, 1}, {0, 1, 0}, 180), Error);
}

TEST(Camera, FramedBoxProjectsInsideTheImage) {
    const Vec3 extent{40, 30, 12};
    const Camera cam = frameBox(extent, {0.3, 0.5, 1}, {0, -1, 0}, 30, 400, 300);
    const double tan_v = std::tan(15 * std::numbers::pi / 180), tan_h = tan_v * 400 / 300;
    for (int corner = 0; corner < 8; ++corner) {
        const Vec3 p{corner & 1 ? extent[0] : 0, corner & 2 ? extent[1] : 0, corner & 4 ? extent[2] : 0};
        const Vec3 d = p - cam.eye;
        const double z = dot(d, cam.forward);
        ASSERT_GT(z, 0);
        EXPECT_LE(std::abs(dot(d, cam.right())) / z, tan_h) << "corner " << corner;
        EXPECT_LE(std::abs(dot(d, cam.up)) / z, tan_v) << "corner " << corner;
    }
}

}  // namespace
