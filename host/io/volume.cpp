#include "host/io/volume.h"

#include <algorithm>
#include <cmath>

#include "host/error.h"

namespace tinviz {

const char* sampleTypeName(SampleType type) {
    return type == SampleType::UInt8 ? "uint8" : "uint16";
}

std::uint32_t sampleTypeMax(SampleType type) { return type == SampleType::UInt8 ? 255u : 65535u; }

double ChannelStats::percentile(double percent) const {
    for (const auto& [p, v] : percentiles)
        if (p == percent) return v;
    throw Error("internal: percentile " + std::to_string(percent) + " was not computed");
}

std::vector<std::uint64_t> histogram(const Volume& volume, int channel) {
    return histogram(volume.channels[channel].voxels, volume.sample_type);
}

std::vector<std::uint64_t> histogram(const std::vector<std::uint16_t>& voxels, SampleType type) {
    std::vector<std::uint64_t> hist(std::size_t(sampleTypeMax(type)) + 1, 0);
    for (std::uint16_t v : voxels) ++hist[v];
    return hist;
}

double percentileFromHistogram(const std::vector<std::uint64_t>& hist, double percent) {
    std::uint64_t total = 0;
    for (auto c : hist) total += c;
    if (total == 0) return 0;
    // Nearest rank: the smallest value v such that at least percent % of voxels are <= v.
    const auto rank = std::max<std::uint64_t>(
        1, std::uint64_t(std::ceil(percent / 100.0 * double(total))));
    std::uint64_t seen = 0;
    for (std::size_t v = 0; v < hist.size(); ++v) {
        seen += hist[v];
        if (seen >= rank) return double(v);
    }
    return double(hist.size() - 1);
}

ChannelStats channelStats(const Volume& volume, int channel, const std::vector<double>& percents) {
    return statsFromHistogram(histogram(volume, channel), percents);
}

ChannelStats statsFromHistogram(const std::vector<std::uint64_t>& hist, const std::vector<double>& percents) {
    ChannelStats stats;
    std::uint64_t total = 0;
    double sum = 0;
    bool first = true;
    for (std::size_t v = 0; v < hist.size(); ++v) {
        if (hist[v] == 0) continue;
        if (first) stats.min = std::uint32_t(v), first = false;
        stats.max = std::uint32_t(v);
        total += hist[v];
        sum += double(v) * double(hist[v]);
    }
    stats.mean = total ? sum / double(total) : 0.0;
    for (double p : percents) stats.percentiles.emplace_back(p, percentileFromHistogram(hist, p));
    return stats;
}

}  // namespace tinviz
