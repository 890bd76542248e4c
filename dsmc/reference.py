"""Plain vectorised NumPy DSMC of the homogeneous cooling state (the speed and physics reference).

The same physics as :mod:`dsmc.kernel` (Eqs. (35), (55), the same time increment
``1/(N n sigma^2 pi g_max)`` per candidate pair), organised for NumPy: in each *sweep* a
random permutation pairs the particles into ``N/2`` disjoint candidate pairs, each with a
random unit vector ``e`` (normalised Gaussian triple), accepted with probability
``|e . v12|/g_max``; the sweep advances time by ``(N/2) dtau``. Disjoint pairs make the
fancy-indexed update exact. A pair is uniform over all pairs, so the sampled collision
process is the same Boltzmann one; only the within-sweep ordering differs. Used by the
tests (statistical agreement) and the benchmark (speed-up ratio).

References
----------
Seed paper Sec. 4.3.2; G. A. Bird (1994).
"""

from __future__ import annotations

import math

import numpy as np

from dsmc.cooling import GMAX_FACTOR, maxwellian
from model import calibration as cal
from model.cor import eps_pade14
from model.laplace import ald_sample


def _eps(cor, gn_abs, rng):
    if cor.kind == "constant":
        return np.full_like(gn_abs, cor.eps)
    if cor.kind == "viscoelastic":
        return eps_pade14(gn_abs, beta=cor.beta)
    p = cal.evaluate_calibration(cor.calibration, gn_abs)
    return ald_sample(
        rng, gn_abs.size, eps_max=p["eps_max"], sigma_m=p["sigma_m"], sigma_p=p["sigma_p"]
    )


def numpy_cooling(
    cor, *, n_particles, tau_out, rng, T0=1.0, m=1.0, n_sigma2=1.0, gmax_factor=GMAX_FACTOR
):
    """Vectorised DSMC; returns ``(tau, T, accepted, candidates, violations)``.

    ``tau`` are the times of the first sweep end at or after each ``tau_out`` (arrays of
    shape (len(tau_out),)); ``T = m <v^2>/3`` there.
    """
    N = int(n_particles)
    v = maxwellian(N, T0=T0, m=m, rng=rng)
    M = N // 2
    tau = 0.0
    taus, Ts = [], []
    acc = cand = viol = 0
    k = 0
    tau_out = np.asarray(tau_out, dtype=float)
    while k < len(tau_out):
        sum2 = float(np.sum(v * v))
        vT = math.sqrt(2.0 * sum2 / (3.0 * N))
        gmax = gmax_factor * vT
        perm = rng.permutation(N)
        i, j = perm[:M], perm[M : 2 * M]
        e = rng.standard_normal((M, 3))
        e /= np.sqrt(np.sum(e * e, axis=1))[:, None]
        gn = np.sum((v[i] - v[j]) * e, axis=1)
        agn = np.abs(gn)
        over = agn > gmax
        viol += int(over.sum())
        ok = over | (agn > rng.random(M) * gmax)
        ii, jj, ee, g = i[ok], j[ok], e[ok], gn[ok]
        eps = _eps(cor, np.abs(g), rng)
        f = (0.5 * (1.0 + eps) * g)[:, None] * ee
        v[ii] -= f
        v[jj] += f
        acc += int(ok.sum())
        cand += M
        tau += M / (N * n_sigma2 * math.pi * gmax)
        if over.any():
            gmax_factor = 1.1 * float(agn.max()) / vT
        while k < len(tau_out) and tau >= tau_out[k]:
            taus.append(tau)
            Ts.append(m * float(np.mean(np.sum(v * v, axis=1))) / 3.0)
            k += 1
    return np.array(taus), np.array(Ts), acc, cand, viol
