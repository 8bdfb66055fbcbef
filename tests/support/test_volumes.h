#pragma once
// Synthetic volumes for tests: every voxel's value from a function of (channel, x, y, z).
#include <array>
#include <cstdint>
#include <functional>
#include <string>

#include "host/io/volume.h"

namespace tinviz::test {

inline Volume makeVolume(std::array<int, 3> size, std::array<double, 3> spacing, int channels,
                         const std::function<int(int, int, int, int)>& value,
                         SampleType type = SampleType::UInt8) {
    Volume v;
    v.size = size;
    v.spacing_um = spacing;
    v.sample_type = type;
    for (int c = 0; c < channels; ++c) {
        Channel ch;
        // Appended, not "c" + to_string(c): GCC 12's -Wrestrict misfires on that when inlined.
        ch.name = "c";
        ch.name += std::to_string(c);
        ch.voxels.resize(v.voxelCount());
        for (int z = 0; z < size[2]; ++z)
            for (int y = 0; y < size[1]; ++y)
                for (int x = 0; x < size[0]; ++x) ch.voxels[v.index(x, y, z)] = std::uint16_t(value(c, x, y, z));
        v.channels.push_back(std::move(ch));
    }
    return v;
}

}  // namespace tinviz::test
