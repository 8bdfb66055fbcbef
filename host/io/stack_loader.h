#pragma once
// Loading confocal stacks as biologists have them.
//
// Each input names one or more channels:
//   - a multi-page TIFF: one channel, one page per section;
//   - an ImageJ hyperstack (ImageDescription "ImageJ=... channels=C slices=Z frames=T ..."):
//     C channels, pages in ImageJ's order (channel fastest unless "order=" says otherwise);
//   - an OME-TIFF (OME-XML ImageDescription): SizeC channels, pages in DimensionOrder;
//   - an OME-Zarr store (NGFF 0.4, zarr v2): a folder with `.zattrs`/`.zgroup`; level 0 of
//     its multiscales, one channel per index of its c axis (docs/ome-zarr.md);
//   - a folder, or a glob pattern such as "sec_*.tif", of numbered single-section TIFF or PNG
//     images: one channel, sections in natural numeric order of their names.
// Several inputs give their channels in order. Palette (indexed-colour) TIFFs are read as
// their indices, which are the intensities; the colour map is only a display LUT. 8- and
// 16-bit unsigned samples are kept as they are; float32 and int16 samples are mapped onto
// 0..65535 from each channel's own range, recorded in Channel::source (NaN and infinity are
// refused). Each format's reader is in host/io/readers/.
// Only the first time point of a time series is loaded.
//
// Every failure throws tinviz::Error with one line naming the file and the problem, before
// any large allocation.
#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "host/io/volume.h"

namespace tinviz {

// The voxel spacings tinviz accepts, from files and --spacing alike (µm).
inline constexpr double kMinSpacingUm = 1e-4;
inline constexpr double kMaxSpacingUm = 1e4;

// How far the load of one input has got: planes (sections of one channel) decoded of all.
// Inputs read in two passes (int16 and float32: their range first) count each plane twice.
struct LoadStatus {
    std::string path;
    std::size_t planes_done = 0, planes_total = 0;
};
// Called on the loading thread, a few times a second while planes are decoded.
using LoadProgress = std::function<void(const LoadStatus&)>;

struct LoadOptions {
    // Overrides whatever spacing the files record (µm, x, y, z).
    std::optional<std::array<double, 3>> spacing_um;
    // Refuse volumes whose samples would need more memory than this (all channels), or more
    // than half of the machine's physical memory, whichever is less.
    std::size_t max_bytes = std::size_t(16) << 30;
    LoadProgress progress;  // may be empty
};

// One resolution level an input stores (OME-Zarr's multiscales), the loaded one among them:
// recorded for `tinviz info` and for the level-of-detail pyramid, which takes a level whose
// geometry is its own instead of building it (host/accel/pyramid.h).
struct StoredLevel {
    std::string path;                 // inside the input (the zarr array's folder)
    std::array<std::uint64_t, 3> size{};  // voxels, x, y, z
    std::array<double, 3> spacing_um{};   // x, y, z; 0 where the file does not say
    std::array<double, 3> translation_um{};  // where its voxel (0, 0, 0) lies, x, y, z
};

// Reads an input's stored levels again, on demand: level l of InputDescription::levels in the
// loaded volume's channels and sample type, int16 and float32 samples mapped by the loaded
// level's ranges (values outside them clamp). Throws Error for a level that cannot be read or
// does not match the loaded level's channels and samples.
class StoredLevelReader {
public:
    virtual ~StoredLevelReader() = default;
    // The whole level as a volume of its own size and spacing.
    virtual Volume read(std::size_t level) const = 0;
    // The level's voxels of the channels marked in `channels` into `into` (the loaded volume's
    // channels and sample type, at least the level's size along each axis; the rest of it is
    // left as it is): voxel (x, y, z) of the level at (x, y, z) of `into`.
    virtual void readInto(std::size_t level, Volume& into, const std::vector<bool>& channels) const = 0;
};

// What one input contributed: kept for `tinviz info` and for messages.
struct InputDescription {
    std::string path;
    std::string format;  // "tiff", "imagej-hyperstack", "ome-tiff", "tifffile-shaped", "section-series",
                         // "ome-zarr"
    int channel_count = 0;
    bool spacing_from_file = false;
    std::vector<StoredLevel> levels;  // every level the input stores, the loaded one first; empty for TIFF
    std::shared_ptr<const StoredLevelReader> level_reader;  // reads `levels`; null where there are none
};

struct LoadedStacks {
    Volume volume;
    std::vector<InputDescription> inputs;
};

LoadedStacks loadStacks(const std::vector<std::string>& inputs, const LoadOptions& options = {});

}  // namespace tinviz
