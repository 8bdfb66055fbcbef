#pragma once
// Functional Bezier transfer functions (METHOD §4, E1): control points (x_i, y_i), x a data
// value inside the channel's display window and non-decreasing, y an opacity in [0, 1]
// (opacity = 1 − the paper's transparency). n + 1 points give degree n; equal x values give
// a step. The lookup table over the window is what both casters read.
//
// Equal x values: a run of consecutive points with the same x is a break point. The polygon is
// split there into independent Bezier pieces (the one before ends at the run's first point, the
// one after starts at the run's last point) joined by a vertical jump, because a single Bezier
// curve with a repeated x only rises steeply, never exactly. So [(lo,0),(T,0),(T,1),(hi,1)] is
// an exact threshold at T. At the jump's x the value is the one above it (the run's last y):
// right-continuous, like thresholding, which keeps v >= T. Within a piece, ordinary E1 of the
// piece's points; a curve without repeated x is one piece. docs/transfer-functions.md.
#include <array>
#include <string>
#include <vector>

namespace tinviz {

struct ControlPoint {
    double x = 0;  // data value
    double y = 0;  // opacity
    bool operator==(const ControlPoint&) const = default;
};

// The most control points a curve may have (degree 255). Table building costs O(n) per table
// entry and bisection step: 256 points over a 16-bit channel's 4096 entries build in ~0.15 s
// here (64 points took 2.5 s with de Casteljau); the paper's tool and real curves use a handful.
inline constexpr std::size_t kMaxControlPoints = 256;

class BezierCurve {
public:
    // Validates the points: at least two, none NaN/infinite, x non-decreasing and inside the
    // window [window[0], window[1]], y in [0, 1]. Errors (tinviz::Error) name the channel and
    // the point: "channel DNA: transfer point 2 (x 900, y 0.4): x is below point 1's x 1000".
    static BezierCurve make(std::vector<ControlPoint> points, std::array<double, 2> window,
                            const std::string& channel_name);

    const std::vector<ControlPoint>& points() const { return points_; }
    int degree() const { return int(points_.size()) - 1; }

    // E1 at parameter s ∈ [0, 1] (de Casteljau, stable at any degree), over the whole control
    // polygon. Where points share x, opacityAt follows the split pieces instead, so to draw
    // the opacity curve sample opacityAt over data values (or the table), not evaluate.
    ControlPoint evaluate(double s) const;

    // Opacity for data value v: y(s*) where x(s*) = v on the piece holding v. Values below
    // the first point's x take its y, values at or above the last point's x the last y. (x(s)
    // is strictly increasing on each piece; s* is found by bisection to 1e-12 in s, degree-1
    // pieces in closed form; see transfer_function.cpp.)
    double opacityAt(double value) const;

private:
    std::vector<ControlPoint> points_;
};

// The curve sampled at the table's nodes: entry i holds opacityAt(window[0] + i/(entries−1) ·
// (window[1] − window[0])).
std::vector<float> bezierTable(const BezierCurve& curve, std::array<double, 2> window, int entries);

}  // namespace tinviz
