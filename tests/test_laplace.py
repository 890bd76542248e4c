"""Tests of model/laplace.py: the asymmetric Laplace distribution of seed paper Eq. (47).

Tolerances: the normalisation, mean and variance are exact identities of the density,
checked by adaptive quadrature (scipy.integrate.quad, split at the mode) to 1e-12; the
draws and the fit are statistical claims, tested with fixed seeds (a KS test of the draws
against the CDF; the coverage of the bootstrap standard error of the fit).
"""

from __future__ import annotations

import doctest
import math

import numpy as np
import pytest
from scipy import integrate, stats

import model.laplace
from model.errors import FitError, ParameterError
from model.laplace import (
    ald_cdf,
    ald_moments,
    ald_pdf,
    ald_ppf_array,
    ald_sample,
    fit_ald,
)

# (eps_max, sigma_m, sigma_p): symmetric, skewed either way, and a very narrow one
PARAMS = [
    (0.9, 0.01, 0.01),
    (0.9, 0.02, 0.005),
    (0.75, 0.003, 0.04),
    (0.99, 1e-4, 3e-4),
]


def _quad(f, m, **kw):
    """Integral of f over the real line, split at the mode m (the kink of the density)."""
    opts = dict(epsabs=1e-15, epsrel=1e-13, limit=200)
    lo, err_lo = integrate.quad(f, -np.inf, m, **opts)
    hi, err_hi = integrate.quad(f, m, np.inf, **opts)
    return lo + hi, err_lo + err_hi


def test_doctests():
    res = doctest.testmod(model.laplace, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert res.attempted > 10 and res.failed == 0


@pytest.mark.parametrize(("e", "sm", "sp"), PARAMS)
def test_pdf_is_normalised(e, sm, sp):
    par = dict(eps_max=e, sigma_m=sm, sigma_p=sp)
    total, err = _quad(lambda t: ald_pdf(t, **par), e)
    assert err < 1e-13
    assert abs(total - 1.0) < 1e-12


@pytest.mark.parametrize(("e", "sm", "sp"), PARAMS)
def test_mean_and_variance_match_the_closed_form(e, sm, sp):
    """Eq. (48) mean eps_max - sigma_m + sigma_p and variance sigma_m^2 + sigma_p^2."""
    par = dict(eps_max=e, sigma_m=sm, sigma_p=sp)
    mean, var = ald_moments(**par)
    assert mean == pytest.approx(e - sm + sp, rel=1e-15)
    assert var == pytest.approx(sm**2 + sp**2, rel=1e-15)
    # quadrature of the density about the mode (t - e keeps the integrands O(sigma))
    m1, _ = _quad(lambda t: (t - e) * ald_pdf(t, **par), e)
    m2, _ = _quad(lambda t: (t - e) ** 2 * ald_pdf(t, **par), e)
    assert abs(e + m1 - mean) < 1e-12
    assert abs((m2 - m1**2) - var) < 1e-12 * max(var, 1.0)
    assert (m2 - m1**2) == pytest.approx(var, rel=1e-10)


@pytest.mark.parametrize(("e", "sm", "sp"), PARAMS)
def test_cdf_is_the_integral_of_the_pdf_and_ppf_inverts_it(e, sm, sp):
    par = dict(eps_max=e, sigma_m=sm, sigma_p=sp)
    for t in (e - 3 * sm, e - 0.5 * sm, e, e + 0.2 * sp, e + 4 * sp):
        F, _ = integrate.quad(lambda s: ald_pdf(s, **par), -np.inf, min(t, e), epsabs=1e-15)
        if t > e:
            F += integrate.quad(lambda s: ald_pdf(s, **par), e, t, epsabs=1e-15)[0]
        assert abs(ald_cdf(t, **par) - F) < 1e-12
    # F(F^-1(u)) = u to the conditioning of F: one rounding of t (spacing of eps_max)
    # moves F by up to pdf_max * spacing = spacing / (sigma_m + sigma_p)
    u = np.linspace(0.001, 0.999, 101)
    tol = 1e-14 + 4 * np.spacing(e) / (sm + sp)
    np.testing.assert_allclose(ald_cdf(ald_ppf_array(u, **par), **par), u, rtol=0, atol=tol)


@pytest.mark.parametrize(("e", "sm", "sp"), PARAMS)
def test_draws_follow_the_cdf(e, sm, sp):
    """KS test of 20 000 draws against ald_cdf (seed fixed), and against a wrong CDF."""
    par = dict(eps_max=e, sigma_m=sm, sigma_p=sp)
    x = ald_sample(np.random.default_rng(2026), 20_000, **par)
    assert x.shape == (20_000,)
    assert stats.kstest(x, lambda t: ald_cdf(t, **par)).pvalue > 0.01
    # the test has power: the same draws against widths 10 % too large are rejected
    wrong = dict(eps_max=e, sigma_m=1.1 * sm, sigma_p=1.1 * sp)
    assert stats.kstest(x, lambda t: ald_cdf(t, **wrong)).pvalue < 1e-4


def test_draws_are_reproducible_and_broadcast():
    a = ald_sample(np.random.default_rng(5), (3, 4), eps_max=0.9, sigma_m=0.01, sigma_p=0.02)
    b = ald_sample(np.random.default_rng(5), (3, 4), eps_max=0.9, sigma_m=0.01, sigma_p=0.02)
    assert a.shape == (3, 4) and np.array_equal(a, b)
    sm = np.array([0.01, 0.02, 0.03])
    c = ald_sample(np.random.default_rng(5), 3, eps_max=0.9, sigma_m=sm, sigma_p=0.02)
    assert c.shape == (3,)


@pytest.mark.parametrize(
    ("kwargs", "ok"),
    [
        (dict(eps_max=0.9, sigma_m=0.01, sigma_p=0.02), True),
        (dict(eps_max=0.9, sigma_m=0.0, sigma_p=0.02), False),
        (dict(eps_max=0.9, sigma_m=0.01, sigma_p=-1.0), False),
        (dict(eps_max=math.inf, sigma_m=0.01, sigma_p=0.02), False),
    ],
)
def test_sample_bad_parameters_beside_good(kwargs, ok):
    rng = np.random.default_rng(0)
    if ok:
        assert np.isfinite(ald_sample(rng, 10, **kwargs)).all()
    else:
        with pytest.raises(ParameterError):
            ald_sample(rng, 10, **kwargs)


def test_sample_needs_a_generator():
    with pytest.raises(ParameterError, match="Generator"):
        ald_sample(0, 10, eps_max=0.9, sigma_m=0.01, sigma_p=0.02)


def test_fit_recovers_the_parameters_within_its_standard_error():
    """Over 60 data sets (n = 2000, seeded) each fitted parameter lies within one
    bootstrap standard error of the truth in 50-85 % of them (68 % expected; binomial sd
    0.06), within three in at least 95 %, and the bootstrap se agrees with the spread of
    the estimates over the data sets to 25 %."""
    truth = dict(eps_max=0.9, sigma_m=0.012, sigma_p=0.02)
    rng = np.random.default_rng(77)
    est, se = [], []
    for _ in range(60):
        x = ald_sample(rng, 2000, **truth)
        f = fit_ald(x, n_boot=200, rng=rng, gof=False)
        assert f.status == "ok", f.flags
        est.append([f.eps_max, f.sigma_m, f.sigma_p])
        se.append([f.se["eps_max"], f.se["sigma_m"], f.se["sigma_p"]])
    est, se = np.array(est), np.array(se)
    z = np.abs(est - np.array(list(truth.values()))) / se
    within1 = (z <= 1).mean(axis=0)
    within3 = (z <= 3).mean(axis=0)
    assert np.all((within1 >= 0.5) & (within1 <= 0.85)), within1
    assert np.all(within3 >= 0.95), within3
    ratio = np.median(se, axis=0) / est.std(axis=0, ddof=1)
    assert np.all(np.abs(ratio - 1) < 0.25), ratio


def test_fit_bad_input_beside_good():
    x = ald_sample(np.random.default_rng(3), 50, eps_max=0.9, sigma_m=0.01, sigma_p=0.02)
    assert fit_ald(x).n == 50
    for bad in ([0.9] * 4, [0.9] * 50, [0.9, np.nan, 0.8, 0.85, 0.95]):
        with pytest.raises(FitError):
            fit_ald(bad)
