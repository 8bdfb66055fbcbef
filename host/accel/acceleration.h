#pragma once
// The encodings that make ray casting fast (METHOD §6), computed on the host and uploaded:
//   - the cache-coherent bricked layout (E9),
//   - homogeneous-cell flags (one bit per cell),
//   - the empty-space distance field (one byte per cell).
// A *cell* is the box between 8 neighbouring voxel centres: cell (i, j, k), 0 <= i < nx−1 …,
// has vertex (i, j, k) as its v0.
#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "host/scene/scene.h"
#include "host/io/volume.h"

namespace tinviz {

// E9: addr(i, j, k) = G[i] + H[j] + I[k] over bricks of edge C; the padded sizes are the
// voxel counts rounded up to multiples of C.
struct BrickLayout {
    int brick_edge = 8;
    std::array<int, 3> size{};         // voxels
    std::array<int, 3> padded_size{};  // voxels, multiples of brick_edge
    std::vector<std::uint32_t> g, h, i;  // the three lookup tables, indexed by x, y, z

    static BrickLayout make(const std::array<int, 3>& size, int brick_edge);
    std::size_t paddedVoxelCount() const;
    std::uint32_t address(int x, int y, int z) const { return g[x] + h[y] + i[z]; }
};

// Row (y, z) of channel `channel` in bricked order: the voxel at bricked address a goes to
// out[a · stride] (stride > 1 interleaves channels). Rows write disjoint addresses, so they may
// be bricked in parallel.
template <typename Sample>
void brickRow(const Volume& volume, int channel, const BrickLayout& layout, int y, int z, Sample* out,
              std::size_t stride) {
    const std::uint32_t base = layout.h[std::size_t(y)] + layout.i[std::size_t(z)];
    const std::uint16_t* row = volume.channels[std::size_t(channel)].voxels.data() + volume.index(0, y, z);
    for (int x = 0; x < volume.size[0]; ++x) out[std::size_t(base + layout.g[std::size_t(x)]) * stride] = Sample(row[x]);
}

// Channel `channel` of the volume in bricked order (padding voxels are 0).
std::vector<std::uint16_t> brickChannel(const Volume& volume, int channel, const BrickLayout& layout);

// A volume's voxels row by row: as loaded (a Volume), or as a renderer holds them once it has
// released the loaded copy (docs/large-stacks.md, "One copy of the voxels"): bricked in a
// BrickLayout, a voxel's channel l at samples[address · voxel_stride + l · channel_stride]
// (channels interleaved: voxel_stride = channels, channel_stride = 1; or in planes).
class VoxelRows {
public:
    explicit VoxelRows(const Volume& volume);  // the volume's own voxels
    // `shape`: the volume these voxels are (its size, channels and sample type; its voxel
    // vectors may be empty). `samples` are bytes for UInt8 volumes, else uint16, with padding
    // voxels 0, and must outlive this object.
    VoxelRows(const Volume& shape, const BrickLayout& layout, const void* samples, std::size_t voxel_stride,
              std::size_t channel_stride);
    const Volume& shape() const { return shape_; }
    // Row (y, z) of a channel, nx values: a pointer into the volume, or `scratch` (nx values)
    // filled from the bricks.
    const std::uint16_t* row(int channel, int y, int z, std::uint16_t* scratch) const;
    std::uint16_t maxValue(int channel) const;  // 0 for an empty volume

private:
    const Volume& shape_;
    const BrickLayout* layout_ = nullptr;  // null: the volume's own voxels
    const void* samples_ = nullptr;
    std::size_t voxel_stride_ = 1, channel_stride_ = 0;
};

struct CellGrid {
    std::array<int, 3> cells{};  // nx−1, ny−1, nz−1
    std::size_t count() const { return std::size_t(cells[0]) * cells[1] * cells[2]; }
    std::size_t index(int i, int j, int k) const {
        return (std::size_t(k) * cells[1] + j) * cells[0] + i;
    }
};

// One bit per cell, cell index c at bit (c % 32) of word c / 32: set when all 8 vertices are
// equal in every channel (no interpolation or gradient needed there).
std::vector<std::uint32_t> homogeneousCellFlags(const Volume& volume);
std::vector<std::uint32_t> homogeneousCellFlags(const VoxelRows& voxels);

// Per cell, a mask of the channels that may classify to a non-zero opacity there under the
// setup's windows and tables: bit l for channel l (TZ_MAX_CHANNELS <= 8 fits a byte).
// Conservative: a channel's bit is clear only if every table entry its values in the cell
// can reach is 0, so a caster may skip that channel there without changing the image.
std::vector<std::uint8_t> occupiedCells(const Volume& volume, const RenderSetup& setup);
std::vector<std::uint8_t> occupiedCells(const VoxelRows& voxels, const RenderSetup& setup);
// The same into `occupied`, one entry per cell (its previous contents are overwritten): a
// renderer classifying again reuses its buffers, whose pages are already mapped (first touching
// fresh memory costs about 1 ms per MB on this machine, rewriting it 0.06 ms).
void occupiedCells(const VoxelRows& voxels, const RenderSetup& setup, std::span<std::uint8_t> occupied);

// The brick cache's unit (docs/large-stacks.md): bricks of `edge`^3 cells, brick (bx, by, bz)
// holding cells bx·edge .. bx·edge + edge − 1 along x (and so on), whose vertices are
// bx·edge .. bx·edge + edge.
struct CellBricks {
    int edge = 16;
    std::array<int, 3> bricks{};  // per axis, over the volume's cells
    static CellBricks of(const std::array<int, 3>& volume_size, int edge);
    std::size_t count() const { return std::size_t(bricks[0]) * bricks[1] * bricks[2]; }
    std::size_t index(int bx, int by, int bz) const { return (std::size_t(bz) * bricks[1] + by) * bricks[0] + bx; }
};

// Per brick and channel, the smallest and largest vertex value of the brick's cells, at
// [brick · channels + channel]: what classifying a brick needs, computed once per volume.
struct BrickRanges {
    CellBricks bricks;
    int channels = 0;
    std::vector<std::uint16_t> min, max;
};
BrickRanges brickRanges(const Volume& volume, int edge);

// Per brick, the channels that may classify to a non-zero opacity in some cell of it: the
// union of occupiedCells' masks over its cells, or more (conservative in the same way).
std::vector<std::uint8_t> occupiedBricks(const Volume& volume, const BrickRanges& ranges, const RenderSetup& setup);

// Distance field: for every cell, floor(d / unit_um) clamped to 255, where d is the smallest
// Euclidean distance in µm (anisotropic spacing) between this cell's box and the box of any
// occupied cell (0 for occupied cells and their 26 neighbours). From any point in a cell with
// value D a ray may travel D·unit_um without meeting a cell that can contribute.
// Computed by an exact separable Euclidean distance transform, not a search.
std::vector<std::uint8_t> distanceField(const std::vector<std::uint8_t>& occupied, const CellGrid& grid,
                                        const std::array<double, 3>& spacing_um, double unit_um);
// How: the separable transform over the whole grid, or (Fastest) where almost every cell lies
// within one cell of an occupied one, the few others one by one (the same values; for tests).
enum class DistanceMethod { Fastest, Separable };
std::vector<std::uint8_t> distanceField(const std::vector<std::uint8_t>& occupied, const CellGrid& grid,
                                        const std::array<double, 3>& spacing_um, double unit_um, DistanceMethod method);
// The transform's x distances (2 bytes a cell), kept between fields by a caller that computes
// them again and again, so that their memory is not first touched anew each time.
struct DistanceFieldScratch {
    std::unique_ptr<std::uint16_t[]> x_distances;
    std::size_t capacity = 0;
};
// The same into `field`, one entry per cell (overwritten); `kept_scratch` may be null.
void distanceField(std::span<const std::uint8_t> occupied, const CellGrid& grid, const std::array<double, 3>& spacing_um,
                   double unit_um, std::span<std::uint8_t> field, DistanceFieldScratch* kept_scratch,
                   DistanceMethod method = DistanceMethod::Fastest);

}  // namespace tinviz
