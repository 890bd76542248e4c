"""Why does ``analyse`` miss stress impacts at local SNR >= 10 dB? (issue 9, round 2)

Run: ``PYTHONPATH=. python benchmarks/diagnose_misses.py DIR [--min-snr 10] [--csv out.csv]``
on a stress set kept by ``bench_detect_stress.py --keep DIR``. ``analyse_recording`` runs
with default options while its guided pass is observed (first-pass detections, every
window searched and the test's false-alarm probability in each band); every true impact
at ``--min-snr`` or more that the analyse table does not match within 1 ms (the
benchmark's one-to-one match) is put in one category, the first that applies:

``unresolved``     its flight or the next is shorter than the detector resolves (2.5 ms)
``picked off``     a table row lies 1-5 ms from it and matches no other true impact
``rejected``       a first-pass detection within 1 ms of it is not in the table
``no chain``       no sequence of the table holds a matched impact of its drop
``before chain``   before the first impact of its drop's longest sequence
``ended: ...``     after its chain's end; the cause is what the walk met at the first
                   true impact after the chain's last member: ``stop rule`` (predicted
                   flight below 2.5 ms), ``window held next, no fire`` (a window covered
                   it, the test accepted nothing), ``next outside window`` (no window
                   covered it: the prediction was off); ``(next < 10 dB)`` when that
                   impact itself is below ``--min-snr``
``window, no fire`` a guided window covered it and the test did not accept anything
``window, other``  a guided window covered it and the test accepted another time
``inside, no window`` inside its chain's span, no window covered it

Each miss is also tagged with the file's character (low-frequency file: every mode below
1 kHz; 8 kHz; clipped; double contact).

With ``--false-csv out.csv`` every false member of a sequence of >= 3 (the chain precision's
false detections) is listed: its time, the nearest true impact and the offset to it (and
whether that impact is matched by another row), the impact's local SNR, the nearest
distractor of the generator's truth (kind, offset), where it came from (``first pass``,
or the guided test that found it: ``ar``, ``ar_low``, ``low``, ``matched``,
``ar+matched``...) and, for a first-pass detection, who took it (``tracker``: a member of
the tracker's chain, ``tracker first-arrival`` when the tracker's first-arrival rule put it
in place of a later member, ``walk``: the guided walk took it at a predicted time, forward
or back from the chain's start). The
causes (:func:`false_cause`) are tabulated with counts.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from acoustics import guided, pipeline, sequence  # noqa: E402
from benchmarks import peers, stress_gen  # noqa: E402

RESOLVE_S = 2.5e-3  # the detector's min_interval_s


class _Spy:
    """Records the guided pass of one analyse run."""

    def __init__(self):
        self.windows = []  # (lo_s, hi_s, prev_s, tau found or nan, [pfa per band])
        self.first = np.array([])
        self._call = guided.WindowSearch.__call__
        self._test = guided.WindowSearch._test
        self._pass = pipeline._guided_pass
        self._walk = guided.walk_chains
        self._fa = sequence._first_arrivals
        self.found = []  # the walk's new impacts (with the test that found each)
        self.tracker = None  # (first-pass times, tracker labels)
        self.replaced = []  # (member time, earlier detection time) of the first-arrival rule

    def __enter__(self):
        spy = self

        def walk(t, labels, *a, **k):
            spy.tracker = (np.asarray(t, float).copy(), np.asarray(labels).copy())
            lab, found = spy._walk(t, labels, *a, **k)
            spy.found = list(found)
            return lab, found

        def first_arrivals(ch, t, *a, **k):
            out = spy._fa(ch, t, *a, **k)
            spy.replaced += [(t[j], t[q]) for j, q in zip(ch, out, strict=True) if j != q]
            return out

        def call(ws, lo_s, hi_s, prev_s):
            ws._bands = []
            hit = spy._call(ws, lo_s, hi_s, prev_s)
            t = np.nan if hit is None else hit["tau_s"]
            spy.windows.append((lo_s, hi_s, prev_s, t, list(ws._bands)))
            return hit

        def test(ws, *a, **k):
            r = spy._test(ws, *a, **k)
            ws._bands.append(ws.dbg[3] if ws.dbg else np.nan)
            return r

        def gpass(imp, *a, **k):
            spy.first = imp["tau_s"].to_numpy().copy()
            return spy._pass(imp, *a, **k)

        guided.WindowSearch.__call__ = call
        guided.WindowSearch._test = test
        pipeline._guided_pass = gpass
        guided.walk_chains = walk
        sequence._first_arrivals = first_arrivals
        return self

    def __exit__(self, *exc):
        guided.WindowSearch.__call__ = self._call
        guided.WindowSearch._test = self._test
        pipeline._guided_pass = self._pass
        guided.walk_chains = self._walk
        sequence._first_arrivals = self._fa


def false_cause(r: dict) -> str:
    """The cause of one false chain member (a row of :func:`false_members`), the first that
    applies: ``first-arrival rule`` (the tracker's rule put it in place of a later member),
    ``distractor (kind)`` (within a distractor's duration, or 1 ms before its onset),
    ``late pick`` / ``early pick`` (1-5 ms after / before a true impact no row matches),
    ``extra near an impact`` (1-5 ms from an impact another row matches: a second contact,
    an echo, the ring), ``other``."""
    if r["taker"] == "tracker first-arrival":
        return "first-arrival rule"
    if r["dist_kind"] and -1.0 <= r["dist_off_ms"] <= max(1.0, 1e3 * r["dist_dur_s"]):
        return f"distractor ({r['dist_kind']})"
    if 1.0 <= abs(r["off_ms"]) <= 5.0:
        if not r["imp_matched"]:
            return "late pick" if r["off_ms"] > 0 else "early pick"
        return "extra near an impact"
    return "other"


def false_members(path, tab, spy, truth, dist, sc, fc) -> list[dict]:
    """Every false member of a sequence of >= 3 of ``tab``: one row each (module docstring)."""
    tau = truth["tau_s"].to_numpy()
    snr = truth["local_snr_dB"].to_numpy()
    found = tab["tau_s"].to_numpy(float)
    faint = tab["flag"].astype(str).str.contains("faint").to_numpy()
    g_t = np.array([f["tau_s"] for f in spy.found])
    g_test = [f.get("test", "?") for f in spy.found]
    t1, lab1 = spy.tracker if spy.tracker is not None else (np.array([]), np.array([]))
    moved = np.array([q for _, q in spy.replaced])
    rows = []
    for j in np.flatnonzero(fc):
        v = found[j]
        i = int(np.argmin(np.abs(tau - v)))
        r = {
            "file": path.stem,
            "tau_s": v,
            "true_tau_s": tau[i],
            "off_ms": 1e3 * (v - tau[i]),
            "imp_snr_dB": snr[i],
            "imp_matched": bool(sc["matched"][i]),
            "pfa": float(tab["pfa"].iloc[j]),
            "amplitude": float(tab["amplitude"].iloc[j]),
            "true_amplitude": float(truth["amplitude"].iloc[i]),
            "dist_kind": "",
            "dist_off_ms": np.nan,
            "dist_dur_s": np.nan,
            "dist_dB": np.nan,
        }
        if len(dist):
            d = dist["t_s"].to_numpy()
            q = int(np.argmin(np.abs(d - v)))
            r.update(
                dist_kind=dist["kind"].iloc[q],
                dist_off_ms=1e3 * (v - d[q]),
                dist_dur_s=float(dist["duration_s"].iloc[q]),
                dist_dB=20 * np.log10(dist["peak"].iloc[q] / truth["amplitude"].iloc[i]),
            )
        if faint[j]:
            k = int(np.argmin(np.abs(g_t - v))) if g_t.size else -1
            r["origin"] = g_test[k] if k >= 0 and abs(g_t[k] - v) < 1e-6 else "guided ?"
            r["taker"] = "walk"
        else:
            r["origin"] = "first pass"
            k = int(np.argmin(np.abs(t1 - v))) if t1.size else -1
            # a member of a tracked chain the walk starts from (not a lone detection)
            in_tracker = (
                k >= 0
                and abs(t1[k] - v) < 1e-6
                and lab1[k] >= 0
                and np.sum(lab1 == lab1[k]) >= guided.MIN_CHAIN
            )
            if in_tracker and moved.size and np.min(np.abs(moved - v)) < 1e-9:
                r["taker"] = "tracker first-arrival"
            else:
                r["taker"] = "tracker" if in_tracker else "walk"
        r["cause"] = false_cause(r)
        rows.append(r)
    return rows


def classify_file(path: Path, min_snr: float) -> list[dict]:
    truth, distractors, params = stress_gen.read_stress_file(path)
    with _Spy() as spy:
        tab, _ = pipeline.analyse_recording(path)
    tau = truth["tau_s"].to_numpy()
    snr = truth["local_snr_dB"].to_numpy()
    drop = truth["drop"].to_numpy()
    found = tab["tau_s"].to_numpy(float)
    seq = tab["sequence"].to_numpy() if "sequence" in tab else np.zeros(found.size)
    sc = peers.score(found, tau, 1e-3)
    matched, fot = sc["matched"], sc["found_of_truth"]
    used_found = np.zeros(found.size, bool)
    used_found[fot[fot >= 0]] = True
    low = max(params["mode_f_Hz"]) < 1000.0
    wins = spy.windows
    rows = []
    for i in np.flatnonzero(~matched & (snr >= min_snr)):
        t = tau[i]
        d = drop[i]
        same = np.flatnonzero(drop == d)
        k = int(np.searchsorted(same, i))
        prev_f = t - tau[same[k - 1]] if k > 0 else np.inf
        next_f = tau[same[k + 1]] - t if k + 1 < same.size else np.inf
        # the drop's sequences: those holding matched impacts of the drop
        ms = fot[same][fot[same] >= 0]
        seqs = Counter(seq[ms].tolist()) if ms.size else Counter()
        near = np.flatnonzero((np.abs(found - t) > 1e-3) & (np.abs(found - t) < 5e-3))
        near = [j for j in near if not used_found[j]]
        cov = [w for w in wins if w[0] <= t <= w[1]]
        cat, end_pfa = None, np.nan
        if min(prev_f, next_f) < RESOLVE_S:
            cat = "unresolved"
        elif near:
            cat = "picked off"
        elif np.any(np.abs(spy.first - t) <= 1e-3):
            cat = "rejected"
        elif not seqs:
            cat = "no chain"
        else:
            q = seqs.most_common(1)[0][0]
            members = np.sort(found[seq == q])
            if t < members[0]:
                cat = "before chain"
            elif t > members[-1] + 1e-3:
                # after the chain's end: the cause is what happened at the first true
                # impact after the chain's last member (the one where the walk stopped)
                j = same[tau[same] > members[-1] + 1e-3][0]
                cj = [w for w in wins if w[0] <= tau[j] <= w[1]]
                last = members[-12:]
                pr = guided._predict(list(last), RESOLVE_S) if last.size >= 3 else None
                if pr is None:
                    cat = "ended: stop rule"
                elif cj:
                    cat = "ended: window held next, no fire"
                else:
                    cat = "ended: next outside window"
                cat += " (next < 10 dB)" if snr[j] < min_snr else ""
                pj = [min(w[4]) for w in cj if w[4]]
                end_pfa = min(pj) if pj else np.nan
            elif cov:
                cat = "window, no fire" if all(np.isnan(w[3]) for w in cov) else "window, other"
            else:
                cat = "inside, no window"
        pf = [min(w[4]) if w[4] else np.nan for w in cov]
        rows.append(
            {
                "file": path.stem,
                "i": int(i),
                "drop": int(d),
                "k_in_drop": k,
                "n_drop": same.size,
                "tau_s": t,
                "snr_dB": snr[i],
                "cat": cat,
                "low_freq": low,
                "fs8k": params["fs_Hz"] == 8000,
                "clipped": bool(truth["clipped"].iloc[i]),
                "double": bool(truth["double"].iloc[i]),
                "win_pfa": min(pf) if pf else np.nan,
                "end_pfa": end_pfa,
                "off_ms": 1e3 * min((found[j] - t for j in near), key=abs) if near else np.nan,
            }
        )
    n10 = int((snr >= min_snr).sum())
    size = pd.Series(seq).map(pd.Series(seq).value_counts()).to_numpy()
    fc = sc["false"] & (size >= 3)
    dist = np.array([np.min(np.abs(tau - v)) for v in found[fc]]) if fc.any() else np.array([])
    n_false = (
        int(sc["false"].sum()),
        int(fc.sum()),
        int((size >= 3).sum()),
        int((dist < 5e-3).sum()),
    )
    print(
        f"{path.stem}: {n10} at >= {min_snr:g} dB, missed {len(rows)}, false {n_false}",
        file=sys.stderr,
    )
    return rows, n10, n_false, false_members(path, tab, spy, truth, distractors, sc, fc)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--min-snr", type=float, default=10.0)
    ap.add_argument("--csv", type=Path, default=None)
    ap.add_argument("--files", type=int, default=None, help="first N files only")
    ap.add_argument("--false-csv", type=Path, default=None, help="false chain members listed")
    a = ap.parse_args(argv)
    paths = sorted(p for p in a.folder.iterdir() if p.suffix in (".wav", ".flac"))
    if a.files:
        paths = paths[: a.files]
    rows, n_all, fa, fa_c, n_c, prec_ok, n_near, false_rows = [], 0, 0, 0, 0, 0, 0, []
    for p in paths:
        r, n10, (nf, nfc, nc, nnear), fr = classify_file(p, a.min_snr)
        false_rows += fr
        n_near += nnear
        rows += r
        n_all += n10
        fa, fa_c, n_c = fa + nf, fa_c + nfc, n_c + nc
        prec_ok += nc == 0 or 1 - nfc / nc >= 0.99
    df = pd.DataFrame(rows)
    if a.csv:
        df.to_csv(a.csv, index=False)
    print(
        f"{len(df)} missed of {n_all} impacts at local SNR >= {a.min_snr:g} dB "
        f"(recall {1 - len(df) / max(n_all, 1):.3f}); false detections {fa} (in chains "
        f"{fa_c} of {n_c}, {n_near} of them 1-5 ms from a true impact: chain precision "
        f"{1 - fa_c / max(n_c, 1):.4f}, "
        f">= 0.99 on {prec_ok} of {len(paths)} files)"
    )
    if a.false_csv:
        ff = pd.DataFrame(false_rows)
        ff.to_csv(a.false_csv, index=False, float_format="%.6g")
        if not ff.empty:
            ff["from"] = ff["origin"].where(ff["origin"] != "first pass", ff["taker"])
            print(f"false chain members by cause and origin ({len(ff)}):")
            print(pd.crosstab(ff["cause"], ff["from"], margins=True).to_string())
    if df.empty:
        return 0
    g = df.groupby("cat")
    tab = pd.DataFrame(
        {
            "n": g.size(),
            "10-15 dB": g["snr_dB"].apply(lambda s: int((s < 15).sum())),
            "15-20 dB": g["snr_dB"].apply(lambda s: int(((s >= 15) & (s < 20)).sum())),
            "20+ dB": g["snr_dB"].apply(lambda s: int((s >= 20).sum())),
            "low-freq file": g["low_freq"].sum(),
            "8 kHz": g["fs8k"].sum(),
            "clipped": g["clipped"].sum(),
            "double": g["double"].sum(),
            "files": g["file"].nunique(),
        }
    ).sort_values("n", ascending=False)
    print("| category | " + " | ".join(tab.columns) + " |")
    print("|---|" + "---|" * len(tab.columns))
    for c, r in tab.iterrows():
        print(f"| {c} | " + " | ".join(str(int(v)) for v in r) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
