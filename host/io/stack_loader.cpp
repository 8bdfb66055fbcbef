#include "host/io/stack_loader.h"

#include <glob.h>
#include <tiffio.h>
#include <unistd.h>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <nlohmann/json.hpp>
#include <pugixml.hpp>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <string_view>

#include "host/error.h"
#include "host/io/png_io.h"
#include "host/io/tiff_messages.h"

namespace tinviz {
namespace {

namespace fs = std::filesystem;

constexpr std::uint64_t kMaxAxis = 65536;

std::string toLower(std::string_view text) {
    std::string lower(text);
    for (char& ch : lower) ch = char(std::tolower(static_cast<unsigned char>(ch)));
    return lower;
}

std::string_view trim(std::string_view text) {
    const auto first = text.find_first_not_of(" \t\r\n");
    if (first == std::string_view::npos) return {};
    const auto last = text.find_last_not_of(" \t\r\n");
    return text.substr(first, last - first + 1);
}

std::optional<double> parseDouble(std::string_view text) {
    text = trim(text);
    double value = 0;
    const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
    if (ec != std::errc() || end != text.data() + text.size()) return std::nullopt;
    return value;
}

std::optional<std::uint64_t> parseCount(std::string_view text) {
    text = trim(text);
    std::uint64_t value = 0;
    const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
    if (ec != std::errc() || end != text.data() + text.size()) return std::nullopt;
    return value;
}

// Micrometres per unit of length, for the unit names ImageJ and OME write; nothing for
// "pixel" and for anything that is not a length.
std::optional<double> micronsPerUnit(std::string_view unit) {
    const std::string u = toLower(trim(unit));
    if (u == "micron" || u == "microns" || u == "um" || u == "\xC2\xB5m" || u == "\xB5m" ||
        u == "\xCE\xBCm" || u == "\\u00b5m" || u == "micrometer" || u == "micrometre" ||
        u == "micrometers" || u == "micrometres")
        return 1.0;
    if (u == "nm" || u == "nanometer" || u == "nanometre" || u == "nanometers") return 1e-3;
    if (u == "pm") return 1e-6;
    if (u == "\xC3\x85" || u == "\xE2\x84\xAB" || u == "\xC5" || u == "angstrom") return 1e-4;
    if (u == "mm" || u == "millimeter" || u == "millimetre") return 1e3;
    if (u == "cm" || u == "centimeter" || u == "centimetre") return 1e4;
    if (u == "m" || u == "meter" || u == "metre") return 1e6;
    if (u == "in" || u == "inch" || u == "inches") return 25400.0;
    return std::nullopt;
}

bool usable(double spacing) { return std::isfinite(spacing) && spacing > 0; }

// Spacing (µm) one input records; any axis may be missing.
struct FileSpacing {
    std::array<std::optional<double>, 3> um;
    bool complete() const { return um[0] && um[1] && um[2]; }
};

// ---------------------------------------------------------------------------------------
// libtiff plumbing. Every file gets its own handlers, so the text of libtiff's last error
// can go into the message we throw and libtiff never prints to stderr on its own.

class TiffFile {
public:
    explicit TiffFile(const std::string& path)
        : messages_(std::make_unique<tiff::Messages>(tiff::Messages{path, {}})) {
        tif_ = TIFFOpenExt(path.c_str(), "r", tiff::openOptions(messages_.get()).get());
        if (!tif_) throw Error(fmt::format("{}: not a readable TIFF file{}", path, detail()));
    }
    ~TiffFile() { TIFFClose(tif_); }
    TiffFile(const TiffFile&) = delete;
    TiffFile& operator=(const TiffFile&) = delete;

    TIFF* get() const { return tif_; }
    const std::string& path() const { return messages_->path; }
    std::string detail() const {
        return messages_->last_error.empty() ? std::string()
                                             : " (libtiff: " + messages_->last_error + ")";
    }
    [[noreturn]] void corrupt(std::string_view what) const {
        throw Error(fmt::format("{}: truncated or corrupt TIFF: {}{}", path(), what, detail()));
    }

private:
    std::unique_ptr<tiff::Messages> messages_;  // libtiff holds its address
    TIFF* tif_ = nullptr;
};

// What one TIFF page (IFD) holds, as far as choosing and checking pages needs.
struct PageFormat {
    std::uint32_t width = 0, height = 0;
    std::uint16_t bits = 1, samples = 1, sample_format = SAMPLEFORMAT_UINT;
    std::uint16_t photometric = PHOTOMETRIC_MINISBLACK;
    bool reduced = false;  // a thumbnail or pyramid level rather than a section
    // Why the page's image data cannot be what its header declares (empty: it can be), found
    // from the strip or tile table alone, so that a bad file is refused before any voxel
    // is allocated (pageDataProblem).
    std::string data_problem;
};

// The most a codec can expand its bytes: PackBits 128 bytes from 2, Deflate ~1032:1, LZW's
// 12-bit codes at most 4096 bytes each; the rest (JPEG, ZSTD, LZMA, …) bounded generously.
// A header declaring more pixels than its compressed bytes can hold is corrupt.
std::uint64_t maxExpansion(std::uint16_t compression) {
    switch (compression) {
        case COMPRESSION_NONE: return 1;
        case COMPRESSION_PACKBITS: return 64;
        case COMPRESSION_ADOBE_DEFLATE:
        case COMPRESSION_DEFLATE: return 1100;
        case COMPRESSION_LZW: return 4096;
        default: return std::uint64_t(1) << 16;
    }
}

// Checks the strip (or tile) table of the current page against the file: every strile has a
// non-zero offset and its bytes lie inside the file, and the data could expand to the page at
// all (uncompressed: 1:1). (libtiff itself repairs a single uncompressed strip whose byte
// count is too small, from the file's size.)
std::string pageDataProblem(TIFF* tif, const PageFormat& page, std::uint64_t file_size) {
    const std::uint64_t bytes_per_sample = std::max<std::uint64_t>(page.bits / 8u, 1);
    const std::uint64_t page_bytes = std::uint64_t(page.width) * page.height * bytes_per_sample;
    std::uint16_t compression = COMPRESSION_NONE;
    TIFFGetFieldDefaulted(tif, TIFFTAG_COMPRESSION, &compression);
    const bool tiled = TIFFIsTiled(tif) != 0;
    const char* strile = tiled ? "tile" : "strip";
    const std::uint32_t count = tiled ? TIFFNumberOfTiles(tif) : TIFFNumberOfStrips(tif);
    if (count == 0) return fmt::format("no {}s: the page has no image data", strile);
    std::uint64_t data_bytes = 0;
    for (std::uint32_t i = 0; i < count; ++i) {
        const std::uint64_t offset = TIFFGetStrileOffset(tif, i), bytes = TIFFGetStrileByteCount(tif, i);
        if (offset == 0) return fmt::format("{} {} has offset 0 (no image data; the file's header is not a picture)", strile, i);
        if (bytes == 0) return fmt::format("{} {} has no bytes", strile, i);
        if (offset > file_size || bytes > file_size - offset)
            return fmt::format("{} {} ({} bytes at offset {}) lies beyond the end of the {}-byte file", strile, i,
                               bytes, offset, file_size);
        data_bytes += bytes;
    }
    const std::uint64_t expansion = maxExpansion(compression);
    if (data_bytes < page_bytes / expansion)
        return fmt::format("{}x{} {}-bit samples ({} bytes) cannot come from its {} bytes of image data "
                           "(compression {} expands at most {}:1)",
                           page.width, page.height, page.bits, page_bytes, data_bytes, compression, expansion);
    return {};
}

std::uint32_t pageWidth(TIFF* tif) {
    std::uint32_t width = 0;
    TIFFGetField(tif, TIFFTAG_IMAGEWIDTH, &width);
    return width;
}

std::uint32_t pageHeight(TIFF* tif) {
    std::uint32_t height = 0;
    TIFFGetField(tif, TIFFTAG_IMAGELENGTH, &height);
    return height;
}

PageFormat readPageFormat(TIFF* tif, std::uint64_t file_size) {
    PageFormat page;
    TIFFGetField(tif, TIFFTAG_IMAGEWIDTH, &page.width);
    TIFFGetField(tif, TIFFTAG_IMAGELENGTH, &page.height);
    TIFFGetFieldDefaulted(tif, TIFFTAG_BITSPERSAMPLE, &page.bits);
    TIFFGetFieldDefaulted(tif, TIFFTAG_SAMPLESPERPIXEL, &page.samples);
    TIFFGetFieldDefaulted(tif, TIFFTAG_SAMPLEFORMAT, &page.sample_format);
    TIFFGetField(tif, TIFFTAG_PHOTOMETRIC, &page.photometric);
    std::uint32_t subfile_type = 0;
    TIFFGetField(tif, TIFFTAG_SUBFILETYPE, &subfile_type);
    page.reduced = (subfile_type & FILETYPE_REDUCEDIMAGE) != 0;
    page.data_problem = pageDataProblem(tif, page, file_size);
    return page;
}

std::optional<SampleType> sampleTypeOf(const PageFormat& page) {
    if (page.sample_format != SAMPLEFORMAT_UINT) return std::nullopt;
    if (page.bits == 8) return SampleType::UInt8;
    if (page.bits == 16) return SampleType::UInt16;
    return std::nullopt;
}

std::string describeSamples(std::uint16_t bits, std::uint16_t sample_format) {
    switch (sample_format) {
        case SAMPLEFORMAT_UINT: return fmt::format("{}-bit unsigned integer", bits);
        case SAMPLEFORMAT_INT: return fmt::format("{}-bit signed integer", bits);
        case SAMPLEFORMAT_IEEEFP: return fmt::format("{}-bit floating point", bits);
        case SAMPLEFORMAT_COMPLEXINT:
        case SAMPLEFORMAT_COMPLEXIEEEFP: return fmt::format("{}-bit complex", bits);
        default: return fmt::format("{}-bit untyped", bits);
    }
}

// `page_number` is 1-based, as Fiji counts slices.
void checkPageFormat(const std::string& path, const PageFormat& page, std::size_t page_number) {
    if (page.width == 0 || page.height == 0)
        throw Error(fmt::format("{}: zero-sized page {} ({}x{})", path, page_number, page.width,
                                page.height));
    if (page.samples != 1)
        throw Error(fmt::format(
            "{}: unsupported: page {} has {} samples per pixel (RGB or interleaved channels); "
            "tinviz reads one greyscale or palette sample per pixel, so split the channels "
            "first (Fiji: Image > Color > Split Channels)",
            path, page_number, page.samples));
    if (!sampleTypeOf(page))
        throw Error(fmt::format(
            "{}: unsupported sample type {} on page {}; tinviz reads 8- and 16-bit unsigned "
            "integer samples",
            path, describeSamples(page.bits, page.sample_format), page_number));
    if (page.photometric != PHOTOMETRIC_MINISBLACK && page.photometric != PHOTOMETRIC_MINISWHITE &&
        page.photometric != PHOTOMETRIC_PALETTE)
        throw Error(fmt::format("{}: unsupported photometric interpretation {} on page {}", path,
                                page.photometric, page_number));
}

struct PageScan {
    std::vector<PageFormat> pages;
    std::string broken;  // why the chain of IFDs ended early, if it did
};

// libtiff takes a missing link to the next IFD for "no next IFD", so a file cut just after
// a directory would pass for a shorter stack: check that the current directory is whole.
bool directoryIsWhole(const TiffFile& file) {
    TIFF* tif = file.get();
    const bool big_tiff = TIFFIsBigTIFF(tif) != 0;
    const std::uint64_t offset = TIFFCurrentDirOffset(tif);
    std::ifstream stream(file.path(), std::ios::binary);
    unsigned char raw[8] = {};
    const std::size_t count_bytes = big_tiff ? 8 : 2;
    if (!stream.seekg(std::streamoff(offset)) ||
        !stream.read(reinterpret_cast<char*>(raw), std::streamsize(count_bytes)))
        return false;
    std::uint64_t entries = 0;
    for (std::size_t i = 0; i < count_bytes; ++i)
        entries = entries << 8 | raw[TIFFIsBigEndian(tif) ? i : count_bytes - 1 - i];
    const std::uint64_t end = big_tiff ? offset + 8 + 20 * entries + 8 : offset + 2 + 12 * entries + 4;
    std::error_code error;
    return fs::file_size(file.path(), error) >= end && !error;
}

// Reads every IFD (not the pixels) so that page counts can be checked before allocating.
PageScan scanPages(const TiffFile& file) {
    TIFF* tif = file.get();
    PageScan scan;
    std::error_code error;
    const std::uint64_t file_size = fs::file_size(file.path(), error);
    if (error) file.corrupt("cannot tell the file's size: " + error.message());
    scan.pages.push_back(readPageFormat(tif, file_size));
    while (!TIFFLastDirectory(tif)) {
        if (!TIFFReadDirectory(tif)) {
            scan.broken = fmt::format("cannot read the directory of page {}", scan.pages.size() + 1);
            return scan;
        }
        scan.pages.push_back(readPageFormat(tif, file_size));
    }
    if (!directoryIsWhole(file))
        scan.broken = fmt::format("the directory of page {} is cut short", scan.pages.size());
    return scan;
}

std::optional<double> pixelSizeFromResolution(TIFF* tif, ttag_t tag, double microns_per_unit) {
    float resolution = 0;
    if (!TIFFGetField(tif, tag, &resolution) || !usable(resolution)) return std::nullopt;
    const double size = microns_per_unit / double(resolution);
    return usable(size) ? std::optional<double>(size) : std::nullopt;
}

// Microns per ResolutionUnit (TIFF's default unit is the inch); nothing for "no unit".
std::optional<double> micronsPerResolutionUnit(TIFF* tif) {
    std::uint16_t unit = RESUNIT_INCH;
    TIFFGetFieldDefaulted(tif, TIFFTAG_RESOLUTIONUNIT, &unit);
    if (unit == RESUNIT_INCH) return 25400.0;
    if (unit == RESUNIT_CENTIMETER) return 10000.0;
    return std::nullopt;
}

void setXYFromResolution(TIFF* tif, std::optional<double> microns_per_unit, FileSpacing& spacing) {
    if (!microns_per_unit) return;
    spacing.um[0] = pixelSizeFromResolution(tif, TIFFTAG_XRESOLUTION, *microns_per_unit);
    spacing.um[1] = pixelSizeFromResolution(tif, TIFFTAG_YRESOLUTION, *microns_per_unit);
    if (!spacing.um[1]) spacing.um[1] = spacing.um[0];
}

void copySamples(const unsigned char* source, std::uint16_t* destination, std::size_t count,
                 int bits) {
    if (bits == 8)
        std::copy(source, source + count, destination);
    else
        std::memcpy(destination, source, count * sizeof(std::uint16_t));
}

// Decodes the current page into `destination` (width × height samples); libtiff undoes
// compression, predictors and byte order.
void readPage(const TiffFile& file, const PageFormat& page, std::size_t page_number,
              std::uint16_t* destination) {
    TIFF* tif = file.get();
    const std::size_t bytes_per_sample = page.bits / 8u;
    const std::size_t width = page.width, height = page.height;
    if (TIFFIsTiled(tif)) {
        std::uint32_t tile_width = 0, tile_height = 0;
        TIFFGetField(tif, TIFFTAG_TILEWIDTH, &tile_width);
        TIFFGetField(tif, TIFFTAG_TILELENGTH, &tile_height);
        const std::uint64_t tile_bytes = TIFFTileSize64(tif);
        // A tile far larger than the page is a corrupt header, not a reason to allocate.
        if (tile_width == 0 || tile_height == 0 || tile_bytes == 0 ||
            tile_bytes > 4 * width * height * bytes_per_sample + (std::uint64_t(1) << 24))
            file.corrupt(fmt::format("page {} has impossible tiles of {}x{}", page_number,
                                     tile_width, tile_height));
        std::vector<unsigned char> buffer(tile_bytes);
        for (std::size_t y0 = 0; y0 < height; y0 += tile_height) {
            for (std::size_t x0 = 0; x0 < width; x0 += tile_width) {
                const auto tile = TIFFComputeTile(tif, std::uint32_t(x0), std::uint32_t(y0), 0, 0);
                if (TIFFReadEncodedTile(tif, tile, buffer.data(), tmsize_t(tile_bytes)) < 0)
                    file.corrupt(fmt::format("cannot read tile {} of page {}", tile, page_number));
                const std::size_t columns = std::min<std::size_t>(tile_width, width - x0);
                const std::size_t rows = std::min<std::size_t>(tile_height, height - y0);
                for (std::size_t row = 0; row < rows; ++row)
                    copySamples(buffer.data() + row * tile_width * bytes_per_sample,
                                destination + (y0 + row) * width + x0, columns, page.bits);
            }
        }
        return;
    }
    std::uint32_t rows_per_strip = 0;
    TIFFGetFieldDefaulted(tif, TIFFTAG_ROWSPERSTRIP, &rows_per_strip);
    const std::size_t strip_rows = std::clamp<std::size_t>(rows_per_strip, 1, height);
    std::vector<unsigned char> buffer(strip_rows * width * bytes_per_sample);
    for (std::size_t y0 = 0, strip = 0; y0 < height; y0 += strip_rows, ++strip) {
        const std::size_t rows = std::min(strip_rows, height - y0);
        const auto expected = tmsize_t(rows * width * bytes_per_sample);
        if (TIFFReadEncodedStrip(tif, std::uint32_t(strip), buffer.data(), expected) != expected)
            file.corrupt(fmt::format("cannot read strip {} of page {}", strip, page_number));
        copySamples(buffer.data(), destination + y0 * width, rows * width, page.bits);
    }
}

// ---------------------------------------------------------------------------------------
// Which page holds which (channel, section).

// Pages of the planes of time point 0, indexed z·C + c, for a page order given as the
// letters c, z, t from fastest to slowest varying.
std::vector<std::uint64_t> planePages(std::string_view order, std::uint64_t channels,
                                      std::uint64_t sections, std::uint64_t frames) {
    std::map<char, std::uint64_t> stride;
    std::uint64_t running = 1;
    for (char axis : order) {
        stride[axis] = running;
        running *= axis == 'c' ? channels : axis == 'z' ? sections : frames;
    }
    std::vector<std::uint64_t> pages;
    pages.reserve(channels * sections);
    for (std::uint64_t z = 0; z < sections; ++z)
        for (std::uint64_t c = 0; c < channels; ++c)
            pages.push_back(c * stride['c'] + z * stride['z']);
    return pages;
}

// ---------------------------------------------------------------------------------------
// tifffile's "shaped" files: `tifffile.imwrite(path, array)` (what napari and scikit-image
// users save) stores the array's shape as JSON in the first page's ImageDescription, e.g.
// {"shape": [2, 12, 48, 64]} or, with metadata={'axes': ...}, {"axes": "CZYX", "shape": [...]}.
// The pages are the array's leading dimensions flattened in C order (the last varies fastest).

struct TifffileShape {
    std::uint64_t channels = 1, sections = 1, frames = 1;
    std::string order;    // for planePages: the leading axes, fastest first ("zc" for CZYX)
    std::string reading;  // how the axes were read, for the log: "C=2, Z=12 (axes CZYX)"
};

std::optional<TifffileShape> parseTifffileShape(const std::string& path, const std::string& description,
                                                std::uint32_t width, std::uint32_t height) {
    if (description.empty() || description.front() != '{') return std::nullopt;
    const nlohmann::json doc = nlohmann::json::parse(description, nullptr, /*allow_exceptions=*/false);
    if (!doc.is_object() || !doc.contains("shape")) return std::nullopt;
    const nlohmann::json& shape_json = doc["shape"];
    std::vector<std::uint64_t> shape;
    if (shape_json.is_array())
        for (const auto& n : shape_json)
            if (n.is_number_unsigned() && n.get<std::uint64_t>() <= kMaxAxis) shape.push_back(n.get<std::uint64_t>());
    if (shape.size() != shape_json.size() || shape.size() < 2 || shape.size() > 6)
        throw Error(fmt::format("{}: tifffile shape {}: expected 2 to 6 whole numbers up to {}", path,
                                shape_json.dump(), kMaxAxis));
    const std::size_t leading = shape.size() - 2;
    if (shape[leading] != height || shape[leading + 1] != width)
        throw Error(fmt::format("{}: tifffile shape {} ends in {}x{} (Y, X) but page 1 is {}x{}", path,
                                shape_json.dump(), shape[leading], shape[leading + 1], height, width));
    // The axes: stored, or by convention (ZYX, CZYX, TCZYX: the channel-first order napari
    // and scikit-image use).
    std::string axes;
    bool stored = false;
    if (doc.contains("axes") && doc["axes"].is_string()) {
        axes = doc["axes"].get<std::string>();
        stored = true;
        if (axes.size() != shape.size())
            throw Error(fmt::format("{}: tifffile axes \"{}\" do not match its shape {}", path, axes, shape_json.dump()));
        if (toLower(axes.substr(leading)) != "yx")
            throw Error(fmt::format("{}: tifffile axes \"{}\": tinviz reads stacks whose last two axes are Y and X",
                                    path, axes));
    } else {
        static const char* const conventions[] = {"", "Z", "CZ", "TCZ"};
        if (leading > 3)
            throw Error(fmt::format("{}: tifffile shape {} has {} axes before Y and X and no \"axes\" to say what "
                                    "they are; save with metadata={{'axes': ...}}",
                                    path, shape_json.dump(), leading));
        axes = std::string(conventions[leading]) + "YX";
    }
    TifffileShape result;
    std::vector<std::string> parts;
    for (std::size_t i = leading; i-- > 0;) {
        const char axis = char(std::toupper(static_cast<unsigned char>(axes[i])));
        std::uint64_t* count = axis == 'C' ? &result.channels : axis == 'Z' ? &result.sections
                             : axis == 'T' ? &result.frames : nullptr;
        if (!count) {
            if (shape[i] == 1) continue;  // a length-1 axis of any kind holds nothing to place
            throw Error(fmt::format("{}: tifffile axes \"{}\": axis {} (length {}) is none of T, C, Z", path, axes,
                                    axes[i], shape[i]));
        }
        if (result.order.find(char(std::tolower(axis))) != std::string::npos)
            throw Error(fmt::format("{}: tifffile axes \"{}\" name {} twice", path, axes, axis));
        *count = shape[i];
        result.order.push_back(char(std::tolower(axis)));
    }
    for (std::size_t i = 0; i < leading; ++i) parts.push_back(fmt::format("{}={}", axes[i], shape[i]));
    result.reading = fmt::format("{} (axes {}{})", fmt::join(parts, ", "), axes,
                                 stored ? "" : ", not stored: the channel-first convention assumed");
    return result;
}

struct ImageJShape {
    std::uint64_t images = 1, channels = 1, sections = 1, frames = 1;
    std::string order = "czt";
    FileSpacing spacing;
};

std::map<std::string, std::string, std::less<>> parseKeyValues(std::string_view text) {
    std::map<std::string, std::string, std::less<>> values;
    while (!text.empty()) {
        const auto end = std::min(text.find('\n'), text.size());
        const std::string_view line = text.substr(0, end);
        text.remove_prefix(std::min(end + 1, text.size()));
        const auto equals = line.find('=');
        if (equals != std::string_view::npos)
            values.emplace(trim(line.substr(0, equals)), trim(line.substr(equals + 1)));
    }
    return values;
}

// ImageJ names page orders like "xyczt(default)" or "xyzct": the letters after x and y run
// from fastest to slowest.
std::optional<std::string> parseImageJOrder(std::string_view text) {
    std::string order;
    for (char ch : toLower(text.substr(0, text.find('(')))) {
        if (ch == 'c' || ch == 'z' || ch == 't') order += ch;
        else if (ch != 'x' && ch != 'y' && ch != ' ') return std::nullopt;
    }
    std::string sorted = order;
    std::sort(sorted.begin(), sorted.end());
    if (sorted != "ctz") return std::nullopt;
    return order;
}

ImageJShape parseImageJ(const std::string& path, const std::string& description, TIFF* tif) {
    const auto values = parseKeyValues(description);
    ImageJShape shape;
    const auto count = [&](std::string_view key) -> std::optional<std::uint64_t> {
        const auto it = values.find(key);
        if (it == values.end()) return std::nullopt;
        const auto value = parseCount(it->second);
        if (!value)
            throw Error(fmt::format("{}: bad ImageJ metadata {}={}", path, key, it->second));
        if (*value == 0)
            throw Error(fmt::format("{}: zero-sized: the ImageJ metadata says {}=0", path, key));
        return value;
    };
    const auto images = count("images");
    shape.images = images.value_or(1);
    shape.channels = count("channels").value_or(1);
    const auto slices = count("slices");
    const auto frames = count("frames");
    shape.frames = frames.value_or(1);
    // Old ImageJ stacks give only images=: then every page of a channel is a section.
    shape.sections = slices ? *slices : frames ? 1 : std::max<std::uint64_t>(1, shape.images / shape.channels);
    if (const auto it = values.find("order"); it != values.end()) {
        const auto order = parseImageJOrder(it->second);
        if (!order)
            throw Error(fmt::format("{}: bad ImageJ metadata order={}", path, it->second));
        shape.order = *order;
    }
    const std::uint64_t planes = shape.channels * shape.sections * shape.frames;
    if (shape.channels > kMaxAxis || shape.sections > kMaxAxis || shape.frames > kMaxAxis ||
        planes != shape.images)
        throw Error(fmt::format(
            "{}: inconsistent ImageJ metadata: channels={} x slices={} x frames={} does not "
            "match images={}",
            path, shape.channels, shape.sections, shape.frames, shape.images));

    // ImageJ keeps the calibration unit in the description and 1/pixel size in XResolution.
    std::optional<double> microns_per_unit;
    if (const auto it = values.find("unit"); it != values.end())
        microns_per_unit = micronsPerUnit(it->second);
    else
        microns_per_unit = micronsPerResolutionUnit(tif);
    setXYFromResolution(tif, microns_per_unit, shape.spacing);
    if (const auto it = values.find("spacing"); it != values.end() && microns_per_unit) {
        const auto spacing = parseDouble(it->second);
        if (spacing && usable(std::abs(*spacing) * *microns_per_unit))
            shape.spacing.um[2] = std::abs(*spacing) * *microns_per_unit;
    }
    return shape;
}

// ImageJ writes the pixels of all pages back to back and reads them that way. Files past
// 4 GiB (and tifffile's large ImageJ files) carry only the first IFD, so the rest of the
// pages can be found only like this. Returns the offset of page 0's pixels when the file
// is laid out so and long enough for `pages` pages.
std::optional<std::uint64_t> contiguousPixelOffset(const TiffFile& file, const PageFormat& first,
                                                   std::uint64_t pages) {
    TIFF* tif = file.get();
    if (!TIFFSetDirectory(tif, 0) || TIFFIsTiled(tif)) return std::nullopt;
    std::uint16_t compression = COMPRESSION_NONE;
    TIFFGetFieldDefaulted(tif, TIFFTAG_COMPRESSION, &compression);
    if (compression != COMPRESSION_NONE) return std::nullopt;
    const std::uint64_t page_bytes = std::uint64_t(first.width) * first.height * (first.bits / 8u);
    const std::uint64_t offset = TIFFGetStrileOffset(tif, 0);
    std::uint64_t next = offset;
    for (std::uint32_t strip = 0; strip < TIFFNumberOfStrips(tif); ++strip) {
        if (TIFFGetStrileOffset(tif, strip) != next) return std::nullopt;
        next += TIFFGetStrileByteCount(tif, strip);
    }
    std::error_code error;
    const std::uint64_t file_size = fs::file_size(file.path(), error);
    if (error || next != offset + page_bytes || file_size < offset + pages * page_bytes)
        return std::nullopt;
    return offset;
}

// ---------------------------------------------------------------------------------------
// OME-TIFF.

std::string_view localName(const char* name) {
    const std::string_view full(name);
    const auto colon = full.find(':');
    return colon == std::string_view::npos ? full : full.substr(colon + 1);
}

pugi::xml_node childByLocalName(pugi::xml_node parent, std::string_view name) {
    for (pugi::xml_node child : parent.children())
        if (child.type() == pugi::node_element && localName(child.name()) == name) return child;
    return {};
}

// Whether the first element of an XML description (past declaration and comments) is OME.
bool looksLikeOme(std::string_view description) {
    for (auto open = description.find('<'); open != std::string_view::npos;
         open = description.find('<', open + 1)) {
        if (open + 1 < description.size() &&
            (description[open + 1] == '?' || description[open + 1] == '!'))
            continue;
        const auto end = description.find_first_of(" \t\r\n/>", open + 1);
        const std::string name(description.substr(open + 1, end - open - 1));
        return localName(name.c_str()) == "OME";
    }
    return false;
}

struct OmeBlock {  // one TiffData element: `count` planes from `first_plane` in IFDs from `ifd`
    std::uint64_t first_plane = 0, count = 0, ifd = 0;
};

struct OmePixels {
    std::uint64_t size_x = 0, size_y = 0, size_z = 0, size_c = 0, time_points = 0;
    std::string order;  // the letters after XY, lower case, fastest first: "zct", "czt", ...
    std::vector<OmeBlock> blocks;
    FileSpacing spacing;

    std::uint64_t planeIndex(std::uint64_t c, std::uint64_t z, std::uint64_t t) const {
        std::uint64_t index = 0, stride = 1;
        for (char axis : order) {
            const auto [coordinate, size] = axis == 'c' ? std::pair{c, size_c}
                                            : axis == 'z' ? std::pair{z, size_z}
                                                          : std::pair{t, time_points};
            index += coordinate * stride;
            stride *= size;
        }
        return index;
    }
};

OmePixels parseOme(const std::string& path, const std::string& xml) {
    pugi::xml_document document;
    const pugi::xml_parse_result parsed = document.load_buffer(xml.data(), xml.size());
    if (!parsed)
        throw Error(fmt::format("{}: malformed OME-XML: {} at offset {}", path,
                                parsed.description(), parsed.offset));
    const pugi::xml_node ome = document.document_element();
    const pugi::xml_node image = childByLocalName(ome, "Image");
    const pugi::xml_node pixels = childByLocalName(image, "Pixels");
    if (!pixels)
        throw Error(fmt::format(
            "{}: unsupported OME-TIFF: the OME-XML has no Image/Pixels (a file of a multi-file "
            "set with its metadata elsewhere?)",
            path));
    std::size_t image_count = 0;
    for (pugi::xml_node child : ome.children())
        if (child.type() == pugi::node_element && localName(child.name()) == "Image") ++image_count;
    if (image_count > 1)
        spdlog::warn("{}: the OME-TIFF holds {} images (series); loading the first", path,
                     image_count);

    OmePixels result;
    const auto size = [&](const char* name) {
        const auto value = parseCount(pixels.attribute(name).value());
        if (!value)
            throw Error(fmt::format("{}: bad OME-XML: Pixels {}=\"{}\"", path, name,
                                    pixels.attribute(name).value()));
        if (*value == 0)
            throw Error(fmt::format("{}: zero-sized: the OME-XML says {}=0", path, name));
        if (*value > kMaxAxis)
            throw Error(fmt::format("{}: absurd dimensions: the OME-XML says {}={}", path, name,
                                    *value));
        return *value;
    };
    result.size_x = size("SizeX");
    result.size_y = size("SizeY");
    result.size_z = size("SizeZ");
    result.size_c = size("SizeC");
    result.time_points = size("SizeT");

    const std::string order = pixels.attribute("DimensionOrder").value();
    std::string letters = order.size() == 5 && order.compare(0, 2, "XY") == 0 ? order.substr(2) : "";
    std::string sorted = letters;
    std::sort(sorted.begin(), sorted.end());
    if (sorted != "CTZ")
        throw Error(fmt::format("{}: bad OME-XML: DimensionOrder=\"{}\"", path, order));
    result.order = toLower(letters);

    const std::string type = pixels.attribute("Type").value();
    if (!type.empty() && type != "uint8" && type != "uint16")
        throw Error(fmt::format("{}: unsupported sample type {} (OME Pixels Type); tinviz reads "
                                "8- and 16-bit unsigned integer samples",
                                path, type));

    // OME's default length unit is the micrometre.
    const std::array<const char*, 3> axes{"X", "Y", "Z"};
    for (std::size_t axis = 0; axis < 3; ++axis) {
        const std::string name = std::string("PhysicalSize") + axes[axis];
        const auto value = parseDouble(pixels.attribute(name.c_str()).value());
        if (!value) continue;
        const pugi::xml_attribute unit_attribute = pixels.attribute((name + "Unit").c_str());
        const auto microns = unit_attribute ? micronsPerUnit(unit_attribute.value()) : 1.0;
        if (!microns) {
            spdlog::warn("{}: ignoring {} in unit \"{}\"", path, name, unit_attribute.value());
            continue;
        }
        if (usable(*value * *microns)) result.spacing.um[axis] = *value * *microns;
    }

    const std::string own_name = fs::path(path).filename().string();
    for (pugi::xml_node data : pixels.children()) {
        if (data.type() != pugi::node_element || localName(data.name()) != "TiffData") continue;
        const pugi::xml_node uuid = childByLocalName(data, "UUID");
        if (uuid && uuid.attribute("FileName") &&
            fs::path(uuid.attribute("FileName").value()).filename().string() != own_name)
            throw Error(fmt::format(
                "{}: unsupported OME-TIFF: planes are stored in another file ({}); tinviz reads "
                "single-file OME-TIFFs",
                path, uuid.attribute("FileName").value()));
        const auto number = [&](const char* name) {
            return parseCount(data.attribute(name).value()).value_or(0);
        };
        OmeBlock block;
        block.ifd = number("IFD");
        // Every number from the file is checked before it is used in index arithmetic.
        const std::uint64_t first_c = number("FirstC"), first_z = number("FirstZ"), first_t = number("FirstT");
        if (first_c >= result.size_c || first_z >= result.size_z || first_t >= result.time_points)
            throw Error(fmt::format("{}: bad OME-XML: TiffData FirstC/FirstZ/FirstT = {}/{}/{} lies outside "
                                    "SizeC/SizeZ/SizeT = {}/{}/{}",
                                    path, first_c, first_z, first_t, result.size_c, result.size_z,
                                    result.time_points));
        block.first_plane = result.planeIndex(first_c, first_z, first_t);
        // PlaneCount defaults to 1 where an IFD is named; else OME says "every IFD of the
        // file", taken here as every plane so that a short file shows up as truncated.
        if (data.attribute("PlaneCount"))
            block.count = number("PlaneCount");
        else
            block.count = data.attribute("IFD") ? 1 : result.size_c * result.size_z * result.time_points;
        result.blocks.push_back(block);
    }
    return result;
}

// Pages (IFDs) of the planes of time point 0, indexed z·C + c.
std::vector<std::uint64_t> omePlanePages(const TiffFile& file, const OmePixels& pixels,
                                         std::size_t page_count) {
    const std::uint64_t channels = pixels.size_c, sections = pixels.size_z;
    if (pixels.blocks.empty()) {
        const std::uint64_t promised = channels * sections * pixels.time_points;
        if (page_count < promised)
            file.corrupt(fmt::format("the OME-XML promises {} pages but the file holds {}",
                                     promised, page_count));
        std::vector<std::uint64_t> pages;
        for (std::uint64_t z = 0; z < sections; ++z)
            for (std::uint64_t c = 0; c < channels; ++c)
                pages.push_back(pixels.planeIndex(c, z, 0));
        return pages;
    }
    // Planes sorted by index, so that each TiffData block finds its planes by bisection.
    std::vector<std::pair<std::uint64_t, std::size_t>> wanted;
    for (std::uint64_t z = 0; z < sections; ++z)
        for (std::uint64_t c = 0; c < channels; ++c)
            wanted.emplace_back(pixels.planeIndex(c, z, 0), std::size_t(z * channels + c));
    std::sort(wanted.begin(), wanted.end());
    constexpr auto kUnset = std::numeric_limits<std::uint64_t>::max();
    std::vector<std::uint64_t> pages(wanted.size(), kUnset);
    for (const OmeBlock& block : pixels.blocks) {
        // Compared without adding: IFD + PlaneCount from a file can wrap past 2^64.
        if (block.ifd > page_count || block.count > page_count - block.ifd)
            file.corrupt(fmt::format("the OME-XML promises pages from IFD {} for {} planes but the file holds {}",
                                     block.ifd, block.count, page_count));
        auto it = std::lower_bound(wanted.begin(), wanted.end(),
                                   std::pair{block.first_plane, std::size_t(0)});
        for (; it != wanted.end() && it->first - block.first_plane < block.count; ++it)
            pages[it->second] = block.ifd + (it->first - block.first_plane);
    }
    for (std::size_t slot = 0; slot < pages.size(); ++slot)
        if (pages[slot] == kUnset)
            throw Error(fmt::format("{}: bad OME-XML: no TiffData holds channel {}, section {}",
                                    file.path(), slot % channels, slot / channels));
    return pages;
}

// ---------------------------------------------------------------------------------------
// Series of single-section images.

bool naturalLess(std::string_view a, std::string_view b) {
    const auto digit = [](char ch) { return ch >= '0' && ch <= '9'; };
    std::size_t i = 0, j = 0;
    while (i < a.size() && j < b.size()) {
        if (digit(a[i]) && digit(b[j])) {
            const std::size_t i_end = std::find_if_not(a.begin() + i, a.end(), digit) - a.begin();
            const std::size_t j_end = std::find_if_not(b.begin() + j, b.end(), digit) - b.begin();
            std::string_view x = a.substr(i, i_end - i), y = b.substr(j, j_end - j);
            x.remove_prefix(std::min(x.find_first_not_of('0'), x.size()));
            y.remove_prefix(std::min(y.find_first_not_of('0'), y.size()));
            if (x.size() != y.size()) return x.size() < y.size();
            if (x != y) return x < y;
            i = i_end;
            j = j_end;
        } else {
            if (a[i] != b[j]) return static_cast<unsigned char>(a[i]) < static_cast<unsigned char>(b[j]);
            ++i;
            ++j;
        }
    }
    if ((i == a.size()) != (j == b.size())) return i == a.size();
    return a < b;  // equal numerically ("1" and "01"): any fixed order
}

enum class SectionKind { Tiff, Png, Other };

SectionKind sectionKind(const fs::path& file) {
    const std::string extension = toLower(file.extension().string());
    if (extension == ".tif" || extension == ".tiff") return SectionKind::Tiff;
    if (extension == ".png") return SectionKind::Png;
    return SectionKind::Other;
}

bool hasGlobCharacters(std::string_view input) {
    return input.find_first_of("*?[") != std::string_view::npos;
}

std::vector<std::string> listSections(const std::string& input, bool is_folder) {
    std::vector<std::string> files;
    if (is_folder) {
        std::error_code error;
        for (const auto& entry : fs::directory_iterator(input, error)) {
            const std::string name = entry.path().filename().string();
            std::error_code ignored;  // an entry that vanished or cannot be read is skipped
            if (!name.empty() && name[0] != '.' && entry.is_regular_file(ignored) &&
                sectionKind(entry.path()) != SectionKind::Other)
                files.push_back(entry.path().string());
        }
        if (error) throw Error(fmt::format("{}: cannot list the folder: {}", input, error.message()));
        if (files.empty())
            throw Error(fmt::format("{}: the folder holds no TIFF or PNG images", input));
    } else {
        glob_t matches{};
        const int status = glob(input.c_str(), 0, nullptr, &matches);
        for (std::size_t i = 0; status == 0 && i < matches.gl_pathc; ++i) {
            std::error_code ignored;
            if (fs::is_regular_file(matches.gl_pathv[i], ignored))
                files.emplace_back(matches.gl_pathv[i]);
        }
        globfree(&matches);
        if (files.empty())
            throw Error(fmt::format("{}: no such file, and no images match the pattern", input));
    }
    std::sort(files.begin(), files.end(), naturalLess);
    return files;
}

std::string seriesName(const std::string& input, bool is_folder) {
    fs::path path(input);
    if (path.filename().empty()) path = path.parent_path();
    if (is_folder) return path.filename().string();
    std::string stem = path.stem().string();
    stem.erase(std::remove_if(stem.begin(), stem.end(),
                              [](char ch) { return ch == '*' || ch == '?' || ch == '[' || ch == ']'; }),
               stem.end());
    while (!stem.empty() && std::string_view("_-. ").find(stem.back()) != std::string_view::npos)
        stem.pop_back();
    if (stem.empty()) stem = path.parent_path().filename().string();
    return stem.empty() ? "sections" : stem;
}

struct SectionFormat {
    std::uint32_t width = 0, height = 0;
    SampleType type = SampleType::UInt8;
    FileSpacing spacing;  // x and y at most
};

// Reads one section. `destination` sees the format first and returns where the samples go,
// or null to read only the format.
using SectionDestination = std::function<std::uint16_t*(const SectionFormat&)>;

void readTiffSection(const std::string& file, const SectionDestination& destination) {
    TiffFile tiff(file);
    std::error_code error;
    const PageFormat page = readPageFormat(tiff.get(), fs::file_size(file, error));
    checkPageFormat(file, page, 1);
    if (!page.data_problem.empty()) tiff.corrupt(page.data_problem);
    if (!TIFFLastDirectory(tiff.get()))
        throw Error(fmt::format("{}: unsupported: a section image with several pages; a series "
                                "takes one section per file",
                                file));
    SectionFormat format{page.width, page.height, *sampleTypeOf(page), {}};
    setXYFromResolution(tiff.get(), micronsPerResolutionUnit(tiff.get()), format.spacing);
    if (std::uint16_t* samples = destination(format)) readPage(tiff, page, 1, samples);
}

// Through libpng, not OpenImageIO: a section series loads without the OpenImageIO module.
void readPngSection(const std::string& file, const SectionDestination& destination) {
    // A palette PNG gives its indices, as a palette TIFF does (issue 10 §7).
    const PngPixels png = readPng(file, PngPalette::Indices);  // throws "not a readable image" / "truncated or corrupt image"
    if (png.channels != 1)
        throw Error(fmt::format("{}: unsupported: {} channels per pixel; tinviz reads greyscale "
                                "section images",
                                file, png.channels));
    if (png.width <= 0 || png.height <= 0)
        throw Error(fmt::format("{}: zero-sized image ({}x{})", file, png.width, png.height));
    const SectionFormat format{std::uint32_t(png.width), std::uint32_t(png.height),
                               png.bit_depth == 8 ? SampleType::UInt8 : SampleType::UInt16, {}};
    if (std::uint16_t* samples = destination(format)) std::copy(png.samples.begin(), png.samples.end(), samples);
}

void readSection(const std::string& file, const SectionDestination& destination) {
    switch (sectionKind(file)) {
        case SectionKind::Tiff: return readTiffSection(file, destination);
        case SectionKind::Png: return readPngSection(file, destination);
        case SectionKind::Other: break;
    }
    throw Error(fmt::format("{}: unsupported section image; tinviz reads TIFF and PNG sections",
                            file));
}

std::string stemOf(const std::string& path) {
    fs::path stem = fs::path(path).stem();
    if (toLower(stem.extension().string()) == ".ome") stem = stem.stem();  // x.ome.tif
    return stem.string();
}

// A single section over several time points is a time-lapse image, not a volume; Fiji users
// sometimes have z and t swapped, so say how to fix that.
void checkNotTimeSeriesOnly(const std::string& path, std::uint64_t sections, std::uint64_t frames) {
    if (sections == 1 && frames > 1)
        throw Error(fmt::format(
            "{}: a time series of {} frames with 1 z section is too thin: tinviz needs at least "
            "2 sections along z (if the frames are z sections, swap them in Fiji: Image > "
            "Hyperstacks > Re-order Hyperstack)",
            path, frames));
}

// 0 when the system does not say.
double physicalMemoryBytes() {
    const long pages = sysconf(_SC_PHYS_PAGES), page_size = sysconf(_SC_PAGE_SIZE);
    return pages > 0 && page_size > 0 ? double(pages) * double(page_size) : 0;
}

std::string formatBytes(double bytes) {
    if (bytes >= double(1u << 30)) return fmt::format("{:.2f} GiB", bytes / double(1u << 30));
    if (bytes >= double(1u << 20)) return fmt::format("{:.1f} MiB", bytes / double(1u << 20));
    return fmt::format("{} bytes", bytes);
}

std::string formatSize(std::uint64_t x, std::uint64_t y, std::uint64_t z) {
    return fmt::format("{}x{}x{}", x, y, z);
}

// ---------------------------------------------------------------------------------------

class Loader {
public:
    explicit Loader(const LoadOptions& options) : options_(options) {}

    void add(const std::string& input) {
        std::error_code error;
        const auto status = fs::status(input, error);
        if (fs::is_directory(status)) return addSeries(input, true);
        if (fs::exists(status)) return addTiff(input);
        if (hasGlobCharacters(input)) return addSeries(input, false);
        throw Error(fmt::format("{}: no such file or folder", input));
    }

    LoadedStacks finish() {
        if (result_.inputs.empty()) throw Error("no input stacks given");
        result_.volume.spacing_um = resolveSpacing();
        return std::move(result_);
    }

private:
    // Every check that can be made from the headers, before any voxel is allocated.
    void admit(const std::string& path, std::uint64_t nx, std::uint64_t ny, std::uint64_t nz,
               std::uint64_t channels, SampleType type) {
        const std::string size = formatSize(nx, ny, nz);
        const std::string channel_count =
            fmt::format("{} channel{}", channels, channels == 1 ? "" : "s");
        if (nx == 0 || ny == 0 || nz == 0 || channels == 0)
            throw Error(fmt::format("{}: zero-sized volume ({} voxels, {})", path, size,
                                    channel_count));
        if (nx > kMaxAxis || ny > kMaxAxis || nz > kMaxAxis || channels > kMaxAxis)
            throw Error(fmt::format("{}: absurd dimensions {} voxels x {}; tinviz takes at most "
                                    "{} along each axis",
                                    path, size, channel_count, kMaxAxis));
        if (nx < 2 || ny < 2 || nz < 2)
            throw Error(fmt::format("{}: {} voxels is too thin: tinviz needs at least 2 voxels "
                                    "along x, y and z, since trilinear cells span two sections",
                                    path, size));
        if (!result_.inputs.empty()) {
            const Volume& volume = result_.volume;
            const std::string& first = result_.inputs.front().path;
            if (std::array<std::uint64_t, 3>{nx, ny, nz} !=
                std::array<std::uint64_t, 3>{std::uint64_t(volume.size[0]),
                                             std::uint64_t(volume.size[1]),
                                             std::uint64_t(volume.size[2])})
                throw Error(fmt::format("{}: channel sizes differ: {} voxels here but {} in {}; all "
                                        "channels must have the same size",
                                        path, size,
                                        formatSize(std::uint64_t(volume.size[0]),
                                                   std::uint64_t(volume.size[1]),
                                                   std::uint64_t(volume.size[2])),
                                        first));
            if (type != volume.sample_type)
                throw Error(fmt::format("{}: sample types differ: {} here but {} in {}; all "
                                        "channels must share one sample type",
                                        path, sampleTypeName(type),
                                        sampleTypeName(volume.sample_type), first));
        }
        const double bytes = double(nx) * double(ny) * double(nz) * double(channels) *
                             double(sizeof(std::uint16_t));
        // The samples are held once as loaded and again bricked for a renderer: half of the
        // machine's memory is the most a volume may take, whatever the configured limit.
        const double machine = physicalMemoryBytes();
        const bool machine_bound = machine > 0 && machine / 2 < double(options_.max_bytes);
        const double limit = machine_bound ? machine / 2 : double(options_.max_bytes);
        if (double(bytes_) + bytes > limit)
            throw Error(fmt::format("{}: too large: {} voxels x {} need {}{}, more than the {} "
                                    "limit{}",
                                    path, size, channel_count, formatBytes(bytes),
                                    bytes_ ? " on top of the inputs before it" : "", formatBytes(limit),
                                    machine_bound ? fmt::format(" (half of this machine's {} of memory)",
                                                                formatBytes(machine))
                                                  : std::string()));
        bytes_ += std::size_t(bytes);
        result_.volume.size = {int(nx), int(ny), int(nz)};
        result_.volume.sample_type = type;
    }

    // Appends `count` zeroed channels named after `stem` and returns the index of the first.
    std::size_t addChannels(const std::string& stem, std::size_t count) {
        const std::size_t first = result_.volume.channels.size();
        for (std::size_t c = 0; c < count; ++c) {
            Channel channel;
            channel.name = count == 1 ? stem : fmt::format("{}:c{}", stem, c);
            channel.voxels.assign(result_.volume.voxelCount(), 0);
            result_.volume.channels.push_back(std::move(channel));
        }
        return first;
    }

    void record(const std::string& path, std::string format, std::size_t channels,
                const FileSpacing& spacing) {
        result_.inputs.push_back({path, std::move(format), int(channels), spacing.complete()});
        spacings_.push_back(spacing);
    }

    void addTiff(const std::string& path) {
        const TiffFile file(path);
        TIFF* tif = file.get();
        std::string description;
        if (char* text = nullptr; TIFFGetField(tif, TIFFTAG_IMAGEDESCRIPTION, &text) && text)
            description = text;
        const bool imagej = description.rfind("ImageJ=", 0) == 0;
        const bool ome = !imagej && looksLikeOme(description);
        const std::optional<TifffileShape> shaped =
            imagej || ome ? std::nullopt : parseTifffileShape(path, description, pageWidth(tif), pageHeight(tif));
        // Calibration comes from the first page, so read it before scanning moves on.
        std::optional<ImageJShape> imagej_shape;
        FileSpacing spacing;
        if (imagej) {
            imagej_shape = parseImageJ(path, description, tif);
            spacing = imagej_shape->spacing;
        } else if (!ome) {
            setXYFromResolution(tif, micronsPerResolutionUnit(tif), spacing);
        }
        const PageScan scan = scanPages(file);
        const std::size_t page_count = scan.pages.size();

        std::uint64_t channels = 1, sections = 0, frames = 1;
        std::vector<std::uint64_t> pages;  // page of (c, z) at z·C + c
        std::optional<std::uint64_t> contiguous_offset;
        std::size_t reference = 0;  // the page the others must match
        if (!imagej && !ome)
            while (reference + 1 < page_count && scan.pages[reference].reduced) ++reference;
        const PageFormat& first = scan.pages[reference];
        checkPageFormat(path, first, reference + 1);
        const SampleType type = *sampleTypeOf(first);

        if (imagej) {
            const ImageJShape& shape = *imagej_shape;
            channels = shape.channels;
            sections = shape.sections;
            frames = shape.frames;
            if (page_count < shape.images || !scan.broken.empty()) {
                contiguous_offset = contiguousPixelOffset(file, first, shape.images);
                if (!contiguous_offset)
                    file.corrupt(scan.broken.empty()
                                     ? fmt::format("the ImageJ metadata promises {} pages but "
                                                   "the file holds {}",
                                                   shape.images, page_count)
                                     : scan.broken);
            }
            checkNotTimeSeriesOnly(path, sections, frames);
            admit(path, first.width, first.height, sections, channels, type);
            pages = planePages(shape.order, channels, sections, frames);
        } else if (ome) {
            if (!scan.broken.empty()) file.corrupt(scan.broken);
            const OmePixels pixels = parseOme(path, description);
            if (pixels.size_x != first.width || pixels.size_y != first.height)
                throw Error(fmt::format("{}: the OME-XML says {}x{} but page 1 is {}x{}", path,
                                        pixels.size_x, pixels.size_y, first.width, first.height));
            channels = pixels.size_c;
            sections = pixels.size_z;
            frames = pixels.time_points;
            spacing = pixels.spacing;
            checkNotTimeSeriesOnly(path, sections, frames);
            admit(path, first.width, first.height, sections, channels, type);
            pages = omePlanePages(file, pixels, page_count);
        } else if (shaped) {
            if (!scan.broken.empty()) file.corrupt(scan.broken);
            const std::uint64_t planes = shaped->channels * shaped->sections * shaped->frames;
            if (planes != page_count)
                throw Error(fmt::format("{}: the tifffile shape promises {} pages ({}) but the file holds {}", path,
                                        planes, shaped->reading, page_count));
            channels = shaped->channels;
            sections = shaped->sections;
            frames = shaped->frames;
            spdlog::info("{}: a tifffile array, read as {}", path, shaped->reading);
            checkNotTimeSeriesOnly(path, sections, frames);
            admit(path, first.width, first.height, sections, channels, type);
            pages = planePages(shaped->order, channels, sections, frames);
        } else {
            if (!scan.broken.empty()) file.corrupt(scan.broken);
            for (std::size_t page = reference; page < page_count; ++page)
                if (!scan.pages[page].reduced) pages.push_back(page);
            sections = pages.size();
            admit(path, first.width, first.height, sections, channels, type);
        }
        if (frames > 1)
            spdlog::info("{}: a time series of {} time points; loading the first", path, frames);

        if (!contiguous_offset) {
            for (std::uint64_t page : pages) {
                const PageFormat& other = scan.pages[page];
                checkPageFormat(path, other, page + 1);
                if (other.width != first.width || other.height != first.height)
                    throw Error(fmt::format("{}: page sizes differ: page {} is {}x{} but page {} "
                                            "is {}x{}; the pages of one stack must have one size",
                                            path, page + 1, other.width, other.height,
                                            reference + 1, first.width, first.height));
                if (other.bits != first.bits)
                    throw Error(fmt::format("{}: page sample types differ: page {} is {}-bit but "
                                            "page {} is {}-bit",
                                            path, page + 1, other.bits, reference + 1, first.bits));
            }
        }
        if (first.photometric == PHOTOMETRIC_MINISWHITE)
            spdlog::warn("{}: stored as white-is-zero; reading the stored values unchanged", path);
        // Every page's strips or tiles exist in the file before any voxel is allocated.
        if (!contiguous_offset)
            for (std::uint64_t page : pages)
                if (!scan.pages[page].data_problem.empty())
                    file.corrupt(fmt::format("page {}: {}", page + 1, scan.pages[page].data_problem));

        const std::size_t channel0 = addChannels(stemOf(path), channels);
        if (contiguous_offset)
            readContiguous(file, first, *contiguous_offset, pages, channel0, channels);
        else
            readPages(file, scan, pages, channel0, channels);
        record(path, imagej ? "imagej-hyperstack" : ome ? "ome-tiff" : shaped ? "tifffile-shaped" : "tiff", channels,
               spacing);
    }

    std::uint16_t* sectionOf(std::size_t channel, std::size_t z) {
        const std::size_t plane = std::size_t(result_.volume.size[0]) * std::size_t(result_.volume.size[1]);
        return result_.volume.channels[channel].voxels.data() + z * plane;
    }

    // One pass through the IFDs in file order, decoding the pages that are wanted.
    void readPages(const TiffFile& file, const PageScan& scan, const std::vector<std::uint64_t>& pages,
                   std::size_t channel0, std::uint64_t channels) {
        constexpr std::size_t kUnused = std::numeric_limits<std::size_t>::max();
        const std::uint64_t last = *std::max_element(pages.begin(), pages.end());
        std::vector<std::size_t> slot_of_page(last + 1, kUnused);
        for (std::size_t slot = 0; slot < pages.size(); ++slot) {
            if (slot_of_page[pages[slot]] != kUnused)
                throw Error(fmt::format("{}: bad metadata: page {} is given to two planes",
                                        file.path(), pages[slot] + 1));
            slot_of_page[pages[slot]] = slot;
        }
        TIFF* tif = file.get();
        if (!TIFFSetDirectory(tif, 0)) file.corrupt("cannot return to page 1");
        for (std::uint64_t page = 0;; ++page) {
            if (const std::size_t slot = slot_of_page[page]; slot != kUnused)
                readPage(file, scan.pages[page], page + 1,
                         sectionOf(channel0 + slot % channels, slot / channels));
            if (page == last) break;
            if (!TIFFReadDirectory(tif))
                file.corrupt(fmt::format("cannot read the directory of page {}", page + 2));
        }
    }

    void readContiguous(const TiffFile& file, const PageFormat& first, std::uint64_t offset,
                        const std::vector<std::uint64_t>& pages, std::size_t channel0,
                        std::uint64_t channels) {
        spdlog::debug("{}: reading the ImageJ pages as one contiguous block", file.path());
        const std::size_t samples = std::size_t(first.width) * first.height;
        const std::size_t page_bytes = samples * (first.bits / 8u);
        const bool swap = TIFFIsByteSwapped(file.get()) != 0;
        std::ifstream stream(file.path(), std::ios::binary);
        std::vector<unsigned char> buffer(page_bytes);
        for (std::size_t slot = 0; slot < pages.size(); ++slot) {
            stream.seekg(std::streamoff(offset + pages[slot] * page_bytes));
            if (!stream.read(reinterpret_cast<char*>(buffer.data()), std::streamsize(page_bytes)))
                file.corrupt(fmt::format("cannot read page {}", pages[slot] + 1));
            if (swap && first.bits == 16)
                for (std::size_t i = 0; i < page_bytes; i += 2) std::swap(buffer[i], buffer[i + 1]);
            copySamples(buffer.data(), sectionOf(channel0 + slot % channels, slot / channels),
                        samples, first.bits);
        }
    }

    void addSeries(const std::string& input, bool is_folder) {
        const std::vector<std::string> files = listSections(input, is_folder);
        SectionFormat expected;
        readSection(files.front(), [&](const SectionFormat& format) -> std::uint16_t* {
            expected = format;
            return nullptr;
        });
        admit(input, expected.width, expected.height, files.size(), 1, expected.type);
        const std::size_t channel = addChannels(seriesName(input, is_folder), 1);
        for (std::size_t z = 0; z < files.size(); ++z) {
            readSection(files[z], [&](const SectionFormat& format) {
                if (format.width != expected.width || format.height != expected.height)
                    throw Error(fmt::format("{}: section sizes differ: {}x{} here but {}x{} in {}",
                                            files[z], format.width, format.height,
                                            expected.width, expected.height, files.front()));
                if (format.type != expected.type)
                    throw Error(fmt::format("{}: section sample types differ: {} here but {} in {}",
                                            files[z], sampleTypeName(format.type),
                                            sampleTypeName(expected.type), files.front()));
                return sectionOf(channel, z);
            });
        }
        record(input, "section-series", 1, expected.spacing);
    }

    // A spacing far outside any microscope's makes rays take billions of samples or none:
    // refused, naming where it came from.
    static std::array<double, 3> checkedSpacing(const std::array<double, 3>& spacing, const std::string& source) {
        for (std::size_t axis = 0; axis < 3; ++axis)
            if (!(spacing[axis] >= kMinSpacingUm && spacing[axis] <= kMaxSpacingUm))
                throw Error(fmt::format("{}: voxel spacing {:g} µm along {} is outside [{:g}, {:g}] µm{}", source,
                                        spacing[axis], "xyz"[axis], kMinSpacingUm, kMaxSpacingUm,
                                        source == "--spacing" ? "" : " (give --spacing X,Y,Z to override it)"));
        return spacing;
    }

    std::array<double, 3> resolveSpacing() const {
        if (options_.spacing_um) {
            const auto& s = *options_.spacing_um;
            if (!usable(s[0]) || !usable(s[1]) || !usable(s[2]))
                throw Error(fmt::format("--spacing {},{},{}: spacing must be positive", s[0], s[1],
                                        s[2]));
            return checkedSpacing(s, "--spacing");
        }
        const auto& inputs = result_.inputs;
        const auto chosen = std::find_if(spacings_.begin(), spacings_.end(),
                                         [](const FileSpacing& s) { return s.complete(); });
        if (chosen != spacings_.end()) {
            const std::array<double, 3> spacing{*chosen->um[0], *chosen->um[1], *chosen->um[2]};
            const std::string& source = inputs[std::size_t(chosen - spacings_.begin())].path;
            for (std::size_t i = 0; i < spacings_.size(); ++i) {
                if (!spacings_[i].complete()) continue;
                for (std::size_t axis = 0; axis < 3; ++axis) {
                    if (std::abs(*spacings_[i].um[axis] - spacing[axis]) > 1e-3 * spacing[axis]) {
                        spdlog::warn("{}: voxel spacing {}x{}x{} µm differs from {}x{}x{} µm in "
                                     "{}; using the latter (--spacing overrides)",
                                     inputs[i].path, *spacings_[i].um[0], *spacings_[i].um[1],
                                     *spacings_[i].um[2], spacing[0], spacing[1], spacing[2],
                                     source);
                        break;
                    }
                }
            }
            return checkedSpacing(spacing, source);
        }
        // No input knows all three: fill in from the first that knows x (and y).
        for (std::size_t i = 0; i < spacings_.size(); ++i) {
            const FileSpacing& s = spacings_[i];
            if (!s.um[0]) continue;
            const std::array<double, 3> spacing{*s.um[0], s.um[1].value_or(*s.um[0]),
                                                s.um[2].value_or(*s.um[0])};
            spdlog::warn("{}: the z spacing is unknown; assuming {} µm, as along x (use --spacing "
                         "X,Y,Z to set it)",
                         inputs[i].path, spacing[2]);
            return checkedSpacing(spacing, inputs[i].path);
        }
        spdlog::warn("{}: the voxel spacing is unknown (no calibration in the file); assuming "
                     "1x1x1 µm (use --spacing X,Y,Z to set it)",
                     inputs.front().path);
        return {1, 1, 1};
    }

    const LoadOptions& options_;
    LoadedStacks result_;
    std::vector<FileSpacing> spacings_;  // one per input
    std::size_t bytes_ = 0;              // voxel memory of the inputs admitted so far
};

}  // namespace

LoadedStacks loadStacks(const std::vector<std::string>& inputs, const LoadOptions& options) {
    Loader loader(options);
    for (const std::string& input : inputs) loader.add(input);
    return loader.finish();
}

}  // namespace tinviz
