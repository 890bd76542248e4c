"""Detection on independent data: bouncelab's ``analyse`` beside three peers (issue 9).

Run: ``python benchmarks/bench_detect_stress.py [--quick] [--plot recall_snr.png]
[--out tables.md]`` from the repository root with ``PYTHONPATH=.`` (about 5-10 minutes on
2 shared cores for 40 files; ``--quick``: 8 files).

Data
    A stress set (:mod:`benchmarks.stress_gen`, seeded; written to a temporary folder as
    WAV/FLAC files and read back by every method) and the three shared real recordings
    against their complete reference annotation (``../shared/real/references.json``,
    :func:`benchmarks.peers.load_references`).
Methods
    ``analyse``: :func:`acoustics.pipeline.analyse_recording` on the file, default
    options; every row of its impact table is a detection (extra columns such as
    ``faint`` are tolerated). ``analyse (chain)``: only the rows of its drop sequences
    with at least 3 impacts. Peers (:mod:`benchmarks.peers`): ObsPy STA/LTA + AIC,
    librosa ``onset_detect``, phyphox's threshold + dead time; "skipped" when the library
    is missing.
Metrics (per file and pooled)
    recall and precision of a one-to-one match within 1 ms (``--tol-ms``; real files:
    ``max(1 ms, 2 x the annotation's uncertainty)``, and a detection at an annotated
    precursor counts for its bounce); timing error of the matched impacts (bias = mean,
    std, RMS; RMS also over impacts with local SNR >= 40 dB); eps error (Eq. (2) from the
    detected times vs from the true times, over impacts whose three times are matched);
    recall vs the impact's local SNR (:mod:`benchmarks.stress_gen` defines it).
    Real files: also "in-chain false": detections inside analyse's drop sequences that are
    not reference impacts.
Speed
    ``analyse_recording`` on a 60 s 48 kHz mono 16-bit WAV as a multiple of real time,
    beside decoding alone (``soundfile.read`` of the same file) in the same run, best of
    3 after a warm-up.
"""

from __future__ import annotations

import argparse
import io
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import soundfile as sf

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from acoustics import pipeline  # noqa: E402
from benchmarks import peers, stress_gen  # noqa: E402

G_MPS2 = 9.81
CHAIN_MIN = 3  # a drop sequence of >= 3 impacts (one eps) is a chain
PRECURSOR_MAX_S = 12e-3  # an annotated precursor belongs to the bounce <= 12 ms after it


def analyse_file(path) -> tuple[np.ndarray, np.ndarray]:
    """All detections of ``analyse`` and the mask of those in a chain."""
    tab, _ = pipeline.analyse_recording(path)
    tau = tab["tau_s"].to_numpy(dtype=float)
    if len(tab) and "sequence" in tab:
        size = tab.groupby("sequence")["tau_s"].transform("size").to_numpy()
        chain = size >= CHAIN_MIN
    else:
        chain = np.zeros(tau.size, bool)
    return tau, chain


def run_methods(path, x, fs):
    """{method: (times, error message or None, seconds)} for analyse, chain and peers."""
    out = {}
    t0 = time.perf_counter()
    try:
        tau, chain = analyse_file(path)
        el = time.perf_counter() - t0
        out["analyse"] = (tau, None, el)
        out["analyse (chain)"] = (tau[chain], None, el)
    except Exception as exc:  # a failure is a result of the benchmark
        msg = f"error: {type(exc).__name__}: {exc}"
        out["analyse"] = out["analyse (chain)"] = (np.array([]), msg, 0.0)
    for name, fn in peers.PEERS.items():
        t0 = time.perf_counter()
        try:
            out[name] = (fn(x, fs), None, time.perf_counter() - t0)
        except peers.PeerMissing as exc:
            out[name] = (None, str(exc), 0.0)
        except Exception as exc:
            out[name] = (np.array([]), f"error: {type(exc).__name__}: {exc}", 0.0)
    return out


def eps_errors(sc, truth_tau, drop, found) -> np.ndarray:
    """eps(detected times) - eps(true times) where the three times are matched."""
    fot = sc["found_of_truth"]
    errs = []
    for i in range(1, truth_tau.size - 1):
        if not (drop[i - 1] == drop[i] == drop[i + 1]):
            continue
        j = fot[i - 1 : i + 2]
        if np.any(j < 0):
            continue
        t = truth_tau[i - 1 : i + 2]
        f = found[j]
        e_true = (t[2] - t[1]) / (t[1] - t[0])
        e_hat = (f[2] - f[1]) / (f[1] - f[0])
        errs.append(e_hat - e_true)
    return np.array(errs)


def file_record(name, method, found, msg, el, truth_tau, drop, tol, snr=None):
    rec = {"file": name, "method": method, "n_true": truth_tau.size, "time_s": el}
    if found is None or msg:
        rec.update(status=msg or "skipped")
        return rec, None
    sc = peers.score(found, truth_tau, tol)
    err = sc["err_s"]
    ee = eps_errors(sc, truth_tau, drop, np.asarray(found, float))
    rec.update(
        status="",
        n_found=sc["n_found"],
        n_matched=sc["n_matched"],
        recall=sc["recall"],
        precision=sc["precision"],
        bias_us=1e6 * err.mean() if err.size else np.nan,
        std_us=1e6 * err.std() if err.size > 1 else np.nan,
        rms_us=1e6 * np.sqrt(np.mean(err**2)) if err.size else np.nan,
        n_eps=ee.size,
        eps_rms=np.sqrt(np.mean(ee**2)) if ee.size else np.nan,
    )
    if snr is not None:
        hi = snr[sc["pairs"][:, 0]] >= 40
        rec["rms40_us"] = 1e6 * np.sqrt(np.mean(err[hi] ** 2)) if hi.any() else np.nan
        rec["n40"] = int(hi.sum())
    return rec, sc


# ---------------------------------------------------------------- stress set
def bench_stress(n_files: int, seed: int, tol_s: float, keep: Path | None):
    with tempfile.TemporaryDirectory() as tmp:
        folder = keep or Path(tmp)
        t0 = time.perf_counter()
        paths = stress_gen.write_stress_set(folder, n_files, seed)
        t_gen = time.perf_counter() - t0
        print(f"generated {len(paths)} files in {t_gen:.1f} s into {folder}", file=sys.stderr)
        spread = io.StringIO()
        stress_gen.describe(folder, file=spread)
        rows, hits = [], {}
        for k, path in enumerate(paths):
            truth, _, params = stress_gen.read_stress_file(path)
            x, fs = sf.read(path, dtype="float64", always_2d=False)
            tau = truth["tau_s"].to_numpy()
            snr = truth["local_snr_dB"].to_numpy()
            drop = truth["drop"].to_numpy()
            res = run_methods(path, x, fs)
            for method, (found, msg, el) in res.items():
                rec, sc = file_record(path.stem, method, found, msg, el, tau, drop, tol_s, snr)
                rec.update(fs_Hz=fs, subtype=params["subtype"])
                rows.append(rec)
                if sc is not None:
                    hits.setdefault(method, []).append((sc["matched"], snr))
            print(f"  {k + 1}/{len(paths)} {path.name}", file=sys.stderr)
    return pd.DataFrame(rows), hits, spread


# ---------------------------------------------------------------- real recordings
def bench_real(refs, tol_min_s: float):
    rows = []
    for name, ref in refs.items():
        if not ref.path.exists():
            print(f"  {name}: {ref.path} missing, skipped", file=sys.stderr)
            continue
        x, fs = sf.read(ref.path, dtype="float64", always_2d=False)
        tau = ref.impacts_s
        drop = np.zeros(tau.size, int)
        for k, idx in enumerate(ref.drops):
            drop[idx] = k
        tol = np.maximum(tol_min_s, 2 * np.nan_to_num(ref.uncertainty_s))
        res = run_methods(ref.path, x, fs)
        span = (tau[0] - tol_min_s, tau[-1] + tol_min_s)
        for method, (found, msg, el) in res.items():
            f = None if found is None else _precursors_to_bounces(np.asarray(found), ref, tol)
            rec, sc = file_record(name, method, f, msg, el, tau, drop, tol)
            if sc is not None:
                fa = np.asarray(f)
                inside = (fa >= span[0]) & (fa <= span[1])
                rec["false_in_drop"] = int((sc["false"] & inside).sum())
                rec["faint_found"] = int(sc["matched"][ref.faint].sum())
                rec["n_faint"] = int(ref.faint.sum())
            rows.append(rec)
    return pd.DataFrame(rows)


def _precursors_to_bounces(found, ref, tol):
    """A detection at an annotated precursor is taken as its bounce (either is allowed)."""
    f = found.astype(float).copy()
    for p in ref.precursors_s:
        after = np.flatnonzero((ref.impacts_s > p) & (ref.impacts_s <= p + PRECURSOR_MAX_S))
        if after.size == 0:
            continue
        j = after[0]
        near = np.abs(f - p) <= tol[j]
        if near.any() and not np.any(np.abs(f - ref.impacts_s[j]) <= tol[j]):
            k = np.flatnonzero(near)[np.argmin(np.abs(f[near] - p))]
            f[k] = ref.impacts_s[j]
    return np.sort(f)


# ---------------------------------------------------------------- speed
def bench_speed(dur_s: float = 60.0, fs: int = 48000, repeats: int = 3):
    """analyse and decoding alone on the tiled stress recording (bench_detect_speed.py)."""
    from benchmarks import bench_detect_speed

    with tempfile.TemporaryDirectory() as tmp:
        path = bench_detect_speed.write_stress(Path(tmp), dur_s, fs)
        return bench_detect_speed.time_file(path, repeats)


# ---------------------------------------------------------------- tables
METHOD_ORDER = ["analyse", "analyse (chain)", "obspy", "librosa", "phyphox"]


def _fmt(v, spec=".3f"):
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "-"
    return format(v, spec)


def _md(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(str(r[c]) for c in cols) + " |")
    return "\n".join(lines)


def summary_table(df: pd.DataFrame, *, real: bool = False) -> pd.DataFrame:
    rows = []
    for m in METHOD_ORDER:
        d = df[df["method"] == m]
        if d.empty:
            continue
        ok = d[d["status"] == ""]
        if ok.empty:
            rows.append({"method": m, "files": len(d), "status": d["status"].iloc[0]})
            continue
        n_true, n_found = ok["n_true"].sum(), ok["n_found"].sum()
        n_m = ok["n_matched"].sum()
        w = ok["n_matched"].to_numpy()
        rms = np.sqrt(np.nansum(w * ok["rms_us"].to_numpy() ** 2) / max(w.sum(), 1))
        we = ok["n_eps"].to_numpy()
        eps = np.sqrt(np.nansum(we * ok["eps_rms"].to_numpy() ** 2) / max(we.sum(), 1))
        row = {
            "method": m,
            "files": f"{len(ok)}/{len(d)}",
            "recall": _fmt(n_m / n_true),
            "min file recall": _fmt(ok["recall"].min()),
            "precision": _fmt(n_m / n_found if n_found else np.nan),
            "min file precision": _fmt(ok["precision"].min()),
            "median file bias us": _fmt(np.nanmedian(ok["bias_us"]), ".1f"),
            "RMS us": _fmt(rms, ".1f"),
        }
        if not real:
            w40 = ok["n40"].to_numpy()
            r40 = np.sqrt(np.nansum(w40 * ok["rms40_us"].to_numpy() ** 2) / max(w40.sum(), 1))
            row["RMS us (SNR>=40)"] = _fmt(r40 if w40.sum() else np.nan, ".1f")
        row.update({"eps RMS": _fmt(eps, ".4f"), "n eps": int(we.sum())})
        if real:
            row["false in drop"] = int(ok["false_in_drop"].sum())
            row["faint found"] = f"{int(ok['faint_found'].sum())}/{int(ok['n_faint'].sum())}"
        row["time s"] = _fmt(ok["time_s"].sum(), ".1f")
        rows.append(row)
    return pd.DataFrame(rows).fillna("")


def per_file_table(df: pd.DataFrame, *, real: bool = False) -> pd.DataFrame:
    out = []
    for name, d in df.groupby("file", sort=False):
        first = d.iloc[0]
        row = {"file": name}
        if not real:
            row["fs kHz"] = f"{first['fs_Hz'] / 1000:g}"
            row["subtype"] = first["subtype"]
        row["n"] = int(first["n_true"])
        for m in METHOD_ORDER:
            r = d[d["method"] == m]
            if r.empty:
                continue
            r = r.iloc[0]
            if r["status"]:
                row[m] = "skipped" if r["status"].startswith("skipped") else "error"
            else:
                cell = f"{r['recall']:.2f} / {_fmt(r['precision'], '.2f')}"
                if real:
                    cell += f" ({int(r['false_in_drop'])})"
                row[m] = cell
        out.append(row)
    return pd.DataFrame(out)


def snr_table(hits: dict) -> tuple[pd.DataFrame, dict]:
    curves = {}
    cols = {}
    for m in METHOD_ORDER:
        if m not in hits:
            continue
        matched = np.concatenate([h[0] for h in hits[m]])
        snr = np.concatenate([h[1] for h in hits[m]])
        t = peers.recall_vs_snr(matched, snr)
        curves[m] = t
        cols[m] = [_fmt(v) for v in t["recall"]]
    base = next(iter(curves.values()))
    df = pd.DataFrame({"local SNR dB": base["bin"], "n": base["n"], **cols})
    return df, curves


def plot_curves(curves: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for m, t in curves.items():
        lo = np.where(np.isfinite(t["lo_dB"]), t["lo_dB"], -5.0)
        hi = np.where(np.isfinite(t["hi_dB"]), t["hi_dB"], 40.0)
        ax.plot(0.5 * (lo + hi), t["recall"], "o-", label=m)
    ax.set_xlabel("local SNR of the impact (dB; bin centres, 30+ drawn at 35)")
    ax.set_ylabel("recall (match within 1 ms)")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Detection on the independent stress set")
    fig.tight_layout()
    tmp = path.with_name(path.name + ".part.png")
    fig.savefig(tmp, dpi=120)
    tmp.replace(path)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="8 stress files instead of 40")
    ap.add_argument("--n-files", type=int, default=None, help="stress files (default 40)")
    ap.add_argument("--seed", type=int, default=1, help="stress set seed (default 1)")
    ap.add_argument("--tol-ms", type=float, default=1.0, help="match tolerance (default 1)")
    ap.add_argument("--plot", type=Path, default=None, help="recall-vs-SNR PNG")
    ap.add_argument("--out", type=Path, default=None, help="also write the tables here")
    ap.add_argument("--keep", type=Path, default=None, help="keep the stress set in DIR")
    ap.add_argument("--no-real", action="store_true", help="skip the real recordings")
    ap.add_argument("--no-speed", action="store_true", help="skip the speed measurement")
    a = ap.parse_args(argv)
    n_files = a.n_files or (8 if a.quick else 40)
    if n_files < 1 or not (a.tol_ms > 0):
        print("error: --n-files must be >= 1 and --tol-ms > 0", file=sys.stderr)
        return 2
    tol = a.tol_ms * 1e-3
    out = []

    def say(s=""):
        print(s)
        out.append(s)

    df, hits, spread = bench_stress(n_files, a.seed, tol, a.keep)
    say(f"### Stress set: {n_files} files, seed {a.seed}, match within {a.tol_ms:g} ms")
    say()
    say("```")
    say(spread.getvalue().rstrip())
    say("```")
    say()
    say(_md(summary_table(df)))
    say()
    snr_df, curves = snr_table(hits)
    say("Recall vs local SNR (pooled over the stress set):")
    say()
    say(_md(snr_df))
    say()
    for m, t in curves.items():
        ge10 = t[t["lo_dB"] >= 10]
        n, k = ge10["n"].sum(), ge10["n_found"].sum()
        say(f"- {m}: recall at local SNR >= 10 dB = {k}/{n} = {k / max(n, 1):.3f}")
    say()
    say("Per file (recall / precision):")
    say()
    say(_md(per_file_table(df)))
    say()
    skipped = df[df["status"].str.startswith("skipped", na=False)]["method"].unique()
    errors = df[df["status"].str.startswith("error", na=False)]
    for m in skipped:
        say(f"- {m}: {df[df['method'] == m]['status'].iloc[0]}")
    for _, r in errors.drop_duplicates(["file", "method"]).iterrows():
        say(f"- {r['file']} {r['method']}: {r['status']}")
    if a.plot:
        plot_curves(curves, a.plot)
        say(f"(recall-vs-SNR curve written to {a.plot})")
        say()

    if not a.no_real:
        try:
            refs = peers.load_references()
        except OSError as exc:
            say(f"real recordings: skipped ({exc})")
            refs = {}
        if refs:
            real = bench_real(refs, tol)
            say(
                "### Real recordings against references.json (match within "
                f"max({a.tol_ms:g} ms, 2 x uncertainty))"
            )
            say()
            say(_md(summary_table(real, real=True)))
            say()
            say("Per file (recall / precision (detections inside the drop not in the reference)):")
            say()
            say(_md(per_file_table(real, real=True)))
            say()
    if not a.no_speed:
        s = bench_speed()
        say("### Speed (60 s, 48 kHz mono PCM_16 WAV, best of 3, same run)")
        say()
        say(
            f"decoding alone (soundfile.read): {s['decode_s'] * 1e3:.1f} ms = "
            f"{s['decode_x_rt']:.0f}x real time; analyse_recording: {s['analyse_s'] * 1e3:.1f} "
            f"ms = {s['analyse_x_rt']:.0f}x real time; analyse / decoding = {s['ratio']:.1f}"
        )
    if a.out:
        tmp = a.out.with_name(a.out.name + ".part")
        tmp.write_text("\n".join(out) + "\n")
        tmp.replace(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
