"""bench/kernel_ab.py: two kernel folders compared frame by frame. An identical copy of the
kernels must give the same frames; a copy whose packet kernel halves every opacity must not."""
import math
import re
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

import pytest


REPO = Path(__file__).parents[2]
SCRIPT = REPO / "bench" / "kernel_ab.py"


def run_ab(tmp_path, *folders):
    scene = tmp_path / "scene.json"
    scene.write_text('{"render": {"width": 96, "height": 80}}\n')
    done = subprocess.run([sys.executable, str(SCRIPT), "demo", *map(str, folders), "--scene", str(scene),
                           "--cameras", "2", "--rounds", "1", "--check"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip().splitlines()


def test_an_identical_copy_gives_the_same_frames_and_an_altered_one_does_not(tmp_path):
    same, altered = tmp_path / "same", tmp_path / "altered"
    shutil.copytree(REPO / "kernels", same)
    shutil.copytree(REPO / "kernels", altered)
    packet = altered / "raycast_packet.cl"
    text = packet.read_text()
    line = "step_alpha = select((floatL)0.0f, step_alpha, on);"
    assert line in text
    packet.write_text(text.replace(line, "step_alpha = select((floatL)0.0f, 0.5f * step_alpha, on);"))

    lines = run_ab(tmp_path, REPO / "kernels", same, altered)
    assert len(lines) == 3
    for line in lines:
        median = float(re.search(r"median\s+([\d.]+) ms", line).group(1))
        assert median > 0
        found = re.search(r"geometric mean ([\d.]+) \(95 % interval ([\d.]+)-([\d.]+)\)", line)
        assert found, line
        mean, low, high = map(float, found.groups())
        assert low <= mean <= high
    assert re.search(r"geometric mean 1\.000 \(95 % interval 1\.000-1\.000\)", lines[0])  # against itself
    assert "largest difference" not in lines[0]  # the yardstick
    difference = [float(re.search(r"largest difference (\S+)", line).group(1)) for line in lines[1:]]
    assert difference[0] == 0
    assert difference[1] > 0.01


def test_a_folder_without_kernels_is_refused(tmp_path):
    done = subprocess.run([sys.executable, str(SCRIPT), "demo", str(REPO / "kernels"), str(tmp_path)],
                          capture_output=True, text=True)
    assert done.returncode != 0
    assert "not a kernel folder" in done.stderr


def test_the_interval_brackets_the_geometric_mean_and_narrows_with_more_cameras():
    sys.path.insert(0, str(REPO / "bench"))
    import kernel_ab

    few = [0.9, 1.1, 0.95, 1.05]
    many = few * 25
    mean = math.exp(statistics.fmean(math.log(r) for r in few))
    low_few, high_few = kernel_ab.bootstrap_interval(few)
    low_many, high_many = kernel_ab.bootstrap_interval(many)
    assert low_few < mean < high_few
    assert low_many < mean < high_many
    assert high_many - low_many < (high_few - low_few) / 3  # 25 times the cameras: about a fifth as wide
    assert kernel_ab.bootstrap_interval([1.02] * 10) == pytest.approx((1.02, 1.02))
