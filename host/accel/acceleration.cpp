// The acceleration encodings of METHOD §6: bricked addressing (E9), homogeneous-cell flags,
// occupancy under the current classification, and the empty-space distance field.
#include "host/accel/acceleration.h"
#include "host/accel/reachable_entries.h"

#include <algorithm>
#include <cmath>
#include <atomic>
#include <cstring>
#include <limits>
#include <memory>
#include <numeric>
#include <span>
#include <optional>
#include <string>

#include "host/error.h"
#include "host/parallel_tasks.h"

namespace tinviz {

namespace {

int roundUp(int n, int multiple) { return (n + multiple - 1) / multiple * multiple; }

CellGrid cellGridOf(const Volume& volume) {
    CellGrid grid;
    for (int a = 0; a < 3; ++a) grid.cells[a] = std::max(volume.size[a] - 1, 0);
    return grid;
}

// Calls fn(k, j, min, max) for every row j of every layer k of cells (·, j, k), k0 <= k < k1,
// in order, where min[i] and max[i] are the smallest and largest of cell (i, j, k)'s 8 vertex
// values in one channel. Row by row the four vertex rows a cell row spans are reduced across
// y and z first, then pairs along x: everything a row needs stays in the first-level cache.
template <class Fn>
void forEachCellRow(const VoxelRows& voxels, int channel, int k0, int k1, Fn&& fn) {
    const Volume& volume = voxels.shape();
    const int nx = volume.size[0], ny = volume.size[1], nz = volume.size[2];
    const int cx = nx - 1, cy = ny - 1, cz = nz - 1;
    if (cx <= 0 || cy <= 0 || cz <= 0 || k0 >= k1) return;
    std::vector<std::uint16_t> across_min(static_cast<std::size_t>(nx)), across_max(static_cast<std::size_t>(nx));
    std::vector<std::uint16_t> cell_min(static_cast<std::size_t>(cx)), cell_max(static_cast<std::size_t>(cx));
    // Where rows are gathered from bricks: row j + 1 of a layer is row j of the next cell row,
    // so each is gathered once per layer (four buffers, two of them swapped in per row).
    std::vector<std::uint16_t> scratch(4 * static_cast<std::size_t>(nx));
    for (int k = k0; k < std::min(k1, cz); ++k) {
        std::uint16_t* s00 = scratch.data();
        std::uint16_t* s01 = s00 + nx;
        std::uint16_t* s10 = s01 + nx;
        std::uint16_t* s11 = s10 + nx;
        const std::uint16_t* r00 = voxels.row(channel, 0, k, s00);
        const std::uint16_t* r01 = voxels.row(channel, 0, k + 1, s01);
        for (int j = 0; j < cy; ++j) {
            const std::uint16_t* r10 = voxels.row(channel, j + 1, k, s10);
            const std::uint16_t* r11 = voxels.row(channel, j + 1, k + 1, s11);
            for (int i = 0; i < nx; ++i) {
                across_min[std::size_t(i)] = std::min(std::min(r00[i], r10[i]), std::min(r01[i], r11[i]));
                across_max[std::size_t(i)] = std::max(std::max(r00[i], r10[i]), std::max(r01[i], r11[i]));
            }
            for (int i = 0; i < cx; ++i) {
                cell_min[std::size_t(i)] = std::min(across_min[std::size_t(i)], across_min[std::size_t(i) + 1]);
                cell_max[std::size_t(i)] = std::max(across_max[std::size_t(i)], across_max[std::size_t(i) + 1]);
            }
            fn(k, j, cell_min.data(), cell_max.data());
            std::swap(s00, s10);
            std::swap(s01, s11);
            r00 = r10;
            r01 = r11;
        }
    }
}

// Runs fn(k0, k1) over ranges of cell layers on several threads (a few layers each: tasks
// that are not too small, and enough of them to share out evenly).
template <class Fn>
void forLayerRanges(const Volume& volume, Fn&& fn) {
    const int layers = std::max(volume.size[2] - 1, 0);
    const int per_task = std::max(1, layers / int(4 * workerCount(std::size_t(layers))));
    const std::size_t tasks = std::size_t((layers + per_task - 1) / per_task);
    parallelTasks(tasks, [&](std::size_t task, std::size_t) {
        const int k0 = int(task) * per_task;
        fn(k0, std::min(layers, k0 + per_task));
    });
}

// The largest value of a channel (0 when empty), on several threads.
std::uint16_t maxValue(const std::vector<std::uint16_t>& voxels) {
    constexpr std::size_t chunk = std::size_t(1) << 22;
    const std::size_t tasks = (voxels.size() + chunk - 1) / chunk;
    std::vector<std::uint16_t> maxima(tasks, 0);
    parallelTasks(tasks, [&](std::size_t task, std::size_t) {
        const auto begin = voxels.begin() + std::ptrdiff_t(task * chunk);
        const auto end = voxels.begin() + std::ptrdiff_t(std::min(voxels.size(), (task + 1) * chunk));
        maxima[task] = *std::max_element(begin, end);
    });
    return maxima.empty() ? 0 : *std::max_element(maxima.begin(), maxima.end());
}

void checkSetup(const Volume& volume, const RenderSetup& setup) {
    const int channels = setup.channel_count();
    if (channels < 0 || channels > TZ_MAX_CHANNELS || channels > int(volume.channels.size()))
        throw Error("occupiedCells: the setup has " + std::to_string(channels) +
                    " channels, the volume " + std::to_string(volume.channels.size()));
    for (int l = 0; l < channels; ++l) {
        const TzChannelParams& ch = setup.params.channels[l];
        if (ch.lut_size < 2 || ch.lut_offset < 0 ||
            std::size_t(ch.lut_offset) + std::size_t(ch.lut_size) > setup.tables.size())
            throw Error("occupiedCells: channel " + std::to_string(l) +
                        "'s lookup table lies outside the setup's tables");
    }
}

// FH lower envelope of the parabolas w·(p − q)² + f(q) over one line of m samples:
// d(p) = min_q w·(p − q)² + f(q), with f(q) at f[q·step] and d(p) written to d[p·step].
// Samples with f = ∞ contribute no parabola. v, h and z are scratch of m, m and m + 1 entries.
void lowerEnvelope(const double* f, double* d, int m, std::size_t step, double w, int* v, double* z,
                   double* h) {
    constexpr double inf = std::numeric_limits<double>::infinity();
    // Lines of one value: all 0 (inside the dilated set, most lines of a dense stack) or all
    // ∞ (no site). The envelope below gives exactly this for them (every breakpoint of equal
    // parabolas is (q + r)/2, exact), without the m divisions.
    const double first = f[0];
    if (first == 0.0 || first == inf) {
        int p = 1;
        while (p < m && f[std::size_t(p) * step] == first) ++p;
        if (p == m) {
            for (p = 0; p < m; ++p) d[std::size_t(p) * step] = first;
            return;
        }
    }
    const double inv_2w = 0.5 / w;
    int k = -1;
    for (int q = 0; q < m; ++q) {
        const double fq = f[std::size_t(q) * step];
        if (fq == inf) continue;
        h[q] = fq * inv_2w + 0.5 * double(q) * double(q);  // the parabola's height over 2w, plus q²/2
        if (k < 0) {
            k = 0;
            v[0] = q;
            z[0] = -inf;
            continue;
        }
        double s;
        for (;;) {
            const int r = v[k];
            // Where parabola q starts to lie below parabola r.
            s = (h[q] - h[r]) / double(q - r);
            if (k > 0 && s <= z[k]) {
                --k;  // parabola r is nowhere the lowest
                continue;
            }
            break;
        }
        ++k;
        v[k] = q;
        z[k] = s;
    }
    if (k < 0) {
        for (int p = 0; p < m; ++p) d[std::size_t(p) * step] = inf;
        return;
    }
    z[k + 1] = inf;
    int j = 0;
    for (int p = 0; p < m; ++p) {
        while (z[j + 1] < double(p)) ++j;
        const double dp = double(p - v[j]);
        d[std::size_t(p) * step] = w * dp * dp + f[std::size_t(v[j]) * step];
    }
}

// The distance transform's first pass, along x, for one slice k: per cell the distance in
// cells to the nearest cell of the dilated occupied set in its row, kNoSite where the row has
// none. The 3×3×3 dilation is folded in: rows are ORed with their neighbours along y and z,
// and the dilation along x is the −1 (the nearest cell within one of a site is one nearer).
// On a set of sites (f = 0 or ∞) the lower envelope of the x pass is exactly the nearest site
// (every breakpoint (q + r)/2 is exact in doubles), so w·dx·dx reproduces its values.
constexpr std::uint16_t kNoSite = 0xffff;

// The y and z passes work on blocks of kBlock neighbouring x; the x pass stores its distances
// block by block, [block][k][j][x within the block], so that a block's are one contiguous run
// (read in place, a block's values would be 16 bytes every row, a cache line and a page for
// every few of them).
constexpr int kBlock = 8;

std::size_t blockedIndex(const CellGrid& grid, int i, int j, int k) {
    const std::size_t block = std::size_t(i / kBlock);
    return ((block * std::size_t(grid.cells[2]) + std::size_t(k)) * std::size_t(grid.cells[1]) + std::size_t(j)) *
               kBlock +
           std::size_t(i % kBlock);
}

// Returns how many of the slice's cells lie outside the dilated set (a distance above 0).
std::size_t nearestAlongX(std::span<const std::uint8_t> occupied, const CellGrid& grid, int k,
                          std::vector<std::uint8_t>& across_z, std::vector<std::uint8_t>& row,
                          std::vector<std::uint16_t>& out, std::uint16_t* dx_blocked) {
    std::size_t outside = 0;
    const int nx = grid.cells[0], ny = grid.cells[1], nz = grid.cells[2];
    const std::size_t slice = std::size_t(nx) * std::size_t(ny);
    const std::uint8_t* here = occupied.data() + std::size_t(k) * slice;
    const std::uint8_t* below = k > 0 ? here - slice : here;
    const std::uint8_t* above = k + 1 < nz ? here + slice : here;
    for (std::size_t c = 0; c < slice; ++c) across_z[c] = std::uint8_t(here[c] | below[c] | above[c]);
    for (int j = 0; j < ny; ++j) {
        const std::uint8_t* mid = across_z.data() + std::size_t(j) * std::size_t(nx);
        const std::uint8_t* before = j > 0 ? mid - nx : mid;
        const std::uint8_t* after = j + 1 < ny ? mid + nx : mid;
        for (int i = 0; i < nx; ++i) row[std::size_t(i)] = std::uint8_t(mid[i] | before[i] | after[i]);
        // Distance to the nearest site of the row (not yet dilated along x), minus one (the
        // dilation): 0 at sites, and along each run of non-sites from its ends. Runs are found
        // with memchr, so a dense row (most rows of a dense stack: a few short runs) costs a
        // scan at memory speed, not two passes carrying the last site from cell to cell.
        std::fill(out.begin(), out.end(), std::uint16_t(0));
        constexpr int far = std::numeric_limits<int>::max() / 2;
        const std::uint8_t* sites = row.data();
        const std::size_t n = row.size();  // nx
        for (std::size_t a = 0; a < n;) {
            const void* hole = std::memchr(sites + a, 0, n - a);
            if (hole == nullptr) break;
            a = std::size_t(static_cast<const std::uint8_t*>(hole) - sites);
            std::size_t b = a;
            while (b < n && sites[b] == 0) ++b;  // the run [a, b); sites at a − 1 and b if inside
            for (std::size_t c = a; c < b; ++c) {
                const int left = a > 0 ? int(c - a + 1) : far, right = b < n ? int(b - c) : far;
                const int nearest = std::min(left, right);
                out[c] = nearest >= int(kNoSite) ? kNoSite : std::uint16_t(std::max(nearest - 1, 0));
                outside += out[c] != 0;
            }
            a = b;
        }
        // Into the blocks; the last block's columns past nx read "no site".
        for (int x0 = 0; x0 < nx; x0 += kBlock) {
            std::uint16_t* to = dx_blocked + blockedIndex(grid, x0, j, k);
            const int width = std::min(kBlock, nx - x0);
            std::copy_n(out.data() + x0, width, to);
            std::fill(to + width, to + kBlock, kNoSite);
        }
    }
    return outside;
}

// The distance field where almost every cell lies in the dilated set (a stack whose fog or
// tissue fills it): the few cells outside it are computed one by one from the x pass's
// distances, as min over rows (j', k') of wz·dk·dk + (wy·dj·dj + (wx·dx·dx + 0.0)), the values
// the y and z passes' envelopes take their minimum of, written in the same order. Rows are
// searched ring by ring around the cell until no farther row can come nearer. `field` arrives
// all 0 (every cell inside), and only the cells outside are written. Returns false
// (field untouched) when a cell's search would reach past kMaxRadius rows, or all searches
// together past a quarter as many rows as the grid has cells: then the separable passes are
// cheaper.
constexpr int kMaxRadius = 64;
bool distanceFieldOfFewOutside(const std::uint16_t* dx, const CellGrid& grid, const std::array<double, 3>& w,
                               double unit_um, const std::vector<std::size_t>& outside_per_slice,
                               std::span<std::uint8_t> field) {
    const int nx = grid.cells[0], ny = grid.cells[1], nz = grid.cells[2];
    // The cells outside, slice by slice in parallel, each slice at its place in the list.
    std::vector<std::size_t> first(std::size_t(nz) + 1, 0);
    for (int k = 0; k < nz; ++k) first[std::size_t(k) + 1] = first[std::size_t(k)] + outside_per_slice[std::size_t(k)];
    std::vector<std::array<int, 3>> cells(first.back());
    parallelTasks(std::size_t(nz), [&](std::size_t k, std::size_t) {
        std::size_t n = first[k];
        for (int j = 0; j < ny; ++j)
            for (int x0 = 0; x0 < nx; x0 += kBlock) {
                const std::uint16_t* row = dx + blockedIndex(grid, x0, j, int(k));
                for (int b = 0; b < std::min(kBlock, nx - x0); ++b)
                    if (row[b] != 0) cells[n++] = {x0 + b, j, int(k)};
            }
    });
    std::vector<std::uint8_t> values(cells.size());
    std::atomic<bool> too_far{false};
    std::atomic<std::size_t> rows_read{0};
    const std::size_t rows_allowed = grid.count() / 4;
    const double nearest_step = std::min(w[1], w[2]);
    parallelTasks((cells.size() + 255) / 256, [&](std::size_t task, std::size_t) {
        for (std::size_t n = task * 256; n < std::min(cells.size(), task * 256 + 256) && !too_far; ++n) {
            const auto [i, j, k] = cells[n];
            double best = std::numeric_limits<double>::infinity();
            bool settled = false;
            std::size_t searched = 0;
            for (int r = 0; r <= kMaxRadius && !settled; ++r) {
                for (int dk = -r; dk <= r; ++dk) {
                    const int kk = k + dk;
                    if (kk < 0 || kk >= nz) continue;
                    // On the ring: every dj where |dk| = r, else only dj = ±r.
                    const int step = (dk == -r || dk == r) ? 1 : std::max(2 * r, 1);
                    for (int dj = -r; dj <= r; dj += step) {
                        const int jj = j + dj;
                        if (jj < 0 || jj >= ny) continue;
                        const std::uint16_t d = dx[blockedIndex(grid, i, jj, kk)];
                        ++searched;
                        if (d == kNoSite) continue;
                        const double dd = double(d), ddj = double(dj), ddk = double(dk);
                        const double along_x = w[0] * dd * dd + 0.0;
                        const double along_y = w[1] * ddj * ddj + along_x;
                        best = std::min(best, w[2] * ddk * ddk + along_y);
                    }
                }
                // Rows not yet searched lie at least r + 1 rows away along y or z.
                const double farther = nearest_step * double(r + 1) * double(r + 1);
                settled = best <= farther || std::sqrt(std::min(best, farther)) / unit_um >= 256.0;
            }
            if (!settled || rows_read.fetch_add(searched, std::memory_order_relaxed) + searched > rows_allowed) {
                too_far = true;
                return;
            }
            const double units = std::floor(std::sqrt(best) / unit_um);
            values[n] = units >= 255.0 ? std::uint8_t(255) : std::uint8_t(units);
        }
    });
    if (too_far) return false;
    for (std::size_t n = 0; n < cells.size(); ++n) field[grid.index(cells[n][0], cells[n][1], cells[n][2])] = values[n];
    return true;
}

}  // namespace

BrickLayout BrickLayout::make(const std::array<int, 3>& size, int brick_edge) {
    if (brick_edge < 1) throw Error("brick edge must be at least 1, got " + std::to_string(brick_edge));
    BrickLayout layout;
    layout.brick_edge = brick_edge;
    layout.size = size;
    for (int a = 0; a < 3; ++a) {
        if (size[a] < 0) throw Error("negative volume size " + std::to_string(size[a]));
        layout.padded_size[a] = roundUp(size[a], brick_edge);
    }
    if (layout.paddedVoxelCount() > std::size_t(std::numeric_limits<std::uint32_t>::max()) + 1)
        throw Error("volume too large for 32-bit bricked addresses");

    // E9, with the tables covering the padded extent so that padding voxels have addresses too.
    const std::size_t c = std::size_t(brick_edge), c3 = c * c * c;
    const std::size_t bricks_x = std::size_t(layout.padded_size[0]) / c;
    const std::size_t bricks_y = std::size_t(layout.padded_size[1]) / c;
    layout.g.resize(std::size_t(layout.padded_size[0]));
    layout.h.resize(std::size_t(layout.padded_size[1]));
    layout.i.resize(std::size_t(layout.padded_size[2]));
    for (std::size_t x = 0; x < layout.g.size(); ++x)
        layout.g[x] = std::uint32_t((x / c) * c3 + x % c);
    for (std::size_t y = 0; y < layout.h.size(); ++y)
        layout.h[y] = std::uint32_t((y / c) * bricks_x * c3 + (y % c) * c);
    for (std::size_t z = 0; z < layout.i.size(); ++z)
        layout.i[z] = std::uint32_t((z / c) * bricks_x * bricks_y * c3 + (z % c) * c * c);
    return layout;
}

std::size_t BrickLayout::paddedVoxelCount() const {
    return std::size_t(padded_size[0]) * std::size_t(padded_size[1]) * std::size_t(padded_size[2]);
}

VoxelRows::VoxelRows(const Volume& volume) : shape_(volume) {}

VoxelRows::VoxelRows(const Volume& shape, const BrickLayout& layout, const void* samples, std::size_t voxel_stride,
                     std::size_t channel_stride)
    : shape_(shape), layout_(&layout), samples_(samples), voxel_stride_(voxel_stride), channel_stride_(channel_stride) {
    if (layout.size != shape.size) throw Error("VoxelRows: the layout was made for another size");
}

namespace {
template <typename Sample>
void gatherRow(const Sample* samples, const BrickLayout& layout, std::size_t stride, int nx, int y, int z,
               std::uint16_t* out) {
    const std::uint32_t base = layout.h[std::size_t(y)] + layout.i[std::size_t(z)];
    for (int x = 0; x < nx; ++x) out[x] = samples[std::size_t(base + layout.g[std::size_t(x)]) * stride];
}

// The largest of every stride-th sample, on several threads.
template <typename Sample>
std::uint16_t maxOfEvery(const Sample* samples, std::size_t count, std::size_t stride) {
    constexpr std::size_t chunk = std::size_t(1) << 22;
    const std::size_t tasks = (count + chunk - 1) / chunk;
    std::vector<std::uint16_t> maxima(tasks, 0);
    parallelTasks(tasks, [&](std::size_t task, std::size_t) {
        Sample m = 0;
        for (std::size_t a = task * chunk; a < std::min(count, (task + 1) * chunk); ++a) m = std::max(m, samples[a * stride]);
        maxima[task] = m;
    });
    return maxima.empty() ? 0 : *std::max_element(maxima.begin(), maxima.end());
}
}  // namespace

const std::uint16_t* VoxelRows::row(int channel, int y, int z, std::uint16_t* scratch) const {
    if (!layout_) return shape_.channels[std::size_t(channel)].voxels.data() + shape_.index(0, y, z);
    const std::size_t first = std::size_t(channel) * channel_stride_;
    if (shape_.sample_type == SampleType::UInt8)
        gatherRow(static_cast<const std::uint8_t*>(samples_) + first, *layout_, voxel_stride_, shape_.size[0], y, z, scratch);
    else
        gatherRow(static_cast<const std::uint16_t*>(samples_) + first, *layout_, voxel_stride_, shape_.size[0], y, z, scratch);
    return scratch;
}

std::uint16_t VoxelRows::maxValue(int channel) const {
    if (!layout_) return tinviz::maxValue(shape_.channels[std::size_t(channel)].voxels);
    // Padding voxels are 0: they do not raise the maximum.
    const std::size_t first = std::size_t(channel) * channel_stride_, count = layout_->paddedVoxelCount();
    return shape_.sample_type == SampleType::UInt8
               ? maxOfEvery(static_cast<const std::uint8_t*>(samples_) + first, count, voxel_stride_)
               : maxOfEvery(static_cast<const std::uint16_t*>(samples_) + first, count, voxel_stride_);
}

std::vector<std::uint16_t> brickChannel(const Volume& volume, int channel, const BrickLayout& layout) {
    if (channel < 0 || channel >= int(volume.channels.size()))
        throw Error("brickChannel: no channel " + std::to_string(channel));
    if (layout.size != volume.size) throw Error("brickChannel: the layout was made for another size");
    std::vector<std::uint16_t> bricked(layout.paddedVoxelCount(), 0);
    for (int z = 0; z < volume.size[2]; ++z)
        for (int y = 0; y < volume.size[1]; ++y) brickRow(volume, channel, layout, y, z, bricked.data(), 1);
    return bricked;
}

std::vector<std::uint32_t> homogeneousCellFlags(const Volume& volume) { return homogeneousCellFlags(VoxelRows(volume)); }

std::vector<std::uint32_t> homogeneousCellFlags(const VoxelRows& voxels) {
    const Volume& volume = voxels.shape();
    const CellGrid grid = cellGridOf(volume);
    const std::size_t count = grid.count();
    // Start with every cell homogeneous and clear the cells where some channel varies.
    std::vector<std::uint32_t> flags((count + 31) / 32, 0xffffffffu);
    if (count % 32 != 0) flags.back() = (std::uint32_t(1) << (count % 32)) - 1;
    const std::size_t row = std::size_t(grid.cells[0]);
    forLayerRanges(volume, [&](int k0, int k1) {
        // A row's cells whose vertices differ (one byte each), then the same as bits in words
        // aligned to the flags' words: the comparison vectorises, and eight bytes become eight
        // bits in one multiplication (a branch per cell took twice the occupancy's time).
        std::vector<std::uint8_t> differs(row);
        std::vector<std::uint32_t> varies(row / 32 + 2);
        for (int l = 0; l < int(volume.channels.size()); ++l) {
            forEachCellRow(voxels, l, k0, k1, [&](int k, int j, const std::uint16_t* mn, const std::uint16_t* mx) {
                const std::size_t first = grid.index(0, j, k), n = row, offset = first % 32;
                std::uint8_t* __restrict d = differs.data();
                for (std::size_t c = 0; c < n; ++c) d[c] = mn[c] != mx[c];
                const std::size_t words = (offset + n + 31) / 32;
                std::fill_n(varies.begin(), words, 0u);
                const auto setBit = [&](std::size_t c) { varies[(offset + c) / 32] |= std::uint32_t(d[c]) << ((offset + c) % 32); };
                std::size_t c = 0;
                for (; c < n && (offset + c) % 8 != 0; ++c) setBit(c);
                for (; c + 8 <= n; c += 8) {
                    // Bytes of 0 or 1: byte i's bit lands at bit 56 + i of the product, and no
                    // two partial products meet (the classic byte-to-bit gather).
                    std::uint64_t bytes;
                    std::memcpy(&bytes, d + c, 8);
                    const std::uint32_t bits = std::uint32_t((bytes * 0x0102040810204080ull) >> 56);
                    varies[(offset + c) / 32] |= bits << ((offset + c) % 32);
                }
                for (; c < n; ++c) setBit(c);
                // A word at either end of a range of layers is shared with the neighbouring
                // range's thread: bits are cleared a word at a time, atomically.
                for (std::size_t w = 0; w < words; ++w)
                    if (varies[w])
                        std::atomic_ref<std::uint32_t>(flags[first / 32 + w]).fetch_and(~varies[w], std::memory_order_relaxed);
            });
        }
    });
    return flags;
}

std::vector<std::uint8_t> occupiedCells(const Volume& volume, const RenderSetup& setup) {
    return occupiedCells(VoxelRows(volume), setup);
}

std::vector<std::uint8_t> occupiedCells(const VoxelRows& voxels, const RenderSetup& setup) {
    std::vector<std::uint8_t> occupied(cellGridOf(voxels.shape()).count());
    occupiedCells(voxels, setup, occupied);
    return occupied;
}

void occupiedCells(const VoxelRows& voxels, const RenderSetup& setup, std::span<std::uint8_t> occupied) {
    const Volume& volume = voxels.shape();
    checkSetup(volume, setup);
    const CellGrid grid = cellGridOf(volume);
    if (occupied.size() != grid.count())
        throw Error("occupiedCells: " + std::to_string(occupied.size()) + " entries for " +
                    std::to_string(grid.count()) + " cells");
    std::fill(occupied.begin(), occupied.end(), std::uint8_t(0));
    const std::size_t row = std::size_t(grid.cells[0]);
    // Per channel what decides a cell: the iso value, or the reachable table entries.
    std::vector<std::optional<ReachableEntries>> entries(std::size_t(setup.channel_count()));
    for (int l = 0; l < setup.channel_count(); ++l) {
        const TzChannelParams& ch = setup.params.channels[l];
        if (ch.mode == TZ_MODE_ISO) continue;
        const float* table = setup.tables.data() + ch.lut_offset;
        entries[std::size_t(l)].emplace(ch, table, voxels.maxValue(l));
    }
    // Threads take ranges of layers, each channel in turn (a cell's byte gathers every channel's bit).
    forLayerRanges(volume, [&](int k0, int k1) {
        for (int l = 0; l < setup.channel_count(); ++l) {
            const TzChannelParams& ch = setup.params.channels[l];
            const std::uint8_t channel_bit = std::uint8_t(1u << l);
            if (ch.mode == TZ_MODE_ISO) {
                // An iso surface's first sample at or above the value lies in a cell whose largest
                // vertex reaches it; cells wholly below are skipped (and cannot hide a crossing:
                // the field is continuous, and a crossing's cell reaches the value).
                forEachCellRow(voxels, l, k0, k1, [&](int k, int j, const std::uint16_t*, const std::uint16_t* mx) {
                    std::uint8_t* out = occupied.data() + grid.index(0, j, k);
                    for (std::size_t c = 0; c < row; ++c)
                        out[c] = std::uint8_t(out[c] | (float(mx[c]) >= ch.iso_value ? channel_bit : 0));
                });
                continue;
            }
            // Composite, additive and MIP channels: where the opacity table may be non-zero (MIP
            // counts only the samples the table classifies as visible).
            const ReachableEntries& reach = *entries[std::size_t(l)];
            if (!reach.any()) continue;  // a fully transparent channel occupies nothing
            if (reach.hasThresholds()) {
                forEachCellRow(voxels, l, k0, k1, [&](int k, int j, const std::uint16_t* mn, const std::uint16_t* mx) {
                    // Locals and a restricted pointer: the byte stores could otherwise alias
                    // everything the loop reads, which keeps it scalar.
                    const std::uint16_t from = reach.from(), through = reach.through();
                    const std::uint8_t bit = channel_bit;
                    const std::size_t n = row;
                    std::uint8_t* __restrict out = occupied.data() + grid.index(0, j, k);
                    for (std::size_t c = 0; c < n; ++c)
                        out[c] = std::uint8_t(out[c] | ((mx[c] >= from) & (mn[c] <= through) ? bit : 0));
                });
                continue;
            }
            forEachCellRow(voxels, l, k0, k1, [&](int k, int j, const std::uint16_t* mn, const std::uint16_t* mx) {
                std::uint8_t* out = occupied.data() + grid.index(0, j, k);
                for (std::size_t c = 0; c < row; ++c)
                    out[c] = std::uint8_t(out[c] | (reach.reachesNonZero(mn[c], mx[c]) ? channel_bit : 0));
            });
        }
    });
}

CellBricks CellBricks::of(const std::array<int, 3>& volume_size, int edge) {
    if (edge < 1) throw Error("brick edge must be at least 1, got " + std::to_string(edge));
    CellBricks b;
    b.edge = edge;
    for (int a = 0; a < 3; ++a) b.bricks[a] = (std::max(volume_size[a] - 1, 0) + edge - 1) / edge;
    return b;
}

BrickRanges brickRanges(const Volume& volume, int edge) {
    BrickRanges ranges;
    ranges.bricks = CellBricks::of(volume.size, edge);
    ranges.channels = int(volume.channels.size());
    const std::size_t entries = ranges.bricks.count() * std::size_t(ranges.channels);
    ranges.min.assign(entries, std::numeric_limits<std::uint16_t>::max());
    ranges.max.assign(entries, 0);
    // Straight from the voxels: brick (bx, by, bz)'s vertices are x in [bx·edge, bx·edge + edge]
    // and so on, so a voxel on a brick boundary belongs to the bricks on both sides. A task per
    // (channel, layer of bricks): it writes only its own layer's entries of its channel.
    const CellBricks& b = ranges.bricks;
    const int nx = volume.size[0], ny = volume.size[1], nz = volume.size[2];
    const std::size_t layers = std::size_t(b.bricks[2]);
    parallelTasks(layers * std::size_t(ranges.channels), [&](std::size_t task, std::size_t) {
        const int l = int(task / layers), bz = int(task % layers);
        const std::uint16_t* voxels = volume.channels[std::size_t(l)].voxels.data();
        std::vector<std::uint16_t> row_min(std::size_t(b.bricks[0])), row_max(std::size_t(b.bricks[0]));
        for (int z = bz * edge; z <= std::min(bz * edge + edge, nz - 1); ++z)
            for (int y = 0; y < ny; ++y) {
                const std::uint16_t* row = voxels + volume.index(0, y, z);
                for (int bx = 0; bx < b.bricks[0]; ++bx) {
                    const int x1 = std::min(bx * edge + edge, nx - 1);
                    std::uint16_t mn = row[bx * edge], mx = row[bx * edge];
                    for (int x = bx * edge + 1; x <= x1; ++x) {
                        mn = std::min(mn, row[x]);
                        mx = std::max(mx, row[x]);
                    }
                    row_min[std::size_t(bx)] = mn;
                    row_max[std::size_t(bx)] = mx;
                }
                // The row belongs to brick row y / edge, and to the one before on a boundary.
                for (int by = std::min(y / edge, b.bricks[1] - 1); by >= 0 && by * edge + edge >= y; --by)
                    for (int bx = 0; bx < b.bricks[0]; ++bx) {
                        const std::size_t e = b.index(bx, by, bz) * std::size_t(ranges.channels) + std::size_t(l);
                        ranges.min[e] = std::min(ranges.min[e], row_min[std::size_t(bx)]);
                        ranges.max[e] = std::max(ranges.max[e], row_max[std::size_t(bx)]);
                    }
            }
    });
    return ranges;
}

std::vector<std::uint8_t> occupiedBricks(const Volume& volume, const BrickRanges& ranges, const RenderSetup& setup) {
    checkSetup(volume, setup);
    if (ranges.channels != setup.channel_count() || ranges.bricks.bricks != CellBricks::of(volume.size, ranges.bricks.edge).bricks)
        throw Error("occupiedBricks: the brick ranges were computed for another volume");
    const std::size_t count = ranges.bricks.count();
    std::vector<std::uint8_t> occupied(count, 0);
    for (int l = 0; l < setup.channel_count(); ++l) {
        const TzChannelParams& ch = setup.params.channels[l];
        const std::uint8_t channel_bit = std::uint8_t(1u << l);
        const auto entry = [&](std::size_t brick) { return brick * std::size_t(ranges.channels) + std::size_t(l); };
        if (ch.mode == TZ_MODE_ISO) {  // as occupiedCells: where the largest vertex reaches the value
            for (std::size_t brick = 0; brick < count; ++brick)
                if (ranges.min[entry(brick)] <= ranges.max[entry(brick)] && float(ranges.max[entry(brick)]) >= ch.iso_value)
                    occupied[brick] |= channel_bit;
            continue;
        }
        const ReachableEntries reach(ch, setup.tables.data() + ch.lut_offset,
                                     maxValue(volume.channels[std::size_t(l)].voxels));
        if (!reach.any()) continue;
        for (std::size_t brick = 0; brick < count; ++brick) {
            const std::uint16_t mn = ranges.min[entry(brick)], mx = ranges.max[entry(brick)];
            if (mn <= mx && reach.reachesNonZero(mn, mx)) occupied[brick] |= channel_bit;
        }
    }
    return occupied;
}

std::vector<std::uint8_t> distanceField(const std::vector<std::uint8_t>& occupied, const CellGrid& grid,
                                        const std::array<double, 3>& spacing_um, double unit_um) {
    return distanceField(occupied, grid, spacing_um, unit_um, DistanceMethod::Fastest);
}

std::vector<std::uint8_t> distanceField(const std::vector<std::uint8_t>& occupied, const CellGrid& grid,
                                        const std::array<double, 3>& spacing_um, double unit_um, DistanceMethod method) {
    std::vector<std::uint8_t> field(occupied.size());
    distanceField(occupied, grid, spacing_um, unit_um, field, nullptr, method);
    return field;
}

void distanceField(std::span<const std::uint8_t> occupied, const CellGrid& grid, const std::array<double, 3>& spacing_um,
                   double unit_um, std::span<std::uint8_t> field, DistanceFieldScratch* kept_scratch, DistanceMethod method) {
    const std::size_t count = grid.count();
    if (occupied.size() != count)
        throw Error("distanceField: " + std::to_string(occupied.size()) + " occupancy entries for " +
                    std::to_string(count) + " cells");
    if (!(unit_um > 0)) throw Error("distanceField: the distance unit must be positive");
    for (double s : spacing_um)
        if (!(s > 0)) throw Error("distanceField: voxel spacings must be positive");
    if (field.size() != count)
        throw Error("distanceField: " + std::to_string(field.size()) + " field entries for " + std::to_string(count) +
                    " cells");
    if (grid.cells[0] >= int(kNoSite))
        throw Error("distanceField: " + std::to_string(grid.cells[0]) + " cells along x; at most 65534");
    if (count == 0) return;
    if (std::all_of(occupied.begin(), occupied.end(), [](std::uint8_t o) { return o == 0; })) {
        std::fill(field.begin(), field.end(), std::uint8_t(255));
        return;
    }

    // Centre-to-centre distances to the dilated set equal box-to-box gaps to the original set:
    // along each axis the gap between cells a and b is max(0, |a − b| − 1) cells, which is the
    // distance from a to the nearest cell of b's 3×3×3 neighbourhood.
    //
    // The exact separable transform (Felzenszwalb–Huttenlocher) along x, then y, then z. Its
    // values are those of one pass after another over a whole grid of doubles, bit for bit,
    // but the grid is never held: the x pass keeps only the distance in cells (2 bytes a cell),
    // and the y and z passes run together over blocks of neighbouring x, each block's
    // intermediate values (ny · nz · kBlock doubles) in its thread's scratch. Both stages run
    // on several threads (slices, then blocks).
    const int nx = grid.cells[0], ny = grid.cells[1], nz = grid.cells[2];
    const std::size_t slice = std::size_t(nx) * std::size_t(ny);
    const std::size_t blocks = (std::size_t(nx) + kBlock - 1) / kBlock;
    // Not zeroed here (0.15 s of big1024's set-up on one thread): the x pass writes every
    // entry, the last block's columns past nx included, on every thread.
    const std::size_t dx_count = blocks * std::size_t(nz) * std::size_t(ny) * kBlock;
    DistanceFieldScratch local;
    DistanceFieldScratch& kept = kept_scratch ? *kept_scratch : local;
    if (kept.capacity < dx_count) {
        kept.x_distances.reset();  // the old block first: never both
        kept.x_distances = std::make_unique_for_overwrite<std::uint16_t[]>(dx_count);
        kept.capacity = dx_count;
    }
    std::uint16_t* const dx = kept.x_distances.get();
    std::vector<std::size_t> outside_per_slice(std::size_t(nz), 0);
    {
        struct Scratch {
            std::vector<std::uint8_t> across_z, row;
            std::vector<std::uint16_t> out;
        };
        std::vector<Scratch> scratch(workerCount(std::size_t(nz)));
        parallelTasks(std::size_t(nz), [&](std::size_t k, std::size_t worker) {
            Scratch& s = scratch[worker];
            s.across_z.resize(slice);
            s.row.resize(std::size_t(nx));
            s.out.resize(std::size_t(nx));
            outside_per_slice[k] = nearestAlongX(occupied, grid, int(k), s.across_z, s.row, s.out, dx);
        });
    }

    constexpr double inf = std::numeric_limits<double>::infinity();
    const double wx = spacing_um[0] * spacing_um[0], wy = spacing_um[1] * spacing_um[1];
    const double wz = spacing_um[2] * spacing_um[2];
    // Nearly every cell inside the dilated set (x distance 0): the few others one by one, into
    // a field of zeros.
    const std::size_t outside = std::accumulate(outside_per_slice.begin(), outside_per_slice.end(), std::size_t(0));
    if (method == DistanceMethod::Fastest && outside <= count / 64) {
        std::fill(field.begin(), field.end(), std::uint8_t(0));
        if (distanceFieldOfFewOutside(dx, grid, {wx, wy, wz}, unit_um, outside_per_slice, field)) return;
    }
    struct Scratch {
        std::vector<double> after_y, in, out, z, h;
        std::vector<int> v;
    };
    std::vector<Scratch> scratch(workerCount(blocks));
    parallelTasks(blocks, [&](std::size_t task, std::size_t worker) {
        const int x0 = int(task) * kBlock, width = std::min(kBlock, nx - x0);
        const std::size_t longest = std::size_t(std::max(ny, nz));
        Scratch& s = scratch[worker];
        std::vector<double>&after_y = s.after_y, &in = s.in, &out = s.out, &z = s.z, &h = s.h;
        std::vector<int>& v = s.v;
        after_y.resize(std::size_t(nz) * std::size_t(ny) * kBlock);  // [k][j][b]
        in.resize(longest * kBlock);
        out.resize(in.size());
        v.resize(longest);
        z.resize(longest + 1);
        h.resize(longest);
        // Element p of every line of the block lies together (p · kBlock + b), in the blocked
        // distances as in these buffers.
        for (int k = 0; k < nz; ++k) {
            // The x pass's values, w·dp·dp + 0 as its lower envelope writes them.
            const std::uint16_t* cells = dx + blockedIndex(grid, x0, 0, k);
            for (std::size_t c = 0; c < std::size_t(ny) * kBlock; ++c) {
                const double d = double(cells[c]);
                in[c] = cells[c] == kNoSite ? inf : wx * d * d + 0.0;
            }
            double* y_out = after_y.data() + std::size_t(k) * std::size_t(ny) * kBlock;
            for (int b = 0; b < width; ++b)
                lowerEnvelope(in.data() + b, y_out + b, ny, kBlock, wy, v.data(), z.data(), h.data());
        }
        for (int j = 0; j < ny; ++j) {
            for (int k = 0; k < nz; ++k)
                std::copy_n(after_y.data() + (std::size_t(k) * std::size_t(ny) + std::size_t(j)) * kBlock, kBlock,
                            in.data() + std::size_t(k) * kBlock);
            for (int b = 0; b < width; ++b)
                lowerEnvelope(in.data() + b, out.data() + b, nz, kBlock, wz, v.data(), z.data(), h.data());
            for (int k = 0; k < nz; ++k) {
                std::uint8_t* cells = field.data() + grid.index(x0, j, k);
                for (int b = 0; b < width; ++b) {
                    const double d2 = out[std::size_t(k) * kBlock + std::size_t(b)];
                    if (d2 == 0.0) {
                        cells[b] = 0;  // inside the dilated set; floor(sqrt(0) / unit) = 0
                        continue;
                    }
                    const double units = std::floor(std::sqrt(d2) / unit_um);
                    cells[b] = units >= 255.0 ? std::uint8_t(255) : std::uint8_t(units);
                }
            }
        }
    });
}

}  // namespace tinviz
