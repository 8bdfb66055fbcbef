// The level-of-detail pyramid: separable 3-tap reductions along the halved axes.
#include "host/accel/pyramid.h"

#include <algorithm>
#include <thread>

namespace tinviz {

namespace {

bool halvesZ(const std::array<int, 3>& size, const std::array<double, 3>& spacing) {
    // z is halved only where its spacing is not already coarser than x's and y's.
    return size[2] > 2 && spacing[2] <= std::max(spacing[0], spacing[1]);
}

int halved(int n) { return n < 3 ? n : n / 2 + 1; }  // covers the fine box: 2·(n' − 1) >= n − 1

// One axis of the reduction: out[i] = reduce(in[2i−1], in[2i], in[2i+1]) (indices clamped),
// for every line along `axis` of a grid of `size` (x fastest). Values are kept ×4 per averaged
// axis (the tent's weights 1, 2, 1), so the sums stay exact until the final rounding.
template <LodReduction R>
std::vector<std::uint32_t> reduceAxis(const std::vector<std::uint32_t>& in, const std::array<int, 3>& size, int axis,
                                      std::array<int, 3>& out_size) {
    out_size = size;
    const int n = size[axis], m = halved(n);
    out_size[axis] = m;
    const std::size_t count = std::size_t(out_size[0]) * std::size_t(out_size[1]) * std::size_t(out_size[2]);
    std::vector<std::uint32_t> out(count);
    const std::size_t stride_in = axis == 0 ? 1 : axis == 1 ? std::size_t(size[0]) : std::size_t(size[0]) * std::size_t(size[1]);
    const std::size_t stride_out =
        axis == 0 ? 1 : axis == 1 ? std::size_t(out_size[0]) : std::size_t(out_size[0]) * std::size_t(out_size[1]);
    // Lines: every combination of the other two axes' indices.
    const int a1 = axis == 0 ? 1 : 0, a2 = axis == 2 ? 1 : 2;
    const auto index = [](const std::array<int, 3>& s, int x, int y, int z) {
        return (std::size_t(z) * std::size_t(s[1]) + std::size_t(y)) * std::size_t(s[0]) + std::size_t(x);
    };
    for (int j2 = 0; j2 < size[a2]; ++j2)
        for (int j1 = 0; j1 < size[a1]; ++j1) {
            std::array<int, 3> c{0, 0, 0};
            c[a1] = j1;
            c[a2] = j2;
            const std::uint32_t* src = in.data() + index(size, c[0], c[1], c[2]);
            std::uint32_t* dst = out.data() + index(out_size, c[0], c[1], c[2]);
            for (int i = 0; i < m; ++i) {
                const int centre = std::min(2 * i, n - 1);
                const std::uint32_t a = src[std::size_t(std::max(centre - 1, 0)) * stride_in];
                const std::uint32_t b = src[std::size_t(centre) * stride_in];
                const std::uint32_t d = src[std::size_t(std::min(centre + 1, n - 1)) * stride_in];
                dst[std::size_t(i) * stride_out] = R == LodReduction::Max ? std::max({a, b, d}) : a + 2 * b + d;
            }
        }
    return out;
}

template <LodReduction R>
std::vector<std::uint16_t> coarsenChannel(const Volume& volume, int channel, bool halve_z) {
    const auto& voxels = volume.channels[std::size_t(channel)].voxels;
    std::vector<std::uint32_t> data(voxels.begin(), voxels.end());
    std::array<int, 3> size = volume.size, out_size{};
    int averaged_axes = 0;
    for (int axis = 0; axis < 3; ++axis) {
        if (axis == 2 && !halve_z) continue;
        if (size[axis] < 3) continue;  // halved() keeps it; nothing to reduce
        data = reduceAxis<R>(data, size, axis, out_size);
        size = out_size;
        ++averaged_axes;
    }
    std::vector<std::uint16_t> result(data.size());
    if (R == LodReduction::Max) {
        std::copy(data.begin(), data.end(), result.begin());
    } else {
        const int shift = 2 * averaged_axes;  // the weights sum to 4 per axis
        const std::uint32_t half = shift > 0 ? 1u << (shift - 1) : 0u;
        for (std::size_t i = 0; i < data.size(); ++i) result[i] = std::uint16_t((data[i] + half) >> shift);
    }
    return result;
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

Volume coarsenVolume(const Volume& volume, const std::vector<LodReduction>& reductions) {
    Volume out;
    out.size = coarserSize(volume.size, volume.spacing_um);
    out.spacing_um = coarserSpacing(volume.size, volume.spacing_um);
    out.sample_type = volume.sample_type;
    out.channels.resize(volume.channels.size());
    const bool halve_z = halvesZ(volume.size, volume.spacing_um);
    // One thread per channel: the channels are independent and each pass streams memory.
    std::vector<std::thread> workers;
    for (std::size_t l = 0; l < volume.channels.size(); ++l) {
        out.channels[l].name = volume.channels[l].name;
        out.channels[l].source = volume.channels[l].source;
        const LodReduction r = l < reductions.size() ? reductions[l] : LodReduction::Average;
        workers.emplace_back([&, l, r] {
            out.channels[l].voxels = r == LodReduction::Max ? coarsenChannel<LodReduction::Max>(volume, int(l), halve_z)
                                                            : coarsenChannel<LodReduction::Average>(volume, int(l), halve_z);
        });
    }
    for (auto& w : workers) w.join();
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

LodPyramid::LodPyramid(const Volume& volume, int levels, const std::vector<LodReduction>& reductions)
    : base_(volume), reductions_(reductions) {
    levels = std::clamp(levels, 1, lodLevelCount(volume.size));
    for (int l = 1; l < levels; ++l) coarse_.push_back(coarsenVolume(l == 1 ? volume : coarse_.back(), reductions));
}

}  // namespace tinviz
