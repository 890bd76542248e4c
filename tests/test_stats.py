"""Tests of model/stats.py: Eq. (10) windows, running quantiles, exact ALD maximum likelihood.

Tolerances: window statistics equal a naive per-window numpy computation to 1e-12
(identity); the ALD MLE equals a brute-force O(n^2) profile maximisation exactly and has a
log-likelihood >= scipy's generic ``fit`` (within 1e-9); statistical claims (bias, CI
coverage) with fixed seeds and stated binomial tolerances.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from bouncelab.errors import FitError, ParameterError
from model.laplace import fit_ald, from_scipy_params, scipy_params, to_scipy
from model.stats import fit_bins, running_quantiles, sigma_r, speed_grid

LA = stats.laplace_asymmetric


def _data(rng, n=5000):
    V = rng.uniform(0.1, 1.4, n)
    eps = 0.95 - 0.03 * V + 0.01 * rng.laplace(size=n)
    return V, eps


# ---------------------------------------------------------------------------- Eq. (10)
def test_sigma_r_matches_naive(rng):
    V, eps = _data(rng)
    grid = np.concatenate([speed_grid(V, step_mps=0.013), rng.uniform(0, 1.5, 50), V[:200]])
    rng.shuffle(grid)  # any order
    for dV in (0.01, 0.003, 0.2):
        df = sigma_r(V, eps, dV_mps=dV, V_grid=grid)
        assert list(df.columns) == ["V_mps", "n", "mean", "sigma_r"]
        np.testing.assert_array_equal(df["V_mps"], grid)
        for g, n, mu, s in df.itertuples(index=False):
            sel = np.abs(V - g) < dV
            assert n == sel.sum()
            if n == 0:
                assert math.isnan(mu) and math.isnan(s)
                continue
            assert mu == pytest.approx(np.mean(eps[sel]), rel=1e-12)
            if n < 2:
                assert math.isnan(s)
            else:
                assert s == pytest.approx(np.std(eps[sel]), rel=1e-11)


def test_sigma_r_default_grid_and_constant_scatter(rng):
    V = rng.uniform(0.2, 0.8, 40000)
    eps = 0.9 + 0.004 * rng.standard_normal(V.size)
    df = sigma_r(V, eps)
    assert df["V_mps"].iloc[0] == V.min()
    assert np.allclose(np.diff(df["V_mps"]), 0.01)
    inner = df[df["n"] > 200]
    # sigma_r is the Gaussian sigma within its sampling error (~1/sqrt(2n) relative)
    assert np.all(np.abs(inner["sigma_r"] / 0.004 - 1) < 5 / np.sqrt(2 * inner["n"]))


@pytest.mark.parametrize(
    "V, eps, kw",
    [
        ([0.1, 0.2], [0.9], {}),
        ([0.1, np.nan], [0.9, 0.8], {}),
        ([0.1, 0.2], [0.9, np.inf], {}),
        ([-0.1, 0.2], [0.9, 0.8], {}),
        ([0.1, 0.2], [0.9, 0.8], {"dV_mps": 0.0}),
        ([0.1, 0.2], [0.9, 0.8], {"dV_mps": np.nan}),
        ([0.1, 0.2], [0.9, 0.8], {"V_grid": [0.1, np.nan]}),
        (["a", "b"], [0.9, 0.8], {}),
    ],
)
def test_window_bad_input(V, eps, kw):
    with pytest.raises(ParameterError):
        sigma_r(V, eps, **kw)
    with pytest.raises(ParameterError):
        running_quantiles(V, eps, **kw)


def test_windows_empty_input():
    assert len(sigma_r([], [])) == 0
    assert len(running_quantiles([], [])) == 0


def test_running_quantiles_match_numpy(rng):
    V, eps = _data(rng, 3000)
    grid = np.concatenate([speed_grid(V, step_mps=0.02), [5.0]])
    df = running_quantiles(V, eps, dV_mps=0.015, V_grid=grid, probs=(0.05, 0.5, 0.95, 0.123))
    assert list(df.columns) == ["V_mps", "n", "q05", "q50", "q95", "q12.3"]
    for row in df.itertuples(index=False):
        sel = np.abs(V - row.V_mps) < 0.015
        assert row.n == sel.sum()
        if row.n == 0:
            assert math.isnan(row.q50)
            continue
        ref = np.quantile(eps[sel], [0.05, 0.5, 0.95, 0.123])
        np.testing.assert_allclose([row.q05, row.q50, row.q95, row[5]], ref, rtol=0, atol=1e-15)
    with pytest.raises(ParameterError):
        running_quantiles(V, eps, probs=(0.5, 1.5))


# ---------------------------------------------------------------------------- ALD MLE
def test_mapping_agrees_with_calibration_to_scipy():
    em, sm, sp = 0.93, 0.012, 0.007
    kappa, loc, scale = scipy_params(eps_max=em, sigma_m=sm, sigma_p=sp)
    frozen = to_scipy(eps_max=em, sigma_m=sm, sigma_p=sp)
    assert frozen.args[0] == pytest.approx(kappa, rel=1e-15)
    assert frozen.kwds["loc"] == loc and frozen.kwds["scale"] == pytest.approx(scale, rel=1e-15)
    assert from_scipy_params(kappa, loc, scale) == pytest.approx((em, sm, sp), rel=1e-14)
    # the density itself: sigma_p governs the upper side, sigma_m the lower one
    x = np.array([em - 3 * sm, em - 0.5 * sm, em + 0.5 * sp, em + 4 * sp])
    ref = np.where(x >= em, np.exp(-(x - em) / sp), np.exp((x - em) / sm)) / (sm + sp)
    np.testing.assert_allclose(LA.pdf(x, kappa, loc=loc, scale=scale), ref, rtol=1e-13)


def _brute_force_mle(x):
    """Profile log-likelihood at every sample point, O(n^2) numpy (slow obvious reference)."""
    n = x.size
    best = (-np.inf, None)
    for m in x:
        A = np.sum(np.clip(m - x, 0, None)) / n
        B = np.sum(np.clip(x - m, 0, None)) / n
        if A <= 0 or B <= 0:
            continue
        ll = -n * (2 * math.log(math.sqrt(A) + math.sqrt(B)) + 1)
        if ll > best[0]:
            Q = math.sqrt(A) + math.sqrt(B)
            best = (ll, (m, math.sqrt(A) * Q, math.sqrt(B) * Q))
    return best


@pytest.mark.parametrize("kappa, scale, n", [(1.3, 0.01, 400), (0.6, 0.02, 1000), (1.0, 1.0, 57)])
def test_exact_mle_equals_brute_force_and_beats_scipy(rng, kappa, scale, n):
    x = LA.rvs(kappa, loc=0.9, scale=scale, size=n, random_state=rng)
    fit = fit_ald(x)
    ll_ref, (m, sm, sp) = _brute_force_mle(x)
    assert fit.eps_max == m
    assert (fit.sigma_m, fit.sigma_p) == pytest.approx((sm, sp), rel=1e-12)
    assert fit.loglik == pytest.approx(ll_ref, rel=1e-12)
    # our log-likelihood through scipy's density (checks the mapping once more)
    assert LA.logpdf(x, *fit.scipy_params()).sum() == pytest.approx(fit.loglik, rel=1e-12)
    # scipy's generic optimiser reaches the same maximum (to its own tolerance), never more
    k_s, loc_s, sc_s = LA.fit(x)
    ll_s = LA.logpdf(x, k_s, loc=loc_s, scale=sc_s).sum()
    assert fit.loglik >= ll_s - 1e-9 * abs(ll_s)
    assert fit.loglik - ll_s < 1e-3
    np.testing.assert_allclose(fit.scipy_params(), (k_s, loc_s, sc_s), rtol=2e-3, atol=1e-4 * scale)
    # Eq. (48) holds exactly for the MLE with the sample mean
    assert fit.mean == pytest.approx(np.mean(x), rel=1e-12, abs=1e-14)


def test_mle_bias_small(rng):
    """200 samples of n = 500: mean estimates within 3 standard errors of the truth."""
    em, sm, sp = 0.9, 0.015, 0.008
    est = []
    for _ in range(200):
        x = to_scipy(eps_max=em, sigma_m=sm, sigma_p=sp).rvs(500, random_state=rng)
        f = fit_ald(x, gof=False)
        est.append((f.eps_max, f.sigma_m, f.sigma_p))
    est = np.array(est)
    mean, se = est.mean(axis=0), est.std(axis=0, ddof=1) / np.sqrt(len(est))
    assert np.all(np.abs(mean - (em, sm, sp)) < 3 * se + 1e-3 * np.array([sm, sm, sp]))


def test_bootstrap_ci_coverage(rng):
    """95 % percentile CIs, 120 samples of n = 300, 200 resamples each.

    Coverage must be within [0.87, 0.99] (binomial sd at 0.95 is 0.02 for 120 trials; the
    percentile bootstrap is known to under-cover slightly at this n). Larger run: slow test.
    """
    _coverage(rng, n_rep=120, n=300, n_boot=200, lo=0.87, hi=0.99)


@pytest.mark.slow
def test_bootstrap_ci_coverage_large(rng):
    _coverage(rng, n_rep=1000, n=1000, n_boot=500, lo=0.92, hi=0.975)


def _coverage(rng, *, n_rep, n, n_boot, lo, hi):
    truth = {"eps_max": 0.9, "sigma_m": 0.015, "sigma_p": 0.008}
    hits = {k: 0 for k in truth}
    for _ in range(n_rep):
        x = to_scipy(**truth).rvs(n, random_state=rng)
        f = fit_ald(x, n_boot=n_boot, rng=rng, gof=False)
        for k, v in truth.items():
            a, b = f.ci[k]
            hits[k] += a <= v <= b
            assert a <= getattr(f, k) <= b or k == "eps_max"
    for k in truth:
        assert lo <= hits[k] / n_rep <= hi, (k, hits[k] / n_rep)


def test_bootstrap_needs_generator():
    x = np.linspace(0, 1, 50) ** 2
    with pytest.raises(ParameterError):
        fit_ald(x, n_boot=10)
    with pytest.raises(ParameterError):
        fit_ald(x, n_boot=1, rng=np.random.default_rng(0))


def test_gof_good_and_bad(rng):
    good = fit_ald(LA.rvs(1.2, loc=0.9, scale=0.01, size=4000, random_state=rng))
    assert good.status == "ok" and good.ks_pvalue > 1e-3 and good.tail_pvalue > 1e-3
    assert good.ks_stat < 0.03 and good.ad_stat < 3
    bad = fit_ald(0.9 + 0.01 * rng.standard_normal(20000))  # Gaussian, not Laplace
    assert "poor_gof" in bad.flags and bad.status == "flagged"
    assert bad.ks_pvalue < 1e-3


@pytest.mark.parametrize(
    "x, ok",
    [
        ([0.9, 0.91, 0.92], False),  # too few
        ([0.9] * 50, False),  # all equal
        ([0.9] * 25 + [0.95] * 25, False),  # two values: no mode with data on both sides
        ([0.9, 0.9, 0.9, np.nan, 0.8, 0.7], False),  # NaN
        ([0.8] * 10 + [0.9] * 30 + [0.95] * 10, True),  # heavy ties: flagged fit
        (list(np.linspace(0.8, 1.0, 12)), True),  # few samples: flagged fit
    ],
)
def test_hard_data(x, ok):
    if not ok:
        with pytest.raises(FitError):
            fit_ald(x)
        return
    f = fit_ald(x, n_boot=50, rng=np.random.default_rng(1))
    vals = [f.eps_max, f.sigma_m, f.sigma_p, f.loglik, *f.se.values()]
    assert np.all(np.isfinite(vals)) and f.sigma_m > 0 and f.sigma_p > 0
    assert f.status == "flagged"
    assert {"ties", "few_samples"} & set(f.flags)


def test_heavy_outliers_finite_and_flagged(rng):
    x = LA.rvs(1.2, loc=0.9, scale=0.01, size=3000, random_state=rng)
    x[:30] = 0.9 + 50 * rng.standard_cauchy(30)  # 1 % wild outliers
    f = fit_ald(x, n_boot=50, rng=rng)
    assert np.all(np.isfinite([f.eps_max, f.sigma_m, f.sigma_p]))
    # the MLE is not robust: the widths absorb the outliers (sigma ~ 1, not 0.01), and
    # the goodness of fit says so; clean the data (analyse's flags) before fitting
    assert f.sigma_p > 0.1 and abs(f.eps_max - 0.9) < 0.02
    assert "poor_gof" in f.flags and f.ks_pvalue < 1e-6


# ---------------------------------------------------------------------------- per-bin fits
def test_fit_bins_table(rng):
    V, eps = _data(rng, 6000)
    V = np.concatenate([V, [1.9, 1.95]])  # a sparse last bin
    eps = np.concatenate([eps, [0.9, 0.91]])
    res = fit_bins(V, eps, bins=np.array([0.1, 0.5, 0.9, 1.4, 1.6, 2.0]), n_boot=40, rng=rng)
    t = res.table
    assert len(t) == 3 and len(res.skipped) == 2  # [1.4,1.6) empty, [1.6, 2.0] has 2 points
    assert "at least" in res.skipped[1]["reason"]
    params = t[["eps_max", "sigma_m", "sigma_p", "eps_max_se", "mean", "mean_se"]].to_numpy()
    assert np.all(np.isfinite(params))
    assert np.all(t["eps_max_lo"] <= t["eps_max_hi"])
    assert list(t["n"]) == [
        np.sum((V >= a) & (V < b)) for a, b in [(0.1, 0.5), (0.5, 0.9), (0.9, 1.4)]
    ]
    # eps_max tracks 0.95 - 0.03 V (Laplace scale 0.01)
    np.testing.assert_allclose(t["eps_max"], 0.95 - 0.03 * t["V_mean"], atol=3e-3)
    assert len(res.V_nodes) == 3 and all(a.size <= 256 for a in res.V_nodes)
    res2 = fit_bins(V, eps, bins=4, n_boot=0)
    assert len(res2.table) + len(res2.skipped) == 4
    assert res2.edges[0] == V.min() and res2.edges[-1] == V.max()


@pytest.mark.parametrize("bins", [0, -3, 2.5, [0.5], [0.5, 0.4], [0.1, np.nan], "many"])
def test_fit_bins_bad_bins(rng, bins):
    V, eps = _data(rng, 100)
    with pytest.raises(ParameterError):
        fit_bins(V, eps, bins=bins, n_boot=0)


def test_fit_bins_empty():
    with pytest.raises(FitError):
        fit_bins([], [], n_boot=0)
