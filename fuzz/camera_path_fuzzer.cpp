// Fuzzes CameraPath::parse with arbitrary text, then evaluates every path it accepts at its
// first, middle and last frame and between key frames, where the spline and the quaternion
// interpolation run: a path that parses must give finite cameras.
#include <spdlog/spdlog.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "host/error.h"
#include "host/scene/camera_path.h"

namespace {

bool finite(const tinviz::Vec3& v) { return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]); }

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
    spdlog::set_level(spdlog::level::off);
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const std::string text(reinterpret_cast<const char*>(data), size);
    try {
        const tinviz::CameraPath path = tinviz::CameraPath::parse(text, "fuzz.json");
        const int frames = path.frameCount();
        if (frames < 1 || frames > tinviz::kMaxPathFrames) std::abort();
        for (const double frame : {0.0, 0.5, frames / 2.0, frames - 1.5, double(frames - 1)}) {
            if (frame < 0) continue;
            const tinviz::Camera camera = path.cameraAt(frame);
            if (!finite(camera.eye) || !finite(camera.forward) || !finite(camera.up)) {
                std::fprintf(stderr, "frame %g of an accepted path has a non-finite camera\n", frame);
                std::abort();
            }
            path.settingsAt(frame);
        }
    } catch (const tinviz::Error&) {
    }
    return 0;
}
