"""The guided test for impacts that ring below 1 kHz, at a rate scaled to their band.

When :func:`acoustics.onset.choose_highpass` lowers the detector's high-pass (a
basketball on a floor rings at ~100 Hz), the guided test of :mod:`acoustics.guided`
fails on its own band: at 48 kHz a 120 Hz mode is sampled 400 times a period, a linear
predictor of the full-rate signal predicts a smooth onset (a 2 ms rise) almost perfectly,
and the broadband noise above the impacts' band buries what is left of its innovation
(measured: recall 0.32 of a 120 Hz drop, benchmarks/REPORT.md "Issue 9: low-frequency
impacts"). This module runs the same test where the band is resolved, not oversampled:

1. the detector's high-passed signal is low-passed (causal Butterworth, order 4, at
   ``LOWPASS_FRACTION`` of the reduced Nyquist rate) and taken every ``q``-th sample,
   ``q = floor(fs / (RATE_PER_HZ * highpass_Hz))`` (a rate of 64 times the high-pass:
   3 kHz for a 47 Hz high-pass, 32 samples per period of the mode at twice the
   high-pass, the frequency below which 10 % of the impacts' energy lies);
2. an AR model (order up to ``MAX_ORDER``, least squares: the covariance method) fitted
   on the reduced signal from ``SKIP_PERIODS`` of a period after the previous impact's
   first millisecond (its own rise is not the background) to the window, over at most
   ``FIT_PERIODS`` periods of the high-pass; its prediction error ``e`` normalised by the
   background's error power (the same robust trimmed mean as :mod:`acoustics.guided`),
   and the largest sum of ``e^2/s^2`` over ``SCALES`` = 1, 2, 4 or 8 reduced samples in
   the window, chi^2 under the background alone, with the Bonferroni count of every
   position and scale: ``P = min(1, N chi2.sf(S, m))``, accepted at ``P <= pfa``
   (measured on ring-downs without an onset: 0.0015 at 1e-3, 0.010 at 1e-2);
3. the sample-level pick: the first reduced sample significant on its own, then the AIC
   change point of ``e`` from ``BACK_SAMPLES`` before it;
4. the onset time (:meth:`LowBandTest._time`): ``tau_s`` is the ``t0`` of the detector's
   onset model ``H(u) (c1 u + c2 u^2)``, the arrival extrapolated from the first rise,
   fitted jointly with the tail of the previous impacts (any continuation of an AR(4)
   model of the background) up to half the first extremum, and moved back by the
   low-pass's group delay. For a jump (a struck mode) that is the arrival itself
   (measured -0.17 .. +0.02 ms at 60 dB, ``tests/test_lowfreq.py``); for a slow onset
   (a ball that deforms over ~2 ms) the quadratic start of the rise extrapolated back,
   which comes out 0.03-0.32 ms after the start of the envelope (``rise_s`` 1-2 ms,
   80-200 Hz). The first pass's picks of the same impacts (out of quiet, at the
   full rate) are 0.01-0.36 ms late; both are far below the 1 ms the chain needs, and
   ``tau_err_s`` is the uncertainty stage's as for every guided pick (the onset stage's
   own error of :mod:`acoustics.guided`, ``tau_err_onset_s``, is not measured here: 0).

Only used when the detector's high-pass is below 1 kHz; a recording whose impacts ring
high never reaches it.
"""

from __future__ import annotations

import numpy as np
from scipy import signal, special

from acoustics import changepoint

__all__ = ["LowBandTest", "reduction", "LOW_PATH_HZ"]

LOW_PATH_HZ = 1000.0  # this test replaces the full-rate one below a 1 kHz high-pass
RATE_PER_HZ = 64.0  # the reduced rate is 64 x the high-pass: 32 samples per period at 2 f_c
LOWPASS_FRACTION = 0.8  # anti-alias low-pass at 0.8 of the reduced Nyquist rate
MAX_ORDER = 8  # background model: up to 4 damped modes (a basketball: 1-3, plus hum)
FIT_PERIODS = 2.0  # ... fitted on up to 2 periods of the high-pass before the window,
SKIP_PERIODS = 1 / 8  # from 1/8 period (2.7 ms at 47 Hz) more after the previous impact's
# first 1 ms: its own rise (2 ms for a basketball) is not the background's model
SCALES = (1, 2, 4, 8)  # reduced samples summed: 1/64 .. 1/8 of the high-pass period
PICK_SCALE = 1  # the onset pick's scale (the first significant reduced sample)
ONSET_PFA = 1e-3  # ... this significant on its own
BACK_SAMPLES = 8  # the AIC change point of the error is looked for 1/8 period back
TAIL_ORDER = 4  # the tail removed at the onset: an AR(4) model (two damped modes)
EARLY = 3  # ... run from 3 reduced samples before the pick (to find the first extremum)
JOINT_BACK = 8  # the onset fit starts 1/8 period before the pick
FIT_LEVEL = 0.5  # ... and ends at half the first extremum (the rise, not the peak)
MIN_HALF_PERIODS = 1 / 16  # the walk's narrowest window: 1/16 period (1.3 ms at 47 Hz),
# the scatter of picks on a slow onset (0.5 ms at 1 kHz)
TRIM = 0.9  # background error power: mean of the lowest 90 % of e^2 (as guided.TRIM)
_TRIM_MEAN = float(special.chdtr(3, special.chdtri(1, 1 - TRIM)) / TRIM)


def low_pass_delay(sos, f_Hz: float, fs_Hz: float) -> float:
    """Group delay of the sections ``sos`` at ``f_Hz`` in samples (0 for None): the
    causal low-pass delays the reduced signal's onset by it, and the pick is moved back.

    Examples
    --------
    >>> q, sos = reduction(46.875, 48000.0)
    >>> round(low_pass_delay(sos, 93.75, 48000.0), 1)  # 0.35 ms at 48 kHz
    16.6
    """
    if sos is None:
        return 0.0
    df = 1e-3 * f_Hz
    w = 2 * np.pi * np.array([f_Hz - df, f_Hz + df]) / fs_Hz
    _, h = signal.sosfreqz(sos, worN=w)
    ph = np.unwrap(np.angle(h))
    return float(-(ph[1] - ph[0]) / (w[1] - w[0]))


def _covariance_lpc(y, lo, hi, p):
    """AR coefficients ``[1, a_1, ..., a_p]`` (``y[n] ~ sum_k a_k y[n-k]``, as
    :func:`acoustics.linear_prediction._levinson` from ``a_1``) by least squares over
    ``y[lo:hi]``, or None. The covariance method (no window): a short, fast-decaying
    stretch of a few modes is predicted to the noise, which the autocorrelation method's
    implicit window does not do."""
    if hi - lo < 2 * p or lo < p:
        return None
    rows = np.lib.stride_tricks.sliding_window_view(y[lo - p : hi - 1], p)[:, ::-1]
    a, *_ = np.linalg.lstsq(rows, y[lo:hi], rcond=None)
    if not np.all(np.isfinite(a)):
        return None
    return np.concatenate(([1.0], a))


def reduction(highpass_Hz: float, fs_Hz: float) -> tuple[int, np.ndarray | None]:
    """Decimation factor and anti-alias low-pass sections for a high-pass (q, sos).

    ``q = 1`` (no low-pass, None) where the rate is already below ``RATE_PER_HZ`` times
    the high-pass.

    Examples
    --------
    >>> reduction(46.875, 48000.0)[0]
    16
    >>> reduction(1000.0, 48000.0)
    (1, None)
    """
    q = int(fs_Hz // (RATE_PER_HZ * highpass_Hz))
    if q < 2:
        return 1, None
    sos = signal.butter(4, LOWPASS_FRACTION * 0.5 * fs_Hz / q, fs=fs_Hz, output="sos")
    return q, sos


class LowBandTest:
    """The guided test of one window at the reduced rate (module docstring).

    Parameters
    ----------
    highpass_Hz, fs_Hz : float
        The detector's high-pass and the recording's rate.
    lpc_order : int
        Largest AR order of the background model (the detector's; at most ``MAX_ORDER``).

    Examples
    --------
    A 120 Hz ring starting at 0.5 s (a smooth 2 ms rise) in noise 60 dB below it, the
    window 0.498-0.502 s, the background fitted from 0.3 s:

    >>> import numpy as np
    >>> from scipy import signal
    >>> fs, hp = 48000.0, 46.875
    >>> t = np.arange(int(0.8 * fs)) / fs
    >>> u = np.clip(t - 0.5, 0.0, None)
    >>> x = np.exp(-u / 0.03) * (1 - np.exp(-u / 2e-3)) * np.sin(2 * np.pi * 120 * u)
    >>> x += 1e-3 * np.random.default_rng(0).normal(size=t.size)
    >>> y = signal.sosfilt(signal.butter(4, hp, "highpass", fs=fs, output="sos"), x)
    >>> test = LowBandTest(highpass_Hz=hp, fs_Hz=fs, lpc_order=16)
    >>> t0, err, flag, pfa, stat, m = test(y, 14400, 23904, 24096, 0, 48, 12)
    >>> bool(pfa < 1e-10), bool(0.0 < t0 / fs - 0.5 < 4e-4)
    (True, True)
    """

    def __init__(self, *, highpass_Hz: float, fs_Hz: float, lpc_order: int):
        self.q, self.sos = reduction(highpass_Hz, fs_Hz)
        self.fit_len = int(round(FIT_PERIODS / highpass_Hz * fs_Hz))
        self.skip = int(round(SKIP_PERIODS / highpass_Hz * fs_Hz))
        self.lpc_order = int(lpc_order)
        self.thr0 = float(special.chdtri(PICK_SCALE, ONSET_PFA))
        self.max_scale = SCALES[-1] * self.q  # full-rate samples the test reads past a window
        self.min_half_s = MIN_HALF_PERIODS / highpass_Hz
        self.n_post = int(round(0.25 * RATE_PER_HZ))  # the first extremum: within 1/4 period
        self.delay = low_pass_delay(self.sos, 2 * highpass_Hz, fs_Hz)

    def __call__(self, y, f0, a0, b0, g0, gap, lag):
        """Test ``y`` (the detector band, full rate; ``g0`` its first absolute sample).

        ``f0``: 1 ms after the previous impact (the background is fitted from
        ``SKIP_PERIODS`` of a period later), ``a0 .. b0`` the window
        (indices into ``y``), ``gap``: samples before the window not fitted, ``lag``:
        samples after it where an onset may still start.

        Returns
        -------
        None or (t, err, flag, pfa, stat, m)
            The onset (fractional index into ``y``) and its 1-sigma error (samples), the
            flag bits of :func:`acoustics.refine.refine_onsets` (2: tail removed, 4: fit
            failed), the test's false-alarm probability, its statistic and the summing
            length (reduced samples); None where the window cannot be tested.
        """
        q = self.q
        f0 = max(f0 + self.skip, a0 - self.fit_len)
        yr = signal.sosfilt(self.sos, y) if self.sos is not None else y
        ph = (-g0) % q  # the reduced grid is anchored at absolute multiples of q
        yd = yr[ph::q]
        fd = -(-(f0 - ph) // q)
        ad = -(-(a0 - ph) // q)
        bd = (b0 + lag - ph) // q
        gd = max(1, gap // q)
        p = min(self.lpc_order, MAX_ORDER, (ad - gd - fd) // 4)
        if p < 2 or fd < p or bd + SCALES[-1] > yd.size:
            return None
        coef = _covariance_lpc(yd, fd, ad - gd, p)
        if coef is None:
            return None
        yy = yd[fd - p :]
        e = np.convolve(np.concatenate(([1.0], -coef[1:])), yy)[p : yy.size]
        e2 = e * e  # e[k]: the error at yd[fd + k]
        z = np.sort(e2)[: int(TRIM * e2.size)]
        s2 = float(z.mean()) / _TRIM_MEAN if z.size else 0.0
        if not s2 > 0:
            return None
        c = np.concatenate([[0.0], np.cumsum(e2 / s2)])
        k0, k1 = ad - fd, bd - fd
        if k1 < k0:
            return None
        best = None
        n_tests = len(SCALES) * (k1 - k0 + 1.0)
        for m in SCALES:
            stat = c[k0 + m : k1 + m + 1] - c[k0 : k1 + 1]
            kb = int(np.argmax(stat))
            pfa = min(1.0, n_tests * float(special.chdtrc(m, stat[kb])))
            if best is None or pfa < best[0]:
                best = (pfa, kb, float(stat[kb]), m)
        pfa, kb, s_max, m = best
        # the first reduced sample from the window start to the detection significant on
        # its own, then the AIC change point of the error from BACK_SAMPLES before it
        s0 = c[k0 + PICK_SCALE : k0 + kb + m + 1] - c[k0 : k0 + kb + m - PICK_SCALE + 1]
        over = np.flatnonzero(s0 > self.thr0)
        first = k0 + (int(over[0]) if over.size else kb)
        lo, hi = max(first - BACK_SAMPLES, 0), min(first + 4, e.size)
        kd = int(changepoint._aic_kernel(e, lo, hi)) + fd if hi - lo > 8 else first + fd
        td, err, flag = self._time(yd, coef, s2, fd, kd)
        return ph + q * td - self.delay, q * err, flag, pfa, s_max, m

    def _time(self, yd, coef, s2, fd, kd):
        """Onset of the reduced signal ``yd`` near the pick ``kd``: ``(t, err, flag)``.

        The end of the fit: the tail of the previous impacts predicted by an AR(4) model
        fitted before the window (covariance method), run freely from ``EARLY`` samples
        before the pick, is subtracted, and the fit ends where the residual first reaches
        ``FIT_LEVEL`` of its first extremum (over the rise, not to the extremum, where a
        smooth onset is no longer quadratic: fitted to the extremum a 2 ms rise at 120 Hz
        comes out 0.3 ms late). The onset: from ``JOINT_BACK`` samples before the pick
        to that end, the samples are fitted by the tail (any continuation of that AR(4)
        recursion, four amplitudes) plus the detector's onset model
        ``H(u) (c1 u + c2 u^2)``, ``u = n - t0``, with ``t0`` on a grid of 0.05 samples
        (least squares, the parabola through the three best): the tail is fitted in the
        window, not extrapolated into it, so its drift does not move ``t0``.
        """
        g = max(kd - EARLY, fd + TAIL_ORDER)
        tail = _covariance_lpc(yd, fd + TAIL_ORDER, g, TAIL_ORDER)
        coef = coef if tail is None else tail
        p = coef.size - 1
        m_end = min(yd.size, kd + self.n_post)
        w0 = max(kd - JOINT_BACK, fd + p)
        if m_end - g < 6 or kd - w0 < 2:
            return float(kd), 1.0, 4
        r = yd[g:m_end] - _free_run(coef, yd[g - p : g], m_end - g)
        sig = float(np.sqrt(s2))
        ia = kd - g
        amax = float(np.max(np.abs(r[ia:])))
        thr = max(0.3 * amax, 4.0 * sig)
        over = np.flatnonzero(np.abs(r[max(ia - 1, 0) :]) >= thr)
        if over.size == 0:
            return float(kd), 1.0, 4
        i0 = max(ia - 1, 0) + int(over[0])
        sgn = 1.0 if r[i0] > 0 else -1.0
        ipk = i0
        while ipk + 1 < r.size and sgn * r[ipk + 1] > sgn * r[ipk]:
            ipk += 1
        s1 = i0
        while s1 > 0 and sgn * r[s1 - 1] >= FIT_LEVEL * sgn * r[ipk]:
            s1 -= 1
        s1 = min(max(g + s1, kd + 2), yd.size - 1)
        n = np.arange(s1 - w0 + 1, dtype=np.float64)
        basis = np.stack([_free_run(coef, np.eye(p)[j], n.size) for j in range(p)], axis=1)
        seg = yd[w0 : s1 + 1]
        grid = np.arange(1.0, n.size - 2.0, 0.05)
        rss = np.array([_joint_rss(basis, seg, n - t) for t in grid])
        k = int(np.argmin(rss))
        t0 = float(grid[k])
        curv = 0.0
        if 0 < k < grid.size - 1:
            den = rss[k - 1] - 2.0 * rss[k] + rss[k + 1]
            if den > 0:
                t0 += 0.5 * 0.05 * (rss[k - 1] - rss[k + 1]) / den
                curv = den / 0.05**2
        # 1-sigma of t0: RSS(t0) rises by 2 sigma^2 per ... (curvature of the RSS)
        sig2 = max(s2, float(rss[k]) / max(n.size - p - 3, 1))
        cap = float(n.size)
        err = float(np.sqrt(2.0 * sig2 / curv)) if curv > 0 else cap
        return w0 + t0, min(err, cap), 2 if err < cap else 6


def _free_run(coef, hist, n):
    """``n`` samples of the AR recursion ``v[k] = sum_j coef[j] v[k-j]`` after ``hist``
    (its last ``p`` samples, oldest first)."""
    p = coef.size - 1
    v = np.concatenate([np.asarray(hist, dtype=np.float64), np.zeros(n)])
    a = coef[1:][::-1]
    for k in range(p, p + n):
        v[k] = a @ v[k - p : k]
    return v[p:]


def _joint_rss(basis, seg, u):
    """Residual sum of squares of ``seg`` fitted by the tail ``basis`` plus the onset
    model ``H(u) (c1 u + c2 u^2)``."""
    h = np.where(u > 0, u, 0.0)
    x = np.column_stack([basis, h, h * h])
    coef, *_ = np.linalg.lstsq(x, seg, rcond=None)
    res = seg - x @ coef
    return float(res @ res)
