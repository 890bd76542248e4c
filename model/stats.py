"""Statistics of (V, eps) data: Eq. (10) scatter, running quantiles, asymmetric-Laplace fits.

Windows (seed paper Eq. (10)): a statistic "at V" uses every data point with
``|V - V_i| < dV`` (strict), ``dV = 0.01`` m/s by default as in the paper.
All window statistics sort the data by V once (O(n log n)) and sweep the windows
with two pointers in a numba kernel, so 10^6 points take well under a second.

Asymmetric Laplace maximum likelihood (derived here)
----------------------------------------------------
With the density of Eq. (47) in the parameters of :mod:`model.calibration`
(mode ``eps_max = m``, widths ``sigma_m`` below and ``sigma_p`` above the mode), the
log-likelihood of ``n`` samples is::

    l = -n ln(sigma_m + sigma_p) - n B / sigma_p - n A / sigma_m,
    A(m) = mean((m - x)_+),   B(m) = mean((x - m)_+).

For fixed ``m`` the stationary point is ``sigma_m = sqrt(A) (sqrt(A) + sqrt(B))``,
``sigma_p = sqrt(B) (sqrt(A) + sqrt(B))`` and the profile log-likelihood is
``l(m) = -n (2 ln(sqrt(A) + sqrt(B)) + 1)``. ``A`` and ``B`` are piecewise linear in
``m``, so ``sqrt(A) + sqrt(B)`` is concave between consecutive data points: its minimum
over ``m`` is at a data point. Evaluating it at every sorted point with prefix sums
gives the exact MLE in O(n log n) (O(n) on sorted data) -- no optimiser, no starting
values, no convergence failures. The mode is restricted to points with ``A > 0`` and
``B > 0`` (otherwise one width is 0 and the density degenerate); if the unrestricted
minimum lies at a sample edge the fit is flagged ``mode_at_edge``.

Mapping to :data:`scipy.stats.laplace_asymmetric` (same as
:func:`model.calibration.to_scipy`): ``loc = eps_max``, ``kappa = sqrt(sigma_m/sigma_p)``,
``scale = sqrt(sigma_m sigma_p)``; conversely ``sigma_p = scale/kappa`` and
``sigma_m = scale kappa``.

Bootstrap: nonparametric; each resample is turned into counts on the sorted sample (the
weighted MLE on sorted data needs no re-sort), percentile confidence
intervals and bootstrap standard errors. Goodness of fit per fit: the Kolmogorov-Smirnov
statistic and its nominal p-value (optimistic, since the parameters are fitted to the same
data), the Anderson-Darling statistic A^2 against the fitted CDF, and a binomial test of the
counts beyond the fitted 1 % and 99 % quantiles (a tail check).

References
----------
Seed paper Eqs. (3), (10), (47), (48).
S. Kotz, T. J. Kozubowski, K. Podgórski, The Laplace Distribution and Generalizations
(Birkhäuser 2001), Sec. 3.5 (maximum likelihood for the asymmetric Laplace law).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from numba import njit

from model.calibration import ald_cdf, ald_ppf_array
from model.errors import FitError, ParameterError

DV_DEFAULT_MPS = 0.01  # seed paper Eq. (10): window half-width delta V
MIN_SAMPLES = 20  # below this a per-bin fit is flagged "few_samples"
MIN_FIT_SAMPLES = 5  # below this no ALD fit is attempted (FitError)
GOF_ALPHA = 1e-3  # KS or tail p-value below this flags a fit "poor_gof"

__all__ = [
    "DV_DEFAULT_MPS",
    "ALDFit",
    "speed_grid",
    "sigma_r",
    "running_quantiles",
    "fit_ald",
    "fit_bins",
    "bin_edges",
    "scipy_params",
    "from_scipy_params",
]


# ---------------------------------------------------------------------------- input checks
def _clean_pair(V_mps, eps):
    try:
        V = np.asarray(V_mps, dtype=float).ravel()
        e = np.asarray(eps, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ParameterError("V_mps, eps: must be arrays of numbers") from None
    if V.shape != e.shape:
        raise ParameterError(f"V_mps and eps: need the same length, got {V.size} and {e.size}")
    if not (np.all(np.isfinite(V)) and np.all(np.isfinite(e))):
        raise ParameterError("V_mps, eps: contain NaN or inf; drop those rows first")
    if np.any(V < 0):
        raise ParameterError("V_mps: impact speeds must be >= 0")
    return V, e


def _positive(name, x):
    try:
        x = float(x)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: must be a number, got {x!r}") from None
    if not (math.isfinite(x) and x > 0):
        raise ParameterError(f"{name}: must be finite and > 0, got {x!r}")
    return x


def speed_grid(V_mps, *, step_mps=DV_DEFAULT_MPS):
    """Regular grid of speeds from min(V) to max(V) with spacing ``step_mps`` (m/s)."""
    V = np.asarray(V_mps, dtype=float)
    step = _positive("step_mps", step_mps)
    if V.size == 0:
        return np.empty(0)
    lo, hi = float(np.min(V)), float(np.max(V))
    n = int(math.floor((hi - lo) / step)) + 1
    if n > 10_000_000:
        raise ParameterError(f"step_mps: {step} m/s gives {n} grid points; use a coarser step")
    return lo + step * np.arange(n)


def _grid(V_sorted, V_grid, dV):
    if V_grid is None:
        return speed_grid(V_sorted, step_mps=dV)
    g = np.asarray(V_grid, dtype=float).ravel()
    if not np.all(np.isfinite(g)):
        raise ParameterError("V_grid: must be finite")
    return g


# ---------------------------------------------------------------------------- Eq. (10)
@njit(cache=True)
def _window_mean_std(Vs, es, q, dV):
    """Mean, population std and count of es over |Vs - q_j| < dV; Vs sorted, q sorted.

    Welford's add/remove updates on a sliding window, with an exact two-pass
    recomputation whenever the number of updates since the last one exceeds the window
    size (keeps the rounding error at the level of a direct computation; O(n + m)).
    """
    m = q.size
    n = Vs.size
    mean_out = np.full(m, np.nan)
    std_out = np.full(m, np.nan)
    cnt = np.zeros(m, dtype=np.int64)
    lo = 0
    hi = 0  # window is [lo, hi)
    k = 0
    mu = 0.0
    M2 = 0.0
    updates = 0
    for j in range(m):
        a = q[j] - dV
        b = q[j] + dV
        while lo < n and Vs[lo] <= a:  # leave the window on the left
            if lo < hi:
                x = es[lo]
                if k <= 1:
                    k, mu, M2 = 0, 0.0, 0.0
                else:
                    mu_old = mu
                    mu = (k * mu - x) / (k - 1)
                    M2 -= (x - mu_old) * (x - mu)
                    k -= 1
                updates += 1
            lo += 1
        if hi < lo:
            hi = lo
            k, mu, M2 = 0, 0.0, 0.0
        while hi < n and Vs[hi] < b:  # enter on the right
            x = es[hi]
            k += 1
            d = x - mu
            mu += d / k
            M2 += d * (x - mu)
            updates += 1
            hi += 1
        if updates > max(k, 32):  # exact two-pass recomputation bounds the rounding error
            s = 0.0
            for i in range(lo, hi):
                s += es[i]
            mu = s / k if k > 0 else 0.0
            M2 = 0.0
            for i in range(lo, hi):
                M2 += (es[i] - mu) ** 2
            updates = 0
        cnt[j] = k
        if k >= 1:
            mean_out[j] = mu
        if k >= 2:
            std_out[j] = math.sqrt(max(M2, 0.0) / k)
    return mean_out, std_out, cnt


def sigma_r(V_mps, eps, *, dV_mps=DV_DEFAULT_MPS, V_grid=None):
    """Standard deviation of eps in speed windows, seed paper Eq. (10).

    Parameters
    ----------
    V_mps : array_like, shape (n,)
        Impact speeds in m/s.
    eps : array_like, shape (n,)
        Coefficients of restitution.
    dV_mps : float
        Window half-width delta V in m/s (points with ``|V - V_i| < dV`` count).
    V_grid : array_like, shape (m,), optional
        Speeds at which to evaluate (any order; the data points themselves are a valid
        choice). Default: a grid from min to max V with spacing ``dV_mps``.

    Returns
    -------
    pandas.DataFrame
        Columns ``V_mps`` (the grid), ``n`` (points in the window), ``mean`` (the
        window mean, Eq. (10)) and ``sigma_r`` (population standard deviation, 1/n as in
        Eq. (10)). ``mean`` is NaN where ``n = 0`` and ``sigma_r`` where ``n < 2``.

    References
    ----------
    Seed paper Eq. (10).
    """
    V, e = _clean_pair(V_mps, eps)
    dV = _positive("dV_mps", dV_mps)
    order = np.argsort(V, kind="stable")
    Vs, es = V[order], e[order]
    g = _grid(Vs, V_grid, dV)
    gorder = np.argsort(g, kind="stable")
    mean_s, std_s, n_s = _window_mean_std(Vs, es, g[gorder], dV)
    mean, std, cnt = (np.empty_like(mean_s), np.empty_like(std_s), np.empty_like(n_s))
    mean[gorder], std[gorder], cnt[gorder] = mean_s, std_s, n_s
    return pd.DataFrame({"V_mps": g, "n": cnt, "mean": mean, "sigma_r": std})


@njit(cache=True)
def _window_quantiles(Vs, es, q, dV, probs):
    m = q.size
    n = Vs.size
    out = np.full((m, probs.size), np.nan)
    cnt = np.zeros(m, dtype=np.int64)
    lo = 0
    hi = 0
    for j in range(m):
        while lo < n and Vs[lo] <= q[j] - dV:
            lo += 1
        if hi < lo:
            hi = lo
        while hi < n and Vs[hi] < q[j] + dV:
            hi += 1
        k = hi - lo
        cnt[j] = k
        if k == 0:
            continue
        w = np.sort(es[lo:hi])
        for p in range(probs.size):  # numpy's default "linear" interpolation
            h = (k - 1) * probs[p]
            i0 = int(math.floor(h))
            i1 = min(i0 + 1, k - 1)
            out[j, p] = w[i0] + (h - i0) * (w[i1] - w[i0])
    return out, cnt


def running_quantiles(V_mps, eps, *, dV_mps=DV_DEFAULT_MPS, V_grid=None, probs=(0.05, 0.5, 0.95)):
    """Running median and quantiles of eps over speed windows ``|V - V_i| < dV``.

    Parameters
    ----------
    V_mps, eps : array_like, shape (n,)
        Impact speeds (m/s) and COR values.
    dV_mps : float
        Window half-width in m/s.
    V_grid : array_like, optional
        Evaluation speeds (default: min..max V in steps of ``dV_mps``).
    probs : sequence of float
        Probabilities in [0, 1] (numpy's "linear" quantile definition).

    Returns
    -------
    pandas.DataFrame
        ``V_mps``, ``n`` and one column per probability named ``q05``, ``q50``, ``q95``
        (``q`` + percent, two digits, more if needed); NaN where the window is empty.

    References
    ----------
    Seed paper Fig. 2 (top): median and 90 % band of eps(V).
    """
    V, e = _clean_pair(V_mps, eps)
    dV = _positive("dV_mps", dV_mps)
    p = np.asarray(probs, dtype=float).ravel()
    if p.size == 0 or not np.all((p >= 0) & (p <= 1)):
        raise ParameterError("probs: need probabilities in [0, 1]")
    order = np.argsort(V, kind="stable")
    Vs, es = V[order], e[order]
    g = _grid(Vs, V_grid, dV)
    gorder = np.argsort(g, kind="stable")
    qs, ns = _window_quantiles(Vs, es, g[gorder], dV, p)
    qv = np.empty_like(qs)
    cnt = np.empty_like(ns)
    qv[gorder], cnt[gorder] = qs, ns
    out = {"V_mps": g, "n": cnt}
    for i, pi in enumerate(p):
        out[_qname(pi)] = qv[:, i]
    return pd.DataFrame(out)


def _qname(p):
    pct = 100 * p
    return f"q{pct:02.0f}" if abs(pct - round(pct)) < 1e-9 else f"q{pct:g}"


# ---------------------------------------------------------------------------- ALD MLE
@njit(cache=True)
def _ald_mle_sorted(x, w):
    """Exact weighted ALD MLE on sorted ``x`` (weights ``w`` >= 0, integer counts or 1).

    Returns ``(k, A, B, edge)``: the index of the mode, the weighted means of the
    negative and positive parts about it, and 1 if the unrestricted minimum of
    ``sqrt(A) + sqrt(B)`` lay at a point with A = 0 or B = 0. ``k = -1``: no admissible mode.
    """
    n = x.size
    c = x[n // 2]  # centre: the prefix sums below then carry no large common offset
    N = 0.0
    X = 0.0
    for i in range(n):
        N += w[i]
        X += w[i] * (x[i] - c)
    Wk = 0.0  # sum of weights strictly before k
    Xk = 0.0
    best = np.inf
    kbest = -1
    best_any = np.inf
    edge = 0
    tol = 1e-12 * (abs(x[n - 1] - x[0]) + 1e-300)
    for k in range(n):
        wk = w[k]
        xk = x[k] - c
        if wk > 0:
            A = (Wk * xk - Xk) / N
            B = ((X - Xk - wk * xk) - (N - Wk - wk) * xk) / N
            A = max(A, 0.0)
            B = max(B, 0.0)
            Q = math.sqrt(A) + math.sqrt(B)
            interior = A > tol * 1e-3 and B > tol * 1e-3
            if Q < best_any:
                best_any = Q
                edge = 0 if interior else 1
            if interior and Q < best:
                best = Q
                kbest = k
        Wk += wk
        Xk += wk * xk
    if kbest < 0:
        return -1, 0.0, 0.0, edge
    if edge == 1 and best <= best_any * (1.0 + 1e-12):
        edge = 0
    # exact A, B at the chosen mode (direct sums, no prefix-sum cancellation)
    m = x[kbest]
    A = 0.0
    B = 0.0
    for i in range(n):
        d = x[i] - m
        if d < 0:
            A -= w[i] * d
        else:
            B += w[i] * d
    return kbest, A / N, B / N, edge


@njit(cache=True)
def _bootstrap_kernel(x, idx):
    """ALD MLE of each resample ``x[idx[b]]`` (x sorted): counts on the sorted sample, no sort."""
    nb, n = idx.shape
    out = np.full((nb, 3), np.nan)
    counts = np.zeros(x.size)
    for b in range(nb):
        counts[:] = 0.0
        for i in range(n):
            counts[idx[b, i]] += 1.0
        k, A, B, _ = _ald_mle_sorted(x, counts)
        if k >= 0 and A > 0 and B > 0:
            Q = math.sqrt(A) + math.sqrt(B)
            out[b, 0] = x[k]
            out[b, 1] = math.sqrt(A) * Q
            out[b, 2] = math.sqrt(B) * Q
    return out


@dataclass
class ALDFit:
    """Maximum-likelihood fit of the asymmetric Laplace distribution, Eq. (47).

    ``eps_max``, ``sigma_m``, ``sigma_p``: the MLE (never NaN; a fit that cannot be made
    raises :class:`FitError` instead). ``se`` and ``ci``: bootstrap standard errors and
    percentile confidence intervals per parameter (empty without bootstrap). ``flags``:
    warnings that do not prevent the fit (``few_samples``, ``mode_at_edge``,
    ``poor_gof``, ``ties``, ``bootstrap_failures``); ``status`` is ``"ok"`` when there
    are none, else ``"flagged"``.
    """

    eps_max: float
    sigma_m: float
    sigma_p: float
    n: int
    loglik: float
    flags: list[str] = field(default_factory=list)
    se: dict[str, float] = field(default_factory=dict)
    ci: dict[str, tuple[float, float]] = field(default_factory=dict)
    ci_level: float = 0.95
    n_boot: int = 0
    ks_stat: float = math.nan
    ks_pvalue: float = math.nan
    ad_stat: float = math.nan
    tail_pvalue: float = math.nan

    @property
    def status(self) -> str:
        return "ok" if not self.flags else "flagged"

    @property
    def mean(self) -> float:
        """Mean of the fitted ALD, Eq. (48): eps_max - sigma_m + sigma_p."""
        return self.eps_max - self.sigma_m + self.sigma_p

    @property
    def std(self) -> float:
        """Standard deviation of the fitted ALD, sqrt(sigma_m^2 + sigma_p^2)."""
        return math.hypot(self.sigma_m, self.sigma_p)

    def scipy_params(self) -> tuple[float, float, float]:
        """``(kappa, loc, scale)`` of :data:`scipy.stats.laplace_asymmetric`."""
        return scipy_params(eps_max=self.eps_max, sigma_m=self.sigma_m, sigma_p=self.sigma_p)

    def as_dict(self) -> dict:
        d = {
            "eps_max": self.eps_max,
            "sigma_m": self.sigma_m,
            "sigma_p": self.sigma_p,
            "n": self.n,
            "loglik": self.loglik,
            "status": self.status,
            "flags": ";".join(self.flags),
            "n_boot": self.n_boot,
            "ks_stat": self.ks_stat,
            "ks_pvalue": self.ks_pvalue,
            "ad_stat": self.ad_stat,
            "tail_pvalue": self.tail_pvalue,
        }
        for k in ("eps_max", "sigma_m", "sigma_p"):
            d[f"{k}_se"] = self.se.get(k, math.nan)
            lo, hi = self.ci.get(k, (math.nan, math.nan))
            d[f"{k}_lo"], d[f"{k}_hi"] = lo, hi
        return d


def scipy_params(*, eps_max, sigma_m, sigma_p):
    """``(kappa, loc, scale)`` of :data:`scipy.stats.laplace_asymmetric` for Eq. (47).

    ``kappa = sqrt(sigma_m/sigma_p)``, ``loc = eps_max``, ``scale = sqrt(sigma_m sigma_p)``
    (the mapping of :func:`model.calibration.to_scipy`).
    """
    return math.sqrt(sigma_m / sigma_p), float(eps_max), math.sqrt(sigma_m * sigma_p)


def from_scipy_params(kappa, loc, scale):
    """``(eps_max, sigma_m, sigma_p)`` from scipy's ``(kappa, loc, scale)``:
    ``sigma_m = scale kappa``, ``sigma_p = scale / kappa``."""
    return float(loc), float(scale * kappa), float(scale / kappa)


def fit_ald(eps, *, n_boot=0, rng=None, ci_level=0.95, gof=True, min_samples=MIN_SAMPLES):
    """Maximum-likelihood fit of the asymmetric Laplace distribution (Eq. (47)) to a sample.

    Parameters
    ----------
    eps : array_like, shape (n,)
        COR values (finite).
    n_boot : int
        Number of bootstrap resamples for standard errors and percentile CIs (0: none).
    rng : numpy.random.Generator, optional
        Required when ``n_boot > 0``.
    ci_level : float
        Confidence level of the percentile intervals.
    gof : bool
        Compute the goodness-of-fit figures (KS, Anderson-Darling, tail test).
    min_samples : int
        Fewer samples than this flag the fit ``few_samples``.

    Returns
    -------
    ALDFit

    Raises
    ------
    FitError
        Fewer than 5 samples, all values (nearly) equal, or no mode with data on both
        sides (e.g. all but one value tied).

    References
    ----------
    Seed paper Eqs. (3), (47); Kotz, Kozubowski & Podgórski (2001), Sec. 3.5.
    """
    try:
        x = np.sort(np.asarray(eps, dtype=float).ravel())
    except (TypeError, ValueError):
        raise FitError("eps: must be an array of numbers") from None
    n = x.size
    if n < MIN_FIT_SAMPLES:
        raise FitError(f"ALD fit needs at least {MIN_FIT_SAMPLES} values, got {n}")
    if not np.all(np.isfinite(x)):
        raise FitError("ALD fit: eps contains NaN or inf; drop those values first")
    if x[-1] - x[0] <= 1e-12 * max(abs(x[0]), abs(x[-1]), 1e-300):
        raise FitError(f"ALD fit: all {n} values are equal ({x[0]:.6g}); no spread to fit")
    k, A, B, edge = _ald_mle_sorted(x, np.ones(n))
    if k < 0 or not (A > 0 and B > 0):
        raise FitError(
            f"ALD fit: no mode with data on both sides among the {n} values "
            "(too many ties); need more distinct values"
        )
    Q = math.sqrt(A) + math.sqrt(B)
    fit = ALDFit(
        eps_max=float(x[k]),
        sigma_m=math.sqrt(A) * Q,
        sigma_p=math.sqrt(B) * Q,
        n=n,
        loglik=-n * (2.0 * math.log(Q) + 1.0),
        ci_level=ci_level,
    )
    if n < min_samples:
        fit.flags.append("few_samples")
    if edge:
        fit.flags.append("mode_at_edge")
    if np.unique(x).size < 0.5 * n:
        fit.flags.append("ties")
    if n_boot:
        _bootstrap(fit, x, int(n_boot), rng, ci_level)
    if gof:
        _gof(fit, x)
    return fit


def _bootstrap(fit, x, n_boot, rng, ci_level):
    if not isinstance(rng, np.random.Generator):
        raise ParameterError("rng: a numpy.random.Generator is required for the bootstrap")
    if n_boot < 2:
        raise ParameterError(f"n_boot: need >= 2 resamples, got {n_boot}")
    if not 0 < ci_level < 1:
        raise ParameterError(f"ci_level: must be in (0, 1), got {ci_level}")
    n = x.size
    res = np.empty((n_boot, 3))
    chunk = max(1, int(1e7 // max(n, 1)))  # bound the (chunk, n) index matrix to ~80 MB
    for s in range(0, n_boot, chunk):
        nb = min(chunk, n_boot - s)
        res[s : s + nb] = _bootstrap_kernel(x, rng.integers(0, n, size=(nb, n)))
    ok = np.all(np.isfinite(res), axis=1)
    nfail = int(n_boot - ok.sum())
    if nfail:
        fit.flags.append("bootstrap_failures")
    fit.n_boot = int(ok.sum())
    if fit.n_boot < 2:
        return
    res = res[ok]
    a = 0.5 * (1.0 - ci_level)
    for i, name in enumerate(("eps_max", "sigma_m", "sigma_p")):
        col = res[:, i]
        fit.se[name] = float(np.std(col, ddof=1))
        lo, hi = np.quantile(col, [a, 1.0 - a])
        fit.ci[name] = (float(lo), float(hi))


def _gof(fit, x):
    from scipy import stats

    n = x.size
    par = dict(eps_max=fit.eps_max, sigma_m=fit.sigma_m, sigma_p=fit.sigma_p)
    F = np.clip(ald_cdf(x, **par), 1e-300, 1 - 1e-16)
    i = np.arange(1, n + 1)
    d_plus = np.max(i / n - F)
    d_minus = np.max(F - (i - 1) / n)
    D = float(max(d_plus, d_minus))
    fit.ks_stat = D
    fit.ks_pvalue = float(stats.kstwo.sf(D, n))
    fit.ad_stat = float(-n - np.mean((2 * i - 1) * (np.log(F) + np.log1p(-F[::-1]))))
    lo_q, hi_q = ald_ppf_array(np.array([0.01, 0.99]), **par)
    n_lo = int(np.sum(x < lo_q))
    n_hi = int(np.sum(x > hi_q))
    p_lo = stats.binomtest(n_lo, n, 0.01).pvalue
    p_hi = stats.binomtest(n_hi, n, 0.01).pvalue
    fit.tail_pvalue = float(min(1.0, 2 * min(p_lo, p_hi)))  # Bonferroni over the two tails
    if fit.ks_pvalue < GOF_ALPHA or fit.tail_pvalue < GOF_ALPHA:
        fit.flags.append("poor_gof")


# ---------------------------------------------------------------------------- per-bin fits
def bin_edges(V_mps, bins):
    """Speed-bin edges: ``bins`` an int (equal widths over the data range) or increasing edges."""
    V = np.asarray(V_mps, dtype=float)
    if np.ndim(bins) == 0:
        try:
            nb = int(bins)
        except (TypeError, ValueError):
            raise ParameterError(f"bins: need a count or a list of edges, got {bins!r}") from None
        if nb < 1 or nb != bins:
            raise ParameterError(f"bins: need a positive integer count, got {bins!r}")
        if V.size == 0:
            raise FitError("no data to bin")
        lo, hi = float(V.min()), float(V.max())
        if hi <= lo:
            hi = lo + DV_DEFAULT_MPS
        return np.linspace(lo, hi, nb + 1)
    edges = np.asarray(bins, dtype=float).ravel()
    if edges.size < 2 or not np.all(np.isfinite(edges)) or np.any(np.diff(edges) <= 0):
        raise ParameterError("bins: edges must be >= 2 finite, strictly increasing speeds (m/s)")
    return edges


@dataclass
class BinFits:
    """Per-speed-bin ALD fits: ``table`` (one row per fitted bin) and ``skipped`` bins."""

    table: pd.DataFrame
    skipped: list[dict]
    edges: np.ndarray
    fits: list[ALDFit]
    V_nodes: list[np.ndarray]  # per fitted bin: its speed distribution (<= 256 quantiles)


def fit_bins(V_mps, eps, *, bins=12, n_boot=200, rng=None, ci_level=0.95, min_samples=MIN_SAMPLES):
    """Fit the asymmetric Laplace distribution in each speed bin.

    Parameters
    ----------
    V_mps, eps : array_like, shape (n,)
        Impact speeds (m/s) and COR values (finite).
    bins : int or array_like
        Number of equal-width bins over the data range, or the bin edges in m/s
        (bins are ``[lo, hi)``, the last one closed).
    n_boot : int
        Bootstrap resamples per bin (0: no errors; the smooth laws then cannot be weighted).
    rng : numpy.random.Generator
        For the bootstrap.
    ci_level : float
        Level of the percentile CIs.
    min_samples : int
        Bins with fewer points are fitted but flagged ``few_samples``; bins where no fit
        is possible (fewer than 5 values, all equal) are listed in ``skipped``.

    Returns
    -------
    BinFits
        ``table`` columns: ``V_lo, V_hi, V_mean, n, eps_max, sigma_m, sigma_p`` with
        ``*_se``, ``*_lo``, ``*_hi`` (bootstrap), ``mean``, ``mean_se`` (sample mean of
        eps and its standard error), ``std`` (sample), ``ks_stat, ks_pvalue, ad_stat,
        tail_pvalue, status, flags``. No parameter is NaN; the bootstrap columns are NaN
        only when ``n_boot = 0``.

    References
    ----------
    Seed paper Eq. (47) and Fig. 2 (bottom).
    """
    V, e = _clean_pair(V_mps, eps)
    if V.size == 0:
        raise FitError("no (V, eps) data to fit")
    edges = bin_edges(V, bins)
    idx = np.searchsorted(edges, V, side="right") - 1
    idx[V == edges[-1]] = edges.size - 2
    rows, skipped, fits, nodes = [], [], [], []
    for b in range(edges.size - 1):
        sel = idx == b
        x = e[sel]
        info = {"V_lo": float(edges[b]), "V_hi": float(edges[b + 1]), "n": int(x.size)}
        try:
            fit = fit_ald(x, n_boot=n_boot, rng=rng, ci_level=ci_level, min_samples=min_samples)
        except FitError as exc:
            skipped.append({**info, "reason": str(exc)})
            continue
        row = {**info, "V_mean": float(np.mean(V[sel]))}
        d = fit.as_dict()
        d.pop("n")
        row.update(d)
        row["mean"] = float(np.mean(x))
        row["std"] = float(np.std(x, ddof=1))
        row["mean_se"] = row["std"] / math.sqrt(x.size)
        rows.append(row)
        fits.append(fit)
        nodes.append(_speed_nodes(V[sel]))
    cols = [
        "V_lo",
        "V_hi",
        "V_mean",
        "n",
        "eps_max",
        "sigma_m",
        "sigma_p",
        "eps_max_se",
        "sigma_m_se",
        "sigma_p_se",
        "eps_max_lo",
        "eps_max_hi",
        "sigma_m_lo",
        "sigma_m_hi",
        "sigma_p_lo",
        "sigma_p_hi",
        "mean",
        "mean_se",
        "std",
        "loglik",
        "ks_stat",
        "ks_pvalue",
        "ad_stat",
        "tail_pvalue",
        "n_boot",
        "status",
        "flags",
    ]
    table = pd.DataFrame(rows, columns=cols)
    return BinFits(table=table, skipped=skipped, edges=edges, fits=fits, V_nodes=nodes)


N_NODES = 256  # speed quantiles per bin: bin averages of smooth laws to ~1e-6 relative


def _speed_nodes(V):
    """The bin's speeds, or its N_NODES mid-quantiles: averaging a smooth law over them
    gives the bin average over the data (midpoint rule in probability)."""
    if V.size <= N_NODES:
        return np.sort(V)
    return np.quantile(V, (np.arange(N_NODES) + 0.5) / N_NODES)
