"""The independent stress generator of the detection benchmark (benchmarks/stress_gen.py)."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from benchmarks.stress_gen import (
    G_MPS2,
    SNR_WINDOW_S,
    describe,
    make_stress_recording,
    read_stress_file,
    write_recording,
    write_stress_set,
)

# a clean signal: no noise (10^(-1e6/20) underflows to exactly 0), no hum, no reverb,
# no distractors, no clipping, no double contacts, float samples
CLEAN = dict(
    noise_dB=1e6,
    hum=False,
    reverb=False,
    n_distractors=0,
    clip=False,
    double_prob=0.0,
    subtype="FLOAT",
    container="WAV",
    n_channels=1,
)


def test_deterministic_given_seed():
    a = make_stress_recording(7, fs_Hz=8000)
    b = make_stress_recording(7, fs_Hz=8000)
    c = make_stress_recording(8, fs_Hz=8000)
    assert np.array_equal(a.x, b.x)
    assert a.truth.equals(b.truth) and a.distractors.equals(b.distractors)
    assert a.params == b.params
    assert a.x.shape != c.x.shape or not np.array_equal(a.x, c.x)


@pytest.mark.parametrize("seed", [1, 2, 11])
def test_truth_is_eq2_of_true_times(seed):
    tr = make_stress_recording(seed, fs_Hz=8000).truth
    for _, d in tr.groupby("drop"):
        t = d["tau_s"].to_numpy()
        dt = np.diff(t)
        assert np.all(dt > 0) and list(d["i"]) == list(range(1, len(d) + 1))
        np.testing.assert_allclose(d["eps"].to_numpy()[1:-1], dt[1:] / dt[:-1], rtol=1e-12)
        assert np.isnan(d["eps"].iloc[0]) and np.isnan(d["eps"].iloc[-1])
        np.testing.assert_allclose(d["V_mps"].to_numpy()[1:], 0.5 * G_MPS2 * dt, rtol=1e-12)
        # drag-free flights: Eq. (2) recovers the simulated speeds and CORs exactly
        V = d["V_true_mps"].to_numpy()
        np.testing.assert_allclose(d["V_mps"].to_numpy()[1:], V[1:], rtol=1e-9)
        np.testing.assert_allclose(d["eps"].to_numpy()[1:-1], V[2:] / V[1:-1], rtol=1e-9)
        assert dt[-1] >= 5e-3  # drops end at flights of 5-15 ms


@pytest.mark.parametrize("frac", [0.0, 0.13, 0.5, 0.87])
def test_onset_exact_at_sub_sample_level(frac):
    fs = 48000.0
    rec = make_stress_recording(
        5, fs_Hz=fs, n_modes=1, onset_shape="step", n_drops=1, lead_s=(9600 + frac) / fs, **CLEAN
    )
    p, x = rec.params, rec.x
    tau = rec.truth["tau_s"].iloc[0]
    n0 = int(np.ceil(tau * fs))
    assert n0 == 9600 + (frac > 0)
    assert np.all(x[:n0] == 0.0) and x[n0] != 0.0
    # the first impact is K exp(-u/T) sin(2 pi f u + phi), u = n/fs - tau exactly
    n = np.arange(n0, n0 + 40)
    u = n / fs - tau
    f, T, ph = p["mode_f_Hz"][0], p["mode_T_s"][0], p["mode_phase"][0]
    model = np.exp(-u / T) * np.sin(2 * np.pi * f * u + ph)
    k = x[n] / model
    assert np.ptp(k) / abs(k[0]) < 1e-6  # float32 samples: 6e-8 relative rounding
    # a shift of the model by 0.01 sample would fail this test
    u2 = u + 0.01 / fs
    k2 = x[n] / (np.exp(-u2 / T) * np.sin(2 * np.pi * f * u2 + ph))
    assert np.ptp(k2) / abs(k2[0]) > 1e-4


def test_hertz_onset_is_smooth_and_causal():
    fs = 96000.0
    rec = make_stress_recording(4, fs_Hz=fs, onset_shape="hertz", Tc0_s=4e-4, **CLEAN)
    for tau in rec.truth["tau_s"].to_numpy()[:1]:
        n0 = int(np.ceil(tau * fs))
        assert np.all(rec.x[:n0] == 0.0) and rec.x[n0] != 0.0
        # the force rises from 0: the first sample is far below the peak of the impact
        assert abs(rec.x[n0]) < 1e-2 * np.abs(rec.x[n0 : n0 + 200]).max()


def test_local_snr_definition():
    fs = 48000.0
    over = {**CLEAN, "noise_dB": 30.0, "noise_kind": "white"}
    rec = make_stress_recording(3, fs_Hz=fs, n_drops=1, **over)
    tr, x = rec.truth, rec.x
    nb = int(round(SNR_WINDOW_S * fs))
    for j in range(len(tr)):
        tau = tr["tau_s"].iloc[j]
        n0 = int(np.ceil(tau * fs))
        rms = np.sqrt(np.mean(x[n0 - nb : n0] ** 2))
        assert tr["local_snr_dB"].iloc[j] == pytest.approx(
            20 * np.log10(tr["amplitude"].iloc[j] / rms), abs=1e-9
        )
    # the first impact of a drop has only noise before it: its background is the noise RMS
    # (240 samples: RMS within ~15 %)
    first = tr.iloc[0]
    snr_noise = 20 * np.log10(first["amplitude"] / rec.params["noise_rms"])
    assert first["local_snr_dB"] == pytest.approx(snr_noise, abs=1.2)
    # late impacts sit in the ring-down of earlier ones: background above the noise
    late = tr.iloc[-5:]
    snr_noise_late = 20 * np.log10(late["amplitude"] / rec.params["noise_rms"])
    assert np.all(late["local_snr_dB"] < snr_noise_late)


def test_level_scales_the_samples_only():
    a = make_stress_recording(9, fs_Hz=8000, subtype="FLOAT", container="WAV", level=1.0)
    b = make_stress_recording(9, fs_Hz=8000, subtype="FLOAT", container="WAV", level=1e-6)
    assert np.abs(a.x).max() == pytest.approx(1.0, rel=1e-7)
    # the same float64 signal, each scaled and rounded to float32 (the file's samples)
    np.testing.assert_allclose(b.x, 1e-6 * a.x, rtol=1.2e-7, atol=0)
    np.testing.assert_array_equal(a.truth["tau_s"], b.truth["tau_s"])
    np.testing.assert_allclose(a.truth["local_snr_dB"], b.truth["local_snr_dB"], atol=1e-5)
    np.testing.assert_allclose(b.truth["amplitude"], 1e-6 * a.truth["amplitude"], rtol=1e-12)


@pytest.mark.parametrize(
    "fs, subtype, container",
    [
        (8000, "PCM_U8", "WAV"),
        (44100, "PCM_16", "FLAC"),
        (44100, "PCM_24", "WAV"),
        (44100, "FLOAT", "WAV"),
    ],
)
def test_written_file_reads_back_exactly(tmp_path, fs, subtype, container):
    rec = make_stress_recording(
        2, fs_Hz=fs, subtype=subtype, container=container, n_drops=1, clip=True
    )
    path = write_recording(rec, tmp_path / ("r.flac" if container == "FLAC" else "r.wav"))
    y, fs_read = sf.read(path, dtype="float64")
    assert fs_read == fs and sf.info(path).subtype == subtype
    np.testing.assert_array_equal(y, rec.x)
    truth, dist, params = read_stress_file(path)
    np.testing.assert_allclose(truth["tau_s"], rec.truth["tau_s"], rtol=1e-9)
    assert params["subtype"] == subtype and len(dist) == len(rec.distractors)
    assert rec.truth["clipped"].any()


def test_stress_set_and_describe(tmp_path, capsys):
    paths = write_stress_set(tmp_path, 2, seed=1, fs_Hz=8000)
    assert [p.name for p in paths] == ["stress_001000.wav", "stress_001001.wav"]
    df = describe(tmp_path)
    assert len(df) == 2 and "local SNR of impacts" in capsys.readouterr().out


def test_bad_override_is_an_error():
    with pytest.raises(ValueError, match="unknown stress_gen override"):
        make_stress_recording(1, fs=8000)
