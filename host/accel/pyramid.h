#pragma once
// The level-of-detail pyramid (docs/level-of-detail.md): level 0 is the volume; level l+1
// halves x and y of level l, and z where z's spacing is not coarser than x's. Voxel i of a
// level sits at i · its spacing, as in every level, so all levels span the same box (the last
// voxel of a coarse level may lie past it; the casters clamp to the box).
//
// Reduction per channel: a [1/4, 1/2, 1/4] tent along each halved axis (centred on the fine
// voxel 2i, the coarse voxel's position), or the maximum over the same taps for channels that
// render as maximum-intensity projections or iso surfaces, so that a coarse level never loses
// a bright point or a thin surface (it widens it instead).
#include <array>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "host/io/stack_loader.h"
#include "host/io/volume.h"
#include "host/scene/scene.h"
#include "tinviz_shared.h"

namespace tinviz {

enum class LodReduction { Average, Max };

// How many levels a volume gets (1 .. TZ_MAX_LOD_LEVELS): coarsening stops before a level
// would have fewer than 4 voxels along x or y.
int lodLevelCount(const std::array<int, 3>& size);

// How many of a frame's `levels` its rays can reach: level l starts where a pixel's footprint
// reaches lod_scale_um · 2^l (tz_lod_starts, with the camera's pixel angle), and no sample lies
// farther from the eye than the volume box's farthest corner. Conservative: a level counts
// unless its start lies beyond that corner by a margin for rounding. Where it is 1, the frame
// takes every sample index on level 0, as a frame with level of detail off does.
int lodLevelsReached(const TzRenderParams& params, const TzCamera& camera, int levels);

// The finest of a frame's `levels` its samples can lie on: the coarsest level l whose start
// lies nearer the eye than the volume box's nearest point, by a margin for rounding (every
// ray then begins on level l or coarser, tz_lod_starts); 0 for an eye in or near the box.
// Where it is lodLevelsReached − 1, every sample of the frame lies on that one level.
int lodFirstLevel(const TzRenderParams& params, const TzCamera& camera, int levels);

// Level l+1's size and spacing from level l's.
std::array<int, 3> coarserSize(const std::array<int, 3>& size, const std::array<double, 3>& spacing_um);
std::array<double, 3> coarserSpacing(const std::array<int, 3>& size, const std::array<double, 3>& spacing_um);

// The levels an input stores (OME-Zarr's multiscales), offered to the pyramid
// (docs/ome-zarr.md). A stored level whose voxels lie where the pyramid's level puts them
// (storedLevelMismatch) is read instead of built, for the averaged channels it stands for;
// maximum channels (MIP, iso) are always built, since no store holds that reduction.
struct StoredPyramid {
    std::vector<StoredLevel> levels;  // the loaded level first (InputDescription::levels)
    std::shared_ptr<const StoredLevelReader> reader;
    // Per channel of the volume: whether the stored levels show it (its voxels are the loaded
    // ones, not pre-processed).
    std::vector<bool> channels;
};

// Why stored level l cannot be pyramid level l, of `size` voxels of `spacing_um`, for `volume`
// (level 0); nothing where it can. It can when, in level 0's voxels (so that --spacing changes
// nothing), its spacing is the pyramid level's, its first voxel lies where level 0's does, and it
// holds every voxel of the pyramid level that lies in the volume's box: the same count along each
// axis, or one fewer where the pyramid's last voxel lies past the box's end (that voxel is then
// the stored edge repeated; the casters clamp to the box).
std::optional<std::string> storedLevelMismatch(const StoredPyramid& stored, std::size_t l, const Volume& volume,
                                               const std::array<int, 3>& size, const std::array<double, 3>& spacing_um);

class LodPyramid {
public:
    // levels counts level 0; reductions has one entry per channel. `stored` (may be null): the
    // input's own levels, taken where they fit.
    LodPyramid(const Volume& volume, int levels, const std::vector<LodReduction>& reductions,
               const StoredPyramid* stored = nullptr);
    int levels() const { return 1 + int(coarse_.size()); }
    const Volume& level(int l) const { return l == 0 ? base_ : coarse_[std::size_t(l - 1)]; }
    const std::vector<LodReduction>& reductions() const { return reductions_; }
    // Whether channel c of level l was read from the stored levels (else built).
    bool fromStore(int l, int c) const;

private:
    const Volume& base_;
    std::vector<LodReduction> reductions_;
    std::vector<Volume> coarse_;
    std::vector<std::vector<bool>> from_store_;  // per coarse level, per channel
};

// The reduction each channel of the setup needs: the maximum for MIP and iso channels (a peak or
// a surface thinner than a coarse voxel is kept, widened by at most that voxel), the average
// for composite and additive channels (docs/level-of-detail.md).
std::vector<LodReduction> lodReductions(const RenderSetup& setup);

// The next level of a volume (exposed for tests); channels marked in `skipped` are left zeroed.
Volume coarsenVolume(const Volume& volume, const std::vector<LodReduction>& reductions,
                     const std::vector<bool>& skipped = {});

}  // namespace tinviz
