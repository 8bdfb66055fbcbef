#pragma once
// Histogram plots in the style of the paper's tool: a channel's histogram in its colour, with
// the opacity transfer function drawn over it (and, for Bezier curves, the control polygon
// and points), axes labelled with data values. Drawn with OpenImageIO's drawing and text
// functions, through its module (host/oiio/), which the first plot loads.
#include <array>
#include <string>
#include <vector>

#include "host/io/image_io.h"
#include "host/scene/scene.h"
#include "host/scene/transfer_function.h"
#include "host/io/volume.h"

namespace tinviz {

struct HistogramPlotOptions {
    int width = 640;
    int height = 320;
    bool log_counts = false;  // counts on a log scale (background peaks dwarf structures)
};

// What to draw for one channel; `opacity` is the channel's lookup table over `window` (as
// RenderSetup::unit_tables holds it; empty: no curve), `control_points` the Bezier points, if any.
struct ChannelPlot {
    std::string name;
    Rgb color{1, 1, 1};
    std::array<double, 2> window{0, 255};
    std::vector<float> opacity;
    std::vector<ControlPoint> control_points;
    // A colour ramp instead of one colour: RGB triples per entry over the window, as
    // RenderSetup::color_tables holds them; empty: `color` throughout. The bars take the
    // colour their values are rendered in.
    std::vector<float> colors;
};

// Where a plot puts its data: the plot area (pixel columns plot_left .. plot_left + width − 1,
// rows top .. top + height − 1), data values along x across the window, opacity 0 at the
// bottom row and 1 at the top row. Exposed so that tests and composed figures can find a
// value's pixel without re-deriving the margins (which depend on the labels' text sizes).
struct HistogramPlotLayout {
    int left = 0, top = 0, width = 0, height = 0;
    std::array<double, 2> window{0, 255};
    int column(double value) const;   // the pixel column that holds `value` (clamped inside)
    int row(double opacity) const;    // the pixel row of `opacity` (clamped inside)
};
HistogramPlotLayout histogramPlotLayout(const ChannelPlot& plot, const HistogramPlotOptions& options = {});

Image plotHistogram(const Volume& volume, int channel, const ChannelPlot& plot,
                    const HistogramPlotOptions& options = {});

// The plots of every channel of a resolved scene.
std::vector<Image> plotHistograms(const Volume& volume, const Scene& scene, const RenderSetup& setup,
                                  const HistogramPlotOptions& options = {});

}  // namespace tinviz
