// Tests of the confocal stack loader and the TIFF writers: the real stacks in shared/data,
// round trips of synthetic stacks in every layout tinviz reads, and every kind of bad input.
#include <gtest/gtest.h>
#include <png.h>
#include <sys/resource.h>
#include <tiffio.h>

#include <OpenImageIO/imageio.h>
#include <fmt/format.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <cmath>
#include <filesystem>
#include <limits>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include "tests/support/test_volumes.h"
#include "host/error.h"
#include "host/io/stack_loader.h"
#include "host/io/tiff_writer.h"
#include "host/io/volume.h"

namespace tinviz {
namespace {

namespace fs = std::filesystem;

const fs::path kData = TINVIZ_SHARED_DATA_DIR;

// A fresh folder of this test's own under the build's test-tmp folder.
fs::path testDir() {
    const auto* info = testing::UnitTest::GetInstance()->current_test_info();
    const fs::path dir = fs::path(TINVIZ_TEST_TMP_DIR) / "loader_test" /
                         (std::string(info->test_suite_name()) + "." + info->name());
    fs::remove_all(dir);
    fs::create_directories(dir);
    return dir;
}

std::string requireData(const std::string& name) {
    const fs::path path = kData / name;
    return fs::exists(path) ? path.string() : std::string();
}

// Every voxel value tells its channel and position, so a swapped channel, section or row
// cannot go unnoticed.
std::uint16_t patternValue(SampleType type, int c, int x, int y, int z) {
    if (type == SampleType::UInt8) return std::uint16_t((c * 40 + x + 3 * y + 5 * z) % 256);
    return std::uint16_t(1000 * (c + 1) + x + 10 * y + 100 * z);
}

Volume patternVolume(std::array<int, 3> size, int channels, SampleType type,
                     std::array<double, 3> spacing = {0.2, 0.3, 1.5}) {
    return test::makeVolume(size, spacing, channels,
                            [type](int c, int x, int y, int z) { return patternValue(type, c, x, y, z); }, type);
}

void expectSameVoxels(const Volume& expected, const Volume& actual) {
    ASSERT_EQ(expected.size, actual.size);
    ASSERT_EQ(expected.channels.size(), actual.channels.size());
    EXPECT_EQ(expected.sample_type, actual.sample_type);
    for (std::size_t c = 0; c < expected.channels.size(); ++c)
        EXPECT_TRUE(expected.channels[c].voxels == actual.channels[c].voxels) << "channel " << c;
}

void expectSpacing(const Volume& volume, std::array<double, 3> spacing, double tolerance = 1e-5) {
    for (int axis = 0; axis < 3; ++axis)
        EXPECT_NEAR(volume.spacing_um[axis], spacing[axis], tolerance) << "axis " << axis;
}

// One page for writeRawTiff; `data` holds the samples in host byte order.
struct RawPage {
    std::uint32_t width = 0, height = 0;
    std::uint16_t bits = 16, sample_format = SAMPLEFORMAT_UINT, samples = 1;
    std::uint16_t photometric = PHOTOMETRIC_MINISBLACK;
    std::uint16_t compression = COMPRESSION_NONE, predictor = 1;
    std::uint32_t tile = 0;            // tile edge; 0 writes strips
    std::uint32_t rows_per_strip = 0;  // 0: one strip per page
    bool reduced = false;              // a thumbnail (NewSubfileType = reduced image)
    std::string description;
    std::optional<std::pair<float, std::uint16_t>> resolution;  // pixels per unit, unit
    std::vector<unsigned char> data;
};

std::vector<unsigned char> bytesOf(const std::vector<std::uint16_t>& samples) {
    std::vector<unsigned char> bytes(samples.size() * 2);
    std::memcpy(bytes.data(), samples.data(), bytes.size());
    return bytes;
}

RawPage rawPage16(std::uint32_t width, std::uint32_t height, std::uint16_t first_value) {
    RawPage page;
    page.width = width;
    page.height = height;
    std::vector<std::uint16_t> samples(std::size_t(width) * height);
    for (std::size_t i = 0; i < samples.size(); ++i) samples[i] = std::uint16_t(first_value + i);
    page.data = bytesOf(samples);
    return page;
}

// Writes pages with libtiff directly, as other software would; mode "wb" writes big-endian.
void writeRawTiff(const fs::path& path, const std::vector<RawPage>& pages, const char* mode = "w") {
    TIFF* tif = TIFFOpen(path.c_str(), mode);
    ASSERT_NE(tif, nullptr);
    for (const RawPage& page : pages) {
        TIFFSetField(tif, TIFFTAG_IMAGEWIDTH, page.width);
        TIFFSetField(tif, TIFFTAG_IMAGELENGTH, page.height);
        TIFFSetField(tif, TIFFTAG_BITSPERSAMPLE, page.bits);
        TIFFSetField(tif, TIFFTAG_SAMPLESPERPIXEL, page.samples);
        TIFFSetField(tif, TIFFTAG_SAMPLEFORMAT, page.sample_format);
        TIFFSetField(tif, TIFFTAG_PHOTOMETRIC, page.photometric);
        TIFFSetField(tif, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
        TIFFSetField(tif, TIFFTAG_COMPRESSION, page.compression);
        if (page.predictor != 1) TIFFSetField(tif, TIFFTAG_PREDICTOR, page.predictor);
        if (page.reduced) TIFFSetField(tif, TIFFTAG_SUBFILETYPE, FILETYPE_REDUCEDIMAGE);
        if (!page.description.empty())
            TIFFSetField(tif, TIFFTAG_IMAGEDESCRIPTION, page.description.c_str());
        if (page.resolution) {
            TIFFSetField(tif, TIFFTAG_XRESOLUTION, page.resolution->first);
            TIFFSetField(tif, TIFFTAG_YRESOLUTION, page.resolution->first);
            TIFFSetField(tif, TIFFTAG_RESOLUTIONUNIT, page.resolution->second);
        }
        std::vector<std::uint16_t> colours;
        if (page.photometric == PHOTOMETRIC_PALETTE) {
            // A green LUT: expanding it to RGB would give 0 in red and blue.
            const std::size_t entries = std::size_t(1) << page.bits;
            colours.assign(entries * 3, 0);
            for (std::size_t i = 0; i < entries; ++i)
                colours[entries + i] = std::uint16_t(i * 65535 / (entries - 1));
            TIFFSetField(tif, TIFFTAG_COLORMAP, colours.data(), colours.data() + entries,
                         colours.data() + 2 * entries);
        }
        const std::size_t row_bytes = (std::size_t(page.width) * page.samples * page.bits + 7) / 8;
        std::vector<unsigned char> data = page.data;  // libtiff swabs its input in place
        if (page.tile) {
            TIFFSetField(tif, TIFFTAG_TILEWIDTH, page.tile);
            TIFFSetField(tif, TIFFTAG_TILELENGTH, page.tile);
            const std::size_t sample_bytes = page.bits / 8u;
            std::vector<unsigned char> tile(std::size_t(page.tile) * page.tile * sample_bytes);
            for (std::uint32_t y0 = 0; y0 < page.height; y0 += page.tile) {
                for (std::uint32_t x0 = 0; x0 < page.width; x0 += page.tile) {
                    std::fill(tile.begin(), tile.end(), 0);
                    for (std::uint32_t y = y0; y < std::min(page.height, y0 + page.tile); ++y) {
                        const std::size_t columns = std::min(page.width, x0 + page.tile) - x0;
                        std::memcpy(tile.data() + (y - y0) * page.tile * sample_bytes,
                                    data.data() + y * row_bytes + x0 * sample_bytes,
                                    columns * sample_bytes);
                    }
                    ASSERT_GE(TIFFWriteEncodedTile(tif, TIFFComputeTile(tif, x0, y0, 0, 0),
                                                   tile.data(), tmsize_t(tile.size())),
                              0);
                }
            }
        } else {
            const std::uint32_t rows = page.rows_per_strip ? page.rows_per_strip : page.height;
            TIFFSetField(tif, TIFFTAG_ROWSPERSTRIP, rows);
            for (std::uint32_t y0 = 0, strip = 0; y0 < page.height; y0 += rows, ++strip) {
                const std::size_t strip_rows = std::min(rows, page.height - y0);
                ASSERT_GE(TIFFWriteEncodedStrip(tif, strip, data.data() + y0 * row_bytes,
                                                tmsize_t(strip_rows * row_bytes)),
                          0);
            }
        }
        ASSERT_TRUE(TIFFWriteDirectory(tif));
    }
    TIFFClose(tif);
}

// A little-endian TIFF built by hand, every IFD ahead of the pixels as ImageJ lays files out;
// it can claim whatever the tests need. Strip offsets count from the start of `pixels`.
struct HandmadeIfd {
    HandmadeIfd(std::uint32_t w, std::uint32_t h, std::uint16_t b, std::uint32_t offset, std::uint32_t bytes)
        : width(w), height(h), bits(b), strip_offset(offset), strip_bytes(bytes) {}
    std::uint32_t width = 0, height = 0;
    std::uint16_t bits = 16;
    std::uint32_t strip_offset = 0, strip_bytes = 0;  // the offset relative to the pixel data
    std::uint16_t compression = COMPRESSION_NONE;
    std::optional<std::uint32_t> absolute_strip_offset;  // instead, from the file's start
};

void writeHandmadeTiff(const fs::path& path, const std::vector<HandmadeIfd>& ifds,
                       const std::string& description, const std::vector<unsigned char>& pixels) {
    std::vector<unsigned char> file{'I', 'I', 42, 0};
    const auto put16 = [&](std::uint16_t v) {
        file.push_back(std::uint8_t(v));
        file.push_back(std::uint8_t(v >> 8));
    };
    const auto put32 = [&](std::uint32_t v) {
        put16(std::uint16_t(v));
        put16(std::uint16_t(v >> 16));
    };
    const std::uint32_t description_size = std::uint32_t(description.size() + 1);
    const auto entries = [&](std::size_t i) { return i == 0 && !description.empty() ? 10u : 9u; };
    std::uint32_t end_of_ifds = 8;
    for (std::size_t i = 0; i < ifds.size(); ++i) end_of_ifds += 2 + 12 * entries(i) + 4;
    const std::uint32_t description_offset = end_of_ifds;
    const std::uint32_t pixel_offset =
        (description_offset + (description.empty() ? 0 : description_size) + 1) & ~1u;
    put32(8);
    std::uint32_t ifd_offset = 8;
    for (std::size_t i = 0; i < ifds.size(); ++i) {
        const HandmadeIfd& ifd = ifds[i];
        const auto entry = [&](std::uint16_t tag, std::uint16_t type, std::uint32_t value) {
            put16(tag);
            put16(type);
            put32(1);
            if (type == 3) {
                put16(std::uint16_t(value));
                put16(0);
            } else {
                put32(value);
            }
        };
        put16(std::uint16_t(entries(i)));
        entry(256, 4, ifd.width);
        entry(257, 4, ifd.height);
        entry(258, 3, ifd.bits);
        entry(259, 3, ifd.compression);
        entry(262, 3, 1);
        if (i == 0 && !description.empty()) {
            put16(270);
            put16(2);
            put32(description_size);
            put32(description_offset);
        }
        entry(273, 4, ifd.absolute_strip_offset.value_or(pixel_offset + ifd.strip_offset));
        entry(277, 3, 1);
        entry(278, 4, ifd.height);
        entry(279, 4, ifd.strip_bytes);
        ifd_offset += 2 + 12 * entries(i) + 4;
        put32(i + 1 < ifds.size() ? ifd_offset : 0);
    }
    if (!description.empty()) file.insert(file.end(), description.begin(), description.end() + 1);
    file.resize(pixel_offset, 0);
    file.insert(file.end(), pixels.begin(), pixels.end());
    std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(file.data()),
                                                std::streamsize(file.size()));
}

void writePng(const fs::path& path, int width, int height, const std::vector<std::uint16_t>& samples) {
    auto out = OIIO::ImageOutput::create(path.string());
    ASSERT_TRUE(out);
    ASSERT_TRUE(out->open(path.string(), OIIO::ImageSpec(width, height, 1, OIIO::TypeDesc::UINT16)));
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::UINT16, samples.data()));
    ASSERT_TRUE(out->close());
}

void truncateToHalf(const fs::path& path) {
    fs::resize_file(path, fs::file_size(path) / 2);
}

// Loads, expecting a tinviz::Error of one line that starts with `path` and contains
// `phrase`, and that libtiff printed nothing by itself.
void expectLoadError(const std::vector<std::string>& inputs, const std::string& path,
                     const std::string& phrase, const LoadOptions& options = {}) {
    testing::internal::CaptureStderr();
    std::string message;
    try {
        loadStacks(inputs, options);
    } catch (const Error& error) {
        message = error.what();
    }
    const std::string printed = testing::internal::GetCapturedStderr();
    ASSERT_FALSE(message.empty()) << "no tinviz::Error for " << path;
    EXPECT_EQ(message.rfind(path + ": ", 0), 0u) << message;
    EXPECT_NE(message.find(phrase), std::string::npos) << message;
    EXPECT_EQ(message.find('\n'), std::string::npos) << message;
    EXPECT_EQ(printed, "");
}

// ---- The real stacks ------------------------------------------------------------------

TEST(RealData, SpindleHyperstackHasThreeChannelsAtFullDepth) {
    const std::string path = requireData("mesc-spindle-3ch.tif");
    if (path.empty()) GTEST_SKIP() << "shared/data/mesc-spindle-3ch.tif is absent";
    testing::internal::CaptureStderr();
    const LoadedStacks loaded = loadStacks({path});
    EXPECT_EQ(testing::internal::GetCapturedStderr(), "") << "libtiff must not print";
    const Volume& volume = loaded.volume;
    EXPECT_EQ(volume.size, (std::array<int, 3>{100, 100, 40}));
    EXPECT_EQ(volume.sample_type, SampleType::UInt16);
    ASSERT_EQ(volume.channels.size(), 3u);
    expectSpacing(volume, {0.22495, 0.22495, 0.5}, 1e-4);
    ASSERT_EQ(loaded.inputs.size(), 1u);
    EXPECT_EQ(loaded.inputs[0].format, "imagej-hyperstack");
    EXPECT_EQ(loaded.inputs[0].channel_count, 3);
    EXPECT_TRUE(loaded.inputs[0].spacing_from_file);
    EXPECT_EQ(volume.channels[0].name, "mesc-spindle-3ch:c0");
    EXPECT_EQ(volume.channels[2].name, "mesc-spindle-3ch:c2");
    const std::array<std::uint32_t, 3> min{612, 498, 545}, max{7361, 5840, 8256};
    const std::array<double, 3> mean{1370, 877, 988};
    for (int c = 0; c < 3; ++c) {
        const ChannelStats stats = channelStats(volume, c);
        EXPECT_EQ(stats.min, min[c]) << "channel " << c;
        EXPECT_EQ(stats.max, max[c]) << "channel " << c;
        EXPECT_NEAR(stats.mean, mean[c], 1.0) << "channel " << c;
    }
}

TEST(RealData, ColocPaletteFilesGiveTheirIndicesAsTwoChannels) {
    const std::string green = requireData("coloc-green.tif"), red = requireData("coloc-red.tif");
    if (green.empty() || red.empty()) GTEST_SKIP() << "shared/data/coloc-*.tif are absent";
    const LoadedStacks loaded = loadStacks({green, red});
    const Volume& volume = loaded.volume;
    EXPECT_EQ(volume.size, (std::array<int, 3>{172, 152, 33}));
    EXPECT_EQ(volume.sample_type, SampleType::UInt8);
    ASSERT_EQ(volume.channels.size(), 2u);
    EXPECT_EQ(volume.channels[0].name, "coloc-green");
    EXPECT_EQ(volume.channels[1].name, "coloc-red");
    expectSpacing(volume, {0.3282, 0.3282, 0.64609}, 1e-4);
    // Indices, not colours: an RGB expansion through the LUT would change these means.
    const std::array<double, 2> mean{11.7, 9.0};
    for (int c = 0; c < 2; ++c) {
        const ChannelStats stats = channelStats(volume, c);
        EXPECT_EQ(stats.min, 0u);
        EXPECT_EQ(stats.max, 255u);
        EXPECT_NEAR(stats.mean, mean[c], 0.1) << "channel " << c;
    }
}

TEST(RealData, TruncatedCopyOfTheSpindleIsRefused) {
    const std::string source = requireData("mesc-spindle-3ch.tif");
    if (source.empty()) GTEST_SKIP() << "shared/data/mesc-spindle-3ch.tif is absent";
    const fs::path path = testDir() / "spindle-half.tif";
    fs::copy_file(source, path);
    fs::permissions(path, fs::perms::owner_read | fs::perms::owner_write);
    truncateToHalf(path);
    expectLoadError({path.string()}, path.string(), "truncated");
}

// ---- ImageJ hyperstacks -----------------------------------------------------------------

TEST(ImageJ, SixteenBitFourChannelsRoundTrip) {
    const fs::path path = testDir() / "four.tif";
    const Volume volume = patternVolume({9, 7, 5}, 4, SampleType::UInt16, {0.1, 0.1, 0.8});
    writeImageJHyperstack(volume, path.string());
    const LoadedStacks loaded = loadStacks({path.string()});
    expectSameVoxels(volume, loaded.volume);
    expectSpacing(loaded.volume, {0.1, 0.1, 0.8});
    EXPECT_EQ(loaded.inputs[0].format, "imagej-hyperstack");
    EXPECT_EQ(loaded.inputs[0].channel_count, 4);
    EXPECT_EQ(loaded.volume.channels[3].name, "four:c3");
    EXPECT_EQ(loaded.volume.at(2, 4, 3, 1), 3000 + 4 + 30 + 100);
}

TEST(ImageJ, EightBitFiveChannelsRoundTrip) {
    const fs::path path = testDir() / "five.tif";
    const Volume volume = patternVolume({6, 8, 4}, 5, SampleType::UInt8, {0.5, 0.25, 2.0});
    writeImageJHyperstack(volume, path.string());
    const LoadedStacks loaded = loadStacks({path.string()});
    expectSameVoxels(volume, loaded.volume);
    expectSpacing(loaded.volume, {0.5, 0.25, 2.0});
    EXPECT_EQ(loaded.volume.at(4, 1, 2, 3), (4 * 40 + 1 + 6 + 15) % 256);
}

TEST(ImageJ, SingleChannelStackRoundTrip) {
    const fs::path path = testDir() / "single.tif";
    const Volume volume = patternVolume({5, 4, 3}, 1, SampleType::UInt16);
    writeImageJHyperstack(volume, path.string());
    const LoadedStacks loaded = loadStacks({path.string()});
    expectSameVoxels(volume, loaded.volume);
    expectSpacing(loaded.volume, volume.spacing_um);
    EXPECT_EQ(loaded.volume.channels[0].name, "single");
    EXPECT_TRUE(loaded.inputs[0].spacing_from_file);
}

// ImageJ pages for channels=2 slices=3 frames=2; `page_of` gives the page of (c, z, t).
std::vector<RawPage> imagejPages(const std::string& description,
                                 int (*page_of)(int c, int z, int t)) {
    std::vector<RawPage> pages(12);
    for (int t = 0; t < 2; ++t)
        for (int z = 0; z < 3; ++z)
            for (int c = 0; c < 2; ++c)
                pages[std::size_t(page_of(c, z, t))] =
                    rawPage16(4, 3, std::uint16_t(1000 * c + 100 * z + 10000 * t));
    pages[0].description = description;
    pages[0].resolution = {{10.0f, RESUNIT_NONE}};
    return pages;
}

TEST(ImageJ, LoadsTheFirstTimePointInChannelFastestOrder) {
    const fs::path path = testDir() / "timelapse.tif";
    writeRawTiff(path, imagejPages("ImageJ=1.54f\nimages=12\nchannels=2\nslices=3\nframes=2\n"
                                   "hyperstack=true\nunit=\xB5m\nspacing=0.75\nloop=false\n",
                                   [](int c, int z, int t) { return t * 6 + z * 2 + c; }));
    const LoadedStacks loaded = loadStacks({path.string()});
    const Volume& volume = loaded.volume;
    EXPECT_EQ(volume.size, (std::array<int, 3>{4, 3, 3}));
    ASSERT_EQ(volume.channels.size(), 2u);
    for (int c = 0; c < 2; ++c)
        for (int z = 0; z < 3; ++z)
            EXPECT_EQ(volume.at(c, 1, 2, z), 1000 * c + 100 * z + 9) << c << "," << z;
    expectSpacing(volume, {0.1, 0.1, 0.75});  // Latin-1 µm
}

// Spacings no microscope records would make rays take billions of samples (or none).
TEST(BadInput, SpacingOutsideTheMicroscopesRange) {
    const fs::path path = testDir() / "thin.tif";
    for (const char* spacing : {"1e-30", "1e308"}) {
        writeRawTiff(path, imagejPages(std::string("ImageJ=1.54f\nimages=12\nchannels=2\nslices=3\nframes=2\n"
                                                   "hyperstack=true\nunit=micron\nspacing=") +
                                           spacing + "\nloop=false\n",
                                       [](int c, int z, int t) { return t * 6 + z * 2 + c; }));
        expectLoadError({path.string()}, path.string(), "along z is outside [0.0001, 10000] µm");
        expectLoadError({path.string()}, path.string(), "--spacing X,Y,Z");
        // The override is the way out, and is itself checked.
        LoadOptions fixed;
        fixed.spacing_um = std::array<double, 3>{0.1, 0.1, 0.5};
        EXPECT_EQ(loadStacks({path.string()}, fixed).volume.spacing_um[2], 0.5);
    }
    LoadOptions tiny;
    tiny.spacing_um = std::array<double, 3>{1e-30, 1, 1};
    try {
        loadStacks({path.string()}, tiny);
        FAIL() << "a 1e-30 µm spacing was accepted";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("--spacing: voxel spacing 1e-30 µm along x is outside"), std::string::npos)
            << e.what();
    }
}

TEST(ImageJ, HonoursTheOrderKey) {
    const fs::path path = testDir() / "zct.tif";
    writeRawTiff(path, imagejPages("ImageJ=1.54f\nimages=12\nchannels=2\nslices=3\nframes=2\n"
                                   "order=xyzct\nunit=nm\nspacing=400\n",
                                   [](int c, int z, int t) { return z + 3 * c + 6 * t; }));
    const Volume volume = loadStacks({path.string()}).volume;
    for (int c = 0; c < 2; ++c)
        for (int z = 0; z < 3; ++z) EXPECT_EQ(volume.at(c, 0, 0, z), 1000 * c + 100 * z);
    expectSpacing(volume, {1e-4, 1e-4, 0.4});  // 10 px/nm and 400 nm
}

TEST(ImageJ, PixelUnitIsNoCalibration) {
    const fs::path path = testDir() / "pixels.tif";
    std::vector<RawPage> pages{rawPage16(3, 3, 0), rawPage16(3, 3, 9)};
    pages[0].description = "ImageJ=1.54f\nimages=2\nslices=2\nunit=pixel\nspacing=3\n";
    pages[0].resolution = {{2.0f, RESUNIT_NONE}};
    writeRawTiff(path, pages);
    testing::internal::CaptureStdout();
    const LoadedStacks loaded = loadStacks({path.string()});
    testing::internal::GetCapturedStdout();
    expectSpacing(loaded.volume, {1, 1, 1});
    EXPECT_FALSE(loaded.inputs[0].spacing_from_file);
}

TEST(ImageJ, ReadsPagesStoredBackToBackBehindOneIfd) {
    // ImageJ files past 4 GiB (and tifffile's) have only the first IFD; this one is small.
    const fs::path path = testDir() / "contiguous.tif";
    std::vector<std::uint16_t> samples;
    for (int page = 0; page < 6; ++page)
        for (int i = 0; i < 4 * 3; ++i) samples.push_back(std::uint16_t(page * 100 + i));
    writeHandmadeTiff(path, {{4, 3, 16, 0, 24}},
                      "ImageJ=1.54f\nimages=6\nchannels=2\nslices=3\nhyperstack=true\n",
                      bytesOf(samples));
    const Volume volume = loadStacks({path.string()}).volume;
    EXPECT_EQ(volume.size, (std::array<int, 3>{4, 3, 3}));
    ASSERT_EQ(volume.channels.size(), 2u);
    for (int z = 0; z < 3; ++z)
        for (int c = 0; c < 2; ++c) EXPECT_EQ(volume.at(c, 1, 2, z), (z * 2 + c) * 100 + 9);
}

// ---- tifffile's shaped files (issue 10 §7) ---------------------------------------------------

// Pages of 5x4 samples whose values say which page they are (100 · page + pixel).
std::vector<RawPage> numberedPages(int count, const std::string& description) {
    std::vector<RawPage> pages;
    for (int page = 0; page < count; ++page) pages.push_back(rawPage16(5, 4, std::uint16_t(100 * page)));
    pages[0].description = description;
    return pages;
}

TEST(Tifffile, ShapeWithoutAxesIsReadChannelFirst) {
    // tifffile.imwrite(path, czyx) with a (2, 3, 4, 5) array: pages in C order, z fastest.
    const fs::path path = testDir() / "czyx.tif";
    writeRawTiff(path, numberedPages(6, R"({"shape": [2, 3, 4, 5]})"));
    const LoadedStacks loaded = loadStacks({path.string()});
    EXPECT_EQ(loaded.inputs[0].format, "tifffile-shaped");
    EXPECT_EQ(loaded.volume.size, (std::array<int, 3>{5, 4, 3}));
    ASSERT_EQ(loaded.volume.channels.size(), 2u);
    for (int c = 0; c < 2; ++c)
        for (int z = 0; z < 3; ++z) EXPECT_EQ(loaded.volume.at(c, 2, 1, z), 100 * (c * 3 + z) + 7) << c << "," << z;
}

TEST(Tifffile, StoredAxesChooseTheOrderAndTimeTakesTheFirstPoint) {
    const fs::path zcyx = testDir() / "zcyx.tif";
    writeRawTiff(zcyx, numberedPages(6, R"({"axes": "ZCYX", "shape": [3, 2, 4, 5]})"));
    const Volume a = loadStacks({zcyx.string()}).volume;
    ASSERT_EQ(a.channels.size(), 2u);
    EXPECT_EQ(a.size[2], 3);
    for (int c = 0; c < 2; ++c)
        for (int z = 0; z < 3; ++z) EXPECT_EQ(a.at(c, 0, 0, z), 100 * (z * 2 + c)) << c << "," << z;
    // TZCYX, two time points: the first point's 3 sections of 2 channels.
    const fs::path tzcyx = testDir() / "tzcyx.tif";
    writeRawTiff(tzcyx, numberedPages(12, R"({"axes": "TZCYX", "shape": [2, 3, 2, 4, 5]})"));
    const Volume b = loadStacks({tzcyx.string()}).volume;
    ASSERT_EQ(b.channels.size(), 2u);
    EXPECT_EQ(b.size[2], 3);
    EXPECT_EQ(b.at(1, 0, 0, 2), 100 * (2 * 2 + 1));
    // A length-1 axis of another kind (tifffile's Q) holds nothing to place.
    const fs::path qzyx = testDir() / "qzyx.tif";
    writeRawTiff(qzyx, numberedPages(3, R"({"axes": "QZYX", "shape": [1, 3, 4, 5]})"));
    EXPECT_EQ(loadStacks({qzyx.string()}).volume.size[2], 3);
}

TEST(Tifffile, ShapesThatDisagreeWithTheFileAreRefused) {
    const fs::path path = testDir() / "bad.tif";
    writeRawTiff(path, numberedPages(5, R"({"shape": [2, 3, 4, 5]})"));
    expectLoadError({path.string()}, path.string(), "the tifffile shape promises 6 pages (C=2, Z=3");
    writeRawTiff(path, numberedPages(6, R"({"shape": [2, 3, 9, 9]})"));
    expectLoadError({path.string()}, path.string(), "ends in 9x9 (Y, X) but page 1 is 4x5");
    writeRawTiff(path, numberedPages(6, R"({"shape": [1, 1, 2, 3, 4, 5]})"));
    expectLoadError({path.string()}, path.string(), "4 axes before Y and X and no \"axes\"");
    writeRawTiff(path, numberedPages(6, R"({"axes": "CZXY", "shape": [2, 3, 4, 5]})"));
    expectLoadError({path.string()}, path.string(), "last two axes are Y and X");
    writeRawTiff(path, numberedPages(6, R"({"axes": "QZYX", "shape": [2, 3, 4, 5]})"));
    expectLoadError({path.string()}, path.string(), "axis Q (length 2) is none of T, C, Z");
    writeRawTiff(path, numberedPages(6, R"({"shape": [2, -3, 4, 5]})"));
    expectLoadError({path.string()}, path.string(), "expected 2 to 6 whole numbers");
    // JSON that is not tifffile's (no "shape") is only a description.
    writeRawTiff(path, numberedPages(6, R"({"note": "hello"})"));
    EXPECT_EQ(loadStacks({path.string()}).volume.size[2], 6);
}

// ---- OME-TIFF -------------------------------------------------------------------------------

TEST(OmeTiff, XyzctRoundTrip) {
    const fs::path path = testDir() / "stack.ome.tif";
    const Volume volume = patternVolume({7, 5, 4}, 3, SampleType::UInt16, {0.3, 0.35, 1.25});
    writeOmeTiff(volume, path.string(), "XYZCT");
    const LoadedStacks loaded = loadStacks({path.string()});
    expectSameVoxels(volume, loaded.volume);
    expectSpacing(loaded.volume, {0.3, 0.35, 1.25});
    EXPECT_EQ(loaded.inputs[0].format, "ome-tiff");
    EXPECT_EQ(loaded.volume.channels[1].name, "stack:c1");
}

TEST(OmeTiff, Xyczt8BitRoundTrip) {
    const fs::path path = testDir() / "stack.ome.tif";
    const Volume volume = patternVolume({5, 6, 3}, 2, SampleType::UInt8);
    writeOmeTiff(volume, path.string(), "XYCZT");
    expectSameVoxels(volume, loadStacks({path.string()}).volume);
    // The pages really are in the other order: page 2 is channel 0, section 1.
    TIFF* tif = TIFFOpen(path.c_str(), "r");
    ASSERT_NE(tif, nullptr);
    ASSERT_TRUE(TIFFSetDirectory(tif, 1));
    std::vector<unsigned char> row(5);
    ASSERT_EQ(TIFFReadScanline(tif, row.data(), 0), 1);
    EXPECT_EQ(row[0], patternValue(SampleType::UInt8, 1, 0, 0, 0));
    TIFFClose(tif);
}

TEST(OmeTiff, FollowsTiffDataAndConvertsNanometres) {
    // Pages stored in reverse, mapped back by per-plane TiffData; two time points.
    const fs::path path = testDir() / "reversed.ome.tif";
    const int channels = 2, sections = 3, times = 2, planes = channels * sections * times;
    std::string xml =
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>"
        "<OME xmlns=\"http://www.openmicroscopy.org/Schemas/OME/2016-06\"><Image ID=\"Image:0\">"
        "<Pixels ID=\"Pixels:0\" DimensionOrder=\"XYCZT\" Type=\"uint16\" SizeX=\"4\" "
        "SizeY=\"3\" SizeZ=\"3\" SizeC=\"2\" SizeT=\"2\" PhysicalSizeX=\"325\" "
        "PhysicalSizeXUnit=\"nm\" PhysicalSizeY=\"325\" PhysicalSizeYUnit=\"nm\" "
        "PhysicalSizeZ=\"0.0015\" PhysicalSizeZUnit=\"mm\">";
    std::vector<RawPage> pages(planes);
    for (int t = 0; t < times; ++t)
        for (int z = 0; z < sections; ++z)
            for (int c = 0; c < channels; ++c) {
                const int ifd = planes - 1 - (c + channels * (z + sections * t));
                pages[std::size_t(ifd)] = rawPage16(4, 3, std::uint16_t(1000 * c + 100 * z + 10000 * t));
                xml += "<TiffData IFD=\"" + std::to_string(ifd) + "\" FirstC=\"" +
                       std::to_string(c) + "\" FirstZ=\"" + std::to_string(z) + "\" FirstT=\"" +
                       std::to_string(t) + "\" PlaneCount=\"1\"><UUID FileName=\"reversed.ome.tif\">"
                       "urn:uuid:0</UUID></TiffData>";
            }
    xml += "</Pixels></Image></OME>";
    pages[0].description = xml;
    writeRawTiff(path, pages);
    const LoadedStacks loaded = loadStacks({path.string()});
    const Volume& volume = loaded.volume;
    EXPECT_EQ(volume.size, (std::array<int, 3>{4, 3, 3}));
    for (int c = 0; c < 2; ++c)
        for (int z = 0; z < 3; ++z) EXPECT_EQ(volume.at(c, 3, 2, z), 1000 * c + 100 * z + 11);
    expectSpacing(volume, {0.325, 0.325, 1.5});
    EXPECT_TRUE(loaded.inputs[0].spacing_from_file);
}

TEST(OmeTiff, PrefixedNamespaceWithoutTiffData) {
    const fs::path path = testDir() / "prefixed.ome.tif";
    std::vector<RawPage> pages;
    for (int page = 0; page < 4; ++page) pages.push_back(rawPage16(3, 2, std::uint16_t(page * 100)));
    pages[0].description =
        "<ome:OME xmlns:ome=\"http://www.openmicroscopy.org/Schemas/OME/2016-06\"><ome:Image>"
        "<ome:Pixels DimensionOrder=\"XYZCT\" Type=\"uint16\" SizeX=\"3\" SizeY=\"2\" "
        "SizeZ=\"2\" SizeC=\"2\" SizeT=\"1\" PhysicalSizeX=\"0.5\" PhysicalSizeY=\"0.5\" "
        "PhysicalSizeZ=\"20000\" PhysicalSizeZUnit=\"\xC3\x85\"/></ome:Image></ome:OME>";
    writeRawTiff(path, pages);
    const Volume volume = loadStacks({path.string()}).volume;
    EXPECT_EQ(volume.at(0, 0, 0, 1), 100);  // XYZCT: page = z + 2c
    EXPECT_EQ(volume.at(1, 0, 0, 0), 200);
    expectSpacing(volume, {0.5, 0.5, 2.0});  // µm by default; 20000 Å
}

// ---- Plain TIFFs ----------------------------------------------------------------------------

TEST(Tiff, PaletteImagesGiveTheirIndices) {
    const fs::path path = testDir() / "palette.tif";
    std::vector<RawPage> pages(3);
    for (int z = 0; z < 3; ++z) {
        pages[std::size_t(z)].width = 4;
        pages[std::size_t(z)].height = 2;
        pages[std::size_t(z)].bits = 8;
        pages[std::size_t(z)].photometric = PHOTOMETRIC_PALETTE;
        for (int i = 0; i < 8; ++i) pages[std::size_t(z)].data.push_back(std::uint8_t(z * 50 + i * 10));
    }
    writeRawTiff(path, pages);
    const LoadedStacks loaded = loadStacks({path.string()});
    const Volume& volume = loaded.volume;
    EXPECT_EQ(volume.sample_type, SampleType::UInt8);
    EXPECT_EQ(volume.size, (std::array<int, 3>{4, 2, 3}));
    EXPECT_EQ(volume.at(0, 3, 1, 2), 170);
    EXPECT_EQ(volume.at(0, 1, 0, 1), 60);
    EXPECT_EQ(loaded.inputs[0].format, "tiff");
}

TEST(Tiff, BigEndianLzwStripsWithPredictor) {
    const fs::path path = testDir() / "motorola.tif";
    std::vector<RawPage> pages;
    for (int z = 0; z < 3; ++z) {
        RawPage page = rawPage16(11, 7, std::uint16_t(z * 4000 + 250));
        page.compression = COMPRESSION_LZW;
        page.predictor = PREDICTOR_HORIZONTAL;
        page.rows_per_strip = 3;
        pages.push_back(page);
    }
    writeRawTiff(path, pages, "wb");
    const Volume volume = loadStacks({path.string()}).volume;
    EXPECT_EQ(volume.sample_type, SampleType::UInt16);
    for (int z = 0; z < 3; ++z)
        for (int y = 0; y < 7; ++y)
            for (int x = 0; x < 11; ++x)
                ASSERT_EQ(volume.at(0, x, y, z), z * 4000 + 250 + y * 11 + x);
}

// Loads `path`, keeping every progress status it tells in `told`.
Volume loadTellingProgress(const fs::path& path, std::vector<LoadStatus>& told) {
    LoadOptions options;
    options.progress = [&](const LoadStatus& status) { told.push_back(status); };
    return loadStacks({path.string()}, options).volume;
}

// Pages are decoded on several threads (host/io/readers/parallel_planes.h); the voxels are the
// ones a page-by-page read gives, and the progress told counts every page once, in order.
TEST(Tiff, PagesDecodedInParallelLandInTheirSectionsWithProgress) {
    const fs::path path = testDir() / "parallel.tif";
    std::vector<RawPage> pages;
    for (int z = 0; z < 24; ++z) {
        RawPage page = rawPage16(37, 29, std::uint16_t(z * 2000 + 9));
        page.compression = COMPRESSION_LZW;
        page.rows_per_strip = 5;
        pages.push_back(page);
    }
    writeRawTiff(path, pages);
    std::vector<LoadStatus> told;
    const Volume volume = loadTellingProgress(path, told);
    for (int z = 0; z < 24; ++z)
        for (int y = 0; y < 29; ++y)
            for (int x = 0; x < 37; ++x) ASSERT_EQ(volume.at(0, x, y, z), z * 2000 + 9 + y * 37 + x) << z;
    ASSERT_FALSE(told.empty());
    for (std::size_t i = 0; i < told.size(); ++i) {
        EXPECT_EQ(told[i].path, path.string());
        EXPECT_EQ(told[i].planes_total, 24u);
        if (i > 0) {
            EXPECT_GE(told[i].planes_done, told[i - 1].planes_done);
        }
    }
    EXPECT_EQ(told.back().planes_done, 24u);
}

// float32 is read twice (its range, then its values): progress runs once over both passes.
TEST(Tiff, MappedSamplesTellProgressOverBothPasses) {
    const fs::path path = testDir() / "float-progress.tif";
    std::vector<RawPage> pages;
    for (int z = 0; z < 6; ++z) {
        RawPage page;
        page.width = 8;
        page.height = 4;
        page.bits = 32;
        page.sample_format = SAMPLEFORMAT_IEEEFP;
        std::vector<float> values(32, float(z) * 0.5f);
        page.data.resize(values.size() * sizeof(float));
        std::memcpy(page.data.data(), values.data(), page.data.size());
        pages.push_back(page);
    }
    writeRawTiff(path, pages);
    std::vector<LoadStatus> told;
    const Volume volume = loadTellingProgress(path, told);
    EXPECT_EQ(volume.at(0, 3, 2, 0), 0);
    EXPECT_EQ(volume.at(0, 3, 2, 5), 65535);
    ASSERT_FALSE(told.empty());
    for (const LoadStatus& status : told) EXPECT_EQ(status.planes_total, 12u);
    EXPECT_EQ(told.back().planes_done, 12u);
    // The first pass ends half way.
    EXPECT_TRUE(std::any_of(told.begin(), told.end(), [](const LoadStatus& s) { return s.planes_done == 6; }));
}

// Overwrites the first strip of each listed page (1-based) with bytes LZW cannot decode.
void corruptFirstStrips(const fs::path& path, const std::vector<int>& page_numbers) {
    std::vector<std::pair<std::uint64_t, std::uint64_t>> strips;  // offset, bytes
    TIFF* tif = TIFFOpen(path.c_str(), "r");
    ASSERT_NE(tif, nullptr);
    int page = 1;
    do {
        if (std::find(page_numbers.begin(), page_numbers.end(), page) != page_numbers.end())
            strips.push_back({TIFFGetStrileOffset(tif, 0), TIFFGetStrileByteCount(tif, 0)});
        ++page;
    } while (TIFFReadDirectory(tif));
    TIFFClose(tif);
    std::fstream file(path, std::ios::in | std::ios::out | std::ios::binary);
    for (const auto& [offset, bytes] : strips) {
        file.seekp(std::streamoff(offset));
        const std::vector<char> garbage(bytes, char(0xff));
        file.write(garbage.data(), std::streamsize(garbage.size()));
    }
}

// Whichever thread meets its broken page first, the message names the first broken page in the
// file, as a page-by-page read would: the same file gets the same message every time.
TEST(BadInput, TheFirstBrokenPageIsTheOneNamedWhateverThreadFindsOne) {
    const fs::path path = testDir() / "two-broken.tif";
    std::vector<RawPage> pages;
    for (int z = 0; z < 16; ++z) {
        RawPage page = rawPage16(64, 64, std::uint16_t(z));
        page.compression = COMPRESSION_LZW;
        page.rows_per_strip = 64;
        pages.push_back(page);
    }
    writeRawTiff(path, pages);
    corruptFirstStrips(path, {6, 14});
    for (int run = 0; run < 10; ++run) expectLoadError({path.string()}, path.string(), "strip 0 of page 6");
    const fs::path late = testDir() / "late-broken.tif";
    writeRawTiff(late, pages);
    corruptFirstStrips(late, {14});
    expectLoadError({late.string()}, late.string(), "strip 0 of page 14");
}

TEST(Tiff, TiledPagesWithPartialEdgeTiles) {
    const fs::path path = testDir() / "tiled.tif";
    std::vector<RawPage> pages;
    for (int z = 0; z < 2; ++z) {
        RawPage page = rawPage16(37, 21, std::uint16_t(z * 1000));
        page.tile = 16;
        page.compression = COMPRESSION_ADOBE_DEFLATE;
        pages.push_back(page);
    }
    writeRawTiff(path, pages);
    const Volume volume = loadStacks({path.string()}).volume;
    EXPECT_EQ(volume.size, (std::array<int, 3>{37, 21, 2}));
    for (int z = 0; z < 2; ++z)
        for (int y = 0; y < 21; ++y)
            for (int x = 0; x < 37; ++x) ASSERT_EQ(volume.at(0, x, y, z), z * 1000 + y * 37 + x);
}

TEST(Tiff, ThumbnailPagesAreNotSections) {
    const fs::path path = testDir() / "thumbnails.tif";
    RawPage thumbnail = rawPage16(2, 2, 60000);
    thumbnail.reduced = true;
    writeRawTiff(path, {rawPage16(4, 4, 0), thumbnail, rawPage16(4, 4, 100)});
    const Volume volume = loadStacks({path.string()}).volume;
    EXPECT_EQ(volume.size, (std::array<int, 3>{4, 4, 2}));
    EXPECT_EQ(volume.at(0, 0, 0, 1), 100);
}

TEST(Tiff, ResolutionInCentimetresGivesXYAndWarnsAboutZ) {
    const fs::path path = testDir() / "cm.tif";
    std::vector<RawPage> pages{rawPage16(3, 3, 0), rawPage16(3, 3, 9)};
    pages[0].resolution = {{20000.0f, RESUNIT_CENTIMETER}};  // 0.5 µm pixels
    writeRawTiff(path, pages);
    testing::internal::CaptureStdout();
    const LoadedStacks loaded = loadStacks({path.string()});
    const std::string log = testing::internal::GetCapturedStdout();
    expectSpacing(loaded.volume, {0.5, 0.5, 0.5});
    EXPECT_FALSE(loaded.inputs[0].spacing_from_file);
    EXPECT_NE(log.find("z spacing is unknown"), std::string::npos) << log;
    EXPECT_NE(log.find("--spacing"), std::string::npos) << log;
}

TEST(Tiff, UncalibratedFileWarnsAndUsesUnitSpacing) {
    const fs::path path = testDir() / "plain.tif";
    writeRawTiff(path, {rawPage16(3, 3, 0), rawPage16(3, 3, 9)});
    testing::internal::CaptureStdout();
    const LoadedStacks loaded = loadStacks({path.string()});
    const std::string log = testing::internal::GetCapturedStdout();
    expectSpacing(loaded.volume, {1, 1, 1});
    EXPECT_FALSE(loaded.inputs[0].spacing_from_file);
    EXPECT_NE(log.find("spacing is unknown"), std::string::npos) << log;
    EXPECT_NE(log.find("--spacing"), std::string::npos) << log;
}

// ---- Several inputs and spacing ----------------------------------------------------------

TEST(Inputs, SpacingOverrideWinsOverTheFile) {
    const fs::path path = testDir() / "stack.tif";
    writeImageJHyperstack(patternVolume({3, 3, 3}, 2, SampleType::UInt16), path.string());
    LoadOptions options;
    options.spacing_um = std::array<double, 3>{0.1, 0.2, 3.0};
    const LoadedStacks loaded = loadStacks({path.string()}, options);
    expectSpacing(loaded.volume, {0.1, 0.2, 3.0});
    EXPECT_TRUE(loaded.inputs[0].spacing_from_file);
}

TEST(Inputs, ChannelsConcatenateAndSpacingComesFromTheFirstThatHasOne) {
    const fs::path dir = testDir();
    const Volume a = patternVolume({4, 3, 2}, 1, SampleType::UInt16);
    const Volume b = patternVolume({4, 3, 2}, 2, SampleType::UInt16, {0.7, 0.7, 2.0});
    const Volume c = patternVolume({4, 3, 2}, 1, SampleType::UInt16, {0.9, 0.9, 2.0});
    writeRawTiff(dir / "uncalibrated.tif", {rawPage16(4, 3, 5), rawPage16(4, 3, 50)});
    writeImageJHyperstack(b, (dir / "b.tif").string());
    writeOmeTiff(c, (dir / "c.ome.tif").string());
    testing::internal::CaptureStdout();
    const LoadedStacks loaded = loadStacks(
        {(dir / "uncalibrated.tif").string(), (dir / "b.tif").string(), (dir / "c.ome.tif").string()});
    const std::string log = testing::internal::GetCapturedStdout();
    const Volume& volume = loaded.volume;
    ASSERT_EQ(volume.channels.size(), 4u);
    EXPECT_EQ(volume.at(0, 1, 0, 1), 51);
    EXPECT_EQ(volume.channels[1].voxels, b.channels[0].voxels);
    EXPECT_EQ(volume.channels[2].voxels, b.channels[1].voxels);
    EXPECT_EQ(volume.channels[3].voxels, c.channels[0].voxels);
    EXPECT_EQ(volume.channels[0].name, "uncalibrated");
    EXPECT_EQ(volume.channels[2].name, "b:c1");
    EXPECT_EQ(volume.channels[3].name, "c");
    expectSpacing(volume, {0.7, 0.7, 2.0});
    EXPECT_NE(log.find("differs"), std::string::npos) << log;
    ASSERT_EQ(loaded.inputs.size(), 3u);
    EXPECT_FALSE(loaded.inputs[0].spacing_from_file);
    EXPECT_TRUE(loaded.inputs[1].spacing_from_file);
    EXPECT_EQ(loaded.inputs[2].channel_count, 1);
}

// ---- Section series ---------------------------------------------------------------------

TEST(Series, PngFolderInNaturalOrder) {
    const fs::path dir = testDir() / "green";
    fs::create_directories(dir);
    for (int number : {10, 2, 1, 9}) {
        std::vector<std::uint16_t> samples(5 * 4, std::uint16_t(number * 1000));
        samples[7] = 42;
        writePng(dir / ("sec_" + std::to_string(number) + ".png"), 5, 4, samples);
    }
    std::ofstream(dir / "notes.txt") << "not an image\n";
    const LoadedStacks loaded = loadStacks({dir.string()});
    const Volume& volume = loaded.volume;
    EXPECT_EQ(volume.size, (std::array<int, 3>{5, 4, 4}));
    EXPECT_EQ(volume.sample_type, SampleType::UInt16);
    const std::array<int, 4> order{1, 2, 9, 10};
    for (int z = 0; z < 4; ++z) EXPECT_EQ(volume.at(0, 0, 0, z), order[std::size_t(z)] * 1000);
    EXPECT_EQ(volume.at(0, 2, 1, 3), 42);
    EXPECT_EQ(volume.channels[0].name, "green");
    EXPECT_EQ(loaded.inputs[0].format, "section-series");
}

// A palette PNG of `width` × `height` indices, bit depth 8 or 4, written with libpng the way
// image software saves an indexed section. Its palette is a red ramp, so expanding it to RGB
// would not give the indices back.
void writePalettePng(const fs::path& path, int width, int height, int depth, const std::vector<std::uint8_t>& indices) {
    FILE* file = std::fopen(path.c_str(), "wb");
    ASSERT_NE(file, nullptr);
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
    png_infop info = png_create_info_struct(png);
    png_init_io(png, file);
    png_set_IHDR(png, info, png_uint_32(width), png_uint_32(height), depth, PNG_COLOR_TYPE_PALETTE, PNG_INTERLACE_NONE,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    std::vector<png_color> colours(std::size_t(1) << depth);
    for (std::size_t i = 0; i < colours.size(); ++i) colours[i] = {png_byte(255 - i), 0, 0};
    png_set_PLTE(png, info, colours.data(), int(colours.size()));
    png_write_info(png, info);
    if (depth < 8) png_set_packing(png);
    for (int y = 0; y < height; ++y) {
        std::vector<png_byte> row(indices.begin() + y * width, indices.begin() + (y + 1) * width);
        png_write_row(png, row.data());
    }
    png_write_end(png, nullptr);
    png_destroy_write_struct(&png, &info);
    std::fclose(file);
}

TEST(Series, PalettePngsGiveTheirIndices) {
    // Issue 10 §7: a palette PNG was refused as "3 channels per pixel"; like a palette TIFF it
    // holds indices, one sample per pixel. 8-bit and 4-bit palettes.
    for (int depth : {8, 4}) {
        const fs::path dir = testDir() / fmt::format("palette{}", depth);
        fs::create_directories(dir);
        for (int z = 0; z < 3; ++z) {
            std::vector<std::uint8_t> indices(5 * 4);
            for (std::size_t i = 0; i < indices.size(); ++i) indices[i] = std::uint8_t((i + std::size_t(z)) % (1u << depth));
            writePalettePng(dir / fmt::format("sec_{}.png", z), 5, 4, depth, indices);
        }
        const Volume volume = loadStacks({dir.string()}).volume;
        EXPECT_EQ(volume.size, (std::array<int, 3>{5, 4, 3}));
        EXPECT_EQ(volume.sample_type, SampleType::UInt8);
        ASSERT_EQ(volume.channels.size(), 1u);
        for (int z = 0; z < 3; ++z)
            for (int x = 0; x < 5; ++x)
                EXPECT_EQ(volume.at(0, x, 3, z), (15 + x + z) % (1 << depth)) << depth << "-bit, x " << x << ", z " << z;
    }
}

TEST(Series, TiffGlobPatternIsOneChannel) {
    const fs::path dir = testDir();
    for (int number : {3, 11, 1}) {
        RawPage page;
        page.width = 3;
        page.height = 2;
        page.bits = 8;
        page.data.assign(6, std::uint8_t(number));
        writeRawTiff(dir / ("sec_" + std::to_string(number) + ".tif"), {page});
    }
    writeRawTiff(dir / "other_2.tif", {rawPage16(3, 2, 0)});
    const LoadedStacks loaded = loadStacks({(dir / "sec_*.tif").string()});
    const Volume& volume = loaded.volume;
    EXPECT_EQ(volume.size, (std::array<int, 3>{3, 2, 3}));
    EXPECT_EQ(volume.sample_type, SampleType::UInt8);
    EXPECT_EQ(volume.at(0, 2, 1, 0), 1);
    EXPECT_EQ(volume.at(0, 2, 1, 1), 3);
    EXPECT_EQ(volume.at(0, 2, 1, 2), 11);
    EXPECT_EQ(volume.channels[0].name, "sec");
}

// ---- Bad input ----------------------------------------------------------------------------

TEST(BadInput, MissingFile) {
    const std::string path = (testDir() / "absent.tif").string();
    expectLoadError({path}, path, "no such file");
}

TEST(BadInput, NotATiff) {
    const fs::path path = testDir() / "text.tif";
    std::ofstream(path) << "this is not a TIFF at all\n";
    expectLoadError({path.string()}, path.string(), "not a readable TIFF");
}

TEST(BadInput, TruncatedHyperstack) {
    const fs::path path = testDir() / "half.tif";
    writeImageJHyperstack(patternVolume({16, 16, 10}, 2, SampleType::UInt16), path.string());
    truncateToHalf(path);
    expectLoadError({path.string()}, path.string(), "truncated");
}

TEST(BadInput, TruncatedPlainStack) {
    const fs::path path = testDir() / "half.tif";
    std::vector<RawPage> pages;
    for (int z = 0; z < 8; ++z) pages.push_back(rawPage16(16, 16, std::uint16_t(z)));
    writeRawTiff(path, pages);
    truncateToHalf(path);
    expectLoadError({path.string()}, path.string(), "truncated");
}

TEST(BadInput, TruncatedStripData) {
    // IFDs first, pixels after: cutting the file leaves directories whose strips are gone.
    const fs::path path = testDir() / "strips.tif";
    std::vector<HandmadeIfd> ifds;
    for (std::uint32_t z = 0; z < 4; ++z) ifds.push_back({16, 16, 16, z * 512, 512});
    writeHandmadeTiff(path, ifds, "", std::vector<unsigned char>(4 * 512, 7));
    truncateToHalf(path);
    expectLoadError({path.string()}, path.string(), "truncated");
}

// Issue 10 §2: the strip table is checked against the file before any voxel is allocated.
TEST(BadInput, StripOffsetsOfZeroAreRefused) {
    // Offset 0 would read the TIFF header as image data.
    const fs::path path = testDir() / "offset0.tif";
    std::vector<HandmadeIfd> ifds;
    for (int z = 0; z < 4; ++z) {
        HandmadeIfd ifd{16, 16, 16, 0, 512};
        ifd.absolute_strip_offset = 0;
        ifds.push_back(ifd);
    }
    writeHandmadeTiff(path, ifds, "", std::vector<unsigned char>(4 * 512, 7));
    expectLoadError({path.string()}, path.string(), "page 1: strip 0 has offset 0");
}

// Peak resident memory of this process, in bytes (each test runs in its own process).
double peakResidentBytes() {
    rusage usage{};
    getrusage(RUSAGE_SELF, &usage);
    return double(usage.ru_maxrss) * 1024;
}

TEST(BadInput, HugeSectionsDeclaredByATinyFileAreRefusedWithoutAllocating) {
    // A few hundred bytes declaring two 16384x16384 16-bit sections (1 GiB) of Deflate data
    // whose strips hold 64 bytes each: no codec expands 64 bytes to 512 MiB.
    const fs::path path = testDir() / "tiny-huge.tif";
    HandmadeIfd ifd{16384, 16384, 16, 0, 64};
    ifd.compression = COMPRESSION_ADOBE_DEFLATE;
    HandmadeIfd second = ifd;
    second.strip_offset = 64;
    writeHandmadeTiff(path, {ifd, second}, "", std::vector<unsigned char>(128, 7));
    ASSERT_LT(fs::file_size(path), 1000u);
    const double before = peakResidentBytes();
    expectLoadError({path.string()}, path.string(), "cannot come from its 64 bytes of image data");
    EXPECT_LT(peakResidentBytes() - before, 64.0 * (1 << 20)) << "the loader allocated before refusing";
}

TEST(BadInput, VolumesBeyondHalfTheMachinesMemoryAreRefusedWhateverTheLimit) {
    // 16 sections of 65535x65535 16-bit are 128 GiB: more than half of any machine this runs
    // on, so even a limit of a petabyte does not let them through.
    const fs::path path = testDir() / "too-big.tif";
    std::vector<HandmadeIfd> ifds(16, HandmadeIfd{65535, 65535, 16, 0, 64});
    writeHandmadeTiff(path, ifds, "", std::vector<unsigned char>(64, 7));
    LoadOptions options;
    options.max_bytes = std::size_t(1) << 50;
    expectLoadError({path.string()}, path.string(), "of memory)", options);
    expectLoadError({path.string()}, path.string(), "half of this machine's", options);
}

TEST(BadInput, FewerPagesThanTheImageJMetadataPromises) {
    const fs::path path = testDir() / "short.tif";
    std::vector<RawPage> pages{rawPage16(4, 4, 0), rawPage16(4, 4, 0), rawPage16(4, 4, 0)};
    pages[0].compression = COMPRESSION_LZW;  // so the pages cannot be taken as back to back
    pages[0].description = "ImageJ=1.54f\nimages=4\nchannels=2\nslices=2\nhyperstack=true\n";
    writeRawTiff(path, pages);
    expectLoadError({path.string()}, path.string(), "promises 4 pages but the file holds 3");
}

TEST(BadInput, FewerPagesThanTheOmeMetadataPromises) {
    const fs::path path = testDir() / "short.ome.tif";
    std::vector<RawPage> pages{rawPage16(4, 4, 0), rawPage16(4, 4, 0), rawPage16(4, 4, 0)};
    pages[0].description =
        "<OME><Image><Pixels DimensionOrder=\"XYZCT\" Type=\"uint16\" SizeX=\"4\" SizeY=\"4\" "
        "SizeZ=\"2\" SizeC=\"2\" SizeT=\"1\"><TiffData/></Pixels></Image></OME>";
    writeRawTiff(path, pages);
    expectLoadError({path.string()}, path.string(), "truncated");
}

// Numbers in the OME-XML that would index past the page list: IFD + PlaneCount wrapping past
// 2^64 (was a heap-buffer-overflow), a count just past the end, a plane outside the sizes.
TEST(BadInput, OmeTiffDataThatPointsOutsideTheFile) {
    const fs::path path = testDir() / "wrap.ome.tif";
    const auto write = [&](const std::string& tiff_data) {
        std::vector<RawPage> pages{rawPage16(4, 4, 0), rawPage16(4, 4, 0), rawPage16(4, 4, 0), rawPage16(4, 4, 0)};
        pages[0].description =
            "<OME><Image><Pixels DimensionOrder=\"XYZCT\" Type=\"uint16\" SizeX=\"4\" SizeY=\"4\" "
            "SizeZ=\"2\" SizeC=\"2\" SizeT=\"1\">" + tiff_data + "</Pixels></Image></OME>";
        writeRawTiff(path, pages);
    };
    write("<TiffData IFD=\"18446744073709551615\" PlaneCount=\"2\"/>");
    expectLoadError({path.string()}, path.string(), "IFD 18446744073709551615 for 2 planes but the file holds 4");
    write("<TiffData IFD=\"2\" PlaneCount=\"18446744073709551614\"/>");
    expectLoadError({path.string()}, path.string(), "the file holds 4");
    write("<TiffData IFD=\"1\" PlaneCount=\"4\"/>");
    expectLoadError({path.string()}, path.string(), "IFD 1 for 4 planes");
    write("<TiffData IFD=\"0\" FirstC=\"9\" PlaneCount=\"1\"/>");
    expectLoadError({path.string()}, path.string(), "FirstC/FirstZ/FirstT = 9/0/0 lies outside");
    write("<TiffData IFD=\"0\" FirstZ=\"18446744073709551615\" PlaneCount=\"1\"/>");
    expectLoadError({path.string()}, path.string(), "lies outside");
}

TEST(BadInput, ChannelSizesDiffer) {
    const fs::path dir = testDir();
    writeImageJHyperstack(patternVolume({4, 4, 3}, 1, SampleType::UInt16), (dir / "a.tif").string());
    writeImageJHyperstack(patternVolume({5, 4, 3}, 1, SampleType::UInt16), (dir / "b.tif").string());
    const std::string a = (dir / "a.tif").string(), b = (dir / "b.tif").string();
    expectLoadError({a, b}, b, "differ");
    expectLoadError({a, b}, b, a);
    expectLoadError({a, b}, b, "5x4x3");
    expectLoadError({a, b}, b, "4x4x3");
}

TEST(BadInput, SampleTypesDiffer) {
    const fs::path dir = testDir();
    writeImageJHyperstack(patternVolume({4, 4, 3}, 1, SampleType::UInt8), (dir / "a.tif").string());
    writeImageJHyperstack(patternVolume({4, 4, 3}, 1, SampleType::UInt16), (dir / "b.tif").string());
    const std::string a = (dir / "a.tif").string(), b = (dir / "b.tif").string();
    expectLoadError({a, b}, b, "sample types differ");
    expectLoadError({a, b}, b, a);
}

TEST(BadInput, ZeroSizedPage) {
    const fs::path path = testDir() / "zero.tif";
    writeHandmadeTiff(path, {{0, 16, 16, 0, 0}, {0, 16, 16, 0, 0}}, "", {});
    expectLoadError({path.string()}, path.string(), "zero");
}

TEST(BadInput, ZeroSizedOmeAxis) {
    const fs::path path = testDir() / "zero.ome.tif";
    std::vector<RawPage> pages{rawPage16(4, 4, 0), rawPage16(4, 4, 0)};
    pages[0].description =
        "<OME><Image><Pixels DimensionOrder=\"XYZCT\" Type=\"uint16\" SizeX=\"4\" SizeY=\"4\" "
        "SizeZ=\"0\" SizeC=\"1\" SizeT=\"1\"/></Image></OME>";
    writeRawTiff(path, pages);
    expectLoadError({path.string()}, path.string(), "zero-sized");
}

TEST(BadInput, AbsurdDimensionsAreRefusedBeforeAllocating) {
    // 100000² 16-bit would be 20 GB a page; the header alone must be enough to refuse.
    const fs::path path = testDir() / "huge.tif";
    writeHandmadeTiff(path, {{100000, 100000, 16, 0, 16}, {100000, 100000, 16, 0, 16}}, "",
                      std::vector<unsigned char>(16));
    expectLoadError({path.string()}, path.string(), "absurd dimensions");
}

TEST(BadInput, TooLargeForTheMemoryLimit) {
    // 60000 x 60000 x 3 x 2 bytes = 21.6 GB, over the default 16 GiB.
    const fs::path dir = testDir();
    const fs::path path = dir / "large.tif";
    writeHandmadeTiff(path, std::vector<HandmadeIfd>(3, {60000, 60000, 16, 0, 16}), "",
                      std::vector<unsigned char>(16));
    expectLoadError({path.string()}, path.string(), "too large");
    // The limit counts every input together.
    const fs::path small = dir / "small.tif";
    writeImageJHyperstack(patternVolume({64, 64, 4}, 2, SampleType::UInt16), small.string());
    LoadOptions options;
    options.max_bytes = 64 * 64 * 4 * 2 * 2 + 100;
    EXPECT_NO_THROW(loadStacks({small.string()}, options));
    expectLoadError({small.string(), small.string()}, small.string(), "too large", options);
}

TEST(BadInput, PageSizesDiffer) {
    const fs::path path = testDir() / "ragged.tif";
    writeRawTiff(path, {rawPage16(4, 4, 0), rawPage16(4, 4, 0), rawPage16(5, 4, 0)});
    expectLoadError({path.string()}, path.string(), "page sizes differ");
}

TEST(BadInput, UnsupportedSampleTypes) {
    const fs::path dir = testDir();
    struct Case {
        const char* name;
        std::uint16_t bits, sample_format;
        const char* phrase;
    };
    // float32 and int16 are read (the Mapped tests); wider floats and other integers are not.
    for (const Case& kase : {Case{"double.tif", 64, SAMPLEFORMAT_IEEEFP, "64-bit floating point"},
                             Case{"signed8.tif", 8, SAMPLEFORMAT_INT, "8-bit signed integer"},
                             Case{"signed32.tif", 32, SAMPLEFORMAT_INT, "32-bit signed integer"},
                             Case{"u32.tif", 32, SAMPLEFORMAT_UINT, "32-bit unsigned integer"},
                             Case{"bilevel.tif", 1, SAMPLEFORMAT_UINT, "1-bit"}}) {
        RawPage page;
        page.width = 8;
        page.height = 2;
        page.bits = kase.bits;
        page.sample_format = kase.sample_format;
        page.data.assign(std::size_t(8 * kase.bits / 8 * 2), 0);
        const fs::path path = dir / kase.name;
        writeRawTiff(path, {page, page});
        expectLoadError({path.string()}, path.string(), "unsupported sample type");
        expectLoadError({path.string()}, path.string(), kase.phrase);
    }
    // OME names its types too; "double" is refused from the XML already.
    const fs::path ome = dir / "double.ome.tif";
    std::vector<RawPage> pages{rawPage16(4, 4, 0), rawPage16(4, 4, 0)};
    pages[0].description =
        "<OME><Image><Pixels DimensionOrder=\"XYZCT\" Type=\"double\" SizeX=\"4\" SizeY=\"4\" "
        "SizeZ=\"2\" SizeC=\"1\" SizeT=\"1\"/></Image></OME>";
    writeRawTiff(ome, pages);
    expectLoadError({ome.string()}, ome.string(), "unsupported sample type double (OME Pixels Type)");
}

TEST(BadInput, RgbIsUnsupported) {
    const fs::path path = testDir() / "rgb.tif";
    RawPage page;
    page.width = 4;
    page.height = 2;
    page.bits = 8;
    page.samples = 3;
    page.photometric = PHOTOMETRIC_RGB;
    page.data.assign(24, 0);
    writeRawTiff(path, {page, page});
    expectLoadError({path.string()}, path.string(), "unsupported: page 1 has 3 samples per pixel");
}

TEST(BadInput, FolderWithoutImages) {
    const fs::path dir = testDir() / "empty";
    fs::create_directories(dir);
    std::ofstream(dir / "readme.txt") << "nothing here\n";
    expectLoadError({dir.string()}, dir.string(), "no TIFF or PNG images");
}

TEST(BadInput, PatternMatchingNothing) {
    const std::string pattern = (testDir() / "sec_*.png").string();
    expectLoadError({pattern}, pattern, "no images match");
}

TEST(BadInput, SectionSizesDiffer) {
    const fs::path dir = testDir();
    writeRawTiff(dir / "s1.tif", {rawPage16(4, 4, 0)});
    writeRawTiff(dir / "s2.tif", {rawPage16(4, 5, 0)});
    expectLoadError({dir.string()}, (dir / "s2.tif").string(), "section sizes differ");
}

TEST(BadInput, CorruptPngSection) {
    const fs::path dir = testDir();
    writePng(dir / "s1.png", 4, 4, std::vector<std::uint16_t>(16, 7));
    std::ofstream(dir / "s2.png") << "not a PNG\n";
    expectLoadError({dir.string()}, (dir / "s2.png").string(), "not a readable image");
}

TEST(BadInput, SingleSectionIsTooThin) {
    const fs::path path = testDir() / "flat.tif";
    writeRawTiff(path, {rawPage16(8, 8, 0)});
    expectLoadError({path.string()}, path.string(), "at least 2 voxels along x, y and z");
}

TEST(BadInput, TimeSeriesOfOneSection) {
    const fs::path path = testDir() / "movie.tif";
    std::vector<RawPage> pages{rawPage16(4, 4, 0), rawPage16(4, 4, 0), rawPage16(4, 4, 0)};
    pages[0].description = "ImageJ=1.54f\nimages=3\nframes=3\n";
    writeRawTiff(path, pages);
    expectLoadError({path.string()}, path.string(), "Re-order Hyperstack");
}

TEST(BadInput, InconsistentImageJMetadata) {
    const fs::path path = testDir() / "odd.tif";
    std::vector<RawPage> pages(6, rawPage16(4, 4, 0));
    pages[0].description = "ImageJ=1.54f\nimages=6\nchannels=4\nslices=2\n";
    writeRawTiff(path, pages);
    expectLoadError({path.string()}, path.string(), "inconsistent ImageJ metadata");
}

// ---- float32 and int16 samples, mapped onto 16 bits (issue 10 §7) -------------------------

RawPage floatPage(std::uint32_t width, std::uint32_t height, const std::vector<float>& values) {
    RawPage page;
    page.width = width;
    page.height = height;
    page.bits = 32;
    page.sample_format = SAMPLEFORMAT_IEEEFP;
    page.data.resize(values.size() * sizeof(float));
    std::memcpy(page.data.data(), values.data(), page.data.size());
    return page;
}

RawPage int16Page(std::uint32_t width, std::uint32_t height, const std::vector<std::int16_t>& values) {
    RawPage page;
    page.width = width;
    page.height = height;
    page.bits = 16;
    page.sample_format = SAMPLEFORMAT_INT;
    page.data.resize(values.size() * sizeof(std::int16_t));
    std::memcpy(page.data.data(), values.data(), page.data.size());
    return page;
}

// Pages of width x height whose sample (x, y) on page z is f(x, y, z).
template <typename Page, typename F>
std::vector<RawPage> pagesOf(int width, int height, int count, F f, Page page) {
    std::vector<RawPage> pages;
    for (int z = 0; z < count; ++z) {
        std::vector<decltype(f(0, 0, 0))> values;
        for (int y = 0; y < height; ++y)
            for (int x = 0; x < width; ++x) values.push_back(f(x, y, z));
        pages.push_back(page(std::uint32_t(width), std::uint32_t(height), values));
    }
    return pages;
}

// The documented map (docs/decisions.md), written out here on its own:
// stored = round((value − min) · 65535 / (max − min)).
std::uint16_t mapped(double value, double min, double max) {
    return std::uint16_t(std::lround((value - min) * 65535.0 / (max - min)));
}

void expectSource(const Channel& channel, const std::string& type, double min, double max) {
    ASSERT_TRUE(channel.source.has_value()) << channel.name;
    EXPECT_EQ(channel.source->type, type);
    EXPECT_EQ(channel.source->min, min);
    EXPECT_EQ(channel.source->max, max);
}

// Values from -1 to 2 in steps that land exactly on stored values: -1, 0, 1, 2 are 0, 21845,
// 43690 and 65535 (65535 / 3 = 21845); 0.5 and 0.25 fall between.
float gridValue(int x, int y, int z) {
    if (z == 1 && y == 1) return x == 0 ? 0.5f : 0.25f;
    return float((x + y + z) % 4) - 1.0f;
}

TEST(Mapped, Float32PlainStackIsMappedFromItsRangeOntoSixteenBits) {
    const fs::path dir = testDir();
    const auto pages = pagesOf(4, 3, 3, gridValue, floatPage);
    writeRawTiff(dir / "little.tif", pages);
    writeRawTiff(dir / "big.tif", pages, "wb");  // big-endian floats: libtiff swaps them
    const LoadedStacks loaded = loadStacks({(dir / "little.tif").string()});
    const Volume& volume = loaded.volume;
    EXPECT_EQ(loaded.inputs[0].format, "tiff");
    EXPECT_EQ(volume.sample_type, SampleType::UInt16);
    ASSERT_EQ(volume.channels.size(), 1u);
    expectSource(volume.channels[0], "float32", -1, 2);
    EXPECT_EQ(volume.at(0, 0, 0, 0), 0);      // -1, the minimum
    EXPECT_EQ(volume.at(0, 1, 0, 0), 21845);  // 0
    EXPECT_EQ(volume.at(0, 2, 0, 0), 43690);  // 1
    EXPECT_EQ(volume.at(0, 3, 0, 0), 65535);  // 2, the maximum
    EXPECT_EQ(volume.at(0, 0, 1, 1), 32768);  // 0.5: 32767.5, rounded up
    EXPECT_EQ(volume.at(0, 1, 1, 1), 27306);  // 0.25: 27306.25
    for (int z = 0; z < 3; ++z)
        for (int y = 0; y < 3; ++y)
            for (int x = 0; x < 4; ++x) {
                EXPECT_EQ(volume.at(0, x, y, z), mapped(gridValue(x, y, z), -1, 2)) << x << "," << y << "," << z;
                // The recorded range turns stored values back into the file's, to half a step
                // (0.5 lies exactly half a step from its stored value; 1e-9 of that for rounding).
                EXPECT_NEAR(volume.channels[0].source->valueOf(volume.at(0, x, y, z)), gridValue(x, y, z),
                            0.5 * 3 / 65535.0 * (1 + 1e-9));
            }
    expectSameVoxels(volume, loadStacks({(dir / "big.tif").string()}).volume);
}

TEST(Mapped, Int16PlainStackIsMappedFromItsRange) {
    const fs::path dir = testDir();
    // -5 to 10: a span of 15, so every value lands on a multiple of 65535 / 15 = 4369.
    const auto value = [](int x, int y, int z) { return std::int16_t(-5 + (x + 3 * y + 5 * z) % 16); };
    writeRawTiff(dir / "narrow.tif", pagesOf(4, 3, 3, value, int16Page));
    const Volume narrow = loadStacks({(dir / "narrow.tif").string()}).volume;
    expectSource(narrow.channels[0], "int16", -5, 10);
    EXPECT_EQ(narrow.sample_type, SampleType::UInt16);
    for (int z = 0; z < 3; ++z)
        for (int y = 0; y < 3; ++y)
            for (int x = 0; x < 4; ++x)
                EXPECT_EQ(narrow.at(0, x, y, z), (value(x, y, z) + 5) * 4369) << x << "," << y << "," << z;
    EXPECT_EQ(narrow.at(0, 0, 0, 0), 0);      // -5
    EXPECT_EQ(narrow.at(0, 0, 0, 1), 21845);  // 0
    EXPECT_EQ(narrow.at(0, 2, 1, 2), 65535);  // 10
    // The whole int16 range: a span of 65535, so the map is an offset of 32768.
    const auto full = [](int x, int y, int z) {
        return std::int16_t(z == 0 && y == 0 && x == 0 ? -32768 : z == 1 && y == 2 && x == 3 ? 32767 : x - y * z);
    };
    writeRawTiff(dir / "full.tif", pagesOf(4, 3, 2, full, int16Page));
    const Volume whole = loadStacks({(dir / "full.tif").string()}).volume;
    expectSource(whole.channels[0], "int16", -32768, 32767);
    for (int z = 0; z < 2; ++z)
        for (int y = 0; y < 3; ++y)
            for (int x = 0; x < 4; ++x) EXPECT_EQ(whole.at(0, x, y, z), full(x, y, z) + 32768);
}

TEST(Mapped, ImageJFloatHyperstackMapsEachChannelFromItsOwnRange) {
    // Fiji saves 32-bit hyperstacks as float pages, channel fastest.
    const fs::path path = testDir() / "deconvolved.tif";
    // Channel 0 spans 0..1, channel 1 spans -100..100.
    const auto value = [](int x, int y, int z, int c) {
        if (c == 0) return float(x + 4 * y + 12 * z) / 35.0f;
        static const float steps[4] = {-100, 0, 50, 100};
        return steps[(x + y + z) % 4];
    };
    std::vector<RawPage> pages;
    for (int z = 0; z < 3; ++z)
        for (int c = 0; c < 2; ++c)
            pages.push_back(pagesOf(4, 3, 1, [&](int x, int y, int) { return value(x, y, z, c); }, floatPage)[0]);
    pages[0].description = "ImageJ=1.54f\nimages=6\nchannels=2\nslices=3\nhyperstack=true\nmode=composite\n"
                           "unit=micron\nspacing=0.5\nloop=false\nmin=-100.0\nmax=100.0\n";
    pages[0].resolution = {{5.0f, RESUNIT_NONE}};
    writeRawTiff(path, pages);
    const LoadedStacks loaded = loadStacks({path.string()});
    const Volume& volume = loaded.volume;
    EXPECT_EQ(loaded.inputs[0].format, "imagej-hyperstack");
    ASSERT_EQ(volume.channels.size(), 2u);
    expectSpacing(volume, {0.2, 0.2, 0.5});
    expectSource(volume.channels[0], "float32", 0, 1);
    expectSource(volume.channels[1], "float32", -100, 100);
    EXPECT_EQ(volume.at(0, 0, 0, 0), 0);
    EXPECT_EQ(volume.at(0, 3, 2, 2), 65535);  // 35 / 35
    EXPECT_EQ(volume.at(1, 0, 0, 0), 0);      // -100
    EXPECT_EQ(volume.at(1, 1, 0, 0), 32768);  // 0: 32767.5, rounded up
    EXPECT_EQ(volume.at(1, 2, 0, 0), 49151);  // 50: 49151.25
    EXPECT_EQ(volume.at(1, 3, 0, 0), 65535);  // 100
    for (int c = 0; c < 2; ++c)
        for (int z = 0; z < 3; ++z)
            for (int y = 0; y < 3; ++y)
                for (int x = 0; x < 4; ++x)
                    EXPECT_EQ(volume.at(c, x, y, z),
                              mapped(value(x, y, z, c), c == 0 ? 0 : -100, c == 0 ? 1 : 100))
                        << c << ":" << x << "," << y << "," << z;
}

TEST(Mapped, OmeTiffFloatAndInt16Planes) {
    const fs::path dir = testDir();
    const auto xml = [](const char* type) {
        return std::string("<OME><Image><Pixels DimensionOrder=\"XYZCT\" Type=\"") + type +
               "\" SizeX=\"4\" SizeY=\"3\" SizeZ=\"2\" SizeC=\"2\" SizeT=\"1\"/></Image></OME>";
    };
    // XYZCT: page = z + 2c. Channel c's sample (x, y, z) is (c + 1) · (x - 2 + 4z), so channel
    // 0 spans -2..5 and channel 1 spans -4..10.
    const auto value = [](int x, int z, int c) { return (c + 1) * (x - 2 + 4 * z); };
    std::vector<RawPage> floats, ints;
    for (int c = 0; c < 2; ++c)
        for (int z = 0; z < 2; ++z) {
            floats.push_back(pagesOf(4, 3, 1, [&](int x, int, int) { return float(value(x, z, c)) / 4.0f; }, floatPage)[0]);
            ints.push_back(pagesOf(4, 3, 1, [&](int x, int, int) { return std::int16_t(value(x, z, c)); }, int16Page)[0]);
        }
    floats[0].description = xml("float");
    ints[0].description = xml("int16");
    writeRawTiff(dir / "float.ome.tif", floats);
    writeRawTiff(dir / "int.ome.tif", ints);
    const LoadedStacks f = loadStacks({(dir / "float.ome.tif").string()});
    const LoadedStacks i = loadStacks({(dir / "int.ome.tif").string()});
    EXPECT_EQ(f.inputs[0].format, "ome-tiff");
    ASSERT_EQ(f.volume.channels.size(), 2u);
    ASSERT_EQ(i.volume.channels.size(), 2u);
    expectSource(f.volume.channels[0], "float32", -0.5, 1.25);
    expectSource(f.volume.channels[1], "float32", -1, 2.5);
    expectSource(i.volume.channels[0], "int16", -2, 5);
    expectSource(i.volume.channels[1], "int16", -4, 10);
    // The same values over the same ranges map alike, whatever their scale.
    expectSameVoxels(f.volume, i.volume);
    EXPECT_EQ(i.volume.at(1, 0, 0, 0), 0);      // -4
    EXPECT_EQ(i.volume.at(1, 3, 2, 1), 65535);  // 10
    EXPECT_EQ(i.volume.at(0, 2, 1, 0), 18724);  // 0 in -2..5: 2 · 65535 / 7 = 18724.29
    for (int c = 0; c < 2; ++c)
        for (int z = 0; z < 2; ++z)
            for (int x = 0; x < 4; ++x)
                EXPECT_EQ(i.volume.at(c, x, 1, z), mapped(value(x, z, c), -2.0 * (c + 1), 5.0 * (c + 1)));
}

TEST(Mapped, SectionSeriesTakeTheRangeOfTheWholeSeries) {
    const fs::path dir = testDir();
    // Float sections: -2 in the first, 3 in the last, so no one section holds the whole range
    // (a span of 5: multiples of 65535 / 5 = 13107).
    const auto value = [](int x, int, int z) { return float(-2 + 2 * z + x % 2); };
    fs::create_directories(dir / "float");
    for (int z = 0; z < 3; ++z)
        writeRawTiff(dir / "float" / fmt::format("z{}.tif", z + 1), pagesOf(4, 3, 1, [&](int x, int y, int) {
                         return value(x, y, z);
                     }, floatPage));
    const Volume f = loadStacks({(dir / "float").string()}).volume;
    expectSource(f.channels[0], "float32", -2, 3);
    for (int z = 0; z < 3; ++z)
        for (int x = 0; x < 4; ++x) EXPECT_EQ(f.at(0, x, 2, z), std::uint16_t((value(x, 0, z) + 2) * 13107));
    EXPECT_EQ(f.at(0, 1, 0, 1), 39321);  // 1
    // int16 sections through a pattern.
    const auto count = [](int x, int y, int z) { return std::int16_t(100 * z - 50 + x + y); };
    for (int z = 0; z < 3; ++z)
        writeRawTiff(dir / fmt::format("sec_{}.tif", z + 1), pagesOf(4, 3, 1, [&](int x, int y, int) {
                         return count(x, y, z);
                     }, int16Page));
    const Volume i = loadStacks({(dir / "sec_*.tif").string()}).volume;
    expectSource(i.channels[0], "int16", -50, 155);
    EXPECT_EQ(i.at(0, 0, 0, 0), 0);
    EXPECT_EQ(i.at(0, 3, 2, 2), 65535);
    for (int z = 0; z < 3; ++z)
        for (int y = 0; y < 3; ++y)
            for (int x = 0; x < 4; ++x) EXPECT_EQ(i.at(0, x, y, z), mapped(count(x, y, z), -50, 155));
    // A section of another type in the series is refused.
    writeRawTiff(dir / "float" / "z4.tif", {rawPage16(4, 3, 0)});
    expectLoadError({(dir / "float").string()}, (dir / "float" / "z4.tif").string(),
                    "section sample types differ: uint16 here but float32 in");
}

TEST(Mapped, AConstantChannelIsStoredAsZero) {
    const fs::path path = testDir() / "flat.tif";
    writeRawTiff(path, pagesOf(3, 3, 2, [](int, int, int) { return 7.5f; }, floatPage));
    const Volume volume = loadStacks({path.string()}).volume;
    expectSource(volume.channels[0], "float32", 7.5, 7.5);
    EXPECT_EQ(channelStats(volume, 0).max, 0u);
}

TEST(Mapped, MappedChannelsGoWithSixteenBitChannelsButNotEightBit) {
    const fs::path dir = testDir();
    writeRawTiff(dir / "float.tif", pagesOf(4, 4, 3, gridValue, floatPage));
    writeImageJHyperstack(patternVolume({4, 4, 3}, 1, SampleType::UInt16), (dir / "u16.tif").string());
    writeImageJHyperstack(patternVolume({4, 4, 3}, 1, SampleType::UInt8), (dir / "u8.tif").string());
    const Volume both = loadStacks({(dir / "float.tif").string(), (dir / "u16.tif").string()}).volume;
    ASSERT_EQ(both.channels.size(), 2u);
    EXPECT_TRUE(both.channels[0].source.has_value());
    EXPECT_FALSE(both.channels[1].source.has_value());
    EXPECT_EQ(both.at(1, 1, 1, 1), patternValue(SampleType::UInt16, 0, 1, 1, 1));
    expectLoadError({(dir / "float.tif").string(), (dir / "u8.tif").string()}, (dir / "u8.tif").string(),
                    "sample types differ: uint8 here but float32 (mapped to uint16) in " + (dir / "float.tif").string());
}

TEST(BadInput, NonFiniteFloatSamplesAreRefused) {
    const fs::path dir = testDir();
    const auto with = [](float odd, int odd_x, int odd_y, int odd_z) {
        return [=](int x, int y, int z) { return x == odd_x && y == odd_y && z == odd_z ? odd : float(x + y + z); };
    };
    writeRawTiff(dir / "nan.tif", pagesOf(4, 3, 3, with(std::nanf(""), 1, 2, 1), floatPage));
    expectLoadError({(dir / "nan.tif").string()}, (dir / "nan.tif").string(), "a NaN sample on page 2 at x=1, y=2");
    fs::create_directories(dir / "sections");
    for (int z = 0; z < 3; ++z)
        writeRawTiff(dir / "sections" / fmt::format("s{}.tif", z),
                     pagesOf(4, 3, 1, [&](int x, int y, int) {
                         return with(-std::numeric_limits<float>::infinity(), 3, 0, 2)(x, y, z);
                     }, floatPage));
    expectLoadError({(dir / "sections").string()}, (dir / "sections" / "s2.tif").string(),
                    "an infinite sample at x=3, y=0; tinviz maps float32 samples linearly");
}

TEST(BadInput, PageSampleFormatsDiffer) {
    const fs::path path = testDir() / "mixed.tif";
    std::vector<RawPage> pages{rawPage16(4, 4, 0), int16Page(4, 4, std::vector<std::int16_t>(16, -3))};
    writeRawTiff(path, pages);
    expectLoadError({path.string()}, path.string(),
                    "page sample types differ: page 2 is 16-bit signed integer but page 1 is 16-bit unsigned integer");
}

std::string descriptionOf(const fs::path& path) {
    TIFF* tif = TIFFOpen(path.c_str(), "r");
    EXPECT_NE(tif, nullptr);
    if (!tif) return {};
    char* text = nullptr;
    std::string description;
    if (TIFFGetField(tif, TIFFTAG_IMAGEDESCRIPTION, &text) && text) description = text;
    float x_resolution = 0;
    std::uint16_t unit = 0;
    TIFFGetField(tif, TIFFTAG_XRESOLUTION, &x_resolution);
    TIFFGetField(tif, TIFFTAG_RESOLUTIONUNIT, &unit);
    EXPECT_NEAR(x_resolution, 1 / 0.25, 1e-4);
    EXPECT_EQ(unit, RESUNIT_NONE);
    TIFFClose(tif);
    return description;
}

TEST(Writer, WritesTheImageJDescriptionFijiExpects) {
    const fs::path dir = testDir();
    writeImageJHyperstack(patternVolume({3, 3, 4}, 2, SampleType::UInt16, {0.25, 0.25, 0.5}),
                          (dir / "two.tif").string());
    EXPECT_EQ(descriptionOf(dir / "two.tif"),
              "ImageJ=1.54f\nimages=8\nchannels=2\nslices=4\nhyperstack=true\nmode=composite\n"
              "unit=micron\nspacing=0.5\nloop=false\n");
    writeImageJHyperstack(patternVolume({3, 3, 4}, 1, SampleType::UInt8, {0.25, 0.25, 2}),
                          (dir / "one.tif").string());
    EXPECT_EQ(descriptionOf(dir / "one.tif"),
              "ImageJ=1.54f\nimages=4\nslices=4\nunit=micron\nspacing=2\nloop=false\n");
    writeOmeTiff(patternVolume({3, 3, 4}, 2, SampleType::UInt8, {0.25, 0.25, 2}),
                 (dir / "x.ome.tif").string(), "XYCZT");
    const std::string xml = descriptionOf(dir / "x.ome.tif");
    EXPECT_NE(xml.find("DimensionOrder=\"XYCZT\""), std::string::npos) << xml;
    EXPECT_NE(xml.find("PhysicalSizeZ=\"2\" PhysicalSizeZUnit=\"\xC2\xB5m\""), std::string::npos) << xml;
    EXPECT_NE(xml.find("Type=\"uint8\""), std::string::npos) << xml;
}

TEST(Writer, FailureNamesThePathAndLeavesNothing) {
    const fs::path dir = testDir();
    const std::string path = (dir / "missing-folder" / "out.tif").string();
    const Volume volume = patternVolume({3, 3, 3}, 1, SampleType::UInt8);
    try {
        writeImageJHyperstack(volume, path);
        FAIL() << "writing into a missing folder must throw";
    } catch (const Error& error) {
        EXPECT_EQ(std::string(error.what()).rfind(path + ": ", 0), 0u) << error.what();
    }
    Volume overflowing = volume;
    overflowing.channels[0].voxels[5] = 300;
    const std::string out = (dir / "overflow.tif").string();
    EXPECT_THROW(writeOmeTiff(overflowing, out), Error);
    EXPECT_TRUE(fs::is_empty(dir)) << "no temporary or partial file may remain";
}


// histogram() counts chunks of a channel on several threads: every voxel once, whichever
// thread took its chunk, for channels shorter than a chunk, longer than several, and empty.
TEST(Histogram, CountsEveryVoxelOnceAcrossChunksAndThreads) {
    for (const std::size_t count : {std::size_t(0), std::size_t(1000), (std::size_t(1) << 22) * 3 + 12345}) {
        for (const SampleType type : {SampleType::UInt8, SampleType::UInt16}) {
            std::vector<std::uint16_t> voxels(count);
            std::uint32_t state = 12345u;  // a fixed linear congruential sequence
            const std::uint32_t modulus = sampleTypeMax(type) + 1;
            std::vector<std::uint64_t> expected(modulus, 0);
            for (auto& v : voxels) {
                state = state * 1664525u + 1013904223u;
                // Mostly a few dark values (as noise about a background), now and then any value.
                v = std::uint16_t((state >> 28) < 12 ? 3 + ((state >> 8) & 7) : (state >> 8) % modulus);
                ++expected[v];
            }
            const auto counted = histogram(voxels, type);
            ASSERT_EQ(counted.size(), std::size_t(modulus));
            EXPECT_EQ(counted, expected) << count << " voxels, " << sampleTypeName(type);
        }
    }
}

}  // namespace
}  // namespace tinviz
