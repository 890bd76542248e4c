"""Error budget: the example scene's table with the run time of each part, and real recordings.

    python benchmarks/bench_budget.py [--drops N] [--seed S]

Prints the Markdown report of ``bouncelab budget sample_data/eccentric_glass_budget.toml``
(each part's run time is in the last column; numba is compiled by a warm-up run first so
the times are those of the work itself), the wall time of the whole budget, and the
``--recording`` budget of every recording in ../shared/real/ (if present).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from acoustics.budget import error_budget
from acoustics.budget_report import budget_markdown, recording_markdown
from acoustics.pipeline import analyse_recording
from acoustics.recording_budget import recording_budget
from bouncelab.scene import load_scene

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "sample_data" / "eccentric_glass_budget.toml"
REAL = REPO.parent / "shared" / "real"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drops", type=int, default=None, help="override [drop] count")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    scene = load_scene(SCENE)
    if args.drops:
        scene["drop"]["count"] = args.drops
    warm = load_scene(SCENE)
    warm["drop"]["count"] = 1
    error_budget(warm, rng=np.random.default_rng(0))  # compile the numba kernels
    t0 = time.perf_counter()
    result = error_budget(scene, rng=np.random.default_rng(args.seed))
    wall = time.perf_counter() - t0
    print(
        budget_markdown(
            result,
            title=f"Error budget of {SCENE.name} "
            f"({scene['drop']['count']} drops, seed {args.seed})",
        )
    )
    print(f"Whole budget: {wall:.2f} s wall time for {len(result['sources']) + 1} parts.\n")
    if not (REAL / "SOURCES.md").exists():
        print(f"(no real recordings at {REAL})")
        return
    for rec in sorted(REAL.glob("*.wav")):
        t0 = time.perf_counter()
        table, _ = analyse_recording(rec)
        t1 = time.perf_counter()
        rb = recording_budget(table)
        t2 = time.perf_counter()
        print(recording_markdown(rb, title=f"Timing budget of {rec.name}"))
        print(f"Run time: analyse {t1 - t0:.2f} s, budget {t2 - t1:.3f} s.\n")


if __name__ == "__main__":
    main()
