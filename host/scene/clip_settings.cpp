#include "host/scene/clip_settings.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <optional>
#include <set>
#include <string_view>

#include <fmt/format.h>

#include "host/error.h"
#include "tinviz_shared.h"

namespace tinviz {

namespace {

constexpr std::array<const char*, 6> kCropFields{"x0", "y0", "z0", "x1", "y1", "z1"};
constexpr std::array<const char*, 6> kPlaneFields{"px", "py", "pz", "nx", "ny", "nz"};

// One clipping setting: crop component `index` (x0 y0 z0 x1 y1 z1), or plane `plane`'s
// component `index` (px py pz nx ny nz).
struct ClipField {
    bool crop = false;
    int plane = -1;
    int index = -1;
};

std::optional<int> fieldIndex(std::string_view name, const std::array<const char*, 6>& fields) {
    for (std::size_t i = 0; i < fields.size(); ++i)
        if (name == fields[i]) return int(i);
    return std::nullopt;
}

// Parses a "crop." or "clip." name; nullopt where it is neither of the spellings.
std::optional<ClipField> parseClipField(const std::string& name) {
    const std::string_view s(name);
    if (s.starts_with("crop.")) {
        const auto index = fieldIndex(s.substr(5), kCropFields);
        if (!index) return std::nullopt;
        return ClipField{true, -1, *index};
    }
    if (!s.starts_with("clip.")) return std::nullopt;
    const std::string_view rest = s.substr(5);
    const auto dot = rest.find('.');
    if (dot == std::string_view::npos || dot == 0) return std::nullopt;
    int plane = -1;
    const auto [end, error] = std::from_chars(rest.data(), rest.data() + dot, plane);
    if (error != std::errc() || end != rest.data() + dot || plane < 0 || plane >= TZ_MAX_CLIP_PLANES)
        return std::nullopt;
    const auto index = fieldIndex(rest.substr(dot + 1), kPlaneFields);
    if (!index) return std::nullopt;
    return ClipField{false, plane, *index};
}

ClipField checkedField(const std::string& name, const std::string& source) {
    if (const auto field = parseClipField(name)) return *field;
    if (name.starts_with("crop."))
        throw Error(fmt::format("{}: setting \"{}\": expected crop.x0, crop.y0, crop.z0, crop.x1, crop.y1 or crop.z1 "
                                "(the crop box's corners, µm)",
                                source, name));
    throw Error(fmt::format("{}: setting \"{}\": expected clip.<plane>.px, .py, .pz (a point, µm) or .nx, .ny, .nz "
                            "(the normal), the plane a number from 0 to {}",
                            source, name, TZ_MAX_CLIP_PLANES - 1));
}

Vec3 normalOf(const ClipPlane& plane) { return plane.normal; }

// The shortest distance from the origin to the segment a → b: where the linearly
// interpolated normal comes nearest to zero length.
double nearestToZero(const Vec3& a, const Vec3& b) {
    const Vec3 d = b - a;
    const double dd = dot(d, d);
    const double u = dd > 0 ? std::clamp(-dot(a, d) / dd, 0.0, 1.0) : 0.0;
    return length(a + u * d);
}

// resolveClipping refuses normals this short; the checks here use the same bound, so a path
// that passes them never fails halfway through rendering.
constexpr double kShortestNormal = 1e-12;

}  // namespace

bool isClippingSetting(const std::string& name) { return name.starts_with("crop.") || name.starts_with("clip."); }

bool pathMovesClipping(const CameraPath& path) {
    for (const KeyFrame& key : path.keys())
        for (const auto& entry : key.settings)
            if (isClippingSetting(entry.first)) return true;
    return false;
}

RenderSettings withClippingSettings(const RenderSettings& scene_render, const std::map<std::string, double>& settings,
                                    const std::array<double, 3>& extent_um) {
    RenderSettings r = scene_render;
    std::array<double, 6> crop =
        r.crop.value_or(std::array<double, 6>{0, 0, 0, extent_um[0], extent_um[1], extent_um[2]});
    bool moves_crop = false;
    for (const auto& [name, value] : settings) {
        const auto field = parseClipField(name);
        if (!field) continue;  // another kind of setting (opacity.<l>), or refused by the check
        if (field->crop) {
            crop[std::size_t(field->index)] = value;
            moves_crop = true;
            continue;
        }
        if (r.clip_planes.size() <= std::size_t(field->plane)) r.clip_planes.resize(std::size_t(field->plane) + 1);
        ClipPlane& plane = r.clip_planes[std::size_t(field->plane)];
        (field->index < 3 ? plane.point : plane.normal)[std::size_t(field->index % 3)] = value;
    }
    if (moves_crop) r.crop = crop;
    return r;
}

void checkClippingSettings(const CameraPath& path, const RenderSettings& scene_render,
                           const std::array<double, 3>& extent_um, const std::string& source) {
    // CameraPath gives every key frame every setting name, so the first key's names are all.
    bool moves_crop = false;
    std::map<int, std::set<int>> plane_fields;  // plane -> the components the path names
    for (const auto& entry : path.keys().front().settings) {
        if (!isClippingSetting(entry.first)) continue;
        const ClipField field = checkedField(entry.first, source);
        if (field.crop)
            moves_crop = true;
        else
            plane_fields[field.plane].insert(field.index);
    }
    const int scene_planes = int(scene_render.clip_planes.size());
    for (const auto& [plane, fields] : plane_fields) {
        if (plane < scene_planes) continue;  // the scene gives what the path leaves out
        for (int index = 0; index < 6; ++index)
            if (!fields.count(index))
                throw Error(fmt::format("{}: setting \"clip.{}.{}\" is missing: the scene has {} clipping plane{} "
                                        "(render.clip_planes), so the path must give all six components of plane {} "
                                        "(clip.{}.px ... clip.{}.nz)",
                                        source, plane, kPlaneFields[std::size_t(index)], scene_planes,
                                        scene_planes == 1 ? "" : "s", plane, plane, plane));
    }

    const auto& keys = path.keys();
    std::vector<RenderSettings> at_key;
    for (std::size_t k = 0; k < keys.size(); ++k) {
        at_key.push_back(withClippingSettings(scene_render, keys[k].settings, extent_um));
        const RenderSettings& r = at_key.back();
        if (moves_crop)
            for (int a = 0; a < 3; ++a) {
                const double lo = (*r.crop)[std::size_t(a)], hi = (*r.crop)[std::size_t(a + 3)];
                if (!(lo < hi))
                    throw Error(fmt::format("{}: key frame {}: crop.{} = {} must be below crop.{} = {}", source, k,
                                            kCropFields[std::size_t(a)], lo, kCropFields[std::size_t(a + 3)], hi));
            }
        for (const auto& entry : plane_fields) {
            const Vec3 n = normalOf(r.clip_planes[std::size_t(entry.first)]);
            if (!(length(n) > kShortestNormal))
                throw Error(fmt::format("{}: key frame {}: clip.{}: the normal (clip.{}.nx, .ny, .nz) = ({}, {}, {}) "
                                        "has zero length",
                                        source, k, entry.first, entry.first, n[0], n[1], n[2]));
        }
    }
    // Between two keys each component moves linearly, so a crop box that is proper at both
    // ends is proper throughout; a normal, though, can pass through zero length on the way
    // (from n to −n), and that frame would have no plane.
    for (std::size_t k = 0; k + 1 < keys.size(); ++k)
        for (const auto& entry : plane_fields) {
            const Vec3 a = normalOf(at_key[k].clip_planes[std::size_t(entry.first)]);
            const Vec3 b = normalOf(at_key[k + 1].clip_planes[std::size_t(entry.first)]);
            if (!(nearestToZero(a, b) > kShortestNormal))
                throw Error(fmt::format("{}: key frames {} and {}: clip.{}: the normal turns from ({}, {}, {}) to the "
                                        "opposite direction ({}, {}, {}) and passes through zero length between them; "
                                        "add a key frame in between where it points sideways",
                                        source, k, k + 1, entry.first, a[0], a[1], a[2], b[0], b[1], b[2]));
        }
}

}  // namespace tinviz
