#pragma once
// Navigation and key-frame camera paths (METHOD §5, §7).
//
// Navigation: incremental moves of the viewing pyramid as in the paper's tool — translate along
// the view, right and up directions, yaw/pitch/roll about the eye, orbit about a target, zoom
// (field of view). One small API the CLI and a later interactive viewer share.
//
// Paths: key frames (eye, look-at or orientation, up, fov, frame number or time, optional
// render settings that interpolate, e.g. a channel's opacity scale), interpolated with a
// centripetal Catmull–Rom spline through the eye positions and quaternion slerp/squad for the
// orientations, optionally at constant speed along the path (arc-length parameterisation).
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "host/scene/camera.h"

namespace tinviz {

// Incremental moves; distances in µm, angles in degrees. All keep forward and up orthonormal.
void translate(Camera& camera, double forward_um, double right_um, double up_um);
void yaw(Camera& camera, double degrees);    // about the camera's up axis, at the eye
void pitch(Camera& camera, double degrees);  // about the camera's right axis, at the eye
void roll(Camera& camera, double degrees);   // about the view direction
void orbit(Camera& camera, const Vec3& target, double azimuth_degrees, double elevation_degrees);
void zoom(Camera& camera, double factor);    // fov' = fov / factor, clamped to (0, 179]

// The most frames a path may have (frames 0 .. 999 999): beyond it a key frame is a typo or
// an overflow (time × fps), and animate would check a million files before rendering one.
inline constexpr int kMaxPathFrames = 1000000;

struct KeyFrame {
    double frame = 0;                        // frame number (or time × fps), increasing
    Camera camera;
    std::map<std::string, double> settings;  // interpolated render settings, e.g. "opacity.1"
};

class CameraPath {
public:
    // Parses a path file (JSON). Errors name the file and the key frame:
    // "path.json: key frame 3: up vector has zero length".
    static CameraPath load(const std::string& path);
    static CameraPath parse(const std::string& json_text, const std::string& origin);

    // Generators for the common cases.
    static CameraPath turntable(const Vec3& centre, double radius_um, double elevation_degrees,
                                const Vec3& axis, int frames, double fov_degrees);
    static CameraPath flyThrough(const std::vector<Vec3>& points, int frames, double fov_degrees);

    explicit CameraPath(std::vector<KeyFrame> keys, bool constant_speed = false);

    int frameCount() const;  // frames 0 .. last key frame's number, inclusive
    Camera cameraAt(double frame) const;
    std::map<std::string, double> settingsAt(double frame) const;
    const std::vector<KeyFrame>& keys() const { return keys_; }

private:
    std::vector<KeyFrame> keys_;
    bool constant_speed_ = false;
    std::vector<double> arc_length_;  // cumulative, sampled per frame, for constant speed
};

}  // namespace tinviz
