"""Frames from Python equal the CLI's; numpy volumes equal the same stack from a TIFF; the GIL
is free while a frame renders."""
import os
import re
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import tinviz
from conftest import assert_images_agree, cell_stack, read_png, shared_stack, write_hyperstack

SMALL = {"render": {"width": 64, "height": 48}}


def test_the_spindle_stack_renders_as_the_cli_renders_it(tmp_path, cli):
    stack = shared_stack("mesc-spindle-3ch.tif")
    printed = cli("render", stack, "--width", 256, "--height", 192, "-o", tmp_path)
    assert printed.returncode == 0, printed.stderr
    frame = tinviz.render(tinviz.load(stack), {"render": {"width": 256, "height": 192}})
    assert len(frame.channels) == 3
    assert_images_agree(read_png(tmp_path / "combined.png") / 255.0, frame.to_uint8() / 255.0, "spindle combined")
    for c in range(3):
        assert_images_agree(read_png(tmp_path / f"channel-{c}.png") / 255.0, frame.to_uint8(c) / 255.0,
                            f"spindle channel {c}")
    # Not an empty picture agreeing with another empty one.
    assert frame.combined.max() > 0.3 and (frame.combined.max(axis=2) > 0.05).mean() > 0.05


def test_a_numpy_stack_renders_as_the_same_stack_from_a_tiff(tmp_path, cli):
    stack = cell_stack(channels=2)
    spacing = (0.5, 0.5, 1.5)
    path = tmp_path / "cells.tif"
    write_hyperstack(path, stack, spacing)
    scene = tinviz.Scene({"channels": [{"color": [0, 1, 0]}, {"color": [1, 0, 1]}], **SMALL})
    scene.save(tmp_path / "scene.json")
    from_numpy = tinviz.render(tinviz.Volume.from_numpy(stack, spacing_um=spacing), scene)
    from_file = tinviz.render(tinviz.load(path), scene)
    np.testing.assert_array_equal(from_numpy.combined, from_file.combined)
    for a, b in zip(from_numpy.channels, from_file.channels):
        np.testing.assert_array_equal(a, b)
    assert from_numpy.combined.max() > 0.2
    printed = cli("render", path, "--scene", tmp_path / "scene.json", "-o", tmp_path / "out")
    assert printed.returncode == 0, printed.stderr
    np.testing.assert_array_equal(read_png(tmp_path / "out" / "combined.png"), from_numpy.to_uint8())


def test_frames_are_float_images_and_to_uint8_is_what_png_holds():
    volume = tinviz.Volume.from_numpy(cell_stack(channels=2), spacing_um=(1, 1, 1))
    frame = tinviz.render(volume, SMALL)
    assert frame.combined.shape == (48, 64, 3) and frame.combined.dtype == np.float32
    assert [c.shape for c in frame.channels] == [(48, 64, 3)] * 2
    expected = (np.clip(frame.combined, 0, 1) * np.float32(255) + np.float32(0.5)).astype(np.uint8)
    np.testing.assert_array_equal(frame.to_uint8(), expected)
    assert frame.to_uint8().dtype == np.uint8
    assert frame.channel_names == ["c0", "c1"]
    mosaic = frame.mosaic()
    assert mosaic.shape[0] >= 48 and mosaic.shape[1] >= 3 * 64 and mosaic.dtype == np.float32
    with pytest.raises(tinviz.Error, match=r"^channel 2: the frame has 2 channel\(s\)"):
        frame.to_uint8(2)


def test_the_kernels_agree_with_the_reference_caster():
    volume = tinviz.Volume.from_numpy(cell_stack(channels=2), spacing_um=(1, 1, 1))
    kernels = tinviz.Renderer("opencl").render(volume, SMALL)
    reference = tinviz.Renderer("reference").render(volume, SMALL)
    assert "reference" in reference.backend
    assert_images_agree(reference.combined, kernels.combined, "opencl vs reference")
    with pytest.raises(tinviz.Error, match="opencl"):
        tinviz.Renderer("vulkan")


def test_a_warm_renderer_changes_scenes_as_a_fresh_one_renders_them():
    volume = tinviz.Volume.from_numpy(cell_stack(channels=2), spacing_um=(1, 1, 1))
    warm = tinviz.Renderer("reference")
    scenes = [SMALL, {"channels": [{"preprocess": [{"threshold": 150}]}], **SMALL},
              {"channels": [{}, {"preprocess": [{"median": 3}]}], "camera": {"fov_deg": 20}, **SMALL}, SMALL]
    frames = [warm.render(volume, s).combined for s in scenes]
    for scene, frame in zip(scenes, frames):
        np.testing.assert_array_equal(frame, tinviz.Renderer("reference").render(volume, scene).combined)
    assert not np.array_equal(frames[0], frames[1])
    np.testing.assert_array_equal(frames[0], frames[3])  # back to raw


def test_preprocess_returns_a_new_volume_and_leaves_the_old_one():
    stack = cell_stack(channels=2)
    volume = tinviz.Volume.from_numpy(stack, spacing_um=(1, 1, 1))
    done = tinviz.preprocess(volume, [{"threshold": 150}], channel=1)
    np.testing.assert_array_equal(done.channel(1), np.where(stack[1] < 150, 0, stack[1]))
    np.testing.assert_array_equal(done.channel(0), stack[0])
    np.testing.assert_array_equal(volume.to_numpy(), stack)
    both = tinviz.Renderer("reference").preprocess(volume, [{"threshold": 150}])
    np.testing.assert_array_equal(both.channel(0), np.where(stack[0] < 150, 0, stack[0]))
    np.testing.assert_array_equal(tinviz.preprocess(volume, [{"median": 3}], channel=0).channel(0),
                                  tinviz.Renderer("reference").preprocess(volume, [{"median": 3}], 0).channel(0))
    with pytest.raises(tinviz.Error, match=r"^preprocess: steps\[1\]\.median: 4 is not an odd size from 3 to 15$"):
        tinviz.preprocess(volume, [{"threshold": 1}, {"median": 4}])
    with pytest.raises(tinviz.Error, match=r"^channel 5: the volume has 2 channel\(s\)"):
        tinviz.preprocess(volume, [{"threshold": 1}], channel=5)


def test_other_threads_run_while_a_frame_renders():
    volume = tinviz.Volume.from_numpy(cell_stack(channels=3, z=40, y=64, x=64), spacing_um=(1, 1, 1))
    renderer = tinviz.Renderer("reference")
    # 320² frames: long enough (about 0.25 s on a fast core) that a busy machine's scheduling
    # hiccups stay short beside them.
    scene = {"render": {"width": 320, "height": 320, "early_termination": 0}}
    renderer.render(volume, scene)  # warm: the session exists, the next call is the frame alone
    ticks, stop = [], threading.Event()

    def tick():
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    thread = threading.Thread(target=tick)
    thread.start()
    time.sleep(0.02)
    start = time.perf_counter()
    frame = renderer.render(volume, {**scene, "camera": {"fov_deg": 25}})
    end = time.perf_counter()
    stop.set()
    thread.join()
    assert frame.combined.max() > 0
    assert end - start > 0.05, "the frame was too quick to tell"
    during = [t for t in ticks if start + 0.01 < t < end - 0.01]
    # With the GIL held for the whole frame the thread could not run at all in between; with
    # it released the thread ticks all along (allowing for a busy 2-core machine).
    inside = [start] + [t for t in ticks if start < t < end] + [end]
    longest_gap = max(b - a for a, b in zip(inside, inside[1:]))
    assert len(during) >= 3 and longest_gap < 0.8 * (end - start), (len(during), longest_gap, end - start)


def test_a_device_budget_renders_from_the_level_that_fits_as_the_cli_does(tmp_path, cli):
    # 2 channels of 257 x 257 x 40 uint16: about 21 MiB on the device with masks and distance
    # field; level 1 (129 x 129 x 40) about 5 MiB.
    stack = cell_stack(channels=2, z=40, y=257, x=257)
    spacing = (0.2, 0.2, 0.6)
    path = tmp_path / "cells.tif"
    write_hyperstack(path, stack, spacing)
    volume = tinviz.load(path)
    capped = tinviz.Renderer("opencl", device_budget_mib=8, brick_cache=False).render(volume, SMALL)
    assert "from pyramid level 1 (too large for the device)" in capped.backend
    full = tinviz.Renderer("opencl").render(volume, SMALL)
    assert "pyramid level" not in full.backend
    assert capped.combined.max() > 0.2
    assert not np.array_equal(capped.combined, full.combined)
    printed = cli("render", path, "--width", 64, "--height", 48, "--device-budget", 8, "--brick-cache", "off",
                  "-o", tmp_path / "out")
    assert printed.returncode == 0, printed.stderr
    assert "rendering from level 1 of its pyramid (129x129x40 voxels" in printed.stderr
    np.testing.assert_array_equal(read_png(tmp_path / "out" / "combined.png"), capped.to_uint8())
    # The brick cache (the default): full resolution where its slots hold the bricks wanted.
    cached = tinviz.Renderer("opencl", device_budget_mib=8).render(volume, SMALL)
    assert "full resolution from a brick cache (" in cached.backend, cached.backend
    assert "too large for the device" in cached.backend
    assert np.abs(cached.combined - full.combined).mean() < np.abs(capped.combined - full.combined).mean()
    printed = cli("render", path, "--width", 64, "--height", 48, "--device-budget", 8, "-o", tmp_path / "cached")
    assert printed.returncode == 0, printed.stderr
    assert "bricks are cached on the device at a time" in printed.stderr, printed.stderr
    np.testing.assert_array_equal(read_png(tmp_path / "cached" / "combined.png"), cached.to_uint8())
    for bad in (0, -1, float("nan"), 1e10):
        with pytest.raises(ValueError, match=r"^device_budget_mib .*: expected MiB from 1 to 1e9, or None$"):
            tinviz.Renderer("opencl", device_budget_mib=bad)
    with pytest.raises(ValueError, match=r"^brick_cache 'yes': expected True or False$"):
        tinviz.Renderer("opencl", brick_cache="yes")


def test_the_librarys_messages_go_to_stderr_as_the_cli_writes_them():
    # A warning (the demo over a 4 MiB budget) on stderr, "tinviz: warning: ...", nothing on
    # stdout but the script's own line; with SPDLOG_LEVEL=debug the set-up and frame times too.
    script = ("import tinviz\n"
              "frame = tinviz.Renderer('opencl', device_budget_mib=4).render(tinviz.demo(), "
              "{'render': {'width': 32, 'height': 24}})\n"
              "print('rendered', frame.combined.shape[1])\n")
    env = dict(os.environ, SPDLOG_LEVEL="debug")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr
    assert done.stdout == "rendered 32\n"
    assert re.search(r"^tinviz: warning: the volume does not fit .* at full resolution", done.stderr, re.M), done.stderr
    assert re.search(r"^tinviz: debug: frame 32x24, \w+ kernel, .* kernel [0-9.]+ ms", done.stderr, re.M), done.stderr
    quiet = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                           env={k: v for k, v in os.environ.items() if k != "SPDLOG_LEVEL"})
    assert quiet.returncode == 0, quiet.stderr
    assert "tinviz: warning:" in quiet.stderr and "debug" not in quiet.stderr
