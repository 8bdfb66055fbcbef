#pragma once
// The sample types tinviz reads from files, and how each becomes the uint16 voxels tinviz
// keeps. uint8 and uint16 are kept as they are. int16 and float32 (what deconvolution writes)
// are mapped linearly from each channel's own range onto 0..65535, so that they render
// through the channel window like 16-bit data; the range is kept with the channel
// (Channel::source) so that `tinviz info` can say what the stored values stand for
// (docs/decisions.md, "Float and signed samples").
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>

#include "host/io/volume.h"

namespace tinviz::readers {

enum class FileSamples { UInt8, UInt16, Int16, Float32 };

const char* fileSamplesName(FileSamples samples);  // "uint8", "uint16", "int16", "float32"
// How the samples are kept: "uint8", "uint16", "float32 (mapped to uint16)".
std::string describeKept(FileSamples samples);
SampleType storedType(FileSamples samples);  // uint8 for uint8, uint16 for the rest
std::size_t bytesPerSample(FileSamples samples);
// Whether samples of this type are mapped from their range (int16, float32).
bool isMapped(FileSamples samples);

// The range of a channel's values in the file, widened sample by sample.
struct ValueRange {
    double min = std::numeric_limits<double>::infinity();
    double max = -std::numeric_limits<double>::infinity();
};

// Widens `range` by `count` decoded samples, rows of `width` (host byte order). A NaN or
// infinite sample has no place on a linear map: throws, naming `path`, the page (`page`, e.g.
// " on page 3", or "") and the sample's position.
void widenRange(ValueRange& range, const unsigned char* raw, std::size_t count, std::size_t width,
                FileSamples samples, const std::string& path, const std::string& page);

// Stores `count` decoded samples as uint16 voxels: copied for uint8 and uint16, mapped from
// `range` (the channel's whole range, from widenRange) for int16 and float32:
//     stored = round((value − min) · 65535 / (max − min)), all 0 when max = min.
void storeSamples(const unsigned char* raw, std::size_t count, FileSamples samples, const ValueRange& range,
                  std::uint16_t* destination);

// What the mapping records with a channel.
SourceRange sourceRangeOf(FileSamples samples, const ValueRange& range);

}  // namespace tinviz::readers
