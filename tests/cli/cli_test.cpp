// End-to-end tests of the tinviz command line: what a user types, what lands on disk.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sys/wait.h>

#include <nlohmann/json.hpp>
#include <tiffio.h>

#include "host/io/image_io.h"
#include "host/io/tiff_writer.h"
#include "tests/support/image_compare.h"
#include "tests/support/test_cli.h"

namespace {

namespace fs = std::filesystem;
using namespace tinviz;

using test::CliRun;
using test::readFile;
using test::runCli;
fs::path scratch(const std::string& name) { return test::scratchDir("cli", name); }

std::string data(const char* file) { return std::string(TINVIZ_SHARED_DATA_DIR) + "/" + file; }

#define REQUIRE_SHARED_DATA()                                                                   \
    if (!fs::exists(data("mesc-spindle-3ch.tif")))                                             \
    GTEST_SKIP() << "real stacks not found in " << TINVIZ_SHARED_DATA_DIR << " (../shared/data)"

double meanValue(const Image& image) {
    double sum = 0;
    for (float v : image.rgb) sum += v;
    return sum / double(image.rgb.size());
}

// Mean of each colour component over the image.
std::array<double, 3> meanRgb(const Image& image) {
    std::array<double, 3> m{};
    for (std::size_t i = 0; i < image.rgb.size(); ++i) m[i % 3] += image.rgb[i];
    for (double& x : m) x /= double(image.rgb.size() / 3);
    return m;
}

int countFiles(const fs::path& dir) {
    if (!fs::exists(dir)) return 0;
    int n = 0;
    for (const auto& e : fs::directory_iterator(dir)) n += e.is_regular_file() ? 1 : 0;
    return n;
}

// A failed command: non-zero exit, exactly one line on stderr that contains `needle`, and
// nothing written to the output folder.
void expectCleanFailure(const CliRun& r, const std::string& needle, const fs::path& out_dir) {
    EXPECT_NE(r.exit_code, 0);
    EXPECT_NE(r.err.find(needle), std::string::npos) << "stderr: " << r.err;
    ASSERT_FALSE(r.err.empty());
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << "stderr: " << r.err;
    EXPECT_EQ(countFiles(out_dir), 0) << "output written despite the error";
}

Volume smallVolume(int channels, std::array<int, 3> size = {12, 10, 6}) {
    Volume v;
    v.size = size;
    v.spacing_um = {0.5, 0.5, 1.5};
    v.sample_type = SampleType::UInt8;
    for (int c = 0; c < channels; ++c) {
        Channel ch;
        ch.voxels.resize(v.voxelCount());
        for (std::size_t i = 0; i < ch.voxels.size(); ++i) ch.voxels[i] = std::uint16_t((i * (c + 3)) % 256);
        v.channels.push_back(std::move(ch));
    }
    return v;
}

TEST(Cli, HelpOnEveryCommand) {
    const fs::path dir = scratch("help");
    for (const char* cmd : {"--help", "render --help", "info --help", "devices --help", "bench --help", "view --help"}) {
        const CliRun r = runCli(cmd, dir);
        EXPECT_EQ(r.exit_code, 0) << cmd;
        EXPECT_NE(r.out.find("Usage"), std::string::npos) << cmd << ": " << r.out;
    }
}

TEST(Cli, RendersTheDemoWithEveryView) {
    const fs::path dir = scratch("demo");
    const CliRun r = runCli("render --demo --width 96 --height 80 --format png,tiff,exr -o " + (dir / "out").string(), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    for (const char* ext : {"png", "tif", "exr"}) {
        for (const char* name : {"channel-0", "channel-1", "channel-2", "combined"}) {
            const Image image = readImage((dir / "out" / (std::string(name) + "." + ext)).string());
            EXPECT_EQ(image.width, 96);
            EXPECT_EQ(image.height, 80);
        }
        const Image tiles = readImage((dir / "out" / (std::string("mosaic.") + ext)).string());
        EXPECT_EQ(tiles.width, 4 * 96 + 3 * 4);
        EXPECT_EQ(tiles.height, 80);
    }
    EXPECT_EQ(countFiles(dir / "out"), 15) << "stray temporary files left behind";
    // Each structure shows in its own colour: membrane green, vesicles red, DNA blue.
    const auto membrane = meanRgb(readImage((dir / "out/channel-0.png").string()));
    const auto vesicles = meanRgb(readImage((dir / "out/channel-1.png").string()));
    const auto dna = meanRgb(readImage((dir / "out/channel-2.png").string()));
    EXPECT_GT(membrane[1], 2 * membrane[0]);
    EXPECT_GT(vesicles[0], 2 * vesicles[1]);
    EXPECT_GT(dna[2], 2 * dna[0]);
    for (const auto& m : {membrane, vesicles, dna}) EXPECT_GT(m[0] + m[1] + m[2], 0.01);
}

TEST(Cli, RendersTheRealHyperstackAndTheColocPair) {
    REQUIRE_SHARED_DATA();
    const fs::path dir = scratch("real");
    CliRun r = runCli("render " + data("mesc-spindle-3ch.tif") + " --width 64 --height 64 -o " + (dir / "mesc").string(), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    for (int c = 0; c < 3; ++c)
        EXPECT_GT(meanValue(readImage((dir / "mesc" / ("channel-" + std::to_string(c) + ".png")).string())), 0.003)
            << "channel " << c << " is black";
    EXPECT_FALSE(fs::exists(dir / "mesc/channel-3.png"));
    r = runCli("render " + data("coloc-green.tif") + " " + data("coloc-red.tif") +
                   " --width 64 --height 48 --shading off -o " + (dir / "coloc").string(), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(fs::exists(dir / "coloc/channel-1.png"));
    EXPECT_FALSE(fs::exists(dir / "coloc/channel-2.png"));
    EXPECT_GT(meanValue(readImage((dir / "coloc/combined.png").string())), 0.003);
}

TEST(Cli, InfoJsonReportsTheFacts) {
    REQUIRE_SHARED_DATA();
    const fs::path dir = scratch("info");
    CliRun r = runCli("info --json " + data("mesc-spindle-3ch.tif"), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["channels"], 3);
    EXPECT_EQ(j["size"], nlohmann::json({100, 100, 40}));
    EXPECT_EQ(j["dtype"], "uint16");
    EXPECT_NEAR(j["spacing_um"][0].get<double>(), 0.22495, 1e-4);
    EXPECT_NEAR(j["spacing_um"][2].get<double>(), 0.5, 1e-9);
    const int mins[3] = {612, 498, 545}, maxs[3] = {7361, 5840, 8256};
    const double means[3] = {1370, 877, 988};
    for (int c = 0; c < 3; ++c) {
        EXPECT_EQ(j["stats"][c]["min"], mins[c]);
        EXPECT_EQ(j["stats"][c]["max"], maxs[c]);
        EXPECT_NEAR(j["stats"][c]["mean"].get<double>(), means[c], 1.0);
    }
    r = runCli("info --json " + data("coloc-green.tif") + " " + data("coloc-red.tif"), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["channels"], 2);
    EXPECT_EQ(j["size"], nlohmann::json({172, 152, 33}));
    EXPECT_EQ(j["dtype"], "uint8");
    EXPECT_NEAR(j["spacing_um"][2].get<double>(), 0.64609, 1e-5);
    EXPECT_NEAR(j["stats"][0]["mean"].get<double>(), 11.7, 0.1);
    EXPECT_NEAR(j["stats"][1]["mean"].get<double>(), 9.0, 0.1);
    // The text form says the same in words.
    r = runCli("info " + data("mesc-spindle-3ch.tif"), dir);
    ASSERT_EQ(r.exit_code, 0);
    EXPECT_NE(r.out.find("100 x 100 x 40"), std::string::npos) << r.out;
}

// A float32 stack (what deconvolution writes), 4x3x2, values -1..2; `with_nan` puts a NaN at
// x=1, y=1 of page 2.
void writeFloatStack(const fs::path& path, bool with_nan = false) {
    TIFF* tif = TIFFOpen(path.c_str(), "w");
    ASSERT_NE(tif, nullptr);
    for (int z = 0; z < 2; ++z) {
        TIFFSetField(tif, TIFFTAG_IMAGEWIDTH, 4u);
        TIFFSetField(tif, TIFFTAG_IMAGELENGTH, 3u);
        TIFFSetField(tif, TIFFTAG_BITSPERSAMPLE, 32);
        TIFFSetField(tif, TIFFTAG_SAMPLESPERPIXEL, 1);
        TIFFSetField(tif, TIFFTAG_SAMPLEFORMAT, SAMPLEFORMAT_IEEEFP);
        TIFFSetField(tif, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
        TIFFSetField(tif, TIFFTAG_ROWSPERSTRIP, 3u);
        std::array<float, 12> values{};
        for (int i = 0; i < 12; ++i) values[std::size_t(i)] = float((i + z) % 4) - 1.0f;
        if (with_nan && z == 1) values[5] = std::nanf("");
        ASSERT_GE(TIFFWriteEncodedStrip(tif, 0, values.data(), tmsize_t(sizeof(values))), 0);
        ASSERT_TRUE(TIFFWriteDirectory(tif));
    }
    TIFFClose(tif);
}

TEST(Cli, InfoSaysWhatFloatSamplesWereMappedFrom) {
    const fs::path dir = scratch("info-float");
    writeFloatStack(dir / "deconvolved.tif");
    CliRun r = runCli("info --json " + (dir / "deconvolved.tif").string(), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["dtype"], "uint16");
    EXPECT_EQ(j["stats"][0]["min"], 0);
    EXPECT_EQ(j["stats"][0]["max"], 65535);
    // -1, 0, 1, 2 in equal numbers: stored 0, 21845, 43690, 65535.
    EXPECT_EQ(j["stats"][0]["mean"].get<double>(), 32767.5);
    EXPECT_EQ(j["stats"][0]["mapped_from"], nlohmann::json({{"dtype", "float32"}, {"min", -1.0}, {"max", 2.0}}));
    r = runCli("info " + (dir / "deconvolved.tif").string(), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_NE(r.out.find("values mapped from float32 -1..2 onto 0..65535"), std::string::npos) << r.out;
    // A NaN is refused in one line naming the file.
    writeFloatStack(dir / "nan.tif", true);
    expectCleanFailure(runCli("info " + (dir / "nan.tif").string(), dir), (dir / "nan.tif").string() +
                       ": a NaN sample on page 2 at x=1, y=1", dir / "out");
}

TEST(Cli, SpacingOverrideAndCameraFlags) {
    const fs::path dir = scratch("flags");
    writeImageJHyperstack(smallVolume(2), (dir / "in.tif").string());
    CliRun r = runCli("info --json --spacing 1,2,3 " + (dir / "in.tif").string(), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_EQ(nlohmann::json::parse(r.out)["spacing_um"], nlohmann::json({1.0, 2.0, 3.0}));
    // A camera inside the volume, looking along +z.
    r = runCli("render " + (dir / "in.tif").string() +
                   " --width 32 --height 32 --eye 2.7,2.2,1 --look-at 2.7,2.2,5 --up 0,-1,0 --fov 60 --step 0.1"
                   " --shading off --classification pre --early-termination 0 -o " + (dir / "out").string(),
               dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_EQ(countFiles(dir / "out"), 4);
    r = runCli("render " + (dir / "in.tif").string() + " --eye 1,2 -o " + (dir / "bad").string(), dir);
    EXPECT_NE(r.exit_code, 0);
}

// True when this machine has an OpenCL device; the backend tests need one.
bool haveOpenCl(const fs::path& dir) { return runCli("devices", dir).exit_code == 0; }

TEST(Cli, DevicesAreListedAndBadDevicesRefused) {
    const fs::path dir = scratch("devices");
    if (!haveOpenCl(dir)) GTEST_SKIP() << "no OpenCL device on this machine";
    CliRun r = runCli("devices", dir);
    EXPECT_NE(r.out.find("0*: "), std::string::npos) << r.out;  // device 0 is listed, one is the default
    r = runCli("devices --json", dir);
    ASSERT_EQ(r.exit_code, 0);
    const auto j = nlohmann::json::parse(r.out);
    ASSERT_GE(j.size(), 1u);
    EXPECT_GT(j[0]["compute_units"].get<int>(), 0);
    expectCleanFailure(runCli("render --demo --width 8 --height 8 --device no-such-thing -o " + (dir / "out").string(), dir),
                       "valid devices: 0 = ", dir / "out");
}

TEST(Cli, NoOpenClPlatformSaysWhatToDo) {
    const fs::path dir = scratch("no-platform");
    // An empty vendors folder hides every OpenCL driver from the ICD loader.
    fs::create_directories(dir / "no-vendors");
    const std::string env = "OCL_ICD_VENDORS=" + (dir / "no-vendors").string();
    const CliRun r = runCli("render --demo --width 8 --height 8 -o " + (dir / "out").string(), dir, env);
    expectCleanFailure(r, "no OpenCL platform found", dir / "out");
    EXPECT_NE(r.err.find("pocl-opencl-icd"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("--backend reference"), std::string::npos) << r.err;
    // The suggested way out works.
    const CliRun ok = runCli("render --demo --width 8 --height 8 --backend reference -o " + (dir / "ref").string(), dir, env);
    EXPECT_EQ(ok.exit_code, 0) << ok.err;
    EXPECT_EQ(countFiles(dir / "ref"), 5);
}

TEST(Cli, BothBackendsRenderTheSameImages) {
    const fs::path dir = scratch("backends");
    if (!haveOpenCl(dir)) GTEST_SKIP() << "no OpenCL device on this machine";
    const std::string common = "render --demo --width 72 --height 56 --format exr --fov 25 ";
    ASSERT_EQ(runCli(common + "--backend reference -o " + (dir / "ref").string(), dir).exit_code, 0);
    ASSERT_EQ(runCli(common + "--backend opencl -o " + (dir / "cl").string(), dir).exit_code, 0);
    for (const char* name : {"channel-0.exr", "channel-1.exr", "channel-2.exr", "combined.exr"}) {
        const Image reference = readImage((dir / "ref" / name).string()), result = readImage((dir / "cl" / name).string());
        // EXR stores half floats: a relative error of 2^-11, far inside the kernel tolerance.
        const auto c = test::compareImages(reference, result, std::string("cli_") + name);
        EXPECT_TRUE(c.passed) << c.report;
    }
}

TEST(Cli, DeviceBudgetRendersFromTheLevelThatFitsAndSaysSo) {
    const fs::path dir = scratch("budget");
    if (!haveOpenCl(dir)) GTEST_SKIP() << "no OpenCL device on this machine";
    // The demo (257×257×64×3 uint8) takes 32 MiB on the device with its masks and distance
    // field; level 1 (129×129×64) 8.5 MiB.
    const std::string common = "render --demo --width 64 --height 48 --fov 25 ";
    auto r = runCli(common + "--device-budget 16 --brick-cache off -o " + (dir / "capped").string(), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_NE(r.out.find("from pyramid level 1 (too large for the device)"), std::string::npos) << r.out;
    EXPECT_NE(r.err.find("(it needs 32.3 MiB, over the budget of 16.0 MiB): rendering from level 1 of its pyramid "
                         "(129x129x64 voxels"),
              std::string::npos)
        << r.err;
    ASSERT_EQ(runCli(common + "-o " + (dir / "full").string(), dir).exit_code, 0);
    const Image capped = readImage((dir / "capped" / "combined.png").string());
    const Image full = readImage((dir / "full" / "combined.png").string());
    ASSERT_EQ(capped.rgb.size(), full.rgb.size());
    double energy = 0;
    for (float v : capped.rgb) energy += v;
    EXPECT_GT(energy, 1.0) << "the capped render is empty";
    EXPECT_NE(capped.rgb, full.rgb) << "a budget below the volume changed nothing";
    r = runCli(common + "--device-budget 64 -o " + (dir / "roomy").string(), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_EQ(r.out.find("pyramid level"), std::string::npos) << r.out;
    EXPECT_EQ(readImage((dir / "roomy" / "combined.png").string()).rgb, full.rgb);
    for (const char* bad : {"0", "-5", "lots"}) {
        r = runCli(common + "--device-budget " + bad + " -o " + (dir / "bad").string(), dir);
        EXPECT_NE(r.exit_code, 0) << bad;
        EXPECT_NE(r.err.find("--device-budget"), std::string::npos) << r.err;
        EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << "one line: " << r.err;
        EXPECT_FALSE(fs::exists(dir / "bad")) << bad;
    }
    for (const char* command : {"animate", "view"}) {
        const std::string help = runCli(std::string(command) + " --help", dir).out;
        EXPECT_NE(help.find("--device-budget"), std::string::npos) << command;
        EXPECT_NE(help.find("--brick-cache"), std::string::npos) << command;
    }

    // The brick cache (the default). 32 MiB hold every brick (1024 slots of 28.8 KiB) beside
    // level 2: the frame is the full one. 16 MiB hold 482 of them.
    r = runCli(common + "--device-budget 32 -o " + (dir / "cached").string(), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_NE(r.err.find("up to 1024 of its 1024 bricks are cached on the device at a time"), std::string::npos) << r.err;
    EXPECT_NE(r.out.find(", full resolution from a brick cache ("), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("; pyramid level 2 for the rest; too large for the device)"), std::string::npos) << r.out;
    EXPECT_EQ(readImage((dir / "cached" / "combined.png").string()).rgb, full.rgb);
    r = runCli(common + "--device-budget 16 -o " + (dir / "small-cache").string(), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_NE(r.err.find("up to 482 of its 1024 bricks are cached"), std::string::npos) << r.err;
    r = runCli(common + "--brick-cache maybe -o " + (dir / "bad").string(), dir);
    EXPECT_NE(r.exit_code, 0);
    EXPECT_NE(r.err.find("--brick-cache"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << "one line: " << r.err;
    EXPECT_FALSE(fs::exists(dir / "bad"));
}

TEST(Cli, LevelOfDetailFlagsOnRenderAnimateAndBench) {
    const fs::path dir = scratch("lod");
    if (!haveOpenCl(dir)) GTEST_SKIP() << "no OpenCL device on this machine";
    // Far from the phantom, so that the footprint reaches the coarser levels.
    const std::string common = "render --demo --width 64 --height 48 --format exr --fov 10 ";
    ASSERT_EQ(runCli(common + "--lod off -o " + (dir / "off").string(), dir).exit_code, 0);
    auto r = runCli(common + "--lod on --lod-bias 1 -o " + (dir / "on").string(), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const Image off = readImage((dir / "off" / "combined.exr").string());
    const Image on = readImage((dir / "on" / "combined.exr").string());
    ASSERT_EQ(off.rgb.size(), on.rgb.size());
    double difference = 0, energy = 0;
    for (std::size_t i = 0; i < off.rgb.size(); ++i) {
        difference = std::max(difference, double(std::abs(off.rgb[i] - on.rgb[i])));
        energy += off.rgb[i];
    }
    EXPECT_GT(energy, 1.0) << "the demo rendered nothing";
    EXPECT_GT(difference, 1e-3) << "--lod on changed nothing";
    for (const char* command : {"animate", "bench"}) {
        r = runCli(std::string(command) + " --help", dir);
        EXPECT_NE(r.out.find("--lod "), std::string::npos) << command;
        EXPECT_NE(r.out.find("--lod-bias"), std::string::npos) << command;
    }
    r = runCli("bench --help", dir);
    EXPECT_NE(r.out.find("--large"), std::string::npos);
}

TEST(Cli, AdaptiveSamplingFlagsOnRenderAnimateAndBench) {
    const fs::path dir = scratch("adaptive");
    if (!haveOpenCl(dir)) GTEST_SKIP() << "no OpenCL device on this machine";
    const std::string common = "render --demo --width 72 --height 56 --format exr --fov 25 ";
    auto r = runCli(common + "--sampling adaptive --adaptive-tolerance 0.02 -o " + (dir / "adaptive").string(), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_NE(r.out.find("rays per pixel"), std::string::npos) << r.out;
    ASSERT_EQ(runCli(common + "--sampling exact -o " + (dir / "exact").string(), dir).exit_code, 0);
    test::ImageTolerance bound;  // issue 9's bound for adaptive sampling against exact
    bound.agree_fraction = 0.99;
    bound.worst = 16.0 / 255;
    bound.mean = bound.signed_mean = 1.0;
    for (const char* name : {"channel-0.exr", "combined.exr"}) {
        const auto c = test::compareImages(readImage((dir / "exact" / name).string()),
                                           readImage((dir / "adaptive" / name).string()), std::string("cli_adaptive_") + name,
                                           bound);
        EXPECT_TRUE(c.passed) << c.report;
    }
    r = runCli(common + "--sampling fast -o " + (dir / "bad").string(), dir);
    EXPECT_NE(r.exit_code, 0);
    EXPECT_NE(r.err.find("--sampling"), std::string::npos) << r.err;
    r = runCli(common + "--adaptive-tolerance 2 -o " + (dir / "bad").string(), dir);
    EXPECT_NE(r.exit_code, 0);
    EXPECT_NE(r.err.find("--adaptive-tolerance"), std::string::npos) << r.err;
    for (const char* command : {"animate", "bench"}) {
        r = runCli(std::string(command) + " --help", dir);
        EXPECT_NE(r.out.find("--sampling"), std::string::npos) << command;
        EXPECT_NE(r.out.find("--adaptive-tolerance"), std::string::npos) << command;
    }
}

TEST(Cli, ViewRefusesBadInputBeforeServing) {
    const fs::path dir = scratch("view-bad");
    // Each of these must end at once with one line; none may start serving.
    expectCleanFailure(runCli("view " + (dir / "missing.tif").string(), dir), "missing.tif", dir / "out");
    expectCleanFailure(runCli("view", dir), "no input", dir / "out");
    expectCleanFailure(runCli("view --demo --host 999.1.1.1", dir), "999.1.1.1", dir / "out");
    expectCleanFailure(runCli("view --demo --port 70000", dir), "--port", dir / "out");
    expectCleanFailure(runCli("view --demo --backend vulkan", dir), "--backend", dir / "out");
    std::ofstream(dir / "scene.json") << R"({"channels": [{"colour": [1, 0, 0]}]})";
    expectCleanFailure(runCli("view --demo --scene " + (dir / "scene.json").string(), dir), "channels[0].colour",
                       dir / "out");
}

TEST(Cli, BadInputFailsCleanly) {
    REQUIRE_SHARED_DATA();
    const fs::path dir = scratch("bad");
    const std::string out = " -o " + (dir / "out").string();

    expectCleanFailure(runCli("render " + (dir / "missing.tif").string() + out, dir), "missing.tif", dir / "out");

    // Truncated: a real file cut in half.
    const std::string whole = readFile(data("coloc-green.tif"));
    std::ofstream(dir / "truncated.tif", std::ios::binary).write(whole.data(), std::streamsize(whole.size() / 2));
    expectCleanFailure(runCli("render " + (dir / "truncated.tif").string() + out, dir), "truncated.tif", dir / "out");

    // Not a TIFF at all.
    std::ofstream(dir / "text.tif") << "this is not an image\n";
    expectCleanFailure(runCli("info " + (dir / "text.tif").string(), dir), "text.tif", dir / "out");

    // Channels whose sizes differ.
    writeImageJHyperstack(smallVolume(1, {12, 10, 6}), (dir / "a.tif").string());
    writeImageJHyperstack(smallVolume(1, {12, 11, 6}), (dir / "b.tif").string());
    expectCleanFailure(runCli("render " + (dir / "a.tif").string() + " " + (dir / "b.tif").string() + out, dir),
                       "b.tif", dir / "out");

    // Unsupported sample type: 64-bit float (32-bit float is read: InfoSaysWhatFloatSamplesWereMappedFrom).
    {
        TIFF* t = TIFFOpen((dir / "float.tif").c_str(), "w");
        ASSERT_NE(t, nullptr);
        for (int page = 0; page < 3; ++page) {
            TIFFSetField(t, TIFFTAG_IMAGEWIDTH, 4);
            TIFFSetField(t, TIFFTAG_IMAGELENGTH, 4);
            TIFFSetField(t, TIFFTAG_BITSPERSAMPLE, 64);
            TIFFSetField(t, TIFFTAG_SAMPLESPERPIXEL, 1);
            TIFFSetField(t, TIFFTAG_SAMPLEFORMAT, SAMPLEFORMAT_IEEEFP);
            TIFFSetField(t, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
            TIFFSetField(t, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
            TIFFSetField(t, TIFFTAG_ROWSPERSTRIP, 4);
            double row[16] = {};
            TIFFWriteEncodedStrip(t, 0, row, sizeof row);
            TIFFWriteDirectory(t);
        }
        TIFFClose(t);
    }
    expectCleanFailure(runCli("render " + (dir / "float.tif").string() + out, dir),
                       "float.tif: unsupported sample type 64-bit floating point", dir / "out");

    // Absurd dimensions: a header that claims 60000 x 60000 pixels per page and 2 pages.
    {
        TIFF* t = TIFFOpen((dir / "huge.tif").c_str(), "w");
        ASSERT_NE(t, nullptr);
        for (int page = 0; page < 2; ++page) {
            TIFFSetField(t, TIFFTAG_IMAGEWIDTH, 60000);
            TIFFSetField(t, TIFFTAG_IMAGELENGTH, 60000);
            TIFFSetField(t, TIFFTAG_BITSPERSAMPLE, 16);
            TIFFSetField(t, TIFFTAG_SAMPLESPERPIXEL, 1);
            TIFFSetField(t, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
            TIFFSetField(t, TIFFTAG_ROWSPERSTRIP, 1);
            TIFFSetField(t, TIFFTAG_COMPRESSION, COMPRESSION_DEFLATE);
            std::vector<std::uint16_t> row(60000, 0);
            TIFFWriteEncodedStrip(t, 0, row.data(), tmsize_t(row.size() * 2));
            TIFFWriteDirectory(t);
        }
        TIFFClose(t);
    }
    expectCleanFailure(runCli("render --spacing 1,1,1 " + (dir / "huge.tif").string() + out, dir), "huge.tif",
                       dir / "out");

    // Scene errors name the file and the position or field.
    writeImageJHyperstack(smallVolume(2), (dir / "ok.tif").string());
    std::ofstream(dir / "syntax.json") << "{\n  \"render\": {\"width\": 64,,}\n}\n";
    expectCleanFailure(runCli("render " + (dir / "ok.tif").string() + " --scene " + (dir / "syntax.json").string() + out, dir),
                       "line 2", dir / "out");
    std::ofstream(dir / "field.json") << R"({"channels": [{"window": [200, 100]}]})";
    expectCleanFailure(runCli("render " + (dir / "ok.tif").string() + " --scene " + (dir / "field.json").string() + out, dir),
                       "channels[0].window", dir / "out");
    std::ofstream(dir / "many.json") << R"({"channels": [{}, {}, {}]})";
    expectCleanFailure(runCli("render " + (dir / "ok.tif").string() + " --scene " + (dir / "many.json").string() + out, dir),
                       "channels", dir / "out");
    expectCleanFailure(runCli("render " + (dir / "ok.tif").string() + " --scene " + (dir / "nope.json").string() + out, dir),
                       "nope.json", dir / "out");

    // Issue 10 §4: a background outside [0, 1] named by its flag; nine channels named by file.
    expectCleanFailure(runCli("render " + (dir / "ok.tif").string() + " --background 5,5,5" + out, dir),
                       "--background 5,5,5: each of R, G, B must be in [0, 1]", dir / "out");
    writeImageJHyperstack(smallVolume(5, {12, 10, 6}), (dir / "five.tif").string());
    writeImageJHyperstack(smallVolume(4, {12, 10, 6}), (dir / "four.tif").string());
    expectCleanFailure(runCli("render " + (dir / "five.tif").string() + " " + (dir / "four.tif").string() + out, dir),
                       "four.tif (4 channels): 9 channels in all; at most 8 can be rendered together", dir / "out");

    // Issue 11: render modes and clipping, refused by flag or field before anything is written.
    const std::string ok = " " + (dir / "ok.tif").string();
    expectCleanFailure(runCli("render" + ok + " --crop 1,2,3" + out, dir),
                       "--crop 1,2,3: expected 6 comma-separated numbers, got 3", dir / "out");
    expectCleanFailure(runCli("render" + ok + " --crop 5,0,0,1,1,1" + out, dir), "render.crop: X0 = 5 must be below X1 = 1",
                       dir / "out");
    expectCleanFailure(runCli("render" + ok + " --clip 1,1,1,0,0,0" + out, dir), "--clip 1,1,1,0,0,0: the normal NX,NY,NZ is zero",
                       dir / "out");
    expectCleanFailure(runCli("render" + ok + " --clip 1,1,1,0,0,x" + out, dir),
                       "--clip 1,1,1,0,0,x: expected 6 comma-separated numbers", dir / "out");
    expectCleanFailure(runCli("render" + ok + " --mode iso --classification pre" + out, dir),
                       "mode iso has no meaning with pre-classification", dir / "out");
    expectCleanFailure(runCli("render" + ok + " --mode maximum" + out, dir), "--mode", dir / "out");
    // Issue 12: level of detail.
    expectCleanFailure(runCli("render" + ok + " --lod maybe" + out, dir), "--lod", dir / "out");
    expectCleanFailure(runCli("render" + ok + " --lod-bias 9" + out, dir), "--lod-bias", dir / "out");
}

// The OpenImageIO module (host/oiio/) is loaded only by what needs it. The test executables are
// told where it is (TINVIZ_OIIO_MODULE, tests/CMakeLists.txt); these tests point that at a
// missing file, or unset it so that the CLI searches for the module itself.
std::string missingModule(const fs::path& dir) { return "TINVIZ_OIIO_MODULE=" + (dir / "no-such-module.so").string(); }

TEST(Cli, PngAndTiffOutputNeverLoadTheOpenImageIoModule) {
    const fs::path dir = scratch("module-not-needed");
    const std::string env = missingModule(dir);
    CliRun r = runCli("render --demo --width 32 --height 24 --backend reference --format png,tiff -o " +
                          (dir / "out").string(), dir, env);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    EXPECT_EQ(countFiles(dir / "out"), 10);  // 3 channels, combined, mosaic; PNG and TIFF each
    writeImageJHyperstack(smallVolume(2), (dir / "small.tif").string());
    r = runCli("info " + (dir / "small.tif").string(), dir, env);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    r = runCli("--help", dir, env);
    EXPECT_EQ(r.exit_code, 0) << r.err;
}

TEST(Cli, MissingOpenImageIoModuleIsOneClearLine) {
    const fs::path dir = scratch("module-missing");
    const std::string env = missingModule(dir);
    CliRun r = runCli("render --demo --width 32 --height 24 --backend reference --format exr -o " + (dir / "out").string(),
                      dir, env);
    expectCleanFailure(r, "OpenImageIO module", dir / "out");
    EXPECT_NE(r.err.find("no-such-module.so"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("TINVIZ_OIIO_MODULE"), std::string::npos) << r.err;

    writeImageJHyperstack(smallVolume(1), (dir / "small.tif").string());
    r = runCli("histogram " + (dir / "small.tif").string() + " -o " + (dir / "plots").string(), dir, env);
    expectCleanFailure(r, "OpenImageIO module", dir / "plots");
}

TEST(Cli, OpenImageIoModuleIsFoundBesideTheExecutable) {
    const fs::path dir = scratch("module-found");
    const CliRun r = runCli("render --demo --width 32 --height 24 --backend reference --format exr -o " +
                                (dir / "out").string(), dir, "env -u TINVIZ_OIIO_MODULE");
    EXPECT_EQ(r.exit_code, 0) << r.err;
    const Image combined = readImage((dir / "out" / "combined.exr").string());
    EXPECT_EQ(combined.width, 32);
    EXPECT_GT(meanValue(combined), 0.0);
}

// Which shared objects a run loads (the dynamic loader's own account: LD_DEBUG=files).
std::string loadedObjects(const std::string& args, const fs::path& dir, const std::string& name) {
    const fs::path log_dir = dir / ("ld-" + name);
    fs::create_directories(log_dir);
    const CliRun r = runCli(args, dir, "LD_DEBUG=files LD_DEBUG_OUTPUT=" + (log_dir / "log").string());
    EXPECT_EQ(r.exit_code, 0) << args << ": " << r.err;
    std::string all;
    for (const auto& e : fs::directory_iterator(log_dir)) all += readFile(e.path());
    EXPECT_NE(all.find("calling init"), std::string::npos) << "LD_DEBUG wrote nothing for " << args;
    return all;
}

bool loads(const std::string& log, const std::string& library) { return log.find(library) != std::string::npos; }

TEST(Cli, CommandsThatDoNotRenderLoadNeitherOpenClDriversNorOpenImageIo) {
    const fs::path dir = scratch("start-up-loads");
    writeImageJHyperstack(smallVolume(2), (dir / "small.tif").string());
    const std::string tif = (dir / "small.tif").string();
    for (const auto& [name, args] : {std::pair{"help", std::string("--help")}, std::pair{"render-help", std::string("render --help")},
                                     std::pair{"info", "info " + tif}, std::pair{"info-json", "info --json " + tif}}) {
        const std::string log = loadedObjects(args, dir, name);
        EXPECT_FALSE(loads(log, "libpocl")) << args << " set up PoCL";
        EXPECT_FALSE(loads(log, "libtinviz_oiio")) << args << " loaded the OpenImageIO module";
        EXPECT_FALSE(loads(log, "libOpenImageIO")) << args << " loaded OpenImageIO";
    }
    // Plotting histograms needs the module (OpenImageIO's text) but still no OpenCL device; this
    // also shows that the log does see a dlopen'ed module.
    const std::string log = loadedObjects("histogram " + tif + " -o " + (dir / "plots").string(), dir, "histogram");
    EXPECT_TRUE(loads(log, "libtinviz_oiio")) << "the histogram plot did not load the module";
    EXPECT_FALSE(loads(log, "libpocl")) << "histogram set up PoCL";
    // A PNG render with the reference backend needs neither.
    const std::string render = loadedObjects(
        "render " + tif + " --width 16 --height 16 --backend reference -o " + (dir / "out").string(), dir, "render");
    EXPECT_FALSE(loads(render, "libtinviz_oiio")) << "a PNG render loaded the OpenImageIO module";
    EXPECT_FALSE(loads(render, "libpocl")) << "a reference render set up PoCL";
}

}  // namespace
