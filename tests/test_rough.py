"""Tests of model/rough.py (rough spheres, spatial index) and model/rough_bounce.py (bouncing)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from bouncelab.errors import ParameterError
from model.bounce import C_ASP, C_EPSN, C_T, C_V, C_VN, C_VNP, C_VP, C_W, C_WP, C_ZC
from model.cor import eps_pade14
from model.rotation import axis_rotation, random_rotation
from model.rough import (
    ExplicitRoughSphere,
    StatisticalRoughSphere,
    contact_kernel,
    statistical_contact_from_uniforms,
)
from model.rough_bounce import TOL_REL, bounce_rough_drop

R = 0.003
M = 9e-4


def numpy_contact(sphere, rot, U):
    """Independent brute force in numpy: argmax of R u.d + rho (sphere if below R)."""
    d = -np.asarray(rot)[2]
    rho = sphere.radii_m
    s = sphere.radius_m * (U @ d) + rho
    k = int(np.argmax(s))
    if s[k] <= sphere.radius_m:
        return -1, sphere.radius_m
    return k, s[k]


@pytest.fixture(scope="module")
def spheres():
    rng = np.random.default_rng(7)
    return {
        "fixed": ExplicitRoughSphere(R, n_asperities=200_000, asperity_radius_m=3e-6, rng=rng),
        "uniform": ExplicitRoughSphere(
            R, n_asperities=200_000, asperity_radius_m=3e-6, radius_distribution="uniform", rng=rng
        ),
        "sparse": ExplicitRoughSphere(R, n_asperities=300, asperity_radius_m=1e-7, rng=rng),
        "large": ExplicitRoughSphere(
            R, n_asperities=2000, asperity_radius_m=2e-4, radius_distribution="uniform", rng=rng
        ),
    }


@pytest.mark.parametrize("name", ["fixed", "uniform", "sparse", "large"])
def test_index_identical_to_bruteforce(spheres, name, rng):
    sph = spheres[name]
    U = sph.unit_vectors_body
    n_bare = 0
    for j, Q in enumerate(random_rotation(rng, 300)):
        r, k = sph.contact(Q)
        rb, kb = sph.contact_bruteforce(Q)
        assert k == kb and np.array_equal(r, rb)
        if j % 10 == 0:  # the independent numpy reference on a subset (it is slow)
            kn, sn = numpy_contact(sph, Q, U)
            assert k == kn
            assert -r[2] == pytest.approx(sn, rel=1e-14)
        n_bare += k == -1
    if name == "sparse":
        assert n_bare > 200  # sparse coverage: mostly the bare sphere touches
    else:
        assert n_bare == 0


@pytest.mark.parametrize("name", ["fixed", "uniform"])
def test_support_with_exclusion_and_floor(spheres, name, rng):
    sph = spheres[name]
    for d in rng.normal(size=(200, 3)):
        s, k = sph.support(d)
        for kw in ({"exclude": k}, {"floor": R - 3e-6}, {"exclude": k, "floor": R - 1e-6}):
            assert sph.support(d, **kw) == sph.support(d, bruteforce=True, **kw)


def test_equal_radius_ties_go_to_lowest_index():
    rng = np.random.default_rng(3)
    U = rng.normal(size=(5000, 3))
    U[4000] = U[17] = U[2500] = [0.001, -0.002, -1.0]  # three identical asperities at the pole
    sph = ExplicitRoughSphere.from_asperities(R, U, 3e-6)
    # stored order = index order: the three duplicates keep their relative order
    dup = np.flatnonzero(
        np.all(
            sph.unit_vectors_body == sph.unit_vectors_body[np.argmax(-sph.unit_vectors_body[:, 2])],
            axis=1,
        )
    )
    assert dup.size == 3
    r, k = sph.contact(np.eye(3))
    assert k == dup.min() == sph.contact_bruteforce(np.eye(3))[1]
    # a tie between an asperity and the bare sphere goes to the sphere (index -1)
    one = ExplicitRoughSphere.from_asperities(R, [[1.0, 0, 0]], 1e-6)
    assert one.contact(np.eye(3))[1] == -1


def test_contact_geometry_fixed_radius(spheres, rng):
    """Equal radii: the contact asperity is the one nearest the south pole; r_z of Eq. (12)."""
    sph = spheres["fixed"]
    U = sph.unit_vectors_body
    for Q in random_rotation(rng, 30):
        r, k = sph.contact(Q)
        world_z = U @ Q[2]
        assert k == int(np.argmin(world_z))  # lowest centre = nearest the south pole
        rxy = math.hypot(r[0], r[1])
        assert r[2] == pytest.approx(-math.sqrt(R**2 - rxy**2) - 3e-6, rel=1e-12)


def test_explicit_rxy_is_rayleigh_eq14(spheres, rng):
    """Random orientations of the explicit sphere: P(r_xy <= t) = 1 - exp(-lambda pi t^2)."""
    sph = spheres["fixed"]
    lam = sph.n_asperities / (4 * math.pi * R**2)
    rxy = np.array([math.hypot(*sph.contact(Q)[0][:2]) for Q in random_rotation(rng, 3000)])
    p = stats.kstest(rxy, lambda t: 1 - np.exp(-lam * math.pi * t**2)).pvalue
    assert p > 0.01


def test_statistical_contact(rng):
    st = StatisticalRoughSphere(R, n_asperities=1_000_000, asperity_radius_m=5e-7)
    r = st.sample_contact(rng, size=20000)
    rxy = np.hypot(r[:, 0], r[:, 1])
    lam = st.lam_per_m2
    assert stats.kstest(rxy, lambda t: 1 - np.exp(-lam * math.pi * t**2)).pvalue > 0.01
    theta = np.mod(np.arctan2(r[:, 1], r[:, 0]), 2 * math.pi)
    assert stats.kstest(theta, stats.uniform(0, 2 * math.pi).cdf).pvalue > 0.01
    np.testing.assert_allclose(r[:, 2], -np.sqrt(R**2 - rxy**2) - 5e-7, rtol=1e-14)
    # Eq. (19): r_x is normal with variance 1/(2 pi lambda)
    assert stats.kstest(r[:, 0], stats.norm(0, 1 / math.sqrt(2 * math.pi * lam)).cdf).pvalue > 0.01
    assert np.array_equal(
        statistical_contact_from_uniforms(0.0, 0.3, R, 5e-7, lam), [0.0, 0.0, -R - 5e-7]
    )
    # the flat-disc tail beyond R is clamped, never NaN
    far = statistical_contact_from_uniforms(1 - 1e-16, 0.0, R, 5e-7, 1.0)
    assert np.all(np.isfinite(far)) and far[0] == R
    assert st.sample_contact(rng).shape == (3,)


def test_contact_kernel_callable_from_njit(spheres):
    from numba import njit

    @njit
    def lowest(rot, ka):
        return contact_kernel(rot, *ka)

    sph = spheres["uniform"]
    Q = axis_rotation(np.array([0.0, 1.0, 0.0]), 0.3)
    r, k = lowest(Q, sph.kernel_arrays)
    assert k == sph.contact(Q)[1]


@pytest.mark.parametrize(
    "kw, ok",
    [
        ({}, True),
        ({"radius_distribution": "uniform"}, True),
        ({"n_asperities": 0}, False),
        ({"n_asperities": 2.5}, False),
        ({"n_asperities": 10**9}, False),
        ({"asperity_radius_m": 0.003}, False),
        ({"asperity_radius_m": -1e-6}, False),
        ({"asperity_radius_m": np.nan}, False),
        ({"radius_distribution": "gauss"}, False),
    ],
)
def test_bad_parameters(kw, ok):
    args = dict(n_asperities=100, asperity_radius_m=1e-6, rng=1) | kw
    if ok:
        assert ExplicitRoughSphere(R, **args).n_asperities == 100
    else:
        with pytest.raises(ParameterError):
            ExplicitRoughSphere(R, **args)


@pytest.mark.parametrize(
    "rot", [np.eye(3) * 2, np.diag([1.0, 1.0, -1.0]), np.full((3, 3), np.nan), np.eye(2), "x"]
)
def test_bad_orientation(spheres, rot):
    assert spheres["sparse"].contact(np.eye(3))[0].shape == (3,)
    with pytest.raises(ParameterError):
        spheres["sparse"].contact(rot)


def test_statistical_bad_parameters():
    with pytest.raises(ParameterError):
        StatisticalRoughSphere(R, n_asperities=0, asperity_radius_m=1e-6)
    with pytest.raises(ParameterError):
        StatisticalRoughSphere(R, n_asperities=10, asperity_radius_m=1.0)


# ----------------------------------------------------------------------------- bouncing
def test_perfect_sphere_bounces_exactly():
    h = 0.1
    out, status = bounce_rough_drop(R, mass_kg=M, position_m=[0, 0, h + R], v_min_mps=0.1)
    assert status == "v_min"
    V = -out[:, C_V + 2]
    eps = out[:, C_VP + 2] / V
    np.testing.assert_allclose(eps, eps_pade14(V), rtol=1e-13)
    assert out[0, C_T] == pytest.approx(math.sqrt(2 * h / 9.81), rel=1e-13)
    flights = np.diff(out[:, C_T])
    np.testing.assert_allclose(flights, 2 * out[:-1, C_VP + 2] / 9.81, rtol=1e-10)
    assert np.all(out[:, C_W : C_W + 3] == 0) and np.all(out[:, C_ASP] == -1)
    np.testing.assert_allclose(out[:, C_ZC], R, rtol=1e-12)


def _replay_min_gap(sph, rot0, z0, vz, W, t_end, n=1500):
    """Densely sampled gap z - S over a flight (brute-force support), before t_end."""
    wn = np.linalg.norm(W)
    gaps = []
    for t in np.linspace(0, t_end, n, endpoint=False)[1:]:
        Q = axis_rotation(W / wn, wn * t) @ rot0 if wn else rot0
        z = z0 + vz * t - 0.5 * 9.81 * t * t
        s, _ = sph.support(-Q[2], bruteforce=True)
        gaps.append(z - s)
    return min(gaps)


def test_fast_spinning_rough_sphere_never_misses_a_contact():
    rng = np.random.default_rng(11)
    sph = ExplicitRoughSphere(
        R, n_asperities=20_000, asperity_radius_m=3e-5, radius_distribution="uniform", rng=rng
    )
    rot0 = random_rotation(rng)
    W0 = np.array([800.0, -300.0, 150.0])  # rad/s: many asperities pass under per flight
    out, status = bounce_rough_drop(
        sph,
        mass_kg=M,
        position_m=[0, 0, R + 0.01],
        rot=rot0,
        omega_radps=W0,
        v_min_mps=1e-3,
        max_impacts=60,
    )
    assert len(out) >= 10
    # reconstruct the orientation at each impact by replaying the exact flights
    rot, t_prev = rot0, 0.0
    z0, vz, W = R + 0.01, 0.0, W0
    tol = TOL_REL * R
    for row in out[:8]:
        dt = row[C_T] - t_prev
        assert _replay_min_gap(sph, rot, z0, vz, W, dt) > -tol
        wn = np.linalg.norm(W)
        rot = axis_rotation(W / wn, wn * dt) @ rot
        s, k = sph.support(-rot[2], bruteforce=True)
        assert k == row[C_ASP]
        assert abs(row[C_ZC] - s) <= tol  # in contact at the recorded time
        z0, vz, W, t_prev = row[C_ZC], row[C_VP + 2], row[C_WP : C_WP + 3], row[C_T]


@pytest.mark.parametrize("kind", ["explicit", "statistical"])
def test_contact_law_and_termination(kind):
    rng = np.random.default_rng(5)
    if kind == "explicit":
        sph = ExplicitRoughSphere(R, n_asperities=100_000, asperity_radius_m=3e-6, rng=rng)
    else:
        sph = StatisticalRoughSphere(R, n_asperities=100_000, asperity_radius_m=3e-6)
    out, status = bounce_rough_drop(
        sph,
        mass_kg=M,
        position_m=[0, 0, 0.1],
        rot=random_rotation(rng),
        v_min_mps=1e-4,
        max_impacts=5000,
        rng=rng,
    )
    assert status in ("v_min", "chain")  # must end; tiny flights at the end are resolved
    assert len(out) > 100
    np.testing.assert_allclose(out[:, C_VNP], out[:, C_EPSN] * out[:, C_VN], rtol=1e-9, atol=1e-15)
    assert np.all(np.diff(out[:, C_T]) >= 0)
    assert np.all(out[:, C_VN] > 0)


def test_release_state_checked():
    sph = StatisticalRoughSphere(R, n_asperities=1000, asperity_radius_m=1e-6)
    with pytest.raises(ParameterError, match="position_m"):
        bounce_rough_drop(sph, mass_kg=M, position_m=[0, 0, R], rng=np.random.default_rng(0))
    with pytest.raises(ParameterError, match="rng"):
        bounce_rough_drop(sph, mass_kg=M, position_m=[0, 0, 0.1])
    with pytest.raises(ParameterError, match="mass_kg"):
        bounce_rough_drop(R, mass_kg=-1, position_m=[0, 0, 0.1])
    with pytest.raises(ParameterError, match="rot"):
        bounce_rough_drop(R, mass_kg=M, position_m=[0, 0, 0.1], rot=np.ones((3, 3)))


@pytest.mark.slow
def test_full_size_index_3e6():
    rng = np.random.default_rng(1)
    sph = ExplicitRoughSphere(
        R, n_asperities=3_000_000, asperity_radius_m=3e-6, radius_distribution="uniform", rng=rng
    )
    for Q in random_rotation(rng, 200):
        assert sph.contact(Q)[1] == sph.contact_bruteforce(Q)[1]


def test_sigma_r_rises_towards_small_V():
    """Fig. 6 trend at reduced size: sigma_r(V) of Eq. (10) is larger at 0.2 m/s than at 1 m/s."""
    from model.stats import sigma_r

    rng = np.random.default_rng(8)
    sph = ExplicitRoughSphere(
        R, n_asperities=300_000, asperity_radius_m=3e-6, radius_distribution="uniform", rng=rng
    )
    rows = []
    for Q in random_rotation(rng, 60):
        out, _ = bounce_rough_drop(
            sph, mass_kg=M, position_m=[0, 0, R + rng.uniform(0.09, 0.1)], rot=Q, v_min_mps=0.1
        )
        rows.append(out)
    out = np.concatenate(rows)
    V = -out[:, C_V + 2]
    eps = out[:, C_VP + 2] / V
    s = sigma_r(V, eps, dV_mps=0.05, V_grid=[0.2, 1.0]).set_index("V_mps")
    lo, hi = s.loc[0.2], s.loc[1.0]
    assert lo.n > 100 and hi.n > 100
    # standard errors of a standard deviation ~ sigma / sqrt(2 n): demand 3 of them
    se = math.hypot(lo.sigma_r / math.sqrt(2 * lo.n), hi.sigma_r / math.sqrt(2 * hi.n))
    assert lo.sigma_r - hi.sigma_r > 3 * se


def test_elastic_limit_eps_n_one_never_loses_energy():
    """beta = 0 (eps_n = 1): a perfect sphere bounces with eps = 1 until max_impacts."""
    out, status = bounce_rough_drop(
        R, mass_kg=M, position_m=[0, 0, 0.05], beta=0.0, max_impacts=200
    )
    assert status == "max_impacts" and len(out) == 200
    V = -out[:, C_V + 2]
    np.testing.assert_allclose(out[:, C_VP + 2] / V, 1.0, rtol=1e-13)
    np.testing.assert_allclose(V, V[0], rtol=1e-11)


def test_scene_entry_point_used_by_simulate(tmp_path):
    """simulate_scene runs explicit roughness through model.rough_bounce.simulate_rough_drops."""
    from bouncelab.scene import validate_scene
    from model.simulate import simulate_scene

    scene = validate_scene(
        {
            "ball": {"radius_m": R, "mass_kg": M, "beta": 0.0467},
            "roughness": {"n_asperities": 5000, "asperity_radius_m": 3e-6, "model": "explicit"},
            "drop": {"height_m": [0.05, 0.06], "count": 3, "v_min_mps": 0.3},
        }
    )
    df = simulate_scene(scene, rng=np.random.default_rng(3))
    assert set(df.sequence) == {0, 1, 2}
    assert np.all(df.asperity >= -1) and np.all(df.V_mps > 0)
    np.testing.assert_allclose(df.Vpost_n_mps, df.eps_n * df.Vn_mps, rtol=1e-9)
    again = simulate_scene(scene, rng=np.random.default_rng(3))
    assert again.equals(df)


def test_figures_5_6_return_figures(tmp_path):
    import pandas as pd
    from matplotlib.figure import Figure

    from model.figures import fig5_eps_vs_V, fig6_sigma_r

    rng = np.random.default_rng(0)
    V = rng.uniform(0.1, 1.4, 3000)
    df = pd.DataFrame({"V_mps": V, "eps": eps_pade14(V) - rng.exponential(1e-3, V.size)})
    for fig in (
        fig5_eps_vs_V(df),
        fig6_sigma_r(df),
        fig5_eps_vs_V(df.iloc[:0]),
        fig6_sigma_r(df.iloc[:1]),
    ):
        assert isinstance(fig, Figure)


def test_tiny_flights_at_the_end_never_miss_a_contact():
    """End of a sequence (V down to 1 mm/s, flights of ~0.2 ms): replay every flight exactly and
    check the last ones densely with the brute-force support."""
    rng = np.random.default_rng(12)
    sph = ExplicitRoughSphere(
        R, n_asperities=20_000, asperity_radius_m=2e-5, radius_distribution="uniform", rng=rng
    )
    rot0 = random_rotation(rng)
    z_start = R + 0.005
    out, status = bounce_rough_drop(
        sph,
        mass_kg=M,
        position_m=[0, 0, z_start],
        rot=rot0,
        omega_radps=[30.0, 0.0, 5.0],
        v_min_mps=1e-3,
        max_impacts=3000,
    )
    assert status == "v_min" and len(out) > 50
    assert -out[-1, C_V + 2] < 0.02  # really small flights at the end
    tol = TOL_REL * R
    rot, t_prev, z0, vz, W = rot0, 0.0, z_start, 0.0, np.array([30.0, 0.0, 5.0])
    for n, row in enumerate(out):
        dt = row[C_T] - t_prev
        if n >= len(out) - 6:
            assert _replay_min_gap(sph, rot, z0, vz, W, dt, n=600) > -tol
        wn = np.linalg.norm(W)
        rot = axis_rotation(W / wn, wn * dt) @ rot
        s, _ = sph.support(-rot[2], bruteforce=True)
        assert abs(row[C_ZC] - s) <= 10 * tol
        z0, vz, W, t_prev = row[C_ZC], row[C_VP + 2], row[C_WP : C_WP + 3], row[C_T]


@pytest.mark.parametrize("contact, eps_t", [("paper", -1.0), ("rough", 1.0), ("frictionless", 1.0)])
@pytest.mark.parametrize("kind", ["explicit", "statistical"])
def test_elastic_rough_sphere_conserves_total_energy(kind, contact, eps_t):
    """eps_n = 1 (beta = 0) and an energy-conserving contact law (paper with eps_t = -1 =
    rough with eps_t = 1: the contact velocity is reversed; frictionless: a normal
    impulse): M V^2/2 + J Omega^2/2 + M g z is conserved over a whole spinning drop
    (1e-12 relative)."""
    rng = np.random.default_rng(9)
    if kind == "explicit":
        sph = ExplicitRoughSphere(
            R, n_asperities=50_000, asperity_radius_m=1e-5, radius_distribution="uniform", rng=rng
        )
    else:
        sph = StatisticalRoughSphere(R, n_asperities=50_000, asperity_radius_m=1e-5)
    W0 = np.array([40.0, -25.0, 10.0])
    z0 = R + 0.02
    out, _ = bounce_rough_drop(
        sph,
        mass_kg=M,
        position_m=[0, 0, z0],
        rot=random_rotation(rng),
        omega_radps=W0,
        beta=0.0,
        eps_t=eps_t,
        contact=contact,
        max_impacts=300,
        rng=rng,
    )
    assert len(out) == 300
    J = 0.4 * M * R**2
    E0 = M * 9.81 * z0 + 0.5 * J * W0 @ W0
    Vp, Wp = out[:, C_VP : C_VP + 3], out[:, C_WP : C_WP + 3]
    E = (
        0.5 * M * np.einsum("ij,ij->i", Vp, Vp)
        + 0.5 * J * np.einsum("ij,ij->i", Wp, Wp)
        + M * 9.81 * out[:, C_ZC]
    )
    np.testing.assert_allclose(E, E0, rtol=1e-12)
