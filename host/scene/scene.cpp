#include "host/scene/scene.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "host/accel/pyramid.h"
#include "host/error.h"
#include "host/scene/json_input.h"

namespace tinviz {

using nlohmann::json;

namespace {

// Reads typed fields out of one JSON object, naming the field in every error and refusing
// keys it does not know (a misspelt key would otherwise be silently ignored).
class FieldReader {
public:
    FieldReader(const json& object, std::string path, std::string origin)
        : object_(object), path_(std::move(path)), origin_(std::move(origin)) {
        if (!object_.is_object()) fail(path_, "expected an object");
    }

    [[noreturn]] void fail(const std::string& field, const std::string& problem) const {
        throw Error(fmt::format("{}: {}: {}", origin_, field, problem));
    }
    std::string field(const char* key) const { return path_.empty() ? key : path_ + "." + key; }

    const json* find(const char* key) {
        known_.insert(key);
        auto it = object_.find(key);
        return it == object_.end() ? nullptr : &*it;
    }

    std::optional<double> number(const char* key, double lo, double hi) {
        const json* v = find(key);
        if (!v) return std::nullopt;
        if (!v->is_number()) fail(field(key), "expected a number");
        const double x = v->get<double>();
        if (!std::isfinite(x) || x < lo || x > hi)
            fail(field(key), fmt::format("{} is outside [{}, {}]", x, lo, hi));
        return x;
    }
    std::optional<bool> boolean(const char* key) {
        const json* v = find(key);
        if (!v) return std::nullopt;
        if (v->is_boolean()) return v->get<bool>();
        if (v->is_string() && (*v == "on" || *v == "off")) return *v == "on";
        fail(field(key), "expected true/false (or \"on\"/\"off\")");
    }
    std::optional<std::string> string(const char* key) {
        const json* v = find(key);
        if (!v) return std::nullopt;
        if (!v->is_string()) fail(field(key), "expected a string");
        return v->get<std::string>();
    }
    template <std::size_t N>
    std::optional<std::array<double, N>> numbers(const char* key, double lo, double hi) {
        const json* v = find(key);
        if (!v) return std::nullopt;
        if (!v->is_array() || v->size() != N)
            fail(field(key), fmt::format("expected an array of {} numbers", N));
        std::array<double, N> out{};
        for (std::size_t i = 0; i < N; ++i) {
            if (!(*v)[i].is_number()) fail(field(key), fmt::format("element {} is not a number", i));
            out[i] = (*v)[i].get<double>();
            if (!std::isfinite(out[i]) || out[i] < lo || out[i] > hi)
                fail(field(key), fmt::format("element {} = {} is outside [{}, {}]", i, out[i], lo, hi));
        }
        return out;
    }
    std::optional<Rgb> color(const char* key) {
        auto c = numbers<3>(key, 0.0, 1.0);
        if (!c) return std::nullopt;
        return Rgb{float((*c)[0]), float((*c)[1]), float((*c)[2])};
    }
    void refuseUnknown() const {
        for (auto it = object_.begin(); it != object_.end(); ++it)
            if (!known_.count(it.key())) fail(field(it.key().c_str()), "unknown field");
    }

private:
    const json& object_;
    std::string path_;
    std::string origin_;
    std::set<std::string> known_;
};

constexpr double kHuge = 1e9;

ChannelSettings parseChannel(const json& j, const std::string& path, const std::string& origin) {
    FieldReader r(j, path, origin);
    ChannelSettings c;
    c.name = r.string("name");
    c.color = r.color("color");
    c.window = r.numbers<2>("window", 0, 65535);
    if (c.window && !((*c.window)[0] < (*c.window)[1]))
        r.fail(r.field("window"), "low must be below high");
    if (auto p = r.numbers<2>("auto_window", 0, 100)) {
        if (!((*p)[0] < (*p)[1])) r.fail(r.field("auto_window"), "low percentile must be below high");
        c.auto_window_percentiles = *p;
    }
    if (const json* t = r.find("transfer")) {
        FieldReader tr(*t, r.field("transfer"), origin);
        if (auto ramp = tr.numbers<2>("ramp", 0, 1)) {
            if ((*ramp)[0] > (*ramp)[1]) tr.fail(tr.field("ramp"), "from must not exceed to");
            c.transfer.from = (*ramp)[0];
            c.transfer.to = (*ramp)[1];
        }
        if (auto m = tr.number("max_opacity", 0, 1)) c.transfer.max_opacity = *m;
        if (const json* points = tr.find("bezier")) {
            // [[x, y], ...]: x a data value, y an opacity; checked against the window when
            // the scene is resolved (the window may come from the data).
            const std::string field = tr.field("bezier");
            if (!points->is_array()) r.fail(field, "expected an array of [value, opacity] points");
            if (points->size() > kMaxControlPoints)
                r.fail(field, fmt::format("{} control points: at most {} are allowed", points->size(), kMaxControlPoints));
            for (std::size_t i = 0; i < points->size(); ++i) {
                const json& p = (*points)[i];
                if (!p.is_array() || p.size() != 2 || !p[0].is_number() || !p[1].is_number())
                    r.fail(fmt::format("{}[{}]", field, i), "expected [value, opacity]");
                c.bezier.push_back({p[0].get<double>(), p[1].get<double>()});
            }
            if (tr.find("ramp") || tr.find("max_opacity")) r.fail(field, "give a ramp or a Bezier curve, not both");
        }
        tr.refuseUnknown();
    }
    if (const json* stops = r.find("color_ramp")) {
        const std::string field = r.field("color_ramp");
        if (!stops->is_array() || stops->size() < 2) r.fail(field, "expected at least two [value, [r, g, b]] stops");
        for (std::size_t i = 0; i < stops->size(); ++i) {
            const json& s = (*stops)[i];
            const std::string stop = fmt::format("{}[{}]", field, i);
            if (!s.is_array() || s.size() != 2 || !s[0].is_number() || !s[1].is_array() || s[1].size() != 3)
                r.fail(stop, "expected [value, [r, g, b]]");
            Rgb rgb{};
            for (int k = 0; k < 3; ++k) {
                if (!s[1][k].is_number()) r.fail(stop, "colour components must be numbers");
                const double v = s[1][k].get<double>();
                if (!(v >= 0 && v <= 1)) r.fail(stop, fmt::format("colour component {} = {} is outside [0, 1]", k, v));
                rgb[k] = float(v);
            }
            const double value = s[0].get<double>();
            if (!std::isfinite(value) || (!c.color_ramp.empty() && value <= c.color_ramp.back().first))
                r.fail(stop, "stop values must be finite and increasing");
            c.color_ramp.emplace_back(value, rgb);
        }
        if (c.color) r.fail(field, "give color or color_ramp, not both");
    }
    if (const json* steps = r.find("preprocess")) c.preprocess = parsePipeline(*steps, r.field("preprocess"), origin);
    if (auto v = r.boolean("visible")) c.visible = *v;
    if (auto v = r.string("mode")) c.mode = parseRenderMode(*v, fmt::format("{}: {}", origin, r.field("mode")));
    c.iso_value = r.number("iso_value", -kHuge, kHuge);
    r.refuseUnknown();
    return c;
}

std::optional<Vec3> vec3(FieldReader& r, const char* key) {
    auto v = r.numbers<3>(key, -kHuge, kHuge);
    if (!v) return std::nullopt;
    return Vec3{(*v)[0], (*v)[1], (*v)[2]};
}

// render.clip_planes: [{"point": [x, y, z], "normal": [x, y, z]}, ...]
std::vector<ClipPlane> parseClipPlanes(const json& planes, const std::string& field, const std::string& origin) {
    if (!planes.is_array()) throw Error(fmt::format("{}: {}: expected an array of {{\"point\", \"normal\"}} objects", origin, field));
    if (planes.size() > TZ_MAX_CLIP_PLANES)
        throw Error(fmt::format("{}: {}: {} planes: at most {} are allowed", origin, field, planes.size(), TZ_MAX_CLIP_PLANES));
    std::vector<ClipPlane> out;
    for (std::size_t i = 0; i < planes.size(); ++i) {
        FieldReader p(planes[i], fmt::format("{}[{}]", field, i), origin);
        const auto point = vec3(p, "point");
        const auto normal = vec3(p, "normal");
        if (!point || !normal) p.fail(p.field(point ? "normal" : "point"), "missing (a plane needs a point and a normal)");
        p.refuseUnknown();
        out.push_back({*point, *normal});
    }
    return out;
}

}  // namespace

const char* renderModeName(RenderMode mode) {
    switch (mode) {
        case RenderMode::Composite: return "composite";
        case RenderMode::Mip: return "mip";
        case RenderMode::Additive: return "additive";
        case RenderMode::Iso: return "iso";
    }
    return "?";
}

RenderMode parseRenderMode(const std::string& name, const std::string& field) {
    for (RenderMode m : {RenderMode::Composite, RenderMode::Mip, RenderMode::Additive, RenderMode::Iso})
        if (name == renderModeName(m)) return m;
    throw Error(fmt::format("{}: \"{}\": expected composite, mip, additive or iso", field, name));
}

Scene parseScene(const std::string& text, const std::string& origin) {
    const json root = parseJson(text, origin);
    FieldReader r(root, "", origin);
    Scene scene;
    if (const json* channels = r.find("channels")) {
        if (!channels->is_array()) r.fail("channels", "expected an array of channel objects");
        if (channels->size() > TZ_MAX_CHANNELS)
            r.fail("channels", fmt::format("at most {} channels are supported", TZ_MAX_CHANNELS));
        for (std::size_t i = 0; i < channels->size(); ++i)
            scene.channels.push_back(parseChannel((*channels)[i], fmt::format("channels[{}]", i), origin));
    }
    if (const json* cam = r.find("camera")) {
        FieldReader c(*cam, "camera", origin);
        scene.camera.eye = vec3(c, "eye");
        scene.camera.look_at = vec3(c, "look_at");
        scene.camera.direction = vec3(c, "direction");
        scene.camera.up = vec3(c, "up");
        scene.camera.fov_deg = c.number("fov_deg", 1e-3, 179.9);
        scene.camera.eye_distance_px = c.number("eye_distance_px", 1e-3, kHuge);
        if (scene.camera.look_at && scene.camera.direction)
            c.fail("camera", "give look_at or direction, not both");
        if (scene.camera.fov_deg && scene.camera.eye_distance_px)
            c.fail("camera", "give fov_deg or eye_distance_px, not both");
        c.refuseUnknown();
    }
    if (const json* light = r.find("lighting")) {
        FieldReader l(*light, "lighting", origin);
        auto& s = scene.lighting;
        if (auto v = l.boolean("shading")) s.shading = *v;
        if (auto v = l.number("ambient", 0, 1)) s.ambient = *v;
        if (auto v = l.number("diffuse", 0, 1)) s.diffuse = *v;
        if (auto v = l.number("specular", 0, 1)) s.specular = *v;
        if (auto v = l.number("shininess", 0, 256)) {
            if (*v != std::floor(*v)) l.fail(l.field("shininess"), "expected an integer exponent");
            s.shininess = int(*v);
        }
        l.refuseUnknown();
    }
    if (const json* render = r.find("render")) {
        FieldReader g(*render, "render", origin);
        auto& s = scene.render;
        if (auto v = g.number("width", 1, 16384)) s.width = int(*v);
        if (auto v = g.number("height", 1, 16384)) s.height = int(*v);
        s.step_um = g.number("step_um", 1e-6, kHuge);
        s.opacity_unit_um = g.number("opacity_unit_um", 1e-6, kHuge);
        if (auto v = g.string("classification")) {
            if (*v == "post") s.classification = Classification::Post;
            else if (*v == "pre") s.classification = Classification::Pre;
            else g.fail(g.field("classification"), "expected \"post\" or \"pre\", got \"" + *v + "\"");
        }
        if (auto v = g.number("early_termination", 0, 0.999)) s.termination_tau = *v;
        if (auto v = g.boolean("jitter")) s.jitter = *v;
        if (auto v = g.string("sampling")) {
            if (*v == "exact") s.sampling = Sampling::Exact;
            else if (*v == "adaptive") s.sampling = Sampling::Adaptive;
            else g.fail(g.field("sampling"), "expected \"exact\" or \"adaptive\", got \"" + *v + "\"");
        }
        if (auto v = g.number("adaptive_tolerance", 0, 1)) s.adaptive_tolerance = *v;
        if (auto v = g.string("lod")) {
            if (*v == "on") s.lod = true;
            else if (*v == "off") s.lod = false;
            else g.fail(g.field("lod"), "expected \"on\" or \"off\", got \"" + *v + "\"");
        }
        if (auto v = g.number("lod_bias", -kMaxLodBias, kMaxLodBias)) s.lod_bias = *v;
        if (auto v = g.string("stored_levels")) {
            if (*v == "on") s.stored_levels = true;
            else if (*v == "off") s.stored_levels = false;
            else g.fail(g.field("stored_levels"), "expected \"on\" or \"off\", got \"" + *v + "\"");
        }
        if (auto v = g.string("mode")) s.mode = parseRenderMode(*v, fmt::format("{}: {}", origin, g.field("mode")));
        s.crop = g.numbers<6>("crop", -kHuge, kHuge);
        if (const json* planes = g.find("clip_planes")) s.clip_planes = parseClipPlanes(*planes, g.field("clip_planes"), origin);
        g.refuseUnknown();
    }
    if (auto bg = r.color("background")) scene.render.background = *bg;
    r.refuseUnknown();
    return scene;
}

Scene loadScene(const std::string& path) { return parseScene(readTextFile(path, "scene file"), path); }

int tableEntries(SampleType type) {
    // 8-bit data: one entry per value, as in the paper. 16-bit data: 4096 entries over the
    // window, read with linear interpolation (measured in docs/transfer-functions.md).
    return type == SampleType::UInt8 ? 256 : 4096;
}

Rgb defaultChannelColor(int channel, const std::string& name) {
    std::string lower = name;
    std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    static const std::pair<const char*, Rgb> named[] = {
        {"green", {0, 1, 0}},  {"red", {1, 0, 0}},     {"blue", {0, 0, 1}},   {"cyan", {0, 1, 1}},
        {"magenta", {1, 0, 1}}, {"yellow", {1, 1, 0}}, {"orange", {1, 0.5f, 0}}, {"gray", {0.8f, 0.8f, 0.8f}},
        {"grey", {0.8f, 0.8f, 0.8f}}};
    for (const auto& [word, rgb] : named)
        if (lower.find(word) != std::string::npos) return rgb;
    static const Rgb fiji[] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0.8f, 0.8f, 0.8f},
                               {0, 1, 1}, {1, 0, 1}, {1, 1, 0}, {1, 0.5f, 0}};
    return fiji[channel % 8];
}

namespace {

// A colour ramp at one data value: linear between stops, constant beyond the ends.
Rgb colorAt(const std::vector<std::pair<double, Rgb>>& stops, double value) {
    if (value <= stops.front().first) return stops.front().second;
    for (std::size_t i = 1; i < stops.size(); ++i)
        if (value <= stops[i].first) {
            const auto& [x0, c0] = stops[i - 1];
            const auto& [x1, c1] = stops[i];
            const float w = float((value - x0) / (x1 - x0));
            return {c0[0] + (c1[0] - c0[0]) * w, c0[1] + (c1[1] - c0[1]) * w, c0[2] + (c1[2] - c0[2]) * w};
        }
    return stops.back().second;
}

// Where a ramp starts, as a fraction of the window: given, or the 95th percentile's place.
double rampStart(const RampTransfer& t, double percentile95, const std::array<double, 2>& window) {
    return t.from.value_or(std::clamp((percentile95 - window[0]) / (window[1] - window[0]), 0.0, std::min(t.to, 0.95)));
}

}  // namespace

std::vector<ControlPoint> transferAsBezier(const Scene& scene, int channel, const RenderSetup& setup,
                                           const ChannelHistograms& histograms) {
    const ChannelSettings s =
        channel < int(scene.channels.size()) ? scene.channels[std::size_t(channel)] : ChannelSettings{};
    if (!s.bezier.empty()) return s.bezier;
    const TzChannelParams& ch = setup.params.channels[channel];
    const std::array<double, 2> window{ch.window_low, ch.window_high};
    const auto stats = statsFromHistogram(histograms[std::size_t(channel)], {95});
    const double from = rampStart(s.transfer, stats.percentile(95), window);
    const double to = std::max(from, s.transfer.to);
    const auto value = [&](double u) { return window[0] + u * (window[1] - window[0]); };
    const double top = s.transfer.max_opacity;
    if (to > from) return {{value(from), 0}, {value(to), top}};
    // A ramp with no width is a step: two points on each side of one value.
    return {{window[0], 0}, {value(from), 0}, {value(from), top}, {window[1], top}};
}

ChannelHistograms channelHistograms(const Volume& volume) {
    ChannelHistograms all;
    for (int c = 0; c < int(volume.channels.size()); ++c) all.push_back(histogram(volume, c));
    return all;
}

// The crop box, clamped to the volume's box (so that a box holding the whole volume changes
// nothing, bit for bit), and the planes as (unit normal, offset).
void resolveClipping(const RenderSettings& r, const std::array<double, 3>& extent, TzRenderParams& p) {
    for (int a = 0; a < 3; ++a) {
        p.crop_min[a] = 0.0f;
        p.crop_max[a] = float(extent[a]);
    }
    if (r.crop) {
        const auto& c = *r.crop;
        for (int a = 0; a < 3; ++a) {
            if (!(c[a] < c[a + 3]))
                throw Error(fmt::format("render.crop: {} = {} must be below {} = {}", "XYZ"[a] + std::string("0"), c[a],
                                        "XYZ"[a] + std::string("1"), c[a + 3]));
            p.crop_min[a] = float(std::clamp(c[a], 0.0, extent[a]));
            p.crop_max[a] = float(std::clamp(c[a + 3], 0.0, extent[a]));
        }
        // A box that holds no part of the volume (at most a face of it): a point outside
        // the volume's box, which no sample reaches.
        for (int a = 0; a < 3; ++a)
            if (!(p.crop_min[a] < p.crop_max[a])) {
                for (int b = 0; b < 3; ++b) p.crop_min[b] = p.crop_max[b] = -1.0f;
                break;
            }
    }
    if (r.clip_planes.size() > TZ_MAX_CLIP_PLANES)
        throw Error(fmt::format("render.clip_planes: {} planes: at most {} are allowed", r.clip_planes.size(),
                                TZ_MAX_CLIP_PLANES));
    p.clip_plane_count = int(r.clip_planes.size());
    for (std::size_t i = 0; i < r.clip_planes.size(); ++i) {
        const ClipPlane& plane = r.clip_planes[i];
        const double len = length(plane.normal);
        if (!(len > 1e-12))
            throw Error(fmt::format("render.clip_planes[{}].normal: a plane needs a non-zero normal", i));
        const Vec3 n = (1.0 / len) * plane.normal;
        for (int a = 0; a < 3; ++a) p.clip_planes[i][a] = float(n[a]);
        p.clip_planes[i][3] = float(-(n[0] * plane.point[0] + n[1] * plane.point[1] + n[2] * plane.point[2]));
    }
}

RenderSetup resolveScene(const Scene& scene, const Volume& volume, const ChannelHistograms* histograms) {
    const int channel_count = int(volume.channels.size());
    if (channel_count < 1) throw Error("volume has no channels");
    if (channel_count > TZ_MAX_CHANNELS)
        throw Error(fmt::format("volume has {} channels; at most {} can be rendered together",
                                channel_count, TZ_MAX_CHANNELS));
    if (int(scene.channels.size()) > channel_count)
        throw Error(fmt::format("scene: channels: the scene describes {} channels but the volume has {}",
                                scene.channels.size(), channel_count));

    RenderSetup setup;
    TzRenderParams& p = setup.params;
    const auto& r = scene.render;
    const auto& sp = volume.spacing_um;
    const double min_spacing = std::min({sp[0], sp[1], sp[2]});
    for (int a = 0; a < 3; ++a) {
        p.spacing_um[a] = float(sp[a]);
        p.size[a] = volume.size[a];
        p.background[a] = r.background[a];
    }
    p.size[3] = channel_count;
    p.step_um = float(r.step_um.value_or(0.5 * min_spacing));
    // Bounded work per ray: a step far below the voxels adds samples that see nothing new.
    if (r.step_um && *r.step_um < min_spacing / kMaxSamplesPerSpacing)
        throw Error(fmt::format("render.step_um: {} µm is below the smallest voxel spacing / {} ({:g} µm)", *r.step_um,
                                kMaxSamplesPerSpacing, min_spacing / kMaxSamplesPerSpacing));
    // Bounded memory per frame: every channel's image and the combined one, RGB float.
    const double frame_bytes = double(r.width) * r.height * 3 * sizeof(float) * (channel_count + 1);
    if (frame_bytes > kMaxFrameBytes)
        throw Error(fmt::format("render.width × height: {}×{} with {} channels needs {:.1f} GiB of images; the limit "
                                "is {:.0f} GiB",
                                r.width, r.height, channel_count, frame_bytes / double(1 << 30),
                                kMaxFrameBytes / double(1 << 30)));
    p.opacity_unit_um = float(r.opacity_unit_um.value_or(min_spacing));
    p.termination_tau = float(r.termination_tau);
    p.jitter = r.jitter ? 1 : 0;
    p.lod_levels = r.lod ? lodLevelCount(volume.size) : 1;
    p.lod_scale_um = float(min_spacing * std::exp2(-r.lod_bias));
    setup.sampling = r.sampling;
    setup.adaptive_tolerance = float(r.adaptive_tolerance);
    p.classification = r.classification == Classification::Pre ? TZ_PRE_CLASSIFICATION
                                                                : TZ_POST_CLASSIFICATION;
    const auto& l = scene.lighting;
    p.shading = l.shading ? 1 : 0;
    p.ambient = float(l.ambient);
    p.diffuse = float(l.diffuse);
    p.specular = float(l.specular);
    p.shininess = l.shininess;
    p.specular_floor = tz_specular_floor(p.specular, p.shininess);

    const int entries = tableEntries(volume.sample_type);
    for (int c = 0; c < channel_count; ++c) {
        const ChannelSettings s = c < int(scene.channels.size()) ? scene.channels[c] : ChannelSettings{};
        TzChannelParams& ch = p.channels[c];
        const Rgb color = s.color.value_or(defaultChannelColor(c, volume.channels[c].name));
        for (int k = 0; k < 3; ++k) ch.color[k] = color[k];
        std::array<double, 2> window;
        const auto& [lo_p, hi_p] = s.auto_window_percentiles;
        const auto stats = histograms ? statsFromHistogram((*histograms)[std::size_t(c)], {lo_p, hi_p, 95})
                                      : channelStats(volume, c, {lo_p, hi_p, 95});
        if (s.window) {
            window = *s.window;
        } else {
            window = {stats.percentile(lo_p), stats.percentile(hi_p)};
            if (window[1] <= window[0]) window[1] = window[0] + 1;  // a flat channel
        }
        ch.window_low = float(window[0]);
        ch.window_high = float(window[1]);
        ch.lut_offset = int(setup.unit_tables.size());
        ch.lut_size = entries;
        setup.channel_names.push_back(s.name.value_or(volume.channels[c].name));
        std::vector<float> table;
        if (!s.bezier.empty()) {
            table = bezierTable(BezierCurve::make(s.bezier, window, setup.channel_names.back()), window, entries);
        } else {
            const RampTransfer& t = s.transfer;
            const double from = rampStart(t, stats.percentile(95), window);
            for (int i = 0; i < entries; ++i) {
                const double u = double(i) / (entries - 1);
                const double ramp = t.to > from ? (u - from) / (t.to - from) : (u >= from ? 1 : 0);
                table.push_back(float(t.max_opacity * std::clamp(ramp, 0.0, 1.0)));
            }
        }
        if (!s.visible) std::fill(table.begin(), table.end(), 0.0f);
        const RenderMode mode = s.mode.value_or(r.mode);
        ch.mode = int(mode);
        if (r.classification == Classification::Pre && (mode == RenderMode::Mip || mode == RenderMode::Iso))
            throw Error(fmt::format("channel {} ({}): mode {} has no meaning with pre-classification (it reads the "
                                    "interpolated value, not classified vertices): use render.classification \"post\"",
                                    c, setup.channel_names.back(), renderModeName(mode)));
        ch.iso_value = float(s.iso_value.value_or(0.5 * (window[0] + window[1])));
        // An invisible iso channel shows no surface: a value above every sample.
        if (!s.visible && mode == RenderMode::Iso) ch.iso_value = 1e30f;
        setup.unit_tables.insert(setup.unit_tables.end(), table.begin(), table.end());
        if (!s.color_ramp.empty()) {
            ch.color_ramp = 1;
            setup.color_tables.resize(3 * std::size_t(ch.lut_offset + entries), 0.0f);
            for (int i = 0; i < entries; ++i) {
                const double value = window[0] + double(i) / (entries - 1) * (window[1] - window[0]);
                const Rgb rgb = colorAt(s.color_ramp, value);
                for (int k = 0; k < 3; ++k) setup.color_tables[3 * std::size_t(ch.lut_offset + i) + k] = rgb[k];
            }
        }
    }
    resolveClipping(r, volume.extentUm(), p);

    // The casters read opacity per step: correcting each entry once here spares every
    // sample a pow(). Both casters interpolate the corrected entries alike.
    const float step_over_unit = p.step_um / p.opacity_unit_um;
    setup.tables.reserve(setup.unit_tables.size());
    for (float a : setup.unit_tables) setup.tables.push_back(tz_correct_opacity(a, step_over_unit));

    // Camera: whatever the user gave, defaults for the rest; by default the whole box is
    // framed from a slightly oblique viewpoint so that depth is visible.
    const auto& cs = scene.camera;
    const int w = r.width, h = r.height;
    double fov = cs.fov_deg.value_or(30.0);
    if (cs.eye_distance_px) fov = fovFromEyeDistance(*cs.eye_distance_px, h);
    const auto ext = volume.extentUm();
    const Vec3 extent{ext[0], ext[1], ext[2]};
    const Vec3 centre = 0.5 * extent;
    const Vec3 up = cs.up.value_or(Vec3{0, -1, 0});
    const Vec3 default_direction{0.25, 0.5, 1.0};
    if (cs.eye) {
        const Vec3 target = cs.look_at ? *cs.look_at
                          : cs.direction ? *cs.eye + *cs.direction
                                         : centre;
        setup.view = Camera::lookAt(*cs.eye, target, up, fov, "camera");
    } else {
        const Vec3 dir = cs.direction.value_or(default_direction);
        if (!(length(dir) > 0)) throw Error("camera: direction has zero length");
        setup.view = frameBox(extent, dir, up, fov, w, h);
        if (cs.look_at)  // framed distance, aimed at the requested point
            setup.view = Camera::lookAt(*cs.look_at - length(setup.view.eye - centre) * normalize(dir),
                                        *cs.look_at, up, fov, "camera");
    }
    setup.camera = viewingPyramid(setup.view, w, h);
    return setup;
}

}  // namespace tinviz
