"""Statistics of (V, eps) data: Eq. (10) scatter, running quantiles, per-bin ALD fits.

Windows (seed paper Eq. (10)): a statistic "at V" uses every data point with
``|V - V_i| < dV`` (strict), ``dV = 0.01`` m/s by default as in the paper.
All window statistics sort the data by V once (O(n log n)) and sweep the windows
with two pointers in a numba kernel, so 10^6 points take well under a second.

Per-bin fits (:func:`fit_bins`): in each speed bin the exact maximum-likelihood fit of the
asymmetric Laplace distribution of Eq. (47) (:func:`model.laplace.fit_ald`, derived
there) with bootstrap errors, and the sample mean of eps with its standard error.

References
----------
Seed paper Eqs. (3), (10), (47), (48).
S. Kotz, T. J. Kozubowski, K. Podgórski, The Laplace Distribution and Generalizations
(Birkhäuser 2001), Sec. 3.5 (maximum likelihood for the asymmetric Laplace law).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numba import njit

from model.errors import FitError, ParameterError
from model.laplace import MIN_SAMPLES, ALDFit, fit_ald

DV_DEFAULT_MPS = 0.01  # seed paper Eq. (10): window half-width delta V

__all__ = [
    "DV_DEFAULT_MPS",
    "speed_grid",
    "sigma_r",
    "running_quantiles",
    "fit_bins",
    "bin_edges",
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
