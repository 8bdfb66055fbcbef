#pragma once
// The one image comparison every rendering test uses. It bounds the per-pixel error, the
// share of pixels above a small tolerance and the mean error, and checks the signed sum (a
// systematic bias hides in a small mean absolute error less easily than in a signed one).
// On failure it prints the worst pixels and writes <name>_reference.png, _result.png and
// _diff.png (|difference| × 32) into the failures folder.
#include <string>

#include "host/io/image_io.h"

namespace tinviz::test {

struct ImageTolerance {
    double pixel = 2.0 / 255;        // a pixel "agrees" when every component is within this
    double agree_fraction = 0.999;   // share of pixels that must agree
    double worst = 8.0 / 255;        // no component may differ by more than this
    double mean = 0.25 / 255;        // mean absolute difference over all components
    double signed_mean = 0.1 / 255;  // |mean signed difference|: no systematic bias
};

// Tolerances for the OpenCL kernels against the reference caster. The two evaluate the same
// shared maths in float, but compilers may contract or reorder differently (PoCL and GPU
// drivers), and a sample that lands on a cell or table boundary can then be classified one
// rounding step apart; that moves single pixels by a few 8-bit levels, never whole regions.
inline constexpr ImageTolerance kKernelTolerance{};

struct ImageComparison {
    bool passed = false;
    double agree_fraction = 0, worst = 0, mean = 0, signed_mean = 0;
    std::string report;  // one paragraph: the figures and the worst pixels
};

ImageComparison compareImages(const Image& reference, const Image& result, const std::string& name,
                              const ImageTolerance& tolerance = kKernelTolerance);

}  // namespace tinviz::test
