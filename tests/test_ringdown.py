"""The ring-down test (acoustics/ringdown.py): a click does not ring like the recording's
impacts; each failure mode it removes on a small generated signal (damped sinusoids and
clicks built here, exactly known onsets)."""

from __future__ import annotations

import numpy as np
from test_guided import FS, _drop, _sequences
from test_onset import burst, match

from acoustics import onset, ringdown
from acoustics.pipeline import analyse_signal


def _energies(x, tau_s):
    sos = onset._highpass_sos(1000.0, FS)
    m = ringdown.ring_energies(lambda a, b: x[a:b], x.size, np.asarray(tau_s), fs_Hz=FS, sos=sos)
    return m["E_d"], m["R"], m["bg_r"]


def test_click_has_no_ring_down_an_impact_has_one(rng):
    # impacts ringing 1-4 ms (the shortest ring the stress generator makes is 0.3 ms, two
    # periods) against clicks of 0.05-0.2 ms, 1.4 times as loud, in the same noise
    t = np.arange(int(0.6 * FS)) / FS
    x = rng.normal(0.0, 1e-4, t.size)
    imp = [0.05 + 0.05 * k for k in range(6)]
    for t0, T_s in zip(imp, (1e-3, 2e-3, 4e-3, 1e-3, 2e-3, 4e-3), strict=True):
        x += burst(t, t0, 0.1, f_Hz=3000.0, T_s=T_s, phase=1.0)
    clicks = [0.4, 0.45, 0.5]
    for t0, dur in zip(clicks, (5e-5, 1e-4, 2e-4), strict=True):
        u = t - t0
        x += np.where((u > 0) & (u < dur), 0.14 * np.sin(2 * np.pi * u / dur), 0.0)
    E_d, R, bg = _energies(x, imp + clicks)
    q_ref = ringdown.ring_reference(E_d, R, bg, np.arange(9) < 6)
    assert q_ref > 0
    assert ringdown.no_ring(E_d, R, q_ref).tolist() == [False] * 6 + [True] * 3


def test_faint_impact_inside_a_loud_ring_down_is_never_flagged(rng):
    # an impact 30 dB below the ring-down it arrives in: its own ring is under the
    # background, which fills its ring-down window (the test needs no background estimate)
    t = np.arange(int(0.3 * FS)) / FS
    x = rng.normal(0.0, 1e-5, t.size)
    x += burst(t, 0.05, 1.0, f_Hz=2500.0, T_s=0.05, phase=0.5)
    x += burst(t, 0.08, 10 ** (-30 / 20) * 0.6, f_Hz=4100.0, T_s=2e-3, phase=0.3)
    E_d, R, _ = _energies(x, [0.08])
    assert not ringdown.no_ring(E_d, R, 0.5)[0]


def test_no_reference_impacts_no_test():
    assert np.isnan(ringdown.ring_reference(np.ones(2), np.ones(2), np.zeros(2), np.ones(2, bool)))
    assert not ringdown.no_ring(np.ones(3), np.zeros(3), np.nan).any()


def test_click_before_a_bounce_is_not_taken_for_it():
    # a click 7 ms before the second bounce, 1.4 times as loud (stress_001039): the
    # tracker's first-arrival rule took it for the bounce (the bounce for its echo)
    _, times, amps = _drop(np.random.default_rng(3), T_s=3e-3, snr_dB=40.0)
    clicks = [(times[1] - 7e-3, 1.4 * amps[1], "click")]
    x, times, _ = _drop(np.random.default_rng(3), T_s=3e-3, snr_dB=40.0, extra=clicks)
    tab, summ = analyse_signal(x, fs_Hz=FS)
    seq = _sequences(tab)["tau_s"].to_numpy()
    rec, prec, _ = match(seq, times)
    assert rec == 1.0 and prec == 1.0, (rec, prec)
    assert match(seq, np.array([clicks[0][0]]))[0] == 0.0  # the click is not in the drop


def test_click_where_the_drop_predicts_a_bounce_is_not_taken_for_one():
    # a click where the flights predict the next bounce after the drop's last (as
    # stress_002010: a click 246 ms before a drop, at the flight ratio of its bounces)
    _, times, amps = _drop(np.random.default_rng(4), T_s=3e-3, snr_dB=40.0)
    t_c = times[-1] + 0.9 * (times[-1] - times[-2])
    x, times, _ = _drop(
        np.random.default_rng(4), T_s=3e-3, snr_dB=40.0, extra=[(t_c, 2 * amps[-1], "click")]
    )
    tab, _ = analyse_signal(x, fs_Hz=FS)
    seq = _sequences(tab)["tau_s"].to_numpy()
    assert match(seq, times)[:2] == (1.0, 1.0)
    assert match(seq, np.array([t_c]))[0] == 0.0


def test_noise_burst_where_the_drop_predicts_a_bounce_is_not_taken_for_one():
    # a broadband burst (5 ms, exponential envelope) where the flights predict the next
    # bounce after the drop's last: it rings, but not at the plate's mode
    _, times, amps = _drop(np.random.default_rng(5), T_s=3e-3, snr_dB=40.0)
    t_b = times[-1] + 0.9 * (times[-1] - times[-2])
    x, times, _ = _drop(np.random.default_rng(5), T_s=3e-3, snr_dB=40.0)
    i0 = int(t_b * FS)
    u = np.arange(int(5e-3 * FS)) / FS
    x[i0 : i0 + u.size] += (
        2 * amps[-1] * np.exp(-u / 1.25e-3) * np.random.default_rng(6).standard_normal(u.size)
    )
    tab, _ = analyse_signal(x, fs_Hz=FS)
    seq = _sequences(tab)["tau_s"].to_numpy()
    assert match(seq, times)[:2] == (1.0, 1.0)
    assert match(seq, np.array([t_b]), tol_s=5e-3)[0] == 0.0


def test_modes_of_the_reference_impacts_and_a_burst_off_them(rng):
    t = np.arange(int(0.5 * FS)) / FS
    x = rng.normal(0.0, 1e-4, t.size)
    imp = [0.05 + 0.05 * k for k in range(5)]
    for t0 in imp:
        x += burst(t, t0, 0.1, f_Hz=2200.0, T_s=5e-3, phase=0.4)
        x += burst(t, t0, 0.05, f_Hz=5300.0, T_s=3e-3, phase=1.3)
    t_b = 0.4
    i0 = int(t_b * FS)
    x[i0 : i0 + 240] += 0.1 * np.exp(-np.arange(240) / 60) * rng.standard_normal(240)
    sos = onset._highpass_sos(1000.0, FS)
    m = ringdown.ring_energies(
        lambda a, b: x[a:b], x.size, np.array([*imp, t_b]), fs_Hz=FS, sos=sos
    )
    P_on, P_bg = m["P_on"], m["P_bg"]
    modes = ringdown.mode_reference(P_on, P_bg, np.arange(6) < 5)
    assert modes is not None and modes[0].mean() < 0.2  # two narrow lines
    assert ringdown.off_modes(P_on, P_bg, modes).tolist() == [False] * 5 + [True]
