#include "host/views/histogram_plot.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include <fmt/format.h>

#include "host/error.h"
#include "host/oiio/oiio_module.h"

namespace tinviz {

namespace {

using Color = Rgb;

const char* const kFont = "DejaVuSans";
// Dark greys as in the paper's tool: the plot area a shade lighter than the frame so that an
// empty histogram still shows where the data would be.
constexpr Color kBackground{0.05f, 0.05f, 0.055f};
constexpr Color kPlotArea{0.10f, 0.10f, 0.11f};
constexpr Color kGrid{0.19f, 0.19f, 0.20f};
constexpr Color kAxis{0.65f, 0.65f, 0.65f};
constexpr Color kLabel{0.85f, 0.85f, 0.85f};
constexpr Color kTitle{0.95f, 0.95f, 0.95f};
constexpr Color kPolygon{0.55f, 0.55f, 0.55f};
constexpr Color kOutline{0.0f, 0.0f, 0.0f};

int fontSize(const HistogramPlotOptions& o) { return std::clamp(std::min(o.height / 22, o.width / 40), 8, 18); }

// The curve must stand out against bars of any channel colour: white, unless some bar is
// itself whitish (a grey channel, a ramp to pale yellow), where a light cyan does.
Color curveColor(const ChannelPlot& plot) {
    float whitest = std::min({plot.color[0], plot.color[1], plot.color[2]});
    if (!plot.colors.empty()) {
        whitest = 0;
        for (std::size_t i = 0; i + 2 < plot.colors.size(); i += 3)
            whitest = std::max(whitest, std::min({plot.colors[i], plot.colors[i + 1], plot.colors[i + 2]}));
    }
    return whitest > 0.55f ? Color{0.3f, 0.9f, 1.0f} : Color{1.0f, 1.0f, 1.0f};
}

// Width of a label in pixels. Without a usable font the labels are skipped when drawn, but
// the margins must not depend on that, so an estimate stands in.
int textWidth(const std::string& text, int size) {
    const std::optional<int> width = oiioModule().textWidth(text, size, kFont);
    return width ? *width : int(std::lround(0.6 * size * double(text.size())));
}

std::string valueLabel(double v) {
    if (std::abs(v) < 1e-12) v = 0;  // no "-0"
    return fmt::format("{:g}", v);
}

// Rounded tick values strictly inside (lo, hi): a 1-2-5 step that gives three to five of them
// (four preferred), so that together with the window ends the axis has five to seven labels.
std::vector<double> niceTicks(double lo, double hi) {
    const double span_ = hi - lo;
    const int top = int(std::floor(std::log10(span_)));
    double best_step = 0;
    int best_score = 1 << 30;
    for (int e = top - 3; e <= top + 1; ++e)
        for (double m : {1.0, 2.0, 5.0}) {
            const double step = m * std::pow(10.0, e);
            const double first = std::floor(lo / step) + 1, last = std::ceil(hi / step) - 1;
            const int n = int(last - first + 1);
            const int score = std::abs(n - 4) + (n < 3 || n > 5 ? 100 : 0);
            if (n >= 1 && score < best_score) best_score = score, best_step = step;
        }
    std::vector<double> ticks;
    if (best_step == 0) return ticks;
    for (double k = std::floor(lo / best_step) + 1; k * best_step < hi; ++k) ticks.push_back(k * best_step);
    return ticks;
}

// Per plot column, the histogram over the window. Each column spans an equal slice of the
// window; where a slice holds one or more integer data values, the column shows their mean
// count (a density: a plain sum would make columns that happen to hold one value more than
// their neighbours stripe the plot); where the window is narrower than the plot, each column
// shows the value nearest its centre. Values outside the window are ignored (reported in the
// title row as fractions): clamping them into the end columns would turn the background peak
// below the window into a bar that dwarfs everything else.
std::vector<double> columnDensities(const std::vector<std::uint64_t>& hist, std::array<double, 2> window,
                                    int columns) {
    std::vector<double> density(std::size_t(columns), 0.0);
    const double lo = window[0], hi = window[1];
    const double per = (hi - lo) / columns;
    const std::int64_t first = std::max<std::int64_t>(std::int64_t(std::ceil(lo)), 0);
    const std::int64_t last = std::min<std::int64_t>(std::int64_t(std::floor(hi)), std::int64_t(hist.size()) - 1);
    if (first > last) return density;
    for (int i = 0; i < columns; ++i) {
        if (per < 1) {
            const auto v = std::clamp(std::int64_t(std::lround(lo + (i + 0.5) * per)), first, last);
            density[std::size_t(i)] = double(hist[std::size_t(v)]);
            continue;
        }
        const auto a = std::int64_t(std::ceil(lo + i * per));
        const auto b = i == columns - 1 ? std::int64_t(std::floor(hi)) : std::int64_t(std::ceil(lo + (i + 1) * per)) - 1;
        double sum = 0;
        for (std::int64_t v = std::max(a, first); v <= std::min(b, last); ++v) sum += double(hist[std::size_t(v)]);
        density[std::size_t(i)] = b >= a ? sum / double(b - a + 1) : 0.0;
    }
    return density;
}

// The table (entries evenly spaced over the window) at fraction u of the window, linearly
// interpolated as the casters read it.
double tableAt(const std::vector<float>& table, double u) {
    const double t = std::clamp(u, 0.0, 1.0) * double(table.size() - 1);
    const auto k = std::min(std::size_t(t), table.size() - 2);
    const double f = t - double(k);
    return table[k] * (1 - f) + table[k + 1] * f;
}

// A colour table (RGB per entry) at fraction u of the window, read like tableAt.
Color colorAt(const std::vector<float>& rgb, double u) {
    const std::size_t n = rgb.size() / 3;
    if (n < 2) return {rgb[0], rgb[1], rgb[2]};
    const double t = std::clamp(u, 0.0, 1.0) * double(n - 1);
    const auto k = std::min(std::size_t(t), n - 2);
    const float f = float(t - double(k));
    Color c{};
    for (std::size_t j = 0; j < 3; ++j) c[j] = rgb[3 * k + j] * (1 - f) + rgb[3 * (k + 1) + j] * f;
    return c;
}

struct Metrics {
    int font = 12;
    int tick = 4;
};

Metrics metrics(const HistogramPlotOptions& options) {
    Metrics m;
    m.font = fontSize(options);
    m.tick = std::max(3, m.font / 3);
    return m;
}

}  // namespace

int HistogramPlotLayout::column(double value) const {
    const double u = (value - window[0]) / (window[1] - window[0]);
    const double c = std::floor(u * width);
    return left + int(std::clamp(c, 0.0, double(width - 1)));
}

int HistogramPlotLayout::row(double opacity) const {
    const double r = std::round((1 - std::clamp(opacity, 0.0, 1.0)) * (height - 1));
    return top + int(r);
}

HistogramPlotLayout histogramPlotLayout(const ChannelPlot& plot, const HistogramPlotOptions& options) {
    if (!(plot.window[1] > plot.window[0]) || !std::isfinite(plot.window[0]) || !std::isfinite(plot.window[1]))
        throw Error(fmt::format("histogram of {}: the window [{:g}, {:g}] is empty", plot.name, plot.window[0],
                                plot.window[1]));
    const Metrics m = metrics(options);
    const int ylabel_w = std::max({textWidth("0", m.font), textWidth("0.5", m.font), textWidth("1", m.font)});
    const int lo_w = textWidth(valueLabel(plot.window[0]), m.font);
    const int hi_w = textWidth(valueLabel(plot.window[1]), m.font);
    HistogramPlotLayout l;
    l.window = plot.window;
    // Room for the opacity labels on the left and for the window ends' labels, which are
    // centred on the plot's first and last columns, on both sides.
    l.left = std::max(ylabel_w + m.tick + 8, lo_w / 2 + 4);
    const int right = std::max(hi_w / 2 + 4, m.font / 2 + 2);
    l.top = int(std::lround(m.font * 2.0));
    const int bottom = m.tick + 4 + int(std::lround(m.font * 1.4));
    l.width = options.width - l.left - right;
    l.height = options.height - l.top - bottom;
    if (l.width < 16 || l.height < 16)
        throw Error(fmt::format("histogram plot {}x{}: too small for its axes and labels", options.width,
                                options.height));
    return l;
}

Image plotHistogram(const Volume& volume, int channel, const ChannelPlot& plot, const HistogramPlotOptions& options) {
    if (channel < 0 || channel >= int(volume.channels.size()))
        throw Error(fmt::format("histogram: channel {} does not exist (the volume has {})", channel,
                                volume.channels.size()));
    const HistogramPlotLayout l = histogramPlotLayout(plot, options);
    const Metrics m = metrics(options);
    const int bottom_row = l.top + l.height - 1, right_col = l.left + l.width - 1;

    Image image(options.width, options.height);
    const std::unique_ptr<OiioCanvas> canvas = oiioModule().canvas(image);  // OpenImageIO's rules
    canvas->fill(kBackground);
    canvas->drawBox(l.left, l.top, right_col, bottom_row, kPlotArea, true);

    // Grid first so that bars and curve cover it.
    const std::vector<double> ticks = niceTicks(plot.window[0], plot.window[1]);
    for (double t : ticks) canvas->drawLine(l.column(t), l.top, l.column(t), bottom_row, kGrid, false);
    for (double o : {0.5, 1.0}) canvas->drawLine(l.left, l.row(o), right_col, l.row(o), kGrid, false);

    // Bars, scaled to the tallest column.
    const auto hist = histogram(volume, channel);
    const std::vector<double> density = columnDensities(hist, plot.window, l.width);
    const double peak = *std::max_element(density.begin(), density.end());
    const Color flat{plot.color[0], plot.color[1], plot.color[2]};
    if (peak > 0)
        for (int i = 0; i < l.width; ++i) {
            const Color bar = plot.colors.size() >= 3 ? colorAt(plot.colors, (i + 0.5) / l.width) : flat;
            const double d = density[std::size_t(i)];
            const double h = options.log_counts ? std::log10(1 + d) / std::log10(1 + peak) : d / peak;
            const int px = int(std::lround(h * l.height));
            if (px > 0) canvas->drawBox(l.left + i, bottom_row - px + 1, l.left + i, bottom_row, bar, true);
        }

    // Axes just outside the plot area, so that an opacity of 0 stays visible on top of them.
    canvas->drawLine(l.left - 1, l.top, l.left - 1, bottom_row + 1, kAxis, false);
    canvas->drawLine(l.left - 1, bottom_row + 1, right_col, bottom_row + 1, kAxis, false);

    // The control polygon under the curve, its points over it.
    const auto& points = plot.control_points;
    for (std::size_t k = 1; k < points.size(); ++k)
        canvas->drawLine(l.column(points[k - 1].x), l.row(points[k - 1].y), l.column(points[k].x),
                         l.row(points[k].y), kPolygon, false);

    // The opacity curve, sampled at every column's centre and two pixels thick.
    const Color curve = curveColor(plot);
    if (plot.opacity.size() >= 2) {
        int px = 0, py = 0;
        for (int i = 0; i < l.width; ++i) {
            const int x = l.left + i;
            const int y = l.row(tableAt(plot.opacity, (i + 0.5) / l.width));
            if (i > 0) {
                canvas->drawLine(px, py, x, y, curve, true);
                // The second pixel row lies inside the plot area: below the line at the top
                // row, above it elsewhere.
                const int dpy = py == l.top ? 1 : -1, dy = y == l.top ? 1 : -1;
                canvas->drawLine(px, py + dpy, x, y + dy, curve, true);
            }
            px = x, py = y;
        }
    }
    const int r = std::max(2, m.font / 5);
    for (const ControlPoint& p : points) {
        const int x = l.column(p.x), y = l.row(p.y);
        canvas->drawBox(x - r - 1, y - r - 1, x + r + 1, y + r + 1, kOutline, false);
        canvas->drawBox(x - r, y - r, x + r, y + r, curve, true);
    }

    // Tick marks and labels. Text failures (no font) leave an unlabelled but complete plot.
    // Interior ticks whose labels would touch a neighbour's are dropped; the window ends stay.
    struct Label {
        int x;
        std::string text;
        int begin, end;
    };
    std::vector<Label> labels;
    auto place = [&](int x, double v) {
        std::string text = valueLabel(v);
        const int w = textWidth(text, m.font);
        Label label{x, std::move(text), x - w / 2, x - w / 2 + w};
        const int gap = m.font / 2;
        for (const Label& other : labels)
            if (label.begin < other.end + gap && other.begin < label.end + gap) return;
        labels.push_back(std::move(label));
    };
    place(l.left, plot.window[0]);
    place(right_col, plot.window[1]);
    for (double t : ticks) place(l.column(t), t);
    const int label_y = bottom_row + 2 + m.tick + 2;
    for (const Label& label : labels) {
        canvas->drawLine(label.x, bottom_row + 2, label.x, bottom_row + 1 + m.tick, kAxis, false);
        canvas->drawText(label.x, label_y, label.text, m.font, kFont, kLabel, TextAlignX::Center,
                         TextAlignY::Top);
    }
    for (double o : {0.0, 0.5, 1.0}) {
        const int y = l.row(o);
        canvas->drawLine(l.left - 1 - m.tick, y, l.left - 2, y, kAxis, false);
        canvas->drawText(l.left - m.tick - 4, y, valueLabel(o), m.font, kFont, kLabel,
                         TextAlignX::Right, TextAlignY::Center);
    }

    // Title, and on the right what the window leaves out, since those voxels are not drawn.
    const std::string title =
        fmt::format("{}: {}, opacity", plot.name.empty() ? fmt::format("channel {}", channel) : plot.name,
                    options.log_counts ? "log counts" : "counts");
    const int baseline = int(std::lround(m.font * 1.4));
    canvas->drawText(l.left, baseline, title, m.font, kFont, kTitle, TextAlignX::Left, TextAlignY::Baseline);
    std::uint64_t total = 0, below = 0, above = 0;
    for (std::size_t v = 0; v < hist.size(); ++v) {
        total += hist[v];
        if (double(v) < plot.window[0]) below += hist[v];
        if (double(v) > plot.window[1]) above += hist[v];
    }
    if (total > 0) {
        const int small = std::max(7, m.font * 4 / 5);
        const std::string note = fmt::format("outside window: {:.1f}% below, {:.1f}% above",
                                             100.0 * double(below) / double(total), 100.0 * double(above) / double(total));
        if (l.left + textWidth(title, m.font) + m.font + textWidth(note, small) <= right_col)
            canvas->drawText(right_col, baseline, note, small, kFont, kLabel, TextAlignX::Right,
                          TextAlignY::Baseline);
    }
    return image;
}

std::vector<Image> plotHistograms(const Volume& volume, const Scene& scene, const RenderSetup& setup,
                                  const HistogramPlotOptions& options) {
    std::vector<Image> plots;
    for (int c = 0; c < setup.channel_count(); ++c) {
        const TzChannelParams& ch = setup.params.channels[c];
        ChannelPlot plot;
        plot.name = setup.channel_names[std::size_t(c)];
        plot.color = {ch.color[0], ch.color[1], ch.color[2]};
        plot.window = {double(ch.window_low), double(ch.window_high)};
        const auto first = setup.unit_tables.begin() + ch.lut_offset;
        plot.opacity.assign(first, first + ch.lut_size);
        if (ch.color_ramp) {
            const auto rgb = setup.color_tables.begin() + 3 * std::ptrdiff_t(ch.lut_offset);
            plot.colors.assign(rgb, rgb + 3 * std::ptrdiff_t(ch.lut_size));
        }
        if (c < int(scene.channels.size())) plot.control_points = scene.channels[std::size_t(c)].bezier;
        plots.push_back(plotHistogram(volume, c, plot, options));
    }
    return plots;
}

}  // namespace tinviz
