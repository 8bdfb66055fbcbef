#pragma once
// What every reader writes into: the volume being assembled from the inputs, in order.
//
// A reader (tiff_stack.h, section_series.h, zarr_store.h) checks its file's headers, then calls, in order:
//   admit()       with the sizes the headers declare: every check that needs no voxel, the
//                 memory cap included, before anything is allocated;
//   addChannels() to get zeroed channels, and section() to find where each section goes
//                 (setSource() for channels whose values were mapped, sample_mapping.h);
//   record()      to say what the input was and what spacing it recorded.
// The first input's size and stored sample type are the ones the others must match (int16 and
// float32 inputs are stored as uint16, so they go with uint16 inputs).
#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "host/io/readers/sample_mapping.h"
#include "host/io/stack_loader.h"

namespace tinviz::readers {

// The most voxels along any axis, and channels in one input: larger is a corrupt header.
inline constexpr std::uint64_t kMaxAxis = 65536;

// Spacing (µm) one input records; any axis may be missing.
struct FileSpacing {
    std::array<std::optional<double>, 3> um;
    bool complete() const { return um[0] && um[1] && um[2]; }
};

class StackBuilder {
public:
    explicit StackBuilder(const LoadOptions& options) : options_(options) {}

    // Throws, naming `path`, for a volume that is empty, absurd, too thin, too large for the
    // memory cap, or of another size or stored sample type than the inputs before it.
    void admit(const std::string& path, std::uint64_t nx, std::uint64_t ny, std::uint64_t nz,
               std::uint64_t channels, FileSamples samples);

    // Appends `count` zeroed channels named after `stem` ("stem", or "stem:c0", "stem:c1", …)
    // and returns the index of the first.
    std::size_t addChannels(const std::string& stem, std::size_t count);

    // Where section z of a channel starts (x fastest, then y).
    std::uint16_t* section(std::size_t channel, std::size_t z);

    // Records what a mapped channel's values stand for.
    void setSource(std::size_t channel, SourceRange source);

    // Names a channel from the file's own labels (OME-Zarr's omero.channels).
    void setName(std::size_t channel, std::string name);
    const std::string& channelName(std::size_t channel) const;

    // `levels` and `level_reader`: the levels a multiscale input stores (InputDescription).
    void record(const std::string& path, std::string format, std::size_t channels,
                const FileSpacing& spacing, std::vector<StoredLevel> levels = {},
                std::shared_ptr<const StoredLevelReader> level_reader = nullptr);

    // What to tell as planes are decoded (may be empty).
    const LoadProgress& progress() const { return options_.progress; }

    // The volume, its spacing decided from --spacing or the inputs (warning where it must guess).
    LoadedStacks finish();

private:
    std::array<double, 3> resolveSpacing() const;

    const LoadOptions& options_;
    LoadedStacks result_;
    std::vector<FileSpacing> spacings_;  // one per input
    FileSamples first_samples_ = FileSamples::UInt8;  // the first input's, for messages
    std::size_t bytes_ = 0;              // voxel memory of the inputs admitted so far
};

}  // namespace tinviz::readers
