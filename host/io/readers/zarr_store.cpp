#include "host/io/readers/zarr_store.h"

#include <blosc.h>
#include <zlib.h>
#include <zstd.h>
#include <zstd_errors.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <optional>
#include <vector>

#include "host/error.h"
#include "host/io/readers/metadata_text.h"
#include "host/io/readers/parallel_planes.h"

namespace tinviz::readers {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

// A chunk decodes into one buffer per decoding thread: larger than this is a corrupt or
// hostile header (real stores use 1–64 MiB chunks).
constexpr std::uint64_t kMaxChunkBytes = std::uint64_t(512) << 20;
// Metadata files are a few kilobytes; this keeps a hostile one from being read whole.
constexpr std::uintmax_t kMaxMetadataBytes = std::uintmax_t(16) << 20;

// The five axes tinviz knows, in NGFF's order; an array has t and c optionally, then two or
// three space axes. Every array is read as 5-D, absent axes of length 1.
enum Axis : int { T = 0, C = 1, Z = 2, Y = 3, X = 4 };
using Dims = std::array<std::uint64_t, 5>;

enum class Compressor { None, Zlib, Gzip, Zstd, Blosc };

// One zarr v2 array, as its `.zarray` declares it, mapped onto the five axes.
struct ZarrArray {
    fs::path folder;
    std::string name;      // as messages name it: the store and the level's path
    Dims shape{1, 1, 1, 1, 1}, chunks{1, 1, 1, 1, 1};
    std::vector<int> present;  // which of the five axes the array has, in its order
    FileSamples samples = FileSamples::UInt8;
    bool big_endian = false;
    Compressor compressor = Compressor::None;
    std::string separator = ".";
    std::vector<unsigned char> fill;  // one sample of fill_value, host byte order
};

// The multiscales metadata: its axes and each level's path and scale (µm per voxel along the
// space axes, where the unit is a length tinviz knows).
struct Multiscales {
    std::vector<int> axes;  // the five-axis index of each of the array's dimensions
    std::vector<std::string> names;
    std::vector<std::optional<double>> um_per_unit;  // per dimension; space axes only
    struct Level {
        std::string path;
        std::vector<double> scale;        // per dimension, 1 where none is given
        std::vector<double> translation;  // per dimension, in the axes' units; 0 where none is given
    };
    std::vector<Level> levels;
};

[[noreturn]] void bad(const std::string& where, const std::string& problem) {
    throw Error(fmt::format("{}: {}", where, problem));
}

json readJson(const fs::path& file, const std::string& where) {
    std::error_code error;
    const std::uintmax_t bytes = fs::file_size(file, error);
    if (error) bad(where, fmt::format("cannot read {}: {}", file.filename().string(), error.message()));
    if (bytes > kMaxMetadataBytes)
        bad(where, fmt::format("{} is {} bytes, too large for zarr metadata", file.filename().string(), bytes));
    std::ifstream stream(file, std::ios::binary);
    std::string text(bytes, '\0');
    if (!stream.read(text.data(), std::streamsize(bytes)))
        bad(where, fmt::format("cannot read {}", file.filename().string()));
    json parsed = json::parse(text, nullptr, /*allow_exceptions=*/false);
    if (parsed.is_discarded()) bad(where, fmt::format("{} is not valid JSON", file.filename().string()));
    return parsed;
}

// A count from the metadata: a non-negative integer no larger than `most`.
std::uint64_t count(const json& value, const std::string& where, const std::string& field, std::uint64_t most) {
    if (!value.is_number_integer() || (value.is_number_integer() && !value.is_number_unsigned() && value.get<std::int64_t>() < 0))
        bad(where, fmt::format("{} must be a non-negative integer, not {}", field, value.dump()));
    const std::uint64_t n = value.get<std::uint64_t>();
    if (n > most) bad(where, fmt::format("{} is {}, more than {}", field, n, most));
    return n;
}

// µm per unit of a length unit named as NGFF names them (UDUNITS-2), or as people write them.
std::optional<double> micronsPer(const std::string& unit) {
    static const std::pair<const char*, double> kUnits[] = {
        {"angstrom", 1e-4}, {"picometer", 1e-6}, {"nanometer", 1e-3}, {"micrometer", 1.0}, {"millimeter", 1e3},
        {"centimeter", 1e4}, {"decimeter", 1e5}, {"meter", 1e6}, {"micron", 1.0}, {"pm", 1e-6}, {"nm", 1e-3},
        {"um", 1.0}, {"µm", 1.0}, {"\u03bcm", 1.0}, {"mm", 1e3}, {"cm", 1e4}, {"m", 1e6},
        {"nanometre", 1e-3}, {"micrometre", 1.0}, {"millimetre", 1e3}, {"centimetre", 1e4}, {"metre", 1e6}};
    const std::string lower = toLower(unit);
    for (const auto& [name, um] : kUnits)
        if (lower == name) return um;
    return std::nullopt;
}

Multiscales parseMultiscales(const json& attributes, const std::string& store) {
    const std::string where = store + ": .zattrs";
    if (!attributes.is_object() || !attributes.contains("multiscales"))
        bad(where, "no \"multiscales\": not an OME-Zarr image (tinviz reads NGFF 0.4 multiscale images)");
    const json& list = attributes["multiscales"];
    if (!list.is_array() || list.empty() || !list[0].is_object())
        bad(where, "\"multiscales\" must be a list of at least one image");
    const json& image = list[0];
    if (image.contains("version") && image["version"].is_string() && image["version"] != "0.4")
        spdlog::warn("{}: NGFF version {}; reading it as 0.4", store, image["version"].get<std::string>());

    Multiscales result;
    if (!image.contains("axes") || !image["axes"].is_array())
        bad(where, "multiscales[0].axes is missing: tinviz needs the axes' names and types");
    const json& axes = image["axes"];
    if (axes.size() < 2 || axes.size() > 5) bad(where, fmt::format("multiscales[0].axes has {} axes; NGFF allows 2 to 5", axes.size()));
    std::vector<std::size_t> space;
    for (std::size_t i = 0; i < axes.size(); ++i) {
        const std::string field = fmt::format("multiscales[0].axes[{}]", i);
        const json& axis = axes[i];
        std::string name, type, unit;
        if (axis.is_string()) {  // NGFF 0.3: names only
            name = axis.get<std::string>();
            type = name == "t" ? "time" : name == "c" ? "channel" : "space";
        } else if (axis.is_object() && axis.contains("name") && axis["name"].is_string()) {
            name = axis["name"].get<std::string>();
            if (axis.contains("type") && axis["type"].is_string()) type = axis["type"].get<std::string>();
            if (axis.contains("unit") && axis["unit"].is_string()) unit = axis["unit"].get<std::string>();
        } else {
            bad(where, fmt::format("{} must be an object with a \"name\"", field));
        }
        if (type.empty()) type = name == "t" ? "time" : name == "c" ? "channel" : (name == "z" || name == "y" || name == "x") ? "space" : "";
        int index = -1;
        if (type == "time") index = T;
        else if (type == "channel") index = C;
        else if (type == "space") index = -2;
        else
            bad(where, fmt::format("{} (\"{}\") has type \"{}\"; tinviz reads time, channel and space axes", field,
                                   name, type));
        std::optional<double> um;
        if (index == -2) {
            space.push_back(i);
            if (unit.empty()) {
                um = 1.0;  // NGFF leaves it open; viewers take scales as µm
            } else {
                um = micronsPer(unit);
                if (!um)
                    bad(where, fmt::format("{} (\"{}\") has unit \"{}\", which is not a length tinviz knows "
                                           "(nanometer, micrometer, millimeter, ...)",
                                           field, name, unit));
            }
        }
        result.axes.push_back(index);
        result.names.push_back(name);
        result.um_per_unit.push_back(um);
    }
    if (space.size() < 2 || space.size() > 3)
        bad(where, fmt::format("multiscales[0].axes has {} space axes; tinviz reads 2 or 3", space.size()));
    // The space axes are the last ones, z (if any), y, x; t before c before them.
    const int kSpace[3] = {Z, Y, X};
    for (std::size_t s = 0; s < space.size(); ++s) result.axes[space[s]] = kSpace[3 - space.size() + s];
    for (std::size_t i = 1; i < result.axes.size(); ++i)
        if (result.axes[i] <= result.axes[i - 1])
            bad(where, "multiscales[0].axes are out of order: NGFF puts time, then channel, then space axes");

    // The transforms of one type in a list of coordinateTransformations, per axis: scales
    // (positive) multiply, translations (any finite number; NGFF applies them after the
    // scale) add. A scale for the whole image, if given, multiplies each level's.
    const auto transformOf = [&](const json& transforms, const std::string& field, const std::string& type) {
        const bool scale = type == "scale";
        std::vector<double> combined(axes.size(), scale ? 1.0 : 0.0);
        if (transforms.is_null()) return combined;
        if (!transforms.is_array()) bad(where, fmt::format("{} must be a list", field));
        for (const json& transform : transforms) {
            if (!transform.is_object() || !transform.contains("type") || transform["type"] != type) continue;
            const json& values = transform.contains(type) ? transform[type] : json();
            if (!values.is_array() || values.size() != axes.size())
                bad(where, fmt::format("{} {} must list {} numbers, one per axis", field, type, axes.size()));
            for (std::size_t i = 0; i < axes.size(); ++i) {
                const bool number = values[i].is_number() && std::isfinite(values[i].get<double>());
                if (!number || (scale && !(values[i].get<double>() > 0)))
                    bad(where, fmt::format("{} {}[{}] must be a {}number, not {}", field, type, i, scale ? "positive " : "",
                                           values[i].dump()));
                if (scale) combined[i] *= values[i].get<double>();
                else combined[i] += values[i].get<double>();
            }
        }
        return combined;
    };
    const auto scaleOf = [&](const json& transforms, const std::string& field) { return transformOf(transforms, field, "scale"); };
    const auto translationOf = [&](const json& transforms, const std::string& field) {
        return transformOf(transforms, field, "translation");
    };
    const json image_transforms =
        image.contains("coordinateTransformations") ? image["coordinateTransformations"] : json();
    const std::vector<double> image_scale = scaleOf(image_transforms, "multiscales[0].coordinateTransformations");
    const std::vector<double> image_translation =
        translationOf(image_transforms, "multiscales[0].coordinateTransformations");
    if (!image.contains("datasets") || !image["datasets"].is_array() || image["datasets"].empty())
        bad(where, "multiscales[0].datasets is missing or empty: no level 0 to load");
    const json& datasets = image["datasets"];
    for (std::size_t l = 0; l < datasets.size(); ++l) {
        const std::string field = fmt::format("multiscales[0].datasets[{}]", l);
        const json& dataset = datasets[l];
        if (!dataset.is_object() || !dataset.contains("path") || !dataset["path"].is_string())
            bad(where, fmt::format("{} has no \"path\"", field));
        Multiscales::Level level;
        level.path = dataset["path"].get<std::string>();
        // The path names a folder inside the store: nothing absolute, nothing climbing out.
        const fs::path relative(level.path);
        if (level.path.empty() || relative.is_absolute() ||
            std::any_of(relative.begin(), relative.end(), [](const fs::path& part) { return part == ".."; }))
            bad(where, fmt::format("{}.path \"{}\" must name a folder inside the store", field, level.path));
        const json transforms = dataset.contains("coordinateTransformations") ? dataset["coordinateTransformations"] : json();
        level.scale = scaleOf(transforms, field + ".coordinateTransformations");
        level.translation = translationOf(transforms, field + ".coordinateTransformations");
        for (std::size_t i = 0; i < axes.size(); ++i) {
            level.scale[i] *= image_scale[i];
            level.translation[i] = level.translation[i] * image_scale[i] + image_translation[i];
        }
        result.levels.push_back(std::move(level));
    }
    return result;
}

std::optional<FileSamples> samplesOf(const std::string& dtype, bool& big_endian) {
    if (dtype.size() != 3) return std::nullopt;
    const char order = dtype[0];
    const std::string kind = dtype.substr(1);
    if (order != '<' && order != '>' && order != '|') return std::nullopt;
    big_endian = order == '>';
    if (kind == "u1") return FileSamples::UInt8;
    if (order == '|') return std::nullopt;  // a multi-byte type needs a byte order
    if (kind == "u2") return FileSamples::UInt16;
    if (kind == "i2") return FileSamples::Int16;
    if (kind == "f4") return FileSamples::Float32;
    return std::nullopt;
}

// One sample of fill_value in host byte order; null is 0 (zarr leaves those chunks undefined).
std::vector<unsigned char> fillSample(const json& value, FileSamples samples, const std::string& where) {
    std::vector<unsigned char> fill(bytesPerSample(samples), 0);
    if (value.is_null()) return fill;
    double number = 0;
    if (value.is_number()) {
        number = value.get<double>();
    } else if (value.is_string() && samples == FileSamples::Float32) {
        const std::string text = value.get<std::string>();
        if (text == "NaN") number = std::numeric_limits<double>::quiet_NaN();
        else if (text == "Infinity") number = std::numeric_limits<double>::infinity();
        else if (text == "-Infinity") number = -std::numeric_limits<double>::infinity();
        else bad(where, fmt::format("fill_value {} is not a number", value.dump()));
    } else {
        bad(where, fmt::format("fill_value {} is not a number", value.dump()));
    }
    const auto integer = [&](double low, double high) {
        if (!(number >= low && number <= high) || number != std::floor(number))
            bad(where, fmt::format("fill_value {} does not fit the {} samples", value.dump(), fileSamplesName(samples)));
    };
    switch (samples) {
        case FileSamples::UInt8: integer(0, 255); fill[0] = static_cast<unsigned char>(number); break;
        case FileSamples::UInt16: {
            integer(0, 65535);
            const auto v = static_cast<std::uint16_t>(number);
            std::memcpy(fill.data(), &v, sizeof v);
            break;
        }
        case FileSamples::Int16: {
            integer(-32768, 32767);
            const auto v = static_cast<std::int16_t>(number);
            std::memcpy(fill.data(), &v, sizeof v);
            break;
        }
        case FileSamples::Float32: {
            const auto v = static_cast<float>(number);
            std::memcpy(fill.data(), &v, sizeof v);
            break;
        }
    }
    return fill;
}

ZarrArray readArray(const fs::path& store, const Multiscales& multiscales, const std::string& level_path) {
    ZarrArray array;
    array.folder = store / level_path;
    array.name = fmt::format("{}: level \"{}\"", store.string(), level_path);
    const fs::path metadata = array.folder / ".zarray";
    std::error_code error;
    if (!fs::is_regular_file(metadata, error)) bad(array.name, "no .zarray: the level's array is missing");
    const std::string where = array.name + ": .zarray";
    const json header = readJson(metadata, array.name);
    if (!header.is_object()) bad(where, "must be a JSON object");
    const auto field = [&](const char* key) -> const json& {
        if (!header.contains(key)) bad(where, fmt::format("no \"{}\"", key));
        return header[key];
    };
    if (field("zarr_format") != 2) bad(where, fmt::format("zarr_format {} is not 2; tinviz reads zarr v2 arrays", field("zarr_format").dump()));
    const json& shape = field("shape");
    const json& chunks = field("chunks");
    const std::size_t dims = multiscales.axes.size();
    if (!shape.is_array() || shape.size() != dims)
        bad(where, fmt::format("shape must list {} sizes, one per axis of the multiscales", dims));
    if (!chunks.is_array() || chunks.size() != dims)
        bad(where, fmt::format("chunks must list {} sizes, one per axis of the multiscales", dims));
    std::uint64_t chunk_samples = 1;
    for (std::size_t i = 0; i < dims; ++i) {
        const int axis = multiscales.axes[i];
        array.present.push_back(axis);
        // Time may run long (only the first point is read); the others are bounded by kMaxAxis.
        const std::uint64_t most = axis == T ? std::uint64_t(1) << 40 : kMaxAxis;
        array.shape[std::size_t(axis)] = count(shape[i], where, fmt::format("shape[{}]", i), most);
        array.chunks[std::size_t(axis)] = count(chunks[i], where, fmt::format("chunks[{}]", i), most);
        if (array.chunks[std::size_t(axis)] == 0) bad(where, fmt::format("chunks[{}] is 0", i));
        chunk_samples *= array.chunks[std::size_t(axis)];  // each ≤ 2^40 and checked below
        if (chunk_samples > kMaxChunkBytes) bad(where, fmt::format("chunks {} hold more than {} MiB", chunks.dump(), kMaxChunkBytes >> 20));
    }
    const json& dtype = field("dtype");
    const std::optional<FileSamples> samples = dtype.is_string() ? samplesOf(dtype.get<std::string>(), array.big_endian) : std::nullopt;
    if (!samples)
        bad(where, fmt::format("unsupported dtype {}; tinviz reads |u1, <u2/>u2, <i2/>i2 and <f4/>f4", dtype.dump()));
    array.samples = *samples;
    if (chunk_samples * bytesPerSample(array.samples) > kMaxChunkBytes)
        bad(where, fmt::format("chunks {} hold more than {} MiB", chunks.dump(), kMaxChunkBytes >> 20));
    if (field("order") != "C")
        bad(where, fmt::format("unsupported order {}; tinviz reads C-ordered chunks", field("order").dump()));
    if (header.contains("filters") && !header["filters"].is_null() && !(header["filters"].is_array() && header["filters"].empty()))
        bad(where, fmt::format("unsupported filters {}", header["filters"].dump()));
    const json& compressor = field("compressor");
    if (compressor.is_null()) {
        array.compressor = Compressor::None;
    } else {
        const std::string id = compressor.is_object() && compressor.contains("id") && compressor["id"].is_string()
                                   ? compressor["id"].get<std::string>()
                                   : compressor.dump();
        if (id == "zlib") array.compressor = Compressor::Zlib;
        else if (id == "gzip") array.compressor = Compressor::Gzip;
        else if (id == "zstd") array.compressor = Compressor::Zstd;
        else if (id == "blosc") array.compressor = Compressor::Blosc;
        else bad(where, fmt::format("unsupported compressor \"{}\"; tinviz reads none, zlib, gzip, zstd and blosc", id));
    }
    if (header.contains("dimension_separator")) {
        const json& separator = header["dimension_separator"];
        if (separator != "." && separator != "/")
            bad(where, fmt::format("dimension_separator {} must be \".\" or \"/\"", separator.dump()));
        array.separator = separator.get<std::string>();
    }
    array.fill = fillSample(header.contains("fill_value") ? header["fill_value"] : json(), array.samples, where);
    return array;
}

std::uint64_t chunkCount(std::uint64_t size, std::uint64_t chunk) { return size / chunk + (size % chunk != 0); }

// One chunk of level 0's first time point: its grid position along c, z, y and x.
struct ChunkIndex {
    std::array<std::uint64_t, 5> grid{};  // t always 0
};

std::string chunkKey(const ZarrArray& array, const ChunkIndex& chunk) {
    std::string key;
    for (std::size_t i = 0; i < array.present.size(); ++i) {
        if (i) key += array.separator;
        key += std::to_string(chunk.grid[std::size_t(array.present[i])]);
    }
    return key;
}

// Reads and decompresses one chunk into `raw` (the chunk's full, padded size), or fills it with
// fill_value when the chunk's file is absent (returning false). Each thread passes its own zstd
// context.
bool readChunk(const ZarrArray& array, const std::string& key, ZSTD_DCtx* zstd, std::vector<unsigned char>& file_bytes,
               std::vector<unsigned char>& raw) {
    const fs::path file = array.folder / key;
    const std::string where = fmt::format("{}: chunk {}", array.name, key);
    std::error_code error;
    if (!fs::exists(file, error)) {
        const std::size_t width = array.fill.size();
        for (std::size_t i = 0; i < raw.size(); i += width) std::memcpy(raw.data() + i, array.fill.data(), width);
        return false;
    }
    const std::uintmax_t bytes = fs::file_size(file, error);
    if (error) bad(where, fmt::format("cannot read: {}", error.message()));
    // No codec here grows data by more than a few percent plus a header.
    if (bytes > raw.size() + raw.size() / 8 + 65536)
        bad(where, fmt::format("{} bytes, more than a {}-byte chunk can compress to", bytes, raw.size()));
    file_bytes.resize(bytes);
    std::ifstream stream(file, std::ios::binary);
    if (!stream.read(reinterpret_cast<char*>(file_bytes.data()), std::streamsize(bytes))) bad(where, "cannot read");
    const auto wrongSize = [&](std::uint64_t got) {
        bad(where, fmt::format("decompresses to {} bytes, but the chunk holds {}", got, raw.size()));
    };
    switch (array.compressor) {
        case Compressor::None:
            if (bytes != raw.size()) wrongSize(bytes);
            std::memcpy(raw.data(), file_bytes.data(), raw.size());
            break;
        case Compressor::Zlib:
        case Compressor::Gzip: {
            z_stream z{};
            // 15 bits of window; +32 detects zlib or gzip framing from the header.
            if (inflateInit2(&z, 15 + 32) != Z_OK) bad(where, "cannot start zlib");
            z.next_in = file_bytes.data();
            z.avail_in = uInt(bytes);
            z.next_out = raw.data();
            z.avail_out = uInt(raw.size());
            const int status = inflate(&z, Z_FINISH);
            const std::uint64_t got = z.total_out;
            inflateEnd(&z);
            if (status == Z_BUF_ERROR && z.avail_out == 0) wrongSize(raw.size() + 1);  // more than fits
            if (status != Z_STREAM_END) bad(where, "truncated or corrupt zlib data");
            if (got != raw.size()) wrongSize(got);
            break;
        }
        case Compressor::Zstd: {
            const std::size_t got = ZSTD_decompressDCtx(zstd, raw.data(), raw.size(), file_bytes.data(), bytes);
            if (ZSTD_isError(got)) {
                if (ZSTD_getErrorCode(got) == ZSTD_error_dstSize_tooSmall) wrongSize(raw.size() + 1);
                bad(where, fmt::format("truncated or corrupt zstd data ({})", ZSTD_getErrorName(got)));
            }
            if (got != raw.size()) wrongSize(got);
            break;
        }
        case Compressor::Blosc: {
            std::size_t declared = 0;
            if (bytes < BLOSC_MIN_HEADER_LENGTH || blosc_cbuffer_validate(file_bytes.data(), bytes, &declared) != 0)
                bad(where, "truncated or corrupt blosc data");
            if (declared != raw.size()) wrongSize(declared);
            const int got = blosc_decompress_ctx(file_bytes.data(), raw.data(), raw.size(), 1);
            if (got < 0) bad(where, "truncated or corrupt blosc data");
            if (std::size_t(got) != raw.size()) wrongSize(std::size_t(got));
            break;
        }
    }
    const std::size_t width = bytesPerSample(array.samples);
    if (array.big_endian && width > 1)
        for (std::size_t i = 0; i < raw.size(); i += width) std::reverse(raw.begin() + std::ptrdiff_t(i), raw.begin() + std::ptrdiff_t(i + width));
    return true;
}

std::string storeStem(const fs::path& store) {
    fs::path path = store;
    if (path.filename().empty()) path = path.parent_path();
    fs::path stem = path.filename();
    const std::string extension = toLower(stem.extension().string());
    if (extension == ".zarr" || extension == ".ome") stem = stem.stem();
    if (toLower(stem.extension().string()) == ".ome") stem = stem.stem();  // x.ome.zarr
    return stem.empty() ? "zarr" : stem.string();
}

// The space axes' spacing (µm) of one level, x, y, z; z is absent for a 2-D image.
FileSpacing spacingOf(const Multiscales& multiscales, const Multiscales::Level& level) {
    FileSpacing spacing;
    for (std::size_t i = 0; i < multiscales.axes.size(); ++i) {
        const int axis = multiscales.axes[i];
        if (axis < Z || !multiscales.um_per_unit[i]) continue;
        spacing.um[std::size_t(X - axis)] = level.scale[i] * *multiscales.um_per_unit[i];
    }
    return spacing;
}

std::vector<std::string> channelLabels(const json& attributes) {
    std::vector<std::string> labels;
    if (!attributes.contains("omero") || !attributes["omero"].is_object()) return labels;
    const json& omero = attributes["omero"];
    if (!omero.contains("channels") || !omero["channels"].is_array()) return labels;
    for (const json& channel : omero["channels"]) {
        if (!channel.is_object() || !channel.contains("label") || !channel["label"].is_string()) return {};
        labels.push_back(channel["label"].get<std::string>());
    }
    return labels;
}

// Where a level's voxel (0, 0, 0) lies, µm, x, y, z (0 along an axis the image lacks).
std::array<double, 3> translationOf(const Multiscales& multiscales, const Multiscales::Level& level) {
    std::array<double, 3> um{0, 0, 0};
    for (std::size_t i = 0; i < multiscales.axes.size(); ++i) {
        const int axis = multiscales.axes[i];
        if (axis < Z || !multiscales.um_per_unit[i]) continue;
        um[std::size_t(X - axis)] = level.translation[i] * *multiscales.um_per_unit[i];
    }
    return um;
}

// The chunks of an array's first time point, in key order, and where their rows go; with
// `channels`, only the chunks that hold a channel marked there.
class FirstTimePoint {
public:
    explicit FirstTimePoint(const ZarrArray& array, const std::vector<bool>* channels = nullptr)
        : array_(array), width_(bytesPerSample(array.samples)) {
        const Dims& shape = array.shape;
        const Dims& size = array.chunks;
        const auto wanted = [&](std::uint64_t chunk) {
            if (!channels) return true;
            for (std::uint64_t c = chunk * size[C]; c < std::min((chunk + 1) * size[C], shape[C]); ++c)
                if ((*channels)[c]) return true;
            return false;
        };
        for (std::uint64_t c = 0; c < chunkCount(shape[C], size[C]); ++c) {
            if (!wanted(c)) continue;
            for (std::uint64_t z = 0; z < chunkCount(shape[Z], size[Z]); ++z)
                for (std::uint64_t y = 0; y < chunkCount(shape[Y], size[Y]); ++y)
                    for (std::uint64_t x = 0; x < chunkCount(shape[X], size[X]); ++x) chunks_.push_back({{0, c, z, y, x}});
        }
        chunk_bytes_ = std::size_t(size[T] * size[C] * size[Z] * size[Y] * size[X]) * width_;
    }

    // A chunk's rows that lie inside the volume: (channel, z, y) and the run of x from x0.
    struct Row {
        std::size_t channel, z, y, x0, length, offset;  // offset: its first sample in the chunk
    };
    using Sink = std::function<void(const ChunkIndex& chunk, const std::string& key, const std::vector<unsigned char>& raw)>;

    void rowsOf(const ChunkIndex& chunk, const std::function<void(const Row&)>& visit) const {
        const Dims& shape = array_.shape;
        const Dims& size = array_.chunks;
        const std::uint64_t c0 = chunk.grid[C] * size[C], z0 = chunk.grid[Z] * size[Z];
        const std::uint64_t y0 = chunk.grid[Y] * size[Y], x0 = chunk.grid[X] * size[X];
        const std::uint64_t length = std::min(size[X], shape[X] - x0);
        for (std::uint64_t c = c0; c < std::min(c0 + size[C], shape[C]); ++c)
            for (std::uint64_t z = z0; z < std::min(z0 + size[Z], shape[Z]); ++z)
                for (std::uint64_t y = y0; y < std::min(y0 + size[Y], shape[Y]); ++y)
                    visit({c, z, y, x0, length, (((c - c0) * size[Z] + (z - z0)) * size[Y] + (y - y0)) * size[X]});
    }

    // Reads every chunk on the decoding threads (each with its own zstd context and buffers)
    // and hands it to `sink`; returns how many chunks had no file.
    std::size_t read(const std::string& path, const LoadProgress& progress, const Sink& sink) const {
        std::vector<std::size_t> order(chunks_.size());
        for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
        std::atomic<std::size_t> missing{0};
        decodePlanes(
            order,
            [&]() -> PlaneDecoder {
                auto zstd = std::shared_ptr<ZSTD_DCtx>(ZSTD_createDCtx(), ZSTD_freeDCtx);
                auto file_bytes = std::make_shared<std::vector<unsigned char>>();
                auto raw = std::make_shared<std::vector<unsigned char>>(chunk_bytes_);
                return [&, zstd, file_bytes, raw](std::size_t i) {
                    const std::string key = chunkKey(array_, chunks_[i]);
                    if (!readChunk(array_, key, zstd.get(), *file_bytes, *raw)) missing.fetch_add(1, std::memory_order_relaxed);
                    sink(chunks_[i], key, *raw);
                };
            },
            path, progress);
        return missing;
    }

    const std::vector<ChunkIndex>& chunks() const { return chunks_; }
    std::size_t index(const ChunkIndex& chunk) const { return std::size_t(&chunk - chunks_.data()); }
    std::size_t sampleBytes() const { return width_; }

private:
    const ZarrArray& array_;
    std::size_t width_;
    std::vector<ChunkIndex> chunks_;
    std::size_t chunk_bytes_ = 0;
};

// Stores the rows of a time point's chunks in the channels' sections (`section(channel, z)`),
// int16 and float32 samples mapped by `ranges`.
void storeRows(const FirstTimePoint& chunks, const ChunkIndex& chunk, const std::vector<unsigned char>& raw,
               FileSamples samples, const std::vector<ValueRange>& ranges, std::size_t nx,
               const std::function<std::uint16_t*(std::size_t channel, std::size_t z)>& section) {
    const std::size_t width = chunks.sampleBytes();
    chunks.rowsOf(chunk, [&](const FirstTimePoint::Row& row) {
        storeSamples(raw.data() + row.offset * width, row.length, samples, ranges[row.channel],
                     section(row.channel, row.z) + row.y * nx + row.x0);
    });
}

// Reads the store's levels again when the pyramid asks for one (StoredLevelReader).
class ZarrLevelReader final : public StoredLevelReader {
public:
    ZarrLevelReader(fs::path store, Multiscales multiscales, FileSamples samples, std::vector<ValueRange> ranges,
                    std::vector<Channel> channels)
        : store_(std::move(store)),
          multiscales_(std::move(multiscales)),
          samples_(samples),
          ranges_(std::move(ranges)),
          channels_(std::move(channels)) {}

    Volume read(std::size_t level) const override {
        const ZarrArray array = levelArray(level);
        Volume volume;
        volume.size = {int(array.shape[X]), int(array.shape[Y]), int(array.shape[Z])};
        const FileSpacing spacing = spacingOf(multiscales_, multiscales_.levels[level]);
        for (std::size_t a = 0; a < 3; ++a) volume.spacing_um[a] = spacing.um[a].value_or(1.0);
        volume.sample_type = storedType(samples_);
        volume.channels = channels_;
        for (Channel& channel : volume.channels) channel.voxels.assign(volume.voxelCount(), 0);
        readArrayInto(array, volume, std::vector<bool>(channels_.size(), true));
        return volume;
    }

    void readInto(std::size_t level, Volume& into, const std::vector<bool>& channels) const override {
        const ZarrArray array = levelArray(level);
        if (into.channels.size() != channels_.size() || into.size[0] < int(array.shape[X]) ||
            into.size[1] < int(array.shape[Y]) || into.size[2] < int(array.shape[Z]))
            bad(array.name, fmt::format("{}x{}x{} voxels of {} channels, more than the {}x{}x{} of {} it stands for (did the "
                                        "store change since it was loaded?)",
                                        array.shape[X], array.shape[Y], array.shape[Z], array.shape[C], into.size[0],
                                        into.size[1], into.size[2], into.channels.size()));
        readArrayInto(array, into, channels);
    }

private:
    // A level's array, checked against level 0's channels and samples.
    ZarrArray levelArray(std::size_t level) const {
        if (level >= multiscales_.levels.size())
            throw Error(fmt::format("{}: no level {} (the store has {})", store_.string(), level, multiscales_.levels.size()));
        ZarrArray array = readArray(store_, multiscales_, multiscales_.levels[level].path);
        const Dims& shape = array.shape;
        if (shape[C] != channels_.size())
            bad(array.name, fmt::format("{} channels, but level 0 has {}", shape[C], channels_.size()));
        if (storedType(array.samples) != storedType(samples_) || isMapped(array.samples) != isMapped(samples_))
            bad(array.name, fmt::format("{} samples, but level 0's are {}", fileSamplesName(array.samples),
                                        fileSamplesName(samples_)));
        if (shape[T] == 0 || shape[X] == 0 || shape[Y] == 0 || shape[Z] == 0) bad(array.name, "zero-sized level");
        return array;
    }

    // The first time point's chunks that hold a wanted channel, row by row into `into`.
    void readArrayInto(const ZarrArray& array, Volume& into, const std::vector<bool>& channels) const {
        const FirstTimePoint chunks(array, &channels);
        const std::size_t nx = std::size_t(into.size[0]), section = nx * std::size_t(into.size[1]);
        chunks.read(array.name, {}, [&](const ChunkIndex& chunk, const std::string&, const std::vector<unsigned char>& raw) {
            if (isMapped(array.samples))
                chunks.rowsOf(chunk, [&](const FirstTimePoint::Row& row) {
                    widenRangeChecked(array, raw.data() + row.offset * chunks.sampleBytes(), row);
                });
            chunks.rowsOf(chunk, [&](const FirstTimePoint::Row& row) {
                if (!channels[row.channel]) return;
                storeSamples(raw.data() + row.offset * chunks.sampleBytes(), row.length, array.samples, ranges_[row.channel],
                             into.channels[row.channel].voxels.data() + row.z * section + row.y * nx + row.x0);
            });
        });
    }

    // A float chunk's NaN or infinity is refused as in level 0 (the mapping has no place for
    // it); widenRange is the check, its range is not needed.
    static void widenRangeChecked(const ZarrArray& array, const unsigned char* start, const FirstTimePoint::Row& row) {
        ValueRange unused;
        widenRange(unused, start, row.length, row.length, array.samples, array.name, "");
    }

    fs::path store_;
    Multiscales multiscales_;
    FileSamples samples_;
    std::vector<ValueRange> ranges_;
    std::vector<Channel> channels_;  // names and mappings, no voxels
};

}  // namespace

bool isZarrStore(const std::string& folder) {
    std::error_code error;
    return fs::is_regular_file(fs::path(folder) / ".zattrs", error) ||
           fs::is_regular_file(fs::path(folder) / ".zgroup", error) ||
           fs::is_regular_file(fs::path(folder) / ".zarray", error);
}

void readZarrStore(const std::string& store_name, StackBuilder& builder) {
    const fs::path store(store_name);
    std::error_code error;
    if (!fs::is_regular_file(store / ".zattrs", error)) {
        // One level's array given instead of its image: say which folder to give.
        if (fs::is_regular_file(store / ".zarray", error))
            bad(store_name, "a zarr array without .zattrs; give the OME-Zarr image's folder (the one whose "
                            ".zattrs holds \"multiscales\"), not one of its levels");
        bad(store_name, "a zarr group without .zattrs: not an OME-Zarr image (tinviz reads NGFF 0.4 multiscale images)");
    }
    const json attributes = readJson(store / ".zattrs", store_name);
    const Multiscales multiscales = parseMultiscales(attributes, store_name);
    const ZarrArray array = readArray(store, multiscales, multiscales.levels[0].path);
    const Dims& shape = array.shape;
    if (shape[T] == 0) bad(array.name, "zero-sized volume (0 time points)");
    builder.admit(store_name, shape[X], shape[Y], shape[Z], shape[C], array.samples);
    if (shape[T] > 1) spdlog::info("{}: a time series of {} time points; loading the first", store_name, shape[T]);

    // The other levels are recorded, not loaded: their sizes and places, for the pyramid, which
    // reads those it takes through the level reader below.
    std::vector<StoredLevel> levels;
    for (std::size_t l = 0; l < multiscales.levels.size(); ++l) {
        const Multiscales::Level& level = multiscales.levels[l];
        const ZarrArray level_array = l == 0 ? array : readArray(store, multiscales, level.path);
        const FileSpacing spacing = spacingOf(multiscales, level);
        levels.push_back({level.path,
                          {level_array.shape[X], level_array.shape[Y], level_array.shape[Z]},
                          {spacing.um[0].value_or(0), spacing.um[1].value_or(0), spacing.um[2].value_or(0)},
                          translationOf(multiscales, level)});
    }

    const std::size_t channels = shape[C];
    const std::size_t channel0 = builder.addChannels(storeStem(store), channels);
    const std::vector<std::string> labels = channelLabels(attributes);
    if (labels.size() == channels)
        for (std::size_t c = 0; c < channels; ++c) builder.setName(channel0 + c, labels[c]);
    else if (!labels.empty())
        spdlog::warn("{}: omero.channels lists {} labels for {} channels; naming the channels by index", store_name,
                     labels.size(), channels);

    const FirstTimePoint chunks(array);
    const FileSamples samples = array.samples;
    const std::size_t width = chunks.sampleBytes();
    const std::size_t passes = isMapped(samples) ? 2 : 1;
    std::size_t missing = 0;  // chunks of the last pass without a file
    // Mapped samples (int16, float32) take each channel's whole range first, chunk by chunk,
    // as the TIFF readers take it page by page.
    std::vector<ValueRange> ranges(channels);
    if (isMapped(samples)) {
        std::vector<std::vector<ValueRange>> chunk_ranges(chunks.chunks().size(), std::vector<ValueRange>(channels));
        chunks.read(store_name, passProgress(builder.progress(), 0, passes),
                    [&](const ChunkIndex& chunk, const std::string& key, const std::vector<unsigned char>& raw) {
            const std::size_t i = chunks.index(chunk);
            chunks.rowsOf(chunk, [&](const FirstTimePoint::Row& row) {
                const unsigned char* start = raw.data() + row.offset * width;
                // widenRange names a bad sample by its place in the row it is given; a chunk's row
                // is part of the volume's, so the place in the volume is found here first.
                if (samples == FileSamples::Float32)
                    for (std::size_t x = 0; x < row.length; ++x) {
                        float value = 0;
                        std::memcpy(&value, start + x * sizeof value, sizeof value);
                        if (!std::isfinite(value))
                            bad(array.name,
                                fmt::format("{} sample in chunk {} at x={}, y={}, z={} of channel {}; tinviz maps "
                                            "float32 samples linearly from their range onto 16 bits, where NaN and "
                                            "infinity have no place (replace them with numbers first)",
                                            std::isnan(value) ? "a NaN" : "an infinite", key, row.x0 + x, row.y,
                                            row.z, row.channel));
                    }
                widenRange(chunk_ranges[i][row.channel], start, row.length, row.length, samples, array.name, "");
            });
        });
        for (const auto& chunk : chunk_ranges)
            for (std::size_t c = 0; c < channels; ++c) {
                ranges[c].min = std::min(ranges[c].min, chunk[c].min);
                ranges[c].max = std::max(ranges[c].max, chunk[c].max);
            }
        for (std::size_t c = 0; c < channels; ++c) builder.setSource(channel0 + c, sourceRangeOf(samples, ranges[c]));
    }
    const std::size_t nx = std::size_t(shape[X]);
    missing = chunks.read(store_name, passProgress(builder.progress(), passes - 1, passes),
                          [&](const ChunkIndex& chunk, const std::string&, const std::vector<unsigned char>& raw) {
        storeRows(chunks, chunk, raw, samples, ranges, nx,
                  [&](std::size_t c, std::size_t z) { return builder.section(channel0 + c, z); });
    });
    // Legal (an empty image), but more often chunk files under other names than the metadata's
    // dimension_separator gives them: say so rather than show a blank volume in silence.
    if (missing == chunks.chunks().size())
        spdlog::warn("{}: none of the {} chunk files of level \"{}\" exists (keys like {}); the volume is all "
                     "fill_value",
                     store_name, chunks.chunks().size(), multiscales.levels[0].path, chunkKey(array, chunks.chunks().front()));

    std::shared_ptr<const StoredLevelReader> reader;
    if (levels.size() > 1) {
        std::vector<Channel> described(channels);
        for (std::size_t c = 0; c < channels; ++c) {
            described[c].name = builder.channelName(channel0 + c);
            if (isMapped(samples)) described[c].source = sourceRangeOf(samples, ranges[c]);
        }
        reader = std::make_shared<ZarrLevelReader>(store, multiscales, samples, ranges, std::move(described));
    }
    builder.record(store_name, "ome-zarr", channels, spacingOf(multiscales, multiscales.levels[0]), std::move(levels),
                   std::move(reader));
}

}  // namespace tinviz::readers
