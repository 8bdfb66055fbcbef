// The overview's clipping (host/views/overview.h): a clipping plane changes the overview only
// where its polygon within the volume's box projects, filled translucently in the plane colour
// and outlined in it; a crop box smaller than the volume's box is drawn in the crop colour,
// one equal to it is not drawn at all. Projections here are the pinhole model written out
// again, independently of the drawing code.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "host/io/image_io.h"
#include "host/views/overview.h"

namespace {

using namespace tinviz;

constexpr int kWidth = 240, kHeight = 180;
const Vec3 kExtent{40, 30, 20};

// The pixel coordinates (x right, y down, pixel centres at +0.5) where `camera` sees p.
std::array<double, 2> projected(const Camera& camera, const Vec3& p) {
    const double tv = std::tan(camera.fov_deg * std::numbers::pi / 360), th = tv * kWidth / kHeight;
    const Vec3 d = p - camera.eye;
    const double z = dot(d, camera.forward);
    return {(dot(d, camera.right()) / (z * th) + 1) / 2 * kWidth, (1 - dot(d, camera.up) / (z * tv)) / 2 * kHeight};
}

// Distance from q to the convex polygon (0 inside it).
double distanceToPolygon(const std::vector<std::array<double, 2>>& polygon, double x, double y) {
    bool positive = false, negative = false;
    double nearest = 1e30;
    for (std::size_t k = 0; k < polygon.size(); ++k) {
        const auto& a = polygon[k];
        const auto& b = polygon[(k + 1) % polygon.size()];
        const double ex = b[0] - a[0], ey = b[1] - a[1];
        const double side = ex * (y - a[1]) - ey * (x - a[0]);
        positive = positive || side > 0;
        negative = negative || side < 0;
        const double t = std::clamp(((x - a[0]) * ex + (y - a[1]) * ey) / (ex * ex + ey * ey), 0.0, 1.0);
        nearest = std::min(nearest, std::hypot(x - a[0] - t * ex, y - a[1] - t * ey));
    }
    return positive && negative ? nearest : 0.0;
}

TzRenderParams unclipped() {
    TzRenderParams p{};
    for (int a = 0; a < 3; ++a) p.crop_max[a] = float(kExtent[a]);
    return p;
}

struct Views {
    // Near the box, so that the overview (which frames the box and the eye) shows the box large.
    Camera viewer = Camera::lookAt({20, 15, -25}, {20, 15, 10}, {0, -1, 0}, 30);
    Camera overview = overviewCamera(kExtent, viewer, kWidth, kHeight);
    Image dark{kWidth, kHeight};
    Image draw(const TzRenderParams& clipping) const {
        return drawOverview(dark, overview, kExtent, viewer, double(kWidth) / kHeight, clipping);
    }
};

TEST(Overview, PlaneInBoxIsTheCrossSection) {
    const float z_plane[4] = {0, 0, 1, -5};  // z = 5
    const auto square = planeInBox(z_plane, {0, 0, 0}, kExtent);
    ASSERT_EQ(square.size(), 4u);
    for (const Vec3& p : square) {
        EXPECT_EQ(p[2], 5.0);
        EXPECT_TRUE(p[0] == 0 || p[0] == 40) << p[0];
        EXPECT_TRUE(p[1] == 0 || p[1] == 30) << p[1];
    }
    // In order around the polygon: consecutive corners share an edge (differ in x or y only).
    for (std::size_t k = 0; k < 4; ++k) {
        const Vec3 a = square[k], b = square[(k + 1) % 4];
        EXPECT_EQ(int(a[0] != b[0]) + int(a[1] != b[1]), 1);
    }
    // A plane through a corner's three neighbours cuts a triangle; one outside cuts nothing.
    const float corner_cut[4] = {1, 1, 1, -10};
    EXPECT_EQ(planeInBox(corner_cut, {0, 0, 0}, kExtent).size(), 3u);
    const float outside[4] = {0, 0, 1, -25};
    EXPECT_TRUE(planeInBox(outside, {0, 0, 0}, kExtent).empty());
}

TEST(Overview, APlaneChangesOnlyWhereItsPolygonProjects) {
    const Views v;
    const Image without = v.draw(unclipped());
    TzRenderParams with_plane = unclipped();
    with_plane.clip_plane_count = 1;
    const float z_mid[4] = {0, 0, 1, -10};  // z = 10, keeping z > 10
    std::copy(z_mid, z_mid + 4, with_plane.clip_planes[0]);
    const Image with = v.draw(with_plane);
    writeImagesAtomically({{"/tmp/tinviz-overview-plane-test.png", &with}});  // to look at

    std::vector<std::array<double, 2>> polygon;
    for (const Vec3& corner : {Vec3{0, 0, 10}, Vec3{40, 0, 10}, Vec3{40, 30, 10}, Vec3{0, 30, 10}})
        polygon.push_back(projected(v.overview, corner));
    int changed = 0, inside = 0;
    for (int y = 0; y < kHeight; ++y)
        for (int x = 0; x < kWidth; ++x) {
            const double distance = distanceToPolygon(polygon, x + 0.5, y + 0.5);
            inside += distance == 0;
            const float* a = without.pixel(x, y);
            const float* b = with.pixel(x, y);
            if (a[0] == b[0] && a[1] == b[1] && a[2] == b[2]) continue;
            ++changed;
            // The outline runs between corners rounded to the nearest pixel index, the centre of
            // which lies up to 1 px off the exact corner per axis (√2 px in all), one pixel per
            // step, each up to ½ px off the line between the rounded corners: its pixel centres
            // lie at most √2 + ½ < 2 px from the exact polygon.
            EXPECT_LE(distance, 2.0) << "pixel " << x << ", " << y << " changed outside the plane's polygon";
        }
    // The polygon covers a good part of the image, and the fill reaches nearly all of it (a
    // few pixels under the box's and pyramid's lines, drawn after the fill, stay as they were).
    EXPECT_GT(inside, kWidth * kHeight / 10);
    EXPECT_GE(changed, inside * 9 / 10);

    // At the projection of the polygon's centre, away from every line: a quarter of the plane
    // colour over the black image, exactly.
    const auto centre = projected(v.overview, {20, 15, 10});
    const int cx = int(centre[0]), cy = int(centre[1]);
    ASSERT_EQ(without.pixel(cx, cy)[0] + without.pixel(cx, cy)[1] + without.pixel(cx, cy)[2], 0.0f)
        << "a line crosses the test point";
    for (int c = 0; c < 3; ++c)
        EXPECT_EQ(with.pixel(cx, cy)[c], kOverviewPlaneFill * kOverviewPlaneColour[std::size_t(c)]) << c;

    // The outline: the midpoint of the polygon's edge at y = 0 is drawn in the plane colour.
    const auto edge = projected(v.overview, {20, 0, 10});
    bool outline = false;
    for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
            const float* p = with.pixel(int(edge[0]) + dx, int(edge[1]) + dy);
            outline = outline || (p[0] == kOverviewPlaneColour[0] && p[1] == kOverviewPlaneColour[1] &&
                                  p[2] == kOverviewPlaneColour[2]);
        }
    EXPECT_TRUE(outline) << "no pixel of the plane colour next to " << edge[0] << ", " << edge[1];
}

TEST(Overview, TheCropBoxIsDrawnWhereItCutsSomethingOff) {
    const Views v;
    const Image without = v.draw(unclipped());
    const auto countCropColour = [](const Image& image) {
        int n = 0;
        for (int y = 0; y < image.height; ++y)
            for (int x = 0; x < image.width; ++x) {
                const float* p = image.pixel(x, y);
                n += p[0] == kOverviewCropColour[0] && p[1] == kOverviewCropColour[1] && p[2] == kOverviewCropColour[2];
            }
        return n;
    };
    EXPECT_EQ(countCropColour(without), 0);
    // A crop equal to the volume's box (what resolveScene makes of no crop) draws nothing more.
    EXPECT_EQ(v.draw(unclipped()).rgb, without.rgb);
    TzRenderParams cropped = unclipped();
    cropped.crop_min[0] = 10, cropped.crop_max[0] = 30;
    cropped.crop_min[2] = 5;
    const Image with = v.draw(cropped);
    EXPECT_GT(countCropColour(with), 100);
    writeImagesAtomically({{"/tmp/tinviz-overview-crop-test.png", &with}});
    // One of its corners, (10, 0, 5), is drawn in the crop colour (or a neighbour is).
    const auto corner = projected(v.overview, {10, 0, 5});
    int near = 0;
    for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
            const float* p = with.pixel(int(corner[0]) + dx, int(corner[1]) + dy);
            near += p[0] == kOverviewCropColour[0] && p[1] == kOverviewCropColour[1] && p[2] == kOverviewCropColour[2];
        }
    EXPECT_GT(near, 0);
    // A crop that holds nothing (resolveScene's box at −1) is not drawn.
    TzRenderParams empty = unclipped();
    for (int a = 0; a < 3; ++a) empty.crop_min[a] = empty.crop_max[a] = -1;
    EXPECT_EQ(countCropColour(v.draw(empty)), 0);
}

}  // namespace
