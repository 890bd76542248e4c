"""Impact detection: bouncelab's methods against two peers on hand-built bouncing balls.

Run: ``python benchmarks/bench_detect.py`` (about 1-2 minutes on 2 cores).

Signals (built here, exactly known onsets): a ball bouncing with eps = 0.9 (flights from
0.25 s down to 15 ms, 28 impacts), each impact two damped plate modes starting at the
onset (2.8 kHz, T = 6 ms; 5.1 kHz, T = 3 ms, half the amplitude), at non-integer sample
positions; amplitudes falling by 35 dB from the first to the last impact; white noise.
SNR = 20 log10(peak of the *weakest* impact / noise RMS) (the loudest is 35 dB above).

Methods: ``aic``, ``threshold`` and ``xcorr`` (acoustics.onset); peer (a) the phone-app method
(per 4800-sample chunk the largest positive sample, accepted above 0.1 and >= 0.1 s after
the previous one); peer (b) librosa ``onset_detect(backtrack=True)`` if librosa is
importable (not a dependency).

Metrics: recall and precision (a detection matches a true onset within 5 ms); RMS timing
error of the matched impacts in us after removing the method's mean offset (a constant
offset of the reference point cancels in Eq. (2)); RMS error of eps over the impacts
whose three times are matched; speed as a multiple of real time for a 60 s 48 kHz mono
PCM-24 WAV, reading (decoding) included, best of 2 rounds x 3 runs after a warm-up.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import soundfile as sf

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_onset import bouncing_times, burst, match  # noqa: E402  (hand-built signals)

from acoustics import io, onset  # noqa: E402

EPS = 0.9
DYN_DB = 35.0
MATCH_TOL_S = 5e-3


def signal(rng, fs, snr_dB, *, t_first=0.1):
    times = bouncing_times(t_first=t_first, eps=EPS) + rng.uniform(0, 1 / fs)
    amps = 0.4 * np.geomspace(1.0, 10 ** (-DYN_DB / 20), times.size)
    n = int((times[-1] + 0.2) * fs)
    t = np.arange(n) / fs
    x = np.zeros(n)
    for t0, a in zip(times, amps, strict=True):
        i0 = max(0, int(t0 * fs) - 1)
        i1 = min(n, i0 + int(0.06 * fs))
        x[i0:i1] += burst(t[i0:i1], t0, a, f_Hz=2800.0, T_s=6e-3) + burst(
            t[i0:i1], t0, 0.5 * a, f_Hz=5100.0, T_s=3e-3
        )
    x += rng.normal(0, amps[-1] / 10 ** (snr_dB / 20), n)
    return x, times


def phone_app(x, fs):
    """Per 4800-sample chunk the largest positive sample; > 0.1 and >= 0.1 s apart."""
    m = (x.size // 4800) * 4800
    chunks = x[:m].reshape(-1, 4800)
    idx = chunks.argmax(axis=1)
    val = chunks[np.arange(chunks.shape[0]), idx]
    out, last = [], -np.inf
    for k in np.flatnonzero(val > 0.1):
        t = (k * 4800 + idx[k]) / fs
        if t - last >= 0.1:
            out.append(t)
            last = t
    return np.array(out)


def librosa_onsets(x, fs):
    import librosa

    return librosa.onset.onset_detect(
        y=x.astype(np.float32), sr=int(fs), backtrack=True, units="time"
    )


def methods():
    out = {
        "aic": lambda x, fs: onset.detect_impacts(x, fs_Hz=fs, method="aic")["tau_s"].to_numpy(),
        "threshold": lambda x, fs: onset.detect_impacts(x, fs_Hz=fs, method="threshold")[
            "tau_s"
        ].to_numpy(),
        "xcorr": lambda x, fs: onset.detect_impacts(x, fs_Hz=fs, method="xcorr")[
            "tau_s"
        ].to_numpy(),
        "phone-app": phone_app,
    }
    try:
        import librosa  # noqa: F401

        out["librosa"] = librosa_onsets
    except ImportError:
        print("librosa is not installed: peer (b) librosa.onset_detect skipped")
    return out


def eps_error(det, times):
    """RMS error of eps_i = (t_{i+1}-t_i)/(t_i-t_{i-1}) over fully matched triples."""
    det = np.sort(np.asarray(det))
    if det.size == 0:
        return np.nan
    j = np.argmin(np.abs(det[None, :] - times[:, None]), axis=1)
    ok = np.abs(det[j] - times) <= MATCH_TOL_S
    tm = det[j]
    e = []
    for i in range(1, times.size - 1):
        if ok[i - 1] and ok[i] and ok[i + 1] and len({j[i - 1], j[i], j[i + 1]}) == 3:
            e.append(
                (tm[i + 1] - tm[i]) / (tm[i] - tm[i - 1])
                - (times[i + 1] - times[i]) / (times[i] - times[i - 1])
            )
    return float(np.sqrt(np.mean(np.square(e)))) if e else np.nan


def speed(method_fn, rng, path, dur_s=60.0, fs=48000):
    """x real time for reading a PCM-24 WAV of dur_s seconds and detecting."""
    if not path.exists():
        parts, t = [], 0.0
        while t < dur_s:
            x, _ = signal(rng, fs, 40.0)
            parts.append(x)
            t += x.size / fs
        x = np.concatenate(parts)[: int(dur_s * fs)]
        sf.write(str(path), x / (1.2 * np.max(np.abs(x))), fs, subtype="PCM_24")
    method_fn(io.read_recording(path, channel=0).samples, float(fs))  # warm-up (page cache)
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        rec = io.read_recording(path, channel=0)
        method_fn(rec.samples, rec.fs_Hz)
        best = min(best, time.perf_counter() - t0)
    return dur_s / best


def main():
    rng = np.random.default_rng(20261212)
    meths = methods()
    # compile the numba kernels before timing anything
    onset.detect_impacts(signal(rng, 48000.0, 40.0)[0], fs_Hz=48000.0)
    print(
        f"{'method':10s} {'fs/kHz':>6s} {'SNR/dB':>6s} {'recall':>7s} {'prec.':>7s} "
        f"{'RMS dt/us':>10s} {'offset/us':>10s} {'RMS eps':>9s}"
    )
    for fs in (44100.0, 48000.0, 96000.0):
        for snr in (60.0, 40.0, 20.0, 10.0):
            sigs = [signal(rng, fs, snr) for _ in range(3)]
            for name, fn in meths.items():
                rec, prec, errs, eerr = [], [], [], []
                for x, times in sigs:
                    det = fn(x, fs)
                    r, p, e = match(det, times, tol_s=MATCH_TOL_S)
                    rec.append(r)
                    prec.append(p)
                    errs.append(e)
                    eerr.append(eps_error(det, times))
                e = np.concatenate(errs)
                rms = np.std(e) * 1e6 if e.size > 1 else np.nan
                off = np.mean(e) * 1e6 if e.size else np.nan
                print(
                    f"{name:10s} {fs / 1e3:6.1f} {snr:6.0f} {np.mean(rec):7.3f} "
                    f"{np.mean(prec):7.3f} {rms:10.2f} {off:10.2f} {np.nanmean(eerr):9.2e}"
                )
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "speed.wav"
        best = {name: 0.0 for name in meths}
        for _ in range(2):  # two rounds over the methods: the load of the machine varies
            for name, fn in meths.items():
                best[name] = max(best[name], speed(fn, rng, path))
        for name, v in best.items():
            print(
                f"speed {name:10s}: {v:8.0f} x real time "
                "(48 kHz mono PCM-24, 60 s, reading included, best of 2 x 3, one core)"
            )


if __name__ == "__main__":
    main()
