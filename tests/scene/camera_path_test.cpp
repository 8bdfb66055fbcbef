// Navigation moves against closed forms, and key-frame paths: exact at the keys, equal steps
// at constant speed, continuous orientations, interpolated settings, and errors that name the
// key frame.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>

#include <fmt/format.h>

#include "host/scene/camera_path.h"
#include "host/error.h"

namespace {

using namespace tinviz;

double distance(const Vec3& a, const Vec3& b) { return length(a - b); }

double angleDeg(const Vec3& a, const Vec3& b) {
    return std::acos(std::clamp(dot(normalize(a), normalize(b)), -1.0, 1.0)) * 180 / std::numbers::pi;
}

void expectNear(const Vec3& a, const Vec3& b, double tol, const std::string& what) {
    EXPECT_LE(distance(a, b), tol) << what << ": (" << a[0] << ", " << a[1] << ", " << a[2]
                                   << ") vs (" << b[0] << ", " << b[1] << ", " << b[2] << ")";
}

void expectOrthonormal(const Camera& c, double tol = 1e-12) {
    EXPECT_NEAR(length(c.forward), 1, tol);
    EXPECT_NEAR(length(c.up), 1, tol);
    EXPECT_NEAR(dot(c.forward, c.up), 0, tol);
}

// The default-style camera: forward +z, up −y, so right = +x.
Camera standard() { return Camera::lookAt({1, 2, 3}, {1, 2, 13}, {0, -1, 0}, 40); }

// ---- Navigation ----

TEST(Navigation, TranslateMovesAlongTheCameraAxes) {
    Camera c = standard();
    translate(c, 10, 2, 3);  // forward +z, right +x, up −y
    expectNear(c.eye, {1 + 2, 2 - 3, 3 + 10}, 1e-12, "eye");
    expectNear(c.forward, {0, 0, 1}, 1e-15, "forward unchanged");
}

TEST(Navigation, YawNinetyTurnsForwardIntoRight) {
    Camera c = standard();
    const Vec3 right = c.right();
    yaw(c, 90);
    expectNear(c.forward, right, 1e-12, "forward after yaw +90");
    expectNear(c.up, {0, -1, 0}, 1e-12, "up is the yaw axis");
    expectNear(c.eye, {1, 2, 3}, 0, "eye stays");
    yaw(c, -90);
    expectNear(c.forward, {0, 0, 1}, 1e-12, "yaw back");
    yaw(c, 30);
    EXPECT_NEAR(angleDeg(c.forward, {0, 0, 1}), 30, 1e-9);
}

TEST(Navigation, PitchNinetyTurnsForwardIntoUp) {
    Camera c = standard();
    const Vec3 up = c.up, forward = c.forward;
    pitch(c, 90);
    expectNear(c.forward, up, 1e-12, "forward after pitch +90");
    expectNear(c.up, -1.0 * forward, 1e-12, "up after pitch +90");
    expectNear(c.right(), {1, 0, 0}, 1e-12, "right is the pitch axis");
}

TEST(Navigation, RollNinetyTurnsUpIntoRight) {
    Camera c = standard();
    const Vec3 right = c.right();
    roll(c, 90);
    expectNear(c.up, right, 1e-12, "up after roll +90");
    expectNear(c.forward, {0, 0, 1}, 1e-12, "forward is the roll axis");
    roll(c, 180);
    expectNear(c.up, -1.0 * right, 1e-12, "up after another 180");
}

TEST(Navigation, OrbitKeepsTheDistanceAndAimsAtTheTarget) {
    Camera c = standard();
    const Vec3 target{1, 2, 13};
    orbit(c, target, 90, 0);
    // Azimuth +90 about up (−y): the eye swings to the camera's right side of the target.
    expectNear(c.eye, {11, 2, 13}, 1e-9, "eye after orbit 90");
    expectNear(c.forward, {-1, 0, 0}, 1e-12, "looks at the target");
    expectNear(c.up, {0, -1, 0}, 1e-12, "up unchanged by azimuth");
    orbit(c, target, 0, 30);  // elevation: the eye rises (along up = −y)
    EXPECT_NEAR(distance(c.eye, target), 10, 1e-9);
    EXPECT_NEAR(c.eye[1], 2 - 10 * std::sin(30 * std::numbers::pi / 180), 1e-9);
    expectNear(c.forward, normalize(target - c.eye), 1e-12, "aims at the target");
    expectOrthonormal(c);

    // A camera not looking at the target ends up looking at it, at the same distance.
    Camera d = standard();
    const Vec3 elsewhere{5, -4, 7};
    const double r = distance(d.eye, elsewhere);
    orbit(d, elsewhere, 37, -12);
    EXPECT_NEAR(distance(d.eye, elsewhere), r, 1e-9);
    expectNear(d.forward, normalize(elsewhere - d.eye), 1e-12, "aims at the other target");
    expectOrthonormal(d);
    EXPECT_THROW(orbit(d, d.eye, 10, 0), Error);
}

TEST(Navigation, ZoomDividesTheFov) {
    Camera c = standard();
    zoom(c, 2);
    EXPECT_DOUBLE_EQ(c.fov_deg, 20);
    zoom(c, 0.5);
    EXPECT_DOUBLE_EQ(c.fov_deg, 40);
    zoom(c, 0.01);
    EXPECT_DOUBLE_EQ(c.fov_deg, 179);  // clamped
    EXPECT_THROW(zoom(c, 0), Error);
    EXPECT_THROW(zoom(c, -1), Error);
    EXPECT_THROW(zoom(c, std::nan("")), Error);
}

TEST(Navigation, StaysOrthonormalAfterAThousandRandomMoves) {
    Camera c = standard();
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> angle(-180, 180), step(-50, 50);
    for (int i = 0; i < 1000; ++i) {
        switch (i % 6) {
            case 0: yaw(c, angle(rng)); break;
            case 1: pitch(c, angle(rng)); break;
            case 2: roll(c, angle(rng)); break;
            case 3: orbit(c, {step(rng), step(rng), step(rng) + 200}, angle(rng), angle(rng) / 2); break;
            case 4: translate(c, step(rng), step(rng), step(rng)); break;
            default: zoom(c, std::exp(step(rng) / 100)); break;
        }
    }
    expectOrthonormal(c, 1e-12);
    EXPECT_GT(c.fov_deg, 0);
    EXPECT_LE(c.fov_deg, 179);
}

// ---- Paths ----

KeyFrame key(double frame, const Vec3& eye, const Vec3& target, const Vec3& up = {0, -1, 0},
             double fov = 30) {
    KeyFrame k;
    k.frame = frame;
    k.camera = Camera::lookAt(eye, target, up, fov);
    return k;
}

std::vector<KeyFrame> wigglyKeys() {
    return {key(0, {0, 0, -100}, {0, 0, 0}), key(10, {80, 10, -60}, {0, 0, 0}, {0.2, -1, 0}, 40),
            key(25, {100, -30, 20}, {10, 0, 0}, {0, -1, 0.3}, 20),
            key(31, {20, 5, 90}, {0, 20, 0}, {1, -1, 0}, 35), key(60, {-70, 0, 0}, {0, 0, 0})};
}

TEST(CameraPath, PassesExactlyThroughEveryKeyFrame) {
    const auto keys = wigglyKeys();
    const CameraPath path(keys);
    EXPECT_EQ(path.frameCount(), 61);
    for (const KeyFrame& k : keys) {
        const Camera c = path.cameraAt(k.frame);
        const std::string what = fmt::format("frame {}", k.frame);
        expectNear(c.eye, k.camera.eye, 1e-9, what + " eye");
        expectNear(c.forward, k.camera.forward, 1e-9, what + " forward");
        expectNear(c.up, k.camera.up, 1e-9, what + " up");
        EXPECT_NEAR(c.fov_deg, k.camera.fov_deg, 1e-9) << what;
    }
    // Between keys the path is smooth: no step between consecutive tenths of a frame is far
    // above its neighbours (a cusp or a jump would be).
    double max_step = 0, total = 0;
    int n = 0;
    for (double f = 0; f < 60; f += 0.1, ++n) {
        const double s = distance(path.cameraAt(f).eye, path.cameraAt(f + 0.1).eye);
        max_step = std::max(max_step, s);
        total += s;
        expectOrthonormal(path.cameraAt(f), 1e-12);
    }
    EXPECT_LT(max_step, 5 * total / n);
    // Outside the keys the path holds the end cameras.
    expectNear(path.cameraAt(-5).eye, keys.front().camera.eye, 0, "before the first key");
    expectNear(path.cameraAt(99).eye, keys.back().camera.eye, 1e-9, "after the last key");
}

TEST(CameraPath, ConstantSpeedMakesEqualStepsAndKeepsTheEnds) {
    // Key frames far from equidistant in frame time: 5 frames for a long stretch, 50 for a short one.
    std::vector<KeyFrame> keys{key(0, {0, 0, -100}, {0, 0, 0}), key(5, {100, 0, -50}, {0, 0, 0}),
                               key(55, {110, 10, -40}, {0, 0, 0}), key(80, {0, 50, 100}, {0, 0, 0})};
    const CameraPath plain(keys, false), even(keys, true);
    auto ratio = [](const CameraPath& p) {
        double lo = 1e300, hi = 0;
        for (int f = 0; f + 1 < p.frameCount(); ++f) {
            const double s = distance(p.cameraAt(f).eye, p.cameraAt(f + 1).eye);
            lo = std::min(lo, s);
            hi = std::max(hi, s);
        }
        return hi / lo;
    };
    EXPECT_GT(ratio(plain), 5);  // the test is meaningful: without reparameterisation it is uneven
    EXPECT_LT(ratio(even), 1.01);
    // Along the curve (not the chord, which is shorter where the path turns tightly) the steps
    // are equal far more closely.
    double lo = 1e300, hi = 0;
    for (int f = 0; f + 1 < even.frameCount(); ++f) {
        double arc = 0;
        for (int j = 0; j < 100; ++j)
            arc += distance(even.cameraAt(f + j / 100.0).eye, even.cameraAt(f + (j + 1) / 100.0).eye);
        lo = std::min(lo, arc), hi = std::max(hi, arc);
    }
    EXPECT_LT(hi / lo, 1.001);
    expectNear(even.cameraAt(0).eye, keys.front().camera.eye, 1e-9, "first key");
    expectNear(even.cameraAt(80).eye, keys.back().camera.eye, 1e-9, "last key");
    expectNear(even.cameraAt(80).forward, keys.back().camera.forward, 1e-9, "last forward");
}

// Consecutive forwards turn by a bounded angle, none more than twice the mean: a flip or a
// long-way-round slerp would show as one big jump.
void expectContinuous(const CameraPath& path, double step, double max_deg, bool even = true) {
    std::vector<double> angles;
    for (double f = 0; f + step <= path.frameCount() - 1 + 1e-12; f += step) {
        const Camera a = path.cameraAt(f), b = path.cameraAt(f + step);
        angles.push_back(std::max(angleDeg(a.forward, b.forward), angleDeg(a.up, b.up)));
    }
    ASSERT_FALSE(angles.empty());
    double mean = 0;
    for (double a : angles) mean += a;
    mean /= double(angles.size());
    for (std::size_t i = 0; i < angles.size(); ++i) {
        EXPECT_LE(angles[i], max_deg) << "step " << i;
        if (even) {
            EXPECT_LE(angles[i], 2 * mean + 1e-9) << "step " << i;
        }
    }
}

TEST(CameraPath, TurntableIsAContinuousClosedOrbit) {
    const Vec3 centre{50, 40, 30};
    const int n = 72;
    const CameraPath path = CameraPath::turntable(centre, 200, 20, {0, -1, 0}, n, 35);
    EXPECT_EQ(path.frameCount(), n);
    for (int f = 0; f < n; ++f) {
        const Camera c = path.cameraAt(f);
        EXPECT_NEAR(distance(c.eye, centre), 200, 1e-9);
        expectNear(c.forward, normalize(centre - c.eye), 1e-9, "looks at the centre");
        // Elevation 20° above the plane perpendicular to the axis.
        EXPECT_NEAR(dot(c.eye - centre, Vec3{0, -1, 0}), 200 * std::sin(20 * std::numbers::pi / 180), 1e-9);
        EXPECT_DOUBLE_EQ(c.fov_deg, 35);
    }
    // Equal steps round the circle, and frame N would equal frame 0 (the step n−1 → 0 matches).
    const double step = distance(path.cameraAt(0).eye, path.cameraAt(1).eye);
    EXPECT_NEAR(distance(path.cameraAt(n - 1).eye, path.cameraAt(0).eye), step, 1e-9);
    expectContinuous(path, 0.25, 360.0 / n);
    EXPECT_THROW(CameraPath::turntable(centre, 200, 90, {0, 1, 0}, n, 35), Error);
    EXPECT_THROW(CameraPath::turntable(centre, 0, 0, {0, 1, 0}, n, 35), Error);
    EXPECT_THROW(CameraPath::turntable(centre, 10, 0, {0, 0, 0}, n, 35), Error);
}

TEST(CameraPath, KeysWhoseQuaternionsHaveOppositeSignsTurnTheShortWay) {
    // Yaws of 0°, 100°, 200°, 300°, 400° about −y: canonical quaternions (w ≥ 0) of consecutive
    // keys have negative dot products here (e.g. 100° vs 200° ≡ −160°), so slerp without the
    // sign flip would turn 260° instead of 100°.
    std::vector<KeyFrame> keys;
    Camera c = Camera::lookAt({0, 0, 0}, {0, 0, 1}, {0, -1, 0}, 30);
    for (int i = 0; i < 5; ++i) {
        KeyFrame k;
        k.frame = 10.0 * i;
        k.camera = c;
        keys.push_back(k);
        yaw(c, 100);
    }
    const CameraPath path(keys);
    // Each frame turns 10°: a long-way segment would turn 26° per frame.
    expectContinuous(path, 1, 10 + 1e-6);
    for (int f = 0; f < 40; ++f)
        EXPECT_NEAR(angleDeg(path.cameraAt(f).forward, path.cameraAt(f + 1).forward), 10, 1e-6) << f;
}

TEST(CameraPath, SettingsInterpolateAndFillGaps) {
    std::vector<KeyFrame> keys{key(0, {0, 0, -100}, {0, 0, 0}), key(10, {0, 0, -50}, {0, 0, 0}),
                               key(20, {0, 0, -20}, {0, 0, 0})};
    keys[0].settings["opacity.1"] = 0.0;
    keys[1].settings["opacity.1"] = 1.0;  // fades in over frames 0..10, then holds
    keys[2].settings["gain"] = 4.0;       // before it appears, "gain" takes its first value
    const CameraPath path(keys);
    for (int f = 0; f <= 10; ++f) EXPECT_NEAR(path.settingsAt(f).at("opacity.1"), f / 10.0, 1e-12) << f;
    EXPECT_NEAR(path.settingsAt(15).at("opacity.1"), 1.0, 1e-12);
    EXPECT_NEAR(path.settingsAt(20).at("opacity.1"), 1.0, 1e-12);
    EXPECT_NEAR(path.settingsAt(3).at("gain"), 4.0, 1e-12);

    const CameraPath parsed = CameraPath::parse(R"({"keyframes": [
        {"frame": 0, "eye": [0, 0, -100], "look_at": [0, 0, 0], "settings": {"opacity.1": 0.0}},
        {"frame": 8, "eye": [0, 0, -50], "direction": [0, 0, 1], "settings": {"opacity.1": 1.0}}]})",
                                                "fade.json");
    for (int f = 0; f <= 8; ++f) EXPECT_NEAR(parsed.settingsAt(f).at("opacity.1"), f / 8.0, 1e-12) << f;
}

TEST(CameraPath, FlyThroughStartsAtTheFirstPointAndEndsAtTheLast) {
    const std::vector<Vec3> points{{-100, 20, 30}, {0, 20, 30}, {40, 40, 60}, {40, 80, 120}};
    const int frames = 90;
    const CameraPath path = CameraPath::flyThrough(points, frames, 45);
    EXPECT_EQ(path.frameCount(), frames);
    expectNear(path.cameraAt(0).eye, points.front(), 1e-9, "start");
    expectNear(path.cameraAt(frames - 1).eye, points.back(), 1e-9, "end");
    expectNear(path.cameraAt(0).forward, normalize(points[1] - points[0]), 1e-9, "looks ahead");
    expectNear(path.cameraAt(frames - 1).forward, normalize(points[3] - points[2]), 1e-9,
               "the last keeps the previous direction");
    double lo = 1e300, hi = 0;
    for (int f = 0; f + 1 < frames; ++f) {
        const double s = distance(path.cameraAt(f).eye, path.cameraAt(f + 1).eye);
        lo = std::min(lo, s), hi = std::max(hi, s);
        expectOrthonormal(path.cameraAt(f));
    }
    EXPECT_LT(hi / lo, 1.01);  // constant speed
    // The turn rate differs between segments (their turns and lengths differ), so only the
    // bound applies here: no flip of forward or up between frames.
    expectContinuous(path, 1, 10, false);
    EXPECT_THROW(CameraPath::flyThrough({{0, 0, 0}}, frames, 45), Error);
    EXPECT_THROW(CameraPath::flyThrough({{0, 0, 0}, {0, 0, 0}}, frames, 45), Error);
}

TEST(CameraPath, ParsesTimesFovsAndConstantSpeed) {
    const CameraPath p = CameraPath::parse(R"({"fps": 25, "constant_speed": true, "keyframes": [
        {"time": 0, "eye": [0, 0, -100], "look_at": [0, 0, 0], "up": [0, -1, 0], "fov_deg": 20},
        {"time": 2, "eye": [100, 0, 0], "look_at": [0, 0, 0]}]})",
                                           "t.json");
    ASSERT_EQ(p.keys().size(), 2u);
    EXPECT_DOUBLE_EQ(p.keys()[1].frame, 50);
    EXPECT_DOUBLE_EQ(p.keys()[1].camera.fov_deg, 20);  // fov carries over from the previous key
    EXPECT_EQ(p.frameCount(), 51);
}

// Every error names the file and the key frame.
void expectKeyError(const std::string& json, int key_index, const std::string& words) {
    try {
        CameraPath::parse(json, "path.json");
        ADD_FAILURE() << "no error for " << json;
    } catch (const Error& e) {
        const std::string msg = e.what();
        EXPECT_NE(msg.find("path.json"), std::string::npos) << msg;
        EXPECT_NE(msg.find(fmt::format("key frame {}", key_index)), std::string::npos) << msg;
        EXPECT_NE(msg.find(words), std::string::npos) << msg;
    }
}

std::string twoKeys(const std::string& second) {
    return R"({"keyframes": [{"frame": 0, "eye": [0, 0, -10], "look_at": [0, 0, 0]}, )" + second + "]}";
}

TEST(CameraPath, ErrorsNameTheFileAndTheKeyFrame) {
    try {
        CameraPath::parse(R"({"keyframes": []})", "path.json");
        ADD_FAILURE() << "no error for an empty path";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("path.json: the path has no key frames"), std::string::npos) << e.what();
    }
    EXPECT_THROW(CameraPath::parse(R"({})", "path.json"), Error);
    EXPECT_THROW(CameraPath(std::vector<KeyFrame>{}), Error);

    expectKeyError(twoKeys(R"({"frame": 0, "eye": [1, 0, -10], "look_at": [0, 0, 0]})"), 1, "strictly increasing");
    // A frame beyond a million is a typo or an overflow, not an animation to check frame by frame.
    expectKeyError(twoKeys(R"({"frame": 1e9, "eye": [1, 0, -10], "look_at": [0, 0, 0]})"), 1,
                   "beyond the last frame a path may have, 999999");
    EXPECT_NO_THROW(CameraPath::parse(twoKeys(R"({"frame": 999999, "eye": [1, 0, -10], "look_at": [0, 0, 0]})"), "p"));
    try {
        CameraPath::parse(R"({"fps": 1e9, "keyframes": [{"time": 0, "eye": [0, 0, -10], "look_at": [0, 0, 0]},
                             {"time": 1e9, "eye": [1, 0, -10], "look_at": [0, 0, 0]}]})",
                          "path.json");
        ADD_FAILURE() << "time × fps = 1e18 was accepted";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("(time × fps) is beyond"), std::string::npos) << e.what();
    }
    expectKeyError(twoKeys(R"({"frame": 5, "eye": [1, 0, -10], "look_at": [0, 0, 0]}, )"
                           R"({"frame": 3, "eye": [2, 0, -10], "look_at": [0, 0, 0]})"), 2, "strictly increasing");
    expectKeyError(twoKeys(R"({"frame": 5, "eye": [1, 0, -10], "look_at": [0, 0, 0], "up": [0, 0, 0]})"), 1,
                   "up vector has zero length");
    expectKeyError(twoKeys(R"({"frame": 5, "eye": [0, 0, -10], "look_at": [0, 0, 0], "up": [0, 0, 3]})"), 1,
                   "parallel");
    expectKeyError(twoKeys(R"({"frame": 5, "eye": [0, "NaN", -10], "look_at": [0, 0, 0]})"), 1, "not a number");
    expectKeyError(twoKeys(R"({"frame": 5, "eye": [0, 0, -10], "look_at": [0, 0, -10]})"), 1, "equals the eye");
    expectKeyError(twoKeys(R"({"frame": 5, "eye": [0, 0, -10], "lookat": [0, 0, 0], "look_at": [0, 0, 0]})"), 1,
                   "unknown field \"lookat\"");
    // JSON has no NaN or infinity: 1e999 overflows in the parser, which names the file.
    try {
        CameraPath::parse(twoKeys(R"({"frame": 5, "eye": [0, 1e999, -10], "look_at": [0, 0, 0]})"), "path.json");
        ADD_FAILURE() << "no error for 1e999";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("path.json: JSON error"), std::string::npos) << e.what();
    }
    expectKeyError(twoKeys(R"({"frame": 5, "eye": [0, 0, -10], "look_at": [0, 0, 0], "direction": [0, 0, 1]})"), 1,
                   "not both");
    expectKeyError(twoKeys(R"({"time": 5, "eye": [0, 0, -10], "look_at": [0, 0, 0]})"), 1, "fps");
    expectKeyError(twoKeys(R"({"frame": 5, "look_at": [0, 0, 0]})"), 1, "eye");
    expectKeyError(R"({"keyframes": [{"frame": -1, "eye": [0, 0, -10], "look_at": [0, 0, 0]}]})", 0, "outside");
    expectKeyError(R"({"keyframes": [{"frame": 0, "eye": [0, 0, -10], "direction": [0, 0, 0]}]})", 0, "zero length");

    // Keys built in code: NaN, which JSON cannot spell, and the same checks.
    auto codeError = [](std::vector<KeyFrame> keys, int index) {
        try {
            CameraPath path(std::move(keys));
            ADD_FAILURE() << "no error";
        } catch (const Error& e) {
            EXPECT_NE(std::string(e.what()).find(fmt::format("key frame {}", index)), std::string::npos) << e.what();
        }
    };
    auto keys = wigglyKeys();
    keys[2].camera.eye[1] = std::nan("");
    codeError(keys, 2);
    keys = wigglyKeys();
    keys[1].camera.forward[0] = std::numeric_limits<double>::infinity();
    codeError(keys, 1);
    keys = wigglyKeys();
    keys[2].settings["opacity.1"] = std::nan("");
    codeError(keys, 2);
    keys = wigglyKeys();
    keys[3].camera.up = {0, 0, 0};
    codeError(keys, 3);
    keys = wigglyKeys();
    keys[1].frame = keys[2].frame;
    codeError(keys, 2);
    keys = wigglyKeys();
    keys[4].camera.up = keys[4].camera.forward;
    codeError(keys, 4);

    // Syntax errors and unknown top-level fields name the file (and the line).
    EXPECT_THROW(CameraPath::parse("{\"keyframes\": [\n  {\"frame\": NaN}]}", "path.json"), Error);
    EXPECT_THROW(CameraPath::parse(R"({"keyframes": [], "fsp": 25})", "path.json"), Error);
    EXPECT_THROW(CameraPath::load("/nonexistent/path.json"), Error);
}

}  // namespace
