#pragma once
// The one door to OpenImageIO. Everything tinviz does with OpenImageIO (EXR output, reading
// image files other than PNG, JPEG, animated GIF, the drawing and text of the histogram plots
// and the overview) sits behind this interface, in a module (libtinviz_oiio.so) loaded with
// dlopen on first use.
//
// Why: OpenImageIO's dependency closure is ~265 shared libraries (OpenCV, GDAL, poppler,
// ffmpeg, HDF5 …) which Debian links BIND_NOW, so merely linking it cost every command ~0.3 s of
// start-up, `tinviz --help` included. PNG, the default output, goes through libpng instead
// (host/io/png_io.h) and 16-bit TIFF output through libtiff, so neither loads the module.
// docs/decisions.md, "Fast start".
//
// The module and the executable are built together from one tree with one compiler, so the
// interface passes C++ types; kOiioModuleInterfaceVersion guards against a stale module.
#include <array>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "host/io/image_io.h"

namespace tinviz {

// Bump whenever OiioModule changes: a module built against another version is refused.
inline constexpr int kOiioModuleInterfaceVersion = 1;

using Rgb = std::array<float, 3>;

enum class TextAlignX { Left, Right, Center };
enum class TextAlignY { Baseline, Top, Bottom, Center };

// One 8-bit RGB frame of a movie.
struct Rgb8Frame {
    int width = 0;
    int height = 0;
    std::vector<unsigned char> rgb;  // width · height · 3
};

// Drawing on one linear RGB image, with OpenImageIO's pixel rules (ImageBufAlgo): endpoints and
// box edges inclusive, anything outside the image clipped. One canvas serves a whole plot: it
// wraps the image once rather than per stroke (a plot makes thousands of strokes).
class OiioCanvas {
public:
    virtual ~OiioCanvas() = default;
    virtual void fill(const Rgb& colour) = 0;
    virtual void drawLine(int x1, int y1, int x2, int y2, const Rgb& colour, bool skip_first_point) = 0;
    virtual void drawBox(int x1, int y1, int x2, int y2, const Rgb& colour, bool filled) = 0;
    // Text in the named font (found on OpenImageIO's font path); false where no font is usable.
    virtual bool drawText(int x, int y, const std::string& text, int size, const std::string& font,
                          const Rgb& colour, TextAlignX align_x, TextAlignY align_y) = 0;
};

// Failures throw tinviz::Error with one line naming the file and what is wrong.
class OiioModule {
public:
    virtual ~OiioModule() = default;

    // A canvas that draws into `image`'s pixels; `image` must outlive it and keep its size.
    virtual std::unique_ptr<OiioCanvas> canvas(Image& image) const = 0;
    // The width in pixels of `text`, or nothing when no font is usable.
    virtual std::optional<int> textWidth(const std::string& text, int size, const std::string& font) const = 0;

    // OpenEXR, half floats, the linear values unclamped.
    virtual void writeExr(const std::string& path, const Image& image) const = 0;
    // Any format OpenImageIO reads, the first three channels (a grey image repeated).
    virtual Image readImage(const std::string& path) const = 0;

    // JPEG in memory for the viewer's previews (`quality` 1..100), and back.
    virtual std::vector<unsigned char> encodeJpeg(const Image& image, int quality) const = 0;
    virtual Image decodeJpeg(const std::vector<unsigned char>& bytes) const = 0;

    // An animated GIF, looping forever, one subimage per frame.
    virtual void writeGif(const std::string& path, const std::vector<Rgb8Frame>& frames, int fps) const = 0;
};

// The module's one exported symbol: returns its (static, never destroyed) implementation, or
// null when `interface_version` is not the one it was built with.
using OiioModuleFactory = const OiioModule* (*)(int interface_version);
inline constexpr const char* kOiioModuleFactoryName = "tinviz_oiio_module";
inline constexpr const char* kOiioModuleFileName = "libtinviz_oiio.so";
// Overrides the search (a path to the module file); tests point it at a missing file.
inline constexpr const char* kOiioModuleEnvVar = "TINVIZ_OIIO_MODULE";

// Loads the module on first call (thread-safe) and returns it; later calls return the same.
// Searched: $TINVIZ_OIIO_MODULE if set (then nothing else), else beside the executable
// (/proc/self/exe, the build tree), else ../lib/tinviz/ from it (the install layout). Throws
// Error, one line naming where it looked and why it failed, when it cannot be loaded.
const OiioModule& oiioModule();

}  // namespace tinviz
