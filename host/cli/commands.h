#pragma once
// The tinviz subcommands. Each add* function registers one subcommand and its callback.
#include <array>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "host/image_io.h"
#include "host/opencl/opencl_renderer.h"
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

// One frame renderer behind --backend opencl|reference, kept for many frames.
class FrameRenderer {
public:
    FrameRenderer(const Volume& volume, const std::string& backend, const std::string& device);
    ~FrameRenderer();
    RenderResult render(const RenderSetup& setup);
    double lastFrameMs() const { return last_ms_; }
    std::string describe() const;  // backend, device, how the program was obtained

private:
    const Volume& volume_;
    std::unique_ptr<OpenClRenderer> opencl_;
    double last_ms_ = 0;
};

// All views of a frame side by side, labelled: the channels, the combined image, and the
// overview when there is one.
Image mosaicOf(const RenderResult& result, const RenderSetup& setup, const Image* overview = nullptr);

// The overview view of a frame (host/overview.h): the volume from outside, with its box and
// the frame's viewing pyramid drawn over it. Costs a second render.
Image overviewOf(FrameRenderer& renderer, const Volume& volume, const RenderSetup& setup);

void addRenderCommand(CLI::App& app);
void addAnimateCommand(CLI::App& app);
void addInfoCommand(CLI::App& app);
void addHistogramCommand(CLI::App& app);
void addPreprocessCommand(CLI::App& app);
void addDevicesCommand(CLI::App& app);
void addBenchCommand(CLI::App& app);

}  // namespace tinviz::cli
