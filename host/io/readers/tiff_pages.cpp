#include "host/io/readers/tiff_pages.h"

#include <fmt/format.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "host/error.h"
#include "host/io/readers/metadata_text.h"

namespace tinviz::readers {
namespace {

namespace fs = std::filesystem;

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

std::optional<double> pixelSizeFromResolution(TIFF* tif, ttag_t tag, double microns_per_unit) {
    float resolution = 0;
    if (!TIFFGetField(tif, tag, &resolution) || !usable(resolution)) return std::nullopt;
    const double size = microns_per_unit / double(resolution);
    return usable(size) ? std::optional<double>(size) : std::nullopt;
}

}  // namespace

TiffFile::TiffFile(const std::string& path) : messages_(std::make_unique<tiff::Messages>(tiff::Messages{path, {}})) {
    // "m": read, not memory-map: mapped pages count in the process's resident memory (a 600 MB
    // stack showed as 1.2 GB), and with several threads decoding, each would map the file.
    tif_ = TIFFOpenExt(path.c_str(), "rm", tiff::openOptions(messages_.get()).get());
    if (!tif_) throw Error(fmt::format("{}: not a readable TIFF file{}", path, detail()));
}

std::string TiffFile::detail() const {
    return messages_->last_error.empty() ? std::string() : " (libtiff: " + messages_->last_error + ")";
}

void TiffFile::corrupt(std::string_view what) const {
    throw Error(fmt::format("{}: truncated or corrupt TIFF: {}{}", path(), what, detail()));
}

void TiffFile::goToPage(const PageFormat& page, std::size_t page_number) const {
    if (!TIFFSetSubDirectory(tif_, page.ifd_offset))
        corrupt(fmt::format("cannot read the directory of page {}", page_number));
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
    page.ifd_offset = TIFFCurrentDirOffset(tif);
    page.data_problem = pageDataProblem(tif, page, file_size);
    return page;
}

std::optional<FileSamples> fileSamplesOf(const PageFormat& page) {
    if (page.sample_format == SAMPLEFORMAT_UINT && page.bits == 8) return FileSamples::UInt8;
    if (page.sample_format == SAMPLEFORMAT_UINT && page.bits == 16) return FileSamples::UInt16;
    if (page.sample_format == SAMPLEFORMAT_INT && page.bits == 16) return FileSamples::Int16;
    if (page.sample_format == SAMPLEFORMAT_IEEEFP && page.bits == 32) return FileSamples::Float32;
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


void checkPageFormat(const std::string& path, const PageFormat& page, std::size_t page_number) {
    if (page.width == 0 || page.height == 0)
        throw Error(fmt::format("{}: zero-sized page {} ({}x{})", path, page_number, page.width, page.height));
    if (page.samples != 1)
        throw Error(fmt::format(
            "{}: unsupported: page {} has {} samples per pixel (RGB or interleaved channels); "
            "tinviz reads one greyscale or palette sample per pixel, so split the channels "
            "first (Fiji: Image > Color > Split Channels)",
            path, page_number, page.samples));
    if (!fileSamplesOf(page))
        throw Error(fmt::format(
            "{}: unsupported sample type {} on page {}; tinviz reads 8- and 16-bit unsigned "
            "integer, 16-bit signed integer and 32-bit floating-point samples",
            path, describeSamples(page.bits, page.sample_format), page_number));
    if (page.photometric != PHOTOMETRIC_MINISBLACK && page.photometric != PHOTOMETRIC_MINISWHITE &&
        page.photometric != PHOTOMETRIC_PALETTE)
        throw Error(fmt::format("{}: unsupported photometric interpretation {} on page {}", path, page.photometric,
                                page_number));
}

std::size_t firstFullPage(const PageScan& scan) {
    std::size_t page = 0;
    while (page + 1 < scan.pages.size() && scan.pages[page].reduced) ++page;
    return page;
}

std::uint64_t fileSize(const TiffFile& file) {
    std::error_code error;
    const std::uint64_t size = fs::file_size(file.path(), error);
    if (error) file.corrupt("cannot tell the file's size: " + error.message());
    return size;
}

PageScan scanPages(const TiffFile& file) {
    TIFF* tif = file.get();
    PageScan scan;
    const std::uint64_t file_size = fileSize(file);
    scan.pages.push_back(readPageFormat(tif, file_size));
    while (!TIFFLastDirectory(tif)) {
        if (!TIFFReadDirectory(tif)) {
            scan.broken = fmt::format("cannot read the directory of page {}", scan.pages.size() + 1);
            return scan;
        }
        scan.pages.push_back(readPageFormat(tif, file_size));
    }
    if (!directoryIsWhole(file)) scan.broken = fmt::format("the directory of page {} is cut short", scan.pages.size());
    return scan;
}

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

std::string imageDescription(TIFF* tif) {
    if (char* text = nullptr; TIFFGetField(tif, TIFFTAG_IMAGEDESCRIPTION, &text) && text) return text;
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

void decodePage(const TiffFile& file, const PageFormat& page, std::size_t page_number,
                std::vector<unsigned char>& raw) {
    TIFF* tif = file.get();
    const std::size_t bytes_per_sample = page.bits / 8u;
    const std::size_t width = page.width, height = page.height;
    raw.resize(width * height * bytes_per_sample);
    if (TIFFIsTiled(tif)) {
        std::uint32_t tile_width = 0, tile_height = 0;
        TIFFGetField(tif, TIFFTAG_TILEWIDTH, &tile_width);
        TIFFGetField(tif, TIFFTAG_TILELENGTH, &tile_height);
        const std::uint64_t tile_bytes = TIFFTileSize64(tif);
        // A tile far larger than the page is a corrupt header, not a reason to allocate.
        if (tile_width == 0 || tile_height == 0 || tile_bytes == 0 ||
            tile_bytes > 4 * width * height * bytes_per_sample + (std::uint64_t(1) << 24))
            file.corrupt(fmt::format("page {} has impossible tiles of {}x{}", page_number, tile_width, tile_height));
        std::vector<unsigned char> buffer(tile_bytes);
        for (std::size_t y0 = 0; y0 < height; y0 += tile_height) {
            for (std::size_t x0 = 0; x0 < width; x0 += tile_width) {
                const auto tile = TIFFComputeTile(tif, std::uint32_t(x0), std::uint32_t(y0), 0, 0);
                if (TIFFReadEncodedTile(tif, tile, buffer.data(), tmsize_t(tile_bytes)) < 0)
                    file.corrupt(fmt::format("cannot read tile {} of page {}", tile, page_number));
                const std::size_t columns = std::min<std::size_t>(tile_width, width - x0);
                const std::size_t rows = std::min<std::size_t>(tile_height, height - y0);
                for (std::size_t row = 0; row < rows; ++row)
                    std::memcpy(raw.data() + ((y0 + row) * width + x0) * bytes_per_sample,
                                buffer.data() + row * tile_width * bytes_per_sample, columns * bytes_per_sample);
            }
        }
        return;
    }
    std::uint32_t rows_per_strip = 0;
    TIFFGetFieldDefaulted(tif, TIFFTAG_ROWSPERSTRIP, &rows_per_strip);
    const std::size_t strip_rows = std::clamp<std::size_t>(rows_per_strip, 1, height);
    for (std::size_t y0 = 0, strip = 0; y0 < height; y0 += strip_rows, ++strip) {
        const std::size_t rows = std::min(strip_rows, height - y0);
        const auto expected = tmsize_t(rows * width * bytes_per_sample);
        if (TIFFReadEncodedStrip(tif, std::uint32_t(strip), raw.data() + y0 * width * bytes_per_sample, expected) !=
            expected)
            file.corrupt(fmt::format("cannot read strip {} of page {}", strip, page_number));
    }
}

}  // namespace tinviz::readers
