// Scenes written back as scene files, and the PATCH merge of partial scenes.
//
// sceneToJson mirrors parseScene (host/scene/scene.cpp) field by field, so that a scene survives
// the round trip unchanged. Two settings have no spelling in the format and are lost:
//   - a ramp whose `from` is unset but whose `to` is not 1: `ramp` sets both ends, and leaving
//     `from` to its data-dependent default is only possible by leaving `ramp` out, which
//     resets `to` to 1;
//   - ramp settings of a channel with a Bezier curve: parseScene refuses ramp fields beside
//     `bezier`, and the curve replaces the ramp when rendering anyway.
#include "host/scene/scene_json.h"

#include <cstdlib>
#include <variant>

#include <fmt/format.h>

#include "host/error.h"

namespace tinviz {

using nlohmann::json;

namespace {

// A float (the colours) as the shortest decimal that reads back as the same float: 0.3f is
// written 0.3, not 0.30000001192092896. Should the double nearest that decimal round to a
// different float, the float's exact value is written instead, which always reads back.
double floatValue(float f) {
    const double shortest = std::strtod(fmt::format("{}", f).c_str(), nullptr);
    return float(shortest) == f ? shortest : double(f);
}

json rgbToJson(const Rgb& c) { return json::array({floatValue(c[0]), floatValue(c[1]), floatValue(c[2])}); }

json vec3ToJson(const Vec3& v) { return json::array({v[0], v[1], v[2]}); }

// The transfer function: a Bezier curve alone, else the ramp (see the top of the file for
// what cannot be written).
json transferToJson(const ChannelSettings& c) {
    json t = json::object();
    if (!c.bezier.empty()) {
        json points = json::array();
        for (const ControlPoint& p : c.bezier) points.push_back(json::array({p.x, p.y}));
        t["bezier"] = points;
        return t;
    }
    if (c.transfer.from) t["ramp"] = json::array({*c.transfer.from, c.transfer.to});
    t["max_opacity"] = c.transfer.max_opacity;
    return t;
}

json channelToJson(const ChannelSettings& c) {
    json j = json::object();
    if (c.name) j["name"] = *c.name;
    if (c.color) j["color"] = rgbToJson(*c.color);
    if (!c.color_ramp.empty()) {
        json stops = json::array();
        for (const auto& [value, rgb] : c.color_ramp) stops.push_back(json::array({value, rgbToJson(rgb)}));
        j["color_ramp"] = stops;
    }
    if (c.window) j["window"] = json::array({(*c.window)[0], (*c.window)[1]});
    j["auto_window"] = json::array({c.auto_window_percentiles[0], c.auto_window_percentiles[1]});
    j["transfer"] = transferToJson(c);
    if (!c.preprocess.empty()) j["preprocess"] = pipelineToJson(c.preprocess);
    j["visible"] = c.visible;
    if (c.mode) j["mode"] = renderModeName(*c.mode);
    if (c.iso_value) j["iso_value"] = *c.iso_value;
    return j;
}

// --- the PATCH merge -------------------------------------------------------------------------

[[noreturn]] void fail(const std::string& origin, const std::string& field, const std::string& problem) {
    throw Error(fmt::format("{}: {}: {}", origin, field, problem));
}

// The generic rule for one key: objects merge key by key (into an empty object where `target`
// held none), null removes the key, anything else replaces.
void mergeObject(json& target, const json& patch);

void mergeValue(json& target, const std::string& key, const json& value) {
    if (value.is_null()) {
        target.erase(key);
    } else if (value.is_object()) {
        json& t = target[key];
        if (!t.is_object()) t = json::object();
        mergeObject(t, value);
    } else {
        target[key] = value;
    }
}

void mergeObject(json& target, const json& patch) {
    for (auto it = patch.begin(); it != patch.end(); ++it) mergeValue(target, it.key(), *it);
}

// A patch value that replaces what was there as a whole, with its nulls removed like
// everywhere else (a null inside it means "not given", not a value for parseScene to refuse).
json replacement(const json& value) {
    if (!value.is_object()) return value;
    json out = json::object();
    mergeObject(out, value);
    return out;
}

void mergeChannel(json& target, const json& patch) {
    if (!target.is_object()) target = json::object();
    for (auto it = patch.begin(); it != patch.end(); ++it) {
        if (it.key() == "transfer" && !it->is_null()) {
            // A ramp and a Bezier curve exclude each other; merging one into the other would
            // leave a transfer that parseScene refuses.
            target["transfer"] = replacement(*it);
        } else {
            mergeValue(target, it.key(), *it);
        }
    }
}

void mergeChannels(json& target, const json& patch, const std::string& origin) {
    if (!patch.is_array()) fail(origin, "channels", "expected an array of channel objects");
    if (!target.is_array()) target = json::array();
    for (std::size_t i = 0; i < patch.size(); ++i) {
        if (!patch[i].is_object())
            fail(origin, fmt::format("channels[{}]", i),
                 fmt::format("expected an object ({{}} leaves the channel as it is), not {}", patch[i].type_name()));
        if (i >= target.size()) target.push_back(json::object());
        mergeChannel(target[i], patch[i]);
    }
}

// Each camera setting has an alternative that parseScene refuses beside it; the one the patch
// gives wins. Giving both in one patch keeps both, for parseScene to name.
void mergeCamera(json& target, const json& patch) {
    if (!target.is_object()) target = json::object();
    static const std::pair<const char*, const char*> alternatives[] = {{"look_at", "direction"},
                                                                       {"fov_deg", "eye_distance_px"}};
    for (const auto& [a, b] : alternatives) {
        const bool gives_a = patch.contains(a) && !patch[a].is_null();
        const bool gives_b = patch.contains(b) && !patch[b].is_null();
        if (gives_a) target.erase(b);
        if (gives_b) target.erase(a);
    }
    mergeObject(target, patch);
}

}  // namespace

json pipelineToJson(const Pipeline& pipeline) {
    json steps = json::array();
    for (const auto& step : pipeline) {
        json s = json::object();
        if (const auto* m = std::get_if<MedianStep>(&step)) {
            s[m->three_d ? "median3d" : "median"] = m->k;
        } else if (const auto* st = std::get_if<StretchStep>(&step)) {
            s["stretch"] = json::array({st->low_percent, st->high_percent});
        } else if (std::holds_alternative<EqualizeStep>(step)) {
            s["equalize"] = true;
        } else if (const auto* t = std::get_if<ThresholdStep>(&step)) {
            s["threshold"] = t->level;
        }
        steps.push_back(s);
    }
    return steps;
}

json sceneToJson(const Scene& scene) {
    json root = json::object();
    json channels = json::array();
    for (const ChannelSettings& c : scene.channels) channels.push_back(channelToJson(c));
    root["channels"] = channels;

    const CameraSettings& cs = scene.camera;
    json camera = json::object();
    if (cs.eye) camera["eye"] = vec3ToJson(*cs.eye);
    if (cs.look_at) camera["look_at"] = vec3ToJson(*cs.look_at);
    if (cs.direction) camera["direction"] = vec3ToJson(*cs.direction);
    if (cs.up) camera["up"] = vec3ToJson(*cs.up);
    if (cs.fov_deg) camera["fov_deg"] = *cs.fov_deg;
    if (cs.eye_distance_px) camera["eye_distance_px"] = *cs.eye_distance_px;
    root["camera"] = camera;

    const LightingSettings& l = scene.lighting;
    root["lighting"] = {{"shading", l.shading},
                        {"ambient", l.ambient},
                        {"diffuse", l.diffuse},
                        {"specular", l.specular},
                        {"shininess", l.shininess}};

    const RenderSettings& r = scene.render;
    json render = {{"width", r.width},
                   {"height", r.height},
                   {"classification", r.classification == Classification::Pre ? "pre" : "post"},
                   {"early_termination", r.termination_tau},
                   {"jitter", r.jitter},
                   {"sampling", r.sampling == Sampling::Adaptive ? "adaptive" : "exact"},
                   {"adaptive_tolerance", r.adaptive_tolerance},
                   {"lod", r.lod ? "on" : "off"},
                   {"lod_bias", r.lod_bias},
                   {"stored_levels", r.stored_levels ? "on" : "off"}};
    if (r.step_um) render["step_um"] = *r.step_um;
    if (r.opacity_unit_um) render["opacity_unit_um"] = *r.opacity_unit_um;
    render["mode"] = renderModeName(r.mode);
    if (r.crop) render["crop"] = *r.crop;
    if (!r.clip_planes.empty()) {
        json planes = json::array();
        for (const ClipPlane& plane : r.clip_planes)
            planes.push_back({{"point", vec3ToJson(plane.point)}, {"normal", vec3ToJson(plane.normal)}});
        render["clip_planes"] = planes;
    }
    root["render"] = render;
    root["background"] = rgbToJson(r.background);
    return root;
}

json mergeScenePatch(const json& current, const json& patch, const std::string& origin) {
    if (!patch.is_object()) throw Error(fmt::format("{}: expected a JSON object, not {}", origin, patch.type_name()));
    json merged = current.is_object() ? current : json::object();
    for (auto it = patch.begin(); it != patch.end(); ++it) {
        if (it->is_null()) {
            merged.erase(it.key());
        } else if (it.key() == "channels") {
            mergeChannels(merged["channels"], *it, origin);
        } else if (it.key() == "camera" && it->is_object()) {
            mergeCamera(merged["camera"], *it);
        } else {
            mergeValue(merged, it.key(), *it);
        }
    }
    return merged;
}

}  // namespace tinviz
