"""Volumes from numpy arrays and files: round trips, the float mapping, views, and bad input."""
import json

import numpy as np
import pytest
import tifffile

import tinviz
from conftest import cell_stack, write_hyperstack


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_integer_stacks_round_trip_unchanged(dtype):
    stack = cell_stack(channels=3, dtype=dtype)
    volume = tinviz.Volume.from_numpy(stack, spacing_um=(0.2, 0.25, 0.6), names=["a", "b", "c"])
    assert volume.shape == (3, 12, 20, 24)
    assert volume.size == (24, 20, 12)
    assert volume.spacing_um == (0.2, 0.25, 0.6)
    assert volume.dtype == np.dtype(dtype).name
    assert volume.channel_names == ["a", "b", "c"]
    assert volume.source_ranges == [None, None, None]
    back = volume.to_numpy()
    assert back.dtype == dtype
    np.testing.assert_array_equal(back, stack)


def test_a_zyx_stack_is_one_channel():
    stack = cell_stack(channels=1)[0]
    volume = tinviz.Volume.from_numpy(stack, spacing_um=(1, 1, 2))
    assert volume.shape == (1, 12, 20, 24)
    assert volume.channel_names == ["c0"]
    np.testing.assert_array_equal(volume.channel(0), stack)


def test_float32_is_mapped_as_the_loader_maps_float_files(tmp_path):
    rng = np.random.default_rng(3)
    stack = (rng.normal(size=(2, 5, 9, 11)) * 40 + np.array([-7.0, 300.0])[:, None, None, None]).astype(np.float32)
    volume = tinviz.Volume.from_numpy(stack, spacing_um=(0.5, 0.5, 1))
    assert volume.dtype == "uint16"
    for c in range(2):
        lo, hi = float(stack[c].min()), float(stack[c].max())
        expected = np.round((stack[c].astype(np.float64) - lo) * 65535.0 / (hi - lo)).astype(np.uint16)
        np.testing.assert_array_equal(volume.channel(c), expected)
        assert volume.source_ranges[c] == {"type": "float32", "min": lo, "max": hi}
    # The same samples in float32 TIFFs (one per channel, as tifffile writes them) load to the same voxels.
    files = []
    for c in range(2):
        files.append(tmp_path / f"ch{c}.tif")
        tifffile.imwrite(files[-1], stack[c])
    loaded = tinviz.load(files, spacing=(0.5, 0.5, 1))
    np.testing.assert_array_equal(loaded.to_numpy(), volume.to_numpy())
    assert loaded.source_ranges == volume.source_ranges


def test_a_constant_float_channel_maps_to_zero():
    volume = tinviz.Volume.from_numpy(np.full((3, 4, 5), 2.5, np.float32), spacing_um=(1, 1, 1))
    assert int(volume.channel(0).max()) == 0
    assert volume.source_ranges[0] == {"type": "float32", "min": 2.5, "max": 2.5}


@pytest.mark.parametrize("make_view", [
    lambda a: a[:, ::2, :, ::3],                  # strided in z and x
    lambda a: a[::-1, :, ::-1, :],                # negative strides
    lambda a: np.asfortranarray(a),               # Fortran order: nothing contiguous along x
    lambda a: a.transpose(0, 1, 3, 2)[:, :, :, :],  # x and y swapped: a transposed view
    lambda a: a[1:, 2:-1, 3:, 1:-2],             # an interior block of a larger array
], ids=["strided", "reversed", "fortran", "transposed", "block"])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
def test_views_give_what_their_contiguous_copy_gives(make_view, dtype):
    base = cell_stack(channels=3, dtype=np.uint16).astype(dtype)
    view = make_view(base)
    assert not view.flags["C_CONTIGUOUS"]
    from_view = tinviz.Volume.from_numpy(view, spacing_um=(1, 1, 1))
    from_copy = tinviz.Volume.from_numpy(np.ascontiguousarray(view), spacing_um=(1, 1, 1))
    assert from_view.shape == view.shape
    np.testing.assert_array_equal(from_view.to_numpy(), from_copy.to_numpy())
    if dtype != np.float32:
        np.testing.assert_array_equal(from_view.to_numpy(), view)


def test_channel_views_share_the_volumes_voxels_and_are_read_only():
    volume = tinviz.Volume.from_numpy(cell_stack(channels=2), spacing_um=(1, 1, 1))
    first, again = volume.channel(1), volume.channel(1)
    assert np.shares_memory(first, again)  # both view the volume's own voxels: no copy
    assert not first.flags.writeable
    with pytest.raises(ValueError):
        first[0, 0, 0] = 1
    expected = cell_stack(channels=2)[1]
    del volume  # the view keeps the voxels alive
    np.testing.assert_array_equal(first, expected)


def test_bad_arrays_are_refused_naming_the_problem():
    good = cell_stack(channels=1)
    cases = [
        (good.astype(np.int32), (1, 1, 1), None, "array: dtype int32 is not one tinviz takes: give uint8, uint16 or "
                                                  "float32 (e.g. array.astype(numpy.float32))"),
        (good.astype(np.float64), (1, 1, 1), None, "array: dtype float64 is not one tinviz takes"),
        (good[0, 0], (1, 1, 1), None, "array: 2 dimensions; expected (C, Z, Y, X) or (Z, Y, X)"),
        (good[np.newaxis], (1, 1, 1), None, "array: 5 dimensions; expected (C, Z, Y, X) or (Z, Y, X)"),
        (good[:, :0], (1, 1, 1), None, "array: shape (1, 0, 20, 24) has an empty axis"),
        (good, (1, 0, 1), None, "spacing_um: voxel spacing 0 µm along y is outside [0.0001, 10000] µm"),
        (good, (1, float("nan"), 1), None, "spacing_um: voxel spacing nan µm along y is outside"),
        (good, (1, 1), None, "spacing_um: expected three numbers (x, y, z), got (1, 1)"),
        (good, (1, 1, 1), ["a", "b"], "names: 2 names for 1 channel(s)"),
        (good, (1, 1, 1), "a", "names: expected a list of strings, one per channel, got 'a'"),
        (good.astype(">u2"), (1, 1, 1), None, "array: dtype >u2 is big-endian"),
    ]
    for array, spacing, names, message in cases:
        with pytest.raises(tinviz.Error) as raised:
            tinviz.Volume.from_numpy(array, spacing_um=spacing, names=names)
        assert str(raised.value).startswith(message), (str(raised.value), message)
        assert "\n" not in str(raised.value)
    assert issubclass(tinviz.Error, ValueError)


def test_nan_and_infinity_are_refused_with_their_position():
    stack = np.zeros((2, 4, 5, 6), np.float32)
    stack[1, 2, 3, 4] = np.nan
    with pytest.raises(tinviz.Error, match=r"^array: a NaN sample in channel 1, section z=2 at x=4, y=3; "):
        tinviz.Volume.from_numpy(stack, spacing_um=(1, 1, 1))
    stack[1, 2, 3, 4] = np.inf
    with pytest.raises(tinviz.Error, match=r"^array: an infinite sample in channel 1, section z=2 at x=4, y=3; "):
        tinviz.Volume.from_numpy(stack[:, :, :, ::-1][:, :, :, ::-1], spacing_um=(1, 1, 1))


def test_info_is_what_info_json_prints(tmp_path, cli):
    stack = cell_stack(channels=2)
    path = tmp_path / "cells.tif"
    write_hyperstack(path, stack, (0.2, 0.2, 0.6))
    printed = cli("info", "--json", path)
    assert printed.returncode == 0, printed.stderr
    loaded = tinviz.load(path)
    assert loaded.info() == json.loads(printed.stdout)
    assert loaded.spacing_um == pytest.approx((0.2, 0.2, 0.6))
    np.testing.assert_array_equal(loaded.to_numpy(), stack)
    # The same voxels from numpy: the same statistics; the input says it came from an array.
    mine = tinviz.Volume.from_numpy(stack, spacing_um=loaded.spacing_um, names=loaded.channel_names).info()
    theirs = loaded.info()
    assert mine["channels"] == theirs["channels"]
    assert mine["size"] == theirs["size"] and mine["dtype"] == theirs["dtype"]
    assert mine["inputs"][0]["format"] == "numpy"


def test_load_errors_name_the_file(tmp_path):
    with pytest.raises(tinviz.Error, match=str(tmp_path / "missing.tif")):
        tinviz.load(tmp_path / "missing.tif")
    with pytest.raises(tinviz.Error, match=r"^--spacing: voxel spacing -1 µm along x"):
        tinviz.load(tmp_path / "missing.tif", spacing=(-1, 1, 1))


def test_histogram_counts_every_value():
    stack = cell_stack(channels=2, dtype=np.uint8)
    volume = tinviz.Volume.from_numpy(stack, spacing_um=(1, 1, 1))
    hist = tinviz.histogram(volume, 1)
    assert hist.dtype == np.uint64 and hist.shape == (256,)
    np.testing.assert_array_equal(hist, np.bincount(stack[1].ravel(), minlength=256))
    assert tinviz.histogram(tinviz.Volume.from_numpy(stack.astype(np.uint16), spacing_um=(1, 1, 1)), 0).shape == (65536,)
    with pytest.raises(tinviz.Error, match=r"^channel 2: the volume has 2 channel\(s\), numbered from 0 to 1$"):
        tinviz.histogram(volume, 2)
