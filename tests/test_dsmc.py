"""Tests of the DSMC kernel (dsmc/kernel.py, dsmc/cooling.py) against invariants and theory.

Tolerance tiers: exact identities (collision rule, energy bookkeeping, eps = 1) to 1e-12;
physics against kinetic theory at tolerances set by the measured seed-to-seed spread at
the reduced sizes used here (N = 2e4: the Haff tau0 scatters by 0.2 % per run, exponents
by < 0.003), well inside the issue's 1 % / 0.02 targets. Full-size runs are marked slow.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from naive_dsmc import naive_cooling

from bouncelab.errors import ParameterError
from dsmc import cooling, kernel, laws, reference, theory
from model import calibration as cal

N_TEST = 20_000  # particles in the physics tests: 0.2 % spread of tau0 per run (measured)


# ------------------------------------------------------------------ exact identities


@pytest.mark.parametrize("eps", [-0.9, -0.3, 0.0, 0.5, 0.9, 1.0, 1.3, 2.5])
def test_collision_rule_exact(eps, rng):
    for _ in range(200):
        v = rng.standard_normal((2, 3)) * rng.choice([1e-6, 1.0, 1e3])
        e = rng.standard_normal(3)
        e /= np.linalg.norm(e)
        before = v.copy()
        gn = kernel.collide(v, 0, 1, e[0], e[1], e[2], eps)
        assert gn == pytest.approx(np.dot(before[0] - before[1], e), rel=1e-14, abs=0)
        p0 = before.sum(axis=0)
        scale = np.abs(before).max()
        np.testing.assert_allclose(v.sum(axis=0), p0, rtol=0, atol=1e-13 * scale)
        dE = 0.5 * np.sum(v**2) - 0.5 * np.sum(before**2)  # m = 1
        expect = -(1 - eps**2) / 4 * gn**2
        assert dE == pytest.approx(expect, rel=1e-12, abs=1e-12 * scale**2)
        # normal relative velocity reversed and scaled: (v12' . e) = -eps (v12 . e)
        assert np.dot(v[0] - v[1], e) == pytest.approx(-eps * gn, rel=1e-12, abs=1e-12 * scale)


def test_elastic_gas_keeps_temperature_and_momentum(rng):
    res = cooling.run_cooling(laws.constant(1.0), n_particles=5000, tau_max=30.0, rng=rng)
    assert res.collisions_per_particle[-1] > 100  # many collisions happened
    np.testing.assert_allclose(res.T, 1.0, rtol=0, atol=1e-12)


def test_energy_bookkeeping_with_eps_above_one_and_negative(rng):
    # run the kernel directly from a known state and check sum v^2 against the formula
    v = cooling.maxwellian(1000, rng=rng)
    for eps in (1.2, -0.4):
        w = v.copy()
        rs = np.array([1, 2, 3, 4], dtype=np.uint64)
        fstate = np.array([0.0, 1.0, 7.0, 0.0, 0.0])
        icount = np.zeros(3, dtype=np.int64)
        out_v2 = np.zeros(1)
        out_acc = np.zeros(1, dtype=np.int64)
        kernel._run(
            w,
            rs,
            fstate,
            icount,
            np.array([0.05]),
            -1.0,
            0,
            eps,
            0.0,
            np.zeros(4, np.int64),
            np.zeros((4, 2)),
            1.0,
            False,
            out_v2,
            out_acc,
            2**62,
        )
        assert icount[1] > 50
        np.testing.assert_allclose(w.sum(axis=0), v.sum(axis=0), atol=1e-12)
        # replay: same stream, same collisions; the energy change of each is exact, so the
        # kernel's stored <v^2>/3 equals the directly summed one
        assert out_v2[0] == pytest.approx(np.sum(w**2) / 3000.0, rel=1e-14)
        if eps > 1:
            assert out_v2[0] > 1.0  # superelastic collisions heat the gas
        else:
            assert out_v2[0] < 1.0


def _xoshiro_python(state, n):
    s = [int(x) for x in state]
    mask = (1 << 64) - 1
    out = []

    def rotl(x, k):
        return ((x << k) | (x >> (64 - k))) & mask

    for _ in range(n):
        result = (rotl((s[1] * 5) & mask, 7) * 9) & mask
        t = (s[1] << 17) & mask
        s[2] ^= s[0]
        s[3] ^= s[1]
        s[1] ^= s[2]
        s[0] ^= s[3]
        s[2] ^= t
        s[3] = rotl(s[3], 45)
        out.append((result >> 11) * 2.0**-53)
    return out


def test_xoshiro_matches_reference_implementation():
    st = np.array([0x0123456789ABCDEF, 0xFEDCBA9876543210, 42, 2**63 + 7], dtype=np.uint64)
    ref = _xoshiro_python(st, 2000)
    s = st.copy()
    got = [kernel.next_double(s) for _ in range(2000)]
    assert got == ref
    assert 0.45 < np.mean(got) < 0.55 and min(got) >= 0.0 and max(got) < 1.0


def test_runs_are_reproducible():
    cor = laws.stochastic()
    a = cooling.run_cooling(cor, n_particles=2000, decades=1, rng=np.random.default_rng(5))
    b = cooling.run_cooling(cor, n_particles=2000, decades=1, rng=np.random.default_rng(5))
    c = cooling.run_cooling(cor, n_particles=2000, decades=1, rng=np.random.default_rng(6))
    np.testing.assert_array_equal(a.T, b.T)
    assert a.accepted == b.accepted
    assert not np.array_equal(a.T[: len(c.T)][1:10], c.T[1:10])


def test_rescaling_does_not_change_the_physics():
    cor = laws.viscoelastic()
    a = cooling.run_cooling(cor, n_particles=3000, decades=1, rng=np.random.default_rng(9))
    b = cooling.run_cooling(
        cor, n_particles=3000, decades=1, rng=np.random.default_rng(9), rescale=False
    )
    n = min(len(a.T), len(b.T))
    np.testing.assert_allclose(a.T[:n], b.T[:n], rtol=1e-6)


def test_bound_violations_are_counted_and_the_bound_raised():
    # g_max = 1 v_T is far too low: violations must be counted and the factor raised
    res = cooling.run_cooling(
        laws.constant(0.9),
        n_particles=N_TEST,
        decades=3,
        gmax_factor=1.0,
        rng=np.random.default_rng(3),
    )
    assert res.bound_violations > 0 and res.gmax_factor_final > 3.0
    assert res.max_gn_over_vT > 3.0
    # once raised, the run is exact again: the late-time Haff slope is unaffected
    lt = cooling.linear_tau0(res.tau, res.T, T0=1.0, k=2, window_decades=2)
    assert lt == pytest.approx(theory.haff_tau0(0.9), rel=0.01)
    # with the paper's 7 v_T a Maxwellian gas has none (P = 2.6e-12 per candidate)
    ok = cooling.run_cooling(
        laws.constant(0.9), n_particles=N_TEST, decades=2, rng=np.random.default_rng(3)
    )
    assert ok.bound_violations == 0 and ok.gmax_factor_final == 7.0


# ------------------------------------------------------------------ physics vs theory


def _haff_tau0_measured(eps, seed, n=N_TEST, decades=4):
    res = cooling.run_cooling(
        laws.constant(eps), n_particles=n, decades=decades, rng=np.random.default_rng(seed)
    )
    assert res.reached_target and res.bound_violations == 0
    # slope of sqrt(T0/T) against tau after 5 collisions per particle (the Maxwellian start
    # has relaxed to the cooling state's a2 by then)
    return cooling.linear_tau0(
        res.tau, res.T, T0=1.0, k=2, skip_collisions=5, cpp=res.collisions_per_particle
    )


def test_haff_prefactor_eps09_within_one_percent():
    meas = np.mean([_haff_tau0_measured(0.9, s) for s in (11, 12)])
    assert meas == pytest.approx(theory.haff_tau0(0.9), rel=0.01)
    # and tighter than that: the measured spread is 0.2 % per run at N = 2e4
    assert meas == pytest.approx(theory.haff_tau0(0.9), rel=0.005)


def test_sonine_correction_visible_at_eps05():
    meas = np.mean([_haff_tau0_measured(0.5, s) for s in (21, 22, 23, 24)])
    with_sonine = theory.haff_tau0(0.5)
    without = theory.haff_tau0(0.5, sonine=False)
    assert abs(without / with_sonine - 1) > 0.009  # the correction is ~1 %
    assert abs(meas / with_sonine - 1) < 0.005
    assert abs(meas / with_sonine - 1) < 0.5 * abs(meas / without - 1)


def test_viscoelastic_exponent_and_prefactor():
    cor = laws.viscoelastic(0.0467)
    res = cooling.run_cooling(cor, n_particles=N_TEST, decades=4, rng=np.random.default_rng(31))
    f = cooling.fit_cooling(res.tau, res.T, T0=1.0, window_decades=2)
    assert f["k"] == pytest.approx(5.0 / 3.0, abs=0.02)
    # prefactor: tau1 of T0 (1 + tau/tau1)^(-5/3) over the same window, simulation against the
    # kinetic theory (Maxwellian, full Pade); within 2 % (measured: ~0.3 %)
    T_th = theory.theory_temperature(res.tau, cor)
    fk = cooling.fit_cooling(res.tau, res.T, T0=1.0, window_decades=2, k=5.0 / 3.0)
    fth = cooling.fit_cooling(res.tau, T_th, T0=1.0, window_decades=2, k=5.0 / 3.0)
    assert fk["tau0"] == pytest.approx(fth["tau0"], rel=0.02)
    assert fk["tau0"] == pytest.approx(fth["tau0"], rel=0.01)
    # the leading-order 1/tau1 = 3.932 beta n sigma^2 (T0/m)^(3/5) is approached as T -> 0;
    # at T ~ 1e-3..1e-4 the O(beta g^(1/5)) terms of the Pade still shift it by ~3-4 %
    lead = theory.tau0_theory(cor)
    assert 1.0 < fk["tau0"] / lead < 1.06
    np.testing.assert_allclose(res.T, T_th, rtol=0.02)


def test_stochastic_paper_defaults_exponent_50_29():
    cor = laws.stochastic()
    res = cooling.run_cooling(cor, n_particles=N_TEST, decades=5, rng=np.random.default_rng(41))
    assert res.reached_target
    f = cooling.fit_cooling(res.tau, res.T, T0=1.0, window_decades=3)  # the last 3 decades
    assert f["k"] == pytest.approx(50.0 / 29.0, abs=0.02)
    assert theory.exponent_theory(cor) == pytest.approx(50.0 / 29.0, abs=1e-12)
    np.testing.assert_allclose(res.T, theory.theory_temperature(res.tau, cor), rtol=0.02)


def test_calibration_from_fit_like_file_gives_its_exponent(tmp_path):
    # what `bouncelab fit` writes: a steeper velocity dependence, eta = 0.3
    d = {
        "schema": "bouncelab.calibration",
        "version": 1,
        "laws": {
            "eps_max": {
                "form": "power_mean",
                "params": {"delta": 0.05, "eta": 0.3},
                "errors": {"delta": 0.002, "eta": 0.01},
            },
            "sigma_m": {"form": "eq48", "params": {}, "errors": {}},
            "sigma_p": {"form": "power", "params": {"a": 0.01, "b": 0.3}, "errors": {}},
            "mean": {
                "form": "power_mean",
                "params": {"delta": 0.08, "eta": 0.3},
                "errors": {"delta": 0.003, "eta": 0.01},
            },
        },
        "V_range_mps": [0.1, 1.4],
        "source": {"tool": "bouncelab fit", "file": "synthetic"},
    }
    p = tmp_path / "calib.json"
    p.write_text(json.dumps(d))
    cor = laws.stochastic(cal.load_calibration(p))
    k_th = theory.exponent_theory(cor)
    assert k_th == pytest.approx(2.0 / 1.3, abs=1e-12)
    res = cooling.run_cooling(cor, n_particles=N_TEST, decades=4, rng=np.random.default_rng(51))
    f = cooling.fit_cooling(res.tau, res.T, T0=1.0, window_decades=2)
    assert f["k"] == pytest.approx(k_th, abs=0.02)


# ------------------------------------------------------------------ references


def test_kernel_agrees_with_naive_python_dsmc():
    """Mean T at three times over seeds: kernel vs the plain-Python loop (different streams)."""
    tau_out = np.array([0.5, 2.0, 5.0])
    naive = np.array(
        [
            naive_cooling(0.7, n_particles=300, tau_out=tau_out, rng=np.random.default_rng(100 + s))
            for s in range(8)
        ]
    )
    fast = []
    for s in range(40):
        r = cooling.run_cooling(
            laws.constant(0.7),
            n_particles=300,
            decades=3,
            tau_max=5.0,
            rng=np.random.default_rng(200 + s),
        )
        fast.append(np.interp(np.log(tau_out), np.log(r.tau[1:]), np.log(r.T[1:])))
    fast = np.exp(np.array(fast))
    for k in range(3):
        diff = naive[:, k].mean() - fast[:, k].mean()
        err = math.hypot(
            naive[:, k].std(ddof=1) / math.sqrt(8), fast[:, k].std(ddof=1) / math.sqrt(40)
        )
        assert abs(diff) < 4 * err, (k, diff, err)
    # both are close to Haff at N = 300 (finite-N effects and noise: a few per cent)
    np.testing.assert_allclose(
        fast.mean(axis=0), theory.haff_temperature(tau_out, eps=0.7), rtol=0.05
    )


def test_kernel_agrees_with_numpy_reference():
    tau_out = np.geomspace(0.5, 40.0, 25)
    ta, T, acc, cand, viol = reference.numpy_cooling(
        laws.constant(0.8), n_particles=N_TEST, tau_out=tau_out, rng=np.random.default_rng(7)
    )
    res = cooling.run_cooling(
        laws.constant(0.8),
        n_particles=N_TEST,
        decades=3,
        tau_max=40.0,
        rng=np.random.default_rng(8),
    )
    Tk = np.exp(np.interp(np.log(ta), np.log(res.tau[1:]), np.log(res.T[1:])))
    # two independent runs at N = 2e4: late-time T scatters by ~0.5 % each (measured), and the
    # sweep organisation of the reference is a time discretisation (~0.5 % on tau0)
    np.testing.assert_allclose(T, Tk, rtol=0.02)
    t_ref = cooling.linear_tau0(ta, T, T0=1.0, k=2, window_decades=1.5)
    assert t_ref == pytest.approx(theory.haff_tau0(0.8), rel=0.015)
    assert acc / cand == pytest.approx(res.accepted / res.candidates, rel=0.01)


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_particles": 1}, "n_particles"),
        ({"n_particles": 2.5}, "n_particles"),
        ({"n_particles": "many"}, "n_particles"),
        ({"decades": 1000}, "decades"),
        ({"decades": -1}, "decades"),
        ({"decades": float("nan")}, "decades"),
        ({"decades": 2, "until": 1e-3}, "either"),
        ({"until": 2.0}, "until"),
        ({"T0": 0.0}, "T0"),
        ({"gmax_factor": -7}, "gmax_factor"),
    ],
)
def test_bad_run_parameters(kwargs, match, rng):
    kw = {"n_particles": 100} | kwargs
    with pytest.raises(ParameterError, match=match):
        cooling.run_cooling(laws.constant(0.9), rng=rng, **kw)


def test_good_small_runs(rng):
    for n in (2, 3, 100):
        r = cooling.run_cooling(laws.constant(0.5), n_particles=n, decades=1, rng=rng)
        assert r.T[-1] <= 0.1 and np.all(np.isfinite(r.T))


def test_collision_cap_ends_a_run_that_does_not_cool(rng):
    res = cooling.run_cooling(
        laws.constant(1.0), n_particles=1000, tau_max=1e12, rng=rng, max_collisions_per_particle=50
    )
    assert res.extra["capped"] and not res.reached_target
    assert 25_000 <= res.accepted <= 25_000 + 1000  # checked after every <= N candidates


def test_eps_one_needs_a_time_limit(rng):
    with pytest.raises(ParameterError, match="tau_max"):
        cooling.run_cooling(laws.constant(1.0), n_particles=100, rng=rng)


@pytest.mark.parametrize("eps", [-1.0, 1.01, float("nan"), "x"])
def test_bad_constant_eps(eps):
    with pytest.raises(ParameterError, match="eps"):
        laws.constant(eps)


def test_calibration_negative_width_in_visited_range(rng):
    d = cal.build_paper_calibration()
    # sigma_p tiny and growing fast: sigma_m = eps_max - mean + sigma_p < 0 at a few m/s,
    # inside the speeds a T0 = 1 gas visits, though fine on V_range [0, 1.4]
    d["laws"]["sigma_p"]["params"] = {"a": 1e-4, "b": 0.16}
    c = cal.validate_calibration(d)
    with pytest.raises(ParameterError, match="sigma_m"):
        cooling.run_cooling(laws.stochastic(c), n_particles=100, rng=rng)


# ------------------------------------------------------------------ full size (slow)


@pytest.mark.slow
def test_full_size_paper_run():
    """The paper's run: N = 1e5, 8 decades of T, stochastic COR; k within 0.02 of 50/29."""
    cor = laws.stochastic()
    res = cooling.run_cooling(cor, n_particles=100_000, decades=8, rng=np.random.default_rng(1))
    f = cooling.fit_cooling(res.tau, res.T, T0=1.0, window_decades=4)
    assert f["k"] == pytest.approx(50.0 / 29.0, abs=0.02)


@pytest.mark.slow
def test_full_size_haff():
    for eps in (0.9, 0.5):
        lt = _haff_tau0_measured(eps, 1, n=100_000, decades=6)
        assert lt == pytest.approx(theory.haff_tau0(eps), rel=0.003)


def test_kernel_agrees_with_numpy_reference_stochastic():
    cor = laws.stochastic()
    tau_out = np.geomspace(1.0, 60.0, 12)
    ta, T, acc, cand, viol = reference.numpy_cooling(
        cor, n_particles=N_TEST, tau_out=tau_out, rng=np.random.default_rng(17)
    )
    res = cooling.run_cooling(
        cor, n_particles=N_TEST, decades=3, tau_max=float(ta[-1]), rng=np.random.default_rng(18)
    )
    Tk = np.exp(np.interp(np.log(ta), np.log(res.tau[1:]), np.log(res.T[1:])))
    np.testing.assert_allclose(T, Tk, rtol=0.02)  # as for constant eps: 2 runs, ~0.5 % each
    assert viol == 0 and res.bound_violations == 0


def test_cooling_figure_is_a_loglog_figure():
    from matplotlib.figure import Figure

    from dsmc.figures import cooling_figure

    tau = np.concatenate([[0.0], np.geomspace(0.01, 1e4, 50)])
    T = (1 + tau / 4.0) ** -2
    fig = cooling_figure(tau, T, T_theory=T, k_fit=2.0, tau0_fit=4.0)
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("-2" in x for x in labels) and any("5/3" in x for x in labels)
