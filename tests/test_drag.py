"""Tests of model/drag.py: drag constants, closed-form flights, inversion, drag-corrected COR.

Tolerances: identities (drag-free limits, inverse of the forward map) to 1e-12 relative;
closed forms against adaptive quadrature of the defining integrals to 1e-12 and against
``solve_ivp`` (DOP853, rtol 1e-13) to 1e-10 (the integrator's own accuracy).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from bouncelab.errors import ParameterError
from model.drag import (
    ascent,
    drag_acceleration,
    drag_constants,
    drag_corrected_cor,
    fall_height_from_speed,
    fall_time_from_speed,
    impact_speed_after_flight,
    impact_speed_from_height,
    launch_speed_from_flight_time,
    vertical_flight_time,
)

G = 9.81
PINGPONG = drag_constants(mass_kg=2.7e-3, radius_m=0.02)
STEEL = drag_constants(mass_kg=0.9e-3, radius_m=0.003)
CASES = {
    "pingpong": PINGPONG,
    "steel": STEEL,
    "stokes_only": (PINGPONG[0], 0.0),
    "quadratic_only": (0.0, PINGPONG[1]),
    "strong_linear": (5.0, PINGPONG[1]),  # real roots of Q_up (k1^2 > 4 k2 g)
}
V0 = np.array([0.02, 0.3, 1.0, 1.4, 3.0, 6.0])


def _ivp_flight(v0, k1, k2, g=G):
    def rhs(t, y):
        v = y[1]
        return [v, -g - k1 * v - k2 * abs(v) * v]

    def hit(t, y):
        return y[0]

    hit.terminal, hit.direction = True, -1
    sol = solve_ivp(
        rhs, [0, 10 * v0 / g + 1], [0.0, v0], method="DOP853", rtol=1e-13, atol=1e-18, events=hit
    )
    return sol.t_events[0][-1], -sol.y_events[0][-1][1]


def test_drag_constants_values():
    k1, k2 = drag_constants(
        mass_kg=2.7e-3,
        radius_m=0.02,
        air_density_kgpm3=1.2,
        viscosity_Pas=1.81e-5,
        drag_coefficient=0.47,
    )
    assert k1 == pytest.approx(6 * math.pi * 1.81e-5 * 0.02 / 2.7e-3, rel=1e-15)
    assert k2 == pytest.approx(0.5 * 1.2 * 0.47 * math.pi * 0.02**2 / 2.7e-3, rel=1e-15)
    assert drag_constants(mass_kg=1.0, radius_m=0.01, air_density_kgpm3=0.0, viscosity_Pas=0.0) == (
        0.0,
        0.0,
    )


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(mass_kg=0.0, radius_m=0.01),
        dict(mass_kg=-1.0, radius_m=0.01),
        dict(mass_kg=1.0, radius_m=float("nan")),
        dict(mass_kg=1.0, radius_m=0.01, air_density_kgpm3=-1.0),
        dict(mass_kg=1.0, radius_m=0.01, viscosity_Pas=float("inf")),
        dict(mass_kg="heavy", radius_m=0.01),
    ],
)
def test_drag_constants_bad(kwargs):
    with pytest.raises(ParameterError):
        drag_constants(**kwargs)


def test_drag_acceleration():
    k1, k2 = PINGPONG
    ax, ay, az = drag_acceleration(3.0, 0.0, -4.0, k1, k2, G)
    c = k1 + k2 * 5.0
    assert (ax, ay, az) == pytest.approx((-3 * c, 0.0, -G + 4 * c), rel=1e-15)
    assert drag_acceleration(0.0, 0.0, 0.0, k1, k2, G) == (0.0, 0.0, -G)
    assert drag_acceleration.py_func(1.0, 2.0, 3.0, k1, k2, G) == drag_acceleration(
        1.0, 2.0, 3.0, k1, k2, G
    )


@pytest.mark.parametrize("name", list(CASES))
def test_closed_forms_against_quadrature(name):
    k1, k2 = CASES[name]
    t_up, H = ascent(V0, k1=k1, k2=k2)
    for v0, t, h in zip(V0, t_up, H, strict=True):
        tq = quad(lambda v: 1 / (G + k1 * v + k2 * v * v), 0, v0, epsabs=0, epsrel=1e-13)[0]
        hq = quad(lambda v: v / (G + k1 * v + k2 * v * v), 0, v0, epsabs=0, epsrel=1e-13)[0]
        assert t == pytest.approx(tq, rel=1e-12)
        assert h == pytest.approx(hq, rel=1e-12)
    u = impact_speed_from_height(H, k1=k1, k2=k2)
    tdn = fall_time_from_speed(u, k1=k1, k2=k2)
    hdn = fall_height_from_speed(u, k1=k1, k2=k2)
    np.testing.assert_allclose(hdn, H, rtol=1e-13)
    for ui, t in zip(u, tdn, strict=True):
        tq = quad(lambda w: 1 / (G - k1 * w - k2 * w * w), 0, ui, epsabs=0, epsrel=1e-13)[0]
        assert t == pytest.approx(tq, rel=1e-12)
    np.testing.assert_allclose(vertical_flight_time(V0, k1=k1, k2=k2), t_up + tdn, rtol=1e-12)


@pytest.mark.parametrize("name", ["pingpong", "steel", "stokes_only", "quadratic_only"])
def test_flight_against_solve_ivp(name):
    k1, k2 = CASES[name]
    T = vertical_flight_time(V0, k1=k1, k2=k2)
    U = impact_speed_after_flight(V0, k1=k1, k2=k2)
    for v0, t, u in zip(V0, T, U, strict=True):
        t_ref, u_ref = _ivp_flight(v0, k1, k2)
        assert t == pytest.approx(t_ref, rel=1e-10)
        assert u == pytest.approx(u_ref, rel=1e-10)


def test_pure_quadratic_textbook_forms():
    """k1 = 0: ascent t = atan(v0/vT)/sqrt(g k2), fall t = acosh(exp(k2 H))/sqrt(g k2)."""
    k2 = PINGPONG[1]
    vT = math.sqrt(G / k2)
    t_up, H = ascent(V0, k1=0.0, k2=k2)
    np.testing.assert_allclose(t_up, np.arctan(V0 / vT) / math.sqrt(G * k2), rtol=1e-14)
    np.testing.assert_allclose(H, np.log1p((V0 / vT) ** 2) / (2 * k2), rtol=1e-14)
    u = impact_speed_from_height(H, k1=0.0, k2=k2)
    np.testing.assert_allclose(u, vT * np.sqrt(-np.expm1(-2 * k2 * H)), rtol=1e-13)
    t_dn = vertical_flight_time(V0, k1=0.0, k2=k2) - t_up
    np.testing.assert_allclose(t_dn, np.arccosh(np.exp(k2 * H)) / math.sqrt(G * k2), rtol=1e-9)


def test_no_drag_is_exact_free_flight():
    T = vertical_flight_time(V0, k1=0.0, k2=0.0)
    np.testing.assert_allclose(T, 2 * V0 / G, rtol=1e-15)
    np.testing.assert_allclose(impact_speed_after_flight(V0, k1=0.0, k2=0.0), V0, rtol=1e-15)
    np.testing.assert_allclose(launch_speed_from_flight_time(T, k1=0.0, k2=0.0), V0, rtol=1e-15)


@pytest.mark.parametrize("name", list(CASES))
def test_inverse_roundtrip(name):
    k1, k2 = CASES[name]
    v0 = np.geomspace(1e-3, 8.0, 57).reshape(3, 19)
    T = vertical_flight_time(v0, k1=k1, k2=k2)
    assert T.shape == v0.shape
    assert np.all(np.diff(T.ravel()) > 0)  # monotone
    back = launch_speed_from_flight_time(T, k1=k1, k2=k2)
    np.testing.assert_allclose(back, v0, rtol=1e-12)


def test_drag_limits_of_physics():
    k1, k2 = PINGPONG
    T = vertical_flight_time(V0, k1=k1, k2=k2)
    U = impact_speed_after_flight(V0, k1=k1, k2=k2)
    assert np.all(T < 2 * V0 / G) and np.all(U < V0)
    b = math.sqrt(k1**2 + 4 * k2 * G)
    assert np.all(U < 2 * G / (b + k1))  # below the terminal speed
    # scalar in, 0-d out; zero launch speed gives zero flight
    assert np.ndim(vertical_flight_time(1.0, k1=k1, k2=k2)) == 0
    assert vertical_flight_time(0.0, k1=k1, k2=k2) == 0.0
    assert launch_speed_from_flight_time(0.0, k1=k1, k2=k2) == 0.0
    for f, x in (
        (ascent, 1.0),
        (impact_speed_from_height, 0.3),
        (fall_time_from_speed, 1.0),
        (fall_height_from_speed, 1.0),
        (launch_speed_from_flight_time, 0.2),
        (impact_speed_after_flight, 1.0),
    ):
        out = f(x, k1=k1, k2=k2)
        for o in out if isinstance(out, tuple) else (out,):
            assert np.shape(o) == () and np.isfinite(o) and o > 0


@pytest.mark.parametrize(
    "call",
    [
        lambda: vertical_flight_time([1.0, -1.0], k1=0.1, k2=0.1),
        lambda: vertical_flight_time([1.0, np.nan], k1=0.1, k2=0.1),
        lambda: vertical_flight_time(1.0, k1=-0.1, k2=0.1),
        lambda: vertical_flight_time(1.0, k1=0.1, k2=np.inf),
        lambda: vertical_flight_time(1.0, k1=0.1, k2=0.1, g=0.0),
        lambda: launch_speed_from_flight_time([0.1, np.inf], k1=0.1, k2=0.1),
        lambda: fall_time_from_speed(100.0, k1=PINGPONG[0], k2=PINGPONG[1]),
        lambda: drag_corrected_cor([0.2, 0.0, 0.1], k1=0.1, k2=0.1),
        lambda: drag_corrected_cor(np.ones((2, 2)), k1=0.1, k2=0.1),
    ],
)
def test_bad_input(call):
    with pytest.raises(ParameterError):
        call()


def test_drag_corrected_cor_reduces_to_eq2_without_drag():
    dtau = np.array([0.3, 0.27, 0.243, 0.22, 0.19])
    V, eps = drag_corrected_cor(dtau, k1=0.0, k2=0.0)
    np.testing.assert_allclose(V, G * dtau[:-1] / 2, rtol=1e-15)
    np.testing.assert_allclose(eps, dtau[1:] / dtau[:-1], rtol=1e-15)
    V, eps = drag_corrected_cor([0.3], k1=0.0, k2=0.0)
    assert V.size == 0 and eps.size == 0


def _bounce_sequence(V1, eps, n, k1, k2):
    """Flight times of a ball hitting at V1 and bouncing with constant eps, with drag."""
    dtau, V = [], []
    arrive = V1
    for _ in range(n):
        launch = eps * arrive
        V.append(arrive)
        dtau.append(float(vertical_flight_time(launch, k1=k1, k2=k2)))
        arrive = float(impact_speed_after_flight(launch, k1=k1, k2=k2))
    return np.array(dtau), np.array(V)


def test_drag_corrected_cor_recovers_true_eps_pingpong():
    """Ping-pong ball (2.7 g, 20 mm), eps = 0.9, first impact 2 m/s.

    Eq. (2) is biased low (drag shortens the later flight and the impact speed decays
    within a flight); the drag-corrected COR returns eps exactly (to 1e-12).
    """
    k1, k2 = PINGPONG
    eps_true = 0.9
    dtau, V_true = _bounce_sequence(2.0, eps_true, 12, k1, k2)
    V, eps = drag_corrected_cor(dtau, k1=k1, k2=k2)
    np.testing.assert_allclose(eps, eps_true, rtol=1e-12)
    np.testing.assert_allclose(V, V_true[1:], rtol=1e-12)
    eps_eq2 = dtau[1:] / dtau[:-1]
    bias = eps_eq2 - eps_true
    # measured: bias -0.0171 at V = 1.76 m/s, -0.0054 at 0.98 m/s, -0.0019 at 0.57 m/s,
    # i.e. 17 % .. 2 % of 1 - eps = 0.1
    assert np.all(bias < -1.5e-3)
    assert bias[0] < -0.015


def _drop_impact_times(h0, eps_true, n, k1, k2):
    """Impact times of a ball dropped from h0 (rest), eps constant, 1-D flights with drag."""
    u = float(impact_speed_from_height(h0, k1=k1, k2=k2))
    t = float(fall_time_from_speed(u, k1=k1, k2=k2))
    taus, V = [t], [u]
    for _ in range(n - 1):
        v0 = eps_true * u
        t += float(vertical_flight_time(v0, k1=k1, k2=k2))
        u = float(impact_speed_after_flight(v0, k1=k1, k2=k2))
        taus.append(t)
        V.append(u)
    return np.array(taus), np.array(V)


def test_impact_table_hook_removes_drag_bias():
    """A's impact_table with the drag maps: Eq. (2) biased for a ping-pong ball, corrected not.

    Ping-pong ball 2.7 g, 20 mm, dropped from 0.3 m, eps = 0.85 at every impact.
    """
    from acoustics.sequence import impact_table
    from model.drag import flight_speed_maps

    k1, k2 = PINGPONG
    taus, V_true = _drop_impact_times(0.3, 0.85, 15, k1, k2)
    plain = impact_table(taus)
    imp, lau = flight_speed_maps(k1=k1, k2=k2)
    corr = impact_table(taus, speed_from_dtau=imp, launch_speed_from_dtau=lau)
    ok = np.isfinite(corr["eps"]).to_numpy()
    assert ok.sum() == 13
    np.testing.assert_allclose(corr["eps"][ok], 0.85, rtol=1e-11)
    np.testing.assert_allclose(corr["V_mps"][1:], V_true[1:], rtol=1e-11)
    bias = plain["eps"][ok] - 0.85
    # measured: -0.0191 at V = 1.97 m/s, -0.0048 at 0.98, -0.0010 at 0.43, -0.0004 at 0.26
    # (13 % .. 0.3 % of 1 - eps = 0.15); grows with V like the drag/gravity ratio k2 V^2/g
    assert np.all(bias < -3e-4) and np.all(np.diff(bias) > 0)
    assert bias.iloc[0] < -0.018 and abs(bias.iloc[4] + 0.0048) < 2e-4
    # the speed of Eq. (2) is the mean of launch and arrival speeds: biased high
    assert np.all(plain["V_mps"][1:] > V_true[1:])
    # no drag: the maps are Eq. (2) exactly
    imp0, lau0 = flight_speed_maps(k1=0.0, k2=0.0)
    d = np.array([0.1, 0.3])
    np.testing.assert_allclose(imp0(d), 0.5 * G * d, rtol=1e-15)
    np.testing.assert_allclose(lau0(d), 0.5 * G * d, rtol=1e-15)


def _click_train(path, taus, V, fs=96_000):
    import soundfile as sf

    t = np.arange(int((taus[-1] + 0.2) * fs)) / fs
    x = 1e-4 * np.random.default_rng(0).standard_normal(t.size)
    for tau, v in zip(taus, V, strict=True):
        m = t >= tau
        dt = t[m] - tau
        x[m] += 0.5 * v / V[0] * np.exp(-dt / 1e-3) * np.sin(2 * np.pi * 5000 * dt)
    sf.write(path, x.astype(np.float32), fs, subtype="FLOAT")


def test_analyse_cli_drag_correction(tmp_path, capsys):
    """End to end: a 96 kHz click train at the impact times of a ping-pong ball with drag.

    Measured: Eq. (2) is off by -0.019 (V = 2 m/s) .. -0.0004 (0.26 m/s); with
    --ball-mass/--ball-radius every eps is within 2e-5 of the true 0.85.
    """
    import pandas as pd

    from bouncelab.cli import main

    k1, k2 = PINGPONG
    taus, V = _drop_impact_times(0.3, 0.85, 15, k1, k2)
    wav = tmp_path / "pp.wav"
    _click_train(wav, taus + 0.2, V)
    assert main(["analyse", str(wav), "--out", str(tmp_path / "plain")]) == 0
    assert (
        main(
            [
                "analyse",
                str(wav),
                "--out",
                str(tmp_path / "drag"),
                "--ball-mass",
                "0.0027",
                "--ball-radius",
                "0.02",
            ]
        )
        == 0
    )
    plain = pd.read_csv(tmp_path / "plain" / "pp.csv")
    drag = pd.read_csv(tmp_path / "drag" / "pp.csv")
    assert len(plain) == len(drag) == 15
    ok = drag["eps"].notna()
    assert ok.sum() == 13
    assert np.max(np.abs(drag["eps"][ok] - 0.85)) < 2e-5
    assert np.max(np.abs(drag["V_mps"][1:] / V[1:] - 1)) < 1e-4
    assert (plain["eps"][ok] - 0.85).min() < -0.018
    import json

    summary = json.loads((tmp_path / "drag" / "pp.json").read_text())
    assert "air drag" in summary["speed_model"]
    capsys.readouterr()


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--ball-mass", "0.0027"], "both --ball-mass"),
        (["--ball-radius", "0.02"], "both --ball-mass"),
        (["--air-density", "1.1"], "need --ball-mass"),
        (["--ball-mass", "-1", "--ball-radius", "0.02"], "mass_kg"),
        (
            ["--ball-mass", "0.0027", "--ball-radius", "0.02", "--drag-coefficient", "nan"],
            "drag_coefficient",
        ),
    ],
)
def test_analyse_cli_drag_bad_options(tmp_path, capsys, extra, message):
    from bouncelab.cli import main

    wav = tmp_path / "x.wav"
    _click_train(wav, np.array([0.1, 0.3, 0.45]), np.array([1.0, 0.8, 0.6]))
    code = main(["analyse", str(wav), "--out", str(tmp_path / "o"), *extra])
    err = capsys.readouterr().err
    assert code == 2 and message in err


def test_drag_correction_against_simulate_scene():
    """B2's event-driven engine (3-D RK4 with drag_acceleration) vs the closed-form flights.

    Ping-pong ball, viscoelastic COR (Eq. (9), beta = 0.1), dropped from 0.3 m with [air]:
    the drag-corrected COR of the simulated impact times equals the engine's eps to 1e-9
    (measured 4e-11; the RK4 step error), Eq. (2) is off by up to 0.02 (measured 0.021).
    """
    from bouncelab.scene import validate_scene
    from model.simulate import simulate_scene

    scene = validate_scene(
        {
            "ball": {"radius_m": 0.02, "mass_kg": 0.0027, "beta": 0.1},
            "air": {},
            "drop": {"height_m": 0.3, "count": 1, "v_min_mps": 0.2},
        }
    )
    df = simulate_scene(scene, rng=np.random.default_rng(0))
    k1, k2 = PINGPONG
    d = np.diff(df["t_s"].to_numpy())
    V, eps = drag_corrected_cor(d, k1=k1, k2=k2)
    truth = df["eps"].to_numpy()[1:-1]
    np.testing.assert_allclose(eps, truth, rtol=0, atol=1e-9)
    np.testing.assert_allclose(V, df["V_mps"].to_numpy()[1:-1], rtol=1e-9)
    eq2 = d[1:] / d[:-1]
    assert np.max(np.abs(eq2 - truth)) > 0.02


def test_real_pingpong_recording_drag_correction(real_dir):
    """The real ping-pong recording (mth337_pingpong.wav, ~37 bounces, microphone).

    Measured: the drag correction raises eps by 0.014 at V = 1.53 m/s, 0.0065 at 1.03 m/s
    and 0.0042 at 0.82 m/s -- several times the timing error of eps (0.0001-0.006) at
    the fast impacts; the correction is positive and grows with V as the model says.
    """
    from acoustics.pipeline import analyse_recording
    from model.drag import flight_speed_maps

    path = real_dir / "mth337_pingpong.wav"
    plain, _ = analyse_recording(path)
    imp, lau = flight_speed_maps(k1=PINGPONG[0], k2=PINGPONG[1])
    drag, _ = analyse_recording(path, speed_from_dtau=imp, launch_speed_from_dtau=lau)
    assert len(plain) == len(drag)
    ok = (plain["eps"].notna() & (plain["flag"].fillna("") == "")).to_numpy()
    assert ok.sum() >= 20
    diff = (drag["eps"] - plain["eps"]).to_numpy()[ok]
    V = plain["V_mps"].to_numpy()[ok]
    assert np.all(diff > 0)
    fast = V > 1.4
    assert fast.any() and np.all((diff[fast] > 0.010) & (diff[fast] < 0.02))
    assert np.all(diff[V < 1.0] < 0.0065)
    order = np.argsort(V)
    assert np.corrcoef(V[order], diff[order])[0, 1] > 0.95
