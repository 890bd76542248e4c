"""What the guided matched filter costs and what its re-pick does (issue 9, round 3).

Run: ``PYTHONPATH=. python benchmarks/bench_matched.py [--repick DIR] [--repeats 3]``.

Cost: the two 60 s files of ``bench_detect_speed.py`` analysed with the matched filter
(``acoustics.matched``: its test and its re-pick of the AR tests' weak hits) on and off,
alternating in one process, best of ``--repeats``; the ratio is the figure (wall clock on
a shared machine swings). ``--repick DIR``: on a stress set kept by
``bench_detect_stress.py --keep DIR``, every guided AR hit is picked with and without the
re-pick; the fraction within 1 ms of the true onset per pfa bin.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_detect_speed  # noqa: E402

from acoustics import guided, pipeline  # noqa: E402
from benchmarks import stress_gen  # noqa: E402


def cost(repeats: int) -> None:
    on_m, on_s = guided.WindowSearch._matched, guided.WindowSearch._scan
    with tempfile.TemporaryDirectory() as d:
        files = bench_detect_speed.write_files(Path(d))
        for name, path in files.items():
            pipeline.analyse_recording(path)  # warm-up (numba, caches)
            best = {True: np.inf, False: np.inf}
            for _ in range(repeats):
                for on in (False, True):
                    guided.WindowSearch._matched = on_m if on else (lambda self: None)
                    guided.WindowSearch._scan = on_s if on else (lambda self, *a: None)
                    t0 = time.perf_counter()
                    pipeline.analyse_recording(path)
                    best[on] = min(best[on], time.perf_counter() - t0)
            guided.WindowSearch._matched, guided.WindowSearch._scan = on_m, on_s
            print(
                f"{name}: matched filter off {best[False]:.3f} s, on {best[True]:.3f} s, "
                f"ratio {best[True] / best[False]:.2f}"
            )


def repick(folder: Path) -> None:
    rec = []
    test = guided.WindowSearch._test

    def spy(self, *a, **k):
        on = self.matched
        self.matched = False
        r0 = test(self, *a, **k)
        self.matched = on
        r1 = test(self, *a, **k)
        if r0 is not None and r1 is not None and on:
            rec.append((r0["tau_s"], r1["tau_s"], r0["pfa"]))
        return r1

    rows = []
    guided.WindowSearch._test = spy
    try:
        for path in sorted(p for p in folder.iterdir() if p.suffix in (".wav", ".flac")):
            rec.clear()
            truth, _, _ = stress_gen.read_stress_file(path)
            pipeline.analyse_recording(path)
            tau = truth["tau_s"].to_numpy()
            for t0, t1, pfa in rec:
                i = int(np.argmin(np.abs(tau - t0)))
                rows.append({"ar_s": t0 - tau[i], "repicked_s": t1 - tau[i], "pfa": pfa})
    finally:
        guided.WindowSearch._test = test
    df = pd.DataFrame(rows)
    df["log10 pfa"] = pd.cut(np.log10(df["pfa"].clip(1e-300)), [-301, -30, -10, -6, -4, 0])
    g = df.groupby("log10 pfa", observed=True)
    out = pd.DataFrame(
        {
            "n": g.size(),
            "moved": g.apply(lambda x: int((x["ar_s"] != x["repicked_s"]).sum())),
            "AR pick within 1 ms": g["ar_s"].apply(lambda s: (s.abs() < 1e-3).mean()),
            "re-picked within 1 ms": g["repicked_s"].apply(lambda s: (s.abs() < 1e-3).mean()),
        }
    )
    print(out.round(3).to_string())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--repick", type=Path, default=None, help="a kept stress set")
    a = ap.parse_args(argv)
    if a.repick is not None:
        repick(a.repick)
    else:
        cost(a.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
