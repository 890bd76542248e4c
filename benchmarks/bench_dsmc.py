"""Benchmark of the DSMC kernel: speed against error, and the speed-up over plain NumPy.

    python benchmarks/bench_dsmc.py [--quick]

For N = 1e4, 1e5, 1e6 (constant eps = 0.9 and the paper's stochastic COR) it prints
accepted collisions per second, candidate pairs per second (per CPU second of this
process, and per wall second: the machine is shared, so the CPU rate is the one-core
figure), the memory of the particle arrays and the peak RSS, and the error of the fitted
exponent (last two decades of T): ``k-k_inf`` against the asymptotic 2/(1+eta), ``k-k_win``
against the same fit on the kinetic-theory curve over the same window (pure DSMC error).
Then the vectorised NumPy DSMC of
``dsmc/reference.py`` and the kernel run the same problem, and the ratio is printed.
Targets (issue 6): >= 5e6 accepted collisions/s on one core for constant eps; stochastic
within 2x of it. Runtime ~3 min on the shared 2-core machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import sys
import time

import numpy as np

from dsmc import cooling, laws, reference, theory

# N: decades of T simulated (enough collisions for a stable rate; >= 2 for the fit window)
CASES = {10_000: 4.0, 100_000: 4.0, 1_000_000: 2.0}


def _fit_error(res, cor):
    """Fitted k minus the asymptotic k_theory, and minus the same fit on the theory curve."""
    k_th = theory.exponent_theory(cor)
    f = cooling.fit_cooling(res.tau, res.T, T0=1.0, window_decades=2.0)
    T_th = theory.theory_temperature(res.tau, cor)
    ft = cooling.fit_cooling(res.tau, T_th, T0=1.0, window_decades=2.0)
    return f["k"] - k_th, f["k"] - ft["k"], f["k_err"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 1e4 and 1e5 only")
    args = ap.parse_args(argv)
    cases = {n: d for n, d in CASES.items() if not (args.quick and n > 100_000)}
    print("DSMC (bench_dsmc.py)")
    print(
        f"python {platform.python_version()}, {os.cpu_count()} cores, "
        f"load average {os.getloadavg()[0]:.1f} at start, serial kernel (no threads)"
    )
    # warm-up: compile (or load the numba cache) outside the timings
    for cor in (laws.constant(0.9), laws.stochastic()):
        cooling.run_cooling(cor, n_particles=1000, decades=0.5, rng=np.random.default_rng(0))
    print(
        f"{'law':<11}{'N':>9}{'decades':>8}{'coll/part':>10}{'acc/cpu-s':>11}"
        f"{'cand/cpu-s':>12}{'acc/wall-s':>11}{'mem MB':>8}{'k-k_inf':>9}{'k-k_win':>9}"
        f"{'fit err':>9}"
    )
    rates = {}
    for N, decades in cases.items():
        for name, cor in (("constant", laws.constant(0.9)), ("stochastic", laws.stochastic())):
            best = None
            for rep in range(2 if N <= 100_000 else 1):  # best of 2: the machine is shared
                res = cooling.run_cooling(
                    cor, n_particles=N, decades=decades, rng=np.random.default_rng(100 + rep)
                )
                if best is None or res.accepted_per_cpu_s > best.accepted_per_cpu_s:
                    best = res
            dk, dkw, kerr = _fit_error(best, cor)
            mem = N * 3 * 8 / 1e6
            rates[(name, N)] = best.accepted_per_cpu_s
            print(
                f"{name:<11}{N:>9}{decades:>8.1f}{best.collisions_per_particle[-1]:>10.1f}"
                f"{best.accepted_per_cpu_s:>11.3g}{best.candidates / best.cpu_time_s:>12.3g}"
                f"{best.accepted_per_s:>11.3g}{mem:>8.1f}{dk:>+9.4f}{dkw:>+9.4f}{kerr:>9.4f}",
                flush=True,
            )
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS of the process: {rss:.0f} MB (velocities: 24 bytes per particle)")
    for N in cases:
        r = rates[("stochastic", N)] / rates[("constant", N)]
        print(f"N = {N:>8}: stochastic/constant rate = {r:.2f} (target >= 0.5)")

    # the same problem in plain vectorised NumPy and in the kernel
    N = 100_000
    cor = laws.constant(0.9)
    tau_out = np.geomspace(0.05, 20.0, 20)  # T falls ~1 decade
    t0 = time.process_time()
    ta, T, acc, cand, viol = reference.numpy_cooling(
        cor, n_particles=N, tau_out=tau_out, rng=np.random.default_rng(1)
    )
    t_np = time.process_time() - t0
    res = cooling.run_cooling(
        cor, n_particles=N, decades=3, tau_max=float(ta[-1]), rng=np.random.default_rng(2)
    )
    np_rate = acc / t_np
    print(f"same problem (eps = 0.9, N = {N}, tau to {ta[-1]:.1f}, T -> {T[-1]:.3g}):")
    print(f"  numpy reference: {acc} collisions in {t_np:.2f} cpu-s = {np_rate:.3g}/s")
    print(
        f"  numba kernel:    {res.accepted} collisions in {res.cpu_time_s:.2f} cpu-s = "
        f"{res.accepted_per_cpu_s:.3g}/s"
    )
    print(
        f"  speed-up kernel/numpy = {res.accepted_per_cpu_s / np_rate:.1f}x; "
        f"T at the end: numpy {T[-1]:.4g}, kernel {res.T[-1]:.4g}, "
        f"Haff {theory.haff_temperature(ta[-1], eps=0.9):.4g}"
    )
    target = rates[("constant", 100_000)]
    print(
        f"target >= 5e6 accepted/s (constant, N = 1e5): measured {target:.3g} -> "
        f"{'met' if target >= 5e6 else 'NOT met'}"
    )
    print(f"load average at end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
