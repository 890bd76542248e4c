"""Event-driven bouncing of a rigid sphere or dumbbell on a flat plate (seed paper Sec. 2.3).

A body made of ``n_parts`` spheres of radius ``a`` with centres ``c_k = s_k e3``
(sphere: one part, ``s_0 = 0``; dumbbell: ``s = +L/2, -L/2`` along its symmetry axis
``e3``) is released at rest (or with a spin) and bounces on the plate ``z = 0``.

Free flight
-----------
* Centre of mass: ballistic ``z(t) = z0 + v_z t - g t^2/2``, or with air drag
  ``a = g_vec - k1 v - k2 |v| v`` (model/drag.py) integrated by classical RK4 with a
  fixed step (``DRAG_DT_S``) and a cubic Hermite interpolant between steps (the
  root search runs on that interpolant). Drag acts at the centre of mass: no
  aerodynamic torque, no Magnus force (for a dumbbell the drag constants are those of
  one of its spheres). Measured error: flight times within 5e-13 s (2e-11 relative) of
  the exact 1-D flight with drag (``model.drag.vertical_flight_time``), third order in
  the step (tests/test_bounce.py). The step shrinks to ``0.05 / (k1 + 2 k2 v)`` when the
  drag is strong (stability of RK4).
* Rotation: torque free and exact (model/rotation.py): the symmetry axis precesses,
  ``e3(t) = A + B cos(w_p t) + C sin(w_p t)``, ``w_p = |L|/I_perp``.

Contact search (never misses the first contact)
-----------------------------------------------
The height of the lowest point of part k is ``h_k(t) = z(t) + s_k e3_z(t) - a``; the
body's lowest point is ``min_k h_k``. Each ``h_k`` is evaluated as
``h_k(0) + [z(t) - z(0)] + s_k [e3_z(t) - e3_z(0)]`` (increments, no cancellation for
small ``t``). Its second derivative is bounded on a flight piece,
``h_k'' <= M_hi = max z'' + |s_k| D w_p^2`` (``D = sqrt(B_z^2 + C_z^2)``), so on any
interval ``[t_a, t_b]``

    h_k(t) >= chord(t) - (M_hi/2)(t - t_a)(t_b - t)     (M_hi > 0; the chord if M_hi <= 0),

a guaranteed lower bound. The search interval ends where the guaranteed *upper*
bound ``z(t) - a + s_k A_z + |s_k| D`` (the body extent bound) reaches 0, so a contact
is certain inside it. The interval is split depth first, left half first; a piece
whose lower bound is positive cannot hold a root and is dropped; a piece with a
sign change on which ``h_k`` is provably monotone (``h_k'(t_a) + M_hi (t_b - t_a) < 0``)
or concave (``M_hi <= 0``) holds exactly one root, the earliest, refined by
safeguarded Newton-bisection to ~1e-16 s relative. Depressions shallower than
``M_hi tol^2/8`` (tol = 1e-15 of the time, i.e. below 1e-30 m) are not resolved.
The earliest root over all parts is the next impact, so a dumbbell hitting with
one sphere and then the other gives two separate impacts however close in time.

After an impact, part k touches (``h_k = 0``) and separates at ``w = h_k'(0) > 0``;
by Taylor, ``h_k(t) >= w t + M_lo t^2/2 > 0`` for ``0 < t < 2w/|M_lo|``, so its search
starts at ``w/|M_lo|`` and the same contact is never found again. A part that is
touching and approaching (the other sphere, e.g. an axis exactly horizontal) is hit
at once (zero flight time). A touching part with ``w = 0`` (``eps_n = 0``: a plastic
impact) cannot separate: the drop ends (status ``STUCK``).

Termination (guaranteed)
------------------------
A drop ends when ``|V'_z| < v_min`` after an impact (the rebound speed of the centre of
mass; a negative-eps impact with ``|V'_z| >= v_min`` continues), at ``max_impacts``,
after ``MAX_ZERO_FLIGHTS`` consecutive zero-time impacts (status ``CHAIN``), or when a
part cannot separate (``STUCK``). Every search loop has a fixed maximum iteration
count, so a drop always returns.

Rough spheres (optional): the flights and contact times are those of the smooth body;
at an impact the contact point of the part touched is moved to its rough contact
(statistical: Eqs. (11)–(15) from two uniforms; explicit: the lowest asperity of that
sphere at the current orientation, ``model.rough.contact_kernel``). The timing error
is ~ asperity height / speed (microseconds). If the rough contact point does not
approach the plate the smooth one is used. (An explicit rough *sphere* without drag is
simulated by model/rough_bounce.py with exact asperity timing.)

At each impact the impulse is Eq. (8) (``model.impact._impact_kernel``) under the
contact law ``contact`` ("paper": Eqs. (6)–(8) as the seed writes them, the default;
"frictionless": a purely normal impulse; "rough": tangential contact velocity reversed,
scaled by ``eps_t``; model/impact.py) with ``eps_n`` = Eq. (9)
(``model.cor.pade14_scalar``) at the normal speed of the contact point, and
``eps = V'_z / (-V_z)``, Eq. (1), on the centre-of-mass normal velocity. Column ``C_DT``
records the kinetic energy change of each impact, ``P.(v + v')/2`` (J): for the
"paper" law it is non-zero even with ``eps_n = 1`` (an off-centre contact).

References
----------
Seed paper Sec. 2.2, 2.3, Eqs. (1), (4)–(9); Sec. 2.3.2 (dumbbell).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from model.bodies import Dumbbell, RigidBody, Sphere
from model.constants import G_MPS2, MAX_IMPACTS, PAPER_BETA, V_MIN_MPS
from model.cor import pade14_scalar
from model.drag import drag_acceleration
from model.errors import ParameterError
from model.impact import _impact_kernel, contact_law_code, impact_energy_change_kernel
from model.rotation import (
    axis_rotation,
    precession_coefficients,
    random_rotation,
    random_unit_vectors,
)
from model.rough import contact_kernel, statistical_contact_from_uniforms

DRAG_DT_S = 5e-4  # RK4 step of flights with drag: flight times to ~1e-13 s (tested)
MAX_ZERO_FLIGHTS = 1000  # consecutive zero-time impacts before a drop is declared stuck
MAX_DRAG_STEPS = 10_000_000  # 10^4 s of flight: beyond this a drag flight is an error

# status codes of a drop
STATUS_VMIN, STATUS_MAX_IMPACTS, STATUS_STUCK, STATUS_CHAIN, STATUS_NO_LANDING = 0, 1, 2, 3, 4
STATUS_NAMES = ("v_min", "max_impacts", "stuck", "chain", "no_landing")

# columns of the per-impact output array of the kernel
(
    C_T,
    C_X,
    C_Y,
    C_ZC,
    C_V,
    C_VP,
    C_W,
    C_WP,
    C_P,
    C_E3,
    C_PART,
    C_VN,
    C_VNP,
    C_EPSN,
    C_BETA,
    C_ASP,
    C_DT,
) = (0, 1, 2, 3, 4, 7, 10, 13, 16, 19, 22, 23, 24, 25, 26, 27, 28)
NCOL = 29

_STACK = 256  # depth-first interval stack; depth <= log2(flight/tol) < 80


# ----------------------------------------------------------------------------- kernels
@njit(cache=True)
def _hval(t, tp, z0, z1, z2, z3, h0, sh, Bz, Cz, wp):
    """h(t) = h0 + zeta(t) + sh [e3z(t) - e3z(0)], zeta a cubic in (t - tp)."""
    s = t - tp
    zeta = z0 + s * (z1 + s * (z2 + s * z3))
    ph = wp * t
    sn = math.sin(0.5 * ph)
    return h0 + zeta + sh * (Cz * math.sin(ph) - 2.0 * Bz * sn * sn)


@njit(cache=True)
def _hder(t, tp, z1, z2, z3, sh, Bz, Cz, wp):
    s = t - tp
    dz = z1 + s * (2.0 * z2 + 3.0 * z3 * s)
    ph = wp * t
    return dz + sh * wp * (Cz * math.cos(ph) - Bz * math.sin(ph))


@njit(cache=True)
def _refine(a, b, tp, z0, z1, z2, z3, h0, sh, Bz, Cz, wp):
    """Root of h in (a, b] with h(a) > 0 >= h(b), unique there: Newton with bisection."""
    x = b
    for _ in range(200):
        tol = 4e-16 * max(abs(a), abs(b)) + 1e-300
        if b - a <= tol:
            return b
        hx = _hval(x, tp, z0, z1, z2, z3, h0, sh, Bz, Cz, wp)
        if hx > 0.0:
            a = x
        else:
            b = x
            if hx == 0.0:
                return x
        d = _hder(x, tp, z1, z2, z3, sh, Bz, Cz, wp)
        xn = x - hx / d if d != 0.0 else 0.5 * (a + b)
        if not (a < xn < b):
            xn = 0.5 * (a + b)
        elif abs(xn - x) <= tol:
            # converged: return the point on the contact side of the bracket
            hn = _hval(xn, tp, z0, z1, z2, z3, h0, sh, Bz, Cz, wp)
            return xn if hn <= 0.0 else b if b - xn <= 2 * tol else xn
        x = xn
    return b


@njit(cache=True)
def _earliest_root(ta, tb, Mhi, tp, z0, z1, z2, z3, h0, sh, Bz, Cz, wp):
    """Earliest t in (ta, tb] with h(t) <= 0, given h(ta) > 0; -1.0 if there is none.

    Guaranteed (see module docstring) for h'' <= Mhi on [ta, tb].
    """
    ha = _hval(ta, tp, z0, z1, z2, z3, h0, sh, Bz, Cz, wp)
    if ha <= 0.0:
        return ta
    hb = _hval(tb, tp, z0, z1, z2, z3, h0, sh, Bz, Cz, wp)
    sa = np.empty(_STACK)
    sha = np.empty(_STACK)
    sb = np.empty(_STACK)
    shb = np.empty(_STACK)
    n = 1
    sa[0], sha[0], sb[0], shb[0] = ta, ha, tb, hb
    tol = 1e-15 * max(abs(ta), abs(tb)) + 1e-300
    while n > 0:
        n -= 1
        a, ha, b, hb = sa[n], sha[n], sb[n], shb[n]
        d = b - a
        if hb > 0.0:
            if Mhi <= 0.0:
                continue  # concave: minimum at the ends, both positive
            s = (hb - ha) / d
            u = 0.5 * d - s / Mhi
            if u <= 0.0 or u >= d:
                continue  # the lower-bound parabola is lowest at an end
            lb = ha + (s - 0.5 * Mhi * d) * u + 0.5 * Mhi * u * u
            if lb > 0.0 or d <= tol:
                continue
        else:
            if Mhi <= 0.0 or d <= tol:
                return _refine(a, b, tp, z0, z1, z2, z3, h0, sh, Bz, Cz, wp)
            if _hder(a, tp, z1, z2, z3, sh, Bz, Cz, wp) + Mhi * d < 0.0:
                return _refine(a, b, tp, z0, z1, z2, z3, h0, sh, Bz, Cz, wp)
        if n + 2 > _STACK:
            # cannot happen for d > tol (depth < 80); keep the guarantee anyway
            return _refine(a, b, tp, z0, z1, z2, z3, h0, sh, Bz, Cz, wp) if hb <= 0.0 else -1.0
        m = 0.5 * (a + b)
        hm = _hval(m, tp, z0, z1, z2, z3, h0, sh, Bz, Cz, wp)
        sa[n], sha[n], sb[n], shb[n] = m, hm, b, hb
        sa[n + 1], sha[n + 1], sb[n + 1], shb[n + 1] = a, ha, m, hm
        n += 2
    return -1.0


@njit(cache=True)
def _no_root(ta, tb, Mhi, tp, z0, z1, z2, z3, h0, sh, Bz, Cz, wp):
    """True if h > 0 on [ta, tb] is guaranteed by the chord lower bound (first test of
    :func:`_earliest_root`, without its stack)."""
    ha = _hval(ta, tp, z0, z1, z2, z3, h0, sh, Bz, Cz, wp)
    hb = _hval(tb, tp, z0, z1, z2, z3, h0, sh, Bz, Cz, wp)
    if ha <= 0.0 or hb <= 0.0:
        return False
    if Mhi <= 0.0:
        return True
    d = tb - ta
    s = (hb - ha) / d
    u = 0.5 * d - s / Mhi
    if u <= 0.0 or u >= d:
        return True
    return ha + (s - 0.5 * Mhi * d) * u + 0.5 * Mhi * u * u > 0.0


@njit(cache=True)
def _ballistic_end(vz, U, g):
    """Later root of vz t - g t^2/2 = -U (U >= 0), stable for both signs of vz."""
    disc = math.sqrt(vz * vz + 2.0 * g * U)
    if vz >= 0.0:
        return (vz + disc) / g
    if U == 0.0:
        return 0.0
    return 2.0 * U / (disc - vz)


@njit(cache=True)
def _next_contact(vz, h0, touching, sh, n_parts, Bz, Cz, wp, g):
    """Next contact of a ballistic flight: (t, part, status); status 0 ok, STUCK otherwise.

    h0, touching, sh: arrays over parts (initial heights of the lowest points, whether a
    part is in contact at t = 0, offsets s_k of the centres along e3).
    """
    D = math.sqrt(Bz * Bz + Cz * Cz)
    best_t = math.inf
    best_k = -1
    for k in range(n_parts):
        K = abs(sh[k]) * D * wp * wp
        Mhi = -g + K
        ts = 0.0
        if touching[k]:
            w = _hder(0.0, 0.0, vz, -0.5 * g, 0.0, sh[k], Bz, Cz, wp)
            if w < 0.0:
                return 0.0, k, 0  # touching and approaching: impact now
            if w == 0.0:
                return 0.0, k, STATUS_STUCK
            ts = w / (g + K)  # h >= w t - (g + K) t^2 / 2 > 0 on (0, 2 ts)
        if ts >= best_t:
            continue
        if sh[k] == 0.0 or D == 0.0 or wp == 0.0:
            # the lowest point moves with the centre (a sphere, or no precession): closed form
            t = 2.0 * vz / g if touching[k] else _ballistic_end(vz, h0[k], g)
            if t < best_t:
                best_t = t
                best_k = k
            continue
        U = h0[k] + abs(sh[k]) * D - sh[k] * Bz  # h_k(t) <= zeta(t) + U for all t
        te = _ballistic_end(vz, U, g)
        for _ in range(80):
            if te > ts and _hval(te, 0.0, 0.0, vz, -0.5 * g, 0.0, h0[k], sh[k], Bz, Cz, wp) <= 0.0:
                break
            te = 2.0 * max(te, ts) + 1e-300  # only for rounding at the bound; never in theory
        tb = min(te, best_t)
        if tb <= ts:
            continue
        t = _earliest_root(ts, tb, Mhi, 0.0, 0.0, vz, -0.5 * g, 0.0, h0[k], sh[k], Bz, Cz, wp)
        if t >= 0.0 and t < best_t:
            best_t = t
            best_k = k
    return best_t, best_k, 0


@njit(cache=True)
def _rk4(x, y, z, vx, vy, vz, dt, k1, k2, g):
    a1x, a1y, a1z = drag_acceleration(vx, vy, vz, k1, k2, g)
    h = 0.5 * dt
    a2x, a2y, a2z = drag_acceleration(vx + h * a1x, vy + h * a1y, vz + h * a1z, k1, k2, g)
    b2x, b2y, b2z = vx + h * a1x, vy + h * a1y, vz + h * a1z
    a3x, a3y, a3z = drag_acceleration(vx + h * a2x, vy + h * a2y, vz + h * a2z, k1, k2, g)
    b3x, b3y, b3z = vx + h * a2x, vy + h * a2y, vz + h * a2z
    a4x, a4y, a4z = drag_acceleration(vx + dt * a3x, vy + dt * a3y, vz + dt * a3z, k1, k2, g)
    b4x, b4y, b4z = vx + dt * a3x, vy + dt * a3y, vz + dt * a3z
    c = dt / 6.0
    return (
        x + c * (vx + 2 * b2x + 2 * b3x + b4x),
        y + c * (vy + 2 * b2y + 2 * b3y + b4y),
        z + c * (vz + 2 * b2z + 2 * b3z + b4z),
        vx + c * (a1x + 2 * a2x + 2 * a3x + a4x),
        vy + c * (a1y + 2 * a2y + 2 * a3y + a4y),
        vz + c * (a1z + 2 * a2z + 2 * a3z + a4z),
    )


@njit(cache=True)
def _next_contact_drag(vel, h0, touching, sh, n_parts, Bz, Cz, wp, g, k1, k2, dt):
    """Next contact of a flight with drag; returns (t, part, status, state at t (6,))."""
    D = math.sqrt(Bz * Bz + Cz * Cz)
    st = np.zeros(6)
    x, y, z, vx, vy, vz = 0.0, 0.0, 0.0, vel[0], vel[1], vel[2]
    ts = np.zeros(n_parts)
    # bound of |z''| over the first piece's separation window: gravity plus drag at a
    # speed at most |v0| + 1 m/s (the window is shorter than 0.05 s, see below)
    vmax = math.sqrt(vx * vx + vy * vy + vz * vz) + 1.0
    zpp_max = g + 2.0 * (k1 * vmax + k2 * vmax * vmax)
    for k in range(n_parts):
        if touching[k]:
            w = _hder(0.0, 0.0, vz, 0.0, 0.0, sh[k], Bz, Cz, wp)
            if w < 0.0:
                st[3], st[4], st[5] = vx, vy, vz
                return 0.0, k, 0, st
            if w == 0.0:
                st[3], st[4], st[5] = vx, vy, vz
                return 0.0, k, STATUS_STUCK, st
            K = abs(sh[k]) * D * wp * wp
            ts[k] = min(w / (zpp_max + K), 0.05)
    t0 = 0.0
    # strong drag (light, large bodies): keep dt (k1 + 2 k2 v) <= 0.05 for RK4 accuracy and
    # stability, v the larger of the launch and the terminal speed
    v_term = 2.0 * g / (k1 + math.sqrt(k1 * k1 + 4.0 * k2 * g))
    rate = k1 + 2.0 * k2 * max(vmax, v_term)
    if dt * rate > 0.05:
        dt = 0.05 / rate
    for _ in range(MAX_DRAG_STEPS):
        x1, y1, z1, vx1, vy1, vz1 = _rk4(x, y, z, vx, vy, vz, dt, k1, k2, g)
        t1 = t0 + dt
        # cubic Hermite of zeta on [t0, t1] in s = t - t0
        c2 = (3.0 * (z1 - z) / dt - 2.0 * vz - vz1) / dt
        c3 = (2.0 * (z - z1) / dt + vz + vz1) / (dt * dt)
        zpp = max(2.0 * c2, 2.0 * c2 + 6.0 * c3 * dt)
        best_t = math.inf
        best_k = -1
        for k in range(n_parts):
            ta = max(t0, ts[k])
            if ta >= t1:
                continue
            Mhi = zpp + abs(sh[k]) * D * wp * wp
            if _no_root(ta, t1, Mhi, t0, z, vz, c2, c3, h0[k], sh[k], Bz, Cz, wp):
                continue  # the common case: a quick guaranteed rejection of the whole piece
            t = _earliest_root(ta, t1, Mhi, t0, z, vz, c2, c3, h0[k], sh[k], Bz, Cz, wp)
            if t >= 0.0 and t < best_t:
                best_t = t
                best_k = k
        if best_k >= 0:
            xs, ys, zs, vxs, vys, vzs = _rk4(x, y, z, vx, vy, vz, best_t - t0, k1, k2, g)
            st[0], st[1], st[2], st[3], st[4], st[5] = xs, ys, zs, vxs, vys, vzs
            return best_t, best_k, 0, st
        x, y, z, vx, vy, vz = x1, y1, z1, vx1, vy1, vz1
        t0 = t1
    return math.inf, -1, STATUS_NO_LANDING, st


@njit(cache=True)
def _drop_kernel(
    pos,
    vel,
    Rm,
    Lm,
    a,
    half,
    n_parts,
    mass,
    I_perp,
    I_par,
    beta0,
    beta_rate,
    n_offset,
    eps_t,
    law,
    g,
    drag,
    k1,
    k2,
    dt,
    v_min,
    max_impacts,
    rough,
    rho,
    lam,
    U,
    karr,
    out,
):
    """One drop; fills ``out[:n]`` (columns C_*) and returns (n, status).

    law: contact law code (``model.impact.LAW_*``).

    rough: 0 smooth; 1 statistical (contact point of part k displaced by Eqs. (11)-(15)
    drawn from the uniforms ``U[n]``); 2 explicit (lowest asperity of part k's sphere at
    the current orientation, ``contact_kernel(rot_k, *karr)``; part 1 carries the
    asperity set of part 0 turned by 180 degrees about the body x axis).
    """
    sh = np.empty(n_parts)
    if n_parts == 1:
        sh[0] = 0.0
    else:
        sh[0] = half
        sh[1] = -half
    h0 = np.empty(n_parts)
    touching = np.zeros(n_parts, dtype=np.bool_)
    e3 = Rm[:, 2].copy()
    for k in range(n_parts):
        h0[k] = pos[2] - a + sh[k] * e3[2]
        if h0[k] <= 0.0:
            h0[k] = 0.0
            touching[k] = True
    nrm = np.array([0.0, 0.0, 1.0])
    ez = np.array([0.0, 0.0, 1.0])
    flip = np.diag(np.array([1.0, -1.0, -1.0]))  # 180 degrees about body x
    inv_perp = 1.0 / I_perp
    dinv = 1.0 / I_par - 1.0 / I_perp
    t_total = 0.0
    zero_chain = 0
    n = 0
    while n < max_impacts:
        A, B, C, wp = precession_coefficients(e3, Lm, I_perp)
        if drag:
            t, k, status, st = _next_contact_drag(
                vel, h0, touching, sh, n_parts, B[2], C[2], wp, g, k1, k2, dt
            )
            if status != 0:
                return n, status
            pos[0] += st[0]
            pos[1] += st[1]
            pos[2] += st[2]
            vel[0], vel[1], vel[2] = st[3], st[4], st[5]
        else:
            t, k, status = _next_contact(vel[2], h0, touching, sh, n_parts, B[2], C[2], wp, g)
            if status != 0:
                return n, status
            if k < 0:  # cannot happen (a contact is certain before the extent bound)
                return n, STATUS_NO_LANDING
            pos[0] += vel[0] * t
            pos[1] += vel[1] * t
            pos[2] += vel[2] * t - 0.5 * g * t * t
            vel[2] -= g * t
        if t == 0.0:
            zero_chain += 1
            if zero_chain > MAX_ZERO_FLIGHTS:
                return n, STATUS_CHAIN
        else:
            zero_chain = 0
        t_total += t
        # orientation at the contact: R(t) = Rot(L_hat, w_p t) R(0) Rot(e_z, w_s t)
        L3 = Lm[0] * e3[0] + Lm[1] * e3[1] + Lm[2] * e3[2]
        Ln = math.sqrt(Lm[0] ** 2 + Lm[1] ** 2 + Lm[2] ** 2)
        if Ln > 0.0 and t > 0.0:
            Rm = axis_rotation(Lm / Ln, wp * t) @ Rm @ axis_rotation(ez, dinv * L3 * t)
            _orthonormalise(Rm)
        for i in range(3):
            e3[i] = Rm[i, 2]
        W = np.empty(3)
        for i in range(3):
            W[i] = Lm[i] * inv_perp + dinv * L3 * e3[i]
        r = np.empty(3)
        asp = -1
        if rough == 1:
            rs = statistical_contact_from_uniforms(U[n, 0], U[n, 1], a, rho, lam)
            asp = -2  # statistical contact (no asperity list), as in model/rough_bounce.py
            for i in range(3):
                r[i] = sh[k] * e3[i] + rs[i]
        elif rough == 2:
            rot_k = Rm if k == 0 else Rm @ flip
            rs, asp = contact_kernel(rot_k, *karr)
            for i in range(3):
                r[i] = sh[k] * e3[i] + rs[i]
        else:
            for i in range(3):
                r[i] = sh[k] * e3[i]
            r[2] -= a
        Jinv = np.empty((3, 3))
        for i in range(3):
            for j in range(3):
                Jinv[i, j] = dinv * e3[i] * e3[j]
            Jinv[i, i] += inv_perp
        vn = -(vel[2] + W[0] * r[1] - W[1] * r[0])
        if rough != 0 and not vn > 0.0:
            # the rough contact point is not approaching: fall back to the smooth one
            asp = -1
            for i in range(3):
                r[i] = sh[k] * e3[i]
            r[2] -= a
            vn = -(vel[2] + W[0] * r[1] - W[1] * r[0])
        beta = beta0 * (1.0 + beta_rate * (n_offset + n))
        eps_n = pade14_scalar(vn, beta)
        P, Vp, Wp, _hit = _impact_kernel(vel, W, r, mass, Jinv, eps_n, eps_t, nrm, law)
        record_impact(out[n], t_total, pos, r, vel, Vp, W, Wp, P, e3, k, asp, vn, eps_n, beta)
        n += 1
        for i in range(3):
            vel[i] = Vp[i]
        L3p = Wp[0] * e3[0] + Wp[1] * e3[1] + Wp[2] * e3[2]
        for i in range(3):
            Lm[i] = I_perp * Wp[i] + (I_par - I_perp) * L3p * e3[i]
        if abs(vel[2]) < v_min:
            return n, STATUS_VMIN
        # heights of the lowest points relative to the part just hit (exactly 0)
        for j in range(n_parts):
            hj = (sh[j] - sh[k]) * e3[2]
            if j == k or hj <= 0.0:
                h0[j] = 0.0
                touching[j] = True
            else:
                h0[j] = hj
                touching[j] = False
    return n, STATUS_MAX_IMPACTS


@njit(cache=True)
def record_impact(row, t, pos, r, V, Vp, W, Wp, P, e3, part, asperity, vn, eps_n, beta):
    """Fill one output row (columns ``C_*``) for an impact; njit (shared by the engines).

    ``C_DT`` is the kinetic energy change of the impact, ``P.(v + v')/2`` in J.
    """
    row[C_T] = t
    row[C_X] = pos[0] + r[0]
    row[C_Y] = pos[1] + r[1]
    row[C_ZC] = pos[2]
    for i in range(3):
        row[C_V + i] = V[i]
        row[C_VP + i] = Vp[i]
        row[C_W + i] = W[i]
        row[C_WP + i] = Wp[i]
        row[C_P + i] = P[i]
        row[C_E3 + i] = e3[i]
    row[C_PART] = part
    row[C_ASP] = asperity
    row[C_VN] = vn
    row[C_VNP] = Vp[2] + Wp[0] * r[1] - Wp[1] * r[0]  # normal speed of the contact point after
    row[C_EPSN] = eps_n
    row[C_BETA] = beta
    row[C_DT] = impact_energy_change_kernel(V, W, r, P, Vp, Wp)


@njit(cache=True)
def _orthonormalise(R):
    """Gram-Schmidt on the columns of R in place (removes rounding drift)."""
    for j in range(3):
        for i in range(j):
            d = R[0, i] * R[0, j] + R[1, i] * R[1, j] + R[2, i] * R[2, j]
            for m in range(3):
                R[m, j] -= d * R[m, i]
        nn = math.sqrt(R[0, j] ** 2 + R[1, j] ** 2 + R[2, j] ** 2)
        for m in range(3):
            R[m, j] /= nn


# ----------------------------------------------------------------------------- Python API
def _body_arrays(body):
    if isinstance(body, Dumbbell):
        return 2, 0.5 * body.L_m
    if isinstance(body, Sphere):
        return 1, 0.0
    raise ParameterError(f"body: must be a Sphere or a Dumbbell, got {type(body).__name__}")


def _finite_vec(name, x):
    a = np.asarray(x, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ParameterError(f"{name}: must be 3 finite numbers, got {x!r}")
    return a.copy()


def _number(name, x, *, lo=None, hi=None, lo_open=False):
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: must be a number, got {x!r}") from None
    bad = not math.isfinite(v) or (lo is not None and (v < lo or (lo_open and v == lo)))
    bad = bad or (hi is not None and v > hi)
    if bad:
        rng = f"{'(' if lo_open else '['}{lo}, {hi}]"
        raise ParameterError(f"{name}: must be finite and in {rng}, got {x!r}")
    return v


_DUMMY_KARR = []


def _dummy_kernel_arrays():
    """Kernel arrays of a one-asperity sphere: placeholders of the right types (no roughness)."""
    if not _DUMMY_KARR:
        from model.rough import ExplicitRoughSphere

        s = ExplicitRoughSphere.from_asperities(1.0, [[0.0, 0.0, 1.0]], 0.01)
        _DUMMY_KARR.append(s.kernel_arrays)
    return _DUMMY_KARR[0]


def _roughness_args(roughness, body):
    """(mode, rho, lambda, kernel arrays) of a roughness model for the engine."""
    from model.rough import ExplicitRoughSphere, StatisticalRoughSphere

    if roughness is None:
        return 0, 0.0, 1.0, _dummy_kernel_arrays()
    if not math.isclose(roughness.radius_m, body.radius_m, rel_tol=1e-12):
        raise ParameterError(
            f"roughness: its radius {roughness.radius_m:g} m must equal the "
            f"body's sphere radius {body.radius_m:g} m"
        )
    if isinstance(roughness, StatisticalRoughSphere):
        return 1, roughness.asperity_radius_m, roughness.lam_per_m2, _dummy_kernel_arrays()
    if isinstance(roughness, ExplicitRoughSphere):
        return 2, roughness.rho_max_m, 1.0, roughness.kernel_arrays
    raise ParameterError(
        "roughness: must be None, a StatisticalRoughSphere or an "
        f"ExplicitRoughSphere, got {type(roughness).__name__}"
    )


def simulate_drops(
    body: RigidBody,
    *,
    positions_m,
    rotations,
    omegas_radps,
    velocities_mps=None,
    beta=PAPER_BETA,
    beta_rate_per_impact=0.0,
    impacts_before=0,
    eps_t=1.0,
    contact="paper",
    g_mps2=G_MPS2,
    k1_per_s=0.0,
    k2_per_m=0.0,
    v_min_mps=V_MIN_MPS,
    max_impacts=MAX_IMPACTS,
    drag_dt_s=DRAG_DT_S,
    roughness=None,
    rng=None,
    progress=None,
):
    """Simulate a run of drops of a sphere or dumbbell, one after the other.

    Parameters
    ----------
    body : Sphere or Dumbbell
    positions_m : array_like, shape (n, 3)
        Centre-of-mass positions at release, m (z above the plate ``z = 0``); the body
        must not penetrate the plate.
    rotations : array_like, shape (n, 3, 3)
        Orientations at release (world-from-body; column 3 is the symmetry axis).
    omegas_radps : array_like, shape (n, 3)
        Angular velocities at release, rad/s, world frame.
    velocities_mps : array_like, shape (n, 3), optional
        Centre-of-mass velocities at release (default at rest).
    beta : float
        Viscoelastic constant of Eq. (9) at the start of the run, s^(1/5) m^(-1/5).
    beta_rate_per_impact : float
        Wear: the n-th impact of the run (counting from ``impacts_before``, over all
        drops) uses ``beta (1 + rate n)``.
    impacts_before : int
        Impacts of the run before these drops.
    eps_t : float
        Microscopic tangential COR in the convention of ``contact`` (model/impact.py):
        "paper" keeps ``eps_t v_t``, "rough" sets ``v'_t = -eps_t v_t``.
    contact : {"paper", "frictionless", "rough"}
        Contact law of every impact (model/impact.py); "paper" is Eqs. (6)–(8).
    g_mps2 : float
        Gravity, m/s^2.
    k1_per_s, k2_per_m : float
        Drag constants (``model.drag.drag_constants``); both 0: no drag.
    v_min_mps : float
        A drop ends after an impact with ``|V'_z| < v_min``.
    max_impacts : int
        Upper limit of impacts per drop.
    drag_dt_s : float
        RK4 step of flights with drag, s.
    roughness : StatisticalRoughSphere or ExplicitRoughSphere, optional
        Roughness of the sphere(s), same radius as the body. The flights and the
        contact search use the smooth body; at each impact the contact point is moved
        to the rough contact of the part touched (statistical: Eqs. (11)–(15);
        explicit: the lowest asperity at the current orientation). The contact time
        is then off by the asperity height over the speed (~ rho/V, microseconds).
    rng : numpy.random.Generator, optional
        Needed for the statistical roughness.
    progress : callable, optional
        ``progress(drops_done, impacts_so_far)`` after every drop.

    Returns
    -------
    rows : ndarray, shape (m, NCOL)
        All impacts, drop after drop; columns ``C_*`` of this module (time since
        release, contact point x/y, centre-of-mass z, V, V', Omega, Omega', impulse P,
        axis e3, part, contact normal speed before/after, eps_n, beta, asperity,
        kinetic energy change ``C_DT`` in J).
    drop_index : ndarray of int, shape (m,)
    status : list of str
        Why each drop ended (``STATUS_NAMES``).

    References
    ----------
    Seed paper Sec. 2.3; module docstring.
    """
    pos = np.array(positions_m, dtype=float, ndmin=2)
    n = len(pos)
    rot = np.array(rotations, dtype=float).reshape(n, 3, 3) if np.size(rotations) == 9 * n else None
    om = np.array(omegas_radps, dtype=float, ndmin=2)
    vel = (
        np.zeros((n, 3))
        if velocities_mps is None
        else np.array(velocities_mps, dtype=float, ndmin=2)
    )
    if pos.shape != (n, 3) or rot is None or om.shape != (n, 3) or vel.shape != (n, 3):
        raise ParameterError(
            "positions_m, rotations, omegas_radps, velocities_mps: need shapes "
            "(n, 3), (n, 3, 3), (n, 3), (n, 3)"
        )
    for name, arr in (
        ("positions_m", pos),
        ("rotations", rot),
        ("omegas_radps", om),
        ("velocities_mps", vel),
    ):
        if not np.all(np.isfinite(arr)):
            raise ParameterError(f"{name}: must be finite")
    err = np.abs(np.einsum("nji,njk->nik", rot, rot) - np.eye(3)).max() if n else 0.0
    if err > 1e-9 or (n and np.any(np.linalg.det(rot) < 0)):
        raise ParameterError("rotations: must be proper rotation matrices")
    beta = _number("beta", beta, lo=0.0, hi=1.0)
    rate = _number("beta_rate_per_impact", beta_rate_per_impact, lo=0.0, hi=1.0)
    done = int(_number("impacts_before", impacts_before, lo=0))
    eps_t = _number("eps_t", eps_t, lo=-1.0, hi=1.0)
    law = contact_law_code(contact)
    g = _number("g_mps2", g_mps2, lo=0.0, lo_open=True, hi=1e3)
    k1 = _number("k1_per_s", k1_per_s, lo=0.0, hi=1e3)
    k2 = _number("k2_per_m", k2_per_m, lo=0.0, hi=1e3)
    v_min = _number("v_min_mps", v_min_mps, lo=0.0, hi=1e3)
    dt = _number("drag_dt_s", drag_dt_s, lo=0.0, lo_open=True, hi=0.1)
    max_impacts = int(_number("max_impacts", max_impacts, lo=1, hi=1e8))
    n_parts, half = _body_arrays(body)
    mode, rho, lam, karr = _roughness_args(roughness, body)
    if mode == 1 and rng is None:
        raise ParameterError("rng: a Generator is needed for the statistical roughness")
    a = body.radius_m
    low = pos[:, 2] - a - half * np.abs(rot[:, 2, 2])
    if np.any(low < -1e-12 * a):
        raise ParameterError(
            f"positions_m: the body penetrates the plate at release "
            f"(lowest point at z = {low.min():g} m)"
        )
    I_perp, I_par = body.I_perp_kgm2, body.I_par_kgm2
    drag = k1 > 0.0 or k2 > 0.0
    buf = np.empty((max_impacts, NCOL))
    U = np.zeros((max_impacts if mode == 1 else 1, 2))
    chunks, index, status = [], [], []
    for d in range(n):
        W = om[d]
        e3 = rot[d, :, 2]
        Lm = I_perp * W + (I_par - I_perp) * (W @ e3) * e3
        if mode == 1:
            U = rng.random((max_impacts, 2))
        m, st = _drop_kernel(
            pos[d].copy(),
            vel[d].copy(),
            rot[d].copy(),
            Lm,
            a,
            half,
            n_parts,
            body.mass_kg,
            I_perp,
            I_par,
            beta,
            rate,
            done,
            eps_t,
            law,
            g,
            drag,
            k1,
            k2,
            dt,
            v_min,
            max_impacts,
            mode,
            rho,
            lam,
            U,
            karr,
            buf,
        )
        chunks.append(buf[:m].copy())
        index.append(np.full(m, d, dtype=np.int64))
        status.append(STATUS_NAMES[st])
        done += m
        if progress is not None:
            progress(d + 1, done)
    rows = np.concatenate(chunks) if chunks else np.empty((0, NCOL))
    idx = np.concatenate(index) if index else np.empty(0, dtype=np.int64)
    return rows, idx, status


def bounce_drop(
    body: RigidBody,
    *,
    position_m,
    velocity_mps=(0.0, 0.0, 0.0),
    rot=None,
    omega_radps=(0.0, 0.0, 0.0),
    **kwargs,
):
    """Simulate one drop; returns ``(rows, status)`` (see :func:`simulate_drops`).

    ``position_m``, ``velocity_mps``, ``omega_radps``: shape (3,); ``rot``: (3, 3),
    default the identity (axis e3 = +z). Other keywords as in :func:`simulate_drops`.
    """
    pos = _finite_vec("position_m", position_m)
    vel = _finite_vec("velocity_mps", velocity_mps)
    W = _finite_vec("omega_radps", omega_radps)
    R = np.eye(3) if rot is None else np.asarray(rot, dtype=float)
    if R.shape != (3, 3):
        raise ParameterError("rot: must be a (3, 3) rotation matrix")
    rows, _, status = simulate_drops(
        body,
        positions_m=pos[None],
        rotations=R[None],
        omegas_radps=W[None],
        velocities_mps=vel[None],
        **kwargs,
    )
    return rows, status[0]


def next_contact_time(
    body: RigidBody,
    *,
    position_m,
    velocity_mps,
    rot=None,
    omega_radps=(0.0, 0.0, 0.0),
    g_mps2=G_MPS2,
    k1_per_s=0.0,
    k2_per_m=0.0,
    drag_dt_s=DRAG_DT_S,
):
    """Time (s) and part of the first contact of a free flight from a non-touching state.

    The engine's contact search on its own (for tests against a dense reference).
    """
    n_parts, half = _body_arrays(body)
    pos = _finite_vec("position_m", position_m)
    vel = _finite_vec("velocity_mps", velocity_mps)
    W = _finite_vec("omega_radps", omega_radps)
    R = np.eye(3) if rot is None else np.asarray(rot, dtype=float)
    e3 = R[:, 2].copy()
    I_perp, I_par = body.I_perp_kgm2, body.I_par_kgm2
    Lm = I_perp * W + (I_par - I_perp) * (W @ e3) * e3
    sh = np.array([0.0]) if n_parts == 1 else np.array([half, -half])
    h0 = pos[2] - body.radius_m + sh * e3[2]
    if np.any(h0 <= 0):
        raise ParameterError("position_m: the body must be above the plate")
    touching = np.zeros(n_parts, dtype=np.bool_)
    _, B, C, wp = precession_coefficients(e3, Lm, I_perp)
    if k1_per_s > 0 or k2_per_m > 0:
        t, k, _, _ = _next_contact_drag(
            vel, h0, touching, sh, n_parts, B[2], C[2], wp, g_mps2, k1_per_s, k2_per_m, drag_dt_s
        )
    else:
        t, k, _ = _next_contact(vel[2], h0, touching, sh, n_parts, B[2], C[2], wp, g_mps2)
    return float(t), int(k)


def initial_states(
    body: RigidBody, *, n_drops, height_m, rng, horizontal_spread_m=0.0, spin_radps=0.0
):
    """Random release states of ``n_drops`` drops.

    Heights uniform in ``height_m = (lo, hi)`` (the gap between the body's lowest point
    and the plate), horizontal position uniform in a disc of radius
    ``horizontal_spread_m``, orientation uniform on SO(3), angular velocity of magnitude
    ``spin_radps`` in a uniformly random direction, centre of mass at rest.

    Returns
    -------
    pos : ndarray, shape (n_drops, 3)
    rot : ndarray, shape (n_drops, 3, 3)
    omega : ndarray, shape (n_drops, 3)
    """
    lo, hi = height_m
    n = int(n_drops)
    h = rng.uniform(lo, hi, n) if hi > lo else np.full(n, float(lo))
    rad = horizontal_spread_m * np.sqrt(rng.uniform(0.0, 1.0, n))
    phi = rng.uniform(0.0, 2.0 * math.pi, n)
    rot = random_rotation(rng, n)
    omega = spin_radps * random_unit_vectors(rng, n)
    _, half = _body_arrays(body)
    pos = np.column_stack(
        [rad * np.cos(phi), rad * np.sin(phi), h + body.radius_m + half * np.abs(rot[:, 2, 2])]
    )
    return pos, rot, omega
