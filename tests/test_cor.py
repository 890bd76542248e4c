"""Tests of model/cor.py: the Padé approximants of the viscoelastic COR, Eq. (9)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bouncelab.errors import ParameterError
from model.cor import (
    C1_SERIES,
    beta_from_material,
    eps_pade14,
    eps_pade36,
    pade14_scalar,
    pade36_scalar,
)

FUNCS = [(eps_pade14, pade14_scalar), (eps_pade36, pade36_scalar)]


@pytest.mark.parametrize("vec, scal", FUNCS)
def test_exactly_one_at_rest(vec, scal):
    assert vec(0.0) == 1.0
    assert scal(0.0, 0.0467) == 1.0
    assert np.all(vec(np.zeros(5)) == 1.0)
    assert vec(3.0, beta=0.0) == 1.0  # beta = 0: elastic limit


@pytest.mark.parametrize("vec, scal", FUNCS)
def test_small_v_expansion(vec, scal):
    """eps = 1 - C1 beta v^(1/5) + O(v*^3): relative error of the slope is O(v*)."""
    beta = 0.0467
    for v in (1e-30, 1e-25, 1e-20, 1e-15):
        s = math.sqrt(beta) * v**0.1
        slope = (1.0 - vec(v, beta=beta)) / (beta * v**0.2)
        # next term of the expansion: relative correction ~ -c1 s (c1 ~ 0.5..1.07)
        assert abs(slope / C1_SERIES - 1.0) < 1.5 * s + 1e-6, (v, slope)


def test_pade_orders_agree_at_small_vstar():
    """[1/4] and [3/6] share the series to O(v*^2); they differ by O(v*^3)."""
    beta = 0.0467
    v = np.logspace(-12, 1, 200)
    s = np.sqrt(beta) * v**0.1
    d = np.abs(eps_pade14(v, beta=beta) - eps_pade36(v, beta=beta))
    assert np.all(d <= 0.05 * s**3 + 1e-12)
    assert np.max(d) < 1e-4  # seed-paper range (v <= 10 m/s): the two are interchangeable


@pytest.mark.parametrize("vec, scal", FUNCS)
def test_monotonic_decrease_and_limits(vec, scal):
    v = np.concatenate([[0.0], np.logspace(-20, 300, 5000), [np.inf]])
    e = vec(v)
    assert np.all(np.isfinite(e))
    assert np.all(np.diff(e) <= 0.0)
    assert np.all(e[:-1] > 0.0) and e[-1] == 0.0
    assert e[0] == 1.0
    # decays as v*^-3 = beta^(-3/2) v^(-3/10)
    big = np.array([1e100, 1e200])
    ratio = vec(big[1]) / vec(big[0])
    assert ratio == pytest.approx(1e-30, rel=1e-6)


@pytest.mark.parametrize("vec, scal", FUNCS)
def test_scalar_kernel_matches_vectorised(vec, scal, rng):
    v = np.concatenate([10 ** rng.uniform(-10, 50, 300), [0.0, np.inf]])
    beta = 0.1
    ref = vec(v, beta=beta)
    got = np.array([scal(x, beta) for x in v])
    np.testing.assert_allclose(got, ref, rtol=1e-14, atol=0)


@pytest.mark.parametrize("vec, scal", FUNCS)
def test_negative_speed_is_speed_and_shapes(vec, scal):
    v = np.array([[0.3, 1.0], [2.0, 5.0]])
    assert np.array_equal(vec(-v), vec(v))
    assert vec(v).shape == (2, 2)
    assert isinstance(vec(1.0), float)
    assert scal(-1.0, 0.0467) == scal(1.0, 0.0467)


def test_huge_array():
    v = np.full(2_000_000, 1.5)
    v[::2] = np.inf
    e = eps_pade14(v)
    assert np.all(np.isfinite(e)) and e[0] == 0.0 and 0.9 < e[1] < 1.0


@pytest.mark.parametrize(
    "v, beta, ok",
    [
        (1.0, 0.0467, True),
        ([0.0, 2.0], 0.2, True),
        (np.nan, 0.0467, False),
        ([1.0, np.nan], 0.0467, False),
        (1.0, -0.1, False),
        (1.0, np.inf, False),
        (1.0, np.nan, False),
        ("fast", 0.0467, False),
        (1.0, "x", False),
    ],
)
@pytest.mark.parametrize("vec", [eps_pade14, eps_pade36])
def test_bad_input(vec, v, beta, ok):
    if ok:
        assert np.all(np.isfinite(vec(v, beta=beta)))
    else:
        with pytest.raises(ParameterError):
            vec(v, beta=beta)


def test_empty_array():
    assert eps_pade14(np.array([])).shape == (0,)


STEEL = dict(
    radius_m=0.003, mass_kg=9e-4, youngs_modulus_Pa=2.0e11, poisson_ratio=0.3, dissipative_A_s=2e-7
)


def test_beta_from_material_hand_computation():
    E_eff = 2.0e11 / (1 - 0.09)
    rho = 4 / 3 * E_eff * math.sqrt(0.003)
    expected = 1.5 * 2e-7 * (rho / 9e-4) ** 0.4
    assert beta_from_material(**STEEL) == pytest.approx(expected, rel=1e-14)


def test_beta_rigid_plate_is_limit_of_stiff_plate():
    rigid = beta_from_material(**STEEL)
    stiff = beta_from_material(**STEEL, plate_youngs_modulus_Pa=1e30, plate_poisson_ratio=0.2)
    assert stiff == pytest.approx(rigid, rel=1e-15)
    # an equally soft plate halves E_eff: beta scales as E_eff^(2/5)
    soft = beta_from_material(**STEEL, plate_youngs_modulus_Pa=2.0e11, plate_poisson_ratio=0.3)
    assert soft == pytest.approx(rigid * 0.5**0.4, rel=1e-14)
    # two identical spheres: R_eff = R/2, m_eff = m/2 -> beta * (1/2)^(1/5) / (1/2)^(2/5)
    pair = beta_from_material(
        **STEEL,
        plate_youngs_modulus_Pa=2.0e11,
        plate_poisson_ratio=0.3,
        plate_radius_m=0.003,
        plate_mass_kg=9e-4,
    )
    assert pair == pytest.approx(soft * 0.5**0.2 / 0.5**0.4, rel=1e-14)


@pytest.mark.parametrize(
    "key, value",
    [
        ("radius_m", 0.0),
        ("mass_kg", -1.0),
        ("youngs_modulus_Pa", np.inf),
        ("poisson_ratio", 0.6),
        ("poisson_ratio", -1.0),
        ("dissipative_A_s", -1e-7),
        ("dissipative_A_s", np.nan),
        ("radius_m", "3mm"),
        ("plate_youngs_modulus_Pa", 0.0),
    ],
)
def test_beta_from_material_bad(key, value):
    assert beta_from_material(**STEEL) > 0
    with pytest.raises(ParameterError, match=key):
        beta_from_material(**{**STEEL, key: value})
