"""Change points: where in a window the signal starts to be an impact.

Stage 3 of the detection chain (:mod:`acoustics.characteristic` -> :mod:`acoustics.trigger`
-> change point -> :mod:`acoustics.refine`):

- :func:`aic_pick`: the sample-level onset, the minimum of Maeda's AIC of a window split
  in two stationary Gaussian parts (quiet before, impact after).
- :func:`onset_model_fit`: the continuous change point of the onset model
  ``r(t) = H(t - t0) [c1 (t - t0) + c2 (t - t0)^2]``: its least-squares fit for a given
  ``t0``, the residual sum of squares the sub-sample picker minimises over ``t0``
  (:func:`acoustics.refine.refine_onsets`) and the Gauss-Newton variance of ``t0``.

References
----------
H. Maeda, "A method for reading and checking phase times in auto-processing system of
seismic wave data", Zisin 38 (1985) 365-379 (AIC picker without AR fitting).
"""

from __future__ import annotations

import numba
import numpy as np

from model.errors import ParameterError

__all__ = ["aic_pick", "onset_model_fit"]


def aic_pick(y: np.ndarray, lo: int = 0, hi: int | None = None) -> int:
    """Sample-level onset: the minimum of Maeda's AIC over the window ``y[lo:hi]``.

    With ``N = hi - lo`` samples and ``k`` of them before the split (``2 <= k <= N - 3``),

        AIC(k) = k log var(y[lo:lo+k]) + (N - k - 1) log var(y[lo+k:hi]),

    Maeda's (1985) formula (ObsPy's ``aic_simple``), the ``- 1`` counting the samples
    after the split as in the paper's 1-based ``x[k+1..N]``; variances are the biased
    ones (division by the number of samples, from running sums), a variance <= 0 is
    taken as 1e-300. The first minimum wins.

    Parameters
    ----------
    y : ndarray, shape (n,)
        Signal (high-passed, or a prediction error).
    lo, hi : int
        The window, sample indices into ``y`` (default: all of ``y``).

    Returns
    -------
    int
        Index into ``y`` of the first sample after the change, ``lo + k``; the window's
        middle ``lo + N // 2`` when ``N < 5`` (no split to test).

    References
    ----------
    Maeda (1985); seed paper Sec. 2.1 (impact times).

    Examples
    --------
    Noise whose standard deviation jumps tenfold at sample 137:

    >>> import numpy as np
    >>> rng = np.random.default_rng(1)
    >>> y = np.concatenate([rng.normal(0, 0.1, 137), rng.normal(0, 1.0, 90)])
    >>> aic_pick(y)
    137
    """
    y = np.ascontiguousarray(y, dtype=np.float64)
    hi = y.size if hi is None else int(hi)
    if not 0 <= lo <= hi <= y.size:
        raise ParameterError(f"need 0 <= lo <= hi <= {y.size}, got lo={lo}, hi={hi}")
    return int(_aic_kernel(y, int(lo), hi))


def onset_model_fit(r: np.ndarray, s0: int, s1: int, t0: float, *, variance: bool = False):
    """Fit the onset model with its change point at ``t0`` by least squares.

    Fits ``m(n) = H(u) (c1 u + c2 u^2)``, ``u = n - t0`` (``H``: 1 for ``u > 0``, else 0)
    to ``r[s0..s1]`` (both ends included) by solving the 2 x 2 normal equations (only
    ``c1`` when they are singular to 1e-12: fewer than two samples after ``t0``).

    Parameters
    ----------
    r : ndarray, shape (n,)
        Signal (the residual of the tail predictor), unit ``U``.
    s0, s1 : int
        First and last sample of the fit.
    t0 : float
        Change point, in samples (fractional index into ``r``).
    variance : bool
        Also compute the variance of ``t0``.

    Returns
    -------
    rss : float
        Residual sum of squares, ``U^2`` (``sum r^2`` when no sample is after ``t0``).
    c1, c2 : float
        Coefficients (``U``/sample, ``U``/sample^2); 0 when no sample is after ``t0``.
    var_t0 : float
        Gauss-Newton variance of ``t0`` per unit noise variance, in samples^2 per ``U^2``
        (``[(J^T J)^-1]_00`` with ``J`` the Jacobian in ``(t0, c1, c2)``; 1e300 when
        singular); 0 unless ``variance``.

    Examples
    --------
    A ramp starting at 10.25 is fitted exactly at the true change point:

    >>> import numpy as np
    >>> n = np.arange(20.0)
    >>> r = np.where(n > 10.25, 2.0 * (n - 10.25), 0.0)
    >>> rss, c1, c2, _ = onset_model_fit(r, 5, 19, 10.25)
    >>> bool(rss < 1e-20), round(c1, 9), round(c2, 9)
    (True, 2.0, 0.0)
    """
    r = np.ascontiguousarray(r, dtype=np.float64)
    if not 0 <= s0 <= s1 < r.size:
        raise ParameterError(f"need 0 <= s0 <= s1 < {r.size}, got s0={s0}, s1={s1}")
    return _fit_rss(r, int(s0), int(s1), float(t0), bool(variance))


# --------------------------------------------------------------------------- kernels


@numba.njit(cache=True)
def _aic_kernel(y, lo, hi):
    """Index in [lo, hi) minimising Maeda's AIC: k log var(y[lo:lo+k]) + (N-k-1) log
    var(y[lo+k:hi]), N = hi - lo (see :func:`aic_pick`)."""
    n = hi - lo
    c1 = np.zeros(n + 1)
    c2 = np.zeros(n + 1)
    for i in range(n):
        v = y[lo + i]
        c1[i + 1] = c1[i] + v
        c2[i + 1] = c2[i] + v * v
    best = 1e300
    arg = lo + n // 2
    for k in range(2, n - 2):
        m1 = c1[k] / k
        v1 = c2[k] / k - m1 * m1
        m2 = (c1[n] - c1[k]) / (n - k)
        v2 = (c2[n] - c2[k]) / (n - k) - m2 * m2
        if v1 <= 0.0:
            v1 = 1e-300
        if v2 <= 0.0:
            v2 = 1e-300
        a = k * np.log(v1) + (n - k - 1) * np.log(v2)
        if a < best:
            best = a
            arg = lo + k
    return arg


@numba.njit(cache=True)
def _fit_rss(r, s0, s1, t0, want_jac):
    """Least-squares fit of H(u)(c1 u + c2 u^2), u = n - t0, to r[s0:s1+1]."""
    s11 = 0.0
    s12 = 0.0
    s22 = 0.0
    b1 = 0.0
    b2 = 0.0
    rr = 0.0
    for n in range(s0, s1 + 1):
        v = r[n]
        rr += v * v
        u = n - t0
        if u > 0.0:
            u2 = u * u
            s11 += u2
            s12 += u2 * u
            s22 += u2 * u2
            b1 += u * v
            b2 += u2 * v
    det = s11 * s22 - s12 * s12
    if s11 <= 0.0:
        return rr, 0.0, 0.0, 0.0
    if det <= 1e-12 * s11 * s22:
        c1 = b1 / s11
        c2 = 0.0
    else:
        c1 = (s22 * b1 - s12 * b2) / det
        c2 = (s11 * b2 - s12 * b1) / det
    rss = 0.0
    for n in range(s0, s1 + 1):
        u = n - t0
        m = 0.0
        if u > 0.0:
            m = c1 * u + c2 * u * u
        d = r[n] - m
        rss += d * d
    var_t0 = 0.0
    if want_jac:
        # Gauss-Newton covariance (per unit noise variance) of (t0, c1, c2).
        j00 = 0.0
        j01 = 0.0
        j02 = 0.0
        for n in range(s0, s1 + 1):
            u = n - t0
            if u > 0.0:
                g = -(c1 + 2.0 * c2 * u)
                j00 += g * g
                j01 += g * u
                j02 += g * u * u
        # Schur complement of the (c1, c2) block
        if det > 1e-12 * s11 * s22:
            i11 = s22 / det
            i12 = -s12 / det
            i22 = s11 / det
            sch = j00 - (j01 * (i11 * j01 + i12 * j02) + j02 * (i12 * j01 + i22 * j02))
        else:
            sch = j00 - j01 * j01 / s11
        if sch > 0.0:
            var_t0 = 1.0 / sch
        else:
            var_t0 = 1e300
    return rss, c1, c2, var_t0
