#!/usr/bin/env python3
"""Regenerate the example recordings in ``sample_data/`` bit for bit.

    python scripts/make_sample_data.py            # all scenes, into sample_data/
    python scripts/make_sample_data.py --only rough_steel --out /tmp/check

Each ``sample_data/NAME.toml`` gives ``NAME.wav`` and ``NAME_truth.csv``, exactly as
``bouncelab synth sample_data/NAME.toml --out sample_data/NAME.wav --truth
sample_data/NAME_truth.csv --seed SEED`` with the seed listed below. The same code,
library versions and platform give the same bytes; the versions are written to
``sample_data/VERSIONS.json`` and tests/test_synth_cli.py checks the bytes when they match.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_data"
SEEDS = {"rough_steel": 1, "eccentric_glass": 2, "robot_multidrop": 3}


def library_versions() -> dict:
    """The versions that decide the bytes of a rendering (floating-point libm/BLAS paths,
    libsndfile's encoder): bit-for-bit equality is a claim for these versions only."""
    import platform

    import numba
    import pandas
    import scipy
    import soundfile

    return {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
        "pandas": pandas.__version__,
        "soundfile": soundfile.__version__,
        "libsndfile": soundfile.__libsndfile_version__,
    }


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
    if args.out.resolve() == SAMPLE.resolve():
        (SAMPLE / "VERSIONS.json").write_text(json.dumps(library_versions(), indent=2) + "\n")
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
