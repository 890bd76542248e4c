"""Speed against error of the three roughness models (seed paper Sec. 2.3.1, 3).

Models, all for R = 3 mm, M = 0.9 g, beta = 0.0467, N = 3e6 asperities of radius
rho = 3 µm (= R x 1e-3), drops from 9–10 cm as in the experiment, no spin, no drag:

* explicit   — model.rough.ExplicitRoughSphere + model.rough_bounce (the reference);
* statistical — model.rough.StatisticalRoughSphere (contact drawn from Eqs. (11)–(15));
* analytic   — model.distribution.monte_carlo_sec33 (eps drawn from p_eps, Eqs. (28)–(34)),
  started at the explicit runs' first-impact speeds.

Printed: index build time and memory (fixed and uniform radii), impacts per second
(CPU time of this process, one core, after build and JIT warm-up: the machine is
shared, wall time varies with the load), and the two-sample Kolmogorov–Smirnov
distance of each model's eps - eps_n(V) to the explicit model's in speed windows
|V - Vc| < 0.02 (eps_n of Eq. (9) removes the deterministic trend within a window).
A second explicit run with a different seed gives the KS distance expected from
sampling noise alone. Run: ``python benchmarks/bench_roughness.py`` (< 3 min).
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit
from scipy import stats

from model.bounce import C_V, C_VP
from model.cor import eps_pade14
from model.distribution import monte_carlo_sec33
from model.rotation import random_rotation
from model.rough import ExplicitRoughSphere, StatisticalRoughSphere, contact_kernel
from model.rough_bounce import bounce_rough_drop

R, M, N, RHO = 0.003, 9e-4, 3_000_000, 3e-6
N_DROPS = 1500  # ~90 000 impacts per model
WINDOWS = (1.3, 1.0, 0.6, 0.3, 0.15)
DV = 0.02


@njit
def _query_loop(rots, ka):
    acc = 0
    for i in range(rots.shape[0]):
        _, idx = contact_kernel(rots[i], *ka)
        acc += idx
    return acc


def query_rates(sphere, rng):
    """Contact queries per second: the index (njit loop) and brute force (per call)."""
    rots = random_rotation(rng, 20000)
    _query_loop(rots[:2], sphere.kernel_arrays)
    t0 = time.process_time()
    _query_loop(rots, sphere.kernel_arrays)
    fast = len(rots) / (time.process_time() - t0)
    t0 = time.process_time()
    for Q in rots[:20]:
        sphere.contact_bruteforce(Q)
    slow = 20 / (time.process_time() - t0)
    return fast, slow


def run_drops(sphere, seed):
    rng = np.random.default_rng(seed)
    heights = rng.uniform(0.09, 0.10, N_DROPS)
    rots = random_rotation(rng, N_DROPS)
    bounce_rough_drop(
        sphere, mass_kg=M, position_m=[0, 0, R + 0.1], rot=rots[0], rng=rng, max_impacts=3
    )  # JIT warm-up
    t0 = time.process_time()
    out = [
        bounce_rough_drop(sphere, mass_kg=M, position_m=[0, 0, R + h], rot=Q, rng=rng)[0]
        for h, Q in zip(heights, rots, strict=True)
    ]
    dt = time.process_time() - t0
    rows = np.concatenate(out)
    V = -rows[:, C_V + 2]
    return V, rows[:, C_VP + 2] / V, len(rows) / dt, [len(o) for o in out]


def ks_row(name, rate, V, eps, Vref, eref):
    """KS of eps - eps_n(V) (the roughness part; the trend of eps_n within a window is
    as large as the roughness scatter at 1 m/s and would dominate otherwise)."""
    cells = []
    d, dref = eps - eps_pade14(V), eref - eps_pade14(Vref)
    for Vc in WINDOWS:
        a, b = d[np.abs(V - Vc) < DV], dref[np.abs(Vref - Vc) < DV]
        if len(a) < 20 or len(b) < 20:
            cells.append("      -      ")
            continue
        res = stats.ks_2samp(a, b)
        cells.append(f"{res.statistic:.3f} (p={res.pvalue:.2f})")
    print(f"{name:<22s} {rate:>11.3g}  " + "  ".join(cells))


def main():
    t0 = time.process_time()
    fixed = ExplicitRoughSphere(R, n_asperities=N, asperity_radius_m=RHO, rng=1)
    t_fixed = time.process_time() - t0
    t0 = time.process_time()
    unif = ExplicitRoughSphere(
        R, n_asperities=N, asperity_radius_m=RHO, radius_distribution="uniform", rng=2
    )
    t_unif = time.process_time() - t0
    stat = StatisticalRoughSphere(R, n_asperities=N, asperity_radius_m=RHO)
    print(f"R = {R} m, N = {N:.0e} asperities, rho = {RHO} m, {N_DROPS} drops of 9-10 cm")
    print(
        f"index build: fixed radii {t_fixed:.2f} s, {fixed.nbytes / 1e6:.0f} MB; "
        f"uniform radii {t_unif:.2f} s, {unif.nbytes / 1e6:.0f} MB"
    )

    for name, sph in (("fixed", fixed), ("uniform", unif)):
        fast, slow = query_rates(sph, np.random.default_rng(3))
        print(f"contact queries/s ({name} radii): index {fast:.3g}, brute force {slow:.3g}")
    Vx, ex, rate_x, counts = run_drops(fixed, 10)
    Vx2, ex2, rate_x2, _ = run_drops(fixed, 11)
    Vu, eu, rate_u, _ = run_drops(unif, 12)
    Vs, es, rate_s, _ = run_drops(stat, 13)
    # analytic: Sec. 3.3 Monte Carlo from the same first-impact speeds, down to 0.1 m/s
    rng = np.random.default_rng(14)
    V0 = np.sqrt(2 * 9.81 * rng.uniform(0.09, 0.10, N_DROPS))
    t0 = time.process_time()
    mc = monte_carlo_sec33(
        rng=rng, n_sequences=N_DROPS, V0_mps=V0, n_asperities=N, radius_m=R, asperity_radius_m=RHO
    )[["V_mps", "eps"]].to_numpy()
    dt = time.process_time() - t0
    rate_a = len(mc) / dt
    print(f"impacts per drop (explicit): mean {np.mean(counts):.1f}")
    print(
        f"{'model':<22s} {'impacts/s':>11s}  "
        + "  ".join(f"KS D at V={Vc:<4g}     " for Vc in WINDOWS)
    )
    print("(KS of eps - eps_n(V) against the explicit fixed-rho model)")
    ks_row("explicit (2nd seed)", rate_x2, Vx2, ex2, Vx, ex)
    ks_row("explicit rho uniform", rate_u, Vu, eu, Vx, ex)
    ks_row("statistical", rate_s, Vs, es, Vx, ex)
    ks_row("analytic p_eps (MC)", rate_a, mc[:, 0], mc[:, 1], Vx, ex)
    print(f"explicit reference: {rate_x:.3g} impacts/s, {len(Vx)} impacts")
    print("scatter in the windows: sigma_r of Eq. (10) (delta V = 0.01) / std of eps - eps_n(V)")
    print(f"{'model':<22s} " + "  ".join(f"V={Vc:<4g}            " for Vc in WINDOWS))
    for name, V, e in (
        ("explicit", Vx, ex),
        ("explicit rho uniform", Vu, eu),
        ("statistical", Vs, es),
        ("analytic p_eps (MC)", mc[:, 0], mc[:, 1]),
    ):
        cells = []
        for Vc in WINDOWS:
            sel = np.abs(V - Vc) < 0.01
            cells.append(f"{e[sel].std():.2e}/{(e - eps_pade14(V))[sel].std():.2e}")
        print(f"{name:<22s} " + "  ".join(cells))


if __name__ == "__main__":
    main()
