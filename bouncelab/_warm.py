"""Warm-up imported by the forkserver of :mod:`bouncelab.archive`'s local process pool.

Importing this module runs the analysis once on a short synthetic bouncing ball, so that
the numba kernels are loaded (from numba's cache, or compiled) in the forkserver: those of
the detection stages (:mod:`acoustics.characteristic`, :mod:`acoustics.linear_prediction`,
:mod:`acoustics.trigger`, :mod:`acoustics.changepoint`, :mod:`acoustics.refine`) and of
:mod:`acoustics.uncertainty`, all reached through :func:`acoustics.pipeline.analyse_signal`
(:func:`_warm` checks that the stage modules are the ones loaded); every
worker forked from it starts with them ready instead of loading them itself (seconds
per worker). It also caps the thread pools of the numerical libraries at one thread per
worker (unless set by the user): the pool already uses every core, more threads would
only compete. Nothing else happens; a failure here only costs that time.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy and numba are imported in the server


def _warm() -> None:
    import numpy as np

    from acoustics.pipeline import analyse_signal

    fs = 48000.0
    t = np.arange(int(1.2 * fs)) / fs
    x = 1e-4 * np.sin(2 * np.pi * 50.0 * t)
    # eight impacts of a ball bouncing with eps = 0.9: detection and drop tracking run
    for t0 in 0.05 + 0.2 * np.cumsum(np.r_[0.0, 0.9 ** np.arange(7)]):
        u = np.clip(t - t0, 0.0, None)
        x += np.where(t > t0, 0.5 * np.exp(-u / 4e-3) * np.sin(2 * np.pi * 3000.0 * u), 0.0)
    analyse_signal(x, fs_Hz=fs)
    from acoustics import changepoint, characteristic, refine, trigger

    # the detector's kernels, where they live (a kernel moved elsewhere fails here, loudly
    # in tests/test_stages.py, silently in the pool)
    assert characteristic._hp_energy_kernel.signatures and trigger._trigger_kernel.signatures
    assert changepoint._aic_kernel.signatures and refine._refine_kernel.signatures
    import pyarrow

    pyarrow.set_cpu_count(1)  # the part tables are small


try:
    _warm()
except Exception:  # noqa: BLE001 - a warm-up must never stop the pool
    pass
