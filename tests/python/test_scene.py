"""Scenes from dicts and files and back, validated exactly as the CLI validates scene files."""
import json

import numpy as np
import pytest

import tinviz
from conftest import cell_stack

SCENE = {
    "channels": [
        {"name": "membrane", "color": [0.1, 1.0, 0.2], "window": [20, 900],
         "transfer": {"ramp": [0.2, 1.0], "max_opacity": 0.4}, "preprocess": [{"median": 3}]},
        {"color_ramp": [[0, [0, 0, 0]], [500, [1, 0.5, 0]]], "visible": False},
    ],
    "camera": {"eye": [2.0, 2.5, -30.0], "look_at": [2.4, 2.0, 3.6], "up": [0, -1, 0], "fov_deg": 35},
    "lighting": {"shading": False},
    "render": {"width": 64, "height": 48, "mode": "mip"},
    "background": [0.1, 0.1, 0.1],
}


def test_a_dict_round_trips_through_scene_and_file(tmp_path):
    scene = tinviz.Scene(SCENE)
    again = tinviz.Scene(scene.to_dict())
    assert again == scene
    assert scene.to_dict()["channels"][0]["window"] == [20, 900]
    assert scene.to_dict()["camera"]["fov_deg"] == 35
    assert scene.to_dict()["render"]["mode"] == "mip"
    path = tmp_path / "scene.json"
    scene.save(path)
    assert tinviz.Scene.load(path) == scene
    assert json.loads(path.read_text()) == scene.to_dict()
    assert tinviz.Scene(SCENE) != tinviz.Scene()


def test_numpy_numbers_are_taken_as_numbers():
    scene = tinviz.Scene({"channels": [{"window": np.array([10, 200], np.int64), "color": [np.float32(1), 0, 0]}],
                          "render": {"width": np.int32(40)}})
    assert scene.to_dict()["channels"][0]["window"] == [10, 200]
    assert scene.to_dict()["render"]["width"] == 40


BAD = [
    ({"channels": [{"window": [900, 20]}]}, "channels[0].window: low must be below high"),
    ({"render": {"width": 0}}, "render.width: 0 is outside [1, 16384]"),
    ({"camera": {"fov": 30}}, "camera.fov: unknown field"),
    ({"channels": [{"color": [1, 2, 0]}]}, "channels[0].color: element 1 = 2 is outside [0, 1]"),
    ({"channels": [{"preprocess": [{"median": 4}]}]},
     "channels[0].preprocess[0].median: 4 is not an odd size from 3 to 15"),
    ({"render": {"mode": "xray"}}, "render.mode: \"xray\": expected composite, mip, additive or iso"),
    ({"channels": {"window": [1, 2]}}, "channels: expected an array of channel objects"),
]


@pytest.mark.parametrize("settings, problem", BAD, ids=[b[1].split(":")[0] for b in BAD])
def test_bad_scenes_raise_the_clis_one_line_message(settings, problem, tmp_path, cli):
    with pytest.raises(tinviz.Error) as from_dict:
        tinviz.Scene(settings)
    assert str(from_dict.value) == f"scene: {problem}"
    # A scene file gives the message `tinviz render --scene` prints, file name and all.
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(settings))
    with pytest.raises(tinviz.Error) as from_file:
        tinviz.Scene.load(path)
    assert str(from_file.value) == f"{path}: {problem}"
    printed = cli("render", "--demo", "--scene", path, "-o", tmp_path / "out")
    assert printed.returncode != 0
    assert str(from_file.value) in printed.stderr


def test_syntax_errors_name_the_line_and_column(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{\n  "render": {"width": 64,,}\n}\n')
    with pytest.raises(tinviz.Error, match=rf"^{path}: JSON syntax error at line 2, column"):
        tinviz.Scene.load(path)


def test_values_json_cannot_hold_are_refused():
    with pytest.raises(tinviz.Error, match=r"^scene: Out of range float values are not JSON compliant"):
        tinviz.Scene({"camera": {"fov_deg": float("nan")}})
    with pytest.raises(tinviz.Error, match=r"^scene: object is not a JSON value|^scene: .*not a JSON value"):
        tinviz.Scene({"camera": {"fov_deg": object()}})
    with pytest.raises(tinviz.Error, match=r"^scene: expected a dict in the scene-file format, got list"):
        tinviz.Scene([1, 2])


def test_a_scene_that_does_not_fit_the_volume_is_refused_at_render():
    volume = tinviz.Volume.from_numpy(cell_stack(channels=2), spacing_um=(1, 1, 1))
    scene = tinviz.Scene({"channels": [{}, {}, {}]})
    with pytest.raises(tinviz.Error, match=r"^scene: channels: the scene describes 3 channels but the volume has 2$"):
        scene.check(volume)
    with pytest.raises(tinviz.Error, match=r"^scene: channels: the scene describes 3 channels but the volume has 2$"):
        tinviz.render(volume, scene, backend="reference")
    # A window that misses the data: resolved, then refused with the field named.
    with pytest.raises(tinviz.Error, match=r"channels\[0\]"):
        tinviz.Scene({"channels": [{"window": [70000, 80000]}]}).check(volume)
