"""Event-driven bouncing engine (model/bounce.py).

Reference: a slow, obvious contact search in plain Python/scipy — the rigid body's
rotation integrated numerically (Euler's equations, DOP853, rtol 1e-12), the lowest
point sampled densely in time (step 2 µs, far below the fastest rotation period used)
and the first sign change refined by bisection on the dense output. Tolerances:
contact times 1e-9 s (the reference's own error is ~1e-11 s); conservation laws and
exact identities 1e-12 relative; drag flights against the closed forms of model/drag.py
to 1e-11 s / 1e-11 relative (measured errors are ~1e-14 with the default RK4 step).
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bouncelab.errors import ParameterError
from model.bodies import Dumbbell, Sphere
from model.bounce import (
    C_BETA,
    C_DT,
    C_E3,
    C_EPSN,
    C_PART,
    C_T,
    C_V,
    C_VP,
    C_W,
    C_WP,
    C_ZC,
    G_MPS2,
    _earliest_root,
    bounce_drop,
    next_contact_time,
    simulate_drops,
)
from model.cor import pade14_scalar
from model.drag import drag_constants, impact_speed_from_height, vertical_flight_time
from model.rotation import angular_momentum, precession_coefficients, random_rotation

A = 0.003
M = 0.0009
g = G_MPS2


# ------------------------------------------------------------------ slow reference
def _reference_contact(
    body, pos, vel, R0, W0, *, t_max, exclude_until_separated=(), dt=2e-6, k1=0.0, k2=0.0
):
    """Earliest contact time of a ballistic flight by dense sampling + bisection.

    The rotation comes from integrating Euler's equations (independent of the engine's
    closed form). Parts listed in ``exclude_until_separated`` start touching: they count
    only after their lowest point has risen above 1e-12 m.
    """
    Ib = np.diag(body.inertia_body_kgm2)
    w0 = R0.T @ W0

    def rhs(_t, y):
        R = y[:9].reshape(3, 3)
        w = y[9:12]
        v = y[15:18]
        wx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        acc = -(k1 + k2 * np.linalg.norm(v)) * v - np.array([0.0, 0.0, g])
        return np.concatenate([(R @ wx).ravel(), np.cross(Ib * w, w) / Ib, v, acc])

    y0 = np.concatenate([R0.ravel(), w0, pos, vel])
    sol = solve_ivp(rhs, (0, t_max), y0, method="DOP853", rtol=1e-12, atol=1e-15, dense_output=True)

    def heights(t):
        t = np.atleast_1d(t)
        Y = sol.sol(t)
        e3z = Y[8]  # R[2, 2]: z component of the body axis e3 = R[:, 2]
        z = Y[14]
        cz = body.centres_body_m[:, 2][:, None] * e3z[None, :]  # centre heights over the COM
        return z[None, :] + cz - body.radius_m  # lowest point of each sphere, (parts, n)

    t = np.arange(0.0, t_max, dt)
    h = heights(t)
    active = np.ones_like(h, dtype=bool)
    for k in exclude_until_separated:
        sep = np.flatnonzero(h[k] > 1e-12)
        active[k, : (sep[0] if sep.size else h.shape[1])] = False
    hit = (h <= 0) & active
    first = [np.flatnonzero(hit[k])[0] if hit[k].any() else None for k in range(len(h))]
    best = None
    for k, i in enumerate(first):
        if i is None:
            continue
        lo, hi = t[i - 1], t[i]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if heights(mid)[k, 0] > 0:
                lo = mid
            else:
                hi = mid
        if best is None or hi < best[0]:
            best = (hi, k)
    return best


def _flight(rng, q, spin):
    body = Dumbbell(A, L_over_R=q, mass_kg=M)
    R0 = random_rotation(rng)
    W0 = rng.normal(0.0, spin, 3)
    low = A + 0.5 * body.L_m * abs(R0[2, 2])
    pos = np.array([0.0, 0.0, low + rng.uniform(1e-5, 3e-3)])
    vel = np.array([0.1, 0.0, rng.uniform(-0.3, 0.3)])
    return body, pos, vel, R0, W0


@pytest.mark.parametrize("q, spin", [(0.1, 300.0), (0.5, 1000.0), (1.5, 2000.0), (0.02, 50.0)])
def test_contact_times_match_dense_reference(q, spin, rng):
    for _ in range(3):
        body, pos, vel, R0, W0 = _flight(rng, q, spin)
        t, k = next_contact_time(body, position_m=pos, velocity_mps=vel, rot=R0, omega_radps=W0)
        ref = _reference_contact(body, pos, vel, R0, W0, t_max=t + 2e-3)
        assert ref is not None
        assert abs(t - ref[0]) < 1e-9, (t, ref)
        assert k == ref[1]


@pytest.mark.parametrize("q, spin", [(0.5, 500.0), (0.1, 100.0)])
def test_drag_contact_times_match_dense_reference(q, spin, rng):
    k1, k2 = 0.5, 2.0  # strong drag (20x a steel ball's) so that it matters
    for _ in range(2):
        body, pos, vel, R0, W0 = _flight(rng, q, spin)
        t, k = next_contact_time(
            body, position_m=pos, velocity_mps=vel, rot=R0, omega_radps=W0, k1_per_s=k1, k2_per_m=k2
        )
        ref = _reference_contact(body, pos, vel, R0, W0, t_max=t + 2e-3, k1=k1, k2=k2)
        assert abs(t - ref[0]) < 1e-9, (t, ref)
        assert k == ref[1]


def test_grazing_dip_is_found_and_near_miss_is_skipped(rng):
    """A local minimum of the lowest point 1e-12 m below / above the plate."""
    vz, Bz, Cz, wp, sh = -0.05, 0.3, 0.4, 2000.0, 0.5 * 0.5 * A
    # first local minimum of h - h0 (dense sampling, then golden refinement)
    t = np.linspace(0, 0.01, 200_001)

    def h_rel(tt):
        ph = wp * tt
        return vz * tt - 0.5 * g * tt * tt + sh * (Cz * np.sin(ph) - 2 * Bz * np.sin(ph / 2) ** 2)

    v = h_rel(t)
    i = np.flatnonzero((v[1:-1] < v[:-2]) & (v[1:-1] <= v[2:]))[0] + 1
    from scipy.optimize import minimize_scalar

    res = minimize_scalar(
        h_rel, bounds=(t[i - 1], t[i + 1]), method="bounded", options={"xatol": 1e-14}
    )
    tmin, hmin = res.x, res.fun
    assert h_rel(t[i + 50]) > hmin + 1e-9  # a real local minimum, the curve rises after it
    K = abs(sh) * math.hypot(Bz, Cz) * wp * wp
    for depth, expect_dip in ((1e-12, True), (-1e-12, False)):
        h0 = -hmin - depth  # the local minimum of h is at -depth
        tr = _earliest_root(0.0, 1.0, -g + K, 0.0, 0.0, vz, -0.5 * g, 0.0, h0, sh, Bz, Cz, wp)
        assert tr > 0
        if expect_dip:
            assert abs(tr - tmin) < 2e-5  # the root sits in the dip (width ~sqrt(depth))
        else:
            assert tr > tmin + 1e-4  # skipped the near miss, found a later crossing
        # in both cases nothing earlier touches: dense check before the root
        tt = np.linspace(0, tr, 100_001)[:-1]
        assert np.all(h0 + h_rel(tt) > -1e-15)


def test_separate_impacts_for_a_nearly_horizontal_dumbbell(rng):
    # at L/a = 1.9 an impact on one sphere leaves the other one still falling
    body = Dumbbell(A, L_over_R=1.9, mass_kg=M)
    delta = 1e-4  # axis tilt: the spheres' lowest points differ by L sin(delta) = 5.7e-7 m
    c, s = math.cos(math.pi / 2 - delta), math.sin(math.pi / 2 - delta)
    R0 = np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=float)
    pos = (0.0, 0.0, A + 0.5 * body.L_m * abs(R0[2, 2]) + 0.01)
    rows, status = bounce_drop(body, position_m=pos, rot=R0, max_impacts=4, v_min_mps=1e-3)
    assert rows[0, C_PART] != rows[1, C_PART]
    gap = rows[1, C_T] - rows[0, C_T]
    assert 0 < gap < 1e-4
    # the second contact agrees with the dense reference started at the first impact
    W1 = rows[0, C_WP : C_WP + 3]
    V1 = rows[0, C_VP : C_VP + 3]
    k0 = int(rows[0, C_PART])
    from model.rotation import torque_free_orientation

    L0 = angular_momentum(R0, np.zeros(3), I_perp_kgm2=body.I_perp_kgm2, I_par_kgm2=body.I_par_kgm2)
    R1 = torque_free_orientation(
        R0, L0, I_perp_kgm2=body.I_perp_kgm2, I_par_kgm2=body.I_par_kgm2, t_s=rows[0, C_T]
    )
    ref = _reference_contact(
        body,
        np.array([0, 0, rows[0, C_ZC]]),
        V1,
        R1,
        W1,
        t_max=1.5 * gap,
        exclude_until_separated=(k0,),
        dt=gap / 20000,
    )
    assert ref is not None and ref[1] == rows[1, C_PART]
    assert abs(gap - ref[0]) < 1e-11


def test_sphere_closed_form_sequence():
    s = Sphere(A, mass_kg=M)
    H = 0.1
    rows, status = bounce_drop(s, position_m=(0, 0, A + H), beta=0.0467)
    assert status == "v_min"
    assert rows[0, C_T] == pytest.approx(math.sqrt(2 * H / g), rel=1e-14)
    assert -rows[0, C_V + 2] == pytest.approx(math.sqrt(2 * g * H), rel=1e-14)
    eps = rows[:, C_VP + 2] / -rows[:, C_V + 2]
    assert np.allclose(eps, rows[:, C_EPSN], rtol=1e-14, atol=0)
    assert np.allclose(eps, [pade14_scalar(v, 0.0467) for v in -rows[:, C_V + 2]], rtol=1e-14)
    flights = np.diff(rows[:, C_T])
    assert np.allclose(flights, 2 * rows[:-1, C_VP + 2] / g, rtol=1e-12)
    assert rows[-1, C_VP + 2] < 0.1 <= rows[-2, C_VP + 2]


@pytest.mark.parametrize("L_over_R", [0.0, 1e-9])
def test_vanishing_eccentricity_reduces_to_a_sphere(L_over_R, rng):
    body = Dumbbell(A, L_over_R=L_over_R, mass_kg=M)
    R0 = random_rotation(rng)
    pos = (0.0, 0.0, A + 0.5 * body.L_m * abs(R0[2, 2]) + 0.095)
    rows, status = bounce_drop(body, position_m=pos, rot=R0)
    eps = rows[:, C_VP + 2] / -rows[:, C_V + 2]
    tol = 1e-14 if L_over_R == 0 else 1e-8
    assert np.max(np.abs(eps - rows[:, C_EPSN])) < tol
    sphere, _ = bounce_drop(Sphere(A, mass_kg=M), position_m=(0, 0, A + 0.095))
    assert len(rows) == len(sphere)
    assert np.allclose(rows[:, C_T], sphere[:, C_T], rtol=1e-6 if L_over_R else 1e-13)


def _energy(body, rows, post=False):
    V = rows[:, (C_VP if post else C_V) : (C_VP if post else C_V) + 3]
    W = rows[:, (C_WP if post else C_W) : (C_WP if post else C_W) + 3]
    e3 = rows[:, C_E3 : C_E3 + 3]
    Wpar = np.einsum("ij,ij->i", W, e3)
    dI = body.I_par_kgm2 - body.I_perp_kgm2
    rot = body.I_perp_kgm2 * np.einsum("ij,ij->i", W, W) + dI * Wpar**2
    trans = 0.5 * body.mass_kg * np.einsum("ij,ij->i", V, V)
    return trans + 0.5 * rot + body.mass_kg * g * rows[:, C_ZC]


def _elastic_drop(q, contact, rng, *, eps_t=1.0, spin=True, roughness=None, n=300):
    """One drop with eps_n = 1 (beta = 0) from 5 cm: (body, rows, status, energy at release)."""
    body = Dumbbell(A, L_over_R=q, mass_kg=M)
    R0 = random_rotation(rng)
    W0 = rng.normal(0, 30.0, 3) if spin else np.zeros(3)
    pos = (0.0, 0.0, A + 0.5 * body.L_m * abs(R0[2, 2]) + 0.05)
    rows, status = bounce_drop(
        body,
        position_m=pos,
        rot=R0,
        omega_radps=W0,
        beta=0.0,
        eps_t=eps_t,
        contact=contact,
        v_min_mps=0.0,
        max_impacts=n,
        roughness=roughness,
        rng=rng,
    )
    E0 = (
        0.5
        * W0
        @ angular_momentum(R0, W0, I_perp_kgm2=body.I_perp_kgm2, I_par_kgm2=body.I_par_kgm2)
        + M * g * pos[2]
    )
    return body, rows, status, E0


@pytest.mark.parametrize("q, eps_t", [(0.1, -1.0), (0.5, -1.0), (0.0, 1.0)])
def test_elastic_drop_conserves_total_energy(q, eps_t, rng):
    """eps_n = 1 (beta = 0) and the energy-conserving tangential law (see model/impact.py)."""
    body, rows, status, E0 = _elastic_drop(q, "paper", rng, eps_t=eps_t, spin=eps_t == -1)
    assert status == "max_impacts" and len(rows) == 300
    for post in (False, True):
        E = _energy(body, rows, post=post)
        assert np.max(np.abs(E - E0)) < 1e-12 * E0


def _min_height_between(body, rows, i, n=2000):
    """Lowest point over the flight after impact i (analytic rotation, dense samples)."""
    t = np.linspace(0, rows[i + 1, C_T] - rows[i, C_T], n)[1:-1]
    V = rows[i, C_VP : C_VP + 3]
    W = rows[i, C_WP : C_WP + 3]
    e3 = rows[i, C_E3 : C_E3 + 3]
    Lm = body.I_perp_kgm2 * W + (body.I_par_kgm2 - body.I_perp_kgm2) * (W @ e3) * e3
    A_, B, C, wp = precession_coefficients(e3.copy(), Lm, body.I_perp_kgm2)
    e3z = A_[2] + B[2] * np.cos(wp * t) + C[2] * np.sin(wp * t)
    z = rows[i, C_ZC] + V[2] * t - 0.5 * g * t * t
    return np.min(z - body.radius_m - 0.5 * body.L_m * np.abs(e3z))


@pytest.mark.parametrize("q", [0.0, 0.02, 0.1])
def test_end_of_sequence_terminates_without_missed_contacts(q, rng):
    body = Dumbbell(A, L_over_R=q, mass_kg=M)
    R0 = random_rotation(rng)
    pos = (0.0, 0.0, A + 0.5 * body.L_m * abs(R0[2, 2]) + 0.02)
    rows, status = bounce_drop(body, position_m=pos, rot=R0, v_min_mps=1e-5, max_impacts=20000)
    assert status in ("v_min", "max_impacts", "chain", "stuck")
    assert len(rows) > 100
    flights = np.diff(rows[:, C_T])
    assert np.all(flights >= 0)
    # the last flights are tiny; none of them crosses the plate unnoticed
    for i in range(len(rows) - 60, len(rows) - 1):
        assert _min_height_between(body, rows, i) > -1e-13


def test_drag_flights_match_closed_form():
    s = Sphere(A, mass_kg=M)
    k1, k2 = drag_constants(mass_kg=M, radius_m=A)
    H = 0.1
    rows, status = bounce_drop(s, position_m=(0, 0, A + H), k1_per_s=k1, k2_per_m=k2)
    V1 = -rows[0, C_V + 2]
    assert V1 == pytest.approx(impact_speed_from_height(H, k1=k1, k2=k2), rel=1e-11)
    assert V1 < math.sqrt(2 * g * H)
    flights = np.diff(rows[:, C_T])
    ref = vertical_flight_time(rows[:-1, C_VP + 2], k1=k1, k2=k2)
    assert np.max(np.abs(flights - ref)) < 5e-13
    assert np.max(np.abs(flights / ref - 1)) < 2e-11
    # halving the RK4 step changes no flight time beyond 3e-13 s
    rows2, _ = bounce_drop(s, position_m=(0, 0, A + H), k1_per_s=k1, k2_per_m=k2, drag_dt_s=2.5e-4)
    assert np.max(np.abs(np.diff(rows2[:, C_T]) - flights)) < 3e-13


def test_drag_dumbbell_contacts_match_ballistic_when_drag_vanishes(rng):
    body = Dumbbell(A, L_over_R=0.1, mass_kg=M)
    R0 = random_rotation(rng)
    W0 = rng.normal(0, 20.0, 3)
    pos = (0.0, 0.0, A + 0.5 * body.L_m * abs(R0[2, 2]) + 0.05)
    a, _ = bounce_drop(body, position_m=pos, rot=R0, omega_radps=W0, max_impacts=6)
    b, _ = bounce_drop(
        body, position_m=pos, rot=R0, omega_radps=W0, max_impacts=6, k1_per_s=1e-300, k2_per_m=0.0
    )  # the RK4 path with no drag
    # (later impacts drift apart: the dumbbell amplifies rounding differences ~2x per impact)
    assert np.allclose(a[:, C_T], b[:, C_T], rtol=0, atol=1e-13)
    assert np.array_equal(a[:, C_PART], b[:, C_PART])


def test_wear_law_counts_over_the_run(rng):
    s = Sphere(A, mass_kg=M)
    pos = np.array([[0, 0, A + 0.05], [0, 0, A + 0.06]])
    rows, idx, status = simulate_drops(
        s,
        positions_m=pos,
        rotations=np.stack([np.eye(3)] * 2),
        omegas_radps=np.zeros((2, 3)),
        beta=0.04,
        beta_rate_per_impact=1e-3,
    )
    n = np.arange(len(rows))
    assert np.allclose(rows[:, C_BETA], 0.04 * (1 + 1e-3 * n), rtol=1e-15)
    assert set(idx) == {0, 1}


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(), None),
        (dict(position_m=(0, 0, 0.001)), "penetrates"),
        (dict(position_m=(0, 0, math.nan)), "position_m"),
        (dict(velocity_mps=(0, math.inf, 0)), "velocity_mps"),
        (dict(beta=-0.1), "beta"),
        (dict(beta=math.nan), "beta"),
        (dict(eps_t=1.5), "eps_t"),
        (dict(v_min_mps=-1.0), "v_min_mps"),
        (dict(max_impacts=0), "max_impacts"),
        (dict(g_mps2=0.0), "g_mps2"),
        (dict(k2_per_m=-1.0), "k2_per_m"),
        (dict(rot=2 * np.eye(3)), "rotation"),
    ],
)
def test_bad_parameters_are_named(kwargs, message):
    args = dict(position_m=(0, 0, 0.05))
    args.update(kwargs)
    body = Dumbbell(A, L_over_R=0.1, mass_kg=M)
    if message is None:
        rows, status = bounce_drop(body, **args)
        assert len(rows) > 0
        return
    with pytest.raises(ParameterError, match=message):
        bounce_drop(body, **args)


def test_resting_and_microscopic_drops_terminate():
    s = Sphere(A, mass_kg=M)
    rows, status = bounce_drop(s, position_m=(0, 0, A))  # touching at rest: cannot separate
    assert status == "stuck" and len(rows) == 0
    rows, status = bounce_drop(s, position_m=(0, 0, A + 1e-15))  # a 1 fm fall
    assert status == "v_min" and len(rows) == 1
    # (A + 1e-15) - A carries the rounding of A (ulp 4e-19 m): 1e-3 is the input's precision
    assert -rows[0, C_V + 2] == pytest.approx(math.sqrt(2 * g * 1e-15), rel=1e-3)
    d = Dumbbell(A, L_over_R=0.1, mass_kg=M)
    R0 = random_rotation(np.random.default_rng(5))
    low = A + 0.5 * d.L_m * abs(R0[2, 2])
    rows, status = bounce_drop(
        d, position_m=(0, 0, low + 1e-15), rot=R0, v_min_mps=0.0, max_impacts=5000
    )
    assert status in ("max_impacts", "chain", "stuck") and len(rows) >= 1
    assert np.all(np.diff(rows[:, C_T]) >= 0)


def test_grazing_contact_point_speed_gives_no_spurious_second_hit():
    """Impact with a contact point approaching at 1 µm/s: one tiny impulse, then a flight."""
    s = Sphere(A, mass_kg=M)
    rows, status = bounce_drop(
        s, position_m=(0, 0, A + 1e-9), velocity_mps=(0.3, 0, 0.0), v_min_mps=0.0, max_impacts=3
    )
    v1 = -rows[0, C_V + 2]
    assert v1 == pytest.approx(math.sqrt(2 * g * 1e-9), rel=1e-6)
    assert np.allclose(np.diff(rows[:, C_T]), 2 * rows[:-1, C_VP + 2] / g, rtol=1e-9)


@pytest.mark.parametrize("q", [0.1, 1.9])
def test_exactly_horizontal_axis_touches_with_both_spheres(q):
    """Both spheres touch at once: the second is hit at zero flight time if it still
    approaches (large L), and skipped until it separates otherwise. With eps_t = -1 (no
    tangential work, model/impact.py) the energy never grows."""
    body = Dumbbell(A, L_over_R=q, mass_kg=M)
    R0 = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # e3 = -y, horizontal
    rows, status = bounce_drop(
        body, position_m=(0, 0, A + 0.02), rot=R0, max_impacts=50, eps_t=-1.0
    )
    assert rows[0, C_E3 + 2] == 0.0
    if q > 1:
        assert rows[1, C_T] == rows[0, C_T] and rows[1, C_PART] != rows[0, C_PART]
    else:
        assert rows[1, C_T] > rows[0, C_T] + 1e-3
    E = _energy(body, rows)
    Epost = _energy(body, rows, post=True)
    assert np.all(Epost <= E * (1 + 1e-12))
    assert np.all(E[1:] <= Epost[:-1] * (1 + 1e-12))


# ------------------------------------------------------------------ contact laws
@pytest.mark.parametrize("contact", ["frictionless", "rough"])
@pytest.mark.parametrize("q, rough", [(0.1, False), (0.02, False), (0.1, True), (0.0, True)])
def test_elastic_frictionless_and_rough_conserve_total_energy(q, rough, contact, rng):
    """eps_n = 1 (beta = 0), eps_t = 1: 300 impacts of a spinning dumbbell (L/R = 0.1, 0.02)
    or of a statistical rough dumbbell / sphere conserve the total energy to 1e-12."""
    from model.rough import StatisticalRoughSphere

    rs = StatisticalRoughSphere(A, n_asperities=50_000, asperity_radius_m=1e-5) if rough else None
    body, rows, status, E0 = _elastic_drop(q, contact, rng, roughness=rs)
    assert status == "max_impacts" and len(rows) == 300
    for post in (False, True):
        assert np.max(np.abs(_energy(body, rows, post=post) - E0)) < 1e-12 * E0
    assert np.max(np.abs(rows[:, C_DT])) < 1e-12 * E0


def test_paper_law_reports_its_energy_change(rng):
    """The paper's law (eps_n = eps_t = 1) changes the energy at an off-centre contact; the
    recorded C_DT is exactly each impact's change of the total energy."""
    body, rows, status, E0 = _elastic_drop(0.1, "paper", rng, n=100)
    E_pre, E_post = _energy(body, rows), _energy(body, rows, post=True)
    np.testing.assert_allclose(rows[:, C_DT], E_post - E_pre, rtol=0, atol=1e-12 * E0)
    assert np.max(np.abs(E_post - E0)) > 1e-4 * E0  # the law is not energy conserving
    # and the energy is carried from impact to impact: E0 + cumulative sum of C_DT
    np.testing.assert_allclose(E_post, E0 + np.cumsum(rows[:, C_DT]), rtol=0, atol=1e-12 * E0)


def _drops(q, contact, n, *, v_min=0.1, seed=7):
    from model.bounce import initial_states

    body = Dumbbell(A, L_over_R=q, mass_kg=M)
    gen = np.random.default_rng(seed)
    pos, rot, om = initial_states(body, n_drops=n, height_m=(0.09, 0.10), rng=gen)
    rows, _, _ = simulate_drops(
        body, positions_m=pos, rotations=rot, omegas_radps=om, contact=contact, v_min_mps=v_min
    )
    V = -rows[:, C_V + 2]
    up = V > 0  # Eq. (1) needs a falling centre of mass (simulate_scene: NaN otherwise)
    return V[up], rows[up, C_VP + 2] / V[up]


def test_frictionless_scatter_reproduces_independent_simulation():
    """Issue 14: frictionless, L/R = 0.02, V = 0.3 m/s: std(eps - eps_n(V)) within 10 % of
    6.9e-3 (independent simulation); the paper's law gives ~1.9e-3 there. 3000 drops,
    ~4600 impacts in the window: standard error of the std ~2 %."""
    from model.cor import eps_pade14

    out = {}
    for contact in ("frictionless", "paper"):
        V, eps = _drops(0.02, contact, 3000)
        m = np.abs(V - 0.3) < 0.01
        out[contact] = np.std(eps[m] - eps_pade14(V[m], beta=0.0467))
        assert m.sum() > 3000
    assert out["frictionless"] == pytest.approx(6.9e-3, rel=0.10)
    assert out["paper"] == pytest.approx(1.9e-3, rel=0.15)


def test_frictionless_gives_negative_eps_at_low_speed():
    """Issue 14: L/R = 0.1, drops down to 0.005 m/s: a non-zero share of eps < 0 below
    0.1 m/s with the frictionless law (independent simulation: 3-6e-4)."""
    V, eps = _drops(0.1, "frictionless", 500, v_min=0.005, seed=9)
    low = V < 0.1
    assert low.sum() > 50_000
    assert np.sum(eps[low] < 0) >= 10  # ~6e-4 of ~58 000: ~35 expected, Poisson
    assert np.mean(eps[low] < 0) < 3e-3
    V, eps = _drops(0.1, "paper", 500, v_min=0.005, seed=9)
    assert np.sum(eps[V < 0.1] < 0) <= 5  # the paper's law: ~1e-5 (benchmarks/REPORT.md)
