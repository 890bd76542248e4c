"""Tests of model/impact.py: one rigid-body impact on a plane, Eqs. (4)–(8), (21)–(26)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from bouncelab.errors import ParameterError
from model.impact import (
    CONTACT_LAWS,
    LAW_PAPER,
    _impact_kernel,
    contact_law_code,
    impact_energy_change_kernel,
    kinetic_energy,
    resolve_impact,
    sphere_impact_closed_form,
)

EZ = np.array([0.0, 0.0, 1.0])


def reference_impact(V, Omega, r, M, J, eps_n, eps_t, n):
    """Slow, obvious reference: the 9x9 linear system in (V', Omega', P) by numpy.linalg.solve.

    M (V' - V) = P ; J (Omega' - Omega) = r x P ;
    V' + Omega' x r = v + dv  with dv = -(1 + eps_n)(v.n) n + (eps_t - 1) v_t.
    """
    v = V + np.cross(Omega, r)
    vn = v @ n
    if vn >= 0:
        return np.zeros(3), V.copy(), Omega.copy()
    vt = v - vn * n
    target = v - (1 + eps_n) * vn * n + (eps_t - 1) * vt
    A = np.zeros((9, 9))
    b = np.zeros(9)
    eye = np.eye(3)
    cross_r = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    # rows 0-2: M V' - P = M V
    A[0:3, 0:3] = M * eye
    A[0:3, 6:9] = -eye
    b[0:3] = M * V
    # rows 3-5: J Omega' - [r]x P = J Omega
    A[3:6, 3:6] = J
    A[3:6, 6:9] = -cross_r
    b[3:6] = J @ Omega
    # rows 6-8: V' + Omega' x r = V' - [r]x Omega' = target
    A[6:9, 0:3] = eye
    A[6:9, 3:6] = -cross_r
    b[6:9] = target
    x = np.linalg.solve(A, b)
    return x[6:9], x[0:3], x[3:6]


def random_body(rng, size=0.01):
    """A physical rigid body: radius of gyration 0.3..1.5 times the contact distance."""
    M = 10 ** rng.uniform(-4, 1)
    moments = M * (size * rng.uniform(0.3, 1.5, 2)) ** 2
    moments = np.append(moments, rng.uniform(abs(moments[0] - moments[1]), moments.sum()))
    Q = Rotation.random(random_state=rng).as_matrix()
    J = Q @ np.diag(moments) @ Q.T
    J = 0.5 * (J + J.T)
    return M, J


def random_state(rng, scale):
    V = rng.normal(0, 1, 3)
    Omega = rng.normal(0, 300, 3)
    r = rng.normal(0, 1, 3)
    r *= scale / np.linalg.norm(r)
    if r[2] > 0:
        r[2] = -r[2]
    # make sure the contact point approaches the plane
    v = V + np.cross(Omega, r)
    V[2] -= max(0.0, v[2]) + rng.uniform(0.05, 2.0)
    return V, Omega, r


def contact_L(V, Omega, r, M, J):
    """Angular momentum about the (fixed) contact point: J Omega + M (x_cm - c) x V."""
    return J @ Omega + M * np.cross(-r, V)


@pytest.mark.parametrize("eps_n, eps_t", [(1.0, 1.0), (0.8, 1.0), (0.3, -0.5), (1.0, -1.0), (0, 0)])
def test_general_solver_matches_reference(rng, eps_n, eps_t):
    for _ in range(200):
        size = rng.uniform(1e-3, 0.05)
        M, J = random_body(rng, size)
        V, Omega, r = random_state(rng, size)
        P, Vp, Op = resolve_impact(V, Omega, r, mass_kg=M, inertia_kgm2=J, eps_n=eps_n, eps_t=eps_t)
        Pr, Vr, Or = reference_impact(V, Omega, r, M, J, eps_n, eps_t, EZ)
        np.testing.assert_allclose(P, Pr, rtol=1e-9, atol=1e-12 * np.abs(Pr).max())
        np.testing.assert_allclose(Vp, Vr, rtol=1e-9, atol=1e-10 * np.abs(Vr).max())
        np.testing.assert_allclose(Op, Or, rtol=1e-9, atol=1e-10 * np.abs(Or).max())


def test_contact_velocity_obeys_restitution_law(rng):
    for _ in range(100):
        M, J = random_body(rng)
        V, Omega, r = random_state(rng, 0.01)
        en, et = rng.uniform(0, 1), rng.uniform(-1, 1)
        _, Vp, Op = resolve_impact(V, Omega, r, mass_kg=M, inertia_kgm2=J, eps_n=en, eps_t=et)
        v, vp = V + np.cross(Omega, r), Vp + np.cross(Op, r)
        scale = np.abs(v).max()
        assert vp[2] == pytest.approx(-en * v[2], abs=1e-12 * scale)
        np.testing.assert_allclose(vp[:2], et * v[:2], atol=1e-12 * scale)


def test_energy_identity_and_conservation(rng):
    """dT = P.(v + v')/2 for any impulse; exact conservation for v' = -v (eps_n=1, eps_t=-1)."""
    for _ in range(200):
        size = rng.uniform(1e-3, 0.05)
        M, J = random_body(rng, size)
        V, Omega, r = random_state(rng, size)
        T0 = kinetic_energy(V, Omega, mass_kg=M, inertia_kgm2=J)
        en, et = rng.uniform(0, 1), rng.uniform(-1, 1)
        P, Vp, Op = resolve_impact(V, Omega, r, mass_kg=M, inertia_kgm2=J, eps_n=en, eps_t=et)
        v, vp = V + np.cross(Omega, r), Vp + np.cross(Op, r)
        dT = kinetic_energy(Vp, Op, mass_kg=M, inertia_kgm2=J) - T0
        assert dT == pytest.approx(P @ (v + vp) / 2, rel=1e-9, abs=1e-12 * T0)
        P, Vp, Op = resolve_impact(V, Omega, r, mass_kg=M, inertia_kgm2=J, eps_n=1.0, eps_t=-1.0)
        T1 = kinetic_energy(Vp, Op, mass_kg=M, inertia_kgm2=J)
        assert abs(T1 - T0) <= 1e-12 * T0


def test_eps_n_eps_t_one_conserves_energy_without_tangential_slip(rng):
    """eps_n = eps_t = 1 (paper convention) conserves T when P.v_t = 0, e.g. v_t = 0."""
    for _ in range(200):
        M, J = random_body(rng)
        r = rng.normal(0, 0.01, 3)
        Omega = rng.normal(0, 100, 3)
        V = -np.cross(Omega, r)  # contact point at rest ...
        V[2] -= rng.uniform(0.1, 3)  # ... then moving straight down: v_t = 0
        T0 = kinetic_energy(V, Omega, mass_kg=M, inertia_kgm2=J)
        _, Vp, Op = resolve_impact(V, Omega, r, mass_kg=M, inertia_kgm2=J, eps_n=1.0, eps_t=1.0)
        T1 = kinetic_energy(Vp, Op, mass_kg=M, inertia_kgm2=J)
        assert abs(T1 - T0) <= 1e-12 * T0


def test_eps_t_one_with_slip_exchanges_energy_as_predicted():
    """Documented caveat: with tangential contact velocity, eps_t=+1 gives dT = P.v_t != 0."""
    M, I = 9e-4, 0.4 * 0.003**2
    r = np.array([0.002, 0.0, -np.sqrt(0.003**2 - 0.002**2)])
    V = np.array([0.3, 0.0, -1.0])
    P, Vp, Op = resolve_impact(V, np.zeros(3), r, mass_kg=M, inertia_kgm2=M * I, eps_n=1.0)
    dT = kinetic_energy(Vp, Op, mass_kg=M, inertia_kgm2=M * I) - kinetic_energy(
        V, np.zeros(3), mass_kg=M, inertia_kgm2=M * I
    )
    vt = np.array([0.3, 0.0, 0.0])
    assert dT == pytest.approx(P @ vt, rel=1e-10)
    assert abs(dT) > 1e-3 * 0.5 * M * V @ V


def test_angular_momentum_about_contact_point_conserved(rng):
    for _ in range(300):
        size = rng.uniform(1e-3, 0.05)
        M, J = random_body(rng, size)
        V, Omega, r = random_state(rng, size)
        en, et = rng.uniform(0, 1), rng.uniform(-1, 1)
        _, Vp, Op = resolve_impact(V, Omega, r, mass_kg=M, inertia_kgm2=J, eps_n=en, eps_t=et)
        L0, L1 = contact_L(V, Omega, r, M, J), contact_L(Vp, Op, r, M, J)
        scale = np.abs(J @ Omega).max() + M * np.linalg.norm(r) * np.linalg.norm(V)
        np.testing.assert_allclose(L1, L0, rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("eps_n", [0.0, 0.5, 0.93, 1.0])
def test_sphere_south_pole_gives_eps_n(eps_n):
    R, M = 0.003, 9e-4
    J = 0.4 * M * R**2
    V = np.array([0.0, 0.0, -1.3])
    _, Vp, Op = resolve_impact(V, np.zeros(3), [0, 0, -R], mass_kg=M, inertia_kgm2=J, eps_n=eps_n)
    assert -Vp[2] / V[2] == pytest.approx(eps_n, rel=2e-16, abs=2e-16)  # to rounding
    assert np.all(Op == 0.0) and Vp[0] == 0.0 and Vp[1] == 0.0


def test_closed_form_matches_general_solver(rng):
    R, M = 0.003, 9e-4
    I = 0.4 * R**2
    for _ in range(300):
        rho = rng.uniform(0, 1e-5)
        rxy = rng.uniform(0, 3e-4)
        th = rng.uniform(0, 2 * np.pi)
        r = np.array([rxy * np.cos(th), rxy * np.sin(th), -np.sqrt(R**2 - rxy**2) - rho])
        V = np.array([rng.normal(0, 0.05), rng.normal(0, 0.05), -rng.uniform(0.1, 2)])
        Omega = rng.normal(0, 50, 3)
        en = rng.uniform(0.5, 1)
        p, Vc, Oc, eps = sphere_impact_closed_form(V, Omega, r, inertia_per_mass_m2=I, eps_n=en)
        P, Vp, Op = resolve_impact(V, Omega, r, mass_kg=M, inertia_kgm2=M * I, eps_n=en)
        np.testing.assert_allclose(p * M, P, rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(Vc, Vp, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(Oc, Op, rtol=1e-10, atol=1e-9)
        assert eps == pytest.approx(-Vp[2] / V[2], rel=1e-12)


@pytest.mark.parametrize("vz", [0.0, 1e-3, 2.0])
def test_grazing_or_separating_contact_gives_no_impulse(vz):
    V, Om, r = np.array([0.4, 0.0, vz]), np.zeros(3), np.array([0.0, 0.0, -0.003])
    P, Vp, Op, hit = resolve_impact(
        V, Om, r, mass_kg=1e-3, inertia_kgm2=1e-9, eps_n=0.9, full_output=True
    )
    assert not hit and np.all(P == 0) and np.array_equal(Vp, V) and np.array_equal(Op, Om)


def test_nearly_grazing_contact_is_finite_and_small():
    V = np.array([1.0, 0.0, -1e-14])
    P, Vp, Op, hit = resolve_impact(
        V,
        np.zeros(3),
        [1e-3, 0, -3e-3],
        mass_kg=1e-3,
        inertia_kgm2=1e-9,
        eps_n=0.9,
        full_output=True,
    )
    assert hit and np.all(np.isfinite(P)) and np.abs(P).max() < 1e-15


def test_general_normal_equals_rotated_problem(rng):
    """Rotating the whole problem (plane normal included) rotates the answer."""
    M, J = random_body(rng)
    V, Omega, r = random_state(rng, 0.01)
    Q = Rotation.random(random_state=rng).as_matrix()
    P, Vp, Op = resolve_impact(V, Omega, r, mass_kg=M, inertia_kgm2=J, eps_n=0.7, eps_t=0.2)
    P2, Vp2, Op2 = resolve_impact(
        Q @ V,
        Q @ Omega,
        Q @ r,
        mass_kg=M,
        inertia_kgm2=Q @ J @ Q.T,
        eps_n=0.7,
        eps_t=0.2,
        n=Q @ EZ * 3.0,
    )
    np.testing.assert_allclose(P2, Q @ P, rtol=1e-9, atol=1e-12 * np.abs(P).max())
    np.testing.assert_allclose(Op2, Q @ Op, rtol=1e-9, atol=1e-9 * np.abs(Op).max())


def test_kernel_is_the_public_maths(rng):
    M, J = random_body(rng)
    V, Omega, r = random_state(rng, 0.01)
    a = resolve_impact(V, Omega, r, mass_kg=M, inertia_kgm2=J, eps_n=0.6, eps_t=0.9)
    b = _impact_kernel(V, Omega, r, M, np.linalg.inv(J), 0.6, 0.9, EZ, LAW_PAPER)
    for x, y in zip(a, b[:3], strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-12)
    assert b[3]


finite = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(
    V=st.tuples(finite, finite, st.floats(-3.0, -0.01)),
    Om=st.tuples(finite, finite, finite),
    rdir=st.tuples(finite, finite, st.floats(-1.0, -0.05)),
    size=st.floats(1e-4, 0.05),
    moments=st.tuples(st.floats(0.2, 1.0), st.floats(0.2, 1.0), st.floats(0.05, 1.0)),
    quat=st.tuples(finite, finite, finite, st.floats(0.1, 1.0)),
    en=st.floats(0.0, 1.0),
    et=st.floats(-1.0, 1.0),
)
def test_property_random_bodies(V, Om, rdir, size, moments, quat, en, et):
    """Reference agreement and contact-point angular momentum for arbitrary rigid bodies."""
    a, b, c = moments
    c = abs(a - b) + c * (a + b - abs(a - b))  # triangle inequality, c > 0
    Q = Rotation.from_quat(quat).as_matrix()
    M = 1e-3
    J = M * size**2 * Q @ np.diag([a, b, c]) @ Q.T
    J = 0.5 * (J + J.T)
    r = np.asarray(rdir) / np.linalg.norm(rdir) * size
    V = np.asarray(V)
    Omega = 100 * np.asarray(Om)
    P, Vp, Op, hit = resolve_impact(
        V, Omega, r, mass_kg=M, inertia_kgm2=J, eps_n=en, eps_t=et, full_output=True
    )
    Pr, Vr, Or = reference_impact(V, Omega, r, M, J, en, et, EZ)
    assert hit == bool((V + np.cross(Omega, r))[2] < 0)
    np.testing.assert_allclose(Vp, Vr, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(Op, Or, rtol=1e-8, atol=1e-8 * (1 + np.abs(Or).max()))
    L0, L1 = contact_L(V, Omega, r, M, J), contact_L(Vp, Op, r, M, J)
    scale = np.abs(J @ Omega).max() + M * size * np.linalg.norm(V) + 1e-30
    np.testing.assert_allclose(L1, L0, rtol=0, atol=1e-11 * scale)


GOOD = dict(
    V=[0, 0, -1.0], Omega=[0, 0, 0], r=[0, 0, -0.003], mass_kg=9e-4, inertia_kgm2=3.24e-9, eps_n=0.9
)


@pytest.mark.parametrize(
    "change, ok",
    [
        ({}, True),
        ({"inertia_kgm2": np.diag([1e-9, 2e-9, 2.5e-9])}, True),
        ({"V": [0, 0]}, False),
        ({"V": [0, np.nan, -1]}, False),
        ({"r": "abc"}, False),
        ({"mass_kg": 0.0}, False),
        ({"mass_kg": np.inf}, False),
        ({"eps_n": 1.2}, False),
        ({"eps_n": np.nan}, False),
        ({"eps_t": -2.0}, False),
        ({"inertia_kgm2": -1e-9}, False),
        ({"inertia_kgm2": np.diag([1e-9, 1e-9, 5e-9])}, False),  # violates J1 + J2 >= J3
        ({"inertia_kgm2": [[1e-9, 1e-10, 0], [0, 1e-9, 0], [0, 0, 1e-9]]}, False),  # not symmetric
        ({"n": [0, 0, 0]}, False),
    ],
)
def test_bad_input(change, ok):
    args = {**GOOD, **change}
    V, Om, r = args.pop("V"), args.pop("Omega"), args.pop("r")
    if ok:
        P, _, _ = resolve_impact(V, Om, r, **args)
        assert P[2] > 0
    else:
        with pytest.raises(ParameterError):
            resolve_impact(V, Om, r, **args)


# ------------------------------------------------------------------ contact laws
def reference_frictionless(V, Omega, r, M, J, eps_n, n):
    """Slow reference of the frictionless law: the 7x7 system in (V', Omega', J_n).

    M (V' - V) = J_n n ; J (Omega' - Omega) = J_n r x n ; n.(V' + Omega' x r) = -eps_n v.n.
    """
    vn = (V + np.cross(Omega, r)) @ n
    A = np.zeros((7, 7))
    b = np.zeros(7)
    cross_r = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    A[0:3, 0:3] = M * np.eye(3)
    A[0:3, 6] = -n
    b[0:3] = M * V
    A[3:6, 3:6] = J
    A[3:6, 6] = -np.cross(r, n)
    b[3:6] = J @ Omega
    A[6, 0:3] = n
    A[6, 3:6] = -(n @ cross_r)
    b[6] = -eps_n * vn
    x = np.linalg.solve(A, b)
    return x[6] * n, x[0:3], x[3:6]


def _tilted_normal(rng):
    n = rng.normal(0, 1, 3)
    n[2] = abs(n[2]) + 1.0
    return n / np.linalg.norm(n)


def approaching_cases(rng, count):
    """(M, J, V, Omega, r, n) of random bodies whose contact point approaches the plane,
    every other one with a tilted plane normal."""
    for i in range(count):
        size = rng.uniform(1e-3, 0.05)
        M, J = random_body(rng, size)
        V, Omega, r = random_state(rng, size)
        n = EZ if i % 2 else _tilted_normal(rng)
        if (V + np.cross(Omega, r)) @ n < 0:
            yield M, J, V, Omega, r, n


def test_frictionless_law_matches_reference_and_is_normal(rng):
    for M, J, V, Omega, r, n in approaching_cases(rng, 200):
        en = rng.uniform(0, 1)
        kw = dict(mass_kg=M, inertia_kgm2=J, eps_n=en, n=n, contact="frictionless")
        P, Vp, Op = resolve_impact(V, Omega, r, **kw)
        Pr, Vr, Or = reference_frictionless(V, Omega, r, M, J, en, n)
        np.testing.assert_allclose(P, Pr, rtol=1e-9, atol=1e-12 * np.abs(Pr).max())
        np.testing.assert_allclose(Vp, Vr, rtol=1e-9, atol=1e-10 * np.abs(Vr).max())
        np.testing.assert_allclose(Op, Or, rtol=1e-9, atol=1e-10 * np.abs(Or).max())
        assert np.linalg.norm(np.cross(P, n)) <= 1e-14 * np.linalg.norm(P)
        # J from the effective mass 1/(1/M + (r x n).J^-1 (r x n))
        rn = np.cross(r, n)
        vn = (V + np.cross(Omega, r)) @ n
        J_eff = -(1 + en) * vn / (1 / M + rn @ np.linalg.solve(J, rn))
        assert P @ n == pytest.approx(J_eff, rel=1e-12)


def test_rough_law_is_paper_law_with_opposite_eps_t_bit_for_bit(rng):
    for _ in range(100):
        M, J = random_body(rng)
        V, Omega, r = random_state(rng, 0.01)
        et = rng.uniform(-1, 1)
        kw = dict(mass_kg=M, inertia_kgm2=J, eps_n=rng.uniform(0, 1))
        a = resolve_impact(V, Omega, r, eps_t=et, contact="rough", **kw)
        b = resolve_impact(V, Omega, r, eps_t=-et, contact="paper", **kw)
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x, y)


@pytest.mark.parametrize("contact", CONTACT_LAWS)
def test_each_law_obeys_its_contact_condition(rng, contact):
    """paper: v'_t = eps_t v_t; rough: v'_t = -eps_t v_t; all: v'.n = -eps_n v.n."""
    for M, J, V, Omega, r, n in approaching_cases(rng, 100):
        v = V + np.cross(Omega, r)
        en, et = rng.uniform(0, 1), rng.uniform(-1, 1)
        kw = dict(mass_kg=M, inertia_kgm2=J, eps_n=en, eps_t=et, n=n, contact=contact)
        P, Vp, Op = resolve_impact(V, Omega, r, **kw)
        vp = Vp + np.cross(Op, r)
        scale = np.abs(v).max()
        assert vp @ n == pytest.approx(-en * (v @ n), abs=1e-12 * scale)
        vt, vpt = v - (v @ n) * n, vp - (vp @ n) * n
        if contact == "paper":
            np.testing.assert_allclose(vpt, et * vt, atol=1e-12 * scale)
        elif contact == "rough":
            np.testing.assert_allclose(vpt, -et * vt, atol=1e-12 * scale)
        # impulse through the contact point: angular momentum about it is conserved
        L0, L1 = contact_L(V, Omega, r, M, J), contact_L(Vp, Op, r, M, J)
        sc = np.abs(J @ Omega).max() + M * np.linalg.norm(r) * np.linalg.norm(V)
        np.testing.assert_allclose(L1, L0, rtol=0, atol=1e-12 * sc)


@pytest.mark.parametrize("contact", CONTACT_LAWS)
def test_energy_change_kernel_is_the_kinetic_energy_change(rng, contact):
    for _ in range(100):
        size = rng.uniform(1e-3, 0.05)
        M, J = random_body(rng, size)
        V, Omega, r = random_state(rng, size)
        kw = dict(mass_kg=M, inertia_kgm2=J, eps_n=rng.uniform(0, 1), eps_t=rng.uniform(-1, 1))
        P, Vp, Op = resolve_impact(V, Omega, r, contact=contact, **kw)
        T0 = kinetic_energy(V, Omega, mass_kg=M, inertia_kgm2=J)
        dT = kinetic_energy(Vp, Op, mass_kg=M, inertia_kgm2=J) - T0
        assert impact_energy_change_kernel(V, Omega, r, P, Vp, Op) == pytest.approx(
            dT, rel=1e-9, abs=1e-12 * T0
        )
        if contact == "frictionless":
            assert dT <= 1e-12 * T0  # J (1 - eps_n)(v.n)/2 <= 0


@pytest.mark.parametrize("contact", ["frictionless", "rough"])
def test_elastic_frictionless_and_rough_conserve_energy(rng, contact):
    """eps_n = 1 (and eps_t = 1 for rough): T conserved to 1e-12 for any body and contact;
    the paper's law with eps_n = eps_t = 1 does not (dT = P.v_t)."""
    worst_paper = 0.0
    for M, J, V, Omega, r, n in approaching_cases(rng, 300):
        T0 = kinetic_energy(V, Omega, mass_kg=M, inertia_kgm2=J)
        kw = dict(mass_kg=M, inertia_kgm2=J, eps_n=1.0, eps_t=1.0, n=n)
        _, Vp, Op = resolve_impact(V, Omega, r, contact=contact, **kw)
        assert abs(kinetic_energy(Vp, Op, mass_kg=M, inertia_kgm2=J) - T0) <= 1e-12 * T0
        _, Vp, Op = resolve_impact(V, Omega, r, contact="paper", **kw)
        dT = kinetic_energy(Vp, Op, mass_kg=M, inertia_kgm2=J) - T0
        worst_paper = max(worst_paper, abs(dT) / T0)
    assert worst_paper > 1e-3


def test_frictionless_sphere_closed_form():
    """Sphere, Omega = 0: eps = -1 + (1 + eps_n) I / (I + r_xy^2) (model/distribution.py)."""
    R, M, en = 0.003, 9e-4, 0.9
    I = 0.4 * R**2
    for x in (0.0, 1e-5, 3e-4, 1e-3):
        r = [x, 0.0, -np.sqrt(R**2 - x**2)]
        _, Vp, _ = resolve_impact(
            [0, 0, -1.0],
            [0, 0, 0],
            r,
            mass_kg=M,
            inertia_kgm2=M * I,
            eps_n=en,
            contact="frictionless",
        )
        assert Vp[2] == pytest.approx(-1 + (1 + en) * I / (I + x * x), rel=1e-13)


@pytest.mark.parametrize("bad", ["smooth", "", None, 1])
def test_bad_contact_law(bad):
    with pytest.raises(ParameterError, match="contact"):
        contact_law_code(bad)
    args = dict(GOOD)
    V, Om, r = args.pop("V"), args.pop("Omega"), args.pop("r")
    with pytest.raises(ParameterError, match="contact"):
        resolve_impact(V, Om, r, contact=bad, **args)
