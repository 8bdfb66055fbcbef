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
    long long rays_cast = 0;  // rays actually cast: width · height, or fewer when adaptive
};

// All views side by side (channels, then the combined image), as in the paper's tool, each
// labelled with its name when a font is available.
Image mosaic(const std::vector<const Image*>& views, const std::vector<std::string>& labels);

// The image as 8-bit RGB, exactly as PNG files hold it: each component clamped to [0, 1],
// scaled to 255 and rounded half up.
std::vector<unsigned char> toRgb8(const Image& image);

// How far two images of one size differ as a display shows them: per pixel the largest RGB
// difference, components clamped to [0, 1], in 1/255. Shares of the pixels within 1, 2, 4 and
// 8, and the worst. Adaptive sampling and level of detail are measured against exact frames so.
struct PixelDifference {
    double within1 = 0, within2 = 0, within4 = 0, within8 = 0, worst = 0;
};
PixelDifference pixelDifference(const Image& a, const Image& b);
// What pixelDifference measures at one pixel: the largest |a − b| over R, G, B of values clamped
// to [0, 1], in 1/255.
double pixelError(const float* a, const float* b);

// Writes several images so that either all of them appear or none does: each goes to a
// temporary name in its folder, and only when all are written are they renamed. The format
// follows the extension (png, tif/tiff, exr; PNG is 8-bit, TIFF 16-bit, EXR half float). PNG and
// TIFF are written by libpng and libtiff; EXR loads the OpenImageIO module (host/oiio/).
void writeImagesAtomically(const std::vector<std::pair<std::string, const Image*>>& files);

// Where a file is written before it is renamed into place: ".NAME.tmp-HOST-PID" beside it,
// hidden from globs, naming the machine and process that own it.
std::string temporaryPathFor(const std::string& target);

// Removes the temporaries in `folder` left by processes of this machine that no longer run (a
// SIGKILL mid-write leaves one). Other machines' temporaries are left alone, whatever their
// state, since their processes cannot be seen from here: that keeps split runs over a shared
// folder safe. Returns how many were removed. writeImagesAtomically calls it once per folder.
int removeStaleTemporaries(const std::string& folder);

// A .png through libpng; any other file through the OpenImageIO module.
Image readImage(const std::string& path);

// An image encoded in memory, for the viewer: PNG (8-bit, lossless) or JPEG (for previews;
// `jpeg_quality` 1..100). Values are clamped to [0, 1] as the PNG files are. PNG is libpng's;
// JPEG loads the OpenImageIO module, which the viewer has loaded anyway for its overview.
enum class ImageEncoding { Png, Jpeg };
std::vector<unsigned char> encodeImage(const Image& image, ImageEncoding encoding, int jpeg_quality = 85);
// The inverse, for tests: PNG or JPEG bytes to an image.
Image decodeImage(const std::vector<unsigned char>& bytes);  // for tests and comparisons

}  // namespace tinviz
