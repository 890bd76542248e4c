"""Benchmark of the DSMC kernels: speed per thread count, memory, and error against work.

    python benchmarks/bench_dsmc.py [--quick | --full]

1. Speed (constant eps = 0.9; N = 1e4, 1e5, 1e6, 1e7, with --full also 1e8; --quick stops
   at 1e6). Every kernel simulates the same span of tau (T falling by ``DECADES[N]``
   decades) in the same run: the vectorised NumPy DSMC (``dsmc/reference.py``, N <= 1e6),
   the serial numba kernel (``dsmc/kernel.py``, float64, N <= 1e7), the blocked kernel
   (``dsmc/blocked.py``) on 1 and 2 threads, and the machine's limit for the blocked
   kernel's work: ``blocked.touch_only`` draws the same random numbers and touches the
   same memory without the physics (its candidate rate times the measured acceptance).
   Columns: accepted collisions per wall second and per CPU second of the process (all
   threads), CPU nanoseconds per accepted collision, the ratios to the serial kernel and to
   the limit on the same thread count (both per CPU second, which a shared machine
   disturbs least), the parallel efficiency ``cpu/(threads * wall)`` (1: every thread busy
   all the time), the velocity arrays' size and the traced peak (tracemalloc) of the run.
   The machine may be shared: compare ratios within a run. OpenMP's idle threads spin
   (and count CPU time) between parallel regions; ``OMP_WAIT_POLICY=passive`` makes them
   sleep, so that CPU time is work only (numba's default ``omp`` threading layer).
1a. A production-like run (``--part cool``, in every mode): N = 1e6, `bouncelab cool`'s
   output schedule for 4 decades of T (eps = 0.9: ~150 collisions per particle, 100
   outputs), blocked kernel on 1 and 2 threads, its rate beside the short run's.
1b. Phases at N = 1e6 (``--part phases``, in every mode): CPU and wall time of one
   collision per particle in the block kernel (N/2 collisions, ``blocked._blocks_par``),
   the same followed by the in-block shuffle (a reshuffle's first half, done in cache),
   that shuffle alone on a cold gas (as before round 2), the transpose (its second half),
   the transpose made by the next step's blocks followed by their candidates and shuffle
   (round 3: what a run does between reshuffles), one output pass, and the output pass fused
   with the transpose; per thread count:
   where a run's time goes (Amdahl).
2. Physics of the blocking (eps = 0.5, N = 1e5, 4 decades): Haff's tau0 (with the Sonine
   factor) and the late-time Sonine coefficient a2 for block sizes and reshuffle
   intervals, beside the serial kernel (skipped by --quick).
3. The exponent's error against collisions per particle: stochastic COR, blocked kernel,
   N = 1e5 (and 1e6 with --full), one run to 6 decades, the exponent fitted over the last
   two decades of the first 2, 4, 6 decades: ``k-k_inf`` against 50/29, ``k-k_win``
   against the same fit on the kinetic-theory curve (the pure DSMC error).

Targets (issue 15): >= 2e7 accepted collisions/s at N = 1e6 with 2 threads, >= 1e7 with 1.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import resource
import sys
import time
import tracemalloc

import numba
import numpy as np

from dsmc import blocked, cooling, laws, reference, theory

# N: decades of T per speed run (~36 collisions per particle per decade at eps = 0.9)
THREADS = sorted({1, min(2, blocked.max_threads())})
DECADES = {10_000: 2.0, 100_000: 1.0, 1_000_000: 0.5, 10_000_000: 0.3, 100_000_000: 0.2}
EPS = 0.9


def _tau_end(decades):
    """Haff time at which T has fallen by ``decades`` (T0/(1+tau/tau0)^2)."""
    return theory.haff_tau0(EPS) * (10 ** (decades / 2) - 1)


def _timed(fn):
    tracemalloc.start()
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return out, wall, cpu, peak


def speed_table(ns):
    cor = laws.constant(EPS)
    print(
        f"{'N':>10} {'kernel':<11}{'acc':>11}{'acc/wall-s':>11}{'acc/cpu-s':>10}{'cpu-ns/acc':>11}"
        f"{'x serial':>9}{'x limit':>8}{'par.eff':>8}{'state MB':>9}{'peak MB':>8}"
    )
    result = {}
    for N in ns:
        t_end = _tau_end(DECADES[N])
        rows = []
        if N <= 1_000_000:

            def f_np(N=N, t_end=t_end):
                return reference.numpy_cooling(
                    cor, n_particles=N, tau_out=np.array([t_end]), rng=np.random.default_rng(1)
                )

            out, wall, cpu, peak = _timed(f_np)
            rows.append(("numpy", 1, out[2], wall, cpu, N * 24, peak))
        if N <= 10_000_000:

            def f_serial(N=N, t_end=t_end):
                return cooling.run_cooling(
                    cor, n_particles=N, decades=30, tau_max=t_end, rng=np.random.default_rng(2)
                )

            res, wall, cpu, peak = _timed(f_serial)
            rows.append(("serial", 1, res.accepted, wall, cpu, N * 24, peak))
        acc_frac = None
        for th in THREADS:

            def f_blocked(N=N, t_end=t_end, th=th):
                return cooling.run_cooling(
                    cor,
                    n_particles=N,
                    decades=30,
                    tau_max=t_end,
                    rng=np.random.default_rng(3),
                    kernel="blocked",
                    threads=th,
                )

            res, wall, cpu, peak = _timed(f_blocked)
            acc_frac = res.accepted / res.candidates
            rows.append(
                (f"blocked-{th}", th, res.accepted, wall, cpu, res.extra["state_bytes"], peak)
            )
            nblk = res.extra["n_blocks"]
        # the limit: random numbers and memory traffic of the same candidates, no physics
        gas = blocked.BlockedGas(
            blocked.maxwellian32(N, rng=np.random.default_rng(4)), seed=5, gmax_factor=7.0
        )
        n_cand = int(res.candidates)
        blocked.touch_only(gas.v, gas.bounds, gas.rs, 1000)
        for th in THREADS:
            with _threads(th):
                t0, c0 = time.perf_counter(), time.process_time()
                blocked.touch_only(gas.v, gas.bounds, gas.rs, n_cand)
                wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            rows.append((f"limit-{th}", th, int(n_cand * acc_frac), wall, cpu, gas.nbytes, 0))
        del gas
        by = {r[0]: r for r in rows}
        serial_cpu = by["serial"][2] / by["serial"][4] if "serial" in by else math.nan
        for name, th, acc, wall, cpu, state, peak in rows:
            lim = by.get(f"limit-{th}")
            x_lim = (
                (acc / cpu) / (lim[2] / lim[4]) if lim and name.startswith("blocked") else math.nan
            )
            result[(N, name)] = (acc / wall, acc / cpu, cpu / (th * wall))
            print(
                f"{N:>10} {name:<11}{acc:>11.4g}{acc / wall:>11.3g}{acc / cpu:>10.3g}"
                f"{1e9 * cpu / acc:>11.1f}{(acc / cpu) / serial_cpu:>9.2f}{x_lim:>8.2f}"
                f"{cpu / (th * wall):>8.2f}{state / 1e6:>9.1f}{peak / 1e6:>8.1f}",
                flush=True,
            )
        print(f"{'':>10} ({nblk} blocks, acceptance {acc_frac:.3f}, T fell {DECADES[N]:g} decades)")
    return result


def cool_table(N=1_000_000, decades=4.0):
    """The blocked kernel on the output schedule of ``bouncelab cool --particles N --decades
    4`` (20 outputs per decade of tau from 1e-3 tau0, to T0/10^4; constant eps = 0.9 here):
    a production run, far more collisions per output than the speed table's short runs."""
    cor = laws.constant(EPS)
    print(f"production-like run: N = {N:.0e}, {decades:g} decades, `cool`'s output schedule")
    print(
        f"{'threads':>7}{'outputs':>8}{'coll/part':>10}{'reshuffles':>11}{'acc':>11}"
        f"{'acc/wall-s':>11}{'acc/cpu-s':>10}{'cpu-ns/acc':>11}{'par.eff':>8}"
    )
    rates = {}
    for th in THREADS:
        res, wall, cpu, _ = _timed(
            lambda th=th: cooling.run_cooling(
                cor,
                n_particles=N,
                decades=decades,
                rng=np.random.default_rng(3),
                kernel="blocked",
                threads=th,
            )
        )
        acc = res.accepted
        rates[th] = (acc / wall, acc / cpu, cpu / (th * wall))
        print(
            f"{th:>7}{len(res.T) - 1:>8}{res.collisions_per_particle[-1]:>10.1f}"
            f"{res.extra['reshuffles']:>11}{acc:>11.4g}{acc / wall:>11.3g}{acc / cpu:>10.3g}"
            f"{1e9 * cpu / acc:>11.1f}{cpu / (th * wall):>8.2f}",
            flush=True,
        )
    return rates


class _threads:
    """Context: numba's thread count set to ``n`` inside, restored after."""

    def __init__(self, n):
        self.n = n

    def __enter__(self):
        self.before = numba.get_num_threads()
        numba.set_num_threads(self.n)

    def __exit__(self, *exc):
        numba.set_num_threads(self.before)


def _task_cpu():
    """CPU seconds (user + system) of every thread of this process, ``{tid: s}`` (Linux
    ``/proc/self/task``; empty elsewhere). Resolution one clock tick (10 ms): sum over reps."""
    out = {}
    tick = os.sysconf("SC_CLK_TCK")
    try:
        tids = os.listdir("/proc/self/task")
    except OSError:
        return out
    for t in tids:
        try:
            with open(f"/proc/self/task/{t}/stat") as fh:
                f = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        out[t] = (int(f[11]) + int(f[12])) / tick
    return out


def phase_table(N=1_000_000, reps=5):
    """CPU and wall time of the parts of a blocked run at N (best of ``reps`` each)."""
    gas = blocked.BlockedGas(
        blocked.maxwellian32(N, rng=np.random.default_rng(4)), seed=5, gmax_factor=7.0
    )
    nb = gas.n_blocks
    kind, eps_c, beta, codes, params = laws.constant(EPS).kernel_args()
    # v_T = sqrt(2 T/m) as in the kernel (T = 1): acceptance sqrt(8/pi)/7 = 0.228
    vT = math.sqrt(2.0)
    v0 = gas.v.copy()
    res = np.zeros((nb, 4))
    mom = np.zeros((nb, 9))
    # candidates for N/2 accepted collisions
    ncand = np.full(nb, int(0.5 * N / 0.228 / nb) + 1, dtype=np.int64)

    def collide(shuffle=False):
        blocked._blocks_par(
            gas.v, gas.bounds, gas.rs, ncand, 7.0 * vT, vT, 1.0, kind, eps_c, beta, codes,
            params, res, shuffle,
        )  # fmt: skip
        return res[:, 0].sum()

    def output():
        blocked._output_par(gas.v, gas.bounds, 0.0, 0.0, 0.0, 1.0, mom)

    def transpose():
        blocked._transpose_par(gas.v, gas.buf, gas.bounds, gas.new_bounds, 1)

    def out_transpose():
        blocked._output_transpose_par(
            gas.v, gas.buf, gas.bounds, gas.new_bounds, 1, 0.0, 0.0, 0.0, 1.0, mom
        )

    def shuffle_cold():
        blocked._shuffle_par(gas.v, gas.bounds, gas.rs)

    def gather_collide():  # a reshuffle's copy made by the next step's blocks (+ shuffle)
        blocked._new_bounds(gas.bounds, gas.new_bounds, 1)
        blocked._gather_blocks_par(
            gas.v, gas.buf, gas.bounds, gas.new_bounds, 1, gas.rs, ncand, 7.0 * vT, vT, 1.0,
            kind, eps_c, beta, codes, params, res, True,
        )  # fmt: skip
        return res[:, 0].sum()

    parts = (
        ("1 coll/particle", collide),
        ("  + shuffle", lambda: collide(True)),
        ("shuffle alone", shuffle_cold),
        ("transpose", transpose),
        ("transp.+coll+sh.", gather_collide),
        ("output pass", output),
        ("output+transp.", out_transpose),
    )
    print(f"phases of a blocked run, N = {N:.0e} ({nb} blocks), best of {reps}:")
    # per-thread ms: CPU time of each busy thread per repetition, mean over the reps (from
    # /proc/self/task, so time another process takes from a core is not in it)
    print(
        f"{'threads':>7} {'part':<16}{'wall ms':>9}{'cpu ms':>9}{'par.eff':>8}{'acc/cpu-s':>11}"
        "  per-thread ms"
    )
    for th in THREADS:
        with _threads(th):
            for name, fn in parts:
                fn()  # compile / warm the caches
                best = (math.inf, math.inf, 0)
                per_thread = {}
                for _ in range(reps):
                    gas.v[:] = v0
                    a = _task_cpu()
                    t0, c0 = time.perf_counter(), time.process_time()
                    acc = fn()
                    w, c = time.perf_counter() - t0, time.process_time() - c0
                    b = _task_cpu()
                    for t in b:
                        per_thread[t] = per_thread.get(t, 0.0) + b[t] - a.get(t, 0.0)
                    best = min(best, (w, c, acc or 0))
                w, c, acc = best
                rate = f"{acc / c:>11.3g}" if acc else f"{'':>11}"
                busy = sorted((x for x in per_thread.values() if x > 0), reverse=True)
                pt = " ".join(f"{1e3 * x / reps:.0f}" for x in busy)
                print(
                    f"{th:>7} {name:<16}{w * 1e3:>9.2f}{c * 1e3:>9.2f}{c / (th * w):>8.2f}{rate}"
                    f"  {pt}"
                )


def _a2_late(res, skip=10.0, n_batch=5):
    x = res.extra["a2"][res.collisions_per_particle[1:] >= skip]
    m = len(x) // n_batch
    b = [x[k * m : (k + 1) * m].mean() for k in range(n_batch)]
    return float(x.mean()), float(np.std(b, ddof=1) / math.sqrt(n_batch))


def blocking_table():
    eps, N = 0.5, 100_000
    cor = laws.constant(eps)
    print(
        f"eps = {eps}, N = {N}, 4 decades; theory tau0 = {theory.haff_tau0(eps):.5g} "
        f"(Sonine), a2 = {theory.sonine_a2(eps):.4f} (first Sonine approximation)"
    )
    print("kernel      block blocks reshuffle  tau0 dev       a2      +-")
    cases = [("serial", None, None)] + [
        ("blocked", b, m)
        for b, m in ((2**15, 1.0), (4096, 0.25), (4096, 1.0), (4096, 4.0), (256, 1.0), (256, 0.0))
    ]
    for kern, bs, m in cases:
        kw = (
            {}
            if kern == "serial"
            else {"kernel": "blocked", "block_size": bs, "reshuffle_every": m}
        )
        # never reshuffled, T stalls near T0/B: stop at Haff's time of 4 decades as well
        res = cooling.run_cooling(
            cor,
            n_particles=N,
            decades=4,
            tau_max=theory.haff_tau0(eps) * 99.0,
            rng=np.random.default_rng(11),
            **kw,
        )
        lt = cooling.linear_tau0(
            res.tau, res.T, T0=1.0, k=2, skip_collisions=5, cpp=res.collisions_per_particle
        )
        dev = lt / theory.haff_tau0(eps) - 1
        if kern == "serial":
            a2s, es = "(n/a)", ""
            print(f"{kern:<10}{'':>7}{'':>7}{'':>10}{dev:>+10.4f}{a2s:>9}{es:>8}", flush=True)
            continue
        a2, err = _a2_late(res)
        ms = "never" if m == 0 else f"{m:g}"
        print(
            f"{kern:<10}{bs:>7}{res.extra['n_blocks']:>7}{ms:>10}{dev:>+10.4f}{a2:>9.4f}{err:>8.4f}",
            flush=True,
        )


def exponent_table(ns):
    cor = laws.stochastic()
    k_inf = theory.exponent_theory(cor)
    print(f"stochastic COR (paper), blocked kernel; k_inf = {k_inf:.4f}")
    print(f"{'N':>9}{'decades':>8}{'coll/part':>10}{'k':>8}{'k-k_inf':>9}{'k-k_win':>9}")
    for N in ns:
        res = cooling.run_cooling(
            cor, n_particles=N, decades=6, rng=np.random.default_rng(7), kernel="blocked"
        )
        T_th = theory.theory_temperature(res.tau, cor)
        for d in (2, 4, 6):
            sel = res.T >= 10.0 ** (-d) * (1 - 1e-9)
            tau, T, cpp = res.tau[sel], res.T[sel], res.collisions_per_particle[sel]
            f = cooling.fit_cooling(tau, T, T0=1.0, window_decades=2.0)
            ft = cooling.fit_cooling(tau, T_th[sel], T0=1.0, window_decades=2.0)
            print(
                f"{N:>9}{d:>8}{cpp[-1]:>10.1f}{f['k']:>8.4f}{f['k'] - k_inf:>+9.4f}"
                f"{f['k'] - ft['k']:>+9.4f}",
                flush=True,
            )


def memory_run(N=100_000_000):
    """One blocked run at N = 1e8, ~1.8 collisions per particle (one reshuffle): memory, rate."""
    t_end = _tau_end(0.05)
    t0 = time.perf_counter()
    res = cooling.run_cooling(
        laws.constant(EPS),
        n_particles=N,
        decades=30,
        tau_max=t_end,
        rng=np.random.default_rng(8),
        kernel="blocked",
    )
    wall = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"N = {N:.0e}: {res.accepted:.3g} collisions ({res.collisions_per_particle[-1]:.2f} per "
        f"particle) in {wall:.1f} s wall incl. set-up, kernel {res.accepted_per_s:.3g}/s on "
        f"{res.extra['threads']} threads, {res.extra['n_blocks']} blocks; velocity arrays "
        f"{res.extra['state_bytes'] / 1e9:.2f} GB, peak RSS {rss / 1e3:.2f} GB",
        flush=True,
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group()
    g.add_argument(
        "--quick", action="store_true", help="N <= 1e6, speed and phase tables only (< 3 min)"
    )
    g.add_argument("--full", action="store_true", help="also N = 1e8 (2.4 GB) and 1e6 exponents")
    ap.add_argument(
        "--part",
        action="append",
        choices=("speed", "cool", "phases", "blocking", "exponent", "memory"),
        help="run only these parts (repeatable); memory: one N = 1e8 blocked run, RSS",
    )
    args = ap.parse_args(argv)
    parts = set(args.part or ["speed", "cool", "phases", "blocking", "exponent"])
    if args.full:
        parts.add("memory")
    ns = [n for n in DECADES if n <= (1e6 if args.quick else 1e7) or args.full]
    print("DSMC (bench_dsmc.py)")
    print(
        f"python {platform.python_version()}, numba {numba.__version__}, {os.cpu_count()} cores, "
        f"{blocked.max_threads()} numba threads, load average {os.getloadavg()[0]:.1f} at start"
    )
    # warm-up: compile (or load the numba cache) outside the timings
    for kw in ({}, {"kernel": "blocked"}):
        cooling.run_cooling(
            laws.constant(EPS), n_particles=2000, decades=0.5, rng=np.random.default_rng(0), **kw
        )
    if "memory" in parts:
        memory_run()
    if "speed" not in parts:
        rates = {}
    else:
        rates = speed_table(ns)
    for th, target in ((1, 1e7), (2, 2e7)):
        if (1_000_000, f"blocked-{th}") not in rates:
            continue
        w, c, eff = rates[(1_000_000, f"blocked-{th}")]
        s = rates.get((1_000_000, "serial"), (math.nan,) * 3)[1]
        lim = rates.get((1_000_000, f"limit-{th}"), (math.nan,) * 3)[1]
        print(
            f"N = 1e6, {th} thread(s): {w:.3g} accepted/s wall, {c:.3g} per CPU second "
            f"(parallel efficiency {eff:.2f}) = {c / s:.2f}x serial, {c / lim:.2f} of the limit "
            f"(per CPU s); target {target:.0e}/s: {'met' if w >= target else 'NOT met'} (wall)"
        )
    if (1_000_000, "blocked-2") in rates:
        w1, w2 = rates[(1_000_000, "blocked-1")][0], rates[(1_000_000, "blocked-2")][0]
        print(f"N = 1e6, wall-clock speed-up of 2 threads over 1: {w2 / w1:.2f}")
    if "cool" in parts:
        cool = cool_table()
        for th, target in ((1, 1e7), (2, 2e7)):
            w, c, eff = cool[th]
            short = rates.get((1_000_000, f"blocked-{th}"))
            # the ratio to the short run only when the speed part ran (else there is none)
            vs = f" = {c / short[1]:.2f}x the short run's (per CPU s)" if short else ""
            print(
                f"production-like, {th} thread(s): {w:.3g} accepted/s wall, {c:.3g} per CPU "
                f"second (parallel efficiency {eff:.2f}){vs}; target "
                f"{target:.0e}/s: {'met' if w >= target else 'NOT met'} (wall)"
            )
        if len(cool) == 2:
            print(
                f"production-like, wall-clock speed-up of 2 threads over 1: "
                f"{cool[2][0] / cool[1][0]:.2f}"
            )
    if "phases" in parts:
        phase_table()
    if "blocking" in parts and not args.quick:
        blocking_table()
    if "exponent" in parts and not args.quick:
        exponent_table([100_000, 1_000_000] if args.full else [100_000])
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS of the process: {rss:.0f} MB; load average at end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
