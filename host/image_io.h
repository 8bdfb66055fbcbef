#pragma once
// Rendered images and how they reach disk.
#include <string>
#include <vector>

namespace tinviz {

// Linear RGB, float per component, row-major from the top-left pixel.
struct Image {
    int width = 0;
    int height = 0;
    std::vector<float> rgb;

    Image() = default;
    Image(int w, int h) : width(w), height(h), rgb(std::size_t(w) * std::size_t(h) * 3, 0.0f) {}
    float* pixel(int x, int y) { return &rgb[(std::size_t(y) * std::size_t(width) + std::size_t(x)) * 3]; }
    const float* pixel(int x, int y) const {
        return &rgb[(std::size_t(y) * std::size_t(width) + std::size_t(x)) * 3];
    }
};

// What one frame of a multichannel ray cast yields: one image per channel and the combined
// image merged at voxel level (METHOD E5–E8).
struct RenderResult {
    std::vector<Image> channels;
    Image combined;
};

// All views side by side (channels, then the combined image), as in the paper's tool, each
// labelled with its name when a font is available.
Image mosaic(const std::vector<const Image*>& views, const std::vector<std::string>& labels);

// Writes several images so that either all of them appear or none does: each goes to a
// temporary name in its folder, and only when all are written are they renamed. The format
// follows the extension (png, tif/tiff, exr; PNG is 8-bit, TIFF 16-bit, EXR half float).
void writeImagesAtomically(const std::vector<std::pair<std::string, const Image*>>& files);

Image readImage(const std::string& path);  // for tests and comparisons

}  // namespace tinviz
