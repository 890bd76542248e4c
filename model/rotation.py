"""Torque-free rotation of a rigid body, solved exactly; random orientations.

Orientation is a rotation matrix ``R`` (world-from-body: a body-frame vector ``b`` is
``R b`` in the world frame); the body frame is principal, axis 3 the symmetry axis.

Axisymmetric body (derived here)
--------------------------------
Principal moments ``I1 = I2 = I_perp`` and ``I3 = I_par``. In free flight the angular
momentum ``L`` (world frame, about the centre of mass) is constant. With the symmetry
axis ``e3 = R e_z`` and ``L3 = L . e3`` (constant too), the angular velocity is

    Omega = J^-1 L = L / I_perp + w_s e3,        w_s = (1/I_par - 1/I_perp) L3,

so ``de3/dt = Omega x e3 = (L / I_perp) x e3``: the symmetry axis precesses about the
fixed direction of ``L`` at the rate ``|L| / I_perp`` on a cone of constant opening.
The whole orientation is ::

    R(t) = Rot(L_hat, |L| t / I_perp)  R(0)  Rot(e_z, w_s t),

since ``dR/dt = [L/I_perp]x R + R [w_s e_z]x = [L/I_perp + w_s e3]x R = [Omega]x R``.
An isotropic body (``I_par = I_perp``) has ``w_s = 0`` and constant ``Omega``. By
Rodrigues' formula the axis is ``e3(t) = A + B cos(phi) + C sin(phi)`` with
``phi = |L| t / I_perp``, ``A = (L_hat . e3) L_hat``, ``B = e3 - A``, ``C = L_hat x e3``;
the bouncing engine uses this form for the lowest point of a dumbbell.

Random orientations are uniform on SO(3) (Haar measure) from unit quaternions drawn
as normalised 4-D Gaussian vectors (Shoemake 1992).

References
----------
L. D. Landau and E. M. Lifshitz, *Mechanics*, Sec. 33 (free symmetric top);
K. Shoemake, Graphics Gems III (1992), uniform random rotations; seed paper Sec. 2.3.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from model.errors import ParameterError


@njit(cache=True)
def axis_rotation(axis, angle):
    """Rotation matrix about the unit vector ``axis`` by ``angle`` (rad), Rodrigues; njit."""
    x, y, z = axis[0], axis[1], axis[2]
    c = math.cos(angle)
    s = math.sin(angle)
    C = 1.0 - c
    R = np.empty((3, 3))
    R[0, 0] = c + x * x * C
    R[0, 1] = x * y * C - z * s
    R[0, 2] = x * z * C + y * s
    R[1, 0] = y * x * C + z * s
    R[1, 1] = c + y * y * C
    R[1, 2] = y * z * C - x * s
    R[2, 0] = z * x * C - y * s
    R[2, 1] = z * y * C + x * s
    R[2, 2] = c + z * z * C
    return R


@njit(cache=True)
def precession_coefficients(e3, Lvec, I_perp):
    """``A, B, C`` vectors and rate ``w_p`` of ``e3(t) = A + B cos(w_p t) + C sin(w_p t)``; njit."""
    Ln = math.sqrt(Lvec[0] ** 2 + Lvec[1] ** 2 + Lvec[2] ** 2)
    A = e3.copy()
    B = np.zeros(3)
    C = np.zeros(3)
    if Ln == 0.0:
        return A, B, C, 0.0
    lx, ly, lz = Lvec[0] / Ln, Lvec[1] / Ln, Lvec[2] / Ln
    d = lx * e3[0] + ly * e3[1] + lz * e3[2]
    A[0] = d * lx
    A[1] = d * ly
    A[2] = d * lz
    for i in range(3):
        B[i] = e3[i] - A[i]
    C[0] = ly * e3[2] - lz * e3[1]
    C[1] = lz * e3[0] - lx * e3[2]
    C[2] = lx * e3[1] - ly * e3[0]
    return A, B, C, Ln / I_perp


@njit(cache=True)
def _orientation_kernel(R0, Lvec, I_perp, I_par, t):
    Ln = math.sqrt(Lvec[0] ** 2 + Lvec[1] ** 2 + Lvec[2] ** 2)
    if Ln == 0.0:
        return R0.copy()
    lhat = Lvec / Ln
    e3 = R0[:, 2]
    L3 = Lvec[0] * e3[0] + Lvec[1] * e3[1] + Lvec[2] * e3[2]
    ws = (1.0 / I_par - 1.0 / I_perp) * L3
    ez = np.array([0.0, 0.0, 1.0])
    return axis_rotation(lhat, Ln * t / I_perp) @ R0 @ axis_rotation(ez, ws * t)


def _rot(name, R):
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise ParameterError(f"{name}: must be a finite (3, 3) rotation matrix")
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise ParameterError(f"{name}: must be a proper rotation matrix (R^T R = 1, det R = +1)")
    return R


def _moments(I_perp, I_par):
    try:
        a, b = float(I_perp), float(I_par)
    except (TypeError, ValueError):
        raise ParameterError("I_perp_kgm2, I_par_kgm2: must be numbers") from None
    if not (math.isfinite(a) and math.isfinite(b) and a > 0 and b > 0):
        raise ParameterError(
            f"moments of inertia must be finite and > 0, got {I_perp!r}, {I_par!r}"
        )
    if b > 2.0 * a * (1 + 1e-12):
        raise ParameterError(f"I_par = {b:g} > 2 I_perp = {2 * a:g} is impossible for a rigid body")
    return a, b


def torque_free_orientation(R0, L_world, *, I_perp_kgm2, I_par_kgm2, t_s):
    """Orientation at time ``t_s`` of a free axisymmetric (or isotropic) body, exact.

    Parameters
    ----------
    R0 : array_like, shape (3, 3)
        Orientation at ``t = 0`` (world-from-body; column 3 is the symmetry axis).
    L_world : array_like, shape (3,)
        Angular momentum about the centre of mass, world frame, kg m^2/s (constant).
    I_perp_kgm2, I_par_kgm2 : float
        Principal moments ``I1 = I2`` and ``I3``.
    t_s : float
        Time, s.

    Returns
    -------
    R : ndarray, shape (3, 3)

    References
    ----------
    Landau & Lifshitz, *Mechanics* Sec. 33; module docstring.
    """
    R0 = _rot("R0", R0)
    L = np.asarray(L_world, dtype=float)
    if L.shape != (3,) or not np.all(np.isfinite(L)):
        raise ParameterError("L_world: must be 3 finite numbers")
    a, b = _moments(I_perp_kgm2, I_par_kgm2)
    return _orientation_kernel(R0, L, a, b, float(t_s))


def angular_velocity(R, L_world, *, I_perp_kgm2, I_par_kgm2):
    """World angular velocity ``Omega = J^-1 L = L/I_perp + (1/I_par - 1/I_perp) (L.e3) e3``."""
    R = np.asarray(R, dtype=float)
    L = np.asarray(L_world, dtype=float)
    e3 = R[:, 2]
    return L / I_perp_kgm2 + (1.0 / I_par_kgm2 - 1.0 / I_perp_kgm2) * (L @ e3) * e3


def angular_momentum(R, Omega_world, *, I_perp_kgm2, I_par_kgm2):
    """World angular momentum ``L = J Omega``, ``J = I_perp 1 + (I_par - I_perp) e3 e3^T``."""
    R = np.asarray(R, dtype=float)
    W = np.asarray(Omega_world, dtype=float)
    e3 = R[:, 2]
    return I_perp_kgm2 * W + (I_par_kgm2 - I_perp_kgm2) * (W @ e3) * e3


def random_rotation(rng, size=None):
    """Rotation matrices uniform on SO(3) (Haar measure).

    Parameters
    ----------
    rng : numpy.random.Generator
    size : int, optional
        Number of matrices; ``None`` for one.

    Returns
    -------
    R : ndarray, shape (3, 3) or (size, 3, 3)

    References
    ----------
    K. Shoemake, Graphics Gems III (1992): a normalised 4-D Gaussian is a uniform unit
    quaternion, and unit quaternions cover SO(3) uniformly (twice).
    """
    n = 1 if size is None else int(size)
    q = rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    R = np.empty((n, 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - z * w)
    R[:, 0, 2] = 2 * (x * z + y * w)
    R[:, 1, 0] = 2 * (x * y + z * w)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - x * w)
    R[:, 2, 0] = 2 * (x * z - y * w)
    R[:, 2, 1] = 2 * (y * z + x * w)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R[0] if size is None else R


def random_unit_vectors(rng, size):
    """``size`` unit vectors uniform on the sphere, shape (size, 3)."""
    v = rng.standard_normal((int(size), 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)
