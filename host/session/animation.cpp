#include "host/session/animation.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <stdexcept>
#include <string_view>

#include <fmt/format.h>

#include "host/error.h"
#include "host/scene/clip_settings.h"

namespace tinviz {

namespace {

namespace fs = std::filesystem;

// The channel a key-frame setting "opacity.<l>" names: l all digits, 0 <= l < channels.
// `source` (the path file) starts the error.
int settingChannel(const std::string& key, int channels, const std::string& source) {
    const std::string_view digits = std::string_view(key).substr(std::min<std::size_t>(key.size(), 8));
    int l = -1;
    const auto [end, error] = std::from_chars(digits.data(), digits.data() + digits.size(), l);
    if (key.rfind("opacity.", 0) != 0 || digits.empty() || error != std::errc() || end != digits.data() + digits.size() ||
        l < 0 || l >= channels)
        throw Error(fmt::format("{}: setting \"{}\": expected opacity.<channel>, the channel a number from 0 to {}",
                                source, key, channels - 1));
    return l;
}

// Key-frame settings "opacity.<l>" scale channel l's opacities for that frame (names checked
// by settingChannel before anything is written); the clipping settings ("crop.*", "clip.*",
// host/scene/clip_settings.h) replace the scene's crop box and planes for that frame.
RenderSetup applySettings(RenderSetup setup, const std::map<std::string, double>& settings,
                          const RenderSettings& scene_render, const std::array<double, 3>& extent_um,
                          bool moves_clipping) {
    if (moves_clipping) resolveClipping(withClippingSettings(scene_render, settings, extent_um), extent_um, setup.params);
    for (const auto& [key, value] : settings) {
        if (isClippingSetting(key)) continue;
        const int l = settingChannel(key, setup.channel_count(), "path");
        const TzChannelParams& ch = setup.params.channels[l];
        const float scale = float(std::clamp(value, 0.0, 1.0));
        const float step_over_unit = setup.params.step_um / setup.params.opacity_unit_um;
        for (int i = ch.lut_offset; i < ch.lut_offset + ch.lut_size; ++i) {
            setup.unit_tables[std::size_t(i)] *= scale;
            setup.tables[std::size_t(i)] = tz_correct_opacity(setup.unit_tables[std::size_t(i)], step_over_unit);
        }
    }
    return setup;
}

void flipLeftToRight(Image& image) {
    for (int y = 0; y < image.height; ++y)
        for (int x = 0, mirror = image.width - 1; x < mirror; ++x, --mirror)
            std::swap_ranges(image.pixel(x, y), image.pixel(x, y) + 3, image.pixel(mirror, y));
}

}  // namespace

FrameRange parseFrameRange(const std::string& text, int count, const std::string& field) {
    FrameRange r{0, count};
    if (text.empty()) return r;
    const auto colon = text.find(':');
    try {
        if (colon == std::string::npos) throw std::invalid_argument("no colon");
        const std::string a = text.substr(0, colon), b = text.substr(colon + 1);
        if (!a.empty()) r.first = std::stoi(a);
        if (!b.empty()) r.end = std::stoi(b);
    } catch (const std::exception&) {
        throw Error(fmt::format("{} {}: expected A:B (frames A to B−1; either may be left out)", field, text));
    }
    if (r.first < 0 || r.end > count || r.first >= r.end)
        throw Error(fmt::format("{} {}: the path has frames 0:{}", field, text, count));
    return r;
}

std::vector<std::pair<std::string, std::string>> animationFrameFiles(const AnimationOutput& output, int channels,
                                                                     int n) {
    const std::string name = fmt::format("frame-{:05d}.png", n);
    const fs::path dir(output.out_dir);
    if (output.views != "all") return {{output.views, (dir / name).string()}};
    std::vector<std::pair<std::string, std::string>> files{{"combined", (dir / "combined" / name).string()},
                                                           {"mosaic", (dir / "mosaic" / name).string()}};
    for (int c = 0; c < channels; ++c)
        files.emplace_back(fmt::format("channel-{}", c), (dir / fmt::format("channel-{}", c) / name).string());
    return files;
}

CameraPath turntablePath(const Volume& volume, int frames, double elevation_degrees, const Vec3& axis) {
    const auto e = volume.extentUm();
    const Vec3 extent{e[0], e[1], e[2]};
    // The turntable keeps the whole box in view: its bounding sphere fits the 30° field of view.
    constexpr double kTurntableFov = 30;
    const double radius = 0.5 * length(extent) / std::sin(kTurntableFov * std::numbers::pi / 360) * 1.05;
    return CameraPath::turntable(0.5 * extent, radius, elevation_degrees, axis, frames, kTurntableFov);
}

Animation::Animation(Session& session, CameraPath path, AnimationOutput output, FrameRange range,
                     const std::string& path_source)
    : session_(session), path_(std::move(path)), output_(std::move(output)) {
    if (output_.views != "combined" && output_.views != "mosaic" && output_.views != "all")
        throw Error(fmt::format("views {}: expected combined, mosaic or all", output_.views));
    if (range.first < 0 || range.end > path_.frameCount() || range.first >= range.end)
        throw Error(fmt::format("frames {}:{}: the path has frames 0:{}", range.first, range.end, path_.frameCount()));
    const int channels = session_.setup().channel_count();
    for (int n = range.first; n < range.end; ++n) {
        bool done = true;
        for (const auto& entry : animationFrameFiles(output_, channels, n)) done = done && fs::exists(entry.second);
        if (!done) todo_.push_back(n);
    }
    skipped_ = (range.end - range.first) - int(todo_.size());
    // Every key frame carries every setting name (camera_path.cpp fills them in), so checking
    // one frame's names checks the path's. The clipping settings are checked at every key
    // frame (and between them), all before the first folder is created.
    for (const auto& entry : path_.settingsAt(range.first))
        if (!isClippingSetting(entry.first)) settingChannel(entry.first, channels, path_source);
    checkClippingSettings(path_, session_.scene().render, session_.volume().extentUm(), path_source);
    moves_clipping_ = pathMovesClipping(path_);
}

void Animation::renderFrame(int n) {
    const int channels = session_.setup().channel_count();
    if (!folders_made_) {
        for (const auto& entry : animationFrameFiles(output_, channels, 0))
            fs::create_directories(fs::path(entry.second).parent_path());
        folders_made_ = true;
    }
    RenderSetup setup = applySettings(session_.setup(), path_.settingsAt(n), session_.scene().render,
                                      session_.volume().extentUm(), moves_clipping_);
    setup.view = path_.cameraAt(n);
    setup.camera = viewingPyramid(setup.view, setup.camera.width, setup.camera.height);
    // A frame is the same whichever frames were rendered before it, so that a resumed run
    // matches an uninterrupted one (the brick cache of a stack too large for the device).
    session_.backend().forgetHistory();
    RenderResult result = session_.render(setup);
    if (output_.mirrored) {
        flipLeftToRight(result.combined);
        for (Image& channel : result.channels) flipLeftToRight(channel);
    }
    const bool mosaics = output_.views != "combined";
    const Image overview = output_.overview && mosaics ? session_.overview(setup) : Image();
    const Image tiles = mosaics ? mosaicOf(result, setup, output_.overview ? &overview : nullptr) : Image();
    std::vector<std::pair<std::string, const Image*>> files;
    for (const auto& [view, file] : animationFrameFiles(output_, channels, n)) {
        const Image* image = view == "combined" ? &result.combined
                           : view == "mosaic"   ? &tiles
                                                : &result.channels[std::size_t(std::stoi(view.substr(8)))];
        files.emplace_back(file, image);
    }
    writeImagesAtomically(files);
}

}  // namespace tinviz
