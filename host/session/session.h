#pragma once
// The per-frame pipeline of tinviz as one object: load → pre-process → resolve → render →
// encode. Every CLI command and the viewer drive a Session; none of them re-implements a step.
//
// A Session owns the volume (as pre-processed for its scene), the scene, the channels'
// histograms (so that a camera change resolves without whole-volume work) and one warm
// backend. Changing the scene is all-or-nothing: a scene that does not resolve, or a
// pre-processing step that fails, leaves the session as it was.
#include <array>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "host/io/image_io.h"
#include "host/io/stack_loader.h"
#include "host/scene/scene.h"
#include "host/session/backend.h"
#include "host/views/histogram_plot.h"

namespace tinviz {

// What to load: files (any format stack_loader reads) or the built-in phantom.
struct InputSpec {
    std::vector<std::string> paths;
    std::optional<std::array<double, 3>> spacing_um;  // overrides the files'
    bool demo = false;
    std::optional<std::array<int, 3>> demo_size;  // the phantom's voxels (default PhantomOptions')
    LoadProgress progress;  // told as planes are decoded (may be empty)
};

// Loads the input; errors (tinviz::Error) are one line naming the file or the problem.
LoadedStacks loadInput(const InputSpec& input);

// The scene an input starts from when no scene file is given: the phantom's own for the demo,
// else all defaults.
Scene startingScene(const InputSpec& input);

struct SessionOptions {
    BackendChoice backend;
    // Keep each pre-processed channel's raw voxels, so that later scenes can change or drop its
    // pipeline ("back to raw"). The viewer needs it; one-shot commands save the memory.
    bool keep_raw = false;
    // One copy of the voxels (docs/large-stacks.md): on a CPU device the backend gives the
    // loaded voxels back to the system once it holds them bricked, and the session has them
    // filled again before it reads them (a change of pre-processing, histogram plots). For
    // one-shot commands (render, animate): a large stack then takes about half the memory.
    bool release_voxels = false;
};

class Session {
public:
    // Pre-processes the volume as `scene` says and resolves it; throws tinviz::Error if the
    // scene does not fit the volume.
    Session(LoadedStacks loaded, Scene scene, const SessionOptions& options);
    ~Session();
    Session(const Session&) = delete;
    Session& operator=(const Session&) = delete;

    // The volume's size, spacing, sample type and channels; with release_voxels its channels'
    // voxel vectors may be empty (voxelsReleased): volumeWithVoxels() fills them again.
    const Volume& volume() const { return loaded_.volume; }
    bool voxelsReleased() const { return backend_->voxelsReleased(); }
    const Volume& volumeWithVoxels();
    const std::vector<InputDescription>& inputs() const { return loaded_.inputs; }
    const Scene& scene() const { return scene_; }
    const RenderSetup& setup() const { return setup_; }  // the resolved scene
    const ChannelHistograms& histograms() const { return histograms_; }
    Backend& backend() { return *backend_; }

    // Makes `scene` current: channels whose pipeline differs are pre-processed again from
    // their raw voxels, then the scene is resolved. All or nothing.
    void setScene(Scene scene);

    // Resolves a scene against the current volume without making it current (cheap: uses
    // the cached histograms; the scene's pipelines are assumed to be the current ones).
    RenderSetup resolve(const Scene& scene) const;

    RenderResult render(const RenderSetup& setup) { return backend_->render(setup); }
    RenderResult render() { return render(setup_); }

    // The overview view of a frame (host/views/overview.h): the volume from outside with its
    // box and the frame's viewing pyramid. Costs a second render.
    Image overview(const RenderSetup& setup);

    // Each channel's histogram with its transfer function (host/views/histogram_plot.h).
    std::vector<Image> histogramPlots(const HistogramPlotOptions& options = {});

private:
    void preprocessChannel(int channel, const Pipeline& pipeline, std::vector<std::uint16_t>& voxels) const;
    // The levels the input stores, for the channels `scene` does not pre-process (null: none).
    std::shared_ptr<const StoredPyramid> storedLevels(const Scene& scene) const;

    LoadedStacks loaded_;
    Scene scene_;
    RenderSetup setup_;
    ChannelHistograms histograms_;
    SessionOptions options_;
    std::vector<std::optional<std::vector<std::uint16_t>>> raw_;  // per channel, when kept
    std::unique_ptr<Backend> backend_;
};

// All views of a frame side by side, labelled: the channels, the combined image, and the
// overview when there is one.
Image mosaicOf(const RenderResult& result, const RenderSetup& setup, const Image* overview = nullptr);

}  // namespace tinviz
