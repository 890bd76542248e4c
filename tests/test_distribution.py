"""Tests of model/distribution.py: the analytic COR distribution, Eqs. (28)–(34), Sec. 3.3."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, stats

from bouncelab.errors import ParameterError
from model.bounce import C_V, C_VP
from model.cor import eps_pade14
from model.distribution import (
    eps_cdf,
    eps_pdf,
    eps_sample,
    eps_support,
    monte_carlo_sec33,
    omega_x_spread,
)
from model.impact import resolve_impact, sphere_impact_closed_form
from model.rough import StatisticalRoughSphere

R, RHO, N = 0.003, 5e-7, 1e6  # seed paper Sec. 3.3
LAM = N / (4 * math.pi * R**2)
BASE = dict(lam_per_m2=LAM, radius_m=R, asperity_radius_m=RHO)
CASES = [(1.0, 0.0), (0.3, 0.0), (1.0, 2000.0), (0.2, -3000.0), (0.5, -2e5)]


def _kw(V, w):
    return dict(BASE, V_mps=V, Omega_x_radps=w)


@pytest.mark.parametrize("V, w", CASES)
def test_pdf_normalised_and_matches_cdf(V, w):
    kw = _kw(V, w)
    en = eps_pade14(V)
    lo_t = float(np.quantile(eps_sample(np.random.default_rng(0), 20000, **kw), 2e-4))
    _, hi = eps_support(**kw)
    assert eps_cdf(lo_t, **kw) < 1e-3  # the rest of the lower tail is taken from the CDF
    pieces = sorted({lo_t, hi} | ({en} if lo_t < en < hi else set()))
    total = eps_cdf(lo_t, **kw)
    for a, b in zip(pieces[:-1], pieces[1:], strict=False):
        total += integrate.quad(
            lambda t: eps_pdf(t, **kw), a, b, limit=800, epsabs=1e-13, epsrel=1e-11
        )[0]
    assert total == pytest.approx(1.0, abs=1e-6)
    # CDF differences = integrals of the density
    qs = np.quantile(eps_sample(np.random.default_rng(1), 2000, **kw), [0.1, 0.5, 0.9])
    for a, b in zip(qs[:-1], qs[1:], strict=True):
        integral = integrate.quad(lambda t: eps_pdf(t, **kw), a, b, limit=400, epsabs=1e-13)[0]
        assert integral == pytest.approx(eps_cdf(b, **kw) - eps_cdf(a, **kw), abs=1e-8)


@pytest.mark.parametrize("V, w", CASES)
def test_no_nan_anywhere_and_support(V, w):
    kw = _kw(V, w)
    lo, hi = eps_support(**kw)
    t = np.concatenate(
        [
            [-np.inf, -2.0, -1.0, -1 + 1e-15, hi, np.nextafter(hi, 2), 2.0, np.inf],
            np.linspace(-1, 1.2, 20001),
        ]
    )
    p, c = eps_pdf(t, **kw), eps_cdf(t, **kw)
    assert not np.isnan(p).any() and not np.isnan(c).any()
    assert np.all(p >= 0) and np.all((c >= 0) & (c <= 1))
    order = np.argsort(t)
    assert np.all(np.diff(c[order]) >= -1e-15)
    assert np.all(p[t > hi] == 0) and np.all(p[t <= -1] == 0)
    assert eps_cdf(hi + 1e-9, **kw) == 1.0 and eps_cdf(-1.0, **kw) == 0.0
    if w >= 0:
        assert hi == eps_pade14(V)


def test_upper_edge_density_value():
    """For Omega_x = 0 the density jumps at eps_n from pi lambda c / (1 + eps_n) to 0."""
    V = 1.0
    en = eps_pade14(V)
    c = 0.4 * R**2 + (R + RHO) ** 2
    assert eps_pdf(en - 1e-12, **_kw(V, 0.0)) == pytest.approx(
        math.pi * LAM * c / (1 + en), rel=1e-5
    )
    assert eps_pdf(en + 1e-12, **_kw(V, 0.0)) == 0.0


@pytest.mark.parametrize("V, w", CASES)
def test_pdf_is_derivative_of_cdf(V, w):
    kw = _kw(V, w)
    t = np.quantile(eps_sample(np.random.default_rng(2), 4000, **kw), [0.05, 0.3, 0.6, 0.9])
    h = 1e-7 * np.maximum(1e-3, np.abs(1 - t))
    num = (eps_cdf(t + h, **kw) - eps_cdf(t - h, **kw)) / (2 * h)
    np.testing.assert_allclose(eps_pdf(t, **kw), num, rtol=1e-4)


@pytest.mark.parametrize("V, w", CASES)
def test_samples_follow_cdf(V, w, rng):
    kw = _kw(V, w)
    s = eps_sample(rng, 20000, **kw)
    assert stats.kstest(s, lambda t: eps_cdf(t, **kw)).pvalue > 0.01


def test_analytic_matches_exact_impact_with_statistical_contacts(rng):
    """Eq. (28)-(32) vs the exact closed form (21)-(26) on contacts drawn from Eqs. (11)-(15)."""
    V = 1.0
    st = StatisticalRoughSphere(R, n_asperities=int(N), asperity_radius_m=RHO)
    en = eps_pade14(V)
    r = st.sample_contact(rng, size=5000)
    eps = np.array(
        [
            sphere_impact_closed_form(
                [0, 0, -V], [0, 0, 0], ri, inertia_per_mass_m2=0.4 * R**2, eps_n=en
            )[3]
            for ri in r
        ]
    )
    assert stats.kstest(eps, lambda t: eps_cdf(t, **_kw(V, 0.0))).pvalue > 0.01


def test_omega_spread_against_exact_impact(rng):
    V = 0.8
    st = StatisticalRoughSphere(R, n_asperities=int(N), asperity_radius_m=RHO)
    en = eps_pade14(V)
    r = st.sample_contact(rng, size=20000)
    res = [
        sphere_impact_closed_form(
            [0, 0, -V], [0, 0, 0], ri, inertia_per_mass_m2=0.4 * R**2, eps_n=en
        )
        for ri in r
    ]
    Wx = np.array([x[2][0] for x in res])
    eps = np.array([x[3] for x in res])
    sigma = omega_x_spread(V_mps=V, eps=eps.mean(), **BASE)
    assert abs(Wx.mean()) < 4 * sigma / math.sqrt(len(Wx))
    assert Wx.std() == pytest.approx(sigma, rel=0.03)  # 20000 draws: 0.5 % standard error
    assert stats.kstest(Wx / sigma, "norm").pvalue > 0.01


def test_monte_carlo_sec33_sequences():
    df = monte_carlo_sec33(rng=np.random.default_rng(4), n_sequences=2000)
    first = df[df.i == 1]
    assert len(first) == 2000 and np.all(first.V_mps == 1.0) and np.all(first.Omega_x_radps == 0)
    last = df.groupby("sequence").tail(1)
    assert np.all(last.V_mps * last.eps < 0.1)
    assert np.all(df.V_mps >= 0.1)
    # consecutive speeds follow Eq. (1): V_{i+1} = eps_i V_i
    g = df.groupby("sequence")
    nxt = g.V_mps.shift(-1)
    ok = nxt.notna()
    np.testing.assert_allclose(nxt[ok], (df.V_mps * df.eps)[ok], rtol=1e-14)
    # first impacts are p_eps at V = 1, Omega_x = 0
    assert stats.kstest(first.eps, lambda t: eps_cdf(t, **_kw(1.0, 0.0))).pvalue > 0.01
    again = monte_carlo_sec33(rng=np.random.default_rng(4), n_sequences=2000)
    assert again.equals(df)


@pytest.mark.parametrize(
    "change",
    [
        {},
        {"V_mps": 0.0},
        {"V_mps": np.nan},
        {"lam_per_m2": -1.0},
        {"radius_m": "a"},
        {"asperity_radius_m": 0.01},
        {"Omega_x_radps": np.inf},
        {"eps_n": 1.5},
    ],
)
def test_bad_input(change):
    kw = dict(_kw(1.0, 0.0), **change)
    if not change:
        assert eps_pdf(0.95, **kw) >= 0
        return
    with pytest.raises(ParameterError):
        eps_pdf(0.95, **kw)
    with pytest.raises(ParameterError):
        eps_cdf(0.95, **kw)


def test_bad_t_and_mc_input():
    with pytest.raises(ParameterError):
        eps_pdf([0.9, np.nan], **_kw(1.0, 0.0))
    with pytest.raises(ParameterError):
        monte_carlo_sec33(rng=np.random.default_rng(0), n_sequences=0)
    with pytest.raises(ParameterError):
        omega_x_spread(V_mps=np.nan, eps=0.9, **BASE)
    assert eps_pdf(np.array([]), **_kw(1.0, 0.0)).shape == (0,)


def test_explicit_simulation_agrees_with_analytic_at_1mps():
    """Item 6: first impacts at V = 1 m/s of an explicit rough sphere (10^6 asperities,
    rho = 5e-7 m, random orientations, no spin) follow p_eps(V = 1, Omega_x = 0).
    One-sample KS test at the 1 % level, 1500 impacts."""
    from model.rotation import random_rotation
    from model.rough import ExplicitRoughSphere
    from model.rough_bounce import bounce_rough_drop

    rng = np.random.default_rng(21)
    sph = ExplicitRoughSphere(R, n_asperities=int(N), asperity_radius_m=RHO, rng=rng)
    z0 = R + RHO + 1.0 / (2 * 9.81)  # first impact at V = 1 m/s
    eps, V = [], []
    for Q in random_rotation(rng, 1500):
        out, _ = bounce_rough_drop(sph, mass_kg=9e-4, position_m=[0, 0, z0], rot=Q, max_impacts=1)
        V.append(-out[0, C_V + 2])
        eps.append(out[0, C_VP + 2] / V[-1])
    assert np.allclose(V, 1.0, atol=1e-5)
    assert stats.kstest(eps, lambda t: eps_cdf(t, **_kw(1.0, 0.0))).pvalue > 0.01


def test_fig11_returns_figure():
    from matplotlib.figure import Figure

    from model.figures import fig11_eps_histograms

    df = monte_carlo_sec33(rng=np.random.default_rng(5), n_sequences=300)
    for col in (None, "Omega_x_radps"):
        fig = fig11_eps_histograms(df, V_centres_mps=(0.2, 1.0), omega_x_column=col, **BASE)
        assert isinstance(fig, Figure)
        assert len(fig.axes[0].lines) == 4  # two histograms, two analytic curves


@pytest.mark.slow
def test_full_size_explicit_vs_analytic_two_sample_at_1mps():
    """Full size (3e6 asperities, rho = 3 µm, Fig. 5 ball): impacts with |V - 1| < 0.02 m/s of
    whole drop sequences from 9-10 cm against the Sec. 3.3 Monte Carlo started at the same
    speeds; two-sample KS of eps - eps_n(V) at the 1 % level (~1000 impacts each)."""
    from model.rotation import random_rotation
    from model.rough import ExplicitRoughSphere
    from model.rough_bounce import bounce_rough_drop

    rng = np.random.default_rng(30)
    Rb, rho, n = 0.003, 3e-6, 3_000_000
    sph = ExplicitRoughSphere(Rb, n_asperities=n, asperity_radius_m=rho, rng=rng)
    h = rng.uniform(0.09, 0.10, 1500)
    rows = np.concatenate(
        [
            bounce_rough_drop(sph, mass_kg=9e-4, position_m=[0, 0, Rb + hh], rot=Q)[0]
            for hh, Q in zip(h, random_rotation(rng, h.size), strict=True)
        ]
    )
    V = -rows[:, C_V + 2]
    d = rows[:, C_VP + 2] / V - eps_pade14(V)
    mc = monte_carlo_sec33(
        rng=rng,
        n_sequences=h.size,
        V0_mps=np.sqrt(2 * 9.81 * h),
        n_asperities=n,
        radius_m=Rb,
        asperity_radius_m=rho,
    )
    dm = mc.eps - eps_pade14(mc.V_mps)
    a, b = d[np.abs(V - 1) < 0.02], dm[np.abs(mc.V_mps - 1) < 0.02]
    assert len(a) > 500 and len(b) > 500
    assert stats.ks_2samp(a, b).pvalue > 0.01


# ------------------------------------------------------------------ contact laws
def _frictionless_impacts(rng, V, size):
    """Exact frictionless impacts (general solver) of a sphere falling at V, Omega = 0, on
    ``size`` contacts drawn from Eqs. (11)-(15); returns (eps, Omega'_x)."""
    M = 9e-4
    st = StatisticalRoughSphere(R, n_asperities=int(N), asperity_radius_m=RHO)
    kw = dict(mass_kg=M, inertia_kgm2=0.4 * M * R**2, eps_n=eps_pade14(V), contact="frictionless")
    res = [resolve_impact([0, 0, -V], [0, 0, 0], ri, **kw) for ri in st.sample_contact(rng, size)]
    return np.array([x[1][2] / V for x in res]), np.array([x[2][0] for x in res])


def test_frictionless_analytic_matches_exact_impact_with_statistical_contacts(rng):
    """contact='frictionless' (c = I): Eq. (28) vs the exact frictionless impact
    (model.impact, general solver) on contacts drawn from Eqs. (11)-(15)."""
    V = 0.5
    eps, _ = _frictionless_impacts(rng, V, 4000)
    kw = {**_kw(V, 0.0), "contact": "frictionless"}
    assert stats.kstest(eps, lambda t: eps_cdf(t, **kw)).pvalue > 0.01
    # and the paper's curve is clearly another distribution (3.5x narrower in 1 - eps)
    assert stats.kstest(eps, lambda t: eps_cdf(t, **_kw(V, 0.0))).pvalue < 1e-6


def test_frictionless_omega_spread_against_exact_impact(rng):
    V = 0.8
    eps, Wx = _frictionless_impacts(rng, V, 20000)
    sigma = omega_x_spread(V_mps=V, eps=eps.mean(), contact="frictionless", **BASE)
    assert Wx.std() == pytest.approx(sigma, rel=0.03)


def test_rough_law_closed_form_only_without_sliding():
    t = np.linspace(0.5, 1.0, 50)
    kw = _kw(0.7, 0.0)
    np.testing.assert_array_equal(eps_pdf(t, contact="rough", **kw), eps_pdf(t, **kw))
    with pytest.raises(ParameterError, match="Monte Carlo only"):
        eps_pdf(t, contact="rough", **_kw(0.7, 20.0))
    with pytest.raises(ParameterError, match="Monte Carlo only"):
        monte_carlo_sec33(rng=np.random.default_rng(1), n_sequences=10, contact="rough")
    with pytest.raises(ParameterError, match="contact"):
        eps_cdf(t, contact="sticky", **kw)


def test_monte_carlo_sec33_frictionless_is_wider():
    a = monte_carlo_sec33(rng=np.random.default_rng(2), n_sequences=3000)
    b = monte_carlo_sec33(rng=np.random.default_rng(2), n_sequences=3000, contact="frictionless")
    da, db = (
        d.eps[m] - eps_pade14(d.V_mps[m]) for d in (a, b) for m in [np.abs(d.V_mps - 0.5) < 0.05]
    )
    # eps_n - eps ~ x^2/c and the spin kicks ~ 1/c, c = I against I + r_z^2: ~3.5x
    assert 2.5 < db.std() / da.std() < 4.5
    assert 2.5 < db.mean() / da.mean() < 4.5
