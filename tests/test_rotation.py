"""Exact torque-free rotation of an axisymmetric body.

Tolerances: conservation of L and of the kinetic energy along the analytic solution to
1e-12 relative (rounding only); agreement with a DOP853 integration of Euler's
equations (rtol 1e-12) to 1e-8 in the rotation matrix over ~30 revolutions.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.stats import kstest

from bouncelab.errors import ParameterError
from model.rotation import (
    angular_momentum,
    angular_velocity,
    precession_coefficients,
    random_rotation,
    torque_free_orientation,
)

I_PERP, I_PAR = 3.0e-9, 2.2e-9  # kg m^2: a dumbbell-like prolate body


def _setup(rng):
    R0 = random_rotation(rng)
    W0 = rng.normal(0.0, 50.0, 3)
    L = angular_momentum(R0, W0, I_perp_kgm2=I_PERP, I_par_kgm2=I_PAR)
    return R0, W0, L


def test_angular_momentum_and_energy_conserved(rng):
    R0, W0, L = _setup(rng)
    T0 = 0.5 * W0 @ L
    for t in np.linspace(0.0, 2.0, 41):
        R = torque_free_orientation(R0, L, I_perp_kgm2=I_PERP, I_par_kgm2=I_PAR, t_s=t)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-13)
        W = angular_velocity(R, L, I_perp_kgm2=I_PERP, I_par_kgm2=I_PAR)
        J = R @ np.diag([I_PERP, I_PERP, I_PAR]) @ R.T
        assert np.max(np.abs(J @ W - L)) <= 1e-12 * np.linalg.norm(L)
        assert abs(0.5 * W @ J @ W - T0) <= 1e-12 * T0


def _euler_reference(R0, W0_world, t_end):
    """Euler's equations in the body frame plus dR/dt = R [w_body]x, DOP853."""
    Ib = np.array([I_PERP, I_PERP, I_PAR])
    w0 = R0.T @ W0_world

    def rhs(_t, y):
        R = y[:9].reshape(3, 3)
        w = y[9:]
        dw = np.cross(Ib * w, w) / Ib
        wx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        return np.concatenate([(R @ wx).ravel(), dw])

    sol = solve_ivp(
        rhs,
        (0, t_end),
        np.concatenate([R0.ravel(), w0]),
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        dense_output=True,
    )
    return sol


def test_agrees_with_numerical_euler_integration(rng):
    R0, W0, L = _setup(rng)
    t_end = 2.0  # ~ 30 revolutions at ~100 rad/s
    sol = _euler_reference(R0, W0, t_end)
    for t in np.linspace(0, t_end, 9):
        R = torque_free_orientation(R0, L, I_perp_kgm2=I_PERP, I_par_kgm2=I_PAR, t_s=t)
        Rn = sol.sol(t)[:9].reshape(3, 3)
        assert np.max(np.abs(R - Rn)) < 1e-8


def test_symmetry_axis_closed_form_matches_orientation(rng):
    R0, _, L = _setup(rng)
    A, B, C, wp = precession_coefficients(R0[:, 2].copy(), L, I_PERP)
    assert wp == pytest.approx(np.linalg.norm(L) / I_PERP, rel=1e-15)
    for t in (0.0, 0.013, 0.5, 1.7):
        R = torque_free_orientation(R0, L, I_perp_kgm2=I_PERP, I_par_kgm2=I_PAR, t_s=t)
        e3 = A + B * np.cos(wp * t) + C * np.sin(wp * t)
        assert np.allclose(e3, R[:, 2], atol=1e-13)


def test_isotropic_body_rotates_at_constant_omega(rng):
    R0 = random_rotation(rng)
    W = np.array([3.0, -1.0, 2.0])
    t = 0.7
    R = torque_free_orientation(R0, 2e-9 * W, I_perp_kgm2=2e-9, I_par_kgm2=2e-9, t_s=t)
    # rotation about W by |W| t
    from model.rotation import axis_rotation

    Rw = axis_rotation(W / np.linalg.norm(W), np.linalg.norm(W) * t)
    assert np.allclose(R, Rw @ R0, atol=1e-14)


def test_random_rotations_are_uniform(rng):
    R = random_rotation(rng, 4000)
    assert np.allclose(np.einsum("nji,njk->nik", R, R), np.eye(3), atol=1e-13)
    assert np.allclose(np.linalg.det(R), 1.0)
    # Haar measure: every column is uniform on the sphere, so its z component is U(-1, 1)
    for col in range(3):
        assert kstest(R[:, 2, col], "uniform", args=(-1, 2)).pvalue > 0.01


@pytest.mark.parametrize(
    "R0, I_perp, I_par, message",
    [
        (np.eye(3), I_PERP, I_PAR, None),
        (2 * np.eye(3), I_PERP, I_PAR, "proper rotation"),
        (np.diag([1.0, 1.0, -1.0]), I_PERP, I_PAR, "proper rotation"),
        (np.full((3, 3), np.nan), I_PERP, I_PAR, "finite"),
        (np.eye(3), -1.0, I_PAR, "moments"),
        (np.eye(3), I_PERP, 3 * I_PERP, "impossible"),
    ],
)
def test_bad_input(R0, I_perp, I_par, message):
    L = np.array([0.0, 1e-9, 1e-9])
    if message is None:
        torque_free_orientation(R0, L, I_perp_kgm2=I_perp, I_par_kgm2=I_par, t_s=0.1)
        return
    with pytest.raises(ParameterError, match=message):
        torque_free_orientation(R0, L, I_perp_kgm2=I_perp, I_par_kgm2=I_par, t_s=0.1)
