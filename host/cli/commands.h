#pragma once
// The tinviz subcommands. Each add* function registers one subcommand and its callback.
#include <array>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "host/scene.h"
#include "host/stack_loader.h"

namespace tinviz::cli {

// Inputs every command that reads a volume shares.
struct InputOptions {
    std::vector<std::string> paths;
    std::string spacing;  // --spacing X,Y,Z
    bool demo = false;
};

void addInputOptions(CLI::App& command, InputOptions& options);
LoadedStacks loadInputs(const InputOptions& options);

// Parses an "X,Y,Z" flag value, naming the flag when it is not three numbers. (Values are
// taken as one string: CLI11's vector options would swallow a following positional input.)
std::array<double, 3> threeNumbers(const std::string& text, const char* flag);

// Applies each channel's scene `preprocess` pipeline to the volume, with the OpenCL kernels
// (backend "opencl", on `device`) or the reference; the two give identical voxels.
void preprocessForScene(Volume& volume, const Scene& scene, const std::string& backend, const std::string& device);

void addRenderCommand(CLI::App& app);
void addInfoCommand(CLI::App& app);
void addHistogramCommand(CLI::App& app);
void addPreprocessCommand(CLI::App& app);
void addDevicesCommand(CLI::App& app);
void addBenchCommand(CLI::App& app);

}  // namespace tinviz::cli
