// Bezier transfer functions (issue 4 §2): closed forms, endpoints, monotonicity, equal-x steps,
// stability at degree 10 and at the largest degree allowed, and the errors for bad control points.
#include "host/scene/transfer_function.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "host/error.h"

namespace tinviz {
namespace {

using Points = std::vector<ControlPoint>;

// An independent oracle: E1 summed directly in Bernstein form (not de Casteljau) in long
// double, x(s) = v solved by bisection far below double precision.
long double bernsteinLong(const Points& p, double ControlPoint::*coordinate, long double s) {
    const std::size_t n = p.size() - 1;
    std::vector<long double> s_pow(n + 1, 1.0L), t_pow(n + 1, 1.0L);  // s^i and (1 − s)^i
    for (std::size_t i = 1; i <= n; ++i) {
        s_pow[i] = s_pow[i - 1] * s;
        t_pow[i] = t_pow[i - 1] * (1.0L - s);
    }
    long double sum = 0, binom = 1;
    for (std::size_t i = 0; i <= n; ++i) {
        if (i > 0) binom = binom * (long double)(n - i + 1) / (long double)i;
        sum += binom * s_pow[i] * t_pow[n - i] * (long double)(p[i].*coordinate);
    }
    return sum;
}

long double opacityLong(const Points& p, double value) {
    if (value <= p.front().x) return p.front().y;
    if (value >= p.back().x) return p.back().y;
    long double lo = 0, hi = 1;
    for (int k = 0; k < 70; ++k) {  // 2^-70: below long double's resolution
        const long double mid = 0.5L * (lo + hi);
        (bernsteinLong(p, &ControlPoint::x, mid) < (long double)value ? lo : hi) = mid;
    }
    return bernsteinLong(p, &ControlPoint::y, 0.5L * (lo + hi));
}

double nodeValue(std::array<double, 2> window, int entries, int i) {
    return window[0] + (window[1] - window[0]) * double(i) / double(entries - 1);
}

std::string errorOf(const Points& points, std::array<double, 2> window = {0, 255}) {
    try {
        BezierCurve::make(points, window, "DNA");
    } catch (const Error& e) {
        return e.what();
    }
    return "";
}

TEST(BezierCurve, TwoPointsGiveExactlyTheLinearRamp) {
    const std::array<double, 2> window{100, 3000};
    const auto curve = BezierCurve::make({{400, 0.1}, {2200, 0.9}}, window, "DNA");
    EXPECT_EQ(curve.degree(), 1);
    for (int entries : {256, 4096}) {
        const auto table = bezierTable(curve, window, entries);
        ASSERT_EQ(int(table.size()), entries);
        for (int i = 0; i < entries; ++i) {
            const double v = nodeValue(window, entries, i);
            const double expected = v <= 400 ? 0.1 : v >= 2200 ? 0.9 : 0.1 + 0.8 * (v - 400) / 1800;
            EXPECT_NEAR(table[std::size_t(i)], expected, 1e-7) << "entry " << i;
        }
    }
    for (double v = 400; v <= 2200; v += 7.25)
        EXPECT_NEAR(curve.opacityAt(v), 0.1 + 0.8 * (v - 400) / 1800, 1e-15) << v;
}

TEST(BezierCurve, QuadraticMatchesItsClosedForm) {
    // x evenly spaced, so x(s) is linear and s = (v − x0)/(x2 − x0) exactly.
    const Points p{{0, 0.2}, {1000, 1.0}, {2000, 0.0}};
    const auto curve = BezierCurve::make(p, {0, 4095}, "DNA");
    EXPECT_EQ(curve.degree(), 2);
    for (double v = 0; v <= 2000; v += 3.125) {
        const double s = v / 2000;
        const double expected = (1 - s) * (1 - s) * 0.2 + 2 * s * (1 - s) * 1.0 + s * s * 0.0;
        EXPECT_NEAR(curve.opacityAt(v), expected, 1e-11) << v;
    }
    // And E1 itself at parameter s.
    for (double s = 0; s <= 1; s += 1.0 / 64) {
        const ControlPoint c = curve.evaluate(s);
        EXPECT_NEAR(c.x, 2000 * s, 1e-10);
        EXPECT_NEAR(c.y, (1 - s) * (1 - s) * 0.2 + 2 * s * (1 - s), 1e-14);
    }
}

TEST(BezierCurve, PassesThroughFirstAndLastControlPoints) {
    const std::array<double, 2> window{0, 4095};
    const Points p{{300, 0.35}, {500, 0.9}, {1700, 0.05}, {2500, 1.0}, {3900, 0.6}};
    const auto curve = BezierCurve::make(p, window, "DNA");
    EXPECT_EQ(curve.evaluate(0).x, 300);
    EXPECT_EQ(curve.evaluate(0).y, 0.35);
    EXPECT_EQ(curve.evaluate(1).x, 3900);
    EXPECT_EQ(curve.evaluate(1).y, 0.6);
    EXPECT_EQ(curve.opacityAt(300), 0.35);
    EXPECT_EQ(curve.opacityAt(3900), 0.6);
    EXPECT_NEAR(curve.opacityAt(300.001), 0.35, 1e-4);  // continuous at the ends
    EXPECT_NEAR(curve.opacityAt(3899.999), 0.6, 1e-4);
    EXPECT_EQ(curve.opacityAt(0), 0.35);  // outside the points: the end values
    EXPECT_EQ(curve.opacityAt(4095), 0.6);
    const auto table = bezierTable(curve, window, 4096);
    EXPECT_EQ(table.front(), 0.35f);
    EXPECT_EQ(table.back(), 0.6f);
    EXPECT_EQ(table[300], 0.35f);
    EXPECT_EQ(table[3900], 0.6f);
}

TEST(BezierCurve, MonotoneControlValuesGiveMonotoneTable) {
    const std::array<double, 2> window{0, 4095};
    const std::vector<Points> curves{
        {{0, 0}, {4095, 1}},
        {{200, 0}, {2000, 0}, {2100, 1}, {4000, 1}},
        {{0, 0}, {10, 0.7}, {20, 0.7}, {3000, 0.8}, {3010, 1}},
        {{500, 0.1}, {600, 0.1}, {700, 0.2}, {800, 0.2}, {900, 0.5}, {1000, 0.5}, {3000, 0.9}},
        {{100, 0}, {1000, 0.2}, {1000, 0.6}, {2000, 0.6}, {2500, 1}},  // with a step
    };
    for (const Points& p : curves) {
        const auto curve = BezierCurve::make(p, window, "DNA");
        for (int entries : {256, 4096}) {
            const auto table = bezierTable(curve, window, entries);
            for (std::size_t i = 1; i < table.size(); ++i)
                ASSERT_GE(table[i], table[i - 1]) << "curve of " << p.size() << " points, entry " << i;
        }
        double previous = curve.opacityAt(0);
        for (double v = 0; v <= 4095; v += 0.37) {
            const double y = curve.opacityAt(v);
            ASSERT_GE(y, previous) << v;
            previous = y;
        }
    }
}

TEST(BezierCurve, EqualXGivesAStep) {
    const std::array<double, 2> window{0, 255};
    const auto threshold = BezierCurve::make({{0, 0}, {100, 0}, {100, 1}, {255, 1}}, window, "DNA");
    for (int v = 0; v < 100; ++v) EXPECT_EQ(threshold.opacityAt(v), 0.0) << v;
    EXPECT_EQ(threshold.opacityAt(99.999), 0.0);
    for (int v = 100; v <= 255; ++v) EXPECT_EQ(threshold.opacityAt(v), 1.0) << v;  // v >= T kept
    const auto table = bezierTable(threshold, window, 256);
    for (int i = 0; i < 256; ++i) EXPECT_EQ(table[std::size_t(i)], i < 100 ? 0.0f : 1.0f) << i;

    // Only the two points of the step.
    const auto bare = BezierCurve::make({{100, 0}, {100, 1}}, window, "DNA");
    EXPECT_EQ(bare.opacityAt(99.5), 0.0);
    EXPECT_EQ(bare.opacityAt(100), 1.0);
    EXPECT_EQ(bare.opacityAt(200), 1.0);

    // A step inside a curve splits it into independent pieces: each piece is E1 of its own
    // points (here two quadratics with evenly spaced x), with a jump between them.
    const auto split = BezierCurve::make({{0, 0}, {50, 0.8}, {100, 0.2}, {100, 0.5}, {100, 0.9},
                                          {150, 0.1}, {200, 0.4}},
                                         window, "DNA");
    const auto quad = [](double y0, double y1, double y2, double s) {
        return (1 - s) * (1 - s) * y0 + 2 * s * (1 - s) * y1 + s * s * y2;
    };
    for (double v = 0; v < 100; v += 0.5) EXPECT_NEAR(split.opacityAt(v), quad(0, 0.8, 0.2, v / 100), 1e-11) << v;
    for (double v = 100; v <= 200; v += 0.5)
        EXPECT_NEAR(split.opacityAt(v), quad(0.9, 0.1, 0.4, (v - 100) / 100), 1e-11) << v;
    EXPECT_EQ(split.opacityAt(100), 0.9);  // the value above the jump
    EXPECT_NEAR(split.opacityAt(100 - 1e-9), 0.2, 1e-9);

    // Steps at the ends of the points.
    const auto starts = BezierCurve::make({{20, 0.1}, {20, 0.7}, {220, 0.3}}, window, "DNA");
    EXPECT_EQ(starts.opacityAt(19.99), 0.1);
    EXPECT_EQ(starts.opacityAt(20), 0.7);
    EXPECT_NEAR(starts.opacityAt(120), 0.5, 1e-15);
    const auto ends = BezierCurve::make({{20, 0.3}, {220, 0.7}, {220, 0.0}}, window, "DNA");
    EXPECT_NEAR(ends.opacityAt(219.99), 0.7, 1e-4);
    EXPECT_EQ(ends.opacityAt(220), 0.0);
    EXPECT_EQ(ends.opacityAt(255), 0.0);
}

TEST(BezierCurve, DegreeTenStaysStable) {
    const std::array<double, 2> window{0, 4095};
    const Points p{{0, 0},      {40, 1},     {90, 0},     {400, 1},    {1000, 0}, {1001, 1},
                   {2500, 0.3}, {2600, 0.9}, {3900, 0.1}, {4000, 1.0}, {4095, 0.25}};
    const auto curve = BezierCurve::make(p, window, "DNA");
    EXPECT_EQ(curve.degree(), 10);
    EXPECT_EQ(curve.opacityAt(0), 0.0);
    EXPECT_EQ(curve.opacityAt(4095), 0.25);
    for (double s = 0; s <= 1; s += 1.0 / 1024) {
        const ControlPoint c = curve.evaluate(s);
        EXPECT_NEAR(c.x, double(bernsteinLong(p, &ControlPoint::x, s)), 1e-9) << s;
        EXPECT_NEAR(c.y, double(bernsteinLong(p, &ControlPoint::y, s)), 1e-12) << s;
    }
    double worst = 0;
    for (double v = 0; v <= 4095; v += 1.731) {
        const double y = curve.opacityAt(v);
        ASSERT_TRUE(std::isfinite(y)) << v;
        ASSERT_GE(y, 0.0) << v;
        ASSERT_LE(y, 1.0) << v;
        worst = std::max(worst, std::abs(y - double(opacityLong(p, v))));
    }
    EXPECT_LT(worst, 1e-9);
    const auto table = bezierTable(curve, window, 4096);
    for (std::size_t i = 0; i < table.size(); ++i) {
        ASSERT_TRUE(std::isfinite(table[i]));
        ASSERT_GE(table[i], 0.0f);
        ASSERT_LE(table[i], 1.0f);
        EXPECT_NEAR(table[i], double(opacityLong(p, double(i))), 1e-7) << i;
    }
    EXPECT_EQ(table.front(), 0.0f);
    EXPECT_EQ(table.back(), 0.25f);
}

TEST(BezierCurve, TooFewPoints) {
    EXPECT_EQ(errorOf({}), "channel DNA: a Bezier transfer function needs at least 2 control points, got 0");
    EXPECT_EQ(errorOf({{10, 0.5}}), "channel DNA: a Bezier transfer function needs at least 2 control points, got 1");
}

TEST(BezierCurve, NotANumber) {
    const double nan = std::nan("");
    EXPECT_EQ(errorOf({{0, 0}, {nan, 0.5}, {255, 1}}),
              "channel DNA: transfer point 1 (x nan, y 0.5): x is not a finite number");
    EXPECT_EQ(errorOf({{0, 0}, {10, 0.5}, {255, nan}}),
              "channel DNA: transfer point 2 (x 255, y nan): y is not a finite number");
    EXPECT_EQ(errorOf({{0, 0}, {HUGE_VAL, 0.5}}),
              "channel DNA: transfer point 1 (x inf, y 0.5): x is not a finite number");
}

TEST(BezierCurve, OutOfOrder) {
    EXPECT_EQ(errorOf({{0, 0}, {1000, 0.2}, {900, 0.4}, {4095, 1}}, {0, 4095}),
              "channel DNA: transfer point 2 (x 900, y 0.4): x is below point 1's x 1000");
}

TEST(BezierCurve, OutsideTheWindow) {
    EXPECT_EQ(errorOf({{5, 0}, {300, 1}}, {10, 255}),
              "channel DNA: transfer point 0 (x 5, y 0): x is outside the window [10, 255]");
    EXPECT_EQ(errorOf({{10, 0}, {255.5, 1}}, {10, 255}),
              "channel DNA: transfer point 1 (x 255.5, y 1): x is outside the window [10, 255]");
}

TEST(BezierCurve, OpacityOutsideZeroOne) {
    EXPECT_EQ(errorOf({{0, 0}, {100, 1.25}, {255, 1}}),
              "channel DNA: transfer point 1 (x 100, y 1.25): y is outside [0, 1]");
    EXPECT_EQ(errorOf({{0, -0.1}, {255, 1}}), "channel DNA: transfer point 0 (x 0, y -0.1): y is outside [0, 1]");
}

TEST(BezierCurve, EmptyWindowAndTinyTable) {
    EXPECT_EQ(errorOf({{0, 0}, {1, 1}}, {5, 5}), "channel DNA: the transfer function's window [5, 5] is empty");
    const auto curve = BezierCurve::make({{0, 0}, {255, 1}}, {0, 255}, "DNA");
    EXPECT_THROW(bezierTable(curve, {0, 255}, 1), Error);
}

}  // namespace
TEST(BezierCurve, ControlPointsAreBoundedSoThatTablesBuildInBoundedTime) {
    std::vector<ControlPoint> points;
    for (std::size_t i = 0; i < kMaxControlPoints; ++i) points.push_back({double(i), 0.5});
    EXPECT_NO_THROW(BezierCurve::make(points, {0, 255}, "c0"));
    points.push_back({200, 0.5});
    try {
        BezierCurve::make(points, {0, 255}, "c0");
        FAIL() << kMaxControlPoints + 1 << " points were accepted";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find(fmt::format("at most {}", kMaxControlPoints)), std::string::npos)
            << e.what();
    }
}

TEST(BezierCurve, HighDegreeCurvesAreSolvedAsAccuratelyAsDeCasteljauEvaluatesThem) {
    // The table's solver (an O(n) Bernstein sum) against evaluate() (de Casteljau, O(n²)) on
    // the largest curve allowed: for points (x(s), y(s)) of the curve, opacityAt(x(s)) must
    // give y(s) back. An uneven x spacing and a wiggly y make every coefficient matter.
    std::vector<ControlPoint> points;
    const std::size_t n = kMaxControlPoints;
    for (std::size_t i = 0; i < n; ++i) {
        const double u = double(i) / double(n - 1);
        points.push_back({4095.0 * u * u * (3 - 2 * u), 0.5 + 0.45 * std::sin(0.37 * double(i))});
    }
    const auto curve = BezierCurve::make(points, {0, 4095}, "c0");
    double worst = 0;
    for (int k = 1; k < 200; ++k) {
        const ControlPoint p = curve.evaluate(double(k) / 200);
        worst = std::max(worst, std::abs(curve.opacityAt(p.x) - p.y));
    }
    EXPECT_LT(worst, 1e-9);
    // And the table of a 16-bit channel (4096 entries) holds those opacities at its nodes.
    const auto table = bezierTable(curve, {0, 4095}, 4096);
    ASSERT_EQ(table.size(), 4096u);
    for (int i : {0, 1, 100, 2047, 4000, 4095})
        EXPECT_FLOAT_EQ(table[std::size_t(i)], float(curve.opacityAt(double(i))));
    // y stays in the convex hull of the points' y even at degree 255.
    for (float a : table) {
        EXPECT_GE(a, 0.05f - 1e-6f);
        EXPECT_LE(a, 0.95f + 1e-6f);
    }
}

}  // namespace tinviz
