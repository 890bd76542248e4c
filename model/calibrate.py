"""Fitting a calibration of the stochastic COR to (V, eps) data: per-bin ALD fits -> smooth laws.

One idea, the fit; the calibration it produces (schema, law forms, evaluation, draws) is
:mod:`model.calibration`.

Pipeline (seed paper Sec. 2.1, Sec. 4.3.1):

1. :func:`model.stats.fit_bins`: in each speed bin, the exact maximum-likelihood fit of the
   asymmetric Laplace distribution (Eq. (47)) with bootstrap standard errors, and the
   sample mean of eps with its standard error.
2. :func:`fit_laws`: weighted least squares (weights 1/se^2 of step 1) of smooth laws
   over the bin-mean speed V:

   * ``eps_max(V)``: the Padé [1/4] of Eq. (9) (``model.cor.eps_pade14``), ``beta`` fitted
     (form ``pade14``);
   * ``mean(V) = 1 - delta V^eta`` (form ``power_mean``; the paper: delta = 0.05317,
     eta = 4/25, Eq. (49)), fitted to the bin sample means;
   * ``sigma_m(V) = a V^b`` and ``sigma_p(V) = a V^b`` (form ``power``): power laws are
     positive for all V, vanish or diverge only at V = 0 and are what the DSMC evaluates.

   Parameter errors are the square roots of the diagonal of the weighted-least-squares
   covariance, multiplied by ``sqrt(chi2/dof)`` when that exceeds 1 (the scatter of the
   bins about the law is larger than their error bars: the law is not exact, and the
   error is inflated accordingly, the Particle Data Group's scale-factor convention).
3. :func:`calibrate`: both steps, and the result as a calibration dict in the schema of
   :mod:`model.calibration` (validated), with the speed range of the fitted bins and
   the provenance (data sources, counts, the per-bin table, chi^2 of each law) in
   ``source``.

In every bin the exact ALD MLE satisfies Eq. (48) with the sample mean identically
(``sigma_p - sigma_m = B - A = mean(eps) - eps_max``, see :mod:`model.stats`), but the four
smooth laws are fitted independently, so Eq. (48) holds for the laws only within their
errors; ``source["eq48_max_residual"]`` reports the largest violation on the fitted speed
range. (The DSMC draws from ``eps_max, sigma_m, sigma_p``.)

References
----------
Seed paper Eqs. (9), (10), (47)-(49); PDG, Rev. Part. Phys., "Statistics" (scale factor).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.optimize import OptimizeWarning, curve_fit

from model.calibration import (
    SCHEMA,
    VERSION,
    evaluate,
    extrapolation_problems,
    law_pade14,
    law_power,
    law_power_mean,
    validate_calibration,
)
from model.constants import PAPER_BETA
from model.errors import FitError, ParameterError
from model.laplace import MIN_SAMPLES
from model.stats import DV_DEFAULT_MPS, fit_bins, sigma_r

MIN_LAW_BINS = 3  # fewest bins a law is fitted to (the 2-parameter laws keep >= 1 dof)
BETA_START = PAPER_BETA  # seed paper's beta: start value of the Padé fit

__all__ = [
    "fit_laws",
    "calibrate",
    "calibration_from_bins",
    "extrapolation_report",
]


def _bin_averaged(law, nodes):
    """Model of per-bin values: the law averaged over each bin's speed distribution."""
    flat = np.concatenate(nodes)
    starts = np.cumsum([0] + [a.size for a in nodes])[:-1]
    counts = np.array([a.size for a in nodes], dtype=float)

    def model(_x, *p):
        return np.add.reduceat(law(flat, *p), starts) / counts

    return model


def _wls(law, V, y, se, p0, bounds, nodes=None):
    """Weighted least squares; returns (params, errors, chi2, dof, scale)."""
    model = law if nodes is None else _bin_averaged(law, nodes)
    weighted = se is not None and np.all(np.isfinite(se)) and np.all(se > 0)
    sigma = se if weighted else None
    with warnings.catch_warnings():
        warnings.simplefilter("error", OptimizeWarning)
        try:
            p, cov = curve_fit(
                model,
                V,
                y,
                p0=p0,
                sigma=sigma,
                absolute_sigma=weighted,
                bounds=bounds,
                maxfev=20000,
            )
        except (RuntimeError, ValueError, OptimizeWarning) as exc:
            raise FitError(f"law fit did not converge ({exc})") from None
    r = (y - model(V, *p)) / (se if weighted else 1.0)
    chi2 = float(np.sum(r * r))
    dof = V.size - len(p)
    err = np.sqrt(np.clip(np.diag(cov), 0, None))
    scale = 1.0
    if weighted and dof > 0:
        scale = max(1.0, math.sqrt(chi2 / dof))
    err = err * scale
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(err))):
        raise FitError("law fit gave non-finite parameters or errors (too few or degenerate bins)")
    return p, err, chi2, dof, scale


def _loglog_start(V, y):
    ok = (V > 0) & (y > 0)
    if ok.sum() < 2:
        return 1e-2, 0.0
    b, loga = np.polyfit(np.log(V[ok]), np.log(y[ok]), 1)
    return float(np.exp(loga)), float(b)


def fit_laws(table, *, V_nodes=None):
    """Fit the smooth laws of eps_max, mean, sigma_m, sigma_p over V to per-bin results.

    Parameters
    ----------
    table : pandas.DataFrame
        The ``table`` of :func:`model.stats.fit_bins` (columns ``V_mean``, ``eps_max``,
        ``sigma_m``, ``sigma_p``, their ``*_se``, ``mean``, ``mean_se``).
    V_nodes : list of ndarray, optional
        Per bin (rows of ``table``), the speeds of its data (or their quantiles,
        ``BinFits.V_nodes``). Each law is then compared with its *average over the bin*
        rather than its value at the mean speed: this removes the curvature bias of a
        finite bin width (for ``1 - delta V^eta`` at 0.1-0.2 m/s about half a standard
        error per bin with 10^5 points). Default: the value at ``V_mean``.

    Returns
    -------
    laws : dict
        ``{name: {"form", "params", "errors"}}`` for the four laws (calibration schema).
    info : dict
        Per law: ``chi2``, ``dof``, ``error_scale`` (the factor applied to the errors).

    Raises
    ------
    FitError
        Fewer than 3 bins, non-positive speeds, or a fit that does not converge.

    References
    ----------
    Seed paper Eqs. (9), (47)-(49).
    """
    if len(table) < MIN_LAW_BINS:
        raise FitError(
            f"smooth laws need at least {MIN_LAW_BINS} fitted speed bins, got "
            f"{len(table)}; use fewer/wider bins (`bins`) or more data"
        )
    V = table["V_mean"].to_numpy(float)
    if np.any(V <= 0):
        raise FitError("smooth laws need speeds V > 0 in every bin (a power law is singular at 0)")

    def se(col):
        return table[col].to_numpy(float) if col in table else None

    if V_nodes is not None and len(V_nodes) != len(table):
        raise ParameterError("V_nodes: need one array of speeds per row of table")
    nodes = V_nodes
    laws, info = {}, {}
    # eps_max: Padé [1/4], beta >= 0
    p, e, chi2, dof, s = _wls(
        law_pade14,
        V,
        table["eps_max"].to_numpy(float),
        se("eps_max_se"),
        [BETA_START],
        ([0.0], [1.0]),
        nodes,
    )
    laws["eps_max"] = {"form": "pade14", "params": {"beta": p[0]}, "errors": {"beta": e[0]}}
    info["eps_max"] = {"chi2": chi2, "dof": dof, "error_scale": s}
    # mean: 1 - delta V^eta
    mean = table["mean"].to_numpy(float)
    d0, eta0 = _loglog_start(V, 1.0 - mean)
    p, e, chi2, dof, s = _wls(
        law_power_mean,
        V,
        mean,
        se("mean_se"),
        [d0, eta0],
        ([-np.inf, -10.0], [np.inf, 10.0]),
        nodes,
    )
    laws["mean"] = {
        "form": "power_mean",
        "params": {"delta": p[0], "eta": p[1]},
        "errors": {"delta": e[0], "eta": e[1]},
    }
    info["mean"] = {"chi2": chi2, "dof": dof, "error_scale": s}
    # widths: a V^b, a > 0
    for name in ("sigma_m", "sigma_p"):
        y = table[name].to_numpy(float)
        if not np.all(y > 0):
            raise FitError(f"{name}: every bin needs a width > 0 to fit a V^b")
        a0, b0 = _loglog_start(V, y)
        p, e, chi2, dof, s = _wls(
            law_power, V, y, se(f"{name}_se"), [a0, b0], ([0.0, -10.0], [np.inf, 10.0]), nodes
        )
        if not p[0] > 0:
            raise FitError(
                f"{name}(V) = a V^b fitted a = {p[0]:.3g} <= 0; the data give no positive width"
            )
        laws[name] = {
            "form": "power",
            "params": {"a": p[0], "b": p[1]},
            "errors": {"a": e[0], "b": e[1]},
        }
        info[name] = {"chi2": chi2, "dof": dof, "error_scale": s}
    return laws, info


def calibrate(
    V_mps,
    eps,
    *,
    dV=DV_DEFAULT_MPS,
    bins=12,
    n_boot=200,
    rng=None,
    min_samples=MIN_SAMPLES,
    source=None,
):
    """Calibration of the stochastic COR (calibration-file schema) from (V, eps) data.

    Parameters
    ----------
    V_mps, eps : array_like, shape (n,)
        Impact speeds in m/s and COR values (finite; drop flagged/NaN rows before).
    dV : float
        Half-width of the Eq. (10) window for the ``sigma_r`` column of the per-bin table
        stored in ``source`` (m/s).
    bins : int or array_like
        Speed bins for the ALD fits: a count (equal widths over the data range) or edges.
    n_boot : int
        Bootstrap resamples per bin (the weights of the law fits; >= 20 recommended).
    rng : numpy.random.Generator
        Random source of the bootstrap.
    min_samples : int
        Bins with fewer points are fitted and reported but not used for the laws.
    source : dict, optional
        Provenance merged into the calibration's ``source`` (e.g. file names).

    Returns
    -------
    calibration : dict
        Validated by :func:`model.calibration.validate_calibration`; ``source`` holds
        ``n_points``, ``bins`` (the per-bin table: V range, n, fitted parameters with
        bootstrap errors, sample mean, sigma_r, status), ``laws_fit`` (chi^2 per law),
        ``excluded_bins`` and ``eq48_max_residual``.

    Raises
    ------
    FitError
        No data, fewer than 3 usable bins, or a law fit that fails.

    References
    ----------
    Seed paper Eqs. (9), (10), (47)-(49).
    """
    if not isinstance(rng, np.random.Generator):
        raise ParameterError("rng: a numpy.random.Generator is required (bootstrap)")
    res = fit_bins(V_mps, eps, bins=bins, n_boot=n_boot, rng=rng, min_samples=min_samples)
    return calibration_from_bins(
        res, V_mps, eps, dV=dV, n_boot=n_boot, min_samples=min_samples, source=source
    )


def calibration_from_bins(
    res, V_mps, eps, *, dV=DV_DEFAULT_MPS, n_boot=None, min_samples=MIN_SAMPLES, source=None
):
    """The calibration of :func:`calibrate` from per-bin fits already made.

    Parameters
    ----------
    res : model.stats.BinFits
        Output of :func:`model.stats.fit_bins` on ``(V_mps, eps)``.
    V_mps, eps, dV, min_samples, source
        As for :func:`calibrate`; ``n_boot`` is recorded in ``source``.

    Returns
    -------
    calibration : dict
    """
    tab = res.table
    V = np.asarray(V_mps, dtype=float).ravel()
    e = np.asarray(eps, dtype=float).ravel()
    if len(tab):
        sr = sigma_r(V, e, dV_mps=dV, V_grid=tab["V_mean"].to_numpy())
        tab = tab.assign(sigma_r=sr["sigma_r"].to_numpy(), sigma_r_n=sr["n"].to_numpy())
    few = np.asarray(tab["flags"].str.contains("few_samples"), dtype=bool) if len(tab) else []
    use = tab[~few] if len(tab) else tab
    nodes = [a for a, f in zip(res.V_nodes, few, strict=True) if not f]
    if len(use) < MIN_LAW_BINS:
        counts = [int(n) for n in tab["n"]] + [int(r["n"]) for r in res.skipped]
        raise FitError(
            f"only {len(use)} of {len(res.edges) - 1} speed bins have a fit with >= "
            f"{min_samples} points (points per bin: {sorted(counts)}); the smooth laws need "
            f"{MIN_LAW_BINS}: use other bins (`bins`), a lower `min_samples`, or more data"
        )
    laws, info = fit_laws(use, V_nodes=nodes)
    lo, hi = float(use["V_lo"].min()), float(use["V_hi"].max())
    grid = np.linspace(lo, hi, 101)
    vals = {k: evaluate(laws[k], grid) for k in laws}
    eq48 = vals["mean"] - (vals["eps_max"] - vals["sigma_m"] + vals["sigma_p"])
    keep = [
        "V_lo",
        "V_hi",
        "V_mean",
        "n",
        "eps_max",
        "eps_max_se",
        "sigma_m",
        "sigma_m_se",
        "sigma_p",
        "sigma_p_se",
        "mean",
        "mean_se",
        "std",
        "sigma_r",
        "ks_pvalue",
        "tail_pvalue",
        "status",
        "flags",
    ]
    src = {
        "method": "bouncelab fit: per-bin exact ALD MLE + bootstrap, weighted least-squares laws",
        "n_points": int(V.size),
        "n_outside_bins": int(np.sum((V < res.edges[0]) | (V > res.edges[-1]))),
        "dV_mps": float(dV),
        "n_boot": None if n_boot is None else int(n_boot),
        "bins": tab[keep].to_dict(orient="records"),
        "excluded_bins": [dict(r) for r in res.skipped]
        + [
            {
                "V_lo": float(r.V_lo),
                "V_hi": float(r.V_hi),
                "n": int(r.n),
                "reason": f"fewer than {min_samples} points (not used for the laws)",
            }
            for r in tab[few].itertuples()
        ]
        if len(tab)
        else [],
        "laws_fit": info,
        "eq48_max_residual": float(np.max(np.abs(eq48))),
    }
    if source:
        src.update(source)
    cal = {
        "schema": SCHEMA,
        "version": VERSION,
        "laws": laws,
        "V_range_mps": [lo, hi],
        "source": src,
    }
    try:
        cal = validate_calibration(cal)
    except ParameterError as exc:
        raise FitError(f"fitted calibration is not usable: {exc}") from None
    inside = np.geomspace(max(lo, 1e-12), hi, 200)
    probs = extrapolation_problems(cal, inside)
    if probs:
        law, what, v = probs[0]
        raise FitError(
            f"fitted calibration is not physical on the data's own speed range: laws.{law}: "
            f"{what} at V = {v:.4g} m/s (an impact cannot return more energy than it "
            "had; check the data: eps > 1 on average means a timing or bookkeeping problem)"
        )
    cal["extrapolation"] = extrapolation_report(cal)
    return cal


def extrapolation_report(calibration):
    """Can the fitted laws be extrapolated to ``V -> 0``? The ``extrapolation`` entry of a
    calibration file: ``mode`` ("as_fitted"), the fitted ``V_fit_range_mps``,
    ``to_zero_ok`` and ``warnings`` (one sentence per law that becomes unphysical —
    sigma <= 0, eps_max > 1 or <eps> > 1 — below the fitted range, with the speed).

    Checked on 200 speeds from ``1e-9 V_lo`` up to ``V_lo`` (nine decades below the
    slowest fitted impact: a gas cooled by ~18 decades of T).
    """
    lo, hi = calibration["V_range_mps"]
    V = np.geomspace(max(lo, 1e-12) * 1e-9, max(lo, 1e-12), 200)
    probs = extrapolation_problems(calibration, V)
    warnings = [
        f"laws.{law}: {what} at V = {v:.3g} m/s, below the fitted range {lo:.3g}..{hi:.3g} "
        "m/s; `dsmc.cooling.run_cooling` refuses such speeds unless "
        '`extrapolation.mode="clamp"`'
        for law, what, v in probs
    ]
    return {
        "mode": "as_fitted",
        "V_fit_range_mps": [lo, hi],
        "to_zero_ok": not warnings,
        "warnings": warnings,
    }
