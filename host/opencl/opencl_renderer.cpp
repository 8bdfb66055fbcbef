#include "host/opencl/opencl_renderer.h"

#include <sys/mman.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <utility>

#include <CL/opencl.hpp>
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "host/accel/acceleration.h"
#include "host/accel/pyramid.h"
#include "host/error.h"
#include "host/opencl/brick_cache.h"
#include "host/opencl/opencl_error.h"
#include "host/opencl/program_cache.h"
#include "host/parallel_tasks.h"
#include "host/phase_timer.h"
#include "host/sampling/adaptive_sampling.h"

namespace tinviz {

namespace {

double msSince(std::chrono::steady_clock::time_point start) {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}

std::string mib(std::uint64_t bytes) { return fmt::format("{:.1f} MiB", double(bytes) / (1 << 20)); }

// What decides emptiness: if none of it changed, the channel masks and the distance field are
// still valid. The occupancy test reads a table only as zero or not (ReachableEntries), so the
// key holds where the tables are zero, not their values: a change of opacity that keeps the
// transparent entries transparent (a transfer function's height, its curve above zero) keeps
// the masks and the field, and the frame pays only for the new tables (big1024 seen from afar:
// 1.2 s to 0.08 s). The step-corrected tables are zero exactly where the unit tables are, so a
// new step alone keeps them too.
struct ClassificationKey {
    std::vector<bool> visible_entries;  // unit_tables[i] != 0, all channels' tables back to back
    std::vector<std::array<float, 2>> windows;
    std::vector<std::array<int, 2>> tables;    // each channel's table: offset and size
    std::vector<std::pair<int, float>> modes;  // mode and iso value per channel (iso: emptiness follows the value)
    bool operator==(const ClassificationKey&) const = default;
};

ClassificationKey classificationKey(const RenderSetup& setup) {
    ClassificationKey key;
    key.visible_entries.reserve(setup.unit_tables.size());
    for (float entry : setup.unit_tables) key.visible_entries.push_back(entry != 0.0f);
    for (int l = 0; l < setup.channel_count(); ++l) {
        const TzChannelParams& ch = setup.params.channels[l];
        key.windows.push_back({ch.window_low, ch.window_high});
        key.tables.push_back({ch.lut_offset, ch.lut_size});
        key.modes.emplace_back(ch.mode, ch.iso_value);
    }
    return key;
}

// Page-aligned, zero-filled host memory straight from the kernel (anonymous mmap): zero pages
// cost nothing until written, and the alignment suits CL_MEM_USE_HOST_PTR.
class ZeroedHostMemory {
public:
    ZeroedHostMemory() = default;
    explicit ZeroedHostMemory(std::size_t bytes) : size_(bytes) {
        data_ = mmap(nullptr, std::max<std::size_t>(bytes, 1), PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
        if (data_ == MAP_FAILED) {
            data_ = nullptr;
            throw Error(fmt::format("cannot allocate {} of host memory for the bricked volume", mib(bytes)));
        }
    }
    ZeroedHostMemory(ZeroedHostMemory&& other) noexcept
        : data_(std::exchange(other.data_, nullptr)), size_(std::exchange(other.size_, 0)) {}
    ZeroedHostMemory& operator=(ZeroedHostMemory&& other) noexcept {
        if (this != &other) {
            release();
            data_ = std::exchange(other.data_, nullptr);
            size_ = std::exchange(other.size_, 0);
        }
        return *this;
    }
    ~ZeroedHostMemory() { release(); }
    void* data() const { return data_; }
    std::size_t size() const { return size_; }

private:
    void release() {
        if (data_) munmap(data_, std::max<std::size_t>(size_, 1));
        data_ = nullptr;
        size_ = 0;
    }
    void* data_ = nullptr;
    std::size_t size_ = 0;
};

// Gives the whole pages within bytes [from, to) of `buffer` back to the system (they read as
// zeros afterwards; the allocation itself stays until its owner frees it).
void discardPages(const void* buffer, std::size_t from, std::size_t to) {
    static const std::uintptr_t page = std::uintptr_t(sysconf(_SC_PAGESIZE));
    const std::uintptr_t base = reinterpret_cast<std::uintptr_t>(buffer);
    const std::uintptr_t begin = (base + from + page - 1) / page * page, end = (base + to) / page * page;
    if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_DONTNEED);
}

}  // namespace

const char* rayKernelName(RayKernel kernel) {
    switch (kernel) {
        case RayKernel::Auto: return "auto";
        case RayKernel::PerRay: return "ray";
        case RayKernel::Packet: return "packet";
    }
    return "?";
}

RayKernel parseRayKernel(const std::string& name) {
    for (RayKernel k : {RayKernel::Auto, RayKernel::PerRay, RayKernel::Packet})
        if (name == rayKernelName(k)) return k;
    throw Error(fmt::format("ray kernel \"{}\": expected auto, ray or packet", name));
}

// The kernels address the bricked samples of all levels with 32-bit unsigned offsets, and
// number the cells of all levels (for the distance field, masks and flags) with signed ones.
constexpr std::uint64_t kMaxSamples = 0x100000000ull;
constexpr std::uint64_t kMaxCells = 0x7fffffff;

// The packet kernel's work-item: 8 or 16 rays in vector lanes (TZ_LANES), four pixels a row
// (TZ_PACKET_COLUMNS), 4 × 2 or 4 × 4 pixels of the image: two rows of four agree more on cells
// and jumps than eight in a row, 0.93–0.95× the frame (docs/performance.md).
constexpr int kPacketColumns = 4;

namespace {
// 16 lanes where the device's float vectors are 16 wide (PoCL on AVX-512: one register, and a
// gather reads a vertex word of all 16 lanes; 0.79–0.94× the frame of 8 there, docs/performance.md
// "Sixteen lanes and AVX-512 gathers"), else 8 (AVX2: a float16 is two registers, and the
// packet's 24 vertex vectors alone fill AVX2's 16).
int packetLanes(const OpenClOptions& options, const cl::Device& device) {
    int lanes = options.packet_lanes;
    if (const char* env = std::getenv("TINVIZ_PACKET_LANES"); env && *env) {
        const std::string value = env;
        if (value != "8" && value != "16")
            throw Error(fmt::format("TINVIZ_PACKET_LANES={}: expected 8 or 16", value));
        lanes = std::stoi(value);
    }
    if (lanes == 0) lanes = device.getInfo<CL_DEVICE_PREFERRED_VECTOR_WIDTH_FLOAT>() >= 16 ? 16 : 8;
    if (lanes != 8 && lanes != 16) throw Error(fmt::format("packet lanes {}: expected 8 or 16", lanes));
    return lanes;
}
}  // namespace

struct OpenClRenderer::State {
    const Volume& volume;
    OpenClOptions options;
    DeviceInfo device;
    cl::Context context;
    cl::CommandQueue queue;
    RayKernel kernel_kind = RayKernel::PerRay;
    int lanes = 1;  // rays per work-item
    // The packet kernel is compiled twice: for frames on level 0 alone (TZ_LOD=0: its lanes step
    // together, 1.15-1.3x faster, docs/performance.md) and for frames that use the pyramid
    // (TZ_LOD=1); the second on the first frame that asks for it. raycast.cl has one variant.
    std::string build_options;
    struct RayProgram {
        BuiltProgram program;
        cl::Kernel kernel;
    };
    std::optional<RayProgram> single_level, multi_level;
    std::optional<RayProgram> cached;  // the kernel with TZ_BRICK_CACHE, for frames through the brick cache
    double build_ms = 0;     // all builds so far
    bool from_cache = true;  // all of them loaded from the cache

    cl::Kernel& kernelFor(int levels, bool through_cache) {
        const bool lod = levels > 1 && kernel_kind == RayKernel::Packet;
        std::optional<RayProgram>& slot = through_cache ? cached : lod ? multi_level : single_level;
        if (!slot) {
            // Frames through the cache have one level (the host sees to it): TZ_LOD=0.
            const bool packet = kernel_kind == RayKernel::Packet;
            const std::string cache_option = through_cache ? " -DTZ_BRICK_CACHE=1" : "";
            const std::string program_options =
                packet ? fmt::format("{} -DTZ_LANES={} -DTZ_PACKET_COLUMNS={} -DTZ_LOD={}{}", build_options, lanes,
                                     kPacketColumns, lod && !through_cache ? 1 : 0, cache_option)
                       : build_options + cache_option;
            RayProgram built;
            built.program = buildProgram(context, device, packet ? "raycast_packet.cl" : "raycast.cl", program_options);
            built.kernel = cl::Kernel(built.program.program, packet ? "tz_raycast_packet" : "tz_raycast");
            build_ms += built.program.build_ms;
            from_cache = from_cache && built.program.from_cache;
            slot = std::move(built);
        }
        return slot->kernel;
    }
    TzGridParams grid{};  // level 0's
    CellGrid cells;       // level 0's
    // Level of detail: the levels uploaded (1: the volume alone), their grids and how the
    // pyramid was reduced; rebuilt when a frame asks for levels or reductions not there.
    std::optional<LodPyramid> pyramid;
    int levels_built = 0;      // levels uploaded, from first_level on
    int levels_requested = 0;  // levels the set was built for (more than built where it ran out)
    std::vector<LodReduction> reductions_built;
    // Larger than the device: the pyramid level uploaded as the kernels' level 0. 0 unless the
    // volume's levels exceed the device budget (planLevels).
    int first_level = 0;
    bool fits_device = true;  // level 0 fits the device budget (else first_level > 0, or the cache)
    // The brick cache, for frames with one level that do not fit (setUpLevels), and its bricks'
    // value ranges (computed once per volume).
    std::optional<BrickRanges> brick_ranges;
    std::optional<BrickCache> cache;
    bool cache_declined = false;  // a cache would not have helped (setUpLevels): not tried again
    bool last_frame_cached = false;
    TzRenderParams frame_params{};  // the frame's parameters, as written (asynchronously) to `params`
    std::vector<TzGridParams> grids;
    std::vector<CellGrid> level_cells;
    bool device_is_cpu = false;
    // The bricked voxels a CPU device's buffer uses in place (uploadVoxels); declared before
    // the buffer, so that it outlives it.
    ZeroedHostMemory voxel_memory;
    // One copy of the voxels (allowReleasingVoxels): the volume, mutable, whose loaded voxels
    // may be given back once bricked; whether they are; and level 0's layout, to read them.
    Volume* releasable = nullptr;
    bool voxels_released = false;
    BrickLayout level0_layout;
    // Every level's channel masks (occupiedCells) and distance field, at the levels' cell
    // offsets; the buffers of a CPU device use them in place. Level 0's masks, first, are
    // adaptive sampling's footprint too.
    std::vector<std::uint8_t> masks, fields;
    // Per level, a byte per block of 8³ cells summarising its masks and field (TzGridParams::
    // summary_offset), for the packet kernel's single-level variant; rebuilt from `masks` and
    // `fields` on the first frame after they change.
    std::vector<std::uint8_t> block_summaries;
    std::size_t summary_count = 0;  // blocks of the levels that have summaries
    std::size_t uniform_blocks = 0;  // of them, those with every distance 0
    bool summaries_stale = true;
    cl::Buffer summary_buffer;
    cl::Buffer voxels, brick_tables, homogeneous, distance, channel_masks, tables, color_tables, params, grid_buffer;
    cl::Buffer channel_images, combined_image;
    std::size_t image_capacity = 0;  // pixels the image buffers hold
    cl::Buffer pixel_list, opacity_image;  // adaptive sampling's passes (never empty: a kernel argument)
    std::size_t list_capacity = 0;         // pixels both hold
    std::size_t tables_bytes = 0, color_bytes = 0;
    std::optional<ClassificationKey> classified;
    std::uint32_t classified_levels = 0;  // bit l: level l classified under `classified`; placeholders elsewhere
    // Bit l: level l's distance field computed under `classified` (of the classified levels, the
    // others' fields are zeros: no free space). Frames through the brick cache do not jump by the
    // stand-in's field, so they leave it out (the 4 GiB stack's: 3.8 s of its 21 s frame).
    std::uint32_t fielded_levels = 0;
    // Bit l: level l's region of `masks` and `fields` holds a classification (possibly an older
    // one), not placeholders; kEveryLevel after the levels are rebuilt (regions unknown).
    static constexpr std::uint32_t kEveryLevel = ~0u;
    std::uint32_t filled_levels = 0;
    // The distance transform's x distances, kept between classifications where the session
    // classifies again and again (not where it gives the voxels back: a single frame).
    DistanceFieldScratch field_scratch;
    FrameTimes times;

    State(const Volume& v, const OpenClOptions& o) : volume(v), options(o) {}

    void checkBufferSize(std::uint64_t bytes, const char* what) const {
        const std::uint64_t limit = bufferLimit();
        if (bytes > limit)
            throw Error(fmt::format("{} needs {} on the device, but {} allows at most {} per buffer "
                                    "(use --backend reference, or crop the volume)",
                                    what, mib(bytes), device.name, mib(limit)));
    }

    // A buffer over `data`, used in place on a CPU device (data must then stay as it is while
    // the buffer lives), copied elsewhere.
    cl::Buffer uploadInPlace(std::vector<std::uint8_t>& data, const char* what) {
        if (!device_is_cpu || data.empty()) return upload(data, what);
        checkBufferSize(data.size(), what);
        return cl::Buffer(context, CL_MEM_READ_ONLY | CL_MEM_USE_HOST_PTR, data.size(), data.data());
    }

    template <typename T>
    cl::Buffer upload(const std::vector<T>& data, const char* what) {
        const std::uint64_t bytes = data.size() * sizeof(T);
        checkBufferSize(bytes, what);
        return cl::Buffer(context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, std::max<std::size_t>(bytes, sizeof(T)),
                          const_cast<T*>(data.data()));
    }

    // Bytes of one bricked sample.
    std::size_t sampleBytes() const { return volume.sample_type == SampleType::UInt8 ? 1 : 2; }

    // Level l as the kernels number them: the pyramid's level first_level + l.
    const Volume& levelVolume(int l) const {
        const int d = first_level + l;
        return d == 0 ? volume : pyramid->level(d);
    }

    std::uint64_t bufferLimit() const {
        return options.max_buffer_bytes ? std::min(options.max_buffer_bytes, device.max_allocation)
                                        : device.max_allocation;
    }

    // Which pyramid levels to upload for a frame that asks for `levels`: from the finest level
    // whose bricked voxels fit one buffer and the kernels' 31-bit sample offsets, and whose
    // voxels, channel masks, distance field and flags fit the device budget together, as many
    // of the levels asked for as exist below it.
    struct LevelPlan {
        int first = 0, count = 1;
        std::uint64_t bytes = 0;  // on the device, the levels uploaded
        std::string why_coarser;  // what kept level 0 off the device, when first > 0
    };
    std::uint64_t deviceBudget() const {
        return options.device_budget_bytes ? std::min(options.device_budget_bytes, device.global_memory)
                                           : device.global_memory;
    }

    // `share`: the part of the budget the levels may take (the brick cache takes the rest).
    LevelPlan planLevels(int levels, double share = 1.0) const {
        const std::uint64_t sample_bytes = sampleBytes();
        const std::uint64_t channels = volume.channels.size();
        const int available = lodLevelCount(volume.size);
        std::vector<std::uint64_t> voxel_bytes, other_bytes, padded_cells;
        std::array<int, 3> size = volume.size;
        std::array<double, 3> spacing = volume.spacing_um;
        for (int d = 0; d < available; ++d) {
            voxel_bytes.push_back(BrickLayout::make(size, options.brick_edge).paddedVoxelCount() * channels * sample_bytes);
            const std::uint64_t cell_count =
                std::uint64_t(size[0] - 1) * std::uint64_t(size[1] - 1) * std::uint64_t(size[2] - 1);
            other_bytes.push_back(2 * cell_count + cell_count / 8);  // masks, distance field (a byte each), flags
            padded_cells.push_back((cell_count + 31) / 32 * 32);             // each level's cells start a flags word
            const auto next_size = coarserSize(size, spacing);
            spacing = coarserSpacing(size, spacing);
            size = next_size;
        }
        const std::uint64_t budget = std::uint64_t(double(deviceBudget()) * share);
        const std::uint64_t limit = bufferLimit();
        LevelPlan plan;
        const auto sum = [&](int first, int count, bool with_other) {
            std::uint64_t bytes = 0;
            for (int d = first; d < first + count; ++d) bytes += voxel_bytes[d] + (with_other ? other_bytes[d] : 0);
            return bytes;
        };
        const auto cellSum = [&](int first, int count) {
            std::uint64_t n = 0;
            for (int d = first; d < first + count; ++d) n += padded_cells[d];
            return n;
        };
        for (int first = 0; first < available; ++first) {
            const int count = std::min(std::max(levels, 1), available - first);
            const std::uint64_t voxels_bytes = options.leading_voxel_samples * sample_bytes + sum(first, count, false);
            const std::uint64_t all_bytes = sum(first, count, true);
            const std::uint64_t cell_total = cellSum(first, count);
            if (voxels_bytes + 8 * sample_bytes <= limit && voxels_bytes / sample_bytes <= kMaxSamples &&
                cell_total <= kMaxCells && all_bytes <= budget) {
                plan.first = first;
                plan.count = count;
                plan.bytes = all_bytes;
                return plan;
            }
            if (first == 0)
                plan.why_coarser =
                    all_bytes > budget ? fmt::format("it needs {}, over the budget of {}", mib(all_bytes), mib(budget))
                    : voxels_bytes / sample_bytes > kMaxSamples
                        ? fmt::format("its {} bricked samples exceed the kernels' 2^32", voxels_bytes / sample_bytes)
                    : cell_total > kMaxCells
                        ? fmt::format("its {} cells exceed the kernels' 2^31", cell_total)
                        : fmt::format("its voxels need {}, over one buffer's {}", mib(voxels_bytes), mib(limit));
        }
        throw Error(fmt::format("the volume needs {} on the device even at its coarsest level, but {} allows at most "
                                "{} per buffer and {} in all, and the kernels address 2^32 samples (use --backend "
                                "reference, or crop the volume)",
                                mib(sum(available - 1, 1, true)), device.name, mib(limit), mib(budget)));
    }

    // All levels' bricked voxels in one buffer, level l from grids[l].voxel_offset.
    //
    // On a CPU device (PoCL) the buffer is the bricked copy itself (CL_MEM_USE_HOST_PTR): a
    // copied buffer would be a second copy in the same host memory (the volume is then held
    // twice, as loaded and bricked, instead of three times). Elsewhere the copy goes to the
    // device and the bricked one is freed.
    template <typename Sample>
    cl::Buffer uploadVoxels(const std::vector<BrickLayout>& layouts) {
        const std::size_t channels = volume.channels.size();
        std::size_t total = options.leading_voxel_samples;
        for (const auto& layout : layouts) total += layout.paddedVoxelCount() * channels;
        const std::uint64_t bytes = total * sizeof(Sample);
        if (bytes > device.global_memory)
            throw Error(fmt::format("the volume needs {} on the device, but {} has {} of memory "
                                    "(use --backend reference, or crop the volume)",
                                    mib(bytes), device.name, mib(device.global_memory)));
        // The packet kernel reads a voxel's channels in one 4- or 8-sample load: the last
        // voxel's load runs past the volume, into this slack.
        constexpr std::size_t kLoadSlack = 8;
        const PhaseTimer timer;
        checkBufferSize((total + kLoadSlack) * sizeof(Sample), "the volume");
        // Zeroed pages: padding voxels and the slack are 0 without a pass of their own.
        ZeroedHostMemory bricked((total + kLoadSlack) * sizeof(Sample));
        Sample* samples = static_cast<Sample*>(bricked.data());
        // Tasks are (level, z) sections, level 0's first; sections write disjoint bricked addresses.
        std::vector<std::pair<std::size_t, int>> sections;
        for (std::size_t level = 0; level < layouts.size(); ++level)
            for (int z = 0; z < layouts[level].size[2]; ++z) sections.emplace_back(level, z);
        const auto brickSections = [&](std::size_t begin, std::size_t end) {
            parallelTasks(end - begin, [&](std::size_t task, std::size_t) {
                const auto [level, z] = sections[begin + task];
                const Volume& v = levelVolume(int(level));
                const TzGridParams& g = grids[level];
                Sample* base = samples + std::size_t(g.voxel_offset);
                // Row by row, all channels of a row together: interleaved channels share cache lines.
                for (int y = 0; y < v.size[1]; ++y)
                    for (std::size_t l = 0; l < channels; ++l)
                        brickRow(v, int(l), layouts[level], y, z, base + l * std::size_t(g.channel_stride),
                                 std::size_t(g.voxel_stride));
            });
        };
        // One copy of the voxels: where the bricks stay in host memory, level 0's loaded sections
        // go back to the system a few at a time as they are bricked, so that the two copies are
        // never both whole; the volume's vectors are emptied at the end.
        const bool release = releasing();
        if (!release) {
            brickSections(0, sections.size());
        } else {
            // 16 sections of every channel at a time: 100 MB of 1024² uint16 sections in flight
            // (the peak lies in the classification before, measured); smaller runs cost more barriers.
            constexpr std::size_t kSectionsAtATime = 16;
            const std::size_t level0_sections = std::size_t(volume.size[2]);
            const std::size_t section_bytes = std::size_t(volume.size[0]) * std::size_t(volume.size[1]) * sizeof(std::uint16_t);
            for (std::size_t z0 = 0; z0 < level0_sections; z0 += kSectionsAtATime) {
                const std::size_t z1 = std::min(level0_sections, z0 + kSectionsAtATime);
                brickSections(z0, z1);
                for (const Channel& channel : volume.channels)
                    discardPages(channel.voxels.data(), z0 * section_bytes, z1 * section_bytes);
            }
            brickSections(level0_sections, sections.size());
            for (Channel& channel : releasable->channels) std::vector<std::uint16_t>().swap(channel.voxels);
            voxels_released = true;
            level0_layout = layouts[0];
        }
        spdlog::debug("set-up: voxels of {} level(s) bricked in {:.0f} ms (cpu {:.0f} ms){}", layouts.size(),
                      timer.wallMs(), timer.cpuMs(), release ? ", the loaded copy given back" : "");
        const PhaseTimer upload_timer;
        cl::Buffer buffer;
        if (device_is_cpu) {
            buffer = cl::Buffer(context, CL_MEM_READ_ONLY | CL_MEM_USE_HOST_PTR, bricked.size(), bricked.data());
            voxel_memory = std::move(bricked);
        } else {
            buffer = cl::Buffer(context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, bricked.size(), bricked.data());
        }
        spdlog::debug("set-up: bricked voxels ({}) {} in {:.0f} ms (cpu {:.0f} ms)", mib(bytes),
                      device_is_cpu ? "handed to the device in place" : "uploaded", upload_timer.wallMs(),
                      upload_timer.cpuMs());
        return buffer;
    }

    // Whether the levels being set up give the loaded voxels back as level 0 is bricked: where
    // allowed, and where the bricks stay in host memory and hold all of level 0.
    bool releasing() const { return releasable != nullptr && device_is_cpu && first_level == 0; }

    // Level l's voxels row by row: level 0's from its bricks once the loaded copy is given back.
    VoxelRows levelRows(int level) const {
        if (level > 0 || !voxels_released) return VoxelRows(levelVolume(level));
        const TzGridParams& g = grids[0];
        const std::size_t sample_bytes = sampleBytes();
        return VoxelRows(volume, level0_layout,
                         static_cast<const char*>(voxel_memory.data()) + std::size_t(g.voxel_offset) * sample_bytes,
                         std::size_t(g.voxel_stride),
                         std::size_t(g.channel_stride));
    }

    // Fills the volume's voxel vectors again from level 0's bricks, row by row through the same
    // reader the classification uses.
    void restoreVoxels() {
        if (!voxels_released) return;
        const PhaseTimer timer;
        const VoxelRows rows = levelRows(0);
        const int ny = volume.size[1], nz = volume.size[2];
        for (Channel& channel : releasable->channels) channel.voxels.resize(volume.voxelCount());
        parallelTasks(std::size_t(nz) * releasable->channels.size(), [&](std::size_t task, std::size_t) {
            const int l = int(task / std::size_t(nz)), z = int(task % std::size_t(nz));
            std::uint16_t* out = releasable->channels[std::size_t(l)].voxels.data();
            for (int y = 0; y < ny; ++y) rows.row(l, y, z, out + volume.index(0, y, z));
        });
        voxels_released = false;
        spdlog::debug("set-up: the loaded voxels filled again from the bricks in {:.0f} ms (cpu {:.0f} ms)",
                      timer.wallMs(), timer.cpuMs());
    }

    // Where the volume does not fit and the frame goes through the brick cache, the level that
    // stands in for bricks not resident takes at most this part of the budget, the slots the rest.
    static constexpr double kStandInShare = 0.25;
    // A cache whose slots hold fewer than this part of the bricks that show (under the first
    // frame's classification) gives a worse frame than the level that fits: not used then
    // (measured, docs/large-stacks.md).
    static constexpr double kLeastCachedShare = 1.0 / 3.0;

    // Uploads `levels` levels of the volume (built with `reductions`) and their encodings, and
    // with `through_cache` (one level) the brick cache where level 0 does not fit and a cache
    // would hold enough of what `setup` shows; `setup`'s frame reads the first `frame_levels`.
    void setUpLevels(int levels, const std::vector<LodReduction>& reductions, bool through_cache,
                     const RenderSetup& setup, int frame_levels) {
        const auto start = std::chrono::steady_clock::now();
        const int channels = int(volume.channels.size());
        // A new set of levels replaces the old: freed first, so that both are never held (the
        // loaded voxels are filled again from the old bricks first, where they were given back).
        restoreVoxels();
        voxels = cl::Buffer();
        voxel_memory = ZeroedHostMemory();
        pyramid.reset();
        cache.reset();
        LevelPlan plan = planLevels(levels);
        // Level 0 on the device is the volume itself in the old set of levels and the new one:
        // its classification outlives the rebuild (the viewer's first preview builds the
        // levels after the first full frame; big1024's level 0 took 0.6 s to classify again).
        const bool keep_level0 = classified && (classified_levels & 1u) && first_level == 0 && plan.first == 0 &&
                                 levels_built > 0 && masks.size() >= level_cells[0].count() &&
                                 fields.size() >= level_cells[0].count();
        std::size_t slots = 0;
        std::string declined;  // why there is no cache, when one was asked for
        const std::uint64_t level0_cells =
            std::uint64_t(volume.size[0] - 1) * std::uint64_t(volume.size[1] - 1) * std::uint64_t(volume.size[2] - 1);
        if (through_cache && plan.first > 0 && level0_cells > 0x7fffffffull) {
            declined = "; its cells exceed the brick cache kernel's 2^31";  // it numbers them in an int
        } else if (through_cache && plan.first > 0) {
            try {
                LevelPlan stand_in = planLevels(1, kStandInShare);
                const std::uint64_t budget = deviceBudget();
                const std::size_t n = BrickCache::slotsFitting(volume, budget - stand_in.bytes, bufferLimit());
                if (!brick_ranges) {
                    const PhaseTimer timer;
                    brick_ranges = brickRanges(volume, BrickCache::kBrickEdge);
                    spdlog::debug("set-up: value ranges of {} bricks in {:.0f} ms (cpu {:.0f} ms)",
                                  brick_ranges->bricks.count(), timer.wallMs(), timer.cpuMs());
                }
                const auto shown = occupiedBricks(volume, *brick_ranges, setup);
                const auto showing = std::uint64_t(std::count_if(shown.begin(), shown.end(), [](std::uint8_t m) { return m != 0; }));
                if (n > 0 && double(n) >= kLeastCachedShare * double(showing)) {
                    stand_in.why_coarser = plan.why_coarser;
                    plan = stand_in;
                    slots = n;
                } else {
                    declined = fmt::format("; a brick cache would hold {} of the {} bricks that show", n, showing);
                }
            } catch (const Error&) {
                declined = "; no level fits beside a brick cache";
            }
        }
        cache_declined = through_cache && slots == 0;
        levels_requested = levels;
        first_level = plan.first;
        if (plan.first + plan.count > 1) {
            const PhaseTimer timer;
            pyramid.emplace(volume, plan.first + plan.count, reductions, options.stored_levels.get());
            spdlog::debug("set-up: level-of-detail pyramid ({} levels) built in {:.0f} ms (cpu {:.0f} ms)",
                          pyramid->levels(), timer.wallMs(), timer.cpuMs());
        }
        if (first_level > 0 && slots > 0) {
            const Volume& stand_in = levelVolume(0);
            spdlog::warn("the volume does not fit {} at full resolution ({}): up to {} of its {} bricks are cached on "
                         "the device at a time ({}), level {} of its pyramid ({}x{}x{} voxels of {:g}x{:g}x{:g} um, {}) "
                         "standing in for the others",
                         device.name, plan.why_coarser, slots, brick_ranges->bricks.count(),
                         mib(slots * BrickCache::slotBytes(volume)), first_level, stand_in.size[0], stand_in.size[1],
                         stand_in.size[2], stand_in.spacing_um[0], stand_in.spacing_um[1], stand_in.spacing_um[2],
                         mib(plan.bytes));
        } else if (first_level > 0) {
            const Volume& finest = levelVolume(0);
            spdlog::warn("the volume does not fit {} at full resolution ({}): rendering from level {} of its pyramid "
                         "({}x{}x{} voxels of {:g}x{:g}x{:g} um, {}){}",
                         device.name, plan.why_coarser, first_level, finest.size[0], finest.size[1], finest.size[2],
                         finest.spacing_um[0], finest.spacing_um[1], finest.spacing_um[2], mib(plan.bytes), declined);
        }
        levels = plan.count;
        double flags_ms = 0, flags_cpu_ms = 0;
        grids.assign(std::size_t(levels), TzGridParams{});
        level_cells.assign(std::size_t(levels), CellGrid{});
        std::vector<BrickLayout> layouts;
        std::vector<std::uint32_t> brick_tables_host, flags;
        std::size_t voxel_offset = options.leading_voxel_samples, cell_offset = 0;
        summary_count = 0;
        for (int level = 0; level < levels; ++level) {
            const Volume& v = levelVolume(level);
            layouts.push_back(BrickLayout::make(v.size, options.brick_edge));
            const BrickLayout& layout = layouts.back();
            TzGridParams& g = grids[std::size_t(level)];
            g.voxel_stride = options.interleave_channels ? channels : 1;
            g.channel_stride = options.interleave_channels ? 1 : int(layout.paddedVoxelCount());
            for (int a = 0; a < 3; ++a) {
                g.padded_size[a] = layout.padded_size[a];
                g.cells[a] = v.size[a] - 1;
                g.spacing_um[a] = float(v.spacing_um[a]);
                level_cells[std::size_t(level)].cells[a] = v.size[a] - 1;
            }
            g.table_offset[0] = int(brick_tables_host.size());
            g.table_offset[1] = int(brick_tables_host.size() + layout.g.size());
            g.table_offset[2] = int(brick_tables_host.size() + layout.g.size() + layout.h.size());
            brick_tables_host.insert(brick_tables_host.end(), layout.g.begin(), layout.g.end());
            brick_tables_host.insert(brick_tables_host.end(), layout.h.begin(), layout.h.end());
            brick_tables_host.insert(brick_tables_host.end(), layout.i.begin(), layout.i.end());
            g.brick_edge = options.brick_edge;
            g.distance_unit_um = float(std::min({v.spacing_um[0], v.spacing_um[1], v.spacing_um[2]}));
            g.voxel_offset = std::uint32_t(voxel_offset);
            g.cell_offset = int(cell_offset);
            // Summaries only for levels the device's cache cannot hold (hasSummaries); the
            // others' -1 tells the kernel to read every cell's bytes without looking for one.
            g.summary_offset = -1;
            if (hasSummaries(level)) {
                g.summary_offset = int(summary_count);
                summary_count += summaryBlocks(level_cells[std::size_t(level)], 0) *
                                 summaryBlocks(level_cells[std::size_t(level)], 1) *
                                 summaryBlocks(level_cells[std::size_t(level)], 2);
            }
            voxel_offset += layout.paddedVoxelCount() * std::size_t(channels);
            // Each level's cells start at a multiple of 32: its flags start a word.
            const PhaseTimer flags_timer;
            const auto level_flags = homogeneousCellFlags(v);
            flags_ms += flags_timer.wallMs();
            flags_cpu_ms += flags_timer.cpuMs();
            flags.insert(flags.end(), level_flags.begin(), level_flags.end());
            cell_offset += (level_cells[std::size_t(level)].count() + 31) / 32 * 32;
            flags.resize(cell_offset / 32, 0u);
        }
        if (voxel_offset > kMaxSamples || cell_offset > kMaxCells)
            throw Error(fmt::format("the volume and its levels hold {} samples and {} cells; the kernels address at "
                                    "most 2^32 and 2^31",
                                    voxel_offset, cell_offset));
        spdlog::debug("set-up: homogeneous-cell flags of {} level(s) in {:.0f} ms (cpu {:.0f} ms)", levels, flags_ms,
                      flags_cpu_ms);
        grid = grids[0];
        cells = level_cells[0];
        levels_built = levels;
        summaries_stale = true;  // other levels, other blocks
        if (keep_level0 && slots == 0) {
            // Level 0's region first in the new layout, placeholders after it; the buffers are
            // released before their memory moves.
            distance = cl::Buffer();
            channel_masks = cl::Buffer();
            const std::size_t count0 = level_cells[0].count();
            masks.resize(count0);
            fields.resize(count0);
            masks.resize(cellsOfEveryLevel(), everyChannel());
            fields.resize(cellsOfEveryLevel(), 0);
            distance = uploadInPlace(fields, "the distance field");
            channel_masks = uploadInPlace(masks, "the channel masks");
            summaries_stale = true;
            classified_levels = 1u;
            fielded_levels &= 1u;
            filled_levels = 1u;
        } else {
            classified.reset();
            filled_levels = kEveryLevel;
        }
        // Where the loaded voxels are given back as they are bricked, this frame's classification
        // reads them first: from the bricks it would take twice as long (rows gathered brick by
        // brick; measured in docs/large-stacks.md).
        if (releasing()) classify(setup, 0, std::min(levels, frame_levels), true);  // (never with a cache: level 0 is whole)
        voxels = volume.sample_type == SampleType::UInt8 ? uploadVoxels<std::uint8_t>(layouts)
                                                         : uploadVoxels<std::uint16_t>(layouts);
        brick_tables = upload(brick_tables_host, "the brick tables");
        homogeneous = upload(flags, "the homogeneous-cell flags");
        grid_buffer = cl::Buffer(context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, grids.size() * sizeof(TzGridParams),
                                 grids.data());
        reductions_built = reductions;
        if (slots > 0)
            cache.emplace(volume, *brick_ranges, slots, context, queue, options.brick_cache_fill_in_place && device_is_cpu);
        if (levels > 1)
            spdlog::debug("level of detail: {} levels uploaded in {:.1f} ms", levels, msSince(start));
    }

    // Whether level l gets block summaries: larger than the device's cache. In a level the
    // cache holds, the cells' bytes are cheap to read and their masks save samples (the union
    // of a block's masks costs the phantom 1.19x its frame; measured, docs/large-stacks.md).
    bool hasSummaries(int l) const {
        if (!options.block_summaries) return false;
        const std::uint64_t least =
            options.block_summary_min_bytes ? options.block_summary_min_bytes : device.global_memory_cache;
        const std::uint64_t level_bytes = level_cells[std::size_t(l)].count() * 2 +
                                          std::uint64_t(levelVolume(l).voxelCount()) * volume.channels.size() * sampleBytes();
        return level_bytes >= least;
    }

    // Blocks of 8³ cells along axis a of a level (the last block partial).
    static std::size_t summaryBlocks(const CellGrid& g, int a) {
        constexpr int edge = 1 << TZ_SUMMARY_SHIFT;
        return std::size_t((g.cells[std::size_t(a)] + edge - 1) / edge);
    }

    // The block summaries of the levels that have them (hasSummaries), from `masks` and
    // `fields`: where every cell of the block has distance 0, 1 + the union of its cells'
    // masks, else 0. A channel of the union that cannot show in a cell classifies to opacity 0
    // there, so sampling it adds exactly nothing. Where the masks do not cover the levels (no
    // classification yet), all 0: the kernel reads the cells.
    void summarise() {
        constexpr int edge = 1 << TZ_SUMMARY_SHIFT;
        summary_buffer = cl::Buffer();  // before its memory changes
        block_summaries.assign(std::max<std::size_t>(summary_count, 1), 0);
        int summarised_levels = 0;
        const bool covered = levels_built > 0 && masks.size() == cellsOfEveryLevel() && fields.size() == masks.size();
        const PhaseTimer timer;
        if (covered) {
            std::vector<std::pair<int, std::size_t>> tasks;  // (level, z block)
            for (int l = 0; l < levels_built; ++l) {
                if (grids[std::size_t(l)].summary_offset < 0) continue;
                ++summarised_levels;
                for (std::size_t bz = 0; bz < summaryBlocks(level_cells[std::size_t(l)], 2); ++bz) tasks.emplace_back(l, bz);
            }
            parallelTasks(tasks.size(), [&](std::size_t task, std::size_t) {
                const auto [l, bz] = tasks[task];
                const CellGrid& g = level_cells[std::size_t(l)];
                const std::size_t bx_count = summaryBlocks(g, 0), by_count = summaryBlocks(g, 1);
                const std::uint8_t* level_masks = masks.data() + grids[std::size_t(l)].cell_offset;
                const std::uint8_t* level_fields = fields.data() + grids[std::size_t(l)].cell_offset;
                std::uint8_t* out = block_summaries.data() + grids[std::size_t(l)].summary_offset + bz * by_count * bx_count;
                for (std::size_t by = 0; by < by_count; ++by)
                    for (std::size_t bx = 0; bx < bx_count; ++bx) {
                        const int x0 = int(bx) * edge, y0 = int(by) * edge, z0 = int(bz) * edge;
                        const int x1 = std::min(x0 + edge, g.cells[0]), y1 = std::min(y0 + edge, g.cells[1]),
                                  z1 = std::min(z0 + edge, g.cells[2]);
                        std::uint8_t mask = 0, field = 0;
                        for (int z = z0; z < z1 && field == 0; ++z)
                            for (int y = y0; y < y1; ++y) {
                                const std::size_t row = g.index(x0, y, z);
                                for (int x = 0; x < x1 - x0; ++x) {
                                    field |= level_fields[row + std::size_t(x)];
                                    mask |= level_masks[row + std::size_t(x)];
                                }
                            }
                        out[by * bx_count + bx] = field == 0 ? std::uint8_t(mask + 1) : std::uint8_t(0);
                    }
            });
        }
        summary_buffer = uploadInPlace(block_summaries, "the block summaries");
        summaries_stale = false;
        uniform_blocks = std::size_t(
            std::count_if(block_summaries.begin(), block_summaries.end(), [](std::uint8_t b) { return b != 0; }));
        spdlog::debug("set-up: block summaries of {} of {} level(s) in {:.0f} ms (cpu {:.0f} ms): {} of {} blocks uniform",
                      summarised_levels, levels_built, timer.wallMs(), timer.cpuMs(), uniform_blocks, summary_count);
    }

    // The cells of the levels built, numbered across them (the masks' and fields' length), and
    // the placeholder mask: every channel may show.
    std::size_t cellsOfEveryLevel() const {
        return std::size_t(grids[std::size_t(levels_built - 1)].cell_offset) +
               level_cells[std::size_t(levels_built - 1)].count();
    }
    std::uint8_t everyChannel() const { return std::uint8_t((1u << volume.channels.size()) - 1u); }

    // Classifies levels lo .. hi−1 under the setup's classification: the occupancy (channel
    // masks) and distance field of each, at the levels' cell offsets. Levels already classified
    // under it are kept; the others get placeholders that skip nothing (every channel in every
    // cell, no free space), so that a frame reading them is still exact, only not accelerated
    // there. A frame classifies the levels it uses: after a change of transfer function, a full
    // frame of one level does not wait for the five coarser levels the viewer's previews read,
    // nor a view from afar (levels 1 and up) for level 0, the largest (big1024: 0.6 of 0.9 s).
    void classify(const RenderSetup& setup, int lo, int hi, bool with_fields) {
        hi = std::clamp(hi, 1, levels_built);
        lo = std::clamp(lo, 0, hi - 1);
        const ClassificationKey key = classificationKey(setup);
        const bool same = classified && *classified == key;
        const std::uint32_t kept = same ? classified_levels : 0u, kept_fields = same ? fielded_levels : 0u;
        const std::uint32_t wanted = ((1u << hi) - 1u) & ~((1u << lo) - 1u);  // levels lo .. hi−1
        const std::uint32_t fields_wanted = with_fields ? wanted : 0u;
        if ((wanted & ~kept) == 0 && (fields_wanted & ~kept_fields) == 0) return;
        const auto start = std::chrono::steady_clock::now();
        // The buffers are released first and their memory is reused: freeing it and allocating
        // it again, every level's cells twice over, cost page faults of 0.45 s per change of
        // transfer function on big1024 seen from afar (where level 0 holds only placeholders).
        // The regions a level held under another classification get placeholders again. A
        // failure below leaves no classification, which the next frame redoes.
        classified.reset();
        distance = cl::Buffer();
        channel_masks = cl::Buffer();
        std::vector<std::uint8_t> all_masks = std::move(masks), all_fields = std::move(fields);
        masks = {};
        fields = {};
        const std::size_t total = cellsOfEveryLevel();
        const std::uint8_t every_channel = everyChannel();
        const auto levelRange = [&](int level) {
            const std::size_t first = std::size_t(grids[std::size_t(level)].cell_offset);
            return std::pair{first, first + level_cells[std::size_t(level)].count()};
        };
        if (all_masks.size() != total || all_fields.size() != total || filled_levels == kEveryLevel) {
            // Placeholders everywhere, the padding between levels too; a single level's are all
            // overwritten below.
            all_masks.assign(total, every_channel);
            all_fields.assign(total, 0);
            filled_levels = 0;
        }
        for (int level = 0; level < levels_built; ++level) {
            const std::uint32_t bit = 1u << level;
            if (!(filled_levels & bit) || (kept & bit) || (wanted & bit)) continue;
            const auto [first, end] = levelRange(level);
            std::fill(all_masks.begin() + std::ptrdiff_t(first), all_masks.begin() + std::ptrdiff_t(end), every_channel);
            std::fill(all_fields.begin() + std::ptrdiff_t(first), all_fields.begin() + std::ptrdiff_t(end), std::uint8_t(0));
            filled_levels &= ~bit;
        }
        double occupied_ms = 0, occupied_cpu_ms = 0, field_ms = 0, field_cpu_ms = 0;
        std::uint32_t fields_computed = 0;
        for (int level = lo; level < hi; ++level) {
            const std::uint32_t bit = 1u << level;
            const bool new_masks = !(kept & bit), new_field = (fields_wanted & bit) && !(kept_fields & bit);
            if (!new_masks && !new_field) continue;
            const Volume& v = levelVolume(level);
            const TzGridParams& g = grids[std::size_t(level)];
            const auto [first, end] = levelRange(level);
            const std::span<std::uint8_t> level_masks(all_masks.data() + first, end - first),
                level_field(all_fields.data() + first, end - first);
            filled_levels |= bit;
            if (new_masks) {
                const PhaseTimer occupied_timer;
                occupiedCells(levelRows(level), setup, level_masks);
                occupied_ms += occupied_timer.wallMs();
                occupied_cpu_ms += occupied_timer.cpuMs();
            }
            if (!new_field) {  // no field yet: no free space (the region may hold an older field)
                std::fill(level_field.begin(), level_field.end(), std::uint8_t(0));
                continue;
            }
            const PhaseTimer field_timer;
            distanceField(level_masks, level_cells[std::size_t(level)], v.spacing_um, g.distance_unit_um, level_field,
                          releasing() ? nullptr : &field_scratch);
            field_ms += field_timer.wallMs();
            field_cpu_ms += field_timer.cpuMs();
            fields_computed |= bit;
        }
        const PhaseTimer upload_timer;
        masks = std::move(all_masks);
        fields = std::move(all_fields);
        distance = uploadInPlace(fields, "the distance field");
        channel_masks = uploadInPlace(masks, "the channel masks");
        summaries_stale = true;
        const std::uint32_t computed = wanted & ~kept;
        if (cache && (computed & 1u)) cache->classify(setup);
        classified = key;
        classified_levels = kept | wanted;
        fielded_levels = kept_fields | fields_computed;
        times.levels_classified |= computed;
        times.distance_fields_computed |= fields_computed;
        times.classify_ms += msSince(start);
        spdlog::debug("set-up: occupied cells and channel masks {:.0f} ms (cpu {:.0f} ms), distance field {:.0f} ms "
                      "(cpu {:.0f} ms), their upload {:.0f} ms (levels {:#x} of {}, fields {:#x})",
                      occupied_ms, occupied_cpu_ms, field_ms, field_cpu_ms, upload_timer.wallMs(), computed,
                      levels_built, fields_computed);
    }
};

OpenClRenderer::OpenClRenderer(const Volume& volume, const OpenClOptions& options)
    : state_(std::make_unique<State>(volume, options)) {
    const PhaseTimer constructed;
    State& s = *state_;
    const int channels = int(volume.channels.size());
    if (channels < 1 || channels > TZ_MAX_CHANNELS)
        throw Error(fmt::format("the OpenCL renderer handles 1 to {} channels, not {}", TZ_MAX_CHANNELS, channels));
    s.device = selectDevice(options.device);
    try {
        s.context = cl::Context(s.device.device);
        s.queue = cl::CommandQueue(s.context, s.device.device, CL_QUEUE_PROFILING_ENABLE);
        s.build_options = fmt::format("-cl-std=CL1.2 -DTZ_CHANNELS={} -DTZ_SAMPLE_T={}", channels,
                                      volume.sample_type == SampleType::UInt8 ? "uchar" : "ushort");
        // Developers' switch: extra build options (e.g. -D flags for experiments).
        if (const char* extra = std::getenv("TINVIZ_KERNEL_OPTIONS"); extra && *extra)
            s.build_options = fmt::format("{} {}", s.build_options, extra);
        // And one to compare frames on one coarser level through the multi-level kernel.
        if (const char* single = std::getenv("TINVIZ_SINGLE_LEVEL_FRAMES"); single && std::string(single) == "0")
            s.options.single_level_frames = false;
        if (const char* summaries = std::getenv("TINVIZ_BLOCK_SUMMARIES"); summaries && std::string(summaries) == "0")
            s.options.block_summaries = false;
        s.device_is_cpu = (s.device.device.getInfo<CL_DEVICE_TYPE>() & CL_DEVICE_TYPE_CPU) != 0;
        s.kernel_kind = options.kernel;
        if (s.kernel_kind == RayKernel::Auto)
            s.kernel_kind = s.device_is_cpu ? RayKernel::Packet : RayKernel::PerRay;
        if (s.kernel_kind == RayKernel::Packet) {
            s.lanes = packetLanes(options, s.device.device);
        }
        s.kernelFor(1, false);

        spdlog::debug("set-up: OpenCL context and program ({}) in {:.0f} ms (cpu {:.0f} ms)",
                      s.from_cache ? "from the cache" : "compiled", constructed.wallMs(), constructed.cpuMs());
        // The levels are bricked and uploaded on the first frame, which says how many it wants
        // and how to reduce them (building level 0 here would brick it twice for a first frame
        // with level of detail on). What does not fit the device at all is refused here.
        s.first_level = s.planLevels(1).first;
        s.fits_device = s.first_level == 0;
        s.params = cl::Buffer(s.context, CL_MEM_READ_ONLY, sizeof(TzRenderParams));
    } catch (const cl::Error& e) {
        throw Error(describeClError(e, "setting up the OpenCL renderer on " + s.device.name));
    }
}

OpenClRenderer::~OpenClRenderer() = default;

RenderResult OpenClRenderer::render(const RenderSetup& setup) {
    State& s = *state_;
    const auto start = std::chrono::steady_clock::now();
    const int w = setup.camera.width, h = setup.camera.height, channels = setup.channel_count();
    if (channels != int(s.volume.channels.size()))
        throw Error("internal: the render setup's channel count differs from the uploaded volume's");
    try {
        s.times.classify_ms = 0;
        s.times.levels_classified = 0;
        s.times.distance_fields_computed = 0;
        s.times.summary_blocks = s.times.uniform_blocks = 0;
        // Level of detail: the levels the frame may use, reduced as its channels' modes need.
        // A volume too large for the device renders from a coarser level with lod off too.
        const int requested = std::max(1, setup.params.lod_levels);
        // The parameters as the kernels see them: their level 0 is the pyramid's first_level
        // (set up below, where the volume exceeds the device), whose levels start 2^first_level
        // times farther (the footprint they follow is the full-resolution one's).
        const auto kernelParams = [&] {
            TzRenderParams p = setup.params;
            p.lod_scale_um = setup.params.lod_scale_um * float(1 << s.first_level);
            return p;
        };
        const auto levelsReached = [&](int levels) {
            return levels > 1 ? lodLevelsReached(kernelParams(), setup.camera, levels) : 1;
        };
        const bool nothing_built = s.levels_requested == 0;
        // Through the brick cache: frames with one level, where level 0 does not fit. Iso
        // channels bisect through the levels' own tables, which the cache lacks.
        bool any_iso = false;
        for (int l = 0; l < channels; ++l) any_iso = any_iso || setup.params.channels[l].mode == TZ_MODE_ISO;
        const bool cache_frame =
            s.options.brick_cache && !s.fits_device && !s.cache_declined && requested == 1 && !any_iso;
        if (cache_frame || s.cache) {
            // Once the cache is set up, a frame it cannot serve renders from its stand-in level
            // alone, without a rebuild: the viewer's level-of-detail previews between full frames.
            const auto reductions = lodReductions(setup);
            if (!s.cache || reductions != s.reductions_built) s.setUpLevels(1, reductions, true, setup, 1);
        } else if (nothing_built || requested > 1 || s.first_level > 0) {
            const auto reductions = lodReductions(setup);
            if (nothing_built || requested > s.levels_requested || reductions != s.reductions_built)
                s.setUpLevels(requested, reductions, false, setup, levelsReached(requested));
        }
        const int levels = std::min(requested, s.levels_built);
        // Where no ray reaches level 1, every sample index is on level 0, as with level of
        // detail off: only level 0 is classified, and the packet kernel's single-level variant
        // casts the same samples without the lanes' level bookkeeping (docs/level-of-detail.md,
        // "Frames that stay on level 0").
        s.times.levels_reached = levelsReached(levels);
        s.times.first_level =
            s.times.levels_reached > 1 ? lodFirstLevel(kernelParams(), setup.camera, s.times.levels_reached) : 0;
        // The levels the frame reads are classified first (the brick cache's frames: all, with
        // its stand-in), unless it may do without (defer_classification): then a classification
        // of fewer levels is used as it is (placeholders for the rest), and a stale one, or none
        // for levels just built, is ignored by casting without skipping (the buffers of the
        // last classification stay bound: valid arguments the kernel then does not read).
        const bool current = s.classified && *s.classified == classificationKey(setup);
        const int needed = s.cache || cache_frame ? s.levels_built : s.times.levels_reached;
        // From the finest level a sample can lie on (lodFirstLevel): a view from afar does not
        // classify level 0. Adaptive sampling's refinement reads level 0's occupancy, the cache
        // level 0's bricks.
        const int needed_from =
            s.cache || cache_frame || setup.sampling == Sampling::Adaptive ? 0 : s.times.first_level;
        const bool buffers = s.distance() != nullptr && s.channel_masks() != nullptr;
        s.times.classification_deferred = !current && buffers && setup.defer_classification &&
                                          setup.sampling == Sampling::Exact && !s.cache && !cache_frame;
        // Frames through the brick cache read the stand-in's masks, not its distance field (no
        // jumps there: its free radius says nothing of level 0's bricks): they leave it out, and
        // the first frame that jumps by it computes it. A deferring frame uses what is there.
        if (!s.times.classification_deferred && !(current && setup.defer_classification))
            s.classify(setup, needed_from, needed, !(s.cache && cache_frame));
        const auto cast_start = std::chrono::steady_clock::now();
        // The image buffers only grow: the viewer alternates previews and full frames, and
        // reallocating them each time cost a few ms a frame. The kernel packs each image at
        // the frame's own size, so a larger buffer holds it at its start.
        const std::size_t pixels = std::size_t(w) * std::size_t(h);
        if (pixels > s.image_capacity) {
            s.channel_images = cl::Buffer(s.context, CL_MEM_WRITE_ONLY, pixels * 3 * sizeof(float) * std::size_t(channels));
            s.combined_image = cl::Buffer(s.context, CL_MEM_WRITE_ONLY, pixels * 3 * sizeof(float));
            s.image_capacity = pixels;
        }
        const bool cached = s.cache && cache_frame;
        s.last_frame_cached = cached;
        // Where every sample lies on one coarser level L (the whole specimen seen from afar),
        // the packet kernel's single-level variant casts the frame from L's grid: the same
        // samples without the lanes' level bookkeeping (docs/level-of-detail.md, "Frames on one
        // level"). The one-ray kernel takes every level at the same cost per sample.
        const bool one_level = s.options.single_level_frames && s.kernel_kind == RayKernel::Packet && !cached &&
                               s.times.levels_reached > 1 &&
                               s.times.first_level == s.times.levels_reached - 1;
        s.frame_params = setup.params;
        s.frame_params.frame_level = one_level ? s.times.first_level : 0;
        // Only the levels the rays can reach: the kernels' per-sample level search and jump
        // landing loop over the levels (big1024 lod frames 0.81x with 2 or 3 of 6; the levels
        // beyond start past every ray's exit, so the frame is the same).
        s.frame_params.lod_levels = s.times.levels_reached;
        s.frame_params.lod_scale_um = kernelParams().lod_scale_um;
        s.queue.enqueueWriteBuffer(s.params, CL_FALSE, 0, sizeof(TzRenderParams), &s.frame_params);
        // The step-corrected tables are small (kilobytes) and follow the step: sent every frame.
        const std::size_t table_bytes = setup.tables.size() * sizeof(float);
        if (s.tables_bytes != table_bytes) {
            s.tables = cl::Buffer(s.context, CL_MEM_READ_ONLY, table_bytes);
            s.tables_bytes = table_bytes;
        }
        s.queue.enqueueWriteBuffer(s.tables, CL_FALSE, 0, table_bytes, setup.tables.data());
        // Colour tables exist only for channels with a ramp; a buffer must exist regardless.
        const std::size_t color_bytes = std::max<std::size_t>(setup.color_tables.size(), 3) * sizeof(float);
        if (s.color_bytes != color_bytes) {
            s.color_tables = cl::Buffer(s.context, CL_MEM_READ_ONLY, color_bytes);
            s.color_bytes = color_bytes;
        }
        if (!setup.color_tables.empty())
            s.queue.enqueueWriteBuffer(s.color_tables, CL_FALSE, 0, setup.color_tables.size() * sizeof(float),
                                       setup.color_tables.data());

        cl::Kernel& kernel = s.kernelFor(one_level ? 1 : s.times.levels_reached, cached);
        const int lanes = s.lanes;  // rays per work-item of the kernel in use
        int arg = 0;
        kernel.setArg(arg++, s.voxels);
        kernel.setArg(arg++, s.brick_tables);
        kernel.setArg(arg++, s.tables);
        kernel.setArg(arg++, s.color_tables);
        kernel.setArg(arg++, s.distance);
        kernel.setArg(arg++, s.channel_masks);
        kernel.setArg(arg++, s.homogeneous);
        kernel.setArg(arg++, s.params);
        kernel.setArg(arg++, s.grid_buffer);
        kernel.setArg(arg++, setup.camera);
        const unsigned accelerations = s.times.classification_deferred
                                           ? s.options.accelerations & ~unsigned(TZ_SKIP_EMPTY_SPACE)
                                           : s.options.accelerations;
        kernel.setArg(arg++, cl_uint(accelerations));
        kernel.setArg(arg++, s.channel_images);
        kernel.setArg(arg++, s.combined_image);
        const auto kernelMs = [](const cl::Event& event) {
            return double(event.getProfilingInfo<CL_PROFILING_COMMAND_END>() -
                          event.getProfilingInfo<CL_PROFILING_COMMAND_START>()) * 1e-6;
        };
        const auto ensureList = [&](std::size_t count) {
            if (count <= s.list_capacity) return;
            s.list_capacity = std::max<std::size_t>(count, 1);
            s.pixel_list = cl::Buffer(s.context, CL_MEM_READ_ONLY, s.list_capacity * sizeof(std::uint32_t));
            s.opacity_image = cl::Buffer(s.context, CL_MEM_WRITE_ONLY, s.list_capacity * sizeof(float));
        };

        // One pass of the frame: every pixel cast once (adaptive sampling: its passes).
        const auto castFrame = [&]() -> RenderResult {
        // The packet kernel's block summaries (its single-level variant reads them).
        const int packet_args = lanes > 1 ? 1 : 0;
        if (packet_args) {
            if (s.summaries_stale || !s.summary_buffer()) s.summarise();
            kernel.setArg(arg + 3, s.summary_buffer);
            s.times.summary_blocks = s.summary_count;
            s.times.uniform_blocks = s.uniform_blocks;
        }
        if (cached) s.cache->prepareFrame(kernel, arg + 3 + packet_args);
        if (setup.sampling == Sampling::Adaptive) {
            // The refinement is decided on the host (shared with the reference); each pass
            // casts its list of pixels in one 1-D launch, results packed in list order.
            const CastPixels cast = [&](PixelBatch& batch) {
                const std::size_t n = batch.size();
                ensureList(n);
                s.queue.enqueueWriteBuffer(s.pixel_list, CL_FALSE, 0, n * sizeof(std::uint32_t), batch.pixels.data());
                kernel.setArg(arg, s.pixel_list);
                kernel.setArg(arg + 1, cl_int(n));
                kernel.setArg(arg + 2, s.opacity_image);
                // 64 pixels per work-group: 64 work-items, or 64 / lanes packets.
                const std::size_t group = std::max<std::size_t>(1, 64 / std::size_t(lanes));
                const std::size_t items = (n + std::size_t(lanes) - 1) / std::size_t(lanes);
                cl::Event event;
                s.queue.enqueueNDRangeKernel(kernel, cl::NullRange, cl::NDRange((items + group - 1) / group * group),
                                             cl::NDRange(group), nullptr, &event);
                s.queue.enqueueReadBuffer(s.channel_images, CL_FALSE, 0, batch.channel_rgb.size() * sizeof(float),
                                          batch.channel_rgb.data());
                s.queue.enqueueReadBuffer(s.combined_image, CL_FALSE, 0, batch.combined.size() * sizeof(float),
                                          batch.combined.data());
                s.queue.enqueueReadBuffer(s.opacity_image, CL_TRUE, 0, n * sizeof(float), batch.opacity.data());
                s.times.kernel_ms += kernelMs(event);
                spdlog::debug("adaptive pass: {} rays, kernel {:.1f} ms", n, kernelMs(event));
            };
            if (setup.adaptive_pixels) return renderListed(w, h, channels, *setup.adaptive_pixels, cast);
            const auto footprint = materialFootprint(s.masks, s.cells.cells, s.grid.spacing_um, setup.camera);
            return renderAdaptive(w, h, channels, setup.adaptive_tolerance, cast, &footprint);
        }

        ensureList(1);
        kernel.setArg(arg, s.pixel_list);
        kernel.setArg(arg + 1, cl_int(0));
        kernel.setArg(arg + 2, s.opacity_image);
        // The global size is rounded up to whole work-groups; the kernel ignores the excess.
        // A packet work-item covers kPacketColumns × its rows of pixels.
        const int columns = lanes == 1 ? 1 : kPacketColumns, rows = lanes / columns;
        const std::array<int, 2>& group = lanes == 1 ? s.options.local_size : s.options.packet_local_size;
        const int lx = std::max(1, group[0] / columns), ly = std::max(1, group[1] / rows);
        const int items_x = (w + columns - 1) / columns, items_y = (h + rows - 1) / rows;
        const cl::NDRange global(std::size_t((items_x + lx - 1) / lx * lx), std::size_t((items_y + ly - 1) / ly * ly));
        cl::Event event;
        s.queue.enqueueNDRangeKernel(kernel, cl::NullRange, global, cl::NDRange(std::size_t(lx), std::size_t(ly)),
                                     nullptr, &event);

        RenderResult result;
        result.channels.assign(std::size_t(channels), Image(w, h));
        result.combined = Image(w, h);
        result.rays_cast = static_cast<long long>(w) * h;
        const std::size_t plane_bytes = std::size_t(w) * std::size_t(h) * 3 * sizeof(float);
        for (int l = 0; l < channels; ++l)
            s.queue.enqueueReadBuffer(s.channel_images, CL_FALSE, plane_bytes * std::size_t(l), plane_bytes,
                                      result.channels[l].rgb.data());
        s.queue.enqueueReadBuffer(s.combined_image, CL_TRUE, 0, plane_bytes, result.combined.rgb.data());
        s.times.kernel_ms += kernelMs(event);
        return result;
        };

        s.times.kernel_ms = 0;
        const std::array<float, 3> eye{setup.camera.eye[0], setup.camera.eye[1], setup.camera.eye[2]};
        if (cached) s.cache->prefill(eye);
        RenderResult result = castFrame();
        if (cached) {
            // Each pass loads the bricks the one before wanted and missed; the last pass's
            // loads serve the next frame.
            BrickCacheStats& stats = s.cache->stats();
            stats.passes = 1;
            for (;;) {
                const std::size_t loaded = s.cache->update(eye);
                spdlog::debug("brick cache, pass {}: {} bricks wanted, {} missed, {} loaded, {} of {} slots in use",
                              stats.passes, stats.wanted, stats.missed, loaded, stats.resident, stats.slots);
                if (loaded == 0 || stats.passes >= s.options.brick_cache_passes) break;
                result = castFrame();
                ++stats.passes;
            }
        }
        s.times.frame_ms = msSince(start);
        s.times.cast_ms = msSince(cast_start);
        spdlog::debug("frame {}x{}, {} kernel, levels {} to {} reached{}: classify {:.1f} ms{}, kernel {:.1f} ms, "
                      "frame {:.1f} ms",
                      w, h, rayKernelName(s.kernel_kind), s.times.first_level, s.times.levels_reached - 1,
                      s.frame_params.frame_level > 0 ? " (cast as one level)" : "", s.times.classify_ms,
                      s.times.classification_deferred ? " (deferred: cast without empty-space skipping)" : "",
                      s.times.kernel_ms, s.times.frame_ms);
        return result;
    } catch (const cl::Error& e) {
        throw Error(describeClError(e, "rendering on " + s.device.name));
    }
}

void OpenClRenderer::setAccelerations(unsigned accelerations) { state_->options.accelerations = accelerations; }
const DeviceInfo& OpenClRenderer::device() const { return state_->device; }
RayKernel OpenClRenderer::kernel() const { return state_->kernel_kind; }
int OpenClRenderer::raysPerWorkItem() const { return state_->lanes; }
double OpenClRenderer::programBuildMs() const { return state_->build_ms; }
bool OpenClRenderer::programFromCache() const { return state_->from_cache; }
int OpenClRenderer::finestLevel() const { return state_->first_level; }
const BrickCacheStats* OpenClRenderer::brickCache() const {
    return state_->last_frame_cached ? &state_->cache->stats() : nullptr;
}
void OpenClRenderer::forgetCachedBricks() {
    if (state_->cache) state_->cache->clear();
}
const FrameTimes& OpenClRenderer::lastFrame() const { return state_->times; }

void OpenClRenderer::allowReleasingVoxels(Volume& volume) {
    if (&volume != &state_->volume) throw Error("internal: allowReleasingVoxels was given another volume than the renderer's");
    state_->releasable = &volume;
}
void OpenClRenderer::useStoredLevels(std::shared_ptr<const StoredPyramid> levels) {
    State& s = *state_;
    if (levels == s.options.stored_levels) return;
    s.options.stored_levels = std::move(levels);
    // Coarser levels made from the old ones are set up again (with them, the next frame's).
    if (s.pyramid) s.levels_requested = 0;
}
bool OpenClRenderer::voxelsReleased() const { return state_->voxels_released; }
void OpenClRenderer::restoreVoxels() { state_->restoreVoxels(); }

}  // namespace tinviz
