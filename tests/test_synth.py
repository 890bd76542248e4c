"""Synthesis of piezo recordings (acoustics.synth, acoustics.plate).

Tolerance tiers: exact identities (quadrature normalisation, recursion against the
closed form, block independence) to ~1e-12 relative or bit for bit; comparisons with
scipy.integrate.quad references to its requested accuracy (1e-10); the Hertz constant
against a numerical integration of the Hertz ODE to 1e-3 (the constant 2.9432 is
tabulated to 5 digits); noise levels and spectral slopes statistically at fixed seeds.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import integrate, signal

from acoustics import plate
from acoustics.synth import (
    check_measurement_scene,
    render_recording,
    schedule_impacts,
    simulation_scene,
)
from bouncelab.errors import ParameterError, SceneError
from bouncelab.scene import validate_scene

G = 9.81
BALL = {"radius_m": 0.003, "mass_kg": 0.0009}
STEEL_BALL = {"youngs_modulus_Pa": 200e9, "poisson_ratio": 0.29}


def sphere_table(n_drops=1, *, h=0.095, eps=0.9, v_min=0.3, dx=0.0):
    """Impacts of a perfect sphere with constant eps, dropped from h (no drag)."""
    rows = []
    for s in range(n_drops):
        V = math.sqrt(2 * G * h)
        t, i = V / G, 1
        while V > v_min:
            rows.append(
                {
                    "sequence": s,
                    "i": i,
                    "t_s": t,
                    "x_m": dx * i,
                    "y_m": 0.0,
                    "V_mps": V,
                    "Vpost_mps": eps * V,
                }
            )
            t += 2 * eps * V / G
            V *= eps
            i += 1
    return pd.DataFrame(rows)


def one_impact(t_s, V=1.0, eps=0.9, x=0.0, y=0.0, seq=0, i=1):
    return pd.DataFrame(
        [
            {
                "sequence": seq,
                "i": i,
                "t_s": t_s,
                "x_m": x,
                "y_m": y,
                "V_mps": V,
                "Vpost_mps": eps * V,
            }
        ]
    )


def scene_with(**sections):
    raw = {"ball": BALL, "material": STEEL_BALL}
    raw.update(sections)
    return validate_scene(raw)


def render(impacts, scene, seed=1, block_samples=1 << 16):
    blocks, fs, truth = render_recording(
        impacts, scene, rng=np.random.default_rng(seed), block_samples=block_samples
    )
    return np.concatenate(list(blocks)), fs, truth


EXPLICIT = {
    "frequencies_Hz": [1000.0, 5000.0, 15000.0],
    "decay_times_s": [0.05, 0.02, 0.01],
    "mode_amplitudes": [1.0, -0.5, 0.3],
    "sensor_x_m": [0.15],
    "sensor_y_m": [0.15],
}


# ------------------------------------------------------------------ plate physics
def test_hertz_contact_time_matches_the_hertz_ode():
    """t_c = 2.868 (m^2/(R E*^2 v))^(1/5) against m d'' = -(4/3) E* sqrt(R) d^(3/2)."""
    m, R, Es, v = 0.0009, 0.003, plate.effective_modulus(200e9, 0.29, 200e9, 0.29), 1.37
    k = 4.0 / 3.0 * Es * math.sqrt(R)

    def rhs(t, y):
        return [y[1], -k / m * max(y[0], 0.0) ** 1.5]

    def leave(t, y):
        return y[0]

    leave.terminal, leave.direction = True, -1
    sol = integrate.solve_ivp(
        rhs, (0, 1e-3), [0.0, v], events=leave, rtol=1e-11, atol=1e-16, max_step=1e-7
    )
    tc_ode = sol.t_events[0][0]
    tc = plate.hertz_contact_time(v, mass_kg=m, radius_m=R, E_eff_Pa=Es)
    assert tc == pytest.approx(tc_ode, rel=1e-3)
    assert 10e-6 < tc < 30e-6  # ~20 us for the steel ball of Sec. 2.1
    # scaling t_c ~ v^(-1/5) exactly
    assert plate.hertz_contact_time(32 * v, mass_kg=m, radius_m=R, E_eff_Pa=Es) == pytest.approx(
        tc / 2, rel=1e-12
    )


def test_pulse_integral_is_exact():
    P, tc = 2.4e-3, 2e-5
    # lambda = 0: the whole integral is the impulse (normalised quadrature), ~1e-14
    assert plate.pulse_integral(np.array([0j]), impulse_Ns=P, contact_time_s=tc)[
        0, 0
    ] == pytest.approx(P, rel=1e-13)
    # the force integrates to P (independent quad) and peaks at pi P/(t_c I)
    val, _ = integrate.quad(
        lambda t: plate.pulse_force(t, impulse_Ns=P, contact_time_s=tc),
        0,
        tc,
        epsabs=0,
        epsrel=1e-12,
    )
    assert val == pytest.approx(P, rel=1e-10)
    lam = np.array([-20 + 2j * np.pi * 1000, -100 + 2j * np.pi * 21000, -5 + 2j * np.pi * 50])
    for u in (0.13 * tc, 0.5 * tc, 0.97 * tc, tc):
        G_ = plate.pulse_integral(lam, impulse_Ns=P, contact_time_s=tc, upto_s=u)[0]
        for k, lk in enumerate(lam):

            def f(s, part, lk=lk):
                z = plate.pulse_force(s, impulse_Ns=P, contact_time_s=tc) * np.exp(-lk * s)
                return z.real if part == 0 else z.imag

            ref = (
                integrate.quad(f, 0, u, args=(0,), epsabs=0, epsrel=1e-12)[0]
                + 1j * integrate.quad(f, 0, u, args=(1,), epsabs=0, epsrel=1e-12)[0]
            )
            assert abs(G_[k] - ref) <= 1e-10 * P


def test_kirchhoff_modes_and_wave_speed():
    kw = {"thickness_m": 0.005, "youngs_modulus_Pa": 200e9, "poisson_ratio": 0.29}
    D = plate.bending_stiffness(**kw)
    modes = plate.kirchhoff_modes(
        length_x_m=0.3,
        length_y_m=0.2,
        density_kgpm3=7850,
        loss_factor=0.01,
        f_max_Hz=20000,
        max_modes=1000,
        **kw,
    )
    f_ref = (
        0.5 * np.pi * np.sqrt(D / (7850 * 0.005)) * ((modes.m / 0.3) ** 2 + (modes.n / 0.2) ** 2)
    )
    np.testing.assert_allclose(modes.freq_Hz, f_ref, rtol=1e-13)
    assert np.all(np.diff(modes.freq_Hz) >= 0) and modes.freq_Hz[-1] < 20000
    assert (modes.m[0], modes.n[0]) == (1, 1)
    np.testing.assert_allclose(modes.decay_s * modes.freq_Hz * 2 * np.pi * 0.01, 2.0, rtol=1e-13)
    # phase speed solves the dispersion relation D k^4 = rho h omega^2
    f = np.array([100.0, 5000.0, 20000.0])
    c = plate.flexural_wave_speed(f, density_kgpm3=7850, **kw)
    k = 2 * np.pi * f / c
    np.testing.assert_allclose(D * k**4, 7850 * 0.005 * (2 * np.pi * f) ** 2, rtol=1e-12)
    # max_modes keeps the lowest
    few = plate.kirchhoff_modes(
        length_x_m=0.3,
        length_y_m=0.2,
        density_kgpm3=7850,
        loss_factor=0.01,
        f_max_Hz=20000,
        max_modes=5,
        **kw,
    )
    np.testing.assert_array_equal(few.freq_Hz, modes.freq_Hz[:5])
    assert few.n_dropped == modes.freq_Hz.size - 5


# ------------------------------------------------------------------ rendering
def analytic_sample(t, tau, tc, P, b, lam):
    """Reference: sum_k Im[b_k exp(lam_k (t - tau)) G_k(t - tau)], G by scipy quad."""
    u = t - tau
    if u < 0:
        return 0.0
    up = min(u, tc)
    out = 0.0
    for bk, lk in zip(b, lam, strict=True):

        def f(s, part, lk=lk):
            z = plate.pulse_force(s, impulse_Ns=P, contact_time_s=tc) * np.exp(lk * (u - s))
            return z.real if part == 0 else z.imag

        g = (
            integrate.quad(f, 0, up, args=(0,), epsabs=0, epsrel=1e-12)[0]
            + 1j * integrate.quad(f, 0, up, args=(1,), epsabs=0, epsrel=1e-12)[0]
        )
        out += (bk * g).imag
    return out


@pytest.mark.parametrize("field", ["coherent", "modal"])
@pytest.mark.parametrize("frac", [0.0, 0.3, 0.77, 0.999])
@pytest.mark.parametrize("fs", [48000, 192000])
def test_onset_at_fractional_sample_time_matches_analytic(frac, fs, field):
    """No rounding to the grid: samples equal the closed form at the exact onset
    (``modal``: the signed amplitudes b_k; ``coherent``: |b_k|, every mode in phase)."""
    n0 = 4800
    t_imp = (n0 + frac) / fs
    lead = 0.01
    scene = scene_with(
        plate={**EXPLICIT, "field": field},
        recording={"sample_rate_Hz": fs, "subtype": "FLOAT"},
        drops={"lead_in_s": lead, "tail_s": 0.02},
    )
    x, fs_, truth = render(one_impact(t_imp - lead), scene)
    assert fs_ == fs
    setup = check_measurement_scene(scene)
    tau = truth["tau_s"].iat[0]
    assert tau == pytest.approx(t_imp, abs=1e-15)  # sensor at the impact point: no delay
    tc = truth["contact_time_s"].iat[0]
    P = truth["impulse_Ns"].iat[0]
    b = setup.modes.response_per_impulse(0.15, 0.15, sensor_x_m=0.15, sensor_y_m=0.15)[0]
    assert np.array_equal(b, EXPLICIT["mode_amplitudes"])  # signed, as given
    if field == "coherent":
        b = np.abs(b)
    first = math.ceil(tau * fs - 1e-9)
    assert np.all(x[:first, 0] == 0.0)  # nothing before the onset, no pre-ringing
    assert x[first, 0] != 0.0 or frac == 0.0
    idx = list(range(first - 2, first + 8)) + [first + 200, first + int(0.015 * fs)]
    ref = np.array([analytic_sample(n / fs, tau, tc, P, b, setup.modes.lam) for n in idx])
    got = x[idx, 0] / setup.gain
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * np.max(np.abs(ref)))


def _kirchhoff_scene(field, fs=48000, **plate_kw):
    """The ideal Kirchhoff plate (frequency_jitter = 0), on which the figures were measured."""
    plate_kw.setdefault("frequency_jitter", 0.0)
    return scene_with(
        plate={"sensor_x_m": [0.0354], "sensor_y_m": [0.0354], "field": field, **plate_kw},
        recording={"sample_rate_Hz": fs, "subtype": "FLOAT"},
        drops={"lead_in_s": 0.0, "tail_s": 0.01},
    )


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")  # quad at u ~ 0
@pytest.mark.parametrize("frac", [0.1, 0.62])
def test_coherent_field_onset_at_the_exact_arrival_time(frac):
    """Kirchhoff plate, impact 13 cm from the sensor: the coherent field is zero before
    tau = t_impact + d/c, equals sum_k Im[|b_k| exp(lam_k u) G_k(u)] (scipy quad) from the
    fractional arrival on, and rises sharply: every mode in phase, the first extremum within
    3 samples of tau, where the signed modal sum has not yet risen above 25 % of its peak."""
    fs = 48000
    x0, y0 = 0.15, 0.12
    base = _kirchhoff_scene("coherent", fs, max_modes=40)
    setup = check_measurement_scene(base)
    d = math.hypot(x0 - 0.0354, y0 - 0.0354)
    n0 = 2000
    t_imp = (n0 + frac) / fs - d / setup.wave_speed_mps  # arrival at n0 + frac samples
    imp = one_impact(t_imp, V=1.2, x=x0 - 0.15, y=y0 - 0.15)
    x, _, truth = render(imp, base)
    tau = truth["tau_s"].iat[0]
    assert tau * fs == pytest.approx(n0 + frac, abs=1e-7)
    assert truth["distance_m"].iat[0] == pytest.approx(d, rel=1e-12)
    tc, P = truth["contact_time_s"].iat[0], truth["impulse_Ns"].iat[0]
    b = setup.modes.response_per_impulse(x0, y0, sensor_x_m=0.0354, sensor_y_m=0.0354)[0]
    assert np.any(b < 0) and np.any(b > 0)  # signed modal coefficients
    first = n0 + 1
    assert np.all(x[:first, 0] == 0.0)
    idx = list(range(first - 2, first + 6)) + [first + 100]
    ref = np.array([analytic_sample(n / fs, tau, tc, P, np.abs(b), setup.modes.lam) for n in idx])
    got = x[idx, 0] / setup.gain
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * np.max(np.abs(ref)))
    # sharp: the global peak of the first 2 ms is within 3 samples after tau
    seg = np.abs(x[first : first + int(0.002 * fs), 0])
    assert np.argmax(seg) <= 2
    # the signed modal sum at the same place: weak at tau (its lobes come later)
    xm, _, _ = render(imp, _kirchhoff_scene("modal", fs, max_modes=40))
    seg_m = np.abs(xm[first : first + int(0.002 * fs), 0])
    assert np.max(seg_m[:3]) < 0.25 * np.max(seg_m)
    # both fields carry the same RMS-over-modes amplitude in the truth table
    assert (
        render(imp, _kirchhoff_scene("modal", fs, max_modes=40))[2]["amplitude"].iat[0]
        == truth["amplitude"].iat[0]
    )


def test_coherent_field_amplitude_scales_with_the_impulse():
    """The coherent onset peak (all modes in phase) grows like P |S(lam t_c)|: between
    V = 0.5 and 2 m/s with eps = 0.8 the exponent lies between 1 (P ~ V) and the 1.26 of
    the highest modes (t_c ~ V^(-1/5)); the ring-down energy after the onset likewise."""
    scene = _kirchhoff_scene("coherent", 48000, max_modes=40)
    peaks, ring = [], []
    for V in (0.5, 2.0):
        x, fs, truth = render(one_impact(0.002, V=V, eps=0.8, x=0.02), scene)
        n = math.ceil(truth["tau_s"].iat[0] * fs)
        peaks.append(np.max(np.abs(x[n : n + 10, 0])))
        ring.append(np.sum(x[n + 48 :, 0] ** 2))
    k_peak = math.log(peaks[1] / peaks[0]) / math.log(4.0)
    k_ring = math.log(ring[1] / ring[0]) / math.log(4.0) / 2.0
    assert 1.0 < k_peak < 1.3
    assert 1.0 < k_ring < 1.3


def test_modal_field_is_unchanged_and_coherent_equals_it_for_positive_amplitudes():
    """field = "modal" renders the signed sum (the behaviour before the option existed);
    with every amplitude positive the two fields are the same samples, bit for bit."""
    pos = {**EXPLICIT, "mode_amplitudes": [1.0, 0.5, 0.3]}
    rec = {"subtype": "FLOAT"}
    imp = sphere_table(1, v_min=1.0)
    xc = render(imp, scene_with(plate={**pos, "field": "coherent"}, recording=rec))[0]
    xm = render(imp, scene_with(plate={**pos, "field": "modal"}, recording=rec))[0]
    assert np.array_equal(xc, xm)
    signed = render(imp, scene_with(plate={**EXPLICIT, "field": "modal"}, recording=rec))[0]
    flipped = {**EXPLICIT, "mode_amplitudes": [1.0, 0.5, 0.3], "field": "modal"}
    assert not np.array_equal(signed, render(imp, scene_with(plate=flipped, recording=rec))[0])
    coh = render(imp, scene_with(plate={**EXPLICIT, "field": "coherent"}, recording=rec))[0]
    assert np.array_equal(coh, xm)  # coherent = magnitudes of the explicit amplitudes
    assert validate_scene({"plate": {}})["plate"]["field"] == "coherent"  # the default


def fit_mode(x, fs, tau, lam, start=None):
    """Complex amplitude c of x(t) = Im[c exp(lam (t - tau))] after ``start`` (LS)."""
    n = np.arange(x.size)
    m = n / fs > (tau + 1e-4 if start is None else start)
    e = np.exp(lam * (n[m] / fs - tau))
    A = np.column_stack([e.imag, e.real])  # Im[c e] = c.re Im e + c.im Re e
    sol, *_ = np.linalg.lstsq(A, x[m], rcond=None)
    return sol[0] + 1j * sol[1]


def _single_mode_scene(f_Hz, T_s=0.01, fs=96000, sensors=((0.15, 0.15),), speed=None):
    pl = {
        "frequencies_Hz": [f_Hz],
        "decay_times_s": [T_s],
        "mode_amplitudes": [1.0],
        "sensor_x_m": [s[0] for s in sensors],
        "sensor_y_m": [s[1] for s in sensors],
    }
    if speed is not None:
        pl["wave_speed_mps"] = speed
    return scene_with(
        plate=pl,
        recording={"sample_rate_Hz": fs, "subtype": "FLOAT", "channels": len(sensors)},
        drops={"lead_in_s": 0.001, "tail_s": 0.05},
    )


@pytest.mark.parametrize("f_Hz", [300.0, 40000.0])
def test_amplitude_scaling_with_impact_speed(f_Hz):
    """Mode amplitude = |b| M V (1 + eps) |S(lam t_c(V))|: exponent 1 at low frequency
    (energy exponent 2) up to O((omega t_c)^2, t_c / T), larger at high frequency where
    the shorter pulse of a faster impact excites more (t_c ~ V^(-1/5))."""
    # a long decay time at low frequency: the O(t_c / T) decay during the contact is 1e-6
    scene = _single_mode_scene(f_Hz, T_s=1.0 if f_Hz < 1000 else 0.01)
    lam = check_measurement_scene(scene).modes.lam[0]
    amps, tcs, Ps, energy = [], [], [], []
    Vs = [0.5, 1.0, 2.0]
    for V in Vs:
        x, fs, truth = render(one_impact(0.002, V=V, eps=0.8), scene)
        c = fit_mode(x[:, 0], fs, truth["tau_s"].iat[0], lam)
        amps.append(abs(c))
        tcs.append(truth["contact_time_s"].iat[0])
        Ps.append(truth["impulse_Ns"].iat[0])
        energy.append(np.sum(x[:, 0] ** 2))
    np.testing.assert_allclose(Ps, 0.0009 * np.array(Vs) * 1.8, rtol=1e-12)  # P = M V (1+eps)

    def S(tc):  # normalised pulse spectrum by quad (independent of the renderer)
        re = integrate.quad(
            lambda x: (
                np.sin(np.pi * x) ** 1.5 * np.exp(-lam.real * tc * x) * np.cos(lam.imag * tc * x)
            ),
            0,
            1,
            epsrel=1e-12,
        )[0]
        im = integrate.quad(
            lambda x: (
                np.sin(np.pi * x) ** 1.5 * np.exp(-lam.real * tc * x) * np.sin(lam.imag * tc * x)
            ),
            0,
            1,
            epsrel=1e-12,
        )[0]
        return abs(re - 1j * im) / (plate.SIN32_INTEGRAL / np.pi)

    pred = [P * S(tc) for P, tc in zip(Ps, tcs, strict=True)]
    np.testing.assert_allclose(np.array(amps) / amps[1], np.array(pred) / pred[1], rtol=1e-8)
    exponent = np.log(amps[2] / amps[0]) / np.log(4.0)
    if f_Hz < 1000:
        assert exponent == pytest.approx(1.0, abs=1e-4)
        assert energy[2] / energy[0] == pytest.approx(16.0, rel=1e-3)  # energy ~ V^2
    else:
        assert 1.05 < exponent < 1.5  # 1.26 at 40 kHz for the steel ball


def test_travel_delay_is_distance_over_wave_speed():
    c = 500.0
    sensors = ((0.15, 0.15), (0.25, 0.15), (0.15, 0.02))  # 0, 0.10 and 0.13 m away
    scene = _single_mode_scene(1000.0, T_s=0.05, fs=48000, sensors=sensors, speed=c)
    x, fs, truth = render(one_impact(0.003), scene)
    lam = check_measurement_scene(scene).modes.lam[0]
    t_imp = truth["t_impact_s"].iat[0]
    dists = [0.0, 0.10, 0.13]
    for ch, d in enumerate(dists):
        name = "tau_s" if ch == 0 else f"tau_ch{ch}_s"
        assert truth[name].iat[0] == pytest.approx(t_imp + d / c, abs=1e-14)
    # measured from the signals: the mode's complex amplitude referred to the impact time
    # rotates by exp(-lam d/c)
    c0 = fit_mode(x[:, 0], fs, t_imp, lam)
    for ch in (1, 2):
        cc = fit_mode(x[:, ch], fs, t_imp, lam, start=t_imp + dists[ch] / c + 1e-4)
        delay = -np.log(cc / c0) / lam
        assert delay.real == pytest.approx(dists[ch] / c, abs=1e-9)
        # nothing arrives before the delay
        assert np.all(x[: math.ceil((t_imp + dists[ch] / c) * fs - 1e-9), ch] == 0.0)
    # without a given speed the flexural phase speed at the reference frequency is used
    default = scene_with(plate={"sensor_x_m": [0.02], "sensor_y_m": [0.02]})
    s = check_measurement_scene(default)
    sched, _ = schedule_impacts(one_impact(0.1), s)
    c_ref = plate.flexural_wave_speed(
        5000.0, thickness_m=0.005, youngs_modulus_Pa=200e9, density_kgpm3=7850.0, poisson_ratio=0.29
    )
    assert sched["travel_time_s"].iat[0] == pytest.approx(np.hypot(0.13, 0.13) / c_ref, rel=1e-12)


def noisy_scene(plate=None, **rec):
    return scene_with(
        plate=plate or {},
        recording={"subtype": "PCM_24", **rec},
        noise={
            "white_rms": 1e-3,
            "pink_rms": 2e-3,
            "brown_rms": 1e-3,
            "hum_amplitude": 2e-3,
            "dc_offset": 0.01,
        },
        drops={"pause_s": 0.5, "pickup_noise_rms": 0.02, "pickup_duration_s": 0.3},
    )


def test_deterministic_and_independent_of_block_size():
    imp = sphere_table(3, v_min=0.6, dx=0.002)
    scene = noisy_scene(
        channels=3,  # two sensors and a noise-only channel
        plate={"sensor_x_m": [0.05, 0.2], "sensor_y_m": [0.05, 0.1]},
    )
    x1, _, t1 = render(imp, scene, seed=7)
    x2, _, t2 = render(imp, scene, seed=7, block_samples=777)
    x3, _, _ = render(imp, scene, seed=7, block_samples=1 << 12)
    assert x1.shape == x2.shape and x1.shape[1] == 3
    assert np.array_equal(x1, x2) and np.array_equal(x1, x3)  # bit for bit
    pd.testing.assert_frame_equal(t1, t2)
    x4, _, _ = render(imp, scene, seed=8)
    assert not np.array_equal(x1, x4)
    # the impacts themselves do not depend on the seed, only the noise does
    quiet = scene_with()
    np.testing.assert_array_equal(render(imp, quiet, seed=1)[0], render(imp, quiet, seed=2)[0])


def test_ring_downs_superpose():
    """Two overlapping impacts render as the sum of each rendered alone (linearity)."""
    scene = scene_with(recording={"subtype": "FLOAT"}, drops={"lead_in_s": 0.0, "tail_s": 0.3})
    a = one_impact(0.0101, V=1.0, x=0.01, i=1)
    b = one_impact(0.01337, V=0.7, x=-0.02, i=2)
    both = pd.concat([a, b], ignore_index=True)
    xab, _, _ = render(both, scene)
    n = xab.shape[0]
    xa, _, _ = render(a, scene)
    xb, _, _ = render(b, scene)
    assert xb.shape[0] == n  # the recording ends tail_s after the last arrival
    na = xa.shape[0]  # a alone ends earlier
    # state sums round differently from separate sums: ~1e-16 per step over 1e4 steps
    np.testing.assert_allclose(xab[:na], xa + xb[:na], rtol=0, atol=1e-11 * np.abs(xab).max())
    np.testing.assert_array_equal(xab[: int(0.0136 * 48000)], xa[: int(0.0136 * 48000)])


def test_clipping_only_when_asked():
    imp = sphere_table(1, v_min=1.0)
    loud = scene_with(recording={"gain": 3e6, "clip_level": 0.5})
    x, _, _ = render(imp, loud)
    assert np.max(np.abs(x)) == 0.5 and np.mean(np.abs(x) == 0.5) > 1e-4
    with pytest.raises(SceneError, match=r"\[recording\] gain: the signal reaches"):
        render(imp, scene_with(recording={"gain": 3e6}))
    x, _, _ = render(imp, scene_with(recording={"gain": 3e6, "subtype": "FLOAT"}))
    assert np.max(np.abs(x)) > 1.0  # float files keep the full value


def test_noise_levels_and_spectra():
    fs = 48000
    empty = sphere_table(0)
    for kind, slope in (("white", 0.0), ("pink", -1.0), ("brown", -2.0)):
        scene = scene_with(
            noise={f"{kind}_rms": 0.01},
            recording={"subtype": "FLOAT"},
            drops={"lead_in_s": 0.0, "tail_s": 20.0},
        )
        x = render(empty, scene)[0][:, 0]
        assert np.sqrt(np.mean(x**2)) == pytest.approx(0.01, rel=0.05 if kind != "brown" else 0.2)
        f, p = signal.welch(x, fs=fs, nperseg=1 << 14)
        m = (f > 100) & (f < 5000)
        fit = np.polyfit(np.log(f[m]), np.log(p[m]), 1)[0]
        assert fit == pytest.approx(slope, abs=0.1), kind
    scene = scene_with(
        noise={"hum_amplitude": 0.01, "hum_Hz": 60.0, "hum_harmonics": 3, "dc_offset": -0.02},
        recording={"subtype": "FLOAT"},
        drops={"lead_in_s": 0.0, "tail_s": 1.0},
    )
    x = render(empty, scene)[0][:, 0]
    assert np.mean(x) == pytest.approx(-0.02, abs=1e-6)
    spec = np.abs(np.fft.rfft(x - x.mean())) * 2 / x.size
    freqs = np.fft.rfftfreq(x.size, 1 / fs)
    for k in (1, 2, 3):
        assert spec[np.argmin(np.abs(freqs - 60 * k))] == pytest.approx(0.01 / k, rel=1e-3)
    # no [noise] section: exact silence before the first impact
    x, fs, truth = render(sphere_table(1), scene_with())
    assert np.all(x[: int(truth["tau_s"].iat[0] * fs), 0] == 0.0)


def test_pickup_noise_only_in_the_pauses():
    imp = sphere_table(3, v_min=0.8)
    scene = scene_with(drops={"pause_s": 1.0, "pickup_noise_rms": 0.05, "pickup_duration_s": 0.4})
    x, fs, truth = render(imp, scene)
    t = np.arange(x.shape[0]) / fs
    for seq in (0, 1):
        last = truth.loc[truth.sequence == seq, "t_impact_s"].max()
        mid = (t > last + 0.4) & (t < last + 0.6)  # burst is centred at last + 0.5 s
        rest = (t > last + 0.05) & (t < last + 0.29)  # before the burst: ring-down only
        burst_rms = np.sqrt(np.mean(x[mid, 0] ** 2))
        assert 0.03 < burst_rms < 0.09  # 0.05 RMS over the Hann-shaped burst
        assert np.sqrt(np.mean(x[rest, 0] ** 2)) < 0.1 * burst_rms
    assert len(truth) == len(imp)  # the bursts are not impacts


def test_multichannel_noise_only_channel_and_schedule():
    imp = sphere_table(2, v_min=0.8)
    scene = scene_with(
        plate={"sensor_x_m": [0.05, 0.25], "sensor_y_m": [0.05, 0.25]},
        recording={"channels": 3},
        drops={"pause_s": 0.7, "lead_in_s": 0.2},
    )
    x, fs, truth = render(imp, scene)
    assert x.shape[1] == 3 and np.all(x[:, 2] == 0.0) and np.abs(x[:, 1]).max() > 0
    assert "tau_ch1_s" in truth
    # release times: lead-in, then pause after the last impact of the previous drop
    first = truth[truth.sequence == 0]
    second = truth[truth.sequence == 1]
    t_s = imp.loc[imp.sequence == 0, "t_s"].to_numpy()
    np.testing.assert_allclose(first["t_impact_s"], 0.2 + t_s, rtol=0, atol=1e-13)
    np.testing.assert_allclose(
        second["t_impact_s"].iat[0], first["t_impact_s"].iat[-1] + 0.7 + t_s[0], rtol=0, atol=1e-13
    )
    # truth columns of `bouncelab analyse` from the true arrival times (Eq. (2))
    tau = first["tau_s"].to_numpy()
    np.testing.assert_allclose(first["dtau_s"].to_numpy()[1:], np.diff(tau), rtol=1e-13)
    np.testing.assert_allclose(first["V_mps"].to_numpy()[1:], 0.5 * G * np.diff(tau), rtol=1e-13)
    np.testing.assert_allclose(
        first["eps"].to_numpy()[1:-1], np.diff(tau)[1:] / np.diff(tau)[:-1], rtol=1e-13
    )
    assert np.isnan(first["eps"].iat[0]) and np.isnan(first["eps"].iat[-1])
    np.testing.assert_allclose(truth["eps_true"], 0.9, rtol=1e-13)


def test_empty_table_is_a_silent_recording():
    x, fs, truth = render(sphere_table(0), scene_with(drops={"lead_in_s": 0.1, "tail_s": 0.2}))
    assert len(truth) == 0 and x.shape == (round(0.3 * fs), 1) and not x.any()
    assert list(truth.columns[:6]) == ["sequence", "i", "tau_s", "dtau_s", "V_mps", "eps"]


def test_drops_count_sets_the_simulation():
    scene = scene_with(drop={"height_m": 0.1}, drops={"count": 4})
    assert simulation_scene(scene)["drop"]["count"] == 4
    assert scene["drop"]["count"] == 1  # not modified in place


# ------------------------------------------------------------------ validation
GOOD = {"ball": BALL, "material": STEEL_BALL, "drop": {"height_m": 0.1, "count": 2}}


@pytest.mark.parametrize(
    "patch, message",
    [
        ({}, None),  # the good scene
        ({"plate": {"frequencies_Hz": [1000.0], "decay_times_s": [0.1]}}, None),
        ({"recording": {"format": "FLAC", "subtype": "PCM_24"}}, None),
        ({"plate": {"thickness_m": -0.001}}, "[plate] thickness_m: must be > 0"),
        ({"plate": {"length_x_m": 0.0}}, "[plate] length_x_m: must be > 0"),
        ({"plate": {"loss_factor": 0.0}}, "[plate] loss_factor: must be > 0"),
        ({"plate": {"poisson_ratio": 0.5}}, "[plate] poisson_ratio: must be < 0.5"),
        ({"plate": {"youngs_modulus_Pa": "steel"}}, "[plate] youngs_modulus_Pa: must be a number"),
        ({"plate": {"density_kgpm3": float("nan")}}, "[plate] density_kgpm3: must be finite"),
        ({"plate": {"frequencies_Hz": []}}, "[plate] frequencies_Hz: must be a non-empty list"),
        ({"plate": {"frequencies_Hz": [-5.0]}}, "[plate] frequencies_Hz: must be > 0"),
        (
            {"plate": {"frequencies_Hz": [1e3, 2e3], "decay_times_s": [1, 2, 3]}},
            "[plate] decay_times_s: needs 1 or 2 entries",
        ),
        (
            {"plate": {"frequencies_Hz": [1e3, 2e3], "mode_amplitudes": [1, 2, 3]}},
            "[plate] mode_amplitudes: needs 1 or 2 entries",
        ),
        ({"plate": {"decay_times_s": [0.1]}}, "[plate] decay_times_s: only with explicit"),
        ({"plate": {"mode_amplitudes": [0.1]}}, "[plate] mode_amplitudes: only with explicit"),
        ({"plate": {"frequencies_Hz": [30000.0]}}, "[plate] frequencies_Hz: no mode below"),
        ({"plate": {"max_modes": 0}}, "[plate] max_modes: must be >= 1"),
        ({"plate": {"sensor_x_m": [0.05, 0.1]}}, "[plate] sensor_y_m: needs as many entries"),
        ({"plate": {"sensor_x_m": [0.5]}}, "[plate] sensor_x_m: sensor 0 at (0.5, 0.0354)"),
        ({"plate": {"drop_x_m": 0.4}}, "[plate] drop_x_m: release point"),
        ({"plate": {"wave_speed_mps": 0.0}}, "[plate] wave_speed_mps: must be > 0"),
        ({"plate": {"field": "image"}}, "[plate] field: must be one of coherent, modal"),
        ({"plate": {"field": 1}}, "[plate] field: must be a string"),
        (
            {"plate": {"reference_frequency_Hz": -1.0}},
            "[plate] reference_frequency_Hz: must be > 0",
        ),
        (
            {
                "plate": {"youngs_modulus_Pa": 70e9},
                "material": {**STEEL_BALL, "plate_youngs_modulus_Pa": 200e9},
            },
            "[plate] youngs_modulus_Pa = 7e+10 disagrees with [material] plate_youngs_modulus_Pa",
        ),
        ({"plate": {"colour": "grey"}}, "[plate] colour: unknown key"),
        ({"plate": {"length_y_m": 200.0}}, "[plate] length_y_m: must be <= 100"),
        ({"plate": {"sensor_y_m": [-0.1]}}, "[plate] sensor_y_m: must be >= 0"),
        ({"plate": {"sensor_y_m": [0.31]}}, "[plate] sensor_x_m: sensor 0 at (0.0354, 0.31)"),
        ({"plate": {"drop_y_m": 0.5}}, "[plate] drop_x_m: release point (0.15, 0.5)"),
        (
            {"plate": {"frequencies_Hz": [1e3], "mode_amplitudes": ["a"]}},
            "[plate] mode_amplitudes: must be a number",
        ),
        (
            {
                "plate": {"poisson_ratio": 0.3},
                "material": {**STEEL_BALL, "plate_poisson_ratio": 0.22},
            },
            "[plate] poisson_ratio = 0.3 disagrees with [material] plate_poisson_ratio",
        ),
        ({"recording": {"sample_rate_Hz": 100}}, "[recording] sample_rate_Hz: must be >= 8000"),
        (
            {"recording": {"sample_rate_Hz": 44100.5}},
            "[recording] sample_rate_Hz: must be an integer",
        ),
        ({"recording": {"subtype": "PCM_8"}}, "[recording] subtype: must be one of"),
        ({"recording": {"format": "MP3"}}, "[recording] format: must be one of"),
        ({"recording": {"format": "FLAC", "subtype": "FLOAT"}}, "[recording] subtype: FLAC stores"),
        ({"recording": {"channels": 0}}, "[recording] channels: must be >= 1"),
        (
            {
                "recording": {"channels": 1},
                "plate": {"sensor_x_m": [0.05, 0.1], "sensor_y_m": [0.05, 0.1]},
            },
            "[recording] channels: 1 is fewer than the 2 sensors",
        ),
        ({"recording": {"gain": 0.0}}, "[recording] gain: must be > 0"),
        ({"recording": {"clip_level": 1.5}}, "[recording] clip_level: must be <= 1"),
        ({"noise": {"white_rms": -1.0}}, "[noise] white_rms: must be >= 0"),
        ({"noise": {"pink_rms": 2.0}}, "[noise] pink_rms: must be <= 1"),
        ({"noise": {"brown_rms": True}}, "[noise] brown_rms: must be a number"),
        ({"noise": {"hum_Hz": 0.0}}, "[noise] hum_Hz: must be >= 1"),
        ({"noise": {"hum_amplitude": -0.1}}, "[noise] hum_amplitude: must be >= 0"),
        ({"noise": {"hum_harmonics": 0}}, "[noise] hum_harmonics: must be >= 1"),
        ({"noise": {"dc_offset": 2.0}}, "[noise] dc_offset: must be <= 1"),
        ({"noise": {"rumble": 1.0}}, "[noise] rumble: unknown key"),
        ({"drops": {"count": 0}}, "[drops] count: must be >= 1"),
        ({"drops": {"count": 3}}, "[drops] count = 3 disagrees with [drop] count = 2"),
        ({"drops": {"lead_in_s": -1.0}}, "[drops] lead_in_s: must be >= 0"),
        ({"drops": {"pause_s": -1.0}}, "[drops] pause_s: must be >= 0"),
        ({"drops": {"tail_s": 1e9}}, "[drops] tail_s: must be <= 3600"),
        ({"drops": {"pickup_noise_rms": -0.1}}, "[drops] pickup_noise_rms: must be >= 0"),
        ({"drops": {"pickup_duration_s": 0.0}}, "[drops] pickup_duration_s: must be > 0"),
        ({"drops": {"pickup_cutoff_Hz": 0.0}}, "[drops] pickup_cutoff_Hz: must be > 0"),
        ({"ball": None}, "[ball] section is required by synth"),
        ({"ball": {"radius_m": 0.003}}, "[ball] mass_kg: give mass_kg or density_kgpm3"),
        ({"ball": {**BALL, "density_kgpm3": 7800.0}}, "[ball] mass_kg and density_kgpm3 are both"),
    ],
)
def test_scene_validation_names_the_key(patch, message):
    raw = {**GOOD, **patch}
    raw = {k: v for k, v in raw.items() if v is not None}
    if message is None:
        setup = check_measurement_scene(validate_scene(raw))
        assert setup.fs_Hz == 48000 and setup.modes.freq_Hz.size >= 1
        return
    with pytest.raises(SceneError) as exc:
        check_measurement_scene(validate_scene(raw))
    assert message in str(exc.value)


@pytest.mark.parametrize(
    "table, message",
    [
        (sphere_table(1).drop(columns="Vpost_mps"), "lacks columns Vpost_mps"),
        (sphere_table(1).assign(V_mps=np.nan), "NaN or infinite"),
        (sphere_table(1).assign(t_s=np.inf), "NaN or infinite"),
        (sphere_table(1).assign(V_mps=0.0), "V_mps (pre-impact downward speed) must be > 0"),
        (sphere_table(1).assign(t_s=-1.0), "t_s (time since release) must be >= 0"),
        (sphere_table(1).assign(Vpost_mps=-5.0), "negative normal impulse"),
        ("not a table", "must be a pandas DataFrame"),
    ],
)
def test_bad_impact_tables(table, message):
    with pytest.raises(ParameterError) as exc:
        render(table, scene_with())
    assert message in str(exc.value)


def test_impacts_off_the_plate_and_count_mismatch():
    with pytest.raises(SceneError, match=r"\[plate\] drop_x_m: a drop's first impact is off"):
        render(one_impact(0.1, x=0.2), scene_with())  # 0.15 + 0.2 > 0.3 m
    # a ball walking off the plate ends its drop there; the other drops are complete
    walk = sphere_table(2, v_min=0.3, dx=0.02)  # x = 0.02 i: off the plate after i = 7
    walk.loc[walk.sequence == 1, "x_m"] = 0.0
    _, _, truth = render(walk, scene_with())
    kept = truth[truth.sequence == 0]
    assert kept["i"].max() == 7 and len(truth[truth.sequence == 1]) == (walk.sequence == 1).sum()
    assert any("drop 0 leaves the 0.3 x 0.3 m plate at impact 8" in n for n in truth.attrs["notes"])
    with pytest.raises(SceneError, match=r"\[drops\] count = 2 but the impact table has 3"):
        render(sphere_table(3, v_min=1.0), scene_with(drops={"count": 2}))
    # good beside bad: the same table with the right count renders
    x, _, truth = render(sphere_table(3, v_min=1.0), scene_with(drops={"count": 3}))
    assert truth["sequence"].nunique() == 3


def test_rising_centre_with_hitting_contact_renders():
    """A dumbbell can hit with its centre of mass rising (V_mps <= 0, Vn_mps > 0)."""
    imp = one_impact(0.1, V=-0.01).assign(Vpost_mps=0.2, Vn_mps=0.5, impulse_Ns=1e-4)
    x, fs, truth = render(imp, scene_with())
    assert np.isnan(truth["eps_true"].iat[0]) and np.abs(x).max() > 0
    assert truth["impulse_Ns"].iat[0] == 1e-4  # the simulation's own impulse is used
    tc = plate.hertz_contact_time(
        0.5, mass_kg=0.0009, radius_m=0.003, E_eff_Pa=check_measurement_scene(scene_with()).E_eff_Pa
    )
    assert truth["contact_time_s"].iat[0] == pytest.approx(tc, rel=1e-14)


@pytest.mark.parametrize("field, tol_onset", [("modal", 2e-3), ("coherent", 4e-2)])
def test_band_limiting_against_oversampled_reference(field, tol_onset):
    """Direct sampling of the closed form vs a band-limited reference: the same modes
    rendered at 16 x fs, low-passed (linear-phase Kaiser FIR, cut-off 0.48 fs) and
    decimated. Measured (modal) 4.4e-4 relative RMS over the first 30 ms (-67 dB, all of
    it at the onset) and 4.5e-7 after 2 ms; asserted below 2e-3 and 1e-5. The coherent
    field's onset is broadband (all modes in phase): measured 3.1e-2 over the first 30 ms
    (9 % of the peak in the first samples), 4.7e-7 after 2 ms; asserted below 4e-2, 1e-5."""

    def sc(fs):  # the ideal plate, on which the figures above were measured
        return scene_with(
            plate={
                "sensor_x_m": [0.0354],
                "sensor_y_m": [0.0354],
                "field": field,
                "frequency_jitter": 0.0,
            },
            recording={"sample_rate_Hz": fs, "subtype": "FLOAT"},
            drops={"lead_in_s": 0.0, "tail_s": 0.04},
        )

    imp = one_impact(0.0101234, V=1.37, x=0.01)
    R, fs = 16, 48000
    x1, _, truth = render(imp, sc(fs))
    x2, _, _ = render(imp, sc(fs * R))
    assert (
        check_measurement_scene(sc(fs)).modes.freq_Hz.size
        == check_measurement_scene(sc(fs * R)).modes.freq_Hz.size
        == 100
    )  # the same modes
    h = signal.firwin(R * 128 + 1, 0.48 * fs, fs=fs * R, window=("kaiser", 10.0))
    y = np.convolve(x2[:, 0], h)[R * 64 :][: x2.shape[0]][::R]
    n = min(x1.shape[0], y.size)
    t = np.arange(n) / fs
    tau = truth["tau_s"].iat[0]
    for lo, tol in ((-0.002, tol_onset), (0.002, 1e-5)):
        m = (t > tau + lo) & (t < tau + 0.03)
        rel = np.sqrt(np.mean((x1[:n, 0][m] - y[:n][m]) ** 2) / np.mean(x1[:n, 0][m] ** 2))
        assert rel < tol, (lo, rel)


@pytest.mark.parametrize(
    "fs, block", [(8000, 1), (8000, 2), (8000, 3), (8000, 64), (8000, 65), (192000, 3)]
)
def test_tiny_blocks_give_the_same_samples(fs, block):
    """Block edges inside contacts (at 192 kHz a contact spans ~4 samples), at injections
    and at noise-chunk edges change nothing."""
    scene = scene_with(
        plate={"sensor_x_m": [0.15, 0.2], "sensor_y_m": [0.15, 0.1], "max_modes": 20},
        recording={"sample_rate_Hz": fs, "channels": 2, "subtype": "FLOAT"},
        noise={"white_rms": 1e-3, "pink_rms": 1e-3, "hum_amplitude": 1e-3},
        drops={
            "lead_in_s": 0.0,
            "pause_s": 0.01,
            "tail_s": 0.01,
            "pickup_noise_rms": 0.01,
            "pickup_duration_s": 0.005,
        },
    )
    imp = pd.concat(
        [
            one_impact(0.00311, V=1.0, i=1),
            one_impact(0.00622, V=0.9, i=2),
            one_impact(0.001, V=1.0, seq=1),
        ],
        ignore_index=True,
    )
    ref, _, _ = render(imp, scene, block_samples=1 << 16)
    got, _, _ = render(imp, scene, block_samples=block)
    np.testing.assert_array_equal(got, ref)


def test_frequency_jitter_detunes_each_mode_by_a_fixed_amount():
    """[plate] frequency_jitter: each Kirchhoff mode (m, n) is detuned by jitter * z_mn with
    a fixed standard-normal z_mn: the same for every sample rate and mode count, spread
    as N(0, jitter), and 0 gives the ideal plate."""
    ideal = check_measurement_scene(_kirchhoff_scene("coherent", 48000)).modes
    real = check_measurement_scene(_kirchhoff_scene("coherent", 48000, frequency_jitter=0.01)).modes
    f0 = {(m, n): f for m, n, f in zip(ideal.m, ideal.n, ideal.freq_Hz, strict=True)}
    rel = np.array(
        [
            f / f0[(m, n)] - 1.0
            for m, n, f in zip(real.m, real.n, real.freq_Hz, strict=True)
            if (m, n) in f0
        ]
    )
    assert rel.size > 80
    assert 0.006 < np.std(rel) < 0.014 and abs(np.mean(rel)) < 0.004
    hi = check_measurement_scene(
        _kirchhoff_scene("coherent", 96000, max_modes=400, frequency_jitter=0.01)
    ).modes
    f_hi = {(m, n): f for m, n, f in zip(hi.m, hi.n, hi.freq_Hz, strict=True)}
    for m, n, f in zip(real.m, real.n, real.freq_Hz, strict=True):
        assert f_hi[(m, n)] == f


def test_detuned_plate_does_not_refocus_impacts(tmp_path):
    """The ideal plate's commensurate frequencies bring every mode back into phase at
    fractions of a^2/C: in the coherent field an impact "reappears" as later onsets, which
    analyse reports as isolated detections after the last impacts of a drop. With the
    default 1 % detuning (sample scene rough_steel, seed 1) there is none, and every true
    impact is found."""
    from acoustics.pipeline import analyse_recording
    from acoustics.synth import synthesise_scene
    from bouncelab.scene import load_scene

    sample = Path(__file__).resolve().parents[1] / "sample_data" / "rough_steel.toml"
    n_isolated = {}
    for jitter in (0.0, 0.01):
        scene = load_scene(sample)
        scene["plate"]["frequency_jitter"] = jitter
        wav, csv = tmp_path / f"r{jitter}.wav", tmp_path / f"r{jitter}.csv"
        synthesise_scene(scene, rng=np.random.default_rng(1), out_path=wav, truth_path=csv)
        tab, _ = analyse_recording(wav)
        n_isolated[jitter] = int(tab["flag"].fillna("").str.contains("isolated").sum())
        if jitter:
            truth = pd.read_csv(csv)
            assert len(tab) == len(truth)
            assert np.max(np.abs(tab["tau_s"].to_numpy() - truth["tau_s"].to_numpy())) < 50e-6
    assert n_isolated[0.0] > 0
    assert n_isolated[0.01] == 0
