"""Reading recordings: formats, channels, bad files, block-wise processing."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf
from test_onset import bouncing_signal, burst, match

from acoustics import io
from acoustics.pipeline import analyse_recording, analyse_signal
from bouncelab.errors import AudioError, ParameterError

FS = 48000


def _write(path, x, fs=FS, subtype="PCM_24", fmt=None):
    sf.write(str(path), x, fs, subtype=subtype, format=fmt)
    return path


@pytest.mark.parametrize(
    "name, subtype, fmt, tol",
    [
        ("a.wav", "PCM_16", None, 2**-15),
        ("a.wav", "PCM_24", None, 2**-23),
        ("a.wav", "PCM_32", None, 2**-31),
        ("a.wav", "FLOAT", None, 1e-7),
        ("a.wav", "DOUBLE", None, 1e-15),
        ("a.flac", "PCM_16", "FLAC", 2**-15),
        ("a.flac", "PCM_24", "FLAC", 2**-23),
        ("a.ogg", "VORBIS", "OGG", None),
    ],
)
def test_formats_round_trip_and_detect(tmp_path, rng, name, subtype, fmt, tol):
    x, times, _ = bouncing_signal(rng, fs_Hz=FS, snr_dB=50.0)
    x = 0.9 * x / np.max(np.abs(x))
    p = _write(tmp_path / name, x, subtype=subtype, fmt=fmt)
    rec = io.read_recording(p)
    assert rec.fs_Hz == FS and rec.n_channels == 1 and rec.samples.dtype == np.float64
    assert rec.subtype == subtype
    if tol is not None:
        assert np.max(np.abs(rec.samples - x)) <= tol
    tab, summ = analyse_recording(p)
    rec_, prec, err = match(tab["tau_s"].to_numpy(), times)
    if tol is not None:  # lossless: everything, to the microsecond
        assert (rec_, prec) == (1.0, 1.0)
        assert np.std(err) < 3e-6
        assert summ["n_impacts"] == times.size
    else:  # lossy Vorbis buries the impacts 30 dB down in its quantisation noise
        loud = times[:12]
        assert match(tab["tau_s"].to_numpy(), loud)[0] == 1.0 and prec >= 0.9
    assert summ["fs_Hz"] == FS


@pytest.mark.parametrize("fs", [8000, 11025, 192000])
def test_sample_rates(tmp_path, rng, fs):
    t = np.arange(int(1.5 * fs)) / fs
    times = np.array([0.2, 0.5, 0.75, 0.95, 1.1]) + 0.3 / fs
    x = sum(burst(t, t0, 0.4, f_Hz=min(3000.0, 0.15 * fs)) for t0 in times)
    x += rng.normal(0, 1e-4, t.size)
    p = _write(tmp_path / "r.wav", x, fs=fs)
    tab, summ = analyse_recording(p)
    rec_, prec, err = match(tab["tau_s"].to_numpy(), times, tol_s=2e-3)
    assert (rec_, prec) == (1.0, 1.0)
    assert np.max(np.abs(err - np.mean(err))) < 0.3 / fs


def test_low_sample_rate_rejected(tmp_path):
    p = _write(tmp_path / "r.wav", np.zeros(4000), fs=4000)
    with pytest.raises(AudioError, match="8000 Hz"):
        io.read_recording(p)


def test_multichannel_default_is_most_impulsive(tmp_path, rng):
    x, times, _ = bouncing_signal(rng, fs_Hz=FS, snr_dB=50.0)
    noise = rng.normal(0, 0.05, x.size)  # channel 0: loud noise (a fan on a microphone)
    hum = 0.3 * np.sin(2 * np.pi * 50 * np.arange(x.size) / FS)
    data = np.stack([noise, x, hum], axis=1)
    p = _write(tmp_path / "m.wav", data)
    assert io.select_channel(p) == 1
    rec = io.read_recording(p)
    assert rec.channel == 1 and rec.n_channels == 3
    assert io.read_recording(p, channel=2).channel == 2
    tab, summ = analyse_recording(p)
    assert summ["channel"] == 1 and summ["n_channels"] == 3
    assert match(tab["tau_s"].to_numpy(), times)[:2] == (1.0, 1.0)


@pytest.mark.parametrize(
    "channel, err", [(0, None), (1, None), (2, AudioError), (-1, AudioError), ("1", ParameterError)]
)
def test_channel_index(tmp_path, channel, err):
    p = _write(tmp_path / "s.wav", np.zeros((1000, 2)))
    if err is None:
        assert io.read_recording(p, channel=channel).channel == channel
    else:
        with pytest.raises(err):
            io.read_recording(p, channel=channel)


def _bad_file(tmp_path, kind):
    p = tmp_path / f"{kind}.wav"
    good = tmp_path / "good.wav"
    sf.write(str(good), np.linspace(-0.5, 0.5, 48000), FS, subtype="PCM_16")
    raw = good.read_bytes()
    if kind == "missing":
        return tmp_path / "nope.wav"
    if kind == "empty":
        p.write_bytes(b"")
    elif kind == "text":
        p.write_text("this is not audio\n" * 100)
    elif kind == "header_only":
        p.write_bytes(raw[:44])
    elif kind == "garbage_header":
        p.write_bytes(b"RIFF" + bytes(range(256)) * 4)
    elif kind == "nan":
        x = np.zeros(4800)
        x[1000] = np.nan
        sf.write(str(p), x, FS, subtype="FLOAT")
    elif kind == "inf":
        x = np.zeros(4800)
        x[200] = np.inf
        sf.write(str(p), x, FS, subtype="DOUBLE")
    elif kind == "directory":
        p.mkdir()
    return p


@pytest.mark.parametrize(
    "kind", ["missing", "empty", "text", "header_only", "garbage_header", "nan", "inf", "directory"]
)
def test_bad_files_one_line_audio_error(tmp_path, kind):
    p = _bad_file(tmp_path, kind)
    with pytest.raises(AudioError) as ei:
        analyse_recording(p)
    msg = str(ei.value)
    assert "\n" not in msg and str(p.name) in msg


def test_truncated_file_is_an_error_unless_allowed(tmp_path, rng):
    """A WAV cut mid-way (header claims more): an error naming it; allowed, the part present
    is analysed, with a note."""
    x, times, _ = bouncing_signal(rng, fs_Hz=FS, snr_dB=50.0)
    p = _write(tmp_path / "t.wav", x, subtype="PCM_16")
    assert io.wav_truncation(p) is None
    raw = p.read_bytes()
    cut = tmp_path / "cut.wav"
    cut.write_bytes(raw[: 44 + 2 * int(1.0 * FS)])  # 1 s of samples
    declared, present = io.wav_truncation(cut)
    assert present == 2 * int(1.0 * FS) and declared == 2 * x.size
    with pytest.raises(AudioError, match="truncated WAV.*`allow_truncated=True`"):
        analyse_recording(cut)
    tab, summ = analyse_recording(cut, allow_truncated=True)
    assert any("truncated WAV" in n for n in summ["notes"])
    assert summ["duration_s"] == pytest.approx(1.0, abs=1e-3)
    assert match(tab["tau_s"].to_numpy(), times[times < 0.99])[:2] == (1.0, 1.0)


def test_iter_blocks_cover_the_file(tmp_path, rng):
    x = rng.normal(size=10_007)
    p = _write(tmp_path / "b.wav", x, subtype="DOUBLE")
    for block, overlap in ((1000, 300), (1000, 2500), (10_007, 0), (333, 0)):
        parts = list(io.iter_blocks(p, block_frames=block, overlap_frames=overlap))
        assert [last for *_, last in parts] == [False] * (len(parts) - 1) + [True]
        cores = [
            blk[k * block - s :][: (None if last else block)]
            for k, (s, blk, last) in enumerate(parts)
        ]
        np.testing.assert_array_equal(np.concatenate(cores), x)
        assert all(blk.size <= block + 2 * overlap for _, blk, _ in parts)


def test_block_processing_equals_whole_signal(tmp_path, rng):
    """Impacts straddling block edges: block-wise analysis == whole-signal analysis."""
    fs = 44100.0
    x, times, _ = bouncing_signal(rng, fs_Hz=fs, snr_dB=40.0, hum=0.02)
    p = _write(tmp_path / "w.wav", x, fs=int(fs), subtype="DOUBLE")
    samples = io.read_recording(p).samples
    for method in ("aic", "xcorr"):
        whole, _ = analyse_signal(samples, fs_Hz=fs, method=method)
        for block_s in (0.07, 0.3, 1.0):  # blocks far shorter than flights and the context
            blk, _ = analyse_recording(p, block_s=block_s, method=method)
            assert len(blk) == len(whole) == times.size
            np.testing.assert_allclose(blk["tau_s"], whole["tau_s"], rtol=0, atol=1e-12)
            # the error depends on the pick's sub-sample position (the causal onset model
            # of interp="auto" delays from it), so it inherits the 1e-12 s of tau_s: 1e-14 s
            np.testing.assert_allclose(blk["tau_err_s"], whole["tau_err_s"], rtol=1e-9, atol=1e-14)


def test_read_limit_and_envelope(tmp_path, rng):
    x = rng.normal(size=50_000)
    x[31_234] = 8.0
    p = _write(tmp_path / "l.wav", x / 10, subtype="DOUBLE")
    with pytest.raises(AudioError, match="block-wise"):
        io.read_recording(p, max_samples=10_000)
    t, v = io.read_envelope(p, n_max=2000)
    assert v.size <= 2100 and np.max(v) == pytest.approx(0.8)
    assert t[np.argmax(v)] == pytest.approx(31_234 / FS)


def test_inputs_never_modified(tmp_path, rng):
    x, _, _ = bouncing_signal(rng, fs_Hz=FS)
    p = _write(tmp_path / "keep.wav", x)
    before = p.read_bytes()
    analyse_recording(p)
    assert p.read_bytes() == before
