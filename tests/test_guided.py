"""The guided second pass (acoustics/guided.py): each failure mode of the first pass on a
small generated signal (damped sinusoids built here, exactly known onsets)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from test_onset import bouncing_times, burst, match

from acoustics import guided, onset, pipeline
from acoustics.pipeline import analyse_signal

FS = 48000.0


def _drop(
    rng,
    *,
    T_s=4e-3,
    f_Hz=3000.0,
    dyn_dB=30.0,
    snr_dB=40.0,
    eps=0.9,
    dtau_min=0.015,
    weak=None,
    extra=None,
    n_tail=0.2,
    rise_s=0.0,
):
    """A drop: geometric flights, amplitudes falling by dyn_dB, noise snr_dB below the
    last; ``weak``: {index: gain}; ``rise_s``: a smooth onset (no broadband step)."""
    times = bouncing_times(eps=eps, dtau_min=dtau_min) + rng.uniform(0, 1 / FS)
    amps = 0.5 * np.geomspace(1.0, 10 ** (-dyn_dB / 20), times.size)
    noise = amps.min() / 10 ** (snr_dB / 20)
    for j, gain in (weak or {}).items():
        amps[j] *= gain
    n = int((times[-1] + n_tail) * FS)
    t = np.arange(n) / FS
    x = np.zeros(n)
    for t0, a in zip(times, amps, strict=True):
        i0 = max(0, int(t0 * FS) - 1)
        i1 = min(n, i0 + int(max(0.15, 8 * T_s) * FS))
        phase = 0.0 if rise_s else rng.uniform(0, np.pi)
        x[i0:i1] += burst(t[i0:i1], t0, a, f_Hz=f_Hz, T_s=T_s, phase=phase, rise_s=rise_s)
    for t0, a, kind in extra or []:
        i0 = int(t0 * FS)
        if kind == "click":
            x[i0 : i0 + 4] += a * np.array([1.0, -0.8, 0.5, -0.2])
    x += rng.normal(0.0, noise, n)
    return x, times, amps


def _sequences(tab):
    size = tab.groupby("sequence")["tau_s"].transform("size")
    return tab[size >= 3]


def test_bounce_inside_a_ringdown_louder_than_itself(rng):
    # ring-down 80 ms (longer than the late flights of 15-25 ms): the late bounces arrive
    # while the tails of the ones before are louder than the new bounce itself
    x, times, amps = _drop(rng, T_s=0.08, dyn_dB=30.0, snr_dB=40.0)
    t = np.arange(x.size) / FS
    late = np.flatnonzero(np.r_[np.inf, np.diff(times)] < 0.03)
    tail = []
    for j in late:
        seg = t[(t > times[j] - 2e-3) & (t < times[j])]
        clean = sum(burst(seg, times[k], amps[k], T_s=0.08) for k in range(j))
        tail.append(np.max(np.abs(clean)))
    assert np.mean(np.array(tail) > amps[late]) > 0.5  # the failure mode
    off, _ = analyse_signal(x, fs_Hz=FS, guided=False)
    tab, summ = analyse_signal(x, fs_Hz=FS)
    rec_off, _, _ = match(_sequences(off)["tau_s"].to_numpy(), times)
    rec, prec, err = match(_sequences(tab)["tau_s"].to_numpy(), times)
    assert rec == 1.0 and prec == 1.0, (rec_off, rec, prec)
    assert tab["sequence"].nunique() == 1
    faint = tab["flag"].str.contains("faint")
    assert summ["n_faint"] == faint.sum()
    # impacts found by the guided search carry its significance
    assert (tab.loc[faint, "pfa"] <= onset.DetectorSettings().guided_pfa).all()
    assert np.isfinite(tab["snr_dB"]).all() and np.isfinite(tab["pfa"]).all()
    # and timing errors from the same uncertainty stage as the first pass
    err = tab["tau_err_s"].to_numpy()
    assert np.isfinite(err).all() and (err > 0).all()


def _four_mode_drop(rng, *, weak=None, snr_dB=45.0, T_s=0.05):
    """A plate of four modes ringing 50 ms: an AR(4) in-tail trigger cannot follow it."""
    times = bouncing_times() + rng.uniform(0, 1 / FS)
    amps = 0.5 * np.geomspace(1.0, 10 ** (-25 / 20), times.size)
    noise = amps.min() / 10 ** (snr_dB / 20)
    for j, gain in (weak or {}).items():
        amps[j] *= gain
    n = int((times[-1] + 0.2) * FS)
    t = np.arange(n) / FS
    x = rng.normal(0.0, noise, n)
    for t0, a in zip(times, amps, strict=True):
        for f, ph in ((1300, 0.3), (2100, 1.1), (3400, 2.0), (5200, 0.7)):
            x += burst(t, t0, a / 4, f_Hz=f, T_s=T_s, phase=ph)
    return x, times


def test_chain_across_a_missed_first_pass_detection(rng):
    # bounce 8 is 15 dB weaker than its neighbours, inside their four-mode ring-down: the
    # first pass loses it; the chain predicts it and the guided test finds it
    x, times = _four_mode_drop(rng, weak={8: 10 ** (-15 / 20)})
    off, _ = analyse_signal(x, fs_Hz=FS, guided=False)
    assert match(off["tau_s"].to_numpy(), times[8:9])[0] == 0.0  # missed by the first pass
    tab, _ = analyse_signal(x, fs_Hz=FS)
    rec, prec, _ = match(_sequences(tab)["tau_s"].to_numpy(), times)
    assert rec == 1.0 and prec == 1.0
    assert tab["sequence"].nunique() == 1
    row = tab.iloc[np.argmin(np.abs(tab["tau_s"].to_numpy() - times[8]))]
    assert "faint" in row["flag"] and "missed?" not in "".join(tab["flag"])


def test_distractor_between_two_bounces_does_not_end_the_chain():
    # clicks twice as loud as the bounce before them, halfway between two bounces
    _, times, amps = _drop(np.random.default_rng(11), snr_dB=45.0)
    clicks = [(0.5 * (times[j] + times[j + 1]), 2 * amps[j], "click") for j in (5, 12, 20)]
    x, times, amps = _drop(np.random.default_rng(11), snr_dB=45.0, extra=clicks)
    tab, summ = analyse_signal(x, fs_Hz=FS)
    rec, prec, _ = match(_sequences(tab)["tau_s"].to_numpy(), times)
    assert rec == 1.0 and prec == 1.0
    assert tab["sequence"].nunique() == 1
    assert match(np.array(summ["rejected_tau_s"]), np.array([c[0] for c in clicks]))[0] == 1.0


def test_double_contact_is_one_impact_timed_at_the_first_contact(rng):
    # every bounce has a second contact 1.2 ms later, 0.4 times as strong
    times = bouncing_times() + rng.uniform(0, 1 / FS)
    amps = 0.5 * np.geomspace(1.0, 10 ** (-25 / 20), times.size)
    n = int((times[-1] + 0.2) * FS)
    t = np.arange(n) / FS
    x = rng.normal(0.0, amps.min() / 10 ** (45 / 20), n)
    for t0, a in zip(times, amps, strict=True):
        x += burst(t, t0, a) + burst(t, t0 + 1.2e-3, 0.4 * a, phase=1.0)
    tab, _ = analyse_signal(x, fs_Hz=FS)
    seq = _sequences(tab)
    rec, prec, err = match(seq["tau_s"].to_numpy(), times, tol_s=2e-4)
    assert rec == 1.0 and prec == 1.0  # tau is the first contact, the second is no impact
    assert np.sqrt(np.mean(err**2)) < 5e-6


def test_low_frequency_impacts_are_seen_by_the_adaptive_highpass(rng):
    # a basketball-like drop: a 120 Hz ring with a smooth 2 ms rise, which the default
    # 1 kHz high-pass removes entirely; choose_highpass sees where its energy is
    x, times, _ = _drop(rng, f_Hz=120.0, T_s=0.03, dyn_dB=20.0, snr_dB=40.0, rise_s=2e-3)
    assert onset.choose_highpass(x, fs_Hz=FS) < 100.0
    off, _ = analyse_signal(x, fs_Hz=FS, adaptive_highpass=False)
    assert len(_sequences(off)) == 0  # the failure mode: nothing found at 1 kHz
    tab, summ = analyse_signal(x, fs_Hz=FS)  # adaptive by default
    assert summ["detector"]["highpass_Hz"] < 100.0


def test_low_frequency_impacts_are_all_found(rng):
    # the first pass finds the first ~10 of 28 (the loud ones, out of quiet); the guided
    # test at the band's reduced rate (acoustics.lowfreq) finds those inside the ring-down
    x, times, _ = _drop(rng, f_Hz=120.0, T_s=0.03, dyn_dB=20.0, snr_dB=40.0, rise_s=2e-3)
    tab, _ = analyse_signal(x, fs_Hz=FS, adaptive_highpass=True)
    rec, prec, err = match(_sequences(tab)["tau_s"].to_numpy(), times, tol_s=1e-3)
    assert rec >= 0.9 and prec >= 0.9
    # tau of a slow onset: the onset model's arrival, measured 0.1-0.3 ms late
    assert -2e-4 < np.median(err) < 4e-4


@pytest.mark.parametrize(
    ("f_Hz", "snr_dB", "rise_s"),
    [(80.0, 40.0, 2e-3), (200.0, 40.0, 2e-3), (120.0, 30.0, 2e-3), (150.0, 25.0, 1e-3)],
)
def test_low_frequency_rings_at_several_snr(f_Hz, snr_dB, rise_s, rng):
    # default options: the high-pass is lowered (nothing is heard above 1 kHz) and the
    # walk's test runs at the band's reduced rate (measured recall 0.93-1.0, precision
    # 0.93-1.0 over three seeds each)
    x, times, _ = _drop(rng, f_Hz=f_Hz, T_s=0.03, dyn_dB=20.0, snr_dB=snr_dB, rise_s=rise_s)
    tab, summ = analyse_signal(x, fs_Hz=FS)
    assert summ["detector"]["highpass_Hz"] < 100.0
    rec, prec, _ = match(_sequences(tab)["tau_s"].to_numpy(), times, tol_s=1e-3)
    assert rec >= 0.9 and prec >= 0.9, (rec, prec)
    assert tab["sequence"].nunique() == 1


def test_low_frequency_drop_with_hum_finds_the_impacts_not_the_hum(rng):
    # 50 Hz mains hum 20 dB above the noise passes the lowered high-pass; the guided
    # test's background model predicts it (a stationary tone), so it neither hides the
    # impacts nor is one: nothing is found in the 0.2 s of hum after the drop
    x, times, amps = _drop(rng, f_Hz=120.0, T_s=0.03, dyn_dB=20.0, snr_dB=40.0, rise_s=2e-3)
    noise = amps.min() / 10 ** (40.0 / 20)
    x = x + 10 * noise * np.sin(2 * np.pi * 50.0 * np.arange(x.size) / FS + 0.3)
    tab, summ = analyse_signal(x, fs_Hz=FS)
    assert summ["detector"]["highpass_Hz"] < 100.0
    rec, prec, _ = match(_sequences(tab)["tau_s"].to_numpy(), times, tol_s=1e-3)
    assert rec >= 0.9 and prec >= 0.9, (rec, prec)
    assert (tab["tau_s"] < times[-1] + 0.01).all()


def test_highpass_stays_at_1kHz_for_a_low_ring_with_a_sharp_onset(rng):
    # a 120 Hz ring that starts with a jump is broadband: the 1 kHz detector sees its onset
    # (and times it at the jump), so the adaptive high-pass keeps 1 kHz
    x, times, _ = _drop(rng, f_Hz=120.0, T_s=0.03, dyn_dB=20.0, snr_dB=40.0)
    tab, summ = analyse_signal(x, fs_Hz=FS)
    assert summ["detector"]["highpass_Hz"] == 1000.0
    rec, prec, _ = match(_sequences(tab)["tau_s"].to_numpy(), times, tol_s=1e-3)
    assert rec >= 0.9 and prec >= 0.9, (rec, prec)


def test_highpass_stays_at_1kHz_for_impacts_that_ring_high(rng):
    x, _, _ = _drop(rng, snr_dB=40.0)
    x = x + 0.05 * np.sin(2 * np.pi * 50 * np.arange(x.size) / FS)  # hum is not an impact
    assert onset.choose_highpass(x, fs_Hz=FS) == 1000.0


@pytest.mark.parametrize("scale", [1e-6, 1e-3, 30.0])
def test_level_scaling_gives_the_same_impacts(scale, rng):
    x, times, _ = _drop(rng, T_s=0.02, snr_dB=40.0)
    ref, _ = analyse_signal(x, fs_Hz=FS)
    tab, _ = analyse_signal(x * scale, fs_Hz=FS)
    assert len(tab) == len(ref)
    np.testing.assert_allclose(tab["tau_s"], ref["tau_s"], rtol=0, atol=1e-9)
    assert (tab["flag"].to_numpy() == ref["flag"].to_numpy()).all()
    np.testing.assert_allclose(tab["snr_dB"], ref["snr_dB"], atol=1e-6)


def test_guided_test_keeps_its_false_alarm_rate(rng):
    """On background alone (a ring-down plus white noise, no impact in the windows) the
    test accepts a window at about its stated rate."""
    x, times, _ = _drop(rng, T_s=0.05, snr_dB=30.0, dtau_min=0.1)
    det = onset.BlockDetector(fs_Hz=FS)
    det.process(x, 0, 0, x.size)
    pfa = 0.01
    search = guided.WindowSearch(det, lambda lo, hi: x[lo:hi], x.size, lambda s: 1e-12, pfa)
    hits = 0
    n = 0
    for t0, t1 in zip(times[:-1], times[1:], strict=True):
        for c in np.arange(t0 + 0.01, t1 - 0.005, 0.004):  # windows of 1 ms, no onset
            n += 1
            hits += search(c - 5e-4, c + 5e-4, t0) is not None
    assert n > 300
    assert hits / n < 3 * pfa, (hits, n)


def test_walk_stops_below_resolution_and_at_nothing():
    t = np.array([0.0, 0.2, 0.38, 0.542])
    lab = np.zeros(4, dtype=np.int64)
    calls = []

    def search(lo, hi, prev):
        calls.append((lo, hi))
        return None

    out, found = guided.walk_chains(t, lab, search, resolve_s=2.5e-3)
    assert found == [] and (out == 0).all()
    # the window after the last impact, the same one WIDEN times as wide, then those of
    # the MAX_SKIP bounces after it (the one predicted might not be heard at all);
    # nothing in any of them ends the walk
    assert len(calls) == 2 + guided.MAX_SKIP
    (lo0, hi0), (lo1, hi1) = calls[:2]
    assert lo1 < lo0 and hi1 > hi0
    assert np.isclose(hi1 - lo1, guided.WIDEN * (hi0 - lo0))
    f = 0.9 * 0.162
    for k, (lo, hi) in enumerate([calls[0], *calls[2:]]):
        assert lo < 0.542 + sum(f * 0.9**q for q in range(k + 1)) < hi


def test_walk_back_takes_no_quiet_detection_for_an_earlier_louder_bounce():
    # a drop's chain (flights 0.2, 0.18, 0.162, 0.1458 s) and a detection where its flights
    # predict the bounce before the first: going back, bounces are louder (V grows)
    chain = 0.1 + 0.2 / 0.9 + np.concatenate([[0.0], np.cumsum(0.2 * 0.9 ** np.arange(4))])
    t = np.concatenate([[0.1], chain])
    lab = np.array([1, 0, 0, 0, 0, 0])
    a_chain = np.geomspace(1.0, 0.7, chain.size)
    for a0, taken in ((1.2, True), (0.6, True), (0.05, False)):
        out, _ = guided.walk_chains(
            t, lab, None, resolve_s=2.5e-3, amplitude=np.r_[a0, a_chain], clipped=np.zeros(6, bool)
        )
        assert (out[0] == out[1]) == taken, a0


def test_walk_searches_across_an_unheard_bounce():
    # a drop of eps 0.9 whose bounce 5 is not heard: the test finds bounce 6 in the
    # window one unheard bounce on, and the walk goes on from there
    d = 0.2 * 0.9 ** np.arange(12)
    tau = np.concatenate([[0.0], np.cumsum(d)])
    t = tau[:5]
    lab = np.zeros(t.size, dtype=np.int64)

    def search(lo, hi, prev):
        inside = [v for v in tau[6:] if lo <= v <= hi]
        return {"tau_s": inside[0]} if inside else None

    out, found = guided.walk_chains(t, lab, search, resolve_s=2.5e-3)
    got = np.array([f["tau_s"] for f in found])
    np.testing.assert_allclose(got, tau[6:], atol=1e-12)
    assert (out == 0).all()


def test_walk_goes_on_past_sub_threshold_bounces_on_their_combined_evidence(monkeypatch):
    # bounces 15-17 of a drop fade into the noise (peak ~0-5 dB, then silence) and only
    # 17 is loud enough for one window's test: the walk stops at 15 (its window holds
    # nothing at guided_pfa, and the skip across one unheard bounce misses 16), so 15-17
    # are lost; the tentative continuation takes each window's best candidate however
    # weak and keeps them on their evidence combined (Fisher's method)
    weak = {15: 0.0012, 16: 0.0022, 17: 0.0035, **{j: 0.0 for j in range(18, 28)}}
    lost, kept, combined = [], [], 0
    pfa = onset.DetectorSettings().guided_pfa
    for seed in range(8):
        x, times, _ = _drop(np.random.default_rng(seed), weak=weak)
        heard = times[:18]
        got = {}
        for steps in (0, guided.TBD_STEPS):
            monkeypatch.setattr(guided, "TBD_STEPS", steps)
            tab, _ = analyse_signal(x, fs_Hz=FS)
            seq = _sequences(tab)
            rec, prec, _ = match(seq["tau_s"].to_numpy(), heard)
            assert prec == 1.0, (seed, steps)  # nothing false in the drop, either way
            near = [np.min(np.abs(seq["tau_s"].to_numpy() - v)) < 1e-3 for v in heard[15:]]
            got[steps] = (all(near), seq)
        if not any(np.min(np.abs(got[0][1]["tau_s"].to_numpy() - v)) < 1e-3 for v in heard[15:]):
            lost.append(seed)
            if got[guided.TBD_STEPS][0]:
                kept.append(seed)
                seq = got[guided.TBD_STEPS][1]
                rows = seq[np.abs(seq["tau_s"].to_numpy()[:, None] - heard[15:]).min(1) < 1e-3]
                assert rows["flag"].str.contains("faint").all()
                combined += int((rows["pfa"] > pfa).any())  # not one window alone
    assert len(lost) >= 3 and len(kept) >= len(lost) - 1, (lost, kept)
    assert combined >= 1


def test_tentative_continuation_keeps_its_false_alarm_rate(rng):
    """Chains ending in background alone (white noise after four loud bounces, the
    matched filter's template): the continuation after the end adds bounces at most at
    its stated rate TBD_PFA x pfa (Fisher's method, Bonferroni over TBD_STEPS looks;
    below it, the windows' p-values being conservative), within the binomial error; and
    each window's ``pfa_window`` is super-uniform, P(p <= u) <= u."""
    n_trials, gap_s = 200, 0.12
    t = np.arange(int((0.9 + gap_s * (n_trials + 1)) * FS)) / FS
    loud = np.array([0.1, 0.3, 0.5, 0.7])
    x = sum(_slow_onset(t, v, 0.5, 400.0, 0.02, 1e-3) for v in loud)
    x = x + rng.normal(0.0, 0.01, t.size)
    det = onset.BlockDetector(fs_Hz=FS)
    det.process(x, 0, 0, x.size)
    pfa = 0.03
    s = guided.WindowSearch(det, lambda lo, hi: x[lo:hi], x.size, lambda _: 1e-4, pfa)
    s.begin_chain(loud)
    p_win = []
    best = s.best

    def spy(lo, hi, prev):
        hit = best(lo, hi, prev)
        if hit is not None:
            p_win.append(hit["pfa_window"])
        return hit

    s.best = spy
    none = np.zeros(0)
    added = 0
    for i in range(n_trials):
        end = 0.9 + gap_s * (i + 1)
        flights = 0.05 * np.cumprod(rng.uniform(0.86, 0.94, 3))[::-1]  # the chain's last
        times = list(end - np.concatenate([np.cumsum(flights)[::-1], [0.0]]))
        more = guided._tentative(s, times, none, none.astype(bool), none.astype(bool), [], 2.5e-3)
        added += bool(more)
    alpha = guided.TBD_PFA * pfa
    assert s._template(True) is not None and len(p_win) > n_trials
    assert added / n_trials <= alpha + 3 * np.sqrt(alpha * (1 - alpha) / n_trials), added
    p_win = np.array(p_win)
    for u in (0.05, 0.2, 0.5):
        assert (p_win <= u).mean() <= u + 3 * np.sqrt(u * (1 - u) / p_win.size), (u, p_win)


def test_walk_takes_a_clipped_onset_not_its_clip_exit_nearest_the_prediction():
    # a clipped impact is detected at its onset and again 2-4 ms later, where the
    # waveform leaves the clip (stress_001026: the chain took the later, weaker one, 3.8
    # ms late, because it lay nearer the predicted time); the walk takes the clipped
    # onset, and the later detection stays out of the drop
    flights = 0.2 * np.cumprod([1.0, 0.86, 0.93, 0.87])
    t = np.concatenate([[0.0], np.cumsum(flights)])
    tp, half, _, _ = guided._predict(list(t), 2.5e-3)
    onset, late = tp - 0.9 * half, tp + 0.5 * half
    tau = np.concatenate([t, [onset, late]])
    lab = np.array([0, 0, 0, 0, 0, -1, -1])
    amp = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.1])
    clipped = np.array([False] * 5 + [True, False])
    kw = dict(resolve_s=2.5e-3, amplitude=amp)
    out, found = guided.walk_chains(tau, lab, None, **kw, clipped=clipped)
    assert found == []
    np.testing.assert_array_equal(out, [0, 0, 0, 0, 0, 0, -1])
    # an earlier detection that did not clip (a click a few ms before an impact) does not
    # replace the nearest one, nor does a clipped one less than half as loud
    for amp_c, clip_c in ((amp, np.zeros(7, bool)), (np.r_[amp[:5], 0.04, 0.1], clipped)):
        out, _ = guided.walk_chains(tau, lab, None, **{**kw, "amplitude": amp_c}, clipped=clip_c)
        np.testing.assert_array_equal(out, [0, 0, 0, 0, 0, -1, 0])
    # without the flags the nearest detection is taken
    out, _ = guided.walk_chains(tau, lab, None, **kw)
    np.testing.assert_array_equal(out, [0, 0, 0, 0, 0, -1, 0])


def test_chain_goes_on_across_a_bounce_not_heard_at_all(rng):
    # bounce 8 makes no sound at all: the walk predicts across it and goes on from the
    # predicted time (not from the doubled flight), so the rest of the drop stays in it
    x, times = _four_mode_drop(rng, weak={8: 0.0})
    heard = np.delete(times, 8)
    tab, _ = analyse_signal(x, fs_Hz=FS)
    rec, prec, _ = match(_sequences(tab)["tau_s"].to_numpy(), heard)
    assert rec == 1.0 and prec == 1.0
    assert tab["sequence"].nunique() == 1
    row = tab.iloc[np.argmin(np.abs(tab["tau_s"].to_numpy() - times[9]))]
    assert "missed?" in row["flag"]


def test_guided_test_hears_an_impact_below_the_highpass_in_its_low_band(rng):
    # a 400 Hz impact 20 dB above white noise (above 1 kHz it is ~30 dB weaker: below
    # the noise there); the detector's 1 kHz band misses it, the 80 Hz band finds it
    t = np.arange(int(0.4 * FS)) / FS
    x = burst(t, 0.1, 0.5, f_Hz=3000.0, T_s=2e-3) + burst(t, 0.2, 0.1, f_Hz=400.0, T_s=0.02)
    x += rng.normal(0.0, 0.01, t.size)
    det = onset.BlockDetector(fs_Hz=FS)
    det.process(x, 0, 0, x.size)

    def search(**kw):
        return guided.WindowSearch(det, lambda lo, hi: x[lo:hi], x.size, lambda s: 1e-4, 1e-3, **kw)

    assert search(low_band_Hz=None)(0.199, 0.201, 0.1) is None
    hit = search()(0.199, 0.201, 0.1)
    assert hit is not None and abs(hit["tau_s"] - 0.2) < 5e-4 and hit["faint"]


def test_guided_pass_keeps_the_first_pass_attrs(rng):
    # the clutter bookkeeping of the first pass survives the walk's added rows (pd.concat
    # drops attrs the new rows do not share)
    x, _, _ = _drop(rng, T_s=0.08, dyn_dB=30.0, snr_dB=40.0)
    imp, det = pipeline.detect_with_errors(x, fs_Hz=FS, return_detector=True)
    imp.attrs.update(n_clutter_removed=2, clutter_tau_s=[0.1, 0.2])
    out, _ = pipeline._guided_pass(imp, det, lambda lo, hi: x[lo:hi], x.size, {})
    assert out["faint"].any()  # the walk added rows
    assert out.attrs["n_clutter_removed"] == 2 and out.attrs["clutter_tau_s"] == [0.1, 0.2]
    assert out.attrs["n_guided_windows"] > 0


def _one_onset(rng, snr_dB):
    """A 3 kHz impact at 0.3 s in white noise ``snr_dB`` below its peak (then the window
    search is run on it directly)."""
    t0 = 0.3 + rng.uniform(0, 1 / FS)
    n = int(0.5 * FS)
    t = np.arange(n) / FS
    x = burst(t, t0, 1.0, f_Hz=3000.0, T_s=4e-3) + rng.normal(0, 10 ** (-snr_dB / 20), n)
    _, det = pipeline.detect_with_errors(x, fs_Hz=FS, return_detector=True)
    search = guided.WindowSearch(det, lambda lo, hi: x[lo:hi], n, lambda _t: 0.0, 1e-3)
    return search(t0 - 2e-3, t0 + 2e-3, 0.2), t0


def test_guided_onset_error_grows_as_the_onset_fades(rng):
    # the onset stage's own error (SIMEX re-picks at twice the background power): under
    # a sample for a clear onset, and larger for one 10 dB above the noise
    errs = {}
    for snr in (50.0, 10.0):
        hit, t0 = _one_onset(rng, snr)
        assert hit is not None and abs(hit["tau_s"] - t0) < 1e-3
        errs[snr] = hit["tau_err_onset_s"]
    assert errs[50.0] < 1 / FS < errs[10.0], errs
    again, _ = _one_onset(np.random.default_rng(5), 10.0)
    first, _ = _one_onset(np.random.default_rng(5), 10.0)
    assert again["tau_err_onset_s"] == first["tau_err_onset_s"]  # seeded by the pick


def test_chunked_reader_reads_the_same_samples():
    x = np.random.default_rng(3).standard_normal(10_000)
    read = pipeline._ChunkedReader(lambda lo, hi: x[lo:hi], x.size, chunk=256, keep=3)
    rng = np.random.default_rng(4)
    for _ in range(200):
        lo = int(rng.integers(-50, x.size))
        hi = lo + int(rng.integers(0, 1500))
        assert np.array_equal(read(lo, hi), x[max(lo, 0) : min(hi, x.size)])
    assert len(read._cache) <= 3


def test_faint_onset_error_option_enlarges_only_the_guided_picks_errors(rng):
    x, times = _four_mode_drop(rng, weak={8: 10 ** (-15 / 20)})
    base, s0 = analyse_signal(x, fs_Hz=FS)
    more, s1 = analyse_signal(x, fs_Hz=FS, faint_onset_error=True)
    assert np.array_equal(base["tau_s"], more["tau_s"])
    faint = base["flag"].str.contains("faint").to_numpy()
    assert faint.any()
    e0, e1 = base["tau_err_s"].to_numpy(), more["tau_err_s"].to_numpy()
    assert np.array_equal(e0[~faint], e1[~faint])
    assert (e1[faint] >= e0[faint]).all() and (e1[faint] > e0[faint]).any()
    assert s1["tau_err"]["faint_onset_error"] and "faint_onset_error" not in s0["tau_err"]


def _slow_onset(t, t0, a, f_Hz, T_s, rise_s):
    """A damped ``f_Hz`` mode whose amplitude rises as 1 - cos over ``rise_s`` from ``t0``."""
    u = np.clip(t - t0, 0.0, None)
    w = np.where(u < rise_s, 0.5 * (1 - np.cos(np.pi * u / rise_s)), 1.0)
    return np.where(t >= t0, a * w * np.sin(2 * np.pi * f_Hz * u) * np.exp(-u / T_s), 0.0)


def test_low_band_sums_over_1ms_hear_a_slow_low_onset(monkeypatch):
    # a 200 Hz impact rising over 2 ms, its peak ~6 dB above white noise: its prediction
    # error is spread over ~1 ms, so sums over 0.25/0.5 ms rarely reach 1e-3 and the
    # low band's 1 ms sum does; its pick is where the onset emerges, up to ~the rise
    # time late (a measured limit, benchmarks/REPORT.md "Issue 9, round 2")
    def found(scales):
        monkeypatch.setattr(guided, "LOW_SCALES_S", scales)
        out = []
        for seed in range(20):
            rng = np.random.default_rng(seed)
            t = np.arange(int(0.4 * FS)) / FS
            t0 = 0.2 + rng.uniform(0, 1 / FS)
            x = burst(t, 0.1, 0.5, f_Hz=3000.0, T_s=2e-3)
            x += _slow_onset(t, t0, 0.02, 200.0, 0.03, 2e-3) + rng.normal(0, 0.01, t.size)
            det = onset.BlockDetector(fs_Hz=FS)
            det.process(x, 0, 0, x.size)
            s = guided.WindowSearch(det, lambda lo, hi, x=x: x[lo:hi], x.size, lambda _: 1e-4, 1e-3)
            hit = s(t0 - 2e-3, t0 + 2e-3, 0.1)
            out.append(np.nan if hit is None else hit["tau_s"] - t0)
        return np.array(out)

    short = found((2.5e-4, 5e-4))
    long = found((2.5e-4, 5e-4, 1e-3))
    assert np.isfinite(short).sum() <= 5 < 9 <= np.isfinite(long).sum()
    assert np.nanmax(np.abs(long)) < 3e-3


def _soft_drop(rng, a_faint, t0):
    """Four loud soft-onset 400 Hz impacts (the chain's template) and a faint one at t0,
    in white noise of RMS 0.01."""
    t = np.arange(int((t0 + 0.2) * FS)) / FS
    loud = np.array([0.1, 0.3, 0.5, 0.7])
    x = sum(_slow_onset(t, v, 0.5, 400.0, 0.02, 1e-3) for v in loud)
    x = x + _slow_onset(t, t0, a_faint, 400.0, 0.02, 1e-3) + rng.normal(0.0, 0.01, t.size)
    det = onset.BlockDetector(fs_Hz=FS)
    det.process(x, 0, 0, x.size)
    return x, det, loud


def test_matched_filter_hears_a_soft_low_bounce_the_ar_test_misses():
    # a 400 Hz bounce rising over 1 ms whose peak is at the white noise's RMS (0 dB):
    # its prediction error is spread over ~1 ms, diluted in the chi^2 sums of the AR
    # test; the chain's own loud bounces give the waveform, and the correlation with it
    # (one degree of freedom) finds it, timed by the picker near the template's start
    got = {False: [], True: []}
    for seed in range(12):
        rng = np.random.default_rng(seed)
        t0 = 0.9 + rng.uniform(0, 1 / FS)
        x, det, loud = _soft_drop(rng, 0.01, t0)
        for mf in (False, True):
            s = guided.WindowSearch(
                det, lambda lo, hi, x=x: x[lo:hi], x.size, lambda _: 1e-4, 1e-3, matched_filter=mf
            )
            s.begin_chain(loud)
            hit = s(t0 - 2e-3, t0 + 2e-3, loud[-1])
            got[mf].append(np.nan if hit is None else hit["tau_s"] - t0)
            if hit is not None and hit["test"] == "matched":
                assert hit["faint"] and hit["pfa"] <= guided.MF_PFA * 1e-3
    ar, mf = np.array(got[False]), np.array(got[True])
    assert np.isfinite(ar).sum() <= 3 and np.isfinite(mf).sum() >= 10
    near = np.abs(mf[np.isfinite(mf) & ~np.isfinite(ar)])
    assert near.size >= 8 and near.max() < 5e-4


def test_matched_filter_does_not_hit_before_a_loud_bounce_past_the_window():
    # a window ending 1.2-2 ms before a loud 400 Hz bounce: a long template starting in
    # the window overlaps the bounce's first period and its ring resembles its own shifts,
    # so the correlation is significant there, but it is larger still where the template
    # starts past the window: the bounce lies beyond it and the window holds nothing
    # (before this was checked: a matched hit ~2.1 ms early in each of these 36 windows)
    for seed in range(12):
        rng = np.random.default_rng(seed)
        t0 = 0.9 + rng.uniform(0, 1 / FS)
        x, det, loud = _soft_drop(rng, 0.5, t0)
        s = guided.WindowSearch(det, lambda lo, hi, x=x: x[lo:hi], x.size, lambda _: 1e-4, 1e-3)
        s.begin_chain(loud)
        for d_s in (1.2e-3, 1.6e-3, 2.0e-3):
            assert s(t0 - d_s - 2e-3, t0 - d_s, loud[-1]) is None, (seed, d_s)


def test_matched_filter_keeps_its_false_alarm_rate(rng):
    """Windows of background alone (white noise; the template learned from four loud
    bounces before): the matched filter accepts a window at most at its stated rate
    MF_PFA x pfa (Bonferroni over positions: below it), within the binomial error, and a
    window's three tests together at most at 3 x pfa."""
    x, det, loud = _soft_drop(rng, 0.0, 4.0)
    pfa = 0.01
    s = guided.WindowSearch(det, lambda lo, hi: x[lo:hi], x.size, lambda _: 1e-4, pfa)
    s.begin_chain(loud)
    n = hits = by_mf = 0
    for c in np.arange(0.85, 4.0, 0.006):  # 1 ms windows, each after 10 ms of lead-in
        n += 1
        hit = s(c - 5e-4, c + 5e-4, c - 0.02)
        hits += hit is not None
        by_mf += hit is not None and hit["test"] == "matched"
    assert s._template(True) is not None and n > 500
    bound = guided.MF_PFA * pfa
    assert by_mf / n <= bound + 3 * np.sqrt(bound * (1 - bound) / n), (by_mf, n)
    assert hits / n <= 3 * pfa + 3 * np.sqrt(3 * pfa / n), (hits, n)


def test_highpass_choice_keeps_the_default_quietly_on_non_finite_samples(rng):
    # the detector names NaN/inf samples in one line; the choice before it must not
    # print a RuntimeWarning on top (seen on the CLI's stderr)
    import warnings

    x, _, _ = _drop(rng, f_Hz=120.0, T_s=0.03, dyn_dB=20.0, snr_dB=40.0, rise_s=2e-3)
    x[1000] = np.inf
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert onset.choose_highpass(x, fs_Hz=FS) == 1000.0


def _soft_onset_in_a_ringdown(seed, a_faint, *, repick_error=True):
    """A 2.5 kHz impact rising over 0.3 ms (peak ``a_faint``) at ~0.2 s inside the
    ring-down of a loud 3 kHz impact at 0.1 s (0.07 left at 0.2 s), white noise of RMS
    0.01; the window search run on it directly: ``(hit, t0)``."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(0.4 * FS)) / FS
    t0 = 0.2 + rng.uniform(0, 1 / FS)
    x = burst(t, 0.1, 0.5, f_Hz=3000.0, T_s=0.05)
    x = x + _slow_onset(t, t0, a_faint, 2500.0, 0.01, 3e-4) + rng.normal(0.0, 0.01, t.size)
    det = onset.BlockDetector(fs_Hz=FS)
    det.process(x, 0, 0, x.size)
    s = guided.WindowSearch(
        det, lambda lo, hi: x[lo:hi], x.size, lambda _: 1e-4, 1e-3, repick_error=repick_error
    )
    return s(t0 - 2e-3, t0 + 2e-3, 0.1), t0


@pytest.mark.parametrize("n", [24, pytest.param(60, marks=pytest.mark.slow)])
def test_repick_error_covers_a_soft_onset_emerging_from_a_ringdown(n):
    # the guided pick of a soft onset (peak 0.14, twice the ring-down left, 14 x the
    # noise) is where it emerges from the prediction error: it scatters over lobes
    # (robust std 230 µs at 2.5 kHz), which the sub-sample picker's own error (µs) does
    # not see (60 seeds: RMS z 17.0); the re-picks from scratch on copies with the
    # background added do (60 seeds: +-1 / +-2 sigma 0.78 / 0.98, RMS z 0.87; at peak 0.1
    # 0.78 / 0.98 / 0.78; at 0.2 over-stated, 0.98 / 1.00 / 0.38)
    a_faint = 0.14
    rows = []
    for seed in range(n):
        hit, t0 = _soft_onset_in_a_ringdown(seed, a_faint)
        assert hit is not None and hit["faint"]
        rows.append({**hit, "dt_s": hit["tau_s"] - t0})
    tab = pd.DataFrame(rows)
    dt = tab["dt_s"].to_numpy() - np.median(tab["dt_s"])
    z0 = dt / tab["tau_err_s"].to_numpy()
    z = dt / pipeline._with_repick_error(tab)
    assert np.sqrt(np.mean(z0**2)) > 4.0  # the picker's own error alone: far too small
    assert 0.6 <= np.sqrt(np.mean(z**2)) <= 1.3
    assert np.mean(np.abs(z) <= 2) >= 0.9
    again, _ = _soft_onset_in_a_ringdown(3, a_faint)
    assert again["tau_repick_move_s"] == rows[3]["tau_repick_move_s"]  # seeded by the pick
    off, _ = _soft_onset_in_a_ringdown(3, a_faint, repick_error=False)
    assert off["tau_s"] == again["tau_s"] and np.isnan(off["tau_repick_var_s2"])


def test_faint_repick_error_option_enlarges_only_the_guided_picks_errors(rng):
    x, times = _four_mode_drop(rng, weak={8: 10 ** (-15 / 20)})
    base, s0 = analyse_signal(x, fs_Hz=FS)
    more, s1 = analyse_signal(x, fs_Hz=FS, faint_repick_error=True)
    faint = base["flag"].str.contains("faint").to_numpy()
    assert faint.any()
    keep = [c for c in base.columns if c not in ("tau_err_s", "eps_err", "V_err_mps")]
    pd.testing.assert_frame_equal(base[keep], more[keep])
    e0, e1 = base["tau_err_s"].to_numpy(), more["tau_err_s"].to_numpy()
    assert np.array_equal(e0[~faint], e1[~faint])
    assert (e1[faint] >= e0[faint]).all() and (e1[faint] > e0[faint]).any()
    assert s1["tau_err"]["faint_repick_error"] and "faint_repick_error" not in s0["tau_err"]
