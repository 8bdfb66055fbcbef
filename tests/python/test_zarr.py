"""OME-Zarr stores as Python's zarr (2.13, Debian's python3-zarr) writes them, loaded by tinviz:
voxels equal to the numpy array, `tinviz info --json`'s format, spacing, names and levels, and a
render equal, bit for bit, to the render of the same stack written as an ImageJ TIFF."""
import json

import numpy as np
import pytest

import tinviz
from conftest import cell_stack, read_png, write_hyperstack

zarr = pytest.importorskip("zarr", reason="Python's zarr is missing (scripts/install-deps.sh installs python3-zarr)")
numcodecs = pytest.importorskip("numcodecs", reason="numcodecs is missing (python3-numcodecs)")


def write_ome_zarr(path, levels, axes, units, scales, compressors, labels=None, separator="."):
    """An NGFF 0.4 image: one array per level in "0", "1", ..., metadata written into .zattrs."""
    root = zarr.open_group(str(path), mode="w")
    datasets = []
    for index, (data, scale, compressor) in enumerate(zip(levels, scales, compressors)):
        chunks = tuple(min(n, 8) if axis in "zyx" else 1 for n, axis in zip(data.shape, axes))
        root.create_dataset(str(index), data=data, chunks=chunks, compressor=compressor,
                            dimension_separator=separator)
        datasets.append({"path": str(index), "coordinateTransformations": [{"type": "scale", "scale": scale}]})
    axis_list = []
    for axis in axes:
        entry = {"name": axis, "type": {"t": "time", "c": "channel"}.get(axis, "space")}
        if axis in units:
            entry["unit"] = units[axis]
        axis_list.append(entry)
    root.attrs["multiscales"] = [{"version": "0.4", "name": "cells", "axes": axis_list, "datasets": datasets}]
    if labels:
        root.attrs["omero"] = {"channels": [{"label": label, "color": "FFFFFF"} for label in labels]}
    return path


def test_blosc_zstd_and_zlib_levels_load_as_the_numpy_array(tmp_path, cli):
    stack = cell_stack(channels=2, z=12, y=20, x=24)  # C, Z, Y, X; 20 and 24 are no multiples of 8
    half = stack[:, :, ::2, ::2].copy()
    store = write_ome_zarr(
        tmp_path / "cells.ome.zarr", [stack, half], "czyx",
        {"z": "nanometer", "y": "nanometer", "x": "nanometer"}, [[1, 1500, 500, 500], [1, 1500, 1000, 1000]],
        [numcodecs.Blosc(cname="zstd", clevel=5, shuffle=numcodecs.Blosc.SHUFFLE), numcodecs.Zlib(level=6)],
        labels=["DAPI", "GFP"])
    volume = tinviz.load(store)
    np.testing.assert_array_equal(volume.to_numpy(), stack)
    assert volume.channel_names == ["DAPI", "GFP"]
    assert volume.spacing_um == pytest.approx((0.5, 0.5, 1.5))

    printed = cli("info", "--json", store)
    assert printed.returncode == 0, printed.stderr
    info = json.loads(printed.stdout)
    assert info["size"] == [24, 20, 12]
    assert info["dtype"] == "uint16"
    assert info["inputs"][0]["format"] == "ome-zarr"
    assert info["inputs"][0]["spacing_from_file"] is True
    assert [level["size"] for level in info["inputs"][0]["levels"]] == [[24, 20, 12], [12, 10, 12]]
    assert info["inputs"][0]["levels"][1]["spacing_um"] == pytest.approx([1.0, 1.0, 1.5])
    assert info["channels"] == 2
    assert [s["name"] for s in info["stats"]] == ["DAPI", "GFP"]
    assert [s["max"] for s in info["stats"]] == [int(stack[c].max()) for c in range(2)]
    text = cli("info", store)
    assert "ome-zarr" in text.stdout, text.stdout


def test_zlib_tczyx_with_nested_chunks_and_eight_bits_takes_the_first_time_point(tmp_path):
    frames = np.stack([cell_stack(channels=3, z=6, y=10, x=9, dtype=np.uint8) for _ in range(2)])
    frames[1] = 255 - frames[1]
    store = write_ome_zarr(tmp_path / "series.zarr", [frames], "tczyx",
                           {"z": "micrometer", "y": "micrometer", "x": "micrometer"}, [[1, 1, 2, 0.25, 0.25]],
                           [numcodecs.Zlib(level=1)], separator="/")
    assert (store / "0" / "0" / "0" / "0" / "0" / "0").exists()  # "/"-separated chunk keys
    volume = tinviz.load(store)
    assert volume.dtype == "uint8"
    np.testing.assert_array_equal(volume.to_numpy(), frames[0])
    assert volume.spacing_um == pytest.approx((0.25, 0.25, 2))
    assert volume.channel_names == ["series:c0", "series:c1", "series:c2"]


def test_float32_maps_as_the_same_stack_in_a_tiff_and_missing_chunks_are_fill_value(tmp_path):
    rng = np.random.default_rng(5)
    stack = (rng.normal(size=(2, 9, 11)) * 30 + 100).astype(np.float32)  # Z, Y, X
    root = write_ome_zarr(tmp_path / "float.zarr", [stack], "zyx", {}, [[1, 1, 1]],
                          [numcodecs.Blosc(cname="lz4", shuffle=numcodecs.Blosc.BITSHUFFLE)])
    from_store = tinviz.load(root)
    from_numpy = tinviz.Volume.from_numpy(stack, spacing_um=(1, 1, 1))
    np.testing.assert_array_equal(from_store.to_numpy(), from_numpy.to_numpy())
    assert from_store.source_ranges == from_numpy.source_ranges

    sparse = zarr.open_group(str(tmp_path / "sparse.zarr"), mode="w")
    array = sparse.create_dataset("0", shape=(4, 16, 16), chunks=(2, 8, 8), dtype="<u2", fill_value=42,
                                  compressor=numcodecs.Zstd(level=3))
    array[0:2, 0:8, 8:16] = 7  # one chunk written; the others are never stored
    sparse.attrs["multiscales"] = [{"version": "0.4", "axes": [{"name": a, "type": "space"} for a in "zyx"],
                                    "datasets": [{"path": "0", "coordinateTransformations": [
                                        {"type": "scale", "scale": [1, 1, 1]}]}]}]
    expected = np.full((4, 16, 16), 42, np.uint16)
    expected[0:2, 0:8, 8:16] = 7
    np.testing.assert_array_equal(tinviz.load(tmp_path / "sparse.zarr").to_numpy()[0], expected)


def test_a_store_renders_as_the_same_stack_in_an_imagej_tiff_bit_for_bit(tmp_path, cli):
    stack = cell_stack(channels=2)
    spacing = (0.5, 0.5, 1.5)
    store = write_ome_zarr(tmp_path / "cells.zarr", [stack], "czyx", {a: "micrometer" for a in "zyx"},
                           [[1, 1.5, 0.5, 0.5]], [numcodecs.Blosc(cname="zstd", clevel=3)])
    tiff = tmp_path / "cells.tif"
    write_hyperstack(tiff, stack, spacing)
    outputs = []
    for name, path in (("zarr", store), ("tiff", tiff)):
        printed = cli("render", path, "--width", 64, "--height", 48, "--backend", "reference", "-o", tmp_path / name)
        assert printed.returncode == 0, printed.stderr
        outputs.append(read_png(tmp_path / name / "combined.png"))
    assert outputs[0].max() > 50
    np.testing.assert_array_equal(outputs[0], outputs[1])


def test_a_stores_own_levels_stand_in_for_the_pyramids_where_they_fit(tmp_path, cli):
    """Level 1 as zarr's [::2] (here brightened, so a frame shows which level it read) is read
    for `--lod on` frames instead of built; with its voxels half a voxel off the pyramid's
    (a translation), it is built, and the frame is the TIFF's bit for bit."""
    stack = cell_stack(channels=2, z=24, y=40, x=48)
    spacing = (0.5, 0.5, 0.5)
    half = np.minimum(stack[:, ::2, ::2, ::2].astype(np.uint32) + 4000, 65535).astype(np.uint16)
    scales = [[1, 0.5, 0.5, 0.5], [1, 1.0, 1.0, 1.0]]
    fitting = write_ome_zarr(tmp_path / "fitting.zarr", [stack, half], "czyx", {a: "micrometer" for a in "zyx"},
                             scales, [numcodecs.Zlib(), numcodecs.Blosc(cname="lz4")])
    shifted = write_ome_zarr(tmp_path / "shifted.zarr", [stack, half], "czyx", {a: "micrometer" for a in "zyx"},
                             scales, [numcodecs.Zlib(), numcodecs.Blosc(cname="lz4")])
    attributes = json.loads((shifted / ".zattrs").read_text())
    attributes["multiscales"][0]["datasets"][1]["coordinateTransformations"].append(
        {"type": "translation", "translation": [0, 0.25, 0.25, 0.25]})
    (shifted / ".zattrs").write_text(json.dumps(attributes))
    tiff = tmp_path / "cells.tif"
    write_hyperstack(tiff, stack, spacing)

    images = {}
    for name, path in (("fitting", fitting), ("shifted", shifted), ("tiff", tiff)):
        printed = cli("render", path, "--width", 64, "--height", 48, "--backend", "reference", "--lod", "on",
                      "--lod-bias", 2, "-o", tmp_path / name)
        assert printed.returncode == 0, printed.stderr
        images[name] = read_png(tmp_path / name / "combined.png").astype(int)
    assert images["tiff"].max() > 50
    assert np.abs(images["fitting"] - images["tiff"]).max() > 20, "the store's level 1 was not read"
    np.testing.assert_array_equal(images["shifted"], images["tiff"])

    info = json.loads(cli("info", "--json", shifted).stdout)
    assert info["inputs"][0]["levels"][1]["translation_um"] == pytest.approx([0.25, 0.25, 0.25])


def test_a_bad_store_is_one_line_naming_it(tmp_path, cli):
    store = write_ome_zarr(tmp_path / "bad.zarr", [cell_stack(channels=1)[0]], "zyx", {}, [[1, 1, 1]],
                           [numcodecs.Zlib()])
    chunk = store / "0" / "0.0.0"
    chunk.write_bytes(chunk.read_bytes()[:20])
    printed = cli("info", store)
    assert printed.returncode != 0
    assert printed.stderr.strip().count("\n") == 0, printed.stderr
    assert f"{store}: level \"0\": chunk 0.0.0: truncated or corrupt zlib data" in printed.stderr, printed.stderr


def test_chunks_under_other_names_than_the_separator_gives_are_warned_about(tmp_path, cli):
    stack = cell_stack(channels=1)[0]
    store = write_ome_zarr(tmp_path / "nested.zarr", [stack], "zyx", {}, [[1, 1, 1]], [None], separator="/")
    zarray = store / "0" / ".zarray"
    metadata = json.loads(zarray.read_text())
    metadata["dimension_separator"] = "."  # the chunks stay in 0/0/0, the metadata now says 0.0.0
    zarray.write_text(json.dumps(metadata))
    printed = cli("info", "--json", store)
    assert printed.returncode == 0, printed.stderr
    assert "none of the 18 chunk files of level \"0\" exists (keys like 0.0.0)" in printed.stderr, printed.stderr
    assert json.loads(printed.stdout)["stats"][0]["max"] == 0
