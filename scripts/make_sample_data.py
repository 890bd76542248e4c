#!/usr/bin/env python3
"""Regenerate the example recordings in ``sample_data/`` bit for bit.

    python scripts/make_sample_data.py            # all scenes, into sample_data/
    python scripts/make_sample_data.py --only rough_steel --out /tmp/check

Each ``sample_data/NAME.toml`` gives ``NAME.wav`` and ``NAME_truth.csv``, exactly as
``bouncelab synth sample_data/NAME.toml --out sample_data/NAME.wav --truth
sample_data/NAME_truth.csv --seed SEED`` with the seed listed below. The same code,
library versions and platform give the same bytes (tests/test_synth_cli.py checks it).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_data"
SEEDS = {"rough_steel": 1, "eccentric_glass": 2, "robot_multidrop": 3}


def make(name: str, out_dir: Path) -> dict:
    from acoustics.synth import synthesise_scene
    from bouncelab.scene import load_scene

    scene = load_scene(SAMPLE / f"{name}.toml")
    return synthesise_scene(
        scene,
        rng=np.random.default_rng(SEEDS[name]),
        out_path=out_dir / f"{name}.wav",
        truth_path=out_dir / f"{name}_truth.csv",
    )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=SAMPLE, help="output folder (default sample_data/)")
    p.add_argument(
        "--only",
        choices=sorted(SEEDS),
        action="append",
        help="regenerate only this scene (repeatable)",
    )
    args = p.parse_args(argv)
    for name in args.only or list(SEEDS):
        s = make(name, args.out)
        size = Path(s["out"]).stat().st_size
        print(
            f"{s['out']}: {s['duration_s']:.2f} s, {s['n_drops']} drops, {s['n_impacts']} "
            f"impacts, {size / 1e6:.2f} MB"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
