#pragma once
// A scene: everything that, with a volume, decides a rendered frame — channels' colours,
// display windows and transfer functions, the camera, lighting, step, background.
//
// A Scene holds what the user said (from `--scene FILE.json` and command-line flags); every
// unset value gets its default when the scene is resolved against a volume, which yields the
// RenderSetup that both casters consume. docs/scene-format.md describes the JSON.
#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "host/scene/camera.h"
#include "host/preprocess/preprocess.h"
#include "host/scene/transfer_function.h"
#include "host/io/volume.h"
#include "tinviz_shared.h"

namespace tinviz {

using Rgb = std::array<float, 3>;

// Opacity as a ramp across the display window: 0 below `from`, rising linearly to
// `max_opacity` at `to` (both fractions of the window), constant above. The Bezier curves of
// the classification issue fill the same lookup table.
struct RampTransfer {
    // Default: where the channel's 95th percentile sits in the window, so that about the
    // brightest 5 % of voxels get opacity — confocal structures are usually a minority of
    // the field, and background and camera noise stay transparent even in sparse channels.
    std::optional<double> from;
    double to = 1.0;
    double max_opacity = 0.5;
    bool operator==(const RampTransfer&) const = default;
};

// How a channel's samples make its image (TZ_MODE_* in tinviz_shared.h; docs/render-modes.md):
// front-to-back compositing (the method's), the maximum-intensity projection, the additive
// sum, or the first crossing of an iso value.
enum class RenderMode { Composite, Mip, Additive, Iso };
const char* renderModeName(RenderMode mode);
// Parses "composite", "mip", "additive" or "iso"; `field` names the setting in the error.
RenderMode parseRenderMode(const std::string& name, const std::string& field);

// A clipping plane: the side the normal points to is kept, the other is empty (µm).
struct ClipPlane {
    Vec3 point;
    Vec3 normal;
    bool operator==(const ClipPlane&) const = default;
};

struct ChannelSettings {
    std::optional<std::string> name;
    std::optional<Rgb> color;
    // A colour ramp over the data values instead of one colour: stops (value, RGB) in
    // increasing value order, interpolated linearly, constant beyond the ends.
    std::vector<std::pair<double, Rgb>> color_ramp;
    std::optional<std::array<double, 2>> window;  // data values; default: percentiles below
    std::array<double, 2> auto_window_percentiles{0.5, 99.8};
    RampTransfer transfer;
    std::vector<ControlPoint> bezier;  // a Bezier transfer function; when given, replaces the ramp
    Pipeline preprocess;               // applied to the channel before rendering
    bool visible = true;
    std::optional<RenderMode> mode;    // default: the scene's render.mode
    std::optional<double> iso_value;   // data value of the iso surface; default: the window's middle
    bool operator==(const ChannelSettings&) const = default;
};

struct CameraSettings {
    std::optional<Vec3> eye;        // µm
    std::optional<Vec3> look_at;    // µm; default: the volume's centre
    std::optional<Vec3> direction;  // alternative to look_at
    std::optional<Vec3> up;
    std::optional<double> fov_deg;
    std::optional<double> eye_distance_px;  // alternative to fov_deg (the pyramid's height)
    bool operator==(const CameraSettings&) const = default;
};

struct LightingSettings {
    bool shading = true;
    double ambient = 0.3;
    double diffuse = 0.7;
    double specular = 0.25;
    int shininess = 20;  // an integer exponent
    bool operator==(const LightingSettings&) const = default;
};

enum class Classification { Post, Pre };

// Exact: one ray per pixel. Adaptive: a coarse grid of rays, refined where neighbours differ,
// interpolated elsewhere (host/sampling/adaptive_sampling.h).
enum class Sampling { Exact, Adaptive };

// The default render.adaptive_tolerance, per colour component (measured: docs/decisions.md).
inline constexpr double kDefaultAdaptiveTolerance = 0.02;
inline constexpr double kMaxLodBias = 4;  // render.lod_bias lies in [−4, 4]

struct RenderSettings {
    int width = 512;
    int height = 512;
    std::optional<double> step_um;          // default: half the smallest voxel spacing
    std::optional<double> opacity_unit_um;  // default: the smallest voxel spacing
    Classification classification = Classification::Post;
    double termination_tau = 1.0 / 512;     // 0 = off (exact)
    // Offset each ray's first sample by a per-pixel hash in [0, step) (tz_jitter): trades
    // the rings that equal sampling depths draw on smooth surfaces for fine, fixed grain.
    bool jitter = false;
    Sampling sampling = Sampling::Exact;
    double adaptive_tolerance = kDefaultAdaptiveTolerance;  // in [0, 1], per colour component
    // Level of detail (docs/level-of-detail.md): far samples read coarser pyramid levels with
    // longer steps, as the pixel footprint grows. Off: every sample reads the volume itself.
    bool lod = false;
    double lod_bias = 0;  // in [−4, 4]: levels start 2^bias times nearer (> 0: coarser sooner)
    // The levels an input stores (OME-Zarr) stand in for the pyramid's own where they fit
    // (docs/ome-zarr.md); off: every level is built from the volume.
    bool stored_levels = true;
    Rgb background{0, 0, 0};
    RenderMode mode = RenderMode::Composite;  // every channel's, unless it sets its own
    // Clipping: samples outside the crop box (X0, Y0, Z0, X1, Y1, Z1 in µm) or on the removed
    // side of a plane are empty.
    std::optional<std::array<double, 6>> crop;
    std::vector<ClipPlane> clip_planes;  // at most TZ_MAX_CLIP_PLANES
    bool operator==(const RenderSettings&) const = default;
};

struct Scene {
    std::vector<ChannelSettings> channels;  // may be shorter than the volume's channel list
    CameraSettings camera;
    LightingSettings lighting;
    RenderSettings render;
    bool operator==(const Scene&) const = default;
};

// Parses a scene file. Errors name the file and the field, or the line and column of a JSON
// syntax error.
Scene loadScene(const std::string& path);
Scene parseScene(const std::string& json_text, const std::string& origin);

// The lookup-table resolution for a channel of the given sample type.
int tableEntries(SampleType type);

// A channel's default colour: the colour its name mentions (e.g. "coloc-green", "DAPI-blue"),
// else Fiji's default order by index: red, green, blue, grey, cyan, magenta, yellow, orange.
Rgb defaultChannelColor(int channel, const std::string& name = "");

// A resolved frame: the parameters, camera and lookup tables both casters read.
struct RenderSetup {
    TzRenderParams params{};
    TzCamera camera{};
    Camera view;
    // All channels' lookup tables, back to back: `unit_tables` as classified (opacity per
    // opacity_unit_um, what decides emptiness), `tables` corrected for the step (what the
    // casters read).
    std::vector<float> unit_tables;
    std::vector<float> tables;
    std::vector<float> color_tables;  // RGB per table entry, for channels with a colour ramp
    std::vector<std::string> channel_names;
    Sampling sampling = Sampling::Exact;  // host side only: both casters drive the passes
    float adaptive_tolerance = float(kDefaultAdaptiveTolerance);
    // With adaptive sampling, a measurement in place of the refinement: cast exactly these
    // pixels (PixelBatch::pack, the coarse grid among them) in one pass and interpolate the rest
    // from their blocks' corners (renderListed; the bench's adaptive_bound column). Null: the
    // refinement decides.
    std::shared_ptr<const std::vector<std::uint32_t>> adaptive_pixels;
    // Where the backend holds another classification than this setup's (occupancy and distance
    // field, rebuilt when transfer functions, windows or modes change), cast this frame without
    // empty-space skipping instead of classifying first. The image is the same (skipping only
    // leaves out samples that classify to nothing); it comes sooner where classifying costs
    // more than the samples skipping saves: the viewer's small previews while a transfer
    // function is being changed (big1024 with level of detail: 1.4 s of classification before
    // a 64² preview). Frames that need the classification itself classify anyway: the first,
    // adaptive sampling's (its material footprint) and the brick cache's (docs/viewer.md).
    bool defer_classification = false;
    int channel_count() const { return params.size[3]; }
};

// Full-depth histograms of every channel (host/io/volume.h's histogram()), computed once per
// volume state so that resolving a scene whose camera changed redoes no whole-volume work.
using ChannelHistograms = std::vector<std::vector<std::uint64_t>>;
ChannelHistograms channelHistograms(const Volume& volume);

// Resolves the scene against the volume. `histograms`, when given, must be the volume's
// (channelHistograms); without it they are computed here.
// Limits resolveScene enforces, so that no scene makes a frame take unbounded time or memory:
// the step at least the smallest voxel spacing / 64, and a frame's images (each channel's and
// the combined one, RGB float) at most 2 GiB.
inline constexpr int kMaxSamplesPerSpacing = 64;
inline constexpr double kMaxFrameBytes = 2.0 * (1 << 30);

RenderSetup resolveScene(const Scene& scene, const Volume& volume, const ChannelHistograms* histograms = nullptr);

// The clipping part of resolveScene alone: render.crop and render.clip_planes into p's crop box
// and planes, for a volume of `extent_um`. animate calls it per frame when key frames move the
// clipping, so that a frame's clipping costs no whole-scene resolve.
void resolveClipping(const RenderSettings& render, const std::array<double, 3>& extent_um, TzRenderParams& p);

// A channel's transfer function as Bezier control points (data value, opacity), for editing:
// its own points, or for a ramp the equivalent curve — two points (from, 0) and (to, top), a
// degree-1 piece that is constant beyond its ends, exactly as the ramp is.
std::vector<ControlPoint> transferAsBezier(const Scene& scene, int channel, const RenderSetup& setup,
                                           const ChannelHistograms& histograms);

}  // namespace tinviz
