#!/usr/bin/env python3
"""`bouncelab analyse` on a synthetic archive: --jobs 2 against --jobs 1, memory, kill -9.

    python benchmarks/bench_archive.py --archive-dir DIR [--quick] [--jobs-max 2]

The archive is made by ``bouncelab synth`` (scene: sample_data/robot_multidrop.toml with
more drops and 6 s pauses, one seed per file) and cached in ``--archive-dir`` (made once,
reused; a file ``ARCHIVE.json`` says what is there). Full size: 210 recordings of 20 drops
(~156 s each), 2 long ones of 300 drops (~39 min each: analysed in 2 segments by
``--jobs 2``), and 3 bad files (a WAV cut in half, an empty file, a text file named .wav):
~10.4 h of 48 kHz audio. ``--quick``: 12 + 1 (of 30 drops, split at 120 s) + 3 bad.

Then, each as its own ``python -m bouncelab analyse ARCHIVE --out OUT --jobs N`` process
under a wrapper that reaps the whole process tree (Linux child subreaper): wall time,
CPU time and the maximum resident set size of any process of the run (with --jobs 1 the
one process that does all the work; with --jobs 2 the largest of the parent and the
workers). Rates are hours of audio per wall hour (x real time) and per CPU hour, and
per worker from the recordings' own analysis times in the manifest (no start-up); the
speed-up is the ratio of the two rates measured in this run (target >= 1.8 with 2
workers on 2 free cores). Last, a --jobs 2 run killed with SIGKILL when about half the
recordings are done, and a rerun: it must analyse only the rest and end with the same
impacts.parquet and CSVs as the uninterrupted run. The fixed cost of the pool (start-up
of the forkserver, which imports bouncelab and loads the numba kernels once) is measured
on one short file; at --quick size it dominates the speed-up.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SCENE = ROOT / "sample_data" / "robot_multidrop.toml"
FULL = {"n_files": 210, "drops": 20, "n_long": 2, "long_drops": 300, "split_s": 1800.0}
QUICK = {"n_files": 12, "drops": 4, "n_long": 1, "long_drops": 30, "split_s": 120.0}

# the wrapper: run the command as a child, adopt orphans (the forkserver's workers), reap
# all, print wall, CPU and max RSS of the tree
WRAP = r"""
import ctypes, json, os, resource, subprocess, sys, time
try:
    ctypes.CDLL(None).prctl(36, 1, 0, 0, 0)  # PR_SET_CHILD_SUBREAPER
except Exception:
    pass
t = time.perf_counter()
rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode
wall = time.perf_counter() - t
while True:
    try:
        os.waitpid(-1, 0)
    except ChildProcessError:
        break
ru = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"rc": rc, "wall_s": wall, "cpu_s": ru.ru_utime + ru.ru_stime,
                  "max_rss_MB": ru.ru_maxrss / 1024}))
"""


def _scene(drops: int) -> str:
    text = SCENE.read_text()
    text = text.replace("count = 4", f"count = {drops}")  # [drop] and [drops] count
    return text.replace("pause_s = 1.0", "pause_s = 6.0")


def _synth(args) -> None:
    scene, out, seed = args
    from bouncelab.cli import main

    with open(os.devnull, "w") as null:
        old = sys.stdout
        sys.stdout = null
        try:
            if main(["synth", scene, "--out", out, "--seed", str(seed)]) != 0:
                raise RuntimeError(f"synth failed for {out}")
        finally:
            sys.stdout = old


def make_archive(root: Path, size: dict, jobs: int) -> dict:
    """The archive in ``root`` (made once: reused when ARCHIVE.json matches ``size``)."""
    meta = root / "ARCHIVE.json"
    if meta.exists() and json.loads(meta.read_text()).get("size") == size:
        return json.loads(meta.read_text())
    root.mkdir(parents=True, exist_ok=True)
    recs = root / "recordings"
    shutil.rmtree(recs, ignore_errors=True)
    (recs / "day1").mkdir(parents=True)
    (recs / "long").mkdir()
    scenes = root / "scenes"
    scenes.mkdir(exist_ok=True)
    (scenes / "short.toml").write_text(_scene(size["drops"]))
    (scenes / "long.toml").write_text(_scene(size["long_drops"]))
    work = [
        (str(scenes / "long.toml"), str(recs / "long" / f"long{k}.wav"), 1000 + k)
        for k in range(size["n_long"])
    ]
    work += [
        (str(scenes / "short.toml"), str(recs / "day1" / f"rec{k:04d}.wav"), k)
        for k in range(size["n_files"])
    ]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(jobs) as ex:
        list(ex.map(_synth, work))
    # bad files: a WAV cut in half, an empty file, text named .wav
    bad = recs / "bad"
    bad.mkdir()
    raw = (recs / "day1" / "rec0000.wav").read_bytes()
    (bad / "truncated.wav").write_bytes(raw[: len(raw) // 2])
    (bad / "empty.wav").write_bytes(b"")
    (bad / "notes.wav").write_text("robot log: not audio\n" * 100)
    import soundfile as sf

    audio_s = sum(sf.info(str(p)).duration for p in recs.rglob("*.wav") if p.parent != bad)
    info = {
        "size": size,
        "n_files": len(list(recs.rglob("*.wav"))),
        "audio_h": audio_s / 3600,
        "synth_s": time.perf_counter() - t0,
    }
    meta.write_text(json.dumps(info, indent=1))
    return info


def analyse_cmd(recs: Path, out: Path, jobs: int, split_s: float) -> list[str]:
    return [
        sys.executable,
        "-m",
        "bouncelab",
        "analyse",
        str(recs),
        "--out",
        str(out),
        "--jobs",
        str(jobs),
        "--split-s",
        str(split_s),
    ]


def measured(cmd: list[str]) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run(
        [sys.executable, "-c", WRAP, *cmd], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(r.stdout.strip().splitlines()[-1])


def _done(out: Path) -> int:
    from bouncelab.archive import manifest_counts

    return manifest_counts(out).get("done", 0)


def same_outputs(a: Path, b: Path) -> bool:
    import pandas as pd

    ca = {p.relative_to(a): p.read_bytes() for p in a.rglob("*.csv")}
    cb = {p.relative_to(b): p.read_bytes() for p in b.rglob("*.csv")}
    ta = pd.read_parquet(a / "impacts.parquet")
    tb = pd.read_parquet(b / "impacts.parquet")
    return ca == cb and ta.equals(tb)


def kill_and_resume(recs: Path, out: Path, ref: Path, jobs: int, split_s: float, n_ok: int):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = analyse_cmd(recs, out, jobs, split_s)
    p = subprocess.Popen(
        cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    while _done(out) < n_ok // 2 and p.poll() is None:
        time.sleep(0.01)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    before = _done(out)
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    line = [s for s in r.stderr.splitlines() if " ok, " in s]
    return before, (line[-1] if line else r.stderr.strip()), same_outputs(out, ref)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--archive-dir", required=True, help="cache folder of the archive")
    ap.add_argument("--quick", action="store_true", help="reduced size (~0.2 h of audio)")
    ap.add_argument("--jobs-max", type=int, default=2, help="parallel run: --jobs N (2)")
    ap.add_argument("--no-kill", action="store_true", help="skip the kill -9 / resume run")
    a = ap.parse_args()
    size = QUICK if a.quick else FULL
    root = Path(a.archive_dir) / ("quick" if a.quick else "full")
    info = make_archive(root, size, a.jobs_max)
    recs = root / "recordings"
    n_bad = 3
    print(
        f"archive {recs}: {info['n_files']} files ({n_bad} bad), {info['audio_h']:.2f} h of "
        f"48 kHz audio (made in {info['synth_s']:.0f} s, cached)"
    )
    print(f"load average before: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    tmp = Path(tempfile.mkdtemp(prefix="bench_archive_"))
    try:
        rows = {}
        for jobs in (1, a.jobs_max):
            out = tmp / f"jobs{jobs}"
            m = measured(analyse_cmd(recs, out, jobs, size["split_s"]))
            m["rate"] = info["audio_h"] * 3600 / m["wall_s"]
            m["per_cpu_h"] = info["audio_h"] / (m["cpu_s"] / 3600)
            rows[jobs] = m
            con = sqlite3.connect(out / "manifest.sqlite")
            dur, el = con.execute(
                "SELECT SUM(duration_s), SUM(elapsed_s) FROM files WHERE status='done'"
            ).fetchone()
            con.close()
            m["per_core"] = dur / el  # the files' own analysis time, without start-up
            print(
                f"--jobs {jobs}: exit {m['rc']}, wall {m['wall_s']:.1f} s = {m['rate']:.0f}x real "
                f"time, CPU {m['cpu_s']:.1f} s = {m['per_cpu_h']:.0f} h of audio per CPU-hour, "
                f"max RSS of any process {m['max_rss_MB']:.0f} MB; per worker, without "
                f"start-up: {m['per_core']:.0f}x real time"
            )
        j = a.jobs_max
        print(
            f"speed-up --jobs {j} / --jobs 1: {rows[j]['rate'] / rows[1]['rate']:.2f}x "
            f"(target >= 1.8x on {j} free cores); outputs identical: "
            f"{same_outputs(tmp / 'jobs1', tmp / f'jobs{j}')}"
        )
        one = sorted((recs / "day1").glob("*.wav"))[:1]
        w = {}
        for jobs in (1, j):
            w[jobs] = measured(analyse_cmd(one[0], tmp / f"one{jobs}", jobs, size["split_s"]))
        print(
            f"fixed cost of the pool (one short file, --jobs {j} minus --jobs 1): wall "
            f"{w[j]['wall_s'] - w[1]['wall_s']:.1f} s, CPU {w[j]['cpu_s'] - w[1]['cpu_s']:.1f} s"
        )
        print(f"load average after: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
        if not a.no_kill:
            n_ok = info["n_files"] - n_bad
            before, line, same = kill_and_resume(
                recs, tmp / "killed", tmp / f"jobs{j}", j, size["split_s"], n_ok
            )
            print(f"kill -9 after {before} of {n_ok} recordings done; rerun: {line}")
            print(f"table after the rerun identical to the uninterrupted run: {same}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
