// The libpng code (host/io/png_io) that render, animate and the viewer write PNGs with, checked
// against itself and against OpenImageIO's reader and writer.
#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <random>

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include "host/error.h"
#include "host/io/image_io.h"
#include "host/io/png_io.h"
#include "tests/support/test_cli.h"

namespace {

namespace fs = std::filesystem;
namespace OIIO = OIIO_NAMESPACE;
using namespace tinviz;

// An image whose every component is k/255 for a random byte k, so that 8 bits hold it exactly.
Image randomImage(int width, int height, std::vector<unsigned char>& bytes, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> byte(0, 255);
    Image image(width, height);
    bytes.resize(image.rgb.size());
    for (std::size_t i = 0; i < bytes.size(); ++i) {
        bytes[i] = static_cast<unsigned char>(byte(rng));
        image.rgb[i] = float(bytes[i]) / 255.0f;
    }
    return image;
}

std::vector<unsigned char> toBytes(const Image& image) {
    std::vector<unsigned char> bytes(image.rgb.size());
    for (std::size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<unsigned char>(image.rgb[i] * 255.0f + 0.5f);
    return bytes;
}

TEST(PngIo, WrittenFileRoundTripsEightBitRgbExactly) {
    const fs::path dir = test::scratchDir("png_io", "file");
    std::vector<unsigned char> bytes;
    const Image image = randomImage(37, 23, bytes, 1);  // odd sizes: no row padding assumed
    const fs::path path = dir / "random.png";
    writeImagesAtomically({{path.string(), &image}});

    const Image back = readImage(path.string());
    ASSERT_EQ(back.width, 37);
    ASSERT_EQ(back.height, 23);
    EXPECT_EQ(toBytes(back), bytes);

    // A second opinion: OpenImageIO reads the same bytes from the file libpng wrote.
    auto in = OIIO::ImageInput::open(path.string());
    ASSERT_TRUE(in) << OIIO::geterror();
    ASSERT_EQ(in->spec().nchannels, 3);
    std::vector<unsigned char> oiio(bytes.size());
    ASSERT_TRUE(in->read_image(0, 0, 0, 3, OIIO::TypeDesc::UINT8, oiio.data()));
    EXPECT_EQ(oiio, bytes);
}

TEST(PngIo, ValuesOutsideTheUnitRangeAreClamped) {
    const fs::path dir = test::scratchDir("png_io", "clamp");
    Image image(2, 1);
    image.rgb = {-0.5f, 0.0f, 0.5f, 1.0f, 1.5f, 1e9f};
    const fs::path path = dir / "clamped.png";
    writeImagesAtomically({{path.string(), &image}});
    EXPECT_EQ(toBytes(readImage(path.string())), (std::vector<unsigned char>{0, 0, 128, 255, 255, 255}));
}

TEST(PngIo, EncodedBytesRoundTripAndOpenImageIoAgrees) {
    std::vector<unsigned char> bytes;
    const Image image = randomImage(64, 48, bytes, 2);
    const std::vector<unsigned char> png = encodeImage(image, ImageEncoding::Png);
    ASSERT_TRUE(looksLikePng(png));
    EXPECT_EQ(toBytes(decodeImage(png)), bytes);
    // libpng's default compression decodes to the same pixels.
    const std::vector<unsigned char> smaller = encodePngRgb8(bytes.data(), 64, 48, PngCompression::Default);
    EXPECT_EQ(toBytes(decodeImage(smaller)), bytes);

    OIIO::Filesystem::IOMemReader memory(png.data(), png.size());
    auto in = OIIO::ImageInput::create("png");
    ASSERT_TRUE(in);
    in->set_ioproxy(&memory);
    OIIO::ImageSpec spec;
    ASSERT_TRUE(in->open("memory.png", spec)) << in->geterror();
    std::vector<unsigned char> oiio(bytes.size());
    ASSERT_TRUE(in->read_image(0, 0, 0, 3, OIIO::TypeDesc::UINT8, oiio.data()));
    EXPECT_EQ(oiio, bytes);
}

TEST(PngIo, ReadsWhatOpenImageIoWritesIncludingSixteenBitGrey) {
    const fs::path dir = test::scratchDir("png_io", "oiio");
    const int w = 9, h = 5;
    std::vector<std::uint16_t> grey(std::size_t(w) * h);
    for (std::size_t i = 0; i < grey.size(); ++i) grey[i] = std::uint16_t(i * 7919 % 65536);
    const fs::path path = dir / "grey16.png";
    auto out = OIIO::ImageOutput::create(path.string());
    ASSERT_TRUE(out);
    ASSERT_TRUE(out->open(path.string(), OIIO::ImageSpec(w, h, 1, OIIO::TypeDesc::UINT16)));
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::UINT16, grey.data()));
    ASSERT_TRUE(out->close());

    const PngPixels png = readPng(path.string());
    EXPECT_EQ(png.width, w);
    EXPECT_EQ(png.height, h);
    EXPECT_EQ(png.channels, 1);
    EXPECT_EQ(png.bit_depth, 16);
    EXPECT_EQ(png.samples, grey);
}

TEST(PngIo, DamagedInputIsOneClearError) {
    const fs::path dir = test::scratchDir("png_io", "damaged");
    std::ofstream(dir / "text.png") << "not a PNG\n";
    try {
        readPng((dir / "text.png").string());
        FAIL() << "read a text file as a PNG";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("not a readable image"), std::string::npos) << e.what();
        EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos) << e.what();
    }

    std::vector<unsigned char> bytes;
    const Image image = randomImage(32, 32, bytes, 3);
    std::vector<unsigned char> png = encodeImage(image, ImageEncoding::Png);
    png.resize(png.size() / 2);  // the header survives, the image data does not
    try {
        decodePng(png);
        FAIL() << "decoded half a PNG";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("truncated or corrupt"), std::string::npos) << e.what();
    }
}

}  // namespace
