"""Analyse an archive of recordings: every core (or a Dask cluster), resumable, one table.

:func:`analyse_archive` is what ``bouncelab analyse DIR|GLOB|FILE... --out DIR`` does:

1. :func:`expand_inputs` turns folders (searched recursively), glob patterns and file
   names into a sorted list of recordings, each with its output name (key).
2. A :class:`Manifest` (SQLite, ``<out>/manifest.sqlite``) remembers per recording its
   size, ``mtime_ns``, content hash (SHA-256 of the bytes), the hash of the analysis
   settings, the status (``done``/``failed``), the error and the outputs. A rerun skips a
   recording that is done with the same settings and unchanged (same size and mtime, or
   same content hash) and redoes the rest. The output choices (``plot``, ``report``) are
   not analysis settings: a done recording that lacks the PNG/HTML asked for now gets them
   from its stored results (:func:`render_outputs`), without detecting again. A
   recording is marked done only after its outputs are in place (each written
   atomically), so an interrupted run -- Ctrl-C, ``kill -9``, power cut -- loses nothing
   that had finished.
3. Tasks (:func:`analyse_task`: one whole recording, or one segment of the blocks of a
   long recording, see below) run in a process pool (:mod:`concurrent.futures`, start
   method ``forkserver`` where available, else ``spawn``: a forked numba/threads state is
   never inherited) or, with ``scheduler=ADDRESS``, on a ``dask.distributed`` cluster.
4. At the end ``<out>/impacts.parquet`` is rebuilt from all recordings done into ``out``
   with these settings (:func:`write_table`, streamed): the impact table of every
   recording with ``file``, ``drop_id`` and ``impact_id`` columns; with ``report`` and
   several recordings ``<out>/index.html`` (:func:`write_index`).

Before anything is read or written, :func:`check_outputs` checks every output of the run
(:class:`bouncelab.outputs.OutputPlan` per recording, :func:`plan_outputs`); a worker
writes a recording's outputs to temporaries and moves them into place together.

A long recording (more than ``split_s`` of audio) is cut into segments of whole blocks
of :func:`acoustics.pipeline.analyse_recording`; each segment task detects the impacts of
its blocks with a detector warmed up on the block before (:func:`detect_segment`). The
detector carries a state from block to block (the last onset); the merge
(:func:`merge_segments`) compares, at each seam, the state the segment started from with
the state the serial run reaches there and re-detects the first blocks of the segment
with the serial state where they differ, so the result is that of the serial run bit for
bit (:func:`acoustics.pipeline.detect_blocks`, :func:`acoustics.pipeline.finish_recording`).
The state is compared whole (every attribute of the detector), so this stays exact if
the detector gains state; it costs a serial re-detection only where a segment starts in
silence longer than one block (the warm-up then finds no onset to agree on).
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import glob
import hashlib
import json
import os
import sqlite3
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np
import pandas as pd

from bouncelab.errors import BounceLabError, ParameterError
from bouncelab.messages import environment_error, flag_words
from model.constants import G_MPS2

__all__ = [
    "AUDIO_SUFFIXES",
    "ArchiveSettings",
    "Manifest",
    "analyse_archive",
    "analyse_task",
    "detect_segment",
    "merge_segments",
    "finish_segments",
    "render_outputs",
    "manifest_counts",
    "default_jobs",
    "expand_inputs",
    "file_hash",
    "write_table",
    "read_impacts",
    "drops_table",
    "plan_outputs",
    "check_outputs",
    "write_index",
]

AUDIO_SUFFIXES = (".wav", ".flac", ".ogg", ".oga", ".aif", ".aiff", ".w64", ".rf64", ".caf")
MANIFEST_NAME = "manifest.sqlite"
LOCK_NAME = ".analyse.lock"
PARTS_DIR = ".tables"  # full-precision per-recording tables merged into impacts.parquet
TABLE_NAME = "impacts.parquet"
INDEX_NAME = "index.html"  # with --report: one line per recording, linking its page
# a recording longer than this is split into segments of blocks (when jobs > 1)
SPLIT_S = 1800.0  # 30 min: a 10 h file becomes 20 tasks; shorter files run whole


def default_jobs() -> int:
    """Number of CPU cores this process may use (``os.process_cpu_count`` or affinity)."""
    count = getattr(os, "process_cpu_count", None)
    if count is not None:
        return max(1, count() or 1)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


# ---------------------------------------------------------------------------------- inputs
def expand_inputs(specs: Iterable[str]) -> list[tuple[Path, str]]:
    """Recordings named by folders (recursive), glob patterns or file names, with output keys.

    Returns ``(path, key)`` pairs in order; outputs go to ``<out>/<key>.csv`` etc. A file
    named directly has the key of its stem (as ``bouncelab analyse`` always had); the
    files of a folder (those with an audio suffix, :data:`AUDIO_SUFFIXES`, sorted) or of
    a pattern (``*``, ``?``, ``[``; ``**`` recursive; matches sorted) have their path
    below the folder (below the pattern's fixed leading folders) without the suffix, so
    ``day1/r001.wav`` and ``day2/r001.wav`` stay apart. A name that is neither a folder
    nor a pattern is taken as a file (a missing one fails as a bad recording). A
    recording named twice is kept once.

    Raises
    ------
    ParameterError
        A folder without recordings, a pattern without matches, or two recordings with
        the same key (``x.wav`` and ``x.flac``).

    Examples
    --------
    >>> expand_inputs(["rec.wav", "other/rec2.flac"])
    [(PosixPath('rec.wav'), 'rec'), (PosixPath('other/rec2.flac'), 'rec2')]
    """
    out: list[tuple[Path, str]] = []
    for spec in specs:
        p = Path(spec)
        if p.is_dir():
            found = sorted(
                q for q in p.rglob("*") if q.is_file() and q.suffix.lower() in AUDIO_SUFFIXES
            )
            if not found:
                raise ParameterError(
                    f"{p}: folder holds no recordings ({', '.join(AUDIO_SUFFIXES)})"
                )
            out.extend((q, q.relative_to(p).with_suffix("").as_posix()) for q in found)
        elif not p.exists() and glob.has_magic(spec):
            found = sorted(Path(q) for q in glob.glob(spec, recursive=True) if Path(q).is_file())
            if not found:
                raise ParameterError(f"{spec}: pattern matches no file")
            fixed = []
            for part in p.parent.parts:
                if glob.has_magic(part):
                    break
                fixed.append(part)
            root = Path(*fixed) if fixed else Path()
            out.extend((q, q.relative_to(root).with_suffix("").as_posix()) for q in found)
        else:
            out.append((p, p.stem))
    seen, uniq = set(), []
    for p, key in out:
        r = p.resolve()
        if r not in seen:
            seen.add(r)
            uniq.append((p, key))
    keys = [k for _, k in uniq]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise ParameterError(
            f"several recordings would write the same output name {dup}; "
            "analyse them into different --out folders"
        )
    return uniq


def file_hash(path: str | os.PathLike, *, chunk: int = 1 << 22) -> str:
    """SHA-256 of a file's bytes, streamed in 4 MiB chunks (bounded memory).

    SHA-256 rather than BLAKE2b: with the SHA extensions of current CPUs it is the faster
    of the two (measured 350 vs 230 MB/s on the loaded project machine); either costs a
    few per cent of the analysis of the same bytes.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.NamedTemporaryFile() as f:
    ...     _ = f.write(b"abc"); f.flush()
    ...     file_hash(f.name)[:16]
    'ba7816bf8f01cfea'
    """
    h = hashlib.sha256()
    buf = bytearray(chunk)
    view = memoryview(buf)
    with open(path, "rb", buffering=0) as f:
        while n := f.readinto(buf):
            h.update(view[:n])
    return h.hexdigest()


# -------------------------------------------------------------------------------- settings
@dataclasses.dataclass(frozen=True)
class ArchiveSettings:
    """What an archive analysis does to each recording (plain data: sent to workers).

    ``options`` are the keyword arguments of :func:`acoustics.pipeline.analyse_recording`
    (channel, method, g_mps2, split, detector and error options, allow_truncated);
    ``drag`` the keyword arguments of :func:`acoustics.speed.speed_maps` or None (Eq. (2)
    without drag);
    ``drag_err`` the 1-sigma errors of its ``mass_kg`` and/or ``radius_m``, propagated to
    ``V_err_mps`` and ``eps_err`` (``speed_variants`` of the pipeline); ``plot`` also
    writes ``<key>.png``, ``report`` ``<key>.html`` (:mod:`acoustics.report`) and, for
    more than one recording, ``index.html``.
    """

    options: dict
    drag: dict | None = None
    plot: bool = False
    report: bool = False
    drag_err: dict | None = None

    def digest(self) -> str:
        """Hash of the analysis settings: a rerun with other settings redoes every recording.

        Output choices (``plot``, ``report``) are not part of it: adding ``--report`` or
        ``--plot`` to a finished archive writes the missing pages and figures from the
        stored results (:func:`render_outputs`) instead of analysing again. They stay in
        the hashed text, fixed at False, so that manifests written before keep their hash.
        """
        return self._digest(plot=False, report=False)

    def digests(self) -> set[str]:
        """Every settings hash that means this analysis: :meth:`digest` and the hashes that
        manifests written before this change recorded with ``plot``/``report`` set."""
        return {self._digest(plot=p, report=r) for p in (False, True) for r in (False, True)}

    def _digest(self, *, plot: bool, report: bool) -> str:
        text = json.dumps(
            {
                "options": self.options,
                "drag": self.drag,
                "drag_err": self.drag_err,
                "plot": plot,
                "report": report,
                "v": 1,
            },
            sort_keys=True,
        )
        return hashlib.blake2b(text.encode(), digest_size=16).hexdigest()

    def views(self, key: str) -> list[str]:
        """Output files (relative to ``out``) of the output choices for recording ``key``."""
        return ([f"{key}.png"] if self.plot else []) + ([f"{key}.html"] if self.report else [])


def _hooks(settings: ArchiveSettings) -> tuple:
    """``(speed, launch, description, variants)``: the speed model of ``settings``
    (:meth:`acoustics.speed.SpeedModel.hooks`; ``variants``: the model with each
    parameter of ``drag_err`` at +1 sigma).
    """
    from acoustics.speed import SpeedModel

    model = SpeedModel.from_drag(settings.drag, settings.drag_err)
    return tuple(model.hooks(g_mps2=settings.options.get("g_mps2", G_MPS2)))


# -------------------------------------------------------------------------------- manifest
class Manifest:
    """The SQLite manifest of an output folder: one row per recording (by output key).

    Columns: ``key, path, size, mtime_ns, hash, settings, status, error, n_impacts,
    duration_s, elapsed_s, outputs`` (JSON list of file names), ``finished`` (Unix time).
    Every :meth:`record` is its own committed transaction (SQLite's journal makes it
    atomic), so the manifest is consistent after a crash at any instant.
    """

    COLUMNS = (
        "key",
        "path",
        "size",
        "mtime_ns",
        "hash",
        "settings",
        "status",
        "error",
        "n_impacts",
        "duration_s",
        "elapsed_s",
        "outputs",
        "finished",
    )

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.db = sqlite3.connect(self.path, timeout=30.0)
        self.db.execute(
            "CREATE TABLE IF NOT EXISTS files (key TEXT PRIMARY KEY, path TEXT, size INTEGER, "
            "mtime_ns INTEGER, hash TEXT, settings TEXT, status TEXT, error TEXT, "
            "n_impacts INTEGER, duration_s REAL, elapsed_s REAL, outputs TEXT, finished REAL)"
        )
        self.db.commit()

    def close(self) -> None:
        self.db.close()

    def get(self, key: str) -> dict | None:
        row = self.db.execute(
            f"SELECT {', '.join(self.COLUMNS)} FROM files WHERE key = ?", (key,)
        ).fetchone()
        return None if row is None else dict(zip(self.COLUMNS, row, strict=True))

    def rows(self) -> list[dict]:
        cur = self.db.execute(f"SELECT {', '.join(self.COLUMNS)} FROM files ORDER BY key")
        return [dict(zip(self.COLUMNS, r, strict=True)) for r in cur]

    def record(self, row: dict) -> None:
        vals = [row.get(c) for c in self.COLUMNS]
        with self.db:  # one transaction, committed on exit
            self.db.execute(
                f"INSERT OR REPLACE INTO files ({', '.join(self.COLUMNS)}) "
                f"VALUES ({', '.join('?' * len(self.COLUMNS))})",
                vals,
            )


def manifest_counts(out: str | os.PathLike) -> dict:
    """``{status: number of recordings}`` of the manifest in ``out``, read-only.

    Safe while a run writes it (another process may watch progress); ``{}`` when there is
    no manifest (yet) or it cannot be read at this instant.
    """
    db = Path(out) / MANIFEST_NAME
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1.0)
        try:
            return dict(con.execute("SELECT status, COUNT(*) FROM files GROUP BY status"))
        finally:
            con.close()
    except sqlite3.Error:
        return {}


@contextlib.contextmanager
def output_lock(out: Path) -> Iterator[None]:
    """Hold ``<out>/.analyse.lock`` (``fcntl.flock``) or refuse: one run per output folder.

    The kernel releases the lock when the holding process dies (even by ``kill -9``), so a
    killed run never blocks the next one.
    """
    out.mkdir(parents=True, exist_ok=True)
    lock = out / LOCK_NAME
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            other = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
            raise ParameterError(
                f"--out {out} is in use by another `bouncelab analyse` run (pid {other}); "
                "wait for it to finish or choose another --out folder"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock


def _stat(path: Path) -> tuple[int, int]:
    st = path.stat()
    return st.st_size, st.st_mtime_ns


def _missing_outputs(
    row: dict | None, path: Path, out: Path, settings: ArchiveSettings
) -> list[str] | None:
    """What a rerun must do for one recording.

    None: analyse it (never done, failed, other analysis settings, changed bytes, or an
    output of the analysis -- CSV, JSON, table part -- gone). Otherwise the outputs the
    run asks for (``settings.views``: PNG, HTML) that this analysis did not write or that
    are gone, to be written from the stored results (:func:`render_outputs`); an empty
    list: skip it. A file on disk that the manifest does not list for this analysis (a
    page left from an earlier analysis) counts as missing.

    Same size and ``mtime_ns`` count as the same bytes (as make and rsync do); same size
    and another mtime (a copy, a touch) are compared by content hash.
    """
    if row is None or row["status"] != "done" or row["settings"] not in settings.digests():
        return None
    listed = set(json.loads(row["outputs"] or "[]"))
    base = [f"{row['key']}.csv", f"{row['key']}.json"]
    if not (all(b in listed and (out / b).is_file() for b in base)):
        return None
    if not (out / _part_path(Path(), row["key"])).is_file():
        return None
    size, mtime = _stat(path)
    if size != row["size"]:
        return None
    if mtime != row["mtime_ns"] and file_hash(path) != row["hash"]:
        return None
    return [v for v in settings.views(row["key"]) if v not in listed or not (out / v).is_file()]


# ----------------------------------------------------------------------------------- tasks
def analyse_task(task: dict) -> dict:
    """Run one task in a worker: a whole recording, or one segment of a long one.

    ``task`` is plain data (it travels to a worker process or a Dask worker):
    ``kind`` (``"file"``, ``"segment"``, ``"finish"``: :func:`finish_segments`, or
    ``"render"``: :func:`render_outputs`),
    ``path``, ``out`` (folder), ``key``,
    ``settings`` (an :class:`ArchiveSettings`); a segment also has ``blocks``
    ``(first, stop)``. A file task writes ``<key>.csv``, ``<key>.json``
    (``<key>.png``) and the full-precision part table, each atomically, and returns
    ``{"status": "done", "summary": ..., "outputs": [...], "hash": ...}``; a bad
    recording gives ``{"status": "failed", "error": message}`` (never raises for it).
    A segment task returns the detections of its blocks (:func:`detect_segment`).
    """
    try:
        if task["kind"] == "segment":
            # the first segment hashes the file (before reading it), on a worker
            h = _hash_or_none(task["path"]) if task["blocks"][0] == 0 else None
            seg = detect_segment(task["plan"], *task["blocks"])
            return {"status": "done", "segment": seg, "hash": h}
        if task["kind"] == "finish":
            return finish_segments(task)
        if task["kind"] == "render":
            return render_outputs(task)
        t0 = time.perf_counter()
        h = _hash_or_none(task["path"])  # before reading: the hash is of what was analysed
        table, summary = _analyse_whole(task)
        return _write_outputs(task, table, summary, h, time.perf_counter() - t0)
    except BounceLabError as exc:
        return {"status": "failed", "error": flag_words(str(exc), "analyse")}
    except RecursionError as exc:
        return {"status": "failed", "error": f"{task['path']}: {type(exc).__name__}"}
    except Exception as exc:
        # the environment (disk full, permission, out of memory) fails this file only
        env = environment_error(exc)
        if env is None:
            raise
        return {"status": "failed", "error": f"{task['path']}: {env}"}


def _hash_or_none(path) -> str | None:
    try:
        return file_hash(path)
    except OSError:  # missing or unreadable: the reader gives the error message
        return None


def _analyse_whole(task: dict) -> tuple[pd.DataFrame, dict]:
    from acoustics.pipeline import analyse_recording

    speed, launch, desc, variants = _hooks(task["settings"])
    table, summary = analyse_recording(
        task["path"],
        speed_from_dtau=speed,
        launch_speed_from_dtau=launch,
        speed_variants=variants,
        **task["settings"].options,
    )
    summary["speed_model"] = desc
    return table, summary


def plan_outputs(path, key: str, out, settings: ArchiveSettings):
    """The :class:`bouncelab.outputs.OutputPlan` of one recording of an archive.

    ``<key>.csv``, ``<key>.json``, with ``plot`` ``<key>.png``, with ``report``
    ``<key>.html``, and the part table of ``impacts.parquet``; the recording is the
    plan's input (an output that is the input is refused).
    """
    from bouncelab.outputs import OutputPlan

    out = Path(out)
    plan = OutputPlan(inputs=[path])
    plan.add(out / f"{key}.csv", option="--out")
    if settings.plot:
        plan.add(out / f"{key}.png", option="--plot", formats="plot")
    if settings.report:
        plan.add(out / f"{key}.html", option="--report")
    plan.add(_part_path(out, key), option="--out")
    plan.add(out / f"{key}.json", option="--out")  # last: moved into place last
    return plan


def check_outputs(inputs: list[tuple[Path, str]], out, settings: ArchiveSettings) -> None:
    """Check every output of a run before anything is read or written.

    Each recording's :func:`plan_outputs` (names within the file system's limits, folders
    that can be written, no output a folder), and across the run: no output is any of the
    recordings (paths and inodes: links count) and the run's own files
    (``manifest.sqlite``, ``impacts.parquet``, ``index.html`` with ``report``) are
    neither recordings nor a recording's output.

    Raises
    ------
    OutputError
        Naming the option and the file.
    """
    from bouncelab.errors import OutputError
    from bouncelab.outputs import OutputPlan

    out = Path(out)
    run = OutputPlan(inputs=[p for p, _ in inputs])
    run.add(out / MANIFEST_NAME, option="--out")
    run.add(out / TABLE_NAME, option="--out")
    if settings.report and len(inputs) > 1:
        run.add(out / INDEX_NAME, option="--report")
    run.check()  # few files against all inputs
    real, nodes = {}, {}
    for p, _ in inputs:
        with contextlib.suppress(OSError):
            real[os.path.realpath(p)] = p
            st = os.stat(p)
            nodes[(st.st_dev, st.st_ino)] = p
    own = {os.path.realpath(q): opt["option"] for q, opt in run.outputs}
    for path, key in inputs:
        plan = plan_outputs(path, key, out, settings).check()
        for q, spec in plan.outputs:
            r = os.path.realpath(q)
            inp = real.get(r)
            if inp is None:
                with contextlib.suppress(OSError):
                    st = os.stat(q)
                    inp = nodes.get((st.st_dev, st.st_ino))
            if inp is not None:
                raise OutputError(
                    f"{spec['option']} {q}: is the input {inp}; writing it would destroy the input"
                )
            if r in own:
                raise OutputError(
                    f"{spec['option']} {q}: the output of {path} is also the run's {Path(q).name}; "
                    "rename the recording or choose another --out"
                )


def _write_outputs(task: dict, table: pd.DataFrame, summary: dict, h: str, elapsed: float) -> dict:
    """Per-recording outputs (:func:`plan_outputs`), moved into place together."""
    from bouncelab import validate
    from bouncelab.outputs import write_csv, write_json

    out, key, settings = Path(task["out"]), task["key"], task["settings"]
    path = Path(task["path"])
    validate.check_finite_table(table, what=f"{path}: the impact table")
    plan = plan_outputs(path, key, out, settings)
    with plan:
        write_csv(table, out / f"{key}.csv", plan=plan, na_rep="", float_format="%.10g")
        _write_views(plan, out, key, path, table, summary, settings.views(key))
        _plain(table).to_parquet(plan.tmp(_part_path(out, key)), index=False)
        write_json(summary, out / f"{key}.json", plan=plan)
    outputs = [q.relative_to(out).as_posix() for q, _ in plan.outputs if q.parent.name != PARTS_DIR]
    return {
        "status": "done",
        "summary": summary,
        "outputs": outputs,
        "hash": h,
        "elapsed_s": elapsed,
    }


def _write_views(plan, out: Path, key: str, path: Path, table, summary: dict, views) -> None:
    """Write the figure (``<key>.png``) and/or the report page (``<key>.html``) named in
    ``views`` into ``plan``; both read the recording (waveform, snippets), not detect."""
    from bouncelab.outputs import save_figure, write_text

    if f"{key}.png" in views:
        from acoustics import io
        from acoustics.figures import analysis_figure

        wave = io.read_envelope(path, channel=summary["channel"])
        fig = analysis_figure(table, waveform=wave, title=f"{path.name}: {len(table)} impacts")
        save_figure(fig, out / f"{key}.png", plan=plan)
    if f"{key}.html" in views:
        from acoustics.report import report_html

        write_text(report_html(table, summary, recording=path), out / f"{key}.html", plan=plan)


def render_outputs(task: dict) -> dict:
    """A ``"render"`` task: write a done recording's missing PNG/HTML from its stored results.

    The recording was analysed with the same settings and is unchanged
    (:func:`_missing_outputs`); its impact table is read from the full-precision table
    part and its summary from ``<key>.json``, so nothing is detected again -- only the
    recording's samples are read for the waveform and the per-impact snippets. ``task``
    has ``path, out, key, settings`` and ``missing`` (file names relative to ``out``).

    Returns
    -------
    dict
        ``{"status": "rendered", "outputs": missing, "summary": ...}``; the caller adds
        ``missing`` to the recording's outputs in the manifest and keeps the rest of its
        row (the analysis' time and figures).
    """
    from bouncelab.outputs import OutputPlan

    out, key, missing = Path(task["out"]), task["key"], task["missing"]
    path = Path(task["path"])
    table = pd.read_parquet(_part_path(out, key))
    summary = json.loads((out / f"{key}.json").read_text())
    plan = OutputPlan(inputs=[path])
    for name in missing:
        if name.endswith(".png"):
            plan.add(out / name, option="--plot", formats="plot")
        else:
            plan.add(out / name, option="--report")
    with plan:
        _write_views(plan, out, key, path, table, summary, missing)
    return {"status": "rendered", "outputs": list(missing), "summary": summary}


def _plain(table: pd.DataFrame) -> pd.DataFrame:
    t = table.copy(deep=False)
    t.attrs = {}  # parquet stores attrs as JSON metadata: keep the table alone
    return t


def _part_path(out: Path, key: str) -> Path:
    # named by a hash of the key: any key (deep sub-path, long name) gives a short name
    name = hashlib.blake2b(key.encode(), digest_size=16).hexdigest()
    return Path(out) / PARTS_DIR / f"{name}.parquet"


# -------------------------------------------------------------------------- long files
@dataclasses.dataclass
class Segment:
    """Detections of blocks ``first`` to ``stop - 1`` of one recording (:func:`detect_segment`).

    ``start_state``: the detector state the segment started from (after the warm-up
    block ``first - 1``); ``parts[i]``, ``states[i]``, ``n_end[i]``, ``last[i]``: the
    impacts of block ``first + i``, the state after it, the end of its samples, whether
    it was the last block; ``det``: the detector after block ``stop - 1``.
    """

    first: int
    start_state: dict
    parts: list
    states: list
    n_end: list
    last: list
    det: object
    elapsed_s: float


def _state(det) -> dict:
    """Everything the detector carries between blocks (all its attributes), copied."""
    import copy

    return copy.deepcopy(vars(det))


def _same(a, b) -> bool:
    """Exact equality of nested states (arrays by dtype, shape and bytes)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return type(a) is type(b) and len(a) == len(b) and all(map(_same, a, b))
    if isinstance(a, float) and isinstance(b, float):
        return np.float64(a).tobytes() == np.float64(b).tobytes()
    return type(a) is type(b) and a == b


def detect_segment(plan, first: int, stop: int) -> Segment:
    """Detect blocks ``first`` to ``stop - 1`` of ``plan`` with a fresh detector.

    For ``first > 0`` the detector is first run on block ``first - 1`` (a warm-up whose
    impacts are dropped) so that its state at block ``first`` is, in all but rare cases,
    the serial one; :func:`merge_segments` checks that exactly.
    """
    from acoustics.pipeline import detect_blocks

    t0 = time.perf_counter()
    det = plan.detector()
    if first > 0:
        for _ in detect_blocks(plan, det, first - 1, first):
            pass
    seg = Segment(first, _state(det), [], [], [], [], None, 0.0)
    for _k, part, n_end, last in detect_blocks(plan, det, first, stop):
        seg.parts.append(part)
        seg.states.append(_state(det))
        seg.n_end.append(n_end)
        seg.last.append(last)
    seg.det = det
    seg.elapsed_s = time.perf_counter() - t0
    return seg


def merge_segments(plan, segments: list[Segment]) -> tuple[list, object, int, int]:
    """Per-block detections of the whole recording, equal to the serial run bit for bit.

    Walks the seams in order: where a segment started from another state than the serial
    run has at its first block, its blocks are re-detected here with the serial state
    until the state after a block agrees with the segment's (from there on the segment's
    results are the serial ones). Returns ``(parts, det, n_total, n_redone)``: the
    impacts per block, the detector after the last block, the frames decoded and the
    number of blocks re-detected.
    """
    import copy

    from acoustics.pipeline import detect_blocks

    parts, n_end, last = [], [], []
    det, n_redone = None, 0
    for seg in segments:
        if seg.first != len(parts):
            raise RuntimeError(f"segments do not tile the blocks (gap at block {len(parts)})")
        if det is None or _same(_state(det), seg.start_state):
            parts += seg.parts
            n_end += seg.n_end
            last += seg.last
            det = seg.det
            continue
        det = copy.deepcopy(det)
        agreed = False
        stop = seg.first + len(seg.parts)
        for k, part, end, is_last in detect_blocks(plan, det, seg.first, stop):
            n_redone += 1
            parts.append(part)
            n_end.append(end)
            last.append(is_last)
            i = k - seg.first
            if _same(_state(det), seg.states[i]):
                parts += seg.parts[i + 1 :]
                n_end += seg.n_end[i + 1 :]
                last += seg.last[i + 1 :]
                det, agreed = seg.det, True
                break
        if not agreed and len(parts) != stop:
            raise RuntimeError("re-detection read fewer blocks than the segment")
    if not last or not last[-1] or any(last[:-1]):
        raise RuntimeError(f"block plan of {plan.path} does not match the file's blocks")
    return parts, det, max(n_end), n_redone


# ------------------------------------------------------------------------------ the table
def write_table(out: Path, keys: list[str], path: Path) -> int:
    """Write the archive table of the part tables of ``keys`` (in order) to ``path``.

    Columns: ``file`` (output key), ``drop_id`` (drop number in this table, from 0),
    ``impact_id`` (row number), then the columns of
    :data:`acoustics.pipeline.TABLE_COLUMNS` (``sequence``, ``i`` are per recording).
    Streamed one recording at a time (a parquet row group each): memory stays that of
    the largest recording's table, whatever the size of the archive. Returns the rows.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from acoustics.pipeline import DOUBLE_COLUMNS, TABLE_COLUMNS

    types = {
        "file": pa.string(),
        "drop_id": pa.int64(),
        "impact_id": pa.int64(),
        "flag": pa.string(),
    }
    writer, n_rows, n_drops = None, 0, 0
    try:
        for key in keys:
            t = pd.read_parquet(_part_path(out, key))
            # drops numbered in order of appearance (sequence labels are sorted per file)
            _, inv = np.unique(t["sequence"].to_numpy(), return_inverse=True)
            head = {
                "file": pd.Series([key] * len(t), dtype=object),
                "drop_id": (inv + n_drops).astype(np.int64),
                "impact_id": np.arange(n_rows, n_rows + len(t), dtype=np.int64),
            }
            cols = [c for c in TABLE_COLUMNS if c in t]  # the double-contact pair if tested
            df = pd.concat([pd.DataFrame(head), t[cols].reset_index(drop=True)], axis=1)
            n_drops += int(inv.max()) + 1 if len(t) else 0
            n_rows += len(t)
            if writer is None:
                schema = pa.Schema.from_pandas(df, preserve_index=False)
                schema = pa.schema(
                    [pa.field(f.name, types.get(f.name, f.type)) for f in schema],
                    metadata=schema.metadata,
                )
                writer = pq.ParquetWriter(path, schema)
            writer.write_table(pa.Table.from_pandas(df, schema=schema, preserve_index=False))
        if writer is None:  # no recording done: an empty table with the columns
            cols = {
                c: pd.Series([], dtype=object if c in ("file", "flag") else float)
                for c in ["file", "drop_id", "impact_id", *TABLE_COLUMNS]
                if c not in DOUBLE_COLUMNS
            }
            pd.DataFrame(cols).to_parquet(path, index=False)
    finally:
        if writer is not None:
            writer.close()
    return n_rows


def read_impacts(path: str | os.PathLike) -> pd.DataFrame:
    """Read an ``impacts.parquet`` written by :func:`analyse_archive`.

    Raises
    ------
    ParameterError
        Not a readable parquet file.
    """
    try:
        return pd.read_parquet(path)
    except (OSError, ValueError) as exc:
        raise ParameterError(f"{path}: not a readable parquet table ({exc})") from None
    except Exception as exc:  # pyarrow.lib.ArrowInvalid derives from ValueError; others
        raise ParameterError(f"{path}: not a readable parquet table ({exc})") from None


def drops_table(path: str | os.PathLike) -> pd.DataFrame:
    """An ``impacts.parquet`` as one impact table: ``sequence`` numbers the drops of all files.

    The per-recording ``sequence`` labels repeat across files; Eq. (2) and the budget
    work per drop, so ``sequence`` becomes ``drop_id`` (unique in the table).
    """
    tab = read_impacts(path)
    missing = [c for c in ("file", "drop_id", "sequence") if c not in tab.columns]
    if missing:
        raise ParameterError(
            f"{path}: missing column(s) {missing}: not an impacts.parquet of `bouncelab analyse`"
        )
    tab = tab.copy()
    tab["sequence"] = tab["drop_id"].to_numpy()
    return tab


# ------------------------------------------------------------------------------ executors
class _Local:
    """Tasks on a process pool (or, with one job, one after the other in this process).

    :meth:`submit` may be called while :meth:`results` is being iterated (the merge of
    a long recording's segments is submitted when its last segment is in).
    """

    def __init__(self, jobs: int):
        self.jobs = jobs
        self.pool = None
        self.pending: dict = {}  # future -> task id
        self.queue: list = []  # one job: (task id, task) still to run
        if jobs > 1:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            methods = mp.get_all_start_methods()
            ctx = mp.get_context("forkserver" if "forkserver" in methods else "spawn")
            if ctx.get_start_method() == "forkserver":
                # the server imports and warms the numba kernels once; workers fork warm
                ctx.set_forkserver_preload(["bouncelab._warm"])
            self.pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx)
            for _ in range(jobs):  # start the forkserver and workers while the caller plans
                self.pool.submit(int)

    def submit(self, tid: int, task: dict, *, first: bool = False) -> None:
        if self.pool is None:
            self.queue.insert(0 if first else len(self.queue), (tid, task))
        else:
            self.pending[self.pool.submit(analyse_task, task)] = tid

    def results(self) -> Iterator[tuple[int, dict]]:
        from concurrent.futures import FIRST_COMPLETED, wait

        while self.queue or self.pending:
            if self.pool is None:
                tid, task = self.queue.pop(0)
                yield tid, analyse_task(task)
                continue
            done, _ = wait(list(self.pending), return_when=FIRST_COMPLETED)
            for f in done:
                yield self.pending.pop(f), f.result()

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)


class _Dask:
    """The same interface on a ``dask.distributed`` cluster at ``address``."""

    def __init__(self, address: str):
        try:
            from dask.distributed import Client, as_completed
        except ImportError:
            raise ParameterError(
                "--scheduler needs dask.distributed: pip install 'bouncelab[dask]'"
            ) from None
        try:
            self.client = Client(address)  # timeout: distributed.comm.timeouts.connect
        except (OSError, TimeoutError, ValueError) as exc:
            raise ParameterError(f"--scheduler {address}: cannot connect ({exc})") from None
        self.jobs = sum(self.client.nthreads().values()) or 1
        self.done = as_completed()
        self.ids: dict = {}
        import uuid

        self.run = uuid.uuid4().hex

    def submit(self, tid: int, task: dict, *, first: bool = False) -> None:
        f = self.client.submit(
            analyse_task,
            task,
            pure=False,
            key=f"bouncelab-{self.run}-{tid}",
            priority=1 if first else 0,
        )
        self.ids[f.key] = tid
        self.done.add(f)

    def results(self) -> Iterator[tuple[int, dict]]:
        for f in self.done:
            yield self.ids.pop(f.key), f.result()

    def close(self) -> None:
        self.client.close()


# ---------------------------------------------------------------------------- the archive
def analyse_archive(
    inputs: list[tuple[Path, str]],
    *,
    out: str | os.PathLike,
    settings: ArchiveSettings,
    jobs: int | None = None,
    scheduler: str | None = None,
    split_s: float = SPLIT_S,
    progress: bool = False,
    on_result: Callable[[str, dict], None] | None = None,
) -> dict:
    """Analyse recordings into ``out``: resumable, in parallel, with one merged table.

    Parameters
    ----------
    inputs : list of (Path, str)
        Recordings and their output keys (:func:`expand_inputs`).
    out : path
        Output folder: per recording ``<key>.csv``, ``<key>.json`` (``<key>.png``,
        ``<key>.html``), and ``manifest.sqlite``, ``impacts.parquet`` (``index.html``
        with ``settings.report`` and more than one recording).
    settings : ArchiveSettings
        The analysis of each recording.
    jobs : int, optional
        Worker processes (default :func:`default_jobs`); 1 runs in this process.
    scheduler : str, optional
        Address of a ``dask.distributed`` scheduler (``tcp://host:8786``): the tasks run
        there (the workers must see the same paths) instead of a local pool.
    split_s : float
        Recordings longer than this (s) are split into segments of blocks when more
        than one worker runs; the result is the same bit for bit.
    progress : bool
        Show a progress bar (files, hours of audio, ETA) on stderr.
    on_result : callable, optional
        ``on_result(key, result)`` after each recording (done or failed).

    Returns
    -------
    dict
        ``n_files, n_done, n_failed, n_skipped, n_impacts, audio_s`` (this run),
        ``elapsed_s, x_real_time, jobs, failed`` (list of ``(path, error)``),
        ``summaries`` (of the recordings analysed now, in input order), ``files`` (per
        input in order: ``key, path, name, status`` (done/skipped/failed), ``summary``,
        ``error``), ``table`` (path of impacts.parquet; None when the run did nothing
        into a folder it created, which it then removed again).

    Raises
    ------
    ParameterError
        Another run holds the output folder; a scheduler cannot be reached.
    OutputError
        An output that cannot be written or would overwrite an input
        (:func:`check_outputs`, before anything is read or written).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out {out} exists and is not a folder")
    check_outputs(inputs, out, settings)  # before anything is created
    paths = [p for p, _ in inputs]
    keys = [k for _, k in inputs]
    t0 = time.perf_counter()
    created = _missing_folders(out)
    with output_lock(out):
        _sweep_temporaries(out)
        manifest = Manifest(out / MANIFEST_NAME)
        try:
            res = _run(
                paths, keys, out, settings, manifest, jobs, scheduler, split_s, progress, on_result
            )
            # every recording done into this folder with these settings: inputs first
            done = [
                r["key"]
                for r in manifest.rows()
                if r["status"] == "done"
                and r["settings"] in settings.digests()
                and _part_path(out, r["key"]).is_file()
            ]
            order = {k: j for j, k in enumerate(keys)}
            done.sort(key=lambda k: (order.get(k, len(order)), k))
            from bouncelab.outputs import atomic_path

            with atomic_path(out / TABLE_NAME) as tmp:
                n_rows = write_table(out, done, tmp)
            if settings.report and len(inputs) > 1:
                write_index(out, res["files"])
        finally:
            manifest.close()
        removed = bool(created) and not done and not (settings.report and len(inputs) > 1)
        if removed:
            # nothing came of a run into a new folder (a bad recording): leave no folder
            _remove_run_files(out, created)
    res["elapsed_s"] = time.perf_counter() - t0
    res["x_real_time"] = res["audio_s"] / res["elapsed_s"] if res["elapsed_s"] > 0 else None
    res["table"] = None if removed else str(out / TABLE_NAME)
    res["n_table_impacts"] = n_rows
    return res


def _missing_folders(out: Path) -> list[Path]:
    """``out`` and its ancestors that do not exist yet (innermost first)."""
    missing, p = [], out.absolute()
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    return missing


def _remove_run_files(out: Path, created: list[Path]) -> None:
    """Remove the bookkeeping of a run that did nothing and the folders it created.

    Called holding the lock (the lock file goes last; a concurrent run that opened it
    meanwhile was refused, its lock being non-blocking).
    """
    for name in (TABLE_NAME, MANIFEST_NAME, f"{MANIFEST_NAME}-journal", LOCK_NAME):
        with contextlib.suppress(OSError):
            (out / name).unlink()
    with contextlib.suppress(OSError):
        (out / PARTS_DIR).rmdir()
    for d in created:  # innermost first; a folder someone else wrote into stays
        with contextlib.suppress(OSError):
            d.rmdir()


def write_index(out: Path, files: list[dict]) -> None:
    """``out/index.html``: one line per recording (:func:`acoustics.report.write_index`).

    ``files`` as ``analyse_archive(...)["files"]``: recordings done now or before link to
    their ``<key>.html`` (flag counts from their CSV), failed ones show the error.
    """
    from acoustics.report import write_index as write_index_page

    rows = []
    for f in files:
        row = {"name": f["name"]}
        if f["status"] == "failed" or f.get("summary") is None:
            row["error"] = f.get("error") or "no summary (outputs missing)"
        else:
            row.update(href=f"{f['key']}.html", summary=f["summary"])
            with contextlib.suppress(OSError, ValueError):
                row["table"] = pd.read_csv(out / f"{f['key']}.csv", dtype={"flag": str})
        rows.append(row)
    write_index_page(out / INDEX_NAME, rows)


def _sweep_temporaries(out: Path) -> None:
    """Remove the temporary files a killed run left (``.<name>.<random>.part<suffix>``).

    Called under the lock: no other run is writing; a run killed by a signal that
    cannot be caught (``kill -9``) has no chance to remove its own.
    """
    for p in out.rglob(".*.part*"):
        if p.is_file():
            with contextlib.suppress(OSError):
                p.unlink()


def _run(paths, keys, out, settings, manifest, jobs, scheduler, split_s, progress, on_result):
    digest = settings.digest()
    todo, n_skipped = [], 0
    renders: list[dict] = []  # done before: only the missing PNG/HTML to write
    rows: dict[str, dict] = {}
    summaries: dict[int, dict] = {}
    fresh: list[int] = []  # recordings analysed in this run
    skipped: set[int] = set()  # done before, unchanged
    for i, (path, key) in enumerate(zip(paths, keys, strict=True)):
        try:
            rows[key] = manifest.get(key)
            missing = _missing_outputs(rows[key], path, out, settings)
            stat = _stat(path)
        except OSError:
            missing, stat = None, (None, None)
        if missing is None:
            todo.append((i, path, key, stat))
            continue
        n_skipped += 1
        skipped.add(i)
        with contextlib.suppress(OSError, ValueError):
            summaries[i] = json.loads((out / f"{key}.json").read_text())
        if missing:
            renders.append(
                {
                    "kind": "render",
                    "path": str(path),
                    "out": str(out),
                    "key": key,
                    "settings": settings,
                    "index": i,
                    "missing": missing,
                }
            )
    if scheduler:
        ex = _Dask(scheduler)
    else:  # nothing to do, or one file that runs whole: no pool to start
        one = len(todo) + len(renders) == 1 and (renders or _duration_s(todo[0][1]) <= split_s)
        ex = _Local((jobs or default_jobs()) if (todo or renders) and not one else 1)
    res = {
        "n_files": len(paths),
        "n_done": 0,
        "n_failed": 0,
        "n_skipped": n_skipped,
        "n_rendered": 0,
        "n_impacts": 0,
        "audio_s": 0.0,
        "jobs": ex.jobs,
        "failed": [],
    }
    try:
        stats = {key: st for _, _, key, st in todo}
        tasks, sizes = _plan_tasks(todo, out, settings, split_s if ex.jobs > 1 else np.inf)
        tasks += renders  # last: analyses first, the pages of finished ones after
        bar = _progress_bar(sum(sizes.values()), len(todo) + len(renders), progress)
        assembler = _Assembler(tasks)
        for tid, t in enumerate(tasks):
            ex.submit(tid, t)
        for tid, result in ex.results():
            for j, (path, key), rec in assembler.add(tid, result):
                if rec.get("kind") == "finish":  # all segments in: merge them on a worker
                    assembler.tasks.append(rec)
                    ex.submit(len(assembler.tasks) - 1, rec, first=True)
                    continue
                if key not in stats:  # a render task: the analysis stays as recorded
                    _record_render(manifest, rows[key], rec, digest, res, j, path, skipped)
                    if on_result is not None:
                        on_result(key, rec)
                    continue
                row = {
                    "key": key,
                    "path": str(path),
                    "settings": digest,
                    "finished": time.time(),
                }
                size, mtime = stats[key]  # from before the analysis: a change redoes it
                row.update(size=size, mtime_ns=mtime, hash=rec.get("hash"))
                if rec["status"] == "done":
                    s = rec["summary"]
                    row.update(
                        status="done",
                        n_impacts=s["n_impacts"],
                        duration_s=s["duration_s"],
                        elapsed_s=rec["elapsed_s"],
                        outputs=json.dumps(rec["outputs"]),
                    )
                    res["n_done"] += 1
                    summaries[j] = s
                    fresh.append(j)
                else:
                    row.update(status="failed", error=rec["error"])
                    res["n_failed"] += 1
                    res["failed"].append((str(path), rec["error"]))
                manifest.record(row)  # committed: the outputs are in place already
                if on_result is not None:
                    on_result(key, rec)
                bar.update(sizes.get(key, 0.0) / 3600)
                bar.set_postfix_str(
                    f"files {res['n_done'] + res['n_failed']}/{len(todo)}"
                    + (f", {res['n_failed']} failed" if res["n_failed"] else "")
                )
        bar.close()
    finally:
        ex.close()
    fresh.sort()  # sums in input order: the same figures from any number of jobs
    res["n_impacts"] = sum(summaries[j]["n_impacts"] for j in fresh)
    res["audio_s"] = float(sum(summaries[j]["duration_s"] for j in fresh))
    res["summaries"] = [summaries[j] for j in sorted(summaries)]
    errors, done_now = dict(res["failed"]), set(fresh)
    res["files"] = [
        {
            "key": key,
            "path": str(path),
            "name": f"{key}{path.suffix}",
            "status": "done" if i in done_now else ("skipped" if i in skipped else "failed"),
            "summary": summaries.get(i),
            "error": errors.get(str(path)),
        }
        for i, (path, key) in enumerate(zip(paths, keys, strict=True))
    ]
    return res


def _record_render(manifest, row, rec, digest, res, j, path, skipped) -> None:
    """Book a render task's result: its outputs added to the recording's manifest row (the
    analysis' time and figures kept); a failure makes the recording failed in this run's
    counts (the analysis stays done in the manifest)."""
    if rec["status"] != "rendered":
        res["n_skipped"] -= 1
        skipped.discard(j)
        res["n_failed"] += 1
        res["failed"].append((str(path), rec["error"]))
        return
    listed = json.loads(row["outputs"] or "[]")
    outputs = listed + [o for o in rec["outputs"] if o not in listed]
    manifest.record({**row, "settings": digest, "outputs": json.dumps(outputs)})
    res["n_rendered"] += 1


def _progress_bar(total_h: float, n_files: int, show: bool):
    import shutil

    from tqdm import tqdm

    cols = shutil.get_terminal_size(fallback=(100, 24)).columns  # a pty without a size: 100
    return tqdm(
        ncols=cols if cols >= 40 else 100,
        total=round(total_h, 4),
        desc=f"analyse {n_files} files",
        unit="h audio",
        unit_scale=False,
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} h audio "
        "[{elapsed}<{remaining}, {rate_fmt}{postfix}]",
        disable=not show,
        file=sys.stderr,
    )


def _duration_s(path: Path) -> float:
    from acoustics import io

    try:
        info = io.probe(path)
        return info.n_frames / info.fs_Hz
    except BounceLabError:
        return 0.0


def _plan_tasks(todo, out, settings, split_s):
    """Tasks for the recordings to do: whole files, long ones as segments; longest first."""
    tasks, sizes = [], {}
    for j, path, key, _ in todo:
        sizes[key] = _duration_s(path)
        base = {"path": str(path), "out": str(out), "key": key, "settings": settings, "index": j}
        plan = None
        if sizes[key] > split_s:
            plan = _segment_plan(path, settings)
        if plan is None:
            tasks.append({**base, "kind": "file"})
            continue
        n_blocks = plan.n_blocks
        per = max(1, int(np.ceil(split_s / plan.block_s)))
        for first in range(0, n_blocks, per):
            tasks.append(
                {
                    **base,
                    "kind": "segment",
                    "plan": plan,
                    "blocks": (first, min(first + per, n_blocks)),
                }
            )
    # longest first: the pool stays busy to the end (files are seconds to hours long)
    order = sorted(
        range(len(tasks)),
        key=lambda i: -(sizes[tasks[i]["key"]] if tasks[i]["kind"] == "file" else split_s),
    )
    return [tasks[i] for i in order], sizes


def _segment_plan(path: Path, settings: ArchiveSettings):
    """The block plan of a long recording, or None to analyse it whole (errors, formats)."""
    from acoustics.pipeline import plan_recording

    try:
        plan = plan_recording(path, **settings.options)
    except BounceLabError:
        return None  # the whole-file task reports the error
    return plan if plan.splittable else None


class _Assembler:
    """Collects task results; yields ``(index, (path, key), record)`` per finished file.

    A file task's record is its result. When the last segment of a long recording is
    in, the record is a ``"finish"`` task (merge and outputs, :func:`finish_segments`)
    for the caller to submit; its result is then the recording's record.
    """

    def __init__(self, tasks: list[dict]):
        self.tasks = tasks
        self.pending: dict[str, dict] = {}
        for t in tasks:
            if t["kind"] == "segment":
                self.pending.setdefault(t["key"], {"n": 0, "got": {}, "failed": None, "hash": None})
                self.pending[t["key"]]["n"] += 1

    def add(self, k: int, result: dict):
        t = self.tasks[k]
        ident = (t["index"], (Path(t["path"]), t["key"]))
        if t["kind"] != "segment":
            yield *ident, result
            return
        p = self.pending[t["key"]]
        if result["status"] != "done":
            p["failed"] = result
        else:
            p["got"][t["blocks"][0]] = result["segment"]
            if t["blocks"][0] == 0:
                p["hash"] = result["hash"]
        p["n"] -= 1
        if p["n"] > 0:
            return
        del self.pending[t["key"]]
        if p["failed"] is not None:
            yield *ident, p["failed"]
            return
        segments = [p["got"][f] for f in sorted(p["got"])]
        fin = {k: v for k, v in t.items() if k != "blocks"}
        yield *ident, {**fin, "kind": "finish", "segments": segments, "hash": p["hash"]}


def finish_segments(task: dict) -> dict:
    """A ``"finish"`` task: merge a long recording's segments exactly and write its outputs.

    The record is that of a whole-file task; the summary also has ``n_segments`` and
    ``n_blocks_redetected`` (blocks re-detected at seams where the state differed).
    """
    from acoustics.pipeline import finish_recording

    t0 = time.perf_counter()
    plan, segments = task["plan"], task["segments"]
    parts, det, n_total, n_redone = merge_segments(plan, segments)
    speed, launch, desc, variants = _hooks(task["settings"])
    table, summary = finish_recording(
        plan,
        parts,
        det,
        n_total,
        speed_from_dtau=speed,
        launch_speed_from_dtau=launch,
        speed_variants=variants,
    )
    elapsed = sum(s.elapsed_s for s in segments) + time.perf_counter() - t0
    summary["elapsed_s"] = elapsed  # summed over the workers
    summary["x_real_time"] = summary["duration_s"] / elapsed if elapsed > 0 else None
    summary["speed_model"] = desc
    summary["n_segments"] = len(segments)
    summary["n_blocks_redetected"] = n_redone
    return _write_outputs(task, table, summary, task["hash"], elapsed)
