"""Event-driven bouncing: impacts per second and the dumbbell scatter (seed paper Fig. 9).

    python benchmarks/bench_bounce.py [--drops N]

Prints impacts/s of model.simulate.simulate_scene (one core; numba compiled before the
timing) for a sphere and dumbbells with L/R̃ = 0.02 and 0.1, without and with air drag,
then sigma_r of Eq. (10) (dV = 0.01 m/s) at a few speeds for L/R̃ = 0.01 and 0.02 and the
fraction of negative eps for L/R̃ = 0.1. Drops from 9-10 cm, v_min = 0.1 m/s unless noted.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from bouncelab.scene import validate_scene
from model.simulate import simulate_scene
from model.stats import sigma_r


def scene(count, *, q=None, air=False, v_min=0.1):
    raw = {
        "ball": {"radius_m": 0.003, "mass_kg": 0.0009, "beta": 0.0467},
        "drop": {"height_m": [0.09, 0.10], "count": count, "v_min_mps": v_min},
    }
    if q is not None:
        raw["eccentricity"] = {"L_over_R": q}
    if air:
        raw["air"] = {}
    return validate_scene(raw)


def rate(sc, seed=1):
    simulate_scene(
        scene(2, q=sc.get("eccentricity", {}).get("L_over_R"), air="air" in sc), rng=0
    )  # compile / warm up
    t = time.perf_counter()
    df = simulate_scene(sc, rng=seed)
    dt = time.perf_counter() - t
    return df, len(df) / dt, dt


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--drops", type=int, default=300)
    args = ap.parse_args()
    n = args.drops
    print(f"Event-driven bouncing (bench_bounce.py), {n} drops per case, one core")
    print(f"{'particle':<24}{'drag':<6}{'impacts':>9}{'time s':>9}{'impacts/s':>12}")
    for label, q in (("sphere", None), ("dumbbell L/R=0.02", 0.02), ("dumbbell L/R=0.1", 0.1)):
        for air in (False, True):
            df, r, dt = rate(scene(n, q=q, air=air))
            print(f"{label:<24}{'yes' if air else 'no':<6}{len(df):>9}{dt:>9.3f}{r:>12.3g}")
    print("target: >= 1e4 impacts/s for the dumbbell")
    grid = [0.11, 0.15, 0.2, 0.3, 0.5, 0.8, 1.0, 1.2]
    print()
    print("sigma_r(V), Eq. (10), dV = 0.01 m/s; paper Fig. 9: ~1e-3 ... 5e-3")
    print(f"{'L/R':<8}" + "".join(f"{v:>10.2f}" for v in grid))
    for q in (0.01, 0.02):
        df = simulate_scene(scene(4 * n, q=q), rng=7)
        tab = sigma_r(df["V_mps"], df["eps"], dV_mps=0.01, V_grid=grid)
        print(f"{q:<8}" + "".join(f"{s:>10.2e}" for s in tab["sigma_r"]))
        print(f"{'  (n)':<8}" + "".join(f"{k:>10d}" for k in tab["n"]))
    print()
    df = simulate_scene(scene(n, q=0.1, v_min=0.005), rng=9)
    e, V = df["eps"].to_numpy(), df["V_mps"].to_numpy()
    for lo, hi in ((0.1, 2.0), (0.05, 0.1), (0.02, 0.05), (0.0, 0.02)):
        m = (V >= lo) & (V < hi)
        fin = m & np.isfinite(e)
        print(
            f"L/R=0.1, V in [{lo:g}, {hi:g}) m/s: {m.sum()} impacts, "
            f"{np.mean(e[fin] < 0) * 100:.3f} % eps < 0, std(eps) = {np.std(e[fin]):.3g}, "
            f"{np.sum(m & ~np.isfinite(e))} with V <= 0"
        )


if __name__ == "__main__":
    main()
