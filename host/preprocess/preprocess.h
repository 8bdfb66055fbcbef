#pragma once
// Pre-processing of a channel (METHOD §3), applied in order as a pipeline:
//   median     k×k window slice by slice (k odd, 3..15), or k×k×k in 3-D;
//   stretch    map the [low, high] percentiles linearly onto the full range of the sample
//              type (0..255 or 0..65535), clamping;
//   equalize   map values through the normalised cumulative histogram;
//   threshold  values below a level become 0.
// Each step exists twice, a plain C++ reference and an OpenCL kernel (kernels/preprocess.cl,
// the default), which agree bit for bit.
#include <cstdint>
#include <memory>
#include <string>
#include <variant>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "host/io/volume.h"

namespace tinviz {

// The largest median windows: 15×15 slice by slice, 7×7×7 in 3-D (343 values, what the
// kernel's private window holds). parsePipeline and `tinviz preprocess` refuse larger ones.
constexpr int kMaxMedianSize2d = 15;
constexpr int kMaxMedianSize3d = 7;

struct MedianStep {
    int k = 3;
    bool three_d = false;
    bool operator==(const MedianStep&) const = default;
};
struct StretchStep {
    double low_percent = 0.5;
    double high_percent = 99.8;
    bool operator==(const StretchStep&) const = default;
};
struct EqualizeStep {
    bool operator==(const EqualizeStep&) const = default;
};
struct ThresholdStep {
    std::uint32_t level = 0;
    bool operator==(const ThresholdStep&) const = default;
};
using PreprocessStep = std::variant<MedianStep, StretchStep, EqualizeStep, ThresholdStep>;
using Pipeline = std::vector<PreprocessStep>;

// A scene file's "preprocess" array: [{"median": 3}, {"median3d": 3}, {"stretch": [0.5, 99.8]},
// {"equalize": true}, {"threshold": 120}]. Errors name `origin` and `field` (e.g.
// "scene.json: channels[0].preprocess[1].median: 4 is not an odd size from 3 to 15").
Pipeline parsePipeline(const nlohmann::json& steps, const std::string& field, const std::string& origin);

// The reference: applies `pipeline` to channel `channel` of `volume`, in place.
void preprocessReference(Volume& volume, int channel, const Pipeline& pipeline);

// The pieces both implementations share, so that they cannot drift apart (also tested alone).
// Throws tinviz::Error for a channel that does not exist or a step outside the documented
// limits (pipelines built in code bypass parsePipeline).
void checkPipeline(const Volume& volume, int channel, const Pipeline& pipeline);
// Stretch bounds: the low and high percentiles of the channel's histogram (data values).
struct StretchBounds {
    std::uint32_t lo = 0, hi = 0;
};
StretchBounds stretchBounds(const std::vector<std::uint64_t>& hist, const StretchStep& step);
// Stretching of one value, for lo < hi (kernels/preprocess.cl's tz_stretch computes the same).
std::uint16_t stretchValue(std::uint32_t v, StretchBounds bounds, std::uint32_t max_value);
// The equalisation table over every possible value; empty when the channel holds one value
// only and stays unchanged.
std::vector<std::uint16_t> equalizationTable(const std::vector<std::uint64_t>& hist, std::uint32_t max_value);

// The OpenCL implementation on one device (`device` as --device takes it).
class OpenClPreprocessor {
public:
    explicit OpenClPreprocessor(const std::string& device = "");
    ~OpenClPreprocessor();
    OpenClPreprocessor(const OpenClPreprocessor&) = delete;
    OpenClPreprocessor& operator=(const OpenClPreprocessor&) = delete;

    void apply(Volume& volume, int channel, const Pipeline& pipeline);

private:
    struct State;
    std::unique_ptr<State> state_;
};

}  // namespace tinviz
