#include "host/session/backend.h"

#include <chrono>
#include <optional>

#include <fmt/format.h>

#include "host/error.h"
#include "host/opencl/brick_cache.h"
#include "host/opencl/devices.h"
#include "host/opencl/opencl_renderer.h"
#include "reference/reference_caster.h"

namespace tinviz {

BackendKind parseBackendKind(const std::string& name) {
    if (name == "opencl") return BackendKind::OpenCl;
    if (name == "reference") return BackendKind::Reference;
    throw Error(fmt::format("backend \"{}\": expected opencl or reference", name));
}

const char* backendKindName(BackendKind kind) { return kind == BackendKind::OpenCl ? "opencl" : "reference"; }

namespace {

class ReferenceBackend final : public Backend {
public:
    explicit ReferenceBackend(const Volume& volume) : volume_(volume) {}

    RenderResult render(const RenderSetup& setup) override {
        const auto start = std::chrono::steady_clock::now();
        // Level of detail: the pyramid is kept while the voxels and the channels' reductions stay.
        const LodPyramid* pyramid = nullptr;
        if (setup.params.lod_levels > 1) {
            const auto reductions = lodReductions(setup);
            if (!pyramid_ || pyramid_->levels() < setup.params.lod_levels || pyramid_->reductions() != reductions)
                pyramid_.emplace(volume_, setup.params.lod_levels, reductions, stored_levels_.get());
            pyramid = &*pyramid_;
        }
        const auto cast_start = std::chrono::steady_clock::now();
        RenderResult result = renderReference(volume_, setup, pyramid);
        const auto end = std::chrono::steady_clock::now();
        last_ms_ = std::chrono::duration<double, std::milli>(end - start).count();
        cast_ms_ = std::chrono::duration<double, std::milli>(end - cast_start).count();
        return result;
    }
    void preprocess(Volume& volume, int channel, const Pipeline& pipeline) override {
        preprocessReference(volume, channel, pipeline);
    }
    void volumeChanged() override { pyramid_.reset(); }  // the reference reads the voxels directly
    void useStoredLevels(std::shared_ptr<const StoredPyramid> levels) override {
        stored_levels_ = std::move(levels);
        pyramid_.reset();
    }
    double lastFrameMs() const override { return last_ms_; }
    double lastCastMs() const override { return cast_ms_; }
    std::string describe() const override { return "the reference backend"; }

private:
    const Volume& volume_;
    std::shared_ptr<const StoredPyramid> stored_levels_;
    std::optional<LodPyramid> pyramid_;
    double last_ms_ = 0, cast_ms_ = 0;
};

class OpenClBackend final : public Backend {
public:
    // The renderer is made at the first frame: a backend that only pre-processes (or whose
    // volume is about to change) never bricks and uploads the volume for nothing.
    OpenClBackend(const Volume& volume, const BackendChoice& choice)
        : volume_(volume),
          device_(choice.device),
          kernel_(parseRayKernel(choice.ray_kernel)),
          budget_bytes_(std::uint64_t(choice.device_budget_mib * 1024 * 1024)),
          brick_cache_(choice.brick_cache) {}

    RenderResult render(const RenderSetup& setup) override {
        // Bricks, flags and the upload follow the voxels: rebuilt once after they change.
        if (!renderer_) {
            renderer_ = std::make_unique<OpenClRenderer>(volume_, options());
            if (releasable_) renderer_->allowReleasingVoxels(*releasable_);
        }
        RenderResult result = renderer_->render(setup);
        last_ms_ = renderer_->lastFrame().frame_ms;
        cast_ms_ = renderer_->lastFrame().cast_ms;
        return result;
    }
    void preprocess(Volume& volume, int channel, const Pipeline& pipeline) override {
        if (!preprocessor_) preprocessor_ = std::make_unique<OpenClPreprocessor>(device_);
        preprocessor_->apply(volume, channel, pipeline);
    }
    void volumeChanged() override {
        // The voxels are changed by whoever restored them first: a renderer still holding the
        // only copy would take it with it.
        if (voxelsReleased()) throw Error("internal: the volume changed while its voxels were released");
        renderer_.reset();
    }
    void useStoredLevels(std::shared_ptr<const StoredPyramid> levels) override {
        stored_levels_ = std::move(levels);
        if (renderer_) renderer_->useStoredLevels(stored_levels_);
    }
    void forgetHistory() override {
        if (renderer_) renderer_->forgetCachedBricks();
    }
    void allowReleasingVoxels(Volume& volume) override {
        if (&volume != &volume_) throw Error("internal: allowReleasingVoxels was given another volume than the backend's");
        releasable_ = &volume;
        if (renderer_) renderer_->allowReleasingVoxels(volume);
    }
    bool voxelsReleased() const override { return renderer_ && renderer_->voxelsReleased(); }
    void restoreVoxels() override {
        if (renderer_) renderer_->restoreVoxels();
    }
    double lastFrameMs() const override { return last_ms_; }
    double lastCastMs() const override { return cast_ms_; }
    std::string describe() const override {
        if (!renderer_) return "OpenCL";
        const int finest = renderer_->finestLevel();
        std::string scale;
        if (const BrickCacheStats* cache = renderer_->brickCache())
            scale = fmt::format(", full resolution from a brick cache ({} of {} bricks wanted were resident; pyramid "
                                "level {} for the rest; too large for the device)",
                                cache->wanted - cache->missed, cache->wanted, finest);
        else if (finest > 0)
            scale = fmt::format(", from pyramid level {} (too large for the device)", finest);
        const int lanes = renderer_->raysPerWorkItem();
        return fmt::format("OpenCL on {}, {} kernel{} (program {} in {:.0f} ms){}", renderer_->device().name,
                           rayKernelName(renderer_->kernel()),
                           lanes > 1 ? fmt::format(" of {} rays a work-item", lanes) : std::string(),
                           renderer_->programFromCache() ? "loaded from cache" : "compiled",
                           renderer_->programBuildMs(), scale);
    }

private:
    OpenClOptions options() const {
        OpenClOptions o;
        o.device = device_;
        o.kernel = kernel_;
        o.device_budget_bytes = budget_bytes_;
        o.brick_cache = brick_cache_;
        o.stored_levels = stored_levels_;
        return o;
    }

    const Volume& volume_;
    Volume* releasable_ = nullptr;  // volume_, where its voxels may be released
    std::string device_;
    RayKernel kernel_;
    std::uint64_t budget_bytes_;
    bool brick_cache_;
    std::shared_ptr<const StoredPyramid> stored_levels_;
    std::unique_ptr<OpenClRenderer> renderer_;
    std::unique_ptr<OpenClPreprocessor> preprocessor_;
    double last_ms_ = 0, cast_ms_ = 0;
};

}  // namespace

std::unique_ptr<Backend> makeBackend(const Volume& volume, const BackendChoice& choice) {
    if (choice.kind == BackendKind::Reference) return std::make_unique<ReferenceBackend>(volume);
    return std::make_unique<OpenClBackend>(volume, choice);
}

std::future<void> startBackendSetUp(const BackendChoice& choice) {
    if (choice.kind != BackendKind::OpenCl) {
        std::promise<void> nothing;
        nothing.set_value();
        return nothing.get_future();
    }
    return std::async(std::launch::async, [] {
        try {
            (void)listDevices();
        } catch (...) {
            // No platform, no device: makeBackend says so, with what to install.
        }
    });
}

}  // namespace tinviz
