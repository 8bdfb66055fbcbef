"""Animations from Python: the CLI's frames, its resume and split semantics, progress reports."""
import os

import numpy as np
import pytest

import tinviz
from conftest import cell_stack, read_png, write_hyperstack

SCENE = {"render": {"width": 40, "height": 32}}


@pytest.fixture
def volume():
    return tinviz.Volume.from_numpy(cell_stack(channels=2), spacing_um=(0.5, 0.5, 1.5))


def frames_in(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("frame-"))


def test_a_second_call_renders_nothing_and_a_deleted_frame_alone_is_rendered_again(volume, tmp_path):
    path = tinviz.turntable(volume, 5)
    assert path.frame_count == 5
    first = tinviz.animate(volume, SCENE, path, tmp_path)
    assert first == {"rendered": [0, 1, 2, 3, 4], "skipped": 0, "frame_count": 5, "movie": None}
    assert frames_in(tmp_path) == [f"frame-0000{n}.png" for n in range(5)]
    times = {name: os.stat(tmp_path / name).st_mtime_ns for name in frames_in(tmp_path)}
    pixels = read_png(tmp_path / "frame-00002.png")
    assert pixels.shape == (32, 40, 3) and pixels.max() > 50

    assert tinviz.animate(volume, SCENE, path, tmp_path) == {"rendered": [], "skipped": 5, "frame_count": 5,
                                                             "movie": None}
    (tmp_path / "frame-00002.png").unlink()
    assert tinviz.animate(volume, SCENE, path, tmp_path)["rendered"] == [2]
    np.testing.assert_array_equal(read_png(tmp_path / "frame-00002.png"), pixels)
    for name, mtime in times.items():
        if name != "frame-00002.png":
            assert os.stat(tmp_path / name).st_mtime_ns == mtime, f"{name} was written again"
    # The frames differ: the camera turns.
    assert not np.array_equal(read_png(tmp_path / "frame-00000.png"), read_png(tmp_path / "frame-00001.png"))


def test_split_ranges_equal_a_straight_run_and_the_clis_frames(volume, tmp_path, cli):
    path = tinviz.turntable(volume, 4, elevation=30)
    assert tinviz.animate(volume, SCENE, path, tmp_path / "a", frames=range(0, 2))["rendered"] == [0, 1]
    assert tinviz.animate(volume, SCENE, path, tmp_path / "a", frames=(2, 4))["rendered"] == [2, 3]
    assert tinviz.animate(volume, SCENE, path, tmp_path / "a", frames="1:")["rendered"] == []
    stack = tmp_path / "cells.tif"
    write_hyperstack(stack, cell_stack(channels=2), (0.5, 0.5, 1.5))
    tinviz.Scene(SCENE).save(tmp_path / "scene.json")
    printed = cli("animate", stack, "--scene", tmp_path / "scene.json", "--turntable", 4, "--elevation", 30,
                  "-o", tmp_path / "cli")
    assert printed.returncode == 0, printed.stderr
    for n in range(4):
        np.testing.assert_array_equal(read_png(tmp_path / "a" / f"frame-0000{n}.png"),
                                      read_png(tmp_path / "cli" / f"frame-0000{n}.png"))


def test_progress_is_reported_per_frame_and_an_exception_stops_with_whole_frames(volume, tmp_path):
    path = tinviz.turntable(volume, 4)
    calls = []
    tinviz.animate(volume, SCENE, path, tmp_path / "all", progress=lambda *a: calls.append(a))
    assert calls == [(1, 4, 0), (2, 4, 1), (3, 4, 2), (4, 4, 3)]

    class Enough(Exception):
        pass

    def stop_after_two(done, total, frame):
        if done == 2:
            raise Enough

    with pytest.raises(Enough):
        tinviz.animate(volume, SCENE, path, tmp_path / "cut", progress=stop_after_two)
    assert frames_in(tmp_path / "cut") == ["frame-00000.png", "frame-00001.png"]
    assert not [p for p in (tmp_path / "cut").iterdir() if p.name.startswith(".")], "a temporary was left"
    assert tinviz.animate(volume, SCENE, path, tmp_path / "cut")["rendered"] == [2, 3]


def test_views_all_writes_every_view_and_path_files_work(volume, tmp_path):
    key_frames = {"keyframes": [{"frame": 0, "eye": [5, 5, -40], "look_at": [5, 5, 8]},
                                 {"frame": 2, "eye": [5, 5, -30], "look_at": [5, 5, 8],
                                  "settings": {"opacity.1": 0.2}}]}
    answer = tinviz.animate(volume, SCENE, key_frames, tmp_path, views="all")
    assert answer["rendered"] == [0, 1, 2]
    for view in ["combined", "mosaic", "channel-0", "channel-1"]:
        assert frames_in(tmp_path / view) == ["frame-00000.png", "frame-00001.png", "frame-00002.png"]


def test_bad_animations_are_refused_before_anything_is_written(volume, tmp_path):
    path = tinviz.turntable(volume, 4)
    with pytest.raises(tinviz.Error, match=r"^frames 3:99: the path has frames 0:4$"):
        tinviz.animate(volume, SCENE, path, tmp_path / "x", frames=(3, 99))
    with pytest.raises(tinviz.Error, match=r"^frames 2-3: expected A:B"):
        tinviz.animate(volume, SCENE, path, tmp_path / "x", frames="2-3")
    bad = {"keyframes": [{"frame": 0, "eye": [5, 5, -40], "look_at": [5, 5, 8], "settings": {"opacity.7": 1}},
                          {"frame": 2, "eye": [5, 5, -30], "look_at": [5, 5, 8], "settings": {"opacity.7": 0}}]}
    with pytest.raises(tinviz.Error, match=r'^path: setting "opacity.7": expected opacity.<channel>, the channel a '
                                           r"number from 0 to 1$"):
        tinviz.animate(volume, SCENE, bad, tmp_path / "x")
    with pytest.raises(tinviz.Error, match=r"^views everything: expected combined, mosaic or all$"):
        tinviz.animate(volume, SCENE, path, tmp_path / "x", views="everything")
    assert not (tmp_path / "x").exists()
