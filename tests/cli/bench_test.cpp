// `tinviz bench --json` and `--orbit`: the document's fields and their consistency, and the
// orbit's cameras against the formula docs/performance.md gives. Never timings: only that they
// are positive and that the derived figures (medians, ratios) follow from them.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <regex>

#include <nlohmann/json.hpp>

#include "host/io/tiff_writer.h"
#include "tests/support/test_cli.h"

namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using tinviz::test::runCli;

fs::path scratch(const std::string& name) { return tinviz::test::scratchDir("bench", name); }
bool haveOpenCl(const fs::path& dir) { return runCli("devices", dir).exit_code == 0; }

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    const std::size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// A small two-channel 8-bit stack with some structure, as an ImageJ hyperstack.
fs::path writeSmallStack(const fs::path& dir) {
    tinviz::Volume v;
    v.size = {20, 16, 8};
    v.spacing_um = {0.5, 0.5, 1.5};
    v.sample_type = tinviz::SampleType::UInt8;
    for (int c = 0; c < 2; ++c) {
        tinviz::Channel ch;
        ch.voxels.resize(v.voxelCount());
        for (std::size_t i = 0; i < ch.voxels.size(); ++i) ch.voxels[i] = std::uint16_t((i * (c + 3)) % 256);
        v.channels.push_back(std::move(ch));
    }
    const fs::path path = dir / "small.tif";
    tinviz::writeImageJHyperstack(v, path.string());
    return path;
}

// Every configuration's frames positive, its medians those of its frames.
void expectConsistentResult(const json& r, std::size_t frames, const std::string& key) {
    SCOPED_TRACE(key);
    const auto ms = r.at("frame_ms").get<std::vector<double>>();
    ASSERT_EQ(ms.size(), frames);
    for (double t : ms) EXPECT_GT(t, 0);
    const double med = r.at("median_ms").get<double>();
    EXPECT_GE(med, *std::min_element(ms.begin(), ms.end()));
    EXPECT_LE(med, *std::max_element(ms.begin(), ms.end()));
    EXPECT_NEAR(med, median(ms), 1e-9 * med);
    const auto rays = r.at("rays_per_pixel").get<std::vector<double>>();
    ASSERT_EQ(rays.size(), frames);
    for (double x : rays) {
        EXPECT_GT(x, 0);
        EXPECT_LE(x, 1.0);
    }
    EXPECT_DOUBLE_EQ(r.at("median_rays_per_pixel").get<double>(), median(rays));
    if (r.at("sampling") == "exact") {
        for (double x : rays) EXPECT_EQ(x, 1.0);
    }
}

TEST(Bench, JsonHasEveryMeasurementOfTheTable) {
    const fs::path dir = scratch("json");
    if (!haveOpenCl(dir)) GTEST_SKIP() << "no OpenCL device on this machine";
    const auto r = runCli("bench --json --specimens phantom --width 32 --height 24 --frames 3 --warmup 1", dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const json doc = json::parse(r.out);  // stdout is the document and nothing else
    EXPECT_EQ(doc.at("tinviz_bench"), 1);
    EXPECT_EQ(doc.at("mode"), "specimens");
    EXPECT_TRUE(std::regex_match(doc.at("date").get<std::string>(),
                                 std::regex(R"(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ)")))
        << doc.at("date");
    EXPECT_FALSE(doc.at("device").at("name").get<std::string>().empty());
    EXPECT_EQ(doc.at("width"), 32);
    EXPECT_EQ(doc.at("height"), 24);
    EXPECT_EQ(doc.at("frames"), 3);
    EXPECT_EQ(doc.at("warmup_frames"), 1);
    EXPECT_EQ(doc.at("sampling"), "exact");
    const std::vector<std::string> keys{"reference",      "opencl",         "ray_kernel",           "packet_kernel",
                                        "no_skipping",    "no_homogeneous", "no_early_termination", "adaptive",
                                        "lod"};
    ASSERT_EQ(doc.at("configurations").size(), keys.size());
    for (std::size_t i = 0; i < keys.size(); ++i) EXPECT_EQ(doc["configurations"][i].at("key"), keys[i]);
    EXPECT_EQ(doc["configurations"][4].at("skip_empty_space"), false);
    EXPECT_EQ(doc["configurations"][4].at("homogeneous_cells"), true);
    EXPECT_EQ(doc["configurations"][1].at("kernel"), "auto");
    EXPECT_EQ(doc["configurations"][2].at("kernel"), "ray");
    EXPECT_EQ(doc["configurations"][3].at("kernel"), "packet");
    EXPECT_EQ(doc["configurations"][8].at("lod"), true);
    EXPECT_TRUE(doc["configurations"][1].at("lod").is_null());

    ASSERT_EQ(doc.at("specimens").size(), 1u);
    const json& s = doc["specimens"][0];
    EXPECT_EQ(s.at("name"), "phantom");
    EXPECT_EQ(s.at("size"), json({256, 256, 64}));
    EXPECT_EQ(s.at("channels"), 3);
    EXPECT_EQ(s.at("sample_type"), "uint16");
    EXPECT_EQ(s.at("spacing_um").size(), 3u);
    EXPECT_GT(s.at("first_frame_ms").get<double>(), 0);
    EXPECT_EQ(s.at("cameras").size(), 3u);
    const json& results = s.at("results");
    ASSERT_EQ(results.size(), keys.size());
    for (const auto& key : keys)
        expectConsistentResult(results.at(key), key == "reference" ? 1 : 3, key);
    EXPECT_EQ(results.at("adaptive").at("sampling"), "adaptive");
    // Each kernel column ran its own kernel; the others the device's (packet on a CPU).
    EXPECT_EQ(results.at("ray_kernel").at("kernel"), "ray");
    EXPECT_EQ(results.at("packet_kernel").at("kernel"), "packet");
    EXPECT_TRUE(results.at("opencl").at("kernel") == "ray" || results.at("opencl").at("kernel") == "packet");
    EXPECT_FALSE(results.at("reference").contains("kernel"));
    const double cl = results.at("opencl").at("median_ms").get<double>();
    const double ratio = results.at("reference").at("median_ms").get<double>() / cl;
    EXPECT_NEAR(s.at("ratio").get<double>(), ratio, 1e-9 * ratio);
    for (const auto& key : keys) {
        const double vs = results.at(key).at("median_ms").get<double>() / cl;
        EXPECT_NEAR(results.at(key).at("vs_opencl").get<double>(), vs, 1e-9 * vs) << key;
    }
    EXPECT_DOUBLE_EQ(s.at("adaptive_rays_per_pixel").get<double>(),
                     results.at("adaptive").at("median_rays_per_pixel").get<double>());
    EXPECT_TRUE(doc.at("skipped").empty());
    // At 32×24 pixels the phantom's footprint reaches the coarser levels: the lod column's
    // first frame differs from the opencl column's, and the shares are ordered.
    const json& d = s.at("lod_difference");
    EXPECT_LT(d.at("within_1").get<double>(), 1.0);
    EXPECT_GT(d.at("worst").get<double>(), 1.0);
    EXPECT_LE(d.at("within_1").get<double>(), d.at("within_2").get<double>());
    EXPECT_LE(d.at("within_4").get<double>(), d.at("within_8").get<double>());
    EXPECT_GE(d.at("within_1").get<double>(), 0.0);

    // The table is still the default, with the same columns.
    const auto table = runCli("bench --specimens phantom --width 16 --height 16 --frames 1 --warmup 0 "
                              "--configurations opencl,no_skipping",
                              dir);
    ASSERT_EQ(table.exit_code, 0) << table.err;
    EXPECT_NE(table.out.find("opencl ms"), std::string::npos) << table.out;
    EXPECT_NE(table.out.find("no skipping"), std::string::npos) << table.out;
    EXPECT_EQ(table.out.find("reference ms"), std::string::npos) << table.out;
    EXPECT_NE(table.out.find("phantom 256x256x64x3ch uint16"), std::string::npos) << table.out;
}

// docs/performance.md: camera k of N at θ = 360°·k/N,
// eye = c + r·(cos φ sin θ, −sin φ, −cos φ cos θ), looking at c, up (0, −1, 0).
void expectOrbit(const json& s, const std::array<double, 3>& centre, double radius, double elevation_deg,
                 double fov_deg, int count) {
    const json& orbit = s.at("orbit");
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(orbit.at("centre_um")[a].get<double>(), centre[a], 1e-12);
    EXPECT_NEAR(orbit.at("radius_um").get<double>(), radius, 1e-9 * radius);
    EXPECT_EQ(orbit.at("elevation_deg").get<double>(), elevation_deg);
    const json& cameras = s.at("cameras");
    ASSERT_EQ(cameras.size(), std::size_t(count));
    const double phi = elevation_deg * std::numbers::pi / 180;
    for (int k = 0; k < count; ++k) {
        SCOPED_TRACE(k);
        const json& c = cameras[k];
        const double theta_deg = 360.0 * k / count, theta = theta_deg * std::numbers::pi / 180;
        EXPECT_NEAR(c.at("angle_deg").get<double>(), theta_deg, 1e-12);
        const double offset[3] = {std::cos(phi) * std::sin(theta), -std::sin(phi), -std::cos(phi) * std::cos(theta)};
        for (int a = 0; a < 3; ++a) {
            EXPECT_NEAR(c.at("eye")[a].get<double>(), centre[a] + radius * offset[a], 1e-9);
            EXPECT_NEAR(c.at("look_at")[a].get<double>(), centre[a], 1e-12);
        }
        EXPECT_EQ(c.at("up"), json({0.0, -1.0, 0.0}));
        EXPECT_NEAR(c.at("fov_deg").get<double>(), fov_deg, 1e-12);
    }
}

TEST(Bench, OrbitCamerasFollowTheDocumentedFormula) {
    const fs::path dir = scratch("orbit");
    if (!haveOpenCl(dir)) GTEST_SKIP() << "no OpenCL device on this machine";
    const fs::path stack = writeSmallStack(dir);
    // The volume's box centre: voxel (i, j, k) at (i·sx, j·sy, k·sz).
    const std::array<double, 3> centre{0.5 * 19 * 0.5, 0.5 * 15 * 0.5, 0.5 * 7 * 1.5};

    // Without a scene: the default framed camera, fov 30°, whose distance frames the box's
    // bounding sphere in the narrower (vertical, 20 < 24) field of view.
    auto r = runCli("bench " + stack.string() + " --orbit 5 --orbit-elevation 25 --json --width 24 --height 20 "
                                                "--warmup 1 --configurations opencl,adaptive",
                    dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    json doc = json::parse(r.out);
    EXPECT_EQ(doc.at("mode"), "orbit");
    EXPECT_EQ(doc.at("frames"), 5);
    ASSERT_EQ(doc.at("specimens").size(), 1u);
    const json& s = doc["specimens"][0];
    EXPECT_EQ(s.at("name"), "small.tif");
    EXPECT_EQ(s.at("size"), json({20, 16, 8}));
    EXPECT_EQ(s.at("sample_type"), "uint8");
    const double sphere = 0.5 * std::sqrt(2 * centre[0] * 2 * centre[0] + 2 * centre[1] * 2 * centre[1] +
                                          2 * centre[2] * 2 * centre[2]);
    expectOrbit(s, centre, sphere / std::sin(15 * std::numbers::pi / 180), 25, 30, 5);
    ASSERT_EQ(s.at("results").size(), 2u);
    expectConsistentResult(s["results"].at("opencl"), 5, "opencl");
    expectConsistentResult(s["results"].at("adaptive"), 5, "adaptive");
    EXPECT_TRUE(s.at("ratio").is_null());  // no reference measured

    // With a scene: its eye's distance from the centre and its fov; default elevation 20°.
    const fs::path scene = dir / "scene.json";
    std::ofstream(scene) << R"({"camera": {"eye": [4.75, 3.75, -20], "fov_deg": 40}, "render": {"width": 16, "height": 16}})";
    r = runCli("bench " + stack.string() + " --scene " + scene.string() + " --orbit 3 --json --warmup 0", dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    doc = json::parse(r.out);
    EXPECT_EQ(doc.at("width"), 16);
    expectOrbit(doc["specimens"][0], centre, 20 + centre[2], 20, 40, 3);
    EXPECT_EQ(doc["specimens"][0].at("results").size(), 1u);  // opencl only, by default

    // The table lists every camera.
    r = runCli("bench " + stack.string() + " --orbit 3 --width 16 --height 16 --warmup 0", dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_NE(r.out.find("camera  2"), std::string::npos) << r.out;
}

// One line on stderr naming the problem, a non-zero exit, nothing on stdout.
void expectRefused(const tinviz::test::CliRun& r, const std::string& needle) {
    EXPECT_NE(r.exit_code, 0);
    EXPECT_NE(r.err.find(needle), std::string::npos) << "stderr: " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << "stderr: " << r.err;
    EXPECT_TRUE(r.out.empty()) << r.out;
}

TEST(Bench, BadFlagsAreRefusedInOneLine) {
    const fs::path dir = scratch("bad");
    const std::string stack = writeSmallStack(dir).string();
    expectRefused(runCli("bench " + stack + " --orbit 0 --json", dir), "--orbit");
    expectRefused(runCli("bench " + stack + " --orbit -3", dir), "--orbit");
    expectRefused(runCli("bench --orbit 12 --json", dir), "--orbit needs a stack");
    expectRefused(runCli("bench --scene x.json", dir), "--scene");
    expectRefused(runCli("bench " + stack + " --orbit-elevation 90", dir), "--orbit-elevation");
    expectRefused(runCli("bench " + stack + " --frames 3", dir), "--frames");
    expectRefused(runCli("bench " + stack + " --specimens mesc", dir), "--specimens");
    expectRefused(runCli("bench --configurations opencl,packet", dir), "--configurations");
    expectRefused(runCli("bench --layouts --json", dir), "--layouts");
    expectRefused(runCli("bench " + (dir / "missing.tif").string() + " --orbit 2", dir), "missing.tif");
    expectRefused(runCli("bench --packet-lanes 12", dir), "--packet-lanes");
}

// The packet kernel's rays a work-item are in the document: the device's choice (8 or 16), or
// what --packet-lanes asks for.
TEST(Bench, JsonNamesThePacketsLanes) {
    const fs::path dir = scratch("lanes");
    const std::string common = "bench --json --specimens phantom --width 32 --height 24 --frames 1 --warmup 0 "
                               "--configurations packet_kernel";
    const auto chosen = runCli(common, dir);
    ASSERT_EQ(chosen.exit_code, 0) << chosen.err;
    const int lanes = json::parse(chosen.out).at("device").at("packet_lanes").get<int>();
    EXPECT_TRUE(lanes == 8 || lanes == 16) << lanes;
    for (int asked : {8, 16}) {
        const auto r = runCli(common + " --packet-lanes " + std::to_string(asked), dir);
        ASSERT_EQ(r.exit_code, 0) << r.err;
        EXPECT_EQ(json::parse(r.out).at("device").at("packet_lanes").get<int>(), asked);
    }
}

// --configurations adaptive_bound: adaptive frames of the pixels a refinement knowing the exact
// frame casts (host/sampling's perfectRefinement), in the document and under the table row.
TEST(Bench, AdaptiveBoundIsItsOwnListOfPixels) {
    const fs::path dir = scratch("adaptive-bound");
    if (!haveOpenCl(dir)) GTEST_SKIP() << "no OpenCL device on this machine";
    const std::string common = "bench --specimens phantom --width 64 --height 48 --frames 3 --warmup 0 "
                               "--configurations opencl,adaptive,adaptive_bound";
    const auto r = runCli(common + " --json", dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const json doc = json::parse(r.out);
    ASSERT_EQ(doc.at("configurations").size(), 3u);
    const json& c = doc["configurations"][2];
    EXPECT_EQ(c.at("key"), "adaptive_bound");
    EXPECT_EQ(c.at("sampling"), "adaptive");
    EXPECT_EQ(c.at("perfect_refinement"), true);
    EXPECT_EQ(doc["configurations"][1].at("perfect_refinement"), false);
    const json& results = doc["specimens"][0].at("results");
    expectConsistentResult(results.at("adaptive_bound"), 3, "adaptive_bound");
    // x: 0, 4, ..., 60 and 63 (17 columns); y: 0, 4, ..., 44 and 47 (13 rows).
    const double coarse = 17.0 * 13.0 / (64.0 * 48.0);
    const auto bound = results.at("adaptive_bound").at("rays_per_pixel").get<std::vector<double>>();
    const auto adaptive = results.at("adaptive").at("rays_per_pixel").get<std::vector<double>>();
    for (double x : bound) {
        EXPECT_GE(x, coarse);
        EXPECT_LT(x, 1.0);
    }
    EXPECT_NE(bound, adaptive) << "the bound's frames cast the refinement's pixels";

    const auto table = runCli(common, dir);
    ASSERT_EQ(table.exit_code, 0) << table.err;
    EXPECT_NE(table.out.find("adaptive bound"), std::string::npos) << table.out;
    EXPECT_TRUE(std::regex_search(table.out, std::regex(R"(  adaptive bound: 0\.\d{3} rays/px, kernel \d+\.\d ms)")))
        << table.out;
}

}  // namespace
