"""Warm-up imported by the forkserver of :mod:`bouncelab.archive`'s local process pool.

Importing this module runs the detector once on a short synthetic click train, so that
the numba kernels are loaded (from numba's cache, or compiled) in the forkserver; every
worker forked from it starts with them ready instead of loading them itself (seconds
per worker). Nothing else happens; a failure here only costs that time.
"""

from __future__ import annotations


def _warm() -> None:
    import numpy as np

    from acoustics.pipeline import analyse_signal

    fs = 48000.0
    t = np.arange(int(0.6 * fs)) / fs
    x = 1e-4 * np.sin(2 * np.pi * 50.0 * t)
    for t0 in (0.1, 0.3, 0.45):  # three clicks: a sequence with one eps
        u = np.clip(t - t0, 0.0, None)
        x += np.where(t > t0, 0.5 * np.exp(-u / 4e-3) * np.sin(2 * np.pi * 3000.0 * u), 0.0)
    analyse_signal(x, fs_Hz=fs)


try:
    _warm()
except Exception:  # noqa: BLE001 - a warm-up must never stop the pool
    pass
