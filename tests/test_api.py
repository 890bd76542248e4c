"""The Python API (``import bouncelab``): the same results as the command-line tool.

Each function on real input (the sample data; the shared real recordings through
``real_dir``) gives what the command writes: the DataFrame equals the CSV read back, the
summary the JSON (without run times and paths), the files of ``save``/``write`` are the
command's bytes. Bad input raises the library's error naming the parameter, never
SystemExit. The doctests of ``bouncelab._api`` run here; a ``model.py`` in the working
folder is refused with one clear ImportError.
"""

from __future__ import annotations

import doctest
import functools
import importlib
import inspect
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import bouncelab
from bouncelab.cli import main
from bouncelab.messages import flag_words
from model.errors import BounceLabError, ParameterError

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO / "sample_data"
VOLATILE = {"elapsed_s", "x_real_time", "path", "out", "run_time_s", "cpu_time_s", "seconds"}


def _stable(obj):
    """``obj`` through JSON (tuples -> lists, NaN kept) without run-dependent fields."""
    if isinstance(obj, dict):
        return {
            k: _stable(v)
            for k, v in obj.items()
            if k not in VOLATILE and not k.endswith(("_per_s", "_per_cpu_s"))
        }
    if isinstance(obj, (list, tuple)):
        return [_stable(v) for v in obj]
    return obj


def _json(obj):
    from bouncelab.outputs import to_json

    return _stable(json.loads(to_json(obj)))


def _cli(argv, capsys) -> str:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert code == 0, err
    return out


def _same_table(df: pd.DataFrame, csv: Path) -> None:
    """The DataFrame equals the command's CSV read back (10 significant digits)."""
    back = pd.read_csv(csv, keep_default_na=False, na_values=[""])
    assert list(df.columns) == list(back.columns)
    assert len(df) == len(back)
    for c in df.columns:
        a, b = df[c], back[c]
        if pd.api.types.is_numeric_dtype(a):
            a, b = a.to_numpy(float), b.to_numpy(float)
            assert np.array_equal(np.isnan(a), np.isnan(b)), c
            ok = ~np.isnan(a)
            np.testing.assert_allclose(a[ok], b[ok], rtol=1e-9, atol=0, err_msg=c)
        else:
            assert a.fillna("").astype(str).tolist() == b.fillna("").astype(str).tolist(), c


# ---------------------------------------------------------------------------- analyse
@pytest.mark.parametrize("wav", sorted(SAMPLES.glob("*.wav")), ids=lambda p: p.stem)
def test_analyse_file_is_the_cli(wav, tmp_path, capsys):
    _cli(["analyse", wav, "--out", tmp_path / "cli"], capsys)
    res = bouncelab.analyse(wav)
    _same_table(res.impacts, tmp_path / "cli" / f"{wav.stem}.csv")
    cli_summary = json.loads((tmp_path / "cli" / f"{wav.stem}.json").read_text())
    assert _json(res.summary) == _stable(cli_summary)
    # save() writes the command's bytes
    res.save(tmp_path / "api")
    csv = (tmp_path / "api" / f"{wav.stem}.csv").read_bytes()
    assert csv == (tmp_path / "cli" / f"{wav.stem}.csv").read_bytes()
    api_summary = json.loads((tmp_path / "api" / f"{wav.stem}.json").read_text())
    assert _stable(api_summary) == _stable(cli_summary)


def test_analyse_real_recording_with_drag_is_the_cli(real_dir, tmp_path, capsys):
    wav = real_dir / "eepsmedia_pingpong.wav"
    ball = ["--ball-mass", "0.0027", "--ball-radius", "0.02", "--ball-mass-err", "1e-4"]
    _cli(["analyse", wav, "--out", tmp_path, "--error-method", "shift", *ball], capsys)
    speed = bouncelab.SpeedModel(ball_mass_kg=0.0027, ball_radius_m=0.02, ball_mass_err_kg=1e-4)
    res = bouncelab.analyse(wav, speed=speed)
    _same_table(res.impacts, tmp_path / "eepsmedia_pingpong.csv")
    cli_summary = json.loads((tmp_path / "eepsmedia_pingpong.json").read_text())
    assert _json(res.summary) == _stable(cli_summary)
    assert "air drag" in res.summary["speed_model"]
    eps = res.impacts["eps"].dropna()
    assert len(eps) > 20 and ((eps > 0.5) & (eps < 1.0)).mean() > 0.9


def test_analyse_real_recording_detector_options(real_dir, tmp_path, capsys):
    wav = real_dir / "mth337_pingpong.wav"
    _cli(["analyse", wav, "--out", tmp_path, "--snr-min", "20", "--method", "threshold"], capsys)
    det = bouncelab.DetectorSettings(snr_min=20.0)
    res = bouncelab.analyse(wav, detector=det, method="threshold")
    _same_table(res.impacts, tmp_path / "mth337_pingpong.csv")
    assert _json(res.summary) == _stable(
        json.loads((tmp_path / "mth337_pingpong.json").read_text())
    )


def test_analyse_array_equals_file(tmp_path):
    import soundfile as sf

    wav = SAMPLES / "rough_steel.wav"
    x, fs = sf.read(wav, dtype="float64", always_2d=True)
    from_file = bouncelab.analyse(wav)
    from_1d = bouncelab.analyse(x[:, 0], fs_Hz=fs)
    two = np.column_stack([1e-6 * np.random.default_rng(0).normal(size=len(x)), x[:, 0]])
    from_2d = bouncelab.analyse(two, fs_Hz=fs)  # the impulsive channel is chosen
    assert from_2d.summary["channel"] == 1
    for res in (from_1d, from_2d):
        pd.testing.assert_frame_equal(res.impacts, from_file.impacts)
    fig = from_1d.plot()
    assert len(fig.axes) >= 2


# ------------------------------------------------------------------ simulate, synth
def test_simulate_is_the_cli_and_dict_equals_path(tmp_path, capsys):
    toml = SAMPLES / "rough_steel.toml"
    _cli(["simulate", toml, "--out", tmp_path / "cli.csv", "--seed", 3, "--quiet"], capsys)
    res = bouncelab.simulate(toml, seed=3)
    res.save(tmp_path / "api.csv")
    assert (tmp_path / "api.csv").read_bytes() == (tmp_path / "cli.csv").read_bytes()
    from bouncelab.scene import load_scene

    again = bouncelab.simulate(load_scene(toml), seed=3)
    pd.testing.assert_frame_equal(again.impacts, res.impacts)
    assert set(res.figures()) == {
        "fig5_eps_vs_V.png",
        "fig6_sigma_r.png",
        "fig11_eps_histograms.png",
    }


def test_synth_is_the_cli(tmp_path, capsys):
    toml = SAMPLES / "robot_multidrop.toml"
    cli_wav, cli_truth = tmp_path / "cli.wav", tmp_path / "cli_truth.csv"
    _cli(["synth", toml, "--out", cli_wav, "--truth", cli_truth, "--seed", 3], capsys)
    rec = bouncelab.synth(toml, seed=3)
    rec.write(tmp_path / "api.wav", truth=tmp_path / "api_truth.csv")
    assert (tmp_path / "api.wav").read_bytes() == cli_wav.read_bytes()
    assert (tmp_path / "api_truth.csv").read_bytes() == cli_truth.read_bytes()
    _same_table(rec.truth, cli_truth)
    import soundfile as sf

    x, fs = sf.read(cli_wav, dtype="float64", always_2d=True)
    assert fs == rec.fs_Hz and np.array_equal(x, rec.samples)
    with pytest.raises(ParameterError, match="path"):
        rec.write(tmp_path / "api.flac")


# ----------------------------------------------------------------------------- fit
def test_fit_is_the_cli(tmp_path, capsys):
    truths = sorted(SAMPLES.glob("*_truth.csv"))
    out = tmp_path / "cal.json"
    table = tmp_path / "bins.csv"
    _cli(
        [
            "fit",
            *truths,
            "--bins",
            4,
            "--min-samples",
            10,
            "--seed",
            1,
            "--out",
            out,
            "--table",
            table,
        ],
        capsys,
    )
    res = bouncelab.fit(truths, bins=4, min_samples=10, seed=1)
    # the API's extrapolation warnings name its parameters, the CLI's file names its flags
    cal = json.loads(json.dumps(res.calibration))
    ext = cal.get("extrapolation", {})
    ext["warnings"] = [flag_words(w, "fit") for w in ext.get("warnings", [])]
    assert ext["warnings"], "this fit extrapolates: its warnings are part of the comparison"
    assert _json(cal) == _stable(json.loads(out.read_text()))
    _same_table(res.bins.table, table)
    # tables in memory give the same laws (the files' report names them "table k")
    frames = [pd.read_csv(p) for p in truths]
    mem = bouncelab.fit(frames, bins=4, min_samples=10, seed=1)
    assert mem.laws == res.laws


def test_fit_real_recording(real_dir):
    res = bouncelab.analyse(real_dir / "mth337_pingpong.wav")
    f = bouncelab.fit(res.impacts, bins=3, n_boot=20, min_samples=5)
    assert all(np.isfinite(v) for law in f.laws.values() for v in law.values())
    assert 0 < f.laws["eps_max"]["beta"] < 1


# -------------------------------------------------------------------------- budget
def test_budget_recording_is_the_cli(tmp_path, capsys):
    wav = SAMPLES / "rough_steel.wav"
    cli = json.loads(_cli(["budget", "--recording", wav, "--json", "--bins", 2], capsys))
    res = bouncelab.budget(recording=wav, bins=2)
    assert cli.pop("recording") == str(wav)  # the command adds the path it was given
    assert _json(res.summary) == _stable(cli)
    assert res.markdown().startswith("## Timing budget of rough_steel.wav")


def test_budget_scene_is_the_cli(tmp_path, capsys):
    toml = SAMPLES / "eccentric_glass_budget.toml"
    argv = ["budget", toml, "--json", "--drops", 3, "--sources", "timing", "--seed", 4]
    cli = json.loads(_cli(argv, capsys))
    res = bouncelab.budget(toml, drops=3, sources=["timing"], seed=4)
    assert _json(res.summary) == _stable(cli)
    assert res.plot().axes


# ---------------------------------------------------------------------------- cool
@pytest.mark.parametrize("law", ["constant:0.9", "stochastic"])
def test_cool_is_the_cli(law, tmp_path, capsys):
    argv = [
        "cool",
        "--cor",
        law,
        "--particles",
        3000,
        "--decades",
        2,
        "--seed",
        2,
        "--kernel",
        "serial",
        "--out",
        tmp_path / "cli.csv",
        "--json",
    ]
    cli = json.loads(_cli(argv, capsys))
    res = bouncelab.cool(law, particles=3000, decades=2, seed=2, kernel="serial")
    res.save(tmp_path / "api.csv")
    assert (tmp_path / "api.csv").read_bytes() == (tmp_path / "cli.csv").read_bytes()
    _same_table(res.curve, tmp_path / "cli.csv")
    api = _json(
        {
            k: (None if isinstance(v, float) and not np.isfinite(v) else v)
            for k, v in res.summary.items()
        }
    )
    assert api == _stable(cli)
    assert res.plot().axes


# ------------------------------------------------------------------------ bad input
SCENE = {"ball": {"radius_m": 0.003, "mass_kg": 0.0009}, "drop": {"height_m": 0.1, "count": 1}}
SIGNAL = np.zeros(4410)


@pytest.mark.parametrize(
    "call, needle",
    [
        (lambda: bouncelab.analyse(SIGNAL, fs_Hz=44100.0), None),  # good: silence, no impacts
        (lambda: bouncelab.analyse(SIGNAL), "fs_Hz"),
        (lambda: bouncelab.analyse(SIGNAL, fs_Hz=-1.0), "fs_Hz"),
        (lambda: bouncelab.analyse(SAMPLES / "rough_steel.wav", fs_Hz=48000.0), "fs_Hz"),
        (lambda: bouncelab.analyse(SIGNAL, fs_Hz=44100.0, g_mps2=0.0), "g_mps2"),
        (lambda: bouncelab.analyse(SIGNAL, fs_Hz=44100.0, method="nope"), "method"),
        (lambda: bouncelab.analyse(SIGNAL, fs_Hz=44100.0, split="nope"), "split"),
        (lambda: bouncelab.analyse(SIGNAL, fs_Hz=44100.0, channel=1), "channel"),
        (lambda: bouncelab.analyse(np.zeros((3, 3, 3)), fs_Hz=44100.0), "source"),
        (lambda: bouncelab.analyse(42, fs_Hz=44100.0), "source"),
        (
            lambda: bouncelab.analyse(
                SIGNAL, fs_Hz=44100.0, errors=bouncelab.TimingErrors(n_boot=1)
            ),
            "n_boot",
        ),
        (
            lambda: bouncelab.analyse(
                SIGNAL, fs_Hz=44100.0, speed=bouncelab.SpeedModel(ball_mass_kg=0.0027)
            ),
            "ball_radius_m",
        ),
        (
            lambda: bouncelab.analyse(
                SIGNAL, fs_Hz=44100.0, speed=bouncelab.SpeedModel(air_density_kgpm3=1.1)
            ),
            "air_density_kgpm3",
        ),
        (
            lambda: bouncelab.analyse(
                SIGNAL,
                fs_Hz=44100.0,
                speed=bouncelab.SpeedModel(
                    ball_mass_kg=0.0027, ball_radius_m=0.02, ball_radius_err_m=-1.0
                ),
            ),
            "ball_radius_err_m",
        ),
        (lambda: bouncelab.analyse(SIGNAL, fs_Hz=44100.0, threads=0), "threads"),
        (lambda: bouncelab.simulate(SCENE, seed=-1), "seed"),
        (lambda: bouncelab.simulate(3.0), "scene"),
        (lambda: bouncelab.simulate({"ball": SCENE["ball"]}), "[drop]"),
        (lambda: bouncelab.synth(SCENE, seed=1.5), "seed"),
        (lambda: bouncelab.fit(pd.DataFrame({"V_mps": [0.5], "eps": [0.9]}), dV_mps=0), "dV_mps"),
        (lambda: bouncelab.fit(pd.DataFrame({"V_mps": [0.5], "eps": [0.9]}), bins=0), "bins"),
        (lambda: bouncelab.fit(pd.DataFrame({"V_mps": [0.5], "eps": [0.9]}), bins=[2, 1]), "bins"),
        (lambda: bouncelab.fit(pd.DataFrame({"V": [0.5]})), "V_mps"),
        (lambda: bouncelab.fit(5), "data"),
        (lambda: bouncelab.budget(), "scene"),
        (lambda: bouncelab.budget(SCENE, channel=0), "channel"),
        (lambda: bouncelab.budget(recording="x.wav", drops=3), "drops"),
        (lambda: bouncelab.budget(SCENE, drops=0), "drops"),
        (lambda: bouncelab.cool("bogus", particles=100), "cor"),
        (lambda: bouncelab.cool("constant:0.9", particles=1), "particles"),
        (lambda: bouncelab.cool("constant:0.9", decades=0), "decades"),
        (lambda: bouncelab.cool("constant:0.9", until_T=2.0), "until_T"),
        (lambda: bouncelab.cool("constant:0.9", window_decades=-1.0), "window_decades"),
        (lambda: bouncelab.cool("constant:0.9", threads=0), "threads"),
        (lambda: bouncelab.cool("constant:0.9", kernel="gpu"), "kernel"),
        (lambda: bouncelab.cool("constant:0.9", extrapolate="far"), "extrapolate"),
        (lambda: bouncelab.cool("constant:1", particles=100), "until_tau"),
    ],
)
def test_bad_input_raises_the_library_error(call, needle):
    if needle is None:
        res = call()
        assert len(res.impacts) == 0 and res.summary["notes"]
        return
    with pytest.raises(BounceLabError) as info:
        call()
    assert needle in str(info.value)
    assert not isinstance(info.value, SystemExit)


# ---------------------------------------------------------------- the front door
def test_exports_are_keyword_only_and_documented():
    assert sorted(bouncelab.__all__) == sorted(bouncelab._EXPORTS)
    for name in bouncelab.__all__:
        obj = getattr(bouncelab, name)
        assert obj.__doc__, name
        if inspect.isfunction(obj):
            params = list(inspect.signature(obj).parameters.values())
            assert params[0].kind is inspect.Parameter.POSITIONAL_OR_KEYWORD, name
            assert all(p.kind is inspect.Parameter.KEYWORD_ONLY for p in params[1:]), name
            assert not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params), name
            for section in ("Parameters", "Returns", "Raises", "See Also", "Examples"):
                assert section in obj.__doc__, (name, section)
    with pytest.raises(AttributeError):
        bouncelab.no_such_name  # noqa: B018


API_MODULES = ["analyse", "simulate", "synth", "fit", "budget", "cool"]


@pytest.mark.parametrize(
    "module",
    [f"bouncelab._api.{m}" for m in API_MODULES] + ["acoustics.speed", "dsmc.compare"],
)
def test_doctests(module, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert res.attempted > 0 and res.failed == 0, res


@pytest.mark.parametrize("shadow", ["model.py", "acoustics.py", "dsmc/__init__.py"])
def test_a_local_module_shadowing_a_library_is_one_clear_error(shadow, tmp_path):
    path = tmp_path / shadow
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("x = 1\n")
    name = shadow.split("/")[0].removesuffix(".py")
    code = f"import sys; sys.path[:0] = ['', {str(REPO)!r}]; import bouncelab"
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert res.returncode != 0
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("ImportError: bouncelab: ")
    assert str(path) in last and f"library {name!r}" in last and "rename" in last
    ok = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert ok.returncode == 0, ok.stderr


# what pip (distlib) writes for [project.scripts] bouncelab = "bouncelab.cli:main"
CONSOLE_SCRIPT = """# -*- coding: utf-8 -*-
import re
import sys
from bouncelab.cli import main
if __name__ == '__main__':
    sys.argv[0] = re.sub(r'(-script\\.pyw|\\.exe)?$', '', sys.argv[0])
    sys.exit(main())
"""


@pytest.mark.parametrize("how", ["python -m", "console script"])
@pytest.mark.parametrize("shadow", ["model.py", "dsmc.py"])
def test_the_tool_started_beside_a_shadowing_module_says_one_line(how, shadow, tmp_path):
    """The shadowing check runs on importing the package, before the CLI's error handler
    exists: the tool still prints one line (no traceback) and exits 2."""
    work = tmp_path / "work"
    work.mkdir()
    (work / shadow).write_text("x = 1\n")
    if how == "python -m":
        start, path = ["-m", "bouncelab"], str(REPO)  # -m puts the working folder first
    else:
        script = tmp_path / "bin" / "bouncelab"
        script.parent.mkdir()
        script.write_text(CONSOLE_SCRIPT)
        start, path = [str(script)], f"{work}{os.pathsep}{REPO}"  # a PYTHONPATH with it
    env = {**os.environ, "PYTHONPATH": path}
    run = functools.partial(
        subprocess.run,
        [sys.executable, *start, "budget", "--help"],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    res = run()
    lines = res.stderr.splitlines()
    assert res.returncode == 2 and res.stdout == "" and len(lines) == 1, res.stderr
    name = shadow.removesuffix(".py")
    assert lines[0].startswith(f"bouncelab: {work / shadow} shadows bouncelab's library")
    assert f"library {name!r}" in lines[0] and "rename" in lines[0]
    (work / shadow).unlink()
    ok = run()
    assert ok.returncode == 0 and "usage: bouncelab budget" in ok.stdout, ok.stderr
