// The level-of-detail pyramid: separable 3-tap reductions along the halved axes.
#include "host/accel/pyramid.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "host/error.h"
#include "host/parallel_tasks.h"

namespace tinviz {

namespace {

bool halvesZ(const std::array<int, 3>& size, const std::array<double, 3>& spacing) {
    // z is halved only where its spacing is not already coarser than x's and y's.
    return size[2] > 2 && spacing[2] <= std::max(spacing[0], spacing[1]);
}

int halved(int n) { return n < 3 ? n : n / 2 + 1; }  // covers the fine box: 2·(n' − 1) >= n − 1

// The taps of output index i along an axis of n samples: in[2i−1], in[2i], in[2i+1] with
// weights 1, 2, 1 (indices clamped), or in[i] alone where the axis is not reduced.
struct Taps {
    int count = 1;
    int index[3] = {0, 0, 0};
    std::uint32_t weight[3] = {1, 1, 1};
};

Taps tapsOf(int i, int n, bool reduced) {
    Taps t;
    if (!reduced) {
        t.index[0] = i;
        return t;
    }
    const int centre = std::min(2 * i, n - 1);
    t.count = 3;
    t.index[0] = std::max(centre - 1, 0);
    t.index[1] = centre;
    t.index[2] = std::min(centre + 1, n - 1);
    t.weight[1] = 2;
    return t;
}

// One output section k of a channel: out(i, j, k) = reduce over the taps of i, j and k of
// in(x, y, z), the tent's weights multiplied (1, 2, 1 per reduced axis, so the sums stay exact
// integers until the final rounding) or the maximum. Each output row first combines its input
// rows (over the y and z taps) into one 32-bit row, in the cache, then reduces along x: the same
// integers as reducing x, y and z in turn over whole-volume 32-bit copies, which took 1.3 GB of
// scratch and 6 s of CPU for a 629 MB stack.
template <LodReduction R>
void coarsenSection(const std::vector<std::uint16_t>& in, const std::array<int, 3>& size, const std::array<bool, 3>& reduced,
                    const std::array<int, 3>& out_size, const std::vector<Taps>& tx, int k, std::vector<std::uint32_t>& row,
                    std::uint16_t* out) {
    const std::size_t nx = std::size_t(size[0]), ny = std::size_t(size[1]);
    const int averaged_axes = int(reduced[0]) + int(reduced[1]) + int(reduced[2]);
    const int shift = 2 * averaged_axes;  // the weights sum to 4 per averaged axis
    const std::uint32_t half = shift > 0 ? 1u << (shift - 1) : 0u;
    const Taps tz = tapsOf(k, size[2], reduced[2]);
    row.resize(nx);
    for (int j = 0; j < out_size[1]; ++j) {
        const Taps ty = tapsOf(j, size[1], reduced[1]);
        std::fill(row.begin(), row.end(), 0u);
        std::uint32_t* r = row.data();
        for (int a = 0; a < tz.count; ++a)
            for (int b = 0; b < ty.count; ++b) {
                const std::uint16_t* src = in.data() + (std::size_t(tz.index[a]) * ny + std::size_t(ty.index[b])) * nx;
                const std::uint32_t w = tz.weight[a] * ty.weight[b];
                if (R == LodReduction::Max)
                    for (std::size_t x = 0; x < nx; ++x) r[x] = std::max(r[x], std::uint32_t(src[x]));
                else
                    for (std::size_t x = 0; x < nx; ++x) r[x] += w * src[x];
            }
        std::uint16_t* dst = out + std::size_t(j) * std::size_t(out_size[0]);
        for (int i = 0; i < out_size[0]; ++i) {
            const Taps& t = tx[std::size_t(i)];
            std::uint32_t v = 0;
            for (int c = 0; c < t.count; ++c)
                v = R == LodReduction::Max ? std::max(v, r[t.index[c]]) : v + t.weight[c] * r[t.index[c]];
            dst[i] = R == LodReduction::Max ? std::uint16_t(v) : std::uint16_t((v + half) >> shift);
        }
    }
}

}  // namespace

std::array<int, 3> coarserSize(const std::array<int, 3>& size, const std::array<double, 3>& spacing_um) {
    return {halved(size[0]), halved(size[1]), halvesZ(size, spacing_um) ? halved(size[2]) : size[2]};
}

std::array<double, 3> coarserSpacing(const std::array<int, 3>& size, const std::array<double, 3>& spacing_um) {
    return {size[0] < 3 ? spacing_um[0] : 2 * spacing_um[0], size[1] < 3 ? spacing_um[1] : 2 * spacing_um[1],
            halvesZ(size, spacing_um) ? 2 * spacing_um[2] : spacing_um[2]};
}

int lodLevelCount(const std::array<int, 3>& size) {
    int levels = 1;
    int x = size[0], y = size[1];
    while (levels < TZ_MAX_LOD_LEVELS && halved(x) >= 4 && halved(y) >= 4 && halved(x) < x && halved(y) < y) {
        x = halved(x);
        y = halved(y);
        ++levels;
    }
    return levels;
}

int lodLevelsReached(const TzRenderParams& params, const TzCamera& camera, int levels) {
    double farthest = 0;
    for (int corner = 0; corner < 8; ++corner) {
        double d2 = 0;
        for (int a = 0; a < 3; ++a) {
            const double at = (corner >> a & 1) ? double(params.size[a] - 1) * double(params.spacing_um[a]) : 0.0;
            d2 += (at - double(camera.eye[a])) * (at - double(camera.eye[a]));
        }
        farthest = std::max(farthest, std::sqrt(d2));
    }
    // The kernels round in float: a sample's t and a level's start may each be off by a few
    // units in the last place, and a ray's last sample may lie a step past its exit.
    const double reach = farthest * (1 + 1e-4) + 2.0 * double(params.step_um);
    const double theta = double(tz_pixel_angle(&camera));
    int reached = 1;
    while (reached < levels && double(params.lod_scale_um) * double(1 << reached) / theta <= reach) ++reached;
    return reached;
}

int lodFirstLevel(const TzRenderParams& params, const TzCamera& camera, int levels) {
    double d2 = 0;
    for (int a = 0; a < 3; ++a) {
        const double high = double(params.size[a] - 1) * double(params.spacing_um[a]);
        const double nearest = std::clamp(double(camera.eye[a]), 0.0, high);
        d2 += (nearest - double(camera.eye[a])) * (nearest - double(camera.eye[a]));
    }
    // Rays begin at the box's entry (later with jitter or clipping), found in float: a level
    // counts as begun when its start, also rounded in float, lies a step and a relative 1e-4
    // nearer than the nearest point.
    const double nearest = std::sqrt(d2) * (1 - 1e-4) - double(params.step_um);
    const double theta = double(tz_pixel_angle(&camera));
    int first = 0;
    while (first + 1 < levels && double(params.lod_scale_um) * double(1 << (first + 1)) / theta * (1 + 1e-4) <= nearest)
        ++first;
    return first;
}

Volume coarsenVolume(const Volume& volume, const std::vector<LodReduction>& reductions,
                     const std::vector<bool>& skipped) {
    Volume out;
    out.size = coarserSize(volume.size, volume.spacing_um);
    out.spacing_um = coarserSpacing(volume.size, volume.spacing_um);
    out.sample_type = volume.sample_type;
    out.channels.resize(volume.channels.size());
    // An axis of fewer than 3 samples keeps its size (halved()): nothing to reduce along it.
    const std::array<bool, 3> reduced{volume.size[0] >= 3, volume.size[1] >= 3,
                                      halvesZ(volume.size, volume.spacing_um) && volume.size[2] >= 3};
    const std::size_t section = std::size_t(out.size[0]) * std::size_t(out.size[1]);
    for (std::size_t l = 0; l < volume.channels.size(); ++l) {
        out.channels[l].name = volume.channels[l].name;
        out.channels[l].source = volume.channels[l].source;
        out.channels[l].voxels.resize(section * std::size_t(out.size[2]));
    }
    // The x taps are the same for every row.
    std::vector<Taps> tx(static_cast<std::size_t>(out.size[0]));
    for (int i = 0; i < out.size[0]; ++i) tx[std::size_t(i)] = tapsOf(i, volume.size[0], reduced[0]);
    // Tasks are (channel, output section): they write disjoint sections.
    std::vector<std::size_t> built;
    for (std::size_t l = 0; l < volume.channels.size(); ++l)
        if (l >= skipped.size() || !skipped[l]) built.push_back(l);
    const std::size_t sections = std::size_t(out.size[2]);
    std::vector<std::vector<std::uint32_t>> rows(workerCount(built.size() * sections));
    parallelTasks(built.size() * sections, [&](std::size_t task, std::size_t worker) {
        const std::size_t l = built[task / sections];
        const int k = int(task % sections);
        const LodReduction r = l < reductions.size() ? reductions[l] : LodReduction::Average;
        std::uint16_t* dst = out.channels[l].voxels.data() + std::size_t(k) * section;
        if (r == LodReduction::Max)
            coarsenSection<LodReduction::Max>(volume.channels[l].voxels, volume.size, reduced, out.size, tx, k, rows[worker],
                                              dst);
        else
            coarsenSection<LodReduction::Average>(volume.channels[l].voxels, volume.size, reduced, out.size, tx, k,
                                                  rows[worker], dst);
    });
    return out;
}

std::vector<LodReduction> lodReductions(const RenderSetup& setup) {
    std::vector<LodReduction> reductions;
    for (int l = 0; l < setup.channel_count(); ++l)
        reductions.push_back(setup.params.channels[l].mode == TZ_MODE_MIP || setup.params.channels[l].mode == TZ_MODE_ISO
                                 ? LodReduction::Max
                                 : LodReduction::Average);
    return reductions;
}

std::optional<std::string> storedLevelMismatch(const StoredPyramid& stored, std::size_t l, const Volume& volume,
                                               const std::array<int, 3>& size, const std::array<double, 3>& spacing_um) {
    if (l >= stored.levels.size()) return fmt::format("the input stores levels 0 to {} only", stored.levels.size() - 1);
    const StoredLevel& base = stored.levels[0];
    const StoredLevel& level = stored.levels[l];
    for (std::size_t a = 0; a < 3; ++a) {
        const char axis = "xyz"[a];
        if (base.size[a] != std::uint64_t(volume.size[a]))
            return fmt::format("its level 0 has {} voxels along {}, the volume {}", base.size[a], axis, volume.size[a]);
        if (size[a] == 1 && level.size[a] == 1) continue;  // a flat axis: no spacing to match
        // In level 0's voxels: how far apart the level's voxels lie and where its first one is.
        if (!(base.spacing_um[a] > 0) || !(level.spacing_um[a] > 0))
            return fmt::format("no spacing along {}", axis);
        const double factor = spacing_um[a] / volume.spacing_um[a];
        const double stored_factor = level.spacing_um[a] / base.spacing_um[a];
        if (std::abs(stored_factor - factor) > 1e-4 * factor)
            return fmt::format("its voxels lie {:g} of level 0's apart along {}, the pyramid's {:g}", stored_factor, axis,
                               factor);
        const double offset = (level.translation_um[a] - base.translation_um[a]) / base.spacing_um[a];
        if (std::abs(offset) > 1e-3)
            return fmt::format("its first voxel lies {:g} of level 0's voxels from level 0's along {}", offset, axis);
        const bool last_past_box = double(size[a] - 1) * factor > double(volume.size[a] - 1) + 1e-6;
        if (level.size[a] != std::uint64_t(size[a]) && !(last_past_box && level.size[a] + 1 == std::uint64_t(size[a])))
            return fmt::format("{} voxels along {}, the pyramid's level {}", level.size[a], axis, size[a]);
    }
    return std::nullopt;
}

namespace {

// Where the stored level held one fewer voxel along an axis than `level` (storedLevelMismatch),
// channel c's last one is repeated: `stored` is the stored level's size.
void repeatStoredEdges(const std::array<std::uint64_t, 3>& stored, int c, Volume& level) {
    auto& voxels = level.channels[std::size_t(c)].voxels;
    const auto [nx, ny, nz] = level.size;
    const int sx = int(stored[0]), sy = int(stored[1]), sz = int(stored[2]);
    const std::size_t section = std::size_t(nx) * std::size_t(ny);
    for (int z = 0; z < sz; ++z)
        for (int y = 0; y < sy; ++y) {
            std::uint16_t* row = voxels.data() + std::size_t(z) * section + std::size_t(y) * std::size_t(nx);
            std::fill(row + sx, row + nx, row[sx - 1]);
        }
    for (int z = 0; z < sz; ++z)
        for (int y = sy; y < ny; ++y)
            std::copy_n(voxels.data() + std::size_t(z) * section + std::size_t(sy - 1) * std::size_t(nx), nx,
                        voxels.data() + std::size_t(z) * section + std::size_t(y) * std::size_t(nx));
    for (int z = sz; z < nz; ++z)
        std::copy_n(voxels.data() + std::size_t(sz - 1) * section, section, voxels.data() + std::size_t(z) * section);
}

}  // namespace

LodPyramid::LodPyramid(const Volume& volume, int levels, const std::vector<LodReduction>& reductions,
                       const StoredPyramid* stored)
    : base_(volume), reductions_(reductions) {
    levels = std::clamp(levels, 1, lodLevelCount(volume.size));
    const std::size_t channels = volume.channels.size();
    bool unreadable = false;  // a stored level failed: the rest are built (one warning)
    for (int l = 1; l < levels; ++l) {
        const Volume& finer = l == 1 ? volume : coarse_.back();
        // The averaged channels the stored level may stand for.
        std::vector<bool> take(channels, false);
        bool any = false;
        if (stored && stored->reader && !unreadable) {
            for (std::size_t c = 0; c < channels; ++c) {
                take[c] = (c >= reductions.size() || reductions[c] == LodReduction::Average) && c < stored->channels.size() &&
                          stored->channels[c];
                any = any || take[c];
            }
            if (any) {
                const auto size = coarserSize(finer.size, finer.spacing_um);
                const auto spacing = coarserSpacing(finer.size, finer.spacing_um);
                if (const auto mismatch = storedLevelMismatch(*stored, std::size_t(l), volume, size, spacing)) {
                    spdlog::debug("set-up: pyramid level {} built: the input's level {} does not fit ({})", l, l, *mismatch);
                    any = false;
                }
            }
        }
        // The level: the channels not taken built from the finer level, the rest read into it.
        if (!any) std::fill(take.begin(), take.end(), false);
        Volume level = coarsenVolume(finer, reductions, take);
        if (any) {
            try {
                stored->reader->readInto(std::size_t(l), level, take);
                for (std::size_t c = 0; c < channels; ++c)
                    if (take[c]) repeatStoredEdges(stored->levels[std::size_t(l)].size, int(c), level);
                spdlog::debug("set-up: pyramid level {} read from the input's level \"{}\"", l, stored->levels[std::size_t(l)].path);
            } catch (const Error& error) {
                spdlog::warn("{}; building the pyramid from level {} on instead", error.what(), l);
                unreadable = true;
                std::fill(take.begin(), take.end(), false);
                level = coarsenVolume(finer, reductions);
            }
        }
        coarse_.push_back(std::move(level));
        from_store_.push_back(std::move(take));
    }
}

bool LodPyramid::fromStore(int l, int c) const {
    return l > 0 && l <= int(from_store_.size()) && c >= 0 && std::size_t(c) < from_store_[std::size_t(l - 1)].size() &&
           from_store_[std::size_t(l - 1)][std::size_t(c)];
}

}  // namespace tinviz
