"""`bouncelab analyse` on an archive (bouncelab/archive.py): parallel runs equal to serial
ones bit for bit, long files in segments, the manifest (resume, kill -9), the lock, the
merged impacts.parquet, Dask."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import soundfile as sf
from test_onset import bouncing_signal

from acoustics.pipeline import analyse_recording, finish_recording, plan_recording
from bouncelab import archive
from bouncelab.archive import (
    ArchiveSettings,
    analyse_archive,
    detect_segment,
    expand_inputs,
    manifest_counts,
    merge_segments,
    output_lock,
)
from bouncelab.cli import main
from bouncelab.errors import ParameterError

FS = 48000
ROOT = Path(__file__).resolve().parents[1]
OPTS = {"channel": None, "method": "aic", "g_mps2": 9.81, "split": "track"}


def _long_signal(rng, n_drops=8, silent_after=3, silent_s=3.0):
    """Drops with short pauses and one silent stretch longer than a 1 s block."""
    xs = []
    for k in range(n_drops):
        x, _, _ = bouncing_signal(rng, fs_Hz=FS, snr_dB=45.0)
        xs.append(x)
        xs.append(rng.normal(0, 1e-4, int(FS * (silent_s if k == silent_after else 0.3))))
    return np.concatenate(xs)


@pytest.fixture(scope="module")
def arch(tmp_path_factory):
    """4 short recordings, one long one (many 1 s blocks), one not audio."""
    rng = np.random.default_rng(12)
    d = tmp_path_factory.mktemp("arch")
    sf.write(d / "long.wav", _long_signal(rng), FS, subtype="PCM_24")
    for k in range(4):
        x, _, _ = bouncing_signal(rng, fs_Hz=FS, snr_dB=45.0)
        (d / f"day{k % 2}").mkdir(exist_ok=True)
        sf.write(d / f"day{k % 2}" / f"r{k // 2}.wav", x, FS, subtype="PCM_16")
    (d / "bad.wav").write_text("not audio\n" * 50)
    return d


def _run(arch_dir, out, *, jobs, block_s=1.0, split_s=3.0, **kw):
    st = ArchiveSettings(options={**OPTS, "block_s": block_s})
    return analyse_archive(
        expand_inputs([str(arch_dir)]), out=out, settings=st, jobs=jobs, split_s=split_s, **kw
    )


def _outputs(out: Path) -> dict:
    """Bytes of every CSV and the merged table (as a DataFrame)."""
    files = {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.rglob("*.csv"))}
    return files, pd.read_parquet(out / "impacts.parquet")


def _same_outputs(a: Path, b: Path) -> None:
    fa, ta = _outputs(a)
    fb, tb = _outputs(b)
    assert fa.keys() == fb.keys() and all(fa[k] == fb[k] for k in fa)
    pd.testing.assert_frame_equal(ta, tb, check_exact=True)


@pytest.fixture(scope="module")
def serial(arch, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    res = _run(arch, out, jobs=1)
    return out, res


# ----------------------------------------------------------------- inputs and the table
def test_expand_inputs_dir_glob_file_and_keys(arch):
    keys = [k for _, k in expand_inputs([str(arch)])]
    assert keys == ["bad", "day0/r0", "day0/r1", "day1/r0", "day1/r1", "long"]
    got = expand_inputs([str(arch / "day*" / "*.wav"), str(arch / "long.wav")])
    assert [k for _, k in got] == ["day0/r0", "day0/r1", "day1/r0", "day1/r1", "long"]
    # named twice: once; two recordings with one output name: refused
    assert len(expand_inputs([str(arch / "long.wav"), str(arch / "long.wav")])) == 1
    with pytest.raises(ParameterError, match="same output name"):
        expand_inputs([str(arch / "day0" / "r0.wav"), str(arch / "day1" / "r0.wav")])
    with pytest.raises(ParameterError, match="matches no file"):
        expand_inputs([str(arch / "*.flac")])
    empty = arch / "empty_dir"
    empty.mkdir(exist_ok=True)
    with pytest.raises(ParameterError, match="no recordings"):
        expand_inputs([str(empty)])
    empty.rmdir()


def test_serial_run_table_and_manifest(arch, serial):
    out, res = serial
    assert (res["n_done"], res["n_failed"], res["n_skipped"]) == (5, 1, 0)
    tab = pd.read_parquet(out / "impacts.parquet")
    assert list(tab.columns[:3]) == ["file", "drop_id", "impact_id"]
    assert sorted(tab["file"].unique()) == ["day0/r0", "day0/r1", "day1/r0", "day1/r1", "long"]
    assert (tab["impact_id"].to_numpy() == np.arange(len(tab))).all()
    assert (np.diff(tab["drop_id"].to_numpy()) >= 0).all()
    # each file's rows are its CSV (the CSV rounds to 10 digits) and its direct analysis
    ref, _ = analyse_recording(arch / "long.wav", block_s=1.0)
    mine = tab[tab["file"] == "long"].drop(columns=["file", "drop_id", "impact_id"])
    pd.testing.assert_frame_equal(mine.reset_index(drop=True), ref, check_exact=True)
    assert len(pd.read_csv(out / "day1" / "r0.csv")) == (tab["file"] == "day1/r0").sum()
    rows = {r["key"]: r for r in archive.Manifest(out / "manifest.sqlite").rows()}
    assert rows["bad"]["status"] == "failed" and "cannot read" in rows["bad"]["error"]
    assert rows["long"]["status"] == "done" and rows["long"]["hash"] == archive.file_hash(
        arch / "long.wav"
    )


# ------------------------------------------------------------------ bit for bit, parallel
def test_jobs_2_equals_jobs_1_bit_for_bit(arch, serial, tmp_path):
    out, res1 = serial
    res2 = _run(arch, tmp_path / "o2", jobs=2)
    assert res2["n_impacts"] == res1["n_impacts"] and res2["jobs"] == 2
    _same_outputs(out, tmp_path / "o2")
    long = [s for s in res2["summaries"] if s["path"].endswith("long.wav")][0]
    assert long["n_segments"] > 1  # the long file really was split


def _segmented(plan, per: int):
    """Table, summary and blocks re-detected of ``plan`` cut into segments of ``per`` blocks."""
    segs = [
        detect_segment(plan, f, min(f + per, plan.n_blocks)) for f in range(0, plan.n_blocks, per)
    ]
    parts, det, n_total, n_redone = merge_segments(plan, segs)
    return (*finish_recording(plan, parts, det, n_total), n_redone)


@pytest.mark.parametrize("per", [1, 2, 3, 5])
def test_segments_merge_to_the_serial_result(arch, per):
    """Any cut of a long file into segments gives the serial table bit for bit; seams whose
    warm-up block is silent (the detector state differs) are re-detected."""
    path = arch / "long.wav"
    plan = plan_recording(path, block_s=1.0)
    assert plan.splittable and plan.n_blocks > 10
    tab, summ, n_redone = _segmented(plan, per)
    ref, ref_summ = analyse_recording(path, block_s=1.0)
    pd.testing.assert_frame_equal(tab, ref, check_exact=True)
    assert summ["n_samples"] == ref_summ["n_samples"]
    if per == 1:  # a seam after each block, so one after a silent block: state repaired
        assert n_redone >= 1


def test_merge_repairs_a_wrong_start_state(arch):
    """A segment started from a wrong state is re-detected, not trusted."""
    plan = plan_recording(arch / "long.wav", block_s=1.0)
    a = detect_segment(plan, 0, 6)
    b = detect_segment(plan, 6, plan.n_blocks)
    b.start_state = {**b.start_state, "_last_onset": -1}  # a state the serial run never has
    parts, det, n_total, n_redone = merge_segments(plan, [a, b])
    ref, _ = analyse_recording(arch / "long.wav", block_s=1.0)
    pd.testing.assert_frame_equal(finish_recording(plan, parts, det, n_total)[0], ref)
    assert n_redone >= 1


@pytest.mark.parametrize("per", [1, 4])
def test_segments_with_bootstrap_errors_equal_serial(arch, per):
    """The per-pick timing errors (acoustics/uncertainty.py, here its bootstrap with a
    random stream per pick) do not depend on where a long file is cut into segments."""
    path = arch / "long.wav"
    opts = {"error_method": "bootstrap", "n_boot": 6}
    plan = plan_recording(path, block_s=1.0, **opts)
    tab, summ, _ = _segmented(plan, per)
    ref, _ = analyse_recording(path, block_s=1.0, **opts)
    pd.testing.assert_frame_equal(tab, ref, check_exact=True)
    shift, _ = analyse_recording(path, block_s=1.0)
    assert summ["tau_err"]["error_method"] == "bootstrap"
    assert (tab["tau_err_s"] > 0).all() and not np.array_equal(tab["tau_err_s"], shift["tau_err_s"])


@pytest.mark.parametrize("per", [1, 3])
def test_segments_with_guided_finds_equal_serial(tmp_path, per):
    """Drops whose late bounces only the guided second pass finds (acoustics/guided.py):
    the pass runs after the segments are merged, so every cut gives the serial table."""
    from test_guided import _drop

    rng = np.random.default_rng(9)
    xs = []
    for _ in range(3):
        x, _, _ = _drop(rng, T_s=0.08, dyn_dB=30.0, snr_dB=40.0)
        xs += [x, rng.normal(0, 1e-5, int(0.7 * FS))]
    path = tmp_path / "ring.wav"
    sf.write(path, np.concatenate(xs), FS, subtype="FLOAT")
    plan = plan_recording(path, block_s=1.0)
    tab, summ, _ = _segmented(plan, per)
    ref, ref_summ = analyse_recording(path, block_s=1.0)
    pd.testing.assert_frame_equal(tab, ref, check_exact=True)
    assert summ["n_faint"] == ref_summ["n_faint"] > 0
    assert summ["n_guided_windows"] == ref_summ["n_guided_windows"]


def test_merge_repairs_a_wrong_last_pick(arch):
    """The last pick (it limits the next pick's error window) is part of the seam state."""
    plan = plan_recording(arch / "long.wav", block_s=1.0)
    a = detect_segment(plan, 0, 6)
    b = detect_segment(plan, 6, plan.n_blocks)
    assert b.start_state["last_pick_s"] is not None
    b.start_state = {**b.start_state, "last_pick_s": None}
    parts, det, n_total, n_redone = merge_segments(plan, [a, b])
    ref, _ = analyse_recording(arch / "long.wav", block_s=1.0)
    pd.testing.assert_frame_equal(finish_recording(plan, parts, det, n_total)[0], ref)
    assert n_redone >= 1


# ---------------------------------------------------------------------------- resuming
def test_rerun_skips_done_redoes_changed_and_failed(arch, tmp_path):
    src = tmp_path / "a"
    src.mkdir()
    for p in arch.rglob("*.wav"):
        if p.parent == arch:
            (src / p.name).write_bytes(p.read_bytes())
    out = tmp_path / "o"
    r1 = _run(src, out, jobs=1)
    assert (r1["n_done"], r1["n_failed"]) == (1, 1)
    r2 = _run(src, out, jobs=1)
    assert (r2["n_done"], r2["n_failed"], r2["n_skipped"]) == (0, 1, 1)  # failed: tried again
    os.utime(src / "long.wav")  # touched, same bytes: the hash says unchanged
    assert _run(src, out, jobs=1)["n_skipped"] == 1
    x, _, _ = bouncing_signal(np.random.default_rng(3), fs_Hz=FS)
    sf.write(src / "bad.wav", x, FS, subtype="PCM_16")  # repaired
    r4 = _run(src, out, jobs=1)
    assert (r4["n_done"], r4["n_failed"], r4["n_skipped"]) == (1, 0, 1)
    (out / "long.csv").unlink()  # an output deleted: redone
    assert _run(src, out, jobs=1)["n_done"] == 1 and (out / "long.csv").is_file()
    r5 = _run(src, out, jobs=1, block_s=2.0)  # other settings: everything again
    assert r5["n_done"] == 2
    assert set(pd.read_parquet(out / "impacts.parquet")["file"]) == {"bad", "long"}


def _done_count(out: Path) -> int:
    return manifest_counts(out).get("done", 0)


def test_kill_9_mid_run_then_rerun_redoes_only_the_unfinished(tmp_path, capsys):
    rng = np.random.default_rng(5)
    src = tmp_path / "arch"
    src.mkdir()
    n = 16
    for k in range(n):
        x, _, _ = bouncing_signal(rng, fs_Hz=FS, snr_dB=45.0)
        sf.write(src / f"r{k:02d}.wav", np.tile(x, 2), FS, subtype="PCM_16")
    out = tmp_path / "o"
    proc = subprocess.Popen(
        [sys.executable, "-m", "bouncelab", "analyse", str(src), "--jobs", "2", "--out", str(out)],
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        start_new_session=True,
        stderr=subprocess.PIPE,
    )
    t_end = time.monotonic() + 300
    while _done_count(out) < 2 and time.monotonic() < t_end:
        assert proc.poll() is None, proc.stderr.read().decode()
        time.sleep(0.005)
    os.killpg(proc.pid, signal.SIGKILL)  # the run and its workers, mid-run
    proc.wait()
    n_before = _done_count(out)
    assert 2 <= n_before < n, "the run finished before it could be killed"
    assert not (out / "impacts.parquet").exists()
    # the rerun takes the lock of the killed run and does only what was not finished
    capsys.readouterr()
    assert main(["analyse", str(src), "--jobs", "2", "--out", str(out)]) == 0
    assert f"{n - n_before} ok, 0 failed, {n_before} skipped" in capsys.readouterr().err
    assert main(["analyse", str(src), "--jobs", "1", "--out", str(tmp_path / "ref")]) == 0
    _same_outputs(out, tmp_path / "ref")
    assert not list(out.rglob("*.part*"))  # the killed run's temporary files are gone


def test_concurrent_run_refused(arch, tmp_path, capsys):
    out = tmp_path / "o"
    with output_lock(out):
        assert main(["analyse", str(arch / "long.wav"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "in use by another" in err and str(os.getpid()) in err and err.count("\n") == 1
    # a lock file left behind by a dead run does not block: flock died with its holder
    assert (out / ".analyse.lock").exists()
    assert main(["analyse", str(arch / "long.wav"), "--out", str(out), "--jobs", "1"]) == 0


# ---------------------------------------------------------------------------- the CLI
def test_cli_archive_jobs_summary_fit_and_budget(arch, serial, tmp_path, capsys):
    out = tmp_path / "o"
    code = main(["analyse", str(arch), "--out", str(out), "--jobs", "2", "--split-s", "3"])
    assert code == 1  # bad.wav failed, the others are done
    err = capsys.readouterr().err
    assert "bad.wav" in err and "6 files: 5 ok, 1 failed, 0 skipped" in err
    assert "h of audio" in err and "x real time" in err and "1 of 6 recordings failed" in err
    # with the default 60 s blocks: the same CSVs as one job (the long file is not split)
    assert main(["analyse", str(arch), "--out", str(tmp_path / "o1"), "--jobs", "1"]) == 1
    _same_outputs(out, tmp_path / "o1")
    capsys.readouterr()
    assert main(["fit", str(out / "impacts.parquet"), "--out", str(tmp_path / "cal.json")]) == 0
    code = main(["budget", "--recording", str(out / "impacts.parquet"), "--json"])
    assert code == 0
    (tmp_path / "not.parquet").write_text("a,b\n1,2\n")
    for bad in (tmp_path / "missing.parquet", tmp_path / "not.parquet"):
        assert main(["budget", "--recording", str(bad)]) == 2
        assert main(["fit", str(bad), "--out", str(tmp_path / "c.json")]) == 2
    assert "not a readable parquet table" in capsys.readouterr().err


def test_cli_bad_jobs_and_missing_pattern(arch, tmp_path, capsys):
    assert main(["analyse", str(arch), "--out", str(tmp_path / "o"), "--jobs", "0"]) == 2
    assert main(["analyse", str(arch / "*.flac"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--jobs must be >= 1" in err and "matches no file" in err


def test_cli_report_pages_and_index_with_skipped_and_failed(arch, tmp_path, capsys):
    """--report on an archive: a page per recording under its key, index.html linking
    every page (recordings skipped on the rerun too) and naming the failure."""
    src = tmp_path / "a"
    for k in ("day0/r0", "day1/r1"):
        (src / k).parent.mkdir(parents=True, exist_ok=True)
        (src / f"{k}.wav").write_bytes((arch / f"{k}.wav").read_bytes())
    (src / "bad.wav").write_text("not audio\n" * 50)
    out = tmp_path / "o"
    argv = ["analyse", str(src), "--out", str(out), "--report", "--jobs", "1"]
    assert main(argv) == 1
    for k in ("day0/r0", "day1/r1"):
        page = (out / f"{k}.html").read_text()
        assert "<html" in page and "<canvas" in page
        assert json.loads((out / f"{k}.json").read_text())["path"].endswith(f"{k}.wav")
    index = (out / "index.html").read_text()
    assert 'href="day0/r0.html"' in index and 'href="day1/r1.html"' in index
    assert "bad.wav" in index and "failed" in index
    (out / "index.html").unlink()
    assert main(argv) == 1  # the two done are skipped, the index lists them again
    assert "2 skipped" in capsys.readouterr().err
    index = (out / "index.html").read_text()
    assert 'href="day0/r0.html"' in index and 'href="day1/r1.html"' in index
    # a recording whose page would be the index is refused before anything is written
    (src / "index.wav").write_bytes((arch / "day0/r0.wav").read_bytes())
    before = sorted(p.name for p in out.rglob("*"))
    assert main(argv) == 2
    assert "index.html" in capsys.readouterr().err
    assert sorted(p.name for p in out.rglob("*")) == before


def test_cli_refused_runs_leave_nothing(arch, tmp_path, capsys):
    """A bad single recording and an output that is an input: no folder, no file."""
    out = tmp_path / "new" / "o"
    assert main(["analyse", str(arch / "bad.wav"), "--out", str(out)]) == 2
    assert not (tmp_path / "new").exists()
    take = tmp_path / "take.csv"
    take.write_text("a,b\n")
    assert main(["analyse", str(take), "--out", str(tmp_path)]) == 2
    assert "is the input" in capsys.readouterr().err and take.read_text() == "a,b\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["take.csv"]


# ------------------------------------------------------------------------------- Dask
def test_dask_local_cluster_equals_local_run(arch, serial, tmp_path):
    distributed = pytest.importorskip(
        "dask.distributed", reason="dask[distributed] not installed (pip install bouncelab[dask])"
    )
    out, res1 = serial
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        res = _run(arch, tmp_path / "dask", jobs=None, scheduler=cluster.scheduler_address)
    assert res["jobs"] == 2 and res["n_done"] == res1["n_done"]
    _same_outputs(out, tmp_path / "dask")


def test_scheduler_unreachable_is_one_line(arch, tmp_path, capsys):
    dask = pytest.importorskip("dask", reason="dask[distributed] not installed")
    pytest.importorskip("dask.distributed", reason="dask[distributed] not installed")
    with dask.config.set({"distributed.comm.timeouts.connect": "2s"}):
        code = main(
            [
                "analyse",
                str(arch / "long.wav"),
                "--out",
                str(tmp_path / "o"),
                "--scheduler",
                "tcp://127.0.0.1:9",
            ]
        )
    assert code == 2 and "cannot connect" in capsys.readouterr().err


def _timeless(page: Path) -> str:
    return re.sub(r'"(elapsed_s|x_real_time)":[-+.0-9e]+', "", page.read_text())


def test_report_and_plot_added_to_a_finished_archive_analyse_nothing_again(
    arch, tmp_path, capsys, monkeypatch
):
    """--report (then --plot) on a finished archive: the pages come from the stored results.
    No recording is detected again (the pipeline is not called; the manifest's analysis
    times, the CSV and JSON bytes stay), the pages equal those of a fresh --report run and
    the summary line says what was done."""
    import acoustics.pipeline

    src = tmp_path / "a"
    for k in ("day0/r0", "day0/r1", "day1/r0"):
        (src / k).parent.mkdir(parents=True, exist_ok=True)
        (src / f"{k}.wav").write_bytes((arch / f"{k}.wav").read_bytes())
    out, fresh = tmp_path / "o", tmp_path / "fresh"
    argv = ["analyse", str(src), "--jobs", "1"]
    assert main([*argv, "--out", str(out)]) == 0
    assert main([*argv, "--out", str(fresh), "--report"]) == 0
    capsys.readouterr()
    before = {r["key"]: r for r in archive.Manifest(out / "manifest.sqlite").rows()}
    kept = {p: p.read_bytes() for p in out.rglob("*") if p.suffix in (".csv", ".json")}
    calls = []
    real = acoustics.pipeline.analyse_recording

    def counting(*a, **kw):
        calls.append(a)
        return real(*a, **kw)

    monkeypatch.setattr(acoustics.pipeline, "analyse_recording", counting)
    assert main([*argv, "--out", str(out), "--report"]) == 0
    err = capsys.readouterr().err
    assert calls == []  # nothing detected again
    assert "3 files: 0 ok, 0 failed, 3 skipped (done before) of which 3 given" in err
    after = {r["key"]: r for r in archive.Manifest(out / "manifest.sqlite").rows()}
    for k, r in before.items():
        assert after[k]["finished"] == r["finished"] and after[k]["elapsed_s"] == r["elapsed_s"]
        assert f"{k}.html" in json.loads(after[k]["outputs"])
        page, ref = (_timeless(out / f"{k}.html"), _timeless(fresh / f"{k}.html"))
        assert page == ref  # but for the two runs' times
    assert all(p.read_bytes() == b for p, b in kept.items())
    assert 'href="day1/r0.html"' in (out / "index.html").read_text()
    # again: nothing left to write; then --plot: the figures only, still no detection
    assert main([*argv, "--out", str(out), "--report"]) == 0
    assert "3 skipped (done before);" in capsys.readouterr().err
    (out / "day0/r1.html").unlink()
    assert main([*argv, "--out", str(out), "--report", "--plot"]) == 0
    assert "of which 3 given" in capsys.readouterr().err
    assert calls == [] and all((out / f"{k}.png").is_file() for k in before)
    assert (out / "day0/r1.html").is_file()
    # a page not listed for this analysis (left from an earlier one) is written anew
    r = after["day0/r0"]
    m = archive.Manifest(out / "manifest.sqlite")
    m.record({**r, "outputs": json.dumps(["day0/r0.csv", "day0/r0.json"])})
    m.close()
    (out / "day0/r0.html").write_text("stale")
    assert main([*argv, "--out", str(out), "--report"]) == 0
    assert calls == [] and (out / "day0/r0.html").read_text() != "stale"
    # other analysis settings still redo every recording
    assert main([*argv, "--out", str(out), "--report", "--snr-min", "9"]) == 0
    assert len(calls) == 3


def test_report_added_to_one_finished_recording_says_so(arch, tmp_path, capsys):
    rec, out = arch / "day0" / "r0.wav", tmp_path / "o"
    assert main(["analyse", str(rec), "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["analyse", str(rec), "--out", str(out), "--report"]) == 0
    err = capsys.readouterr().err
    assert "done before with these settings; wrote r0.html from the stored results" in err
    assert "<canvas" in (out / "r0.html").read_text()
