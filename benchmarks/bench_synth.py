#!/usr/bin/env python3
"""Synthesis speed (x real time) and peak memory, short and long multi-drop scenes.

    python benchmarks/bench_synth.py

Renders and writes (48 kHz PCM_16 WAV, noise and pick-up bursts on) a short scene
(2 drops, ~9 s) and a long one (60 drops, ~5 min), from impact tables of a perfect
sphere (eps = 0.95, no simulation cost), then the short scene end to end with
model.simulate. Speed is the best of 3 runs (numba compiled beforehand), as audio
duration over the process's CPU time (the code's own speed: it is single-threaded) and
over wall time (which on the shared 2-core machine includes waiting for other
processes; the load average is printed); peak memory is
the tracemalloc peak of one run (Python and numpy allocations) and the process's
maximum RSS. Target: >= 50x real time; memory bounded (long ~ short).

Band-limiting: the renderer samples the closed-form response of the modes below 0.45 fs
(no anti-alias filter). The last line compares one rendered impact with a band-limited
reference: the same modes rendered at 16 x 48 kHz, low-passed by a linear-phase Kaiser
FIR (cut-off 0.48 x 48 kHz, delay removed) and decimated; it prints the relative RMS
difference over the first 30 ms and after the first 2 ms, for the coherent field (the
default; all modes start in phase: a broadband onset) and the modal one. The timing rows
use the default (coherent) field.
"""

from __future__ import annotations

import math
import os
import resource
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from acoustics.synth import synthesise_scene  # noqa: E402
from bouncelab.scene import validate_scene  # noqa: E402

G = 9.81


def sphere_table(n_drops, *, eps=0.95, v_min=0.35, seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(n_drops):
        V = math.sqrt(2 * G * rng.uniform(0.09, 0.10))
        t, i = V / G, 1
        x, y = rng.uniform(-0.01, 0.01, 2)
        while V > v_min:
            rows.append((s, i, t, x, y, V, eps * V))
            t += 2 * eps * V / G
            V *= eps
            i += 1
    return pd.DataFrame(rows, columns=["sequence", "i", "t_s", "x_m", "y_m", "V_mps", "Vpost_mps"])


def scene(n_drops):
    return validate_scene(
        {
            "ball": {"radius_m": 0.003, "mass_kg": 0.0009, "beta": 0.0467},
            "material": {"youngs_modulus_Pa": 200e9, "poisson_ratio": 0.29},
            "drop": {"height_m": [0.09, 0.10], "count": n_drops, "v_min_mps": 0.35},
            "plate": {"sensor_x_m": [0.0354], "sensor_y_m": [0.0354]},
            "recording": {"sample_rate_Hz": 48000, "subtype": "PCM_16"},
            "noise": {"white_rms": 3e-4, "pink_rms": 3e-4, "hum_amplitude": 5e-4},
            "drops": {"pause_s": 1.0, "pickup_noise_rms": 0.01},
        }
    )


def run(sc, impacts, out):
    t0, c0 = time.perf_counter(), time.process_time()
    s = synthesise_scene(sc, rng=np.random.default_rng(1), out_path=out, impacts=impacts)
    return (time.process_time() - c0, time.perf_counter() - t0), s


def aliasing(field):
    from scipy import signal

    from acoustics.synth import render_recording

    def sc(fs):
        return validate_scene(
            {
                "ball": {"radius_m": 0.003, "mass_kg": 0.0009},
                "material": {"youngs_modulus_Pa": 200e9, "poisson_ratio": 0.29},
                "plate": {
                    "sensor_x_m": [0.0354],
                    "sensor_y_m": [0.0354],
                    "max_modes": 100,
                    "field": field,
                },
                "recording": {"sample_rate_Hz": fs, "subtype": "FLOAT"},
                "drops": {"lead_in_s": 0.0, "tail_s": 0.05},
            }
        )

    imp = pd.DataFrame(
        [
            {
                "sequence": 0,
                "i": 1,
                "t_s": 0.0101234,
                "x_m": 0.01,
                "y_m": 0.0,
                "V_mps": 1.37,
                "Vpost_mps": 1.3,
            }
        ]
    )
    R, fs = 16, 48000
    b1, _, tr = render_recording(imp, sc(fs), rng=np.random.default_rng(0))
    b2, _, _ = render_recording(imp, sc(fs * R), rng=np.random.default_rng(0))
    x1 = np.concatenate(list(b1))[:, 0]
    x2 = np.concatenate(list(b2))[:, 0]
    h = signal.firwin(R * 128 + 1, 0.48 * fs, fs=fs * R, window=("kaiser", 10.0))
    y = np.convolve(x2, h)[R * 64 :][: x2.size][::R]
    n = min(x1.size, y.size)
    t = np.arange(n) / fs
    tau = tr["tau_s"].iat[0]
    out = []
    for lo in (-0.002, 0.002):
        m = (t > tau + lo) & (t < tau + 0.03)
        out.append(np.sqrt(np.mean((x1[:n][m] - y[:n][m]) ** 2) / np.mean(x1[:n][m] ** 2)))
    print(
        f"band-limiting ({field} field): direct sampling vs 16x oversampled + FIR + "
        f"decimation: relative RMS difference {out[0]:.1e} (first 30 ms), {out[1]:.1e} "
        "(after 2 ms)"
    )


def main():
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.wav"
        run(scene(1), sphere_table(1), out)  # compile
        print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        print(
            f"{'scene':<24}{'audio s':>8}{'impacts':>8}{'CPU s':>8}{'x RT (CPU)':>11}"
            f"{'wall s':>8}{'x RT (wall)':>12}{'peak MB':>8}"
        )

        def row(name, s, cpu, wall, peak=""):
            peak = f"{peak:8.1f}" if peak != "" else f"{'':>8}"
            print(
                f"{name:<24}{s['duration_s']:8.1f}{s['n_impacts']:8d}{cpu:8.3f}"
                f"{s['duration_s'] / cpu:11.0f}{wall:8.3f}{s['duration_s'] / wall:12.0f}{peak}"
            )

        for name, n in (("short (2 drops)", 2), ("long (60 drops)", 60)):
            sc, imp = scene(n), sphere_table(n)
            times = [run(sc, imp, out)[0] for _ in range(3)]
            tracemalloc.start()
            _, s = run(sc, imp, out)
            peak = tracemalloc.get_traced_memory()[1] / 1e6
            tracemalloc.stop()
            row(name, s, min(t[0] for t in times), min(t[1] for t in times), peak)
        sc = scene(2)
        times = []
        for _ in range(3):  # end to end, with model.simulate
            t0, c0 = time.perf_counter(), time.process_time()
            s = synthesise_scene(sc, rng=np.random.default_rng(1), out_path=out)
            times.append((time.process_time() - c0, time.perf_counter() - t0))
        row("short + model.simulate", s, min(t[0] for t in times), min(t[1] for t in times))
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3
    print(
        f"process max RSS {rss:.0f} MB (includes numpy/numba/pandas imports); "
        f"{s['n_modes']} modes, 48 kHz PCM_16"
    )
    for field in ("coherent", "modal"):
        aliasing(field)


if __name__ == "__main__":
    main()
