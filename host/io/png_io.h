#pragma once
// PNG through libpng directly: the default image format of render and animate, what the viewer
// sends and what section series may hold. Kept out of OpenImageIO so that the commands which
// only meet PNGs never load its module (docs/decisions.md, "Fast start").
#include <cstdint>
#include <string>
#include <vector>

namespace tinviz {

// Decoded PNG samples, row-major from the top-left pixel, channels interleaved. Low bit depths
// (1, 2, 4) are widened to 8 bits and palettes expanded to RGB, so `bit_depth` is 8 or 16.
struct PngPixels {
    int width = 0;
    int height = 0;
    int channels = 0;   // 1 grey, 2 grey + alpha, 3 RGB, 4 RGBA
    int bit_depth = 8;  // 8 or 16
    std::vector<std::uint16_t> samples;  // width · height · channels, at their own bit depth
};

// How hard zlib works. Fast (level 1, "sub" filter) is what tinviz writes, files and viewer
// frames alike: 3× faster to encode than libpng's defaults for files ~20 % larger (measured on
// a render's mosaic: 68 ms against 217 ms, docs/performance.md "Start-up"). Default is
// libpng's own choice (level 6, adaptive filters), for callers that want the smaller file.
enum class PngCompression { Fast, Default };

// 8-bit RGB, `rgb` holding width · height · 3 bytes. Throws Error naming `what` on failure.
std::vector<unsigned char> encodePngRgb8(const unsigned char* rgb, int width, int height, PngCompression compression,
                                         const std::string& what = "PNG image");
void writePngRgb8(const std::string& path, const unsigned char* rgb, int width, int height,
                  PngCompression compression);

// What a palette image gives: its colours (RGB, what a picture shows) or its indices (one
// 8-bit sample per pixel: what a microscope's palette PNG stores, read like palette TIFFs).
enum class PngPalette { Expand, Indices };

// Throws Error naming `path` (or "PNG image" for bytes) on anything libpng rejects.
PngPixels readPng(const std::string& path, PngPalette palette = PngPalette::Expand);
PngPixels decodePng(const std::vector<unsigned char>& bytes);

// The eight bytes every PNG starts with.
bool looksLikePng(const std::vector<unsigned char>& bytes);

}  // namespace tinviz
