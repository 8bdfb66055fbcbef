#pragma once
// Frame-time benchmark behind `tinviz bench`: 512×512 frames, shading on, camera orbiting the
// specimen so no two frames are alike; the reference caster (one thread) against the OpenCL
// renderer (steady state, median of several frames), and the OpenCL renderer with each
// acceleration switched off alone. Speed is measured here, never asserted in tests.
#include <string>
#include <vector>

#include "host/scene/scene.h"

namespace tinviz {

struct FrameBenchmarkOptions {
    int width = 512, height = 512;
    int frames = 10;            // OpenCL frames per configuration (median reported)
    int reference_frames = 1;   // the reference takes seconds per frame
    std::string device;         // --device
    std::vector<std::string> specimens{"phantom", "mesc", "coloc"};
    std::string data_dir = "../shared/data";
    bool layout_sweep = false;  // instead: brick edges × interleaved/planar channels, OpenCL only
    std::string sampling = "exact";    // the mode of the reference, opencl and 'no X' columns
    double adaptive_tolerance = kDefaultAdaptiveTolerance;  // the adaptive column's
};

// Runs the benchmark and prints its table to stdout.
void runFrameBenchmark(const FrameBenchmarkOptions& options);

// The measurement behind the default volume layout: OpenCL frame times for brick edges 4 to 32
// with channels interleaved per voxel or kept in planes.
void runLayoutSweep(const FrameBenchmarkOptions& options);

}  // namespace tinviz
