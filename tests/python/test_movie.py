"""Movies from Python: animate(movie=...) writes what `tinviz animate --movie` writes (the
library's host/session/movie.cpp behind both), refuses a bad movie before any frame, and
mirrored frames are the plain frames flipped left to right."""
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np
import pytest

import tinviz
from conftest import cell_stack, read_png, write_hyperstack

SCENE = {"render": {"width": 40, "height": 32}}


@pytest.fixture
def volume():
    return tinviz.Volume.from_numpy(cell_stack(channels=2), spacing_um=(0.5, 0.5, 1.5))


def gif_frames(path):
    """Every frame of an animated GIF, decoded by Pillow, as (H, W, 3) uint8 arrays."""
    from PIL import Image, ImageSequence
    with Image.open(path) as gif:
        return [np.asarray(frame.convert("RGB")) for frame in ImageSequence.Iterator(gif)]


def probe(movie):
    """ffprobe's width, height and decoded frame count of an mp4, spawned with an argument list."""
    printed = subprocess.run(["ffprobe", "-v", "error", "-select_streams", "v:0", "-count_frames", "-show_entries",
                              "stream=width,height,nb_read_frames", "-of", "csv=p=0", os.fspath(movie)],
                             capture_output=True, text=True, check=True)
    return printed.stdout.strip()


def test_a_gif_holds_every_frame_of_the_path(volume, tmp_path):
    path = tinviz.turntable(volume, 5)
    answer = tinviz.animate(volume, SCENE, path, tmp_path / "frames", movie=tmp_path / "turn.gif", fps=10)
    assert answer == {"rendered": [0, 1, 2, 3, 4], "skipped": 0, "frame_count": 5, "movie": str(tmp_path / "turn.gif")}
    frames = gif_frames(tmp_path / "turn.gif")
    assert len(frames) == 5
    assert all(frame.shape == (32, 40, 3) for frame in frames)
    # Each GIF frame is its PNG (a GIF's 256-colour palette moves colours a little): it is
    # nearer its own PNG than the next frame's.
    pngs = [read_png(tmp_path / "frames" / f"frame-0000{n}.png").astype(int) for n in range(5)]
    for n, frame in enumerate(frames):
        own = np.abs(frame.astype(int) - pngs[n]).mean()
        other = np.abs(frame.astype(int) - pngs[(n + 1) % 5]).mean()
        assert own < other, (n, own, other)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "a temporary was left"


def test_an_mp4_is_encoded_by_ffmpeg_without_a_shell(volume, tmp_path, monkeypatch):
    if not shutil.which("ffmpeg") or not shutil.which("ffprobe"):
        pytest.skip("ffmpeg is not installed (scripts/install-deps.sh installs it)")
    monkeypatch.chdir(tmp_path)  # where a shell would have run `touch pwned`
    movie = tmp_path / "it's; touch pwned; '.mp4"
    answer = tinviz.animate(volume, SCENE, tinviz.turntable(volume, 6), tmp_path / "frames", movie=movie)
    assert answer["movie"] == str(movie) and answer["rendered"] == list(range(6))
    assert probe(movie) == "40,32,6"
    assert not (tmp_path / "pwned").exists()
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name], "a temporary was left"


def test_a_split_run_writes_the_movie_with_its_last_part(volume, tmp_path):
    path = tinviz.turntable(volume, 5)
    movie = tmp_path / "turn.gif"
    with pytest.raises(tinviz.Error, match=r"turn\.gif: frame 3 is missing; a movie needs every frame"):
        tinviz.animate(volume, SCENE, path, tmp_path / "frames", frames=range(0, 3), movie=movie)
    assert not movie.exists()
    assert tinviz.animate(volume, SCENE, path, tmp_path / "frames", frames=range(3, 5), movie=movie)["rendered"] == [3, 4]
    assert len(gif_frames(movie)) == 5


def test_bad_movies_are_refused_before_any_frame_with_the_clis_messages(volume, tmp_path, cli, monkeypatch):
    stack = tmp_path / "cells.tif"
    write_hyperstack(stack, cell_stack(channels=2), (0.5, 0.5, 1.5))
    (tmp_path / "taken.gif").mkdir()
    no_ffmpeg = tmp_path / "empty-bin"
    no_ffmpeg.mkdir()
    path = tinviz.turntable(volume, 3)
    cases = [
        (tmp_path / "turn.avi", f"{tmp_path / 'turn.avi'}: a movie is NAME.mp4 (encoded by ffmpeg) or NAME.gif, not .avi",
         None),
        (tmp_path / "turn", f"{tmp_path / 'turn'}: a movie is NAME.mp4 (encoded by ffmpeg) or NAME.gif, not a name "
                            "without an extension", None),
        (tmp_path / "missing" / "turn.gif",
         f"{tmp_path / 'missing' / 'turn.gif'}: the movie's folder {tmp_path / 'missing'} does not exist", None),
        (tmp_path / "taken.gif", f"{tmp_path / 'taken.gif'}: is a folder, not a movie file", None),
        (tmp_path / "turn.mp4", f"{tmp_path / 'turn.mp4'}: ffmpeg is not installed (apt-get install ffmpeg), so only a "
                                "NAME.gif movie (an animated GIF) can be written", str(no_ffmpeg)),
    ]
    for movie, message, search_path in cases:
        with monkeypatch.context() as patch:
            if search_path:
                patch.setenv("PATH", search_path)
            with pytest.raises(tinviz.Error) as refused:
                tinviz.animate(volume, SCENE, path, tmp_path / "frames", movie=movie)
            assert str(refused.value) == message
            printed = subprocess.run([os.environ["TINVIZ_CLI"], "animate", str(stack), "--turntable", "3", "--width",
                                      "40", "--height", "32", "-o", str(tmp_path / "frames"), "--movie", str(movie)],
                                     capture_output=True, text=True, env=dict(os.environ))
        assert printed.returncode != 0
        assert printed.stderr.strip().endswith(message), printed.stderr
        assert printed.stderr.count("\n") == 1, printed.stderr
        assert not (tmp_path / "frames").exists(), f"{movie}: a frame folder was made before the refusal"
    with pytest.raises(tinviz.Error, match=r"^fps 500: a movie plays at 1 to 240 frames per second$"):
        tinviz.animate(volume, SCENE, path, tmp_path / "frames", movie=tmp_path / "turn.gif", fps=500)
    assert not (tmp_path / "frames").exists()


UNWRITABLE_CASE = """
import sys, tinviz
volume, locked, frames = tinviz.demo(), sys.argv[1], sys.argv[2]
try:
    tinviz.animate(volume, {"render": {"width": 8, "height": 8}}, tinviz.turntable(volume, 2), frames,
                   movie=locked + "/turn.gif")
except tinviz.Error as refused:
    print(refused)
"""


def test_an_unwritable_folder_is_refused_before_any_frame():
    # Root writes into any folder, so as root the case runs as nobody (setpriv), in a folder
    # nobody may enter but not write: pytest's own tmp_path is private to root.
    as_nobody = os.geteuid() == 0
    if as_nobody and not shutil.which("setpriv"):
        pytest.skip("running as root without setpriv (util-linux) to drop to nobody")
    folder = tempfile.mkdtemp(prefix="tinviz-unwritable-")
    try:
        os.chmod(folder, 0o755)
        locked = os.path.join(folder, "locked")
        os.mkdir(locked, 0o555)
        os.chmod(locked, 0o555)  # whatever the umask
        frames = os.path.join(folder, "frames")
        command = [sys.executable, "-c", UNWRITABLE_CASE, locked, frames]
        if as_nobody:
            command = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", *command]
        printed = subprocess.run(command, capture_output=True, text=True)
        assert printed.returncode == 0, printed.stderr
        assert printed.stdout.strip() == f"{locked}/turn.gif: the movie's folder {locked} is not writable"
        assert not os.path.exists(frames)
    finally:
        os.chmod(os.path.join(folder, "locked"), 0o755)
        shutil.rmtree(folder)


def test_mirrored_frames_are_the_frames_flipped_left_to_right(volume, tmp_path):
    path = tinviz.turntable(volume, 3, elevation=30)
    tinviz.animate(volume, SCENE, path, tmp_path / "plain", views="all")
    tinviz.animate(volume, SCENE, path, tmp_path / "mirrored", views="all", mirrored=True)
    for n in range(3):
        for view in ["combined", "channel-0", "channel-1"]:
            plain = read_png(tmp_path / "plain" / view / f"frame-0000{n}.png")
            assert not np.array_equal(plain, plain[:, ::-1]), "a symmetric frame shows no flip"
            np.testing.assert_array_equal(read_png(tmp_path / "mirrored" / view / f"frame-0000{n}.png"),
                                          plain[:, ::-1])
