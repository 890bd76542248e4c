"""Impact of a rigid body on a plane through one contact point, seed paper Eqs. (4)–(8).

Derivation (re-derived here; the extracted paper text is garbled)
-----------------------------------------------------------------
A rigid body (mass ``M``, inertia tensor ``J`` about its centre of mass, world frame)
with centre-of-mass velocity ``V`` and angular velocity ``Omega`` touches the plane
(unit normal ``n``, pointing from the plane into the body's half-space) at the point
``r`` relative to its centre of mass. An instantaneous impulse ``P`` acting at the
contact point changes, Eq. (4),

    dV = P / M,        dOmega = J^-1 (r x P).

The velocity of the body's material point at the contact, Eq. (5), is
``v = V + Omega x r``, so its change is

    dv = dV + dOmega x r = P/M + (J^-1 (r x P)) x r
       = [ (1/M) 1 - [r]x J^-1 [r]x ] P  =:  K P,

with ``[r]x`` the cross-product matrix (``[r]x a = r x a``); we used
``(J^-1 (r x P)) x r = -[r]x J^-1 [r]x P``. ``K`` is symmetric and positive definite
(``-[r]x J^-1 [r]x = [r]x^T J^-1 [r]x``), all its eigenvalues are ``>= 1/M``, so the
system is always well posed. The microscopic restitution law, Eqs. (6)–(7), prescribes

    dv = -(1 + eps_n)(v.n) n + (eps_t - 1) v_t,     v_t = v - (v.n) n,

i.e. ``v'.n = -eps_n v.n`` and ``v'.t = eps_t v.t`` along the direction ``t`` of the
tangential contact velocity (the third direction is untouched). When ``v_t = 0`` the
tangential part vanishes and no direction ``t`` is needed. Solving ``K P = dv`` is
Eq. (8); it holds for any inertia tensor.

Contact laws (``law``; the scene's ``[ball] contact``)
------------------------------------------------------
One solver serves three laws. Each prescribes (part of) the post-impact contact
velocity ``v'``; the impulse follows from ``K`` and the target velocity change
``dv = v' - v``, restricted to the directions the law constrains:

* ``"paper"`` (code 0, the default): Eqs. (6)–(7) as the seed writes them,
  ``v'.n = -eps_n v.n`` and ``v'_t = eps_t v_t`` (``eps_t = 1``, the seed's choice,
  keeps the whole tangential contact velocity), so ``dv = -(1 + eps_n)(v.n) n +
  (eps_t - 1) v_t`` and ``P = K^-1 dv`` (all three directions constrained). For an
  off-centre contact (``r`` not parallel to ``n``) a tangential, friction-like impulse
  is needed to keep ``v_t``; the kinetic energy changes by ``dT = P.(v + v')/2``,
  which is not zero even for ``eps_n = 1`` (it is ``P.v_t`` for ``eps_t = 1``).
* ``"frictionless"`` (code 1): a smooth body on a smooth plate: the impulse is purely
  normal, ``P = J n``, and only the normal row of the condition is imposed,
  ``n.(K J n) = -(1 + eps_n)(v.n)``, i.e. the projection of ``K P = dv`` on ``n``:

      J = -(1 + eps_n)(v.n) / (n.K.n),   n.K.n = 1/M + (r x n).J^-1 (r x n)

  (``1/(n.K.n)`` is the effective mass of the contact). The tangential contact
  velocity changes by whatever the normal impulse gives it. ``dT = J (v.n + v'.n)/2 =
  J (1 - eps_n)(v.n)/2 <= 0``: exactly conserving for ``eps_n = 1``.
* ``"rough"`` (code 2): the perfectly rough contact with elastic tangential
  restitution: ``v'.n = -eps_n v.n`` and ``v'_t = -eps_t v_t`` (``eps_t`` in [-1, 1];
  ``eps_t = 1``, the default, reverses the tangential contact velocity), so ``dv =
  -(1 + eps_n)(v.n) n - (1 + eps_t) v_t`` and ``P = K^-1 dv``. For ``eps_n = eps_t = 1``,
  ``v' = -v`` and ``dT = P.(v + v')/2 = 0`` exactly. The "rough" law with ``eps_t`` is
  the "paper" law with ``-eps_t``; the two conventions are kept apart so that each law's
  default (``eps_t = 1``) is its natural limit.

Sign convention of ``eps_t`` (important)
----------------------------------------
We follow the paper's Eq. (7): ``eps_t = 1`` (the paper's choice and our default)
leaves the tangential *contact* velocity unchanged; ``eps_t = -1`` reverses it. The
kinetic energy change of any impulsive contact is ``dT = P . (v + v')/2``. Hence the
collision is exactly energy conserving for ``eps_n = 1, eps_t = -1`` (``v' = -v``),
but for ``eps_n = eps_t = 1`` it is so only when ``P . v_t = 0`` (e.g. no tangential
contact velocity, or a sphere hit on its south pole): in general the paper's
``eps_t = 1`` rule exchanges a small amount of energy, ``dT = P . v_t``. The angular
momentum about the contact point, ``L_c = J Omega - M r x V``, is conserved for every
``eps_n, eps_t`` because the impulse acts through that point.

Closed form for a sphere (Eqs. (21)–(26), re-derived)
-----------------------------------------------------
For an isotropic body ``J = M I 1`` (``I = J/M``, ``2R^2/5`` for a solid sphere),
``n = e_z``, ``eps_t = 1``: ``K = (1/M)[(1 + r^2/I) 1 - r r^T / I]`` whose inverse is
``K^-1 = M (I 1 + r r^T)/(I + r^2)``. With ``dv = -(1 + eps_n) v_z e_z`` and
``v_z = V_z + Omega_x r_y - Omega_y r_x`` this gives

    P      = -k M (r_x r_z, r_y r_z, I + r_z^2),   k = (1 + eps_n) v_z / (r^2 + I),
    V'     = V - k (r_x r_z, r_y r_z, I + r_z^2),
    Omega' = Omega - k (r_y, -r_x, 0),
    eps    = -V'_z / V_z = -1 + k (I + r_z^2) / V_z .

(The paper's Eq. (22) as extracted carries an extra factor ``(I + r_z^2)`` in ``K``
and Eq. (25) a ``+`` sign; both are inconsistent with Eqs. (4), (8), (21) and (23),
and the forms above are the ones that solve Eq. (8). Tests check them against the
general solver.)

References
----------
Seed paper Eqs. (1), (4)–(8), (20)–(26).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from model.errors import ParameterError

LAW_PAPER, LAW_FRICTIONLESS, LAW_ROUGH = 0, 1, 2  # codes of the contact laws (module docstring)
CONTACT_LAWS = ("paper", "frictionless", "rough")  # names, index = code


@njit(cache=True)
def _impact_kernel(V, Omega, r, mass, Jinv, eps_n, eps_t, n, law):
    """Solve Eq. (8) for one contact under a contact law; njit, trusts its input.

    Parameters
    ----------
    V, Omega, r, n : ndarray, shape (3,)
        Centre-of-mass velocity (m/s), angular velocity (rad/s), contact vector from
        the centre of mass (m) and unit plane normal, world frame.
    mass : float
        Mass in kg.
    Jinv : ndarray, shape (3, 3)
        Inverse of the world-frame inertia tensor about the centre of mass, 1/(kg m^2).
    eps_n, eps_t : float
        Microscopic normal and tangential COR (``eps_t`` in the convention of ``law``).
    law : int
        ``LAW_PAPER``, ``LAW_FRICTIONLESS`` or ``LAW_ROUGH`` (module docstring).

    Returns
    -------
    P, V_post, Omega_post : ndarray, shape (3,)
        Impulse (N s) and post-impact velocities.
    impacted : bool
        False when the contact point is not approaching the plane (``v.n >= 0``):
        then ``P = 0`` and the velocities are returned unchanged.
    """
    # contact velocity v = V + Omega x r
    vx = V[0] + Omega[1] * r[2] - Omega[2] * r[1]
    vy = V[1] + Omega[2] * r[0] - Omega[0] * r[2]
    vz = V[2] + Omega[0] * r[1] - Omega[1] * r[0]
    vn = vx * n[0] + vy * n[1] + vz * n[2]
    P = np.zeros(3)
    Vp = V.copy()
    Op = Omega.copy()
    if not vn < 0.0:
        return P, Vp, Op, False
    tx = vx - vn * n[0]
    ty = vy - vn * n[1]
    tz = vz - vn * n[2]
    a = -(1.0 + eps_n) * vn
    # tangential target v'_t = (1 + b) v_t: paper keeps eps_t v_t, rough reverses it
    b = eps_t - 1.0 if law == LAW_PAPER else -eps_t - 1.0
    d0 = a * n[0] + b * tx
    d1 = a * n[1] + b * ty
    d2 = a * n[2] + b * tz
    # K = (1/M) 1 - [r]x Jinv [r]x
    S = np.zeros((3, 3))
    S[0, 1] = -r[2]
    S[0, 2] = r[1]
    S[1, 0] = r[2]
    S[1, 2] = -r[0]
    S[2, 0] = -r[1]
    S[2, 1] = r[0]
    K = -(S @ Jinv @ S)
    inv_m = 1.0 / mass
    K[0, 0] += inv_m
    K[1, 1] += inv_m
    K[2, 2] += inv_m
    # symmetrise (K is symmetric in exact arithmetic) and solve by the adjugate:
    # K >= (1/M) 1, so det K >= M^-3 > 0 and the solve is well conditioned.
    k00 = K[0, 0]
    k11 = K[1, 1]
    k22 = K[2, 2]
    k01 = 0.5 * (K[0, 1] + K[1, 0])
    k02 = 0.5 * (K[0, 2] + K[2, 0])
    k12 = 0.5 * (K[1, 2] + K[2, 1])
    c00 = k11 * k22 - k12 * k12
    c01 = k02 * k12 - k01 * k22
    c02 = k01 * k12 - k02 * k11
    c11 = k00 * k22 - k02 * k02
    c12 = k01 * k02 - k00 * k12
    c22 = k00 * k11 - k01 * k01
    if law == LAW_FRICTIONLESS:
        # P = J n with n.K.J n = a: the normal row of K P = dv (module docstring)
        nKn = (
            k00 * n[0] * n[0]
            + k11 * n[1] * n[1]
            + k22 * n[2] * n[2]
            + 2.0 * (k01 * n[0] * n[1] + k02 * n[0] * n[2] + k12 * n[1] * n[2])
        )
        J = a / nKn
        for i in range(3):
            P[i] = J * n[i]
        return _apply_impulse(V, Omega, r, P, inv_m, Jinv)
    det = k00 * c00 + k01 * c01 + k02 * c02
    P[0] = (c00 * d0 + c01 * d1 + c02 * d2) / det
    P[1] = (c01 * d0 + c11 * d1 + c12 * d2) / det
    P[2] = (c02 * d0 + c12 * d1 + c22 * d2) / det
    # one step of iterative refinement: residual to ~1 ulp of the solve
    e0 = d0 - (k00 * P[0] + k01 * P[1] + k02 * P[2])
    e1 = d1 - (k01 * P[0] + k11 * P[1] + k12 * P[2])
    e2 = d2 - (k02 * P[0] + k12 * P[1] + k22 * P[2])
    P[0] += (c00 * e0 + c01 * e1 + c02 * e2) / det
    P[1] += (c01 * e0 + c11 * e1 + c12 * e2) / det
    P[2] += (c02 * e0 + c12 * e1 + c22 * e2) / det
    return _apply_impulse(V, Omega, r, P, inv_m, Jinv)


@njit(cache=True)
def _apply_impulse(V, Omega, r, P, inv_m, Jinv):
    """Eq. (4): (P, V + P/M, Omega + J^-1 (r x P), True)."""
    Vp = np.empty(3)
    Op = np.empty(3)
    for i in range(3):
        Vp[i] = V[i] + P[i] * inv_m
    Lx = r[1] * P[2] - r[2] * P[1]
    Ly = r[2] * P[0] - r[0] * P[2]
    Lz = r[0] * P[1] - r[1] * P[0]
    for i in range(3):
        Op[i] = Omega[i] + Jinv[i, 0] * Lx + Jinv[i, 1] * Ly + Jinv[i, 2] * Lz
    return P, Vp, Op, True


@njit(cache=True)
def impact_energy_change_kernel(V, Omega, r, P, Vp, Op):
    """Kinetic energy change ``dT = P.(v + v')/2`` (J) of an impulse ``P`` at ``r``.

    ``v = V + Omega x r``, ``v' = V' + Omega' x r``. This is an identity of Eq. (4) for
    any impulse through the contact point: ``dT = P.(V + V')/2 + (r x P).(Omega +
    Omega')/2``. njit (the engines record it per impact).
    """
    s = 0.0
    for i in range(3):
        j = (i + 1) % 3
        k = (i + 2) % 3
        wr = (Omega[j] + Op[j]) * r[k] - (Omega[k] + Op[k]) * r[j]
        s += P[i] * (V[i] + Vp[i] + wr)
    return 0.5 * s


@njit(cache=True)
def _sphere_closed_form_kernel(V, Omega, r, I_m2, eps_n):
    """Eqs. (21)–(26) (``n = e_z``, ``eps_t = 1``, ``J = M I 1``); returns (P/M, V', Omega')."""
    vz = V[2] + Omega[0] * r[1] - Omega[1] * r[0]
    r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
    k = (1.0 + eps_n) * vz / (r2 + I_m2)
    p = np.empty(3)
    p[0] = -k * r[0] * r[2]
    p[1] = -k * r[1] * r[2]
    p[2] = -k * (I_m2 + r[2] * r[2])
    Vp = V + p
    Op = Omega.copy()
    Op[0] -= k * r[1]
    Op[1] += k * r[0]
    return p, Vp, Op


def _vec3(name, x):
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: must be 3 numbers, got {x!r}") from None
    if a.shape != (3,):
        raise ParameterError(f"{name}: must have shape (3,), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{name}: must be finite, got {a.tolist()}")
    return a


def _scalar(name, x, lo, hi, *, lo_open=False):
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: must be a number, got {x!r}") from None
    if not math.isfinite(v) or v < lo or v > hi or (lo_open and v == lo):
        rng = f"({lo}, {hi}]" if lo_open else f"[{lo}, {hi}]"
        raise ParameterError(f"{name}: must be finite and in {rng}, got {x!r}")
    return v


def valid_inertia(inertia_kgm2):
    """Check a (3, 3) inertia tensor (symmetric, positive definite); return it and its inverse."""
    try:
        J = np.asarray(inertia_kgm2, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(
            f"inertia_kgm2: must be a (3, 3) array, got {inertia_kgm2!r}"
        ) from None
    if J.ndim == 0:
        J = np.eye(3) * J  # isotropic body given by one number
    if J.shape != (3, 3) or not np.all(np.isfinite(J)):
        raise ParameterError(f"inertia_kgm2: must be a finite (3, 3) tensor, got shape {J.shape}")
    scale = np.max(np.abs(J))
    if scale == 0 or not np.allclose(J, J.T, rtol=1e-10, atol=1e-12 * scale):
        raise ParameterError("inertia_kgm2: must be a non-zero symmetric (3, 3) tensor")
    w = np.linalg.eigvalsh(J)
    if w[0] <= 0:
        raise ParameterError(f"inertia_kgm2: must be positive definite, eigenvalues {w.tolist()}")
    if w[0] + w[1] < w[2] * (1 - 1e-9):
        raise ParameterError(
            f"inertia_kgm2: principal moments {w.tolist()} violate the triangle inequality "
            "J1 + J2 >= J3 of any rigid body"
        )
    J = 0.5 * (J + J.T)
    return J, np.linalg.inv(J)


def contact_law_code(contact):
    """Code (``LAW_*``) of a contact law name in :data:`CONTACT_LAWS`; ParameterError if unknown."""
    if contact not in CONTACT_LAWS:
        raise ParameterError(f"contact: must be one of {', '.join(CONTACT_LAWS)}, got {contact!r}")
    return CONTACT_LAWS.index(contact)


def resolve_impact(
    V,
    Omega,
    r,
    *,
    mass_kg,
    inertia_kgm2,
    eps_n,
    eps_t=1.0,
    n=(0.0, 0.0, 1.0),
    contact="paper",
    full_output=False,
):
    """Impulse and post-impact velocities of a rigid body hitting a plane, Eqs. (4)–(8).

    Parameters
    ----------
    V : array_like, shape (3,)
        Centre-of-mass velocity before the impact, m/s (world frame).
    Omega : array_like, shape (3,)
        Angular velocity before the impact, rad/s (world frame).
    r : array_like, shape (3,)
        Contact point relative to the centre of mass, m (world frame).
    mass_kg : float
        Mass, kg (> 0).
    inertia_kgm2 : array_like, shape (3, 3) or float
        World-frame inertia tensor about the centre of mass, kg m^2 (a number means
        an isotropic body, ``J = j 1``).
    eps_n : float
        Microscopic normal COR in [0, 1], already evaluated (e.g. Eq. (9) at the
        normal contact speed).
    eps_t : float, optional
        Microscopic tangential COR in [-1, 1]. ``contact="paper"``: Eq. (7) convention,
        1 (default, the paper's choice) keeps the tangential contact velocity, -1
        reverses it; ``"rough"``: ``v'_t = -eps_t v_t``, 1 (default) reverses it;
        ``"frictionless"``: not used.
    n : array_like, shape (3,), optional
        Plane normal pointing into the body's side (normalised here).
    contact : {"paper", "frictionless", "rough"}, optional
        Contact law (module docstring); "paper" is Eqs. (6)–(8) as the seed writes them.
    full_output : bool, optional
        Also return ``impacted`` (False when the contact point does not approach the
        plane, ``v.n >= 0``: grazing or separating contact, then ``P = 0`` and the
        velocities are returned unchanged).

    Returns
    -------
    P : ndarray, shape (3,)
        Impulse on the body, N s.
    V_post, Omega_post : ndarray, shape (3,)
        Post-impact velocities (m/s, rad/s).
    impacted : bool
        Only with ``full_output=True``.

    Examples
    --------
    An off-centre contact of a spinning body (``r x n != 0``), elastic (``eps_n = 1``):
    the paper's law changes the kinetic energy, the other two conserve it.

    >>> W0, J = [0.0, 50.0, 0.0], 3.6e-9  # rad/s; kg m^2 (1 g sphere, R = 3 mm)
    >>> T0 = kinetic_energy([0, 0, -1.0], W0, mass_kg=1e-3, inertia_kgm2=J)
    >>> for law in ("paper", "frictionless", "rough"):
    ...     P, V1, W1 = resolve_impact([0, 0, -1.0], W0, [3e-4, 0, -3e-3], mass_kg=1e-3,
    ...                                inertia_kgm2=J, eps_n=1.0, contact=law)
    ...     dT = kinetic_energy(V1, W1, mass_kg=1e-3, inertia_kgm2=J) - T0
    ...     print(law, round(dT / T0, 4) + 0.0, round(V1[2], 4))
    paper 0.0428 1.0156
    frictionless 0.0 0.9805
    rough 0.0 0.9943

    References
    ----------
    Seed paper Eqs. (4)–(8); derivation in the module docstring.
    """
    law = contact_law_code(contact)
    V = _vec3("V", V)
    Omega = _vec3("Omega", Omega)
    r = _vec3("r", r)
    n = _vec3("n", n)
    norm = np.linalg.norm(n)
    if norm == 0:
        raise ParameterError("n: plane normal must be non-zero")
    n = n / norm
    mass = _scalar("mass_kg", mass_kg, 0.0, math.inf, lo_open=True)
    eps_n = _scalar("eps_n", eps_n, 0.0, 1.0)
    eps_t = _scalar("eps_t", eps_t, -1.0, 1.0)
    _, Jinv = valid_inertia(inertia_kgm2)
    P, Vp, Op, hit = _impact_kernel(V, Omega, r, mass, Jinv, eps_n, eps_t, n, law)
    if full_output:
        return P, Vp, Op, bool(hit)
    return P, Vp, Op


def sphere_impact_closed_form(V, Omega, r, *, inertia_per_mass_m2, eps_n):
    """Closed form Eqs. (21)–(26) for an isotropic body, ``n = e_z``, ``eps_t = 1``.

    Parameters
    ----------
    V, Omega, r : array_like, shape (3,)
        As in :func:`resolve_impact` (z is the plate normal, up).
    inertia_per_mass_m2 : float
        ``I = J/M`` in m^2 (``2 R^2 / 5`` for a solid sphere of radius R), Eq. (24).
    eps_n : float
        Microscopic normal COR.

    Returns
    -------
    P_per_mass : ndarray, shape (3,)
        ``P/M`` in m/s.
    V_post, Omega_post : ndarray, shape (3,)
    eps : float
        Macroscopic COR, Eq. (23): ``-V'_z / V_z``.

    References
    ----------
    Seed paper Eqs. (21)–(26) (signs re-derived, see module docstring).
    """
    V = _vec3("V", V)
    Omega = _vec3("Omega", Omega)
    r = _vec3("r", r)
    I = _scalar("inertia_per_mass_m2", inertia_per_mass_m2, 0.0, math.inf, lo_open=True)
    eps_n = _scalar("eps_n", eps_n, 0.0, 1.0)
    if V[2] == 0:
        raise ParameterError("V: the normal component V_z must be non-zero for Eq. (23)")
    p, Vp, Op = _sphere_closed_form_kernel(V, Omega, r, I, eps_n)
    return p, Vp, Op, float(-Vp[2] / V[2])


def kinetic_energy(V, Omega, *, mass_kg, inertia_kgm2):
    """Translational plus rotational kinetic energy ``M V^2/2 + Omega.J.Omega/2`` in J."""
    V = np.asarray(V, dtype=float)
    Omega = np.asarray(Omega, dtype=float)
    J = np.asarray(inertia_kgm2, dtype=float)
    if J.ndim == 0:
        J = np.eye(3) * J
    return 0.5 * mass_kg * V @ V + 0.5 * Omega @ J @ Omega
