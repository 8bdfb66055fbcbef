#pragma once
// What `tinviz info --json` prints and the viewer's /api/info answers: channels, size, sample
// type, spacing, the inputs, and each channel's statistics (with, for channels mapped from int16
// or float32 samples, "mapped_from": the file's type and the range stored 0..65535 stand for).
#include <cstdint>
#include <vector>

#include <nlohmann/json.hpp>

#include "host/io/stack_loader.h"

namespace tinviz {

// The percentiles `tinviz info` reports.
const std::vector<double>& infoPercentiles();

// `histograms`, when given, are the volume's channel histograms (a session keeps them), so
// the statistics need no pass over the voxels.
nlohmann::ordered_json volumeInfoJson(const Volume& volume, const std::vector<InputDescription>& inputs,
                                      const std::vector<std::vector<std::uint64_t>>* histograms = nullptr);

}  // namespace tinviz
