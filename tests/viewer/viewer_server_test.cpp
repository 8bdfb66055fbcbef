// The viewer's HTTP API end to end: a real server on an ephemeral port, a real HTTP client,
// the OpenCL backend on the test device.
#include <chrono>
#include <filesystem>
#include <fstream>
#include <future>
#include <thread>

#include <unistd.h>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <httplib.h>
#include <nlohmann/json.hpp>

#include "host/io/stack_loader.h"
#include "host/io/tiff_writer.h"
#include "host/scene/camera_path.h"
#include "host/scene/transfer_function.h"
#include "host/viewer/viewer_server.h"
#include "tests/support/image_compare.h"
#include "tests/support/test_cli.h"
#include "tests/support/test_opencl.h"
#include "tests/support/test_volumes.h"

namespace tinviz {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Three channels in separate places, so that one channel's edit cannot hide in another's view:
// c0 a ball, c1 a slab, c2 a rod, each 200 over a background of 10 (uint8).
Volume specimen() {
    return test::makeVolume({40, 36, 20}, {0.2, 0.2, 0.5}, 3, [](int c, int x, int y, int z) {
        const bool inside = c == 0 ? (x - 14) * (x - 14) + (y - 18) * (y - 18) + 4 * (z - 10) * (z - 10) < 64
                          : c == 1 ? x > 24 && x < 34 && y > 6 && y < 30 && z > 4 && z < 16
                                   : (x - 20) * (x - 20) + (z - 10) * (z - 10) * 4 < 9 && y > 4 && y < 32;
        return inside ? 200 : 10 + (x * 7 + y * 3 + z * 5 + c) % 5;
    });
}

double meanValue(const Image& image) {
    double sum = 0;
    for (float v : image.rgb) sum += v;
    return sum / double(image.rgb.size());
}

double maxDifference(const Image& a, const Image& b) {
    EXPECT_EQ(a.rgb.size(), b.rgb.size());
    double worst = 0;
    for (std::size_t i = 0; i < a.rgb.size() && i < b.rgb.size(); ++i)
        worst = std::max(worst, double(std::abs(a.rgb[i] - b.rgb[i])));
    return worst;
}

Image decode(const std::string& body) { return decodeImage(std::vector<unsigned char>(body.begin(), body.end())); }

class ViewerServerTest : public ::testing::Test {
protected:
    static void SetUpTestSuite() {
        // One folder per process: ctest runs each test of this suite as a process of its own,
        // and with -j2 one process's scratchDir (which empties the folder) deleted the stack
        // another was about to load ("specimen.tif: no such file or folder").
        dir_ = new fs::path(test::scratchDir("viewer", fmt::format("server-{}", ::getpid())));
        stack_ = new std::string((*dir_ / "specimen.tif").string());
        writeImageJHyperstack(specimen(), *stack_);
    }
    static void TearDownTestSuite() {
        std::error_code ignored;
        fs::remove_all(*dir_, ignored);
        delete dir_;
        delete stack_;
    }

    void SetUp() override {
        if (const std::string why = test::openClUnavailable(); !why.empty()) GTEST_SKIP() << why;
        Scene scene;
        scene.render.width = 96;
        scene.render.height = 80;
        SessionOptions options;
        options.backend.device = test::testDevice();
        options.keep_raw = true;
        session_ = std::make_unique<Session>(loadStacks({*stack_}), scene, options);
        viewer_ = std::make_unique<Viewer>(*session_);
        ServerOptions server_options;
        server_options.port = 0;
        server_ = std::make_unique<ViewerServer>(*viewer_, server_options);
        serving_ = std::thread([this] { server_->run(); });
        client_ = std::make_unique<httplib::Client>("127.0.0.1", server_->port());
        client_->set_read_timeout(60, 0);
        // listen_after_bind may not have started accepting yet; the socket is bound, so a
        // connection waits in the backlog until it does.
    }
    void TearDown() override {
        if (server_) server_->stop();
        if (serving_.joinable()) serving_.join();
        client_.reset();
        server_.reset();
        viewer_.reset();
        session_.reset();
    }

    httplib::Result get(const std::string& path) { return client_->Get(path.c_str()); }
    httplib::Result patch(const std::string& body) {
        return client_->Patch("/api/scene", body, "application/json");
    }
    json getJson(const std::string& path) {
        auto r = get(path);
        EXPECT_TRUE(r) << path;
        EXPECT_EQ(r->status, 200) << path << ": " << r->body;
        return json::parse(r->body);
    }
    Image frame(const std::string& query) {
        auto r = get("/api/frame?" + query);
        EXPECT_TRUE(r);
        EXPECT_EQ(r->status, 200) << query << ": " << r->body;
        return decode(r->body);
    }
    // A refused request: the status, a one-line error naming `names`, and the scene untouched.
    void expectRefused(const httplib::Result& r, int status, const std::string& names, const json& scene_before) {
        ASSERT_TRUE(r);
        EXPECT_EQ(r->status, status) << r->body;
        const json body = json::parse(r->body);
        ASSERT_TRUE(body.contains("error")) << r->body;
        const std::string error = body["error"];
        EXPECT_NE(error.find(names), std::string::npos) << error;
        EXPECT_EQ(error.find('\n'), std::string::npos) << error;
        EXPECT_EQ(getJson("/api/scene"), scene_before);
    }

    static fs::path* dir_;
    static std::string* stack_;
    std::unique_ptr<Session> session_;
    std::unique_ptr<Viewer> viewer_;
    std::unique_ptr<ViewerServer> server_;
    std::thread serving_;
    std::unique_ptr<httplib::Client> client_;
};

fs::path* ViewerServerTest::dir_ = nullptr;
std::string* ViewerServerTest::stack_ = nullptr;

TEST_F(ViewerServerTest, ServesTheEmbeddedPage) {
    auto page = get("/");
    ASSERT_TRUE(page);
    EXPECT_EQ(page->status, 200);
    EXPECT_EQ(page->get_header_value("Content-Type"), "text/html; charset=utf-8");
    EXPECT_NE(page->body.find("viewer.js"), std::string::npos);
    EXPECT_EQ(page->body.find("http://"), std::string::npos) << "the page must load nothing from elsewhere";
    EXPECT_EQ(page->body.find("https://"), std::string::npos) << "the page must load nothing from elsewhere";
    for (const char* asset : {"/viewer.js", "/viewer.css"}) {
        auto r = get(asset);
        ASSERT_TRUE(r);
        EXPECT_EQ(r->status, 200) << asset;
        EXPECT_GT(r->body.size(), 500u) << asset;
        EXPECT_EQ(r->body.find("https://"), std::string::npos) << asset;
    }
}

TEST_F(ViewerServerTest, InfoDescribesTheVolume) {
    const json info = getJson("/api/info");
    EXPECT_EQ(info["channels"], 3);
    EXPECT_EQ(info["size"], json({40, 36, 20}));
    EXPECT_EQ(info["dtype"], "uint8");
    EXPECT_NEAR(info["extent_um"][0].get<double>(), 39 * 0.2, 1e-9);
    EXPECT_NEAR(info["extent_um"][2].get<double>(), 19 * 0.5, 1e-9);
    EXPECT_EQ(info["stats"][0]["max"], 200);
    EXPECT_EQ(info["stats"].size(), 3u);
}

TEST_F(ViewerServerTest, SceneIsAValidSceneFileWithAnExplicitCamera) {
    auto r = get("/api/scene");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->get_header_value("X-Tinviz-Scene-Version"), "1");
    const json scene = json::parse(r->body);
    for (const char* key : {"eye", "look_at", "up", "fov_deg"}) EXPECT_TRUE(scene["camera"].contains(key)) << key;
    EXPECT_EQ(scene["render"]["width"], 96);
    const Scene parsed = parseScene(r->body, "GET /api/scene");
    // The default framing looks at the box's centre.
    EXPECT_NEAR((*parsed.camera.look_at)[0], 39 * 0.2 / 2, 1e-6);
    EXPECT_NEAR((*parsed.camera.look_at)[2], 19 * 0.5 / 2, 1e-6);
}

TEST_F(ViewerServerTest, FramesOfEveryViewAtBothQualities) {
    auto r = get("/api/frame?view=combined&quality=full");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
    EXPECT_EQ(r->get_header_value("Content-Type"), "image/png");
    EXPECT_EQ(r->get_header_value("X-Tinviz-Quality"), "full");
    EXPECT_EQ(r->get_header_value("X-Tinviz-Size"), "96x80");
    EXPECT_GT(std::stod(r->get_header_value("X-Tinviz-Frame-Ms")), 0.0);
    const Image combined = decode(r->body);
    EXPECT_EQ(combined.width, 96);
    EXPECT_EQ(combined.height, 80);
    EXPECT_GT(meanValue(combined), 0.01) << "the combined view is black";

    auto p = get("/api/frame?view=combined&quality=preview");
    ASSERT_TRUE(p);
    EXPECT_EQ(p->get_header_value("Content-Type"), "image/jpeg");
    EXPECT_EQ(p->get_header_value("X-Tinviz-Quality"), "preview");
    const Image preview = decode(p->body);
    // 1/2 of the frame, or less where the first frame measured slow (previewDivisor): on a
    // fresh, loaded machine it once picked 4; the first frame holds one-time costs (PoCL
    // compiling for the work-group size, as we read it). Whichever: both axes by the same.
    const int divisor = (96 + preview.width - 1) / preview.width;
    EXPECT_GE(divisor, 2);
    EXPECT_LE(divisor, kMaxPreviewDivisor);
    EXPECT_EQ(preview.width, std::max(16, (96 + divisor - 1) / divisor));
    EXPECT_EQ(preview.height, std::max(16, (80 + divisor - 1) / divisor));
    EXPECT_EQ(p->get_header_value("X-Tinviz-Size"), fmt::format("{}x{}", preview.width, preview.height));
    EXPECT_GT(meanValue(preview), 0.01);

    for (int c = 0; c < 3; ++c) {
        const Image channel = frame("view=channel-" + std::to_string(c));
        EXPECT_EQ(channel.width, 96);
        EXPECT_GT(meanValue(channel), 0.002) << "channel " << c << " is black";
    }
    const Image overview = frame("view=overview");
    EXPECT_EQ(overview.width, 96);
    EXPECT_GT(meanValue(overview), 0.01);
    const Image mosaic = frame("view=mosaic");
    EXPECT_GT(mosaic.width, 96 * 2);
    const Image png_preview = frame("view=channel-1&quality=preview&format=png");
    const int png_divisor = (96 + png_preview.width - 1) / png_preview.width;
    EXPECT_GE(png_divisor, 2);
    EXPECT_EQ(png_preview.height, std::max(16, (80 + png_divisor - 1) / png_divisor));
}

TEST_F(ViewerServerTest, OneRenderServesEveryViewOfAScene) {
    frame("view=combined");
    const auto before = viewer_->renderCount();
    for (int c = 0; c < 3; ++c) frame("view=channel-" + std::to_string(c));
    frame("view=combined");
    EXPECT_EQ(viewer_->renderCount(), before) << "the channel views of one scene come from its one ray cast";
    ASSERT_EQ(patch(R"({"lighting": {"ambient": 0.5}})")->status, 200);
    frame("view=combined");
    EXPECT_EQ(viewer_->renderCount(), before + 1);
}

// After the first full frame the worker casts a preview in the background, so that the levels
// previews read are built before the user's first move; it serves no request and is not counted.
TEST_F(ViewerServerTest, TheFirstFullFramePreparesThePreviewsInTheBackground) {
    EXPECT_FALSE(viewer_->previewsPrepared());
    const auto before = viewer_->renderCount();
    frame("view=combined");
    EXPECT_EQ(viewer_->renderCount(), before + 1);
    for (int i = 0; i < 600 && !viewer_->previewsPrepared(); ++i)
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
    EXPECT_TRUE(viewer_->previewsPrepared());
    EXPECT_EQ(viewer_->renderCount(), before + 1);
    // The previews themselves are still rendered, counted and served as before.
    const Image preview = frame("view=combined&quality=preview");
    EXPECT_EQ(viewer_->renderCount(), before + 2);
    EXPECT_LT(preview.width, 96);
    EXPECT_GT(meanValue(preview), 0.01);
}

TEST_F(ViewerServerTest, ConcurrentRequestsAreCoalesced) {
    frame("view=combined&quality=preview");
    // Twelve clients at once for each of three scenes: each burst must cost at most two renders
    // (the one in flight when it arrives, and one of the newest scene), never one per request.
    for (int burst = 0; burst < 3; ++burst) {
        ASSERT_EQ(patch(fmt::format(R"({{"lighting": {{"diffuse": {}}}}})", 0.5 + 0.1 * burst))->status, 200);
        const auto before = viewer_->renderCount();
        std::vector<std::future<int>> answers;
        for (int i = 0; i < 12; ++i)
            answers.push_back(std::async(std::launch::async, [this] {
                httplib::Client c("127.0.0.1", server_->port());
                c.set_read_timeout(60, 0);
                auto r = c.Get("/api/frame?view=combined&quality=preview");
                return r ? r->status : -1;
            }));
        for (auto& a : answers) EXPECT_EQ(a.get(), 200);
        EXPECT_LE(viewer_->renderCount() - before, 2u);
        EXPECT_GE(viewer_->renderCount() - before, 1u);
    }
}

TEST_F(ViewerServerTest, ABezierPatchChangesThatChannelOnly) {
    const std::vector<Image> before{frame("view=channel-0"), frame("view=channel-1"), frame("view=channel-2")};
    auto r = patch(R"({"channels": [{"transfer": {"bezier": [[10, 0], [12, 0.9], [200, 0.9]]}}]})");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
    EXPECT_EQ(r->get_header_value("X-Tinviz-Scene-Version"), "2");
    const json scene = json::parse(r->body);
    EXPECT_EQ(scene["channels"][0]["transfer"]["bezier"], json::parse("[[10, 0], [12, 0.9], [200, 0.9]]"));
    // Channel 0 now shows its background too: a large change.
    EXPECT_GT(maxDifference(before[0], frame("view=channel-0")), 0.2);
    // The others keep their pixels; early termination, which waits for every channel, may move
    // them by a rounding step at most.
    EXPECT_LE(maxDifference(before[1], frame("view=channel-1")), 2.0 / 255);
    EXPECT_LE(maxDifference(before[2], frame("view=channel-2")), 2.0 / 255);

    EXPECT_EQ(get("/api/histogram?channel=0")->get_header_value("X-Tinviz-Scene-Version"), "2");
    const json histogram = getJson("/api/histogram?channel=0");
    EXPECT_EQ(histogram["transfer"], "bezier");
    EXPECT_EQ(histogram["control_points"], json::parse("[[10, 0], [12, 0.9], [200, 0.9]]"));
}

TEST_F(ViewerServerTest, HistogramBinsAndTheRampAsACurve) {
    const json h = getJson("/api/histogram?channel=1&bins=64");
    EXPECT_EQ(h["bins"].size(), 64u);
    std::uint64_t total = 0;
    for (const auto& n : h["bins"]) total += n.get<std::uint64_t>();
    EXPECT_EQ(total, 40u * 36 * 20);
    EXPECT_EQ(h["name"], session_->setup().channel_names[1]);
    EXPECT_EQ(h["transfer"], "ramp");
    const auto& ch = session_->setup().params.channels[1];
    EXPECT_EQ(h["window"], json({ch.window_low, ch.window_high}));
    // The default ramp as two points: zero where it starts, max_opacity (0.5) at the window's top.
    ASSERT_EQ(h["control_points"].size(), 2u);
    EXPECT_EQ(h["control_points"][0][1], 0.0);
    EXPECT_NEAR(h["control_points"][1][0].get<double>(), ch.window_high, 1e-3);
    EXPECT_NEAR(h["control_points"][1][1].get<double>(), 0.5, 1e-9);
    // The curve is the opacity table: 0 at the window's bottom, 0.5 at its top.
    EXPECT_EQ(h["curve"].front()[1], 0.0);
    EXPECT_NEAR(h["curve"].back()[1].get<double>(), 0.5, 1e-6);
    EXPECT_NEAR(h["curve"].back()[0].get<double>(), ch.window_high, 1e-3);
}

TEST_F(ViewerServerTest, PreprocessingAndBackToRaw) {
    const json raw = getJson("/api/histogram?channel=2&bins=256");
    auto r = patch(R"({"channels": [{}, {}, {"preprocess": [{"threshold": 100}]}]})");
    ASSERT_EQ(r->status, 200) << r->body;
    const json thresholded = getJson("/api/histogram?channel=2&bins=256");
    // Every background voxel (values 10..14) became 0; the rod (200) stayed.
    EXPECT_NE(thresholded["bins"], raw["bins"]);
    EXPECT_EQ(thresholded["range"][0], 0.0);
    EXPECT_EQ(session_->volume().channels[2].voxels[0], 0);
    r = patch(R"({"channels": [{}, {}, {"preprocess": []}]})");
    ASSERT_EQ(r->status, 200) << r->body;
    EXPECT_EQ(getJson("/api/histogram?channel=2&bins=256"), raw);
    EXPECT_EQ(session_->volume().channels[2].voxels, specimen().channels[2].voxels);
}

TEST_F(ViewerServerTest, BadRequestsAreRefusedAndChangeNothing) {
    const json scene = getJson("/api/scene");
    expectRefused(patch("{\"lighting\": {\"ambient\": 0.5"), 400, "line 1", scene);
    expectRefused(patch(R"({"lighting": {"ambiant": 0.5}})"), 400, "lighting.ambiant: unknown field", scene);
    expectRefused(patch(R"({"lighting": {"ambient": 7}})"), 400, "lighting.ambient", scene);
    expectRefused(patch(R"({"render": {"width": 0}})"), 400, "render.width", scene);
    expectRefused(patch(R"({"channels": [{}, {}, {}, {"color": [1, 0, 0]}]})"), 400, "channels", scene);
    expectRefused(patch(R"({"channels": [{"transfer": {"bezier": [[10, 0], [5000, 1]]}}]})"), 400, "transfer point",
                  scene);
    expectRefused(patch(R"({"channels": [{"preprocess": [{"median": 4}]}]})"), 400, "median", scene);
    expectRefused(patch(R"({"camera": {"eye": [1, 1, 1], "look_at": [1, 1, 1]}})"), 400, "camera", scene);
    expectRefused(patch("[1, 2]"), 400, "object", scene);
    // Work and memory are bounded: a step far below the voxels, images too large, a curve of
    // too many points (each would tie the render worker up for minutes).
    expectRefused(patch(R"({"render": {"step_um": 1e-5}})"), 400, "render.step_um", scene);
    expectRefused(patch(R"({"render": {"width": 16384, "height": 16384}})"), 400, "render.width", scene);
    {
        // One point over the limit, whatever the limit is now (it was 64, then 256).
        json many = json::array();
        for (std::size_t i = 0; i <= kMaxControlPoints; ++i) many.push_back({10 + int(i), 0.5});
        expectRefused(patch(json{{"channels", {{{"transfer", {{"bezier", many}}}}}}}.dump()), 400,
                      fmt::format("{} control points: at most {} are allowed", kMaxControlPoints + 1, kMaxControlPoints),
                      scene);
    }
    expectRefused(get("/api/frame?view=channel-3"), 400, "channel-3", scene);
    expectRefused(get("/api/frame?view=everything"), 400, "everything", scene);
    expectRefused(get("/api/frame?quality=best"), 400, "best", scene);
    expectRefused(get("/api/frame?format=gif"), 400, "gif", scene);
    expectRefused(get("/api/frame?zoom=2"), 400, "zoom", scene);
    expectRefused(get("/api/frame?view=combined&view=mosaic"), 400, "twice", scene);
    expectRefused(get("/api/histogram?channel=7"), 400, "channel 7", scene);
    expectRefused(get("/api/histogram?channel=one"), 400, "channel", scene);
    expectRefused(get("/api/histogram"), 400, "channel", scene);
    expectRefused(get("/api/histogram?channel=0&bins=1"), 400, "bins", scene);
    expectRefused(get("/api/nothing-here"), 404, "/api/nothing-here", scene);
    expectRefused(client_->Delete("/api/scene"), 405, "not allowed", scene);
    expectRefused(client_->Post("/api/keyframes", "{\"frames_after_previous\": 0}", "application/json"), 400,
                  "frames_after_previous", scene);
    expectRefused(client_->Post("/api/keyframes", "{\"frames\": 3}", "application/json"), 400, "frames", scene);
    expectRefused(patch(std::string(kMaxRequestBytes + 10, ' ')), 413, "larger than", scene);
    EXPECT_EQ(getJson("/api/path")["keyframes"].size(), 0u);
    // Still serving.
    EXPECT_GT(meanValue(frame("view=combined")), 0.01);
}

// Issue 11 in the viewer: render.mode, channels[i].mode / iso_value, render.crop and
// render.clip_planes travel through PATCH like any other field and change the frames.
TEST_F(ViewerServerTest, RenderModeThroughPatchChangesTheFrame) {
    const Image composite = frame("view=combined");
    auto r = patch(R"({"render": {"mode": "mip"}})");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
    EXPECT_EQ(json::parse(r->body)["render"]["mode"], "mip");
    EXPECT_EQ(getJson("/api/scene")["render"]["mode"], "mip");
    const Image mip = frame("view=combined");
    // The maximum projection of three bright objects over a dim background: not the composite.
    EXPECT_GT(maxDifference(composite, mip), 0.1);
    // Back to the default: the composite image again, bit for bit (the same scene renders the
    // same pixels; only the mode changed in between).
    ASSERT_EQ(patch(R"({"render": {"mode": null}})")->status, 200);
    EXPECT_EQ(getJson("/api/scene")["render"]["mode"], "composite");
    EXPECT_EQ(maxDifference(composite, frame("view=combined")), 0.0);

    // A channel's own mode: channel 0 as an iso surface at 100 (between its background, 10..14,
    // and its ball, 200) changes channel 0's view and no other.
    const std::vector<Image> before{frame("view=channel-0"), frame("view=channel-1"), frame("view=channel-2")};
    r = patch(R"({"channels": [{"mode": "iso", "iso_value": 100}]})");
    ASSERT_EQ(r->status, 200) << r->body;
    const json scene = getJson("/api/scene");
    EXPECT_EQ(scene["channels"][0]["mode"], "iso");
    EXPECT_EQ(scene["channels"][0]["iso_value"], 100.0);
    // The others stay "as scene": the scene lists only the channels it sets something for.
    for (std::size_t c = 1; c < scene["channels"].size(); ++c) EXPECT_FALSE(scene["channels"][c].contains("mode")) << c;
    EXPECT_EQ(scene["render"]["mode"], "composite");
    EXPECT_GT(maxDifference(before[0], frame("view=channel-0")), 0.1);
    EXPECT_LE(maxDifference(before[1], frame("view=channel-1")), 2.0 / 255);
    EXPECT_LE(maxDifference(before[2], frame("view=channel-2")), 2.0 / 255);
    // "as scene" again (null removes the field).
    ASSERT_EQ(patch(R"({"channels": [{"mode": null, "iso_value": null}]})")->status, 200);
    EXPECT_FALSE(getJson("/api/scene")["channels"][0].contains("mode"));
    EXPECT_EQ(maxDifference(before[0], frame("view=channel-0")), 0.0);
}

TEST_F(ViewerServerTest, AClipPlaneAndACropBoxEmptyTheirSide) {
    // The specimen is 8 x 7.2 x 10 µm. Channel 0's ball lies at x <= 4.4 µm, channel 1's slab
    // at x >= 5.0 µm: a plane across x at 4.7 µm separates them.
    const Image ch0 = frame("view=channel-0"), ch1 = frame("view=channel-1");
    ASSERT_GT(meanValue(ch0), 0.002);
    ASSERT_GT(meanValue(ch1), 0.002);
    auto r = patch(R"({"render": {"clip_planes": [{"point": [4.7, 3.6, 5], "normal": [1, 0, 0]}]}})");
    ASSERT_EQ(r->status, 200) << r->body;
    EXPECT_EQ(getJson("/api/scene")["render"]["clip_planes"],
              json::parse(R"([{"point": [4.7, 3.6, 5], "normal": [1, 0, 0]}])"));
    // x > 4.7 kept: the ball is gone, the slab is as it was.
    const Image ch0_cut = frame("view=channel-0");
    EXPECT_LT(meanValue(ch0_cut), 0.1 * meanValue(ch0));
    EXPECT_LE(maxDifference(ch1, frame("view=channel-1")), 2.0 / 255);
    // Flipped (x < 4.7 kept): the other way round.
    r = patch(R"({"render": {"clip_planes": [{"point": [4.7, 3.6, 5], "normal": [-1, 0, 0]}]}})");
    ASSERT_EQ(r->status, 200) << r->body;
    const Image ch1_flipped = frame("view=channel-1");
    EXPECT_LE(maxDifference(ch0, frame("view=channel-0")), 2.0 / 255);
    EXPECT_LT(meanValue(ch1_flipped), 0.1 * meanValue(ch1));
    // The same cut as a crop box (x from 0 to 4.7, y and z whole) shows the same channel 1.
    r = patch(R"({"render": {"clip_planes": null, "crop": [0, 0, 0, 4.7, 7.2, 10]}})");
    ASSERT_EQ(r->status, 200) << r->body;
    const json scene = getJson("/api/scene");
    EXPECT_FALSE(scene["render"].contains("clip_planes"));
    EXPECT_EQ(scene["render"]["crop"], json::parse("[0, 0, 0, 4.7, 7.2, 10]"));
    EXPECT_LE(maxDifference(ch1_flipped, frame("view=channel-1")), 2.0 / 255);
    // No crop: everything back.
    ASSERT_EQ(patch(R"({"render": {"crop": null}})")->status, 200);
    EXPECT_LE(maxDifference(ch1, frame("view=channel-1")), 2.0 / 255);
}

TEST_F(ViewerServerTest, BadModesAndClippingAreRefusedWhole) {
    ASSERT_EQ(patch(R"({"render": {"mode": "mip"}})")->status, 200);
    const json scene = getJson("/api/scene");
    expectRefused(patch(R"({"render": {"mode": "max"}})"), 400,
                  "render.mode: \"max\": expected composite, mip, additive or iso", scene);
    expectRefused(patch(R"({"channels": [{"mode": "surface"}]})"), 400, "channels[0].mode: \"surface\"", scene);
    expectRefused(patch(R"({"channels": [{"iso_value": "high"}]})"), 400, "channels[0].iso_value", scene);
    expectRefused(patch(R"({"render": {"crop": [5, 0, 0, 4, 7.2, 10]}})"), 400,
                  "render.crop: X0 = 5 must be below X1 = 4", scene);
    expectRefused(patch(R"({"render": {"crop": [0, 0, 0, 4]}})"), 400, "render.crop", scene);
    expectRefused(patch(R"({"render": {"clip_planes": [{"point": [1, 1, 1], "normal": [0, 0, 0]}]}})"), 400,
                  "render.clip_planes[0].normal: a plane needs a non-zero normal", scene);
    expectRefused(patch(R"({"render": {"clip_planes": [{"point": [1, 1, 1]}]}})"), 400, "render.clip_planes[0].normal",
                  scene);
    {
        json planes = json::array();
        for (int i = 0; i < 5; ++i) planes.push_back({{"point", {1, 1, 1}}, {"normal", {0, 0, 1}}});
        expectRefused(patch(json{{"render", {{"clip_planes", planes}}}}.dump()), 400, "5 planes: at most 4", scene);
    }
    // MIP reads interpolated values, which pre-classification does not have.
    expectRefused(patch(R"({"render": {"classification": "pre"}})"), 400, "pre-classification", scene);
    // Not half-applied: a good field beside a bad one is refused with it.
    expectRefused(patch(R"({"render": {"mode": "iso", "crop": [0, 5, 0, 8, 5, 10]}})"), 400,
                  "render.crop: Y0 = 5 must be below Y1 = 5", scene);
    EXPECT_EQ(getJson("/api/scene")["render"]["mode"], "mip");
}

TEST_F(ViewerServerTest, APatchIsReadFromTheBodyWhateverItsContentType) {
    // curl -d labels its body a form; the body is still the JSON patch, not query parameters.
    auto r = client_->Patch("/api/scene", R"({"lighting": {"ambient": 0.45}})", "application/x-www-form-urlencoded");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << r->body;
    EXPECT_EQ(getJson("/api/scene")["lighting"]["ambient"], 0.45);
}

TEST_F(ViewerServerTest, NullResetsTheCameraToTheFramedDefault) {
    const json framed = getJson("/api/scene")["camera"];
    ASSERT_EQ(patch(R"({"camera": {"eye": [2, 3, -20], "fov_deg": 50}})")->status, 200);
    const json moved = getJson("/api/scene")["camera"];
    EXPECT_EQ(moved["eye"], json({2, 3, -20}));
    EXPECT_EQ(moved["fov_deg"], 50);
    ASSERT_EQ(patch(R"({"camera": null})")->status, 200);
    const json reset = getJson("/api/scene")["camera"];
    for (const char* key : {"eye", "look_at", "up"})
        for (int a = 0; a < 3; ++a)
            EXPECT_NEAR(reset[key][a].get<double>(), framed[key][a].get<double>(), 1e-9) << key;
}

TEST_F(ViewerServerTest, SavedSceneRendersTheSameImageWithTheCli) {
    ASSERT_EQ(patch(R"({"camera": {"eye": [4, 3, -12], "look_at": [4, 3.5, 5]},
                        "channels": [{"color": [1, 0.5, 0]}, {"transfer": {"bezier": [[10, 0], [150, 0.2], [200, 0.7]]}}],
                        "lighting": {"specular": 0.6}})")
                  ->status,
              200);
    const auto dir = test::scratchDir("viewer", "saved-scene");
    {
        std::ofstream(dir / "scene.json") << getJson("/api/scene").dump(2);
    }
    const Image served = frame("view=combined&quality=full");
    const auto run = test::runCli(fmt::format("render {} --scene {} --device '{}' -o {}", *stack_,
                                              (dir / "scene.json").string(), test::testDevice(), (dir / "out").string()),
                                  dir);
    ASSERT_EQ(run.exit_code, 0) << run.err;
    const Image rendered = readImage((dir / "out" / "combined.png").string());
    const auto comparison = test::compareImages(rendered, served, "viewer_saved_scene");
    EXPECT_TRUE(comparison.passed) << comparison.report;
}

TEST_F(ViewerServerTest, KeyFramesMakeAPathThatAnimateRenders) {
    auto r = client_->Post("/api/keyframes", "", "application/json");
    ASSERT_EQ(r->status, 200) << r->body;
    ASSERT_EQ(patch(R"({"camera": {"eye": [4, 3, -14]}, "channels": [{}, {"visible": false}]})")->status, 200);
    r = client_->Post("/api/keyframes", R"({"frames_after_previous": 3})", "application/json");
    ASSERT_EQ(r->status, 200) << r->body;
    const json path = getJson("/api/path");
    ASSERT_EQ(path["keyframes"].size(), 2u);
    EXPECT_EQ(path["keyframes"][0]["frame"], 0.0);
    EXPECT_EQ(path["keyframes"][1]["frame"], 3.0);
    EXPECT_EQ(path["keyframes"][1]["eye"], json({4, 3, -14}));
    EXPECT_EQ(path["keyframes"][0]["settings"]["opacity.1"], 1.0);
    EXPECT_EQ(path["keyframes"][1]["settings"]["opacity.1"], 0.0);
    const CameraPath parsed = CameraPath::parse(path.dump(), "GET /api/path");
    EXPECT_EQ(parsed.frameCount(), 4);

    const auto dir = test::scratchDir("viewer", "saved-path");
    {
        std::ofstream(dir / "path.json") << path.dump(2);
        std::ofstream(dir / "scene.json") << getJson("/api/scene").dump(2);
    }
    const auto run = test::runCli(fmt::format("animate {} --scene {} --path {} --device '{}' -o {}", *stack_,
                                              (dir / "scene.json").string(), (dir / "path.json").string(),
                                              test::testDevice(), (dir / "frames").string()),
                                  dir);
    ASSERT_EQ(run.exit_code, 0) << run.err;
    for (int n = 0; n < 4; ++n) EXPECT_TRUE(fs::exists(dir / "frames" / fmt::format("frame-{:05d}.png", n))) << n;
    EXPECT_EQ(client_->Delete("/api/keyframes")->status, 200);
    EXPECT_EQ(getJson("/api/path")["keyframes"].size(), 0u);
}

TEST(ViewerPreview, TheDivisorFollowsTheMeasuredCost) {
    EXPECT_EQ(previewDivisor(512, 512, 0), 2);  // nothing measured yet
    // 256² preview pixels at 0.75 µs each: 49 ms, within the 50 ms budget.
    EXPECT_EQ(previewDivisor(512, 512, 0.75e-3), 2);
    EXPECT_EQ(previewDivisor(512, 512, 0.77e-3), 3);  // 50.5 ms at 256²; 171² = 23 ms
    EXPECT_EQ(previewDivisor(512, 512, 2e-3), 4);     // 171²: 58 ms; 128²: 33 ms
    EXPECT_EQ(previewDivisor(512, 512, 1.0), kMaxPreviewDivisor);
    EXPECT_EQ(previewDivisor(96, 80, 1e-3), 2);
    RenderSetup full;
    full.view = Camera::lookAt({0, 0, -10}, {0, 0, 0}, {0, -1, 0}, 30);
    full.camera = viewingPyramid(full.view, 512, 300);
    full.params.step_um = 0.1f;
    full.params.opacity_unit_um = 0.2f;
    full.unit_tables = {0.0f, 0.5f, 1.0f};
    full.tables = full.unit_tables;
    const RenderSetup preview = previewSetup(full, 3);
    EXPECT_EQ(preview.camera.width, 171);
    EXPECT_EQ(preview.camera.height, 100);
    EXPECT_FLOAT_EQ(preview.params.step_um, 0.2f);
    // Twice the step: each entry's opacity is that of two full steps.
    EXPECT_FLOAT_EQ(preview.tables[1], tz_correct_opacity(0.5f, 1.0f));
    EXPECT_FLOAT_EQ(preview.tables[2], 1.0f);
    // Previews do not wait for a classification (RenderSetup::defer_classification); full frames do.
    EXPECT_TRUE(preview.defer_classification);
    EXPECT_FALSE(full.defer_classification);
}

TEST(RenderWorker, InteractiveTasksRunBeforeBackgroundOnes) {
    RenderWorker worker;
    std::promise<void> release;
    std::shared_future<void> released = release.get_future().share();
    std::vector<std::string> order;
    auto blocker = worker.post([released] { released.wait(); });
    auto background = worker.post([&order] { order.push_back("overview"); }, TaskPriority::Background);
    auto first = worker.post([&order] { order.push_back("frame"); });
    auto second = worker.post([&order] { order.push_back("patch"); });
    release.set_value();
    blocker.get();
    background.get();
    first.get();
    second.get();
    EXPECT_EQ(order, (std::vector<std::string>{"frame", "patch", "overview"}));
    worker.stop();
    EXPECT_THROW(worker.call([] { return 1; }), Error);  // after stop: an error, never a hang
}

// Ports: the default searches 8080..8099 for a free one; an explicit port is insisted on.
TEST(ViewerPorts, DefaultTakesTheNextFreePortAndAnExplicitOneIsInsistedOn) {
    if (const std::string why = test::openClUnavailable(); !why.empty()) GTEST_SKIP() << why;
    SessionOptions options;
    options.backend.kind = BackendKind::Reference;
    LoadedStacks loaded;
    loaded.volume = specimen();
    Session session(std::move(loaded), Scene{}, options);
    Viewer viewer(session);
    const ServerOptions defaults;
    ViewerServer first(viewer, defaults);
    ViewerServer second(viewer, defaults);
    EXPECT_GE(first.port(), 8080);
    EXPECT_LE(second.port(), 8099);
    EXPECT_NE(first.port(), second.port());
    EXPECT_EQ(first.url(), fmt::format("http://127.0.0.1:{}/", first.port()));
    ServerOptions taken;
    taken.port = first.port();
    try {
        ViewerServer third(viewer, taken);
        FAIL() << "a port in use was accepted";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find(fmt::format("--port {}", first.port())), std::string::npos) << e.what();
    }
}

}  // namespace
}  // namespace tinviz
