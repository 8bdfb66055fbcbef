#pragma once
// The built-in demo specimen: a synthetic three-channel confocal stack the project makes
// itself, so the demo and the benchmarks need no download.
//   c0 a cell-like membrane shell (an ellipsoidal surface),
//   c1 scattered vesicles (small bright spheres inside the cell),
//   c2 a DNA torus (the paper's "donut"),
// 12-bit samples stored in 16, with a camera offset, shot-like and read noise, and voxels
// three times deeper than wide, as a real instrument records them.
#include <array>
#include <cstdint>

#include "host/scene/scene.h"
#include "host/io/volume.h"

namespace tinviz {

struct PhantomOptions {
    std::array<int, 3> size{256, 256, 64};
    std::array<double, 3> spacing_um{0.2, 0.2, 0.6};
    std::uint64_t seed = 1;
    bool noise = true;
};

Volume makePhantom(const PhantomOptions& options = {});

// Colours and transfer functions that show the phantom's three structures: the paper's green
// (shell), red (vesicles) and blue (DNA).
Scene phantomScene();

}  // namespace tinviz
