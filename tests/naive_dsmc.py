"""Slow, obvious DSMC: one Python loop iteration per candidate pair (tests only).

Exactly the algorithm of dsmc/kernel.py written plainly: pair (i != j), e uniform on the
sphere (normalised Gaussian triple), accept if |e . v12| > u g_max with g_max = 7 v_T at the
current T, collide by Eq. (35), advance tau by 1/(N n sigma^2 pi g_max). Random numbers
from a numpy Generator (a different stream from the kernel's), so the two agree only
statistically.
"""

from __future__ import annotations

import math

import numpy as np

from dsmc.cooling import maxwellian


def naive_cooling(eps, *, n_particles, tau_out, rng, gmax_factor=7.0):
    """Constant-eps DSMC, ``n sigma^2 = m = T0 = 1``; returns T at each of ``tau_out``."""
    N = n_particles
    v = maxwellian(N, rng=rng).tolist()
    tau = 0.0
    out = []
    k = 0
    while k < len(tau_out):
        sum2 = sum(a * a + b * b + c * c for a, b, c in v)
        gmax = gmax_factor * math.sqrt(2.0 * sum2 / (3.0 * N))
        dt = 1.0 / (N * math.pi * gmax)
        for _ in range(N):  # re-estimate g_max every N candidates, as the kernel does
            if k < len(tau_out) and tau >= tau_out[k]:
                out.append(sum(a * a + b * b + c * c for a, b, c in v) / (3.0 * N))
                k += 1
            if k >= len(tau_out):
                break
            tau += dt
            i, j = rng.choice(N, size=2, replace=False)
            e = rng.standard_normal(3)
            e /= np.linalg.norm(e)
            g = [v[i][d] - v[j][d] for d in range(3)]
            gn = g[0] * e[0] + g[1] * e[1] + g[2] * e[2]
            if abs(gn) <= rng.random() * gmax:
                continue
            f = 0.5 * (1.0 + eps) * gn
            for d in range(3):
                v[i][d] -= f * e[d]
                v[j][d] += f * e[d]
    return np.array(out)
