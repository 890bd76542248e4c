"""Impact detection on hand-built signals with exactly known onset times.

Every signal is built here analytically (independent of any synthesiser):
``x(t) = A exp(-(t - t0)/T) sin(2 pi f (t - t0)) H(t - t0)`` evaluated at the sample times,
optionally with a smooth rise ``(1 - exp(-(t - t0)/rise))``; onsets at non-integer sample
positions. Tolerances: timing targets of the issue (RMS <= 2 us at SNR 40 dB) where the
method reaches them on these bursts; looser stated bounds elsewhere.
SNR convention: 20 log10(peak amplitude of the weakest impact / noise RMS).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import linalg

from acoustics import onset
from acoustics.pipeline import analyse_signal
from bouncelab.errors import AudioError, ParameterError


def burst(
    t: np.ndarray,
    t0: float,
    amp: float,
    *,
    f_Hz: float = 3000.0,
    T_s: float = 4e-3,
    rise_s: float = 0.0,
    phase: float = 0.0,
) -> np.ndarray:
    """Damped sinusoid starting at t0 (exactly zero before)."""
    u = np.clip(t - t0, 0.0, None)
    env = np.exp(-u / T_s)
    if rise_s > 0:
        env = env * (1.0 - np.exp(-u / rise_s))
    return np.where(t > t0, amp * env * np.sin(2 * np.pi * f_Hz * u + phase), 0.0)


def bouncing_times(
    *, t_first: float = 0.1, dtau0: float = 0.25, eps: float = 0.9, dtau_min: float = 0.015
) -> np.ndarray:
    """Impact times of a ball bouncing with constant eps (Eq. (2))."""
    t, d, out = t_first, dtau0, []
    while d > dtau_min:
        out.append(t)
        t += d
        d *= eps
    out.append(t)
    return np.array(out)


def render(times, amps, *, fs_Hz, n=None, rng=None, noise=0.0, hum=0.0, dc=0.0, **kw):
    """Sum of bursts at ``times`` (each evaluated over 0.15 s), plus noise, hum and DC."""
    n = n or int((np.max(times) + 0.2) * fs_Hz)
    t = np.arange(n) / fs_Hz
    x = np.zeros(n)
    for t0, a in zip(times, amps, strict=True):
        i0 = max(0, int(t0 * fs_Hz) - 1)
        i1 = min(n, i0 + int(0.15 * fs_Hz))
        x[i0:i1] += burst(t[i0:i1], t0, a, **kw)
    if noise:
        x += rng.normal(0.0, noise, n)
    if hum:
        x += hum * (
            np.sin(2 * np.pi * 50 * t)
            + 0.5 * np.sin(2 * np.pi * 150 * t + 1.0)
            + 0.3 * np.sin(2 * np.pi * 250 * t + 2.0)
        )
    return x + dc


def bouncing_signal(
    rng, *, fs_Hz=48000.0, snr_dB=40.0, dyn_dB=35.0, eps=0.9, hum=0.0, dc=0.0, **kw
):
    """A bouncing-ball recording: geometric impact times, amplitudes falling by dyn_dB."""
    times = bouncing_times(eps=eps) + rng.uniform(0, 1 / fs_Hz)
    amps = 0.5 * np.geomspace(1.0, 10 ** (-dyn_dB / 20), times.size)
    noise = amps[-1] / 10 ** (snr_dB / 20)
    x = render(times, amps, fs_Hz=fs_Hz, rng=rng, noise=noise, hum=hum, dc=dc, **kw)
    return x, times, amps


def match(det_s: np.ndarray, true_s: np.ndarray, tol_s: float = 1e-3):
    """Greedy one-to-one matching: (recall, precision, errors of the matched in s)."""
    det_s = np.asarray(det_s)
    used = np.zeros(det_s.size, bool)
    err = []
    for t in true_s:
        if det_s.size == 0:
            break
        j = int(np.argmin(np.abs(det_s - t) + used * 1e9))
        if not used[j] and abs(det_s[j] - t) <= tol_s:
            used[j] = True
            err.append(det_s[j] - t)
    n_ok = len(err)
    return n_ok / len(true_s), (n_ok / det_s.size if det_s.size else 1.0), np.array(err)


# ----------------------------------------------------------------- timing precision


@pytest.mark.parametrize("fs_Hz", [44100.0, 48000.0, 96000.0])
def test_timing_rms_at_40dB_meets_target(fs_Hz, rng):
    """RMS timing error <= 2 us at SNR 40 dB (issue target) after removing the constant
    offset of the reference point; the offset itself is a fraction of a sample."""
    errs = []
    for _ in range(2):
        x, times, _ = bouncing_signal(rng, fs_Hz=fs_Hz, snr_dB=40.0)
        det = onset.detect_impacts(x, fs_Hz=fs_Hz)
        rec, prec, err = match(det["tau_s"].to_numpy(), times)
        assert rec == 1.0 and prec == 1.0
        errs.append(err)
    e = np.concatenate(errs)
    assert np.std(e) <= 2e-6
    assert abs(np.mean(e)) <= 0.2 / fs_Hz


def test_subsample_positions_noise_free():
    """Over 20 sub-sample positions of one burst the pick moves with the onset to 0.1 sample."""
    fs = 44100.0
    t = np.arange(8000) / fs
    picks = []
    for frac in np.linspace(0, 1, 20, endpoint=False):
        t0 = (2000 + frac) / fs
        det = onset.detect_impacts(burst(t, t0, 0.5), fs_Hz=fs)
        assert len(det) == 1
        picks.append(det["tau_s"].iloc[0] - t0)
    picks = np.array(picks) * fs
    assert np.ptp(picks) < 0.1  # samples


def test_no_amplitude_dependent_bias(rng):
    """eps is a ratio of differences: a constant offset cancels, an amplitude-dependent one
    does not. Same onset position, amplitudes over 40 dB, noise-free: identical picks;
    with noise (SNR 40 dB at the weakest) loud and weak impacts agree in the mean."""
    fs = 48000.0
    t = np.arange(12000) / fs
    t0 = (3000 + 0.37) / fs
    clean = [
        onset.detect_impacts(burst(t, t0, a) + 1e-9 * rng.normal(size=t.size), fs_Hz=fs)[
            "tau_s"
        ].iloc[0]
        for a in np.geomspace(0.9, 0.009, 5)
    ]
    assert np.ptp(clean) < 2e-8
    loud, weak = [], []
    for _ in range(30):
        noise = rng.normal(0, 0.009 / 100, t.size)
        loud.append(onset.detect_impacts(burst(t, t0, 0.9) + noise, fs_Hz=fs)["tau_s"].iloc[0])
        weak.append(onset.detect_impacts(burst(t, t0, 0.009) + noise, fs_Hz=fs)["tau_s"].iloc[0])
    # the weak ones scatter by ~0.5 us; their mean agrees with the loud ones to < 0.5 us
    assert abs(np.mean(weak) - np.mean(loud)) < 0.5e-6


def test_tau_err_is_calibrated(rng):
    """tau_err_s (from acoustics.uncertainty, as analyse reports it) is an honest 1-sigma
    at SNR >= 30 dB: normalised errors' RMS in [0.5, 2]. The detector's own tau_err_s is
    only the least-squares noise part (tests/test_uncertainty.py).
    """
    from acoustics.pipeline import detect_with_errors

    z = []
    for snr in (30.0, 35.0, 40.0):
        x, times, _ = bouncing_signal(rng, fs_Hz=48000.0, snr_dB=snr)
        det = detect_with_errors(x, fs_Hz=48000.0)
        _, _, err = match(det["tau_s"].to_numpy(), times)
        assert err.size == times.size
        z.append((err - np.mean(err)) / det["tau_err_s"].to_numpy())
    rms = np.sqrt(np.mean(np.concatenate(z) ** 2))
    assert 0.5 <= rms <= 2.0


def test_smooth_rise_consistent_offset(rng):
    """With a smooth rise the reference point is later (constant offset), but the spread
    over positions and amplitudes stays small."""
    fs = 96000.0
    times = bouncing_times() + 0.3 / fs
    amps = 0.5 * np.geomspace(1, 0.02, times.size)
    x = render(times, amps, fs_Hz=fs, rng=rng, noise=amps[-1] / 100, rise_s=2e-5)
    det = onset.detect_impacts(x, fs_Hz=fs)
    rec, prec, err = match(det["tau_s"].to_numpy(), times)
    assert rec == 1.0 and prec == 1.0
    assert 0 < np.mean(err) < 20e-6
    assert np.std(err) < 2e-6


def contact_train(rng, *, force, Tc_s, f_Hz, T_s, amp, phase, fs_Hz=96000.0, n=30, snr_dB=45.0):
    """Impacts whose contact force ``force(t / Tc)`` (0 <= t <= Tc) drives damped modes
    (``f_Hz``, ``T_s``, ``amp``, ``phase``): the response is the force convolved with the
    modes' impulse responses, evaluated at the sample times (no band limit, as
    benchmarks/stress_gen.py renders a contact). 50 ms apart, random sub-sample
    positions, white noise at ``snr_dB`` below the peak. Returns ``(x, tau_s)``."""
    over = 32  # the convolution integral on a grid 32x finer than the samples
    ds = 1.0 / (fs_Hz * over)
    s = (np.arange(int(Tc_s / ds)) + 0.5) * ds
    F = force(s / Tc_s)
    L = int(0.02 * fs_Hz)
    x = np.zeros(int((n + 1) * 0.05 * fs_Hz))
    tau = np.arange(1, n + 1) * 0.05 + rng.uniform(0, 1 / fs_Hz, n)
    for t0 in tau:
        i0 = int(np.ceil(t0 * fs_Hz))
        v = (np.arange(i0, i0 + L) - t0 * fs_Hz)[:, None] / fs_Hz - s[None, :]
        h = sum(
            a * np.exp(-v / T) * np.sin(2 * np.pi * f * v + p)
            for f, T, a, p in zip(f_Hz, T_s, amp, phase, strict=True)
        )
        x[i0 : i0 + L] += (np.where(v >= 0, h, 0.0) @ F) * ds / Tc_s
    x += np.abs(x).max() * 10 ** (-snr_dB / 20) * rng.standard_normal(x.size)
    return x, tau


def soft_onset_train(rng, *, amp=(0.3, 1.0), snr_dB=45.0):
    """The stress set's soft onset (stress_001025): a 160 us half-sine contact driving a
    384 Hz and a 2.5 kHz mode (amplitudes ``amp``), 30 impacts at 96 kHz."""
    return contact_train(
        rng,
        force=lambda u: np.sin(np.pi * u),
        Tc_s=1.6e-4,
        f_Hz=(384.0, 2514.0),
        T_s=(0.01, 0.01),
        amp=amp,
        phase=(1.0, 4.0),
        snr_dB=snr_dB,
    )


def _picks_and_z(x, tau, fs_Hz):
    from acoustics.pipeline import detect_with_errors

    det = detect_with_errors(x, fs_Hz=fs_Hz)
    t = det["tau_s"].to_numpy()
    j = np.abs(t[:, None] - tau[None, :]).argmin(axis=0)
    off = t[j] - tau
    return off, (off - np.median(off)) / det["tau_err_s"].to_numpy()[j]


def test_soft_onset_is_timed_at_its_first_lobe(rng):
    """A half-sine contact of 160 us driving a 2.5 kHz and a 384 Hz mode (a stress-set
    impact, benchmarks/REPORT.md "Issues 9/10: timing on the stress set"): the first lobe
    of the high-passed onset is a fifth of the peak that follows. The pick is made on that
    first lobe: every impact within 15 us of the recording's median offset (the fit of the
    larger, later lobe put the pick at the zero crossing before it: before the first-lobe
    share was 0.2, 15 of the 60 picks were off by more than 15 us, up to 152 us late), and
    tau_err_s covers the scatter: RMS z in [0.7, 1.6] over 60 picks."""
    offs, zs = [], []
    for k in range(2):
        x, tau = soft_onset_train(np.random.default_rng((7, k)))
        off, z = _picks_and_z(x, tau, 96000.0)
        offs.append(off - np.median(off))
        zs.append(z)
    off, z = np.concatenate(offs), np.concatenate(zs)
    assert np.abs(off).max() < 15e-6
    assert 0.7 < np.sqrt(np.mean(z**2)) < 1.6


@pytest.mark.parametrize("Tc_s", [5e-5, 2e-4])
def test_hertz_onset_constant_offset_and_calibrated_scatter(Tc_s):
    """A Hertz contact (force rising as t^(3/2): sin^(3/2) of the contact time) exciting a
    3 kHz mode emerges slowly: the pick is late by an offset set by the contact time
    (measured 23 us for 50 us, 52 us for 200 us; it cancels in Eq. (2) while the contact
    time stays the same), its scatter about that offset is small and covered by
    tau_err_s: over 60 picks at 45 dB, |z| <= 2 for >= 85 % (0.95 expected; binomial
    sigma 0.03) and RMS z in [0.7, 1.4]."""
    offs, zs = [], []
    for k in range(2):
        x, tau = contact_train(
            np.random.default_rng((11, k)),
            force=lambda u: np.sin(np.pi * u) ** 1.5,
            Tc_s=Tc_s,
            f_Hz=(3000.0,),
            T_s=(0.005,),
            amp=(1.0,),
            phase=(0.0,),
        )
        off, z = _picks_and_z(x, tau, 96000.0)
        offs.append(off)
        zs.append(z)
    off, z = np.concatenate(offs), np.concatenate(zs)
    assert 0.1 * Tc_s < np.median(off) < 0.5 * Tc_s + 15e-6
    assert np.std(off) < 5e-6
    assert np.mean(np.abs(z) <= 2) >= 0.85
    assert 0.7 < np.sqrt(np.mean(z**2)) < 1.4


# ----------------------------------------------------------------- hard cases


@pytest.mark.parametrize("snr_dB", [20.0, 30.0, 60.0])
def test_recall_precision_with_hum_and_dc(snr_dB, rng):
    """Recall and precision 100 % at SNR >= 20 dB with 50 Hz hum (+ harmonics) far above
    the late impacts and a DC offset."""
    x, times, amps = bouncing_signal(rng, snr_dB=snr_dB, hum=0.05, dc=0.1)
    det = onset.detect_impacts(x, fs_Hz=48000.0)
    rec, prec, err = match(det["tau_s"].to_numpy(), times)
    assert (rec, prec) == (1.0, 1.0)
    if snr_dB >= 30:
        assert np.std(err) < 2e-6
    else:  # at 20 dB the weakest impacts (peak = 10 noise RMS) scatter by tens of us
        assert np.median(np.abs(err - np.median(err))) < 3e-6


def test_hum_and_dc_do_not_move_the_picks(rng):
    x, times, _ = bouncing_signal(rng, snr_dB=60.0)
    t = np.arange(x.size) / 48000.0
    hum = 0.05 * np.sin(2 * np.pi * 60 * t) + 0.02 * np.sin(2 * np.pi * 180 * t) + 0.2
    a = onset.detect_impacts(x, fs_Hz=48000.0)["tau_s"].to_numpy()
    b = onset.detect_impacts(x + hum, fs_Hz=48000.0)["tau_s"].to_numpy()
    assert a.size == b.size == times.size
    assert np.max(np.abs(a - b)) < 0.3e-6


def test_impact_in_ring_down_of_previous(rng):
    """A new impact 6 ms after a loud one whose ring-down (T = 10 ms) is still at 55 % of
    the new impact's amplitude: found, with the tail removed by the predictor."""
    fs = 48000.0
    errs = []
    for phase in np.linspace(0, 2 * np.pi, 6, endpoint=False):
        times = np.array([0.1, 0.106]) + 0.41 / fs
        t = np.arange(int(0.3 * fs)) / fs
        x = (
            burst(t, times[0], 0.5, T_s=1e-2)
            + burst(t, times[1], 0.5, T_s=1e-2, phase=phase)
            + rng.normal(0, 0.5e-3, t.size)
        )
        det = onset.detect_impacts(x, fs_Hz=fs)
        rec, prec, err = match(det["tau_s"].to_numpy(), times)
        assert (rec, prec) == (1.0, 1.0), phase
        assert bool(det["tail_removed"].iloc[1])
        errs.append(err[1] - err[0])
    # phase shifts the sinusoid's zero: only phase 0 has an onset at a zero of the burst;
    # the relative timing must still be within a sample
    assert np.max(np.abs(errs)) < 1 / fs


def test_in_tail_timing_same_phase(rng):
    """Overlapping ring-downs with identical waveforms: relative timing to < 2 us."""
    fs = 48000.0
    t = np.arange(int(0.3 * fs)) / fs
    d = []
    for k in range(8):
        t1 = 0.1 + rng.uniform(0, 1 / fs)
        t2 = t1 + 0.008 + rng.uniform(0, 1e-3)
        x = burst(t, t1, 0.5, T_s=6e-3) + burst(t, t2, 0.4, T_s=6e-3)
        x += rng.normal(0, 0.4 / 100 / (1 + k % 2), t.size)
        det = onset.detect_impacts(x, fs_Hz=fs)
        assert len(det) == 2
        d.append((det["tau_s"].iloc[1] - det["tau_s"].iloc[0]) - (t2 - t1))
    assert np.sqrt(np.mean(np.square(d))) < 2e-6


def test_clipped_first_impact(rng):
    """A first impact clipped at 40 % of its peak is found, flagged, and timed."""
    fs = 48000.0
    times = bouncing_times()[:6] + 0.2 / fs
    amps = np.array([2.5, 0.35, 0.3, 0.25, 0.2, 0.18])
    x = render(times, amps, fs_Hz=fs, rng=rng, noise=1e-4)
    x = np.clip(x, -1.0, 1.0)
    det = onset.detect_impacts(x, fs_Hz=fs)
    rec, prec, err = match(det["tau_s"].to_numpy(), times)
    assert (rec, prec) == (1.0, 1.0)
    assert bool(det["clipped"].iloc[0]) and not det["clipped"].iloc[1:].any()
    assert abs(err[0] - np.median(err[1:])) < 5e-6


def _fan(rng, n, fs):
    from scipy import signal

    b, a = signal.butter(2, [200, 6000], btype="band", fs=fs)
    return signal.lfilter(b, a, rng.normal(size=n))


def _speech(n, fs, rng):
    """Speech-like: vowel bursts (f0 150 Hz, 20 harmonics of random phase, formant-like
    weights) with 40 ms attacks and 100 ms decays."""
    t = np.arange(n) / fs
    x = np.zeros(n)
    for ts in (0.3, 0.9, 1.5):
        env = np.clip((t - ts) / 0.04, 0, 1) * np.exp(-np.clip(t - ts - 0.04, 0, None) / 0.1)
        ph = rng.uniform(0, 2 * np.pi, 21)
        x += env * sum(
            np.sin(2 * np.pi * 150 * k * t + ph[k]) / (1 + abs(k * 150 - 700) / 300)
            for k in range(1, 21)
        )
    return x


def _robot(n, fs):
    """A robot arm: motor whine (gliding 800-2400 Hz) with slow amplitude modulation."""
    t = np.arange(n) / fs
    f = 800 + 1600 * (0.5 - 0.5 * np.cos(2 * np.pi * 0.5 * t))
    ph = 2 * np.pi * np.cumsum(f) / fs
    return (0.5 + 0.5 * np.sin(2 * np.pi * 2 * t)) * (np.sin(ph) + 0.3 * np.sin(3 * ph))


@pytest.mark.parametrize("kind", ["fan", "speech", "robot"])
def test_non_impact_sounds(kind, rng):
    """Fan noise, speech-like bursts and a robot arm: no impact on their own (at 60 dB above
    the background), and with a bouncing ball (impacts 20 dB above them) exactly the
    impacts."""
    fs = 48000.0
    x, times, amps = bouncing_signal(rng, snr_dB=60.0)
    n = x.size
    other = {"fan": _fan(rng, n, fs), "speech": _speech(n, fs, rng), "robot": _robot(n, fs)}[kind]
    other *= amps[-1] / 10 / np.max(np.abs(other))  # peak 20 dB below the weakest impact
    background = rng.normal(0, amps[-1] / 1000, n)  # the 60 dB noise of the recording
    alone = onset.detect_impacts(other * 10 + background, fs_Hz=fs)
    # a vowel may start abruptly enough to trigger (at most once per vowel); it never makes
    # a bouncing sequence (no eps)
    assert len(alone) <= (3 if kind == "speech" else 0)
    tab, _ = analyse_signal(other * 10 + background, fs_Hz=fs)
    assert tab["eps"].isna().all()
    det = onset.detect_impacts(x + other, fs_Hz=fs)
    rec, prec, _ = match(det["tau_s"].to_numpy(), times)
    assert (rec, prec) == (1.0, 1.0)


def test_impulse_train():
    """Unit impulses at known samples: found, at one constant offset (an impulse's onset is
    anywhere in the sample before it), within 1.5 samples."""
    fs = 44100.0
    x = np.zeros(int(2 * fs))
    idx = np.array([4410, 15000, 30001, 52000, 70003])
    x[idx] = 1.0
    det = onset.detect_impacts(x, fs_Hz=fs)
    assert len(det) == idx.size
    off = det["tau_s"].to_numpy() * fs - idx
    assert np.ptp(off) < 1e-6
    assert abs(off[0]) <= 1.5


def test_threshold_method_fast_and_consistent(rng):
    """The fast method finds the same impacts; its reference point (half rise) is a
    constant offset later, with a spread of a few us."""
    x, times, _ = bouncing_signal(rng, snr_dB=40.0)
    det = onset.detect_impacts(x, fs_Hz=48000.0, method="threshold")
    rec, prec, err = match(det["tau_s"].to_numpy(), times)
    assert (rec, prec) == (1.0, 1.0)
    assert 0 < np.mean(err) < 1 / 48000.0
    assert np.std(err) < 10e-6


def test_xcorr_relative_timing(rng):
    """method="xcorr": identical waveforms at random sub-sample positions and amplitudes
    over 30 dB are timed relative to the template to < 1 us RMS (SNR 40 dB at the weakest),
    with one constant offset (the template's own "aic" pick)."""
    fs = 44100.0
    x, times, _ = bouncing_signal(rng, fs_Hz=fs, snr_dB=40.0, dyn_dB=30.0)
    det = onset.detect_impacts(x, fs_Hz=fs, method="xcorr")
    rec, prec, err = match(det["tau_s"].to_numpy(), times)
    assert (rec, prec) == (1.0, 1.0)
    assert det["xcorr_skipped"].sum() <= 2  # in the tail of the previous: aic + offset
    assert np.std(err) < 1e-6 and abs(np.mean(err)) < 0.2 / fs


# ----------------------------------------------------------------- kernels vs references


def _aic_naive(y, lo, hi):
    n = hi - lo
    best, arg = np.inf, None
    for k in range(2, n - 2):
        a, b = y[lo : lo + k], y[lo + k : hi]
        v = k * np.log(max(np.var(a), 1e-300)) + (n - k - 1) * np.log(max(np.var(b), 1e-300))
        if v < best:
            best, arg = v, lo + k
    return arg


def test_aic_kernel_matches_naive(rng):
    y = np.concatenate([rng.normal(0, 0.1, 137), rng.normal(0, 1.0, 90)])
    assert onset._aic_kernel(y, 5, 220) == _aic_naive(y, 5, 220)


def test_levinson_matches_toeplitz_solve(rng):
    x = np.cumsum(rng.normal(size=400)) * 0.01 + rng.normal(size=400)
    p = 8
    r = np.array([x[: x.size - k] @ x[k:] for k in range(p + 1)])
    a, err = onset._levinson(r, p)
    ref = linalg.solve_toeplitz(r[:p], r[1 : p + 1])
    np.testing.assert_allclose(a[1:], ref, rtol=1e-9, atol=1e-12)
    assert err == pytest.approx(r[0] - ref @ r[1 : p + 1], rel=1e-9)


# ----------------------------------------------------------------- input handling


def test_silence_and_empty_give_empty_tables():
    for x in (np.zeros(48000), np.zeros(0), np.full(48000, 0.3)):
        det = onset.detect_impacts(x, fs_Hz=48000.0)
        assert isinstance(det, pd.DataFrame) and len(det) == 0
        assert {"tau_s", "tau_err_s", "amplitude"} <= set(det.columns)


@pytest.mark.parametrize(
    "x, kw, err",
    [
        (np.zeros(1000), {}, None),
        (np.array([0.0, np.nan, 0.0]), {}, AudioError),
        (np.array([0.0, np.inf, 0.0]), {}, AudioError),
        (np.zeros((10, 2)), {}, ParameterError),
        (np.zeros(1000), {"method": "magic"}, ParameterError),
        (np.zeros(1000), {"fs_Hz": -1.0}, ParameterError),
        (np.zeros(1000), {"fs_Hz": np.nan}, ParameterError),
        (np.zeros(1000), {"ratio_min": 0.5}, ParameterError),
        (np.zeros(1000), {"highpass_Hz": 30000.0}, ParameterError),
        (np.zeros(1000), {"no_such_option": 1}, ParameterError),
    ],
)
def test_bad_inputs(x, kw, err):
    kw = {"fs_Hz": 48000.0, **kw}
    if err is None:
        assert len(onset.detect_impacts(x, **kw)) == 0
    else:
        with pytest.raises(err):
            onset.detect_impacts(x, **kw)
