// Tests of the OME-Zarr reader (host/io/readers/zarr_store.cpp): stores written here, chunk by
// chunk, with each codec, separator, axis set and byte order, compared voxel for voxel with the
// values they were written from; and every kind of bad store, refused in one line.
#include <blosc.h>
#include <gtest/gtest.h>
#include <zlib.h>
#include <zstd.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>
#include <string>
#include <vector>

#include "host/error.h"
#include "host/io/stack_loader.h"
#include "host/io/tiff_writer.h"

namespace tinviz {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

fs::path testDir() {
    const auto* info = testing::UnitTest::GetInstance()->current_test_info();
    const fs::path dir = fs::path(TINVIZ_TEST_TMP_DIR) / "zarr_test" /
                         (std::string(info->test_suite_name()) + "." + info->name());
    fs::remove_all(dir);
    fs::create_directories(dir);
    return dir;
}

void writeText(const fs::path& path, const std::string& text) {
    fs::create_directories(path.parent_path());
    std::ofstream(path, std::ios::binary) << text;
}

void writeBytes(const fs::path& path, const std::vector<unsigned char>& bytes) {
    fs::create_directories(path.parent_path());
    std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
}

// Every value tells its channel, time point and position, so a swapped axis cannot go unnoticed.
double patternValue(int t, int c, int z, int y, int x) { return 1000 * (c + 1) + 7 * t + x + 10 * y + 100 * z; }

// What a test store holds: the axes (a subset of "tczyx"), the shape and chunks in those axes,
// and how its chunks are written.
struct StoreSpec {
    std::string axes = "czyx";
    std::vector<std::uint64_t> shape, chunks;
    std::string dtype = "<u2";
    json compressor;  // null: raw chunks
    std::string separator = ".";
    json fill_value = 0;
    std::set<std::string> skipped_chunks;  // keys not written (they read as fill_value)
    std::function<double(int t, int c, int z, int y, int x)> value = patternValue;
};

std::size_t itemSize(const std::string& dtype) { return std::size_t(dtype[2] - '0'); }

std::vector<unsigned char> encodeSample(double value, const std::string& dtype) {
    std::vector<unsigned char> bytes(itemSize(dtype));
    const std::string kind = dtype.substr(1);
    if (kind == "u1") bytes[0] = std::uint8_t(value);
    if (kind == "u2") { const auto v = std::uint16_t(value); std::memcpy(bytes.data(), &v, 2); }
    if (kind == "i2") { const auto v = std::int16_t(value); std::memcpy(bytes.data(), &v, 2); }
    if (kind == "f4") { const auto v = float(value); std::memcpy(bytes.data(), &v, 4); }
    if (dtype[0] == '>') std::reverse(bytes.begin(), bytes.end());
    return bytes;
}

std::vector<unsigned char> compress(const std::vector<unsigned char>& raw, const json& compressor, std::size_t item) {
    if (compressor.is_null()) return raw;
    const std::string id = compressor["id"];
    if (id == "zlib" || id == "gzip") {
        z_stream z{};
        EXPECT_EQ(deflateInit2(&z, 6, Z_DEFLATED, id == "gzip" ? 15 + 16 : 15, 8, Z_DEFAULT_STRATEGY), Z_OK);
        std::vector<unsigned char> out(deflateBound(&z, uLong(raw.size())) + 32);
        z.next_in = const_cast<unsigned char*>(raw.data());
        z.avail_in = uInt(raw.size());
        z.next_out = out.data();
        z.avail_out = uInt(out.size());
        EXPECT_EQ(deflate(&z, Z_FINISH), Z_STREAM_END);
        out.resize(z.total_out);
        deflateEnd(&z);
        return out;
    }
    if (id == "zstd") {
        std::vector<unsigned char> out(ZSTD_compressBound(raw.size()));
        out.resize(ZSTD_compress(out.data(), out.size(), raw.data(), raw.size(), 3));
        return out;
    }
    // blosc
    std::vector<unsigned char> out(raw.size() + BLOSC_MAX_OVERHEAD);
    const int size = blosc_compress_ctx(5, compressor.value("shuffle", 1), item, raw.size(), raw.data(), out.data(),
                                        out.size(), compressor.value("cname", std::string("lz4")).c_str(), 0, 1);
    EXPECT_GT(size, 0);
    out.resize(std::size_t(size));
    return out;
}

// Writes one zarr v2 array of the spec's values, chunk by chunk, padded at the edges as zarr
// pads them.
void writeArray(const fs::path& folder, const StoreSpec& spec) {
    json header{{"zarr_format", 2}, {"shape", spec.shape}, {"chunks", spec.chunks}, {"dtype", spec.dtype},
                {"compressor", spec.compressor}, {"fill_value", spec.fill_value}, {"order", "C"},
                {"filters", nullptr}, {"dimension_separator", spec.separator}};
    writeText(folder / ".zarray", header.dump());
    const std::size_t dims = spec.shape.size();
    std::vector<std::uint64_t> grid(dims);
    for (std::size_t i = 0; i < dims; ++i) grid[i] = (spec.shape[i] + spec.chunks[i] - 1) / spec.chunks[i];
    std::vector<std::uint64_t> index(dims, 0);
    const std::size_t item = itemSize(spec.dtype);
    while (true) {
        std::string key;
        for (std::size_t i = 0; i < dims; ++i) key += (i ? spec.separator : "") + std::to_string(index[i]);
        if (!spec.skipped_chunks.count(key)) {
            std::size_t samples = 1;
            for (std::uint64_t chunk : spec.chunks) samples *= chunk;
            std::vector<unsigned char> raw;
            raw.reserve(samples * item);
            std::vector<std::uint64_t> at(dims, 0);
            for (std::size_t s = 0; s < samples; ++s) {
                std::size_t rest = s;
                int coords[5] = {0, 0, 0, 0, 0};  // t c z y x
                bool inside = true;
                for (std::size_t i = dims; i-- > 0;) {
                    const std::uint64_t local = rest % spec.chunks[i];
                    rest /= spec.chunks[i];
                    const std::uint64_t global = index[i] * spec.chunks[i] + local;
                    inside = inside && global < spec.shape[i];
                    coords[std::string("tczyx").find(spec.axes[i])] = int(global);
                }
                const auto bytes = encodeSample(inside ? spec.value(coords[0], coords[1], coords[2], coords[3], coords[4]) : 0, spec.dtype);
                raw.insert(raw.end(), bytes.begin(), bytes.end());
            }
            writeBytes(folder / key, compress(raw, spec.compressor, item));
        }
        std::size_t i = dims;
        while (i > 0 && ++index[i - 1] == grid[i - 1]) index[--i] = 0;
        if (i == 0) break;
    }
}

json axesJson(const std::string& axes, const std::string& unit) {
    json list = json::array();
    for (char axis : axes) {
        json entry{{"name", std::string(1, axis)}};
        entry["type"] = axis == 't' ? "time" : axis == 'c' ? "channel" : "space";
        if (entry["type"] == "space" && !unit.empty()) entry["unit"] = unit;
        list.push_back(entry);
    }
    return list;
}

// The NGFF 0.4 attributes of a store whose levels lie in "0", "1", ...
json multiscalesJson(const std::string& axes, const std::string& unit, const std::vector<std::vector<double>>& scales) {
    json datasets = json::array();
    for (std::size_t l = 0; l < scales.size(); ++l)
        datasets.push_back({{"path", std::to_string(l)},
                            {"coordinateTransformations", {{{"type", "scale"}, {"scale", scales[l]}}}}});
    return {{"multiscales", {{{"version", "0.4"}, {"name", "test"}, {"axes", axesJson(axes, unit)}, {"datasets", datasets}}}}};
}

fs::path writeStore(const fs::path& store, const StoreSpec& spec, const std::string& unit,
                    const std::vector<double>& scale, json extra = json::object()) {
    writeText(store / ".zgroup", R"({"zarr_format": 2})");
    json attributes = multiscalesJson(spec.axes, unit, {scale});
    attributes.update(extra);
    writeText(store / ".zattrs", attributes.dump());
    writeArray(store / "0", spec);
    return store;
}

// The voxel the pattern puts at channel c of the first time point, as tinviz keeps it.
void expectPattern(const LoadedStacks& loaded, int channels, std::array<int, 3> size) {
    const Volume& volume = loaded.volume;
    ASSERT_EQ(volume.size, size);
    ASSERT_EQ(volume.channels.size(), std::size_t(channels));
    EXPECT_EQ(volume.sample_type, SampleType::UInt16);
    for (int c = 0; c < channels; ++c) {
        std::size_t wrong = 0, i = 0;
        for (int z = 0; z < size[2]; ++z)
            for (int y = 0; y < size[1]; ++y)
                for (int x = 0; x < size[0]; ++x, ++i)
                    wrong += volume.channels[std::size_t(c)].voxels[i] != std::uint16_t(patternValue(0, c, z, y, x));
        EXPECT_EQ(wrong, 0u) << "channel " << c;
    }
}

void expectSpacing(const Volume& volume, std::array<double, 3> spacing) {
    for (int axis = 0; axis < 3; ++axis) EXPECT_NEAR(volume.spacing_um[axis], spacing[axis], 1e-9) << "axis " << axis;
}

void expectLoadError(const fs::path& store, const std::string& phrase) {
    std::string message;
    try {
        loadStacks({store.string()});
    } catch (const Error& error) {
        message = error.what();
    }
    ASSERT_FALSE(message.empty()) << "no tinviz::Error for " << store;
    EXPECT_EQ(message.rfind(store.string() + ": ", 0), 0u) << message;
    EXPECT_NE(message.find(phrase), std::string::npos) << message;
    EXPECT_EQ(message.find('\n'), std::string::npos) << message;
}

// ---- Stores that load ------------------------------------------------------------------

TEST(Zarr, UncompressedCzyxWithEdgeChunksLoadsExactly) {
    StoreSpec spec;
    spec.shape = {2, 5, 7, 9};  // c z y x: no size a multiple of its chunk
    spec.chunks = {1, 2, 3, 4};
    const fs::path store = writeStore(testDir() / "cells.zarr", spec, "micrometer", {1, 1.5, 0.25, 0.2});
    const LoadedStacks loaded = loadStacks({store.string()});
    expectPattern(loaded, 2, {9, 7, 5});
    expectSpacing(loaded.volume, {0.2, 0.25, 1.5});
    ASSERT_EQ(loaded.inputs.size(), 1u);
    EXPECT_EQ(loaded.inputs[0].format, "ome-zarr");
    EXPECT_TRUE(loaded.inputs[0].spacing_from_file);
    EXPECT_EQ(loaded.volume.channels[0].name, "cells:c0");
    EXPECT_EQ(loaded.volume.channels[1].name, "cells:c1");
}

TEST(Zarr, ZlibAndGzipChunksWithSlashSeparator) {
    for (const char* id : {"zlib", "gzip"}) {
        StoreSpec spec;
        spec.shape = {3, 6, 5, 4};
        spec.chunks = {2, 4, 5, 3};
        spec.compressor = {{"id", id}, {"level", 6}};
        spec.separator = "/";
        const fs::path store = writeStore(testDir() / fmt::format("{}.zarr", id), spec, "micrometer", {1, 2, 1, 1});
        expectPattern(loadStacks({store.string()}), 3, {4, 5, 6});
    }
}

TEST(Zarr, BloscWithEachInnerCodecAndShuffle) {
    for (const char* cname : {"lz4", "zstd", "zlib", "blosclz"}) {
        for (int shuffle : {0, 1, 2}) {
            StoreSpec spec;
            spec.shape = {2, 4, 8, 8};
            spec.chunks = {1, 3, 8, 5};
            spec.compressor = {{"id", "blosc"}, {"cname", cname}, {"clevel", 5}, {"shuffle", shuffle}, {"blocksize", 0}};
            const fs::path store = writeStore(testDir() / fmt::format("{}-{}.zarr", cname, shuffle), spec, "", {1, 1, 1, 1});
            SCOPED_TRACE(fmt::format("blosc {} shuffle {}", cname, shuffle));
            expectPattern(loadStacks({store.string()}), 2, {8, 8, 4});
        }
    }
}

TEST(Zarr, ZstdTczyxTakesTheFirstTimePoint) {
    StoreSpec spec;
    spec.axes = "tczyx";
    spec.shape = {3, 2, 4, 6, 5};
    spec.chunks = {2, 1, 4, 6, 5};  // a chunk spans two time points
    spec.compressor = {{"id", "zstd"}, {"level", 3}};
    const fs::path store = writeStore(testDir() / "series.ome.zarr", spec, "nanometer", {1, 1, 400, 100, 100});
    const LoadedStacks loaded = loadStacks({store.string()});
    expectPattern(loaded, 2, {5, 6, 4});
    expectSpacing(loaded.volume, {0.1, 0.1, 0.4});  // nanometres
    EXPECT_EQ(loaded.volume.channels[0].name, "series:c0");
}

TEST(Zarr, ZyxIsOneChannelAndMillimetresAreConverted) {
    StoreSpec spec;
    spec.axes = "zyx";
    spec.shape = {3, 4, 5};
    spec.chunks = {2, 2, 2};
    const fs::path store = writeStore(testDir() / "single.zarr", spec, "millimeter", {0.002, 0.0005, 0.0005});
    const LoadedStacks loaded = loadStacks({store.string()});
    expectPattern(loaded, 1, {5, 4, 3});
    expectSpacing(loaded.volume, {0.5, 0.5, 2.0});
    EXPECT_EQ(loaded.volume.channels[0].name, "single");
}

TEST(Zarr, MissingChunksReadAsFillValue) {
    StoreSpec spec;
    spec.axes = "zyx";
    spec.shape = {4, 4, 4};
    spec.chunks = {2, 2, 2};
    spec.fill_value = 77;
    spec.skipped_chunks = {"0.0.0", "1.1.1"};
    const fs::path store = writeStore(testDir() / "sparse.zarr", spec, "micrometer", {1, 1, 1});
    const Volume volume = loadStacks({store.string()}).volume;
    std::size_t i = 0, wrong = 0;
    for (int z = 0; z < 4; ++z)
        for (int y = 0; y < 4; ++y)
            for (int x = 0; x < 4; ++x, ++i) {
                const bool missing = (z < 2 && y < 2 && x < 2) || (z >= 2 && y >= 2 && x >= 2);
                wrong += volume.channels[0].voxels[i] != (missing ? 77 : std::uint16_t(patternValue(0, 0, z, y, x)));
            }
    EXPECT_EQ(wrong, 0u);
}

TEST(Zarr, BigEndianAndEightBitSamples) {
    StoreSpec big;
    big.axes = "zyx";
    big.shape = {3, 3, 4};
    big.chunks = {2, 3, 3};
    big.dtype = ">u2";
    expectPattern(loadStacks({writeStore(testDir() / "big.zarr", big, "micrometer", {1, 1, 1}).string()}), 1, {4, 3, 3});

    StoreSpec bytes;
    bytes.axes = "czyx";
    bytes.shape = {2, 3, 4, 5};
    bytes.chunks = {2, 2, 2, 2};
    bytes.dtype = "|u1";
    bytes.value = [](int, int c, int z, int y, int x) { return double((c * 40 + x + 3 * y + 5 * z) % 256); };
    const Volume volume = loadStacks({writeStore(testDir() / "bytes.zarr", bytes, "micrometer", {1, 1, 1, 1}).string()}).volume;
    EXPECT_EQ(volume.sample_type, SampleType::UInt8);
    EXPECT_EQ(volume.channels[1].voxels[std::size_t(2 * 20 + 3 * 5 + 4)], (40 + 4 + 9 + 10) % 256);
}

TEST(Zarr, Int16AndFloat32AreMappedFromEachChannelsRange) {
    for (const char* dtype : {"<i2", ">f4"}) {
        StoreSpec spec;
        spec.shape = {2, 3, 4, 5};
        spec.chunks = {1, 2, 3, 2};
        spec.dtype = dtype;
        spec.compressor = {{"id", "blosc"}, {"cname", "zstd"}, {"clevel", 3}, {"shuffle", 1}};
        // Channel 0 from -300 to -300 + 59·5, channel 1 from 10 to 10 + 59·3: each its own range.
        spec.value = [](int, int c, int z, int y, int x) {
            const int i = (z * 4 + y) * 5 + x;
            return c == 0 ? -300.0 + 5 * i : 10.0 + 3 * i;
        };
        SCOPED_TRACE(dtype);
        const Volume volume = loadStacks({writeStore(testDir() / "mapped.zarr", spec, "micrometer", {1, 1, 1, 1}).string()}).volume;
        ASSERT_EQ(volume.channels.size(), 2u);
        for (std::size_t c = 0; c < 2; ++c) {
            ASSERT_TRUE(volume.channels[c].source.has_value());
            const double low = c == 0 ? -300 : 10, high = c == 0 ? -5 : 187;
            EXPECT_EQ(volume.channels[c].source->min, low);
            EXPECT_EQ(volume.channels[c].source->max, high);
            for (std::size_t i = 0; i < 60; ++i)  // the values lie on a grid of 59 steps
                EXPECT_EQ(volume.channels[c].voxels[i], std::uint16_t(std::lround(double(i) * 65535.0 / 59.0))) << c << " " << i;
        }
    }
}

TEST(Zarr, ChannelLabelsAndLevelsAreRecorded) {
    StoreSpec spec;
    spec.shape = {2, 4, 8, 6};
    spec.chunks = {1, 4, 4, 3};
    const fs::path store = testDir() / "labelled.zarr";
    writeText(store / ".zgroup", R"({"zarr_format": 2})");
    json attributes = multiscalesJson("czyx", "micrometer", {{1, 1, 0.5, 0.5}, {1, 1, 1, 1}});
    attributes["omero"] = {{"channels", {{{"label", "DAPI"}}, {{"label", "GFP"}}}}};
    writeText(store / ".zattrs", attributes.dump());
    writeArray(store / "0", spec);
    StoreSpec half = spec;
    half.shape = {2, 4, 4, 3};
    writeArray(store / "1", half);
    const LoadedStacks loaded = loadStacks({store.string()});
    EXPECT_EQ(loaded.volume.channels[0].name, "DAPI");
    EXPECT_EQ(loaded.volume.channels[1].name, "GFP");
    const auto& levels = loaded.inputs[0].levels;
    ASSERT_EQ(levels.size(), 2u);
    EXPECT_EQ(levels[0].path, "0");
    EXPECT_EQ(levels[0].size, (std::array<std::uint64_t, 3>{6, 8, 4}));
    EXPECT_EQ(levels[1].size, (std::array<std::uint64_t, 3>{3, 4, 4}));
    EXPECT_EQ(levels[1].spacing_um, (std::array<double, 3>{1, 1, 1}));
    EXPECT_EQ(levels[0].spacing_um, (std::array<double, 3>{0.5, 0.5, 1}));
}

// The other levels are read again only when asked (StoredLevelReader), with their translations
// recorded: every voxel of each level as written, the loaded level's names kept.
TEST(Zarr, TheStoredLevelsAreReadOnDemandWithTheirPlaces) {
    StoreSpec spec;
    spec.shape = {2, 4, 8, 6};
    spec.chunks = {1, 3, 4, 4};
    spec.compressor = {{"id", "zstd"}, {"level", 3}};
    const fs::path store = testDir() / "levels.zarr";
    writeText(store / ".zgroup", R"({"zarr_format": 2})");
    json attributes = multiscalesJson("czyx", "nanometer", {{1, 1000, 500, 500}, {1, 1000, 1000, 1000}, {1, 1000, 2000, 2000}});
    // Level 2 lies a quarter of a µm off level 0 along x (a translation in nm, after its scale).
    attributes["multiscales"][0]["datasets"][2]["coordinateTransformations"].push_back(
        {{"type", "translation"}, {"translation", {0, 0, 0, 250}}});
    attributes["omero"] = {{"channels", {{{"label", "DAPI"}}, {{"label", "GFP"}}}}};
    writeText(store / ".zattrs", attributes.dump());
    writeArray(store / "0", spec);
    StoreSpec half = spec;
    half.shape = {2, 4, 4, 3};
    half.value = [](int t, int c, int z, int y, int x) { return 3 + patternValue(t, c, z, 2 * y, 2 * x); };
    writeArray(store / "1", half);
    StoreSpec quarter = spec;
    quarter.shape = {2, 4, 2, 2};
    writeArray(store / "2", quarter);

    const LoadedStacks loaded = loadStacks({store.string()});
    const InputDescription& input = loaded.inputs[0];
    ASSERT_EQ(input.levels.size(), 3u);
    EXPECT_EQ(input.levels[0].translation_um, (std::array<double, 3>{0, 0, 0}));
    EXPECT_EQ(input.levels[1].translation_um, (std::array<double, 3>{0, 0, 0}));
    EXPECT_EQ(input.levels[2].translation_um, (std::array<double, 3>{0.25, 0, 0}));
    ASSERT_NE(input.level_reader, nullptr);
    const Volume level1 = input.level_reader->read(1);
    EXPECT_EQ(level1.size, (std::array<int, 3>{3, 4, 4}));
    EXPECT_EQ(level1.spacing_um, (std::array<double, 3>{1, 1, 1}));
    EXPECT_EQ(level1.sample_type, SampleType::UInt16);
    ASSERT_EQ(level1.channels.size(), 2u);
    EXPECT_EQ(level1.channels[1].name, "GFP");
    std::size_t wrong = 0;
    for (int c = 0; c < 2; ++c)
        for (int z = 0; z < 4; ++z)
            for (int y = 0; y < 4; ++y)
                for (int x = 0; x < 3; ++x)
                    wrong += level1.at(c, x, y, z) != std::uint16_t(3 + patternValue(0, c, z, 2 * y, 2 * x));
    EXPECT_EQ(wrong, 0u);
    // Into a larger volume (the pyramid's level), one channel of two: the rest left as it was.
    Volume into = level1;
    into.size = {4, 5, 4};
    for (Channel& channel : into.channels) channel.voxels.assign(into.voxelCount(), 7);
    input.level_reader->readInto(1, into, {false, true});
    wrong = 0;
    for (int z = 0; z < 4; ++z)
        for (int y = 0; y < 5; ++y)
            for (int x = 0; x < 4; ++x) {
                wrong += into.at(0, x, y, z) != 7;
                wrong += into.at(1, x, y, z) != (x < 3 && y < 4 ? level1.at(1, x, y, z) : 7);
            }
    EXPECT_EQ(wrong, 0u);
    into.size = {2, 5, 4};  // smaller than the level
    EXPECT_THROW(input.level_reader->readInto(1, into, {true, true}), Error);
    EXPECT_EQ(input.level_reader->read(2).size, (std::array<int, 3>{2, 2, 4}));
    EXPECT_EQ(input.level_reader->read(0).channels[0].voxels, loaded.volume.channels[0].voxels);
    EXPECT_THROW(input.level_reader->read(3), Error);

    // A level whose channels or samples are not level 0's is refused when read, naming it.
    StoreSpec other = half;
    other.shape = {1, 4, 4, 3};
    writeArray(store / "1", other);
    try {
        (void)input.level_reader->read(1);
        ADD_FAILURE() << "a level of another channel count was read";
    } catch (const Error& error) {
        EXPECT_NE(std::string(error.what()).find("level \"1\": 1 channels, but level 0 has 2"), std::string::npos) << error.what();
    }
    other = half;
    other.dtype = "|u1";
    writeArray(store / "1", other);
    EXPECT_THROW((void)input.level_reader->read(1), Error);

    // One level: nothing to read.
    StoreSpec flat = spec;
    EXPECT_EQ(loadStacks({writeStore(testDir() / "one.zarr", flat, "micrometer", {1, 1, 0.5, 0.5}).string()}).inputs[0].level_reader,
              nullptr);
}

// A mapped level (int16, float32) maps by level 0's range, so that a coarse voxel stands for the
// same value as a fine one; values beyond that range clamp.
TEST(Zarr, AMappedLevelIsMappedByLevelZerosRange) {
    StoreSpec spec;
    spec.axes = "zyx";
    spec.shape = {2, 4, 4};
    spec.chunks = {2, 4, 4};
    spec.dtype = "<i2";
    spec.value = [](int, int, int z, int y, int x) { return -100.0 + 10 * ((z * 4 + y) * 4 + x); };  // -100 .. 210
    const fs::path store = testDir() / "mapped_levels.zarr";
    writeText(store / ".zgroup", R"({"zarr_format": 2})");
    writeText(store / ".zattrs", multiscalesJson("zyx", "", {{1, 1, 1}, {1, 2, 2}}).dump());
    writeArray(store / "0", spec);
    StoreSpec half = spec;
    half.shape = {2, 2, 2};
    half.value = [](int, int, int z, int y, int x) { return std::vector<double>{-100, 55, 210, 300, -200, 0, 100, 210}[std::size_t((z * 2 + y) * 2 + x)]; };
    writeArray(store / "1", half);
    const LoadedStacks loaded = loadStacks({store.string()});
    const Volume level1 = loaded.inputs[0].level_reader->read(1);
    ASSERT_TRUE(level1.channels[0].source.has_value());
    EXPECT_EQ(level1.channels[0].source->min, -100);
    EXPECT_EQ(level1.channels[0].source->max, 210);
    const std::vector<std::uint16_t> expected{0, std::uint16_t(std::lround(155 * 65535.0 / 310)), 65535, 65535, 0,
                                              std::uint16_t(std::lround(100 * 65535.0 / 310)),
                                              std::uint16_t(std::lround(200 * 65535.0 / 310)), 65535};
    EXPECT_EQ(level1.channels[0].voxels, expected);
}

TEST(Zarr, AStoreLoadsBesideATiffAndAFolderOfSectionsStillLoads) {
    const fs::path dir = testDir();
    StoreSpec spec;
    spec.axes = "zyx";
    spec.shape = {3, 4, 5};
    spec.chunks = {3, 4, 5};
    const fs::path store = writeStore(dir / "a.zarr", spec, "micrometer", {1, 1, 1});
    // The same values as an ImageJ TIFF, and as a folder of one-section TIFFs.
    Volume volume = loadStacks({store.string()}).volume;
    writeImageJHyperstack(volume, (dir / "b.tif").string());
    const LoadedStacks both = loadStacks({store.string(), (dir / "b.tif").string()});
    ASSERT_EQ(both.volume.channels.size(), 2u);
    EXPECT_TRUE(both.volume.channels[0].voxels == both.volume.channels[1].voxels);
    EXPECT_EQ(both.inputs[1].format, "imagej-hyperstack");
    fs::create_directories(dir / "sections");
    for (int z = 0; z < 3; ++z) {
        Volume section = volume;
        section.size[2] = 1;
        section.channels[0].voxels.assign(volume.channels[0].voxels.begin() + z * 20, volume.channels[0].voxels.begin() + (z + 1) * 20);
        writeImageJHyperstack(section, (dir / "sections" / fmt::format("s{}.tif", z)).string());
    }
    const LoadedStacks series = loadStacks({(dir / "sections").string()});
    EXPECT_EQ(series.inputs[0].format, "section-series");
    EXPECT_TRUE(series.volume.channels[0].voxels == volume.channels[0].voxels);
}

// ---- Stores that are refused -----------------------------------------------------------

// A good 2×4×4×4 blosc store to break one piece of.
fs::path goodStore(const fs::path& dir, const std::string& name = "bad.zarr") {
    StoreSpec spec;
    spec.shape = {2, 4, 4, 4};
    spec.chunks = {1, 2, 4, 4};
    spec.compressor = {{"id", "blosc"}, {"cname", "lz4"}, {"clevel", 5}, {"shuffle", 1}};
    return writeStore(dir / name, spec, "micrometer", {1, 1, 1, 1});
}

void editJson(const fs::path& file, const std::function<void(json&)>& edit) {
    std::ifstream in(file);
    json value = json::parse(in);
    edit(value);
    writeText(file, value.dump());
}

TEST(ZarrBadInput, GoodStoreControlLoads) { EXPECT_NO_THROW(loadStacks({goodStore(testDir()).string()})); }

TEST(ZarrBadInput, BadMetadataIsRefusedNamingTheField) {
    const fs::path dir = testDir();
    struct Case {
        std::string file;  // ".zattrs" or "0/.zarray"
        std::function<void(json&)> edit;
        std::string phrase;
    };
    const std::vector<Case> cases = {
        {".zattrs", [](json& j) { j.erase("multiscales"); }, ".zattrs: no \"multiscales\""},
        {".zattrs", [](json& j) { j["multiscales"][0]["datasets"] = json::array(); }, "datasets is missing or empty: no level 0"},
        {".zattrs", [](json& j) { j["multiscales"][0]["datasets"][0]["path"] = "../elsewhere"; }, "must name a folder inside the store"},
        {".zattrs", [](json& j) { j["multiscales"][0]["datasets"][0]["path"] = "9"; }, "level \"9\": no .zarray"},
        {".zattrs", [](json& j) { j["multiscales"][0]["axes"][3]["unit"] = "parsec"; }, "unit \"parsec\", which is not a length"},
        {".zattrs", [](json& j) { j["multiscales"][0]["axes"][0]["type"] = "wavelength"; }, "type \"wavelength\""},
        {".zattrs", [](json& j) { std::swap(j["multiscales"][0]["axes"][0], j["multiscales"][0]["axes"][1]); }, "axes are out of order"},
        {".zattrs", [](json& j) { j["multiscales"][0]["datasets"][0]["coordinateTransformations"][0]["scale"][2] = -1; }, "scale[2] must be a positive number"},
        {".zattrs", [](json& j) { j["multiscales"][0]["datasets"][0]["coordinateTransformations"][0]["scale"] = {1, 1}; }, "scale must list 4 numbers"},
        {".zattrs", [](json& j) { j["multiscales"][0]["datasets"][0]["coordinateTransformations"][0]["scale"] = {1, 1, 1e-9, 1}; }, "along y is outside"},
        {".zattrs", [](json& j) { j["multiscales"][0]["datasets"][0]["coordinateTransformations"].push_back({{"type", "translation"}, {"translation", {0, 0, "1", 0}}}); }, "translation[2] must be a number"},
        {".zattrs", [](json& j) { j["multiscales"][0]["coordinateTransformations"] = {{{"type", "translation"}, {"translation", {0, 1}}}}; }, "translation must list 4 numbers"},
        {"0/.zarray", [](json& j) { j["dtype"] = "<f8"; }, "unsupported dtype \"<f8\""},
        {"0/.zarray", [](json& j) { j["dtype"] = "<u4"; }, "unsupported dtype \"<u4\""},
        {"0/.zarray", [](json& j) { j["order"] = "F"; }, "unsupported order \"F\""},
        {"0/.zarray", [](json& j) { j["compressor"] = {{"id", "lzma"}}; }, "unsupported compressor \"lzma\""},
        {"0/.zarray", [](json& j) { j["filters"] = {{{"id", "delta"}}}; }, "unsupported filters"},
        {"0/.zarray", [](json& j) { j["zarr_format"] = 3; }, "zarr_format 3 is not 2"},
        {"0/.zarray", [](json& j) { j["shape"] = {2, 4, 4}; }, "shape must list 4 sizes"},
        {"0/.zarray", [](json& j) { j["shape"][3] = -4; }, "shape[3] must be a non-negative integer"},
        {"0/.zarray", [](json& j) { j["shape"][3] = 4.5; }, "shape[3] must be a non-negative integer"},
        {"0/.zarray", [](json& j) { j["shape"][2] = 18446744073709551615ull; }, "shape[2] is 18446744073709551615, more than 65536"},
        {"0/.zarray", [](json& j) { j["shape"] = {8, 4096, 65536, 65536}; }, "too large"},
        {"0/.zarray", [](json& j) { j["shape"][1] = 1; }, "too thin"},
        {"0/.zarray", [](json& j) { j["chunks"][2] = 0; }, "chunks[2] is 0"},
        {"0/.zarray", [](json& j) { j["chunks"] = {65536, 65536, 65536, 65536}; }, "hold more than 512 MiB"},
        {"0/.zarray", [](json& j) { j["fill_value"] = 70000; }, "fill_value 70000 does not fit the uint16 samples"},
        {"0/.zarray", [](json& j) { j["dimension_separator"] = "-"; }, "dimension_separator \"-\""},
    };
    for (std::size_t i = 0; i < cases.size(); ++i) {
        const fs::path store = goodStore(dir, fmt::format("case{}.zarr", i));
        editJson(store / cases[i].file, cases[i].edit);
        SCOPED_TRACE(cases[i].phrase);
        expectLoadError(store, cases[i].phrase);
    }
}

TEST(ZarrBadInput, BrokenJsonAndMissingPiecesAreRefused) {
    const fs::path dir = testDir();
    fs::path store = goodStore(dir, "json.zarr");
    writeText(store / ".zattrs", "{\"multiscales\": [");
    expectLoadError(store, ".zattrs is not valid JSON");
    store = goodStore(dir, "array-json.zarr");
    writeText(store / "0" / ".zarray", "not json");
    expectLoadError(store, "level \"0\": .zarray is not valid JSON");
    store = goodStore(dir, "group-only.zarr");
    fs::remove(store / ".zattrs");
    expectLoadError(store, "a zarr group without .zattrs");
    store = goodStore(dir, "level-given.zarr");
    expectLoadError(store / "0", "a zarr array without .zattrs; give the OME-Zarr image's folder");
    store = goodStore(dir, "no-level.zarr");
    fs::remove_all(store / "0");
    expectLoadError(store, "level \"0\": no .zarray");
}

TEST(ZarrBadInput, CorruptChunksAreRefusedNamingTheChunk) {
    const fs::path dir = testDir();
    const auto chunk = [](const fs::path& store) { return store / "0" / "1.1.0.0"; };
    fs::path store = goodStore(dir, "truncated.zarr");
    fs::resize_file(chunk(store), fs::file_size(chunk(store)) / 2);
    expectLoadError(store, "chunk 1.1.0.0: truncated or corrupt blosc data");
    store = goodStore(dir, "garbage.zarr");
    writeText(chunk(store), std::string(100, 'x'));
    expectLoadError(store, "chunk 1.1.0.0: truncated or corrupt blosc data");

    // A chunk of the wrong size, for each codec.
    for (const json& compressor : {json(), json{{"id", "zlib"}}, json{{"id", "zstd"}}, json{{"id", "blosc"}, {"cname", "lz4"}}}) {
        StoreSpec spec;
        spec.axes = "zyx";
        spec.shape = {4, 4, 4};
        spec.chunks = {2, 4, 4};
        spec.compressor = compressor;
        const std::string name = compressor.is_null() ? "raw" : compressor["id"].get<std::string>();
        const fs::path bad = writeStore(dir / (name + "-size.zarr"), spec, "micrometer", {1, 1, 1});
        // Chunk 1 replaced by one of half the size, compressed the same way.
        writeBytes(bad / "0" / "1.0.0", compress(std::vector<unsigned char>(32, 5), compressor, 2));
        SCOPED_TRACE(name);
        expectLoadError(bad, "chunk 1.0.0: decompresses to 32 bytes, but the chunk holds 64");
    }
}

TEST(ZarrBadInput, NanInAFloatChunkIsRefused) {
    StoreSpec spec;
    spec.axes = "zyx";
    spec.shape = {2, 2, 3};
    spec.chunks = {2, 2, 3};
    spec.dtype = "<f4";
    spec.value = [](int, int, int z, int y, int x) { return z == 1 && y == 1 && x == 2 ? std::nan("") : 1.0; };
    expectLoadError(writeStore(testDir() / "nan.zarr", spec, "micrometer", {1, 1, 1}), "a NaN sample in chunk 0.0.0 at x=2, y=1, z=1 of channel 0");
}

}  // namespace
}  // namespace tinviz
