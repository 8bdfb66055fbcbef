#pragma once
// What the viewer's HTTP API does, without HTTP: the scene as JSON and its merge patches,
// frames of every view at two qualities, histograms, key frames. host/viewer/viewer_server.h
// maps requests onto these calls; tests call them directly too.
//
// Every call that touches the session runs on the render worker. Frame requests are coalesced
// per (view kind, quality): all requests waiting when the worker gets to them are answered by
// one render of the newest scene, and finished frames are cached by scene version, so the
// combined view and each channel's view of one scene cost one ray cast.
#include <array>
#include <atomic>
#include <cstdint>
#include <future>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "host/error.h"
#include "host/io/image_io.h"
#include "host/session/session.h"
#include "host/viewer/render_worker.h"

namespace tinviz {

// A request the API refuses: the HTTP status and one line for {"error": ...}.
class RequestError : public Error {
public:
    RequestError(int status, const std::string& message) : Error(message), status_(status) {}
    int status() const { return status_; }

private:
    int status_;
};

enum class FrameQuality { Preview, Full };
FrameQuality parseFrameQuality(const std::string& text);  // RequestError 400 if neither

// A view: the combined image, one channel's, the overview, or all side by side.
struct ViewName {
    enum Kind { Combined, Channel, Overview, Mosaic } kind = Combined;
    int channel = 0;
};
ViewName parseViewName(const std::string& text, int channel_count);  // RequestError 400

// The preview of a frame: 1/divisor of the width and height, twice the step (the tables
// corrected for it, so opacity per µm is unchanged), level of detail on whatever the scene says. The divisor is 2, or more when previews
// are slow: previewDivisor picks the smallest whose preview, at the measured cost of a preview
// pixel, renders within kPreviewBudgetMs, so that previews keep arriving at interactive rates
// on a slow or busy machine and on large stacks.
inline constexpr double kPreviewBudgetMs = 50;
inline constexpr int kMaxPreviewDivisor = 8;
int previewDivisor(int width, int height, double ms_per_preview_pixel);
RenderSetup previewSetup(const RenderSetup& full, int divisor = 2);

struct EncodedFrame {
    std::vector<unsigned char> bytes;
    std::string content_type;  // image/png or image/jpeg
    std::uint64_t scene_version = 0;
    FrameQuality quality = FrameQuality::Full;
    double frame_ms = 0;  // the render time of the frame the image comes from
    int width = 0, height = 0;
};

class Viewer {
public:
    // The session must outlive the viewer; from now on only the worker touches it.
    explicit Viewer(Session& session);
    ~Viewer();

    nlohmann::ordered_json info();
    // The current scene in the scene-file format, camera explicit; and its version.
    std::pair<nlohmann::json, std::uint64_t> scene();
    // Merges a partial scene (docs/viewer.md); RequestError 400 and nothing changed if it is
    // not valid JSON, not a valid scene, or does not resolve.
    std::pair<nlohmann::json, std::uint64_t> patchScene(const std::string& body);
    EncodedFrame frame(ViewName view, FrameQuality quality, std::optional<ImageEncoding> encoding = std::nullopt);
    // A channel's histogram and transfer function (docs/viewer.md), and the scene version.
    std::pair<nlohmann::json, std::uint64_t> histogram(int channel, int bins);
    nlohmann::json addKeyframe(std::optional<int> frames_after_previous);
    nlohmann::json clearKeyframes();
    nlohmann::json path();
    int channelCount() const { return channel_count_; }
    // Ray casts done so far (frames and overviews): what coalescing and the cache save.
    std::uint64_t renderCount() const { return renders_; }
    // Whether the background preview after the first full frame has been cast (not counted above).
    bool previewsPrepared() const { return previews_prepared_done_; }

    void stop();  // the worker stops; calls after this fail

private:
    struct Rendered {  // one ray cast of the scene at `version`
        std::uint64_t version = 0;
        RenderSetup setup;
        RenderResult result;
        Image overview;  // only in overview renders
        double frame_ms = 0;
    };
    using RenderedPtr = std::shared_ptr<const Rendered>;
    // Index into the coalescing slots: frame or overview, at preview or full quality.
    static int slot(bool overview, FrameQuality quality) { return (overview ? 2 : 0) + int(quality); }
    RenderedPtr rendered(bool overview, FrameQuality quality);
    RenderedPtr renderOnWorker(bool overview, FrameQuality quality);  // runs on the worker
    void preparePreviewsOnWorker();
    nlohmann::json sceneJsonOnWorker() const;
    nlohmann::json pathJsonOnWorker() const;

    Session& session_;
    int channel_count_ = 0;
    RenderWorker worker_;

    // Coalescing (guarded by mutex_): the pending render of each slot, if one is queued.
    std::mutex mutex_;
    std::array<std::optional<std::shared_future<RenderedPtr>>, 4> pending_;

    // Worker-thread state.
    std::uint64_t version_ = 1;
    double preview_ms_per_pixel_ = 0;  // measured; sizes the previews (0: nothing rendered yet)
    bool previews_prepared_ = false;   // a preview was cast in the background after the first full frame
    std::array<RenderedPtr, 4> cache_;
    std::vector<nlohmann::json> keyframes_;
    std::atomic<std::uint64_t> renders_{0};
    std::atomic<bool> previews_prepared_done_{false};
};

}  // namespace tinviz
