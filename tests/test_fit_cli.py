"""Tests of `bouncelab fit`: inputs from analyse/simulate, cleaning counts, outputs, bad input."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from bouncelab.cli import main
from model.calibration import load_calibration, paper_calibration, sample_bouncing


@pytest.fixture(scope="module")
def paper_data():
    V, eps = sample_bouncing(paper_calibration(), n_sequences=300, rng=np.random.default_rng(7))
    return V, eps


def _analyse_like(V, eps, path, *, every_flag=40, every_nan=60):
    df = pd.DataFrame(
        {"sequence": 0, "i": np.arange(V.size), "V_mps": V, "eps": eps, "eps_err": 1e-4, "flag": ""}
    )
    df.loc[::every_flag, "flag"] = "missed?"
    df.loc[1::every_flag, "flag"] = "eps>1"  # informational: kept
    df.loc[2::every_nan, "eps"] = np.nan
    df.loc[2::every_nan, "flag"] = "end"  # the last impact of a drop: flagged, eps NaN
    df.loc[5::every_nan, "eps"] = np.nan  # unflagged NaN
    df.to_csv(path, index=False)
    return df


def _run(capsys, *argv):
    code = main(["fit", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def test_fit_analyse_output(tmp_path, capsys, paper_data):
    V, eps = paper_data
    df = _analyse_like(V, eps, tmp_path / "a.csv")
    out_json = tmp_path / "calib.json"
    code, out, err = _run(
        capsys,
        tmp_path / "a.csv",
        "--out",
        out_json,
        "--n-boot",
        20,
        "--bins",
        8,
        "--seed",
        3,
        "--table",
        tmp_path / "bins.csv",
    )
    assert code == 0, err
    n = len(df)
    flagged = int(((df["flag"] != "") & (df["flag"] != "eps>1")).sum())
    nan = int((df["eps"].isna() & (df["flag"] == "")).sum())
    assert f"{n} rows, {flagged} flagged rows skipped, {nan} NaN dropped" in out
    cal = load_calibration(out_json)
    assert cal["source"]["n_points"] == n - flagged - nan
    assert cal["source"]["files"][0]["used"] == n - flagged - nan
    eta = cal["laws"]["mean"]["params"]["eta"]
    assert abs(eta - 0.16) < 4 * cal["laws"]["mean"]["errors"]["eta"]
    assert "eta =" in out and "calibration written" in out
    assert len(pd.read_csv(tmp_path / "bins.csv")) == 8
    # same seed, same file: identical output (reproducible bootstrap)
    code, _, _ = _run(
        capsys,
        tmp_path / "a.csv",
        "--out",
        tmp_path / "c2.json",
        "--n-boot",
        20,
        "--bins",
        8,
        "--seed",
        3,
    )
    assert (
        json.loads(out_json.read_text())["laws"]
        == json.loads((tmp_path / "c2.json").read_text())["laws"]
    )
    # --keep-flagged keeps the flagged rows (those with a finite eps)
    code, out, _ = _run(
        capsys,
        tmp_path / "a.csv",
        "--out",
        tmp_path / "c3.json",
        "--n-boot",
        20,
        "--bins",
        8,
        "--keep-flagged",
    )
    assert code == 0 and "0 flagged rows skipped" in out


def test_fit_several_simulate_files_and_plots(tmp_path, capsys, paper_data):
    V, eps = paper_data
    half = V.size // 2
    for k, sl in enumerate((slice(0, half), slice(half, None))):
        pd.DataFrame(
            {
                "sequence": 0,
                "i": 1,
                "t_s": 0.0,
                "V_mps": V[sl],
                "Vpost_mps": 0.0,
                "eps": eps[sl],
                "part": "ball",
            }
        ).to_csv(tmp_path / f"s{k}.csv", index=False)
    code, out, err = _run(
        capsys,
        tmp_path / "s0.csv",
        tmp_path / "s1.csv",
        "--out",
        tmp_path / "c.json",
        "--plot",
        tmp_path / "figs",
        "--n-boot",
        20,
        "--bins",
        "0.1,0.3,0.6,1.0,1.5",
    )
    assert code == 0, err
    cal = load_calibration(tmp_path / "c.json")
    assert cal["source"]["n_points"] == V.size
    assert len(cal["source"]["bins"]) == 4
    assert [f["path"] for f in cal["source"]["files"]] == [
        str(tmp_path / "s0.csv"),
        str(tmp_path / "s1.csv"),
    ]
    for name in ("eps_vs_V", "histograms", "sigma_r", "laws", "gof"):
        png = tmp_path / "figs" / f"{name}.png"
        assert png.stat().st_size > 10_000
        assert png.read_bytes()[:4] == b"\x89PNG"


def test_fit_sparse_bins_flagged_and_excluded(tmp_path, capsys, paper_data):
    V, eps = paper_data
    V = np.concatenate([V, [2.0, 2.05, 2.1, 2.12, 2.15, 2.2]])
    eps = np.concatenate([eps, [0.9, 0.91, 0.92, 0.93, 0.90, 0.95]])
    pd.DataFrame({"V_mps": V, "eps": eps}).to_csv(tmp_path / "d.csv", index=False)
    code, out, err = _run(
        capsys,
        tmp_path / "d.csv",
        "--out",
        tmp_path / "c.json",
        "--n-boot",
        20,
        "--bins",
        "0.1,0.5,1.0,1.5,1.9,2.3",
    )
    assert code == 0, err
    cal = load_calibration(tmp_path / "c.json")
    excl = cal["source"]["excluded_bins"]
    assert {(b["V_lo"], b["n"]) for b in excl} == {(1.5, 0), (1.9, 6)}
    assert cal["V_range_mps"][1] == 1.5  # the laws' range: the bins they were fitted to


@pytest.mark.parametrize(
    "content, extra, message",
    [
        ("V_mps,flag\n0.5,\n", [], "missing column"),
        ("", [], "empty file"),
        ("V_mps,eps,flag\n0.5,0.9,missed?\n0.6,0.9,double?\n", [], "--keep-flagged"),
        ("V_mps,eps\n0.5,nan\n0.6,\n", [], "no usable"),
        ("V_mps,eps\n0.5,0.9\n0.6,0.91\n0.7,0.92\n", [], "speed bins have a fit"),
        ("V_mps,eps\n0.5,0.9\n", ["--bins", "0.5,0.4"], "bins"),
        ("V_mps,eps\n0.5,0.9\n", ["--bins", "x"], "--bins"),
        ("V_mps,eps\n0.5,0.9\n", ["--dV", "0"], "--dV"),
        ("V_mps,eps\n0.5,0.9\n", ["--n-boot", "3"], "--n-boot"),
    ],
)
def test_fit_bad_input(tmp_path, capsys, content, extra, message):
    f = tmp_path / "bad.csv"
    f.write_text(content)
    code, out, err = _run(capsys, f, "--out", tmp_path / "c.json", *extra)
    assert code == 2
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "c.json").exists()


def test_fit_missing_file(tmp_path, capsys):
    code, _, err = _run(capsys, tmp_path / "nope.csv", "--out", tmp_path / "c.json")
    assert code == 2 and "no such file" in err


def test_figures_return_figures_also_without_fitted_bins(paper_data):
    from matplotlib.figure import Figure

    from model import figures_stats as fs
    from model.stats import fit_bins, running_quantiles, sigma_r

    V, eps = paper_data
    V, eps = V[:3000], eps[:3000]
    bf = fit_bins(V, eps, bins=4, n_boot=20, rng=np.random.default_rng(0))
    empty = fit_bins(V[:8], eps[:8], bins=4, n_boot=0)  # every bin below 5 values
    assert len(empty.table) == 0
    figs = [
        fs.eps_vs_speed_figure(V, eps, running_quantiles(V, eps)),
        fs.bin_histograms_figure(V, eps, bf),
        fs.bin_histograms_figure(V, eps, empty),
        fs.sigma_r_figure(sigma_r(V, eps), binfits=bf),
        fs.gof_figure(V, eps, bf),
        fs.gof_figure(V, eps, empty),
    ]
    assert all(isinstance(f, Figure) for f in figs)
    assert len(figs[4].axes) == 4
