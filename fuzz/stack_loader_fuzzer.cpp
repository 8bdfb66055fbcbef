// Fuzzes loadStacks with arbitrary file contents: the bytes become a .tif file (the loader
// reads paths, not buffers) and are loaded as one input. tinviz::Error is the expected answer
// to bad input; anything else — a crash, a sanitizer report, a leak, an escaping exception of
// another type, a hang or an allocation past the limit — is a bug.
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "host/error.h"
#include "host/io/stack_loader.h"

namespace {

// The load limit for fuzzing: small enough that a header declaring a huge volume is refused
// by tinviz's own check (which is what we test) rather than by libFuzzer's 2 GiB RSS limit.
constexpr std::size_t kFuzzMaxLoadBytes = std::size_t(256) << 20;

// One file per process, rewritten for every input (libFuzzer -jobs runs several processes).
std::string& inputPath() {
    static std::string path = [] {
        char name[] = "/tmp/tinviz-fuzz-stack-XXXXXX.tif";
        const int fd = mkstemps(name, 4);
        if (fd < 0) std::abort();
        close(fd);
        std::atexit([] { std::remove(inputPath().c_str()); });
        return std::string(name);
    }();
    return path;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
    // The loader warns about uncalibrated files through spdlog; a line per input would drown
    // libFuzzer's own output and slow it down.
    spdlog::set_level(spdlog::level::off);
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const std::string& path = inputPath();
    std::FILE* file = std::fopen(path.c_str(), "wb");
    if (!file) std::abort();
    if (size && std::fwrite(data, 1, size, file) != size) std::abort();
    std::fclose(file);

    tinviz::LoadOptions options;
    options.max_bytes = kFuzzMaxLoadBytes;
    try {
        const tinviz::LoadedStacks loaded = tinviz::loadStacks({path}, options);
        // What a successful load promises: every channel holds exactly the volume's voxels.
        for (const tinviz::Channel& channel : loaded.volume.channels)
            if (channel.voxels.size() != loaded.volume.voxelCount()) std::abort();
    } catch (const tinviz::Error&) {
    }
    return 0;
}
