// Functional Bezier transfer functions (METHOD §4, E1) and the lookup tables built from them.
//
// How a data value v becomes an opacity (docs/transfer-functions.md says the same for users):
//
// * Pieces. A run of consecutive control points with the same x is a break point: the control
//   polygon is split there into independent Bezier pieces, the one before the run ending at the
//   run's first point and the one after it starting at the run's last point. The curve jumps
//   vertically at that x. A single Bezier curve with a repeated x only rises steeply, never
//   exactly; the issue asks for equal x to give a step (thresholding being the step from 0 to
//   1), and only a split gives one. Within a piece the x values strictly increase and the piece
//   is ordinary E1 of its own points; a curve without repeated x is one piece, all of E1.
// * Right-continuity. At a break point x itself the value is the run's last y (the value just
//   above the step), so a threshold [(lo,0),(T,0),(T,1),(hi,1)] keeps v >= T as thresholding
//   does ("values below a level set to zero").
// * Outside the points. v < x_0 gives y_0 and v >= x_n gives y_n. (If x_0 = x_1 the curve
//   starts with a step, so v = x_0 already gives the value above it, by right-continuity.)
// * Solving x(s) = v inside a piece: x(s) is a Bernstein polynomial whose coefficients strictly
//   increase, so it is strictly increasing on [0, 1] (its derivative is a positive combination
//   of Bernstein polynomials). Bisection on s ∈ [0, 1] until the bracket is at most 1e-12 wide
//   always converges, whatever the degree or how flat x(s) is; the midpoint of the final
//   bracket is s*. The tolerance is in s, not in x, because y's error is what matters: it is at
//   most |y'(s)| · 5e-13 <= degree · 5e-13, however steep the curve is in v. Degree-1 pieces
//   are solved in closed form, so two points give exactly the linear ramp.
// * All arithmetic is double. evaluate() uses de Casteljau's algorithm with std::lerp (exact at
//   the ends, monotone in s, constant when both inputs are equal); solving a piece uses an O(n)
//   Bernstein sum with non-negative terms (BernsteinPiece), equally accurate and n times
//   cheaper, so tables of curves with hundreds of points build in a fraction of a second.
#include "host/scene/transfer_function.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <fmt/format.h>
#include <utility>

#include "host/error.h"

namespace tinviz {

namespace {

constexpr double kBisectionTolerance = 1e-12;  // width of the final bracket in s

// De Casteljau on one coordinate of points[first..last], using `work` as scratch.
double deCasteljau(const std::vector<ControlPoint>& points, std::size_t first, std::size_t last,
                   double ControlPoint::*coordinate, double s, std::vector<double>& work) {
    work.clear();
    for (std::size_t i = first; i <= last; ++i) work.push_back(points[i].*coordinate);
    for (std::size_t level = work.size() - 1; level > 0; --level)
        for (std::size_t i = 0; i < level; ++i) work[i] = std::lerp(work[i], work[i + 1], s);
    return work[0];
}

// One coordinate of a Bernstein polynomial, evaluated in O(n) instead of de Casteljau's
// O(n²): with t = s/(1−s), B(s) = (1−s)^n · Σ C(n,i) tⁱ cᵢ for s <= 1/2, and the mirror image
// (t = (1−s)/s, coefficients reversed, times sⁿ) above, so that t <= 1 and no power
// underflows below degree ~1000. The coefficients are shifted to be >= 0 (x relative to the
// piece's first x; y is an opacity), so every term is non-negative and the sum has a relative
// error of a few n·ε, like de Casteljau's (tests compare the two at degree 255). This is what
// makes tables of high-degree curves cheap: 256 points over 4096 entries in ~0.15 s.
class BernsteinPiece {
public:
    BernsteinPiece(const std::vector<ControlPoint>& points, std::size_t first, std::size_t last,
                   double ControlPoint::*coordinate, double offset)
        : degree_(int(last - first)) {
        double binomial = 1;  // C(n, i), built incrementally
        for (int i = 0; i <= degree_; ++i) {
            if (i > 0) binomial = binomial * double(degree_ - i + 1) / double(i);
            weighted_.push_back(binomial * (points[first + std::size_t(i)].*coordinate - offset));
        }
    }

    double operator()(double s) const {
        const bool low = s <= 0.5;
        const double t = low ? s / (1 - s) : (1 - s) / s;
        double sum = 0, power = 1;
        for (int i = 0; i <= degree_; ++i) {
            sum += power * weighted_[std::size_t(low ? i : degree_ - i)];
            power *= t;
        }
        return sum * std::pow(low ? 1 - s : s, degree_);
    }

private:
    int degree_;
    std::vector<double> weighted_;  // C(n, i) · (cᵢ − offset)
};

// y(s*) where x(s*) = value, for the piece points[first..last] (x strictly increasing) and
// points[first].x <= value < points[last].x.
double solvePiece(const std::vector<ControlPoint>& points, std::size_t first, std::size_t last,
                  double value) {
    const ControlPoint& a = points[first];
    if (value <= a.x) return a.y;
    if (last == first + 1) {
        const ControlPoint& b = points[last];
        return std::lerp(a.y, b.y, (value - a.x) / (b.x - a.x));
    }
    const BernsteinPiece x(points, first, last, &ControlPoint::x, a.x);
    const BernsteinPiece y(points, first, last, &ControlPoint::y, 0.0);
    const double target = value - a.x;
    double lo = 0, hi = 1;
    while (hi - lo > kBisectionTolerance) {
        const double mid = 0.5 * (lo + hi);
        if (x(mid) < target)
            lo = mid;
        else
            hi = mid;
    }
    return std::clamp(y(0.5 * (lo + hi)), 0.0, 1.0);  // y in [0, 1]; rounding may leave it by an ulp
}

}  // namespace

BezierCurve BezierCurve::make(std::vector<ControlPoint> points, std::array<double, 2> window,
                              const std::string& channel_name) {
    if (points.size() < 2)
        throw Error(fmt::format("channel {}: a Bezier transfer function needs at least 2 control points, got {}",
                                channel_name, points.size()));
    if (points.size() > kMaxControlPoints)
        throw Error(fmt::format("channel {}: a Bezier transfer function takes at most {} control points, got {}",
                                channel_name, kMaxControlPoints, points.size()));
    if (!std::isfinite(window[0]) || !std::isfinite(window[1]) || window[1] <= window[0])
        throw Error(fmt::format("channel {}: the transfer function's window [{}, {}] is empty", channel_name,
                                window[0], window[1]));
    for (std::size_t i = 0; i < points.size(); ++i) {
        const ControlPoint& p = points[i];
        const auto fail = [&](const std::string& problem) {
            throw Error(fmt::format("channel {}: transfer point {} (x {}, y {}): {}", channel_name, i, p.x, p.y,
                                    problem));
        };
        if (!std::isfinite(p.x)) fail("x is not a finite number");
        if (!std::isfinite(p.y)) fail("y is not a finite number");
        if (p.y < 0 || p.y > 1) fail("y is outside [0, 1]");
        if (p.x < window[0] || p.x > window[1])
            fail(fmt::format("x is outside the window [{}, {}]", window[0], window[1]));
        if (i > 0 && p.x < points[i - 1].x) fail(fmt::format("x is below point {}'s x {}", i - 1, points[i - 1].x));
    }
    BezierCurve curve;
    curve.points_ = std::move(points);
    return curve;
}

ControlPoint BezierCurve::evaluate(double s) const {
    std::vector<double> work;
    work.reserve(points_.size());
    const std::size_t last = points_.size() - 1;
    return {deCasteljau(points_, 0, last, &ControlPoint::x, s, work),
            deCasteljau(points_, 0, last, &ControlPoint::y, s, work)};
}

double BezierCurve::opacityAt(double value) const {
    const std::size_t n = points_.size() - 1;
    if (!(value >= points_[0].x)) return points_[0].y;  // NaN too: data values are never NaN
    if (value >= points_[n].x) return points_[n].y;
    // Walk the pieces: [first, last] with strictly increasing x, then skip the run of equal x
    // that ends it (the next piece starts at the run's last point). The piece that holds
    // value is the one with x_first <= value < x_last; pieces of one point have an empty range.
    std::size_t first = 0;
    while (first < n) {
        std::size_t last = first;
        while (last < n && points_[last + 1].x > points_[last].x) ++last;
        if (last > first && value < points_[last].x) return solvePiece(points_, first, last, value);
        std::size_t next = last;
        while (next < n && points_[next + 1].x == points_[next].x) ++next;
        first = next;
    }
    return points_[n].y;  // not reached: value < x_n lies in some piece
}

std::vector<float> bezierTable(const BezierCurve& curve, std::array<double, 2> window, int entries) {
    if (entries < 2) throw Error(fmt::format("a transfer function table needs at least 2 entries, got {}", entries));
    std::vector<float> table(static_cast<std::size_t>(entries));
    const double span = window[1] - window[0];
    for (int i = 0; i < entries; ++i) {
        // span·i/(entries−1), not i/(entries−1)·span: for an integer window with one entry per
        // value (8-bit data over [0, 255]) every node is then exactly an integer value.
        const double value = i == entries - 1 ? window[1] : window[0] + span * double(i) / double(entries - 1);
        table[std::size_t(i)] = float(curve.opacityAt(value));
    }
    return table;
}

}  // namespace tinviz
