#include "host/opencl/brick_cache.h"

#include <algorithm>
#include <numeric>

#include <spdlog/spdlog.h>

#include "host/error.h"
#include "host/parallel_tasks.h"
#include "host/phase_timer.h"

namespace tinviz {

namespace {

std::size_t sampleBytes(const Volume& volume) { return volume.sample_type == SampleType::UInt8 ? 1 : 2; }

// The packet kernel reads a vertex's channels as whole 32-bit words (tz_voxel_words), past the
// last slot's last vertex by up to 15 bytes (5 channels of 16 bits: 10 bytes read as 16).
constexpr std::uint64_t kOverReadBytes = 16;

std::size_t slotSamples(const Volume& volume) {
    const std::size_t a = BrickCache::kBrickEdge + 1;
    return a * a * a * volume.channels.size();
}

}  // namespace

std::uint64_t BrickCache::slotBytes(const Volume& volume) { return slotSamples(volume) * sampleBytes(volume); }

std::size_t BrickCache::slotsFitting(const Volume& volume, std::uint64_t bytes, std::uint64_t buffer_limit) {
    const std::uint64_t bricks = CellBricks::of(volume.size, kBrickEdge).count();
    const std::uint64_t fixed = bricks * kBytesPerBrick + sizeof(TzBrickCacheParams) + kOverReadBytes;
    const std::uint64_t n = bytes > fixed ? (bytes - fixed) / slotBytes(volume) : 0;
    return std::size_t(std::min<std::uint64_t>({n, bricks, (buffer_limit > kOverReadBytes ? buffer_limit - kOverReadBytes : 0) / slotBytes(volume), 0xffffffffull / slotSamples(volume)}));
}

BrickCache::BrickCache(const Volume& volume, const BrickRanges& ranges, std::size_t slots, const cl::Context& context,
                       cl::CommandQueue& queue, bool slots_in_host_memory)
    : volume_(volume), queue_(queue), ranges_(ranges), slots_(slots), sample_bytes_(sampleBytes(volume)),
      slots_in_host_memory_(slots_in_host_memory) {
    if (ranges_.bricks.edge != kBrickEdge || ranges_.channels != int(volume.channels.size()))
        throw Error("internal: the brick cache's ranges were computed for other bricks");
    const std::size_t bricks = ranges_.bricks.count();
    if (slots_ < 1 || bricks < 1) throw Error("internal: a brick cache needs a slot and a brick");
    // The kernel addresses the slots' samples with 32-bit offsets.
    if (std::uint64_t(slots_) * slotSamples(volume) > 0xffffffffull)
        throw Error("internal: the brick cache's slots exceed 32-bit sample offsets");
    for (int a = 0; a < 3; ++a) {
        params_.bricks[a] = ranges_.bricks.bricks[a];
        params_.cells[a] = volume.size[a] - 1;
        params_.spacing_um[a] = float(volume.spacing_um[a]);
    }
    params_.slot_samples = int(slotSamples(volume));
    page_table_.assign(bricks, TZ_NOT_RESIDENT);
    slot_brick_.assign(slots_, 0);
    slot_used_.assign(slots_, 0);
    wanted_.assign(bricks, 0);
    stats_.bricks = bricks;
    stats_.slots = slots_;
    voxels_ = cl::Buffer(context, CL_MEM_READ_ONLY, slots_ * slotBytes(volume) + kOverReadBytes);
    page_table_buffer_ = cl::Buffer(context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, bricks * sizeof(std::uint32_t),
                                    page_table_.data());
    masks_ = cl::Buffer(context, CL_MEM_READ_ONLY, bricks);
    wanted_buffer_ = cl::Buffer(context, CL_MEM_READ_WRITE, bricks);
    params_buffer_ = cl::Buffer(context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, sizeof(params_), &params_);
}

std::uint64_t BrickCache::deviceBytes() const {
    return std::uint64_t(slots_) * slotBytes(volume_) + kOverReadBytes + stats_.bricks * kBytesPerBrick + sizeof(params_);
}

void BrickCache::clear() {
    std::fill(page_table_.begin(), page_table_.end(), TZ_NOT_RESIDENT);
    std::fill(slot_used_.begin(), slot_used_.end(), 0);
    stats_.resident = 0;
    queue_.enqueueWriteBuffer(page_table_buffer_, CL_TRUE, 0, page_table_.size() * sizeof(std::uint32_t),
                              page_table_.data());
}

void BrickCache::classify(const RenderSetup& setup) {
    masks_host_ = occupiedBricks(volume_, ranges_, setup);
    queue_.enqueueWriteBuffer(masks_, CL_TRUE, 0, masks_host_.size(), masks_host_.data());
}

void BrickCache::prepareFrame(cl::Kernel& kernel, int arg) {
    queue_.enqueueFillBuffer(wanted_buffer_, cl_uchar(0), 0, wanted_.size());
    kernel.setArg(arg++, voxels_);
    kernel.setArg(arg++, page_table_buffer_);
    kernel.setArg(arg++, masks_);
    kernel.setArg(arg++, wanted_buffer_);
    kernel.setArg(arg++, params_buffer_);
}

void BrickCache::fillRowOfSlots(const std::uint32_t* bricks, std::uint8_t* const* out, std::size_t count) const {
    const int e = kBrickEdge, a = kBrickEdge + 1;
    const auto& b = ranges_.bricks.bricks;
    const int by = int(bricks[0] / std::uint32_t(b[0]) % std::uint32_t(b[1]));
    const int bz = int(bricks[0] / (std::uint32_t(b[0]) * std::uint32_t(b[1])));
    const std::size_t channels = volume_.channels.size();
    // Vertices past the volume's far faces are never read (the cells stop there): zero.
    const int ny = std::min(a, volume_.size[1] - by * e), nz = std::min(a, volume_.size[2] - bz * e);
    const auto fill = [&](auto sample) {
        using Sample = decltype(sample);
        for (std::size_t i = 0; i < count; ++i) {
            const int bx = int(bricks[i] % std::uint32_t(b[0]));
            if (std::min(a, volume_.size[0] - bx * e) < a || ny < a || nz < a)
                std::fill_n(reinterpret_cast<Sample*>(out[i]), slotSamples(volume_), Sample(0));
        }
        for (int z = 0; z < nz; ++z)
            for (int y = 0; y < ny; ++y)
                for (std::size_t l = 0; l < channels; ++l) {
                    const std::uint16_t* row = volume_.channels[l].voxels.data() + volume_.index(0, by * e + y, bz * e + z);
                    const std::size_t at = (std::size_t(z * a + y) * std::size_t(a)) * channels + l;
                    for (std::size_t i = 0; i < count; ++i) {
                        const int bx = int(bricks[i] % std::uint32_t(b[0]));
                        const int nx = std::min(a, volume_.size[0] - bx * e);
                        const std::uint16_t* from = row + bx * e;
                        Sample* to = reinterpret_cast<Sample*>(out[i]) + at;
                        for (int x = 0; x < nx; ++x) to[std::size_t(x) * channels] = Sample(from[x]);
                    }
                }
    };
    if (sample_bytes_ == 1) fill(std::uint8_t(0));
    else fill(std::uint16_t(0));
}

std::size_t BrickCache::update(const std::array<float, 3>& eye_um) {
    queue_.enqueueReadBuffer(wanted_buffer_, CL_TRUE, 0, wanted_.size(), wanted_.data());
    ++pass_;
    std::vector<std::uint32_t> missing;
    stats_.wanted = 0;
    for (std::size_t brick = 0; brick < wanted_.size(); ++brick) {
        if (!wanted_[brick]) continue;
        ++stats_.wanted;
        if (page_table_[brick] != TZ_NOT_RESIDENT) slot_used_[page_table_[brick]] = pass_;
        else missing.push_back(std::uint32_t(brick));
    }
    stats_.missed = missing.size();
    stats_.loaded = loadNearest(missing, eye_um);
    return stats_.loaded;
}

std::size_t BrickCache::prefill(const std::array<float, 3>& eye_um) {
    if (stats_.resident > 0) return 0;
    std::vector<std::uint32_t> showing;
    for (std::size_t brick = 0; brick < masks_host_.size(); ++brick)
        if (masks_host_[brick]) showing.push_back(std::uint32_t(brick));
    return loadNearest(showing, eye_um);
}

std::size_t BrickCache::loadNearest(const std::vector<std::uint32_t>& missing, const std::array<float, 3>& eye_um) {
    if (missing.empty()) return 0;
    // Nearest the eye first: inside the specimen, what is close covers the most pixels.
    const auto& b = ranges_.bricks.bricks;
    const auto distance2 = [&](std::uint32_t brick) {
        const std::size_t i[3] = {brick % std::size_t(b[0]), brick / std::size_t(b[0]) % std::size_t(b[1]),
                                  brick / (std::size_t(b[0]) * std::size_t(b[1]))};
        double d2 = 0;
        for (int ax = 0; ax < 3; ++ax) {
            const double centre = (double(i[ax]) + 0.5) * kBrickEdge * volume_.spacing_um[std::size_t(ax)];
            d2 += (centre - eye_um[std::size_t(ax)]) * (centre - eye_um[std::size_t(ax)]);
        }
        return d2;
    };
    std::vector<std::pair<double, std::uint32_t>> order;
    order.reserve(missing.size());
    for (std::uint32_t brick : missing) order.emplace_back(distance2(brick), brick);
    std::sort(order.begin(), order.end());

    // Free slots, then those whose bricks this pass did not want, least recently wanted first.
    std::vector<std::uint32_t> candidates;
    for (std::size_t slot = stats_.resident; slot < slots_; ++slot) candidates.push_back(std::uint32_t(slot));
    std::vector<std::uint32_t> evictable;
    for (std::size_t slot = 0; slot < stats_.resident; ++slot)
        if (slot_used_[slot] < pass_) evictable.push_back(std::uint32_t(slot));
    std::stable_sort(evictable.begin(), evictable.end(),
                     [&](std::uint32_t x, std::uint32_t y) { return slot_used_[x] < slot_used_[y]; });
    candidates.insert(candidates.end(), evictable.begin(), evictable.end());

    const std::size_t loads = std::min(order.size(), candidates.size());
    if (loads == 0) return 0;
    const PhaseTimer timer;
    // The bricks chosen, in the volume's order: neighbouring bricks share the volume's cache
    // lines and pages as they are filled (nearest first took 1.5x longer on a 4 GiB stack).
    std::vector<std::uint32_t> chosen(loads);
    for (std::size_t n = 0; n < loads; ++n) chosen[n] = order[n].second;
    std::sort(chosen.begin(), chosen.end());
    std::vector<std::uint32_t> load_slot(loads);
    for (std::size_t n = 0; n < loads; ++n) {
        const std::uint32_t slot = candidates[n], brick = chosen[n];
        if (slot < stats_.resident) page_table_[slot_brick_[slot]] = TZ_NOT_RESIDENT;
        else ++stats_.resident;
        slot_brick_[slot] = brick;
        slot_used_[slot] = pass_;
        page_table_[brick] = slot;
        load_slot[n] = slot;
    }
    // A batch at a time, run by run of consecutive slots. Where the slots are host memory (a
    // CPU device), each run is mapped and its slots are filled in place, in parallel: writing
    // them from a staging area was a second copy, and PoCL's one thread first touching the
    // slots' fresh pages (about 1 ms per MB here) took most of the time (big1024 at 830 MiB:
    // 27575 bricks in 1.34 s). Elsewhere (a GPU) they are filled into a staging area, so that it
    // stays small beside the cache, and written.
    const std::size_t slot_bytes = slotBytes(volume_);
    const std::uint32_t bricks_per_row = std::uint32_t(b[0]);
    constexpr std::size_t kBatch = 1024;
    std::vector<std::uint8_t> staging(slots_in_host_memory_ ? 0 : std::min(loads, kBatch) * slot_bytes);
    std::vector<std::uint8_t*> to(std::min(loads, kBatch));
    std::vector<void*> mapped;
    for (std::size_t first = 0; first < loads; first += kBatch) {
        const std::size_t count = std::min(kBatch, loads - first);
        const auto forEachRun = [&](auto&& f) {
            for (std::size_t n = 0; n < count;) {
                std::size_t run = 1;
                while (n + run < count && load_slot[first + n + run] == load_slot[first + n] + run) ++run;
                f(n, run, std::size_t(load_slot[first + n]) * slot_bytes);
                n += run;
            }
        };
        if (slots_in_host_memory_) {
            mapped.clear();
            forEachRun([&](std::size_t n, std::size_t run, std::size_t offset) {
                auto* p = static_cast<std::uint8_t*>(queue_.enqueueMapBuffer(
                    voxels_, CL_TRUE, CL_MAP_WRITE_INVALIDATE_REGION, offset, run * slot_bytes));
                mapped.push_back(p);
                for (std::size_t i = 0; i < run; ++i) to[n + i] = p + i * slot_bytes;
            });
        } else {
            for (std::size_t n = 0; n < count; ++n) to[n] = staging.data() + n * slot_bytes;
        }
        // By rows of bricks (the chosen are in the volume's order): each row of voxels is read
        // once, along its length, for all the row's bricks, instead of 17 voxels at a time for
        // one brick after another (867 rows per slot, each on another page: 21 s of CPU for the
        // 4 GiB stack's 180224 slots).
        std::vector<std::size_t> rows{0};
        for (std::size_t n = 1; n < count; ++n)
            if (chosen[first + n] / bricks_per_row != chosen[first + n - 1] / bricks_per_row) rows.push_back(n);
        rows.push_back(count);
        parallelTasks(rows.size() - 1, [&](std::size_t r, std::size_t) {
            fillRowOfSlots(chosen.data() + first + rows[r], to.data() + rows[r], rows[r + 1] - rows[r]);
        });
        if (slots_in_host_memory_) {
            for (void* p : mapped) queue_.enqueueUnmapMemObject(voxels_, p);
        } else {
            forEachRun([&](std::size_t n, std::size_t run, std::size_t offset) {
                queue_.enqueueWriteBuffer(voxels_, CL_FALSE, offset, run * slot_bytes, staging.data() + n * slot_bytes);
            });
        }
        queue_.finish();  // before the staging area is refilled, or the next runs mapped
    }
    queue_.enqueueWriteBuffer(page_table_buffer_, CL_TRUE, 0, page_table_.size() * sizeof(std::uint32_t),
                              page_table_.data());
    spdlog::debug("brick cache: {} bricks ({:.1f} MiB) loaded in {:.0f} ms (cpu {:.0f} ms)", loads,
                  double(loads * slot_bytes) / (1 << 20), timer.wallMs(), timer.cpuMs());
    return loads;
}

}  // namespace tinviz
