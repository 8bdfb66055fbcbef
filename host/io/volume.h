#pragma once
// A multichannel confocal volume as it lives in host memory.
//
// Samples are kept at their full recorded depth: 8-bit data stays 0..255 and 12/16-bit data
// stays 0..65535 (both are stored as uint16 so that one code path serves every depth; the
// OpenCL upload packs 8-bit data back to bytes). Nothing is quantised before rendering.
// int16 and float32 files are the exception: their values are mapped onto 0..65535 when
// loaded, and the channel keeps the range they came from (SourceRange).
#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace tinviz {

enum class SampleType { UInt8, UInt16 };

const char* sampleTypeName(SampleType type);  // "uint8" / "uint16"
std::uint32_t sampleTypeMax(SampleType type); // 255 / 65535

// What a mapped channel's stored values stand for: the loader maps int16 and float32 samples by
// stored = round((value − min) · 65535 / (max − min)), min and max being the channel's own
// range in the file (docs/decisions.md, "Float and signed samples").
struct SourceRange {
    std::string type;         // the file's sample type: "int16" or "float32"
    double min = 0, max = 0;  // what stored 0 and 65535 stand for
    // The file's value that a stored value (or a window bound) stands for.
    double valueOf(double stored) const { return min + stored * (max - min) / 65535.0; }
};

struct Channel {
    std::string name;                   // e.g. the file it came from, "c1" of a hyperstack
    std::vector<std::uint16_t> voxels;  // x fastest, then y, then z
    std::optional<SourceRange> source;  // set when the values were mapped on loading
};

struct Volume {
    std::array<int, 3> size{0, 0, 0};            // voxels along x, y, z
    std::array<double, 3> spacing_um{1, 1, 1};   // distance between voxel centres, µm
    SampleType sample_type = SampleType::UInt8;
    std::vector<Channel> channels;

    std::size_t voxelCount() const {
        return std::size_t(size[0]) * std::size_t(size[1]) * std::size_t(size[2]);
    }
    std::size_t index(int x, int y, int z) const {
        return (std::size_t(z) * std::size_t(size[1]) + std::size_t(y)) * std::size_t(size[0]) +
               std::size_t(x);
    }
    std::uint16_t at(int c, int x, int y, int z) const { return channels[c].voxels[index(x, y, z)]; }
    // World-space extent of the box spanned by the voxel centres: voxel (i,j,k) sits at
    // (i·sx, j·sy, k·sz), so the box runs from 0 to (n−1)·s along each axis.
    std::array<double, 3> extentUm() const {
        return {(size[0] - 1) * spacing_um[0], (size[1] - 1) * spacing_um[1],
                (size[2] - 1) * spacing_um[2]};
    }
};

struct ChannelStats {
    std::uint32_t min = 0, max = 0;
    double mean = 0;
    // Percentiles of the voxel values, exact (from the full histogram), keyed by percent.
    std::vector<std::pair<double, double>> percentiles;
    double percentile(double percent) const;  // looks up one of the computed ones
};

// Full-depth histogram of one channel: one bin per possible value (256 or 65536 bins).
std::vector<std::uint64_t> histogram(const Volume& volume, int channel);
std::vector<std::uint64_t> histogram(const std::vector<std::uint16_t>& voxels, SampleType type);

// Value below which `percent` % of the voxels lie, from a histogram (nearest-rank).
double percentileFromHistogram(const std::vector<std::uint64_t>& hist, double percent);

// Statistics with the percentiles tinviz reports and uses for automatic windows.
ChannelStats channelStats(const Volume& volume, int channel,
                          const std::vector<double>& percents = {0.5, 1, 50, 99, 99.8});
// The same from a channel's histogram.
ChannelStats statsFromHistogram(const std::vector<std::uint64_t>& hist,
                                const std::vector<double>& percents = {0.5, 1, 50, 99, 99.8});

}  // namespace tinviz
