"""The asymmetric Laplace distribution (ALD) of the COR of one impact (seed paper Eq. (47)).

Everything about the one distribution in one place: its density (:func:`ald_pdf`),
distribution function (:func:`ald_cdf`, Eq. (53)), inverse (:func:`ald_ppf_array`, and the
njit scalar :func:`ald_ppf` the DSMC kernel calls, Eq. (54)), random draws
(:func:`ald_sample`), moments (:func:`ald_moments`, Eq. (48)), the mapping to
:data:`scipy.stats.laplace_asymmetric` (:func:`to_scipy`, :func:`scipy_params`,
:func:`from_scipy_params`) and the exact maximum-likelihood fit with bootstrap errors and
goodness of fit (:func:`fit_ald`, :class:`ALDFit`). How its three parameters depend on the
impact speed (the calibration) is :mod:`model.calibration`; per-bin fits over V are
:func:`model.stats.fit_bins`.

Density (Eq. (47), re-derived in the parameters used here)
----------------------------------------------------------
::

    p(t) = exp(-(t - eps_max)/sigma_p) / (sigma_m + sigma_p)   for t >= eps_max
           exp( (t - eps_max)/sigma_m) / (sigma_m + sigma_p)   for t <  eps_max

Normalised: the two sides carry masses ``p0 = sigma_m/(sigma_m+sigma_p)`` (below the mode)
and ``1 - p0``. Mean ``eps_max + sigma_p - sigma_m`` (Eq. (48)); variance
``sigma_m^2 + sigma_p^2`` (from ``E[(t-eps_max)^2] = 2 (sigma_p^3 + sigma_m^3)/(sigma_m+sigma_p)``).
CDF (Eq. (53))::

    F(t) = p0 exp((t - eps_max)/sigma_m)                 for t <  eps_max
    F(t) = 1 - (1 - p0) exp(-(t - eps_max)/sigma_p)      for t >= eps_max

and its inverse (Eq. (54), garbled in the paper's text, re-derived)::

    F^-1(u) = eps_max + sigma_m (ln u - ln p0)           for u <  p0   (not ln(u/p0): subnormal u)
    F^-1(u) = eps_max - sigma_p ln((1 - u)/(1 - p0))     for u >= p0

``u`` is clipped to ``[tiny, 1 - 2^-53]`` (``tiny`` = the smallest positive double, both
ends are :func:`numpy.nextafter` of 0 and 1), so ``u -> 0`` gives the finite value
``eps_max - 744.4 sigma_m`` and ``u -> 1`` gives ``eps_max + 36.7 sigma_p``, never inf.
The upper branch uses ``log1p(-u)`` for ``ln(1 - u)``.

Mapping to :data:`scipy.stats.laplace_asymmetric` (derived): scipy's density is
``exp(-kappa x)/(kappa + 1/kappa)`` for ``x >= 0`` and ``exp(x/kappa)/(kappa + 1/kappa)``
for ``x < 0``, with ``x = (t - loc)/scale`` and a factor ``1/scale``. Matching exponents:
``sigma_p = scale/kappa``, ``sigma_m = kappa scale``, so ``loc = eps_max``,
``kappa = sqrt(sigma_m/sigma_p)``, ``scale = sqrt(sigma_m sigma_p)``; the normalisation
``1/(scale (kappa + 1/kappa)) = 1/(sigma_m + sigma_p)`` then agrees as well.


Maximum likelihood (derived here)
---------------------------------
With the density of Eq. (47) in the parameters above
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

Conversely to the mapping above, ``sigma_p = scale/kappa`` and ``sigma_m = scale kappa``
(:func:`from_scipy_params`).

Bootstrap: nonparametric; each resample is turned into counts on the sorted sample (the
weighted MLE on sorted data needs no re-sort), percentile confidence
intervals and bootstrap standard errors. Goodness of fit per fit: the Kolmogorov-Smirnov
statistic and its nominal p-value (optimistic, since the parameters are fitted to the same
data), the Anderson-Darling statistic A^2 against the fitted CDF, and a binomial test of the
counts beyond the fitted 1 % and 99 % quantiles (a tail check).

References
----------
Seed paper (Gunkelmann et al.), Eqs. (3), (47), (48), (53), (54).
S. Kotz, T. J. Kozubowski, K. Podgórski, The Laplace Distribution and Generalizations
(Birkhäuser 2001), Sec. 3.5 (maximum likelihood for the asymmetric Laplace law).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from model.errors import FitError, ParameterError

MIN_SAMPLES = 20  # below this a per-bin fit is flagged "few_samples"
MIN_FIT_SAMPLES = 5  # below this no ALD fit is attempted (FitError)
GOF_ALPHA = 1e-3  # KS or tail p-value below this flags a fit "poor_gof"

_U_LO = float(np.nextafter(0.0, 1.0))  # smallest positive double: ppf(0) stays finite
_U_HI = float(np.nextafter(1.0, 0.0))  # 1 - 2^-53: ppf(1) stays finite

__all__ = [
    "ALDFit",
    "ald_cdf",
    "ald_moments",
    "ald_pdf",
    "ald_ppf",
    "ald_ppf_array",
    "ald_sample",
    "fit_ald",
    "from_scipy_params",
    "scipy_params",
    "to_scipy",
]


# ---------------------------------------------------------------------- the distribution
def _valid_ald(eps_max, sigma_m, sigma_p):
    e = np.asarray(eps_max, dtype=float)
    sm = np.asarray(sigma_m, dtype=float)
    sp = np.asarray(sigma_p, dtype=float)
    if not np.all(np.isfinite(e)):
        raise ParameterError("eps_max: must be finite")
    for name, s in (("sigma_m", sm), ("sigma_p", sp)):
        if not np.all(np.isfinite(s) & (s > 0)):
            raise ParameterError(f"{name}: ALD widths must be finite and > 0, got {s!r}")
    return e, sm, sp


def _valid_x(name, x):
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: must be numbers, got {x!r}") from None
    if np.isnan(a).any():
        raise ParameterError(f"{name}: contains NaN")
    return a


def _out(a):
    return float(a) if np.ndim(a) == 0 else a


def ald_pdf(t, *, eps_max, sigma_m, sigma_p):
    """Probability density of the asymmetric Laplace distribution, Eq. (47).

    Parameters
    ----------
    t : float or array_like
        COR values (dimensionless, any real number).
    eps_max : float or array_like
        Mode (the ``eps_max(V)`` of Eq. (47)).
    sigma_m, sigma_p : float or array_like
        Widths below and above the mode, ``> 0``.

    Returns
    -------
    p : float or ndarray
        Density (per unit of COR); broadcast shape of the inputs.

    Raises
    ------
    ParameterError
        NaN in ``t``, non-finite ``eps_max``, widths not finite and > 0.

    References
    ----------
    Seed paper Eq. (47).

    Examples
    --------
    At the mode the density is ``1/(sigma_m + sigma_p)``:

    >>> round(ald_pdf(0.9, eps_max=0.9, sigma_m=0.01, sigma_p=0.02), 10)
    33.3333333333
    >>> ald_pdf([0.88, 0.94], eps_max=0.9, sigma_m=0.01, sigma_p=0.02).round(4)
    array([4.5112, 4.5112])
    """
    t = _valid_x("t", t)
    e, sm, sp = _valid_ald(eps_max, sigma_m, sigma_p)
    x = t - e
    with np.errstate(over="ignore"):
        p = np.where(x >= 0, np.exp(-np.abs(x) / sp), np.exp(-np.abs(x) / sm)) / (sm + sp)
    return _out(p)


def ald_cdf(t, *, eps_max, sigma_m, sigma_p):
    """Cumulative distribution function of the ALD, Eq. (53) of the density Eq. (47).

    ``F(t) = p0 exp((t - eps_max)/sigma_m)`` below the mode and
    ``1 - (1 - p0) exp(-(t - eps_max)/sigma_p)`` above it, ``p0 = sigma_m/(sigma_m+sigma_p)``.

    Parameters
    ----------
    t : float or array_like
        COR values (dimensionless).
    eps_max, sigma_m, sigma_p : float or array_like
        Mode and the widths below and above it (``> 0``), as for :func:`ald_pdf`.

    Returns
    -------
    F : float or ndarray
        ``P(eps <= t)`` in [0, 1]; broadcast shape of the inputs.

    Raises
    ------
    ParameterError
        As :func:`ald_pdf` (bad ``t`` or parameters).

    References
    ----------
    Seed paper Eqs. (47), (53).

    Examples
    --------
    The mass below the mode is ``sigma_m/(sigma_m + sigma_p)``:

    >>> round(ald_cdf(0.9, eps_max=0.9, sigma_m=0.01, sigma_p=0.02), 12)
    0.333333333333
    """
    t = _valid_x("t", t)
    e, sm, sp = _valid_ald(eps_max, sigma_m, sigma_p)
    x = t - e
    p0 = sm / (sm + sp)
    lower = p0 * np.exp(-np.abs(x) / sm)
    upper = 1.0 - (1.0 - p0) * np.exp(-np.abs(x) / sp)
    return _out(np.where(x >= 0, upper, lower))


def ald_ppf_array(u, *, eps_max, sigma_m, sigma_p):
    """Inverse CDF of Eq. (47) (Eq. (54), re-derived), vectorised, validated; finite on [0, 1].

    Parameters
    ----------
    u : float or array_like
        Probabilities in [0, 1]; clipped to ``[nextafter(0, 1), nextafter(1, 0)]``.
    eps_max, sigma_m, sigma_p : float or array_like
        ALD parameters (``sigma_m, sigma_p > 0``).

    Returns
    -------
    eps : float or ndarray
        The COR with ``F(eps) = u``; broadcast shape of the inputs.

    Raises
    ------
    ParameterError
        ``u`` outside [0, 1] or NaN, non-finite ``eps_max``, widths not > 0.

    References
    ----------
    Seed paper Eqs. (53), (54).

    Examples
    --------
    >>> par = dict(eps_max=0.9, sigma_m=0.01, sigma_p=0.02)
    >>> round(ald_ppf_array(1 / 3, **par), 12)
    0.9
    >>> round(ald_cdf(ald_ppf_array(0.75, **par), **par), 12)
    0.75
    """
    u = _valid_x("u", u)
    if ((u < 0) | (u > 1)).any():
        raise ParameterError("u: probabilities must lie in [0, 1]")
    e, sm, sp = _valid_ald(eps_max, sigma_m, sigma_p)
    u = np.clip(u, _U_LO, _U_HI)
    p0 = sm / (sm + sp)
    with np.errstate(divide="ignore", invalid="ignore"):
        lower = e + sm * (
            np.log(u) - np.log(p0)
        )  # not log(u/p0): u/p0 loses digits for subnormal u
        upper = e - sp * (np.log1p(-u) - np.log1p(-p0))
    return _out(np.where(u < p0, lower, upper))


@njit(cache=True)
def ald_ppf(u, eps_max, sigma_m, sigma_p):
    """Inverse CDF of Eq. (47) for one ``u``; njit scalar for the DSMC kernel.

    Same formula and clipping as :func:`ald_ppf_array` (which validates and vectorises).
    Kernels trust their input; a width
    ``<= 0`` (a law extrapolated too far) is treated as 0 (that side carries no mass).

    Parameters
    ----------
    u : float
        Probability in [0, 1].
    eps_max, sigma_m, sigma_p : float
        Mode and widths of the ALD.

    Returns
    -------
    float
        The COR with ``F(eps) = u``.

    References
    ----------
    Seed paper Eq. (54).

    Examples
    --------
    >>> round(ald_ppf(1 / 3, 0.9, 0.01, 0.02), 12)
    0.9
    """
    sm = sigma_m if sigma_m > 0.0 else 0.0
    sp = sigma_p if sigma_p > 0.0 else 0.0
    tot = sm + sp
    if tot == 0.0:
        return eps_max
    if u < 4.9406564584124654e-324:
        u = 4.9406564584124654e-324
    elif u > 0.9999999999999999:
        u = 0.9999999999999999
    p0 = sm / tot
    if u < p0:
        if u > 1e-300:  # one logarithm; split only where u/p0 would lose digits (subnormal)
            return eps_max + sm * math.log(u / p0)
        return eps_max + sm * (math.log(u) - math.log(p0))
    if sp == 0.0:
        return eps_max
    return eps_max - sp * math.log((1.0 - u) / (sp / tot))  # 1 - p0 = sp/tot without cancellation


def ald_sample(rng, size, *, eps_max, sigma_m, sigma_p):
    """Random draws from the ALD by inversion of its CDF (Eq. (54)).

    ``eps = F^-1(u)`` with ``u`` uniform on [0, 1) from ``rng.random(size)``: the method
    of the seed paper (Sec. 4.3.1), so that one uniform number gives one COR.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the uniform numbers.
    size : int or tuple of int
        Shape of the draws; the parameters broadcast against it.
    eps_max, sigma_m, sigma_p : float or array_like
        Mode and widths of the ALD (``sigma_m, sigma_p > 0``).

    Returns
    -------
    eps : ndarray
        Draws of the COR, shape ``size`` (a float for ``size=()``).

    Raises
    ------
    ParameterError
        ``rng`` not a Generator, non-finite ``eps_max``, widths not > 0.

    References
    ----------
    Seed paper Eqs. (47), (53), (54).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> x = ald_sample(rng, 100_000, eps_max=0.9, sigma_m=0.01, sigma_p=0.02)
    >>> bool(abs(x.mean() - 0.91) < 3e-4)  # Eq. (48): 0.9 - 0.01 + 0.02
    True
    """
    if not isinstance(rng, np.random.Generator):
        raise ParameterError("rng: a numpy.random.Generator is required")
    return ald_ppf_array(rng.random(size), eps_max=eps_max, sigma_m=sigma_m, sigma_p=sigma_p)


def ald_moments(*, eps_max, sigma_m, sigma_p):
    """Mean (Eq. (48)) and variance of the ALD.

    Parameters
    ----------
    eps_max, sigma_m, sigma_p : float or array_like
        Mode and widths of the ALD (``sigma_m, sigma_p > 0``).

    Returns
    -------
    mean, var : float or ndarray
        ``eps_max - sigma_m + sigma_p`` and ``sigma_m^2 + sigma_p^2`` (derived in the
        module docstring).

    References
    ----------
    Seed paper Eq. (48).

    Examples
    --------
    >>> m, v = ald_moments(eps_max=0.9, sigma_m=0.01, sigma_p=0.02)
    >>> round(m, 12), round(v, 12)
    (0.91, 0.0005)
    """
    e, sm, sp = _valid_ald(eps_max, sigma_m, sigma_p)
    return _out(e - sm + sp), _out(sm**2 + sp**2)


def to_scipy(*, eps_max, sigma_m, sigma_p):
    """Frozen :data:`scipy.stats.laplace_asymmetric` equal to the ALD of Eq. (47).

    ``kappa = sqrt(sigma_m/sigma_p)``, ``loc = eps_max``, ``scale = sqrt(sigma_m sigma_p)``
    (derivation in the module docstring; the scalars are :func:`scipy_params`).

    Returns
    -------
    scipy.stats.rv_continuous_frozen

    Examples
    --------
    >>> d = to_scipy(eps_max=0.9, sigma_m=0.01, sigma_p=0.02)
    >>> round(float(d.cdf(0.9)), 12), round(float(d.mean()), 12)
    (0.333333333333, 0.91)
    """
    from scipy import stats

    e, sm, sp = _valid_ald(eps_max, sigma_m, sigma_p)
    return stats.laplace_asymmetric(np.sqrt(sm / sp), loc=e, scale=np.sqrt(sm * sp))


# ------------------------------------------------------------------ maximum likelihood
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
    are none, else ``"flagged"``. ``loglik`` is the maximised log-likelihood,
    ``ks_stat``/``ks_pvalue``, ``ad_stat`` and ``tail_pvalue`` the goodness of fit (see
    the module docstring). Made by :func:`fit_ald`.

    Examples
    --------
    >>> fit = ALDFit(eps_max=0.9, sigma_m=0.01, sigma_p=0.02, n=100, loglik=0.0)
    >>> round(fit.mean, 12), fit.status
    (0.91, 'ok')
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
    (the mapping of :func:`to_scipy`, for scalars).

    Examples
    --------
    >>> kappa, loc, scale = scipy_params(eps_max=0.9, sigma_m=0.02, sigma_p=0.005)
    >>> round(kappa, 12), loc, round(scale, 12)
    (2.0, 0.9, 0.01)
    """
    return math.sqrt(sigma_m / sigma_p), float(eps_max), math.sqrt(sigma_m * sigma_p)


def from_scipy_params(kappa, loc, scale):
    """``(eps_max, sigma_m, sigma_p)`` from scipy's ``(kappa, loc, scale)``.

    ``sigma_m = scale kappa``, ``sigma_p = scale / kappa``: the inverse of
    :func:`scipy_params`.

    Examples
    --------
    >>> from_scipy_params(2.0, 0.9, 0.01)
    (0.9, 0.02, 0.005)
    """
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

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> x = ald_sample(rng, 20_000, eps_max=0.9, sigma_m=0.01, sigma_p=0.02)
    >>> fit = fit_ald(x, n_boot=50, rng=rng)
    >>> fit.status, round(fit.eps_max, 2), round(fit.sigma_m, 3), round(fit.sigma_p, 3)
    ('ok', 0.9, 0.01, 0.02)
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
