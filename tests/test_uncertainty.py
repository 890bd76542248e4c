"""acoustics.uncertainty: the timing error of each pick, measured around it.

Hand-built impacts (damped sinusoids starting with a jump, as the stress generator's
"step" onsets, or with a kink, evaluated at the exact sample times: no band limit) at
known sub-sample arrival times: the normalised errors of the picks about their mean
offset, against stated bounds; a faint impact gets a larger error; the bootstrap is
reproducible and independent of where the recording is cut into blocks.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import signal

from acoustics import onset, uncertainty
from acoustics.pipeline import analyse_signal, detect_with_errors
from bouncelab.errors import ParameterError

FS = 48000.0


def click_train(
    rng, *, n=40, amp=0.5, noise=1e-3, f_Hz=3000.0, T_s=0.004, gap_s=0.05, phase=np.pi / 3
):
    """``n`` damped sinusoids at random sub-sample times; returns (x, true times)."""
    t = np.arange(int((n + 1) * gap_s * FS)) / FS
    tau = (np.arange(1, n + 1) * gap_s + rng.uniform(0, 1 / FS, n)).astype(float)
    x = noise * rng.standard_normal(t.size)
    for t0 in tau:
        u = t - t0
        on = u >= 0
        x[on] += amp * np.exp(-u[on] / T_s) * np.sin(2 * np.pi * f_Hz * u[on] + phase)
    return x, tau


def band_limited_train(rng, *, n=40, phase=0.0, up=8, noise=1e-3):
    """The damped sinusoids of :func:`click_train` rendered at ``up`` x the rate and
    decimated through a linear-phase anti-alias filter (cut-off 0.45 fs): an ADC's onset."""
    fs = FS * up
    t = np.arange(int((n + 1) * 0.05 * fs)) / fs
    tau = np.arange(1, n + 1) * 0.05 + rng.uniform(0, 1 / FS, n)
    x = np.zeros(t.size)
    for t0 in tau:
        u = t - t0
        on = u >= 0
        x[on] += 0.5 * np.exp(-u[on] / 0.004) * np.sin(2 * np.pi * 3000.0 * u[on] + phase)
    h = signal.firwin(32 * up + 1, 0.9 / up)  # delay 16 up samples, removed below
    y = np.convolve(x, h)[16 * up : 16 * up + x.size : up]
    return y + noise * rng.standard_normal(y.size), tau


def _z(x, tau, **kw):
    det = onset.detect_impacts(x, fs_Hz=FS)
    t = det["tau_s"].to_numpy()
    j = np.abs(t[:, None] - tau[None, :]).argmin(axis=0)
    off = t[j] - tau
    err = uncertainty.pick_uncertainty(x, fs_Hz=FS, tau_s=t, **kw)["tau_err_s"].to_numpy()[j]
    return (off - off.mean()) / err, err


def test_jump_onsets_are_calibrated_with_the_causal_model(rng):
    """40 unfiltered jump onsets at random sub-sample times, SNR 54 dB, ``interp="causal"``
    (the onset model for a signal with no band limit): RMS of normalised errors within
    0.7-1.35 (measured 0.81-0.89 at three seeds; the RMS of 40 unit normals lies in
    0.78-1.22 at 99 %). The default sinc model under-states them 2.6-2.9x: a band-limited
    interpolation smooths the jump (README, "Uncertainties")."""
    x, tau = click_train(rng)
    z, err = _z(x, tau, interp="causal")
    assert z.size == 40
    rms = float(np.sqrt(np.mean(z**2)))
    assert 0.7 < rms < 1.35, f"RMS normalised error {rms:.2f}"
    assert np.mean(np.abs(z) <= 2) >= 0.9


def test_default_errors_do_not_understate_kink_onsets(rng):
    """The same impacts starting with a kink (phase 0): the default sinc model is
    conservative there, RMS of normalised errors 0.35-0.46 at three seeds (bounded here
    in 0.25-1.1), and the causal model under-states them (RMS ~2): the two models bracket
    unfiltered onsets; a real recording is band-limited, where the sinc model is exact."""
    x, tau = click_train(rng, phase=0.0)
    z, _ = _z(x, tau)
    rms = float(np.sqrt(np.mean(z**2)))
    assert 0.25 < rms < 1.1, f"RMS normalised error {rms:.2f}"
    z_c, _ = _z(x, tau, interp="causal")
    assert np.sqrt(np.mean(z_c**2)) > rms


def test_auto_model_follows_the_onset(rng):
    """``interp="auto"`` weights the two onset models by how well each reproduces the
    recorded onset (two half-sample delays against the exact one-sample shift): on
    unfiltered jumps it is calibrated like the causal model (RMS z 0.82-0.89 at three
    seeds, sinc 2.6-2.9), on band-limited kinks it follows the sinc model (RMS z
    0.82-0.94, causal 1.3-1.7)."""
    x, tau = click_train(rng)
    z, _ = _z(x, tau, interp="auto")
    assert 0.7 < np.sqrt(np.mean(z**2)) < 1.35
    x, tau = band_limited_train(rng)
    z_a, _ = _z(x, tau, interp="auto")
    z_s, _ = _z(x, tau, interp="sinc")
    z_c, _ = _z(x, tau, interp="causal")
    rms = [float(np.sqrt(np.mean(z**2))) for z in (z_a, z_s, z_c)]
    assert abs(rms[0] / rms[1] - 1) < 0.15 and rms[2] > 1.2 * rms[1], rms


def test_shape_bias_adds_only_the_unexplained_disagreement():
    """The half-height crossing minus the pick, about its recording median: only the
    part beyond the pick's own error (``r^2 / 2 - err^2``) is added."""
    d = np.array([5.0, 5.2, 4.9, 5.1, 25.0]) * 1e-6  # one impact's waveform 20 µs apart
    t = pd.DataFrame({"tau_err_s": np.full(5, 1e-6), "tau_alt_half_s": d})
    out = uncertainty.with_shape_bias(t)
    assert "tau_alt_half_s" not in out
    np.testing.assert_allclose(out["tau_err_s"].iloc[:4], 1e-6)
    np.testing.assert_allclose(out["tau_err_s"].iloc[4], np.sqrt(0.5) * 19.9e-6, rtol=1e-12)


def _lobe_z(amp, snr_dB, lobe_error):
    """Two trains of 30 soft onsets (a 160 µs half-sine contact driving a 384 Hz and a
    2.5 kHz mode, test_onset's stress-set impact, at 96 kHz), picked with the error
    stage and the recording-level shape bias; returns (pick - truth about the median,
    z)."""
    from test_onset import soft_onset_train

    offs, errs = [], []
    for k in range(2):
        x, tau = soft_onset_train(np.random.default_rng((7, k)), amp=amp, snr_dB=snr_dB)
        det = detect_with_errors(x, fs_Hz=96000.0, lobe_error=lobe_error)
        det = uncertainty.with_shape_bias(det)
        t = det["tau_s"].to_numpy()
        j = np.abs(t[:, None] - tau[None, :]).argmin(axis=0)
        off = t[j] - tau
        offs.append(off - np.median(off))
        errs.append(det["tau_err_s"].to_numpy()[j])
    off, err = np.concatenate(offs), np.concatenate(errs)
    return off, off / err


def test_lobe_choice_covers_a_soft_onset_that_slips_a_lobe():
    """The 384 Hz mode at 0.4 of the 2.5 kHz one puts the onset's first lobe near the
    picker's first-lobe share, so at 35 dB the noise makes the pick skip it on some
    impacts: 13 of the 60 picks a lobe (~130 µs) late, which the sub-sample and noise
    terms do not see (RMS z 16.7, ±2σ 0.77). The lobe-choice definition (the picker's
    window moved half a fit window earlier) disagrees with those picks beyond the
    recording's usual disagreement: with it, measured ±1σ / ±2σ / RMS z 0.80 / 0.98 /
    0.88; asserted ±2σ >= 0.9 (0.95 expected, binomial sigma 0.03) and RMS z in
    [0.7, 1.4]. (On main, without the term, this test fails.)"""
    off, z0 = _lobe_z((0.4, 1.0), 35.0, False)
    assert np.sum(np.abs(off) > 50e-6) >= 5  # the slips this test is about
    assert np.sqrt(np.mean(z0**2)) > 5.0
    _, z = _lobe_z((0.4, 1.0), 35.0, True)
    assert np.mean(np.abs(z) <= 2) >= 0.9
    assert 0.7 <= np.sqrt(np.mean(z**2)) <= 1.4


def test_lobe_choice_leaves_a_consistent_soft_onset_alone():
    """At 0.3 of the 2.5 kHz mode every pick takes the same lobe (none more than 50 µs
    from the median): the lobe-choice definition may sit elsewhere, but by about the same
    amount on every impact, so almost nothing is added (measured: 1 of the 60 errors
    changed, by 16 %; RMS z 1.018 both)."""
    off, z0 = _lobe_z((0.3, 1.0), 35.0, False)
    assert np.abs(off).max() < 50e-6
    _, z = _lobe_z((0.3, 1.0), 35.0, True)
    assert np.mean(z != z0) <= 0.05
    assert np.sqrt(np.mean(z**2)) >= 0.97 * np.sqrt(np.mean(z0**2))


def test_lobe_choice_column():
    """``tau_alt_lobe_s`` is measured with ``lobe_error`` and NaN without (the default);
    a sharp onset's lobe choice does not depend on where the window starts (0)."""
    x, tau = click_train(np.random.default_rng(3), n=10)
    on = uncertainty.pick_uncertainty(x, fs_Hz=FS, tau_s=tau, lobe_error=True)
    off = uncertainty.pick_uncertainty(x, fs_Hz=FS, tau_s=tau)
    assert np.isnan(off["tau_alt_lobe_s"]).all()
    np.testing.assert_allclose(on["tau_alt_lobe_s"], 0.0, atol=1e-9)
    pd.testing.assert_series_equal(on["tau_err_s"], off["tau_err_s"])


def precursor_train(rng, *, n=40, noise=1e-4, gap_s=0.05):
    """Impacts whose weak first arrival (an 11 kHz oscillation at 5 % of the peak, from
    the true time) precedes the main lobe (the 3 kHz damped sinusoid) by a lag that
    changes from one impact to the next (100-250 µs, as the synthetic ``modal`` field)."""
    t = np.arange(int((n + 1) * gap_s * FS)) / FS
    tau = np.arange(1, n + 1) * gap_s + rng.uniform(0, 1 / FS, n)
    lag = rng.uniform(100e-6, 250e-6, n)
    x = noise * rng.standard_normal(t.size)
    for t0, dl in zip(tau, lag, strict=True):
        u = t - t0
        on = (u >= 0) & (u < dl)
        x[on] += 0.025 * np.sin(2 * np.pi * 11000.0 * u[on])
        v = u - dl
        on = v >= 0
        x[on] += 0.5 * np.exp(-v[on] / 0.004) * np.sin(2 * np.pi * 3000.0 * v[on] + np.pi / 3)
    return x, tau


def test_precursor_before_the_fitted_onset_enters_the_error(rng):
    """The fit picks the main lobe, whose lag behind the arrival moves per impact (std
    ~43 µs), far beyond the sub-sample error (~5 µs); the AIC change point sees the
    precursor, and its disagreement makes the error cover the scatter; on sharp onsets
    without a precursor the test does not fire and nothing is added."""
    x, tau = precursor_train(rng)
    det = onset.detect_impacts(x, fs_Hz=FS)
    t = det["tau_s"].to_numpy()
    assert t.size == tau.size
    assert np.isnan(uncertainty.pick_uncertainty(x, fs_Hz=FS, tau_s=t)["tau_alt_aic_s"]).all()
    u = uncertainty.pick_uncertainty(x, fs_Hz=FS, tau_s=t, precursor_error=True)
    # the precursor is seen (where it is not, the fit itself picked the precursor or the
    # test missed it: a pick without the term, which can leave a large z)
    assert np.isfinite(u["tau_alt_aic_s"]).mean() > 0.8
    err = uncertainty.with_shape_bias(u)["tau_err_s"].to_numpy()
    off = t - tau
    z0 = (off - np.median(off)) / u["tau_err_s"].to_numpy()
    z = (off - np.median(off)) / err
    assert np.sqrt(np.mean(z0**2)) > 4 and np.mean(np.abs(z0) <= 2) < 0.5  # without it
    assert np.mean(np.abs(z) <= 2) > 0.85
    assert 0.5 < np.median(np.abs(z)) < 1.2  # 0.67 for a normal z
    # sharp onsets (the click train, no precursor): the test fires on few picks
    x, _ = click_train(rng, noise=1e-4)
    t = onset.detect_impacts(x, fs_Hz=FS)["tau_s"].to_numpy()
    u = uncertainty.pick_uncertainty(x, fs_Hz=FS, tau_s=t, precursor_error=True)
    assert np.isfinite(u["tau_alt_aic_s"]).mean() < 0.1


def test_faint_impact_gets_a_larger_error(rng):
    """The same impacts 30 dB weaker in the same noise: a ~30x larger noise part (the
    sub-sample shape part, ~6 µs for these jumps at 48 kHz, does not depend on the level)."""
    loud, tau = click_train(np.random.default_rng(0), n=10, noise=0.0)
    noise = 1e-3 * rng.standard_normal(loud.size)
    err = []
    for x in (loud + noise, 10**-1.5 * loud + noise):
        det = onset.detect_impacts(x, fs_Hz=FS)
        assert len(det) == 10
        err.append(uncertainty.pick_uncertainty(x, fs_Hz=FS, tau_s=det["tau_s"].to_numpy()))
    ratio = np.median(err[1]["tau_err_noise_s"]) / np.median(err[0]["tau_err_noise_s"])
    assert 15 < ratio < 60, ratio
    for e in err:  # the total holds the noise part and the noise-induced bias
        both = np.hypot(e["tau_err_noise_s"], e["tau_err_noise_bias_s"])
        assert np.all(e["tau_err_s"] >= both * (1 - 1e-12))
    # the noise-induced bias (the move when the noise power is doubled) grows with the
    # noise: the faint picks' median is larger
    assert np.median(err[1]["tau_err_noise_bias_s"]) > np.median(err[0]["tau_err_noise_bias_s"])


def test_repick_reproduces_the_pick_and_bootstrap_is_reproducible(rng):
    x, tau = click_train(rng, n=8)
    det = onset.detect_impacts(x, fs_Hz=FS)
    t = det["tau_s"].to_numpy()
    u = uncertainty.pick_uncertainty(x, fs_Hz=FS, tau_s=t)
    # the mean of the shifted re-picks is the pick, within its shape error
    assert np.all(np.abs(u["tau_shift_mean_s"] - t) < 2 * u["tau_err_shape_s"] + 1e-7)
    a = uncertainty.pick_uncertainty(x, fs_Hz=FS, tau_s=t, error_method="bootstrap", n_boot=30)
    b = uncertainty.pick_uncertainty(x, fs_Hz=FS, tau_s=t, error_method="bootstrap", n_boot=30)
    np.testing.assert_array_equal(a["tau_err_s"], b["tau_err_s"])
    # the same picks seen from a block that starts later: identical errors
    k0 = 1200  # 25 ms: the first pick (50 ms) and its 9 ms window lie in the block
    c = uncertainty.pick_uncertainty(
        x[k0:], fs_Hz=FS, tau_s=t - k0 / FS, error_method="bootstrap", n_boot=30, origin=k0
    )
    np.testing.assert_allclose(c["tau_err_s"], a["tau_err_s"], rtol=1e-9, atol=1e-15)
    # the bootstrap and the deterministic estimate agree to a factor of two
    ratio = a["tau_err_s"].to_numpy() / u["tau_err_s"].to_numpy()
    assert np.all((ratio > 0.5) & (ratio < 2.0))


def test_pipeline_uses_the_stage_and_reports_it(rng):
    x, _ = click_train(rng, n=12, gap_s=0.06)
    tab, summ = analyse_signal(x, fs_Hz=FS)
    imp = uncertainty.with_shape_bias(detect_with_errors(x, fs_Hz=FS))
    assert summ["tau_err"]["error_method"] == "shift"
    np.testing.assert_allclose(np.sort(tab["tau_err_s"]), np.sort(imp["tau_err_s"]))
    assert np.all(tab["tau_err_s"] > 0)


@pytest.mark.parametrize(
    "kw, msg",
    [
        ({}, None),
        ({"method": "xcorr"}, "pickers"),
        ({"error_method": "jackknife"}, "error method"),
        ({"n_shift": 1}, ">= 2"),
        ({"error_method": "bootstrap", "n_boot": 1}, ">= 2"),
        ({"interp": "linear"}, "interp"),
    ],
)
def test_bad_options_are_named(rng, kw, msg):
    x, tau = click_train(rng, n=2)
    if msg is None:
        assert len(uncertainty.pick_uncertainty(x, fs_Hz=FS, tau_s=tau, **kw)) == 2
    else:
        with pytest.raises(ParameterError, match=msg):
            uncertainty.pick_uncertainty(x, fs_Hz=FS, tau_s=tau, **kw)


@pytest.mark.parametrize("name", ["precursor_error", "lobe_error"])
def test_error_switches_must_be_bools(rng, name):
    x, _ = click_train(rng, n=2)
    with pytest.raises(ParameterError, match=name):
        analyse_signal(x, fs_Hz=FS, **{name: "yes"})


def test_no_picks_is_an_empty_table():
    out = uncertainty.pick_uncertainty(np.zeros(1000), fs_Hz=FS, tau_s=np.zeros(0))
    assert len(out) == 0 and "tau_err_s" in out


def test_errors_of_scattered_picks_in_one_call_equal_one_call_per_pick(rng):
    # with_pick_uncertainty_read (the guided picks, one call) against one
    # with_pick_uncertainty per pick on its own block: the same numbers, bit for bit
    fs = 48000.0
    n = int(1.0 * fs)
    t = np.arange(n) / fs
    x = 1e-3 * rng.standard_normal(n)
    taus = np.array([0.004, 0.2, 0.41, 0.6, 0.9985]) + rng.uniform(0, 1 / fs, 5)
    for t0 in taus:
        u = np.clip(t - t0, 0, None)
        x += np.exp(-u / 0.01) * np.sin(2 * np.pi * 3000 * u) * (t > t0)
    imp = pd.DataFrame(
        {"tau_s": taus, "amplitude": 1.0, "snr_dB": 55.0, "clipped": [False, True] + [False] * 3}
    )
    lo = np.maximum(0, np.floor((taus - 0.05) * fs)).astype(np.int64)
    hi = np.minimum(n, np.ceil((taus + 0.01) * fs)).astype(np.int64)
    before = np.r_[np.nan, taus[:-1]]
    st = onset.DetectorSettings()
    one = uncertainty.with_pick_uncertainty_read(
        imp, lambda a, b: x[a:b], fs_Hz=fs, bounds=(lo, hi), before_s=before, settings=st
    )
    for j in range(taus.size):
        ref = uncertainty.with_pick_uncertainty(
            imp.iloc[[j]],
            x[lo[j] : hi[j]],
            fs_Hz=fs,
            settings=st,
            start=int(lo[j]),
            before_s=None if j == 0 else taus[j - 1],
        )
        for c in ("tau_err_s", *uncertainty.ALT_COLUMNS):
            a, b = one[c].iloc[j], ref[c].iloc[0]
            assert a == b or (np.isnan(a) and np.isnan(b)), (j, c)
