"""Sphere and dumbbell geometry: exact volume and inertia of the union of two spheres.

Tolerances: the closed forms are checked against their limits to 1e-12 (exact
identities, rounding only) and against Monte Carlo integration to 5 standard errors
(each below 1e-3 relative with the sample sizes used).
"""

import math

import numpy as np
import pytest

from bouncelab.errors import ParameterError
from model.bodies import Dumbbell, Sphere, cap_moments, dumbbell_geometry
from model.rotation import random_rotation

A = 0.003


def _mc_moments(a, L, rng, n=4_000_000):
    """Volume and second moments of the union by hit-or-miss Monte Carlo (box sampling)."""
    c = 0.5 * L
    lo = np.array([-a, -a, -a - c])
    hi = np.array([a, a, a + c])
    box = np.prod(hi - lo)
    acc = {"V": [], "Ipar": [], "Iperp": []}
    for _ in range(4):
        p = lo + (hi - lo) * rng.random((n // 4, 3))
        x, y, z = p.T
        inside = (x * x + y * y + (z - c) ** 2 <= a * a) | (x * x + y * y + (z + c) ** 2 <= a * a)
        acc["V"].append(inside * box)
        acc["Ipar"].append(inside * (x * x + y * y) * box)
        acc["Iperp"].append(inside * (x * x + z * z) * box)
    out = {}
    for k, v in acc.items():
        v = np.concatenate(v)
        out[k] = (v.mean(), v.std() / math.sqrt(v.size))
    return out


@pytest.mark.parametrize("L_over_a", [0.1, 1.0, 1.8])
def test_dumbbell_inertia_matches_monte_carlo(L_over_a, rng):
    V, Ipar, Iperp = dumbbell_geometry(A, L_over_a * A)
    mc = _mc_moments(A, L_over_a * A, rng)
    for name, exact in (("V", V), ("Ipar", Ipar), ("Iperp", Iperp)):
        mean, se = mc[name]
        assert se / exact < 1e-3
        assert abs(mean - exact) < 5 * se, (name, mean, exact, se)


def test_limits_sphere_and_touching_spheres():
    # L -> 0: one sphere, I = 2/5 M a^2
    d = Dumbbell(A, L_m=0.0, mass_kg=1.0)
    assert d.volume_m3 == pytest.approx(4 / 3 * math.pi * A**3, rel=1e-14)
    assert d.I_par_kgm2 == pytest.approx(0.4 * A * A, rel=1e-12)
    assert d.I_perp_kgm2 == pytest.approx(0.4 * A * A, rel=1e-12)
    # L -> 2a: two touching spheres, I_par = 2/5 M a^2, I_perp = 7/5 M a^2
    L = 2 * A * (1 - 1e-9)
    d = Dumbbell(A, L_m=L, mass_kg=1.0)
    assert d.volume_m3 == pytest.approx(8 / 3 * math.pi * A**3, rel=1e-12)
    assert d.I_par_kgm2 == pytest.approx(0.4 * A * A, rel=1e-12)
    assert d.I_perp_kgm2 == pytest.approx(0.4 * A * A + (L / 2) ** 2, rel=1e-12)
    assert d.I_perp_kgm2 == pytest.approx(1.4 * A * A, rel=1e-8)


def test_cap_moments_of_a_hemisphere():
    # h = a: the cap is a hemisphere; I_zz = (2/5) m a^2 with m = 2 pi a^3 / 3, and
    # I_xx about the base centre equals I_zz by symmetry of the full sphere
    V, Izz, Ixx = cap_moments(A, A)
    assert V == pytest.approx(2 / 3 * math.pi * A**3, rel=1e-14)
    assert Izz == pytest.approx(0.4 * V * A * A, rel=1e-14)
    assert Ixx == pytest.approx(Izz, rel=1e-14)


def test_small_eccentricity_is_continuous():
    I0 = Dumbbell(A, L_m=0.0, mass_kg=1.0).inertia_body_kgm2
    I1 = Dumbbell(A, L_over_R=1e-8, mass_kg=1.0).inertia_body_kgm2
    assert np.allclose(I0, I1, rtol=1e-7, atol=0)


def test_mass_from_density_uses_the_union_volume():
    d = Dumbbell(A, L_over_R=0.5, density_kgpm3=7800.0)
    assert d.mass_kg == pytest.approx(7800.0 * d.volume_m3, rel=1e-15)
    s = Sphere(A, density_kgpm3=7800.0)
    assert s.mass_kg == pytest.approx(7800.0 * 4 / 3 * math.pi * A**3, rel=1e-15)
    assert s.inertia_body_kgm2[0, 0] == pytest.approx(0.4 * s.mass_kg * A * A)


def test_support_and_lowest_point_against_surface_sampling(rng):
    d = Dumbbell(A, L_over_R=0.3, mass_kg=1e-3)
    # dense points on both sphere surfaces (body frame)
    u = rng.standard_normal((200_000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    pts = np.concatenate([d.centres_body_m[0] + A * u, d.centres_body_m[1] + A * u])
    for R in random_rotation(rng, 20):
        w = pts @ R.T
        r, part = d.lowest_point(R)
        assert r[2] <= w[:, 2].min() + 1e-15
        assert r[2] == pytest.approx(w[:, 2].min(), abs=A * 1e-3)
        assert d.support(R) == pytest.approx(-r[2], rel=1e-14)
        assert d.extent_min_m <= d.support(R) <= d.extent_max_m
        assert part == int(np.argmin((R @ d.centres_body_m.T)[2]))
    assert d.extent_max_m == pytest.approx(A * 1.15)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(radius_m=A, L_over_R=0.02, mass_kg=1e-3), None),
        (dict(radius_m=A, L_over_R=2.0, mass_kg=1e-3), "L_over_R"),
        (dict(radius_m=A, L_over_R=-0.1, mass_kg=1e-3), "L_over_R"),
        (dict(radius_m=A, L_over_R=math.nan, mass_kg=1e-3), "L_over_R"),
        (dict(radius_m=A, L_m=2 * A, mass_kg=1e-3), "L_m"),
        (dict(radius_m=-A, L_over_R=0.1, mass_kg=1e-3), "radius_m"),
        (dict(radius_m=A, L_over_R=0.1), "exactly one of mass_kg"),
        (dict(radius_m=A, L_over_R=0.1, mass_kg=1e-3, density_kgpm3=7800.0), "exactly one"),
        (dict(radius_m=A, L_over_R=0.1, mass_kg=0.0), "mass_kg"),
        (dict(radius_m=A, L_over_R=0.1, L_m=0.0, mass_kg=1.0), "exactly one of L_m"),
    ],
)
def test_bad_dumbbells_are_named(kwargs, message):
    if message is None:
        assert (
            Dumbbell(
                **{k: v for k, v in kwargs.items() if k != "radius_m"}, radius_m=kwargs["radius_m"]
            ).mass_kg
            > 0
        )
        return
    with pytest.raises(ParameterError, match=message):
        Dumbbell(**kwargs)
