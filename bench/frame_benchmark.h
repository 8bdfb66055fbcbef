#pragma once
// Frame-time benchmark behind `tinviz bench`: shaded frames from cameras orbiting the specimen
// so no two frames are alike; the reference caster (one thread) against the OpenCL renderer
// (steady state, median of several frames), and the OpenCL renderer with each acceleration
// switched off alone. Speed is measured here, never asserted in tests.
//
// The measurement is data first: runFrameBenchmark / runOrbitBenchmark fill a BenchmarkResult,
// which the table printer and the JSON printer both read. What is measured (the columns) is
// the one list kConfigurations below.
#include <array>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "host/io/image_io.h"
#include "host/opencl/opencl_renderer.h"
#include "host/scene/camera.h"
#include "host/scene/scene.h"
#include "host/io/volume.h"

namespace tinviz {

enum class Caster { Reference, OpenCl };

inline constexpr unsigned kAllAccelerations = TZ_SKIP_EMPTY_SPACE | TZ_HOMOGENEOUS_CELLS | TZ_EARLY_TERMINATION;

// One way of rendering the benchmark's frames: one column of the table, one entry of the
// JSON's "results". A new column is one more line in kConfigurations (and, if it needs a
// renderer switch that does not exist yet, a field here that measure() applies).
struct Configuration {
    const char* key;     // JSON key and --configurations value
    const char* column;  // table header
    Caster caster;
    unsigned accelerations;
    std::optional<Sampling> sampling;  // nullopt: the bench's --sampling
    std::optional<RayKernel> kernel;   // nullopt: the bench's --kernel (default: the device's)
    std::optional<bool> lod = std::nullopt;  // nullopt: the bench's --lod (default: the scene's)
    // OpenClOptions::single_level_frames: off casts frames on one coarser level through the
    // multi-level kernel (what the single-level kernel saves there).
    bool single_level_frames = true;
    bool in_default_table = true;  // else only where --configurations names it
    // Adaptive frames whose pixels are what a perfect refinement casts (perfectRefinement of
    // the same camera's exact frame, rendered first and untimed): a bound on what any
    // refinement of the 4×4 grid can save at issue 9's error bound, not a way to render.
    bool perfect_refinement = false;
};

inline constexpr Configuration kConfigurations[] = {
    {"reference", "reference ms", Caster::Reference, kAllAccelerations, std::nullopt, std::nullopt},
    {"opencl", "opencl ms", Caster::OpenCl, kAllAccelerations, std::nullopt, std::nullopt},
    {"ray_kernel", "ray kernel", Caster::OpenCl, kAllAccelerations, std::nullopt, RayKernel::PerRay},
    {"packet_kernel", "packet kernel", Caster::OpenCl, kAllAccelerations, std::nullopt, RayKernel::Packet},
    {"no_skipping", "no skipping", Caster::OpenCl, kAllAccelerations & ~unsigned(TZ_SKIP_EMPTY_SPACE), std::nullopt,
     std::nullopt},
    {"no_homogeneous", "no homogeneous", Caster::OpenCl, kAllAccelerations & ~unsigned(TZ_HOMOGENEOUS_CELLS),
     std::nullopt, std::nullopt},
    {"no_early_termination", "no early term.", Caster::OpenCl, kAllAccelerations & ~unsigned(TZ_EARLY_TERMINATION),
     std::nullopt, std::nullopt},
    {"adaptive", "adaptive ms", Caster::OpenCl, kAllAccelerations, Sampling::Adaptive, std::nullopt},
    {"lod", "lod ms", Caster::OpenCl, kAllAccelerations, std::nullopt, std::nullopt, true},
    {"lod_multi_level", "lod multi-level", Caster::OpenCl, kAllAccelerations, std::nullopt, std::nullopt, true, false,
     false},
    {"adaptive_bound", "adaptive bound", Caster::OpenCl, kAllAccelerations, Sampling::Adaptive, std::nullopt,
     std::nullopt, true, false, true},
};

// The configuration named `key`, or nullptr.
const Configuration* findConfiguration(const std::string& key);
std::vector<std::string> configurationKeys();

struct FrameBenchmarkOptions {
    std::optional<int> width, height;  // default 512 × 512 (specimens), the scene's (orbit)
    int frames = 10;                   // OpenCL frames per configuration (median reported)
    int reference_frames = 1;          // the reference takes seconds per frame
    int warmup_frames = 2;             // untimed OpenCL frames before each configuration
    std::string device;                // --device
    RayKernel kernel = RayKernel::Auto;  // --kernel: of the configurations without a kernel of their own
    int packet_lanes = 0;              // --packet-lanes: 8 or 16 rays a packet; 0: the device's
    std::vector<std::string> specimens{"phantom", "mesc", "coloc"};
    std::string data_dir = "../shared/data";
    std::vector<std::string> configurations;  // keys of kConfigurations; empty: the mode's default
    bool layout_sweep = false;  // instead: brick edges × interleaved/planar channels, OpenCL only
    std::string sampling = "exact";    // the mode of configurations without a sampling of their own
    double adaptive_tolerance = kDefaultAdaptiveTolerance;  // the adaptive column's
    std::optional<RenderMode> mode;    // --mode: every channel's render mode (default: the scene's)
    std::optional<bool> lod;           // --lod: of the configurations without their own (default: the scene's)
    std::optional<double> lod_bias;    // --lod-bias
    // --orbit: the number of cameras on the orbit of a given stack, and its elevation.
    int orbit_cameras = 12;
    double orbit_elevation_deg = 20;
};

// A frame's camera, as another program needs it to render the same view.
struct CameraRecord {
    Vec3 eye{}, look_at{}, up{};
    double fov_deg = 0;      // vertical
    double angle_deg = 0;    // the orbit angle θ
};

// The orbit of `tinviz bench --orbit N` (docs/performance.md): camera k of N, θ_k = 360°·k/N,
//   eye_k = centre + radius · (cos φ · sin θ_k, −sin φ, −cos φ · cos θ_k),
// looking at the centre, up (0, −1, 0) (made orthogonal to the view), the given vertical fov.
// φ is the elevation: the eye rises towards −y, the image's top.
std::vector<CameraRecord> orbitCameras(const Vec3& centre, double radius_um, double elevation_deg, double fov_deg,
                                       int count);

struct ConfigurationResult {
    const Configuration* configuration = nullptr;
    std::vector<double> frame_ms;        // one per camera rendered, in camera order
    std::vector<double> kernel_ms;       // OpenCL: the kernel time of each frame (all passes)
    std::vector<double> rays_per_pixel;  // rays cast / pixels, per frame (1 for exact sampling)
    double median_ms = 0;
    double median_rays_per_pixel = 0;
    double median_kernel_ms = 0;
    Sampling sampling = Sampling::Exact;
    RayKernel kernel = RayKernel::PerRay;  // OpenCL: the kernel that rendered (never Auto)
};

struct SpecimenResult {
    std::string name;
    std::array<int, 3> size{};
    int channels = 0;
    std::string sample_type;
    std::array<double, 3> spacing_um{};
    std::string description() const;  // "phantom 256x256x64x3ch uint16"
    double first_frame_ms = 0;          // renderer set-up + first frame
    double program_build_ms = 0;        // compile, or cache load
    bool program_from_cache = false;
    // The orbit, when the cameras are `tinviz bench --orbit`'s (else the built-in framing).
    std::optional<std::array<double, 3>> orbit_centre_um;
    double orbit_radius_um = 0, orbit_elevation_deg = 0;
    std::vector<CameraRecord> cameras;  // the timed frames' cameras; frame_ms[i] is cameras[i]'s
    std::vector<ConfigurationResult> results;  // in kConfigurations order
    // The lod column's first timed frame against the opencl column's (combined images, values
    // clamped to [0, 1], per pixel the largest RGB difference in 1/255): the shares of pixels
    // within 1, 2, 4 and 8, and the worst; when both columns ran with different levels of detail.
    std::optional<PixelDifference> lod_difference;
    const ConfigurationResult* find(const char* key) const;
    std::optional<double> ratio() const;  // reference / opencl medians, when both ran
    std::optional<double> vsOpenCl(const ConfigurationResult& r) const;  // r / opencl medians
};

struct BenchmarkResult {
    std::string mode;            // "specimens" or "orbit"
    std::string date_utc;        // ISO 8601
    std::string device, platform;
    int packet_lanes = 0;  // the packet kernel's rays a work-item on this device (0: not run)
    int width = 0, height = 0;
    int frames = 0, reference_frames = 0, warmup_frames = 0;
    std::string sampling;
    double adaptive_tolerance = 0;
    std::vector<const Configuration*> configurations;  // the ones measured, in order
    std::vector<SpecimenResult> specimens;
    std::vector<std::pair<std::string, std::string>> skipped;  // name, why
};

// Called after each specimen, so that the table can grow row by row.
using SpecimenDone = std::function<void(const BenchmarkResult&, const SpecimenResult&)>;

// The specimens benchmark (phantom, mesc, coloc; and the generated large specimens large256,
// large512, large1024: the phantom's structures at 256²×25, 512²×128 and 1024²×100 voxels,
// 3 channels of uint16, generated in memory).
BenchmarkResult runFrameBenchmark(const FrameBenchmarkOptions& options, const SpecimenDone& done = {});

// A given volume with its scene (already pre-processed as the scene says): the orbit's cameras
// at the scene camera's distance from the volume's centre and its fov, each rendered once
// per configuration after the warm-up frames.
BenchmarkResult runOrbitBenchmark(const std::string& name, const Volume& volume, const Scene& scene,
                                  const FrameBenchmarkOptions& options, const SpecimenDone& done = {});

// The table: header, one row per specimen, notes; in orbit mode also one line per camera.
void printTableHeader(const BenchmarkResult& result);
void printTableRow(const BenchmarkResult& result, const SpecimenResult& specimen);
void printTableNotes(const BenchmarkResult& result);

// The same measurements as one JSON document (docs/performance.md lists its fields).
std::string benchmarkJson(const BenchmarkResult& result);

// The measurement behind the default volume layout: OpenCL frame times for brick edges 4 to 32
// with channels interleaved per voxel or kept in planes.
void runLayoutSweep(const FrameBenchmarkOptions& options);

}  // namespace tinviz
