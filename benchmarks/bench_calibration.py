"""Calibration of ``tau_err_s`` and ``eps_err`` (issue 10).

Synthetic part: bouncelab's sample scenes (``sample_data/*.toml``) rendered by
``acoustics.synth`` at 44.1, 48 and 96 kHz with both wave fields and white noise at an
SNR of 20-50 dB (median impact amplitude over the noise RMS), then
``acoustics.pipeline.analyse_recording``; each detection within 1 ms of a true arrival is
that impact. For ``eps`` the normalised error is ``(eps - eps_truth) / eps_err``; for
``tau`` it is ``(tau - tau_truth - median offset) / tau_err_s``: the picker's constant
offset from the true arrival (its onset definition) is subtracted per recording, as it
cancels in Eq. (2) (the error bars cover the scatter, not that bias). Reported: the
share of |z| <= 1 (target 0.60-0.76), <= 2 (0.92-0.98) and the RMS of z (0.8-1.25).

Real recordings (``/work/shared/real/*.wav``): no truth, so a self-consistency check, the
normalised residuals of eps about a smooth law of V (leave-one-out running median of the
10 impacts nearest in V, acoustics.recording_budget) divided by eps_err: where timing
dominates the scatter their RMS is ~1 (> 1 where the ball itself scatters).

``--diagnose``: per synthetic scene, the pick errors against ``tau_err_s``'s terms, the
impact's amplitude, V, distance and SNR, their correlation from one impact of a drop to
the next, and the AIC change point's disagreement (issue 10, round 2).

Run: ``PYTHONPATH=. python benchmarks/bench_calibration.py [--diagnose] [--error-method ...]``
"""

from __future__ import annotations

import argparse
import copy
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import soundfile as sf

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from acoustics.pipeline import analyse_recording  # noqa: E402
from acoustics.synth import render_recording, simulation_scene, synthesise_scene  # noqa: E402
from bouncelab.scene import validate_scene  # noqa: E402
from model.simulate import simulate_scene  # noqa: E402

SCENES = ("rough_steel", "eccentric_glass", "robot_multidrop")
MATCH_S = 1e-3


def scene_variant(name: str, fs_Hz: int, field: str, snr_dB: float, drops: int | None, seed: int):
    """The sample scene ``name`` at ``fs_Hz`` with ``field`` and white noise at ``snr_dB``."""
    with open(ROOT / "sample_data" / f"{name}.toml", "rb") as f:
        raw = tomllib.load(f)
    raw["recording"]["sample_rate_Hz"] = fs_Hz
    raw.setdefault("plate", {})["field"] = field
    if drops is not None:
        raw["drop"]["count"] = drops
        if "count" in raw.get("drops", {}):
            raw["drops"]["count"] = drops
    scene = validate_scene(copy.deepcopy(raw))
    impacts = simulate_scene(simulation_scene(scene), rng=np.random.default_rng(seed))
    _, _, truth = render_recording(impacts, scene, rng=np.random.default_rng(seed))
    rms = float(np.median(truth["amplitude"])) * 10 ** (-snr_dB / 20)
    noise = raw.setdefault("noise", {})
    noise["white_rms"] = rms
    if "pink_rms" in noise:
        noise["pink_rms"] = rms
    scene = validate_scene(copy.deepcopy(raw))
    return scene, impacts


def z_scores(table: pd.DataFrame, truth: pd.DataFrame) -> dict:
    """Normalised errors of the detections matched to the true impacts.

    A detection within 1 ms of a true arrival is that impact. ``eps`` is compared only
    where its three times are three consecutive true impacts of one drop matched to
    three consecutive detections of one detected sequence (else it is another ratio).
    """
    t_tru = truth["tau_s"].to_numpy()
    empty = {
        "recall": 0.0,
        "offset_us": np.nan,
        "z_tau": np.zeros(0),
        "z_eps": np.zeros(0),
        "snr_tau": np.zeros(0),
        "faint_tau": np.zeros(0, dtype=bool),
        "dt_tau_us": np.zeros(0),
        "tau_err_med_us": np.nan,
    }
    if len(table) == 0 or t_tru.size == 0:
        return empty
    t_det = table["tau_s"].to_numpy()
    d = np.abs(t_det[:, None] - t_tru[None, :])
    j = d.argmin(axis=0)
    ok = d[j, np.arange(t_tru.size)] <= MATCH_S
    if not ok.any():
        return empty
    off = t_det[j] - t_tru
    med = np.median(off[ok])
    z_tau = ((off - med) / table["tau_err_s"].to_numpy()[j])[ok]
    snr_tau = truth["local_snr_dB"].to_numpy()[ok] if "local_snr_dB" in truth else None
    faint = table["flag"].astype(str).str.contains("faint").to_numpy()[j][ok]
    dt_us = 1e6 * (off - med)[ok]  # pick - truth - the recording's median offset
    seq_t = truth["sequence"].to_numpy()
    seq_d = table["sequence"].to_numpy()
    eps_ok = np.zeros(t_tru.size, dtype=bool)
    for k in range(1, t_tru.size - 1):
        if ok[k - 1] and ok[k] and ok[k + 1] and seq_t[k - 1] == seq_t[k] == seq_t[k + 1]:
            jj = j[k - 1 : k + 2]
            eps_ok[k] = (
                jj[1] == jj[0] + 1
                and jj[2] == jj[1] + 1
                and (seq_d[jj[0]] == seq_d[jj[1]] == seq_d[jj[2]])
            )
    eps_m = table["eps"].to_numpy()[j]
    err = table["eps_err"].to_numpy()[j]
    z_eps = (eps_m - truth["eps"].to_numpy()) / err
    z_eps = z_eps[eps_ok & np.isfinite(z_eps)]
    return {
        "recall": float(ok.mean()),
        "offset_us": 1e6 * med,
        "z_tau": z_tau,
        "snr_tau": snr_tau,
        "faint_tau": faint,
        "dt_tau_us": dt_us,
        "z_eps": z_eps,
        "tau_err_med_us": 1e6 * float(np.median(table["tau_err_s"].to_numpy()[j][ok])),
    }


def stats(z: np.ndarray) -> tuple[float, float, float, int]:
    z = np.asarray(z)
    if z.size == 0:
        return (np.nan, np.nan, np.nan, 0)
    a = np.abs(z)
    return float(np.mean(a <= 1)), float(np.mean(a <= 2)), float(np.sqrt(np.mean(z**2))), z.size


def in_target(c1, c2, rms) -> bool:
    return 0.60 <= c1 <= 0.76 and 0.92 <= c2 <= 0.98 and 0.8 <= rms <= 1.25


def synthetic_recordings(args, tmp: Path):
    """Yield ``(name, fs, field, snr, wav, csv)`` for every sample-scene variant of the table,
    each rendered to ``tmp`` (the same two files, overwritten for the next variant)."""
    for name in args.scenes:
        for fs in args.rates:
            for field in args.fields:
                for snr in args.snr:
                    scene, impacts = scene_variant(name, fs, field, snr, args.drops, args.seed)
                    wav, csv = tmp / "rec.wav", tmp / "truth.csv"
                    synthesise_scene(
                        scene,
                        rng=np.random.default_rng(args.seed),
                        out_path=wav,
                        truth_path=csv,
                        impacts=impacts,
                    )
                    yield name, fs, field, snr, wav, csv


def run_synthetic(args, tmp: Path) -> list[dict]:
    rows = []
    for name, fs, field, snr, wav, csv in synthetic_recordings(args, tmp):
        t0 = time.perf_counter()
        table, summ = analyse_recording(wav, **args.error_opts)
        el = time.perf_counter() - t0
        r = z_scores(table, pd.read_csv(csv))
        row = _row(r, name, fs, field, snr)
        row["x_real_time"] = summ["duration_s"] / el
        rows.append(row)
        print(_line(row), flush=True)
    return rows


DIAG_HEADER = (
    "| scene | fs kHz | field | SNR dB | n | dt RMS µs | dt robust std µs | share abs(dt) > 5 "
    "robust std | median tau_err µs (before the shape-bias term) | median shape / LS / "
    "noise-bias µs | corr(dt, amplitude) | corr(dt, V) | corr(dt, distance) | corr(dt, SNR) | "
    "lag-1 corr of dt in a drop | var(2nd diff of dt) / (6 var dt) | share with precursor | "
    "RMS (AIC - pick, about median) µs | corr(dt, AIC - pick) |\n" + "|---" * 19 + "|"
)


def diagnose(table: pd.DataFrame, truth: pd.DataFrame, x: np.ndarray, fs_Hz: float) -> str:
    """One row of the diagnosis of the pick errors ``dt`` (pick - truth - the recording's
    median offset) against ``tau_err_s``'s terms (acoustics.uncertainty.pick_uncertainty
    re-run on the detected picks) and the truth's amplitude, V, distance, local SNR."""
    from acoustics import uncertainty

    t_tru, t_det = truth["tau_s"].to_numpy(), table["tau_s"].to_numpy()
    d = np.abs(t_det[:, None] - t_tru[None, :])
    j = d.argmin(axis=0)
    ok = d[j, np.arange(t_tru.size)] <= MATCH_S
    off = t_det[j] - t_tru
    dt = (off - np.median(off[ok]))[ok] * 1e6
    pu = uncertainty.pick_uncertainty(
        x,
        fs_Hz=fs_Hz,
        tau_s=t_det,
        noise_power=uncertainty._noise_power(table),
        precursor_error=True,
    ).iloc[j[ok]]
    tr = truth[ok]
    mad = 1.4826 * np.median(np.abs(dt - np.median(dt)))
    a, b, dd = [], [], []
    for _, g in pd.DataFrame({"s": tr["sequence"].to_numpy(), "dt": dt}).groupby("s"):
        v = g["dt"].to_numpy()
        a += list(v[:-1])
        b += list(v[1:])
        dd += list(v[2:] - 2 * v[1:-1] + v[:-2])
    aic = pu["tau_alt_aic_s"].to_numpy()
    pre = np.isfinite(aic)
    r = 1e6 * (aic - np.nanmedian(aic)) if pre.any() else aic

    def corr(u, v):
        return float(np.corrcoef(u, v)[0, 1]) if len(u) > 2 else np.nan

    us = 1e6
    cols = [
        str(len(dt)),
        np.sqrt(np.mean(dt**2)),
        mad,
        np.mean(np.abs(dt) > 5 * mad),
        us * np.median(pu["tau_err_s"]),
        f"{us * np.median(pu['tau_err_shape_s']):.2f} / {us * np.median(pu['tau_err_noise_s']):.2f}"
        f" / {us * np.median(pu['tau_err_noise_bias_s']):.2f}",
        corr(dt, tr["amplitude"]),
        corr(dt, tr["V_true_mps"]),
        corr(dt, tr["distance_m"]),
        corr(dt, table["snr_dB"].to_numpy()[j[ok]]),
        corr(a, b),
        np.var(dd) / (6 * np.var(dt)) if dd else np.nan,
        pre.mean(),
        np.sqrt(np.mean(r[pre] ** 2)) if pre.any() else np.nan,
        corr(dt[pre], r[pre]) if pre.sum() > 2 else np.nan,
    ]
    return " | ".join(c if isinstance(c, str) else f"{c:.2f}" for c in cols)


def run_diagnose(args, tmp: Path) -> None:
    """The diagnosis table (``--diagnose``): per scene, what the pick errors are."""
    print(DIAG_HEADER)
    for name, fs, field, snr, wav, csv in synthetic_recordings(args, tmp):
        table, _ = analyse_recording(wav, **args.error_opts)
        x, _ = sf.read(str(wav), always_2d=True)
        row = diagnose(table, pd.read_csv(csv), x[:, 0], fs)
        print(f"| {name} | {fs / 1000:g} | {field} | {snr:.0f} | {row} |", flush=True)


def run_stress(args) -> list[dict]:
    """The independent stress generator's recordings (benchmarks/stress_gen.py)."""
    from stress_gen import make_stress_recording

    from acoustics.pipeline import analyse_signal

    rows = []
    for seed in range(args.stress_seed, args.stress_seed + args.stress_files):
        rec = make_stress_recording(seed)
        x = rec.x if rec.x.ndim == 1 else rec.x[:, 0]
        t0 = time.perf_counter()
        table, summ = analyse_signal(x, fs_Hz=rec.fs_Hz, **args.error_opts)
        el = time.perf_counter() - t0
        truth = rec.truth.rename(columns={"drop": "sequence"})
        r = z_scores(table, truth)
        snr = truth["local_snr_dB"].to_numpy()
        rows.append(
            {
                "seed": seed,
                "fs_kHz": rec.fs_Hz / 1000,
                "recall": r["recall"],
                "z_tau": r["z_tau"],
                "z_eps": r["z_eps"],
                "snr_tau": r["snr_tau"],
                "faint_tau": r["faint_tau"],
                "dt_tau_us": r["dt_tau_us"],
                "x_real_time": len(x) / rec.fs_Hz / el,
                "median_snr": float(np.median(snr)),
            }
        )
        row = _row(
            r,
            f"stress {seed}",
            rec.fs_Hz,
            rec.params.get("onset_shape"),
            rec.params.get("noise_dB", np.nan),
        )
        print(_line(row), flush=True)
    return rows


def run_real(args) -> None:
    """Self-consistency on the real recordings: eps residuals about a smooth eps(V) / eps_err."""
    from acoustics.recording_budget import loo_running_median, trusted_rows

    files = sorted(Path(args.real_dir).glob("*.wav"))
    print(
        "\n| recording | eps used | median eps_err | RMS z (residual / eps_err) | robust std z | "
        "share abs(z) <= 1 | share abs(z) <= 2 |\n|---|---|---|---|---|---|---|"
    )
    for f in files:
        table, _ = analyse_recording(f, **args.error_opts)
        ok = trusted_rows(table) & np.isfinite(table["eps"].to_numpy(float))
        tab = table[ok]
        V, eps, err = (tab[c].to_numpy(float) for c in ("V_mps", "eps", "eps_err"))
        res = (eps - loo_running_median(V, eps)) / np.sqrt(1 + np.pi / 20)
        z = res / err
        faint = tab["flag"].str.contains("faint").to_numpy()
        for name, sel in ((f.name, np.ones(z.size, bool)), ("  faint only", faint)):
            zs = z[sel]
            if not zs.size:
                continue
            mad = 1.4826 * np.median(np.abs(zs - np.median(zs)))
            print(
                f"| {name} | {zs.size} | {np.median(err[sel]):.2e} | "
                f"{np.sqrt(np.mean(zs**2)):.2f} | {mad:.2f} | {np.mean(np.abs(zs) <= 1):.2f} | "
                f"{np.mean(np.abs(zs) <= 2):.2f} |",
                flush=True,
            )


def run_speed(repeats: int = 5) -> None:
    """analyse's speed on the 48 kHz sample recordings with and without the error stage
    (best of ``repeats``, decoding included, the same process: a ratio, not a timing)."""
    from acoustics import uncertainty

    real_stage = uncertainty._error_task  # what with_pick_uncertainty and the threads run

    def best(path, **kw):
        analyse_recording(path, **kw)
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            analyse_recording(path, **kw)
            ts.append(time.perf_counter() - t0)
        return min(ts)

    print(
        "\n| recording | without the error stage | shift (default) | bootstrap, 40 |"
        "\n|---|---|---|---|"
    )
    for name in ("rough_steel", "robot_multidrop"):
        path = ROOT / "sample_data" / f"{name}.wav"
        dur = sf.info(str(path)).duration
        try:
            uncertainty._error_task = lambda imp, *a, **k: lambda: imp
            t_off = best(path)
        finally:
            uncertainty._error_task = real_stage
        t_on = best(path)
        t_boot = best(path, error_method="bootstrap", n_boot=40)
        print(
            f"| {name}.wav (48 kHz, {dur:.1f} s) | {dur / t_off:.0f}x | {dur / t_on:.0f}x "
            f"(time x{t_on / t_off:.2f}) | {dur / t_boot:.0f}x (time x{t_boot / t_off:.2f}) |"
        )


def _row(r: dict, scene: str, fs_Hz: float, field, snr_dB: float) -> dict:
    st_t, st_e = stats(r["z_tau"]), stats(r["z_eps"])
    return {
        "scene": scene,
        "fs_kHz": fs_Hz / 1000,
        "field": field,
        "snr_dB": snr_dB,
        "recall": r["recall"],
        "offset_us": r["offset_us"],
        "tau_err_med_us": r["tau_err_med_us"],
        "tau_c1": st_t[0],
        "tau_c2": st_t[1],
        "tau_rms": st_t[2],
        "n_tau": st_t[3],
        "eps_c1": st_e[0],
        "eps_c2": st_e[1],
        "eps_rms": st_e[2],
        "n_eps": st_e[3],
        "tau_ok": in_target(*st_t[:3]),
        "eps_ok": in_target(*st_e[:3]),
    }


def _line(r: dict) -> str:
    return (
        f"| {r['scene']} | {r['fs_kHz']:g} | {r['field']} | {r['snr_dB']:.0f} | "
        f"{r['recall']:.3f} | {r['offset_us']:.1f} | {r['tau_err_med_us']:.2f} | "
        f"{r['tau_c1']:.2f} | {r['tau_c2']:.2f} | {r['tau_rms']:.2f} | "
        f"{r['eps_c1']:.2f} | {r['eps_c2']:.2f} | {r['eps_rms']:.2f} | {r['n_eps']} | "
        f"{'yes' if r['tau_ok'] else 'no'} | {'yes' if r['eps_ok'] else 'no'} |"
    )


HEADER = (
    "| scene | fs kHz | field | SNR dB | recall | offset µs | median tau_err µs | "
    "tau ±1σ | tau ±2σ | tau RMS z | eps ±1σ | eps ±2σ | eps RMS z | n eps | tau ok | eps ok |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=list(SCENES))
    ap.add_argument("--rates", nargs="+", type=int, default=[44100, 48000, 96000])
    ap.add_argument("--fields", nargs="+", default=["coherent", "modal"])
    ap.add_argument("--snr", nargs="+", type=float, default=[20.0, 35.0, 50.0])
    ap.add_argument("--drops", type=int, default=None, help="drops per scene (default the file's)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--stress-files", type=int, default=20, help="stress recordings (0: none)")
    ap.add_argument("--stress-seed", type=int, default=1)
    ap.add_argument("--real-dir", default="/work/shared/real")
    ap.add_argument("--no-synth", action="store_true")
    ap.add_argument("--speed", action="store_true", help="only the speed ratios")
    ap.add_argument("--diagnose", action="store_true", help="only the diagnosis of the pick errors")
    ap.add_argument("--error-method", default="shift")
    ap.add_argument("--n-boot", type=int, default=40)
    ap.add_argument(
        "--interp", default="auto", help="onset model of the shifts: auto|sinc|causal|both"
    )
    ap.add_argument(
        "--faint-onset-error",
        action="store_true",
        help="add the guided picks' onset-stage error (analyse option faint_onset_error)",
    )
    ap.add_argument(
        "--faint-repick-error",
        action="store_true",
        help="add the guided picks' re-picks from scratch (analyse option faint_repick_error)",
    )
    ap.add_argument(
        "--precursor-error",
        action="store_true",
        help="add the AIC precursor term (analyse option precursor_error, issue 10 round 2)",
    )
    ap.add_argument(
        "--lobe-error",
        action="store_true",
        help="add the first pass's lobe-choice term (analyse option lobe_error, issue 10)",
    )
    args = ap.parse_args(argv)
    args.error_opts = {
        "error_method": args.error_method,
        "n_boot": args.n_boot,
        "interp": args.interp,
    }
    if args.faint_onset_error:
        args.error_opts["faint_onset_error"] = True
    if args.faint_repick_error:
        args.error_opts["faint_repick_error"] = True
    if args.precursor_error:
        args.error_opts["precursor_error"] = True
    if args.lobe_error:
        args.error_opts["lobe_error"] = True
    if args.speed:
        run_speed()
        return None
    if args.diagnose:
        with tempfile.TemporaryDirectory() as d:
            run_diagnose(args, Path(d))
        return None
    print(HEADER)
    df = pd.DataFrame()
    if not args.no_synth:
        with tempfile.TemporaryDirectory() as d:
            df = pd.DataFrame(run_synthetic(args, Path(d)))
        n_t, n_e = int(df.tau_ok.sum()), int(df.eps_ok.sum())
        print(f"\nsample scenes in all three targets: tau {n_t}/{len(df)}, eps {n_e}/{len(df)}")
        fast = df[df.fs_kHz == 48].x_real_time.median()
        print(f"analyse x real time (errors on, decoding included): at 48 kHz {fast:.0f}")
    if args.stress_files:
        print("\n" + HEADER)
        st = run_stress(args)
        zt = np.concatenate([r["z_tau"] for r in st])
        ze = np.concatenate([r["z_eps"] for r in st])
        snr = np.concatenate([r["snr_tau"] for r in st])
        a, b = stats(zt), stats(ze)
        print(
            f"\nstress pooled: tau ±1σ {a[0]:.2f} ±2σ {a[1]:.2f} RMS z {a[2]:.2f} (n {a[3]}); "
            f"eps ±1σ {b[0]:.2f} ±2σ {b[1]:.2f} RMS z {b[2]:.2f} (n {b[3]})"
        )
        print("\n| local SNR (dB, truth) | n tau | tau ±1σ | tau ±2σ | tau RMS z |")
        print("|---|---|---|---|---|")
        for lo, hi in ((-np.inf, 10), (10, 20), (20, 30), (30, 40), (40, np.inf)):
            sel = (snr >= lo) & (snr < hi)
            c = stats(zt[sel])
            print(f"| {lo:g}-{hi:g} | {c[3]} | {c[0]:.2f} | {c[1]:.2f} | {c[2]:.2f} |")
        faint = np.concatenate([r["faint_tau"] for r in st])
        dt = np.concatenate([r["dt_tau_us"] for r in st])
        print(
            "\n| picks | n tau | tau ±1σ | tau ±2σ | tau RMS z | mean z | median pick - truth µs "
            "(less the recording's median) | median tau_err µs |"
        )
        print("|---|---|---|---|---|---|---|---|")
        for name, sel in (("faint (guided)", faint), ("first pass", ~faint)):
            c = stats(zt[sel])
            mz = float(np.mean(zt[sel])) if sel.any() else np.nan
            med_dt = float(np.median(dt[sel])) if sel.any() else np.nan
            err = dt[sel] / np.where(zt[sel] != 0, zt[sel], np.nan)
            print(
                f"| {name} | {c[3]} | {c[0]:.2f} | {c[1]:.2f} | {c[2]:.2f} | {mz:+.2f} | "
                f"{med_dt:+.1f} | {np.nanmedian(err):.2f} |"
            )
    if Path(args.real_dir).is_dir():
        run_real(args)
    return df


if __name__ == "__main__":
    main()
