"""Tests of dsmc/theory.py: Haff's law, the Sonine factor, power-law cooling, the numeric theory."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy import special

from bouncelab.errors import ParameterError
from dsmc import laws, theory
from model import calibration as cal
from model.cor import C1_SERIES


@dataclass(frozen=True)
class PowerLaw:
    """A pure power law <1 - eps^2> = 2 delta g^eta, through the generic (quadrature) path."""

    delta: float
    eta: float
    kind: str = "power"

    def mean_one_minus_eps2(self, g):
        return 2.0 * self.delta * np.abs(g) ** self.eta

    def small_speed_law(self):
        return self.delta, self.eta


def test_sonine_a2_values():
    assert theory.sonine_a2(1.0) == 0.0
    assert theory.sonine_a2(1 / math.sqrt(2)) == pytest.approx(0.0, abs=1e-15)
    expect = 16 * 0.1 * (1 - 1.62) / (81 - 15.3 + 30 * 0.81 * 0.1)
    assert theory.sonine_a2(0.9) == pytest.approx(expect)
    assert theory.sonine_a2(0.9) == pytest.approx(-0.01456, abs=1e-5)
    assert theory.sonine_a2(0.5) == pytest.approx(4 / 76.25, rel=1e-12)


def test_haff_formula():
    eps = 0.9
    t0 = theory.haff_tau0(eps, sonine=False)
    assert 1 / t0 == pytest.approx(2 / 3 * (1 - eps**2) * math.sqrt(math.pi), rel=1e-15)
    # units: 1/tau0 scales as n sigma^2 sqrt(T0/m)
    assert theory.haff_tau0(eps, T0=4.0, n_sigma2=3.0, m=9.0) == pytest.approx(
        theory.haff_tau0(eps) / (3.0 * math.sqrt(4.0 / 9.0)), rel=1e-14
    )
    assert theory.haff_tau0(0.9) / t0 == pytest.approx(1 / (1 + 3 * theory.sonine_a2(0.9) / 16))
    assert theory.haff_tau0(1.0) == math.inf
    T = theory.haff_temperature([0.0, t0], eps=eps, sonine=False)
    np.testing.assert_allclose(T, [1.0, 0.25], rtol=1e-15)


def test_generic_cooling_rate_equals_haff_for_constant_calibration():
    d = cal.build_paper_calibration()
    d["laws"]["eps_max"] = {"form": "constant", "params": {"value": 0.85}}
    d["laws"]["sigma_m"] = {"form": "constant", "params": {"value": 0.02}}
    d["laws"]["sigma_p"] = {"form": "constant", "params": {"value": 0.01}}
    d["laws"]["mean"] = {"form": "eq48", "params": {}}
    cor = laws.stochastic(d)
    T = np.array([1.0, 1e-3, 1e-8])
    mean = 0.85 - 0.02 + 0.01
    h = 1 - mean**2 - (0.02**2 + 0.01**2)  # <1 - eps^2> = 1 - <eps>^2 - Var eps
    expect = 4 / 3 * h * math.sqrt(math.pi) * T**1.5
    np.testing.assert_allclose(theory.cooling_rate(T, cor), expect, rtol=1e-10)


@pytest.mark.parametrize("eta", [0.0, 0.16, 0.2, 0.5])
def test_power_law_closed_form_against_quadrature(eta):
    law = PowerLaw(0.04, eta)
    T = np.array([1.0, 1e-2, 1e-6])
    B = (math.sqrt(math.pi) / 3) * 4 ** ((3 + eta) / 2) * special.gamma(2 + eta / 2) * 0.04
    np.testing.assert_allclose(theory.cooling_rate(T, law), B * T ** ((3 + eta) / 2), rtol=1e-9)
    # the ODE solution equals T0 (1 + tau/tau1)^(-2/(1+eta))
    tau1 = theory.power_law_tau1(0.04, eta)
    tau = np.geomspace(1e-3, 1e6, 40) * tau1
    np.testing.assert_allclose(
        theory.theory_temperature(tau, law), (1 + tau / tau1) ** (-2 / (1 + eta)), rtol=1e-6
    )


def test_viscoelastic_prefactor_3932():
    beta = 0.0467
    assert 1 / theory.power_law_tau1(C1_SERIES * beta, 0.2) / beta == pytest.approx(3.932, abs=5e-4)
    tau1 = theory.tau0_theory(laws.viscoelastic(beta))
    assert tau1 == pytest.approx(1 / (3.93218 * beta), rel=1e-5)
    # units: (T0/m)^(3/5) n sigma^2
    assert theory.tau0_theory(laws.viscoelastic(beta), T0=2.0, n_sigma2=5.0) == pytest.approx(
        1 / (3.93218 * beta * 5.0 * 2.0**0.6), rel=1e-5
    )


def test_stochastic_prefactor_and_exponent():
    # 1/tau1 = (29/50)(sqrt(pi)/3) 4^(79/50) Gamma(52/25) delta*  (re-derived Eq. (51))
    c = (29 / 50) * (math.sqrt(math.pi) / 3) * 4 ** (79 / 50) * special.gamma(52 / 25)
    assert c == pytest.approx(3.1747, abs=1e-4)
    assert c == pytest.approx(
        (29 / 50)
        * (27 / 25)
        * (8 / 3)
        * 2 ** (4 / 25)
        * special.gamma(27 / 25)
        * math.sqrt(math.pi),
        rel=1e-13,
    )
    cor = laws.stochastic()
    assert theory.tau0_theory(cor) == pytest.approx(1 / (c * 0.05317), rel=1e-12)
    assert theory.exponent_theory(cor) == pytest.approx(50 / 29, abs=1e-12)
    assert theory.exponent_theory(laws.constant(0.9)) == 2.0
    assert theory.exponent_theory(laws.viscoelastic()) == pytest.approx(5 / 3)


def test_numeric_theory_approaches_leading_order_as_T_falls():
    for cor in (laws.viscoelastic(), laws.stochastic()):
        delta, eta = cor.small_speed_law()
        B = (math.sqrt(math.pi) / 3) * 4 ** ((3 + eta) / 2) * special.gamma(2 + eta / 2) * delta
        T = np.array([1.0, 1e-4, 1e-12, 1e-40])
        ratio = theory.cooling_rate(T, cor) / (B * T ** ((3 + eta) / 2))
        assert np.all(np.diff(ratio) > 0) and abs(ratio[-1] - 1) < 2e-3 and ratio[0] < 0.97


def test_width_of_the_paper_distribution_is_a_small_effect():
    cor = laws.stochastic()
    c0 = cal.build_paper_calibration()
    # the same mean with (almost) no width
    c0["laws"]["sigma_p"]["params"]["a"] = 1e-9
    c0["laws"]["sigma_m"] = {"form": "eq48", "params": {}}
    narrow = laws.stochastic(c0)
    T = np.array([1.0, 1e-4, 1e-8])
    r = theory.cooling_rate(T, cor) / theory.cooling_rate(T, narrow)
    assert np.all(r < 1) and np.all(r > 0.995)  # Var eps lowers the cooling rate by < 0.5 %
    assert np.all(np.diff(r) > 0)  # and less so as T falls (relative O(V^(4/25)))


def test_local_exponent_of_theory_curves():
    tau = np.geomspace(1e3, 1e8, 60)
    for cor, k in ((laws.viscoelastic(), 5 / 3), (laws.stochastic(), 50 / 29)):
        T = theory.theory_temperature(tau, cor)
        slope = -np.gradient(np.log(T), np.log(tau))
        assert np.all(np.abs(slope - k) < 0.01)


def test_theory_temperature_shape_and_start():
    cor = laws.viscoelastic()
    T = theory.theory_temperature(np.array([[0.0, 1e-9], [1.0, 10.0]]), cor)
    assert T.shape == (2, 2) and T[0, 0] == 1.0 and 0.99999 < T[0, 1] < 1.0 and T[1, 1] < T[1, 0]


@pytest.mark.parametrize("kw", [{"T0": 0.0}, {"n_sigma2": -1.0}, {"m": float("nan")}])
def test_bad_units(kw):
    with pytest.raises(ParameterError):
        theory.haff_tau0(0.9, **kw)


def test_exponent_comes_from_the_ald_not_the_separate_mean_law():
    # `bouncelab fit` writes four independently fitted laws; the DSMC draws from the ALD
    # (eps_max, sigma_m, sigma_p), so its mean is Eq. (48) of those three
    d = cal.build_paper_calibration()
    d["laws"]["sigma_m"] = {"form": "power", "params": {"a": 0.03, "b": 0.12}}
    d["laws"]["sigma_p"] = {"form": "power", "params": {"a": 0.01, "b": 0.16}}
    d["laws"]["mean"] = {"form": "power_mean", "params": {"delta": 0.05317, "eta": 0.16}}
    cor = laws.stochastic(d)
    # 1 - <eps> = C1 beta V^0.2 + 0.03 V^0.12 - 0.01 V^0.16 ~ 0.03 V^0.12 as V -> 0
    delta, eta = cor.small_speed_law(from_ald=True)
    assert eta == pytest.approx(0.12, abs=1e-9)
    assert theory.exponent_theory(cor, from_ald=True) == pytest.approx(2 / 1.12, abs=1e-9)
    # "the calibration's eta" is its mean law's
    assert theory.exponent_theory(cor) == pytest.approx(2 / 1.16, abs=1e-12)
    # for the paper's calibration (Eq. (48) built in) both agree
    paper = laws.stochastic()
    assert theory.exponent_theory(paper, from_ald=True) == pytest.approx(50 / 29, abs=1e-9)


def test_no_exponent_when_widths_dominate():
    d = cal.build_paper_calibration()
    d["laws"]["sigma_m"] = {"form": "power", "params": {"a": 0.3, "b": 0.01}}
    d["laws"]["sigma_p"] = {"form": "eq48", "params": {}}
    d["laws"]["mean"] = {"form": "power_mean", "params": {"delta": 0.05317, "eta": 0.16}}
    d["V_range_mps"] = [0.1, 1.4]
    cor = laws.stochastic(d)
    with pytest.raises(ParameterError, match="not > 0"):
        theory.exponent_theory(cor, from_ald=True)


def test_accurate_inelasticity_equals_naive_formula_at_ordinary_speeds():
    cor = laws.stochastic()
    g = np.geomspace(1e-3, 30.0, 50)
    v = cal.evaluate_calibration(cor.calibration, g)
    m = v["eps_max"] - v["sigma_m"] + v["sigma_p"]
    naive = 1 - m**2 - v["sigma_m"] ** 2 - v["sigma_p"] ** 2
    np.testing.assert_allclose(cor.mean_one_minus_eps2(g), naive, rtol=1e-12, atol=1e-15)
    # and it stays exact where the naive formula has cancelled to nothing
    tiny = np.array([1e-150])
    assert cor.mean_one_minus_eps2(tiny)[0] == pytest.approx(2 * 0.05317 * 1e-150**0.16, rel=1e-6)
