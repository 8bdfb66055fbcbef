#pragma once
// What `tinviz info --json` prints and the viewer's /api/info answers: channels, size, sample
// type, spacing, the inputs, and each channel's statistics.
#include <vector>

#include <nlohmann/json.hpp>

#include "host/io/stack_loader.h"

namespace tinviz {

// The percentiles `tinviz info` reports.
const std::vector<double>& infoPercentiles();

nlohmann::ordered_json volumeInfoJson(const Volume& volume, const std::vector<InputDescription>& inputs);

}  // namespace tinviz
