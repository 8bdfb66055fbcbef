// libtinviz_oiio.so: the OpenImageIO side of host/oiio/oiio_module.h. Linked with OpenImageIO
// and nothing of tinviz but header-only types (Image, Error), so loading it duplicates no state.
#include "host/oiio/oiio_module.h"

#include <algorithm>
#include <array>

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/imageio.h>

#include "host/error.h"

namespace tinviz {

namespace {

namespace OIIO = OIIO_NAMESPACE;
namespace IBA = OIIO::ImageBufAlgo;

// An ImageBuf over the image's own floats: drawing writes straight into `image`.
OIIO::ImageBuf wrap(Image& image) {
    return OIIO::ImageBuf(OIIO::ImageSpec(image.width, image.height, 3, OIIO::TypeDesc::FLOAT), image.rgb.data());
}

OIIO::cspan<float> span(const Rgb& c) { return {c.data(), 3}; }

// The first three channels of `all` (nchannels per pixel); a grey image is repeated.
Image firstThree(const std::vector<float>& all, int width, int height, int nchannels) {
    Image image(width, height);
    for (std::size_t i = 0; i < std::size_t(width) * std::size_t(height); ++i)
        for (int c = 0; c < 3; ++c)
            image.rgb[i * 3 + std::size_t(c)] = all[i * std::size_t(nchannels) + std::size_t(std::min(c, nchannels - 1))];
    return image;
}

Image readAll(OIIO::ImageInput& in, const std::string& what) {
    const OIIO::ImageSpec& spec = in.spec();
    std::vector<float> all(std::size_t(spec.width) * std::size_t(spec.height) * std::size_t(spec.nchannels));
    if (!in.read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, all.data()))
        throw Error(what + ": cannot read image: " + in.geterror());
    return firstThree(all, spec.width, spec.height, spec.nchannels);
}

IBA::TextAlignX alignX(TextAlignX a) {
    switch (a) {
        case TextAlignX::Right: return IBA::TextAlignX::Right;
        case TextAlignX::Center: return IBA::TextAlignX::Center;
        case TextAlignX::Left: break;
    }
    return IBA::TextAlignX::Left;
}

IBA::TextAlignY alignY(TextAlignY a) {
    switch (a) {
        case TextAlignY::Top: return IBA::TextAlignY::Top;
        case TextAlignY::Bottom: return IBA::TextAlignY::Bottom;
        case TextAlignY::Center: return IBA::TextAlignY::Center;
        case TextAlignY::Baseline: break;
    }
    return IBA::TextAlignY::Baseline;
}

class OiioCanvasImpl final : public OiioCanvas {
public:
    explicit OiioCanvasImpl(Image& image) : buf_(wrap(image)) {}

    void fill(const Rgb& colour) override { IBA::fill(buf_, span(colour)); }

    void drawLine(int x1, int y1, int x2, int y2, const Rgb& colour, bool skip_first_point) override {
        IBA::render_line(buf_, x1, y1, x2, y2, span(colour), skip_first_point);
    }

    void drawBox(int x1, int y1, int x2, int y2, const Rgb& colour, bool filled) override {
        IBA::render_box(buf_, x1, y1, x2, y2, span(colour), filled);
    }

    bool drawText(int x, int y, const std::string& text, int size, const std::string& font, const Rgb& colour,
                  TextAlignX align_x, TextAlignY align_y) override {
        return IBA::render_text(buf_, x, y, text, size, font, span(colour), alignX(align_x), alignY(align_y));
    }

private:
    OIIO::ImageBuf buf_;
};

class OiioModuleImpl final : public OiioModule {
public:
    std::unique_ptr<OiioCanvas> canvas(Image& image) const override { return std::make_unique<OiioCanvasImpl>(image); }

    std::optional<int> textWidth(const std::string& text, int size, const std::string& font) const override {
        const OIIO::ROI r = IBA::text_size(text, size, font);
        if (!r.defined()) return std::nullopt;
        return r.width();
    }

    void writeExr(const std::string& path, const Image& image) const override {
        auto out = OIIO::ImageOutput::create("openexr");
        if (!out) throw Error(path + ": cannot create an openexr writer: " + OIIO::geterror());
        const OIIO::ImageSpec spec(image.width, image.height, 3, OIIO::TypeDesc::HALF);
        if (!out->open(path, spec) || !out->write_image(OIIO::TypeDesc::FLOAT, image.rgb.data()) || !out->close())
            throw Error(path + ": cannot write image: " + out->geterror());
    }

    Image readImage(const std::string& path) const override {
        auto in = OIIO::ImageInput::open(path);
        if (!in) throw Error(path + ": cannot read image: " + OIIO::geterror());
        return readAll(*in, path);
    }

    std::vector<unsigned char> encodeJpeg(const Image& image, int quality) const override {
        std::vector<unsigned char> bytes;
        OIIO::Filesystem::IOVecOutput memory(bytes);
        auto out = OIIO::ImageOutput::create("jpeg");
        if (!out) throw Error("cannot create a jpeg encoder: " + OIIO::geterror());
        OIIO::ImageSpec spec(image.width, image.height, 3, OIIO::TypeDesc::UINT8);
        spec.attribute("CompressionQuality", std::clamp(quality, 1, 100));
        // Rounded to 8 bits here: cheaper than OpenImageIO's float conversion, the same values.
        std::vector<unsigned char> pixels(image.rgb.size());
        for (std::size_t i = 0; i < pixels.size(); ++i)
            pixels[i] = static_cast<unsigned char>(std::clamp(image.rgb[i], 0.0f, 1.0f) * 255.0f + 0.5f);
        out->set_ioproxy(&memory);
        if (!out->open("memory.jpeg", spec) || !out->write_image(OIIO::TypeDesc::UINT8, pixels.data()) ||
            !out->close())
            throw Error("cannot encode a jpeg image: " + out->geterror());
        return bytes;
    }

    Image decodeJpeg(const std::vector<unsigned char>& bytes) const override {
        OIIO::Filesystem::IOMemReader memory(bytes.data(), bytes.size());
        auto in = OIIO::ImageInput::create("jpeg");
        if (!in) throw Error("cannot create a jpeg decoder: " + OIIO::geterror());
        in->set_ioproxy(&memory);
        OIIO::ImageSpec spec;
        if (!in->open("memory", spec)) throw Error("cannot decode a jpeg image: " + in->geterror());
        return readAll(*in, "jpeg image");
    }

    void writeGif(const std::string& path, const std::vector<Rgb8Frame>& frames, int fps) const override {
        if (frames.empty()) throw Error(path + ": a GIF needs at least one frame");
        auto out = OIIO::ImageOutput::create("gif");
        if (!out) throw Error(path + ": OpenImageIO has no GIF writer");
        std::vector<OIIO::ImageSpec> specs;
        for (const Rgb8Frame& frame : frames) {
            OIIO::ImageSpec spec(frame.width, frame.height, 3, OIIO::TypeDesc::UINT8);
            spec.attribute("FramesPerSecond", OIIO::TypeRational, std::array<int, 2>{fps, 1}.data());
            spec.attribute("gif:LoopCount", 0);
            specs.push_back(spec);
        }
        bool ok = out->open(path, int(specs.size()), specs.data());
        for (std::size_t n = 0; ok && n < frames.size(); ++n) {
            if (n > 0) ok = out->open(path, specs[n], OIIO::ImageOutput::AppendSubimage);
            ok = ok && out->write_image(OIIO::TypeDesc::UINT8, frames[n].rgb.data());
        }
        if (!ok || !out->close()) throw Error(path + ": cannot write the GIF: " + out->geterror());
    }
};

}  // namespace

}  // namespace tinviz

extern "C" __attribute__((visibility("default"))) const tinviz::OiioModule* tinviz_oiio_module(int interface_version) {
    static const tinviz::OiioModuleImpl module;
    return interface_version == tinviz::kOiioModuleInterfaceVersion ? &module : nullptr;
}
