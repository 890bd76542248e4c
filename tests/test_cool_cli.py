"""Tests of `bouncelab cool` (bouncelab/commands/cool.py)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from bouncelab.cli import main
from model import calibration as cal

JSON_KEYS = {
    "k",
    "k_err",
    "k_theory",
    "tau0",
    "tau0_theory",
    "collisions_per_particle",
    "accepted_per_s",
    "bound_violations",
}


def _run_json(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 1  # exactly one JSON object
    return json.loads(lines[0])


def test_constant_json_csv_and_plot(tmp_path, capsys):
    out = tmp_path / "T.csv"
    fig = tmp_path / "fig12.png"
    s = _run_json(
        [
            "cool",
            "--cor",
            "constant:0.9",
            "--particles",
            "5000",
            "--decades",
            "3",
            "--seed",
            "3",
            "--out",
            str(out),
            "--plot",
            str(fig),
            "--json",
        ],
        capsys,
    )
    assert JSON_KEYS <= set(s)
    assert s["k_theory"] == 2.0
    assert s["k"] == pytest.approx(2.0, abs=0.03)
    assert s["tau0_fixed_k"] == pytest.approx(s["tau0_theory"], rel=0.02)
    assert s["bound_violations"] == 0 and s["collisions_per_particle"] > 50
    df = pd.read_csv(out)
    assert list(df.columns) == ["tau", "T", "collisions_per_particle", "T_theory"]
    assert df["tau"].iloc[0] == 0 and df["T"].iloc[0] == pytest.approx(1.0)
    assert df["T"].iloc[-1] <= 1e-3 and np.all(np.diff(df["tau"]) > 0)
    assert fig.stat().st_size > 10_000


def test_stochastic_with_calibration_file_and_text_output(tmp_path, capsys):
    p = tmp_path / "calib.json"
    p.write_text(json.dumps(cal.build_paper_calibration()))
    code = main(
        [
            "cool",
            "--cor",
            f"stochastic:{p}",
            "--particles",
            "3000",
            "--decades",
            "2",
            "--out",
            str(tmp_path / "T.csv"),
        ]
    )
    out = capsys.readouterr().out
    assert code == 0
    assert "k = " in out and "bound violations: 0" in out and "collisions/s" in out


def test_viscoelastic_default_beta_and_reproducible(tmp_path, capsys):
    argv = [
        "cool",
        "--cor",
        "viscoelastic",
        "--particles",
        "2000",
        "--decades",
        "1",
        "--seed",
        "8",
        "--out",
        str(tmp_path / "a.csv"),
        "--json",
    ]
    a = _run_json(argv, capsys)
    b = _run_json(argv[:-3] + ["--out", str(tmp_path / "b.csv"), "--json"], capsys)
    assert a["k_theory"] == pytest.approx(5 / 3)
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()
    assert a["T_final"] == b["T_final"]


@pytest.mark.parametrize("kernel, tol", [("serial", 1e-12), ("blocked", 1e-6)])
def test_elastic_keeps_temperature(kernel, tol, tmp_path, capsys):
    # the blocked kernel stores float32 velocities: T is constant to float32 precision
    s = _run_json(
        [
            "cool",
            "--cor",
            "constant:1",
            "--particles",
            "2000",
            "--until-tau",
            "5",
            "--kernel",
            kernel,
            "--out",
            str(tmp_path / "T.csv"),
            "--json",
        ],
        capsys,
    )
    assert abs(s["T_final"] - 1.0) < tol and s["k"] is None
    assert s["kernel"] == kernel


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--cor", "bogus"], "unknown law"),
        (["--cor", "constant"], "needs a value"),
        (["--cor", "constant:abc"], "not a number"),
        (["--cor", "constant:1.5"], "eps"),
        (["--cor", "constant:-1"], "eps"),
        (["--cor", "constant:nan"], "finite"),
        (["--cor", "constant:1"], "until-tau"),
        (["--cor", "viscoelastic:-1"], "beta"),
        (["--cor", "viscoelastic:x"], "not a number"),
        (["--cor", "stochastic:/no/such/file.json"], "not found"),
        (["--cor", "stochastic:BAD"], "not valid JSON"),
        (["--cor", "stochastic:SCHEMA"], "schema"),
        (["--cor", "constant:0.9", "--particles", "1"], "particles"),
        (["--cor", "constant:0.9", "--decades", "1000"], "decades"),
        (["--cor", "constant:0.9", "--decades", "0"], "decades"),
        (["--cor", "constant:0.9", "--until", "2"], "until"),
        (["--cor", "constant:0.9", "--window", "-1"], "window"),
        (["--cor", "constant:0.9", "--threads", "0"], "--threads"),
        (["--cor", "constant:0.9", "--threads", "999"], "--threads"),
    ],
)
def test_bad_input_one_line(extra, match, tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{oops")
    schema = tmp_path / "schema.json"
    schema.write_text(json.dumps({"schema": "other", "version": 1}))
    extra = [x.replace("BAD", str(bad)).replace("SCHEMA", str(schema)) for x in extra]
    out = tmp_path / "T.csv"
    code = main(
        [
            "cool",
            *extra,
            "--out",
            str(out),
            "--particles" if "--particles" not in extra else "--seed",
            "100" if "--particles" not in extra else "0",
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and match in err[0], err
    assert not out.exists()


def test_end_to_end_with_a_fitted_calibration(tmp_path, capsys):
    """paper-like data -> model.calibrate (what `bouncelab fit` writes) -> `bouncelab cool`."""
    from bouncelab.outputs import write_json
    from model.calibrate import calibrate
    from model.calibration import sample_bouncing

    rng = np.random.default_rng(1)
    V, eps = sample_bouncing(cal.paper_calibration(), n_sequences=1000, rng=rng)[:2]
    c = calibrate(V, eps, bins=10, n_boot=30, rng=rng)
    p = tmp_path / "fit.json"
    write_json(c, p)
    s = _run_json(
        [
            "cool",
            "--cor",
            f"stochastic:{p}",
            "--particles",
            "20000",
            "--decades",
            "4",
            "--seed",
            "2",
            "--out",
            str(tmp_path / "T.csv"),
            "--json",
        ],
        capsys,
    )
    eta = c["laws"]["mean"]["params"]["eta"]
    assert s["k_theory"] == pytest.approx(2 / (1 + eta), abs=1e-12)  # the calibration's eta
    assert s["k"] == pytest.approx(s["k_theory"], abs=0.02)
    assert s["k"] == pytest.approx(s["k_theory_window"], abs=0.01)
    assert s["bound_violations"] == 0
    e_eta = c["laws"]["mean"]["errors"]["eta"]
    assert s["k_theory_err"] == pytest.approx(2 * e_eta / (1 + eta) ** 2, rel=1e-12)


@pytest.mark.parametrize("cor", ["constant:-0.5", "constant:0"])
def test_until_and_negative_or_zero_eps(cor, tmp_path, capsys):
    s = _run_json(
        [
            "cool",
            "--cor",
            cor,
            "--particles",
            "3000",
            "--until",
            "0.01",
            "--out",
            str(tmp_path / "T.csv"),
            "--json",
        ],
        capsys,
    )
    assert s["T_final"] <= 0.01 and s["reached_target"]
    assert s["k"] == pytest.approx(2.0, abs=0.1)  # Haff for any constant eps


def test_extrapolation_is_reported(tmp_path, capsys):
    s = _run_json(
        [
            "cool",
            "--cor",
            "stochastic",
            "--particles",
            "2000",
            "--decades",
            "2",
            "--out",
            str(tmp_path / "T.csv"),
            "--json",
        ],
        capsys,
    )
    assert "extrapolated" not in s["fit_note"]  # the paper's laws: V from 0 to 1.4 m/s
    assert s["typical_gn_range"][1] == pytest.approx(2 / np.sqrt(np.pi))
    d = cal.build_paper_calibration()
    d["V_range_mps"] = [0.1, 1.4]  # like a fit of bouncing data
    p = tmp_path / "c.json"
    p.write_text(json.dumps(d))
    s = _run_json(
        [
            "cool",
            "--cor",
            f"stochastic:{p}",
            "--particles",
            "2000",
            "--decades",
            "3",
            "--out",
            str(tmp_path / "T.csv"),
            "--json",
        ],
        capsys,
    )
    assert "extrapolated" in s["fit_note"]  # <|g_n|> ~ 0.036 at T = 1e-3


def test_clamp_mode_sets_the_note_and_the_exponent_error_together(tmp_path, capsys):
    """The calibration's clamp mode, read once in dsmc.compare.compare_with_theory, drives
    both the note (clamped, not extrapolated) and k_theory_err (eta's error does not carry
    to a gas whose laws are held constant below the range)."""
    d = cal.build_paper_calibration()
    d["V_range_mps"] = [0.1, 1.4]
    d["laws"]["mean"]["errors"] = {"eta": 0.01}
    p = tmp_path / "c.json"
    p.write_text(json.dumps(d))
    argv = ["cool", "--cor", f"stochastic:{p}", "--particles", "2000", "--decades", "3"]
    argv += ["--out", str(tmp_path / "T.csv"), "--json"]
    s = _run_json(argv, capsys)
    assert "the laws are extrapolated" in s["fit_note"] and "clamp" not in s["fit_note"]
    assert s["k_theory_err"] == pytest.approx(2 * 0.01 / 1.16**2, rel=1e-12)
    s = _run_json([*argv, "--extrapolate", "clamp"], capsys)
    assert "clamped to the range's end values (--extrapolate clamp)" in s["fit_note"]
    assert "extrapolated" not in s["fit_note"] and s["k_theory_err"] == 0.0


def test_a_reason_is_noted_once(tmp_path):
    """Theory, exponent and fit fail for the same reason: the note says it once."""
    from bouncelab import cool

    res = cool("stochastic", particles=500, decades=1.0, seed=1, extrapolate="clamp")
    parts = res.summary["fit_note"].split("; ")
    assert len(parts) == len(set(parts)), res.summary["fit_note"]
    assert any("clamped gas does not cool" in p for p in parts)
