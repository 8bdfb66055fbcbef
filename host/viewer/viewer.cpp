#include "host/viewer/viewer.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "host/accel/pyramid.h"
#include "host/scene/camera_path.h"
#include "host/scene/json_input.h"
#include "host/scene/scene_json.h"
#include "host/session/volume_info.h"

namespace tinviz {

using nlohmann::json;

FrameQuality parseFrameQuality(const std::string& text) {
    if (text == "full") return FrameQuality::Full;
    if (text == "preview") return FrameQuality::Preview;
    throw RequestError(400, fmt::format("quality \"{}\": expected preview or full", text));
}

ViewName parseViewName(const std::string& text, int channel_count) {
    if (text == "combined") return {ViewName::Combined, 0};
    if (text == "overview") return {ViewName::Overview, 0};
    if (text == "mosaic") return {ViewName::Mosaic, 0};
    if (text.rfind("channel-", 0) == 0) {
        const std::string digits = text.substr(8);
        const bool number = !digits.empty() && digits.size() <= 3 &&
                            std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; });
        if (number && std::stoi(digits) < channel_count) return {ViewName::Channel, std::stoi(digits)};
        throw RequestError(400, fmt::format("view \"{}\": the volume has channels 0 to {}", text, channel_count - 1));
    }
    throw RequestError(400, fmt::format("view \"{}\": expected combined, channel-<i>, overview or mosaic", text));
}

int previewDivisor(int width, int height, double ms_per_preview_pixel) {
    int d = 2;
    const auto cost = [&](int divisor) {
        return ms_per_preview_pixel * double((width + divisor - 1) / divisor) * double((height + divisor - 1) / divisor);
    };
    while (d < kMaxPreviewDivisor && cost(d) > kPreviewBudgetMs) ++d;
    return d;
}

RenderSetup previewSetup(const RenderSetup& full, int divisor) {
    RenderSetup preview = full;
    const int w = std::max(16, (full.camera.width + divisor - 1) / divisor);
    const int h = std::max(16, (full.camera.height + divisor - 1) / divisor);
    preview.camera = viewingPyramid(full.view, w, h);
    preview.params.step_um = 2 * full.params.step_um;
    const float step_over_unit = preview.params.step_um / preview.params.opacity_unit_um;
    for (std::size_t i = 0; i < preview.tables.size(); ++i)
        preview.tables[i] = tz_correct_opacity(preview.unit_tables[i], step_over_unit);
    // Level of detail always: the preview's larger pixels reach the coarser levels nearer the
    // eye, so a preview of a large stack costs what its image needs (docs/level-of-detail.md).
    preview.params.lod_levels = lodLevelCount({full.params.size[0], full.params.size[1], full.params.size[2]});
    // While a transfer function changes, previews come without empty-space skipping rather than
    // after a classification of every level (docs/viewer.md); the full frame classifies.
    preview.defer_classification = true;
    return preview;
}

namespace {

// The scene with the camera the renderer uses written out (eye, look_at, up, fov_deg), so that
// the page can navigate from it and a saved scene renders the same view whatever its size.
Scene withExplicitCamera(Scene scene, const RenderSetup& setup, const Volume& volume) {
    const Camera& view = setup.view;
    CameraSettings camera;
    camera.eye = view.eye;
    camera.up = view.up;
    camera.fov_deg = view.fov_deg;
    if (scene.camera.look_at) {
        camera.look_at = scene.camera.look_at;
    } else {
        // Look at the point straight ahead as far away as the box's centre, or a fifth of the
        // diagonal when the eye sits at the centre: orbiting then turns about the specimen.
        const auto e = volume.extentUm();
        const Vec3 extent{e[0], e[1], e[2]};
        double distance = length(0.5 * extent - view.eye);
        if (!(distance > 1e-6 * length(extent))) distance = 0.2 * std::max(length(extent), 1e-3);
        camera.look_at = view.eye + distance * view.forward;
    }
    scene.camera = camera;
    return scene;
}

bool cameraIsExplicit(const CameraSettings& c) {
    return c.eye && c.look_at && c.up && c.fov_deg && !c.direction && !c.eye_distance_px;
}

}  // namespace

Viewer::Viewer(Session& session) : session_(session), channel_count_(int(session.volume().channels.size())) {
    worker_.call([this] {
        if (!cameraIsExplicit(session_.scene().camera))
            session_.setScene(withExplicitCamera(session_.scene(), session_.setup(), session_.volume()));
    });
}

Viewer::~Viewer() { stop(); }

void Viewer::stop() { worker_.stop(); }

nlohmann::ordered_json Viewer::info() {
    return worker_.call([this] {
        nlohmann::ordered_json j = volumeInfoJson(session_.volume(), session_.inputs(), &session_.histograms());
        const auto e = session_.volume().extentUm();
        j["extent_um"] = {e[0], e[1], e[2]};
        j["backend"] = session_.backend().describe();
        return j;
    });
}

json Viewer::sceneJsonOnWorker() const { return sceneToJson(session_.scene()); }

std::pair<json, std::uint64_t> Viewer::scene() {
    return worker_.call([this] { return std::make_pair(sceneJsonOnWorker(), version_); });
}

std::pair<json, std::uint64_t> Viewer::patchScene(const std::string& body) {
    return worker_.call([this, &body] {
        try {
            const json patch = parseJson(body, "request body");
            const json merged = mergeScenePatch(sceneToJson(session_.scene()), patch, "scene");
            Scene next = parseScene(merged.dump(), "scene");
            // setScene is all-or-nothing, so a refused patch leaves the session as it was.
            session_.setScene(next);
            if (!cameraIsExplicit(session_.scene().camera))
                session_.setScene(withExplicitCamera(session_.scene(), session_.setup(), session_.volume()));
        } catch (const RequestError&) {
            throw;
        } catch (const Error& e) {
            throw RequestError(400, e.what());
        }
        ++version_;
        return std::make_pair(sceneJsonOnWorker(), version_);
    });
}

Viewer::RenderedPtr Viewer::renderOnWorker(bool overview, FrameQuality quality) {
    RenderedPtr& cached = cache_[std::size_t(slot(overview, quality))];
    if (cached && cached->version == version_) return cached;
    auto r = std::make_shared<Rendered>();
    r->version = version_;
    const RenderSetup& full = session_.setup();
    r->setup = quality == FrameQuality::Preview
                   ? previewSetup(full, previewDivisor(full.camera.width, full.camera.height, preview_ms_per_pixel_))
                   : full;
    if (overview)
        r->overview = session_.overview(r->setup);
    else
        r->result = session_.render(r->setup);
    r->frame_ms = session_.backend().lastFrameMs();
    // What a preview pixel costs, measured: from previews (smoothed, since frames vary with the
    // camera), or before the first one from a full frame, whose pixels take twice the samples.
    // The cast alone: a frame that first built the pyramid or classified (seconds on a large
    // stack) says nothing about the next preview, and counting it shrank previews to an eighth.
    const double pixels = double(r->setup.camera.width) * double(r->setup.camera.height);
    const double cast_ms = session_.backend().lastCastMs();
    if (!overview && quality == FrameQuality::Preview)
        preview_ms_per_pixel_ = preview_ms_per_pixel_ > 0 ? 0.5 * (preview_ms_per_pixel_ + cast_ms / pixels)
                                                          : cast_ms / pixels;
    if (!overview && quality == FrameQuality::Full && preview_ms_per_pixel_ == 0)
        preview_ms_per_pixel_ = cast_ms / (2 * pixels);
    spdlog::debug("rendered the {} {} of scene {} at {}x{} in {:.1f} ms", quality == FrameQuality::Full ? "full" : "preview",
                  overview ? "overview" : "frame", r->version, r->setup.camera.width, r->setup.camera.height,
                  r->frame_ms);
    ++renders_;
    cached = r;
    // After the first full frame, while the user looks at it, a preview is cast in the
    // background (when no request waits): it builds what previews read, the level-of-detail
    // pyramid and its encodings, which the first move would otherwise wait for (big1024:
    // 1.4 s; the 4 GiB stack: seconds more).
    if (!overview && quality == FrameQuality::Full && !previews_prepared_) {
        previews_prepared_ = true;
        worker_.post([this] { preparePreviewsOnWorker(); }, TaskPriority::Background);
    }
    return r;
}

void Viewer::preparePreviewsOnWorker() {
    // Not a render that serves a request: neither counted nor cached, and its time says
    // nothing of a preview's (it includes the set-up). It classifies the levels it reads
    // (previews defer that), so that the previews after it skip empty space.
    const RenderSetup& full = session_.setup();
    RenderSetup preview = previewSetup(full, previewDivisor(full.camera.width, full.camera.height, preview_ms_per_pixel_));
    preview.defer_classification = false;
    session_.render(preview);
    previews_prepared_done_ = true;
    spdlog::debug("prepared the previews' levels in the background");
}

Viewer::RenderedPtr Viewer::rendered(bool overview, FrameQuality quality) {
    const std::size_t s = std::size_t(slot(overview, quality));
    std::shared_future<RenderedPtr> answer;
    {
        std::lock_guard lock(mutex_);
        if (!pending_[s]) {
            pending_[s] = worker_
                              .post(
                                  [this, s, overview, quality] {
                                      // From now on new requests queue a new render: they may
                                      // want a newer scene.
                                      {
                                          std::lock_guard inner(mutex_);
                                          pending_[s].reset();
                                      }
                                      return renderOnWorker(overview, quality);
                                  },
                                  overview ? TaskPriority::Background : TaskPriority::Interactive)
                              .share();
        }
        answer = *pending_[s];
    }
    return answer.get();
}

EncodedFrame Viewer::frame(ViewName view, FrameQuality quality, std::optional<ImageEncoding> encoding) {
    const ImageEncoding format =
        encoding.value_or(quality == FrameQuality::Preview ? ImageEncoding::Jpeg : ImageEncoding::Png);
    EncodedFrame out;
    Image composed;
    const Image* image = nullptr;
    RenderedPtr main, seen;
    if (view.kind == ViewName::Overview) {
        main = rendered(true, quality);
        image = &main->overview;
    } else if (view.kind == ViewName::Mosaic) {
        // The frame and the overview must show one scene: ask again if it changed in between.
        for (int attempt = 0; attempt < 3; ++attempt) {
            main = rendered(false, quality);
            seen = rendered(true, quality);
            if (seen->version == main->version) break;
        }
        composed = mosaicOf(main->result, main->setup, &seen->overview);
        image = &composed;
    } else {
        main = rendered(false, quality);
        image = view.kind == ViewName::Combined ? &main->result.combined
                                                : &main->result.channels[std::size_t(view.channel)];
    }
    // Encoding runs on the HTTP thread: the rendered images are immutable once made.
    out.bytes = encodeImage(*image, format, 85);
    out.content_type = format == ImageEncoding::Png ? "image/png" : "image/jpeg";
    out.scene_version = main->version;
    out.quality = quality;
    out.frame_ms = main->frame_ms;
    out.width = image->width;
    out.height = image->height;
    return out;
}

std::pair<json, std::uint64_t> Viewer::histogram(int channel, int bins) {
    if (channel < 0 || channel >= channel_count_)
        throw RequestError(400, fmt::format("channel {}: the volume has channels 0 to {}", channel, channel_count_ - 1));
    if (bins < 2 || bins > 4096) throw RequestError(400, fmt::format("bins {}: expected 2 to 4096", bins));
    return worker_.call([this, channel, bins] {
        const RenderSetup& setup = session_.setup();
        const auto& hist = session_.histograms()[std::size_t(channel)];
        const TzChannelParams& ch = setup.params.channels[channel];
        std::size_t first = 0, last = 0;
        bool any = false;
        for (std::size_t v = 0; v < hist.size(); ++v)
            if (hist[v]) last = v, first = any ? first : v, any = true;
        const double lo = std::min(double(first), double(ch.window_low));
        const double hi = std::max(double(last) + 1, double(ch.window_high));  // range [lo, hi)
        std::vector<std::uint64_t> counts(std::size_t(bins), 0);
        for (std::size_t v = first; any && v <= last; ++v) {
            const auto k = std::size_t(std::clamp((double(v) - lo) / (hi - lo) * bins, 0.0, double(bins - 1)));
            counts[k] += hist[v];
        }
        json curve = json::array();
        const int stride = std::max(1, ch.lut_size / 256);
        for (int i = 0; i < ch.lut_size; i += stride) {
            const double u = double(i) / (ch.lut_size - 1);
            curve.push_back({ch.window_low + u * (ch.window_high - ch.window_low),
                             setup.unit_tables[std::size_t(ch.lut_offset + i)]});
        }
        if ((ch.lut_size - 1) % stride != 0)
            curve.push_back({ch.window_high, setup.unit_tables[std::size_t(ch.lut_offset + ch.lut_size - 1)]});
        const Scene& scene = session_.scene();
        const bool has_settings = channel < int(scene.channels.size());
        json points = json::array();
        for (const ControlPoint& p : transferAsBezier(scene, channel, setup, session_.histograms()))
            points.push_back({p.x, p.y});
        return std::make_pair(json{{"channel", channel},
                    {"name", setup.channel_names[std::size_t(channel)]},
                    {"color", {ch.color[0], ch.color[1], ch.color[2]}},
                    {"visible", !has_settings || scene.channels[std::size_t(channel)].visible},
                    {"range", {lo, hi}},
                    {"bins", counts},
                    {"window", {ch.window_low, ch.window_high}},
                    {"transfer", has_settings && !scene.channels[std::size_t(channel)].bezier.empty() ? "bezier" : "ramp"},
                    {"control_points", points},
                    {"curve", curve}}, version_);
    });
}

json Viewer::pathJsonOnWorker() const { return json{{"constant_speed", false}, {"keyframes", keyframes_}}; }

json Viewer::addKeyframe(std::optional<int> frames_after_previous) {
    const int step = frames_after_previous.value_or(24);
    if (step < 1 || step > 10000)
        throw RequestError(400, fmt::format("frames_after_previous {}: expected 1 to 10000", step));
    return worker_.call([this, step] {
        const Scene& scene = session_.scene();
        const CameraSettings& c = scene.camera;
        json settings = json::object();
        for (int i = 0; i < channel_count_; ++i) {
            const bool visible = i >= int(scene.channels.size()) || scene.channels[std::size_t(i)].visible;
            settings[fmt::format("opacity.{}", i)] = visible ? 1.0 : 0.0;
        }
        const double frame = keyframes_.empty() ? 0.0 : keyframes_.back()["frame"].get<double>() + step;
        if (frame > kMaxPathFrames - 1)
            throw RequestError(400, fmt::format("frames_after_previous {}: the key frame would be frame {:g}, beyond the "
                                                "last frame a path may have, {}",
                                                step, frame, kMaxPathFrames - 1));
        keyframes_.push_back(json{{"frame", frame},
                                  {"eye", *c.eye},
                                  {"look_at", *c.look_at},
                                  {"up", *c.up},
                                  {"fov_deg", *c.fov_deg},
                                  {"settings", settings}});
        return pathJsonOnWorker();
    });
}

json Viewer::clearKeyframes() {
    return worker_.call([this] {
        keyframes_.clear();
        return pathJsonOnWorker();
    });
}

json Viewer::path() {
    return worker_.call([this] { return pathJsonOnWorker(); });
}

}  // namespace tinviz
