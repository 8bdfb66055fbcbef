"""Shared pieces of the Python module's tests: the CLI to compare against, the real stacks
(skipped when ../shared/data is absent, as in CI clones), synthetic volumes, and the image
comparison every rendering test uses (tests/support/image_compare.h's kernel tolerance)."""
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import tinviz

CLI = os.environ.get("TINVIZ_CLI", "")
SHARED_DATA = Path(os.environ.get("TINVIZ_SHARED_DATA_DIR", Path(__file__).parents[2] / ".." / "shared" / "data"))


@pytest.fixture
def cli():
    """Runs the tinviz executable; returns the completed process (check=False)."""
    if not CLI or not Path(CLI).exists():
        pytest.skip("TINVIZ_CLI does not name the built tinviz executable")

    def run(*args):
        return subprocess.run([CLI, *map(str, args)], capture_output=True, text=True)

    return run


def shared_stack(name):
    path = SHARED_DATA / name
    if not path.exists():
        pytest.skip(f"real stacks not found in {SHARED_DATA} (../shared/data)")
    return path


def cell_stack(channels=2, z=12, y=20, x=24, dtype=np.uint16):
    """A small stack with structure in every channel: a bright box on a ramp, different per channel."""
    zz, yy, xx = np.meshgrid(np.arange(z), np.arange(y), np.arange(x), indexing="ij")
    out = []
    for c in range(channels):
        v = (xx * 11 + yy * 7 + zz * 5 + c * 3) % 200
        box = (xx > 6 + c) & (xx < 18) & (yy > 5) & (yy < 15 - c) & (zz > 2) & (zz < 10)
        out.append(v + 900 * box)
    stack = np.stack(out)
    if dtype == np.uint8:
        stack = stack * 255 // stack.max()
    return stack.astype(dtype)


# tests/support/image_compare.h: kKernelTolerance.
TOLERANCE = dict(pixel=2.0 / 255, agree_fraction=0.999, worst=8.0 / 255, mean=0.25 / 255, signed_mean=0.1 / 255)


def assert_images_agree(reference, result, name):
    reference = np.asarray(reference, dtype=np.float64)
    result = np.asarray(result, dtype=np.float64)
    assert reference.shape == result.shape, f"{name}: sizes differ: {reference.shape} vs {result.shape}"
    d = result - reference
    pixel_worst = np.abs(d).max(axis=2)
    agree = float((pixel_worst <= TOLERANCE["pixel"]).mean())
    worst, mean, signed = float(pixel_worst.max()), float(np.abs(d).mean()), float(d.mean())
    report = (f"{name}: {100 * agree:.4f}% of pixels within 2/255, worst {worst * 255:.2f}/255, "
              f"mean {mean * 255:.4f}/255, signed mean {signed * 255:+.4f}/255")
    assert agree >= TOLERANCE["agree_fraction"], report
    assert worst <= TOLERANCE["worst"], report
    assert mean <= TOLERANCE["mean"], report
    assert abs(signed) <= TOLERANCE["signed_mean"], report
    return report


def read_png(path):
    from PIL import Image
    return np.asarray(Image.open(path).convert("RGB"))


def write_hyperstack(path, stack, spacing_um):
    """(C, Z, Y, X) as an ImageJ hyperstack with its spacing, as Fiji writes one."""
    import tifffile
    sx, sy, sz = spacing_um
    tifffile.imwrite(path, stack[np.newaxis].transpose(0, 2, 1, 3, 4) if stack.ndim == 4 else stack, imagej=True,
                     resolution=(1 / sx, 1 / sy), metadata={"spacing": sz, "unit": "um",
                                                            "axes": "TZCYX" if stack.ndim == 4 else "ZYX"})
