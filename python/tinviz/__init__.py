"""tinviz: multichannel confocal stacks rendered in 3-D, from Python, headless.

Every channel of a stack is ray cast at once through a perspective camera; a frame holds one
image per channel and the combined image, merged voxel by voxel (the TINVIZ method). This
package is a thin layer over tinviz's C++ library, the same one the ``tinviz`` command runs:
the same loaders, the same scene files and validation, the same renderers and the same
resumable animations, so a frame made here equals ``tinviz render`` of the same stack.

Typical use::

    import tifffile, tinviz
    stack = tifffile.imread("cells.tif")                 # (C, Z, Y, X) or (Z, Y, X)
    volume = tinviz.Volume.from_numpy(stack, spacing_um=(0.2, 0.2, 0.6))
    frame = tinviz.render(volume, {"render": {"width": 512, "height": 512}})
    rgb = frame.combined                                 # (H, W, 3) float32, linear, 0..1

Scenes are the scene files of docs/scene-format.md, as dicts; every error the CLI would
report is raised as :class:`tinviz.Error` (a ``ValueError``) carrying the same one-line message.
The GIL is released while voxels are loaded, converted, pre-processed or rendered.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

# The OpenImageIO module (EXR, GIF, mosaic labels) sits beside _core; the library looks for it
# beside the executable (python3) unless told, so it is told here, where the user has not.
_OIIO_MODULE = Path(__file__).with_name("libtinviz_oiio.so")
if _OIIO_MODULE.exists():
    os.environ.setdefault("TINVIZ_OIIO_MODULE", str(_OIIO_MODULE))

from . import _core  # noqa: E402  (after the environment is set)

__all__ = [
    "Error", "MAX_CHANNELS", "Volume", "Scene", "Frame", "Renderer", "CameraPath",
    "load", "demo", "render", "preprocess", "histogram", "animate", "turntable", "fly_through",
]

#: Raised for bad input and failed I/O: one line naming the field or the file and the problem,
#: the same line ``tinviz`` prints. A subclass of ``ValueError``.
Error = _core.Error
Error.__module__ = "tinviz"

#: The most channels a volume may have (the kernels' limit, ``TZ_MAX_CHANNELS``).
MAX_CHANNELS: int = _core.MAX_CHANNELS

PathLike = Union[str, "os.PathLike[str]"]
Spacing = Tuple[float, float, float]
SceneLike = Union["Scene", Mapping[str, Any], PathLike, None]
PathSpec = Union["CameraPath", Mapping[str, Any], PathLike]


def _three_numbers(value: Any, field: str) -> Spacing:
    try:
        numbers = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        numbers = ()
    if len(numbers) != 3:
        raise Error(f"{field}: expected three numbers (x, y, z), got {value!r}")
    return numbers  # type: ignore[return-value]


def _json_default(value: Any) -> Any:
    """numpy scalars and arrays (what napari and scikit-image hand out) as plain JSON."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not a JSON value")


def _to_json(value: Any, field: str) -> str:
    try:
        return json.dumps(value, default=_json_default, allow_nan=False)
    except (TypeError, ValueError) as problem:
        raise Error(f"{field}: {problem}") from None


class Volume:
    """A multichannel volume: channels of uint8 or uint16 voxels with a spacing in µm.

    Make one with :func:`tinviz.load` (TIFF, ImageJ hyperstacks, OME-TIFF, section series),
    :meth:`Volume.from_numpy` or :func:`tinviz.demo`. A volume never changes once made
    (pre-processing returns a new one), so renderers can keep it uploaded between frames.

    Memory: the library keeps every channel as its own array of 16-bit (or 8-bit) voxels, so
    :meth:`from_numpy` always copies the samples once, straight from the array's strides
    (strided and non-contiguous views cost no extra copy). The other way costs nothing:
    :meth:`channel` is a read-only view of the volume's own voxels.
    """

    __slots__ = ("_impl",)

    def __init__(self, impl: "_core.Volume"):
        """Not for direct use: see :func:`tinviz.load` and :meth:`Volume.from_numpy`."""
        self._impl = impl

    @classmethod
    def from_numpy(cls, array: np.ndarray, spacing_um: Sequence[float],
                   names: Optional[Sequence[str]] = None) -> "Volume":
        """A volume from a ``(C, Z, Y, X)`` or ``(Z, Y, X)`` array (what tifffile returns).

        ``array``: uint8 or uint16 (kept as they are), or float32, mapped per channel exactly
        as the loader maps float32 files: ``stored = round((v - min) * 65535 / (max - min))``
        from the channel's own range (kept in :attr:`source_ranges`); NaN and infinity are
        refused. ``spacing_um``: the voxel spacing ``(x, y, z)`` in µm (napari's layer scale
        is ``(z, y, x)``: reverse it). ``names``: one per channel (default ``c0``, ``c1``...).
        Any layout works, views included; the samples are copied once (see the class notes).
        """
        if not isinstance(array, np.ndarray):
            array = np.asarray(array)
        spacing = _three_numbers(spacing_um, "spacing_um")
        if names is not None:
            if isinstance(names, str) or not all(isinstance(n, str) for n in names):
                raise Error(f"names: expected a list of strings, one per channel, got {names!r}")
            names = list(names)
        return cls(_core.Volume.from_numpy(array, spacing, names))

    @property
    def shape(self) -> Tuple[int, int, int, int]:
        """``(C, Z, Y, X)``, the order :meth:`from_numpy` takes."""
        x, y, z = self._impl.size
        return (self._impl.channel_count, z, y, x)

    @property
    def size(self) -> Tuple[int, int, int]:
        """Voxels along ``(x, y, z)``, the order of spacings and scene coordinates."""
        return tuple(self._impl.size)  # type: ignore[return-value]

    @property
    def spacing_um(self) -> Spacing:
        """Distance between voxel centres along ``(x, y, z)``, µm."""
        return tuple(self._impl.spacing_um)  # type: ignore[return-value]

    @property
    def dtype(self) -> str:
        """How the voxels are kept: ``"uint8"`` or ``"uint16"`` (float32 arrays become uint16)."""
        return self._impl.dtype

    @property
    def channel_count(self) -> int:
        return self._impl.channel_count

    @property
    def channel_names(self) -> list:
        return self._impl.channel_names

    @property
    def source_ranges(self) -> list:
        """Per channel: ``None``, or for mapped (float32, int16) channels ``{"type", "min", "max"}``:
        the values stored 0 and 65535 stand for."""
        return self._impl.source_ranges

    def info(self) -> dict:
        """What ``tinviz info --json`` prints: channels, size, dtype, spacing_um, inputs, statistics."""
        return self._impl.info()

    def channel(self, channel: int) -> np.ndarray:
        """Channel ``channel``'s voxels as a read-only ``(Z, Y, X)`` uint16 view (no copy)."""
        return self._impl.channel(int(channel))

    def to_numpy(self) -> np.ndarray:
        """All channels as one ``(C, Z, Y, X)`` array of :attr:`dtype` (a copy)."""
        return np.stack([self.channel(c) for c in range(self.channel_count)]).astype(self.dtype, copy=False)

    def __repr__(self) -> str:
        x, y, z = self.size
        sx, sy, sz = self.spacing_um
        return (f"<tinviz.Volume {self.channel_count} channel(s) {self.channel_names} of {x}x{y}x{z} "
                f"{self.dtype}, spacing {sx:g}x{sy:g}x{sz:g} µm>")


def load(paths: Union[PathLike, Iterable[PathLike]], spacing: Optional[Sequence[float]] = None) -> Volume:
    """Loads one or more stacks as one volume, as ``tinviz render PATHS`` does.

    ``paths``: a file or a list of them (their channels in order): multi-page TIFF, ImageJ
    hyperstack, OME-TIFF, a folder or glob of numbered sections. ``spacing``: ``(x, y, z)`` µm,
    overriding what the files record (``--spacing``). Raises :class:`Error` naming the file.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    names = [os.fspath(p) for p in paths]
    return Volume(_core.Volume.load(names, None if spacing is None else _three_numbers(spacing, "spacing")))


def demo(spacing: Optional[Sequence[float]] = None) -> Volume:
    """The built-in synthetic three-channel specimen (``tinviz render --demo``)."""
    return Volume(_core.Volume.demo(None if spacing is None else _three_numbers(spacing, "spacing")))


class Scene:
    """A scene: everything that, with a volume, decides a frame (docs/scene-format.md).

    ``Scene(dict)`` takes the scene-file format as a dict, ``Scene.load(path)`` a scene file
    (what the viewer's "save scene" writes), ``Scene()`` the defaults (automatic windows and a
    camera that frames the volume). Validation is the CLI's: a bad field raises :class:`Error`
    with the CLI's message, e.g. ``scene: channels[0].window: ...``. Unset values get their
    defaults when the scene is resolved against a volume at render time.
    """

    __slots__ = ("_impl",)

    def __init__(self, settings: Optional[Mapping[str, Any]] = None):
        if settings is None:
            self._impl = _core.Scene()
        elif isinstance(settings, Scene):
            self._impl = settings._impl
        elif isinstance(settings, _core.Scene):
            self._impl = settings
        elif isinstance(settings, Mapping):
            self._impl = _core.Scene.parse(_to_json(dict(settings), "scene"), "scene")
        else:
            raise Error(f"scene: expected a dict in the scene-file format, got {type(settings).__name__}")

    @classmethod
    def load(cls, path: PathLike) -> "Scene":
        """A scene file; errors name the file and the field (or the line and column)."""
        return cls(_core.Scene.load(os.fspath(path)))

    @classmethod
    def from_json(cls, text: str, origin: str = "scene") -> "Scene":
        """A scene from JSON text; ``origin`` starts the error messages."""
        return cls(_core.Scene.parse(text, origin))

    def to_json(self, indent: int = 2) -> str:
        """The scene as a scene file (unset values left out)."""
        return self._impl.to_json(indent)

    def to_dict(self) -> dict:
        """The scene as a dict in the scene-file format; ``Scene(s.to_dict()) == s``."""
        return json.loads(self._impl.to_json(-1))

    def save(self, path: PathLike) -> None:
        """Writes the scene file (loads with ``tinviz render --scene`` and :meth:`load`)."""
        Path(path).write_text(self.to_json() + "\n")

    def check(self, volume: Volume) -> None:
        """Raises :class:`Error` if the scene does not fit ``volume`` (what render would refuse)."""
        self._impl.check(volume._impl)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Scene) and self._impl == other._impl

    def __repr__(self) -> str:
        return f"tinviz.Scene({self.to_dict()!r})"


def _scene_for(volume: Volume, scene: SceneLike) -> "_core.Scene":
    if scene is None:
        return _core.Scene.starting(volume._impl)
    if isinstance(scene, (str, os.PathLike)):
        return Scene.load(scene)._impl
    return Scene(scene)._impl


class CameraPath:
    """A key-frame camera path for :func:`animate` (docs/animation.md).

    ``CameraPath.load(file)`` or ``CameraPath(dict)`` take the path-file format (what the
    viewer's "download path" writes); :func:`turntable` and :func:`fly_through` make the
    generated paths of ``tinviz animate --turntable`` and ``--fly-through``.
    """

    __slots__ = ("_impl", "_source")

    def __init__(self, key_frames: Mapping[str, Any]):
        if isinstance(key_frames, _core.CameraPath):
            self._impl, self._source = key_frames, "path"
        elif isinstance(key_frames, Mapping):
            self._impl, self._source = _core.CameraPath.parse(_to_json(dict(key_frames), "path"), "path"), "path"
        else:
            raise Error(f"path: expected a dict in the path-file format, got {type(key_frames).__name__}")

    @classmethod
    def load(cls, path: PathLike) -> "CameraPath":
        made = cls(_core.CameraPath.load(os.fspath(path)))
        made._source = os.fspath(path)
        return made

    @property
    def frame_count(self) -> int:
        return self._impl.frame_count


def turntable(volume: Volume, frames: int, elevation: float = 20.0,
              axis: Sequence[float] = (0.0, -1.0, 0.0)) -> CameraPath:
    """``frames`` frames orbiting the volume (``tinviz animate --turntable N``): the whole box
    in a 30° field of view, ``elevation`` degrees above the plane normal to ``axis``."""
    return CameraPath(_core.CameraPath.turntable(volume._impl, int(frames), float(elevation),
                                                 _three_numbers(axis, "axis")))


def fly_through(points: Sequence[Sequence[float]], frames: int = 120, fov_deg: float = 60.0) -> CameraPath:
    """A flight through ``points`` (µm) at constant speed (``tinviz animate --fly-through``)."""
    return CameraPath(_core.CameraPath.fly_through([_three_numbers(p, "points") for p in points], int(frames),
                                                   float(fov_deg)))


def _path_for(path: PathSpec) -> CameraPath:
    if isinstance(path, CameraPath):
        return path
    if isinstance(path, (str, os.PathLike)):
        return CameraPath.load(path)
    return CameraPath(path)


class Frame:
    """One rendered frame: an image per channel and the combined image.

    ``channels[i]`` and ``combined`` are ``(H, W, 3)`` float32 arrays, linear RGB in 0..1
    (row 0 at the top), viewing the frame's own memory (no copy; they keep the frame alive).
    :meth:`to_uint8` gives the 8-bit pixels ``tinviz render`` writes to PNG.
    """

    __slots__ = ("_impl",)

    def __init__(self, impl: "_core.Frame"):
        self._impl = impl

    @property
    def channels(self) -> list:
        """One ``(H, W, 3)`` float32 image per channel."""
        return self._impl.channels

    @property
    def combined(self) -> np.ndarray:
        """The combined image, merged voxel by voxel: ``(H, W, 3)`` float32."""
        return self._impl.combined

    @property
    def channel_names(self) -> list:
        return self._impl.channel_names

    @property
    def frame_ms(self) -> float:
        """How long the backend took for the frame, ms."""
        return self._impl.frame_ms

    @property
    def backend(self) -> str:
        """Which backend and device rendered it."""
        return self._impl.backend

    def to_uint8(self, channel: Optional[int] = None) -> np.ndarray:
        """The combined image (or channel ``channel``'s) as ``(H, W, 3)`` uint8, exactly the
        pixels of ``tinviz render``'s PNG files."""
        return self._impl.to_uint8(channel)

    def mosaic(self) -> np.ndarray:
        """All views side by side and labelled, as ``mosaic.png``: ``(H', W', 3)`` float32."""
        return self._impl.mosaic()

    def __repr__(self) -> str:
        h, w, _ = self.combined.shape
        return f"<tinviz.Frame {len(self.channels)} channel(s) at {w}x{h}, {self.frame_ms:.1f} ms, {self.backend}>"


class Renderer:
    """A render backend, kept warm between calls.

    ``backend``: ``"opencl"`` (the kernels, the default; on PoCL without a GPU) or
    ``"reference"`` (the scalar reference caster). ``device``: as ``tinviz --device`` takes it
    (``None``: the first GPU, else the first CPU; ``"cpu"``, ``"gpu"``, an index or part of a
    name; ``tinviz devices`` lists them). ``device_budget_mib``: device memory the volume may
    take (``None``: all of the device's). A volume over it renders level 0 through a cache of
    its bricks on the device, the pyramid level that fits standing in where a brick is not
    resident (``brick_cache=False``: all from the level that fits), as ``tinviz render
    --device-budget`` does, and :attr:`Frame.backend` says which.

    The renderer keeps a copy of the last volume it rendered, uploaded and pre-processed, so
    further frames of the same volume pay only for the scene; rendering another volume
    replaces it. A Renderer may be shared between threads (one frame at a time).
    """

    def __init__(self, backend: str = "opencl", device: Optional[str] = None, ray_kernel: str = "auto",
                 device_budget_mib: Optional[float] = None, brick_cache: bool = True):
        budget = 0.0
        if device_budget_mib is not None:
            budget = float(device_budget_mib)
            if not (1.0 <= budget <= 1e9):
                raise ValueError(f"device_budget_mib {device_budget_mib!r}: expected MiB from 1 to 1e9, or None")
        if not isinstance(brick_cache, bool):
            raise ValueError(f"brick_cache {brick_cache!r}: expected True or False")
        self._impl = _core.Renderer(str(backend), "" if device is None else str(device), str(ray_kernel), budget,
                                    brick_cache)

    def render(self, volume: Volume, scene: SceneLike = None) -> Frame:
        """Renders one frame of ``volume`` as ``scene`` says (a :class:`Scene`, a dict in the
        scene-file format, a scene file's path, or ``None`` for the defaults). The GIL is
        released meanwhile. Raises :class:`Error` for a scene that does not fit the volume."""
        return Frame(self._impl.render(volume._impl, _scene_for(volume, scene)))

    def preprocess(self, volume: Volume, steps: Sequence[Mapping[str, Any]], channel: Optional[int] = None) -> Volume:
        """A new volume with ``steps`` applied to every channel (or to ``channel`` only), as
        ``tinviz preprocess`` does; ``volume`` is left as it is. ``steps`` are a scene's
        ``preprocess`` entries: ``[{"median": 3}, {"median3d": 3}, {"stretch": [0.5, 99.8]},
        {"equalize": True}, {"threshold": 120}]``, applied in the order given."""
        if isinstance(steps, Mapping):
            steps = [steps]
        return Volume(self._impl.preprocess(volume._impl, _to_json(list(steps), "preprocess: steps"),
                                            None if channel is None else int(channel)))

    def histogram(self, volume: Volume, channel: int) -> np.ndarray:
        """Channel ``channel``'s full-depth histogram: 256 (uint8) or 65536 (uint16) uint64 bins."""
        return _core.histogram(volume._impl, int(channel))

    def animate(self, volume: Volume, scene: SceneLike, path: PathSpec, out_dir: PathLike,
                frames: Union[None, range, Tuple[int, int], str] = None, views: str = "combined",
                overview: bool = False, progress: Optional[Callable[[int, int, int], Any]] = None,
                movie: Optional[PathLike] = None, fps: float = 12, mirrored: bool = False) -> dict:
        """Renders a camera path into ``out_dir`` as ``tinviz animate`` does: frame-NNNNN.png
        (``views="combined"`` or ``"mosaic"``), or combined/, mosaic/, channel-<i>/ with
        ``views="all"``.

        Resumable like the CLI: a frame whose files all exist is skipped, files appear whole
        (written aside and renamed), so calling again after an interruption (Ctrl-C, an
        exception from ``progress``) renders only what is missing. ``frames``: only frames
        A..B-1 (``range(A, B)``, ``(A, B)`` or ``"A:B"``) for splitting the work.
        ``progress(done, total, frame)`` is called after each frame written (it must not use
        this renderer).

        ``movie``: also encode the frames (the combined ones, or the mosaics) at ``fps``, as
        ``tinviz animate --movie``: a path ending ``.mp4`` (ffmpeg) or ``.gif`` (an animated GIF,
        needs nothing else). Its name, folder and encoder are checked before any frame is
        rendered; it is written once every frame of the path exists (after the last part of a
        split run). ``mirrored``: each frame flipped left to right, as napari's default
        orientation shows tinviz's view (the napari widget's frames).

        Returns ``{"rendered": [frame numbers], "skipped": n, "frame_count": n, "movie": path or None}``.
        """
        camera_path = _path_for(path)
        if frames is None:
            span = ""
        elif isinstance(frames, range):
            if frames.step != 1:
                raise Error(f"frames {frames}: only consecutive frames (step 1)")
            span = f"{frames.start}:{frames.stop}"
        elif isinstance(frames, str):
            span = frames
        else:
            first, end = frames
            span = f"{int(first)}:{int(end)}"
        return self._impl.animate(volume._impl, _scene_for(volume, scene), camera_path._impl, camera_path._source,
                                  os.fspath(out_dir), span, str(views), bool(overview), bool(mirrored), progress,
                                  "" if movie is None else os.fspath(movie), float(fps))

    def __repr__(self) -> str:
        return f"<tinviz.Renderer {self._impl.describe()}>"


_renderers: dict = {}


def _renderer(backend: str, device: Optional[str]) -> Renderer:
    key = (backend, device)
    if key not in _renderers:
        _renderers[key] = Renderer(backend, device)
    return _renderers[key]


def render(volume: Volume, scene: SceneLike = None, backend: str = "opencl", device: Optional[str] = None) -> Frame:
    """Renders one frame: ``tinviz render`` in a call.

    ``volume``: from :func:`load`, :meth:`Volume.from_numpy` or :func:`demo`. ``scene``: a
    :class:`Scene`, a dict in the scene-file format (docs/scene-format.md), e.g.
    ``{"channels": [{"color": [0, 1, 0], "window": [100, 3000]}], "camera": {"eye": [...]},
    "render": {"width": 512, "height": 512}}``, a scene file's path, or ``None`` for all
    defaults. Returns a :class:`Frame`: ``frame.channels[i]`` and ``frame.combined`` are
    ``(H, W, 3)`` float32 arrays, ``frame.to_uint8()`` the PNG pixels. Uses one warm
    :class:`Renderer` per backend and device, kept between calls. Raises :class:`Error` with
    the CLI's message for a bad scene.
    """
    return _renderer(backend, device).render(volume, scene)


def preprocess(volume: Volume, steps: Sequence[Mapping[str, Any]], channel: Optional[int] = None,
               backend: str = "opencl", device: Optional[str] = None) -> Volume:
    """:meth:`Renderer.preprocess` on the shared renderer of ``backend`` and ``device``."""
    return _renderer(backend, device).preprocess(volume, steps, channel)


def histogram(volume: Volume, channel: int) -> np.ndarray:
    """Channel ``channel``'s full-depth histogram: 256 (uint8) or 65536 (uint16) uint64 bins."""
    return _core.histogram(volume._impl, int(channel))


def animate(volume: Volume, scene: SceneLike, path: PathSpec, out_dir: PathLike,
            frames: Union[None, range, Tuple[int, int], str] = None, views: str = "combined",
            overview: bool = False, progress: Optional[Callable[[int, int, int], Any]] = None,
            movie: Optional[PathLike] = None, fps: float = 12, mirrored: bool = False,
            backend: str = "opencl", device: Optional[str] = None) -> dict:
    """:meth:`Renderer.animate` on a fresh renderer of ``backend`` and ``device``: a camera path
    (a :class:`CameraPath`, a path file, a dict, or :func:`turntable` / :func:`fly_through`)
    rendered into ``out_dir``, resumable as ``tinviz animate``, and with ``movie`` (NAME.mp4
    or NAME.gif) encoded as ``tinviz animate --movie``."""
    return Renderer(backend, device).animate(volume, scene, path, out_dir, frames, views, overview, progress,
                                             movie, fps, mirrored)
