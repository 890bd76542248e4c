"""Where the timing error on the stress set comes from (issues 9 and 10).

For every stress file (written by ``bench_detect_stress.py --keep DIR``, or generated here
with ``--seed``), ``analyse_recording`` is run with its default options and each detection
is matched one-to-one to the truth within 1 ms (:func:`benchmarks.peers.score`, as the
detection benchmark does). Per matched impact: ``dt = tau_pick - tau_true``, the
detector's own columns (``faint``, which band the guided pick was made in, tail removed,
pick failed, clipped), ``tau_err_s`` and the truth's local SNR, onset shape, contact
time, double contact, clipping. Printed: the RMS of ``dt`` at local SNR >= 40 dB and
20-40 dB with and without each file's median offset, split by onset shape, pass and
band; the per-file offsets; the largest errors.

Run: ``PYTHONPATH=. python benchmarks/diagnose_timing.py DIR [--csv out.csv]``
(``DIR`` holds ``stress_*.wav|flac`` with their ``_truth.csv`` and ``.json``), or
``--seed S --n-files N`` to generate the set first.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from acoustics import guided, pipeline  # noqa: E402
from benchmarks import peers, stress_gen  # noqa: E402

MATCH_S = 1e-3


def analyse_with_columns(path) -> pd.DataFrame:
    """``analyse_recording``'s table joined with the detector's own columns per impact
    (``faint``, ``band``: "hp" or "low" for a guided pick, ``tail_removed``,
    ``pick_failed``, ``clipped``), captured from the stage before ``finish_table``."""
    seen = {}
    bands = {}
    real_finish = pipeline.finish_table
    real_test = guided.WindowSearch._test

    def finish(impacts, **kw):
        seen["imp"] = impacts.copy()
        return real_finish(impacts, **kw)

    def test(self, y, x, f0, a0, b0, prev0, g0, scales=None):
        hit = real_test(self, y, x, f0, a0, b0, prev0, g0, scales)
        if hit is not None:
            bands[round(hit["tau_s"], 9)] = "hp" if scales is None else "low"
        return hit

    pipeline.finish_table = finish
    guided.WindowSearch._test = test
    try:
        tab, _ = pipeline.analyse_recording(path)
    finally:
        pipeline.finish_table = real_finish
        guided.WindowSearch._test = real_test
    imp = seen.get("imp")
    if imp is None or len(tab) == 0:
        return tab.assign(faint=False, band="", tail_removed=False, pick_failed=False)
    imp = imp.sort_values("tau_s").reset_index(drop=True)
    # finish_table keeps every impact (rejected ones go to attrs): join on tau_s
    key = np.round(imp["tau_s"].to_numpy(), 9)
    faint = imp.get("faint", pd.Series(False, index=imp.index)).to_numpy(bool)
    cols = {
        "faint": faint,
        "tail_removed": imp["tail_removed"].to_numpy(bool),
        "pick_failed": imp["pick_failed"].to_numpy(bool),
        "clipped_pick": imp["clipped"].to_numpy(bool),
        # a guided test can re-find a first-pass pick (the same sample, the same picker):
        # only a faint row is the guided pass's
        "band": np.array(
            [bands.get(k, "hp") if f else "first" for k, f in zip(key, faint, strict=True)],
            dtype=object,
        ),
    }
    for c in ("tau_alt_half_s", "tau_err_shape_s", "tau_err_noise_s", "tau_err_noise_bias_s"):
        if c in imp:
            cols[c] = imp[c].to_numpy(float)
    extra = pd.DataFrame(cols, index=key)
    tk = np.round(tab["tau_s"].to_numpy(), 9)
    out = tab.copy()
    for c in extra.columns:
        out[c] = extra[c].reindex(tk).to_numpy()
    return out


def file_rows(path: Path) -> pd.DataFrame:
    """One row per true impact matched by analyse."""
    truth, _, params = stress_gen.read_stress_file(path)
    tab = analyse_with_columns(path)
    sc = peers.score(tab["tau_s"].to_numpy(float), truth["tau_s"].to_numpy(), MATCH_S)
    ti, fi = sc["pairs"][:, 0], sc["pairs"][:, 1]
    t = truth.iloc[ti].reset_index(drop=True)
    d = tab.iloc[fi].reset_index(drop=True)
    V1 = params["V1_mps"]
    shape = params["onset_shape"]
    tc = params["Tc0_s"] * (t["V_true_mps"] / V1) ** (-0.2) if shape == "hertz" else np.nan
    out = pd.DataFrame(
        {
            "file": path.stem,
            "fs_Hz": params["fs_Hz"],
            "shape": shape,
            "n_modes": params["n_modes"],
            "f_lo_Hz": min(params["mode_f_Hz"]),
            "f_hi_Hz": max(params["mode_f_Hz"]),
            "basketball": params["basketball"],
            "reverb": params["reverb"],
            "clip": params["clip"],
            "i": t["i"],
            "drop": t["drop"],
            "snr_dB": t["local_snr_dB"],
            "double": t["double"].astype(bool),
            "clipped_true": t["clipped"].astype(bool),
            "Tc_s": tc,
            "dt_us": 1e6 * sc["err_s"],
            "tau_err_us": 1e6 * d["tau_err_s"].to_numpy(float),
            "faint": d["faint"].to_numpy(bool),
            "band": d["band"].to_numpy(object),
            "tail_removed": d["tail_removed"].to_numpy(bool),
            "pick_failed": d["pick_failed"].to_numpy(bool),
        }
    )
    for c in ("tau_alt_half_s", "tau_err_shape_s", "tau_err_noise_s", "tau_err_noise_bias_s"):
        if c in d:
            out[c.replace("_s", "_us")] = 1e6 * d[c].to_numpy(float)
    out["recall"] = sc["recall"]
    return out


def rms(v) -> float:
    v = np.asarray(v, float)
    return float(np.sqrt(np.mean(v**2))) if v.size else np.nan


def summary(df: pd.DataFrame) -> str:
    """The tables of the diagnosis (markdown)."""
    df = df.copy()
    df["off_us"] = df.groupby("file")["dt_us"].transform("median")
    df["dtc_us"] = df["dt_us"] - df["off_us"]
    lines = []

    def block(title, groups):
        lines.append(f"\n{title}\n")
        lines.append(
            "| subset | SNR band | n | RMS dt µs | RMS less file median (all SNR) µs | RMS less "
            "file median (this band) µs | median dt µs | robust std µs | share abs(dt - band "
            "median) > 20 µs | RMS of the rest µs |"
        )
        lines.append("|---|---|---|---|---|---|---|---|---|---|")
        for name, sel in groups:
            for band, lo, hi in (("≥ 40 dB", 40, np.inf), ("20-40 dB", 20, 40)):
                s = df[sel & (df.snr_dB >= lo) & (df.snr_dB < hi)]
                if s.empty:
                    continue
                c = s["dtc_us"].to_numpy()
                cb = (s["dt_us"] - s.groupby("file")["dt_us"].transform("median")).to_numpy()
                mad = 1.4826 * np.median(np.abs(cb - np.median(cb)))
                big = np.abs(cb) > 20
                lines.append(
                    f"| {name} | {band} | {len(s)} | {rms(s.dt_us):.1f} | {rms(c):.1f} | "
                    f"{rms(cb):.1f} | {np.median(s.dt_us):+.1f} | {mad:.1f} | {big.mean():.2f} | "
                    f"{rms(cb[~big]):.1f} |"
                )

    all_ = np.ones(len(df), bool)
    block(
        "By pass and band",
        [
            ("all", all_),
            ("first pass", ~df.faint.to_numpy(bool)),
            ("guided, detector band", (df.band == "hp").to_numpy()),
            ("guided, low band", (df.band == "low").to_numpy()),
        ],
    )
    block(
        "By onset shape and character (first pass)",
        [
            ("step", (df["shape"] == "step").to_numpy() & ~df.faint),
            ("hertz", (df["shape"] == "hertz").to_numpy() & ~df.faint),
            ("double contact", df["double"].to_numpy() & ~df.faint),
            ("clipped", df["clipped_true"].to_numpy() & ~df.faint),
            ("basketball (modes < 300 Hz)", df["basketball"].to_numpy() & ~df.faint),
            ("reverb", df["reverb"].to_numpy() & ~df.faint),
            ("fs 8 kHz", (df.fs_Hz == 8000).to_numpy() & ~df.faint),
            ("tail removed", df["tail_removed"].to_numpy(bool) & ~df.faint),
            ("pick failed", df["pick_failed"].to_numpy(bool)),
        ],
    )
    lines.append("\nPer file (impacts at local SNR >= 40 dB)\n")
    lines.append(
        "| file | fs kHz | shape | modes | f lo-hi Hz | Tc µs (median) | reverb | clip "
        "| doubles | n ≥40 | file median dt (all SNR) µs | RMS dt µs | RMS less that median µs "
        "| n faint ≥40 |"
    )
    lines.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for f, g in df.groupby("file"):
        h = g[g.snr_dB >= 40]
        if h.empty:
            continue
        lines.append(
            f"| {f} | {g.fs_Hz.iloc[0] / 1e3:g} | {g['shape'].iloc[0]} | {g.n_modes.iloc[0]} | "
            f"{g.f_lo_Hz.iloc[0]:.0f}-{g.f_hi_Hz.iloc[0]:.0f} | "
            f"{1e6 * np.nanmedian(g.Tc_s) if g['shape'].iloc[0] == 'hertz' else np.nan:.0f} | "
            f"{'y' if g['reverb'].iloc[0] else ''} | {'y' if g['clip'].iloc[0] else ''} | "
            f"{int(g['double'].sum())} | {len(h)} | {g.off_us.iloc[0]:+.1f} | {rms(h.dt_us):.1f} | "
            f"{rms(h.dtc_us):.1f} | {int(h.faint.sum())} |"
        )
    big = df[(df.snr_dB >= 40)].assign(a=lambda d: d.dtc_us.abs()).nlargest(25, "a")
    lines.append("\nLargest |dt - file median| at local SNR >= 40 dB\n")
    cols = [
        "file", "i", "snr_dB", "shape", "Tc_s", "double", "clipped_true", "faint", "band",
        "tail_removed", "pick_failed", "dt_us", "off_us", "tau_err_us",
    ]  # fmt: skip
    lines.append("| " + " | ".join(cols) + " |")
    lines.append("|" + "---|" * len(cols))
    for _, r in big.iterrows():
        cells = []
        for c in cols:
            v = r[c]
            if c == "Tc_s":
                cells.append(f"{1e6 * v:.0f}" if np.isfinite(v) else "")
            elif isinstance(v, float | np.floating):
                cells.append(f"{v:.1f}")
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", nargs="?", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--n-files", type=int, default=40)
    ap.add_argument("--csv", type=Path, default=None, help="write the per-impact rows here")
    ap.add_argument("--from-csv", type=Path, default=None, help="only summarise these rows")
    a = ap.parse_args(argv)
    if a.from_csv:
        print(summary(pd.read_csv(a.from_csv)))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        folder = a.folder
        if folder is None:
            folder = Path(tmp)
            stress_gen.write_stress_set(folder, a.n_files, a.seed)
        paths = sorted(p for p in folder.glob("stress_*") if p.suffix in (".wav", ".flac"))
        rows = []
        for k, p in enumerate(paths):
            rows.append(file_rows(p))
            print(f"  {k + 1}/{len(paths)} {p.name}", file=sys.stderr)
    df = pd.concat(rows, ignore_index=True)
    if a.csv:
        df.to_csv(a.csv, index=False)
    print(summary(df))
    return 0


if __name__ == "__main__":
    sys.exit(main())
