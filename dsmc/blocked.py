r"""Blocked, parallel DSMC of the homogeneous cooling state for 1e6-1e8 particles.

The physics is that of :mod:`dsmc.kernel` (Eq. (35): an accepted collision of pair ``ij``
with unit vector ``e`` has the joint density ``|e . v12|`` over pairs and the sphere;
rescaling to ``T = 1`` at every output). What changes is *which* pairs are candidates, where
the velocities live, and how the density ``|e . v12| = |v12| |z|`` (``z = e . ghat``) is
sampled: the serial kernel draws ``z`` uniform on [-1, 1] and accepts with probability
``|v12| |z| / g_max``; this one accepts with probability ``|v12| / g_max`` and then draws
``e`` with density ``|e . ghat|`` by Malley's method (:func:`_collide_disk`): a point
``(a, c)`` uniform in the unit disk (Marsaglia's rejection), ``q = a^2 + c^2``, projected up
onto the hemisphere about ``ghat``, ``e = sqrt(1 - q) ghat + a t1 + c t2`` with the
orthonormal basis ``(t1, t2)`` of the plane normal to ``ghat`` (Duff et al. 2017). Then
``z = sqrt(1 - q)`` has density ``2 z`` on [0, 1] and the azimuth is uniform: the law of
``|z|`` and the azimuth of the serial kernel's accepted pairs; ``e`` and ``-e`` give the same
collision, so the sign of ``z`` is not drawn. ``g_n = |g| z``, the change of ``sum |v|^2`` is
``-(1 - eps^2)/2 |g|^2 (1 - q)``, and the whole collision costs two square roots and one
division (the basis is used scaled by ``|g|``; round 2's step, ``z = sign(w) sqrt(|w|)``
and :func:`dsmc.kernel.collide_accepted`, cost four square roots, six divisions and a
second load of both particles). The joint law of ``(pair, e)`` is the same, the acceptance
doubles (``<|v12|>/g_max = sqrt(8/pi)/7 = 0.228`` against ``<|v12||z|>/g_max = 0.114``) and
so does the time increment per candidate, ``dtau = 2/(N n sigma^2 pi g_max)``: the
collision rate and Haff's prefactor are unchanged, with half the candidates.

Blocks. The particles are split into ``nb`` contiguous blocks of ``B ~ block_size`` particles
(default 2^15: 384 kB of float32 velocities, inside the 512 kB L2 cache of a core). For a
time ``Dtau`` every block runs its own candidates, pairs drawn uniformly *within* the block:
a block of ``B_b`` particles is a gas of the same density ``n`` in the volume ``B_b/n``, so
its candidates come at the rate ``B_b n sigma^2 pi g_max`` and it gets
``K_b = ceil(K B_b / N)`` of the ``K`` candidates of the step; the clock advances by
``sum_b K_b dtau`` with the global ``dtau`` above — exactly the serial accounting (the
global collision rate is the sum of the blocks' rates). All blocks use the same global
``g_max`` (re-estimated at every step from the energy ledger below).

Reshuffling. At least every ``reshuffle_every`` collisions per particle (default 1, i.e.
after ``N/2`` accepted collisions) the block membership is redrawn: (1) each block is
shuffled in place (Fisher-Yates), (2) block ``a`` is cut into ``nb`` equal chunks and chunk
``k`` goes to new block ``(k + a + r) mod nb`` with a random rotation ``r`` (a skewed
transpose, a sequential copy of chunks of ``B/nb`` particles). The step before a reshuffle
is sized to end at it, and each block does (1) at the end of its candidates, while it is in
cache, with its own stream continued (:func:`_block_candidates`; done afterwards on the
whole gas it cost 5-7 ms at N = 1e6, a random pass over memory). When the output time
comes first and at least half the interval will have passed by then, the reshuffle is made
at that output, and (2) is fused with the output pass (:func:`_output_transpose_par`: one
pass instead of two); the intervals are then between ``reshuffle_every/2`` and
``reshuffle_every``, never longer. Otherwise (2) is left to the next step: each new block
copies its chunks and runs its candidates at once, while the copy is in its core's cache
(:func:`_gather_blocks_par`; the same numbers as a transpose followed by the step, and
~3 ms less CPU per reshuffle at N = 1e6 on the shared machine: the copy's reads and the
step's first touches of its block from L3 are one pass). Two particles that shared a
block share the next one with probability ``~1/nb``, as for a uniform permutation of all
``N``. Why every collision per particle is enough: within a step a block is an isolated
DSMC of ``B_b`` particles, so it differs from the whole gas only by effects of relative
order ``1/B`` — its own momentum (a kinetic energy fraction ``~1/B`` that does not dissipate
until the next reshuffle; the whole gas has the same for ``1/N`` forever), recollisions
with a previous partner (probability ``~ M^2/B`` for ``M`` collisions per particle between
reshuffles: 3e-5 for ``M = 1``, ``B = 2^15``) and the spread of block temperatures
(``<dT_b^2>/T^2 = 2/(3B)``, a cooling-rate shift of ``(3/8) 2/(3B) ~ 1e-5``). Without
reshuffling they accumulate: each block keeps its momentum for ever, so ``T`` cannot fall
below ``~T0/B`` — the tests run such a configuration and see Haff's law and ``a2`` fail.
The benchmark's blocking table shows tau0 and a2 unchanged for ``M`` = 0.25, 1, 4 and
blocks of 256-2^15. A reshuffle costs the in-cache shuffle and the copy, a few ms of CPU at
N = 1e6 (a collision per particle is ~40 ms), or the shuffle alone when the copy is fused
with an output pass; ``bench_dsmc.py --part phases``.

Storage. Velocities are float32, AoS ``(N, 3)`` (12 bytes per particle, one 16-byte read per
particle of a pair), plus a second array of the same size for the reshuffle copy: 24 bytes
per particle, 2.4 GB at N = 1e8. The acceptance test of a candidate is made in float32
(differences of the stored values; the acceptance number ``u = (k + 1/2) 2^-24`` from 24
random bits, exact in float32: a relative error ~1e-7 of a probability, immaterial; a pair
with ``|v12|`` within 1e-7 of its threshold is decided either way). Every accepted collision
is computed in float64 from the stored values and rounded once on store (relative 6e-8 per
component, unbiased). The energy is kept in a float64 *ledger*: the exact change ``-(1 -
eps^2)(m/4) g_n^2`` of every collision, summed from the last output on. At every output one
pass over the gas (:func:`_output_rows`, blocks in parallel, in place or into the reshuffle
buffer) removes the mean velocity left by the previous output, rescales to ``T ~ 1`` (factor
from the ledger) and sums ``v`` and ``|v|^2`` before, ``v``, ``|v|^2`` and ``|v|^4`` after
(float64): the energy of the peculiar velocities at the output time is exact, its relative
difference from the ledger is recorded (``extra["energy_drift_max"]``: the rounding of one
output interval, a random walk of ~1e-9, tested < 1e-7) and the ledger restarts from it; the
reported ``T`` is the stored one, as in the serial kernel. (A ledger never resynchronised
would not do: the rounding errors are absolute, do not dissipate, and grow relative to ``T``
as ``T`` falls.) float32 is safe over any number of decades because the velocities are
rescaled to ``T = 1`` at every output (the factor actually applied, measured from the
peculiar energies before and after, is kept in float64: the true peculiar energy is
unchanged by the pass, rounding included; the mean the pass's own rounding leaves, ~1e-11
v_T, goes at the next output) and because the dissipation per collision, ``(1 - eps^2)/2
g_n^2``, is >= 1e-3 of ``g_n^2`` for every law here, far above the 6e-8 rounding (``eps =
1``: ``T`` stays constant to float32 precision, not to 1e-12). The velocity statistics
(``a2``) come from the stored velocities.

Random numbers and reproducibility. One xoshiro256** stream per block (and one for the
reshuffle's rotations), the ``4 (nb + 1)`` state words drawn by SplitMix64 from one 64-bit
seed of the caller's generator (Vigna's recommended seeding). Each block's work depends
only on its own stream and its own particles, and every sum over blocks is taken in block
order, so a run is **identical for any number of threads** (tested for 1 and 2), not only
run to run.

Parallelism: ``numba.prange`` over blocks (collisions and shuffles, chunk copies, the output
pass); the number of threads is numba's (:func:`numba.set_num_threads`, set by
:func:`BlockedGas.advance`); a gas of one block calls the block functions directly. Every
``parallel=True`` function is its own Python function: numba's cache keys compiled code by
module, name and line, not by the flags, so a serial and a parallel dispatcher of one
function share a cache entry and one runs the other's code (this had made the kernel
serial on every thread count; tests/test_blocked.py checks the functions are distinct).

Bound violations. ``g_max = 7 v_T`` bounds ``|v12|`` here (``|e . v12|`` in the serial
kernel). A candidate with ``|v12| > g_max`` collides (probability 1) and is counted, as in
the serial kernel; the factor 7 is raised to ``1.1 |v12|/v_T`` after the step in which it
happened (the serial kernel raises it at once); ``max_gn_over_vT`` of the run is then the
largest ``|v12|/v_T``. With 7 ``v_T`` the probability is 1.3e-10 per candidate (``|v12|/v_T``
is chi-distributed with 3 degrees of freedom; 2.6e-12 for ``|e . v12|``): ~0.04 expected in
an N = 1e6 run of 4 decades (3e8 candidates), none in any run here.

References
----------
Seed paper Eqs. (35), (55); G. A. Bird (1994); D. Blackman and S. Vigna, ACM TOMS 47 (2021)
(xoshiro256**, SplitMix64 seeding); Brilliantov & Pöschel (2004) (the Sonine ``a2``).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit, prange

from dsmc.kernel import (
    F_CAPPED,
    F_GFAC,
    F_MAXRATIO,
    F_SCALE,
    F_TAU,
    I_ACC,
    I_CAND,
    I_VIOL,
    _rotl,
    cor_value,
    next_u64,
)
from model.errors import ParameterError

BLOCK_SIZE = 2**15  # particles per block: 384 kB of float32 (N, 3), inside a 512 kB L2 cache
RESHUFFLE_EVERY = 1.0  # collisions per particle between reshuffles (module docstring)
# extra fstate slots: energy ledger, max drift, collisions since the last reshuffle, and the
# mean velocity (stored units) that the next output removes
F_LEDGER, F_DRIFT, F_SINCE, F_MX, F_MY, F_MZ = 5, 6, 7, 8, 9, 10
N_FSTATE = 11
_M32 = np.uint64(0xFFFFFFFF)
_M24 = np.uint64(0xFFFFFF)
_TWO_M32 = 2.0**-32


def n_blocks(n_particles, block_size=BLOCK_SIZE):
    """Number of blocks: ``ceil(N/block_size)`` rounded up to an even number if > 1, at most
    ``sqrt(N)`` (chunks >= 1 particle).

    Even: the blocks of a step split evenly between two threads (31 blocks for N = 1e6 left
    one thread 16 and the other 15, the two-thread wall clock 1/32 longer than balanced);
    the count does not depend on the thread count, so neither do the results.
    """
    nb = -(-int(n_particles) // int(block_size))
    nb += nb % 2 if nb > 1 else 0
    return max(1, min(nb, math.isqrt(int(n_particles))))


def splitmix64_states(seed, n_streams):
    """``(n_streams, 4)`` uint64 xoshiro256** states from SplitMix64 seeded with ``seed``."""
    mask = (1 << 64) - 1
    x = int(seed) & mask
    out = np.empty(4 * n_streams, dtype=np.uint64)
    for k in range(4 * n_streams):
        x = (x + 0x9E3779B97F4A7C15) & mask
        z = x
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
        out[k] = z ^ (z >> 31)
    st = out.reshape(n_streams, 4)
    st[~st.any(axis=1), 0] = 1  # the all-zero state is a fixed point (probability 2^-256)
    return st


@njit(cache=True)
def _index(r32, n):
    """Multiply-shift map of a 32-bit number to [0, n) (Lemire 2019, no rejection)."""
    return np.int64((r32 * np.uint64(n)) >> np.uint64(32))


@njit(cache=True)
def _xo(s0, s1, s2, s3):
    """xoshiro256** on a state held in locals: ``(output, s0, s1, s2, s3)`` (= next_u64)."""
    result = _rotl(s1 * np.uint64(5), np.uint64(7)) * np.uint64(9)
    t = s1 << np.uint64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, np.uint64(45))
    return result, s0, s1, s2, s3


@njit(cache=True)
def _hi(r64):
    """Upper 32 bits of ``r64`` as a uniform number in (0, 1)."""
    return (float(r64 >> np.uint64(32)) + 0.5) * _TWO_M32


@njit(cache=True)
def _lo(r64):
    """Lower 32 bits of ``r64`` as a uniform number in (0, 1)."""
    return (float(r64 & _M32) + 0.5) * _TWO_M32


@njit(cache=True)
def _fisher_yates(v, lo, n, s0, s1, s2, s3):
    """Shuffle rows ``lo .. lo+n-1`` of ``v`` in place (two 32-bit indices per 64-bit
    draw); the xoshiro256** state in and out as locals."""
    r64 = np.uint64(0)
    for t in range(n - 1, 0, -1):
        if (n - 1 - t) % 2 == 0:
            r64, s0, s1, s2, s3 = _xo(s0, s1, s2, s3)
            r32 = r64 >> np.uint64(32)
        else:
            r32 = r64 & _M32
        s = lo + _index(r32, t + 1)
        p = lo + t
        for c in range(3):
            x = v[p, c]
            v[p, c] = v[s, c]
            v[s, c] = x
    return s0, s1, s2, s3


@njit(cache=True)
def _block_candidates(
    v, lo, n, n_cand, rs, gmax, vT, scale, kind, eps_c, beta, codes, params, res, b, shuffle
):
    """``n_cand`` candidates among particles ``lo .. lo+n-1``; results into ``res[b]``.

    Per candidate one 64-bit draw for the pair (two 32-bit indices) and one for the
    acceptance number (its lower 24 bits; the upper 32 are the COR number of the
    stochastic law). An accepted pair draws a point ``(a, c)`` uniform in the unit disk
    (Marsaglia's rejection) and collides along ``e = sqrt(1 - q) ghat + a t1 + c t2``
    (:func:`_collide_disk`). ``shuffle``: then shuffle the block in place
    (:func:`_fisher_yates`, the block's own stream continued), the first half of a
    reshuffle, while the block is still in cache.
    """
    gmax2 = gmax * gmax
    ug_unit = np.float32(gmax * 2.0**-24)  # g_max times the acceptance number's unit
    acc = 0
    viol = 0
    ratio_max = 0.0
    dsum = 0.0
    s0, s1, s2, s3 = rs[0], rs[1], rs[2], rs[3]  # the stream in registers for the loop
    # unsigned indices: no negative-index wraparound code in the loop
    ulo = np.uint64(lo)
    un = np.uint64(n)
    un1 = np.uint64(max(n - 1, 1))
    if n >= 2:
        for _ in range(n_cand):
            r64, s0, s1, s2, s3 = _xo(s0, s1, s2, s3)
            i = ulo + (((r64 >> np.uint64(32)) * un) >> np.uint64(32))
            j = ulo + (((r64 & _M32) * un1) >> np.uint64(32))
            j += np.uint64(j >= i)
            xi, yi, zi = v[i, 0], v[i, 1], v[i, 2]
            xj, yj, zj = v[j, 0], v[j, 1], v[j, 2]
            # the acceptance test |v12| > u g_max in float32 (its relative error 1e-7 is
            # immaterial for a probability); an accepted pair is recomputed in float64.
            # u = (k + 1/2) 2^-24 from 24 bits, exact in float32, never 0 or 1
            hx = xi - xj
            hy = yi - yj
            hz = zi - zj
            h2 = hx * hx + hy * hy + hz * hz
            r64, s0, s1, s2, s3 = _xo(s0, s1, s2, s3)
            ug32 = (np.float32(np.int32(r64 & _M24)) + np.float32(0.5)) * ug_unit
            if h2 <= ug32 * ug32:
                continue
            gx = np.float64(xi) - np.float64(xj)
            gy = np.float64(yi) - np.float64(yj)
            gz = np.float64(zi) - np.float64(zj)
            g2 = gx * gx + gy * gy + gz * gz
            if g2 > gmax2:
                viol += 1
                ratio_max = max(ratio_max, math.sqrt(g2) / vT)
            acc += 1
            ueps = _hi(r64)  # the COR number (stochastic law only)
            # (a, c) uniform in the unit disk: Marsaglia's rejection, 4/pi draws on average
            while True:
                r64, s0, s1, s2, s3 = _xo(s0, s1, s2, s3)
                a = 2.0 * _hi(r64) - 1.0
                c = 2.0 * _lo(r64) - 1.0
                q = a * a + c * c
                if q < 1.0:
                    break
            g = math.sqrt(g2)
            z2 = 1.0 - q
            z = math.sqrt(z2)
            if kind == 0:
                eps = eps_c
            else:  # a call (the laws' arrays stay out of the inlined collision)
                eps = cor_value(kind, eps_c, beta, codes, params, g * z * scale, ueps)
            dx, dy, dz, d2 = _collide_disk(gx, gy, gz, g2, g, a, c, z2, z, eps)
            v[i, 0] = np.float64(xi) - dx
            v[i, 1] = np.float64(yi) - dy
            v[i, 2] = np.float64(zi) - dz
            v[j, 0] = np.float64(xj) + dx
            v[j, 1] = np.float64(yj) + dy
            v[j, 2] = np.float64(zj) + dz
            dsum += d2
    if shuffle:
        s0, s1, s2, s3 = _fisher_yates(v, lo, n, s0, s1, s2, s3)
    rs[0], rs[1], rs[2], rs[3] = s0, s1, s2, s3
    res[b, 0] = acc
    res[b, 1] = viol
    res[b, 2] = ratio_max
    res[b, 3] = dsum


@njit(cache=True, inline="always")
def _collide_disk(gx, gy, gz, g2, g, a, c, z2, z, eps):
    """Eq. (35) for ``g = v_i - v_j`` along ``e = z ghat + a t1 + c t2``, ``z = sqrt(1 - q)``.

    ``(a, c)`` uniform in the unit disk, ``q = a^2 + c^2``, ``z2 = 1 - q``; ``(t1, t2)`` the
    orthonormal basis of the plane normal to ``ghat`` of Duff et al. (2017). Then ``e`` is a
    unit vector in the hemisphere about ``ghat`` with density ``e . ghat / pi`` (Malley's
    method: the disk point projected up), i.e. ``|e . ghat|`` on the sphere with ``e`` and
    ``-e`` identified, which give the same collision; ``g_n = e . g = |g| z``. The basis is
    used scaled by ``|g|`` (``|g| t1``, ``|g| t2``: one division, no normalisation of
    ``g``; ``g = |g|`` and ``z`` come from the caller, which also computes the COR ``eps``
    of the collision). Returns ``(dx, dy, dz, d2)``: the change ``-d`` of ``v_i`` (``+d`` of
    ``v_j``), ``d = (1 + eps)/2 g_n e``, and the exact change of ``sum |v|^2``,
    ``-(1 - eps^2)/2 g_n^2 = -(1 - eps^2)/2 |g|^2 (1 - q)``. njit, inlined into the caller
    (``inline="always"``; scalars only: arrays passed to an inlined function are
    reference-counted at every call). It was a call (LLVM had not inlined it: ~30 argument
    words on the stack, the loop's state spilled and reloaded); inlining it cut the
    collision step's CPU per accepted collision by 17-19 % (benchmarks/REPORT.md, round 5).
    """
    sg = 1.0 if gz >= 0.0 else -1.0
    ia = -1.0 / (sg * g + gz)  # |sg g + gz| >= |g| > 0
    xy = gx * gy * ia
    t1x = g + sg * gx * gx * ia  # |g| t1
    t1y = sg * xy
    t1z = -sg * gx
    t2x = xy  # |g| t2
    t2y = sg * g + gy * gy * ia
    t2z = -gy
    h = 0.5 * (1.0 + eps)
    hz2 = h * z2
    hz = h * z
    dx = hz2 * gx + hz * (a * t1x + c * t2x)
    dy = hz2 * gy + hz * (a * t1y + c * t2y)
    dz = hz2 * gz + hz * (a * t1z + c * t2z)
    return dx, dy, dz, -0.5 * (1.0 - eps * eps) * g2 * z2


@njit(cache=True)
def _output_rows(v, dst, src, to, m, mx, my, mz, f, out, b):
    """The output pass on rows ``src .. src+m-1`` of ``v``: ``(v - m) f`` (float64, rounded
    once on store) into rows ``to ..`` of ``dst`` (``dst`` may be ``v``, ``to = src``: in
    place). Adds to ``out[b]``: ``sum v``, ``sum |v|^2`` before (3 + 1 entries) and
    ``sum v``, ``sum |v|^2``, ``sum |v|^4`` of the stored result (3 + 2), all float64."""
    ax = 0.0
    ay = 0.0
    az = 0.0
    a2 = 0.0
    bx = 0.0
    by = 0.0
    bz = 0.0
    b2 = 0.0
    b4 = 0.0
    for p in range(m):
        x = np.float64(v[src + p, 0])
        y = np.float64(v[src + p, 1])
        z = np.float64(v[src + p, 2])
        ax += x
        ay += y
        az += z
        a2 += x * x + y * y + z * z
        x32 = np.float32((x - mx) * f)  # rounded once, kept in registers (no reload)
        y32 = np.float32((y - my) * f)
        z32 = np.float32((z - mz) * f)
        dst[to + p, 0] = x32
        dst[to + p, 1] = y32
        dst[to + p, 2] = z32
        x = np.float64(x32)
        y = np.float64(y32)
        z = np.float64(z32)
        bx += x
        by += y
        bz += z
        q = x * x + y * y + z * z
        b2 += q
        b4 += q * q
    out[b, 0] += ax
    out[b, 1] += ay
    out[b, 2] += az
    out[b, 3] += a2
    out[b, 4] += bx
    out[b, 5] += by
    out[b, 6] += bz
    out[b, 7] += b2
    out[b, 8] += b4


@njit(cache=True, parallel=True)
def _output_par(v, bounds, mx, my, mz, f, out):
    """The output pass in place, block ``b``'s sums into ``out[b]`` (:func:`_output_rows`)."""
    for b in prange(bounds.shape[0] - 1):
        out[b, :] = 0.0
        _output_rows(v, v, bounds[b], bounds[b], bounds[b + 1] - bounds[b], mx, my, mz, f, out, b)


@njit(cache=True)
def _chunk(lo, n, k, nb):
    """Start and length of chunk ``k`` of ``nb`` of a block ``[lo, lo + n)``."""
    a = (k * n) // nb
    return lo + a, ((k + 1) * n) // nb - a


@njit(cache=True)
def _new_bounds(bounds, new_bounds, rot):
    """Bounds of the new blocks: block ``q`` receives chunk ``(q - a - rot) mod nb`` of
    every old block ``a``, in order of ``a``."""
    nb = bounds.shape[0] - 1
    new_bounds[0] = 0
    for q in range(nb):
        tot = 0
        for a in range(nb):
            _, m = _chunk(bounds[a], bounds[a + 1] - bounds[a], (q - a - rot) % nb, nb)
            tot += m
        new_bounds[q + 1] = new_bounds[q] + tot


@njit(cache=True, parallel=True)
def _shuffle_par(v, bounds, rs):
    """Fisher-Yates within every block, each with its own stream (what
    :func:`_block_candidates` does with ``shuffle=True``, without the candidates)."""
    for a in prange(bounds.shape[0] - 1):
        st = rs[a]
        lo = bounds[a]
        st[0], st[1], st[2], st[3] = _fisher_yates(
            v, lo, bounds[a + 1] - lo, st[0], st[1], st[2], st[3]
        )


@njit(cache=True)
def _gather_block(v, buf, bounds, new_bounds, rot, q):
    """New block ``q`` of a skewed transpose: its chunks, one from every old block ``a`` in
    order of ``a``, copied from ``v`` into ``buf`` (``new_bounds`` made by
    :func:`_new_bounds`)."""
    nb = bounds.shape[0] - 1
    dst = new_bounds[q]
    for a in range(nb):
        src, m = _chunk(bounds[a], bounds[a + 1] - bounds[a], (q - a - rot) % nb, nb)
        for p in range(m):
            buf[dst + p, 0] = v[src + p, 0]
            buf[dst + p, 1] = v[src + p, 1]
            buf[dst + p, 2] = v[src + p, 2]
        dst += m


@njit(cache=True, parallel=True)
def _transpose_par(v, buf, bounds, new_bounds, rot):
    """Second half of a reshuffle: the skewed transpose of chunks from ``v`` into ``buf``."""
    _new_bounds(bounds, new_bounds, rot)
    for q in prange(bounds.shape[0] - 1):
        _gather_block(v, buf, bounds, new_bounds, rot, q)


@njit(cache=True, parallel=True)
def _output_transpose_par(v, buf, bounds, new_bounds, rot, mx, my, mz, f, out):
    """The output pass fused with the transpose: chunks of ``v`` go through
    :func:`_output_rows` into their places in ``buf``; new block ``q``'s sums into
    ``out[q]`` (chunks in order of the old block)."""
    nb = bounds.shape[0] - 1
    _new_bounds(bounds, new_bounds, rot)
    for q in prange(nb):
        out[q, :] = 0.0
        dst = new_bounds[q]
        for a in range(nb):
            src, m = _chunk(bounds[a], bounds[a + 1] - bounds[a], (q - a - rot) % nb, nb)
            _output_rows(v, buf, src, dst, m, mx, my, mz, f, out, q)
            dst += m


@njit(cache=True)
def _step_block(v, bounds, b, ncand, rs, gmax, vT, scale, law, res, shuffle):
    """:func:`_block_candidates` on block ``b`` of ``bounds``; ``law`` = ``(kind, eps_c,
    beta, codes, params)``."""
    lo, n = bounds[b], bounds[b + 1] - bounds[b]
    kind, eps_c, beta, codes, params = law
    _block_candidates(
        v, lo, n, ncand[b], rs[b], gmax, vT, scale, kind, eps_c, beta, codes, params, res, b,
        shuffle,
    )  # fmt: skip


@njit(cache=True, parallel=True)
def _blocks_par(
    v, bounds, rs, ncand, gmax, vT, scale, kind, eps_c, beta, codes, params, res, shuffle
):
    """:func:`_block_candidates` on every block, in parallel (numba ``prange``)."""
    law = (kind, eps_c, beta, codes, params)
    for b in prange(bounds.shape[0] - 1):
        _step_block(v, bounds, b, ncand, rs, gmax, vT, scale, law, res, shuffle)


@njit(cache=True, parallel=True)
def _gather_blocks_par(
    v, buf, bounds, new_bounds, rot, rs, ncand, gmax, vT, scale, kind, eps_c, beta, codes,
    params, res, shuffle,
):  # fmt: skip
    """A reshuffle's transpose (:func:`_transpose_par`, ``new_bounds`` already made) fused
    with the next step: new block ``q`` copies its chunks from ``v`` into ``buf``
    (:func:`_gather_block`) and runs its candidates there at once, while it is in cache."""
    law = (kind, eps_c, beta, codes, params)
    for q in prange(bounds.shape[0] - 1):
        _gather_block(v, buf, bounds, new_bounds, rot, q)
        _step_block(buf, new_bounds, q, ncand, rs, gmax, vT, scale, law, res, shuffle)


# Numba's cache keys a compiled function by its module, name and line, not by its flags:
# two dispatchers of one Python function (one parallel=True, one not) share a cache entry
# and the second loads the first's machine code. The blocked kernel once lost its
# parallelism that way (serial code run for both). Every parallel function here is
# therefore its own Python function, and a single block calls the block function directly.


@njit(cache=True)
def _run_blocked(
    v,
    buf,
    bounds,
    new_bounds,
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
    out_a2,
    max_acc,
    reshuffle_every,
):
    """Advance the gas through ``tau_out``; returns ``(filled, swapped)``.

    As :func:`dsmc.kernel._run` (same ``fstate``/``icount`` slots, plus the ledger, the
    maximal energy drift, the collisions since the last reshuffle and the mean velocity the
    next output removes); ``out_a2`` receives
    the Sonine coefficient ``(3/5) <v^4>/<v^2>^2 - 1`` of the stored velocities. The state
    ends in ``buf`` (and ``new_bounds``) if ``swapped`` is odd: the caller swaps them.
    ``reshuffle_every <= 0``: never reshuffle.
    """
    N = v.shape[0]
    nb = bounds.shape[0] - 1
    tau = fstate[F_TAU]
    scale = fstate[F_SCALE]
    gfac = fstate[F_GFAC]
    maxratio = fstate[F_MAXRATIO]
    ledger = fstate[F_LEDGER]  # true sum |v|^2 (float64), exact changes only
    drift = fstate[F_DRIFT]
    since = fstate[F_SINCE]
    n_cand = icount[I_CAND]
    n_acc = icount[I_ACC]
    n_viol = icount[I_VIOL]
    res = np.zeros((nb, 4))
    ncand = np.empty(nb, dtype=np.int64)
    mom = np.zeros((nb, 9))
    mx, my, mz = fstate[F_MX], fstate[F_MY], fstate[F_MZ]  # mean left by the last output
    rs_g = rs[nb]
    swapped = 0
    filled = 0
    pending = False  # a reshuffle's transpose still to make (by the next step's blocks)
    rot = 0
    acc_per_shuffle = 0.5 * reshuffle_every * N
    can_shuffle = reshuffle_every > 0 and nb > 1
    for k in range(tau_out.shape[0]):
        target = tau_out[k]
        capped = False
        at_output = False  # this output's pass also completes a reshuffle
        while tau < target:
            if n_acc >= max_acc:
                capped = True
                break
            s2 = ledger / (scale * scale)  # stored units
            vT = math.sqrt(2.0 * s2 / (3.0 * N))
            gmax = gfac * vT
            # per candidate (acceptance |v12|/g_max, twice Eq. (35)'s mean |e . v12|/g_max)
            dt = 2.0 / (N * n_sigma2 * math.pi * gmax * scale)
            # candidates for the collisions left before the next reshuffle (acceptance
            # estimated from the run so far), at least N/4, at most up to the output
            p_acc = n_acc / n_cand if n_acc > 0 else math.sqrt(8.0 / math.pi) / gfac
            left = acc_per_shuffle - since if can_shuffle else 0.5 * N
            K = max(int(left / p_acc) + 1, N // 4 + 1)
            need = (target - tau) / dt
            # the step is sized to end at the reshuffle, which its blocks begin (shuffled
            # in place while in cache) ...
            shuffle = can_shuffle
            if need < K:
                # ... unless the output comes first: the output pass then completes the
                # reshuffle if at least half the interval will have passed (else later)
                K = int(need) + 1
                shuffle = can_shuffle and since + K * p_acc >= 0.5 * acc_per_shuffle
                at_output = shuffle
            blk = new_bounds if pending else bounds  # this step's blocks
            for b in range(nb):  # ceil(K B_b / N) candidates in block b
                ncand[b] = (K * (blk[b + 1] - blk[b]) + N - 1) // N
            if nb == 1:
                _block_candidates(
                    v, 0, N, ncand[0], rs[0], gmax, vT, scale, kind, eps_c, beta, codes,
                    params, res, 0, False,
                )  # fmt: skip
            elif pending:  # the transpose, each new block gathered just before its step
                _gather_blocks_par(
                    v, buf, bounds, new_bounds, rot, rs, ncand, gmax, vT, scale, kind, eps_c,
                    beta, codes, params, res, shuffle,
                )  # fmt: skip
                v, buf = buf, v
                bounds, new_bounds = new_bounds, bounds
                swapped += 1
                pending = False
            else:
                _blocks_par(
                    v, bounds, rs, ncand, gmax, vT, scale, kind, eps_c, beta, codes, params,
                    res, shuffle,
                )  # fmt: skip
            done = ncand.sum()
            acc = 0
            dsum = 0.0
            for b in range(nb):  # block order: identical for any thread count
                acc += np.int64(res[b, 0])
                n_viol += np.int64(res[b, 1])
                dsum += res[b, 3]
                if res[b, 2] > 0.0:
                    maxratio = max(maxratio, res[b, 2])
                    gfac = max(gfac, 1.1 * res[b, 2])
            n_acc += acc
            n_cand += done
            tau += done * dt
            ledger += scale * scale * dsum
            since += acc
            if shuffle and not at_output:  # the chunks to their new blocks: at the next step
                rot = np.int64(next_u64(rs_g) % np.uint64(nb))
                _new_bounds(bounds, new_bounds, rot)
                pending = True
                since = 0.0
        if pending:  # no step followed in this interval: the transpose alone
            _transpose_par(v, buf, bounds, new_bounds, rot)
            v, buf = buf, v
            bounds, new_bounds = new_bounds, bounds
            swapped += 1
            pending = False
        if capped:
            fstate[F_CAPPED] = 1.0
            break
        # output: one pass over the gas (blocks in parallel, sums in block order) that
        # removes the mean velocity m left by the previous output and rescales to T ~ 1
        # (factor 1/f from the ledger), and sums v and |v|^2 before and after
        f = math.sqrt(ledger / (scale * scale * 3.0 * N)) if ledger > 0.0 else 1.0
        if not rescale or abs(f - 1.0) <= 1e-4:  # else float32 would round the factor away
            f = 1.0
        if nb == 1:
            mom[0, :] = 0.0
            _output_rows(v, v, 0, 0, N, mx, my, mz, 1.0 / f, mom, 0)
        elif at_output:  # fused with the reshuffle's transpose: one pass instead of two
            rot = np.int64(next_u64(rs_g) % np.uint64(nb))
            _output_transpose_par(v, buf, bounds, new_bounds, rot, mx, my, mz, 1.0 / f, mom)
            v, buf = buf, v
            bounds, new_bounds = new_bounds, bounds
            swapped += 1
            since = 0.0
        else:
            _output_par(v, bounds, mx, my, mz, 1.0 / f, mom)
        tot = np.zeros(9)
        for b in range(nb):
            tot += mom[b]
        # before: the mean drifts by float32 rounding (kernel.remove_mean); its energy
        # leaves the ledger, exactly; T is that of the peculiar velocities
        e_cm = (tot[0] ** 2 + tot[1] ** 2 + tot[2] ** 2) / N
        ledger -= scale * scale * e_cm
        s2 = tot[3] - e_cm  # sum |v - <v>|^2 of the stored gas
        if ledger > 0.0:
            drift = max(drift, abs(scale * scale * s2 / ledger - 1.0))
        out_v2[k] = scale * scale * s2 / (3.0 * N)
        out_acc[k] = n_acc
        filled = k + 1
        # after: the mean left by this pass's rounding (and by its stale m) is removed by
        # the next output; the true peculiar energy is kept exactly by the factor applied
        mx = tot[4] / N
        my = tot[5] / N
        mz = tot[6] / N
        s2_new = tot[7] - N * (mx * mx + my * my + mz * mz)
        out_a2[k] = 0.6 * N * tot[8] / (tot[7] * tot[7]) - 1.0 if tot[7] > 0.0 else math.nan
        if s2_new > 0.0:
            scale *= math.sqrt(s2 / s2_new)  # the factor actually applied, rounding included
        ledger = scale * scale * tot[7]  # resynchronise: the stored gas is the state
        if out_v2[k] <= stop_v2:
            break
    fstate[F_TAU] = tau
    fstate[F_SCALE] = scale
    fstate[F_GFAC] = gfac
    fstate[F_MAXRATIO] = maxratio
    fstate[F_LEDGER] = ledger
    fstate[F_DRIFT] = drift
    fstate[F_SINCE] = since
    fstate[F_MX] = mx
    fstate[F_MY] = my
    fstate[F_MZ] = mz
    icount[I_CAND] = n_cand
    icount[I_ACC] = n_acc
    icount[I_VIOL] = n_viol
    return filled, swapped


@njit(cache=True, parallel=True)
def touch_only(v, bounds, rs, n_cand):
    """Machine limit: the candidates' random numbers and memory traffic, no physics.

    Per candidate, as :func:`_block_candidates`: two 64-bit draws (pair; the acceptance
    number and ``z``), loads of both particles; for 22.8 % (the acceptance at 7 ``v_T``)
    one more draw and a store of both particles. Returns a checksum (keeps the work alive).
    """
    nb = bounds.shape[0] - 1
    chk = np.zeros(nb)
    for b in prange(nb):
        lo = bounds[b]
        n = bounds[b + 1] - lo
        st = rs[b]
        s0, s1, s2, s3 = st[0], st[1], st[2], st[3]
        m = (n_cand * n + v.shape[0] - 1) // v.shape[0]
        acc = 0.0
        for _ in range(m):
            r64, s0, s1, s2, s3 = _xo(s0, s1, s2, s3)
            i = lo + _index(r64 >> np.uint64(32), n)
            j = lo + _index(r64 & _M32, n - 1)
            x = (
                np.float64(v[i, 0])
                + np.float64(v[j, 1])
                + np.float64(v[i, 2])
                - np.float64(v[j, 0])
            )
            r64, s0, s1, s2, s3 = _xo(s0, s1, s2, s3)
            z = _hi(r64)
            acc += x * z
            if _lo(r64) < 0.228:
                r64, s0, s1, s2, s3 = _xo(s0, s1, s2, s3)
                w = _hi(r64) * 0.0
                v[i, 0] = v[i, 0] + w
                v[j, 2] = v[j, 2] + w
        st[0], st[1], st[2], st[3] = s0, s1, s2, s3
        chk[b] = acc
    return chk.sum()


class BlockedGas:
    """State of a blocked run: float32 velocities, block bounds, streams and counters.

    Parameters
    ----------
    v : ndarray, shape (N, 3)
        Initial velocities (float64; stored as float32, the ledger starts from their exact
        float64 energy).
    seed : int
        64-bit seed of the SplitMix64 seeding of the per-block streams.
    gmax_factor : float
        ``g_max = gmax_factor v_T``.
    block_size : int
        Target particles per block (:func:`n_blocks`).
    reshuffle_every : float
        Collisions per particle between reshuffles; ``0``: never (for tests only).
    """

    def __init__(
        self,
        v,
        *,
        seed,
        gmax_factor,
        T0_ledger=None,
        threads=None,
        block_size=BLOCK_SIZE,
        reshuffle_every=RESHUFFLE_EVERY,
    ):
        N = v.shape[0]
        self.v = np.ascontiguousarray(v, dtype=np.float32)
        self.threads = numba.config.NUMBA_NUM_THREADS if threads is None else int(threads)
        self.buf = np.empty_like(self.v)
        nb = n_blocks(N, block_size)
        self.bounds = (np.arange(nb + 1, dtype=np.int64) * N) // nb
        self.new_bounds = np.empty_like(self.bounds)
        self.rs = splitmix64_states(seed, nb + 1)
        self.fstate = np.zeros(N_FSTATE)
        self.fstate[F_SCALE] = 1.0
        self.fstate[F_GFAC] = gmax_factor
        # the ledger starts from the exact energy: given (m <v^2>/3 = T0) or of the float64 input
        if T0_ledger is None:
            self.fstate[F_LEDGER] = float(np.sum(np.asarray(v, dtype=np.float64) ** 2))
        else:
            self.fstate[F_LEDGER] = 3.0 * N * T0_ledger
        # the mean the first output removes (later outputs: the one the previous left)
        self.fstate[F_MX : F_MZ + 1] = self.v.mean(axis=0, dtype=np.float64)
        self.icount = np.zeros(3, dtype=np.int64)
        self.reshuffle_every = float(reshuffle_every)
        self.reshuffles = 0
        self.a2 = []

    @property
    def n_blocks(self):
        return self.bounds.shape[0] - 1

    @property
    def nbytes(self):
        """Bytes of the velocity arrays (state and reshuffle buffer)."""
        return self.v.nbytes + self.buf.nbytes

    def advance(self, tau_out, *, stop_v2, kernel_args, n_sigma2, rescale, max_acc):
        """Run through ``tau_out``; returns ``(filled, out_v2, out_acc)`` (see ``_run``)."""
        kind, eps_c, beta, codes, params = kernel_args
        out_v2 = np.zeros(len(tau_out))
        out_acc = np.zeros(len(tau_out), dtype=np.int64)
        out_a2 = np.zeros(len(tau_out))
        before = numba.get_num_threads()
        numba.set_num_threads(self.threads)
        try:
            filled, swapped = _run_blocked(
                self.v,
                self.buf,
                self.bounds,
                self.new_bounds,
                self.rs,
                self.fstate,
                self.icount,
                np.asarray(tau_out, dtype=np.float64),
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
                out_a2,
                max_acc,
                self.reshuffle_every,
            )
        finally:
            numba.set_num_threads(before)
        if swapped % 2:
            self.v, self.buf = self.buf, self.v
            self.bounds, self.new_bounds = self.new_bounds, self.bounds
        self.reshuffles += swapped
        self.a2.extend(out_a2[:filled])
        return filled, out_v2, out_acc

    def velocities(self):
        """True velocities (float64 copy, ``scale`` applied), shape (N, 3)."""
        return self.v.astype(np.float64) * self.fstate[F_SCALE]


def max_threads():
    """Threads available to the blocked kernel (numba's, by default all cores)."""
    return numba.config.NUMBA_NUM_THREADS


def make_stepper(threads=None, block_size=None, reshuffle_every=None):
    """Validate the blocked kernel's options; returns ``f(v, *, seed, gmax_factor, T0_ledger)``.

    Raises
    ------
    ParameterError
        ``threads`` not in ``1 .. numba.config.NUMBA_NUM_THREADS``, ``block_size < 16`` or
        ``reshuffle_every < 0``.
    """
    n_max = numba.config.NUMBA_NUM_THREADS
    if threads is not None:
        if not isinstance(threads, (int, np.integer)) or not (1 <= threads <= n_max):
            raise ParameterError(f"threads: must be an integer in 1..{n_max}, got {threads!r}")
    bs = BLOCK_SIZE if block_size is None else block_size
    if not isinstance(bs, (int, np.integer)) or bs < 16:
        raise ParameterError(f"block_size: must be an integer >= 16, got {block_size!r}")
    re_ = RESHUFFLE_EVERY if reshuffle_every is None else reshuffle_every
    try:
        re_ = float(re_)
    except (TypeError, ValueError):
        msg = f"reshuffle_every: must be a number, got {reshuffle_every!r}"
        raise ParameterError(msg) from None
    if not (math.isfinite(re_) and re_ >= 0):
        raise ParameterError(f"reshuffle_every: must be finite and >= 0, got {re_!r}")

    def stepper(v, *, seed, gmax_factor, T0_ledger=None):
        return BlockedGas(
            v,
            seed=seed,
            gmax_factor=gmax_factor,
            T0_ledger=T0_ledger,
            threads=threads,
            block_size=int(bs),
            reshuffle_every=re_,
        )

    return stepper


@njit(cache=True)
def _center32(v, mx, my, mz):
    """``v - m`` in place (float64, rounded once); returns ``sum |v - m|^2`` of the float64
    differences (before the rounding)."""
    s2 = 0.0
    for p in range(v.shape[0]):
        x = np.float64(v[p, 0]) - mx
        y = np.float64(v[p, 1]) - my
        z = np.float64(v[p, 2]) - mz
        s2 += x * x + y * y + z * z
        v[p, 0] = x
        v[p, 1] = y
        v[p, 2] = z
    return s2


@njit(cache=True)
def _scale32(v, f):
    """``v f`` in place (float64, rounded once)."""
    for p in range(v.shape[0]):
        for c in range(3):
            v[p, c] = np.float64(v[p, c]) * f


def maxwellian32(n_particles, *, T0=1.0, m=1.0, rng, chunk=1 << 20):
    """float32 velocities (N, 3) of a Maxwellian, zero mean, ``m <v^2>/3 = T0`` to float32.

    As :func:`dsmc.cooling.maxwellian`, built in chunks of ``chunk`` particles so that
    N = 1e8 needs no float64 copy (1.2 GB instead of 2.4 GB plus temporaries); the mean
    removal and the scaling are one numba pass each (no temporaries).
    """
    N = int(n_particles)
    v = np.empty((N, 3), dtype=np.float32)
    mean = np.zeros(3)
    for a in range(0, N, chunk):
        x = rng.standard_normal((min(chunk, N - a), 3))
        mean += x.sum(axis=0)
        v[a : a + len(x)] = x
    mean /= N
    s2 = _center32(v, mean[0], mean[1], mean[2])
    _scale32(v, math.sqrt(3.0 * N * T0 / m / s2))
    return v


def summary(gas):
    """The ``extra`` entries of a blocked :class:`dsmc.cooling.CoolingRun`."""
    return {
        "a2": np.asarray(gas.a2),
        "energy_drift_max": float(gas.fstate[F_DRIFT]),
        "n_blocks": gas.n_blocks,
        "threads": gas.threads,
        "reshuffles": gas.reshuffles,
        "reshuffle_every": gas.reshuffle_every,
        "state_bytes": gas.nbytes,
    }
