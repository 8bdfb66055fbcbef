// tinviz._core: the Python bindings over the session library (host/session/). Nothing here
// renders, maps samples or validates a scene itself: each call converts its arguments, hands
// them to the library and converts the answer back. The pure-Python package around this
// (python/tinviz/__init__.py) adds the keyword-friendly signatures, type hints and docstrings.
//
// The GIL is released around everything that touches voxels (loading, converting, rendering,
// pre-processing, animating), so other Python threads run meanwhile.
#include <atomic>
#include <cstdint>
#include <cstring>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "host/error.h"
#include "host/io/image_io.h"
#include "host/io/readers/sample_mapping.h"
#include "host/io/stack_loader.h"
#include "host/scene/camera_path.h"
#include "host/scene/scene.h"
#include "host/scene/scene_json.h"
#include "host/session/animation.h"
#include "host/session/backend.h"
#include "host/session/movie.h"
#include "host/session/session.h"
#include "host/session/volume_info.h"
#include "host/stderr_log.h"

namespace py = pybind11;

namespace tinviz::python {

namespace {

// A loaded volume as Python holds it: immutable once made, so that a renderer may keep a
// session for it (identified by `serial`, never reused, unlike id()) across frames.
struct PyVolume {
    std::shared_ptr<const LoadedStacks> loaded;
    std::uint64_t serial = 0;
    bool demo = false;  // the built-in phantom: its default scene is the phantom's own
};

std::uint64_t nextSerial() {
    static std::atomic<std::uint64_t> serial{0};
    return ++serial;
}

PyVolume wrap(LoadedStacks loaded, bool demo = false) {
    return {std::make_shared<const LoadedStacks>(std::move(loaded)), nextSerial(), demo};
}

// nlohmann JSON to Python objects through Python's json module: one parser for every type.
py::object toPython(const nlohmann::ordered_json& j) { return py::module_::import("json").attr("loads")(j.dump()); }

// numpy's name for a dtype: "int32", ">u2".
std::string nameOf(const py::dtype& dtype) { return dtype.attr("__str__")().cast<std::string>(); }

// The numpy dtype an array carries, as the file samples the loader maps the same way.
readers::FileSamples samplesOf(const py::array& array) {
    const py::dtype dtype = array.dtype();
    const char kind = dtype.kind();
    const auto size = dtype.itemsize();
    const std::string order = py::str(dtype.attr("byteorder"));
    if (order == ">")
        throw Error(fmt::format("array: dtype {} is big-endian; convert it with array.astype(array.dtype.newbyteorder('='))",
                                nameOf(dtype)));
    if (kind == 'u' && size == 1) return readers::FileSamples::UInt8;
    if (kind == 'u' && size == 2) return readers::FileSamples::UInt16;
    if (kind == 'f' && size == 4) return readers::FileSamples::Float32;
    throw Error(fmt::format("array: dtype {} is not one tinviz takes: give uint8, uint16 or float32 "
                            "(e.g. array.astype(numpy.float32))",
                            nameOf(dtype)));
}

// A (C, Z, Y, X) or (Z, Y, X) array as a volume. The samples are copied once, section by
// section, straight from the array's own strides (no contiguous copy of the whole array
// first), and mapped exactly as the loader maps a file of the same type (sample_mapping.h).
// Everything is checked before the voxels are allocated.
LoadedStacks fromNumpy(const py::array& array, const std::array<double, 3>& spacing_um,
                       const std::optional<std::vector<std::string>>& names) {
    if (array.ndim() != 3 && array.ndim() != 4)
        throw Error(fmt::format("array: {} dimensions; expected (C, Z, Y, X) or (Z, Y, X)", array.ndim()));
    const readers::FileSamples samples = samplesOf(array);
    const bool has_channels = array.ndim() == 4;
    const py::ssize_t channels = has_channels ? array.shape(0) : 1;
    const int axis0 = has_channels ? 1 : 0;
    const py::ssize_t nz = array.shape(axis0), ny = array.shape(axis0 + 1), nx = array.shape(axis0 + 2);
    if (channels < 1 || nz < 1 || ny < 1 || nx < 1)
        throw Error(fmt::format("array: shape {} has an empty axis", std::string(py::str(py::tuple(array.attr("shape"))))));
    if (nx > 1 << 20 || ny > 1 << 20 || nz > 1 << 20)
        throw Error(fmt::format("array: shape {}: more than {} voxels along an axis",
                                std::string(py::str(py::tuple(array.attr("shape")))), 1 << 20));
    for (std::size_t axis = 0; axis < 3; ++axis)
        if (const double s = spacing_um[axis]; !(s >= kMinSpacingUm && s <= kMaxSpacingUm))
            throw Error(fmt::format("spacing_um: voxel spacing {:g} µm along {} is outside [{:g}, {:g}] µm", s,
                                    "xyz"[axis], kMinSpacingUm, kMaxSpacingUm));
    if (names && py::ssize_t(names->size()) != channels)
        throw Error(fmt::format("names: {} names for {} channel(s)", names->size(), channels));

    const py::ssize_t c_stride = has_channels ? array.strides(0) : 0;
    const py::ssize_t z_stride = array.strides(axis0), y_stride = array.strides(axis0 + 1),
                      x_stride = array.strides(axis0 + 2);
    const auto* base = static_cast<const unsigned char*>(array.data());
    const std::size_t item = readers::bytesPerSample(samples);
    const std::size_t section = std::size_t(nx) * std::size_t(ny);
    const bool contiguous_sections = x_stride == py::ssize_t(item) && y_stride == nx * py::ssize_t(item);

    LoadedStacks loaded;
    Volume& volume = loaded.volume;
    volume.size = {int(nx), int(ny), int(nz)};
    volume.spacing_um = spacing_um;
    volume.sample_type = readers::storedType(samples);
    loaded.inputs.push_back({"array", "numpy", int(channels), true, {}, nullptr});

    py::gil_scoped_release unlocked;
    std::vector<unsigned char> gathered(contiguous_sections ? 0 : section * item);
    // Section z of channel c as contiguous samples: the array's own memory when it is laid out
    // so, else gathered through the strides.
    const auto sectionAt = [&](py::ssize_t c, py::ssize_t z) -> const unsigned char* {
        const unsigned char* start = base + c * c_stride + z * z_stride;
        if (contiguous_sections) return start;
        unsigned char* out = gathered.data();
        for (py::ssize_t y = 0; y < ny; ++y)
            for (py::ssize_t x = 0; x < nx; ++x, out += item) std::memcpy(out, start + y * y_stride + x * x_stride, item);
        return gathered.data();
    };
    for (py::ssize_t c = 0; c < channels; ++c) {
        Channel channel;
        channel.name = names ? (*names)[std::size_t(c)] : fmt::format("c{}", c);
        readers::ValueRange range;
        if (readers::isMapped(samples))
            for (py::ssize_t z = 0; z < nz; ++z)
                readers::widenRange(range, sectionAt(c, z), section, std::size_t(nx), samples, "array",
                                    fmt::format(" in channel {}, section z={}", c, z));
        channel.voxels.resize(volume.voxelCount());
        for (py::ssize_t z = 0; z < nz; ++z)
            readers::storeSamples(sectionAt(c, z), section, samples, range, channel.voxels.data() + std::size_t(z) * section);
        if (readers::isMapped(samples)) channel.source = readers::sourceRangeOf(samples, range);
        volume.channels.push_back(std::move(channel));
    }
    return loaded;
}

// A frame as Python sees it: the images, and the resolved scene its mosaic labels need.
struct PyFrame {
    RenderResult result;
    RenderSetup setup;
    double frame_ms = 0;
    std::string backend;
};

// An (H, W, 3) float32 view of one of the frame's images; `owner` keeps the frame alive.
py::array imageView(const Image& image, const py::object& owner) {
    const auto w = py::ssize_t(image.width), h = py::ssize_t(image.height);
    const auto f = py::ssize_t(sizeof(float));
    return py::array(py::dtype::of<float>(), {h, w, py::ssize_t(3)}, {w * 3 * f, 3 * f, f}, image.rgb.data(), owner);
}

py::array_t<std::uint8_t> rgb8(const Image& image) {
    const std::vector<unsigned char> pixels = toRgb8(image);
    py::array_t<std::uint8_t> out({py::ssize_t(image.height), py::ssize_t(image.width), py::ssize_t(3)});
    std::memcpy(out.mutable_data(), pixels.data(), pixels.size());
    return out;
}

const Image& frameImage(const PyFrame& frame, const std::optional<int>& channel) {
    if (!channel) return frame.result.combined;
    const int count = int(frame.result.channels.size());
    if (*channel < 0 || *channel >= count)
        throw Error(fmt::format("channel {}: the frame has {} channel(s), numbered from 0 to {}", *channel, count, count - 1));
    return frame.result.channels[std::size_t(*channel)];
}

void checkChannel(const Volume& volume, int channel) {
    const int count = int(volume.channels.size());
    if (channel < 0 || channel >= count)
        throw Error(fmt::format("channel {}: the volume has {} channel(s), numbered from 0 to {}", channel, count,
                                count - 1));
}

// One backend choice and one warm session: the last volume rendered stays with its backend
// (programs built, voxels uploaded, bricks derived), so the next frame of the same volume pays
// for the camera and the scene only. A mutex keeps two threads from sharing the session.
class Renderer {
public:
    explicit Renderer(BackendChoice choice) : choice_(std::move(choice)) {}

    std::string describe() {
        std::lock_guard lock(mutex_);
        return session_ ? session_->backend().describe() : backendKindName(choice_.kind);
    }

    // The session for `volume` with `scene` current. Call with the mutex held, GIL released.
    Session& sessionFor(const PyVolume& volume, Scene scene) {
        if (session_ && serial_ == volume.serial) {
            session_->setScene(std::move(scene));
            return *session_;
        }
        session_.reset();  // another volume: the old copy goes before the new one is made
        SessionOptions options;
        options.backend = choice_;
        // A later scene may change or drop a channel's pipeline.
        options.keep_raw = true;
        // release_voxels stays off, as in the viewer: a notebook changes classifications often
        // (docs/decisions.md, "One copy of the voxels").
        session_ = std::make_unique<Session>(*volume.loaded, std::move(scene), options);
        serial_ = volume.serial;
        return *session_;
    }

    std::shared_ptr<PyFrame> render(const PyVolume& volume, Scene scene) {
        py::gil_scoped_release unlocked;
        std::lock_guard lock(mutex_);
        Session& session = sessionFor(volume, std::move(scene));
        auto frame = std::make_shared<PyFrame>();
        frame->result = session.render();
        frame->setup = session.setup();
        frame->frame_ms = session.backend().lastFrameMs();
        frame->backend = session.backend().describe();
        return frame;
    }

    PyVolume preprocess(const PyVolume& volume, const Pipeline& pipeline, std::optional<int> channel) {
        if (channel) checkChannel(volume.loaded->volume, *channel);
        LoadedStacks copy;
        {
            py::gil_scoped_release unlocked;
            copy = *volume.loaded;
            const std::unique_ptr<Backend> steps = makeBackend(copy.volume, choice_);
            for (int c = 0; c < int(copy.volume.channels.size()); ++c)
                if (!channel || c == *channel) steps->preprocess(copy.volume, c, pipeline);
        }
        return wrap(std::move(copy), volume.demo);
    }

    py::dict animate(const PyVolume& volume, Scene scene, const CameraPath& path, const std::string& path_source,
                     const AnimationOutput& output, const std::string& frames, const py::object& progress,
                     const std::string& movie, double fps) {
        // The movie's name, folder and encoder are checked before any frame is rendered, as the CLI does.
        if (!movie.empty()) checkMovie(movie, fps);
        std::unique_lock lock(mutex_, std::defer_lock);
        std::unique_ptr<Animation> animation;
        {
            py::gil_scoped_release unlocked;
            lock.lock();
            const FrameRange range = parseFrameRange(frames, path.frameCount(), "frames");
            Session& session = sessionFor(volume, std::move(scene));
            animation = std::make_unique<Animation>(session, path, output, range, path_source);
        }
        py::list rendered;
        const int total = int(animation->todo().size());
        for (int n : animation->todo()) {
            {
                py::gil_scoped_release unlocked;
                animation->renderFrame(n);
            }
            rendered.append(n);
            // Between frames, as the CLI stops on SIGINT: Ctrl-C (or an exception raised by the
            // callback) ends the run with whole frames only, and the same call resumes it.
            if (PyErr_CheckSignals() != 0) throw py::error_already_set();
            if (!progress.is_none()) progress(py::len(rendered), total, n);
        }
        if (!movie.empty()) {
            py::gil_scoped_release unlocked;
            writeMovie(movie, output, animation->path().frameCount(), fps);
        }
        py::dict answer;
        answer["rendered"] = rendered;
        answer["skipped"] = animation->skipped();
        answer["frame_count"] = animation->path().frameCount();
        answer["movie"] = movie.empty() ? py::object(py::none()) : py::object(py::str(movie));
        return answer;
    }

private:
    BackendChoice choice_;
    std::mutex mutex_;
    std::unique_ptr<Session> session_;
    std::uint64_t serial_ = 0;
};

}  // namespace

}  // namespace tinviz::python

PYBIND11_MODULE(_core, m) {
    using namespace tinviz;
    using namespace tinviz::python;
    m.doc() = "tinviz's C++ library; use the package tinviz, which wraps this module.";
    // The library's messages on stderr as the CLI writes them (host/stderr_log.h).
    logToStderr();
    // Every tinviz::Error (bad input, failed I/O) arrives as tinviz.Error, a ValueError, with
    // the library's one-line message.
    py::register_exception<Error>(m, "Error", PyExc_ValueError);
    // The most channels a volume may have: a scene, a render and the kernels take no more.
    m.attr("MAX_CHANNELS") = TZ_MAX_CHANNELS;

    py::class_<PyVolume>(m, "Volume")
        .def_static(
            "load",
            [](const std::vector<std::string>& paths, std::optional<std::array<double, 3>> spacing) {
                InputSpec input;
                input.paths = paths;
                input.spacing_um = spacing;
                py::gil_scoped_release unlocked;
                return wrap(loadInput(input));
            },
            py::arg("paths"), py::arg("spacing") = py::none())
        .def_static(
            "demo",
            [](std::optional<std::array<double, 3>> spacing) {
                InputSpec input;
                input.spacing_um = spacing;
                input.demo = true;
                py::gil_scoped_release unlocked;
                return wrap(loadInput(input), true);
            },
            py::arg("spacing") = py::none())
        .def_static(
            "from_numpy",
            [](const py::array& array, const std::array<double, 3>& spacing_um,
               const std::optional<std::vector<std::string>>& names) {
                return wrap(fromNumpy(array, spacing_um, names));
            },
            py::arg("array"), py::arg("spacing_um"), py::arg("names") = py::none())
        .def_property_readonly("size", [](const PyVolume& v) { return v.loaded->volume.size; })
        .def_property_readonly("spacing_um", [](const PyVolume& v) { return v.loaded->volume.spacing_um; })
        .def_property_readonly("dtype", [](const PyVolume& v) { return sampleTypeName(v.loaded->volume.sample_type); })
        .def_property_readonly("channel_count", [](const PyVolume& v) { return v.loaded->volume.channels.size(); })
        .def_property_readonly("channel_names",
                               [](const PyVolume& v) {
                                   std::vector<std::string> names;
                                   for (const Channel& c : v.loaded->volume.channels) names.push_back(c.name);
                                   return names;
                               })
        .def_property_readonly("is_demo", [](const PyVolume& v) { return v.demo; })
        .def("info",
             [](const PyVolume& v) { return toPython(volumeInfoJson(v.loaded->volume, v.loaded->inputs)); })
        .def(
            "channel",
            [](const py::object& self, int c) {
                const PyVolume& v = self.cast<const PyVolume&>();
                const Volume& volume = v.loaded->volume;
                checkChannel(volume, c);
                const auto nx = py::ssize_t(volume.size[0]), ny = py::ssize_t(volume.size[1]),
                           nz = py::ssize_t(volume.size[2]);
                const auto s = py::ssize_t(sizeof(std::uint16_t));
                py::array view(py::dtype::of<std::uint16_t>(), {nz, ny, nx}, {nx * ny * s, nx * s, s},
                               volume.channels[std::size_t(c)].voxels.data(), self);
                // The volume is immutable: a renderer's session may hold a copy made from it.
                view.attr("flags").attr("writeable") = false;
                return view;
            },
            py::arg("channel"))
        .def_property_readonly("source_ranges", [](const PyVolume& v) {
            py::list ranges;
            for (const Channel& c : v.loaded->volume.channels) {
                if (!c.source) {
                    ranges.append(py::none());
                    continue;
                }
                py::dict d;
                d["type"] = c.source->type;
                d["min"] = c.source->min;
                d["max"] = c.source->max;
                ranges.append(d);
            }
            return ranges;
        });

    m.def(
        "histogram",
        [](const PyVolume& v, int channel) {
            checkChannel(v.loaded->volume, channel);
            std::vector<std::uint64_t> bins;
            {
                py::gil_scoped_release unlocked;
                bins = histogram(v.loaded->volume, channel);
            }
            py::array_t<std::uint64_t> out(py::ssize_t(bins.size()));
            std::memcpy(out.mutable_data(), bins.data(), bins.size() * sizeof(std::uint64_t));
            return out;
        },
        py::arg("volume"), py::arg("channel"));

    py::class_<Scene>(m, "Scene")
        .def(py::init<>())
        .def_static("parse", &parseScene, py::arg("json_text"), py::arg("origin"))
        .def_static("load", &loadScene, py::arg("path"))
        .def_static(
            "starting",
            [](const PyVolume& v) {
                InputSpec input;
                input.demo = v.demo;
                return startingScene(input);
            },
            py::arg("volume"))
        .def("to_json", [](const Scene& s, int indent) { return sceneToJson(s).dump(indent); }, py::arg("indent") = 2)
        .def("__eq__", [](const Scene& a, const Scene& b) { return a == b; })
        .def("check", [](const Scene& s, const PyVolume& v) {
            // What a render would refuse about this scene on this volume, without rendering.
            const Volume& volume = v.loaded->volume;
            if (s.channels.size() > volume.channels.size())
                throw Error(fmt::format("scene: channels: the scene describes {} channels but the volume has {}",
                                        s.channels.size(), volume.channels.size()));
            py::gil_scoped_release unlocked;
            resolveScene(s, volume);
        });

    py::class_<CameraPath>(m, "CameraPath")
        .def_static("load", &CameraPath::load, py::arg("path"))
        .def_static("parse", &CameraPath::parse, py::arg("json_text"), py::arg("origin"))
        .def_static(
            "turntable",
            [](const PyVolume& v, int frames, double elevation, const Vec3& axis) {
                if (frames < 1 || frames > 100000)
                    throw Error(fmt::format("frames {}: a turntable has 1 to 100000 frames", frames));
                return turntablePath(v.loaded->volume, frames, elevation, axis);
            },
            py::arg("volume"), py::arg("frames"), py::arg("elevation"), py::arg("axis"))
        .def_static(
            "fly_through",
            [](const std::vector<Vec3>& points, int frames, double fov) {
                return CameraPath::flyThrough(points, frames, fov);
            },
            py::arg("points"), py::arg("frames"), py::arg("fov_deg"))
        .def_property_readonly("frame_count", &CameraPath::frameCount);

    py::class_<PyFrame, std::shared_ptr<PyFrame>>(m, "Frame")
        .def_property_readonly("channels",
                               [](const py::object& self) {
                                   const PyFrame& f = self.cast<const PyFrame&>();
                                   py::list views;
                                   for (const Image& image : f.result.channels) views.append(imageView(image, self));
                                   return views;
                               })
        .def_property_readonly("combined",
                               [](const py::object& self) {
                                   return imageView(self.cast<const PyFrame&>().result.combined, self);
                               })
        .def_property_readonly("channel_names", [](const PyFrame& f) { return f.setup.channel_names; })
        .def_property_readonly("frame_ms", [](const PyFrame& f) { return f.frame_ms; })
        .def_property_readonly("backend", [](const PyFrame& f) { return f.backend; })
        .def_property_readonly("rays_cast", [](const PyFrame& f) { return f.result.rays_cast; })
        .def("to_uint8", [](const PyFrame& f, std::optional<int> channel) { return rgb8(frameImage(f, channel)); },
             py::arg("channel") = py::none())
        .def("mosaic", [](const PyFrame& f) {
            Image tiles;
            {
                py::gil_scoped_release unlocked;
                tiles = mosaicOf(f.result, f.setup);
            }
            py::array_t<float> out({py::ssize_t(tiles.height), py::ssize_t(tiles.width), py::ssize_t(3)});
            std::memcpy(out.mutable_data(), tiles.rgb.data(), tiles.rgb.size() * sizeof(float));
            return out;
        });

    py::class_<Renderer>(m, "Renderer")
        .def(py::init([](const std::string& backend, const std::string& device, const std::string& ray_kernel,
                         double device_budget_mib, bool brick_cache) {
                 BackendChoice choice;
                 choice.kind = parseBackendKind(backend);
                 choice.device = device;
                 choice.ray_kernel = ray_kernel;
                 choice.device_budget_mib = device_budget_mib;
                 choice.brick_cache = brick_cache;
                 return std::make_unique<Renderer>(choice);
             }),
             py::arg("backend"), py::arg("device"), py::arg("ray_kernel"), py::arg("device_budget_mib"),
             py::arg("brick_cache"))
        .def("describe", &Renderer::describe)
        .def("render", &Renderer::render, py::arg("volume"), py::arg("scene"))
        .def(
            "preprocess",
            [](Renderer& r, const PyVolume& v, const std::string& steps_json, std::optional<int> channel) {
                const Pipeline pipeline =
                    parsePipeline(nlohmann::json::parse(steps_json), "steps", "preprocess");
                return r.preprocess(v, pipeline, channel);
            },
            py::arg("volume"), py::arg("steps_json"), py::arg("channel"))
        .def(
            "animate",
            [](Renderer& r, const PyVolume& v, const Scene& scene, const CameraPath& path, const std::string& path_source,
               const std::string& out_dir, const std::string& frames, const std::string& views, bool overview,
               bool mirrored, const py::object& progress, const std::string& movie, double fps) {
                return r.animate(v, scene, path, path_source, AnimationOutput{out_dir, views, overview, mirrored},
                                 frames, progress, movie, fps);
            },
            py::arg("volume"), py::arg("scene"), py::arg("path"), py::arg("path_source"), py::arg("out_dir"),
            py::arg("frames"), py::arg("views"), py::arg("overview"), py::arg("mirrored"), py::arg("progress"),
            py::arg("movie"), py::arg("fps"));
}
