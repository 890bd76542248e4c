"""Scene validation: good scenes load with defaults; every kind of bad key is named."""

import pytest

from bouncelab.errors import SceneError
from bouncelab.scene import load_scene, validate_scene

GOOD = {
    "ball": {"radius_m": 0.003, "mass_kg": 0.0009, "beta": 0.0467},
    "drop": {"height_m": [0.09, 0.10], "count": 3},
}


def test_good_scene_fills_defaults():
    scene = validate_scene(GOOD)
    assert scene["drop"]["height_m"] == (0.09, 0.10)
    assert scene["drop"]["v_min_mps"] == 0.1
    assert "roughness" not in scene


@pytest.mark.parametrize(
    "patch, message",
    [
        ({"ball": {"radius_m": -1.0}}, "[ball] radius_m: must be > 0"),
        ({"ball": {"radius_m": "big"}}, "[ball] radius_m: must be a number"),
        ({"ball": {"colour": "red", "radius_m": 0.003}}, "[ball] colour: unknown key"),
        ({"planet": {}}, "unknown section [planet]"),
        ({"drop": {"height_m": [0.2, 0.1]}}, "[drop] height_m: [lo, hi] needs lo <= hi"),
        ({"drop": {"height_m": 0.1, "count": 1.5}}, "[drop] count: must be an integer"),
        (
            {"roughness": {"n_asperities": 10, "asperity_radius_m": 1e-6, "model": "magic"}},
            "[roughness] model: must be one of",
        ),
        ({"drop": {}}, "[drop] height_m: required key is missing"),
        ({"plate": {"field": "Modal"}}, "[plate] field: must be one of coherent, modal"),
    ],
)
def test_bad_keys_are_named(patch, message):
    raw = {**GOOD, **patch}
    with pytest.raises(SceneError) as exc:
        validate_scene(raw)
    assert message in str(exc.value)


def test_load_scene_file_errors(tmp_path):
    with pytest.raises(SceneError, match="no such file"):
        load_scene(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[ball\nradius_m = ")
    with pytest.raises(SceneError, match="not valid TOML"):
        load_scene(bad)
