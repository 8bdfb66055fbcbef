// Pre-processing (METHOD §3, docs/preprocessing.md): hand-computed cases for every step, the
// OpenCL kernels against the reference bit for bit, the pipeline parser's errors, and the
// `tinviz preprocess` command end to end.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>
#include <sys/wait.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "host/error.h"
#include "host/opencl/devices.h"
#include "host/preprocess/preprocess.h"
#include "host/io/stack_loader.h"
#include "host/io/tiff_writer.h"
#include "tests/support/test_cli.h"
#include "tests/support/test_opencl.h"

namespace {

namespace fs = std::filesystem;
using namespace tinviz;

using test::CliRun;
using test::readFile;
using test::runCli;
fs::path scratch(const std::string& name) { return test::scratchDir("preprocess", name); }
using test::openClUnavailable;
using test::testDevice;

using Values = std::vector<std::uint16_t>;

Volume volumeOf(std::array<int, 3> size, const Values& values, SampleType type = SampleType::UInt8) {
    Volume v;
    v.size = size;
    v.spacing_um = {0.25, 0.25, 0.75};
    v.sample_type = type;
    v.channels.push_back({"c0", values, std::nullopt});
    return v;
}

Values reference(std::array<int, 3> size, const Values& values, const Pipeline& pipeline,
                 SampleType type = SampleType::UInt8) {
    Volume v = volumeOf(size, values, type);
    preprocessReference(v, 0, pipeline);
    return v.channels[0].voxels;
}

// ---- the OpenCL device, shared by the tests (one program build per run) -------------------

OpenClPreprocessor& preprocessor() {
    static std::unique_ptr<OpenClPreprocessor> p = std::make_unique<OpenClPreprocessor>(testDevice());
    return *p;
}

#define REQUIRE_OPENCL()                                                                  \
    if (const std::string why = openClUnavailable(); !why.empty())                       \
    GTEST_SKIP() << "no OpenCL device: " << why

// ---- median -------------------------------------------------------------------------------

TEST(Median, ThreeByThreeOnAnEvenWidthSlice) {
    // 4×3 (even width, odd height). Corner (0,0): clamping repeats the corner four times and
    // its neighbours twice: {3,3,3,3,9,9,8,8,200} -> 8. Centre (1,1): {3,9,1,8,200,2,4,6,5} -> 5:
    // the outlier 200 is gone.
    const Values in{3, 9, 1, 7,  //
                    8, 200, 2, 0,  //
                    4, 6, 5, 250};
    const Values expected{8, 3, 7, 2,  //
                          6, 5, 6, 5,  //
                          6, 5, 6, 5};
    EXPECT_EQ(reference({4, 3, 1}, in, {MedianStep{3, false}}), expected);
}

TEST(Median, ThreeAndFiveOnAnOddSlice) {
    const Values in{12, 0, 7, 7, 40,  //
                    3, 90, 8, 1, 2,   //
                    5, 5, 60, 9, 6,   //
                    11, 4, 0, 30, 6,  //
                    2, 14, 3, 8, 255};
    // Corner (4,4): rows {3,4,4} × cols {3,4,4} = {30,6,6, 8,255,255, 8,255,255} -> 30.
    const Values expected3{12, 7, 7, 7, 7,  //
                           5, 7, 7, 7, 6,   //
                           5, 5, 8, 6, 6,   //
                           5, 5, 8, 8, 8,   //
                           4, 3, 8, 8, 30};
    const Values expected5{7, 7, 7, 7, 7,  //
                           7, 7, 7, 7, 7,  //
                           5, 7, 7, 7, 7,  //
                           4, 5, 6, 8, 6,  //
                           3, 5, 8, 8, 8};
    EXPECT_EQ(reference({5, 5, 1}, in, {MedianStep{3, false}}), expected3);
    EXPECT_EQ(reference({5, 5, 1}, in, {MedianStep{5, false}}), expected5);
}

TEST(Median, TwoDimensionalStaysInItsSlice) {
    // Slices 0 and 2 are bright, slice 1 dark: slice by slice nothing changes, in 3-D the dark
    // slice (outvoted 18 to 9 in every window) becomes bright.
    Values in(27, 100);
    for (int i = 9; i < 18; ++i) in[std::size_t(i)] = 0;
    EXPECT_EQ(reference({3, 3, 3}, in, {MedianStep{3, false}}), in);
    EXPECT_EQ(reference({3, 3, 3}, in, {MedianStep{3, true}}), Values(27, 100));
}

TEST(Median, ThreeDimensionalWithClampedZ) {
    // 3×2×3, values (7x + 3y + 11z) mod 17; voxel (0,0,0): window z {0,0,1} × y {0,0,1} ×
    // x {0,0,1} = {0,0,7, 0,0,7, 3,3,10} twice and {11,11,1, 11,11,1, 14,14,4}: sorted, rank 13
    // of 27 is 3.
    Values in;
    for (int z = 0; z < 3; ++z)
        for (int y = 0; y < 2; ++y)
            for (int x = 0; x < 3; ++x) in.push_back(std::uint16_t((x * 7 + y * 3 + z * 11) % 17));
    const Values expected{3, 7, 8, 4, 7, 8, 7, 7, 8, 8, 8, 7, 8, 8, 5, 8, 8, 5};
    EXPECT_EQ(reference({3, 2, 3}, in, {MedianStep{3, true}}), expected);
}

// ---- stretch, equalize, threshold ---------------------------------------------------------

TEST(Stretch, FullRangeRoundsHalfUp) {
    // lo = 10 (0 %), hi = 50 (100 %): (v − 10)·255/40 = 0, 63.75, 127.5, 191.25, 255.
    EXPECT_EQ(reference({5, 1, 1}, {10, 20, 30, 40, 50}, {StretchStep{0, 100}}), (Values{0, 64, 128, 191, 255}));
}

TEST(Stretch, PercentilesClampBothEnds) {
    // 0..9 once each: nearest rank 20 % -> 2nd value = 1, 80 % -> 8th value = 7.
    const Values in{0, 1, 2, 3, 4, 5, 6, 7, 8, 9};
    EXPECT_EQ(reference({10, 1, 1}, in, {StretchStep{20, 80}}), (Values{0, 0, 43, 85, 128, 170, 213, 255, 255, 255}));
    // 16-bit: 65535/6 = 10922.5 -> 10923, ·2 = 21845, ·3 = 32767.5 -> 32768.
    EXPECT_EQ(reference({10, 1, 1}, in, {StretchStep{20, 80}}, SampleType::UInt16),
              (Values{0, 0, 10923, 21845, 32768, 43690, 54613, 65535, 65535, 65535}));
}

TEST(Stretch, ConstantChannelIsUnchanged) {
    EXPECT_EQ(reference({4, 1, 1}, Values(4, 77), {StretchStep{}}), Values(4, 77));
}

TEST(Equalize, TinyHistogram) {
    // Values 2 (×2), 5 (×3), 9 (×2), 200 (×1): cdf 2, 5, 7, 8; cdf_min 2, N − cdf_min = 6.
    // 2 -> 0, 5 -> 255·3/6 = 127.5 -> 128, 9 -> 255·5/6 = 212.5 -> 213, 200 -> 255.
    const Values in{5, 2, 9, 5, 200, 2, 9, 5};
    EXPECT_EQ(reference({8, 1, 1}, in, {EqualizeStep{}}), (Values{128, 0, 213, 128, 255, 0, 213, 128}));
    EXPECT_EQ(reference({4, 2, 1}, in, {EqualizeStep{}}, SampleType::UInt16),
              (Values{32768, 0, 54613, 32768, 65535, 0, 54613, 32768}));
    const auto table = equalizationTable(histogram(volumeOf({8, 1, 1}, in), 0), 255);
    ASSERT_EQ(table.size(), 256u);
    EXPECT_EQ(table[0], 0);    // below the smallest present value
    EXPECT_EQ(table[7], 128);  // between present values: the cdf is flat
}

TEST(Equalize, SingleValueIsUnchanged) {
    EXPECT_EQ(reference({3, 1, 1}, Values(3, 9), {EqualizeStep{}}), Values(3, 9));
}

TEST(Threshold, BelowTheLevelBecomesZero) {
    EXPECT_EQ(reference({5, 1, 1}, {0, 4, 5, 6, 255}, {ThresholdStep{5}}), (Values{0, 0, 5, 6, 255}));
}

TEST(Pipeline, StepsRunInTheGivenOrder) {
    // Threshold then stretch differs from stretch then threshold.
    const Values in{10, 20, 30, 40, 50};
    EXPECT_EQ(reference({5, 1, 1}, in, {ThresholdStep{30}, StretchStep{0, 100}}), (Values{0, 0, 153, 204, 255}));
    EXPECT_EQ(reference({5, 1, 1}, in, {StretchStep{0, 100}, ThresholdStep{30}}), (Values{0, 64, 128, 191, 255}));
}

TEST(Pipeline, OnlyTheNamedChannelChanges) {
    Volume v = volumeOf({3, 1, 1}, {1, 2, 3});
    v.channels.push_back({"c1", {1, 2, 3}, std::nullopt});
    preprocessReference(v, 1, {ThresholdStep{3}});
    EXPECT_EQ(v.channels[0].voxels, (Values{1, 2, 3}));
    EXPECT_EQ(v.channels[1].voxels, (Values{0, 0, 3}));
    EXPECT_THROW(preprocessReference(v, 2, {ThresholdStep{3}}), Error);
    EXPECT_THROW(preprocessReference(v, 0, {MedianStep{4, false}}), Error);
    EXPECT_THROW(preprocessReference(v, 0, {MedianStep{9, true}}), Error);
}

// ---- parsePipeline ------------------------------------------------------------------------

TEST(ParsePipeline, EveryStep) {
    const auto j = nlohmann::json::parse(R"([{"median": 3}, {"median3d": 5}, {"stretch": [1, 99]},
        {"stretch": true}, {"equalize": true}, {"threshold": 120}])");
    const Pipeline p = parsePipeline(j, "channels[0].preprocess", "scene.json");
    ASSERT_EQ(p.size(), 6u);
    EXPECT_EQ(std::get<MedianStep>(p[0]).k, 3);
    EXPECT_FALSE(std::get<MedianStep>(p[0]).three_d);
    EXPECT_EQ(std::get<MedianStep>(p[1]).k, 5);
    EXPECT_TRUE(std::get<MedianStep>(p[1]).three_d);
    EXPECT_EQ(std::get<StretchStep>(p[2]).low_percent, 1);
    EXPECT_EQ(std::get<StretchStep>(p[2]).high_percent, 99);
    EXPECT_EQ(std::get<StretchStep>(p[3]).low_percent, 0.5);
    EXPECT_EQ(std::get<StretchStep>(p[3]).high_percent, 99.8);
    EXPECT_TRUE(std::holds_alternative<EqualizeStep>(p[4]));
    EXPECT_EQ(std::get<ThresholdStep>(p[5]).level, 120u);
    EXPECT_TRUE(parsePipeline(nlohmann::json::array(), "p", "s").empty());
}

std::string parseError(const char* text) {
    try {
        parsePipeline(nlohmann::json::parse(text), "channels[0].preprocess", "scene.json");
    } catch (const Error& e) {
        return e.what();
    }
    return "(no error)";
}

TEST(ParsePipeline, ErrorsNameTheField) {
    EXPECT_EQ(parseError(R"([{"median": 3}, {"median": 4}])"),
              "scene.json: channels[0].preprocess[1].median: 4 is not an odd size from 3 to 15");
    EXPECT_NE(parseError(R"([{"median": 17}])").find("preprocess[0].median: 17 is not an odd size"), std::string::npos);
    EXPECT_NE(parseError(R"([{"median": 3.5}])").find("preprocess[0].median: 3.5"), std::string::npos);
    EXPECT_NE(parseError(R"([{"median3d": 9}])").find("preprocess[0].median3d: 9 is not an odd size from 3 to 7"),
              std::string::npos);
    EXPECT_NE(parseError(R"([{"blur": 3}])").find("scene.json: channels[0].preprocess[0].blur: unknown step"),
              std::string::npos);
    EXPECT_NE(parseError(R"([{"median": 3, "equalize": true}])").find("preprocess[0]: expected an object with exactly one key"),
              std::string::npos);
    EXPECT_NE(parseError(R"([3])").find("preprocess[0]: expected an object"), std::string::npos);
    EXPECT_NE(parseError(R"({"median": 3})").find("channels[0].preprocess: expected an array"), std::string::npos);
    EXPECT_NE(parseError(R"([{"stretch": [99, 1]}])").find("preprocess[0].stretch: low percentile 99 is not below"),
              std::string::npos);
    EXPECT_NE(parseError(R"([{"stretch": [0.5, 120]}])").find("preprocess[0].stretch: percentile 120 is outside 0..100"),
              std::string::npos);
    EXPECT_NE(parseError(R"([{"stretch": [1]}])").find("preprocess[0].stretch: [1] is not [low, high]"),
              std::string::npos);
    EXPECT_NE(parseError(R"([{"equalize": false}])").find("preprocess[0].equalize: expected true"), std::string::npos);
    EXPECT_NE(parseError(R"([{"threshold": -1}])").find("preprocess[0].threshold: -1 is not a data value"),
              std::string::npos);
    EXPECT_NE(parseError(R"([{"threshold": 70000}])").find("preprocess[0].threshold: 70000"), std::string::npos);
    for (const char* text : {R"([{"median": 4}])", R"([{"blur": 3}])", R"([{"stretch": [99, 1]}])"})
        EXPECT_EQ(parseError(text).find('\n'), std::string::npos) << "one line: " << text;
}

// ---- OpenCL against the reference ---------------------------------------------------------

// Odd sizes, a dark background with repeated values (equal keys stress the selection) and
// noise over the whole range of the sample type.
Volume randomVolume(SampleType type, std::array<int, 3> size, unsigned seed) {
    std::mt19937 rng(seed);
    const std::uint32_t top = sampleTypeMax(type);
    std::uniform_int_distribution<std::uint32_t> value(0, top), coin(0, 9);
    Volume v = volumeOf(size, {}, type);
    v.channels[0].voxels.resize(v.voxelCount());
    for (auto& x : v.channels[0].voxels) {
        const std::uint32_t c = coin(rng);
        x = std::uint16_t(c < 3 ? 0 : c < 5 ? top / 7 : value(rng));
    }
    return v;
}

void expectSameOnBothBackends(const Volume& input, const Pipeline& pipeline, const std::string& what,
                              bool must_change = true) {
    Volume ref = input, ocl = input;
    preprocessReference(ref, 0, pipeline);
    preprocessor().apply(ocl, 0, pipeline);
    const Values &a = ref.channels[0].voxels, &b = ocl.channels[0].voxels;
    std::size_t differing = 0, first = a.size();
    for (std::size_t i = 0; i < a.size(); ++i)
        if (a[i] != b[i]) differing++, first = std::min(first, i);
    EXPECT_EQ(differing, 0u) << what << ": first difference at voxel " << first << ": reference "
                             << (differing ? a[first] : 0) << ", OpenCL " << (differing ? b[first] : 0);
    if (must_change) {
        EXPECT_NE(a, input.channels[0].voxels) << what << ": the step changed nothing, tests nothing";
    }
}

TEST(OpenCl, EveryStepMatchesTheReferenceBitForBit) {
    REQUIRE_OPENCL();
    for (SampleType type : {SampleType::UInt8, SampleType::UInt16}) {
        const Volume v = randomVolume(type, {37, 23, 9}, type == SampleType::UInt8 ? 1u : 2u);
        const std::string t = sampleTypeName(type);
        for (int k : {3, 5, 11}) expectSameOnBothBackends(v, {MedianStep{k, false}}, fmt::format("{} median {}", t, k));
        for (int k : {3, 5}) expectSameOnBothBackends(v, {MedianStep{k, true}}, fmt::format("{} median3d {}", t, k));
        // The default percentiles may already span the full range of uniform noise.
        expectSameOnBothBackends(v, {StretchStep{}}, t + " stretch", false);
        expectSameOnBothBackends(v, {StretchStep{10, 90}}, t + " stretch 10-90");
        expectSameOnBothBackends(v, {EqualizeStep{}}, t + " equalize");
        expectSameOnBothBackends(v, {ThresholdStep{sampleTypeMax(type) / 2}}, t + " threshold");
        expectSameOnBothBackends(v,
                                 {MedianStep{3, false}, MedianStep{3, true}, StretchStep{1, 99}, EqualizeStep{},
                                  ThresholdStep{sampleTypeMax(type) / 3}},
                                 t + " whole pipeline");
    }
}

TEST(OpenCl, LargestWindowsAndThinVolumes) {
    REQUIRE_OPENCL();
    // Windows larger than the volume: clamping repeats the edges many times over.
    const Volume thin = randomVolume(SampleType::UInt16, {5, 3, 2}, 3u);
    expectSameOnBothBackends(thin, {MedianStep{kMaxMedianSize2d, false}}, "median 15 on 5x3x2");
    expectSameOnBothBackends(thin, {MedianStep{kMaxMedianSize3d, true}}, "median3d 7 on 5x3x2");
    const Volume v = randomVolume(SampleType::UInt8, {19, 17, 7}, 4u);
    expectSameOnBothBackends(v, {MedianStep{kMaxMedianSize2d, false}}, "median 15");
    expectSameOnBothBackends(v, {MedianStep{kMaxMedianSize3d, true}}, "median3d 7");
}

TEST(OpenCl, HandComputedCase) {
    REQUIRE_OPENCL();
    Volume v = volumeOf({4, 3, 1}, {3, 9, 1, 7, 8, 200, 2, 0, 4, 6, 5, 250});
    preprocessor().apply(v, 0, {MedianStep{3, false}});
    EXPECT_EQ(v.channels[0].voxels, (Values{8, 3, 7, 2, 6, 5, 6, 5, 6, 5, 6, 5}));
    Volume s = volumeOf({10, 1, 1}, {0, 1, 2, 3, 4, 5, 6, 7, 8, 9}, SampleType::UInt16);
    preprocessor().apply(s, 0, {StretchStep{20, 80}});
    EXPECT_EQ(s.channels[0].voxels, (Values{0, 0, 10923, 21845, 32768, 43690, 54613, 65535, 65535, 65535}));
}

std::string data(const char* file) { return std::string(TINVIZ_SHARED_DATA_DIR) + "/" + file; }

TEST(OpenCl, RealStackMedianAndStretchMatchTheReference) {
    REQUIRE_OPENCL();
    if (!fs::exists(data("mesc-spindle-3ch.tif")))
        GTEST_SKIP() << "real stacks not found in " << TINVIZ_SHARED_DATA_DIR << " (../shared/data)";
    const Volume input = loadStacks({data("mesc-spindle-3ch.tif")}).volume;
    const Pipeline pipeline{MedianStep{3, false}, StretchStep{}};
    Volume ref = input, ocl = input;
    double ref_ms = 0, ocl_ms = 0;
    for (int c = 0; c < int(input.channels.size()); ++c) {
        auto t0 = std::chrono::steady_clock::now();
        preprocessReference(ref, c, pipeline);
        auto t1 = std::chrono::steady_clock::now();
        preprocessor().apply(ocl, c, pipeline);
        auto t2 = std::chrono::steady_clock::now();
        ref_ms += std::chrono::duration<double, std::milli>(t1 - t0).count();
        ocl_ms += std::chrono::duration<double, std::milli>(t2 - t1).count();
        EXPECT_EQ(ref.channels[c].voxels, ocl.channels[c].voxels) << "channel " << c;
        // Stretched onto the full range: both ends are reached.
        const auto [lo, hi] = std::minmax_element(ref.channels[c].voxels.begin(), ref.channels[c].voxels.end());
        EXPECT_EQ(*lo, 0);
        EXPECT_EQ(*hi, 65535);
    }
    std::printf("[ timing   ] mesc median 3 + stretch, 3 channels: reference %.0f ms, OpenCL %.0f ms\n", ref_ms,
                ocl_ms);
}

// ---- tinviz preprocess --------------------------------------------------------------------

// Two channels with structure and noise, written as an ImageJ hyperstack.
Volume twoChannels(SampleType type) {
    Volume v = randomVolume(type, {21, 15, 5}, 7u);
    v.spacing_um = {0.3, 0.3, 1.2};
    v.channels.push_back(randomVolume(type, {21, 15, 5}, 8u).channels[0]);
    v.channels[0].name = "c0";
    v.channels[1].name = "c1";
    return v;
}

void expectSameGeometry(const Volume& a, const Volume& b) {
    EXPECT_EQ(a.size, b.size);
    EXPECT_EQ(a.sample_type, b.sample_type);
    ASSERT_EQ(a.channels.size(), b.channels.size());
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(a.spacing_um[i], b.spacing_um[i], 1e-5 * b.spacing_um[i]) << "axis " << i;
}

TEST(PreprocessCommand, WritesAHyperstackWithTheSameSpacing) {
    for (SampleType type : {SampleType::UInt16, SampleType::UInt8}) {
        const fs::path dir = scratch(std::string("roundtrip-") + sampleTypeName(type));
        const Volume input = twoChannels(type);
        writeImageJHyperstack(input, (dir / "in.tif").string());
        const CliRun r = runCli(fmt::format("preprocess {} -o {} --median 3 --stretch 1,99 --equalize --threshold 9 "
                                            "--backend reference",
                                            (dir / "in.tif").string(), (dir / "out.tif").string()),
                                dir);
        ASSERT_EQ(r.exit_code, 0) << r.err;
        EXPECT_NE(r.out.find("out.tif"), std::string::npos) << r.out;
        const Volume output = loadStacks({(dir / "out.tif").string()}).volume;
        expectSameGeometry(output, input);
        Volume expected = input;
        const Pipeline pipeline{MedianStep{3, false}, StretchStep{1, 99}, EqualizeStep{}, ThresholdStep{9}};
        for (int c = 0; c < 2; ++c) {
            preprocessReference(expected, c, pipeline);
            EXPECT_EQ(output.channels[c].voxels, expected.channels[c].voxels) << sampleTypeName(type) << " c" << c;
        }
    }
}

TEST(PreprocessCommand, OneChannelLeavesTheOthersIdentical) {
    const fs::path dir = scratch("channel");
    const Volume input = twoChannels(SampleType::UInt16);
    writeImageJHyperstack(input, (dir / "in.tif").string());
    const CliRun r = runCli(fmt::format("preprocess {} -o {} --median3d 3 --channel 1 --backend reference",
                                        (dir / "in.tif").string(), (dir / "out.tif").string()),
                            dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const Volume output = loadStacks({(dir / "out.tif").string()}).volume;
    expectSameGeometry(output, input);
    EXPECT_EQ(output.channels[0].voxels, input.channels[0].voxels);
    Volume expected = input;
    preprocessReference(expected, 1, {MedianStep{3, true}});
    EXPECT_EQ(output.channels[1].voxels, expected.channels[1].voxels);
    EXPECT_NE(output.channels[1].voxels, input.channels[1].voxels);
}

TEST(PreprocessCommand, OpenClBackendWritesWhatTheReferenceWrites) {
    REQUIRE_OPENCL();
    const fs::path dir = scratch("opencl");
    writeImageJHyperstack(twoChannels(SampleType::UInt8), (dir / "in.tif").string());
    for (const char* backend : {"opencl", "reference"}) {
        const CliRun r = runCli(fmt::format("preprocess {} -o {}/{}.tif --median 5 --stretch 0.5,99.8 --backend {}",
                                            (dir / "in.tif").string(), dir.string(), backend, backend),
                                dir);
        ASSERT_EQ(r.exit_code, 0) << backend << ": " << r.err;
    }
    const Volume a = loadStacks({(dir / "opencl.tif").string()}).volume;
    const Volume b = loadStacks({(dir / "reference.tif").string()}).volume;
    expectSameGeometry(a, b);
    for (std::size_t c = 0; c < b.channels.size(); ++c) EXPECT_EQ(a.channels[c].voxels, b.channels[c].voxels) << c;
}

TEST(PreprocessCommand, BadInputFailsCleanly) {
    const fs::path dir = scratch("bad");
    writeImageJHyperstack(twoChannels(SampleType::UInt8), (dir / "in.tif").string());
    const std::string in = (dir / "in.tif").string(), out = (dir / "out.tif").string();
    const std::pair<std::string, std::string> cases[] = {
        {"--median 4", "--median 4: not an odd size from 3 to 15"},
        {"--median3d 9", "--median3d 9: not an odd size from 3 to 7"},
        {"--stretch 99,1", "--stretch 99,1"},
        {"--stretch 1", "--stretch 1"},
        {"--threshold 300", "--threshold 300: above the largest uint8 value 255"},
        {"--median 3 --channel 2", "--channel 2: the input has 2 channel(s)"},
        {"", "nothing to do"},
        {"--median 3 --frobnicate", "frobnicate"},
    };
    for (const auto& [args, needle] : cases) {
        const CliRun r = runCli(fmt::format("preprocess {} -o {} --backend reference {}", in, out, args), dir);
        EXPECT_NE(r.exit_code, 0) << args;
        EXPECT_NE(r.err.find(needle), std::string::npos) << args << ": " << r.err;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << args << ": " << r.err;
        EXPECT_FALSE(fs::exists(out)) << args << ": output written despite the error";
    }
    const CliRun cuda = runCli(fmt::format("preprocess {} -o {} --median 3 --backend cuda", in, out), dir);
    EXPECT_NE(cuda.exit_code, 0);
    EXPECT_NE(cuda.err.find("--backend"), std::string::npos) << cuda.err;
    EXPECT_FALSE(fs::exists(out));
    const CliRun png = runCli(fmt::format("preprocess {} -o {}/out.png --median 3", in, dir.string()), dir);
    EXPECT_NE(png.exit_code, 0);
    EXPECT_NE(png.err.find("name it .tif or .tiff"), std::string::npos) << png.err;
    EXPECT_FALSE(fs::exists(dir / "out.png"));
    const CliRun missing = runCli(fmt::format("preprocess {}/none.tif -o {} --median 3", dir.string(), out), dir);
    EXPECT_NE(missing.exit_code, 0);
    EXPECT_EQ(std::count(missing.err.begin(), missing.err.end(), '\n'), 1) << missing.err;
    EXPECT_FALSE(fs::exists(out));
    // Nothing but the input and the captured streams is left in the folder (no temporaries).
    int files = 0;
    for (const auto& e : fs::directory_iterator(dir)) files += e.is_regular_file() ? 1 : 0;
    EXPECT_EQ(files, 3);
}

TEST(PreprocessCommand, HelpNamesTheOrder) {
    const fs::path dir = scratch("help");
    const CliRun r = runCli("preprocess --help", dir);
    EXPECT_EQ(r.exit_code, 0);
    EXPECT_NE(r.out.find("median, median3d, stretch, equalize, threshold"), std::string::npos) << r.out;
}

}  // namespace
