"""Timing uncertainty of every onset pick, measured on the recording around it.

What is estimated. ``tau_err_s`` is the 1-sigma error of one pick ``tau_s`` about the
picker's *mean* reference point for an onset of that shape: the scatter of the picks one
would get for the same impact arriving at a different sub-sample instant, under another
realisation of the background around it. A constant offset between the picker's onset
definition and the true arrival (the same for every impact of one waveform) is a bias,
not part of this error: it cancels in the flight times and in Eq. (2) (``eps``, ``V``),
which is what the errors are for, and the calibration (``benchmarks/bench_calibration.py``)
is measured on ``eps``, on flight times and on ``tau`` after removing each recording's
median offset.

How (one stage after detection, applied to any pick, purely local):

1. A window of the signal around the pick (the picker's 3 ms predictor window before it,
   its 0.5 ms fit window after) is high-passed as the detector does.
2. **Onset shape (model) error**, noise free: the window is delayed by ``n_shift``
   fractional delays ``delta`` evenly spread over one sample and re-picked by the *same*
   sub-sample picker (``acoustics.onset._refine_kernel``); the standard deviation of
   ``pick(delta) - delta`` over the shifts is how much the pick depends on where the
   onset falls between two samples: for an onset that rises within ~1 sample this
   dominates (µs at 48 kHz), and it is invisible in the least-squares error of one fit.
   How the window is delayed is a model of the analogue onset (``interp``):
   ``"sinc"`` (33-tap Blackman-windowed sinc) is exact for a band-limited recording,
   i.e. anything recorded through an ADC's anti-alias filter; ``"causal"`` delays only
   the part after the pick (cubic Lagrange on those samples, never across the onset; a
   kink or a jump as the samples say), the model of an onset rendered without a band
   limit (the synthetic generators); ``"both"`` pools the two with equal weight;
   ``"auto"`` (default) pools them with weights measured on each onset: how far two
   half-sample delays by each model land from the exact one-sample shift of the
   recorded samples (each model weighted by the other's share of that misfit), so the
   model the onset itself follows dominates. Measured (tests/test_uncertainty.py,
   benchmarks/REPORT.md): on unfiltered jumps "sinc" under-states the error 2.6-2.9x,
   "causal" and "auto" are calibrated; on band-limited onsets "auto" follows "sinc".
3. **Noise error**, either the least-squares standard error of the onset fit (the
   Jacobian of the onset model with the locally measured noise level: the prediction
   error where a ring-down was removed, else the power of the 3 ms before the onset, or
   the fit's residual variance if larger; bounded by the error of a one-sample crossing
   of the steepest rise, ``sigma / slope``, where the fit has fewer samples on the rise
   than parameters), averaged over the shifts (``error_method="shift"``, default), or a
   parametric bootstrap (``"bootstrap"``): each of ``n_boot`` replicates is the window at
   a random sub-sample delay plus a block-bootstrap resample (0.25 ms blocks) of the
   local background (the 3 ms before the onset, after removing the previous ring-down
   with the picker's own linear predictor, so its spectrum and level are those around
   this pick), re-picked by the same picker; the spread of ``pick - delta`` is then the
   total error (noise and shape in one). The bootstrap also sees non-linear failures
   (cycle slips at low SNR) that the least-squares error misses.

4. **Noise-induced bias** (SIMEX-like): each shifted window is re-picked once more with
   a resample of the local background added (twice the noise power); the mean move of
   the pick, less its own standard error, is the bias of this pick at the recorded
   noise level (SIMEX with its linear extrapolant: a bias linear in the noise power,
   extrapolated from 1x and 2x the power to none), added in quadrature: a slow onset
   emerging late from the noise, a cycle slip. (A bias linear in the noise amplitude,
   i.e. the move / (sqrt 2 - 1), was measured too: it over-states real recordings, the
   propagated error exceeding the whole scatter of eps on the trampoline recording.)
5. **Per-impact shape bias** (:func:`with_shape_bias`, on the whole recording's
   table): an independent onset definition, the half-height crossing of the first
   extremum, minus the pick, about its recording median; where that disagreement
   exceeds what ``tau_err_s`` already explains, the excess is added. A fit window of
   0.25 or 1 ms instead of 0.5 ms was tried as another definition: the pick does not
   move (the fit ends one sample past the first extremum).
   *Precursor* (``precursor_error=True``, off by default): where the signal in the 1 ms
   before the fitted onset is significantly above the 3 ms before it (power ratio beyond
   the chi-square quantile at ``PRECURSOR_PFA``, white background), something arrives
   before the onset the fit took: a weak first arrival ahead of the main lobe, as in the
   ``modal`` wave field of ``acoustics.synth``, where that lag moves with the impact
   position. There the sample-level AIC change point (Maeda) of the window, 1 ms before
   the pick to the fit window's end, sits at the first arrival, so its disagreement with
   the pick about the recording median, less its one-sample resolution (1/12 sample^2),
   estimates the pick's own per-impact error in full (not halved: the AIC's own scatter
   is small beside the lag). Why it should be calibrated: the disagreement *is* the
   moving lag, measured on each impact (rough_steel and robot_multidrop modal scenes at
   35-50 dB: correlation -0.66 to -0.99 with the true pick error, RMS 0.8-1.9 times
   it). Where it is not: on eccentric_glass's modal scenes the AIC disagreement (36-80
   µs RMS) is not the pick's error (17-31 µs, correlation > -0.2); a
   precursor that the AIC catches on some impacts and not on others (the real trampoline
   recording: AIC either within 10 µs of the pick or 30-100 µs before it, while the
   flight times say the picks are consistent), so it is opt-in; and the lag is a slow
   drift along a drop (correlated from one impact to the next), which cancels in ε, so
   ε's error, propagated as independent, is then over-stated (benchmarks/REPORT.md,
   "Issue 10, round 2").

6. **Lobe choice** (``lobe_error=True``, off by default; enters through :func:`with_shape_bias`):
   which lobe of the onset the sub-sample picker takes as the first is decided by its
   first-lobe rule inside a fit window that starts at the sample-level pick (the first
   sample above ``refine.PRE_RING`` of the window's peak). A soft onset whose first lobe
   sits near that share is taken on some impacts and skipped on others: the pick is then
   a whole lobe (100-300 µs) late, and the terms above, which re-pick from the refined
   pick's own sample, cannot see it (the earlier lobe is outside their search). Measured
   here: the pick re-made by the same picker with its window moved ``LOBE_BACK`` = half a
   fit window earlier (its length kept), minus the pick re-made at its own sample (both on
   the window as recorded). That disagreement is a constant for a recording whose impacts
   all take the same lobe (a shifted window sees the same lobes), so its recording median
   is removed as for the half-height crossing; what is left, ``r_lobe``, is this impact's
   lobe choice departing from the recording's usual one, and its square counts in full
   as the pick's variance (the two definitions are the same rule on the same samples, so
   the disagreement is not split between two independent errors: where the pick is a
   lobe late against the recording's usual lobe, ``r_lobe`` is that lobe). Distribution
   assumed: the true reference point is the recording's usual lobe and this pick's
   departure from it is at most the measured one, so ``|r_lobe|`` is taken as one
   standard uncertainty (a two-point ambiguity counted at its full spacing). Why it should
   be calibrated: the slips the calibration shows (benchmarks/REPORT.md, "Issues 9/10:
   timing on the stress set") are picks whose first lobe the window's start decides, the
   moved window is the same decision made from an earlier start, and nothing in the term
   is fitted to a scene (the window and the rule are the picker's own; one shift of half
   its window). Off by default: measured on the stress set's first pass, τ RMS z 4.64 ->
   3.37, while the sample scenes' counts in target do not change (benchmarks/REPORT.md,
   "Issue 10: the lobe-choice term"). What it does not see: a recording whose
   impacts are split between lobes evenly and whose moved window changes none of them
   (each pick's first lobe stays above the share in its own window), and slips that the
   window's start does not cause (the noise; the guided search's sample-level stage:
   :mod:`acoustics.pipeline` measures the term on the first pass's picks only, the
   guided picks' lobe being their search's choice, re-made by ``faint_repick_error``).
   Whether it is calibrated is measured (``benchmarks/bench_calibration.py
   --lobe-error``, ``tests/test_uncertainty.py``).

All parts use only the samples within a few ms of the pick (and, for 5 and 6, the median
of the recording): a faint impact (low local SNR, in a loud ring-down) gets a larger error
without anything being tuned for it.

Why it should be calibrated: the parts are the ways the pick of a given onset
can differ from the picker's mean reference point, measured with the picker itself on
the waveform itself; no constant is fitted to any recording. Whether it *is* calibrated
is measured, not assumed (coverage of +-1 and +-2 sigma on synthetic recordings with
known arrival times: ``benchmarks/bench_calibration.py``, ``tests/test_uncertainty.py``).
What it cannot see by default: a change of the onset waveform from one impact to the
next that moves the picker's reference point (e.g. the ``modal`` wave field of
``acoustics.synth``, whose first lobes come 150-250 µs after the arrival at a lag that
moves with the impact location); ``precursor_error`` measures it where the first arrival
stands out of the noise (not below ~35 dB SNR on those scenes).

References
----------
Seed paper Sec. 2.1 (errors of a few µs on tau are visible on 1 - eps).
J. R. Cook and L. A. Stefanski, J. Am. Stat. Assoc. 89, 1314 (1994) (SIMEX).
N. Maeda, Zisin 38, 365 (1985) (the AIC change point of the precursor term).
B. Efron and R. J. Tibshirani, *An Introduction to the Bootstrap* (Chapman & Hall, 1993),
Ch. 6 (parametric bootstrap) and Sec. 8.6 (moving-block bootstrap).
"""

from __future__ import annotations

import functools
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np
import pandas as pd
from scipy import stats

from acoustics import onset, refine, streams
from acoustics.characteristic import _sos_kernel
from model.errors import ParameterError

__all__ = [
    "pick_uncertainty",
    "with_pick_uncertainty",
    "with_pick_uncertainty_read",
    "with_shape_bias",
    "ERROR_METHODS",
]

ERROR_METHODS = ("shift", "bootstrap")
INTERPS = ("sinc", "causal", "both", "auto")
SHIFT_HALF = 16  # fractional delay: 33-tap windowed sinc (flat to ~0.4 fs)
WARM_S = 5e-3  # high-pass warm-up before a window (1 kHz order 4: transient e^-12 after 5 ms)
# bias at the recorded noise / the pick's move when the noise power is doubled: 1 for a
# bias linear in the noise power (SIMEX's linear extrapolant, Cook & Stefanski 1994)
SIMEX_GAIN = 1.0
BLOCK_S = 2.5e-4  # bootstrap block: a quarter period of a 1 kHz component (the high-pass)
_PICKERS = {"aic": 0, "threshold": 1}
PRECURSOR_PFA = 1e-3  # false-alarm probability of the precursor test per pick
# picks per thread below which the error stage stays on one thread (~60 us per pick against
# ~0.1 ms to start a thread)
MIN_ROWS_PER_THREAD = 8
# The lobe-choice definition (step 6): the sub-sample picker's window moved this many
# fit windows earlier (its length kept, so it still ends after the pick): the pick as a
# sample-level change point half a window earlier would have made it
LOBE_BACK = 0.5
LOBE_ERROR = False  # the lobe-choice term's default (analyse option lobe_error): off, REPORT


@numba.njit(cache=True)
def _frac_delay(y, delta, half, out):
    """``out[n] = y(n - delta)`` by a Blackman-windowed sinc of ``2 half + 1`` taps."""
    _apply_taps(y, _sinc_taps(delta, half), half, out)


@numba.njit(cache=True)
def _sinc_taps(delta, half):
    """The ``2 half + 1`` taps of :func:`_frac_delay` for the delay ``delta`` (sum 1)."""
    h = np.empty(2 * half + 1)
    s = 0.0
    for k in range(-half, half + 1):
        u = k - delta
        w = 0.42 + 0.5 * np.cos(np.pi * u / (half + 1)) + 0.08 * np.cos(2 * np.pi * u / (half + 1))
        v = np.sinc(u) * w
        h[k + half] = v
        s += v
    for k in range(2 * half + 1):
        h[k] /= s
    return h


@numba.njit(cache=True)
def _apply_taps(y, h, half, out):
    """``out[i] = sum_k h[k + half] y[i - k]`` (k = -half .. half, in that order) inside,
    ``y`` copied within ``half`` of the ends. Four outputs per pass over the taps (four
    independent sums, each in the order of one sum per output: the same values)."""
    n = y.shape[0]
    for i in range(n):
        if i < half or i >= n - half:
            out[i] = y[i]
    i = half
    while i + 3 < n - half:
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        for k in range(-half, half + 1):
            hk = h[k + half]
            a0 += hk * y[i - k]
            a1 += hk * y[i + 1 - k]
            a2 += hk * y[i + 2 - k]
            a3 += hk * y[i + 3 - k]
        out[i] = a0
        out[i + 1] = a1
        out[i + 2] = a2
        out[i + 3] = a3
        i += 4
    while i < n - half:
        acc = 0.0
        for k in range(-half, half + 1):
            acc += h[k + half] * y[i - k]
        out[i] = acc
        i += 1


@numba.njit(cache=True)
def _extrapolate(y, k, u):
    """Quadratic through samples k-2, k-1, k evaluated at ``u`` (the background continued)."""
    v = u - k
    return (
        y[k] * (v + 1.0) * (v + 2.0) / 2.0
        - y[k - 1] * v * (v + 2.0)
        + y[k - 2] * v * (v + 1.0) / 2.0
    )


@numba.njit(cache=True)
def _causal_delay(y, t0, delta, out):
    """The causal onset at ``t0`` arriving ``delta`` (0 <= delta < 1) samples later.

    The picker's own onset model: nothing of the impact before ``t0``, then a smooth
    signal that starts with a kink (the fit's model) or a jump (an unfiltered onset has
    no band limit, so a sinc interpolation across it would smooth the very edge whose
    sampling phase matters). The samples before ``t0`` are kept; after it the signal is
    read ``delta`` earlier by cubic Lagrange interpolation on the samples after ``t0``
    only, never across it, plus for a kink the knot ``(t0, b(t0))``; ``b``, the
    background continued past ``t0`` (quadratic through the last three samples before
    it), fills the gap ``[t0, t0 + delta)``. Kink or jump: whether the samples after the
    onset, extrapolated back to ``t0``, land nearer ``b(t0)`` or the first sample's value.
    """
    n = y.shape[0]
    k0 = int(np.floor(t0)) + 1  # first sample after the onset
    for i in range(n):
        out[i] = y[i]
    if k0 >= n - 5 or k0 < 3:
        return
    b0 = _extrapolate(y, k0 - 1, t0)
    # a jump or a kink: the samples after the onset extrapolated back to it land nearer
    # the first sample's value (a jump) or the background's (a kink, the fit's model)
    v = _lagrange(y, k0, t0, False, 0.0, 0.0)
    kink = abs(v - b0) < 0.5 * abs(y[k0] - b0)
    for i in range(k0, n):
        u = i - delta  # where the delayed signal is read
        if u < t0:
            out[i] = _extrapolate(y, k0 - 1, float(i))
            continue
        first = int(np.floor(u)) - 1
        if first < k0 - (1 if kink else 0):
            first = k0 - (1 if kink else 0)
        if first + 3 > n - 1:
            first = n - 4
        out[i] = _lagrange(y, first, u, kink and first < k0, t0, b0)


@numba.njit(cache=True)
def _lagrange(y, first, u, knot, t0, b0):
    """Cubic Lagrange value at ``u`` on samples ``first .. first + 3``; with ``knot`` the
    sample ``first`` is replaced by the point ``(t0, b0)`` (the onset of a kink)."""
    acc = 0.0
    for a in range(first, first + 4):
        xa = t0 if (knot and a == first) else float(a)
        ya = b0 if (knot and a == first) else y[a]
        w = 1.0
        for c in range(first, first + 4):
            if c != a:
                xc = t0 if (knot and c == first) else float(c)
                w *= (u - xc) / (xa - xc)
        acc += w * ya
    return acc


@numba.njit(cache=True)
def _delay(y, t0, delta, causal, out):
    if causal:
        _causal_delay(y, t0, delta, out)
    else:
        _frac_delay(y, delta, SHIFT_HALF, out)


@numba.njit(cache=True)
def _delay_taps(y, t0, delta, causal, h, out):
    """:func:`_delay` with the sinc taps of ``delta`` given (``_sinc_taps(delta,
    SHIFT_HALF)``, computed once for a delay every pick uses; unused when causal)."""
    if causal:
        _causal_delay(y, t0, delta, out)
    else:
        _apply_taps(y, h, SHIFT_HALF, out)


@numba.njit(cache=True)
def _background(y, na, prev, floor, k_pre, p, lpc_len):
    """Local background of the pick at ``na``: the 3 ms before the onset window, with the
    previous ring-down removed by the picker's predictor when the picker would remove it."""
    g0 = na - k_pre - 2
    lo = g0 - lpc_len
    if lo < prev + 4:
        lo = prev + 4
    if lo < 0:
        lo = 0
    npre = g0 - lo
    if npre <= 0:
        return np.zeros(0)
    ss = 0.0
    for i in range(lo, g0):
        ss += y[i] * y[i]
    pre_pow = ss / npre
    if npre >= 4 * p and pre_pow > 4.0 * floor:
        ac = np.zeros(p + 1)  # the picker's autocorrelation of the same window
        for lag in range(p + 1):
            ac[lag] = np.dot(y[lo + lag : g0], y[lo : g0 - lag])
        a, _ = onset._levinson(ac, p)
        out = np.empty(npre - p)
        for i in range(lo + p, g0):
            pred = 0.0
            for q in range(1, p + 1):
                pred += a[q] * y[i - q]
            out[i - lo - p] = y[i] - pred
        return out
    m = 0.0
    for i in range(lo, g0):
        m += y[i]
    m /= npre
    out = np.empty(npre)
    for i in range(lo, g0):
        out[i - lo] = y[i] - m
    return out


@numba.njit(cache=True)
def _precursor_ratio(y, na, prev, n_pre, lpc_len):
    """Power of ``y`` in the ``n_pre`` samples before the fitted onset (the samples
    before ``na``, the last sample at or before it) over its power in the ``lpc_len``
    samples before those (after the previous pick): > 1 where something arrives before
    the fitted onset."""
    a = na - n_pre
    b = na
    lo = a - lpc_len
    if lo < prev + 4:
        lo = prev + 4
    if lo < 0:
        lo = 0
    if a - lo < 8 or b - a < 4:
        return 0.0
    pb = 0.0
    for i in range(lo, a):
        pb += y[i] * y[i]
    pp = 0.0
    for i in range(a, b):
        pp += y[i] * y[i]
    pb /= a - lo
    pp /= b - a
    return pp / pb if pb > 0.0 else 0.0


@numba.njit(cache=True)
def _add_background(yb, bg, u, block, sig):
    """Add to ``yb`` a block-bootstrap resample of the local background ``bg`` drawn
    with the uniforms ``u`` (white at RMS ``sig`` when ``bg`` is too short)."""
    nbg = bg.shape[0]
    k = 0
    for i in range(yb.shape[0]):
        if nbg >= 2 * block:
            if i % block == 0:
                k = int(u[(i // block) % u.shape[0]] * (nbg - block + 1))
                if k > nbg - block:
                    k = nbg - block
            yb[i] += bg[k + i % block]
        else:  # no background window (onsets too close): white at the floor
            # Box-Muller from two uniforms of the replicate's stream
            u1 = u[(2 * i) % u.shape[0]]
            u2 = u[(2 * i + 1) % u.shape[0]]
            yb[i] += sig * np.sqrt(-2.0 * np.log(1.0 - u1)) * np.cos(2 * np.pi * u2)


@numba.njit(cache=True, nogil=True)  # in the error stage's thread (pipeline.analyse_recording)
def _sos_rows(X, sos):
    """``scipy.signal.sosfilt(sos, X, axis=1)`` (each row from rest, the same values)."""
    Y = np.empty_like(X)
    for j in range(X.shape[0]):
        _sos_kernel(X[j], sos, Y[j])
    return Y


@numba.njit(cache=True)
def _gather_windows(x, starts, out):
    """``out[j, i] = x[starts[j] + i]`` where that is inside ``x`` (``out`` zeroed)."""
    n = x.shape[0]
    for j in range(out.shape[0]):
        for i in range(out.shape[1]):
            k = starts[j] + i
            if 0 <= k < n:
                out[j, i] = x[k]


@numba.njit(cache=True)
def _lobe_kernel(Y, X, na, prev, floor, clip, meth, w_post, k_pre, p, lpc_len, pre_ring, back, out):
    """``out[j]``: the pick of window j (onset sample ``na``) as recorded, re-made by the
    sub-sample picker with its window moved ``back`` samples earlier, minus the pick
    re-made at ``na``; NaN where either found no rise."""
    ons = np.array([na, na - back], dtype=np.int64)  # the pick's own window, moved
    pv = np.empty(2, dtype=np.int64)
    fl = np.empty(2)
    t, e, amp = np.empty(2), np.empty(2), np.empty(2)
    f = np.empty(2, dtype=np.int64)
    for j in range(Y.shape[0]):
        pv[:] = prev[j]
        fl[:] = floor[j]
        onset._refine_kernel(
            Y[j], X[j], ons, pv, fl, clip[j], meth, w_post, k_pre, p, lpc_len, t, e, amp, f,
            pre_ring,
        )  # fmt: skip
        out[j] = t[1] - t[0]
        for k in range(2):
            if (f[k] & 4) != 0 and t[k] == ons[k] and e[k] == k_pre:
                out[j] = np.nan  # no rise found (the picker's start, its error k_pre)


def _lobe_disagreement(Y, Xr, lead, geo) -> np.ndarray:
    """The lobe-choice definition minus the pick, per window (samples): the pick re-made
    with the picker's window :data:`LOBE_BACK` fit windows earlier, less the re-pick at
    the pick's own sample (module docstring, step 6)."""
    out = np.empty(Y.shape[0])
    _lobe_kernel(Y, Xr, lead, *geo, int(round(LOBE_BACK * geo[4])), out)
    return out


@numba.njit(cache=True, nogil=True)  # nogil: row ranges run in threads (_over_rows)
def _uncertainty_kernel(
    Y,
    X,
    na,
    t0w,
    causal,
    prev,
    floor,
    clip,
    meth,
    w_post,
    k_pre,
    p,
    lpc_len,
    pre_ring,
    shifts,
    boot_delta,
    boot_u,
    block,
    out_shape,
    out_stat,
    out_boot,
    out_mean,
    out_bmean,
    out_alt,
    out_dd,
    shift_st,
    n_noisy,
    nu,
    bg_sig2,
    reuse_sig2,
    out_nb,
):
    """Per window j (onset at ``na``): shape spread, mean LS error, bootstrap spread,
    and the half-height crossing of the unshifted window minus its own pick
    (``out_alt``, samples); ``out_dd``: how far two half-sample delays by the onset
    model land from the exact one-sample shift of the recorded onset (sum of squares).
    The first ``n_noisy`` shifts are re-picked with the local background added, drawn
    from pick j's stream ``shift_st[j]`` (:mod:`acoustics.streams`), ``nu`` uniforms per
    shift (of which only those :func:`_add_background` reads are drawn). ``bg_sig2[j]``:
    the local background's power of pick j, written here, or with ``reuse_sig2`` (no
    re-pick adds the background: ``n_noisy`` and ``boot_delta`` empty) read from a
    previous call on the same windows instead of measuring the background again."""
    m, L = Y.shape
    ub = np.zeros(nu)
    ons = np.empty(1, dtype=np.int64)
    pv = np.empty(1, dtype=np.int64)
    fl = np.empty(1)
    t = np.empty(1)
    e = np.empty(1)
    a = np.empty(1)
    f = np.empty(1, dtype=np.int64)
    yb = np.empty(L)
    xb = np.empty(L)
    yc = np.empty(L)
    ns = shifts.shape[0]
    nb = boot_delta.shape[1]
    ons[0] = na
    # the sinc taps of the delays every pick uses (half a sample, the shifts), once
    h_half = _sinc_taps(0.5, SHIFT_HALF)
    h_shift = np.empty((ns, 2 * SHIFT_HALF + 1))
    for s in range(ns):
        h_shift[s] = _sinc_taps(shifts[s], SHIFT_HALF)
    for j in range(m):
        pv[0] = prev[j]
        fl[0] = floor[j]
        y = Y[j]
        x = X[j]
        if reuse_sig2:
            bg = np.zeros(0)
            nbg = 0
            sig2 = bg_sig2[j]
        else:
            bg = _background(y, na, prev[j], floor[j], k_pre, p, lpc_len)
            nbg = bg.shape[0]
            sig2 = floor[j]
            if nbg >= 8:
                acc = 0.0
                for i in range(nbg):
                    acc += bg[i] * bg[i]
                if acc / nbg > sig2:
                    sig2 = acc / nbg
            bg_sig2[j] = sig2
        if out_alt.shape[1] > 2:
            # Maeda's AIC change point of the window as recorded, 1 ms before the pick to
            # the fit window's end: a sample-level picker that sees a weak arrival the
            # onset fit passes over (the change between samples a_k - 1 and a_k; not on
            # the shifted copies: a sinc delay rings before an unfiltered onset)
            out_alt[j, 1] = onset._aic_kernel(y, na - 2 * w_post, na + w_post) - 0.5 - t0w[j]
            # power in the 1 ms before the fitted onset against the 3 ms before that
            out_alt[j, 2] = _precursor_ratio(y, na, prev[j], 2 * w_post, lpc_len)
            out_alt[j, 3] = 2 * w_post
        # noise error of a one-sample crossing of the steepest rise near the pick: the
        # bound where the fit has fewer samples on the rise than parameters
        slope = 0.0
        for i in range(na - k_pre, na + 2 * k_pre + 1):
            d = abs(y[i] - y[i - 1])
            if d > slope:
                slope = d
        e_cross = np.sqrt(sig2) / slope if slope > 0.0 else 1e300
        # an independent onset definition on the window as recorded (not delayed): the
        # half-height crossing of the first extremum, minus the fit's pick. (A fit window
        # of 0.25 or 1 ms instead of 0.5 ms was tried: the pick does not move, as the fit
        # ends one sample past the first extremum.)
        if out_alt.shape[1] > 0:  # (once per pick, not per onset model)
            onset._refine_kernel(
                y, x, ons, pv, fl, clip[j], meth, w_post, k_pre, p, lpc_len, t, e, a, f, pre_ring
            )
            t_ref = t[0]
            onset._refine_kernel(
                y, x, ons, pv, fl, clip[j], 1, w_post, k_pre, p, lpc_len, t, e, a, f, pre_ring
            )
            out_alt[j, 0] = t[0] - t_ref
        # how well the onset model reproduces this onset: two half-sample delays against
        # the exact one-sample shift of the recorded samples, over the fit's support
        _delay_taps(y, t0w[j], 0.5, causal, h_half, yb)
        _delay_taps(yb, t0w[j] + 0.5, 0.5, causal, h_half, yc)
        acc = 0.0
        for i in range(na - k_pre - 2, na + w_post):
            acc += (yc[i] - y[i - 1]) ** 2
        out_dd[j] = acc
        s1 = 0.0
        s2 = 0.0
        se = 0.0
        q1 = 0.0
        q2 = 0.0
        nq = n_noisy
        # the uniforms _add_background reads: one per block, or two per sample (white)
        n_u = (L - 1) // block + 1 if nbg >= 2 * block else 2 * L
        if n_u > nu:
            n_u = nu
        for s in range(ns):
            _delay_taps(y, t0w[j], shifts[s], causal, h_shift[s], yb)
            if clip[j] > 0.0:
                _delay_taps(x, t0w[j], shifts[s], causal, h_shift[s], xb)
            onset._refine_kernel(
                yb, xb, ons, pv, fl, clip[j], meth, w_post, k_pre, p, lpc_len, t, e, a, f, pre_ring
            )
            d = t[0] - shifts[s]
            s1 += d
            s2 += d * d
            es = e[0] if e[0] < e_cross else e_cross
            se += es * es
            if s < nq:  # the same shifted window with the local background added once more
                streams._uniforms_at(shift_st[j], s * nu, ub, n_u)
                _add_background(yb, bg, ub, block, np.sqrt(floor[j]))
                onset._refine_kernel(
                    yb,
                    xb,
                    ons,
                    pv,
                    fl,
                    clip[j],
                    meth,
                    w_post,
                    k_pre,
                    p,
                    lpc_len,
                    t,
                    e,
                    a,
                    f,
                    pre_ring,
                )
                dq = t[0] - shifts[s] - d
                q1 += dq
                q2 += dq * dq
        if nq > 1:
            out_nb[j, 0] = q1 / nq
            vq = q2 / nq - (q1 / nq) ** 2
            out_nb[j, 1] = np.sqrt(max(vq, 0.0) / (nq - 1))
        mu = s1 / ns
        v = s2 / ns - mu * mu
        out_mean[j] = mu
        out_shape[j] = np.sqrt(v * ns / (ns - 1)) if v > 0.0 and ns > 1 else 0.0
        out_stat[j] = np.sqrt(se / ns)
        if nb == 0:
            continue
        sig = np.sqrt(floor[j])
        s1 = 0.0
        s2 = 0.0
        for b in range(nb):
            _delay(y, t0w[j], boot_delta[j, b], causal, yb)
            if clip[j] > 0.0:
                _delay(x, t0w[j], boot_delta[j, b], causal, xb)
            _add_background(yb, bg, boot_u[j, b], block, sig)
            onset._refine_kernel(
                yb, xb, ons, pv, fl, clip[j], meth, w_post, k_pre, p, lpc_len, t, e, a, f, pre_ring
            )
            d = t[0] - boot_delta[j, b]
            s1 += d
            s2 += d * d
        mu = s1 / nb
        v = s2 / nb - mu * mu
        out_bmean[j] = mu
        out_boot[j] = np.sqrt(v * nb / (nb - 1)) if v > 0.0 and nb > 1 else 0.0


def _row_ranges(m: int, threads: int) -> list:
    """``m`` rows cut into at most ``threads`` contiguous ranges of at least
    ``MIN_ROWS_PER_THREAD`` rows (one range: one thread)."""
    n = max(1, min(int(threads), m // MIN_ROWS_PER_THREAD))
    cuts = (np.arange(n + 1) * m) // n
    return [slice(int(a), int(b)) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]


def _over_rows(f, ranges: list) -> None:
    """``f(r)`` for every range ``r``: the first in this thread, the others in threads of
    their own at the same time (``f`` runs a nogil kernel on its rows only)."""
    if len(ranges) == 1:
        f(ranges[0])
        return
    with ThreadPoolExecutor(len(ranges) - 1) as pool:
        done = [pool.submit(f, r) for r in ranges[1:]]
        f(ranges[0])
        for d in done:
            d.result()


def _precursor_threshold(n_pre: np.ndarray) -> np.ndarray:
    """Power ratio a noise-only window of ``n_pre`` samples exceeds with probability
    ``PRECURSOR_PFA`` (chi-square with ``n_pre`` degrees of freedom over its mean: white
    background); infinite for an empty window."""
    n = np.asarray(n_pre, dtype=float)
    with np.errstate(all="ignore"):
        return np.where(n >= 2, stats.chi2.isf(PRECURSOR_PFA, np.maximum(n, 1)) / n, np.inf)


def _model_weight(dd_sinc, dd_causal):
    """Weight of the sinc onset model per pick (the causal model gets ``1 - w``).

    ``dd_*`` is how far each model's two half-sample delays of the recorded onset land
    from its exact one-sample shift (sum of squares over the fit's support): each model
    is weighted by the other's share, so the one that reproduces this onset better
    dominates and equally good models count equally. For a band-limited onset the sinc
    delay is exact (``dd_sinc`` ~ 0, w ~ 1); for an onset with no band limit (a jump or a
    kink sampled directly) the causal delay is.
    """
    tot = dd_sinc + dd_causal
    return np.where(tot > 0, dd_causal / np.where(tot > 0, tot, 1.0), 0.5)


def _pool(sd1, sd2, w=0.5):
    """Spread of two weighted sets of replicates (weights ``w``, ``1 - w``) about their
    own means.

    The shift between the two models' mean picks is left out: it is the same for
    every impact of one onset shape (a bias that cancels in Eq. (2)), not a scatter.
    """
    return np.sqrt(w * sd1**2 + (1 - w) * sd2**2)


def _check(method, error_method, n_shift, n_boot, interp) -> None:
    if method not in _PICKERS:
        raise ParameterError(
            f"pick_uncertainty re-runs the pickers {tuple(_PICKERS)}, not {method!r}"
        )
    if error_method not in ERROR_METHODS:
        raise ParameterError(
            f"unknown error method {error_method!r}; choose one of {ERROR_METHODS}"
        )
    if interp not in INTERPS:
        raise ParameterError(f"interp must be one of {INTERPS}, got {interp!r}")
    if int(n_shift) < 2 or (error_method == "bootstrap" and int(n_boot) < 2):
        raise ParameterError("n_shift and n_boot must be >= 2")


def pick_uncertainty(
    x: np.ndarray,
    *,
    fs_Hz: float,
    tau_s: np.ndarray,
    method: str = "aic",
    settings: onset.DetectorSettings | None = None,
    noise_power: np.ndarray | None = None,
    clipped: np.ndarray | None = None,
    before_s: float | None = None,
    error_method: str = "shift",
    n_shift: int = 4,
    n_boot: int = 40,
    interp: str = "auto",
    seed: int = 0,
    origin: int = 0,
    precursor_error: bool = False,
    lobe_error: bool = LOBE_ERROR,
) -> pd.DataFrame:
    """1-sigma timing error of each pick, measured on the signal around it.

    See the module docstring for what is estimated and why it should be calibrated.

    Parameters
    ----------
    x : ndarray, shape (n,)
        The signal the picks were made on (raw, before the detector's high-pass).
    fs_Hz : float
        Sample rate, Hz.
    tau_s : ndarray, shape (m,)
        Sorted onset times (s from ``x[0]``) from :func:`acoustics.onset.detect_impacts`
        with the same ``method`` and ``settings``.
    method : {"aic", "threshold"}
        The sub-sample picker that made the picks (re-run on every replicate).
    settings : DetectorSettings, optional
        The detector's settings (high-pass, predictor order and window, fit window).
    noise_power : ndarray, shape (m,), optional
        The detector's noise floor at each pick (power per sample of the high-passed
        signal); default: the lowest power of the 1 ms frames in the 16 ms before.
    clipped : ndarray of bool, shape (m,), optional
        Picks whose onset clips (clipped samples are excluded from the re-fits as from
        the fit).
    before_s : float, optional
        Time of the pick before ``tau_s[0]`` (limits its predictor window as in the
        detector).
    error_method : {"shift", "bootstrap"}
        ``"shift"`` (default, deterministic): shape error from ``n_shift`` sub-sample
        delays (+) the least-squares noise error; ``"bootstrap"``: ``n_boot`` replicates
        with random delays and resampled local background.
    n_shift, n_boot : int
        Number of fractional delays (>= 2) and of bootstrap replicates (>= 2); ``n_boot``
        = 40 gives sigma to ~11 %.
    interp : {"auto", "sinc", "causal", "both"}
        Onset model of the sub-sample delays (module docstring, step 2).
    seed : int
        Seed of the bootstrap (unused by ``"shift"``). Each pick draws from its own
        stream, seeded by ``(seed, origin + its sample index)``, so results do not depend
        on how the recording is cut into blocks.
    origin : int
        Index of ``x[0]`` in the recording (a block's start).
    precursor_error : bool
        Also measure the AIC change point where a precursor precedes the fitted onset
        (module docstring, step 5; default False: measured to over-state a real recording).
    lobe_error : bool
        Also measure the lobe-choice definition, for :func:`with_shape_bias` (module
        docstring, step 6; default :data:`LOBE_ERROR`).

    Returns
    -------
    DataFrame
        ``tau_err_s`` (the error to report), ``tau_err_shape_s`` (sub-sample-position
        part), ``tau_err_noise_s`` (least-squares noise part), ``tau_err_boot_s``
        (bootstrap spread, NaN for ``"shift"``), ``tau_err_noise_bias_s`` (the
        noise-induced bias, step 4), ``tau_shift_mean_s`` (mean of the shifted re-picks,
        a check that the re-pick reproduces the pick), ``tau_alt_half_s`` (the half-height
        crossing minus the pick, for :func:`with_shape_bias`), ``tau_alt_aic_s`` (the AIC
        change point minus the pick where a precursor is detected, else NaN; all NaN
        without ``precursor_error``), ``tau_alt_aic_res_s`` (that change point's
        one-sample resolution, 1 / (fs sqrt 12)), ``tau_alt_lobe_s`` (the pick re-made with
        the picker's window half a fit window earlier, minus the pick; NaN without
        ``lobe_error``).

    Raises
    ------
    ParameterError
        Unknown method or error method, bad sizes.

    Examples
    --------
    >>> import numpy as np
    >>> from acoustics.onset import detect_impacts
    >>> fs = 48000.0
    >>> n = np.arange(int(0.2 * fs))
    >>> x = 1e-4 * np.random.default_rng(1).standard_normal(n.size)
    >>> t0 = 0.1 * fs + 0.3
    >>> u = np.clip(n - t0, 0, None) / fs
    >>> x += np.exp(-u / 0.01) * np.sin(2 * np.pi * 3000 * u) * (n > t0)
    >>> imp = detect_impacts(x, fs_Hz=fs)
    >>> err = pick_uncertainty(x, fs_Hz=fs, tau_s=imp["tau_s"].to_numpy())
    >>> bool(0 < err["tau_err_s"].iloc[0] < 1e-5)
    True
    """
    _check(method, error_method, n_shift, n_boot, interp)
    st = (settings or onset.DetectorSettings()).validate(float(fs_Hz))
    x = np.asarray(x, dtype=np.float64)
    tau = np.asarray(tau_s, dtype=np.float64).ravel()
    m = tau.size
    if m == 0:
        return pd.DataFrame({c: np.zeros(0) for c in _COLUMNS})
    opts = dict(
        method=method,
        error_method=error_method,
        n_shift=n_shift,
        n_boot=n_boot,
        interp=interp,
        seed=seed,
        precursor_error=bool(precursor_error),
        lobe_error=bool(lobe_error),
    )
    return pd.DataFrame(
        _pick_errors(x, float(fs_Hz), tau, st, noise_power, clipped, before_s, origin, opts)
    )


# other onset definitions minus the pick (s): the half-height crossing of the first extremum
ALT_COLUMNS = ("tau_alt_half_s", "tau_alt_aic_s", "tau_alt_lobe_s")
_ALT_EXTRA = ("tau_alt_aic_res_s",)  # the AIC pick's resolution (s)
_COLUMNS = (
    "tau_err_s",
    "tau_err_shape_s",
    "tau_err_noise_s",
    "tau_err_boot_s",
    "tau_err_noise_bias_s",
    "tau_shift_mean_s",
    *ALT_COLUMNS,
    *_ALT_EXTRA,
)


def _geometry(st, fs: float) -> dict:
    """The picker's geometry (as BlockDetector.process) and the window around each pick:
    ``lead`` samples before the onset sample, ``after`` after it, ``warm`` of high-pass
    warm-up before the window (``L = lead + after``)."""
    w_post = max(4, int(round(st.fwd_s * fs)))
    k_pre = max(3, int(round(2e-5 * fs)))
    p = st.lpc_order
    lpc_len = max(4 * p, int(round(st.lpc_window_s * fs)))
    lead = lpc_len + k_pre + 2 + p + SHIFT_HALF + 4
    after = w_post + SHIFT_HALF + 4
    warm = int(round(WARM_S * fs))
    return dict(
        w_post=w_post, k_pre=k_pre, p=p, lpc_len=lpc_len, lead=lead, warm=warm, L=lead + after
    )


def _pick_errors(x, fs, tau, st, noise_power, clipped, before_s, origin, opts, threads=1) -> dict:
    """:func:`pick_uncertainty` on checked input, as a dict of columns (no pandas)."""
    return _pick_task(x, fs, tau, st, noise_power, clipped, before_s, origin, opts, threads)()


def _pick_task(x, fs, tau, st, noise_power, clipped, before_s, origin, opts, threads=1):
    """:func:`_pick_errors` in two steps: the windows around the picks are copied from
    ``x`` now; the returned function measures them (``x`` is not needed any more)."""
    g = _geometry(st, fs)
    lead, warm, L = g["lead"], g["warm"], g["L"]
    m = tau.size
    na_abs = np.floor(tau * fs).astype(np.int64)
    # windows of the raw signal, zero outside it (the detector's filter starts from rest)
    Xw = np.zeros((m, warm + L))
    _gather_windows(x, na_abs - lead - warm, Xw)
    prev_abs = np.empty(m, dtype=np.int64)
    prev_abs[1:] = np.floor(tau[:-1] * fs).astype(np.int64)
    prev_abs[0] = -(10**15) if before_s is None else int(np.floor(before_s * fs))
    origins = np.full(m, int(origin), dtype=np.int64)
    return functools.partial(
        _window_errors, Xw, fs, tau, na_abs, prev_abs, origins, st, noise_power, clipped, opts,
        g, threads,
    )  # fmt: skip


def _window_errors(
    Xw, fs, tau, na_abs, prev_abs, origins, st, noise_power, clipped, opts, geom, threads=1
):
    """The error stage on the raw windows ``Xw`` (one row per pick: ``warm + L`` samples
    from ``na_abs - lead - warm``); ``tau``, ``na_abs``, ``prev_abs`` on each row's axis,
    whose first sample is ``origins`` in the recording (the picks' random streams); the
    picks split over ``threads`` threads (the same values for any number)."""
    method, error_method, interp, seed = (
        opts[k] for k in ("method", "error_method", "interp", "seed")
    )
    n_shift, n_boot = int(opts["n_shift"]), int(opts["n_boot"])
    m = tau.size
    w_post, k_pre, p, lpc_len = (geom[k] for k in ("w_post", "k_pre", "p", "lpc_len"))
    lead, warm, L = geom["lead"], geom["warm"], geom["L"]
    sos = onset._highpass_sos(st.highpass_Hz, fs)
    Y = np.ascontiguousarray(_sos_rows(Xw, sos)[:, warm:])  # scipy's sosfilt per row
    Xr = np.ascontiguousarray(Xw[:, warm:])
    prev = np.maximum(prev_abs - (na_abs - lead), -(10**9))
    if noise_power is None:
        fr = Y[:, : lead - k_pre] ** 2
        nfr = max(1, int(round(1e-3 * fs)))
        k = fr.shape[1] // nfr
        floor = fr[:, fr.shape[1] - k * nfr :].reshape(m, k, nfr).mean(axis=2).min(axis=1)
    else:
        floor = np.asarray(noise_power, dtype=np.float64).ravel()
        if floor.size != m:
            raise ParameterError(f"noise_power has {floor.size} values for {m} picks")
    floor = np.maximum(floor, st.floor_min)
    clip = np.zeros(m)
    if clipped is not None:
        c = np.asarray(clipped, dtype=bool).ravel()
        clip[c] = 0.999 * np.abs(Xr[c, lead - k_pre : lead + w_post]).max(axis=1)
    shifts = (np.arange(n_shift) + 0.5) / n_shift - (0.0 if interp == "causal" else 0.5)
    block = max(2, int(round(BLOCK_S * fs)))
    nu = max(2 * L, L // block + 1)
    # one resample of the local background per shift (the noise-doubled re-picks): pick
    # j's stream is default_rng((seed, its sample index, 1)), nu uniforms per shift, drawn
    # in the kernel (acoustics.streams: the same numbers, without a Generator per pick)
    keys = np.asarray(origins, dtype=np.int64) + np.asarray(na_abs, dtype=np.int64)
    shift_st = streams.stream_states((int(seed),), keys, (1,))
    if shift_st is None:  # a negative sample index: numpy's own error
        np.random.default_rng((int(seed), int(keys.min()), 1))
    if error_method == "bootstrap":
        nb = n_boot
        boot_delta = np.empty((m, nb))
        lo = 0.0 if interp == "causal" else 0.5
        boot_u = np.empty((m, nb, nu))
        # sub-sample delays stratified over one sample (for "both": within each half)
        h = nb // 2 if interp in ("both", "auto") else nb
        strata = np.r_[np.arange(h), np.arange(nb - h)].astype(float)
        size = np.r_[np.full(h, h), np.full(nb - h, max(nb - h, 1))].astype(float)
        for j in range(m):
            g = np.random.default_rng((int(seed), int(origins[j] + na_abs[j])))
            boot_delta[j] = (strata + g.random(nb)) / size - lo
            boot_u[j] = g.random((nb, nu))
    else:
        nb = 0
        boot_delta = np.zeros((m, 0))
        boot_u = np.zeros((m, 0, 2))
    shape = np.empty(m)
    stat = np.empty(m)
    boot = np.full(m, np.nan)
    mean = np.empty(m)
    t0w = tau * fs - (na_abs - lead)
    bmean = np.empty(m)
    # the half-height crossing; with precursor_error the AIC change point, the precursor's
    # power ratio and its window's length (the kernel measures what fits in ``alt``)
    alt = np.full((m, len(ALT_COLUMNS) + 2 if opts.get("precursor_error") else 1), np.nan)
    dd = np.empty(m)
    nbias = np.zeros((m, 2))
    half = nb // 2 if interp in ("both", "auto") else nb
    pre_ring = float(opts.get("pre_ring", refine.PRE_RING))
    geo = (_PICKERS[method], w_post, k_pre, p, lpc_len, pre_ring)

    bg_sig2 = np.empty(m)  # the local background's power, measured by the first run
    ranges = _row_ranges(m, threads)

    def run(causal, sh, bd, bu, outs, nb_out, n_noisy=n_shift, reuse=False):
        # the noise-doubled re-picks (n_noisy shifts) run with the first onset model only.
        # Each pick reads and writes only its own rows (its window, its random stream): the
        # kernel runs on ranges of rows, one per thread, with the values of one call
        def rows(r):
            _uncertainty_kernel(
                Y[r], Xr[r], lead, t0w[r], causal, prev[r], floor[r], clip[r], *geo, sh, bd[r],
                bu[r], block, *(o[r] for o in outs), shift_st[r], n_noisy, nu, bg_sig2[r],
                reuse, nb_out[r],
            )  # fmt: skip

        _over_rows(rows, ranges)

    run(
        interp == "causal",
        shifts,
        boot_delta[:, :half],
        boot_u[:, :half],
        (shape, stat, boot, mean, bmean, alt, dd),
        nbias,
    )
    if interp in ("both", "auto"):
        dd2 = np.empty(m)
        # the two onset models bracket the truth (a sinc smooths a kink or a jump, the
        # causal model sharpens a band-limited rise): their replicates are pooled with
        # equal weight
        shape2, mean2, boot2, bmean2 = np.empty(m), np.empty(m), np.full(m, np.nan), np.empty(m)
        half = nb // 2
        run(
            True,
            shifts + 0.5,
            boot_delta[:, half:] + 0.5,
            boot_u[:, half:],
            (shape2, stat, boot2, mean2, bmean2, np.empty((m, 0)), dd2),
            np.zeros((m, 2)),
            0,
            nb == 0,  # no bootstrap: only the background's power is needed, measured already
        )
        if interp == "auto":
            w = _model_weight(dd, dd2)
        else:
            w = np.full(m, 0.5)
        shape = _pool(shape, shape2, w)
        mean = w * mean + (1 - w) * mean2
        if nb:
            boot = _pool(boot, boot2, w)
    # noise-induced bias of the pick (SIMEX): doubling the noise power moved the pick by
    # nbias[:, 0] (+- nbias[:, 1]); with the bias linear in the noise power (SIMEX's
    # linear extrapolant) the bias at the recorded level, extrapolated to no noise, is
    # that move (the move's own standard error removed: no term where none is measured)
    nb_term = np.sqrt(np.maximum(nbias[:, 0] ** 2 - nbias[:, 1] ** 2, 0.0)) / SIMEX_GAIN
    err = boot if nb else np.hypot(shape, stat)
    err = np.hypot(err, nb_term)
    return {
        "tau_err_s": err / fs,
        "tau_err_shape_s": shape / fs,
        "tau_err_noise_s": stat / fs,
        "tau_err_boot_s": boot / fs,
        "tau_err_noise_bias_s": nb_term / fs,
        "tau_shift_mean_s": (na_abs - lead + mean) / fs,
        "tau_alt_half_s": alt[:, 0] / fs,
        # the AIC change point only where a precursor arrives before the fitted onset
        "tau_alt_aic_s": (
            np.where(alt[:, 2] > _precursor_threshold(alt[:, 3]), alt[:, 1] / fs, np.nan)
            if alt.shape[1] > 2
            else np.full(m, np.nan)
        ),
        # the AIC index's resolution: a uniform error over one sample
        "tau_alt_aic_res_s": np.full(m, 1.0 / (fs * np.sqrt(12.0))),
        # the lobe-choice definition (the picker's window moved earlier) minus the pick
        "tau_alt_lobe_s": _lobe_disagreement(Y, Xr, lead, (prev, floor, clip, *geo)) / fs
        if opts.get("lobe_error")
        else np.full(m, np.nan),
    }


def with_pick_uncertainty(
    impacts: pd.DataFrame,
    x: np.ndarray,
    *,
    fs_Hz: float,
    method: str = "aic",
    settings: onset.DetectorSettings | None = None,
    start: int = 0,
    before_s: float | None = None,
    threads: int = 1,
    **error_opts,
) -> pd.DataFrame:
    """The detector table ``impacts`` with ``tau_err_s`` replaced by :func:`pick_uncertainty`.

    ``x`` holds samples ``[start, start + len(x))`` of the recording (a block), the
    table's ``tau_s`` are on the recording's axis. The detector's noise floor at each
    pick is recovered from its ``amplitude`` and ``snr_dB`` columns. Method ``"xcorr"``
    keeps the detector's error (its template is not re-run here). ``threads``: the picks
    are measured in up to this many threads (the same values for any number).
    """
    return _error_task(impacts, x, fs_Hz, method, settings, start, before_s, threads, error_opts)()


def _error_task(impacts, x, fs_Hz, method, settings, start, before_s, threads, error_opts):
    """:func:`with_pick_uncertainty` (its arguments, ``error_opts`` a dict) in two steps,
    to run the second in another thread.

    The options are checked and the windows around the picks copied from ``x`` now; the
    returned function (no arguments) measures them and returns what
    :func:`with_pick_uncertainty` returns, the same values (``x`` is not kept: the
    function may run while the next block is read into another array).
    """
    if method == "xcorr" or len(impacts) == 0:
        return lambda: impacts
    fs = float(fs_Hz)
    tau = impacts["tau_s"].to_numpy(float) - start / fs
    noise = _noise_power(impacts)
    clipped = impacts["clipped"].to_numpy(bool) if "clipped" in impacts else None
    opts = _error_options(method, error_opts)
    st = (settings or onset.DetectorSettings()).validate(fs)
    task = _pick_task(
        np.asarray(x, dtype=np.float64),
        fs,
        tau,
        st,
        noise,
        clipped,
        None if before_s is None else before_s - start / fs,
        start,
        opts,
        threads,
    )
    return lambda: _with_columns(impacts, task())


def _error_options(method: str, error_opts: dict) -> dict:
    """The error options with their defaults, checked."""
    opts = {
        "error_method": "shift",
        "n_shift": 4,
        "n_boot": 40,
        "interp": "auto",
        "seed": 0,
        "precursor_error": False,
        "lobe_error": LOBE_ERROR,
    }
    bad = sorted(set(error_opts) - set(opts))
    if bad:
        raise ParameterError(f"unknown error option(s) {bad}; known: {sorted(opts)}")
    opts.update(error_opts)
    _check(method, opts["error_method"], opts["n_shift"], opts["n_boot"], opts["interp"])
    for name in ("precursor_error", "lobe_error"):
        if not isinstance(opts[name], (bool, np.bool_)):
            raise ParameterError(f"{name} must be True or False, got {opts[name]!r}")
    return {"method": method, **opts}


def _noise_power(impacts: pd.DataFrame) -> np.ndarray | None:
    """The detector's noise floor at each pick, from its ``amplitude`` and ``snr_dB``."""
    if "amplitude" in impacts and "snr_dB" in impacts:
        return impacts["amplitude"].to_numpy(float) ** 2 / 10 ** (
            impacts["snr_dB"].to_numpy(float) / 10
        )
    return None


def _with_columns(impacts: pd.DataFrame, res: dict) -> pd.DataFrame:
    out = impacts.copy(deep=False)
    out["tau_err_s"] = res["tau_err_s"]
    for c in ALT_COLUMNS + _ALT_EXTRA:
        out[c] = res[c]
    return out


def with_pick_uncertainty_read(
    impacts: pd.DataFrame,
    read,
    *,
    fs_Hz: float,
    bounds: tuple[np.ndarray, np.ndarray],
    before_s: np.ndarray,
    method: str = "aic",
    settings: onset.DetectorSettings | None = None,
    pre_ring: float | None = None,
    threads: int = 1,
    **error_opts,
) -> pd.DataFrame:
    """:func:`with_pick_uncertainty` for picks scattered over a long recording, in one call.

    Each pick ``j`` sees only the samples ``[bounds[0][j], bounds[1][j])`` of the
    recording (zero outside them, as :func:`with_pick_uncertainty` on a block read at
    ``start = bounds[0][j]``; its times are referenced to that sample), read with
    ``read(lo, hi)`` (only the window its error stage needs, a few ms); ``before_s[j]``
    is the time of the pick before it (NaN: none). The result equals one
    :func:`with_pick_uncertainty` call per pick on its block, without the per-call cost
    (one filter, one kernel call for all picks).

    Parameters
    ----------
    impacts : DataFrame
        Detector rows (``tau_s`` in s on the recording's axis, ``amplitude``, ``snr_dB``,
        ``clipped``), in any order.
    read : callable
        ``read(lo, hi)`` -> raw samples ``[lo, hi)`` of the analysed channel.
    fs_Hz : float
        Sample rate, Hz.
    bounds : (ndarray of int, ndarray of int), shape (m,) each
        First and end sample of the part of the recording each pick may see.
    before_s : ndarray, shape (m,)
        Time of the previous pick, s (NaN: none).
    method, settings, threads, **error_opts
        As :func:`with_pick_uncertainty`.
    pre_ring : float, optional
        The first-lobe share the picks were made with (default
        :data:`acoustics.refine.PRE_RING`; the guided pass's
        :data:`acoustics.refine.PRE_RING_GUIDED`): the re-picks use the same.

    Returns
    -------
    DataFrame
        ``impacts`` with ``tau_err_s`` and :data:`ALT_COLUMNS` set.
    """
    if method == "xcorr" or len(impacts) == 0:
        return impacts
    fs = float(fs_Hz)
    opts = _error_options(method, error_opts)
    if pre_ring is not None:
        opts["pre_ring"] = float(pre_ring)
    st = (settings or onset.DetectorSettings()).validate(fs)
    geom = _geometry(st, fs)
    lead, warm, L = geom["lead"], geom["warm"], geom["L"]
    lo = np.asarray(bounds[0], dtype=np.int64)
    hi = np.asarray(bounds[1], dtype=np.int64)
    tau = impacts["tau_s"].to_numpy(float) - lo / fs
    na = np.floor(tau * fs).astype(np.int64)
    before = np.asarray(before_s, dtype=float) - lo / fs
    prev_abs = np.where(
        np.isfinite(before), np.floor(np.nan_to_num(before) * fs), -(10**15)
    ).astype(np.int64)
    Xw = np.zeros((tau.size, warm + L))
    for j in range(tau.size):
        a = lo[j] + na[j] - lead - warm  # the window's first sample in the recording
        ra, rb = max(a, lo[j]), min(a + warm + L, hi[j])
        if rb > ra:
            seg = np.asarray(read(ra, rb), dtype=np.float64)
            Xw[j, ra - a : ra - a + seg.size] = seg
    clipped = impacts["clipped"].to_numpy(bool) if "clipped" in impacts else None
    res = _window_errors(
        Xw, fs, tau, na, prev_abs, lo, st, _noise_power(impacts), clipped, opts, geom, threads
    )
    return _with_columns(impacts, res)


def with_shape_bias(impacts: pd.DataFrame) -> pd.DataFrame:
    """``tau_err_s`` with each pick's onset-shape bias added in quadrature.

    The per-pick column of :data:`ALT_COLUMNS` (from :func:`with_pick_uncertainty`)
    holds how far an independent onset definition, the half-height crossing of the
    first extremum, lands from the fit's pick on the same samples. For one onset
    waveform that difference is a constant (the two definitions' offset), so its median
    over the recording is removed; what is left, ``r``, is how much this impact's
    waveform moves the definitions apart: a per-impact bias that the sub-sample shifts
    (the same waveform moved) cannot see. If both definitions carry independent errors
    of one variance, ``r^2 / 2`` estimates the pick's own; the part of it beyond the
    error already given (``tau_err_s^2``) is the unexplained per-impact bias, added in
    quadrature: ``tau_err_s`` becomes ``max(tau_err_s, |r| / sqrt(2))``. Nothing is
    tuned: the scale is the recording's own picks. With the column ``tau_alt_aic_s``
    (``precursor_error``: the AIC change point where a precursor precedes the fitted
    onset, NaN elsewhere) its disagreement ``r_aic`` about its median counts in full,
    less the AIC's one-sample resolution ``tau_alt_aic_res_s``: the larger of ``r^2 / 2``
    and ``r_aic^2 - res^2`` is the per-impact bias variance (module docstring, step 5).
    With the column ``tau_alt_lobe_s`` (``lobe_error``: the pick re-made with the
    picker's window half a fit window earlier, minus the pick) its disagreement about its
    median, ``r_lobe``, counts in full too: the variance is the largest of the three
    (module docstring, step 6).
    It catches outliers (an onset the fit models badly, a cycle slip of one definition at
    low SNR) and leaves an error that already explains the disagreement alone.
    Without the column (method ``"xcorr"``) ``tau_err_s`` is unchanged; the column is
    dropped either way.

    Parameters
    ----------
    impacts : DataFrame
        All picks of one recording (``tau_err_s`` and :data:`ALT_COLUMNS`, seconds).

    Returns
    -------
    DataFrame
        A copy with ``tau_err_s`` enlarged and column ``tau_err_bias_s`` (the added term).

    Examples
    --------
    >>> import pandas as pd
    >>> t = pd.DataFrame({"tau_err_s": [1e-6] * 3, "tau_alt_half_s": [5e-6, 7e-6, 5e-6]})
    >>> with_shape_bias(t)["tau_err_bias_s"].round(9).tolist()
    [0.0, 1e-06, 0.0]
    """
    have = [c for c in ALT_COLUMNS if c in impacts]
    out = impacts.drop(columns=have + [c for c in _ALT_EXTRA if c in impacts])
    if not have or len(impacts) == 0:
        return out
    err = impacts["tau_err_s"].to_numpy(float)

    def dev(c):  # one definition minus the pick, about its recording median (0: none)
        if c not in impacts:
            return np.zeros(err.size)
        d = impacts[c].to_numpy(float)
        with np.errstate(all="ignore"):
            r = d - np.nanmedian(d) if np.isfinite(d).any() else d
        return np.where(np.isfinite(r), r, 0.0)

    r_half, r_aic, r_lobe = (dev(c) for c in ALT_COLUMNS)
    q2 = impacts[_ALT_EXTRA[0]].to_numpy(float) ** 2 if _ALT_EXTRA[0] in impacts else 0.0
    # the half-height crossing: an error of its own as large as the pick's (r^2 / 2); the
    # AIC change point, where a precursor precedes the fitted onset, is at the arrival:
    # its disagreement, less its one-sample resolution, is the pick's own error; the
    # lobe-choice definition departs from the recording's usual one only where this
    # pick's lobe choice does (in full: it is made of the pick's own samples and rule)
    b2 = np.maximum(np.maximum(0.5 * r_half**2, r_aic**2 - q2), r_lobe**2)
    bias = np.sqrt(np.maximum(b2 - err**2, 0.0))
    bias = np.where(np.isfinite(bias), bias, 0.0)
    out["tau_err_s"] = np.hypot(err, bias)
    out["tau_err_bias_s"] = bias
    return out
