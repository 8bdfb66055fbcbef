// tinviz bench: frame times of both backends on the demo phantom and the real stacks, or of a
// given stack and scene from cameras on an orbit (--orbit), as a table or as JSON.
#include <cstdlib>
#include <filesystem>
#include <memory>

#include <fmt/format.h>

#include "bench/frame_benchmark.h"
#include "host/cli/commands.h"
#include "host/error.h"

namespace tinviz::cli {

namespace {

struct BenchOptions {
    FrameBenchmarkOptions bench;
    InputOptions input;
    std::string scene_file;
    std::optional<int> orbit;
    std::string kernel = "auto";
    bool json = false;
    bool no_cache = false;
    bool large = false;
    std::string lod;
    // Flags that only one of the two modes takes, to refuse them in the other.
    CLI::Option *frames_flag = nullptr, *specimens_flag = nullptr, *data_flag = nullptr, *elevation_flag = nullptr;
};

std::string inputName(const InputSpec& spec) {
    if (spec.demo) return "phantom";
    std::string name = std::filesystem::path(spec.paths.front()).filename().string();
    if (spec.paths.size() > 1) name += fmt::format("+{}", spec.paths.size() - 1);
    return name;
}

void run(BenchOptions& o) {
    const bool given_stack = o.input.demo || !o.input.paths.empty();
    if (!given_stack) {
        if (o.orbit) throw Error("bench: --orbit needs a stack to orbit: give input files or --demo");
        if (!o.scene_file.empty()) throw Error("bench: --scene needs input files or --demo");
        if (o.elevation_flag->count()) throw Error("bench: --orbit-elevation needs input files or --demo");
    } else {
        if (o.specimens_flag->count() || o.data_flag->count())
            throw Error("bench: --specimens and --data choose the built-in specimens; with input files the "
                        "benchmark orbits those");
        if (o.frames_flag->count())
            throw Error("bench: --frames does not apply to a given stack: each --orbit camera is one timed frame");
        if (o.bench.layout_sweep) throw Error("bench: --layouts runs on the built-in specimens only");
    }
    if (o.bench.layout_sweep && o.json) throw Error("bench: --layouts has no JSON output");
    o.bench.kernel = parseRayKernel(o.kernel);
    if (!o.lod.empty()) o.bench.lod = o.lod == "on";
    if (o.large) {
        if (given_stack) throw Error("bench: --large adds built-in specimens; with input files the benchmark orbits those");
        // Without a choice: the large specimens alone, OpenCL with level of detail off and on
        // (the reference takes minutes a frame at 1024²×100).
        if (!o.specimens_flag->count()) o.bench.specimens.clear();
        for (const char* name : {"large256", "large512", "large1024"}) o.bench.specimens.emplace_back(name);
        if (o.bench.configurations.empty()) o.bench.configurations = {"opencl", "lod"};
    }
    if (o.no_cache) {
        setenv("TINVIZ_KERNEL_CACHE", "off", 1);
        setenv("POCL_KERNEL_CACHE", "0", 1);  // PoCL keeps compiled kernels of its own
    }
    if (o.bench.layout_sweep) return runLayoutSweep(o.bench);

    // The table grows row by row; the JSON document is printed whole at the end.
    const SpecimenDone row = [&](const BenchmarkResult& result, const SpecimenResult& specimen) {
        if (o.json) return;
        if (&specimen == &result.specimens.front()) printTableHeader(result);
        printTableRow(result, specimen);
    };
    BenchmarkResult result;
    if (given_stack) {
        o.bench.orbit_cameras = o.orbit.value_or(o.bench.orbit_cameras);
        const InputSpec spec = inputSpec(o.input);
        Scene scene = !o.scene_file.empty() ? loadScene(o.scene_file) : startingScene(spec);
        // The session pre-processes the volume as the scene says; the reference backend
        // gives the same voxels as OpenCL and sets up nothing on a device.
        SessionOptions session_options;
        session_options.backend.kind = BackendKind::Reference;
        Session session(loadInput(spec), std::move(scene), session_options);
        result = runOrbitBenchmark(inputName(spec), session.volume(), session.scene(), o.bench, row);
    } else {
        result = runFrameBenchmark(o.bench, row);
    }
    if (o.json) fmt::print("{}", benchmarkJson(result));
    else printTableNotes(result);
}

}  // namespace

void addBenchCommand(CLI::App& app) {
    auto o = std::make_shared<BenchOptions>();
    FrameBenchmarkOptions& b = o->bench;
    CLI::App* cmd = app.add_subcommand(
        "bench",
        "Time shaded frames: reference vs OpenCL and each acceleration switched off, on the built-in specimens; "
        "or a given stack and scene from --orbit cameras");
    addInputOptions(*cmd, o->input);
    cmd->add_option("--scene", o->scene_file, "With input files: the scene file (JSON) to render them with");
    cmd->add_option("--orbit", o->orbit,
                    "With input files: N cameras orbiting the volume's centre at the scene camera's distance and "
                    "fov, each one timed frame (default 12; docs/performance.md defines the orbit)")
        ->check(CLI::Range(1, 3600));
    o->elevation_flag = cmd->add_option("--orbit-elevation", b.orbit_elevation_deg,
                                        "Elevation of the orbit in degrees (towards the image's top, -y)")
                            ->capture_default_str()
                            ->check(CLI::Range(-89.0, 89.0));
    cmd->add_flag("--json", o->json, "Print the measurements as one JSON document instead of the table");
    o->frames_flag = cmd->add_option("--frames", b.frames, "OpenCL frames per configuration (median)")
                         ->capture_default_str()
                         ->check(CLI::Range(1, 1000));
    cmd->add_option("--reference-frames", b.reference_frames, "Reference frames (median)")->capture_default_str()
        ->check(CLI::Range(1, 100));
    cmd->add_option("--warmup", b.warmup_frames, "Untimed OpenCL frames before each configuration")
        ->capture_default_str()
        ->check(CLI::Range(0, 100));
    cmd->add_option("--width", b.width, "Frame width (default 512, or the scene's)")->check(CLI::Range(1, 16384));
    cmd->add_option("--height", b.height, "Frame height (default 512, or the scene's)")->check(CLI::Range(1, 16384));
    cmd->add_option("--device", b.device, "OpenCL device: N, NAME, cpu or gpu (see tinviz devices)");
    cmd->add_option("--kernel", o->kernel,
                    "Ray casting kernel of the opencl and 'no X' columns: auto (the device's), ray or packet; the "
                    "'ray kernel' and 'packet kernel' columns always run their own")
        ->check(CLI::IsMember({"auto", "ray", "packet"}))
        ->capture_default_str();
    cmd->add_option("--packet-lanes", b.packet_lanes,
                    "Rays a packet of the packet kernel: 8 or 16 (default: 16 where the device prefers 16-wide "
                    "floats, AVX-512; else 8)")
        ->check(CLI::IsMember({8, 16}));
    o->specimens_flag = cmd->add_option("--specimens", b.specimens, "Which of phantom, mesc, coloc")
                            ->delimiter(',')
                            ->allow_extra_args(false)
                            ->capture_default_str();
    o->data_flag = cmd->add_option("--data", b.data_dir, "Folder with the real stacks")->capture_default_str();
    cmd->add_option("--configurations", b.configurations,
                    fmt::format("What to measure, comma-separated, of: {} (default: all but lod_multi_level; with input files: opencl)",
                                fmt::join(configurationKeys(), ", ")))
        ->delimiter(',')
        ->allow_extra_args(false)
        ->check(CLI::IsMember(configurationKeys()));
    cmd->add_option("--sampling", b.sampling, "Sampling of the reference, opencl and 'no X' columns")
        ->check(CLI::IsMember({"exact", "adaptive"}))->capture_default_str();
    cmd->add_option("--adaptive-tolerance", b.adaptive_tolerance, "Tolerance of the adaptive column")
        ->capture_default_str()->check(CLI::Range(0.0, 1.0));
    cmd->add_option_function<std::string>(
           "--mode", [&b](const std::string& name) { b.mode = parseRenderMode(name, "--mode"); },
           "Render mode of every channel: composite, mip, additive or iso (default: the scene's, composite)")
        ->check(CLI::IsMember({"composite", "mip", "additive", "iso"}));
    cmd->add_flag("--large", o->large,
                  "Add the generated large specimens (the phantom at 256²×25, 512²×128 and 1024²×100, 3 channels "
                  "uint16, made in memory); without --specimens and --configurations: those alone, opencl and lod");
    cmd->add_option("--lod", o->lod, "Level of detail of the columns without their own (default: the scene's, off)")
        ->check(CLI::IsMember({"on", "off"}));
    cmd->add_option("--lod-bias", b.lod_bias, "Level-of-detail bias (see tinviz render --help)")
        ->check(CLI::Range(-kMaxLodBias, kMaxLodBias));
    cmd->add_flag("--no-cache", o->no_cache, "Compile the kernels afresh, to time the first-frame compile");
    cmd->add_flag("--layouts", b.layout_sweep, "Instead: compare brick edges and channel layouts (OpenCL only)");
    cmd->callback([o] { run(*o); });
}

}  // namespace tinviz::cli
