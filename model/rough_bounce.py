"""Event-driven bouncing of a rough sphere on a plate (seed paper Sec. 2.3.1, 3.3).

The body is a sphere (mass ``M``, isotropic inertia ``J = (2/5) M R^2`` — asperities
carry no mass, Sec. 3) with either an explicit asperity list
(:class:`model.rough.ExplicitRoughSphere`), the statistical contact of Eqs. (11)–(15)
(:class:`model.rough.StatisticalRoughSphere`), or no roughness (a perfect sphere).

Free flight
-----------
No air drag here (the general engine, model/bounce.py, has it). The centre moves on
the parabola ``z(t) = z0 + v_z t - g t^2/2``; the sphere is isotropic, so the
angular velocity is constant and the orientation is ``rot(t) = Rot(Omega_hat,
|Omega| t) rot(0)`` (Rodrigues, exact).

Contact search (explicit asperities; never misses the first contact)
--------------------------------------------------------------------
The gap between the body and the plate is ``f(t) = z(t) - S(t)``, ``S`` the support
value of the body along the downward direction (model/rough.py), bounded by
``R <= S <= R + rho_max``. Hence no contact is possible while ``z > R + rho_max``
(that part of a flight is skipped analytically), and a contact has surely happened
when ``z = R`` (time ``t_hi``). ``S`` is Lipschitz in time::

    |dS/dt| <= |Omega| sqrt(4 R rho_max)

(the active asperity obeys ``1 - cos(theta) <= 2 rho_max / R``, so
``sin(theta) <= sqrt(4 rho_max/R)``, and ``|d(u.d)/dt| <= |Omega| sin(theta)``; a max of
finitely many C^1 functions is differentiable almost everywhere with the derivative
of the active one). With ``|z'| <= max(|z'(t)|, |z'(t_hi)|)`` on ``[t, t_hi]`` the gap is
Lipschitz with constant ``Lip`` and has no root in ``(t, t + f(t)/Lip)``: the search
advances by these guaranteed steps (conservative advancement) until ``f <= tol``
(``tol = 1e-10 R``, 0.3 pm for R = 3 mm) — the earliest contact, found to within
``tol``. Right after an impact the element k just hit touches (``f_k = 0``) and
separates at ``w = v'_n > 0``; since ``f_k'' >= -(g + R |Omega|^2)``, ``f_k > 0`` on
``(0, 2 w / (g + R|Omega|^2))``, so up to ``t_1 = w / (g + R |Omega|^2)`` only the other
elements are searched (index query excluding k), and from ``t_1`` on all of them.
A contact found with a non-approaching contact point (grazing, ``v_n >= 0``) gives no
impulse; the search goes on from there in the same way with that element's ``w``.

Statistical rough sphere: at the start of each flight the next contact vector is
drawn (Eqs. (11)–(15), azimuth uniform in the world frame) and the impact happens
when the centre is at height ``-r_z`` on the way down (if the flight is too low to
reach that height, the contact is taken at the launch height after ``2 v_z / g``).

At each impact ``eps_n`` = Eq. (9) at the normal contact speed (``pade14_scalar``),
the impulse is Eq. (8) (``_impact_kernel``) under the contact law ``contact`` ("paper",
the default: Eqs. (6)–(8); "frictionless"; "rough"; model/impact.py) and
``eps = -V'_z / V_z`` (Eq. (1)).

Termination (guaranteed): after an impact with ``|V'_z| < v_min``, at ``max_impacts``,
after ``MAX_ZERO_FLIGHTS`` consecutive zero-time contacts (``chain``), when the contact
element cannot separate (``w = 0``: ``stuck``), or after ``MAX_SEARCH_STEPS`` steps of
one flight's search (``search_limit``; not seen in tests). Status codes and output
columns are those of model/bounce.py so that ``simulate`` treats both engines alike;
``C_PART`` is 0 (one part) and ``C_ASP`` the asperity index (-1 bare central sphere,
-2 statistical contact).

References
----------
Seed paper Sec. 2.2, 2.3.1, 3.1, 3.3, Eqs. (1), (4)–(9), (11)–(15).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from model.bounce import (
    C_VNP,
    MAX_ZERO_FLIGHTS,
    NCOL,
    STATUS_CHAIN,
    STATUS_MAX_IMPACTS,
    STATUS_NAMES,
    STATUS_STUCK,
    STATUS_VMIN,
    _ballistic_end,
    _finite_vec,
    _number,
    record_impact,
)
from model.constants import G_MPS2, MAX_IMPACTS, PAPER_BETA, V_MIN_MPS
from model.cor import pade14_scalar
from model.errors import ParameterError
from model.impact import _impact_kernel, contact_law_code
from model.rotation import axis_rotation
from model.rough import ExplicitRoughSphere, StatisticalRoughSphere, _support_query
from model.rough import _contact_vector as _asperity_vector
from model.rough import statistical_contact_from_uniforms as _stat_contact

MODE_SPHERE, MODE_EXPLICIT, MODE_STATISTICAL = 0, 1, 2
STATUS_SEARCH_LIMIT = len(STATUS_NAMES)
_STATUS_MORE = STATUS_SEARCH_LIMIT + 1  # internal: statistical draws used up, resume
UNIFORMS_CHUNK = 256  # statistical contact draws per kernel call (resumed when used up)
ROUGH_STATUS_NAMES = (*STATUS_NAMES, "search_limit")
MAX_SEARCH_STEPS = 2_000_000  # per flight; the mean is ~10 (grazing near-misses cost more)
TOL_REL = 1e-10  # contact accepted when the gap is below TOL_REL * R


@njit(cache=True)
def _rot_at(rot0, what, wn, t):
    if wn == 0.0:
        return rot0.copy()
    return axis_rotation(what, wn * t) @ rot0


@njit(cache=True)
def _gap(t, z0, vz, g, rot0, what, wn, exclude, floor, floor_idx, ka):
    """Gap f(t) = z(t) - S(t) and the index of the lowest element at time t."""
    rot = _rot_at(rot0, what, wn, t)
    idx, s = _support_query(
        -rot[2, 0],
        -rot[2, 1],
        -rot[2, 2],
        exclude,
        floor,
        floor_idx,
        ka[0],
        ka[1],
        ka[2],
        ka[3],
        ka[4],
        ka[5],
        ka[6],
        ka[7],
        ka[8],
        ka[9],
        ka[10],
    )
    return z0 + vz * t - 0.5 * g * t * t - s, idx


@njit(cache=True)
def _advance(
    t,
    t_stop,
    t_hi,
    t_lo,
    zb,
    z0,
    vz,
    g,
    rot0,
    what,
    wn,
    LS,
    tol,
    exclude,
    floor,
    floor_idx,
    ka,
    steps,
):
    """Conservative advancement of the gap from t to t_stop.

    Returns (t, idx, found, steps): the first time with gap <= tol and its element, or
    (t_stop, -3, False) when there is no contact before t_stop.
    """
    while t < t_stop:
        steps += 1
        if steps > MAX_SEARCH_STEPS:
            return t, -3, False, steps
        if t < t_lo and z0 + vz * t - 0.5 * g * t * t > zb:
            t = t_lo  # above the band R + rho_max: no contact possible until t_lo
            continue
        f, idx = _gap(t, z0, vz, g, rot0, what, wn, exclude, floor, floor_idx, ka)
        if f <= tol:
            return t, idx, True, steps
        zd = max(abs(vz - g * t), abs(vz - g * t_hi))
        t += f / (zd + LS)
    return t_stop, -3, False, steps


@njit(cache=True)
def _band_exit(z0, vz, g, zb):
    """Later time at which z(t) = zb on the way down (0 if the flight stays below zb)."""
    if z0 >= zb:
        return _ballistic_end(vz, z0 - zb, g)
    D = zb - z0
    disc = vz * vz - 2.0 * g * D
    if vz <= 0.0 or disc < 0.0:
        return 0.0
    return (vz + math.sqrt(disc)) / g


@njit(cache=True)
def _rough_drop_kernel(
    mode,
    pos,
    vel,
    W,
    rot,
    mass,
    R,
    beta0,
    beta_rate,
    n_offset,
    eps_t,
    law,
    g,
    v_min,
    max_impacts,
    ka,
    rho_stat,
    lam_stat,
    uniforms,
    out,
    t_start,
    zero_chain,
):
    """One drop of a rough sphere; fills ``out[:n]`` (columns C_*).

    Returns (n, status, t_total, rot, zero_chain). ``pos``, ``vel``, ``W`` are updated in
    place. The statistical mode returns ``_STATUS_MORE`` when its uniforms run out (at
    the start of a flight, a clean state): the caller resumes with fresh uniforms.
    """
    inv_I = 1.0 / (0.4 * mass * R * R)
    Jinv = np.zeros((3, 3))
    for i in range(3):
        Jinv[i, i] = inv_I
    nrm = np.array([0.0, 0.0, 1.0])
    rho_max = ka[11]
    zb = R + rho_max * (1.0 + 1e-9) + 1e-12 * R  # no contact above this centre height
    tol = TOL_REL * R
    have_asp = ka[1].size > 0
    t_total = t_start
    n = 0
    n_draw = 0
    k_last = -3  # element in contact at t = 0 of the flight (-3: none)
    w_last = 0.0  # its separation speed
    while n < max_impacts:
        wn = math.sqrt(W[0] ** 2 + W[1] ** 2 + W[2] ** 2)
        what = np.zeros(3)
        if wn > 0.0:
            for i in range(3):
                what[i] = W[i] / wn
        z0 = pos[2]
        vz = vel[2]
        # ------------------------------------------------------------ find the contact
        if mode == MODE_STATISTICAL:
            if n_draw >= uniforms.shape[0]:
                return n, _STATUS_MORE, t_total, rot, zero_chain
            r = np.empty(3)
            r[:] = _stat_contact(uniforms[n_draw, 0], uniforms[n_draw, 1], R, rho_stat, lam_stat)
            n_draw += 1
            hc = -r[2]
            if z0 >= hc:
                t = _ballistic_end(vz, z0 - hc, g)
            else:
                disc = vz * vz - 2.0 * g * (hc - z0)
                t = (vz + math.sqrt(disc)) / g if (vz > 0.0 and disc >= 0.0) else 0.0
                if t == 0.0 and vz > 0.0:
                    t = 2.0 * vz / g  # flight too low to reach hc: contact at launch height
            idx = -2
        else:
            LS = wn * math.sqrt(4.0 * R * rho_max) * (1.0 + 1e-9)
            t_hi = _ballistic_end(vz, max(z0 - R, 0.0), g)
            t_lo = _band_exit(z0, vz, g, zb)
            steps = 0
            t = 0.0
            found = False
            idx = -3
            if k_last != -3:
                if w_last <= 0.0:
                    return n, STATUS_STUCK, t_total, rot, zero_chain
                if mode == MODE_SPHERE:
                    t1 = t_hi  # nothing else to touch: the next contact is at t_hi
                else:
                    t1 = w_last / (g + R * wn * wn)
                    # phase A: every element but the one just touched
                    if k_last == -1:
                        fl, fli = R - rho_max, -2
                    else:
                        fl, fli = R, -1
                    t, idx, found, steps = _advance(
                        0.0,
                        t1,
                        t_hi,
                        t_lo,
                        zb,
                        z0,
                        vz,
                        g,
                        rot,
                        what,
                        wn,
                        LS,
                        tol,
                        k_last,
                        fl,
                        fli,
                        ka,
                        steps,
                    )
                    if steps > MAX_SEARCH_STEPS:
                        return n, STATUS_SEARCH_LIMIT, t_total, rot, zero_chain
                if not found:
                    t = t1
            if not found:
                if mode == MODE_SPHERE or not have_asp:
                    t = max(t, t_hi)
                    idx = -1
                    found = True
                else:
                    t, idx, found, steps = _advance(
                        t,
                        math.inf,
                        t_hi,
                        t_lo,
                        zb,
                        z0,
                        vz,
                        g,
                        rot,
                        what,
                        wn,
                        LS,
                        tol,
                        -3,
                        R,
                        -1,
                        ka,
                        steps,
                    )
                    if not found:
                        return n, STATUS_SEARCH_LIMIT, t_total, rot, zero_chain
        # ------------------------------------------------------------ move to the contact
        if t == 0.0:
            zero_chain += 1
            if zero_chain > MAX_ZERO_FLIGHTS:
                return n, STATUS_CHAIN, t_total, rot, zero_chain
        else:
            zero_chain = 0
        t_total += t
        pos[0] += vel[0] * t
        pos[1] += vel[1] * t
        pos[2] += vel[2] * t - 0.5 * g * t * t
        vel[2] -= g * t
        if wn > 0.0:
            rot = axis_rotation(what, wn * t) @ rot
        if mode != MODE_STATISTICAL:
            r = _asperity_vector(rot, idx, R, ka[1], ka[2], ka[3], ka[4])
        # ------------------------------------------------------------ the impact
        vcz = vel[2] + W[0] * r[1] - W[1] * r[0]
        vn = -vcz
        beta = beta0 * (1.0 + beta_rate * (n_offset + n))
        eps_n = pade14_scalar(vn, beta)
        P, Vp, Wp, hit = _impact_kernel(vel, W, r, mass, Jinv, eps_n, eps_t, nrm, law)
        if not hit:  # grazing: no impulse, continue the search from here
            k_last = idx
            w_last = vcz
            if mode == MODE_STATISTICAL:
                k_last = -3
            continue
        e3 = np.empty(3)
        for i in range(3):
            e3[i] = rot[i, 2]
        record_impact(out[n], t_total, pos, r, vel, Vp, W, Wp, P, e3, 0, idx, vn, eps_n, beta)
        w_last = out[n, C_VNP]
        n += 1
        for i in range(3):
            vel[i] = Vp[i]
            W[i] = Wp[i]
        k_last = idx if mode != MODE_STATISTICAL else -3
        if abs(vel[2]) < v_min:
            return n, STATUS_VMIN, t_total, rot, zero_chain
    return n, STATUS_MAX_IMPACTS, t_total, rot, zero_chain


_EMPTY_KA = (
    1.0,
    np.zeros(0),
    np.zeros(0),
    np.zeros(0),
    np.zeros(0),
    np.zeros(0),
    np.zeros(0, dtype=np.int64),
    np.zeros(0),
    np.zeros(1, dtype=np.int64),
    np.zeros(0, dtype=np.int64),
    np.zeros(1, dtype=np.int64),
    0.0,
)


def bounce_rough_drop(
    sphere,
    *,
    mass_kg,
    position_m,
    velocity_mps=(0.0, 0.0, 0.0),
    rot=None,
    omega_radps=(0.0, 0.0, 0.0),
    beta=PAPER_BETA,
    beta_rate_per_impact=0.0,
    impacts_before=0,
    eps_t=1.0,
    contact="paper",
    g_mps2=G_MPS2,
    v_min_mps=V_MIN_MPS,
    max_impacts=MAX_IMPACTS,
    rng=None,
):
    """Simulate one drop of a rough (or perfect) sphere until it stops bouncing.

    Parameters
    ----------
    sphere : ExplicitRoughSphere, StatisticalRoughSphere or float
        The particle; a float is the radius (m) of a perfect sphere.
    mass_kg : float
        Mass, kg; the inertia is ``(2/5) M R^2`` (asperities massless).
    position_m : array_like, shape (3,)
        Initial centre position, m (z above the plate); the body must not touch the
        plate (``z > R + rho_max`` for an explicit rough sphere, ``z > R + rho`` statistical).
    velocity_mps, omega_radps : array_like, shape (3,), optional
        Initial velocity (m/s) and angular velocity (rad/s), world frame.
    rot : array_like, shape (3, 3), optional
        Initial orientation (world-from-body), default identity.
    beta, beta_rate_per_impact, impacts_before, eps_t, contact, g_mps2, v_min_mps, max_impacts
        As in :func:`model.bounce.bounce_drop` (wear law ``beta (1 + rate n)``; contact
        law ``contact``, model/impact.py).
    rng : numpy.random.Generator
        Needed for the statistical sphere (contact draws).

    Returns
    -------
    out : ndarray, shape (n, NCOL)
        One row per impact, columns ``C_*`` of model/bounce.py; ``C_ASP`` = asperity
        index (-1 bare sphere, -2 statistical contact).
    status : str
        One of ``ROUGH_STATUS_NAMES``.

    References
    ----------
    Seed paper Sec. 2.3.1; module docstring.
    """
    if isinstance(sphere, ExplicitRoughSphere):
        mode, R, ka = MODE_EXPLICIT, sphere.radius_m, sphere.kernel_arrays
        rho_stat = lam = 0.0
        clearance = sphere.rho_max_m
    elif isinstance(sphere, StatisticalRoughSphere):
        mode, R, ka = MODE_STATISTICAL, sphere.radius_m, _EMPTY_KA
        rho_stat, lam = sphere.asperity_radius_m, sphere.lam_per_m2
        clearance = rho_stat
        if rng is None:
            raise ParameterError("rng: the statistical rough sphere needs a numpy Generator")
    else:
        R = _number("sphere", sphere, lo=0.0, hi=math.inf, lo_open=True)
        mode, ka, rho_stat, lam, clearance = MODE_SPHERE, _EMPTY_KA, 0.0, 0.0, 0.0
        ka = (R, *_EMPTY_KA[1:])
    if mode != MODE_STATISTICAL:
        ka = (R, *ka[1:])
    mass = _number("mass_kg", mass_kg, lo=0.0, hi=math.inf, lo_open=True)
    pos = _finite_vec("position_m", position_m)
    vel = _finite_vec("velocity_mps", velocity_mps)
    W = _finite_vec("omega_radps", omega_radps)
    Q = np.eye(3) if rot is None else np.array(rot, dtype=np.float64)
    if (
        Q.shape != (3, 3)
        or not np.all(np.isfinite(Q))
        or not np.allclose(Q.T @ Q, np.eye(3), atol=1e-9)
    ):
        raise ParameterError("rot: must be a (3, 3) rotation matrix")
    beta = _number("beta", beta, lo=0.0, hi=1.0)
    rate = _number("beta_rate_per_impact", beta_rate_per_impact, lo=0.0, hi=1.0)
    eps_t = _number("eps_t", eps_t, lo=-1.0, hi=1.0)
    law = contact_law_code(contact)
    g = _number("g_mps2", g_mps2, lo=0.0, hi=1e3, lo_open=True)
    v_min = _number("v_min_mps", v_min_mps, lo=0.0, hi=1e3)
    max_impacts = int(_number("max_impacts", max_impacts, lo=1, hi=1e8))
    n_before = int(_number("impacts_before", impacts_before, lo=0, hi=1e15))
    if pos[2] <= R + clearance:
        raise ParameterError(
            f"position_m: the centre must be above R + rho_max = {R + clearance:g} m "
            f"(no contact at release), got z = {pos[2]:g}"
        )
    out = np.zeros((max_impacts, NCOL))
    n, t, chain = 0, 0.0, 0
    while True:
        # statistical: one draw per flight (+ grazing redraws), in chunks
        uniforms = rng.random((UNIFORMS_CHUNK, 2)) if mode == MODE_STATISTICAL else np.zeros((1, 2))
        m, status, t, Q, chain = _rough_drop_kernel(
            mode,
            pos,
            vel,
            W,
            Q,
            mass,
            R,
            beta,
            rate,
            n_before + n,
            eps_t,
            law,
            g,
            v_min,
            max_impacts - n,
            ka,
            rho_stat,
            lam,
            uniforms,
            out[n:],
            t,
            chain,
        )
        n += m
        if status != _STATUS_MORE:
            break
        if n >= max_impacts:
            status = STATUS_MAX_IMPACTS
            break
    return out[:n].copy(), ROUGH_STATUS_NAMES[status]


def simulate_rough_drops(
    sphere, *, mass_kg, positions_m, rotations, omegas_radps, rng=None, progress=None, **kwargs
):
    """A run of drops of :func:`bounce_rough_drop`, one after the other.

    ``positions_m`` (n, 3), ``rotations`` (n, 3, 3), ``omegas_radps`` (n, 3); other
    keywords as :func:`bounce_rough_drop` (``impacts_before`` counts on over the run for
    the wear law). Returns ``(rows, drop_index, status)`` like
    ``model.bounce.simulate_drops``.
    """
    pos = np.array(positions_m, dtype=float, ndmin=2)
    n = len(pos)
    rot = np.array(rotations, dtype=float).reshape(n, 3, 3)
    om = np.array(omegas_radps, dtype=float, ndmin=2).reshape(n, 3)
    done = int(kwargs.pop("impacts_before", 0))
    chunks, index, status = [], [], []
    for d in range(n):
        rows, st = bounce_rough_drop(
            sphere,
            mass_kg=mass_kg,
            position_m=pos[d],
            rot=rot[d],
            omega_radps=om[d],
            impacts_before=done,
            rng=rng,
            **kwargs,
        )
        chunks.append(rows)
        index.append(np.full(len(rows), d, dtype=np.int64))
        status.append(st)
        done += len(rows)
        if progress is not None:
            progress(d + 1, done)
    rows = np.concatenate(chunks) if chunks else np.empty((0, NCOL))
    idx = np.concatenate(index) if index else np.empty(0, dtype=np.int64)
    return rows, idx, status
