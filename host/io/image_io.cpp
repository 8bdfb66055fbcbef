#include "host/io/image_io.h"

#include <algorithm>
#include <filesystem>
#include <system_error>
#include <unistd.h>

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>
#include <fmt/format.h>

#include "host/error.h"

namespace tinviz {

namespace fs = std::filesystem;
namespace OIIO = OIIO_NAMESPACE;

Image mosaic(const std::vector<const Image*>& views, const std::vector<std::string>& labels) {
    if (views.empty()) return {};
    const int n = int(views.size());
    const int columns = n <= 4 ? n : (n + 1) / 2;
    const int rows = (n + columns - 1) / columns;
    const int gap = 4;  // a dark-grey gutter keeps black backgrounds of neighbours apart
    const int w = views[0]->width, h = views[0]->height;
    Image out(columns * w + (columns - 1) * gap, rows * h + (rows - 1) * gap);
    std::fill(out.rgb.begin(), out.rgb.end(), 0.25f);
    for (int v = 0; v < n; ++v) {
        const int ox = (v % columns) * (w + gap), oy = (v / columns) * (h + gap);
        for (int y = 0; y < h; ++y)
            std::copy_n(views[v]->pixel(0, y), std::size_t(w) * 3, out.pixel(ox, oy + y));
    }
    // Labels are a convenience: without a usable font the mosaic is still complete.
    OIIO::ImageBuf buf(OIIO::ImageSpec(out.width, out.height, 3, OIIO::TypeDesc::FLOAT), out.rgb.data());
    const int font_px = std::clamp(h / 20, 10, 32);
    for (int v = 0; v < n && v < int(labels.size()); ++v) {
        const int ox = (v % columns) * (w + gap), oy = (v / columns) * (h + gap);
        const float white[3] = {1, 1, 1};
        OIIO::ImageBufAlgo::render_text(buf, ox + font_px / 2, oy + font_px + font_px / 4, labels[v],
                                        font_px, "DejaVuSans", white);
    }
    return out;
}

namespace {

void writeOne(const std::string& path, const std::string& tmp, const Image& image) {
    std::string ext = fs::path(path).extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    OIIO::TypeDesc type = OIIO::TypeDesc::UINT8;
    std::string format;
    if (ext == ".png") format = "png";
    else if (ext == ".tif" || ext == ".tiff") format = "tiff", type = OIIO::TypeDesc::UINT16;
    else if (ext == ".exr") format = "openexr", type = OIIO::TypeDesc::HALF;
    else throw Error(path + ": unsupported image extension (use .png, .tif or .exr)");

    auto out = OIIO::ImageOutput::create(format);
    if (!out) throw Error(path + ": cannot create a " + format + " writer: " + OIIO::geterror());
    OIIO::ImageSpec spec(image.width, image.height, 3, type);
    // Display-referred formats get clamped values; EXR keeps the linear floats.
    std::vector<float> clamped = image.rgb;
    if (format != "openexr")
        for (float& v : clamped) v = std::clamp(v, 0.0f, 1.0f);
    if (!out->open(tmp, spec) || !out->write_image(OIIO::TypeDesc::FLOAT, clamped.data()) || !out->close())
        throw Error(path + ": cannot write image: " + out->geterror());
}

}  // namespace

void writeImagesAtomically(const std::vector<std::pair<std::string, const Image*>>& files) {
    std::vector<std::string> temps;
    auto cleanup = [&] {
        std::error_code ec;
        for (const auto& t : temps) fs::remove(t, ec);
    };
    try {
        for (const auto& [path, image] : files) {
            const fs::path p(path);
            // The temporary keeps the folder (rename stays atomic) and is hidden from globs.
            const std::string tmp =
                (p.parent_path() / fmt::format(".{}.tmp-{}", p.filename().string(), getpid())).string();
            temps.push_back(tmp);
            writeOne(path, tmp, *image);
        }
        for (std::size_t i = 0; i < files.size(); ++i) {
            std::error_code ec;
            fs::rename(temps[i], files[i].first, ec);
            if (ec) throw Error(files[i].first + ": cannot rename the written image into place: " + ec.message());
        }
    } catch (...) {
        cleanup();
        throw;
    }
}

std::vector<unsigned char> encodeImage(const Image& image, ImageEncoding encoding, int jpeg_quality) {
    const char* format = encoding == ImageEncoding::Png ? "png" : "jpeg";
    std::vector<unsigned char> bytes;
    OIIO::Filesystem::IOVecOutput memory(bytes);
    auto out = OIIO::ImageOutput::create(format);
    if (!out) throw Error(std::string("cannot create a ") + format + " encoder: " + OIIO::geterror());
    OIIO::ImageSpec spec(image.width, image.height, 3, OIIO::TypeDesc::UINT8);
    if (encoding == ImageEncoding::Jpeg) spec.attribute("CompressionQuality", std::clamp(jpeg_quality, 1, 100));
    // Speed over size: the viewer encodes every full frame while the user waits. zlib level 1
    // with the "sub" filter only takes 11 ms for a 512² frame against 27 ms at OIIO's default
    // settings, for files 5 % larger (docs/decisions.md).
    if (encoding == ImageEncoding::Png) {
        spec.attribute("png:compressionLevel", 1);
        spec.attribute("png:filter", 16);  // PNG_FILTER_SUB
    }
    // Rounded to 8 bits here: cheaper than OIIO's float conversion, and the same values.
    std::vector<unsigned char> pixels(image.rgb.size());
    for (std::size_t i = 0; i < pixels.size(); ++i)
        pixels[i] = static_cast<unsigned char>(std::clamp(image.rgb[i], 0.0f, 1.0f) * 255.0f + 0.5f);
    out->set_ioproxy(&memory);
    if (!out->open("memory." + std::string(format), spec) || !out->write_image(OIIO::TypeDesc::UINT8, pixels.data()) ||
        !out->close())
        throw Error(std::string("cannot encode a ") + format + " image: " + out->geterror());
    return bytes;
}

Image decodeImage(const std::vector<unsigned char>& bytes) {
    OIIO::Filesystem::IOMemReader memory(bytes.data(), bytes.size());
    auto in = OIIO::ImageInput::create("png");
    if (bytes.size() >= 2 && bytes[0] == 0xFF && bytes[1] == 0xD8) in = OIIO::ImageInput::create("jpeg");
    if (!in) throw Error("cannot create an image decoder: " + OIIO::geterror());
    in->set_ioproxy(&memory);
    OIIO::ImageSpec spec;
    if (!in->open("memory", spec)) throw Error("cannot decode image: " + in->geterror());
    Image image(spec.width, spec.height);
    std::vector<float> all(std::size_t(spec.width) * spec.height * spec.nchannels);
    if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, all.data()))
        throw Error("cannot decode image: " + in->geterror());
    for (std::size_t i = 0; i < std::size_t(spec.width) * spec.height; ++i)
        for (int c = 0; c < 3; ++c)
            image.rgb[i * 3 + c] = all[i * spec.nchannels + std::min(c, spec.nchannels - 1)];
    return image;
}

Image readImage(const std::string& path) {
    auto in = OIIO::ImageInput::open(path);
    if (!in) throw Error(path + ": cannot read image: " + OIIO::geterror());
    const auto& spec = in->spec();
    Image image(spec.width, spec.height);
    std::vector<float> all(std::size_t(spec.width) * spec.height * spec.nchannels);
    if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, all.data()))
        throw Error(path + ": cannot read image: " + in->geterror());
    for (std::size_t i = 0; i < std::size_t(spec.width) * spec.height; ++i)
        for (int c = 0; c < 3; ++c)
            image.rgb[i * 3 + c] = all[i * spec.nchannels + std::min(c, spec.nchannels - 1)];
    return image;
}

}  // namespace tinviz
