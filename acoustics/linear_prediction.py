"""Linear prediction (autoregressive models) of a sampled signal.

A ring-down is a sum of damped modes, ``y[n] = sum_m A_m exp(-n/tau_m) cos(w_m n + phi_m)``,
and such a sum is *exactly* linearly predictable: with 2 coefficients per mode,

    y[n] = sum_{j=1..p} a_j y[n - j].

The detector uses this twice: the in-tail trigger watches the one-step prediction error
of an AR(4) model (:func:`acoustics.characteristic.prediction_error_power`: a new onset is
not predictable, the tail is), and the sub-sample picker removes the previous impact's
ring-down by running an AR(16) model forward across the onset
(:func:`acoustics.refine.refine_onsets`). The coefficients come from the *autocorrelation
method*: the autocorrelation of the window (:func:`autocorrelation`), then the
Levinson-Durbin recursion (:func:`levinson`), which solves the Toeplitz normal equations
in O(p^2) and always gives a stable (minimum-phase) predictor.

References
----------
J. Makhoul, "Linear prediction: a tutorial review", Proc. IEEE 63 (1975) 561-580
(Eqs. (12)-(14): autocorrelation method; Eq. (38): Levinson-Durbin recursion).
"""

from __future__ import annotations

import numba
import numpy as np

from model.errors import ParameterError

__all__ = ["autocorrelation", "levinson", "prediction_errors"]


def autocorrelation(y: np.ndarray, order: int, *, lo: int = 0, hi: int | None = None):
    """Autocorrelation ``r[lag] = sum_{i = lo + lag}^{hi - 1} y[i] y[i - lag]`` of a window.

    The sums of the autocorrelation method (no division by the length, no window
    function): the window ``y[lo:hi]`` is taken as zero outside.

    Parameters
    ----------
    y : ndarray, shape (n,)
        Signal (any unit ``U``).
    order : int
        Largest lag ``p`` (>= 0).
    lo, hi : int
        The window, sample indices into ``y`` (default: all of ``y``).

    Returns
    -------
    r : ndarray, shape (order + 1,)
        ``r[0] .. r[p]``, in ``U^2``.

    Examples
    --------
    >>> import numpy as np
    >>> autocorrelation(np.array([1.0, 2.0, 3.0]), 2)
    array([14.,  8.,  3.])
    """
    y = np.ascontiguousarray(y, dtype=np.float64)
    hi = y.size if hi is None else int(hi)
    lo = int(lo)
    if order < 0 or not 0 <= lo <= hi <= y.size:
        raise ParameterError(f"need order >= 0 and 0 <= lo <= hi <= {y.size}")
    ac = np.zeros(int(order) + 1)
    if order == 4:  # the in-tail trigger's order: unrolled (the same values)
        _autocorr4(y, lo, hi, ac)
    else:
        _autocorr(y, lo, hi, int(order), ac)
    return ac


def levinson(r: np.ndarray, order: int | None = None):
    """AR coefficients from an autocorrelation by the Levinson-Durbin recursion.

    Solves the normal equations ``sum_j a_j r[|i - j|] = r[i]``, i = 1..p, of the
    predictor ``y[n] ~ sum_{j=1..p} a_j y[n - j]`` (Makhoul 1975, Eq. (38)).

    Parameters
    ----------
    r : ndarray, shape (>= order + 1,)
        Autocorrelation ``r[0..p]`` (:func:`autocorrelation`), in ``U^2``.
    order : int, optional
        Model order ``p`` (default ``len(r) - 1``).

    Returns
    -------
    a : ndarray, shape (order + 1,)
        ``a[0] = 0`` and the coefficients ``a[1..p]`` (dimensionless). All zero when
        ``r[0] <= 0`` (a silent window).
    err : float
        Prediction-error energy ``r[0] prod_i (1 - k_i^2)`` in ``U^2`` (the sum of the
        squared errors over the zero-padded window); 0 for a silent window, 1e-300 where
        the recursion meets a singular matrix (``|k_i| >= 1``: it stops there, the
        remaining coefficients stay 0).

    Examples
    --------
    An AR(1) process ``y[n] = 0.9 y[n-1]`` has ``r[1] / r[0] = 0.9``:

    >>> import numpy as np
    >>> a, err = levinson(np.array([1.0, 0.9]))
    >>> float(a[1]), round(err, 12)
    (0.9, 0.19)
    """
    r = np.ascontiguousarray(r, dtype=np.float64)
    p = r.size - 1 if order is None else int(order)
    if not 1 <= p <= r.size - 1:
        raise ParameterError(f"order must be in 1..{r.size - 1} for {r.size} lags, got {p}")
    return _levinson(r, p)


def prediction_errors(y: np.ndarray, a: np.ndarray, *, lo: int, hi: int) -> np.ndarray:
    """One-step prediction errors ``e[n] = y[n] - sum_j a_j y[n - j]`` for n in [lo, hi).

    Parameters
    ----------
    y : ndarray, shape (n,)
        Signal.
    a : ndarray, shape (p + 1,)
        Predictor from :func:`levinson` (``a[0]`` is ignored).
    lo, hi : int
        Samples predicted; ``lo >= p`` (the predictor needs ``p`` past samples).

    Returns
    -------
    e : ndarray, shape (hi - lo,)
        Errors, in the unit of ``y``.

    Examples
    --------
    A damped cosine ``r^n cos(w n)`` is predicted exactly by the AR(2) model
    ``a = (2 r cos w, -r^2)`` (one damped mode, two coefficients):

    >>> import numpy as np
    >>> n = np.arange(200)
    >>> r, w = np.exp(-1 / 50), 0.3
    >>> y = r**n * np.cos(w * n)
    >>> e = prediction_errors(y, np.array([0.0, 2 * r * np.cos(w), -r * r]), lo=2, hi=200)
    >>> bool(np.abs(e).max() < 1e-14)
    True
    """
    y = np.ascontiguousarray(y, dtype=np.float64)
    a = np.ascontiguousarray(a, dtype=np.float64)
    p = a.size - 1
    if not p <= lo <= hi <= y.size:
        raise ParameterError(f"need {p} <= lo <= hi <= {y.size}, got lo={lo}, hi={hi}")
    e = np.empty(hi - lo)
    _errors(y, a, lo, hi, e)
    return e


# --------------------------------------------------------------------------- kernels


@numba.njit(cache=True)
def _autocorr(y, s0, s1, p, ac):
    """``ac[lag] = sum(y[i] * y[i - lag] for i in s0 + lag .. s1 - 1)``, lag 0..p.

    Four lags per pass over the window (four independent sums, each in the order of
    one sum per lag: the same values, in a quarter of the dependent additions).
    """
    for l0 in range(0, p + 1, 4):
        nl = min(4, p + 1 - l0)
        c0 = 0.0
        c1 = 0.0
        c2 = 0.0
        c3 = 0.0
        # lag l0 + q starts at sample s0 + l0 + q: the first three samples of the block
        # feed only the lags that have started
        i = s0 + l0
        for q in range(3):
            if i >= s1:
                break
            yi = y[i]
            c0 += yi * y[i - l0]
            if q >= 1 and nl > 1:
                c1 += yi * y[i - l0 - 1]
            if q >= 2 and nl > 2:
                c2 += yi * y[i - l0 - 2]
            i += 1
        if nl == 4:
            for i in range(s0 + l0 + 3, s1):
                yi = y[i]
                c0 += yi * y[i - l0]
                c1 += yi * y[i - l0 - 1]
                c2 += yi * y[i - l0 - 2]
                c3 += yi * y[i - l0 - 3]
        else:
            for i in range(s0 + l0 + 3, s1):
                yi = y[i]
                c0 += yi * y[i - l0]
                if nl > 1:
                    c1 += yi * y[i - l0 - 1]
                if nl > 2:
                    c2 += yi * y[i - l0 - 2]
        ac[l0] = c0
        if nl > 1:
            ac[l0 + 1] = c1
        if nl > 2:
            ac[l0 + 2] = c2
        if nl > 3:
            ac[l0 + 3] = c3


@numba.njit(cache=True)
def _autocorr4(y, s0, s1, ac):
    """:func:`_autocorr` for p = 4: the five sums run interleaved in one pass.

    Independent chains, each summed in the same order as one sum after the other: the
    same values.
    """
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    c3 = 0.0
    c4 = 0.0
    for i in range(s0, s1):
        yi = y[i]
        c0 += yi * yi
        if i >= s0 + 1:
            c1 += yi * y[i - 1]
        if i >= s0 + 2:
            c2 += yi * y[i - 2]
        if i >= s0 + 3:
            c3 += yi * y[i - 3]
        if i >= s0 + 4:
            c4 += yi * y[i - 4]
    ac[0] = c0
    ac[1] = c1
    ac[2] = c2
    ac[3] = c3
    ac[4] = c4


@numba.njit(cache=True)
def _levinson(r, p):
    """AR coefficients a[1..p] (x[n] ~ sum a_j x[n-j]) and the prediction-error power."""
    a = np.zeros(p + 1)
    err = r[0]
    if err <= 0.0:
        return a, 0.0
    for i in range(1, p + 1):
        acc = r[i]
        for j in range(1, i):
            acc -= a[j] * r[i - j]
        k = acc / err
        # a[j] - k a[i - j] for j = 1 .. i - 1, in place: j and i - j updated together
        # from their old values (the same operations as through a copy)
        for j in range(1, i // 2 + 1):
            aj = a[j]
            ai = a[i - j]
            if j == i - j:
                a[j] = aj - k * ai
            else:
                a[j] = aj - k * ai
                a[i - j] = ai - k * aj
        a[i] = k
        err *= 1.0 - k * k
        if err <= 0.0:
            err = 1e-300
            break
    return a, err


@numba.njit(cache=True)
def _errors(y, a, lo, hi, e):
    p = a.shape[0] - 1
    for n in range(lo, hi):
        pred = 0.0
        for q in range(1, p + 1):
            pred += a[q] * y[n - q]
        e[n - lo] = y[n] - pred


@numba.njit(cache=True)
def _hop_error(y, n0, n1, a, a_prev, p):
    """Squared AR(p) prediction errors of y[n0:n1] with predictors ``a`` and ``a_prev``.

    Returns (sum, max, argmax) for ``a``, then the same for ``a_prev``.
    """
    acc = 0.0
    acc_p = 0.0
    sv = 0.0
    sn = n0
    sv_p = 0.0
    sn_p = n0
    for n in range(n0, n1):
        pred = 0.0
        pred_p = 0.0
        for q in range(1, p + 1):
            pred += a[q] * y[n - q]
            pred_p += a_prev[q] * y[n - q]
        e = y[n] - pred
        e = e * e
        acc += e
        if e > sv:
            sv = e
            sn = n
        ep = y[n] - pred_p
        ep = ep * ep
        acc_p += ep
        if ep > sv_p:
            sv_p = ep
            sn_p = n
    return acc, sv, sn, acc_p, sv_p, sn_p


@numba.njit(cache=True)
def _hop_error4(y, n0, n1, a, a_prev):
    """:func:`_hop_error` for p = 4 with the coefficients and past samples in registers."""
    a1, a2, a3, a4 = a[1], a[2], a[3], a[4]
    b1, b2, b3, b4 = a_prev[1], a_prev[2], a_prev[3], a_prev[4]
    y1, y2, y3, y4 = y[n0 - 1], y[n0 - 2], y[n0 - 3], y[n0 - 4]
    acc = 0.0
    acc_p = 0.0
    sv = 0.0
    sn = n0
    sv_p = 0.0
    sn_p = n0
    for n in range(n0, n1):
        y0 = y[n]
        pred = 0.0 + a1 * y1  # not folded: 0.0 + x differs from x for x = -0.0
        pred = pred + a2 * y2
        pred = pred + a3 * y3
        pred = pred + a4 * y4
        pred_p = 0.0 + b1 * y1
        pred_p = pred_p + b2 * y2
        pred_p = pred_p + b3 * y3
        pred_p = pred_p + b4 * y4
        e = y0 - pred
        e = e * e
        acc += e
        gt = e > sv  # running maximum without branches (selects)
        sn = n if gt else sn
        sv = e if gt else sv
        ep = y0 - pred_p
        ep = ep * ep
        acc_p += ep
        gt = ep > sv_p
        sn_p = n if gt else sn_p
        sv_p = ep if gt else sv_p
        y4 = y3
        y3 = y2
        y2 = y1
        y1 = y0
    return acc, sv, sn, acc_p, sv_p, sn_p
