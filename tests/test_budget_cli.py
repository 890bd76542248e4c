"""`bouncelab budget` command line: outputs, JSON schema, one-line errors."""

from __future__ import annotations

import json

import pytest

from bouncelab.cli import main

SCENE_AIR = """
[ball]
radius_m = 0.02
mass_kg = 0.0027
beta = 0.0467
[air]
density_kgpm3 = 1.2
[drop]
height_m = 0.3
count = 2
v_min_mps = 0.5
"""


def _write(tmp_path, text, name="scene.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _one_line_error(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    err = [line for line in err if "budget:" in line or "error" in line]
    assert len(err) == 1, err
    return err[0]


@pytest.mark.parametrize(
    "argv_tail, text, needle",
    [
        (["no_such.toml"], None, "no such file"),
        (["scene.toml"], "[ball\nradius_m = 1", "not valid TOML"),
        (["scene.toml"], SCENE_AIR.replace("radius_m = 0.02", "radius_m = -1"), "radius_m"),
        (["scene.toml"], SCENE_AIR.replace("[air]", "[aire]"), "unknown section"),
        (["scene.toml", "--drops", "0"], SCENE_AIR, "--drops"),
        (["scene.toml", "--sources", "eccentricity"], SCENE_AIR, "not declared"),
        (["scene.toml", "--sources", ","], SCENE_AIR, "--sources"),
        (["scene.toml", "--bins", "0"], SCENE_AIR, "V_bins"),
        (["scene.toml", "--channel", "1"], SCENE_AIR, "--channel"),
        (["scene.toml", "--recording", "x.wav"], SCENE_AIR, "not both"),
        ([], SCENE_AIR, "give a scene file"),
        (["scene.toml", "--seed", "-1"], SCENE_AIR, "--seed"),
        (["scene.toml", "--plot", "scene.toml"], SCENE_AIR, "--plot"),
        (["scene.toml"], SCENE_AIR.split("[drop]")[0], "[drop]"),
        (["scene.toml"], SCENE_AIR.replace("v_min_mps = 0.5", "v_min_mps = 50"), "v_min_mps"),
        (
            ["scene.toml"],
            SCENE_AIR + "[recording]\nsample_rate_Hz = 8000\n[plate]\nsensor_x_m = [5.0]\n",
            "sensor",
        ),
        (["--recording", "missing.wav"], None, "missing.wav"),
        (["--recording", "scene.toml"], SCENE_AIR, "scene.toml"),
        (["--recording", "x.wav", "--drops", "3"], None, "--drops"),
    ],
)
def test_bad_input_is_one_line(tmp_path, capsys, monkeypatch, argv_tail, text, needle):
    monkeypatch.chdir(tmp_path)
    if text is not None:
        _write(tmp_path, text)
    report = tmp_path / "r.md"
    code = main(["budget", *argv_tail, "--report", str(report)])
    assert code == 2
    assert needle in _one_line_error(capsys)
    assert not report.exists()  # nothing half-written


def test_json_is_one_object_with_the_exact_schema(tmp_path, capsys):
    scene = _write(tmp_path, SCENE_AIR)
    report = tmp_path / "out" / "report.md"
    assert (
        main(
            [
                "budget",
                str(scene),
                "--json",
                "--seed",
                "3",
                "--drops",
                "2",
                "--report",
                str(report),
                "--plot",
                str(tmp_path / "fig"),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    obj = json.loads(out)  # exactly one JSON document on stdout
    assert set(obj) == {"sources", "total"}
    assert list(obj["sources"]) == ["air_drag"]
    for part in [obj["sources"]["air_drag"], obj["total"]]:
        assert set(part) == {"V_mps", "eps_bias", "eps_std", "rel_err_1m_eps", "seconds"}
        assert (
            len(part["V_mps"])
            == len(part["eps_bias"])
            == len(part["eps_std"])
            == len(part["rel_err_1m_eps"])
        )
        assert isinstance(part["seconds"], float) and part["seconds"] >= 0
    assert any(b is not None and b < 0 for b in obj["sources"]["air_drag"]["eps_bias"])
    text = report.read_text()
    assert "| air_drag |" in text and "**total**" in text and "time (s)" in text
    assert (tmp_path / "fig" / "scene_budget.png").stat().st_size > 1000
    assert not list(tmp_path.rglob("*.part*"))  # atomic outputs leave no temporary files


def test_markdown_to_stdout_and_source_subset(tmp_path, capsys):
    scene = _write(tmp_path, SCENE_AIR + "[wear]\nbeta_rate_per_impact = 1e-4\n")
    assert main(["budget", str(scene), "--sources", "wear", "--no-total", "--bins", "3"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("## Error budget of scene.toml")
    assert "| wear |" in out and "air_drag" not in out and "**total**" not in out
    rows = [line for line in out.splitlines() if line.startswith("| ") and "V (m/s)" not in line]
    assert len(rows) == 3


def test_recording_mode_on_a_real_recording(real_dir, tmp_path, capsys):
    rec = real_dir / "mth337_atomic_trampoline.wav"
    assert (
        main(
            [
                "budget",
                "--recording",
                str(rec),
                "--json",
                "--report",
                str(tmp_path / "r.md"),
                "--plot",
                str(tmp_path),
            ]
        )
        == 0
    )
    obj = json.loads(capsys.readouterr().out)
    assert set(obj["sources"]) == {"timing"}
    assert obj["overall"]["n"] >= 50
    assert 0 < obj["overall"]["eps_pick_std"] < obj["overall"]["eps_resid_std"]
    assert isinstance(obj["verdict"], str) and obj["verdict"]
    assert "Verdict" in (tmp_path / "r.md").read_text()
    assert (tmp_path / "mth337_atomic_trampoline_budget.png").exists()


def test_recording_without_impacts_is_a_clear_error(tmp_path, capsys):
    import numpy as np
    import soundfile as sf

    rec = tmp_path / "silence.wav"
    sf.write(rec, np.zeros(48000), 48000, subtype="PCM_16")
    assert main(["budget", "--recording", str(rec)]) == 2
    assert "usable impacts" in _one_line_error(capsys)
