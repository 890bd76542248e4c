"""Timing budget of a real recording: how much of its COR scatter the onset picks explain.

One analysis, from the analysed impact table alone (no simulation, no scene): the
onset-pick uncertainty propagated to ε (Eq. (2)) against the scatter of ε about a smooth
ε(V), and the quadrature difference left for the ball itself
(:func:`recording_budget`). The smooth ε(V) is a leave-one-out running median
(:func:`loo_running_median`) or a fitted law ``ε = 1 − δ V^η``. The budget of a simulated
scene, source by source, is :mod:`acoustics.budget`; the Markdown and JSON reports are
:mod:`acoustics.budget_report`.

References
----------
Seed paper (Gunkelmann et al.), Eq. (2), Sec. 2.1; ⟨ε⟩ = 1 − δ V^η as in the paper's
calibration (Eq. (49)).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from acoustics.budget_bins import MIN_PER_BIN, bin_count, checked_edges, log_edges
from model.errors import FitError, ParameterError

N_NEIGHBOURS = 10  # running median of a recording's eps: 10 nearest impacts in V
N_BINS = 4  # default number of logarithmic V bins over the measured range

__all__ = ["N_NEIGHBOURS", "recording_budget", "loo_running_median", "trusted_rows"]


def _robust_std(x) -> float:
    """1.4826 × median absolute deviation: the std of the Gaussian bulk of ``x``."""
    x = np.asarray(x, dtype=float)
    return float(1.4826 * np.median(np.abs(x - np.median(x)))) if x.size else math.nan


def _fit_power_law(V, eps):
    """Fit ``ε = 1 − δ V^η`` (δ >= 0, 0 <= η <= 3); returns (δ, η, ε_fit(V) callable)."""
    from scipy.optimize import least_squares

    one_m = np.clip(1.0 - eps, 1e-6, None)
    # start from the straight line in log-log (robust enough for a starting point)
    A = np.vstack([np.ones_like(V), np.log(V)]).T
    c, *_ = np.linalg.lstsq(A, np.log(one_m), rcond=None)
    x0 = np.array([math.exp(c[0]), float(np.clip(c[1], 0.01, 3.0))])

    def resid(p):
        return (1.0 - p[0] * V ** p[1]) - eps

    # 0 <= eta: the inelasticity of a viscoelastic ball grows with the impact speed
    # (Eq. (9): 1 - eps ~ V^(1/5)); a negative eta would let a few low-speed outliers
    # bend the law without bound at the low end
    bounds = ([0.0, 0.0], [np.inf, 3.0])
    fit = least_squares(resid, x0, bounds=bounds)
    # refit with a soft-L1 loss on the scale of the bulk: a few wild ε (a second ball,
    # a rattle) must not bend the law the others follow
    scale = max(_robust_std(resid(fit.x)), 1e-9)
    fit = least_squares(resid, fit.x, bounds=bounds, loss="soft_l1", f_scale=scale)
    delta, eta = (float(v) for v in fit.x)
    return delta, eta, (lambda v: 1.0 - delta * np.asarray(v, dtype=float) ** eta)


# flags of acoustics.sequence that make a row's ε untrustworthy ("eps>1", "clipped" and
# "end" are kept: ε > 1 is a legitimate measurement, "end" rows have no ε anyway)
_BAD_FLAGS = frozenset(("missed?", "double?", "unresolved", "isolated", "short"))
_BAD_FLIGHT = frozenset(("missed?", "double?"))  # the flight *before* the flagged impact


def trusted_rows(table: pd.DataFrame) -> np.ndarray:
    """Rows whose ε uses no suspicious flight: own flag clean, next flight not suspicious."""
    flags = [set(str(f).split(";")) if isinstance(f, str) else set() for f in table["flag"]]
    own = np.array([not (f & _BAD_FLAGS) for f in flags], dtype=bool)
    nxt_bad = np.array([bool(f & _BAD_FLIGHT) for f in flags[1:]] + [False], dtype=bool)
    if "sequence" in table.columns:
        seq = table["sequence"].to_numpy()
        nxt_bad &= np.r_[seq[1:] == seq[:-1], False]
    return own & ~nxt_bad


def loo_running_median(V, eps, *, k: int = N_NEIGHBOURS) -> np.ndarray:
    """Median of the ``k`` impacts nearest in V order to each impact, the impact left out.

    Leaving the impact out makes its residual ``ε_i − m_i`` the sum of two independent
    parts: for Gaussian scatter σ its variance is ``σ² (1 + π/(2k))`` (the median of k
    values has variance ``π σ²/(2k)``), which :func:`recording_budget` divides out.
    At the ends of the V range the window shifts inwards to keep k neighbours.
    """
    V = np.asarray(V, dtype=float)
    eps = np.asarray(eps, dtype=float)
    n = V.size
    order = np.argsort(V, kind="stable")
    e = eps[order]
    out_sorted = np.empty(n)
    h = k // 2
    for j in range(n):
        lo = min(max(j - h, 0), max(n - 1 - k, 0))
        idx = [m for m in range(lo, min(lo + k + 1, n)) if m != j][:k]
        out_sorted[j] = np.median(e[idx])
    out = np.empty(n)
    out[order] = out_sorted
    return out


def recording_budget(
    table: pd.DataFrame,
    *,
    V_bins=N_BINS,
    min_per_bin: int = MIN_PER_BIN,
    smooth: str = "median",
) -> dict:
    """Timing part of the COR scatter of a real recording, estimated from the data alone.

    Two numbers per V bin and overall:

    * ``eps_pick_std``: the onset-pick uncertainty propagated to ε, the RMS of the
      analysed table's ``eps_err`` column (from ``tau_err_s`` of the three impacts);
    * ``eps_resid_std``: the RMS residual of ε about a smooth ε(V): by default
      (``smooth="median"``) the leave-one-out running median of the ``N_NEIGHBOURS``
      impacts nearest in V (:func:`loo_running_median`; no functional form assumed,
      robust to outliers, variance corrected by ``1 + π/(2k)``), or
      (``smooth="power"``) a fitted law ``ε(V) = 1 − δ V^η`` (least squares refitted with
      a soft-L1 loss on the scale of the bulk; corrected for the two fitted parameters).
      It holds the timing scatter *and* the ball's own. ``eps_resid_robust_std``
      (1.4826 × MAD) is the same for the bulk of the data; when it is far below the RMS,
      a few outliers dominate and the verdict says so.

    Flagged rows whose ε uses a suspicious flight (``missed?``, ``double?`` on the impact
    or on the next one, ``unresolved``, ``isolated``, ``short``) are left out; ``eps>1``
    and ``clipped`` rows are kept (ε > 1 is a legitimate measurement).

    What is left for the particle is the quadrature difference
    ``particle_std = sqrt(eps_resid_std² − eps_pick_std²)``, with the uncertainty that
    follows from the standard error ``eps_resid_std / sqrt(2 (n − 1))`` of a standard
    deviation (Gaussian approximation; ALD-tailed data make it optimistic). When the
    difference is not positive at two of its standard errors, the timing part explains
    all of the scatter (``timing_explains_all``) and ``particle_upper`` (≈ 95 %) is the
    bound left for the particle (if ``eps_pick_std`` exceeds the scatter significantly, the
    propagated pick error over-estimates the timing error and the bound is the scatter's
    own, ``eps_resid_std + 2 se``).

    Parameters
    ----------
    table : pandas.DataFrame
        Output of :func:`acoustics.pipeline.analyse_recording` (columns ``V_mps, eps,
        eps_err`` and optionally ``flag``); flagged rows and rows without ε are ignored.
    V_bins : int, array_like or None
        Number of logarithmic bins over the measured V range (1..100; None: the default
        4), or the bin edges in m/s.
    min_per_bin : int
        Bins with fewer usable impacts give NaN statistics.
    smooth : {"median", "power"}
        The smooth ε(V) the residuals are taken about (see above).

    Returns
    -------
    dict
        ``V_mps``, ``n``, ``eps_pick_std``, ``eps_resid_std``, ``eps_resid_std_err``,
        ``eps_resid_robust_std``, ``particle_std``, ``particle_std_err``, ``particle_upper``,
        ``timing_explains_all``, ``rel_err_1m_eps_pick``, ``rel_err_1m_eps_resid`` (lists
        per bin), ``overall`` (the same as scalars over all impacts), ``fit``
        (``delta``, ``eta``), ``verdict`` (one sentence).

    References
    ----------
    Seed paper Eq. (2), Sec. 2.1; ⟨ε⟩ = 1 − δ V^η as in the paper's calibration.
    """
    if not isinstance(table, pd.DataFrame):
        raise ParameterError("table: must be a pandas DataFrame (the analysed impact table)")
    missing = [c for c in ("V_mps", "eps", "eps_err") if c not in table.columns]
    if missing:
        raise ParameterError(
            f"table: missing column(s) {', '.join(missing)} (give the output of bouncelab analyse)"
        )
    V = pd.to_numeric(table["V_mps"], errors="coerce").to_numpy(float)
    eps = pd.to_numeric(table["eps"], errors="coerce").to_numpy(float)
    eps_err = pd.to_numeric(table["eps_err"], errors="coerce").to_numpy(float)
    ok = np.isfinite(V) & np.isfinite(eps) & np.isfinite(eps_err) & (V > 0) & (eps_err >= 0)
    if "flag" in table.columns:
        ok &= trusted_rows(table)
    V, eps, eps_err = V[ok], eps[ok], eps_err[ok]
    n_all = V.size
    if n_all < max(min_per_bin, 5):
        raise FitError(
            f"only {n_all} usable impacts with ε (unflagged, finite); need at least "
            f"{max(min_per_bin, 5)} for a timing budget"
        )
    delta, eta, law = _fit_power_law(V, eps)
    if smooth == "power":
        smooth_eps = law(V)
        dof = n_all / (n_all - 2.0)  # two fitted parameters
    elif smooth == "median":
        k = min(N_NEIGHBOURS, n_all - 1)
        smooth_eps = loo_running_median(V, eps, k=k)
        dof = 1.0 / (1.0 + math.pi / (2.0 * k))  # leave-one-out median residual
    else:
        raise ParameterError(f"smooth: must be 'median' or 'power', got {smooth!r}")
    resid = eps - smooth_eps
    n_bins = N_BINS if V_bins is None else bin_count(V_bins, max_bins=100)
    if n_bins is not None:
        edges = log_edges(V.min(), V.max() * 1.0001, n_bins)
    else:
        edges = checked_edges(V_bins)

    def summary(sel):
        n = int(sel.sum())
        nan = dict.fromkeys(
            (
                "eps_pick_std",
                "eps_resid_std",
                "eps_resid_std_err",
                "eps_resid_robust_std",
                "particle_std",
                "particle_std_err",
                "particle_upper",
                "rel_err_1m_eps_pick",
                "rel_err_1m_eps_resid",
            ),
            math.nan,
        )
        if n < min_per_bin:
            return {"n": n, **nan, "timing_explains_all": None}
        pick = float(np.sqrt(np.mean(eps_err[sel] ** 2)))
        res = float(np.sqrt(np.mean(resid[sel] ** 2) * dof))
        res_se = res / math.sqrt(2.0 * (n - 1))
        diff = res**2 - pick**2
        diff_se = 2.0 * res * res_se
        explains = bool(diff < 2.0 * diff_se)
        if diff > 0:
            part = math.sqrt(diff)
            part_se = diff_se / (2.0 * part)
        else:
            part, part_se = 0.0, math.nan
        # ≈95 % bound on the particle's part; when the propagated pick error alone exceeds
        # the observed scatter (eps_err over-estimates), only the scatter itself bounds it
        hi = diff + 2.0 * diff_se
        upper = math.sqrt(hi) if hi > 0 else res + 2.0 * res_se
        one_m = float(np.mean(1.0 - smooth_eps[sel]))
        return {
            "n": n,
            "eps_pick_std": pick,
            "eps_resid_std": res,
            "eps_resid_std_err": res_se,
            "eps_resid_robust_std": _robust_std(resid[sel]),
            "particle_std": part,
            "particle_std_err": part_se,
            "particle_upper": upper,
            "timing_explains_all": explains,
            "rel_err_1m_eps_pick": pick / one_m if one_m > 0 else math.nan,
            "rel_err_1m_eps_resid": res / one_m if one_m > 0 else math.nan,
        }

    which = np.searchsorted(edges, V, side="right") - 1
    per_bin = [summary(which == b) for b in range(len(edges) - 1)]
    out = {"V_mps": [float(math.sqrt(edges[b] * edges[b + 1])) for b in range(len(edges) - 1)]}
    for k in per_bin[0]:
        out[k] = [p[k] for p in per_bin]
    overall = summary(np.ones(n_all, dtype=bool))
    out["overall"] = overall
    out["fit"] = {
        "form": "1 - delta*V**eta",
        "delta": delta,
        "eta": eta,
        "V_range_mps": [float(V.min()), float(V.max())],
    }
    out["smooth"] = smooth
    order = np.argsort(V)
    out["smooth_curve"] = {"V_mps": V[order].tolist(), "eps": smooth_eps[order].tolist()}
    out["n_used"] = n_all
    out["n_rows"] = int(len(table))
    ratio = overall["eps_pick_std"] / overall["eps_resid_std"] if overall["eps_resid_std"] else 0
    if overall["timing_explains_all"]:
        out["verdict"] = (
            f"the onset-pick uncertainty (std {overall['eps_pick_std']:.2e}) explains all of the "
            f"scatter of ε about the smooth law (std {overall['eps_resid_std']:.2e}): the "
            f"particle's own scatter is below {overall['particle_upper']:.2e} (≈95 %)"
        )
    else:
        out["verdict"] = (
            f"timing explains {100 * ratio**2:.2g} % of the variance of ε about the smooth law "
            f"(pick std {overall['eps_pick_std']:.2e} of residual std "
            f"{overall['eps_resid_std']:.2e}); left for the particle: std "
            f"{overall['particle_std']:.2e} ± {overall['particle_std_err']:.1e}"
        )
    rob = overall["eps_resid_robust_std"]
    if rob < 0.5 * overall["eps_resid_std"]:
        out["verdict"] += (
            f"; the residual std is dominated by a few outliers (the bulk's "
            f"robust std is {rob:.2e}: check the flagged and the extreme ε)"
        )
    return out
