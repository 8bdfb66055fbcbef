#pragma once
// A key-frame camera path rendered frame by frame into files, resumable and splittable: what
// `tinviz animate` and the Python module's animate() drive.
//
// Frames are numbered from 0 and written as frame-NNNNN.png (the combined image, or the mosaic),
// or with views "all" into combined/, mosaic/ and channel-<i>/ subfolders. A frame counts as
// done when all of its files exist; each file is written under a temporary name and renamed,
// so a run killed at any moment leaves only whole frames, and running the same animation again
// renders just the missing ones. A frame range renders only frames A..B−1 (for a batch
// scheduler); every frame depends only on its number, so split runs equal a straight run.
#include <array>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "host/scene/camera_path.h"
#include "host/session/session.h"

namespace tinviz {

struct AnimationOutput {
    std::string out_dir;
    std::string views = "combined";  // "combined", "mosaic" or "all" (subfolders per view)
    bool overview = false;           // add the overview view to the mosaic views
    // Each frame's images flipped left to right before they are written (the mosaic's tiles
    // too, not its labels or the overview): napari's default orientation shows tinviz's view
    // of a camera mirrored, and the napari widget writes frames as napari shows them.
    bool mirrored = false;
};

struct FrameRange {
    int first = 0, end = 0;  // [first, end)
};

// "A:B" (either side may be left out; "" is the whole path) for a path of `count` frames.
// Errors start with `field` and the text: "--frames 3:99: the path has frames 0:10".
FrameRange parseFrameRange(const std::string& text, int count, const std::string& field = "--frames");

// The files of frame n, by view: {"combined" | "mosaic" | "channel-<i>", path}.
std::vector<std::pair<std::string, std::string>> animationFrameFiles(const AnimationOutput& output, int channels,
                                                                     int n);

// The turntable `tinviz animate --turntable` renders: `frames` frames orbiting the volume's
// centre about `axis` at `elevation_degrees`, far enough that the whole box stays in its 30°
// field of view.
CameraPath turntablePath(const Volume& volume, int frames, double elevation_degrees, const Vec3& axis);

class Animation {
public:
    // Checks the path's key-frame settings against the session's volume and scene (all before
    // anything is written; errors start with `path_source`, the path file) and finds which
    // frames of `range` are still missing. `session` must outlive the animation.
    Animation(Session& session, CameraPath path, AnimationOutput output, FrameRange range,
              const std::string& path_source);

    const CameraPath& path() const { return path_; }
    const std::vector<int>& todo() const { return todo_; }  // missing frames of the range, in order
    int skipped() const { return skipped_; }                 // frames of the range already complete

    // Renders frame n and writes its files, all or none (creating the folders on first use).
    void renderFrame(int n);

private:
    Session& session_;
    CameraPath path_;
    AnimationOutput output_;
    bool moves_clipping_ = false;
    bool folders_made_ = false;
    std::vector<int> todo_;
    int skipped_ = 0;
};

}  // namespace tinviz
