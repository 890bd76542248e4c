r"""Numba DSMC of the homogeneous cooling state (seed paper Sec. 4.3.2).

Algorithm (one *candidate pair* at a time, as in the paper)
-----------------------------------------------------------
1. Pick a pair ``i != j`` uniformly and a unit vector ``e`` uniformly on the full sphere.
2. Accept it with probability ``|e . v12| / g_max`` (Eq. (55)), ``v12 = v_i - v_j``.
3. If accepted, draw ``eps`` at the normal relative speed ``g_n = |e . v12|`` (see
   :mod:`dsmc.laws`) and apply Eq. (35)::

       v_i' = v_i - (1+eps)/2 (v12 . e) e,      v_j' = v_j + (1+eps)/2 (v12 . e) e

   Momentum is conserved exactly and the kinetic energy changes by exactly
   ``-(1 - eps^2)(m/4)(v12 . e)^2`` for every real ``eps`` (``eps > 1`` gains energy,
   ``eps < 0`` is allowed), because ``(v12' . e) = -eps (v12 . e)``.
4. Advance time by ``dtau = 1/(N n sigma^2 pi g_max)`` per candidate.

Time increment (derived). The Boltzmann collision rate in a volume ``V = N/n`` is
``R = (1/2) N n sigma^2 <int de Theta(g.e) (g.e)> = (1/2) N n sigma^2 pi <|g|>``
(``int de Theta(g.e)(g.e) = pi |g|``). A candidate is accepted with probability
``<|e.g|>_e / g_max = <|g|>/(2 g_max)`` (``e`` on the full sphere; ``e`` and ``-e`` give the
same collision). Equating accepted candidates per time to ``R``:
``dtau = <|g|>/(2 g_max) / R = 1/(N n sigma^2 pi g_max)``. (Bird's NTC form
``2/(N n sigma^2 pi g_max)`` belongs to the acceptance ``|g|/g_max``; with ``|e.g|/g_max``
the acceptance is half as large and so is ``dtau``.) The Haff test checks this to < 1 %.

The bound. ``g_max = 7 v_T`` with ``v_T = sqrt(2T/m)`` (Eq. (55); ``e.v12`` is Gaussian with
standard deviation ``v_T`` for a Maxwellian, so ``P(|e.v12| > 7 v_T) = 2.6e-12`` per
candidate). ``T`` is the *current* temperature: ``g_max`` is re-estimated every ``N``
candidates from the running kinetic energy (exactly recomputed at every output time),
so the acceptance stays ~11 % as the gas cools. A candidate with ``|e.v12| > g_max`` is a
*bound violation*: it is counted, collides (probability 1), and the factor 7 is raised to
``1.1 |e.v12|/v_T`` for the rest of the run.

Sampling ``e``: by Archimedes' theorem ``z = e . v12/|v12|`` is uniform on [-1, 1], so the
acceptance test needs only ``|v12|^2 z^2`` (no square root); for an accepted pair ``e`` is
built as ``z ghat + sqrt(1-z^2)(cos(phi) t1 + sin(phi) t2)`` with ``phi`` uniform and
``(t1, t2)`` an orthonormal basis of the plane normal to ``ghat`` (Duff et al. 2017). ``e``
is then exactly uniform on the sphere, and the scheme is the paper's.

Random numbers: xoshiro256** (Blackman & Vigna 2018) with its 256-bit state in a uint64
array seeded from the caller's :class:`numpy.random.Generator`; the state persists across
kernel calls, so a run is reproducible from the generator's seed and independent of
numba's global random state. Both indices of a pair come from one 64-bit output, each
32-bit half mapped to ``[0, N)`` by multiply-shift (Lemire 2019) without rejection: an
index's probability deviates from ``1/N`` by at most a relative ``N/2^32`` (2e-4 at N = 1e6),
immaterial for statistically identical particles (measured: 10-20 % faster than two
doubles). ``z``, the acceptance number, ``phi`` and the COR draw use 53-bit doubles.

Rescaling. At every output time the velocities are divided by ``sqrt(<v^2>/3)`` and the
factor is kept in ``scale`` (true velocity = ``scale`` * stored velocity). The stored gas
therefore always has ``T ~ 1``; COR laws are evaluated at the true speed
``scale * g_n``, the time step uses the true ``g_max``. No under- or overflow occurs
however many decades of T are simulated (the limit is ``T`` itself, ~1e-300).

Numba cache: the kernels are compiled with ``cache=True``. Numba re-validates a cached
kernel against its own source file only, so after editing ``model/calibration.py`` or
``model/cor.py`` (the njit functions ``_run`` calls) delete ``dsmc/__pycache__/*.nb[ci]``.

Parallelism: none here. :mod:`dsmc.blocked` is the parallel version (pairs within
cache-sized blocks, reshuffled every collision per particle, float32 storage); it shares
:func:`collide_accepted` and :func:`collide` with this kernel. This serial kernel stays the
float64 reference and the fallback (``bouncelab cool --kernel serial``).

References
----------
Seed paper Eqs. (35), (54), (55); G. A. Bird, *Molecular Gas Dynamics and the Direct
Simulation of Gas Flows* (1994); T. Pöschel and T. Schwager, *Computational Granular
Dynamics* (2005), Ch. 4; D. Blackman and S. Vigna, ACM TOMS 47 (2021) (xoshiro256**);
T. Duff et al., JCGT 6 (2017) (orthonormal basis); D. Lemire, ACM TOMACS 29 (2019).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from model.calibration import ald_params
from model.cor import pade14_scalar
from model.laplace import ald_ppf

_TWO_PI = 2.0 * math.pi
# counters (int64 array): candidates, accepted collisions, bound violations
I_CAND, I_ACC, I_VIOL = 0, 1, 2
# state (float64 array): tau, scale, gmax factor, max |g_n|/v_T seen, 1 if stopped by max_acc
F_TAU, F_SCALE, F_GFAC, F_MAXRATIO, F_CAPPED = 0, 1, 2, 3, 4


@njit(cache=True)
def _rotl(x, k):
    return (x << k) | (x >> (np.uint64(64) - k))


@njit(cache=True)
def next_double(s):
    """Next uniform double in [0, 1) from the xoshiro256** state ``s`` (uint64 (4,)); njit."""
    return float(next_u64(s) >> np.uint64(11)) * 1.1102230246251565e-16  # 2^-53


@njit(cache=True)
def next_u64(s):
    """Next 64-bit output of xoshiro256** (state ``s``, uint64 (4,)); njit."""
    s0 = s[0]
    s1 = s[1]
    s2 = s[2]
    s3 = s[3]
    result = _rotl(s1 * np.uint64(5), np.uint64(7)) * np.uint64(9)
    t = s1 << np.uint64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, np.uint64(45))
    s[0] = s0
    s[1] = s1
    s[2] = s2
    s[3] = s3
    return result


@njit(cache=True)
def collide(v, i, j, ex, ey, ez, eps):
    """Eq. (35) on particles ``i, j`` of ``v`` (N, 3) along unit ``e``; returns ``g_n = v12 . e``.

    Arithmetic in float64 for any dtype of ``v`` (a float32 ``v`` is rounded on store).

    The change of ``sum |v|^2`` is exactly ``-(1 - eps^2)/2 g_n^2`` (energy ``m/2`` times that).
    """
    gn = (
        (np.float64(v[i, 0]) - np.float64(v[j, 0])) * ex
        + (np.float64(v[i, 1]) - np.float64(v[j, 1])) * ey
        + (np.float64(v[i, 2]) - np.float64(v[j, 2])) * ez
    )
    f = 0.5 * (1.0 + eps) * gn
    v[i, 0] -= f * ex
    v[i, 1] -= f * ey
    v[i, 2] -= f * ez
    v[j, 0] += f * ex
    v[j, 1] += f * ey
    v[j, 2] += f * ez
    return gn


@njit(cache=True)
def cor_value(kind, eps_c, beta, codes, params, speed, u):
    """COR of one collision at true normal speed ``speed``; ``u`` uniform (stochastic only)."""
    if kind == 0:
        return eps_c
    if kind == 1:
        return pade14_scalar(speed, beta)
    e, sm, sp = ald_params(codes, params, speed)
    return ald_ppf(u, e, sm, sp)


@njit(cache=True)
def try_pair(v, i, j, rs, gmax, gmax2, vT, scale, kind, eps_c, beta, codes, params):
    """One candidate pair ``i != j`` of ``v`` (N, 3), float64 arithmetic whatever ``v``'s dtype.

    Draws ``z`` and the acceptance number from ``rs`` (and, if accepted, ``phi`` and the COR
    number), accepts with probability ``|e . v12|/g_max`` and collides by Eq. (35).
    Returns ``(status, ratio, dsum2)``: status 0 rejected, 1 accepted, 2 accepted bound
    violation (``|e . v12| > g_max``; ``ratio = |e . v12|/v_T``); ``dsum2`` is the exact
    change of ``sum |v|^2`` (``-(1 - eps^2)/2 g_n^2``), stored units. njit.
    """
    gx = np.float64(v[i, 0]) - np.float64(v[j, 0])
    gy = np.float64(v[i, 1]) - np.float64(v[j, 1])
    gz = np.float64(v[i, 2]) - np.float64(v[j, 2])
    g2 = gx * gx + gy * gy + gz * gz
    z = 2.0 * next_double(rs) - 1.0
    gn2 = g2 * z * z
    u = next_double(rs)
    status = 1
    ratio = 0.0
    if gn2 > gmax2:
        status = 2
        ratio = math.sqrt(gn2) / vT
    else:
        ug = u * gmax
        if gn2 <= ug * ug:
            return 0, 0.0, 0.0
    phi = _TWO_PI * next_double(rs)
    ueps = next_double(rs) if kind == 2 else 0.5
    dsum = collide_accepted(
        v,
        i,
        j,
        gx,
        gy,
        gz,
        g2,
        z,
        math.cos(phi),
        math.sin(phi),
        ueps,
        scale,
        kind,
        eps_c,
        beta,
        codes,
        params,
    )
    return status, ratio, dsum


@njit(cache=True)
def collide_accepted(
    v, i, j, gx, gy, gz, g2, z, cphi, sphi, ueps, scale, kind, eps_c, beta, codes, params
):
    """Collide an accepted pair: ``e`` uniform on the sphere with ``e·ghat = z``, Eq. (35).

    ``(gx, gy, gz)`` is ``v_i - v_j`` (float64), ``g2`` its square; ``(cphi, sphi)`` the cosine
    and sine
    of the azimuth of ``e`` about ``ghat`` (uniform), ``ueps`` a uniform number in (0, 1)
    for the COR draw (stochastic law only). Returns the exact change of ``sum |v|^2``,
    ``-(1 - eps^2)/2 g_n^2`` (stored units). njit.
    """
    # accepted: build e uniform on the sphere with e . ghat = z
    g = math.sqrt(g2)
    hx = gx / g
    hy = gy / g
    hz = gz / g
    sgn = 1.0 if hz >= 0.0 else -1.0
    a = -1.0 / (sgn + hz)
    b = hx * hy * a
    t1x = 1.0 + sgn * hx * hx * a
    t1y = sgn * b
    t1z = -sgn * hx
    t2x = b
    t2y = sgn + hy * hy * a
    t2z = -hy
    r = math.sqrt(max(0.0, 1.0 - z * z))
    cp = r * cphi
    sp = r * sphi
    ex = z * hx + cp * t1x + sp * t2x
    ey = z * hy + cp * t1y + sp * t2y
    ez = z * hz + cp * t1z + sp * t2z
    speed = abs(g * z) * scale
    eps = cor_value(kind, eps_c, beta, codes, params, speed, ueps)
    gn = collide(v, i, j, ex, ey, ez, eps)
    return -0.5 * (1.0 - eps * eps) * gn * gn


@njit(cache=True)
def _sum_sq(v):
    s = 0.0
    for i in range(v.shape[0]):
        s += v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2]
    return s


@njit(cache=True)
def remove_mean(v):
    """Subtract the mean velocity from ``v`` (N, 3) in place (float64 sums, any storage
    type); returns ``N |<v>|^2``, the centre-of-mass part of ``sum |v|^2`` removed.

    Collisions conserve momentum only to rounding, so the gas's mean velocity drifts by
    ~machine epsilon times the thermal speed; its energy never decays, and without this
    the temperature ``m <v^2>/3`` would stop falling at ~eps^2 T0 (measured: 6e-33 T0 in
    float64, 1e-16 T0 in float32 storage). The granular temperature is that of the
    peculiar velocities, so the kernels remove the mean at every output time.
    """
    N = v.shape[0]
    mx = 0.0
    my = 0.0
    mz = 0.0
    for i in range(N):
        mx += np.float64(v[i, 0])
        my += np.float64(v[i, 1])
        mz += np.float64(v[i, 2])
    mx /= N
    my /= N
    mz /= N
    for i in range(N):
        v[i, 0] = np.float64(v[i, 0]) - mx
        v[i, 1] = np.float64(v[i, 1]) - my
        v[i, 2] = np.float64(v[i, 2]) - mz
    return N * (mx * mx + my * my + mz * mz)


@njit(cache=True)
def _run(
    v,
    rs,
    fstate,
    icount,
    tau_out,
    stop_v2,
    kind,
    eps_c,
    beta,
    codes,
    params,
    n_sigma2,
    rescale,
    out_v2,
    out_acc,
    max_acc,
):
    """Advance the gas through the output times ``tau_out``; return how many were filled.

    ``out_v2[k]`` receives the true ``<v^2>/3`` at ``tau_out[k]`` (``T/m``); the run stops
    after the first output with ``<v^2>/3 <= stop_v2``, or (``fstate[F_CAPPED] = 1``, the
    current output not filled) once ``max_acc`` collisions in total have been made. State
    in ``fstate``/``icount``/``rs``.
    """
    N = v.shape[0]
    tau = fstate[F_TAU]
    scale = fstate[F_SCALE]
    gfac = fstate[F_GFAC]
    maxratio = fstate[F_MAXRATIO]
    n_cand = icount[I_CAND]
    n_acc = icount[I_ACC]
    n_viol = icount[I_VIOL]
    sum2 = _sum_sq(v)
    filled = 0
    nN = np.uint64(N)
    nN1 = np.uint64(N - 1)
    m32 = np.uint64(0xFFFFFFFF)
    for k in range(tau_out.shape[0]):
        target = tau_out[k]
        capped = False
        while tau < target:
            if n_acc >= max_acc:
                capped = True
                break
            # re-estimate the bound from the current energy; fixed for <= N candidates
            vT = math.sqrt(2.0 * sum2 / (3.0 * N))  # stored units (v_T = sqrt(2T/m))
            gmax = gfac * vT
            gmax2 = gmax * gmax
            dt = 1.0 / (N * n_sigma2 * math.pi * gmax * scale)
            n_block = N
            need = (target - tau) / dt
            if need < n_block:
                n_block = int(need) + 1
            tau0 = tau
            done = 0
            raised = False
            for c in range(n_block):
                done = c + 1
                # both indices from one 64-bit draw (multiply-shift of each 32-bit half)
                r64 = next_u64(rs)
                i = np.int64(((r64 >> np.uint64(32)) * nN) >> np.uint64(32))
                j = np.int64(((r64 & m32) * nN1) >> np.uint64(32))
                if j >= i:
                    j += 1
                status, ratio, dsum = try_pair(
                    v, i, j, rs, gmax, gmax2, vT, scale, kind, eps_c, beta, codes, params
                )
                if status == 0:
                    continue
                if status == 2:
                    n_viol += 1
                    if ratio > maxratio:
                        maxratio = ratio
                    gfac = 1.1 * ratio
                    raised = True
                sum2 += dsum
                n_acc += 1
                if raised:
                    break
            n_cand += done
            tau = tau0 + done * dt
        if capped:
            fstate[F_CAPPED] = 1.0
            break
        remove_mean(v)
        sum2 = _sum_sq(v)
        v2 = scale * scale * sum2 / (3.0 * N)
        out_v2[k] = v2
        out_acc[k] = n_acc
        filled = k + 1
        if rescale and sum2 > 0.0:
            f = math.sqrt(sum2 / (3.0 * N))
            inv = 1.0 / f
            for i in range(N):
                v[i, 0] *= inv
                v[i, 1] *= inv
                v[i, 2] *= inv
            scale *= f
            sum2 = _sum_sq(v)
        if v2 <= stop_v2:
            break
    fstate[F_TAU] = tau
    fstate[F_SCALE] = scale
    fstate[F_GFAC] = gfac
    fstate[F_MAXRATIO] = maxratio
    icount[I_CAND] = n_cand
    icount[I_ACC] = n_acc
    icount[I_VIOL] = n_viol
    return filled
