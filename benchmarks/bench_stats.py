"""Benchmark of model/stats.py, model/calibrate.py and model/drag.py (prints rates).

Run: /work/venv/bin/python benchmarks/bench_stats.py [--n 1000000]
Compilation (numba) is excluded by a warm-up call on small data.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import stats

from model.calibrate import calibrate
from model.calibration import paper_calibration, sample_bouncing
from model.drag import drag_constants, drag_corrected_cor, launch_speed_from_flight_time
from model.laplace import fit_ald
from model.stats import fit_bins, running_quantiles, sigma_r


def _t(f):
    t0 = time.perf_counter()
    out = f()
    return out, time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1_000_000)
    n = ap.parse_args().n
    rng = np.random.default_rng(1)
    V = rng.uniform(0.1, 1.4, n)
    e = 0.95 - 0.03 * V + 0.01 * rng.laplace(size=n)
    # warm-up (numba compilation)
    sigma_r(V[:100], e[:100])
    running_quantiles(V[:100], e[:100])
    fit_bins(V[:200], e[:200], bins=2, n_boot=5, rng=rng)
    _, t = _t(lambda: sigma_r(V, e))
    print(f"sigma_r Eq. (10), n = {n}, grid dV = 0.01: {t:.3f} s")
    _, t = _t(lambda: sigma_r(V, e, V_grid=V))
    print(f"sigma_r Eq. (10), n = {n}, at every data point: {t:.3f} s")
    _, t = _t(lambda: running_quantiles(V, e))
    print(f"running 5/50/95 % quantiles, n = {n}: {t:.3f} s")
    x = stats.laplace_asymmetric.rvs(1.2, loc=0.9, scale=0.01, size=100_000, random_state=rng)
    _, t_ours = _t(lambda: fit_ald(x, gof=False))
    _, t_scipy = _t(lambda: stats.laplace_asymmetric.fit(x))
    print(
        f"ALD MLE n = 1e5: exact profile {t_ours * 1e3:.1f} ms, scipy fit {t_scipy * 1e3:.1f} ms "
        f"(ratio {t_scipy / t_ours:.1f})"
    )
    _, t = _t(lambda: fit_bins(V, e, bins=12, n_boot=200, rng=rng))
    print(f"fit_bins n = {n}, 12 bins, 200 bootstrap resamples each: {t:.2f} s")
    Vb, eb = sample_bouncing(paper_calibration(), n_sequences=5000, rng=rng)
    _, t = _t(lambda: calibrate(Vb, eb, bins=12, n_boot=200, rng=rng))
    print(f"calibrate paper-like data, {Vb.size} impacts, 12 bins x 200 resamples: {t:.2f} s")
    k1, k2 = drag_constants(mass_kg=2.7e-3, radius_m=0.02)
    d = rng.uniform(0.01, 0.5, 100_000)
    launch_speed_from_flight_time(d[:10], k1=k1, k2=k2)
    _, t = _t(lambda: launch_speed_from_flight_time(d, k1=k1, k2=k2))
    print(f"launch_speed_from_flight_time with drag: {d.size / t / 1e6:.2f} M flights/s")
    _, t = _t(lambda: drag_corrected_cor(d, k1=k1, k2=k2))
    print(f"drag_corrected_cor: {d.size / t / 1e6:.2f} M impacts/s")


if __name__ == "__main__":
    main()
