// Histogram plots: bars, the opacity curve, control points and axes land on the right pixels,
// and `tinviz histogram` writes one plot per channel.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sys/wait.h>

#include "host/error.h"
#include "host/views/histogram_plot.h"
#include "host/io/image_io.h"
#include "host/scene/scene.h"
#include "tests/support/test_cli.h"
#include "tests/support/test_volumes.h"

namespace {

namespace fs = std::filesystem;
using namespace tinviz;

using test::CliRun;
using test::readFile;
using test::runCli;
fs::path scratch(const std::string& name) { return test::scratchDir("histogram", name); }

bool isColor(const Image& image, int x, int y, const Rgb& c, float tolerance = 1e-4f) {
    const float* p = image.pixel(x, y);
    for (int k = 0; k < 3; ++k)
        if (std::abs(p[k] - c[k]) > tolerance) return false;
    return true;
}

const Rgb kWhite{1, 1, 1};

// A channel whose voxels all hold one value (8-bit).
Volume uniformVolume(int value) {
    return test::makeVolume({16, 16, 4}, {1, 1, 1}, 1, [value](int, int, int, int) { return value; });
}

// Every 8-bit value equally often: bars of equal height across the whole window.
Volume rampVolume() {
    return test::makeVolume({256, 4, 1}, {1, 1, 1}, 1, [](int, int x, int, int) { return x; });
}

ChannelPlot basePlot(Rgb color) {
    ChannelPlot plot;
    plot.name = "test";
    plot.color = color;
    plot.window = {0, 255};
    return plot;
}

TEST(HistogramPlot, HasTheRequestedSize) {
    HistogramPlotOptions options;
    options.width = 500;
    options.height = 250;
    const Image image = plotHistogram(uniformVolume(7), 0, basePlot({1, 0, 0}), options);
    EXPECT_EQ(image.width, 500);
    EXPECT_EQ(image.height, 250);
    EXPECT_EQ(image.rgb.size(), std::size_t(500 * 250 * 3));

    options.width = 20;
    EXPECT_THROW(plotHistogram(uniformVolume(7), 0, basePlot({1, 0, 0}), options), Error);
    EXPECT_THROW(plotHistogram(uniformVolume(7), 1, basePlot({1, 0, 0}), {}), Error);
}

TEST(HistogramPlot, OneValueGivesOneBarInTheChannelColour) {
    const Rgb green{0, 1, 0};
    const ChannelPlot plot = basePlot(green);
    const Image image = plotHistogram(uniformVolume(100), 0, plot);
    const HistogramPlotLayout l = histogramPlotLayout(plot);
    const int bottom = l.row(0), top = l.row(1);
    const int bar = l.column(100);
    // The only bin is the tallest: its bar fills the column from the bottom to the top.
    EXPECT_TRUE(isColor(image, bar, bottom, green));
    EXPECT_TRUE(isColor(image, bar, top, green));
    EXPECT_TRUE(isColor(image, bar, (top + bottom) / 2, green));
    // Nothing else is: every green column of the bottom row shows value 100 (the columns
    // whose centre is nearest 100, as 256 values spread over more columns than that).
    int green_columns = 0;
    for (int x = 0; x < image.width; ++x)
        if (isColor(image, x, bottom, green)) {
            ++green_columns;
            EXPECT_GE(x, l.column(99.5)) << "x " << x;
            EXPECT_LE(x, l.column(100.5)) << "x " << x;
        }
    EXPECT_GE(green_columns, 1);
    for (int y = 0; y < image.height; ++y)
        for (int x : {l.column(20), l.column(90), l.column(110), l.column(250)})
            EXPECT_FALSE(isColor(image, x, y, green)) << "x " << x << " y " << y;
}

TEST(HistogramPlot, ValuesOutsideTheWindowAreIgnored) {
    ChannelPlot plot = basePlot({0, 1, 0});
    plot.window = {120, 200};
    // Every voxel lies below the window: clamped into the first column, they would fill it.
    const Image image = plotHistogram(uniformVolume(100), 0, plot);
    const HistogramPlotLayout l = histogramPlotLayout(plot);
    for (int x = l.left; x < l.left + l.width; ++x)
        EXPECT_FALSE(isColor(image, x, l.row(0), plot.color)) << "x " << x;
}

TEST(HistogramPlot, StepCurveRunsAlongTheBottomThenTheTop) {
    const Rgb red{1, 0, 0};
    ChannelPlot plot = basePlot(red);
    plot.opacity.assign(256, 0.0f);
    for (int i = 128; i < 256; ++i) plot.opacity[std::size_t(i)] = 1.0f;
    const Image image = plotHistogram(rampVolume(), 0, plot);
    const HistogramPlotLayout l = histogramPlotLayout(plot);
    for (double v : {10.0, 40.0, 64.0, 100.0, 120.0}) {
        const int x = l.column(v);
        EXPECT_TRUE(isColor(image, x, l.row(0), kWhite)) << "value " << v;
        EXPECT_FALSE(isColor(image, x, l.row(1), kWhite)) << "value " << v;
        EXPECT_TRUE(isColor(image, x, l.row(0.5), red)) << "value " << v;  // the bars under the curve
    }
    for (double v : {135.0, 160.0, 192.0, 220.0, 250.0}) {
        const int x = l.column(v);
        EXPECT_TRUE(isColor(image, x, l.row(1), kWhite)) << "value " << v;
        EXPECT_FALSE(isColor(image, x, l.row(0), kWhite)) << "value " << v;
        EXPECT_TRUE(isColor(image, x, l.row(0.5), red)) << "value " << v;
    }
    // The step itself is a vertical run of curve pixels at the window's middle.
    int rising = 0;
    for (int x = l.column(126); x <= l.column(130); ++x)
        if (isColor(image, x, l.row(0.5), kWhite)) ++rising;
    EXPECT_GE(rising, 1);
}

TEST(HistogramPlot, LogScaleShowsASmallBinThatLinearLeavesEmpty) {
    // 9999 voxels at 50, one at 200.
    const Volume volume =
        test::makeVolume({100, 100, 1}, {1, 1, 1}, 1, [](int, int x, int y, int) { return x + y == 0 ? 200 : 50; });
    const Rgb cyan{0, 1, 1};
    const ChannelPlot plot = basePlot(cyan);
    HistogramPlotOptions options;
    const HistogramPlotLayout l = histogramPlotLayout(plot, options);
    auto barHeight = [&](const Image& image, double value) {
        int n = 0;
        for (int y = l.top; y < l.top + l.height; ++y) n += isColor(image, l.column(value), y, cyan) ? 1 : 0;
        return n;
    };
    const Image linear = plotHistogram(volume, 0, plot, options);
    options.log_counts = true;
    const Image log = plotHistogram(volume, 0, plot, options);
    EXPECT_EQ(barHeight(linear, 50), l.height);
    EXPECT_EQ(barHeight(log, 50), l.height);
    EXPECT_EQ(barHeight(linear, 200), 0);
    // log10(2) / log10(10000) of the plot's height.
    EXPECT_NEAR(barHeight(log, 200), std::log10(2.0) / std::log10(10000.0) * l.height, 1.5);
    EXPECT_GT(barHeight(log, 200), 5);
}

TEST(HistogramPlot, ControlPointsAndPolygonAreDrawnWhereTheyBelong) {
    const Rgb blue{0, 0, 1};
    ChannelPlot plot = basePlot(blue);
    plot.control_points = {{0, 0}, {128, 1}, {255, 0}};
    const Image image = plotHistogram(uniformVolume(30), 0, plot);
    const HistogramPlotLayout l = histogramPlotLayout(plot);
    // The squares, filled in the curve's colour with a dark outline.
    for (const ControlPoint& p : plot.control_points) {
        EXPECT_TRUE(isColor(image, l.column(p.x), l.row(p.y), kWhite)) << "point " << p.x;
        EXPECT_TRUE(isColor(image, l.column(p.x) + 1, l.row(p.y), kWhite)) << "point " << p.x;
    }
    const int x = l.column(128), y = l.row(1);
    int r = 1;
    while (isColor(image, x + r, y, kWhite)) ++r;
    EXPECT_LE(r, 8) << "a small square";
    EXPECT_TRUE(isColor(image, x + r, y, {0, 0, 0})) << "its outline";
    EXPECT_FALSE(isColor(image, x + r + 4, y, kWhite));
    EXPECT_FALSE(isColor(image, x, l.row(0.5), kWhite));  // nothing between the points
    // The control polygon: grey pixels on the segment between the first two points.
    const int px = l.column(64);
    int grey = 0;
    for (int py = l.top; py < l.top + l.height; ++py) {
        const float* c = image.pixel(px, py);
        if (std::abs(c[0] - 0.55f) < 1e-3f && c[0] == c[1] && c[1] == c[2]) {
            ++grey;
            EXPECT_NEAR(py, l.row(0.5), 3) << "polygon at the segment's middle";
        }
    }
    EXPECT_GE(grey, 1);
}

TEST(HistogramPlot, ColourRampColoursTheBarsAndAWhitishOneChangesTheCurve) {
    ChannelPlot plot = basePlot({0, 0, 1});
    // Red at the window's low end to pale grey at its top, in three entries.
    plot.colors = {1, 0, 0, 0.9f, 0.45f, 0.45f, 0.8f, 0.9f, 0.9f};
    plot.opacity.assign(256, 0.0f);
    const Image image = plotHistogram(rampVolume(), 0, plot);
    const HistogramPlotLayout l = histogramPlotLayout(plot);
    const float* low = image.pixel(l.column(2), l.row(0.5));
    const float* high = image.pixel(l.column(252), l.row(0.5));
    EXPECT_NEAR(low[0], 1.0f, 0.02f);
    EXPECT_NEAR(low[1], 0.0f, 0.02f);
    EXPECT_NEAR(high[0], 0.8f, 0.02f);
    EXPECT_NEAR(high[2], 0.9f, 0.02f);
    // White would vanish on the pale end: the curve is drawn in another colour.
    EXPECT_FALSE(isColor(image, l.column(100), l.row(0), kWhite));
    EXPECT_TRUE(isColor(image, l.column(100), l.row(0), {0.3f, 0.9f, 1.0f}));
}

TEST(HistogramPlot, AxesCarryLabels) {
    const ChannelPlot plot = basePlot({1, 0, 0});
    const Image image = plotHistogram(uniformVolume(100), 0, plot);
    const HistogramPlotLayout l = histogramPlotLayout(plot);
    // Light text pixels below the x axis (tick labels) and left of the y axis.
    auto bright = [&](int x0, int y0, int x1, int y1) {
        int n = 0;
        for (int y = y0; y < y1; ++y)
            for (int x = x0; x < x1; ++x) n += image.pixel(x, y)[1] > 0.5f ? 1 : 0;
        return n;
    };
    EXPECT_GT(bright(0, l.top + l.height + 6, image.width, image.height), 50);
    EXPECT_GT(bright(0, l.top, l.left - 6, l.top + l.height), 10);
    EXPECT_GT(bright(0, 0, image.width, l.top), 50);  // the title
}

TEST(HistogramPlot, PlotsEveryChannelOfAScene) {
    const Volume volume = test::makeVolume({32, 32, 4}, {1, 1, 1}, 2, [](int c, int x, int, int) { return c * 40 + x; });
    Scene scene;
    scene.channels.resize(1);
    scene.channels[0].color = Rgb{1, 0, 1};
    scene.channels[0].window = std::array<double, 2>{0, 100};
    scene.channels[0].bezier = {{0, 0}, {50, 0.5}, {100, 1}};
    const RenderSetup setup = resolveScene(scene, volume);
    HistogramPlotOptions options;
    options.width = 400;
    options.height = 240;
    const std::vector<Image> plots = plotHistograms(volume, scene, setup, options);
    ASSERT_EQ(plots.size(), 2u);
    for (const Image& p : plots) {
        EXPECT_EQ(p.width, 400);
        EXPECT_EQ(p.height, 240);
    }
    // Channel 0: magenta bars for values 0..31 (the left third of the window), the middle
    // control point as a square, the linear curve through it.
    ChannelPlot plot;
    plot.window = {0, 100};
    const HistogramPlotLayout l = histogramPlotLayout(plot, options);
    EXPECT_TRUE(isColor(plots[0], l.column(15), l.row(0.1), {1, 0, 1}));
    EXPECT_TRUE(isColor(plots[0], l.column(50), l.row(0.5), kWhite));
    bool curve = false;  // the curve at 0.8, give or take its sampling at column centres
    for (int y = l.row(0.8) - 2; y <= l.row(0.8) + 2; ++y) curve = curve || isColor(plots[0], l.column(80), y, kWhite);
    EXPECT_TRUE(curve);
}

// ---- the command line ----

TEST(HistogramCli, DemoWritesOnePlotPerChannel) {
    const fs::path dir = scratch("demo");
    const CliRun r = runCli("histogram --demo --log --width 480 --height 240 -o " + (dir / "out").string(), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    for (int c = 0; c < 3; ++c) {
        const fs::path file = dir / "out" / ("histogram-" + std::to_string(c) + ".png");
        ASSERT_TRUE(fs::exists(file)) << file;
        const Image image = readImage(file.string());
        EXPECT_EQ(image.width, 480);
        EXPECT_EQ(image.height, 240);
    }
    EXPECT_FALSE(fs::exists(dir / "out" / "histogram-3.png"));
}

TEST(HistogramCli, RealStackWritesThreePlots) {
    const std::string stack = std::string(TINVIZ_SHARED_DATA_DIR) + "/mesc-spindle-3ch.tif";
    if (!fs::exists(stack)) GTEST_SKIP() << "real stacks not found in " << TINVIZ_SHARED_DATA_DIR << " (../shared/data)";
    const fs::path dir = scratch("mesc");
    const CliRun r = runCli("histogram " + stack + " -o " + (dir / "out").string(), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    int files = 0;
    for (const auto& e : fs::directory_iterator(dir / "out")) files += e.is_regular_file() ? 1 : 0;
    EXPECT_EQ(files, 3);
    for (int c = 0; c < 3; ++c) {
        const Image image = readImage((dir / "out" / ("histogram-" + std::to_string(c) + ".png")).string());
        EXPECT_EQ(image.width, 640);
        EXPECT_EQ(image.height, 320);
    }
}

TEST(HistogramCli, MissingInputFailsWithOneLineAndNoFiles) {
    const fs::path dir = scratch("missing");
    const CliRun r = runCli("histogram " + (dir / "nope.tif").string() + " -o " + (dir / "out").string(), dir);
    EXPECT_NE(r.exit_code, 0);
    ASSERT_FALSE(r.err.empty());
    EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << "one line: " << r.err;
    EXPECT_NE(r.err.find("nope.tif"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(dir / "out") && !fs::is_empty(dir / "out"));
}

}  // namespace
