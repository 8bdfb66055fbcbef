// tinviz animate: a key-frame camera path rendered frame by frame, resumable and splittable.
// The frames' files, resuming, --frames A:B and the movie are the library's
// (host/session/animation.h, host/session/movie.h); this command builds the path from its
// options, reports progress and stops on SIGINT/SIGTERM between frames.
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <memory>
#include <sstream>
#include <unistd.h>

#include <fmt/format.h>

#include "host/cli/commands.h"
#include "host/error.h"
#include "host/session/animation.h"
#include "host/session/movie.h"

namespace tinviz::cli {

namespace {

std::atomic<bool> g_stop{false};
extern "C" void requestStop(int) { g_stop = true; }

struct AnimateOptions {
    InputOptions input;
    std::string out_dir, path_file, scene_file, frames, views = "combined", movie;
    BackendOptions backend;
    std::optional<int> turntable, width, height;
    std::string jitter;  // on|off: overrides the scene's render.jitter
    SamplingOptions sampling;
    ModeOptions modes;
    std::string axis = "0,-1,0";  // "X,Y,Z": the turntable's axis (default: the image's vertical)
    std::string fly_through;      // "X,Y,Z;X,Y,Z;...": points to fly through, in µm
    int fly_frames = 120;
    double elevation = 20, fps = 12;
    bool overview = false;
};

void run(const AnimateOptions& o) {
    if (int(!o.path_file.empty()) + int(o.turntable.has_value()) + int(!o.fly_through.empty()) != 1)
        throw Error("give exactly one camera path: --path PATH.json, --turntable N or --fly-through POINTS");
    if (!o.movie.empty()) checkMovie(o.movie, o.fps);  // before anything is rendered or created
    const InputSpec input = inputSpec(o.input);
    Scene scene = !o.scene_file.empty() ? loadScene(o.scene_file) : startingScene(input);
    if (o.width) scene.render.width = *o.width;
    if (o.height) scene.render.height = *o.height;
    if (!o.jitter.empty()) scene.render.jitter = o.jitter == "on";
    applySamplingOptions(o.sampling, scene);
    applyModeOptions(o.modes, scene);
    LoadedStacks loaded = loadInput(input);
    const auto flyThroughPoints = [&] {
        std::vector<Vec3> points;
        std::string item;
        std::istringstream in(o.fly_through);
        while (std::getline(in, item, ';')) {
            const auto p = threeNumbers(item, "--fly-through");
            points.push_back({p[0], p[1], p[2]});
        }
        return points;
    };
    const auto axis = threeNumbers(o.axis, "--axis");
    CameraPath path = o.turntable ? turntablePath(loaded.volume, *o.turntable, o.elevation, {axis[0], axis[1], axis[2]})
                    : !o.fly_through.empty() ? CameraPath::flyThrough(flyThroughPoints(), o.fly_frames, 60)
                                             : CameraPath::load(o.path_file);
    const FrameRange range = parseFrameRange(o.frames, path.frameCount());
    SessionOptions options;
    options.backend = backendChoice(o.backend);
    options.release_voxels = true;  // frames read the bricks; nothing here reads the loaded copy
    Session session(std::move(loaded), std::move(scene), options);
    const AnimationOutput output{o.out_dir, o.views, o.overview, false};
    Animation animation(session, std::move(path), output, range,
                        o.path_file.empty() ? "path" : o.path_file);
    const std::vector<int>& todo = animation.todo();
    const int skipped = animation.skipped();
    if (skipped > 0) fmt::print(stderr, "tinviz: {} of {} frames already complete; rendering the other {}\n", skipped,
                                range.end - range.first, todo.size());

    std::signal(SIGINT, requestStop);
    std::signal(SIGTERM, requestStop);
    const bool terminal = isatty(STDERR_FILENO);
    const auto start = std::chrono::steady_clock::now();
    int done = 0;
    for (int n : todo) {
        if (g_stop) break;
        animation.renderFrame(n);
        ++done;
        const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        const double rate = done / seconds;
        const int left = int(todo.size()) - done;
        if (terminal) {
            const int width = 30, filled = int(width * done / double(todo.size()));
            fmt::print(stderr, "\r[{}{}] {}/{} frames, {:.2f} frames/s, ETA {:.0f} s ", std::string(filled, '#'),
                       std::string(width - filled, ' '), done, todo.size(), rate, left / rate);
        } else {
            fmt::print(stderr, "tinviz: frame {} done ({}/{}, {:.2f} frames/s, ETA {:.0f} s)\n", n, done, todo.size(),
                       rate, left / rate);
        }
    }
    if (terminal && done > 0) fmt::print(stderr, "\n");
    if (g_stop && done < int(todo.size())) {
        fmt::print(stderr, "tinviz: stopped after {} frames; rerun the same command to render the rest\n", done);
        std::exit(130);
    }
    if (!o.movie.empty()) writeMovie(o.movie, output, animation.path().frameCount(), o.fps);
    fmt::print("{} frames rendered ({} skipped as complete) -> {}{}\n", done, skipped, o.out_dir,
               o.movie.empty() ? "" : ", movie " + o.movie);
}

}  // namespace

void addAnimateCommand(CLI::App& app) {
    auto o = std::make_shared<AnimateOptions>();
    CLI::App* cmd = app.add_subcommand("animate", "Render a key-frame camera path frame by frame (resumable)");
    addInputOptions(*cmd, o->input);
    cmd->add_option("-o,--output", o->out_dir, "Output folder")->required();
    cmd->add_option("--path", o->path_file, "Key-frame path (JSON; see docs/animation.md)");
    cmd->add_option("--turntable", o->turntable, "Instead of --path: N frames orbiting the volume")
        ->check(CLI::Range(1, 100000));
    cmd->add_option("--elevation", o->elevation, "Turntable elevation in degrees")->capture_default_str();
    cmd->add_option("--axis", o->axis, "Turntable axis X,Y,Z")->capture_default_str();
    cmd->add_option("--fly-through", o->fly_through,
                    "Instead of --path: fly through points \"X,Y,Z;X,Y,Z;...\" (µm) at constant speed, 60° fov");
    cmd->add_option("--fly-frames", o->fly_frames, "Frames of the --fly-through path")->capture_default_str()
        ->check(CLI::Range(2, 100000));
    cmd->add_option("--frames", o->frames, "Only frames A:B (A to B-1), e.g. for a batch array job");
    cmd->add_option("--views", o->views, "combined, mosaic, or all (subfolders per view)")
        ->check(CLI::IsMember({"combined", "mosaic", "all"}))
        ->capture_default_str();
    cmd->add_option("--movie", o->movie, "Also encode the frames: NAME.mp4 (needs ffmpeg) or NAME.gif");
    cmd->add_option("--fps", o->fps, "Movie frame rate")->capture_default_str()->check(CLI::Range(1.0, 240.0));
    cmd->add_option("--scene", o->scene_file, "Scene file (JSON)");
    cmd->add_flag("--overview", o->overview, "Add the overview view (where the camera is) to the mosaic views");
    cmd->add_option("--width", o->width, "Frame width")->check(CLI::Range(1, 16384));
    cmd->add_option("--height", o->height, "Frame height")->check(CLI::Range(1, 16384));
    cmd->add_option("--jitter", o->jitter, "Jittered sampling (the same offsets every frame)")
        ->check(CLI::IsMember({"on", "off"}));
    addSamplingOptions(*cmd, o->sampling);
    addModeOptions(*cmd, o->modes);
    addBackendOptions(*cmd, o->backend);
    addDeviceBudgetOption(*cmd, o->backend);
    cmd->callback([o] { run(*o); });
}

}  // namespace tinviz::cli
