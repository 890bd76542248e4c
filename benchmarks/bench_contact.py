"""The seed's Figs. 5/6, 8, 9 and 11 under each contact law (issue 14).

    python benchmarks/bench_contact.py [--quick]

Every simulation goes through the scene path of ``bouncelab simulate``
(``bouncelab.scene.validate_scene`` -> ``model.simulate.simulate_scene``) with
``[ball] contact = "paper" | "frictionless" | "rough"`` (model/impact.py); R = 3 mm,
M = 0.9 g, beta = 0.0467, released at rest with a random orientation from 9-10 cm
(Fig. 11: from 5.1 cm, first impact at 1 m/s), no drag. Printed, with statistical
errors (bootstrap over impacts, 200 resamples, for standard deviations; Poisson for
counts):

0. Energy bookkeeping: the kinetic energy change each impact records
   (column ``dT_J``), summed over a drop, with eps_n = eps_t = 1.
1. "paper" unchanged: md5 of the CSV that ``bouncelab simulate`` writes for each
   sample scene (sample_data/*.toml, seed 0); compare with the values before issue 14
   in benchmarks/REPORT.md.
2. The independent simulation's table (issue 14): std of eps - eps_n(V) in windows
   |V - V0| < 0.01 m/s for L/R~ = 0.01, 0.02, measured against theirs.
3. Fig. 9: sigma_r of Eq. (10) (dV = 0.01 m/s) and sigma_r / (1 - mean eps) for
   L/R~ = 0.02 (seed: "sigma ~ 1...5e-3", "relative error of 1 - eps 20...50 %").
4. Fig. 8: L/R~ = 0.1, drops down to 0.005 m/s: share of eps < 0 by speed (seed: a
   finite probability of negative values).
5. Figs. 5/6: explicit rough sphere, 3e6 asperities of radius <= R x 1e-3 (uniform):
   sigma_r(V) (seed: rises towards small V).
6. Fig. 11: rough sphere of Sec. 3.3 (1e6 asperities, rho = 5e-4 mm): the engine's
   std of eps - eps_n(V) against the analytic p_eps Monte Carlo of the same law (KS
   distance; "rough" has no closed form once the contact slides).

``--quick`` runs about a fifth of the drops (a few minutes on a loaded machine).
"""

from __future__ import annotations

import argparse
import hashlib
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy import stats

from bouncelab.scene import validate_scene
from model.cor import eps_pade14
from model.distribution import monte_carlo_sec33
from model.simulate import simulate_scene
from model.stats import sigma_r

LAWS = ("paper", "frictionless", "rough")
BETA = 0.0467
ROOT = Path(__file__).resolve().parents[1]
# issue 14, independent simulation: std of eps - eps_n(V), units of 1e-3
THEIRS = {
    ("paper", 0.01): (0.85, 0.34, 0.08, 0.04),
    ("frictionless", 0.01): (4.6, 1.7, 0.38, 0.22),
    ("paper", 0.02): (5.1, 1.9, 0.42, 0.16),
    ("frictionless", 0.02): (19.0, 6.9, 1.4, 0.72),
}
TABLE_V = (0.11, 0.3, 1.0, 1.2)


def scene(count, contact, *, q=None, v_min=0.1, height=(0.09, 0.10), roughness=None):
    raw = {
        "ball": {"radius_m": 0.003, "mass_kg": 0.0009, "beta": BETA, "contact": contact},
        "drop": {"height_m": list(height), "count": count, "v_min_mps": v_min},
    }
    if q is not None:
        raw["eccentricity"] = {"L_over_R": q}
    if roughness is not None:
        raw["roughness"] = roughness
    return validate_scene(raw)


def run(sc, seed):
    df = simulate_scene(sc, rng=seed)
    V, e = df["V_mps"].to_numpy(), df["eps"].to_numpy()
    ok = np.isfinite(e)
    return V[ok], e[ok]


def boot_std(x, rng, n_boot=200):
    """(std, bootstrap standard error) of x."""
    if x.size < 3:
        return np.nan, np.nan
    idx = rng.integers(0, x.size, (n_boot, x.size))
    return float(np.std(x)), float(np.std(np.std(x[idx], axis=1)))


def window(V, e, V0, dV=0.01):
    m = np.abs(V - V0) < dV
    return e[m] - eps_pade14(V[m], beta=BETA), m.sum()


def md5_of_samples():
    print("\n1. sample scenes through `bouncelab simulate` (seed 0), md5 of the CSV:")
    with tempfile.TemporaryDirectory() as tmp:
        for toml in sorted((ROOT / "sample_data").glob("*.toml")):
            out = Path(tmp) / (toml.stem + ".csv")
            subprocess.run(
                [sys.executable, "-m", "bouncelab", "simulate", str(toml), "--out", str(out)]
                + ["--seed", "0", "--quiet"],
                check=True,
                capture_output=True,
                cwd=ROOT,
            )
            print(f"   {toml.name:<30s} {hashlib.md5(out.read_bytes()).hexdigest()}")


def energy_bookkeeping(n):
    print(
        f"0. energy: eps_n = 1 (beta = 0), eps_t = 1, {n} drops of 9-10 cm, 300 impacts each; "
        "|sum of the recorded impact energy changes| / energy at release, median and max "
        "over drops, after 10 and 300 impacts"
    )
    for q in (0.1, 0.02):
        for law in LAWS:
            sc = scene(n, law, q=q, v_min=1e-9)
            sc["ball"]["beta"] = 0.0
            sc["drop"]["max_impacts"] = 300
            df = simulate_scene(sc, rng=3)
            dT = df["dT_J"].to_numpy()
            cells = []
            for k in (10, 300):
                rel = []
                for _, g in df.groupby("sequence"):
                    E0 = 0.5 * 0.0009 * g["V_mps"].iloc[0] ** 2  # at rest at release
                    rel.append(abs(dT[g.index[:k]].sum()) / E0)
                cells.append(f"after {k:>3}: median {np.median(rel):.1e}, max {np.max(rel):.1e}")
            print(f"   L/R = {q:<5g}{law:<14}" + "   ".join(cells))


def issue_table(n, rng):
    print(
        f"\n2. std of eps - eps_n(V), |V - V0| < 0.01 m/s, units of 1e-3 ({n} drops of "
        "9-10 cm per case): measured +- bootstrap error / independent simulation"
    )
    print(f"{'L/R':<6}{'law':<14}" + "".join(f" {f'V={v:g}':>27}" for v in TABLE_V))
    runs = {}
    for q in (0.01, 0.02):
        for law in LAWS:
            V, e = run(scene(n, law, q=q), seed=7)
            runs[q, law] = (V, e)
            cells = []
            for v0, ref in zip(TABLE_V, THEIRS.get((law, q), (None,) * 4), strict=True):
                d, _ = window(V, e, v0)
                s, se = boot_std(d, rng)
                theirs = f" / {ref:g} ({s * 1e3 / ref - 1:+.0%})" if ref else ""
                cells.append(f"{s * 1e3:.3g}+-{se * 1e3:.2g}{theirs}")
            print(f"{q:<6g}{law:<14}" + "".join(f" {c:>27}" for c in cells))
    return runs


def fig9(runs, rng):
    grid = [0.11, 0.2, 0.3, 0.5, 0.8, 1.0, 1.2]
    print(
        "\n3. Fig. 9: sigma_r of Eq. (10), dV = 0.01 m/s (seed: ~1...5e-3 for L/R~ = 0.02), "
        "and for L/R~ = 0.02 sigma_r / (1 - mean eps) (seed: 20...50 %)"
    )
    print(f"{'L/R':<6}{'law':<14}" + "".join(f"{f'V={v:g}':>17}" for v in grid))
    for (q, law), (V, e) in runs.items():
        tab = sigma_r(V, e, dV_mps=0.01, V_grid=grid)
        se = [boot_std(e[np.abs(V - v) < 0.01], rng)[1] for v in grid]
        print(
            f"{q:<6g}{law:<14}"
            + "".join(f"{s:>10.2e}+-{x:.0e}" for s, x in zip(tab["sigma_r"], se, strict=True))
        )
        if q == 0.02:
            print(
                f"{'':<6}{'  /(1-eps)':<14}"
                + "".join(f"{r:>17.0%}" for r in tab["sigma_r"] / (1 - tab["mean"]))
            )


def fig8(n):
    print(
        f"\n4. Fig. 8: L/R~ = 0.1, {n} drops of 9-10 cm down to 0.005 m/s; share of eps < 0 "
        "(+- Poisson); independent simulation, frictionless: 3-6e-4 at 0.02-0.1 m/s"
    )
    bands = ((0.1, 2.0), (0.02, 0.1), (0.005, 0.02))
    print(f"{'law':<14}" + "".join(f"{f'V in [{lo:g}, {hi:g})':>30}" for lo, hi in bands))
    for law in LAWS:
        V, e = run(scene(n, law, q=0.1, v_min=0.005), seed=9)
        cells = []
        for lo, hi in bands:
            m = (V >= lo) & (V < hi)
            k = int(np.sum(e[m] < 0))
            cells.append(f"{k}/{m.sum()} = {k / m.sum():.1e}+-{np.sqrt(max(k, 1)) / m.sum():.0e}")
        print(f"{law:<14}" + "".join(f"{c:>30}" for c in cells))


def fig56(n, quick, rng):
    rough = {
        "n_asperities": 3_000_000,
        "asperity_radius_m": 3e-6,
        "radius_distribution": "uniform",
        "model": "explicit",
    }
    grid = [0.15, 0.3, 0.6, 1.0, 1.3]
    print(
        f"\n5. Figs. 5/6: explicit rough sphere, 3e6 asperities of radius <= 3 um (uniform), "
        f"{n} drops; sigma_r of Eq. (10) (seed: rises towards small V)"
    )
    print(f"{'law':<14}" + "".join(f"{f'V={v:g}':>19}" for v in grid) + f"{'mean eps at 1':>15}")
    for law in LAWS:
        V, e = run(scene(n, law, roughness=rough), seed=5)
        tab = sigma_r(V, e, dV_mps=0.01, V_grid=grid)
        se = [boot_std(e[np.abs(V - v) < 0.01], rng)[1] for v in grid]
        cells = "".join(f"{s:>11.2e}+-{x:.0e}" for s, x in zip(tab["sigma_r"], se, strict=True))
        print(f"{law:<14}{cells}{tab['mean'][3]:>15.5f}")


def fig11(n, rng):
    rough = {"n_asperities": 1_000_000, "asperity_radius_m": 5e-7, "model": "statistical"}
    grid = (0.2, 0.4, 0.6, 0.8, 1.0)
    dV = 0.02
    h = 1.0 / (2 * 9.81)  # first impact at 1 m/s, as Sec. 3.3
    print(
        f"\n6. Fig. 11: statistical rough sphere of Sec. 3.3 (1e6 asperities, rho = 0.5 um), "
        f"{n} drops from V0 = 1 m/s to 0.1 m/s; std of eps - eps_n(V) in |V - Vc| < {dV} "
        "(units of 1e-6) and KS distance D to the analytic p_eps Monte Carlo of the same law"
    )
    print(f"{'law':<14}{'source':<10}" + "".join(f"{f'V={v:g}':>28}" for v in grid))
    for law in LAWS:
        V, e = run(scene(n, law, height=(h, h), roughness=rough), seed=11)
        mc = (None, None)
        if law != "rough":
            df = monte_carlo_sec33(
                rng=np.random.default_rng(12),
                n_sequences=n,
                n_asperities=1e6,
                asperity_radius_m=5e-7,
                beta=BETA,
                contact=law,
            )
            mc = df["V_mps"].to_numpy(), df["eps"].to_numpy()
        for src, (VV, ee) in (("engine", (V, e)), ("p_eps MC", mc)):
            if VV is None:
                print(f"{law:<14}{src:<10}" + f"{'no closed form (sliding contact)':>40}")
                continue
            cells = []
            for vc in grid:
                d, _ = window(VV, ee, vc, dV)
                s, se = boot_std(d, rng)
                ks = ""
                if src == "p_eps MC":
                    d_eng, _ = window(V, e, vc, dV)
                    res = stats.ks_2samp(d, d_eng)
                    ks = f" D={res.statistic:.2f},p={res.pvalue:.2f}"
                cells.append(f"{s * 1e6:.3g}+-{se * 1e6:.1g}{ks}")
            print(f"{law:<14}{src:<10}" + "".join(f"{c:>28}" for c in cells))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="about a fifth of the drops")
    args = ap.parse_args()
    k = 5 if args.quick else 1
    rng = np.random.default_rng(1)
    t0 = time.perf_counter()
    print(f"bench_contact.py{' --quick' if args.quick else ''}: contact laws {', '.join(LAWS)}")
    energy_bookkeeping(200 // k)
    md5_of_samples()
    runs = issue_table(3000 // k, rng)
    fig9(runs, rng)
    fig8(1000 // k)
    fig56(1500 // k, args.quick, rng)
    fig11(3000 // k, rng)
    print(f"\ntotal {time.perf_counter() - t0:.0f} s wall")


if __name__ == "__main__":
    main()
