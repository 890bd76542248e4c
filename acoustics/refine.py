"""Sub-sample refinement of the onset and the amplitude of each impact.

Stage 4 of the detection chain (:mod:`acoustics.characteristic` -> :mod:`acoustics.trigger`
-> :mod:`acoustics.changepoint` -> refinement):

- :func:`refine_onsets`: from a sample-level pick to the arrival time ``t0`` to a fraction
  of a sample, by the method chosen:

  ``"aic"`` (precise)
      The ring-down of the previous impact (if it is above the floor) is removed by a
      linear predictor (AR model of order ``lpc_order``, Levinson-Durbin, fitted on the
      ``lpc_window_s`` before the onset and run forward across it on its own
      predictions: a sum of damped modes is exactly linearly predictable). On the
      residual, the first half-wave of the new impact (its first lobe that exceeds both
      4 sigma of the noise and ``PRE_RING`` = 0.2 of the window's peak, to one sample
      past its extremum) is fitted by ``r(t) = H(t - t0) [c1 (t - t0) + c2 (t - t0)^2]``
      in least squares (:func:`acoustics.changepoint.onset_model_fit`), ``t0``
      continuous: a grid of 0.25 sample, then 0.05 sample around the best, then a
      parabola through the three best fine points. The model is linear in amplitude,
      so in the noise-free limit ``t0`` does not depend on the amplitude (a constant
      offset that depends on the waveform only cancels in the seed paper's Eq. (2)).
      Clipped samples end the fit.
      The error is the least-squares standard error of ``t0`` (Jacobian of the model)
      with the noise of the window before (the prediction-error power where a tail was
      removed) or the fit's residual variance RSS/(N - 3) if larger, capped at the fit
      window (flag ``pick_failed``).
  ``"threshold"`` (fast)
      No predictor and no fit: the time at which the high-passed signal first crosses
      half the height of the first extremum, linearly interpolated; error: noise RMS over
      the slope at the crossing.

- :func:`xcorr_delay`: relative timing of impacts against a template impact, the
  sub-sample maximum of their cross-correlation (detector method ``"xcorr"``).
- :func:`peak_amplitude`: the peak of the high-passed signal after each onset and
  whether the recording clips there.

References
----------
Seed paper Sec. 1 and Sec. 2.1 (errors of a few microseconds on tau are visible on
1 - eps), Eq. (2) (eps from three impact times).
J. Makhoul, "Linear prediction: a tutorial review", Proc. IEEE 63 (1975) 561-580.
"""

from __future__ import annotations

import numba
import numpy as np

from acoustics.changepoint import _fit_rss
from acoustics.linear_prediction import _autocorr, _levinson
from model.errors import ParameterError

__all__ = ["refine_onsets", "xcorr_delay", "peak_amplitude", "REFINE_METHODS", "FLAG_BITS"]

REFINE_METHODS = ("aic", "threshold")
FLAG_BITS = {"clipped": 1, "tail_removed": 2, "pick_failed": 4}
K_PRE_S = 2e-5  # 20 us: samples before the rise that the fit and the search look back
# The first lobe of an impact is the first that exceeds 4 sigma and this share of the
# window's peak. A soft onset (a contact of 0.1-0.5 ms driving several modes) can have a
# first lobe at 0.15-0.3 of a later peak; 0.3 (before) skipped it and fitted the later
# lobe, a whole lobe (100-300 us) late (benchmarks/REPORT.md, "Issues 9/10: timing on the
# stress set"). Below ~0.2 the lobe can be the ringing of a band limit before a sharp
# onset (a windowed sinc rings at up to 9 % of a jump, 2x margin): 0.1 was measured to
# pick that ringing in the error stage's sub-sample-shifted copies (tau_err_s 4x over-
# stated on the 44.1 kHz sample scenes).
PRE_RING = 0.2
# The guided pass's picks (acoustics.guided) keep 0.3: they are made in the residual of a
# loud ring-down, where 0.2 moved picks of a real recording by up to 0.8 ms and ended a
# drop's walk early (eepsmedia_pingpong.wav: 5 bounces lost); on the stress set their
# errors are the same with either (REPORT.md)
PRE_RING_GUIDED = 0.3


def refine_onsets(
    y: np.ndarray,
    onsets: np.ndarray,
    *,
    fs_Hz: float,
    noise_power: np.ndarray | float,
    x: np.ndarray | None = None,
    prev: np.ndarray | None = None,
    clip_level: float = 0.0,
    method: str = "aic",
    fit_window_s: float = 5e-4,
    lpc_order: int = 16,
    lpc_window_s: float = 3e-3,
    pre_ring: float = PRE_RING,
):
    """Sub-sample onsets of sample-level picks (the detector's picker).

    Parameters
    ----------
    y : ndarray, shape (n,)
        High-passed signal, unit ``U``.
    onsets : ndarray of int, shape (m,)
        Sample-level picks (:func:`acoustics.changepoint.aic_pick`), indices into ``y``.
    fs_Hz : float
        Sample rate in Hz (converts the windows below to samples).
    noise_power : ndarray, shape (m,), or float
        Noise power per sample at each pick, ``U^2``.
    x : ndarray, shape (n,), optional
        Raw signal of the same samples (for the clipping test; default ``y``).
    prev : ndarray of int, shape (m,), optional
        Per pick, the previous onset (the tail predictor is fitted after it, +4 samples);
        default: none before (-10**15).
    clip_level : float
        ``|x|`` at which the recording clips (0: none), unit of ``x``.
    method : {"aic", "threshold"}
        See the module docstring.
    fit_window_s : float
        Length after the pick searched for the first extremum, s (the detector's
        ``fwd_s``, 0.5 ms; at least 4 samples).
    lpc_order : int
        Order of the tail predictor (16: eight damped modes).
    lpc_window_s : float
        Fitting window of the tail predictor, s (3 ms; at least ``4 lpc_order`` samples).
    pre_ring : float
        The first lobe fitted is the first above 4 sigma and this share of the window's
        peak (:data:`PRE_RING`; the guided pass uses :data:`PRE_RING_GUIDED`).

    Returns
    -------
    t : ndarray, shape (m,)
        Onset, in samples (fractional index into ``y``).
    err : ndarray, shape (m,)
        Its 1-sigma noise error, samples.
    onset_amplitude : ndarray, shape (m,)
        Largest ``|residual|`` from the pick to the end of the window, ``U``.
    flag : ndarray of int64, shape (m,)
        Bits :data:`FLAG_BITS`: 1 clipped samples excluded, 2 tail predictor used,
        4 pick failed (error capped at the fit window, or no rise found).

    Examples
    --------
    A damped sine whose onset lies between two samples (at 200.3), picked at sample 201:

    >>> import numpy as np
    >>> u = np.clip(np.arange(400.0) - 200.3, 0.0, None)
    >>> y = np.exp(-u / 30) * np.sin(2 * np.pi * u / 60)
    >>> t, err, amp, flag = refine_onsets(y, [201], fs_Hz=48000.0, noise_power=1e-12)
    >>> round(float(t[0]), 1), int(flag[0])
    (200.3, 0)
    """
    if method not in REFINE_METHODS:
        raise ParameterError(f"unknown method {method!r}; choose one of {REFINE_METHODS}")
    if not np.isfinite(fs_Hz) or fs_Hz <= 0:
        raise ParameterError(f"fs_Hz must be > 0, got {fs_Hz!r}")
    y = np.ascontiguousarray(y, dtype=np.float64)
    ons = np.ascontiguousarray(onsets, dtype=np.int64)
    if ons.ndim != 1 or (ons.size and (ons.min() < 0 or ons.max() >= y.size)):
        raise ParameterError(f"onsets must be sample indices into y (0 .. {y.size - 1})")
    x = y if x is None else np.ascontiguousarray(x, dtype=np.float64)
    if x.shape != y.shape:
        raise ParameterError("x and y must have the same length")
    prev = np.full(ons.size, -(10**15)) if prev is None else prev
    prev = np.ascontiguousarray(prev, dtype=np.int64)
    floor = np.ascontiguousarray(np.broadcast_to(noise_power, ons.shape), dtype=np.float64)
    w_post = max(4, int(round(fit_window_s * fs_Hz)))
    k_pre = max(3, int(round(K_PRE_S * fs_Hz)))
    lpc_len = max(4 * lpc_order, int(round(lpc_window_s * fs_Hz)))
    t = np.empty(ons.size)
    err = np.empty(ons.size)
    amp0 = np.empty(ons.size)
    flag = np.zeros(ons.size, dtype=np.int64)
    _refine_kernel(
        y, x, ons, prev, floor, float(clip_level), REFINE_METHODS.index(method), w_post,
        k_pre, int(lpc_order), lpc_len, t, err, amp0, flag, float(pre_ring),
    )  # fmt: skip
    return t, err, amp0, flag


def xcorr_delay(
    y: np.ndarray,
    template: np.ndarray,
    starts: np.ndarray,
    *,
    noise_power: np.ndarray | float,
    half: int = 3,
):
    """Sub-sample delay of windows of ``y`` against a template, by cross-correlation.

    For each ``s = starts[j]`` the correlation ``c(l) = sum_m template[m] y[s + l + m]``
    is evaluated at integer lags ``l = -half .. half``; the largest is refined by a
    parabola through it and its neighbours. The error is the Cramer-Rao bound of a
    delay, ``sqrt(sigma^2 / (a^2 sum (diff template)^2))``, with ``a`` the amplitude
    relative to the template and ``sigma^2`` the noise power plus the mean squared
    mismatch to the scaled template.

    Parameters
    ----------
    y : ndarray, shape (n,)
        High-passed signal.
    template : ndarray, shape (M,)
        Template waveform (a clean impact's first millisecond).
    starts : ndarray of int, shape (m,)
        Where each window would start if aligned like the template (samples).
    noise_power : ndarray, shape (m,), or float
        Noise power per sample at each window.
    half : int
        Largest lag searched, samples.

    Returns
    -------
    delay : ndarray, shape (m,)
        Lag of the maximum, fractional samples (NaN where the lags leave ``y`` or the
        template is zero).
    err : ndarray, shape (m,)
        1-sigma error of the delay, samples (NaN also where the amplitude is <= 0).

    Examples
    --------
    >>> import numpy as np
    >>> n = np.arange(200.0)
    >>> pulse = lambda t0: np.exp(-0.5 * ((n - t0) / 3.0) ** 2)
    >>> d, e = xcorr_delay(pulse(101.0), pulse(100.0)[90:110], [90], noise_power=1e-6)
    >>> bool(abs(d[0] - 1.0) < 0.05)
    True
    """
    y = np.ascontiguousarray(y, dtype=np.float64)
    tmpl = np.ascontiguousarray(template, dtype=np.float64)
    starts = np.ascontiguousarray(starts, dtype=np.int64)
    sig2 = np.ascontiguousarray(np.broadcast_to(noise_power, starts.shape), dtype=np.float64)
    if half < 1:
        raise ParameterError(f"half must be >= 1 sample, got {half}")
    out_t = np.empty(starts.size)
    out_err = np.empty(starts.size)
    _xcorr_kernel(y, tmpl, starts.astype(np.float64), starts, int(half), sig2, out_t, out_err)
    return out_t, out_err


def peak_amplitude(
    y: np.ndarray,
    onsets: np.ndarray,
    *,
    n_samples: int,
    x: np.ndarray | None = None,
    clip_level: float = 0.0,
):
    """Peak ``|y|`` after each onset and whether the recording clips there.

    The window of onset ``j`` runs from ``onsets[j]`` (0 if negative) for ``n_samples``
    samples or to the next onset, whichever is first (at least one sample, inside ``y``).

    Parameters
    ----------
    y : ndarray, shape (n,)
        High-passed signal.
    onsets : ndarray of int, shape (m,)
        Sample indices, increasing.
    n_samples : int
        Window length (the detector's ``amplitude_window_s`` = 2 ms).
    x : ndarray, shape (n,), optional
        Raw signal for the clipping test (default ``y``).
    clip_level : float
        ``|x| >=`` this in the window is clipping (0: no test).

    Returns
    -------
    amplitude : ndarray, shape (m,)
        Peak ``|y|``, unit of ``y``.
    clipped : ndarray of int64, shape (m,)
        1 where a sample of ``x`` in the window reaches ``clip_level``, else 0.

    Examples
    --------
    >>> import numpy as np
    >>> y = np.array([0.0, 0.5, -2.0, 0.1, 3.0, 0.0])
    >>> amp, clipped = peak_amplitude(y, [1, 4], n_samples=10, clip_level=2.5)
    >>> amp.tolist(), clipped.tolist()
    ([2.0, 3.0], [0, 1])
    """
    y = np.ascontiguousarray(y, dtype=np.float64)
    x = y if x is None else np.ascontiguousarray(x, dtype=np.float64)
    if x.shape != y.shape:
        raise ParameterError("x and y must have the same length")
    ons = np.ascontiguousarray(onsets, dtype=np.int64)
    return _peak_kernel(y, x, ons, int(n_samples), float(clip_level))


# --------------------------------------------------------------------------- kernels


@numba.njit(cache=True)
def _xcorr_kernel(y, tmpl, t_in, starts, half, sig2, out_t, out_err):
    """Relative timing against a template by cross-correlation (see ``method="xcorr"``).

    ``starts[j]`` is the sample where impact j's window would start if it were aligned
    like the template; the normalised cross-correlation is evaluated at integer lags
    -half..half and the peak refined by a parabola. ``out_t[j]`` is the shift in samples
    (fractional) to add to the template's time offset; ``out_err[j]`` its 1-sigma error
    from the noise and the waveform mismatch (Cramer-Rao for a delay).
    """
    n = y.shape[0]
    M = tmpl.shape[0]
    tt = 0.0
    dd = 0.0
    for m in range(M):
        tt += tmpl[m] * tmpl[m]
        if m > 0:
            d = tmpl[m] - tmpl[m - 1]
            dd += d * d
    nl = 2 * half + 1
    c = np.empty(nl)
    for j in range(starts.shape[0]):
        s0 = starts[j]
        out_t[j] = np.nan
        out_err[j] = np.nan
        if s0 - half < 0 or s0 + half + M > n or tt <= 0.0:
            continue
        best = -1e300
        bl = 0
        for li in range(nl):
            acc = 0.0
            for m in range(M):
                acc += tmpl[m] * y[s0 + li - half + m]
            c[li] = acc
            if acc > best:
                best = acc
                bl = li
        delta = 0.0
        if 0 < bl < nl - 1:
            den = c[bl - 1] - 2.0 * c[bl] + c[bl + 1]
            if den < 0.0:
                delta = 0.5 * (c[bl - 1] - c[bl + 1]) / den
        out_t[j] = bl - half + delta
        a = best / tt  # amplitude relative to the template
        if a <= 0.0:
            continue
        res = 0.0
        for m in range(M):
            r = y[s0 + bl - half + m] - a * tmpl[m]
            res += r * r
        noise2 = sig2[j] + res / M  # noise plus mismatch per sample
        out_err[j] = np.sqrt(noise2 / (a * a * dd))


@numba.njit(cache=True)
def _peak_kernel(y, x, ons, na, clip):
    """Peak |y| from each onset to ``na`` samples later or the next onset; clipped flag."""
    n = y.shape[0]
    m = ons.shape[0]
    amp = np.zeros(m)
    clipped = np.zeros(m, dtype=np.int64)
    for j in range(m):
        a = ons[j] if ons[j] > 0 else 0
        b = a + na
        if j + 1 < m and ons[j + 1] < b:
            b = ons[j + 1]
        if b > n:
            b = n
        if b <= a:
            b = a + 1 if a + 1 <= n else n
        pk = 0.0
        cl = 0
        for i in range(a, b):
            v = abs(y[i])
            if v > pk:
                pk = v
            if clip > 0.0 and abs(x[i]) >= clip:
                cl = 1
        amp[j] = pk
        clipped[j] = cl
    return amp, clipped


@numba.njit(cache=True)
def _refine_kernel(
    y,
    x,
    onsets,
    prev,
    floor_s,
    clip_level,
    method,
    w_post,
    k_pre,
    lpc_order,
    lpc_len,
    out_t,
    out_err,
    out_amp,
    out_flag,
    pre_ring,
):
    """Sub-sample onset of each sample-level pick ``onsets[j]`` (see module docstring).

    method 0 = "aic" (tail predictor + onset fit), 1 = "threshold".
    out_flag bit 1: clipped samples excluded; bit 2: tail predictor used.
    """
    n = y.shape[0]
    p = lpc_order
    for j in range(onsets.shape[0]):
        na = onsets[j]
        sig2 = floor_s[j]
        flag = 0
        # --- window for the residual
        g0 = na - k_pre - 2
        if g0 < 1:
            g0 = 1
        e0 = na + w_post
        if e0 > n - 1:
            e0 = n - 1
        m = e0 - g0 + 1
        r = np.empty(m)
        for i in range(m):
            r[i] = y[g0 + i]
        pre_lo = g0 - lpc_len
        lim = prev[j] + 4
        if pre_lo < lim:
            pre_lo = lim
        if pre_lo < 0:
            pre_lo = 0
        npre = g0 - pre_lo
        if npre > 0:
            ss = 0.0
            for i in range(pre_lo, g0):
                ss += y[i] * y[i]
            pre_pow = ss / npre
        else:
            pre_pow = 0.0
        if method == 0 and npre >= 4 * p and pre_pow > 4.0 * sig2:
            # autocorrelation of the pre-window (autocorrelation method: stable predictor)
            ac = np.zeros(p + 1)
            _autocorr(y, pre_lo, g0, p, ac)
            a, perr = _levinson(ac, p)
            # run the predictor forward from the pre-window across the onset window
            hist = np.empty(p + m)
            for i in range(p):
                hist[i] = y[g0 - p + i]
            for i in range(m):
                pred = 0.0
                for q in range(1, p + 1):
                    pred += a[q] * hist[p + i - q]
                hist[p + i] = pred
                r[i] = y[g0 + i] - pred
            e1 = perr / npre
            if e1 > sig2:
                sig2 = e1
            flag |= 2
        elif npre > 8 and pre_pow > sig2:
            sig2 = pre_pow
        sig = np.sqrt(sig2)
        # --- first extremum of the impact
        ia = na - g0  # index of the AIC pick in r
        amax = 0.0
        for i in range(ia, m):
            v = abs(r[i])
            if v > amax:
                amax = v
        # the first lobe of the impact: above the noise (4 sigma) and PRE_RING of the
        # window's peak (its largest lobe may come later: a soft onset, a mode mix)
        thr = pre_ring * amax
        if thr < 4.0 * sig:
            thr = 4.0 * sig
        i0 = -1
        start = ia - k_pre
        if start < 0:
            start = 0
        for i in range(start, m):
            if abs(r[i]) >= thr:
                i0 = i
                break
        if i0 < 0:
            out_t[j] = na
            out_err[j] = 1.0 * k_pre
            out_amp[j] = amax
            out_flag[j] = flag | 4
            continue
        ipk = i0
        sgn = 1.0 if r[i0] > 0 else -1.0
        while ipk + 1 < m and sgn * r[ipk + 1] > sgn * r[ipk]:
            ipk += 1
        # clipped samples end the usable rise
        if clip_level > 0.0:
            for i in range(start, ipk + 1):
                if abs(x[g0 + i]) >= clip_level:
                    if i - 1 < ipk:
                        ipk = i - 1
                        flag |= 1
                    break
            if ipk < i0:
                ipk = i0
        out_amp[j] = amax
        if method == 1:
            # half-height crossing of the first extremum, linearly interpolated
            level = 0.5 * sgn * r[ipk]
            ic = ipk
            while ic > 0 and sgn * r[ic - 1] >= level:
                ic -= 1
            if ic == 0:
                out_t[j] = g0
                out_err[j] = 1.0
                out_flag[j] = flag | 4
                continue
            v0 = sgn * r[ic - 1]
            v1 = sgn * r[ic]
            frac = (level - v0) / (v1 - v0)
            out_t[j] = g0 + ic - 1 + frac
            slope = v1 - v0
            out_err[j] = sig / slope if slope > 0 else 1.0
            out_flag[j] = flag
            continue
        # --- fit start: back from the first threshold crossing to the noise, k_pre more
        s0 = i0
        while s0 > 0 and abs(r[s0 - 1]) > 2.0 * sig:
            s0 -= 1
        s0 -= k_pre
        if s0 < 0:
            s0 = 0
        # one sample past the first extremum: measured on hand-built bursts at 44.1 kHz this
        # halves the dependence of t0 on the sub-sample position (0.3 vs 2.8 us at 4 kHz)
        s1 = ipk + 1 if (flag & 1) == 0 else ipk
        if s1 > m - 1:
            s1 = m - 1
        if s1 - s0 < 3:
            s1 = s0 + 3
            if s1 > m - 1:
                s1 = m - 1
        # grid search of t0 in [s0 - 1, s1): step 0.25 sample, then 0.05 sample around the
        # best, then a parabola through the three best fine points
        lo_t = s0 - 1.0
        hi_t = float(s1)
        best = 1e300
        bt = lo_t
        nc = int((hi_t - lo_t) / 0.25) + 1
        for g in range(nc):
            t0 = lo_t + g * 0.25
            rss, c1, c2, vt = _fit_rss(r, s0, s1, t0, False)
            if rss < best:
                best = rss
                bt = t0
        step = 0.05
        f0 = bt - 0.3
        ng = 13
        rs = np.empty(ng)
        for g in range(ng):
            t0 = f0 + g * step
            rss, c1, c2, vt = _fit_rss(r, s0, s1, t0, False)
            rs[g] = rss
            if rss < best:
                best = rss
                bt = t0
        gi = int(round((bt - f0) / step))
        if 0 < gi < ng - 1 and abs(f0 + gi * step - bt) < 1e-9:
            den = rs[gi - 1] - 2.0 * rs[gi] + rs[gi + 1]
            if den > 0.0:
                bt = bt + 0.5 * step * (rs[gi - 1] - rs[gi + 1]) / den
        rss, c1, c2, vt = _fit_rss(r, s0, s1, bt, True)
        out_t[j] = g0 + bt
        # least-squares standard error of t0 with the residual variance s^2 = RSS/(N-3)
        # when it exceeds the noise (an onset the model does not fit is less well timed);
        # the sub-sample-position error is measured by acoustics.uncertainty
        npts = s1 - s0 + 1
        if npts > 3 and rss / (npts - 3) > sig2:
            sig2 = rss / (npts - 3)
        e = np.sqrt(sig2 * vt) if vt < 1e299 else 1e300
        cap = float(s1 - s0 + 1)  # never more uncertain than the fitted window
        if e > cap:
            e = cap
            flag |= 4
        out_err[j] = e
        out_flag[j] = flag
