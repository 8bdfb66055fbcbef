#pragma once
// Histogram plots in the style of the paper's tool: a channel's histogram in its colour, with
// the opacity transfer function drawn over it (and, for Bezier curves, the control polygon
// and points), axes labelled with data values. Drawn with OpenImageIO's drawing and text
// functions.
#include <array>
#include <string>
#include <vector>

#include "host/image_io.h"
#include "host/scene.h"
#include "host/transfer_function.h"
#include "host/volume.h"

namespace tinviz {

struct HistogramPlotOptions {
    int width = 640;
    int height = 320;
    bool log_counts = false;  // counts on a log scale (background peaks dwarf structures)
};

// What to draw for one channel; `opacity` is the channel's lookup table over `window` (as
// RenderSetup::unit_tables holds it), `control_points` the Bezier points, if any.
struct ChannelPlot {
    std::string name;
    Rgb color{1, 1, 1};
    std::array<double, 2> window{0, 255};
    std::vector<float> opacity;
    std::vector<ControlPoint> control_points;
};

Image plotHistogram(const Volume& volume, int channel, const ChannelPlot& plot,
                    const HistogramPlotOptions& options = {});

// The plots of every channel of a resolved scene.
std::vector<Image> plotHistograms(const Volume& volume, const Scene& scene, const RenderSetup& setup,
                                  const HistogramPlotOptions& options = {});

}  // namespace tinviz
