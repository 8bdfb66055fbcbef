"""The napari dock widget, headless (QT_QPA_PLATFORM=offscreen): the scene it builds from
layers, its render against the CLI's, and its camera against napari's own 3-D view."""
import os
import re
import shutil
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


def test_a_device_budget_renders_through_the_brick_cache_and_says_so(make_napari_viewer):
    viewer = make_napari_viewer()
    # 2 channels of 257 x 257 x 65 uint16 (z at 1.5 um, so not halved): 27.7 MiB on the device
    # with masks and distance field, level 1 (129 x 129 x 65) 7.2 MiB.
    stack = np.zeros((2, 65, 257, 257), np.uint16)
    stack[:, 20:45, 60:200, 60:200] = 1500
    stack[1, 25:40, 100:150, 90:170] = 3000
    add_cells(viewer, stack)
    widget = TinvizWidget(viewer)
    widget.width_box.setValue(64)
    widget.height_box.setValue(48)
    full = np.array(widget.render().data)
    assert "pyramid" not in widget.status.text()
    widget.budget_box.setValue(16)
    capped = np.array(widget.render().data)
    # 16 MiB hold 749 of the 1024 bricks' slots beside level 2, more than this view wants: every
    # brick wanted is resident, and the frame is the full one.
    status = widget.status.text()
    resident = re.search(r", full resolution from a brick cache \((\d+) of (\d+) bricks wanted were resident; "
                         r"pyramid level 2 for the rest; too large for the device\)$", status)
    assert resident and resident.group(1) == resident.group(2), status
    volume, scene = widget.scene()
    expected = tinviz.Renderer("opencl", device_budget_mib=16).render(volume, scene).combined
    np.testing.assert_array_equal(capped, np.clip(expected, 0, 1))
    np.testing.assert_array_equal(capped, full)
    # Without the cache, the level that fits (level 1), coarser.
    uncached = tinviz.Renderer("opencl", device_budget_mib=16, brick_cache=False).render(volume, scene)
    assert "from pyramid level 1 (too large for the device)" in uncached.backend
    assert uncached.combined.max() > 0.2 and not np.array_equal(np.clip(uncached.combined, 0, 1), full)
    widget.budget_box.setValue(0)  # all of the device again
    np.testing.assert_array_equal(np.array(widget.render().data), full)
    assert "pyramid" not in widget.status.text()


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


def gif_frames(path):
    """Every frame of an animated GIF, decoded by Pillow, as (H, W, 3) uint8 arrays."""
    from PIL import Image, ImageSequence
    with Image.open(path) as gif:
        return [np.asarray(frame.convert("RGB")) for frame in ImageSequence.Iterator(gif)]


def mp4_frame_count(movie):
    """ffprobe's width, height and decoded frame count, spawned with an argument list."""
    printed = subprocess.run(["ffprobe", "-v", "error", "-select_streams", "v:0", "-count_frames", "-show_entries",
                              "stream=width,height,nb_read_frames", "-of", "csv=p=0", str(movie)],
                             capture_output=True, text=True, check=True)
    return printed.stdout.strip()


def frames_in(folder):
    return sorted(p.name for p in folder.iterdir())


def test_the_turntable_button_writes_frames_and_a_gif_and_resumes(make_napari_viewer, tmp_path):
    viewer = make_napari_viewer()
    add_cells(viewer, cells())
    widget = TinvizWidget(viewer)
    widget.width_box.setValue(32)
    widget.height_box.setValue(24)
    widget.frames_box.setValue(3)
    widget.out_dir.setText(str(tmp_path / "turn"))  # not there yet: the widget makes it
    widget.movie_box.setCurrentText("gif")
    widget.turntable_button.click()
    assert frames_in(tmp_path / "turn") == ["turntable", "turntable.gif"]
    assert frames_in(tmp_path / "turn" / "turntable") == [f"frame-0000{n}.png" for n in range(3)]
    assert read_png(tmp_path / "turn" / "turntable" / "frame-00001.png").shape == (24, 32, 3)
    movie = gif_frames(tmp_path / "turn" / "turntable.gif")
    assert len(movie) == 3 and movie[0].shape == (24, 32, 3)
    assert widget.status.text() == "3 frames written, 0 there already; movie turntable.gif"
    assert widget.turntable() == {"rendered": [], "skipped": 3, "frame_count": 3,
                                  "movie": str(tmp_path / "turn" / "turntable.gif")}
    assert widget.status.text() == "0 frames written, 3 there already; movie turntable.gif"
    widget.movie_box.setCurrentText("none")
    (tmp_path / "turn" / "turntable.gif").unlink()
    assert widget.turntable()["movie"] is None
    assert frames_in(tmp_path / "turn") == ["turntable"]


def test_the_turntable_button_writes_an_mp4_with_ffmpeg(make_napari_viewer, tmp_path):
    if not shutil.which("ffmpeg") or not shutil.which("ffprobe"):
        pytest.skip("ffmpeg is not installed (scripts/install-deps.sh installs it)")
    viewer = make_napari_viewer()
    add_cells(viewer, cells())
    widget = TinvizWidget(viewer)
    assert widget.movie_box.currentText() == "mp4"  # ffmpeg is there: the default
    widget.width_box.setValue(32)
    widget.height_box.setValue(24)
    widget.frames_box.setValue(4)
    widget.out_dir.setText(str(tmp_path))
    widget.turntable_button.click()
    assert mp4_frame_count(tmp_path / "turntable.mp4") == "32,24,4"


def test_a_refused_movie_leaves_nothing_behind(make_napari_viewer, tmp_path, monkeypatch):
    viewer = make_napari_viewer()
    add_cells(viewer, cells())
    widget = TinvizWidget(viewer)
    widget.width_box.setValue(32)
    widget.height_box.setValue(24)
    widget.movie_box.setCurrentText("mp4")
    widget.out_dir.setText(str(tmp_path / "out"))
    monkeypatch.setenv("PATH", str(tmp_path))  # no ffmpeg
    with pytest.raises(tinviz.Error, match="turntable.mp4: ffmpeg is not installed"):
        widget.turntable()
    assert "ffmpeg is not installed" in widget.status.text()
    assert not (tmp_path / "out").exists(), "the folder made for the frames stayed"
    widget.out_dir.setText(str(tmp_path / "no" / "such"))
    with pytest.raises(tinviz.Error, match="^folder: .*no/such: No such file or directory$"):
        widget.turntable()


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
    widget.out_dir.setText(str(tmp_path))
    widget.movie_box.setCurrentText("gif")
    assert widget.fly_through(animation) == {"rendered": list(range(8)), "skipped": 0, "frame_count": 8,
                                             "movie": str(tmp_path / "fly-through.gif")}
    assert len(gif_frames(tmp_path / "fly-through.gif")) == 8
    # At each key frame (0, 4, 7) the frame is tinviz's render of that key frame's camera,
    # flipped as napari's default orientation shows it.
    assert mirrors_napari(viewer.camera)
    volume, scene = widget.volume(layers), scene_from_layers(layers, widget.volume(layers), 40, 32)
    for frame, camera in zip([0, 4, 7], cameras):
        expected = tinviz.render(volume, {**scene.to_dict(), "camera": camera}).to_uint8()[:, ::-1]
        assert expected.max() > 50  # the cells are in view, not an empty frame agreeing with another
        written = read_png(tmp_path / "fly-through" / f"frame-0000{frame}.png").astype(int)
        assert np.abs(written - expected).max() <= 2
    assert widget.fly_through(animation)["skipped"] == 8
    with pytest.raises(tinviz.Error, match="^key frames: a fly-through needs at least 2, got 1"):
        widget.fly_through(type("OneKey", (), {"key_frames": animation.key_frames[:1]})())


def test_the_fly_through_button_takes_the_docked_napari_animation_key_frames(make_napari_viewer, tmp_path):
    animation_module = pytest.importorskip("napari_animation")
    viewer = make_napari_viewer()
    add_cells(viewer, cells())
    viewer.dims.ndisplay = 3
    widget = TinvizWidget(viewer)
    widget.width_box.setValue(32)
    widget.height_box.setValue(24)
    widget.out_dir.setText(str(tmp_path))
    widget.movie_box.setCurrentText("gif")
    with pytest.raises(tinviz.Error, match="^fly-through: no napari-animation key frames"):
        widget.fly_through()
    assert not (tmp_path / "fly-through").exists()
    docked = animation_module.AnimationWidget(viewer)
    viewer.window.add_dock_widget(docked, name="animation")
    for angles, steps in [((0, 0, 90), 0), ((0, 40, 80), 5)]:
        viewer.camera.angles = angles
        docked.animation.capture_keyframe(steps=steps)
    widget.fly_button.click()
    assert frames_in(tmp_path / "fly-through") == [f"frame-0000{n}.png" for n in range(6)]
    assert len(gif_frames(tmp_path / "fly-through.gif")) == 6


def marker_side(image):
    """-1 or +1: whether the bright marker's pixels lie left or right of the block's centre."""
    grey = np.asarray(image, float)[..., :3].max(axis=2)
    block_cols = np.nonzero(grey > 0.2 * grey.max())[1]
    marker_cols = np.nonzero(grey > 0.8 * grey.max())[1]
    return int(np.sign(marker_cols.mean() - block_cols.mean()))


@pytest.mark.parametrize("orientation", [None, ("away", "down", "right")], ids=["napari-default", "right-handed-xyz"])
def test_written_frames_show_what_the_render_layer_shows(make_napari_viewer, tmp_path, orientation):
    animation_module = pytest.importorskip("napari_animation")
    viewer = make_napari_viewer()
    stack = np.zeros((20, 40, 48), np.uint16)
    stack[4:16, 8:30, 10:40] = 1000   # a block
    stack[2:6, 2:10, 38:46] = 3000    # and a brighter marker at one corner, left or right
    viewer.add_image(stack, scale=(1.5, 0.5, 0.5), contrast_limits=[0, 3000], name="block")
    viewer.dims.ndisplay = 3
    if orientation:
        viewer.camera.orientation = orientation
    viewer.camera.angles = (0, 20, 80)
    widget = TinvizWidget(viewer)
    widget.width_box.setValue(64)
    widget.height_box.setValue(48)
    widget.out_dir.setText(str(tmp_path))
    widget.movie_box.setCurrentText("gif")
    shown = widget.render().data
    # A fly-through that holds napari's camera: each frame is what the Render layer shows.
    animation = animation_module.Animation(viewer)
    animation.capture_keyframe(steps=0)
    viewer.camera.zoom = viewer.camera.zoom * 1.0001
    animation.capture_keyframe(steps=2)
    widget.fly_through(animation)
    written = read_png(tmp_path / "fly-through" / "frame-00000.png")
    plain = widget.renderer.render(*widget.scene()).to_uint8()  # tinviz's own view, unflipped
    assert marker_side(written) == marker_side(shown) == (-1 if orientation is None else 1) * marker_side(plain)
    # The frame's camera comes through tinviz's key-frame spline, so within the 2 levels the
    # key-frame test above allows, not bit for bit.
    shown_png = (np.clip(shown, 0, 1) * np.float32(255) + np.float32(0.5)).astype(np.uint8)
    assert np.abs(written.astype(int) - shown_png).max() <= 2
    movie = gif_frames(tmp_path / "fly-through.gif")
    assert marker_side(movie[0]) == marker_side(shown)
    # The turntable is flipped the same way: its frames are tinviz's plain frames mirrored.
    widget.frames_box.setValue(2)
    widget.turntable()
    volume, scene = widget.scene()
    tinviz.animate(volume, scene, tinviz.turntable(volume, 2), tmp_path / "plain")
    for n in range(2):
        plain = read_png(tmp_path / "plain" / f"frame-0000{n}.png")
        expected = plain[:, ::-1] if orientation is None else plain
        np.testing.assert_array_equal(read_png(tmp_path / "turntable" / f"frame-0000{n}.png"), expected)


def test_one_multichannel_layer_is_the_same_volume_and_scene_as_its_channels(make_napari_viewer):
    stack = cells()
    split_viewer = make_napari_viewer()
    split = split_viewer.add_image(stack, channel_axis=0, name=["cells layer 0", "cells layer 1"],
                                   scale=(1.5, 0.5, 0.5), contrast_limits=[[40, 1800], [40, 1800]])
    assert [layer.colormap.name for layer in split] == ["magenta", "green"]  # napari's own choice
    viewer = make_napari_viewer()
    whole = viewer.add_image(stack, name="cells", scale=(1, 1.5, 0.5, 0.5), contrast_limits=[40, 1800])
    viewer.dims.ndisplay = 3
    split_viewer.dims.ndisplay = 3
    for v in (viewer, split_viewer):
        v.camera.angles = (0, 30, 70)
        v.camera.zoom = 4
    volume = volume_from_layers([whole])
    assert volume.shape == (2, 16, 40, 48) and volume.spacing_um == (0.5, 0.5, 1.5)
    assert volume.channel_names == ["cells layer 0", "cells layer 1"]
    np.testing.assert_array_equal(volume.to_numpy(), volume_from_layers(split).to_numpy())
    ours, theirs = TinvizWidget(viewer), TinvizWidget(split_viewer)
    for w in (ours, theirs):
        w.width_box.setValue(64)
        w.height_box.setValue(48)
    (_, scene), (_, split_scene) = ours.scene(), theirs.scene()
    assert scene.to_dict() == split_scene.to_dict()
    assert [c["color"] for c in scene.to_dict()["channels"]] == [[1, 0, 1], [0, 1, 0]]
    assert scene.to_dict()["camera"]["fov_deg"] > 0
    rendered = ours.render().data
    assert rendered.max() > 0.2
    np.testing.assert_array_equal(rendered, theirs.render().data)


def test_multichannel_layers_that_tinviz_cannot_take_are_refused(make_napari_viewer):
    viewer = make_napari_viewer()
    many = viewer.add_image(np.zeros((tinviz.MAX_CHANNELS + 1, 4, 5, 6), np.uint16), name="series")
    with pytest.raises(tinviz.Error, match=rf"^layers: series is 4-D, read as \(C, Z, Y, X\), and has "
                                           rf"{tinviz.MAX_CHANNELS + 1} channels along its first axis; tinviz "
                                           rf"renders at most {tinviz.MAX_CHANNELS}"):
        volume_from_layers([many])
    stack = viewer.add_image(np.zeros((2, 4, 5, 6), np.uint16), name="stack")
    channel = viewer.add_image(np.zeros((4, 5, 6), np.uint16), name="channel")
    with pytest.raises(tinviz.Error, match=r"^layers: stack is 4-D, a whole \(C, Z, Y, X\) stack; select it alone"):
        volume_from_layers([stack, channel])
    five = viewer.add_image(np.zeros((1, 2, 4, 5, 6), np.uint16), name="five")
    with pytest.raises(tinviz.Error, match="^layers: five is not a 3-D"):
        volume_from_layers([five])
