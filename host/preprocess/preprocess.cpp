// Pre-processing of one channel: the pipeline parser, the C++ reference, and the pieces the
// OpenCL implementation (host/opencl/opencl_preprocessor.cpp, kernels/preprocess.cl) shares.
//
// The definitions both implementations follow (docs/preprocessing.md says the same):
//   median     2-D: per z slice, the k×k window centred on the voxel; 3-D: k×k×k. Window
//              coordinates are clamped to the volume (the edge is replicated). k is odd, so
//              the window holds an odd number of values and the median is its middle one,
//              exactly, an integer. 2-D k ≤ 15, 3-D k ≤ 7.
//   stretch    lo, hi = percentileFromHistogram(channel histogram, low %, high %);
//              out = clamp(round_half_up((v − lo)·max / (hi − lo)), 0, max), max = 255 or
//              65535, computed as ((v − lo)·max·2 + (hi − lo)) / (2·(hi − lo)) in 64-bit
//              integers. hi ≤ lo (a constant channel) leaves the channel unchanged.
//   equalize   cdf(v) = voxels ≤ v, cdf_min = cdf of the smallest present value, N = voxels;
//              out = round_half_up(max·(cdf(v) − cdf_min) / (N − cdf_min)) in 64-bit
//              integers; N == cdf_min (one value only) leaves the channel unchanged.
//   threshold  v < level → 0, other values unchanged.
// Every step is integer arithmetic, so the reference and the kernels agree bit for bit by
// construction. The host computes histograms' consequences (stretch bounds, the equalisation
// table) with the same functions below for both implementations; the kernels apply them.
#include "host/preprocess/preprocess.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "host/error.h"

namespace tinviz {

namespace {

using nlohmann::json;

[[noreturn]] void fail(const std::string& origin, const std::string& field, const std::string& problem) {
    throw Error(fmt::format("{}: {}: {}", origin, field, problem));
}

int medianSize(const json& value, bool three_d, const std::string& origin, const std::string& field) {
    const int largest = three_d ? kMaxMedianSize3d : kMaxMedianSize2d;
    const std::string problem = fmt::format("{} is not an odd size from 3 to {}{}", value.dump(), largest,
                                            three_d ? " (3-D windows hold at most 7×7×7 voxels)" : "");
    if (!value.is_number_integer()) fail(origin, field, problem);
    const auto k = value.get<std::int64_t>();
    if (k < 3 || k > largest || k % 2 == 0) fail(origin, field, problem);
    return int(k);
}

StretchStep stretchStep(const json& value, const std::string& origin, const std::string& field) {
    if (value.is_boolean() && value.get<bool>()) return StretchStep{};
    if (!value.is_array() || value.size() != 2 || !value[0].is_number() || !value[1].is_number())
        fail(origin, field,
             fmt::format("{} is not [low, high] percentiles (or true for 0.5 and 99.8)", value.dump()));
    StretchStep step{value[0].get<double>(), value[1].get<double>()};
    for (double p : {step.low_percent, step.high_percent})
        if (!std::isfinite(p) || p < 0 || p > 100)
            fail(origin, field, fmt::format("percentile {:g} is outside 0..100", p));
    if (!(step.low_percent < step.high_percent))
        fail(origin, field,
             fmt::format("low percentile {:g} is not below high percentile {:g}", step.low_percent, step.high_percent));
    return step;
}

ThresholdStep thresholdStep(const json& value, const std::string& origin, const std::string& field) {
    if (!value.is_number_integer() || value.get<std::int64_t>() < 0 || value.get<std::int64_t>() > 65535)
        fail(origin, field, fmt::format("{} is not a data value from 0 to 65535", value.dump()));
    return ThresholdStep{std::uint32_t(value.get<std::int64_t>())};
}

// --- the reference -------------------------------------------------------------------------

std::vector<std::uint16_t> medianReference(const Volume& volume, const std::vector<std::uint16_t>& in,
                                           const MedianStep& step) {
    const int nx = volume.size[0], ny = volume.size[1], nz = volume.size[2];
    const int r = step.k / 2, rz = step.three_d ? r : 0;
    std::vector<std::uint16_t> out(in.size());
    std::vector<std::uint16_t> window;
    for (int z = 0; z < nz; ++z)
        for (int y = 0; y < ny; ++y)
            for (int x = 0; x < nx; ++x) {
                window.clear();
                for (int dz = -rz; dz <= rz; ++dz)
                    for (int dy = -r; dy <= r; ++dy)
                        for (int dx = -r; dx <= r; ++dx)
                            window.push_back(in[volume.index(std::clamp(x + dx, 0, nx - 1),
                                                             std::clamp(y + dy, 0, ny - 1),
                                                             std::clamp(z + dz, 0, nz - 1))]);
                const auto middle = window.begin() + std::ptrdiff_t(window.size() / 2);
                std::nth_element(window.begin(), middle, window.end());
                out[volume.index(x, y, z)] = *middle;
            }
    return out;
}

}  // namespace

// Pipelines built in code skip parsePipeline: both implementations check them the same way,
// which also keeps the kernel's window inside its private array.
void checkPipeline(const Volume& volume, int channel, const Pipeline& pipeline) {
    if (channel < 0 || channel >= int(volume.channels.size()))
        throw Error(fmt::format("pre-processing: channel {} does not exist (the volume has {})", channel,
                                volume.channels.size()));
    if (volume.channels[std::size_t(channel)].voxels.size() != volume.voxelCount())
        throw Error(fmt::format("pre-processing: channel {} holds {} voxels, not {}", channel,
                                volume.channels[std::size_t(channel)].voxels.size(), volume.voxelCount()));
    for (const auto& step : pipeline) {
        if (const auto* m = std::get_if<MedianStep>(&step)) {
            const int largest = m->three_d ? kMaxMedianSize3d : kMaxMedianSize2d;
            if (m->k < 3 || m->k > largest || m->k % 2 == 0)
                throw Error(fmt::format("pre-processing: median size {} is not an odd size from 3 to {}", m->k,
                                        largest));
        } else if (const auto* s = std::get_if<StretchStep>(&step)) {
            if (!(s->low_percent >= 0 && s->low_percent < s->high_percent && s->high_percent <= 100))
                throw Error(fmt::format("pre-processing: stretch percentiles {} and {} are not 0 <= low < high <= 100",
                                        s->low_percent, s->high_percent));
        }
    }
}

StretchBounds stretchBounds(const std::vector<std::uint64_t>& hist, const StretchStep& step) {
    // Percentiles from a histogram are bin indices, so the conversion is exact.
    return {std::uint32_t(percentileFromHistogram(hist, step.low_percent)),
            std::uint32_t(percentileFromHistogram(hist, step.high_percent))};
}

// The definition of stretching for one value; tz_stretch computes the same expression.
std::uint16_t stretchValue(std::uint32_t v, StretchBounds b, std::uint32_t max_value) {
    if (v <= b.lo) return 0;
    if (v >= b.hi) return std::uint16_t(max_value);
    const std::uint64_t range = b.hi - b.lo;
    return std::uint16_t((std::uint64_t(v - b.lo) * max_value * 2 + range) / (2 * range));
}

// The equalisation mapping for every possible value; empty when the channel holds a single
// value (N == cdf_min) and is left unchanged. Values below the smallest present one map to 0;
// they do not occur in the channel, but the table covers them so the kernel needs no checks.
std::vector<std::uint16_t> equalizationTable(const std::vector<std::uint64_t>& hist, std::uint32_t max_value) {
    std::uint64_t total = 0, cdf_min = 0;
    for (std::uint64_t count : hist) {
        if (cdf_min == 0) cdf_min = count;
        total += count;
    }
    if (total == cdf_min) return {};
    const std::uint64_t span = total - cdf_min;
    std::vector<std::uint16_t> table(hist.size(), 0);
    std::uint64_t cdf = 0;
    for (std::size_t v = 0; v < hist.size(); ++v) {
        cdf += hist[v];
        if (cdf >= cdf_min)
            table[v] = std::uint16_t((2 * std::uint64_t(max_value) * (cdf - cdf_min) + span) / (2 * span));
    }
    return table;
}

Pipeline parsePipeline(const nlohmann::json& steps, const std::string& field, const std::string& origin) {
    if (!steps.is_array())
        fail(origin, field, fmt::format("expected an array of steps such as [{{\"median\": 3}}], not {}", steps.dump()));
    Pipeline pipeline;
    for (std::size_t i = 0; i < steps.size(); ++i) {
        const std::string at = fmt::format("{}[{}]", field, i);
        const json& element = steps[i];
        if (!element.is_object() || element.size() != 1)
            fail(origin, at,
                 fmt::format("expected an object with exactly one key (median, median3d, stretch, equalize or "
                             "threshold), not {}",
                             element.dump()));
        const std::string key = element.begin().key();
        const json& value = element.begin().value();
        const std::string where = at + "." + key;
        if (key == "median") {
            pipeline.push_back(MedianStep{medianSize(value, false, origin, where), false});
        } else if (key == "median3d") {
            pipeline.push_back(MedianStep{medianSize(value, true, origin, where), true});
        } else if (key == "stretch") {
            pipeline.push_back(stretchStep(value, origin, where));
        } else if (key == "equalize") {
            if (!value.is_boolean() || !value.get<bool>())
                fail(origin, where, fmt::format("expected true, not {} (leave the step out to skip it)", value.dump()));
            pipeline.push_back(EqualizeStep{});
        } else if (key == "threshold") {
            pipeline.push_back(thresholdStep(value, origin, where));
        } else {
            fail(origin, where, "unknown step (expected median, median3d, stretch, equalize or threshold)");
        }
    }
    return pipeline;
}

void preprocessReference(Volume& volume, int channel, const Pipeline& pipeline) {
    checkPipeline(volume, channel, pipeline);
    std::vector<std::uint16_t>& voxels = volume.channels[std::size_t(channel)].voxels;
    const std::uint32_t max_value = sampleTypeMax(volume.sample_type);
    for (const auto& step : pipeline) {
        if (const auto* m = std::get_if<MedianStep>(&step)) {
            voxels = medianReference(volume, voxels, *m);
        } else if (const auto* s = std::get_if<StretchStep>(&step)) {
            const StretchBounds b = stretchBounds(histogram(volume, channel), *s);
            if (b.hi <= b.lo) continue;
            for (auto& v : voxels) v = stretchValue(v, b, max_value);
        } else if (std::holds_alternative<EqualizeStep>(step)) {
            const auto table = equalizationTable(histogram(volume, channel), max_value);
            if (table.empty()) continue;
            for (auto& v : voxels) v = table[v];
        } else if (const auto* t = std::get_if<ThresholdStep>(&step)) {
            for (auto& v : voxels)
                if (v < t->level) v = 0;
        }
    }
}

}  // namespace tinviz
