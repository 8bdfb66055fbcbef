#pragma once
// The OpenCL renderer: uploads the bricked, channel-interleaved volume, the homogeneous-cell
// flags, the distance field and the lookup tables, and launches one of the two ray casting
// kernels: kernels/raycast.cl (one ray per work-item) or kernels/raycast_packet.cl (a packet of
// rays per work-item, which vectorises on CPUs). It produces what the reference caster
// produces, faster.
#include <array>
#include <memory>
#include <string>

#include "host/io/image_io.h"
#include "host/opencl/devices.h"
#include "host/scene/scene.h"
#include "host/io/volume.h"

namespace tinviz {

// Which ray casting kernel. Auto: the packet kernel on CPU devices, one ray per work-item on
// every other device (GPUs run work-items in SIMD themselves) — chosen by measurement,
// docs/performance.md.
struct StoredPyramid;

enum class RayKernel { Auto, PerRay, Packet };

const char* rayKernelName(RayKernel kernel);  // "auto", "ray", "packet"
RayKernel parseRayKernel(const std::string& name);  // an Error naming the choices otherwise

struct OpenClOptions {
    std::string device;        // --device: "", N, cpu, gpu or a name substring
    int brick_edge = 8;        // E9's C
    bool interleave_channels = true;  // one bricked address serves all channels (else planes)
    unsigned accelerations = TZ_SKIP_EMPTY_SPACE | TZ_HOMOGENEOUS_CELLS | TZ_EARLY_TERMINATION;
    RayKernel kernel = RayKernel::Auto;
    std::array<int, 2> local_size{8, 8};  // pixels per work-group of the per-ray kernel
    // Pixels per work-group of the packet kernel (32 packets of 4 × 2, or 16 of 4 × 4): 0.93–0.98×
    // the frame of 8 × 8 on four stacks with 8 lanes; 32 × 16 to 64 × 16 no better with 16
    // (docs/performance.md).
    std::array<int, 2> packet_local_size{16, 16};
    // Rays per packet (TZ_LANES): 8 or 16; 0: the device's (packetLanes: 16 where it prefers
    // 16-wide floats, AVX-512; else 8). TINVIZ_PACKET_LANES overrides it (a developers' switch).
    int packet_lanes = 0;
    std::uint64_t max_buffer_bytes = 0;  // 0: the device's own limit; smaller caps test the guard
    // Device memory the volume's levels, masks and distance field may take (0: the device's
    // global memory). Where the volume does not fit, the finest pyramid level that does is
    // rendered instead (docs/large-stacks.md, "Larger than the device").
    std::uint64_t device_budget_bytes = 0;
    // Where the volume does not fit, frames with one level (lod off) and no iso channel read
    // level 0 brick by brick from a cache on the device, the level that fits standing in for
    // bricks not resident (docs/large-stacks.md). A frame takes up to this many passes, each
    // loading what the one before missed (1: one pass; the next frame is finer).
    bool brick_cache = true;
    int brick_cache_passes = 4;
    // On a CPU device the cache's slots are filled in place (mapped); off: through a staging
    // area and writes, as on a GPU (for tests: the GPU's path, run here).
    bool brick_cache_fill_in_place = true;
    // Level-of-detail frames whose samples all lie on one coarser level are cast from it by the
    // packet kernel's single-level variant (FrameTimes::first_level); off: by the multi-level
    // one, the same frame bit for bit (for tests and kernel comparisons).
    bool single_level_frames = true;
    // The packet kernel's single-level variant skips the cells' distance and mask bytes in
    // blocks of 8³ cells whose distances are all 0 (a summary byte per block; the frame is the
    // same); off (or TINVIZ_BLOCK_SUMMARIES=0, a developers' switch): every cell's bytes read.
    bool block_summaries = true;
    // Levels whose voxels, masks and distances take fewer bytes than this get no summaries
    // (their blocks read cell by cell). 0: the device's global memory cache.
    std::uint64_t block_summary_min_bytes = 0;
    // Unused samples before level 0 in the voxel buffer: tests set 2^31 and more to address a
    // small volume's samples where a large one's lie, without holding one (the pages are never
    // touched on a CPU device). 0 otherwise.
    std::uint64_t leading_voxel_samples = 0;
    // The levels the input stores (OME-Zarr), which the level-of-detail pyramid takes where they
    // fit instead of building them (host/accel/pyramid.h); null: every level is built.
    std::shared_ptr<const StoredPyramid> stored_levels;
};

struct BrickCacheStats;

struct FrameTimes {
    double kernel_ms = 0;       // the ray casting kernel itself (profiling events)
    double frame_ms = 0;        // parameters up, kernel, images back
    double classify_ms = 0;     // occupancy + distance field + tables, when they were rebuilt
    // The frame itself, after any set-up of levels and classification before it: what the
    // frame's size and scene cost once the volume is ready (the viewer sizes previews by it).
    double cast_ms = 0;
    bool classification_deferred = false;  // cast without skipping (RenderSetup::defer_classification)
    // The pyramid levels the frame's rays could reach (lodLevelsReached; 1 with level of detail
    // off): where 1, the packet kernel's single-level variant cast it.
    int levels_reached = 1;
    // The finest level a sample of the frame can lie on (lodFirstLevel): where it is
    // levels_reached − 1, the packet kernel's single-level variant cast the frame from it.
    int first_level = 0;
    // The levels this frame classified (bit l: level l), at set-up or after a change of
    // classification; levels below first_level are left for the frames that read them.
    std::uint32_t levels_classified = 0;
    // The levels whose distance fields this frame computed (frames through the brick cache
    // leave the stand-in's out; the next frame that jumps by it computes it).
    std::uint32_t distance_fields_computed = 0;
    // The packet kernel's block summaries in use (OpenClOptions::block_summaries): blocks of
    // all levels, and those whose distances are all 0 (the kernel reads no cell bytes there).
    std::size_t summary_blocks = 0, uniform_blocks = 0;
};

class OpenClRenderer {
public:
    OpenClRenderer(const Volume& volume, const OpenClOptions& options);
    ~OpenClRenderer();
    OpenClRenderer(const OpenClRenderer&) = delete;
    OpenClRenderer& operator=(const OpenClRenderer&) = delete;

    // Renders one frame. The distance field and tables are rebuilt only when the setup's
    // classification (windows, tables) differs from the previous frame's.
    RenderResult render(const RenderSetup& setup);

    void setAccelerations(unsigned accelerations);
    const DeviceInfo& device() const;
    RayKernel kernel() const;          // the kernel in use (never Auto)
    int raysPerWorkItem() const;       // the packet kernel's lanes (8 or 16); 1 for the per-ray kernel
    double programBuildMs() const;     // the programs built so far: compile or cache load
                                       // (the level-of-detail variant on its first frame)
    bool programFromCache() const;     // all of them loaded from the cache
    // The pyramid level the kernels read as their finest: 0, or more where the volume exceeds
    // the device budget (OpenClOptions::device_budget_bytes).
    int finestLevel() const;
    // The brick cache's state after the last frame, or nullptr when the frame did not use one.
    const BrickCacheStats* brickCache() const;
    // Empties the brick cache, so that the next frame is what a new renderer's first frame
    // would be (where the cache cannot hold all a frame wants, frames depend on the ones before).
    void forgetCachedBricks();
    const FrameTimes& lastFrame() const;

    // One copy of the voxels (docs/large-stacks.md). On a CPU device, where the bricked level 0
    // lives in host memory, the renderer may give the loaded voxels of `volume` (its own volume,
    // which its owner passes mutable here) back to the system as it bricks them, leaving the
    // volume's voxel vectors empty; it reads its bricks wherever it read them since. Elsewhere,
    // or where level 0 is not uploaded whole, nothing is released.
    void allowReleasingVoxels(Volume& volume);
    // OpenClOptions::stored_levels from now on: coarser levels uploaded before are built again
    // at the next frame that reads them.
    void useStoredLevels(std::shared_ptr<const StoredPyramid> levels);
    bool voxelsReleased() const;
    // Fills the volume's voxel vectors again from the bricks (a rebuild of the levels does this
    // itself before it frees them). Nothing to do where they were not released.
    void restoreVoxels();

private:
    struct State;
    std::unique_ptr<State> state_;
};

}  // namespace tinviz
