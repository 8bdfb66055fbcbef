// The session: the per-frame pipeline behind every command and the viewer.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <cstdlib>
#include <string>

#include <fmt/format.h>

#include "host/error.h"
#include "host/io/stack_loader.h"
#include "host/session/load_progress.h"
#include "host/session/session.h"
#include "tests/support/image_compare.h"
#include "tests/support/test_opencl.h"
#include "tests/support/test_volumes.h"

namespace tinviz {
namespace {

LoadedStacks stacks() {
    LoadedStacks loaded;
    loaded.volume = test::makeVolume({24, 20, 12}, {0.2, 0.2, 0.6}, 2, [](int c, int x, int y, int z) {
        return (x * 11 + y * 7 + z * 5 + c * 3) % 200 + (x > 8 && x < 16 && y > 6 && y < 14 ? 50 : 0);
    });
    loaded.inputs.push_back({"synthetic", "tiff", 2, true, {}, nullptr});
    return loaded;
}

SessionOptions reference(bool keep_raw = true) {
    SessionOptions o;
    o.backend.kind = BackendKind::Reference;
    o.keep_raw = keep_raw;
    return o;
}

Scene withPipeline(int channel, Pipeline pipeline) {
    Scene s;
    s.channels.resize(std::size_t(channel) + 1);
    s.channels[std::size_t(channel)].preprocess = std::move(pipeline);
    return s;
}

TEST(Session, PreprocessesAsTheSceneSaysAndBackToRaw) {
    const Volume raw = stacks().volume;
    Session session(stacks(), withPipeline(1, {ThresholdStep{120}}), reference());
    Volume expected = raw;
    preprocessReference(expected, 1, {ThresholdStep{120}});
    EXPECT_EQ(session.volume().channels[1].voxels, expected.channels[1].voxels);
    EXPECT_EQ(session.volume().channels[0].voxels, raw.channels[0].voxels);
    EXPECT_EQ(session.histograms()[1], histogram(expected, 1));

    // Another pipeline runs from the raw voxels, not on top of the first.
    session.setScene(withPipeline(1, {ThresholdStep{60}}));
    expected = raw;
    preprocessReference(expected, 1, {ThresholdStep{60}});
    EXPECT_EQ(session.volume().channels[1].voxels, expected.channels[1].voxels);

    session.setScene(Scene{});
    EXPECT_EQ(session.volume().channels[1].voxels, raw.channels[1].voxels);
    EXPECT_EQ(session.histograms()[1], histogram(raw, 1));
}

TEST(Session, ARefusedSceneChangesNothing) {
    Session session(stacks(), Scene{}, reference());
    const Scene before = session.scene();
    const auto voxels = session.volume().channels[0].voxels;
    const auto tables = session.setup().unit_tables;

    // The pipeline is fine, the curve leaves the window: resolved before any voxel changes.
    Scene bad = withPipeline(0, {ThresholdStep{100}});
    bad.channels[0].window = std::array<double, 2>{0, 255};
    bad.channels[0].bezier = {{0, 0}, {300, 1}};
    EXPECT_THROW(session.setScene(bad), Error);
    EXPECT_EQ(session.scene(), before);
    EXPECT_EQ(session.volume().channels[0].voxels, voxels);
    EXPECT_EQ(session.setup().unit_tables, tables);

    Scene too_many;
    too_many.channels.resize(3);
    EXPECT_THROW(session.setScene(too_many), Error);
    EXPECT_EQ(session.scene(), before);
}

TEST(Session, ResolvingWithCachedHistogramsEqualsResolvingFromTheVolume) {
    Session session(stacks(), withPipeline(0, {StretchStep{1, 99}}), reference());
    Scene moved = session.scene();
    moved.camera.eye = Vec3{1, 2, -9};
    moved.channels[0].auto_window_percentiles = {2, 97};
    const RenderSetup cached = session.resolve(moved);
    const RenderSetup direct = resolveScene(moved, session.volume());
    EXPECT_EQ(cached.unit_tables, direct.unit_tables);
    EXPECT_EQ(cached.params.channels[0].window_low, direct.params.channels[0].window_low);
    EXPECT_EQ(cached.params.channels[0].window_high, direct.params.channels[0].window_high);
    EXPECT_EQ(cached.view.eye, direct.view.eye);
}

TEST(Session, WithoutRawCopiesAPipelineCannotChange) {
    Session session(stacks(), withPipeline(0, {ThresholdStep{100}}), reference(false));
    try {
        session.setScene(Scene{});
        FAIL() << "expected an error";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("channels[0].preprocess"), std::string::npos) << e.what();
    }
    // A camera change needs no raw voxels.
    Scene moved = session.scene();
    moved.camera.eye = Vec3{1, 2, -9};
    session.setScene(moved);
    EXPECT_EQ(session.setup().view.eye, (Vec3{1, 2, -9}));
}

TEST(Session, RendersEveryChannelAndTheOverview) {
    Scene scene;
    scene.render.width = 32;
    scene.render.height = 24;
    Session session(stacks(), scene, reference());
    const RenderResult frame = session.render();
    ASSERT_EQ(frame.channels.size(), 2u);
    EXPECT_EQ(frame.combined.width, 32);
    EXPECT_EQ(frame.combined.height, 24);
    const Image overview = session.overview(session.setup());
    EXPECT_EQ(overview.width, 32);
    const Image tiles = mosaicOf(frame, session.setup(), &overview);
    EXPECT_EQ(tiles.width, 4 * 32 + 3 * 4);  // four views in a row, 4-pixel gutters
}

// Backend::lastCastMs is the frame less what came before its cast: on a first frame with level
// of detail (the pyramid built, and for OpenCL the levels bricked and classified) less than
// lastFrameMs.
TEST(Session, TheCastTimeLeavesOutTheSetUp) {
    Scene scene;
    scene.render.width = 32;
    scene.render.height = 24;
    scene.render.lod = true;
    std::vector<SessionOptions> kinds = {reference()};
    if (test::openClUnavailable().empty()) {
        SessionOptions opencl;
        opencl.backend.device = test::testDevice();
        kinds.push_back(opencl);
    }
    for (const SessionOptions& options : kinds) {
        Session session(stacks(), scene, options);
        const char* kind = backendKindName(options.backend.kind);
        session.render();
        const Backend& backend = session.backend();
        EXPECT_GT(backend.lastCastMs(), 0.0) << kind;
        EXPECT_LT(backend.lastCastMs(), backend.lastFrameMs()) << kind;
        session.render();
        EXPECT_GT(backend.lastCastMs(), 0.0) << kind;
        EXPECT_LE(backend.lastCastMs(), backend.lastFrameMs()) << kind;
    }
}

// One copy of the voxels (SessionOptions::release_voxels): the same frames, scenes, histograms
// and plots as a session that keeps them; the voxels are filled again before anything reads them.
TEST(Session, ReleasingTheVoxelsChangesNoFrameSceneOrPlot) {
    if (const std::string why = test::openClUnavailable(); !why.empty()) GTEST_SKIP() << "no OpenCL device: " << why;
    const Volume raw = stacks().volume;
    Scene scene = withPipeline(1, {ThresholdStep{120}});
    scene.render.width = 40;
    scene.render.height = 30;
    SessionOptions keep;
    keep.backend.device = test::testDevice();
    keep.keep_raw = true;
    SessionOptions release = keep;
    release.release_voxels = true;
    Session kept(stacks(), scene, keep), given(stacks(), scene, release);
    EXPECT_FALSE(given.voxelsReleased());  // nothing bricked yet
    const RenderResult first = given.render();
    EXPECT_EQ(first.combined.rgb, kept.render().combined.rgb);
    // Given back only on a CPU device, where the bricks are host memory.
    const bool cpu = (selectDevice(test::testDevice()).device.getInfo<CL_DEVICE_TYPE>() & CL_DEVICE_TYPE_CPU) != 0;
    if (cpu) {
        EXPECT_TRUE(given.voxelsReleased());
        EXPECT_TRUE(given.volume().channels[0].voxels.empty());
        EXPECT_EQ(given.volume().size, raw.size);  // the shape stays
    }
    // A change of pre-processing reads the raw and current voxels: filled again first.
    Scene changed = scene;
    changed.channels[1].preprocess = {ThresholdStep{60}};
    given.setScene(changed);
    kept.setScene(changed);
    EXPECT_FALSE(given.voxelsReleased());
    EXPECT_EQ(given.volume().channels[0].voxels, raw.channels[0].voxels);
    EXPECT_EQ(given.volume().channels[1].voxels, kept.volume().channels[1].voxels);
    EXPECT_EQ(given.histograms(), kept.histograms());
    EXPECT_EQ(given.render().combined.rgb, kept.render().combined.rgb);
    // Rendered again, given back again; the plots and volumeWithVoxels fill them again.
    EXPECT_EQ(given.voxelsReleased(), cpu);
    const auto plots = given.histogramPlots(), expected_plots = kept.histogramPlots();
    ASSERT_EQ(plots.size(), expected_plots.size());
    for (std::size_t c = 0; c < plots.size(); ++c) EXPECT_EQ(plots[c].rgb, expected_plots[c].rgb) << c;
    EXPECT_FALSE(given.voxelsReleased());
    EXPECT_EQ(given.volumeWithVoxels().channels[1].voxels, kept.volume().channels[1].voxels);
}

// An OME-Zarr store of `levels` (uncompressed, one chunk per level and channel axis "c"), each
// level's scale its spacing in µm.
std::filesystem::path writeStore(const std::filesystem::path& store, const std::vector<Volume>& levels) {
    namespace fs = std::filesystem;
    fs::remove_all(store);
    fs::create_directories(store);
    std::ofstream(store / ".zgroup") << R"({"zarr_format": 2})";
    std::string datasets;
    for (std::size_t l = 0; l < levels.size(); ++l) {
        const Volume& v = levels[l];
        const int c = int(v.channels.size());
        datasets += fmt::format(R"({}{{"path": "{}", "coordinateTransformations": [{{"type": "scale", "scale": [1, {}, {}, {}]}}]}})",
                                l ? ", " : "", l, v.spacing_um[2], v.spacing_um[1], v.spacing_um[0]);
        fs::create_directories(store / std::to_string(l));
        std::ofstream(store / std::to_string(l) / ".zarray")
            << fmt::format(R"({{"zarr_format": 2, "shape": [{0}, {1}, {2}, {3}], "chunks": [{0}, {1}, {2}, {3}], "dtype": "|u1",
                "compressor": null, "fill_value": 0, "order": "C", "filters": null}})",
                           c, v.size[2], v.size[1], v.size[0]);
        std::ofstream chunk(store / std::to_string(l) / "0.0.0.0", std::ios::binary);
        for (const Channel& channel : v.channels)
            for (std::uint16_t value : channel.voxels) chunk.put(char(value));
    }
    std::ofstream(store / ".zattrs") << fmt::format(
        R"({{"multiscales": [{{"version": "0.4", "axes": [{{"name": "c", "type": "channel"}}, {{"name": "z", "type": "space", "unit": "micrometer"}}, {{"name": "y", "type": "space", "unit": "micrometer"}}, {{"name": "x", "type": "space", "unit": "micrometer"}}], "datasets": [{}]}}]}})",
        datasets);
    return store;
}

// Level `f`-th voxels of `v` (zarr's [::f] along x, y and z), `brighter` added: not what the
// pyramid would build, so that a frame shows which levels it read.
Volume everyNth(const Volume& v, int f, int brighter) {
    const std::array<int, 3> size{(v.size[0] + f - 1) / f, (v.size[1] + f - 1) / f, (v.size[2] + f - 1) / f};
    return test::makeVolume(size, {v.spacing_um[0] * f, v.spacing_um[1] * f, v.spacing_um[2] * f}, int(v.channels.size()),
                            [&](int c, int x, int y, int z) { return std::min(255, v.at(c, f * x, f * y, f * z) + brighter); });
}

double largestDifference(const Image& a, const Image& b) {
    double largest = 0;
    for (std::size_t i = 0; i < a.rgb.size(); ++i) largest = std::max(largest, double(std::abs(a.rgb[i] - b.rgb[i])));
    return largest;
}

// A store's own levels stand in for the pyramid's (docs/ome-zarr.md) on both backends, which
// agree on them; a pre-processed channel's are built, since the store's show its raw voxels.
TEST(Session, TheLevelsAStoreHoldsStandInForThePyramidsOwn) {
    const Volume volume = test::makeVolume({64, 48, 24}, {0.3, 0.3, 0.3}, 2, [](int c, int x, int y, int z) {
        const int dx = x - 32, dy = y - 24, dz = z - 12;
        const int r2 = dx * dx + dy * dy + 4 * dz * dz;
        return (r2 < (c == 0 ? 300 : 120) ? 160 : 20) + (x * 7 + y * 13 + z * 5 + c) % 23;
    });
    const auto store = writeStore(std::filesystem::path(TINVIZ_TEST_TMP_DIR) / "session_stored_levels.zarr",
                                  {volume, everyNth(volume, 2, 60), everyNth(volume, 4, 60)});
    Scene scene;
    scene.render.width = 40;
    scene.render.height = 30;
    scene.render.lod = true;
    scene.render.lod_bias = 2;  // coarser levels from near the box on
    std::vector<SessionOptions> kinds = {reference()};
    if (test::openClUnavailable().empty()) {
        SessionOptions opencl;
        opencl.backend.device = test::testDevice();
        opencl.keep_raw = true;
        kinds.push_back(opencl);
    }
    std::vector<RenderResult> stored_frames;
    for (const SessionOptions& options : kinds) {
        const char* kind = backendKindName(options.backend.kind);
        const auto loadWithout = [&] {  // the same stack, its levels not offered
            LoadedStacks loaded = loadStacks({store.string()});
            loaded.inputs[0].level_reader = nullptr;
            return loaded;
        };
        Session stored(loadStacks({store.string()}), scene, options);
        ASSERT_GT(stored.setup().params.lod_levels, 2) << kind;
        Session built(loadWithout(), scene, options);
        const RenderResult a = stored.render(), b = built.render();
        EXPECT_GT(largestDifference(a.combined, b.combined), 0.05) << kind << ": the store's levels were not read";
        for (int c = 0; c < 2; ++c) EXPECT_GT(largestDifference(a.channels[std::size_t(c)], b.channels[std::size_t(c)]), 0.05) << kind << c;
        stored_frames.push_back(a);

        // Channel 0 pre-processed: its levels built, channel 1's still the store's.
        const Scene thresholded = [&] {
            Scene t = withPipeline(0, {ThresholdStep{30}});
            t.render = scene.render;
            return t;
        }();
        stored.setScene(thresholded);
        built.setScene(thresholded);
        const RenderResult p = stored.render(), q = built.render();
        EXPECT_EQ(p.channels[0].rgb, q.channels[0].rgb) << kind;
        EXPECT_GT(largestDifference(p.channels[1], q.channels[1]), 0.05) << kind;
        // And back to raw: the store's again.
        stored.setScene(scene);
        built.setScene(scene);
        EXPECT_EQ(stored.render().combined.rgb, a.combined.rgb) << kind;
        // render.stored_levels off: every level built, as for the stack without them; on again.
        Scene off = scene;
        off.render.stored_levels = false;
        stored.setScene(off);
        EXPECT_EQ(stored.render().combined.rgb, b.combined.rgb) << kind;
        stored.setScene(scene);
        EXPECT_EQ(stored.render().combined.rgb, a.combined.rgb) << kind;
    }
    if (stored_frames.size() == 2)
        for (std::size_t c = 0; c < 2; ++c) {
            const auto compared = test::compareImages(stored_frames[0].channels[c], stored_frames[1].channels[c],
                                                      fmt::format("stored_levels_c{}", c));
            EXPECT_TRUE(compared.passed) << compared.report;
        }
}

TEST(Session, InputsAreCheckedBeforeLoading) {
    EXPECT_THROW(loadInput(InputSpec{}), Error);
    InputSpec both;
    both.demo = true;
    both.paths = {"x.tif"};
    EXPECT_THROW(loadInput(both), Error);
    InputSpec bad_spacing;
    bad_spacing.demo = true;
    bad_spacing.spacing_um = std::array<double, 3>{0.2, 0, 0.5};
    EXPECT_THROW(loadInput(bad_spacing), Error);
    EXPECT_EQ(parseBackendKind("reference"), BackendKind::Reference);
    EXPECT_THROW(parseBackendKind("vulkan"), Error);
}


// What a LoadProgressLine prints for a load told as `statuses`, into a file or onto a terminal.
std::string progressPrinted(bool terminal, std::chrono::milliseconds quiet_for, const std::vector<LoadStatus>& statuses) {
    char* text = nullptr;
    std::size_t size = 0;
    std::FILE* out = open_memstream(&text, &size);
    {
        LoadProgressLine line(out, terminal, quiet_for);
        for (const LoadStatus& status : statuses) line(status);
    }
    std::fclose(out);
    std::string printed(text, size);
    std::free(text);
    return printed;
}

std::vector<LoadStatus> planeByPlane(const std::string& path, std::size_t total) {
    std::vector<LoadStatus> statuses;
    for (std::size_t done = 0; done <= total; ++done) statuses.push_back({path, done, total});
    return statuses;
}

TEST(LoadProgress, IntoALogOneLinePerQuarter) {
    EXPECT_EQ(progressPrinted(false, std::chrono::milliseconds(0), planeByPlane("/data/big.tif", 8)),
              "loading big.tif: 0 % (0 of 8 planes)\n"
              "loading big.tif: 25 % (2 of 8 planes)\n"
              "loading big.tif: 50 % (4 of 8 planes)\n"
              "loading big.tif: 75 % (6 of 8 planes)\n"
              "loading big.tif: 100 % (8 of 8 planes)\n");
}

TEST(LoadProgress, OnATerminalOneLineRewrittenAndEnded) {
    const std::string printed = progressPrinted(true, std::chrono::milliseconds(0), planeByPlane("a.tif", 3));
    EXPECT_EQ(printed,
              "\rloading a.tif: 0 % (0 of 3 planes)\rloading a.tif: 33 % (1 of 3 planes)"
              "\rloading a.tif: 66 % (2 of 3 planes)\rloading a.tif: 100 % (3 of 3 planes)\n");
}

TEST(LoadProgress, QuickLoadsPrintNothingAndEachInputHasItsOwnLine) {
    EXPECT_EQ(progressPrinted(false, std::chrono::hours(1), planeByPlane("a.tif", 100)), "");
    std::vector<LoadStatus> two = planeByPlane("a.tif", 1);
    for (const LoadStatus& status : planeByPlane("b.tif", 1)) two.push_back(status);
    EXPECT_EQ(progressPrinted(false, std::chrono::milliseconds(0), two),
              "loading a.tif: 0 % (0 of 1 planes)\nloading a.tif: 100 % (1 of 1 planes)\n"
              "loading b.tif: 0 % (0 of 1 planes)\nloading b.tif: 100 % (1 of 1 planes)\n");
}

}  // namespace
}  // namespace tinviz
