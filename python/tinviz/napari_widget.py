"""napari dock widget: the selected image layers rendered by tinviz (docs/python.md, "napari").

The layers are the channels: one 3-D layer per channel (what ``add_image(..., channel_axis=...)``
makes of a multichannel stack), or one 4-D layer read as (C, Z, Y, X). Their scale is the
spacing, their contrast limits the windows, their colormaps the colours, and napari's 3-D camera
becomes the tinviz camera. "Render" adds the combined image as a 2-D RGB layer; "Turntable" and
"Fly-through" write the frames of ``tinviz animate`` and a movie, headless, as napari shows the
volume (flipped left to right under napari's default orientation, as the Render layer is). The
pieces that do not need Qt (:func:`volume_from_layers`, :func:`scene_from_layers`,
:func:`camera_from_napari`, :func:`path_from_key_frames`) are functions, so that scripts and
tests can use them without the widget.
"""
from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Any, Callable, Optional, Sequence, Tuple

import numpy as np

import tinviz


def _image_layers(layers: Sequence[Any]) -> list:
    images = [layer for layer in layers if type(layer).__name__ == "Image"]
    if not images:
        raise tinviz.Error("layers: select one or more image layers (one per channel)")
    return images


def _is_stack(layer: Any) -> bool:
    """A 4-D greyscale layer: a whole multichannel stack, (C, Z, Y, X)."""
    return np.ndim(layer.data) == 4 and not getattr(layer, "rgb", False)


def _channel_layers(layers: Sequence[Any]) -> list:
    """The image layers, checked: 3-D greyscale layers (one per channel), or one 4-D layer."""
    images = _image_layers(layers)
    stacks = [layer for layer in images if _is_stack(layer)]
    if stacks and len(images) > 1:
        raise tinviz.Error(f"layers: {stacks[0].name} is 4-D, a whole (C, Z, Y, X) stack; select it alone, "
                           "or add it with channel_axis so that each channel is a layer")
    if stacks:
        count = np.shape(stacks[0].data)[0]
        if count > tinviz.MAX_CHANNELS:
            raise tinviz.Error(f"layers: {stacks[0].name} is 4-D, read as (C, Z, Y, X), and has {count} channels "
                               f"along its first axis; tinviz renders at most {tinviz.MAX_CHANNELS} (a time series? "
                               "select one time point)")
        return images
    for layer in images:
        if np.ndim(layer.data) != 3 or getattr(layer, "rgb", False):
            raise tinviz.Error(f"layers: {layer.name} is not a 3-D (Z, Y, X) greyscale layer nor a 4-D (C, Z, Y, X) "
                               "one; add multichannel stacks with channel_axis so that each channel is a layer")
    return images


def _spatial(values: Sequence[float]) -> Tuple[float, float, float]:
    """The (z, y, x) entries of a layer's scale or translate: the last three (a 4-D stack's
    first entry is its channel axis)."""
    z, y, x = (float(v) for v in tuple(values)[-3:])
    return z, y, x


def volume_from_layers(layers: Sequence[Any]) -> tinviz.Volume:
    """The image layers as one volume: each a 3-D (Z, Y, X) channel, all of one shape, dtype
    and scale; or a single 4-D layer, its first axis the channels (napari's (C, Z, Y, X) for an
    unsplit stack). The scale (z, y, x) is the spacing in µm."""
    images = _channel_layers(layers)
    if _is_stack(images[0]):
        (stack_layer,) = images
        z, y, x = _spatial(stack_layer.scale)
        return tinviz.Volume.from_numpy(np.asarray(stack_layer.data), spacing_um=(x, y, z),
                                        names=_stack_channel_names(stack_layer))
    shapes = {np.shape(layer.data) for layer in images}
    scales = {tuple(float(s) for s in layer.scale) for layer in images}
    dtypes = {np.asarray(layer.data[:1]).dtype for layer in images}
    if len(shapes) != 1 or len(scales) != 1 or len(dtypes) != 1:
        raise tinviz.Error("layers: the selected layers differ in shape, scale or dtype; a volume's channels share them")
    z, y, x = scales.pop()
    stack = np.stack([np.asarray(layer.data) for layer in images])
    return tinviz.Volume.from_numpy(stack, spacing_um=(x, y, z), names=[layer.name for layer in images])


def _stack_channel_names(layer: Any) -> list:
    """A 4-D layer's channels named as napari's Split Stack names the layers it makes."""
    return [f"{layer.name} layer {i}" for i in range(np.shape(layer.data)[0])]


def _stack_channel_colours(layer: Any) -> list:
    """A 4-D layer's channel colours: its one colormap would paint every channel alike, so
    each gets the colormap ``add_image(..., channel_axis=0)`` gives it by default (magenta and
    green for two, cyan, magenta, yellow, blue, green, red in turn for more); a single channel
    keeps the layer's own."""
    from napari.utils.colormaps import ensure_colormap
    from napari.utils.colormaps.colormap_utils import CMYBGR, MAGENTA_GREEN

    count = np.shape(layer.data)[0]
    if count == 1:
        return [_top_colour(layer.colormap)]
    names = MAGENTA_GREEN if count == 2 else [CMYBGR[i % len(CMYBGR)] for i in range(count)]
    return [_top_colour(ensure_colormap(name)) for name in names]


def _top_colour(colormap: Any) -> list:
    colour = np.asarray(colormap.colors, float)[-1][:3]
    return [float(min(max(c, 0.0), 1.0)) for c in colour]


def _stored(value: float, source: Optional[dict]) -> float:
    """A data value of the layer as the volume stores it (float32 channels are mapped)."""
    if source is None:
        return float(value)
    span = source["max"] - source["min"]
    return 0.0 if span <= 0 else (float(value) - source["min"]) * 65535.0 / span


# Where napari's 3-D view is orthographic (its default), a perspective camera this narrow and
# correspondingly far away stands in for it: the near and far faces of a box a few hundred
# pixels wide then differ by a few pixels.
ORTHOGRAPHIC_STAND_IN_FOV_DEG = 5.0


def camera_from_napari(camera: Any, volume: tinviz.Volume, width: int, height: int,
                       translate: Sequence[float] = (0, 0, 0), canvas_height: Optional[int] = None) -> dict:
    """napari's 3-D camera as a scene's ``camera``.

    napari's world is (z, y, x) in scaled units, tinviz's (x, y, z) in µm from the first
    voxel, so every vector is reversed (and the layer's ``translate`` taken off the centre).
    napari's zoom is canvas pixels per world unit; the eye is put where a perspective camera of
    napari's field of view (:data:`ORTHOGRAPHIC_STAND_IN_FOV_DEG` where napari is orthographic)
    shows the plane through the centre at that scale over ``height`` pixels; with
    ``canvas_height`` (napari's canvas, in pixels) at the scale that shows what the canvas shows
    over ``height`` pixels instead.

    Reversing the axes is a reflection: a view that is right-handed in napari's (z, y, x) order
    (napari's default orientation) is the mirror image of tinviz's, which is right-handed in
    (x, y, z). :func:`mirrors_napari` says when; the widget then flips its image left to right.
    """
    centre = [c - t for c, t in zip(camera.center, _spatial(translate))][::-1]
    forward = np.asarray(camera.view_direction, float)[::-1]
    up = np.asarray(camera.up_direction, float)[::-1]
    fov = float(camera.perspective) if camera.perspective and camera.perspective > 0 else ORTHOGRAPHIC_STAND_IN_FOV_DEG
    zoom = float(camera.zoom) * (height / canvas_height if canvas_height else 1.0)
    distance = height / (2 * zoom * math.tan(math.radians(fov) / 2))
    eye = np.asarray(centre) - distance * forward / np.linalg.norm(forward)
    return {"eye": eye.tolist(), "look_at": list(centre), "up": up.tolist(), "fov_deg": fov}


def mirrors_napari(camera: Any) -> bool:
    """Whether tinviz's image of :func:`camera_from_napari`'s camera is napari's mirrored: when
    napari's orientation is right-handed in its (z, y, x) order, i.e. left-handed in (x, y, z)."""
    return str(getattr(camera, "handedness", "right")).lower().endswith("right")


def scene_from_layers(layers: Sequence[Any], volume: tinviz.Volume, width: int = 512, height: int = 512,
                      camera: Optional[Any] = None, canvas_height: Optional[int] = None) -> tinviz.Scene:
    """A scene from the layers' contrast limits (windows), colormaps (the colour at the top
    of each map) and visibility, and napari's camera when given."""
    images = _channel_layers(layers)
    if _is_stack(images[0]):
        # One layer, one set of contrast limits: napari shows every channel through them.
        (stack_layer,) = images
        lo, hi = (float(v) for v in stack_layer.contrast_limits)
        per_channel = [(name, colour, lo, hi, stack_layer.visible) for name, colour in
                       zip(_stack_channel_names(stack_layer), _stack_channel_colours(stack_layer))]
    else:
        per_channel = [(layer.name, _top_colour(layer.colormap), *(float(v) for v in layer.contrast_limits),
                        layer.visible) for layer in images]
    channels = []
    for (name, colour, lo, hi, visible), source in zip(per_channel, volume.source_ranges):
        channels.append({
            "name": name,
            "color": colour,
            "window": [_stored(lo, source), _stored(hi, source)],
            "visible": bool(visible),
        })
    settings: dict = {"channels": channels, "render": {"width": int(width), "height": int(height)}}
    if camera is not None:
        settings["camera"] = camera_from_napari(camera, volume, width, height, images[0].translate, canvas_height)
    return tinviz.Scene(settings)


# Marks the layers the widget adds (in their metadata), so they are never taken for channels.
_OUTPUT_KEY = "tinviz_render"


def path_from_key_frames(key_frames: Sequence[Any], volume: tinviz.Volume, width: int, height: int,
                         translate: Sequence[float] = (0, 0, 0),
                         canvas_height: Optional[int] = None) -> tinviz.CameraPath:
    """napari-animation's key frames as a tinviz camera path: each key frame's camera (its
    ``viewer_state.camera``) through :func:`camera_from_napari`, at the frame its ``steps``
    put it (the first at 0, each later one ``steps`` after the one before). tinviz interpolates
    between them with its own spline (docs/animation.md), not napari-animation's."""
    from napari.components import Camera

    if len(key_frames) < 2:
        raise tinviz.Error(f"key frames: a fly-through needs at least 2, got {len(key_frames)}")
    frames, frame = [], 0
    for index, key in enumerate(key_frames):
        frame += int(key.steps) if index > 0 else 0
        camera = camera_from_napari(Camera(**key.viewer_state.camera), volume, width, height, translate,
                                    canvas_height)
        frames.append({"frame": frame, **camera})
    return tinviz.CameraPath({"keyframes": frames})


def _qt_widget_base():
    from qtpy.QtWidgets import QWidget
    return QWidget


# The movie formats the widget offers: an mp4 needs ffmpeg, a GIF nothing else.
MOVIE_FORMATS = ("mp4", "gif", "none")


class TinvizWidget(_qt_widget_base()):  # type: ignore[misc]
    """The dock widget: Render (a 2-D layer of the combined image), Turntable and Fly-through
    (frames and a movie on disk: ``<folder>/turntable/frame-NNNNN.png`` and
    ``<folder>/turntable.mp4``, ``<folder>/fly-through/`` and ``<folder>/fly-through.mp4``)."""

    def __init__(self, napari_viewer: Any, backend: str = "opencl"):
        from qtpy.QtWidgets import QComboBox, QFormLayout, QLabel, QLineEdit, QPushButton, QSpinBox

        super().__init__()
        self.viewer = napari_viewer
        self._backend = backend
        self.renderer = tinviz.Renderer(backend)
        self._volume_key: Optional[Tuple] = None
        self._volume: Optional[tinviz.Volume] = None
        layout = QFormLayout(self)
        self.width_box, self.height_box = QSpinBox(), QSpinBox()
        for box in (self.width_box, self.height_box):
            box.setRange(16, 4096)
            box.setValue(512)
        # Device memory the volume may take (0: all of the device's): a stack over it renders
        # through a cache of its bricks, the finest pyramid level that fits standing in where a
        # brick is not resident (tinviz render --device-budget).
        self.budget_box = QSpinBox()
        self.budget_box.setRange(0, 1_000_000)
        self.budget_box.setSuffix(" MiB")
        self.budget_box.setSpecialValueText("all of the device")
        self.budget_box.valueChanged.connect(lambda _: self._use_budget())
        self.frames_box = QSpinBox()
        self.frames_box.setRange(2, 3600)
        self.frames_box.setValue(36)
        self.out_dir = QLineEdit(str(Path.home() / "tinviz-animations"))
        self.movie_box = QComboBox()
        self.movie_box.addItems(MOVIE_FORMATS)
        # Without ffmpeg an mp4 would be refused; a GIF is always possible.
        self.movie_box.setCurrentText("mp4" if shutil.which("ffmpeg") else "gif")
        self.status = QLabel("")
        self.render_button, self.turntable_button = QPushButton("Render"), QPushButton("Turntable")
        self.fly_button = QPushButton("Fly-through (napari-animation key frames)")
        # Qt passes the button's checked state; the slots take no arguments from it.
        self.render_button.clicked.connect(lambda: self.render())
        self.turntable_button.clicked.connect(lambda: self.turntable())
        self.fly_button.clicked.connect(lambda: self.fly_through())
        layout.addRow("width", self.width_box)
        layout.addRow("height", self.height_box)
        layout.addRow("device budget", self.budget_box)
        layout.addRow(self.render_button)
        layout.addRow("frames", self.frames_box)
        layout.addRow("folder", self.out_dir)
        layout.addRow("movie", self.movie_box)
        layout.addRow(self.turntable_button)
        layout.addRow(self.fly_button)
        layout.addRow(self.status)

    def _use_budget(self) -> None:
        """A new renderer for the budget box's value: the old one's upload was sized for the old."""
        budget = self.budget_box.value()
        self.renderer = tinviz.Renderer(self._backend, device_budget_mib=budget if budget > 0 else None)

    def selected_layers(self) -> list:
        """The channels, in the layer list's order: the selected image layers when two or more
        are selected, else every image layer (napari selects just the last layer it added, so
        one selected layer is no choice; hide a layer to leave it out). Never the widget's own
        output."""
        channels = [layer for layer in self.viewer.layers
                    if type(layer).__name__ == "Image" and _OUTPUT_KEY not in layer.metadata]
        selected = [layer for layer in channels if layer in self.viewer.layers.selection]
        return selected if len(selected) >= 2 else channels

    def volume(self, layers: Sequence[Any]) -> tinviz.Volume:
        """The layers' volume, made again only when their data changed."""
        key = tuple((id(layer.data), np.shape(layer.data), tuple(layer.scale)) for layer in layers)
        if key != self._volume_key:
            self._volume, self._volume_key = volume_from_layers(layers), key
        return self._volume  # type: ignore[return-value]

    def scene(self) -> Tuple[tinviz.Volume, tinviz.Scene]:
        layers = self.selected_layers()
        volume = self.volume(layers)
        camera = self.viewer.camera if self.viewer.dims.ndisplay == 3 else None
        # The render frames what the canvas shows, whatever its size.
        canvas_height = self.viewer.window._qt_viewer.canvas.size[0] if camera is not None else None
        return volume, scene_from_layers(layers, volume, self.width_box.value(), self.height_box.value(), camera,
                                         canvas_height)

    def _report(self, action: Callable[[], Any]) -> Any:
        """Runs ``action``; a refusal goes to the status line as well as to the caller."""
        try:
            return action()
        except tinviz.Error as problem:
            self.status.setText(str(problem))
            raise

    def render(self) -> Any:
        """Renders the layers with napari's camera; adds (or updates) the layer "tinviz"."""
        volume, scene = self._report(self.scene)
        frame = self._report(lambda: self.renderer.render(volume, scene))
        image = np.clip(frame.combined, 0, 1)
        if self.viewer.dims.ndisplay == 3 and mirrors_napari(self.viewer.camera):
            image = image[:, ::-1]  # as napari shows the volume (see camera_from_napari)
        # Where the stack was over the budget: "…, from pyramid level 1 (too large for the device)",
        # or "…, full resolution from a brick cache (…; too large for the device)".
        found = [i for i in (frame.backend.find("from pyramid level"), frame.backend.find("full resolution from a brick cache"))
                 if i >= 0]
        scale = frame.backend[min(found):] if found else ""
        self.status.setText(f"{frame.frame_ms:.0f} ms" + (f", {scale}" if scale else ""))
        for layer in self.viewer.layers:
            if layer.metadata.get(_OUTPUT_KEY) == id(self):
                layer.data = image
                return layer
        return self.viewer.add_image(image, name="tinviz", rgb=True, metadata={_OUTPUT_KEY: id(self)})

    def turntable(self) -> dict:
        """Writes a turntable of the layers into ``<folder>/turntable/`` and its movie beside
        it, resumable (tinviz animate); the frames as napari's orientation shows the volume."""
        volume, scene = self._report(self.scene)
        path = self._report(lambda: tinviz.turntable(volume, self.frames_box.value()))
        return self._animate(volume, scene, path, "turntable", mirrors_napari(self.viewer.camera))

    def fly_through(self, animation: Optional[Any] = None) -> dict:
        """Writes the fly-through through napari-animation's key frames into
        ``<folder>/fly-through/`` and its movie beside it (resumable): those of ``animation``,
        else of the napari-animation widget docked in the viewer. Each frame is flipped as the
        key frames' orientation makes napari show the volume (see camera_from_napari)."""
        def plan():
            key_frames = animation.key_frames if animation is not None else self._docked_key_frames()
            layers = self.selected_layers()
            volume = self.volume(layers)
            scene = scene_from_layers(layers, volume, self.width_box.value(), self.height_box.value())
            path = path_from_key_frames(key_frames, volume, self.width_box.value(), self.height_box.value(),
                                        layers[0].translate, self.viewer.window._qt_viewer.canvas.size[0])
            return volume, scene, path, key_frames_mirror_napari(key_frames)

        volume, scene, path, mirrored = self._report(plan)
        return self._animate(volume, scene, path, "fly-through", mirrored)

    def _docked_key_frames(self) -> Sequence[Any]:
        window = self.viewer.window
        # napari 0.6+ lists the docked widgets themselves; older ones only their dock wrappers.
        widgets = (window.dock_widgets.values() if hasattr(window, "dock_widgets")
                   else [w.widget() for w in window._dock_widgets.values()])
        docked = [w for w in widgets if hasattr(w, "animation")]
        if not docked:
            raise tinviz.Error("fly-through: no napari-animation key frames (dock its Wizard widget, "
                               "capture two or more key frames)")
        return docked[0].animation.key_frames

    def _animate(self, volume: tinviz.Volume, scene: tinviz.Scene, path: tinviz.CameraPath, name: str,
                 mirrored: bool) -> dict:
        """Renders ``path`` into ``<folder>/<name>/`` and, unless the movie choice is "none",
        encodes ``<folder>/<name>.<format>``. The folder is made here (its parent must exist)
        and taken away again, while still empty, when the animation is refused."""
        folder = Path(self.out_dir.text()).expanduser()
        movie_format = self.movie_box.currentText()
        movie = None if movie_format == "none" else folder / f"{name}.{movie_format}"
        made = not folder.exists()
        try:
            folder.mkdir(exist_ok=True)
        except OSError as problem:
            self.status.setText(f"folder: {folder}: {problem.strerror}")
            raise tinviz.Error(f"folder: {folder}: {problem.strerror}") from problem
        try:
            answer = self._report(lambda: self.renderer.animate(volume, scene, path, folder / name, movie=movie,
                                                                mirrored=mirrored))
        except tinviz.Error:
            if made and not any(folder.iterdir()):
                folder.rmdir()
            raise
        written = f"{len(answer['rendered'])} frames written, {answer['skipped']} there already"
        self.status.setText(written + (f"; movie {movie.name}" if movie else ""))
        return answer


def key_frames_mirror_napari(key_frames: Sequence[Any]) -> bool:
    """Whether tinviz's frames of these napari-animation key frames are napari's mirrored
    (:func:`mirrors_napari` of their cameras), which must agree: a fly-through is flipped
    throughout or not at all."""
    from napari.components import Camera

    mirrored = {mirrors_napari(Camera(**key.viewer_state.camera)) for key in key_frames}
    if len(mirrored) != 1:
        raise tinviz.Error("key frames: some were captured in napari's default orientation and some in a mirrored "
                           "one; capture them all in one orientation")
    return mirrored.pop()
