#include "host/io/volume.h"

#include <algorithm>
#include <cmath>

#include "host/error.h"
#include "host/parallel_tasks.h"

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
    // Chunks of the channel counted on a few threads, each into a histogram of its own, then
    // summed: the three 16-bit channels of a 1024x1024x100 stack took 0.25 s on one thread,
    // 0.15 s on two (docs/large-stacks.md). Four interleaved histograms per thread, against
    // increments of one bin waiting on each other, made no difference there.
    const std::size_t bins = std::size_t(sampleTypeMax(type)) + 1;
    constexpr std::size_t kChunk = std::size_t(1) << 22;
    const std::size_t chunks = (voxels.size() + kChunk - 1) / kChunk;
    std::vector<std::vector<std::uint64_t>> counts(workerCount(chunks));
    parallelTasks(chunks, [&](std::size_t chunk, std::size_t worker) {
        std::vector<std::uint64_t>& c = counts[worker];
        if (c.empty()) c.assign(bins, 0);
        const std::uint16_t* v = voxels.data() + chunk * kChunk;
        const std::size_t n = std::min(kChunk, voxels.size() - chunk * kChunk);
        for (std::size_t i = 0; i < n; ++i) ++c[v[i]];
    });
    std::vector<std::uint64_t> hist(bins, 0);
    for (const auto& c : counts)
        if (!c.empty())  // a thread that found no chunk left
            for (std::size_t k = 0; k < bins; ++k) hist[k] += c[k];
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
