// Fuzzes parseScene with arbitrary text, then resolves every scene it accepts against a small
// synthetic volume (resolveScene's limits keep that bounded) and checks that the scene survives
// being written back (sceneToJson) and parsed again, as the viewer relies on.
#include <spdlog/spdlog.h>

#include <cstdint>
#include <cstdlib>
#include <cstdio>
#include <string>

#include "fuzz/fuzz_volume.h"
#include "host/error.h"
#include "host/scene/scene.h"
#include "host/scene/scene_json.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
    spdlog::set_level(spdlog::level::off);
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const std::string text(reinterpret_cast<const char*>(data), size);
    tinviz::Scene scene;
    try {
        scene = tinviz::parseScene(text, "fuzz.json");
    } catch (const tinviz::Error&) {
        return 0;
    }
    // An accepted scene must write back to a scene file that parses to the same scene.
    const std::string written = tinviz::sceneToJson(scene).dump();
    const tinviz::Scene back = tinviz::parseScene(written, "written.json");
    if (!(back == scene)) {
        std::fprintf(stderr, "scene changed on the round trip; written as %s\n", written.c_str());
        std::abort();
    }
    try {
        tinviz::resolveScene(scene, tinviz::fuzz::smallVolume(), &tinviz::fuzz::smallVolumeHistograms());
    } catch (const tinviz::Error&) {
    }
    return 0;
}
