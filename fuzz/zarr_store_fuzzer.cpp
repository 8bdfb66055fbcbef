// Fuzzes the OME-Zarr reader and the stored levels the pyramid takes: the input is up to five
// parts separated by "\n@@\n" — .zattrs, level 0's .zarray, its one chunk, level 1's .zarray,
// its one chunk — written into a store folder ("0/" and "1/"; each chunk under the 3-D and the
// 4-D key) and loaded; every stored level is then read through the input's level reader and
// offered to a level-of-detail pyramid. tinviz::Error is the expected answer to bad input;
// anything else — a crash, a sanitizer report, a leak, another exception, a hang — is a bug.
#include <spdlog/spdlog.h>
#include <stdlib.h>

#include <array>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <vector>

#include "host/accel/pyramid.h"
#include "host/error.h"
#include "host/io/stack_loader.h"

namespace {

namespace fs = std::filesystem;

// As fuzz_stack_loader: tinviz's own limit refuses a huge volume, not libFuzzer's RSS limit.
constexpr std::size_t kFuzzMaxLoadBytes = std::size_t(256) << 20;
// The pyramid is built only for small volumes, so that an input takes milliseconds.
constexpr std::size_t kMaxPyramidVoxels = std::size_t(1) << 18;

// One store per process, rewritten for every input (libFuzzer -jobs runs several processes).
const fs::path& storePath() {
    static const fs::path path = [] {
        char name[] = "/tmp/tinviz-fuzz-zarr-XXXXXX";
        if (!mkdtemp(name)) std::abort();
        std::atexit([] { fs::remove_all(storePath()); });
        return fs::path(name) / "store.zarr";
    }();
    return path;
}

void write(const fs::path& file, std::string_view bytes) {
    fs::create_directories(file.parent_path());
    std::ofstream out(file, std::ios::binary);
    out.write(bytes.data(), std::streamsize(bytes.size()));
    if (!out) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
    spdlog::set_level(spdlog::level::off);  // the reader's warnings would drown libFuzzer's output
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const std::string_view input(reinterpret_cast<const char*>(data), size);
    std::vector<std::string_view> parts;
    for (std::size_t start = 0;;) {
        const std::size_t end = input.find("\n@@\n", start);
        parts.push_back(input.substr(start, end == std::string_view::npos ? std::string_view::npos : end - start));
        if (end == std::string_view::npos || parts.size() == 5) break;
        start = end + 4;
    }
    const fs::path& store = storePath();
    fs::remove_all(store);
    write(store / ".zgroup", R"({"zarr_format": 2})");
    write(store / ".zattrs", parts[0]);
    for (std::size_t level = 0; level < 2; ++level) {
        const fs::path folder = store / std::to_string(level);
        if (parts.size() > 1 + 2 * level) write(folder / ".zarray", parts[1 + 2 * level]);
        if (parts.size() > 2 + 2 * level) {
            write(folder / "0.0.0", parts[2 + 2 * level]);
            write(folder / "0.0.0.0", parts[2 + 2 * level]);
        }
    }

    tinviz::LoadOptions options;
    options.max_bytes = kFuzzMaxLoadBytes;
    try {
        const tinviz::LoadedStacks loaded = tinviz::loadStacks({store.string()}, options);
        const tinviz::Volume& volume = loaded.volume;
        for (const tinviz::Channel& channel : volume.channels)
            if (channel.voxels.size() != volume.voxelCount()) std::abort();
        const tinviz::InputDescription& described = loaded.inputs.at(0);
        if (!described.level_reader) return 0;
        // What a level read promises: every channel of the level's own size.
        for (std::size_t l = 0; l < described.levels.size(); ++l) {
            try {
                const tinviz::Volume level = described.level_reader->read(l);
                if (level.channels.size() != volume.channels.size()) std::abort();
                for (const tinviz::Channel& channel : level.channels)
                    if (channel.voxels.size() != level.voxelCount()) std::abort();
            } catch (const tinviz::Error&) {
            }
        }
        if (volume.voxelCount() > kMaxPyramidVoxels) return 0;
        tinviz::StoredPyramid stored{described.levels, described.level_reader,
                                     std::vector<bool>(volume.channels.size(), true)};
        const tinviz::LodPyramid pyramid(volume, 3, std::vector<tinviz::LodReduction>(volume.channels.size()), &stored);
        for (int l = 1; l < pyramid.levels(); ++l)
            for (const tinviz::Channel& channel : pyramid.level(l).channels)
                if (channel.voxels.size() != pyramid.level(l).voxelCount()) std::abort();
    } catch (const tinviz::Error&) {
    }
    return 0;
}
