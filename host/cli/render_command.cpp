// tinviz render: one frame, every channel and the combined image.
#include <chrono>
#include <filesystem>
#include <future>
#include <memory>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "host/cli/commands.h"
#include "host/error.h"

namespace tinviz::cli {

namespace {

struct RenderOptions {
    InputOptions input;
    std::string out_dir;
    BackendOptions backend;
    std::string scene_file;
    std::optional<int> width, height;
    std::string eye, look_at, up, background;  // "X,Y,Z"
    std::optional<double> fov, step, early_termination;
    std::string shading, classification, jitter;
    SamplingOptions sampling;
    ModeOptions modes;
    std::vector<std::string> formats{"png"};
    bool histograms = false;
    bool overview = false;
};

// Command-line flags win over the scene file, which wins over the defaults.
Scene buildScene(const RenderOptions& o) {
    Scene scene = !o.scene_file.empty() ? loadScene(o.scene_file) : startingScene(inputSpec(o.input));
    auto vec = [](const std::string& v, const char* flag) {
        const auto a = threeNumbers(v, flag);
        return Vec3{a[0], a[1], a[2]};
    };
    if (o.width) scene.render.width = *o.width;
    if (o.height) scene.render.height = *o.height;
    if (!o.eye.empty()) scene.camera.eye = vec(o.eye, "--eye");
    if (!o.look_at.empty()) scene.camera.look_at = vec(o.look_at, "--look-at"), scene.camera.direction.reset();
    if (!o.up.empty()) scene.camera.up = vec(o.up, "--up");
    if (o.fov) scene.camera.fov_deg = *o.fov, scene.camera.eye_distance_px.reset();
    if (o.step) scene.render.step_um = *o.step;
    if (o.early_termination) scene.render.termination_tau = *o.early_termination;
    if (!o.shading.empty()) scene.lighting.shading = o.shading == "on";
    if (!o.jitter.empty()) scene.render.jitter = o.jitter == "on";
    applySamplingOptions(o.sampling, scene);
    applyModeOptions(o.modes, scene);
    if (!o.classification.empty())
        scene.render.classification = o.classification == "pre" ? Classification::Pre : Classification::Post;
    if (!o.background.empty()) {
        const auto b = threeNumbers(o.background, "--background");
        for (double v : b)
            if (!(v >= 0 && v <= 1))
                throw Error(fmt::format("--background {}: each of R, G, B must be in [0, 1]", o.background));
        scene.render.background = {float(b[0]), float(b[1]), float(b[2])};
    }
    return scene;
}

void run(const RenderOptions& o) {
    // Everything that can fail on input is checked before anything is written.
    Scene scene = buildScene(o);
    SessionOptions options;
    options.backend = backendChoice(o.backend);
    options.release_voxels = true;  // one frame: the bricks are the only copy it needs
    // The OpenCL drivers load while the stacks are read: ~0.1 s of a one-frame process.
    std::future<void> set_up = startBackendSetUp(options.backend);
    LoadedStacks loaded = loadInput(inputSpec(o.input));
    set_up.wait();
    Session session(std::move(loaded), std::move(scene), options);
    const Volume& volume = session.volume();
    const RenderSetup& setup = session.setup();
    const std::vector<Image> histograms = o.histograms ? session.histogramPlots() : std::vector<Image>{};

    const RenderResult result = session.render();
    const double frame_ms = session.backend().lastFrameMs();
    const Image overview = o.overview ? session.overview(setup) : Image();
    const Image tiles = mosaicOf(result, setup, o.overview ? &overview : nullptr);

    std::filesystem::create_directories(o.out_dir);
    std::vector<std::pair<std::string, const Image*>> files;
    for (const std::string& format : o.formats) {
        const std::string ext = format == "tiff" ? "tif" : format;
        for (int c = 0; c < setup.channel_count(); ++c)
            files.emplace_back(fmt::format("{}/channel-{}.{}", o.out_dir, c, ext), &result.channels[c]);
        files.emplace_back(fmt::format("{}/combined.{}", o.out_dir, ext), &result.combined);
        files.emplace_back(fmt::format("{}/mosaic.{}", o.out_dir, ext), &tiles);
        if (o.overview) files.emplace_back(fmt::format("{}/overview.{}", o.out_dir, ext), &overview);
    }
    for (std::size_t c = 0; c < histograms.size(); ++c)
        files.emplace_back(fmt::format("{}/histogram-{}.png", o.out_dir, c), &histograms[c]);
    writeImagesAtomically(files);
    const std::string rays = setup.sampling == Sampling::Adaptive
                                 ? fmt::format(" (adaptive: {:.3f} rays per pixel)",
                                               double(result.rays_cast) / (double(setup.camera.width) * setup.camera.height))
                                 : "";
    fmt::print("rendered {} channel(s) of {}x{}x{} at {}x{} with {} in {:.1f} ms{} -> {}\n", setup.channel_count(),
               volume.size[0], volume.size[1], volume.size[2], setup.camera.width, setup.camera.height,
               session.backend().describe(), frame_ms, rays, o.out_dir);
}

}  // namespace

void addRenderCommand(CLI::App& app) {
    auto opts = std::make_shared<RenderOptions>();
    CLI::App* cmd = app.add_subcommand("render", "Ray cast all channels: channel-<i>, combined and mosaic images");
    addInputOptions(*cmd, opts->input);
    cmd->add_option("-o,--output", opts->out_dir, "Output folder")->required();
    addBackendOptions(*cmd, opts->backend);
    addDeviceBudgetOption(*cmd, opts->backend);
    cmd->add_option("--scene", opts->scene_file, "Scene file (JSON): channels, camera, lighting, render, background");
    cmd->add_option("--width", opts->width, "Image width in pixels (default 512)")->check(CLI::Range(1, 16384));
    cmd->add_option("--height", opts->height, "Image height in pixels (default 512)")->check(CLI::Range(1, 16384));
    cmd->add_option("--eye", opts->eye, "Eye position X,Y,Z in µm");
    cmd->add_option("--look-at", opts->look_at, "Point looked at X,Y,Z in µm (default: the centre)");
    cmd->add_option("--up", opts->up, "Up direction X,Y,Z (default 0,-1,0: image rows follow +y)");
    cmd->add_option("--fov", opts->fov, "Vertical field of view in degrees (default 30)")->check(CLI::Range(0.001, 179.9));
    cmd->add_option("--step", opts->step, "Sampling step along rays in µm (default: half the smallest spacing)")
        ->check(CLI::PositiveNumber);
    cmd->add_option("--shading", opts->shading, "Phong shading, light at the eye")->check(CLI::IsMember({"on", "off"}));
    cmd->add_option("--jitter", opts->jitter,
                    "Jittered sampling: offset each ray's first sample by a per-pixel hash in [0, step)")
        ->check(CLI::IsMember({"on", "off"}));
    cmd->add_option("--classification", opts->classification,
                    "post: interpolate then classify (default); pre: classify vertices (the paper)")
        ->check(CLI::IsMember({"post", "pre"}));
    addSamplingOptions(*cmd, opts->sampling);
    addModeOptions(*cmd, opts->modes);
    cmd->add_option("--early-termination", opts->early_termination,
                    "Stop a ray when every channel's transmittance is below this (0 = off, exact)")
        ->check(CLI::Range(0.0, 0.999));
    cmd->add_option("--background", opts->background, "Background colour R,G,B in [0,1]");
    cmd->add_option("--format", opts->formats, "Image formats: png, tiff (16-bit), exr (float); comma-separated")
        ->delimiter(',')
        ->allow_extra_args(false)  // one token, so a following input file is not swallowed
        ->check(CLI::IsMember({"png", "tiff", "exr"}));
    cmd->add_flag("--overview", opts->overview,
                  "Also show where the camera is: overview.png (box, volume, viewing pyramid), in the mosaic too");
    cmd->add_flag("--histograms", opts->histograms,
                  "Also write histogram-<i>.png: each channel's histogram with its transfer function");
    cmd->callback([opts] { run(*opts); });
}

}  // namespace tinviz::cli
