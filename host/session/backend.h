#pragma once
// The render backends behind one interface: the OpenCL kernels (the default) or the scalar
// reference. A backend renders frames and runs the pre-processing steps; it is made once per
// session and kept warm, so that programs, buffers and bricks are built once, not per frame.
#include <future>
#include <memory>
#include <string>

#include "host/accel/pyramid.h"
#include "host/io/image_io.h"
#include "host/io/volume.h"
#include "host/preprocess/preprocess.h"
#include "host/scene/scene.h"

namespace tinviz {

enum class BackendKind { OpenCl, Reference };

// "opencl" / "reference"; anything else is an Error naming the choices.
BackendKind parseBackendKind(const std::string& name);
const char* backendKindName(BackendKind kind);

struct BackendChoice {
    BackendKind kind = BackendKind::OpenCl;
    std::string device;  // OpenCL only: "", N, cpu, gpu or a name substring (tinviz devices)
    std::string ray_kernel = "auto";  // OpenCL only: auto, ray or packet (OpenClOptions::kernel)
    // OpenCL only: device memory the volume may take, in MiB (0: all of the device's); a volume
    // over it renders from a coarser pyramid level (OpenClOptions::device_budget_bytes).
    double device_budget_mib = 0;
    // OpenCL only: over the budget, read level 0 through a brick cache (OpenClOptions::brick_cache).
    bool brick_cache = true;
};

class Backend {
public:
    virtual ~Backend() = default;
    // Renders one frame of the backend's volume.
    virtual RenderResult render(const RenderSetup& setup) = 0;
    // Applies `pipeline` to channel `channel` of `volume` in place (the two backends give
    // identical voxels). `volume` need not be the backend's own: the session pre-processes
    // a copy of one channel and swaps it in only when the whole change succeeds.
    virtual void preprocess(Volume& volume, int channel, const Pipeline& pipeline) = 0;
    // The voxels of the backend's volume changed, or are about to: whatever was uploaded or
    // derived from them is freed now and rebuilt before the next frame.
    virtual void volumeChanged() = 0;
    // The levels the volume's input stores, for the level-of-detail pyramid to take where they
    // fit (null: none, or none that still show the voxels). A pyramid built before is rebuilt.
    virtual void useStoredLevels(std::shared_ptr<const StoredPyramid> levels) = 0;
    virtual double lastFrameMs() const = 0;
    // The last frame less the set-up before it (levels built, classification): what a frame of
    // its size costs once the volume is ready.
    virtual double lastCastMs() const = 0;
    virtual std::string describe() const = 0;  // backend, device, how the program was obtained
    // The next frame must not depend on the frames before it (an animation's frames, so that a
    // resumed run renders the same pixels): caches that shape the image are emptied.
    virtual void forgetHistory() {}
    // One copy of the voxels (SessionOptions::release_voxels): the backend may empty the voxel
    // vectors of `volume` (the one it was made for, passed mutable by its owner) once it holds
    // them in a form of its own; restoreVoxels() fills them again. Whoever reads or changes the
    // voxels restores them first.
    virtual void allowReleasingVoxels(Volume& volume) { (void)volume; }
    virtual bool voxelsReleased() const { return false; }
    virtual void restoreVoxels() {}
};

// A backend for `volume`, which must outlive it.
std::unique_ptr<Backend> makeBackend(const Volume& volume, const BackendChoice& choice);

// Starts the backend's one-off set-up on another thread so that a one-frame process can read
// its stacks meanwhile: for OpenCL, the ICD loader finding the drivers (PoCL loads LLVM and
// probes the CPU, ~0.1 s); for the reference, nothing. Wait for it before makeBackend, so that
// no other OpenCL call runs alongside; a failure is left for makeBackend to report.
std::future<void> startBackendSetUp(const BackendChoice& choice);

}  // namespace tinviz
