#include "host/io/png_io.h"

#include <png.h>

#include <algorithm>
#include <bit>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>

#include "host/error.h"

namespace tinviz {

namespace {

// libpng reports errors through a callback that must not return: the documented way out is a
// longjmp back to the setjmp in the function that called libpng. The message is kept here so
// that the C++ side can throw it once it is back in a frame of its own. Everything with a
// destructor in those functions is constructed before their setjmp, so the jump skips nothing.
struct ErrorContext {
    char message[256] = "";
};

void onError(png_structp png, png_const_charp message) {
    auto* context = static_cast<ErrorContext*>(png_get_error_ptr(png));
    std::snprintf(context->message, sizeof context->message, "%s", message);
    png_longjmp(png, 1);
}

// Warnings (an unusual ICC profile, a bad CRC in an ancillary chunk) do not stop a read or a
// write, and printing them would put libpng's words among tinviz's one-line messages.
void onWarning(png_structp, png_const_charp) {}

void appendBytes(png_structp png, png_bytep data, png_size_t length) {
    auto* out = static_cast<std::vector<unsigned char>*>(png_get_io_ptr(png));
    out->insert(out->end(), data, data + length);
}

void flushNothing(png_structp) {}

struct Cursor {
    const unsigned char* data;
    std::size_t size, at = 0;
};

void readBytes(png_structp png, png_bytep data, png_size_t length) {
    auto* cursor = static_cast<Cursor*>(png_get_io_ptr(png));
    if (length > cursor->size - cursor->at) png_error(png, "the data ends early");
    std::memcpy(data, cursor->data + cursor->at, length);
    cursor->at += length;
}

struct WriteStructs {
    png_structp png = nullptr;
    png_infop info = nullptr;
    ~WriteStructs() { png_destroy_write_struct(&png, info ? &info : nullptr); }
};

struct ReadStructs {
    png_structp png = nullptr;
    png_infop info = nullptr;
    ~ReadStructs() { png_destroy_read_struct(&png, info ? &info : nullptr, nullptr); }
};

// `name` is the file, or "PNG image" for bytes in memory; errors in the header say the input
// is not a PNG at all, errors after it that the image data is damaged.
PngPixels decode(const unsigned char* data, std::size_t size, const std::string& name, PngPalette palette) {
    ErrorContext error;
    ReadStructs s;
    Cursor cursor{data, size};
    PngPixels pixels;
    std::vector<unsigned char> raw;
    std::vector<png_bytep> rows;
    volatile bool header_read = false;  // set after setjmp, read after the longjmp
    if (size < 8 || png_sig_cmp(data, 0, 8) != 0) throw Error(name + ": not a readable image (not a PNG file)");
    s.png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &error, onError, onWarning);
    if (s.png) s.info = png_create_info_struct(s.png);
    if (!s.png || !s.info) throw Error(name + ": cannot create a PNG decoder");
    if (setjmp(png_jmpbuf(s.png))) {
        if (!header_read) throw Error(name + ": not a readable image (" + error.message + ")");
        throw Error(name + ": truncated or corrupt image: " + error.message);
    }
    png_set_read_fn(s.png, &cursor, readBytes);
    png_read_info(s.png, s.info);
    const int color_type = png_get_color_type(s.png, s.info);
    const int file_depth = png_get_bit_depth(s.png, s.info);
    const bool indices = color_type == PNG_COLOR_TYPE_PALETTE && palette == PngPalette::Indices;
    if (indices) {
        if (file_depth < 8) png_set_packing(s.png);  // one index per byte
    } else {
        if (color_type == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(s.png);
        if (color_type == PNG_COLOR_TYPE_GRAY && file_depth < 8) png_set_expand_gray_1_2_4_to_8(s.png);
        if (png_get_valid(s.png, s.info, PNG_INFO_tRNS)) png_set_tRNS_to_alpha(s.png);
    }
    // PNG stores 16-bit samples big-endian.
    if (file_depth == 16 && std::endian::native == std::endian::little) png_set_swap(s.png);
    png_set_interlace_handling(s.png);
    png_read_update_info(s.png, s.info);
    header_read = true;
    pixels.width = int(png_get_image_width(s.png, s.info));
    pixels.height = int(png_get_image_height(s.png, s.info));
    pixels.channels = png_get_channels(s.png, s.info);
    pixels.bit_depth = png_get_bit_depth(s.png, s.info);
    const std::size_t row_bytes = png_get_rowbytes(s.png, s.info);
    raw.resize(row_bytes * std::size_t(pixels.height));
    rows.resize(std::size_t(pixels.height));
    for (std::size_t y = 0; y < rows.size(); ++y) rows[y] = raw.data() + y * row_bytes;
    png_read_image(s.png, rows.data());
    png_read_end(s.png, nullptr);

    const std::size_t count = std::size_t(pixels.width) * std::size_t(pixels.height) * std::size_t(pixels.channels);
    pixels.samples.resize(count);
    if (pixels.bit_depth == 16)
        std::memcpy(pixels.samples.data(), raw.data(), count * sizeof(std::uint16_t));
    else
        std::copy_n(raw.begin(), count, pixels.samples.begin());
    return pixels;
}

}  // namespace

bool looksLikePng(const std::vector<unsigned char>& bytes) {
    return bytes.size() >= 8 && png_sig_cmp(bytes.data(), 0, 8) == 0;
}

std::vector<unsigned char> encodePngRgb8(const unsigned char* rgb, int width, int height, PngCompression compression,
                                         const std::string& what) {
    if (width <= 0 || height <= 0) throw Error(what + ": cannot encode an empty image");
    ErrorContext error;
    WriteStructs s;
    std::vector<unsigned char> out;
    // libpng 1.6 takes rows as non-const pointers but only reads them when writing.
    std::vector<png_bytep> rows(static_cast<std::size_t>(height));
    for (std::size_t y = 0; y < rows.size(); ++y) rows[y] = const_cast<png_bytep>(rgb + y * std::size_t(width) * 3);
    s.png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &error, onError, onWarning);
    if (s.png) s.info = png_create_info_struct(s.png);
    if (!s.png || !s.info) throw Error(what + ": cannot create a PNG encoder");
    if (setjmp(png_jmpbuf(s.png))) throw Error(what + ": cannot encode a PNG image: " + error.message);
    png_set_write_fn(s.png, &out, appendBytes, flushNothing);
    png_set_IHDR(s.png, s.info, png_uint_32(width), png_uint_32(height), 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    if (compression == PngCompression::Fast) {
        png_set_compression_level(s.png, 1);
        png_set_filter(s.png, PNG_FILTER_TYPE_BASE, PNG_FILTER_SUB);
    }
    png_write_info(s.png, s.info);
    png_write_image(s.png, rows.data());
    png_write_end(s.png, nullptr);
    return out;
}

void writePngRgb8(const std::string& path, const unsigned char* rgb, int width, int height, PngCompression compression) {
    const std::vector<unsigned char> bytes = encodePngRgb8(rgb, width, height, compression, path);
    std::ofstream file(path, std::ios::binary | std::ios::trunc);
    file.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
    file.close();
    if (!file) throw Error(path + ": cannot write image: " + std::strerror(errno));
}

PngPixels readPng(const std::string& path, PngPalette palette) {
    std::ifstream file(path, std::ios::binary);
    if (!file) throw Error(path + ": cannot open: " + std::strerror(errno));
    const std::vector<unsigned char> bytes{std::istreambuf_iterator<char>(file), std::istreambuf_iterator<char>()};
    if (file.bad()) throw Error(path + ": cannot read: " + std::strerror(errno));
    return decode(bytes.data(), bytes.size(), path, palette);
}

PngPixels decodePng(const std::vector<unsigned char>& bytes) {
    return decode(bytes.data(), bytes.size(), "PNG image", PngPalette::Expand);
}

}  // namespace tinviz
