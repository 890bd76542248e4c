"""Double contacts: a second onset after the first contact, tested on the stress set.

Run: ``PYTHONPATH=. python benchmarks/bench_detect_double.py [--files 40] [--seed 1]
[--ar-coda]``.

For every impact ``analyse`` finds (matched to the stress generator's truth within 1 ms)
the flag is scored against the truth's ``double`` column (a second contact 0.5-3 ms after
the first): precision and recall per false-alarm level, split by the files'
reverberation. The real recordings (``/work/shared/real``, every impact a single contact
as far as the annotation says) give the share of clean impacts flagged.

The test scored is :func:`acoustics.double.double_contacts` (template subtraction, the
table's ``double`` column at its ``PFA``): its false-alarm probability per impact is
computed again here for the other levels, and the table's own column is checked against
it. ``--ar-coda`` scores the earlier test :func:`second_onset` instead (not shipped,
benchmarks/REPORT.md): the high-passed signal around the
pick is whitened by an AR model fitted on the coda ``CODA_S`` after it (the ring of the
impact's modes, which a second contact re-excites with the same poles); the second
contact is where the whitened error ``e`` jumps against the ``PRE_S`` just before it:
``F = mean(e^2 over M_S) / mean(e^2 over PRE_S)``, F-distributed under a stationary
error; the smallest false-alarm probability over the gaps ``GAP_S`` (Bonferroni over the
positions) is the test's. The first contact's own burst (a soft Hertz rise) is in the
``PRE_S`` of the early gaps, so it does not make a second onset.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import soundfile as sf
from scipy import signal, special

sys.path.insert(0, str(Path(__file__).resolve().parent))
import stress_gen  # noqa: E402

from acoustics import double, onset, pipeline  # noqa: E402

GAP_S = (4e-4, 3.5e-3)  # second contact 0.4-3.5 ms after the first (contact physics: a few ms)
M_S = 2.5e-4  # the second onset's burst of innovation
PRE_S = 3e-4  # the stretch before it it is compared with
CODA_S = (4e-3, 1.2e-2)  # the AR fit: the ring after both contacts
ORDER = 16


def second_onset(x, fs, tau_s, sos, *, order=ORDER):
    """``(pfa, gap_s)`` of the most significant copy of the first contact after ``tau_s``."""
    na = int(np.floor(tau_s * fs))
    warm = int(0.02 * fs)
    lo, hi = na - warm, na + int(CODA_S[1] * fs) + 1
    if lo < 0 or hi > x.size:
        return np.nan, np.nan
    y = signal.sosfilt(sos, x[lo:hi])
    k0 = warm
    f0 = k0 + int(CODA_S[0] * fs)
    seg = y[f0:]
    p = min(order, seg.size // 8)
    if p < 2:
        return np.nan, np.nan
    ac = np.array([seg[q:] @ seg[: seg.size - q] for q in range(p + 1)])
    if not ac[0] > 0:
        return np.nan, np.nan
    coef, _ = onset._levinson(ac, p)
    e = np.convolve(np.concatenate(([1.0], -coef[1:])), y)[: y.size]
    # the first contact's whitened burst w, and its copies g w(t - d) searched for
    kp = max(1, int(round(5e-5 * fs)))
    w = e[k0 - kp : k0 + max(2, int(round(M_S * fs)))]
    d_lo, d_hi = int(round(GAP_S[0] * fs)), int(round(GAP_S[1] * fs))
    seg_e = e[k0 - kp + d_lo : k0 - kp + d_hi + w.size]
    r = np.correlate(seg_e, w, mode="valid")  # r[q] at gap d_lo + q
    ww = float(w @ w)
    if not ww > 0:
        return np.nan, np.nan
    # local background power of e around each gap (median of e^2 over +-0.5 ms: robust)
    h = max(2, int(round(5e-4 * fs)))
    e2 = e * e
    stat = np.empty(r.size)
    for q in range(r.size):
        c = k0 + d_lo + q
        bg = np.median(e2[max(c - h, k0 + w.size - kp) : c + h]) / 0.4549
        stat[q] = r[q] ** 2 / (ww * max(bg, 1e-300))
    j = int(np.argmax(stat))
    n_pos = r.size / max(1.0, w.size / 2)  # independent positions (Bonferroni)
    return min(1.0, n_pos * float(special.chdtrc(1, stat[j]))), (d_lo + j) / fs


def _match(found, truth, tol=1e-3):
    j = np.searchsorted(truth, found)
    j0, j1 = np.clip(j - 1, 0, truth.size - 1), np.clip(j, 0, truth.size - 1)
    best = np.where(np.abs(found - truth[j0]) < np.abs(found - truth[j1]), j0, j1)
    ok = np.abs(found - truth[best]) <= tol
    return best, ok


def _pfa(x, fs, tau_s, sos, ar_coda):
    """``(pfa, gap_s)`` per impact of the test scored."""
    if ar_coda:
        return np.array([second_onset(x, fs, float(t), sos) for t in tau_s]).reshape(-1, 2).T
    # at pfa 1 every impact tested has its best gap
    _, gap, p = double.double_contacts(lambda a, b: x[a:b], x.size, fs, tau_s, sos, pfa=1.0)
    return p, gap


def run_stress(folder: Path, n_files: int, seed: int, ar_coda: bool = False) -> pd.DataFrame:
    paths = sorted(folder.glob("stress_*.wav")) + sorted(folder.glob("stress_*.flac"))
    if len(paths) < n_files:
        paths = stress_gen.write_stress_set(folder, n_files, seed)
    rows = []
    for path in sorted(paths)[:n_files]:
        truth, _, params = stress_gen.read_stress_file(path)
        tab, summ = pipeline.analyse_recording(path, double_contacts=True)
        x, fs = sf.read(path, dtype="float64", always_2d=True)
        x = x[:, summ["channel"]]
        sos = onset._highpass_sos(summ["detector"]["highpass_Hz"], fs)
        tt = truth["tau_s"].to_numpy()
        best, ok = _match(tab["tau_s"].to_numpy(), tt)
        pfa, gaps = _pfa(x, fs, tab["tau_s"].to_numpy(), sos, ar_coda)
        for q in np.flatnonzero(ok):
            pf, gap = pfa[q], gaps[q]
            t = truth.iloc[best[q]]
            rows.append(
                dict(
                    file=path.stem,
                    reverb=bool(params["reverb"]),
                    predelay_s=params.get("predelay_s", np.nan),
                    double=bool(t["double"]),
                    ddt_s=t["double_dt_s"],
                    snr_dB=t["local_snr_dB"],
                    faint="faint" in tab["flag"].iloc[q],
                    pfa=pf,
                    gap_s=gap,
                    table_double=bool(tab["double"].iloc[q]),
                    table_gap_s=tab["double_gap_s"].iloc[q],
                )
            )
    return pd.DataFrame(rows)


def run_real(real: Path, ar_coda: bool = False) -> pd.DataFrame:
    refs = json.loads((real / "references.json").read_text())["impacts"]
    rows = []
    for name in refs:
        path = real / (name if name.endswith(".wav") else name + ".wav")
        if not path.exists():
            continue
        tab, summ = pipeline.analyse_recording(path, double_contacts=True)
        x, fs = sf.read(path, dtype="float64", always_2d=True)
        x = x[:, summ["channel"]]
        sos = onset._highpass_sos(summ["detector"]["highpass_Hz"], fs)
        pfa, gaps = _pfa(x, fs, tab["tau_s"].to_numpy(), sos, ar_coda)
        for q in range(len(tab)):
            rows.append(
                dict(file=name, pfa=pfa[q], gap_s=gaps[q], table_double=bool(tab["double"].iloc[q]))
            )
    return pd.DataFrame(rows)


def table(df: pd.DataFrame, levels=(1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-9)) -> str:
    out = [
        "| pfa <= | flagged | true doubles flagged | precision | recall | "
        "singles flagged (share) | flagged, reverb files | flagged, dry files | precision dry |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    nd = int(df["double"].sum())
    ns = int((~df["double"]).sum())
    for a in levels:
        f = df["pfa"] <= a
        tp = int((f & df["double"]).sum())
        fs_ = int((f & ~df["double"]).sum())
        fr = f & df["reverb"]
        fd = f & ~df["reverb"]
        tpd = int((fd & df["double"]).sum())
        out.append(
            f"| {a:g} | {int(f.sum())} | {tp} | {tp / max(f.sum(), 1):.3f} | "
            f"{tp / max(nd, 1):.3f} | {fs_} ({fs_ / max(ns, 1):.4f}) | {int(fr.sum())} | "
            f"{int(fd.sum())} | {tpd / max(fd.sum(), 1):.3f} |"
        )
    return "\n".join(out)


def snr_lines(df: pd.DataFrame) -> list[str]:
    """Precision and recall of the flag at high local SNR, and how well it finds the gap."""
    out = []
    for lo, a in ((20, 1e-4), (30, 1e-4), (20, 1e-3), (30, 1e-6)):
        s = df[df["snr_dB"] >= lo]
        f = s["pfa"] <= a
        tp = int((f & s["double"]).sum())
        nd = int(s["double"].sum())
        out.append(
            f"local SNR>={lo} dB, pfa<={a:g}: impacts {len(s)} doubles {nd} flagged "
            f"{int(f.sum())} true {tp} precision {tp / max(f.sum(), 1):.2f} "
            f"recall {tp / max(nd, 1):.2f}"
        )
    t = df[df["double"] & (df["pfa"] <= 1e-4)]
    err = 1e6 * np.abs(t["gap_s"] - t["ddt_s"]).to_numpy()
    if err.size:
        out.append(
            f"flagged true doubles at pfa<=1e-4: |gap - true gap| median {np.median(err):.1f} "
            f"us, 90 % {np.quantile(err, 0.9):.1f} us, within 50 us {np.mean(err <= 50):.2f}"
        )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", type=int, default=40)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--folder", type=Path, default=Path("/tmp/bench_double"))
    ap.add_argument("--real", type=Path, default=Path("/work/shared/real"))
    ap.add_argument("--csv", type=Path, default=None)
    ap.add_argument("--ar-coda", action="store_true", help="score the earlier AR-coda test")
    a = ap.parse_args(argv)
    a.folder.mkdir(parents=True, exist_ok=True)
    df = run_stress(a.folder, a.files, a.seed, a.ar_coda)
    if a.csv:
        df.to_csv(a.csv, index=False)
    nd = int(df["double"].sum())
    print(f"{len(df)} matched impacts in {df['file'].nunique()} files, {nd} true doubles")
    print(table(df))
    print("\n".join(snr_lines(df)))
    if not a.ar_coda:
        col = df["table_double"].to_numpy()
        print(
            f"table column double (pfa <= {double.PFA:g}): {int(col.sum())} flagged, "
            f"{int((col != (df['pfa'] <= double.PFA)).sum())} differ from the test here"
        )
    if a.real.exists():
        r = run_real(a.real, a.ar_coda)
        for lev in (1e-2, 1e-3, 1e-4, 1e-6):
            print(
                f"real recordings: {int((r['pfa'] <= lev).sum())} of {len(r)} impacts "
                f"flagged at pfa <= {lev:g}"
            )
        if not a.ar_coda:
            print(f"real recordings: table column double {int(r['table_double'].sum())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
