#include "host/session/session.h"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <spdlog/spdlog.h>

#include "host/error.h"
#include "host/phase_timer.h"
#include "host/scene/phantom.h"
#include "host/views/histogram_plot.h"
#include "host/views/overview.h"

namespace tinviz {

LoadedStacks loadInput(const InputSpec& input) {
    if (input.demo == !input.paths.empty())
        throw Error(input.demo ? "give either input files or --demo, not both"
                               : "no input: give one or more stacks, or --demo");
    if (input.spacing_um)
        for (std::size_t axis = 0; axis < 3; ++axis)
            if (const double s = (*input.spacing_um)[axis]; !(s >= kMinSpacingUm && s <= kMaxSpacingUm))
                throw Error(fmt::format("--spacing: voxel spacing {:g} µm along {} is outside [{:g}, {:g}] µm", s,
                                        "xyz"[axis], kMinSpacingUm, kMaxSpacingUm));
    if (input.demo) {
        LoadedStacks loaded;
        PhantomOptions phantom;
        if (input.spacing_um) phantom.spacing_um = *input.spacing_um;
        if (input.demo_size) phantom.size = *input.demo_size;
        loaded.volume = makePhantom(phantom);
        loaded.inputs.push_back({"demo", "phantom", 3, true, {}, nullptr});
        return loaded;
    }
    LoadOptions load;
    load.spacing_um = input.spacing_um;
    load.progress = input.progress;
    const PhaseTimer timer;
    LoadedStacks loaded = loadStacks(input.paths, load);
    spdlog::debug("set-up: {} input(s) loaded (decoded) in {:.0f} ms (cpu {:.0f} ms)", input.paths.size(), timer.wallMs(),
                  timer.cpuMs());
    return loaded;
}

Scene startingScene(const InputSpec& input) { return input.demo ? phantomScene() : Scene{}; }

Session::Session(LoadedStacks loaded, Scene scene, const SessionOptions& options)
    : loaded_(std::move(loaded)), options_(options) {
    Volume& volume = loaded_.volume;
    if (volume.channels.size() > std::size_t(TZ_MAX_CHANNELS)) {
        std::vector<std::string> sources;
        for (const InputDescription& input : loaded_.inputs)
            sources.push_back(fmt::format("{} ({} channel{})", input.path, input.channel_count,
                                          input.channel_count == 1 ? "" : "s"));
        throw Error(fmt::format("{}: {} channels in all; at most {} can be rendered together (give fewer inputs)",
                                fmt::join(sources, ", "), volume.channels.size(), TZ_MAX_CHANNELS));
    }
    if (int(scene.channels.size()) > int(volume.channels.size()))
        throw Error(fmt::format("scene: channels: the scene describes {} channels but the volume has {}",
                                scene.channels.size(), volume.channels.size()));
    raw_.resize(volume.channels.size());
    // The backend comes first: the pre-processing runs on its device.
    backend_ = makeBackend(volume, options_.backend);
    if (options_.release_voxels) backend_->allowReleasingVoxels(volume);
    for (int c = 0; c < int(scene.channels.size()); ++c) {
        const Pipeline& pipeline = scene.channels[std::size_t(c)].preprocess;
        if (pipeline.empty()) continue;
        if (options_.keep_raw) raw_[std::size_t(c)] = volume.channels[std::size_t(c)].voxels;
        backend_->preprocess(volume, c, pipeline);
    }
    if (!scene.channels.empty()) backend_->volumeChanged();
    backend_->useStoredLevels(storedLevels(scene));
    const PhaseTimer statistics_timer;
    histograms_ = channelHistograms(volume);
    spdlog::debug("set-up: histograms of {} channel(s) in {:.0f} ms (cpu {:.0f} ms)", volume.channels.size(),
                  statistics_timer.wallMs(), statistics_timer.cpuMs());
    setup_ = resolveScene(scene, volume, &histograms_);
    scene_ = std::move(scene);
}

Session::~Session() = default;

void Session::preprocessChannel(int channel, const Pipeline& pipeline, std::vector<std::uint16_t>& voxels) const {
    // A one-channel volume around the copy: the backend's steps take a volume and a channel.
    const Volume& volume = loaded_.volume;
    Volume one;
    one.size = volume.size;
    one.spacing_um = volume.spacing_um;
    one.sample_type = volume.sample_type;
    one.channels.push_back(
        {volume.channels[std::size_t(channel)].name, std::move(voxels), volume.channels[std::size_t(channel)].source});
    try {
        backend_->preprocess(one, 0, pipeline);
    } catch (...) {
        voxels = std::move(one.channels[0].voxels);
        throw;
    }
    voxels = std::move(one.channels[0].voxels);
}

void Session::setScene(Scene scene) {
    Volume& volume = loaded_.volume;
    const int channel_count = int(volume.channels.size());
    if (int(scene.channels.size()) > channel_count)
        throw Error(fmt::format("scene: channels: the scene describes {} channels but the volume has {}",
                                scene.channels.size(), channel_count));
    auto pipelineOf = [](const Scene& s, int c) {
        return c < int(s.channels.size()) ? s.channels[std::size_t(c)].preprocess : Pipeline{};
    };
    // New voxels for every channel whose pipeline changed, computed aside from the volume.
    std::vector<std::pair<int, std::vector<std::uint16_t>>> changed;
    for (int c = 0; c < channel_count; ++c) {
        const Pipeline before = pipelineOf(scene_, c), after = pipelineOf(scene, c);
        if (before == after) continue;
        if (!before.empty() && !raw_[std::size_t(c)])
            throw Error(fmt::format("channels[{}].preprocess: this session did not keep the raw channel, so its "
                                    "pipeline cannot change",
                                    c));
        if (changed.empty()) {
            // The first channel to change. Its voxels are read below: filled again where the
            // backend released them. What the backend derived from them (bricks, encodings), which
            // the new voxels replace, goes now rather than after, so that it is never held beside
            // them (a refused change costs the next frame a rebuild, nothing else).
            backend_->restoreVoxels();
            backend_->volumeChanged();
        }
        std::vector<std::uint16_t> voxels =
            raw_[std::size_t(c)] ? *raw_[std::size_t(c)] : volume.channels[std::size_t(c)].voxels;
        if (!after.empty()) preprocessChannel(c, after, voxels);
        changed.emplace_back(c, std::move(voxels));
    }
    ChannelHistograms histograms = histograms_;
    for (const auto& [c, voxels] : changed) histograms[std::size_t(c)] = histogram(voxels, volume.sample_type);
    // resolveScene reads the volume's shape and names only when the histograms are given, so
    // the candidate resolves before any voxel is replaced.
    RenderSetup setup = resolveScene(scene, volume, &histograms);

    for (auto& [c, voxels] : changed) {
        auto& raw = raw_[std::size_t(c)];
        auto& current = volume.channels[std::size_t(c)].voxels;
        if (pipelineOf(scene, c).empty()) {
            current = std::move(voxels);  // back to raw
            raw.reset();
        } else {
            if (!raw && options_.keep_raw) raw = std::move(current);
            current = std::move(voxels);
        }
    }
    // (The backend was told of the change before the first changed channel was computed.)
    if (!changed.empty() || scene.render.stored_levels != scene_.render.stored_levels)
        backend_->useStoredLevels(storedLevels(scene));
    histograms_ = std::move(histograms);
    setup_ = std::move(setup);
    scene_ = std::move(scene);
}

std::shared_ptr<const StoredPyramid> Session::storedLevels(const Scene& scene) const {
    // One input that stores levels and gave every channel: its levels are the volume's.
    if (!scene.render.stored_levels || loaded_.inputs.size() != 1) return nullptr;
    const InputDescription& input = loaded_.inputs[0];
    if (!input.level_reader || input.levels.size() < 2 ||
        std::size_t(input.channel_count) != loaded_.volume.channels.size())
        return nullptr;
    auto stored = std::make_shared<StoredPyramid>();
    stored->levels = input.levels;
    stored->reader = input.level_reader;
    bool any = false;
    for (std::size_t c = 0; c < loaded_.volume.channels.size(); ++c) {
        // A pre-processed channel is no longer what the stored levels show.
        const bool raw = c >= scene.channels.size() || scene.channels[c].preprocess.empty();
        stored->channels.push_back(raw);
        any = any || raw;
    }
    return any ? stored : nullptr;
}

RenderSetup Session::resolve(const Scene& scene) const { return resolveScene(scene, loaded_.volume, &histograms_); }

Image Session::overview(const RenderSetup& setup) {
    const auto e = loaded_.volume.extentUm();
    const Vec3 extent{e[0], e[1], e[2]};
    const int w = setup.camera.width, h = setup.camera.height;
    RenderSetup outside = setup;
    outside.view = overviewCamera(extent, setup.view, w, h);
    outside.camera = viewingPyramid(outside.view, w, h);
    const RenderResult seen = render(outside);
    return drawOverview(seen.combined, outside.view, extent, setup.view, double(w) / h, setup.params);
}

std::vector<Image> Session::histogramPlots(const HistogramPlotOptions& options) {
    return plotHistograms(volumeWithVoxels(), scene_, setup_, options);
}

const Volume& Session::volumeWithVoxels() {
    backend_->restoreVoxels();
    return loaded_.volume;
}

Image mosaicOf(const RenderResult& result, const RenderSetup& setup, const Image* overview) {
    std::vector<const Image*> views;
    std::vector<std::string> labels;
    for (int c = 0; c < setup.channel_count(); ++c) {
        views.push_back(&result.channels[std::size_t(c)]);
        // A channel in another mode than the method's compositing says which.
        const int mode = setup.params.channels[c].mode;
        labels.push_back(fmt::format("{}: {}{}", c, setup.channel_names[std::size_t(c)],
                                     mode == TZ_MODE_COMPOSITE ? "" : fmt::format(" ({})", renderModeName(RenderMode(mode)))));
    }
    views.push_back(&result.combined);
    labels.push_back("combined");
    if (overview) {
        views.push_back(overview);
        labels.push_back("overview");
    }
    return mosaic(views, labels);
}

}  // namespace tinviz
