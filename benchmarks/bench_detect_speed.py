"""Speed of ``analyse`` with errors on, as a ratio to decoding alone (issues 9 and 10).

Run: ``PYTHONPATH=. python benchmarks/bench_detect_speed.py [--repeats 5] [--profile]``.

The recording is the stress generator's (``benchmarks/stress_gen.py``, seed 1, 3 drops,
48 kHz mono PCM_16 WAV) tiled to 60 s, as in ``bench_detect_stress.py``; the sample
recording ``sample_data/rough_steel.wav`` tiled to 60 s is timed too. Each repeat times
decoding (``soundfile.read``) and then ``analyse_recording`` (default options: guided
search and ``tau_err_s`` on) back to back; the best of the repeats of each is kept and
their ratio printed beside the multiples of real time. The machine is shared (wall
clock swings 2-4x with the load): the ratio of one run is the figure to compare. Beside
them, the best CPU time of ``analyse_recording`` over all its threads and in the calling
thread alone (with more threads: the work no other thread takes, which sets the wall time
when every thread has a core).
``--profile`` prints the cumulative time of the stages (cProfile) of one run on the
stress file (one thread unless ``--threads`` says otherwise: the profiler sees only its
own thread). ``--threads N``: ``analyse_recording``'s threads (default its own, numba's
count; the outputs do not depend on it).
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import soundfile as sf

sys.path.insert(0, str(Path(__file__).resolve().parent))
import stress_gen  # noqa: E402

from acoustics import pipeline  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
STAGES = (
    "detect_blocks",
    "process",
    "with_pick_uncertainty",
    "_guided_pass",
    "walk_chains",
    "__call__",
    "_guided_errors",
    "finish_table",
    "track_sequences",
    "double_contacts",
)


def _tiled(x: np.ndarray, n: int) -> np.ndarray:
    return np.tile(x, int(np.ceil(n / x.size)))[:n]


def write_stress(folder: Path, dur_s: float = 60.0, fs: int = 48000) -> Path:
    """The stress recording (seed 1, 3 drops, mono PCM_16 WAV) tiled to ``dur_s``."""
    rec = stress_gen.make_stress_recording(
        1, fs_Hz=float(fs), n_channels=1, subtype="PCM_16", container="WAV", n_drops=3
    )
    path = folder / "stress.wav"
    x = _tiled(rec.x, int(dur_s * fs))
    sf.write(path, np.round(x * 32768).astype(np.int16), fs, subtype="PCM_16")
    return path


def write_files(folder: Path, dur_s: float = 60.0, fs: int = 48000) -> dict:
    """The 60 s files timed: the stress recording and the sample recording, tiled."""
    out = {"stress seed 1": write_stress(folder, dur_s, fs)}
    y, fs_y = sf.read(ROOT / "sample_data" / "rough_steel.wav", dtype="int16")
    out["rough_steel"] = folder / "rough_steel.wav"
    sf.write(out["rough_steel"], _tiled(y, int(dur_s * fs_y)), fs_y, subtype="PCM_16")
    return out


def time_file(path: Path, repeats: int, **opts) -> dict:
    """Best of ``repeats`` of decoding alone and of ``analyse_recording(path, **opts)``,
    back to back."""
    info = sf.info(path)
    dur = info.frames / info.samplerate
    tab, summ = pipeline.analyse_recording(path, **opts)  # warm-up (numba caches, imports)
    t_dec, t_ana, c_all, c_own = [], [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        sf.read(path, dtype="float64")
        t_dec.append(time.perf_counter() - t0)
        c0, o0 = time.process_time(), time.thread_time()
        t0 = time.perf_counter()
        pipeline.analyse_recording(path, **opts)
        t_ana.append(time.perf_counter() - t0)
        c_all.append(time.process_time() - c0)
        c_own.append(time.thread_time() - o0)
    d, a = min(t_dec), min(t_ana)
    return {
        "duration_s": dur,
        "fs_Hz": info.samplerate,
        "impacts": len(tab),
        "faint": summ["n_faint"],
        "windows": summ["n_guided_windows"],
        "decode_s": d,
        "analyse_s": a,
        "decode_x_rt": dur / d,
        "analyse_x_rt": dur / a,
        "ratio": a / d,
        # CPU time of the process (all threads) and of the calling thread alone: the part
        # no other thread can take, the wall time with a free core for each other thread
        "cpu_s": min(c_all),
        "caller_cpu_s": min(c_own),
    }


def profile(path: Path, n_lines: int = 12, threads: int | None = 1) -> None:
    pr = cProfile.Profile()  # of this thread: one thread sees every stage
    pr.enable()
    pipeline.analyse_recording(path, threads=threads)
    pr.disable()
    st = pstats.Stats(pr)
    total = sum(v[3] for k, v in st.stats.items() if k[2] == "analyse_recording")
    print(f"profile of one analyse_recording ({path.name}): {total:.3f} s")
    for k, v in sorted(st.stats.items(), key=lambda kv: -kv[1][3]):
        if k[2] in STAGES and "acoustics" in k[0]:
            print(f"  {Path(k[0]).name}:{k[2]:24s} calls {v[1]:6d}  cumulative {v[3]:.3f} s")
    pstats.Stats(pr).sort_stats("tottime").print_stats(n_lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument(
        "--threads",
        type=int,
        default=None,
        help="threads of analyse_recording (default: its own, numba's count)",
    )
    ap.add_argument(
        "--faint-repick-error",
        action="store_true",
        help="also time analyse with the option faint_repick_error (each file twice)",
    )
    ap.add_argument(
        "--lobe-error",
        action="store_true",
        help="also time analyse with the option lobe_error (each file twice)",
    )
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        files = write_files(Path(tmp))
        load = os.getloadavg()[0]
        thr = "default" if a.threads is None else a.threads
        print(
            f"load average {load:.1f} on {os.cpu_count()} cores; best of {a.repeats}; threads {thr}"
        )
        print(
            f"{'file':16s} {'fs kHz':>6s} {'impacts':>7s} {'faint':>5s} {'windows':>7s} "
            f"{'decode xRT':>10s} {'analyse xRT':>11s} {'analyse/decode':>14s} "
            f"{'cpu ms':>7s} {'caller cpu ms':>13s}"
        )
        base = {} if a.threads is None else {"threads": a.threads}
        runs = [("", base)]
        if a.faint_repick_error:
            runs.append((" +repick", {**base, "faint_repick_error": True}))
        if a.lobe_error:
            runs.append((" +lobe", {**base, "lobe_error": True}))
        for name, path in files.items():
            for tag, opts in runs:
                r = time_file(path, a.repeats, **opts)
                print(
                    f"{name + tag:16s} {r['fs_Hz'] / 1e3:6.1f} {r['impacts']:7d} {r['faint']:5d} "
                    f"{r['windows']:7d} {r['decode_x_rt']:10.0f} {r['analyse_x_rt']:11.0f} "
                    f"{r['ratio']:14.1f} {1e3 * r['cpu_s']:7.1f} {1e3 * r['caller_cpu_s']:13.1f}"
                )
        if a.profile:
            profile(files["stress seed 1"], threads=1 if a.threads is None else a.threads)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
