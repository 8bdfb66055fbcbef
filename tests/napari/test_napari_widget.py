"""The napari dock widget, headless (QT_QPA_PLATFORM=offscreen): the scene it builds from
layers, its render against the CLI's, and its camera against napari's own 3-D view."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import tinviz
from tinviz.napari_widget import (TinvizWidget, camera_from_napari, mirrors_napari, scene_from_layers,
                                  volume_from_layers)

sys.path.insert(0, str(Path(__file__).parents[1] / "python"))
from conftest import read_png, write_hyperstack  # noqa: E402  (the Python module's test helpers)

CLI = os.environ.get("TINVIZ_CLI", "")


def cells(z=16, y=40, x=48):
    """Two channels: a bright box (channel 0) and a bright ball (channel 1) on faint noise."""
    rng = np.random.default_rng(5)
    zz, yy, xx = np.meshgrid(np.arange(z), np.arange(y), np.arange(x), indexing="ij")
    box = (xx > 10) & (xx < 30) & (yy > 8) & (yy < 24) & (zz > 3) & (zz < 12)
    ball = (xx - 32) ** 2 + (yy - 26) ** 2 + ((zz - 8) * 2) ** 2 < 64
    noise = rng.integers(0, 60, size=(2, z, y, x))
    return np.stack([noise[0] + 2000 * box, noise[1] + 1500 * ball]).astype(np.uint16)


def add_cells(viewer, stack):
    return viewer.add_image(stack, channel_axis=0, name=["box", "ball"], scale=(1.5, 0.5, 0.5),
                            contrast_limits=[[40, 1800], [30, 1400]], colormap=["green", "magenta"])


def test_the_widget_builds_the_scene_from_the_layers(make_napari_viewer):
    viewer = make_napari_viewer()
    stack = cells()
    layers = add_cells(viewer, stack)
    widget = TinvizWidget(viewer)
    other = viewer.add_image(np.zeros((16, 40, 48), np.uint16), name="other", scale=(1.5, 0.5, 0.5))
    assert widget.scene()[0].channel_names == ["box", "ball", "other"]  # one selected: all of them
    viewer.layers.selection = {layers[1], layers[0]}
    volume, scene = widget.scene()
    assert volume.channel_names == ["box", "ball"]  # in the layer list's order
    viewer.layers.remove(other)
    assert volume.spacing_um == (0.5, 0.5, 1.5)
    assert volume.shape == (2, 16, 40, 48)
    np.testing.assert_array_equal(volume.to_numpy(), stack)
    channels = scene.to_dict()["channels"]
    assert [c["window"] for c in channels] == [[40, 1800], [30, 1400]]
    assert [c["color"] for c in channels] == [[0, 1, 0], [1, 0, 1]]
    assert [c["name"] for c in channels] == ["box", "ball"]
    assert scene.to_dict()["camera"] == {}  # 2-D display: tinviz's own default camera
    layers[1].visible = False
    layers[1].contrast_limits = [100, 1000]
    ball = scene_from_layers(layers, volume).to_dict()["channels"][1]
    assert {key: ball[key] for key in ["name", "color", "window", "visible"]} == {
        "name": "ball", "color": [1, 0, 1], "window": [100, 1000], "visible": False}


def test_float_layers_get_their_windows_in_stored_values(make_napari_viewer):
    viewer = make_napari_viewer()
    data = np.linspace(-1, 3, 8 * 9 * 10, dtype=np.float32).reshape(8, 9, 10)
    layer = viewer.add_image(data, contrast_limits=[0, 2])
    volume = volume_from_layers([layer])
    window = scene_from_layers([layer], volume).to_dict()["channels"][0]["window"]
    assert window == pytest.approx([65535 * 1 / 4, 65535 * 3 / 4])


def test_bad_layer_choices_are_refused_with_a_message(make_napari_viewer):
    viewer = make_napari_viewer()
    a = viewer.add_image(np.zeros((4, 5, 6), np.uint8))
    b = viewer.add_image(np.zeros((4, 5, 7), np.uint8))
    with pytest.raises(tinviz.Error, match="^layers: the selected layers differ in shape, scale or dtype"):
        volume_from_layers([a, b])
    flat = viewer.add_image(np.zeros((5, 6), np.uint8))
    with pytest.raises(tinviz.Error, match="is not a 3-D"):
        volume_from_layers([flat])
    with pytest.raises(tinviz.Error, match="^layers: select one or more image layers"):
        volume_from_layers([])


def test_render_adds_the_combined_image_that_tinviz_render_makes(make_napari_viewer, tmp_path):
    if not CLI or not Path(CLI).exists():
        pytest.skip("TINVIZ_CLI does not name the built tinviz executable")
    viewer = make_napari_viewer()
    stack = cells()
    add_cells(viewer, stack)
    widget = TinvizWidget(viewer)
    widget.width_box.setValue(96)
    widget.height_box.setValue(80)
    layer = widget.render()
    assert layer.name == "tinviz" and layer.rgb and layer.data.shape == (80, 96, 3)
    assert layer.data.max() > 0.2
    _, scene = widget.scene()
    scene.save(tmp_path / "scene.json")
    write_hyperstack(tmp_path / "cells.tif", stack, (0.5, 0.5, 1.5))
    printed = subprocess.run([CLI, "render", str(tmp_path / "cells.tif"), "--scene", str(tmp_path / "scene.json"),
                              "-o", str(tmp_path / "out")], capture_output=True, text=True)
    assert printed.returncode == 0, printed.stderr
    png = read_png(tmp_path / "out" / "combined.png")
    ours = (np.clip(layer.data, 0, 1) * np.float32(255) + np.float32(0.5)).astype(np.uint8)
    np.testing.assert_array_equal(ours, png)
    assert widget.render() is layer  # a second render updates the layer


def bounding_box(image, level):
    bright = np.asarray(image, float)[..., :3].max(axis=2) > level
    rows, cols = np.nonzero(bright)
    return rows.min(), rows.max(), cols.min(), cols.max()


@pytest.mark.parametrize("orientation", [None, ("away", "down", "right")], ids=["napari-default", "right-handed-xyz"])
@pytest.mark.parametrize("angles", [(0, 0, 90), (0, 35, 70), (20, -40, 100)])
def test_the_camera_puts_the_volume_where_napari_shows_it(make_napari_viewer, qtbot, angles, orientation, tmp_path):
    viewer = make_napari_viewer(show=True)
    viewer.window._qt_window.resize(900, 700)
    qtbot.wait(300)  # the canvas settles at its size before napari fits the view to it
    stack = np.zeros((20, 40, 48), np.uint16)
    stack[4:16, 8:30, 10:40] = 1500   # a block: its silhouette is what is compared
    stack[2:6, 2:10, 38:46] = 3000    # and a brighter marker at one corner: the mirror shows
    layer = viewer.add_image(stack, scale=(1.5, 0.5, 0.5), contrast_limits=[0, 3000], rendering="mip")
    viewer.dims.ndisplay = 3
    qtbot.wait(300)
    viewer.reset_view()
    if orientation:
        viewer.camera.orientation = orientation
    viewer.camera.angles = angles
    viewer.camera.zoom = viewer.camera.zoom * 0.8
    qtbot.wait(200)
    shot = viewer.screenshot(canvas_only=True, flash=False)[..., :3]
    height, width = shot.shape[:2]
    volume = volume_from_layers([layer])
    camera = camera_from_napari(viewer.camera, volume, width, height, layer.translate)
    frame = tinviz.render(volume, {"camera": camera, "render": {"width": width, "height": height, "mode": "mip"},
                                   "channels": [{"window": [0, 3000], "color": [1, 1, 1]}]})
    ours = frame.to_uint8()
    assert mirrors_napari(viewer.camera) == (orientation is None)
    if mirrors_napari(viewer.camera):
        ours = ours[:, ::-1]
    from PIL import Image
    Image.fromarray(np.concatenate([shot, ours], axis=1)).save(tmp_path / "napari-vs-tinviz.png")
    # Qualitatively: the block and the marker at the same place on the canvas within a few
    # pixels (napari is orthographic, tinviz a narrow perspective).
    tolerance = 0.03 * max(width, height)
    for level, what in [(60, "block"), (200, "marker")]:
        napari_box, tinviz_box = bounding_box(shot, level), bounding_box(ours, level)
        assert np.abs(np.subtract(napari_box, tinviz_box)).max() <= tolerance, (what, napari_box, tinviz_box)


def test_the_npe2_manifest_names_the_widget():
    import npe2
    manifest = npe2.PluginManifest.from_file(Path(tinviz.__file__).with_name("napari.yaml"))
    (widget,) = manifest.contributions.widgets
    (command,) = [c for c in manifest.contributions.commands if c.id == widget.command]
    module, name = command.python_name.split(":")
    assert getattr(__import__(module, fromlist=[name]), name) is TinvizWidget


def test_turntable_writes_frames_and_resumes(make_napari_viewer, tmp_path):
    viewer = make_napari_viewer()
    add_cells(viewer, cells())
    widget = TinvizWidget(viewer)
    widget.width_box.setValue(32)
    widget.height_box.setValue(24)
    widget.frames_box.setValue(3)
    widget.out_dir.setText(str(tmp_path / "turn"))
    assert widget.turntable() == {"rendered": [0, 1, 2], "skipped": 0, "frame_count": 3}
    assert sorted(p.name for p in (tmp_path / "turn").iterdir()) == [f"frame-0000{n}.png" for n in range(3)]
    assert read_png(tmp_path / "turn" / "frame-00001.png").shape == (24, 32, 3)
    assert widget.turntable()["skipped"] == 3
    assert widget.status.text() == "0 frames written, 3 there already"


def test_napari_animation_key_frames_become_a_fly_through(make_napari_viewer, tmp_path):
    animation_module = pytest.importorskip("napari_animation")
    viewer = make_napari_viewer()
    layers = add_cells(viewer, cells())
    viewer.dims.ndisplay = 3
    animation = animation_module.Animation(viewer)
    cameras = []
    for angles, steps in [((0, 0, 90), 0), ((0, 30, 80), 4), ((10, 60, 70), 3)]:
        viewer.camera.angles = angles
        animation.capture_keyframe(steps=steps)
        cameras.append(camera_from_napari(viewer.camera, volume_from_layers(layers), 40, 32, layers[0].translate,
                                          viewer.window._qt_viewer.canvas.size[0]))
    widget = TinvizWidget(viewer)
    widget.width_box.setValue(40)
    widget.height_box.setValue(32)
    widget.out_dir.setText(str(tmp_path / "fly"))
    assert widget.fly_through(animation) == {"rendered": list(range(8)), "skipped": 0, "frame_count": 8}
    # At each key frame (0, 4, 7) the frame is tinviz's render of that key frame's camera.
    volume, scene = widget.volume(layers), scene_from_layers(layers, widget.volume(layers), 40, 32)
    for frame, camera in zip([0, 4, 7], cameras):
        expected = tinviz.render(volume, {**scene.to_dict(), "camera": camera}).to_uint8()
        assert expected.max() > 50  # the cells are in view, not an empty frame agreeing with another
        assert np.abs(read_png(tmp_path / "fly" / f"frame-0000{frame}.png").astype(int) - expected).max() <= 2
    assert widget.fly_through(animation)["skipped"] == 8
    with pytest.raises(tinviz.Error, match="^key frames: a fly-through needs at least 2, got 1"):
        widget.fly_through(type("OneKey", (), {"key_frames": animation.key_frames[:1]})())
