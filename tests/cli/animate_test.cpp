// End-to-end tests of `tinviz animate`: frame sequences, ranges, resume after a kill, movies.
#include <gtest/gtest.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>
#include <utility>
#include <vector>

#include <OpenImageIO/imageio.h>

#include "host/io/image_io.h"
#include "tests/support/test_cli.h"

namespace {

namespace fs = std::filesystem;
using namespace tinviz;

using test::CliRun;
using test::readFile;
using test::runCli;
fs::path scratch(const std::string& name) { return test::scratchDir("animate", name); }

// Starts the CLI in the background; returns its pid.
pid_t startCli(const std::vector<std::string>& args) {
    const pid_t pid = fork();
    if (pid == 0) {
        std::vector<char*> argv{const_cast<char*>(TINVIZ_CLI_PATH)};
        for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
        argv.push_back(nullptr);
        freopen("/dev/null", "w", stdout);
        freopen("/dev/null", "w", stderr);
        execv(TINVIZ_CLI_PATH, argv.data());
        _exit(127);
    }
    return pid;
}

void waitFor(const fs::path& file) {
    for (int i = 0; i < 3000 && !fs::exists(file); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
}

std::vector<fs::path> frames(const fs::path& dir) {
    std::vector<fs::path> out;
    for (const auto& e : fs::directory_iterator(dir))
        if (e.path().filename().string().rfind("frame-", 0) == 0) out.push_back(e.path());
    std::sort(out.begin(), out.end());
    return out;
}

void expectSameFrames(const fs::path& a, const fs::path& b, int count) {
    for (int n = 0; n < count; ++n) {
        const std::string name = "frame-" + std::string(5 - std::to_string(n).size(), '0') + std::to_string(n) + ".png";
        ASSERT_TRUE(fs::exists(a / name)) << a / name;
        ASSERT_TRUE(fs::exists(b / name)) << b / name;
        EXPECT_EQ(readImage((a / name).string()).rgb, readImage((b / name).string()).rgb) << name;
    }
}

const std::string kDemo = "animate --demo --width 40 --height 32 --turntable 6 ";

TEST(Animate, TurntableFramesSplitRangesAndResumeAgree) {
    const fs::path dir = scratch("ranges");
    ASSERT_EQ(runCli(kDemo + "-o " + (dir / "straight").string(), dir).exit_code, 0);
    const auto straight = frames(dir / "straight");
    ASSERT_EQ(straight.size(), 6u);
    EXPECT_NE(readImage(straight[0].string()).rgb, readImage(straight[3].string()).rgb) << "the camera did not move";
    double light = 0;
    for (float v : readImage(straight[0].string()).rgb) light += v;
    EXPECT_GT(light, 1.0) << "frames are black";

    for (const char* range : {"0:2", "2:4", "4:"})
        ASSERT_EQ(runCli(kDemo + "--frames " + range + " -o " + (dir / "split").string(), dir).exit_code, 0) << range;
    expectSameFrames(dir / "straight", dir / "split", 6);

    // Resume: remove two frames; a rerun renders just those.
    fs::remove(dir / "split/frame-00002.png");
    fs::remove(dir / "split/frame-00004.png");
    const CliRun again = runCli(kDemo + "-o " + (dir / "split").string(), dir);
    ASSERT_EQ(again.exit_code, 0) << again.err;
    EXPECT_NE(again.err.find("4 of 6 frames already complete"), std::string::npos) << again.err;
    expectSameFrames(dir / "straight", dir / "split", 6);
}

// Through a brick cache too small for what a frame wants (the demo at 12 MiB), what is resident
// would depend on the frames before: each frame starts from an empty cache, so split ranges give
// the frames of a straight run.
TEST(Animate, ThroughABrickCacheTooSmallForTheFrameSplitRangesAgree) {
    const fs::path dir = scratch("brick-cache");
    const std::string animate = kDemo + "--device-budget 12 ";
    const CliRun straight = runCli(animate + "-o " + (dir / "straight").string(), dir);
    ASSERT_EQ(straight.exit_code, 0) << straight.err;
    EXPECT_NE(straight.err.find("bricks are cached on the device at a time"), std::string::npos) << straight.err;
    for (const char* range : {"0:3", "3:"})
        ASSERT_EQ(runCli(animate + "--frames " + range + " -o " + (dir / "split").string(), dir).exit_code, 0) << range;
    expectSameFrames(dir / "straight", dir / "split", 6);
}

TEST(Animate, KilledRunsLeaveWholeFramesAndResume) {
    const fs::path dir = scratch("kill");
    const std::vector<std::string> args{"animate", "--demo", "--width", "48", "--height", "40", "--turntable", "60",
                                        "-o", (dir / "run").string()};
    for (int sig : {SIGKILL, SIGTERM, SIGINT}) {
        const pid_t pid = startCli(args);
        waitFor(dir / "run/frame-00001.png");
        kill(pid, sig);
        int status = 0;
        waitpid(pid, &status, 0);
        // Stopped in the frame loop: a clean exit 130 (earlier, the default action ends it).
        if (sig != SIGKILL && WIFEXITED(status)) {
            EXPECT_EQ(WEXITSTATUS(status), 130) << "signal " << sig;
        }
        for (const auto& f : frames(dir / "run")) {
            const Image image = readImage(f.string());  // throws on a partial file
            EXPECT_EQ(image.width, 48) << f;
        }
    }
    ASSERT_EQ(runCli("animate --demo --width 48 --height 40 --turntable 60 -o " + (dir / "run").string(), dir).exit_code, 0);
    EXPECT_EQ(frames(dir / "run").size(), 60u);
    // The SIGKILLed run's half-written temporaries are gone after the rerun (issue 10 §5).
    for (const auto& entry : fs::directory_iterator(dir / "run"))
        EXPECT_EQ(entry.path().filename().string().find(".tmp-"), std::string::npos) << entry.path();
    ASSERT_EQ(runCli("animate --demo --width 48 --height 40 --turntable 60 --frames 0:60 -o " + (dir / "straight").string(),
                     dir).exit_code, 0);
    expectSameFrames(dir / "straight", dir / "run", 60);
}

// A process id that no process has (a child that has exited and been reaped).
pid_t deadPid() {
    const pid_t pid = fork();
    if (pid == 0) _exit(0);
    waitpid(pid, nullptr, 0);
    return pid;
}

TEST(Animate, OnlyTemporariesOfDeadWritersOnThisMachineAreRemoved) {
    const fs::path dir = scratch("debris");
    fs::create_directories(dir / "run");
    const std::string mine = temporaryPathFor((dir / "run" / "frame-00003.png").string());  // this live process
    const std::string own_suffix = "-" + std::to_string(getpid());
    ASSERT_TRUE(mine.ends_with(own_suffix)) << mine;
    const std::string dead = mine.substr(0, mine.size() - own_suffix.size()) + "-" + std::to_string(deadPid());
    const fs::path elsewhere = dir / "run" / (".frame-00004.png.tmp-another-host-" + std::to_string(deadPid()));
    for (const fs::path& f : {fs::path(mine), fs::path(dead), elsewhere}) std::ofstream(f) << "half a PNG";
    ASSERT_EQ(runCli("animate --demo --width 16 --height 16 --turntable 2 -o " + (dir / "run").string(), dir).exit_code, 0);
    EXPECT_FALSE(fs::exists(dead)) << "a dead writer's temporary on this machine stayed";
    EXPECT_TRUE(fs::exists(mine)) << "a live writer's temporary was removed";
    EXPECT_TRUE(fs::exists(elsewhere)) << "another machine's temporary was removed: its writer may be alive";
    EXPECT_EQ(frames(dir / "run").size(), 2u);
}

TEST(Animate, ViewsMoviesAndErrors) {
    const fs::path dir = scratch("views");
    ASSERT_EQ(runCli(kDemo + "--views all --movie " + (dir / "turn.gif").string() + " -o " + (dir / "all").string(), dir)
                  .exit_code, 0);
    for (const char* view : {"combined", "mosaic", "channel-0", "channel-1", "channel-2"})
        EXPECT_EQ(frames(dir / "all" / view).size(), 6u) << view;
    auto gif = OIIO::ImageInput::open((dir / "turn.gif").string());
    ASSERT_TRUE(gif) << "no GIF written";
    int subimages = 0;
    while (gif->seek_subimage(subimages, 0)) ++subimages;
    EXPECT_EQ(subimages, 6);

    // A fly-through generated from points, into the phantom and out again.
    ASSERT_EQ(runCli("animate --demo --width 32 --height 24 --fly-through \"25,25,-30;25,25,19;40,30,45\" --fly-frames 5 -o " +
                         (dir / "fly").string(), dir).exit_code, 0);
    EXPECT_EQ(frames(dir / "fly").size(), 5u);
    EXPECT_NE(runCli(kDemo + "--frames 5:3 -o " + (dir / "bad").string(), dir).exit_code, 0);
    EXPECT_NE(runCli("animate --demo -o " + (dir / "bad").string(), dir).exit_code, 0);
    std::ofstream(dir / "path.json") << R"({"keyframes": [{"frame": 0, "eye": [0, 0, -50], "look_at": [10, 10, 5]},
        {"frame": 10, "eye": [0, 0, -40], "look_at": [10, 10, 5], "up": [0, 0, 0]}]})";
    const CliRun r = runCli("animate --demo --path " + (dir / "path.json").string() + " -o " + (dir / "bad").string(), dir);
    EXPECT_NE(r.exit_code, 0);
    EXPECT_NE(r.err.find("key frame 1"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(dir / "bad") && !frames(dir / "bad").empty());
}

TEST(Animate, MoviesOtherThanMp4OrGifAreRefusedBeforeAnythingIsWritten) {
    // ffmpeg was handed any name but .gif, so NAME.webm or a bare NAME failed only after every
    // frame had been rendered.
    const fs::path dir = scratch("movie-names");
    fs::create_directories(dir / "taken.mp4");
    for (const auto& [movie, message] : std::vector<std::pair<std::string, std::string>>{
             {"turn.webm", ": a movie is NAME.mp4 (encoded by ffmpeg) or NAME.gif, not .webm"},
             {"turn", ": a movie is NAME.mp4 (encoded by ffmpeg) or NAME.gif, not a name without an extension"},
             {"taken.mp4", ": is a folder, not a movie file"}}) {
        const CliRun r = runCli(kDemo + "--movie " + (dir / movie).string() + " -o " + (dir / "out").string(), dir);
        EXPECT_NE(r.exit_code, 0) << movie;
        EXPECT_NE(r.err.find((dir / movie).string() + message), std::string::npos) << r.err;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
        EXPECT_FALSE(fs::exists(dir / "out")) << movie << ": an output folder was made before the error";
    }
}

TEST(Animate, BadSettingNamesAreRefusedBeforeAnythingIsWritten) {
    // Issue 10 §4: "opacity.x" once failed with a bare "stoi" after the output folder was made,
    // and "opacity.1abc" was taken as channel 1.
    const fs::path dir = scratch("settings");
    for (const char* name : {"opacity.x", "opacity.1abc", "opacity.", "opacity.3", "opacity.-1", "brightness.0"}) {
        std::ofstream(dir / "path.json") << fmt::format(
            R"({{"keyframes": [{{"frame": 0, "eye": [0, 0, -50], "look_at": [10, 10, 5], "settings": {{"{}": 0.5}}}},
                {{"frame": 3, "eye": [0, 0, -40], "look_at": [10, 10, 5]}}]}})",
            name);
        const CliRun r = runCli("animate --demo --width 40 --height 32 --path " + (dir / "path.json").string() + " -o " + (dir / "out").string(), dir);
        EXPECT_NE(r.exit_code, 0) << name;
        EXPECT_NE(r.err.find(fmt::format("path.json: setting \"{}\": expected opacity.<channel>, the channel a "
                                         "number from 0 to 2",
                                         name)),
                  std::string::npos)
            << r.err;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
        EXPECT_FALSE(fs::exists(dir / "out")) << name << ": an output folder was made before the error";
    }
    // A good name renders, and the setting takes effect: channel 1 at opacity 0 is black.
    std::ofstream(dir / "path.json") << R"({"keyframes": [{"frame": 0, "eye": [25, 25, -40], "look_at": [25, 25, 6],
        "settings": {"opacity.1": 0.0}}, {"frame": 1, "eye": [25, 25, -39], "look_at": [25, 25, 6]}]})";
    ASSERT_EQ(runCli("animate --demo --width 40 --height 32 --views all --path " + (dir / "path.json").string() + " -o " + (dir / "ok").string(), dir)
                  .exit_code,
              0);
    const Image hidden = readImage((dir / "ok" / "channel-1" / "frame-00000.png").string());
    const Image shown = readImage((dir / "ok" / "channel-0" / "frame-00000.png").string());
    double hidden_light = 0, shown_light = 0;
    for (float v : hidden.rgb) hidden_light += v;
    for (float v : shown.rgb) shown_light += v;
    EXPECT_EQ(hidden_light, 0.0);
    EXPECT_GT(shown_light, 1.0);
}

// Issue 11 §2: a clipping plane swept across the demo volume by two key frames. The camera
// stays put; the plane x = px keeps x > px and px runs from −1 µm (nothing clipped) to beyond
// the box's far side (everything clipped), so the clipped part of the image grows frame by
// frame: each frame's dark pixels include the previous frame's, with more of them each time.
TEST(Animate, ASweptClippingPlaneClipsMoreEveryFrame) {
    const fs::path dir = scratch("clip-sweep");
    // Far enough back that the whole box is in view, so every part of the sweep clips something.
    const std::string camera = R"("eye": [25.5, 25.5, -130], "look_at": [25.5, 25.5, 18.9])";
    std::ofstream(dir / "sweep.json") << R"({"keyframes": [{"frame": 0, )" << camera
        << R"(, "settings": {"clip.0.px": -1, "clip.0.py": 0, "clip.0.pz": 0, "clip.0.nx": 1, "clip.0.ny": 0,
              "clip.0.nz": 0}}, {"frame": 5, )" << camera << R"(, "settings": {"clip.0.px": 53}}]})";
    // The same cameras without clipping (two keys, so that the camera is computed alike).
    std::ofstream(dir / "still.json") << R"({"keyframes": [{"frame": 0, )" << camera << R"(}, {"frame": 5, )" << camera
                                      << "}]}";
    const std::string common = "animate --demo --width 64 --height 48 --backend reference ";
    ASSERT_EQ(runCli(common + "--path " + (dir / "sweep.json").string() + " -o " + (dir / "sweep").string(), dir).exit_code, 0);
    ASSERT_EQ(runCli(common + "--frames 0:1 --path " + (dir / "still.json").string() + " -o " + (dir / "still").string(), dir).exit_code, 0);
    std::vector<Image> frame;
    for (int n = 0; n < 6; ++n) frame.push_back(readImage((dir / "sweep" / fmt::format("frame-{:05d}.png", n)).string()));
    // A plane that keeps the whole box changes nothing, bit for bit.
    EXPECT_EQ(frame[0].rgb, readImage((dir / "still" / "frame-00000.png").string()).rgb);
    const auto lit = [](const Image& image, std::size_t pixel) {
        return image.rgb[3 * pixel] > 0 || image.rgb[3 * pixel + 1] > 0 || image.rgb[3 * pixel + 2] > 0;
    };
    const std::size_t pixels = std::size_t(64 * 48);
    std::vector<int> lit_count;
    for (int n = 0; n < 6; ++n) {
        int count = 0;
        for (std::size_t p = 0; p < pixels; ++p) {
            count += lit(frame[std::size_t(n)], p);
            if (n > 0 && lit(frame[std::size_t(n)], p)) {
                EXPECT_TRUE(lit(frame[std::size_t(n - 1)], p)) << "frame " << n << " lights pixel " << p
                                                               << ", which frame " << n - 1 << " clipped";
            }
        }
        lit_count.push_back(count);
    }
    EXPECT_GT(lit_count[0], int(pixels) / 10) << "the demo volume should fill a good part of the frame";
    for (int n = 1; n < 6; ++n) EXPECT_LT(lit_count[std::size_t(n)], lit_count[std::size_t(n - 1)]) << "frame " << n;
    EXPECT_EQ(lit_count[5], 0) << "a plane beyond the box's far side keeps nothing";
}

// Bad clipping values in a key frame: one line naming the file, the key frame and the field,
// before any folder is made.
TEST(Animate, BadClippingSettingsAreRefusedBeforeAnythingIsWritten) {
    const fs::path dir = scratch("clip-errors");
    const std::string camera = R"("eye": [25, 25, -40], "look_at": [25, 25, 6])";
    const std::vector<std::pair<std::string, std::string>> cases{
        {R"({"crop.x0": 60})", "path.json: key frame 1: crop.x0 = 60 must be below crop.x1 = "},
        {R"({"clip.0.nx": 0})", "path.json: key frame 1: clip.0: the normal (clip.0.nx, .ny, .nz) = (0, 0, 0) has zero length"},
        {R"({"clip.0.nx": -1})", "path.json: key frames 0 and 1: clip.0: the normal turns from (1, 0, 0) to the opposite"},
        {R"({"clip.7.nx": 1})", "path.json: setting \"clip.7.nx\": expected clip.<plane>.px"},
    };
    for (const auto& [settings, message] : cases) {
        std::ofstream(dir / "path.json") << R"({"keyframes": [{"frame": 0, )" << camera
            << R"(, "settings": {"crop.x0": 0, "clip.0.px": 1, "clip.0.py": 0, "clip.0.pz": 0, "clip.0.nx": 1,
                  "clip.0.ny": 0, "clip.0.nz": 0}}, {"frame": 3, )" << camera << R"(, "settings": )" << settings << "}]}";
        const CliRun r = runCli("animate --demo --width 40 --height 32 --path " + (dir / "path.json").string() +
                                    " -o " + (dir / "out").string(), dir);
        EXPECT_NE(r.exit_code, 0) << settings;
        EXPECT_NE(r.err.find(message), std::string::npos) << r.err;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
        EXPECT_FALSE(fs::exists(dir / "out")) << settings << ": an output folder was made before the error";
    }
}

TEST(Animate, Mp4MoviesRunFfmpegWithoutAShell) {
    if (std::system("command -v ffmpeg >/dev/null 2>&1") != 0)
        GTEST_SKIP() << "ffmpeg is not installed (scripts/install-deps.sh installs it)";
    const fs::path dir = scratch("mp4");
    // A name a shell would run commands from: with an argument vector it is only a name.
    const fs::path movie = dir / "it's; touch pwned; '.mp4";
    const CliRun r = runCli(kDemo + "--movie \"" + movie.string() + "\" -o " + (dir / "frames").string(), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_GT(fs::file_size(movie), 1000u);
    EXPECT_FALSE(fs::exists(dir / "pwned"));
    EXPECT_FALSE(fs::exists("pwned"));
    // ffprobe (from the same package) reads it back: six frames of 40x32.
    fs::copy_file(movie, dir / "movie.mp4");
    const std::string probe = "ffprobe -v error -select_streams v:0 -count_frames -show_entries "
                              "stream=width,height,nb_read_frames -of csv=p=0 " + (dir / "movie.mp4").string() + " > " +
                              (dir / "probe.txt").string();
    ASSERT_EQ(std::system(probe.c_str()), 0);
    EXPECT_EQ(test::readFile(dir / "probe.txt"), "40,32,6\n");
    for (const auto& e : fs::directory_iterator(dir))
        EXPECT_EQ(e.path().filename().string().find(".tmp-"), std::string::npos) << "temporary left: " << e.path();
}

}  // namespace
