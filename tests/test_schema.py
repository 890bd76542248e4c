"""The scene schema where each library declares it (model.schema, model.scene, acoustics.scene)."""

import re

import pytest

from acoustics import scene as measurement
from bouncelab import scene as scene_file
from model import scene as model_scene
from model.errors import SceneError
from model.schema import REQUIRED, Key, check_value, validate_section, validate_sections


class Bad:
    """An expected error message (parametrised next to the good values)."""

    def __init__(self, message):
        self.message = message


def test_a_scene_file_holds_the_sections_of_both_libraries_once():
    assert not set(model_scene.SECTIONS) & set(measurement.SECTIONS)
    assert scene_file.SECTIONS == {**model_scene.SECTIONS, **measurement.SECTIONS}
    assert {"ball", "drop", "wear"} <= set(model_scene.SECTIONS)
    assert {"plate", "recording", "noise", "drops"} <= set(measurement.SECTIONS)


@pytest.mark.parametrize(
    ("validate", "raw", "message"),
    [
        (model_scene.validate_model_scene, {"plate": {}}, "unknown section [plate]"),
        (measurement.validate_measurement_sections, {"ball": {}}, "unknown section [ball]"),
        (model_scene.validate_model_scene, {"ball": {"radius_m": 1e-7}}, "(a micron)"),
        (measurement.validate_measurement_sections, {"noise": {"white_rms": 2.0}}, "<= 1"),
    ],
)
def test_each_library_validates_only_its_sections(validate, raw, message):
    with pytest.raises(SceneError, match=re.escape(message)):
        validate(raw)


def test_library_validators_agree_with_the_scene_file():
    """A section validated by its library equals the same section validated from a file."""
    raw = {"ball": {"radius_m": 0.003, "mass_kg": 0.0009}, "plate": {"thickness_m": 0.004}}
    whole = scene_file.validate_scene(raw)
    assert model_scene.validate_model_scene({"ball": raw["ball"]})["ball"] == whole["ball"]
    plate = measurement.validate_measurement_sections({"plate": raw["plate"]})["plate"]
    assert plate == whole["plate"]


@pytest.mark.parametrize(
    ("key", "value", "result"),
    [
        (Key("float", lo=0.0, lo_open=True), 2, 2.0),
        (Key("int", hi=3), 3, 3),
        (Key("range", lo=0.0), [0.1, 0.2], (0.1, 0.2)),
        (Key("range", lo=0.0), 0.1, (0.1, 0.1)),
        (Key("floats", lo=0.0), [1, 2.5], [1.0, 2.5]),
        (Key("bool"), True, True),
        (Key("str", choices=("a", "b")), "b", "b"),
        (Key("float", lo=0.0, lo_open=True), 0.0, Bad("must be > 0")),
        (Key("int"), 1.5, Bad("must be an integer")),
        (Key("float"), float("nan"), Bad("must be finite")),
        (Key("float"), True, Bad("must be a number")),
        (Key("range"), [0.2, 0.1], Bad("[lo, hi] needs lo <= hi")),
        (Key("floats"), [], Bad("must be a non-empty list")),
        (Key("str", choices=("a", "b")), "c", Bad("must be one of a, b")),
    ],
)
def test_check_value_good_and_bad(key, value, result):
    if isinstance(result, Bad):
        with pytest.raises(SceneError, match=re.escape(f"[s] k: {result.message}")):
            check_value("s", "k", key, value)
    else:
        assert check_value("s", "k", key, value) == result


def test_validate_section_fills_defaults_and_requires():
    spec = {"a": Key("float"), "b": Key("int", 3), "c": Key("str", None)}
    assert REQUIRED is Key("float").default
    assert validate_section("s", {"a": 1}, spec) == {"a": 1.0, "b": 3, "c": None}
    with pytest.raises(SceneError, match=r"\[s\] a: required key is missing"):
        validate_section("s", {}, spec)
    with pytest.raises(SceneError, match=r"\[s\] must be a table"):
        validate_section("s", 1, spec)


def test_validate_sections_runs_the_cross_checks():
    seen = []
    scene = validate_sections({"s": {}}, {"s": {"b": Key("int", 3)}}, checks=[seen.append])
    assert seen == [scene] and scene == {"s": {"b": 3}}
