#pragma once
// The brick cache (docs/large-stacks.md, "Larger than the device"): where a volume does not fit
// the device, its full-resolution level is kept in host memory and a fixed number of its
// bricks live on the device, in slots; raycast.cl (built with TZ_BRICK_CACHE) reads a brick
// from its slot where it is resident and the coarser level that fits where it is not, and marks
// every brick a ray wanted. Between frames the host fills free or least recently used slots
// with the wanted bricks that missed, nearest the eye first, so the next frame is finer.
#include <array>
#include <cstdint>
#include <vector>

#include <CL/opencl.hpp>

#include "host/accel/acceleration.h"
#include "host/io/volume.h"
#include "host/scene/scene.h"

namespace tinviz {

struct BrickCacheStats {
    std::size_t bricks = 0;    // level 0's bricks
    std::size_t slots = 0;     // bricks the device holds
    std::size_t resident = 0;  // slots in use
    std::size_t wanted = 0;    // bricks the last pass touched
    std::size_t missed = 0;    // of those, not resident during the pass
    std::size_t loaded = 0;    // bricks loaded after the last pass
    int passes = 0;            // passes of the last frame
};

class BrickCache {
public:
    static constexpr int kBrickEdge = TZ_CACHE_BRICK_EDGE;  // cells per brick edge; a slot holds 17^3 vertices

    // Device bytes a slot takes, and per brick for the page table, masks and marks.
    static std::uint64_t slotBytes(const Volume& volume);
    static constexpr std::uint64_t kBytesPerBrick = 4 + 1 + 1;
    // The slots `bytes` of device memory hold beside the page table, masks and marks: at most
    // one per brick, within one buffer of `buffer_limit` and the kernel's 32-bit slot offsets.
    static std::size_t slotsFitting(const Volume& volume, std::uint64_t bytes, std::uint64_t buffer_limit);

    // `ranges`: brickRanges(volume, kBrickEdge), which must outlive the cache. `slots_in_host_memory`:
    // the device reads host memory (a CPU), so slots are filled in place, mapped, not written
    // from a staging area.
    BrickCache(const Volume& volume, const BrickRanges& ranges, std::size_t slots, const cl::Context& context,
               cl::CommandQueue& queue, bool slots_in_host_memory);

    // The channels each brick may show under the setup's classification (when it changed).
    void classify(const RenderSetup& setup);
    // The kernel's five cache arguments, from `arg` on; clears the marks of wanted bricks.
    void prepareFrame(cl::Kernel& kernel, int arg);
    // After a pass: reads what it wanted, and loads the missing bricks nearest `eye_um` into free
    // slots, then into the least recently used slots of bricks it did not want. Returns the
    // number of bricks loaded (0: the next pass would be the same).
    std::size_t update(const std::array<float, 3>& eye_um);
    // Before a frame, with nothing resident: the bricks that show, nearest `eye_um` first, as
    // many as the slots hold (where they hold all, the frame needs one pass).
    std::size_t prefill(const std::array<float, 3>& eye_um);

    // No brick resident any more (the slots' contents are left, unreferenced).
    void clear();

    const BrickCacheStats& stats() const { return stats_; }
    BrickCacheStats& stats() { return stats_; }
    std::uint64_t deviceBytes() const;

private:
    // Fills the slots at `out` with `count` bricks of one row of bricks (the same y and z), in
    // increasing x.
    void fillRowOfSlots(const std::uint32_t* bricks, std::uint8_t* const* out, std::size_t count) const;
    // Loads `missing` into free slots, then into those of bricks the current pass did not want
    // (least recently wanted first), nearest `eye_um` first. Returns the number loaded.
    std::size_t loadNearest(const std::vector<std::uint32_t>& missing, const std::array<float, 3>& eye_um);

    const Volume& volume_;
    cl::CommandQueue& queue_;
    const BrickRanges& ranges_;
    TzBrickCacheParams params_{};
    std::size_t slots_ = 0, sample_bytes_ = 1;
    bool slots_in_host_memory_ = false;
    std::vector<std::uint32_t> page_table_;  // brick -> slot, or TZ_NOT_RESIDENT
    std::vector<std::uint32_t> slot_brick_;  // slot -> brick (only the first `resident` are used)
    std::vector<std::uint64_t> slot_used_;   // slot -> the last pass that wanted its brick
    std::uint64_t pass_ = 0;
    std::vector<std::uint8_t> wanted_;
    std::vector<std::uint8_t> masks_host_;  // occupiedBricks under the current classification
    cl::Buffer voxels_, page_table_buffer_, masks_, wanted_buffer_, params_buffer_;
    BrickCacheStats stats_;
};

}  // namespace tinviz
