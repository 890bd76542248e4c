"""numpy's seeded random streams, drawn inside numba kernels (the same numbers).

The error stage (:mod:`acoustics.uncertainty`) gives every pick its own random stream,
``numpy.random.default_rng((seed, sample index, ...))``, so that no result depends on how
a recording is cut into blocks. Making one ``Generator`` per pick costs ~30 us in
Python, more than the pick's re-fits; this module reproduces, bit for bit, what
``default_rng(key).random(n)`` returns (numpy's ``SeedSequence`` hashing of the key into
the ``PCG64`` state, then ``PCG64``'s XSL-RR output and ``random``'s 53-bit doubles) in
numba, and draws a stream from any position (the LCG's jump-ahead), so a kernel draws
only the uniforms it uses. ``tests/test_streams.py`` compares them with numpy on
thousands of keys.

References
----------
M. E. O'Neill, "PCG: A family of simple fast space-efficient statistically good
algorithms for random number generation", HMC-CS-2014-0905 (2014).
F. B. Brown, "Random number generation with arbitrary strides", Trans. Am. Nucl. Soc. 71
(1994) 202 (the jump-ahead).
numpy's ``numpy/random/bit_generator.pyx`` (``SeedSequence``) and
``numpy/random/src/pcg64/pcg64.h``.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["stream_states", "uniforms"]

_M32 = np.uint64(0xFFFFFFFF)
_S16 = np.uint64(16)
_S32 = np.uint64(32)
# SeedSequence's hash constants (numpy/random/bit_generator.pyx)
_INIT_A = np.uint64(0x43B0D7E5)
_MULT_A = np.uint64(0x931E8875)
_INIT_B = np.uint64(0x8B51F9DD)
_MULT_B = np.uint64(0x58F38DED)
_MIX_MULT_L = np.uint64(0xCA01F9DD)
_MIX_MULT_R = np.uint64(0x4973F715)
_POOL = 4  # SeedSequence's default pool size (uint32 words)
# PCG64's 128-bit LCG multiplier, high and low halves
_MUL_H = np.uint64(2549297995355413924)
_MUL_L = np.uint64(4865540595714422341)


def _int_words(v: int) -> list:
    """The uint32 words SeedSequence makes of a non-negative int (0 -> one word)."""
    v = int(v)
    if v < 0:
        raise ValueError("expected non-negative integer")
    out = [v & 0xFFFFFFFF]
    v >>= 32
    while v > 0:
        out.append(v & 0xFFFFFFFF)
        v >>= 32
    return out


def stream_states(prefix: tuple, keys: np.ndarray, suffix: tuple = ()) -> np.ndarray | None:
    """The PCG64 states of ``default_rng((*prefix, key, *suffix))`` for every ``key``.

    Parameters
    ----------
    prefix, suffix : tuple of int
        Non-negative ints before and after the key in the seed tuple.
    keys : ndarray of int, shape (m,)
        One key per stream.

    Returns
    -------
    ndarray of uint64, shape (m, 4), or None
        ``(state_hi, state_lo, inc_hi, inc_lo)`` per stream; None if a key is negative
        (numpy refuses those: the caller uses numpy and gets its error).

    Examples
    --------
    >>> import numpy as np
    >>> st = stream_states((0,), np.array([7, 2**40]), (1,))
    >>> u = np.empty(3)
    >>> _ = uniforms(st[1], 0, u)
    >>> bool(np.array_equal(u, np.random.default_rng((0, 2**40, 1)).random(3)))
    True
    """
    keys = np.asarray(keys, dtype=np.int64).ravel()
    if keys.size and keys.min() < 0:
        return None
    pre = np.array([w for v in prefix for w in _int_words(v)], dtype=np.uint64)
    post = np.array([w for v in suffix for w in _int_words(v)], dtype=np.uint64)
    out = np.empty((keys.size, 4), dtype=np.uint64)
    _states_kernel(pre, keys, post, out)
    return out


def uniforms(state: np.ndarray, position: int, out: np.ndarray) -> np.ndarray:
    """``default_rng(key).random(position + out.size)[position:]`` into ``out``.

    ``state`` is one row of :func:`stream_states`; returns ``out``.
    """
    _uniforms_at(state, int(position), out, out.size)
    return out


@numba.njit(cache=True)
def _hashmix(value, hc):
    """SeedSequence's ``hashmix`` on uint32 values carried in uint64: (value, hash)."""
    value = (value ^ hc) & _M32
    hc = (hc * _MULT_A) & _M32
    value = (value * hc) & _M32
    value ^= value >> _S16
    return value, hc


@numba.njit(cache=True)
def _mix(x, y):
    r = (_MIX_MULT_L * x - _MIX_MULT_R * y) & _M32
    r ^= r >> _S16
    return r


@numba.njit(cache=True)
def _mul128(ah, al, bh, bl):
    """``(ah:al) * (bh:bl)`` modulo 2**128, as (high, low) uint64 halves."""
    a0 = al & _M32
    a1 = al >> _S32
    b0 = bl & _M32
    b1 = bl >> _S32
    p00 = a0 * b0
    p01 = a0 * b1
    p10 = a1 * b0
    p11 = a1 * b1
    mid = (p00 >> _S32) + (p01 & _M32) + (p10 & _M32)
    lo = (p00 & _M32) | (mid << _S32)
    hi = p11 + (p01 >> _S32) + (p10 >> _S32) + (mid >> _S32)
    return hi + ah * bl + al * bh, lo


@numba.njit(cache=True)
def _add128(ah, al, bh, bl):
    lo = al + bl
    return ah + bh + (np.uint64(1) if lo < al else np.uint64(0)), lo


@numba.njit(cache=True)
def _seed_state(words, n):
    """SeedSequence(``words[:n]``) -> the PCG64 state (state_hi, state_lo, inc_hi, inc_lo)."""
    pool = np.zeros(_POOL, dtype=np.uint64)
    hc = _INIT_A
    for i in range(_POOL):  # the entropy, the hash run on past its end
        pool[i], hc = _hashmix(words[i] if i < n else np.uint64(0), hc)
    for i_src in range(_POOL):  # every word mixed into every other
        for i_dst in range(_POOL):
            if i_src != i_dst:
                h, hc = _hashmix(pool[i_src], hc)
                pool[i_dst] = _mix(pool[i_dst], h)
    for i_src in range(_POOL, n):  # entropy beyond the pool
        for i_dst in range(_POOL):
            h, hc = _hashmix(words[i_src], hc)
            pool[i_dst] = _mix(pool[i_dst], h)
    # generate_state(4, uint64): eight uint32 words, little-endian pairs
    hb = _INIT_B
    w = np.empty(8, dtype=np.uint64)
    for i in range(8):
        d = (pool[i % _POOL] ^ hb) & _M32
        hb = (hb * _MULT_B) & _M32
        d = (d * hb) & _M32
        d ^= d >> _S16
        w[i] = d
    s_h = w[0] | (w[1] << _S32)
    s_l = w[2] | (w[3] << _S32)
    i_h = w[4] | (w[5] << _S32)
    i_l = w[6] | (w[7] << _S32)
    # pcg64_set_seed -> pcg_setseq_128_srandom_r: inc = 2 seq + 1, two LCG steps
    one = np.uint64(1)
    inc_h = (i_h << one) | (i_l >> np.uint64(63))
    inc_l = (i_l << one) | one
    sh, sl = _add128(np.uint64(0), np.uint64(0), inc_h, inc_l)  # 0 * mult + inc
    sh, sl = _add128(sh, sl, s_h, s_l)
    sh, sl = _mul128(sh, sl, _MUL_H, _MUL_L)
    sh, sl = _add128(sh, sl, inc_h, inc_l)
    return sh, sl, inc_h, inc_l


@numba.njit(cache=True)
def _states_kernel(pre, keys, post, out):
    words = np.empty(pre.shape[0] + 2 + post.shape[0], dtype=np.uint64)
    for i in range(pre.shape[0]):
        words[i] = pre[i]
    for j in range(keys.shape[0]):
        n = pre.shape[0]
        v = np.uint64(keys[j])
        words[n] = v & _M32
        n += 1
        v >>= _S32
        while v > np.uint64(0):
            words[n] = v & _M32
            n += 1
            v >>= _S32
        for i in range(post.shape[0]):
            words[n] = post[i]
            n += 1
        sh, sl, ih, il = _seed_state(words, n)
        out[j, 0] = sh
        out[j, 1] = sl
        out[j, 2] = ih
        out[j, 3] = il


@numba.njit(cache=True)
def _advance(sh, sl, ih, il, delta):
    """The LCG state ``delta`` steps on (Brown's jump-ahead, O(log delta))."""
    am_h, am_l = np.uint64(0), np.uint64(1)
    ap_h, ap_l = np.uint64(0), np.uint64(0)
    cm_h, cm_l = _MUL_H, _MUL_L
    cp_h, cp_l = ih, il
    d = np.uint64(delta)
    one = np.uint64(1)
    while d > np.uint64(0):
        if d & one:
            am_h, am_l = _mul128(am_h, am_l, cm_h, cm_l)
            ap_h, ap_l = _mul128(ap_h, ap_l, cm_h, cm_l)
            ap_h, ap_l = _add128(ap_h, ap_l, cp_h, cp_l)
        t_h, t_l = _add128(cm_h, cm_l, np.uint64(0), one)
        cp_h, cp_l = _mul128(t_h, t_l, cp_h, cp_l)
        cm_h, cm_l = _mul128(cm_h, cm_l, cm_h, cm_l)
        d >>= one
    sh, sl = _mul128(am_h, am_l, sh, sl)
    return _add128(sh, sl, ap_h, ap_l)


@numba.njit(cache=True)
def _uniforms_at(state, position, out, n):
    """``out[:n]`` = the stream's doubles ``position .. position + n - 1`` (PCG64 steps,
    XSL-RR output, the top 53 bits over 2**53, as ``Generator.random``)."""
    sh, sl, ih, il = state[0], state[1], state[2], state[3]
    if position > 0:
        sh, sl = _advance(sh, sl, ih, il, position)
    s58 = np.uint64(58)
    s11 = np.uint64(11)
    m63 = np.uint64(63)
    for k in range(n):
        sh, sl = _mul128(sh, sl, _MUL_H, _MUL_L)
        sh, sl = _add128(sh, sl, ih, il)
        x = sh ^ sl
        rot = sh >> s58
        r = (x >> rot) | (x << ((np.uint64(64) - rot) & m63))
        out[k] = np.float64(r >> s11) * (1.0 / 9007199254740992.0)
