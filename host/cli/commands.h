#pragma once
// The tinviz subcommands. Each add* function registers one subcommand and its callback; the
// work itself is done by the library (host/session/session.h drives the per-frame pipeline).
#include <array>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "host/session/session.h"

namespace tinviz::cli {

// Inputs every command that reads a volume shares.
struct InputOptions {
    std::vector<std::string> paths;
    std::string spacing;  // --spacing X,Y,Z
    bool demo = false;
    std::string demo_size;  // --demo-size X,Y,Z
};
void addInputOptions(CLI::App& command, InputOptions& options);
InputSpec inputSpec(const InputOptions& options);  // parses --spacing

// --backend and --device, shared by every command that renders or pre-processes.
struct BackendOptions {
    std::string backend = "opencl";
    std::string device;
    std::string ray_kernel = "auto";
    double device_budget_mib = 0;  // --device-budget (render, animate, view); 0: the device's memory
    std::string brick_cache = "on";  // --brick-cache on|off, with --device-budget
};
void addBackendOptions(CLI::App& command, BackendOptions& options);
// --device-budget and --brick-cache, for the commands that ray cast.
void addDeviceBudgetOption(CLI::App& command, BackendOptions& options);
BackendChoice backendChoice(const BackendOptions& options);

// --sampling, --adaptive-tolerance, --lod, --lod-bias and --stored-levels (render, animate,
// bench): they override the scene's render.sampling, render.adaptive_tolerance, render.lod,
// render.lod_bias and render.stored_levels.
struct SamplingOptions {
    std::string sampling;  // "", exact or adaptive
    std::optional<double> tolerance;
    std::string lod;       // "", on or off
    std::optional<double> lod_bias;
    std::string stored_levels;  // "", on or off
};
void addSamplingOptions(CLI::App& command, SamplingOptions& options);
void applySamplingOptions(const SamplingOptions& options, Scene& scene);

// --mode, --crop and --clip (render, animate, bench): they override the scene's render.mode,
// render.crop and render.clip_planes.
struct ModeOptions {
    std::string mode;               // "", composite, mip, additive or iso
    std::string crop;               // X0,Y0,Z0,X1,Y1,Z1
    std::vector<std::string> clip;  // PX,PY,PZ,NX,NY,NZ each
};
void addModeOptions(CLI::App& command, ModeOptions& options);
void applyModeOptions(const ModeOptions& options, Scene& scene);

// Parses an "X,Y,Z" flag value, naming the flag when it is not three numbers. (Values are
// taken as one string: CLI11's vector options would swallow a following positional input.)
std::array<double, 3> threeNumbers(const std::string& text, const char* flag);

void addRenderCommand(CLI::App& app);
void addAnimateCommand(CLI::App& app);
void addInfoCommand(CLI::App& app);
void addHistogramCommand(CLI::App& app);
void addPreprocessCommand(CLI::App& app);
void addDevicesCommand(CLI::App& app);
void addBenchCommand(CLI::App& app);
void addViewCommand(CLI::App& app);

}  // namespace tinviz::cli
