#pragma once
// The small synthetic volume the scene fuzzers resolve scenes against: two 16-bit channels of
// 8×6×4 voxels with distinct values, so that automatic windows and percentiles are not all
// zero, and its histograms computed once.
#include <cstdint>

#include "host/io/volume.h"
#include "host/scene/scene.h"

namespace tinviz::fuzz {

inline const Volume& smallVolume() {
    static const Volume volume = [] {
        Volume v;
        v.size = {8, 6, 4};
        v.spacing_um = {0.2, 0.2, 0.6};
        v.sample_type = SampleType::UInt16;
        for (int c = 0; c < 2; ++c) {
            Channel channel;
            channel.name = c == 0 ? "c0-green" : "c1-red";
            channel.voxels.resize(v.voxelCount());
            for (std::size_t i = 0; i < channel.voxels.size(); ++i)
                channel.voxels[i] = std::uint16_t((i * 997 + std::size_t(c) * 12345) % 65536);
            v.channels.push_back(std::move(channel));
        }
        return v;
    }();
    return volume;
}

inline const ChannelHistograms& smallVolumeHistograms() {
    static const ChannelHistograms histograms = channelHistograms(smallVolume());
    return histograms;
}

}  // namespace tinviz::fuzz
