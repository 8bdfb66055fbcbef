// Navigation and key-frame camera paths (METHOD §5, §7).
//
// Path file (JSON):
//   {
//     "constant_speed": false,           // optional; true = equal steps along the curve
//     "fps": 25,                         // optional; needed only when key frames give "time"
//     "keyframes": [
//       {"frame": 0,                     // or "time": seconds (frame = time × fps), not both
//        "eye": [x, y, z],               // µm
//        "look_at": [x, y, z],           // or "direction": [dx, dy, dz], exactly one of the two
//        "up": [x, y, z],                // optional, default [0, -1, 0] (image rows run along −up)
//        "fov_deg": 30,                  // optional, default the previous key's (or 30)
//        "settings": {"opacity.1": 0.0}} // optional; missing names take the previous key's value
//                                        // ("crop.x0", "clip.0.px", ...: host/scene/clip_settings.h)
//     ]
//   }
// Frame numbers must be ≥ 0 and strictly increasing. Every error names the file and the key
// frame (its index in "keyframes"), e.g. "path.json: key frame 3: up vector has zero length".
//
// Sign conventions of the moves (as seen by the viewer): yaw > 0 turns the view to the right,
// pitch > 0 tilts it up, roll > 0 turns the up vector towards the right (the camera rolls
// clockwise, the image turns anticlockwise), orbit azimuth > 0 moves the eye to the right
// around the target and elevation > 0 moves it up.
#include "host/scene/camera_path.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <numbers>
#include <set>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "host/error.h"
#include "host/scene/json_input.h"

namespace tinviz {

using nlohmann::json;

namespace {

constexpr double kHuge = 1e9;
constexpr Vec3 kDefaultUp{0, -1, 0};

double radians(double deg) { return deg * std::numbers::pi / 180.0; }

// Rodrigues' formula: v rotated by `angle` radians about the unit axis k (right-handed).
Vec3 rotate(const Vec3& v, const Vec3& k, double angle) {
    const double c = std::cos(angle), s = std::sin(angle);
    return c * v + s * cross(k, v) + ((1 - c) * dot(k, v)) * k;
}

// Rounding accumulates over many incremental moves; re-orthonormalising after each keeps the
// basis exact to machine precision however long the user navigates.
void orthonormalize(Camera& c) {
    c.forward = normalize(c.forward);
    c.up = normalize(c.up - dot(c.up, c.forward) * c.forward);
}

bool finite(const Vec3& v) {
    return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
}

// ---- Quaternions: a camera's orientation as the rotation taking (x, y) to (forward, up). ----

struct Quat {
    double w, x, y, z;
};

double qdot(const Quat& a, const Quat& b) { return a.w * b.w + a.x * b.x + a.y * b.y + a.z * b.z; }
Quat neg(const Quat& q) { return {-q.w, -q.x, -q.y, -q.z}; }

Quat normalized(const Quat& q) {
    const double n = std::sqrt(qdot(q, q));
    return {q.w / n, q.x / n, q.y / n, q.z / n};
}

// Shepperd's method on the matrix with columns (forward, up, right): right-handed, since
// forward × up = right. Canonical sign w ≥ 0; continuity is restored per pair in slerp.
Quat fromBasis(const Vec3& f, const Vec3& u) {
    const Vec3 r = cross(f, u);
    const double m00 = f[0], m10 = f[1], m20 = f[2];
    const double m01 = u[0], m11 = u[1], m21 = u[2];
    const double m02 = r[0], m12 = r[1], m22 = r[2];
    const double trace = m00 + m11 + m22;
    Quat q{};
    if (trace > 0) {
        const double s = 2 * std::sqrt(trace + 1);
        q = {s / 4, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s};
    } else if (m00 > m11 && m00 > m22) {
        const double s = 2 * std::sqrt(1 + m00 - m11 - m22);
        q = {(m21 - m12) / s, s / 4, (m01 + m10) / s, (m02 + m20) / s};
    } else if (m11 > m22) {
        const double s = 2 * std::sqrt(1 + m11 - m00 - m22);
        q = {(m02 - m20) / s, (m01 + m10) / s, s / 4, (m12 + m21) / s};
    } else {
        const double s = 2 * std::sqrt(1 + m22 - m00 - m11);
        q = {(m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, s / 4};
    }
    q = normalized(q);
    return q.w < 0 ? neg(q) : q;
}

Vec3 apply(const Quat& q, const Vec3& v) {
    const Vec3 qv{q.x, q.y, q.z};
    const Vec3 t = 2.0 * cross(qv, v);
    return v + q.w * t + cross(qv, t);
}

// Spherical linear interpolation, taking the short way: q and −q are the same rotation, and
// without the sign flip a pair of keys 100° apart could be interpolated the long way round.
Quat slerp(const Quat& a, Quat b, double t) {
    double d = qdot(a, b);
    if (d < 0) b = neg(b), d = -d;
    double wa = 1 - t, wb = t;
    if (d < 1 - 1e-12) {  // otherwise the rotations coincide and the linear weights are exact
        const double theta = std::acos(std::min(d, 1.0));
        const double s = std::sin(theta);
        wa = std::sin((1 - t) * theta) / s;
        wb = std::sin(t * theta) / s;
    }
    return normalized({wa * a.w + wb * b.w, wa * a.x + wb * b.x, wa * a.y + wb * b.y,
                       wa * a.z + wb * b.z});
}

// ---- Centripetal Catmull–Rom (alpha = 0.5) ----

// One segment P1 → P2 at u ∈ [0, 1], by the Barry–Goldman pyramid. Centripetal knots never
// form cusps or self-intersections within a segment, unlike the uniform parameterisation.
Vec3 catmullRom(const Vec3& p0, const Vec3& p1, const Vec3& p2, const Vec3& p3, double u) {
    const double t0 = 0;
    const double t1 = t0 + std::sqrt(length(p1 - p0));
    const double t2 = t1 + std::sqrt(length(p2 - p1));
    const double t3 = t2 + std::sqrt(length(p3 - p2));
    const double t = t1 + u * (t2 - t1);
    auto lerp = [t](const Vec3& a, const Vec3& b, double ta, double tb) {
        return ((tb - t) / (tb - ta)) * a + ((t - ta) / (tb - ta)) * b;
    };
    const Vec3 a1 = lerp(p0, p1, t0, t1), a2 = lerp(p1, p2, t1, t2), a3 = lerp(p2, p3, t2, t3);
    const Vec3 b1 = lerp(a1, a2, t0, t2), b2 = lerp(a2, a3, t1, t3);
    return lerp(b1, b2, t1, t2);
}

// The eye on segment i (key i → key i + 1) at u ∈ [0, 1]. End segments (and coincident
// neighbours, which would give a zero knot interval) use the reflected point, which makes the
// end tangent point along the chord; a segment whose ends coincide rests while the view turns.
Vec3 eyeAt(const std::vector<KeyFrame>& keys, std::size_t i, double u) {
    const Vec3& p1 = keys[i].camera.eye;
    const Vec3& p2 = keys[i + 1].camera.eye;
    if (!(length(p2 - p1) > 1e-9)) return p1;
    const Vec3 p0 = (i > 0 && length(keys[i - 1].camera.eye - p1) > 1e-9) ? keys[i - 1].camera.eye
                                                                          : 2.0 * p1 - p2;
    const Vec3 p3 = (i + 2 < keys.size() && length(keys[i + 2].camera.eye - p2) > 1e-9)
                        ? keys[i + 2].camera.eye
                        : 2.0 * p2 - p1;
    return catmullRom(p0, p1, p2, p3, u);
}

// ---- Validation shared by the constructor and the parser ----

[[noreturn]] void failKey(const std::string& origin, std::size_t key, const std::string& problem) {
    throw Error(fmt::format("{}: key frame {}: {}", origin, key, problem));
}

// Checks each key and makes its basis exactly orthonormal (the parser's look-at does so too;
// keys built in code may carry slightly skewed vectors).
void checkKeys(std::vector<KeyFrame>& keys, const std::string& origin) {
    if (keys.empty()) throw Error(origin + ": the path has no key frames");
    for (std::size_t i = 0; i < keys.size(); ++i) {
        KeyFrame& k = keys[i];
        Camera& c = k.camera;
        if (!std::isfinite(k.frame)) failKey(origin, i, "frame number is not a finite number");
        if (k.frame < 0) failKey(origin, i, fmt::format("frame number {} is negative", k.frame));
        if (i > 0 && !(k.frame > keys[i - 1].frame))
            failKey(origin, i, fmt::format("frame {} is not after key frame {}'s frame {} "
                                           "(frames must be strictly increasing)",
                                           k.frame, i - 1, keys[i - 1].frame));
        if (!finite(c.eye)) failKey(origin, i, "eye position is not finite");
        if (!finite(c.forward)) failKey(origin, i, "view direction is not finite");
        if (!finite(c.up)) failKey(origin, i, "up vector is not finite");
        if (!std::isfinite(c.fov_deg) || !(c.fov_deg > 0 && c.fov_deg < 180))
            failKey(origin, i, "fov must lie strictly between 0 and 180 degrees");
        if (!(length(c.forward) > 1e-12)) failKey(origin, i, "view direction has zero length");
        if (!(length(c.up) > 1e-12)) failKey(origin, i, "up vector has zero length");
        const Vec3 f = normalize(c.forward);
        const Vec3 ortho = c.up - dot(c.up, f) * f;
        if (!(length(ortho) > 1e-9 * length(c.up)))
            failKey(origin, i, "up vector is parallel to the view direction");
        orthonormalize(c);
        for (const auto& [name, value] : k.settings)
            if (!std::isfinite(value))
                failKey(origin, i, fmt::format("setting \"{}\" is not a finite number", name));
    }
    // A setting a key leaves out holds the previous key's value (or, before its first
    // appearance, the next one's): a fade then needs the value only where it changes.
    std::set<std::string> names;
    for (const KeyFrame& k : keys)
        for (const auto& entry : k.settings) names.insert(entry.first);
    for (const std::string& name : names) {
        const auto first = std::find_if(keys.begin(), keys.end(),
                                        [&](const KeyFrame& k) { return k.settings.count(name) > 0; });
        double last = first->settings.at(name);  // `names` came from the keys, so one holds it
        for (KeyFrame& k : keys) {
            auto [it, inserted] = k.settings.try_emplace(name, last);
            last = it->second;
        }
    }
}

// ---- Parsing ----

// Reads the fields of one JSON object, naming the key frame in every error and refusing keys
// it does not know (a misspelt "look_at" would otherwise silently fall back to a default).
class KeyReader {
public:
    KeyReader(const json& object, std::string where, std::string origin)
        : object_(object), where_(std::move(where)), origin_(std::move(origin)) {
        if (!object_.is_object()) fail("expected an object");
    }
    [[noreturn]] void fail(const std::string& problem) const {
        throw Error(fmt::format("{}: {}{}", origin_, where_.empty() ? "" : where_ + ": ", problem));
    }
    const json* find(const char* key) {
        known_.insert(key);
        auto it = object_.find(key);
        return it == object_.end() ? nullptr : &*it;
    }
    std::optional<double> number(const char* key, double lo, double hi) {
        const json* v = find(key);
        if (!v) return std::nullopt;
        if (!v->is_number()) fail(fmt::format("{}: expected a number", key));
        const double x = v->get<double>();
        if (!std::isfinite(x)) fail(fmt::format("{}: not a finite number", key));
        if (x < lo || x > hi) fail(fmt::format("{}: {} is outside [{}, {}]", key, x, lo, hi));
        return x;
    }
    std::optional<bool> boolean(const char* key) {
        const json* v = find(key);
        if (!v) return std::nullopt;
        if (!v->is_boolean()) fail(fmt::format("{}: expected true or false", key));
        return v->get<bool>();
    }
    std::optional<Vec3> vec3(const char* key) {
        const json* v = find(key);
        if (!v) return std::nullopt;
        if (!v->is_array() || v->size() != 3) fail(fmt::format("{}: expected an array of 3 numbers", key));
        Vec3 out{};
        for (std::size_t i = 0; i < 3; ++i) {
            if (!(*v)[i].is_number()) fail(fmt::format("{}: element {} is not a number", key, i));
            out[i] = (*v)[i].get<double>();
            if (!std::isfinite(out[i])) fail(fmt::format("{}: element {} is not a finite number", key, i));
            if (std::abs(out[i]) > kHuge)
                fail(fmt::format("{}: element {} = {} is outside [-{}, {}]", key, i, out[i], kHuge, kHuge));
        }
        return out;
    }
    void refuseUnknown() const {
        for (auto it = object_.begin(); it != object_.end(); ++it)
            if (!known_.count(it.key())) fail(fmt::format("unknown field \"{}\"", it.key()));
    }

private:
    const json& object_;
    std::string where_;
    std::string origin_;
    std::set<std::string> known_;
};

}  // namespace

// ---- Navigation ----

void translate(Camera& camera, double forward_um, double right_um, double up_um) {
    camera.eye = camera.eye + forward_um * camera.forward + right_um * camera.right() + up_um * camera.up;
}

void yaw(Camera& camera, double degrees) {
    // About −up, so that a positive angle turns forward towards right.
    camera.forward = rotate(camera.forward, camera.up, -radians(degrees));
    orthonormalize(camera);
}

void pitch(Camera& camera, double degrees) {
    // right × forward = up: a right-handed turn about right lifts the view.
    const Vec3 r = camera.right();
    camera.forward = rotate(camera.forward, r, radians(degrees));
    camera.up = rotate(camera.up, r, radians(degrees));
    orthonormalize(camera);
}

void roll(Camera& camera, double degrees) {
    // forward × up = right: a right-handed turn about forward moves up towards right.
    camera.up = rotate(camera.up, camera.forward, radians(degrees));
    orthonormalize(camera);
}

void orbit(Camera& camera, const Vec3& target, double azimuth_degrees, double elevation_degrees) {
    Vec3 offset = camera.eye - target;
    const double distance = length(offset);
    if (!(distance > 1e-9)) throw Error("orbit: the target coincides with the eye position");
    // A rigid turn of the whole rig (eye offset, forward, up) about the target: first about
    // the camera's up (azimuth), then about its new right (elevation).
    const Vec3 u = camera.up;
    const double az = radians(azimuth_degrees);
    offset = rotate(offset, u, az);
    camera.forward = rotate(camera.forward, u, az);
    orthonormalize(camera);
    const Vec3 r = camera.right();
    const double el = -radians(elevation_degrees);  // about right, negative lifts the eye
    offset = rotate(offset, r, el);
    camera.forward = rotate(camera.forward, r, el);
    camera.up = rotate(camera.up, r, el);
    // Restore the distance exactly and aim at the target, even when the camera did not look
    // at it before (then the turned up vector is kept as close as possible).
    camera.eye = target + (distance / length(offset)) * offset;
    const Vec3 view = normalize(target - camera.eye);
    Vec3 up = camera.up - dot(camera.up, view) * view;
    if (!(length(up) > 1e-9)) up = camera.forward - dot(camera.forward, view) * view;
    camera.forward = view;
    camera.up = up;
    orthonormalize(camera);
}

void zoom(Camera& camera, double factor) {
    if (!std::isfinite(factor) || !(factor > 0))
        throw Error(fmt::format("zoom: factor {} must be a positive finite number", factor));
    // The lower clamp only keeps the fov representable; any positive fov is a valid pyramid.
    camera.fov_deg = std::clamp(camera.fov_deg / factor, 1e-6, 179.0);
}

// ---- Paths ----

CameraPath::CameraPath(std::vector<KeyFrame> keys, bool constant_speed)
    : keys_(std::move(keys)), constant_speed_(constant_speed) {
    checkKeys(keys_, "camera path");
    if (!constant_speed_ || keys_.size() < 2) return;
    // Cumulative arc length at 64 samples per segment (parameter τ = k / 64); parameterAt
    // inverts it, bisecting within a sample, so steps along the curve agree to ~0.02 %.
    constexpr int kSamples = 64;
    const std::size_t segments = keys_.size() - 1;
    arc_length_.assign(segments * kSamples + 1, 0.0);
    Vec3 previous = keys_.front().camera.eye;
    for (std::size_t k = 1; k < arc_length_.size(); ++k) {
        const std::size_t seg = std::min((k - 1) / kSamples, segments - 1);
        const double u = double(k - seg * kSamples) / kSamples;
        const Vec3 p = u < 1 ? eyeAt(keys_, seg, u) : keys_[seg + 1].camera.eye;
        arc_length_[k] = arc_length_[k - 1] + length(p - previous);
        previous = p;
    }
    // A path whose eye never moves (turning in place) has no length to spread frames over;
    // it falls back to the key frames' own timing.
    if (!(arc_length_.back() > 1e-9)) arc_length_.clear();
}

int CameraPath::frameCount() const { return int(std::floor(keys_.back().frame)) + 1; }

namespace {

// The key-frame parameter τ ∈ [0, keys − 1] (segment index + fraction) at `frame`.
double parameterAt(const std::vector<KeyFrame>& keys, const std::vector<double>& arc, double frame) {
    const double first = keys.front().frame, last = keys.back().frame;
    if (keys.size() < 2 || !(frame > first)) return 0;
    if (!(frame < last)) return double(keys.size() - 1);
    if (!arc.empty()) {
        const double s = arc.back() * (frame - first) / (last - first);
        const auto it = std::upper_bound(arc.begin(), arc.end(), s);
        const std::size_t k = std::size_t(std::max<std::ptrdiff_t>(it - arc.begin(), 1)) - 1;
        if (k + 1 >= arc.size()) return double(keys.size() - 1);
        // Within one sample the curve is not quite evenly parameterised: bisect for the point
        // whose chord from the sample start has the remaining length (linear interpolation of
        // the table alone leaves step errors near 1 %).
        const std::size_t samples = (arc.size() - 1) / (keys.size() - 1);
        const std::size_t seg = std::min(k / samples, keys.size() - 2);
        const double u0 = double(k - seg * samples) / double(samples);
        const double du = 1.0 / double(samples);
        const Vec3 start = eyeAt(keys, seg, u0);
        const double want = s - arc[k];
        double lo = 0, hi = 1;
        for (int iteration = 0; iteration < 40; ++iteration) {
            const double mid = 0.5 * (lo + hi);
            (length(eyeAt(keys, seg, u0 + mid * du) - start) < want ? lo : hi) = mid;
        }
        return double(seg) + u0 + 0.5 * (lo + hi) * du;
    }
    const auto it = std::upper_bound(keys.begin(), keys.end(), frame,
                                     [](double f, const KeyFrame& k) { return f < k.frame; });
    const std::size_t i = std::size_t(it - keys.begin()) - 1;
    return double(i) + (frame - keys[i].frame) / (keys[i + 1].frame - keys[i].frame);
}

// Splits τ into a segment index and the fraction within it.
std::pair<std::size_t, double> segmentOf(std::size_t keys, double tau) {
    if (keys < 2) return {0, 0};
    const std::size_t i = std::min(std::size_t(std::max(tau, 0.0)), keys - 2);
    return {i, std::clamp(tau - double(i), 0.0, 1.0)};
}

}  // namespace

Camera CameraPath::cameraAt(double frame) const {
    if (keys_.size() == 1) return keys_.front().camera;
    const auto [i, u] = segmentOf(keys_.size(), parameterAt(keys_, arc_length_, frame));
    const Camera& a = keys_[i].camera;
    const Camera& b = keys_[i + 1].camera;
    Camera c;
    c.eye = eyeAt(keys_, i, u);
    const Quat q = slerp(fromBasis(a.forward, a.up), fromBasis(b.forward, b.up), u);
    c.forward = apply(q, {1, 0, 0});
    c.up = apply(q, {0, 1, 0});
    orthonormalize(c);
    c.fov_deg = (1 - u) * a.fov_deg + u * b.fov_deg;
    return c;
}

std::map<std::string, double> CameraPath::settingsAt(double frame) const {
    if (keys_.size() == 1) return keys_.front().settings;
    const auto [i, u] = segmentOf(keys_.size(), parameterAt(keys_, arc_length_, frame));
    std::map<std::string, double> out;
    // checkKeys filled every key with every name, so both maps hold the same names.
    for (const auto& [name, value] : keys_[i].settings)
        out[name] = (1 - u) * value + u * keys_[i + 1].settings.at(name);
    return out;
}

CameraPath CameraPath::load(const std::string& path) {
    return parse(readTextFile(path, "camera path file"), path);
}

CameraPath CameraPath::parse(const std::string& json_text, const std::string& origin) {
    const json root = parseJson(json_text, origin);
    KeyReader r(root, "", origin);
    const bool constant_speed = r.boolean("constant_speed").value_or(false);
    const std::optional<double> fps = r.number("fps", 1e-9, 1e9);
    const json* list = r.find("keyframes");
    r.refuseUnknown();
    if (!list) throw Error(origin + ": the path has no key frames (\"keyframes\" is missing)");
    if (!list->is_array()) throw Error(origin + ": keyframes: expected an array of key frame objects");
    if (list->empty()) throw Error(origin + ": the path has no key frames");

    std::vector<KeyFrame> keys;
    double fov = 30;
    for (std::size_t i = 0; i < list->size(); ++i) {
        const std::string where = fmt::format("key frame {}", i);
        KeyReader k((*list)[i], where, origin);
        KeyFrame key;
        const auto frame = k.number("frame", 0, kHuge);
        const auto time = k.number("time", 0, kHuge);
        if (frame && time) k.fail("give \"frame\" or \"time\", not both");
        if (time && !fps) k.fail("\"time\" needs a top-level \"fps\"");
        if (!frame && !time) k.fail("needs a \"frame\" (or a \"time\" with a top-level \"fps\")");
        key.frame = frame ? *frame : *time * *fps;
        if (!(key.frame <= kMaxPathFrames - 1))
            k.fail(fmt::format("frame {:g}{} is beyond the last frame a path may have, {}", key.frame,
                               time ? " (time × fps)" : "", kMaxPathFrames - 1));
        const auto eye = k.vec3("eye");
        const auto look_at = k.vec3("look_at");
        const auto direction = k.vec3("direction");
        const Vec3 up = k.vec3("up").value_or(kDefaultUp);
        fov = k.number("fov_deg", 0, 180).value_or(fov);
        if (!eye) k.fail("needs an \"eye\" position");
        if (look_at && direction) k.fail("give \"look_at\" or \"direction\", not both");
        if (!look_at && !direction) k.fail("needs a \"look_at\" point or a \"direction\"");
        if (direction && !(length(*direction) > 1e-12)) k.fail("direction has zero length");
        const Vec3 target = look_at ? *look_at : *eye + normalize(*direction);
        // lookAt's messages ("up vector has zero length", ...) get the file and key as prefix.
        key.camera = Camera::lookAt(*eye, target, up, fov, (origin + ": " + where).c_str());
        if (const json* settings = k.find("settings")) {
            if (!settings->is_object()) k.fail("settings: expected an object of name: number");
            for (auto it = settings->begin(); it != settings->end(); ++it) {
                if (!it->is_number()) k.fail(fmt::format("settings.{}: expected a number", it.key()));
                const double v = it->get<double>();
                if (!std::isfinite(v)) k.fail(fmt::format("settings.{}: not a finite number", it.key()));
                key.settings[it.key()] = v;
            }
        }
        k.refuseUnknown();
        if (!keys.empty() && !(key.frame > keys.back().frame))
            k.fail(fmt::format("frame {} is not after key frame {}'s frame {} (frames must be "
                               "strictly increasing)", key.frame, i - 1, keys.back().frame));
        keys.push_back(std::move(key));
    }
    checkKeys(keys, origin);
    return CameraPath(std::move(keys), constant_speed);
}

CameraPath CameraPath::turntable(const Vec3& centre, double radius_um, double elevation_degrees,
                                 const Vec3& axis, int frames, double fov_degrees) {
    if (frames < 1) throw Error(fmt::format("turntable: needs at least one frame, not {}", frames));
    if (!(radius_um > 0) || !std::isfinite(radius_um))
        throw Error(fmt::format("turntable: radius {} must be positive", radius_um));
    if (!(std::abs(elevation_degrees) < 90))
        throw Error(fmt::format("turntable: elevation {} must lie strictly between -90 and 90 "
                                "degrees (the up vector is the axis)", elevation_degrees));
    if (!(length(axis) > 1e-12) || !finite(axis)) throw Error("turntable: axis has zero length");
    const Vec3 a = normalize(axis);
    // Frame 0 views along +z where the axis allows (the default camera's direction), so the
    // first frame matches a plain render of the same volume.
    Vec3 reference{0, 0, -1};
    if (std::abs(dot(reference, a)) > 0.9) reference = {0, 1, 0};
    const Vec3 b1 = normalize(reference - dot(reference, a) * a);
    const Vec3 b2 = cross(a, b1);
    const double el = radians(elevation_degrees);
    // One key per frame: the eye lies exactly on the circle at every frame, and the spacing is
    // uniform by construction. Frame N would repeat frame 0, so the loop closes seamlessly.
    std::vector<KeyFrame> keys;
    for (int k = 0; k < frames; ++k) {
        const double phi = 2 * std::numbers::pi * k / frames;
        const Vec3 dir = std::cos(el) * (std::cos(phi) * b1 + std::sin(phi) * b2) + std::sin(el) * a;
        KeyFrame key;
        key.frame = k;
        key.camera = Camera::lookAt(centre + radius_um * dir, centre, a, fov_degrees, "turntable");
        keys.push_back(std::move(key));
    }
    return CameraPath(std::move(keys), false);
}

CameraPath CameraPath::flyThrough(const std::vector<Vec3>& points, int frames, double fov_degrees) {
    if (points.size() < 2) throw Error("fly-through: needs at least two points");
    if (frames < 2) throw Error(fmt::format("fly-through: needs at least two frames, not {}", frames));
    std::vector<double> distance{0};
    for (std::size_t i = 1; i < points.size(); ++i) {
        if (!finite(points[i]) || !finite(points[i - 1]))
            throw Error(fmt::format("fly-through: point {} is not finite", i));
        const double d = length(points[i] - points[i - 1]);
        if (!(d > 1e-9)) throw Error(fmt::format("fly-through: point {} repeats point {}", i, i - 1));
        distance.push_back(distance.back() + d);
    }
    std::vector<KeyFrame> keys;
    // The up vector is carried along by the smallest rotation between consecutive directions
    // (parallel transport), so it never flips as the path turns.
    Vec3 up{};
    Vec3 previous_dir{};
    for (std::size_t i = 0; i < points.size(); ++i) {
        const Vec3 dir = i + 1 < points.size() ? normalize(points[i + 1] - points[i]) : previous_dir;
        if (i == 0) {
            up = kDefaultUp - dot(kDefaultUp, dir) * dir;
            if (!(length(up) > 1e-6)) up = Vec3{0, 0, 1} - dir[2] * dir;
        } else {
            const Vec3 axis = cross(previous_dir, dir);
            const double s = length(axis);
            // A U-turn (s = 0, opposite directions) keeps up, which stays orthogonal to −dir.
            if (s > 1e-12) up = rotate(up, (1 / s) * axis, std::atan2(s, dot(previous_dir, dir)));
        }
        up = normalize(up - dot(up, dir) * dir);
        KeyFrame key;
        key.frame = double(frames - 1) * distance[i] / distance.back();
        key.camera.eye = points[i];
        key.camera.forward = dir;
        key.camera.up = up;
        key.camera.fov_deg = fov_degrees;
        keys.push_back(std::move(key));
        previous_dir = dir;
    }
    keys.back().frame = double(frames - 1);  // exactly, whatever the rounding of the sum
    return CameraPath(std::move(keys), true);
}

}  // namespace tinviz
