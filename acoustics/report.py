"""One self-contained HTML page per analysed recording that shows every pick.

:func:`write_report` writes the page of one recording, :func:`write_index` the index of a
batch; ``bouncelab analyse --report`` calls both. The page works offline from one file:
no network, no server, no plotting library. It holds

- the whole waveform with every impact marked and coloured by its flags, zoomable
  (mouse wheel or buttons; drag to pan; click a mark to go to its panel);
- eps against V with error bars, the running median and 5 % / 95 % quantiles
  (seed paper Fig. 2, top) and V against time per drop;
- a gallery with one panel per impact: the signal +-2 ms around tau (raw and high-passed
  with the detector's filter), the pick, its +-tau_err band, the local background level
  (``amplitude / 10**(snr_dB/20)``, the detector's noise estimate), SNR and flags;
  flagged and faint impacts first; the detections the sequence tracker rejected
  (``summary["rejected_tau_s"]``) and the detector's weak clutter
  (``summary["clutter_tau_s"]``) in a section of their own;
- the summary (settings, counts, notes, speed) and the impact table, sortable and
  filtered by flag.

Why no plotting library: the data are embedded as compact JSON with base64 int16 samples
(about 2.7 bytes per sample) and drawn on ``<canvas>`` by ~300 lines of inline
JavaScript. A 1008-impact page is 1.99 MB and is drawn 0.6 s after navigation starts
(benchmarks/bench_report.py); one matplotlib PNG per panel is ~10 kB each (10 MB for
1000), and an inlined plotly.js alone is ~3.7 MB minified (basic bundle ~1 MB, as
reported by projects that trimmed it; not measured here) before any data.

Every boolean column of the table (e.g. a future ``faint``) counts as a flag when true,
as does each ``;``-separated entry of ``flag``; other extra columns are shown in the
table.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd

from acoustics import onset
from acoustics.figures import SUSPECT_FLAGS, _speed_window
from model.atomic import atomic_path
from model.errors import ParameterError
from model.stats import running_quantiles

__all__ = ["report_html", "write_report", "index_html", "write_index", "impact_flags"]

HALF_WINDOW_S = 2e-3  # gallery panels: +-2 ms around tau (onset and first ring)
HP_CONTEXT_S = 0.03  # 30 ms before a panel to let the high-pass settle (1 kHz: ~3 ms)
N_ENVELOPE = 100_000  # overview buckets: 6 ms each for 10 min, ~full rate for 10 s
_INFO_FLAGS = {"end"}  # flags that do not move an impact to the front of the gallery
_ASSET = Path(__file__).with_name("report_assets")
_BLOCK_FRAMES = 2**21  # frames per block when scanning a file (bounded memory)


def impact_flags(table: pd.DataFrame) -> list[list[str]]:
    """The flags of each impact: entries of ``flag`` and the names of true boolean columns."""
    n = len(table)
    out = [[] for _ in range(n)]
    if "flag" in table:
        for j, f in enumerate(table["flag"].fillna("").astype(str)):
            out[j] = [x for x in f.split(";") if x]
    for col in table.columns:
        if col != "flag" and pd.api.types.is_bool_dtype(table[col]):
            for j in np.flatnonzero(table[col].to_numpy()):
                if col not in out[j]:
                    out[j].append(col)
    return out


def _rank(flags: list[str]) -> int:
    """Gallery order: suspect first, then faint, then other flags, then the rest."""
    f = set(flags)
    if f & SUSPECT_FLAGS:
        return 0
    if "faint" in f:
        return 1
    if f - _INFO_FLAGS:
        return 2
    return 3


def _b64_int16(x: np.ndarray) -> tuple[str, float]:
    """Samples as base64 little-endian int16 scaled to their peak, and the scale."""
    x = np.asarray(x, dtype=float)
    peak = float(np.max(np.abs(x))) if x.size else 0.0
    scale = peak / 32767 if peak > 0 else 1.0
    q = np.round(x / scale).astype("<i2")
    return base64.b64encode(q.tobytes()).decode("ascii"), scale


class _Scanner:
    """Collects, in one pass over the blocks of a recording, the min/max envelope and the
    sample windows around given times (raw and high-passed)."""

    def __init__(self, *, n_frames, fs_Hz, times_s, cutoff_Hz):
        self.fs = fs_Hz
        self.bucket = max(1, math.ceil(n_frames / N_ENVELOPE))
        self.n_buckets = max(1, math.ceil(n_frames / self.bucket))
        self.mn = np.zeros(self.n_buckets)
        self.mx = np.zeros(self.n_buckets)
        self.half = max(2, round(HALF_WINDOW_S * fs_Hz))
        self.pre = round(HP_CONTEXT_S * fs_Hz)
        t = np.asarray(times_s, dtype=float)
        self.centre = np.floor(t * fs_Hz).astype(np.int64)
        self.starts = self.centre - self.half
        self.raw = [None] * t.size
        self.hp = [None] * t.size
        self.cutoff = cutoff_Hz

    @property
    def overlap(self) -> int:
        return self.pre + 2 * self.half + 1

    def block(self, start: int, x: np.ndarray, lo: int, hi: int) -> None:
        """Block samples ``x`` from frame ``start``; the nominal range is ``[lo, hi)``
        (``lo`` a multiple of the bucket)."""
        core = x[lo - start : hi - start]
        nb = core.size // self.bucket
        b0 = lo // self.bucket
        if nb:
            xs = core[: nb * self.bucket].reshape(nb, self.bucket)
            self.mn[b0 : b0 + nb], self.mx[b0 : b0 + nb] = xs.min(axis=1), xs.max(axis=1)
        if core.size > nb * self.bucket:
            rest = core[nb * self.bucket :]
            self.mn[b0 + nb], self.mx[b0 + nb] = rest.min(), rest.max()
        for j in np.flatnonzero((self.centre >= lo) & (self.centre < hi)):
            s = int(self.starts[j])
            a = max(start, s - self.pre)
            b = min(start + x.size, s + 2 * self.half + 1)
            seg = x[a - start : b - start]
            win = np.full(2 * self.half + 1, np.nan)
            hwin = np.full(2 * self.half + 1, np.nan)
            k0 = max(s, a)
            if b > k0:
                # remove the offset before filtering: no step response in the window
                y = onset.highpass(
                    seg - seg[: max(1, k0 - a)].mean(), fs_Hz=self.fs, cutoff_Hz=self.cutoff
                )
                win[k0 - s : b - s] = seg[k0 - a :]
                hwin[k0 - s : b - s] = y[k0 - a :]
            self.raw[j], self.hp[j] = win, hwin


def _scan(source, *, fs_Hz, channel, times_s, cutoff_Hz) -> _Scanner:
    """Run :class:`_Scanner` over a signal in memory or a recording file (block-wise)."""
    if isinstance(source, np.ndarray):
        sc = _Scanner(n_frames=source.size, fs_Hz=fs_Hz, times_s=times_s, cutoff_Hz=cutoff_Hz)
        sc.block(0, source, 0, source.size)
        return sc
    from acoustics import io

    info = io.probe(source)
    sc = _Scanner(n_frames=info.n_frames, fs_Hz=info.fs_Hz, times_s=times_s, cutoff_Hz=cutoff_Hz)
    block = sc.bucket * max(1, _BLOCK_FRAMES // sc.bucket)
    it = io.iter_blocks(
        source, channel=channel, block_frames=block, overlap_frames=sc.overlap, info=info
    )
    for k, (start, x, last) in enumerate(it):
        lo = k * block
        sc.block(start, x, lo, start + x.size if last else lo + block)
    return sc


def _column(values) -> list:
    """A JSON-ready list: floats to 12 significant digits (10 ns at 1000 s), NaN as null."""
    arr = np.asarray(values)
    if arr.dtype.kind == "f":
        return [None if not math.isfinite(v) else float(f"{v:.12g}") for v in arr.tolist()]
    if arr.dtype.kind in "iub":
        return arr.tolist()
    return [
        "" if v is None or (isinstance(v, float) and math.isnan(v)) else str(v)
        for v in arr.tolist()
    ]


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if obj is None or isinstance(obj, bool | int | float | str):
        return obj
    return str(obj)


def _quantiles(table: pd.DataFrame) -> dict | None:
    V = table["V_mps"].to_numpy(float) if "V_mps" in table else np.zeros(0)
    e = table["eps"].to_numpy(float) if "eps" in table else np.zeros(0)
    ok = np.isfinite(V) & np.isfinite(e)
    if ok.sum() < 3:
        return None
    q = running_quantiles(V[ok], e[ok], dV_mps=_speed_window(V[ok]))
    return {c: _column(q[c]) for c in ("V_mps", "q05", "q50", "q95")}


def _payload(table, summary, *, source, fs_Hz, channel, title) -> dict:
    table = table.reset_index(drop=True)
    n = len(table)
    tau = table["tau_s"].to_numpy(float) if n else np.zeros(0)
    rejected = [float(t) for t in summary.get("rejected_tau_s", []) or []]
    clutter = [float(t) for t in summary.get("clutter_tau_s", []) or []]
    cutoff = float((summary.get("detector") or {}).get("highpass_Hz") or 1000.0)
    times = np.concatenate([tau, rejected, clutter])
    sc = _scan(source, fs_Hz=fs_Hz, channel=channel, times_s=times, cutoff_Hz=cutoff)
    flags = impact_flags(table)
    order = sorted(range(n), key=lambda j: (_rank(flags[j]), tau[j]))
    env_scale = max(float(np.max(np.abs(sc.mn))), float(np.max(np.abs(sc.mx))), 1e-300)
    wins = []
    for j in range(times.size):
        raw, sr = _b64_int16(np.nan_to_num(sc.raw[j]))
        hp, sh = _b64_int16(np.nan_to_num(sc.hp[j]))
        wins.append(
            {"s": int(sc.starts[j]), "t": float(times[j]), "raw": raw, "sr": sr, "hp": hp, "sh": sh}
        )
    return {
        "title": title,
        "fs": sc.fs,
        "n_frames": int(summary.get("n_samples") or sc.n_buckets * sc.bucket),
        "half": sc.half,
        "columns": {c: _column(table[c]) for c in table.columns},
        "flags": flags,
        "rank": [_rank(f) for f in flags],
        "order": order,
        "suspect": sorted(SUSPECT_FLAGS),
        "rejected": rejected,
        "clutter": clutter,
        "windows": wins,
        "env": {
            "bucket": sc.bucket,
            "scale": env_scale / 32767,
            "mn": base64.b64encode(np.round(sc.mn / env_scale * 32767).astype("<i2")).decode(),
            "mx": base64.b64encode(np.round(sc.mx / env_scale * 32767).astype("<i2")).decode(),
        },
        "quantiles": _quantiles(table) if n else None,
        "summary": _jsonable(summary),
    }


def _asset(name: str) -> str:
    return (_ASSET / name).read_text(encoding="utf-8")


def _embed_json(obj) -> str:
    # "</" would end the <script> element; "\u2028" is fine in JSON.parse
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")


def report_html(
    table: pd.DataFrame,
    summary: dict,
    *,
    recording: str | os.PathLike | None = None,
    signal: np.ndarray | None = None,
    fs_Hz: float | None = None,
    title: str | None = None,
) -> str:
    """The report page of one analysed recording as a string (see the module docstring).

    Parameters
    ----------
    table : DataFrame
        Impact table of :func:`acoustics.pipeline.analyse_recording` (extra columns are
        shown; boolean columns are flags).
    summary : dict
        Its summary (``rejected_tau_s``, ``clutter_tau_s``, ``detector``, ``channel``,
        ``path`` are used when present).
    recording : str or Path, optional
        The recording file (read block-wise, so any length). Default ``summary["path"]``.
    signal : ndarray, shape (n,), optional
        The analysed channel in memory instead of a file; needs ``fs_Hz``.
    fs_Hz : float, optional
        Sample rate of ``signal`` in Hz.
    title : str, optional
        Page title (default: the file name).

    Returns
    -------
    str
        The HTML document.

    Examples
    --------
    >>> import numpy as np
    >>> from acoustics.pipeline import analyse_signal
    >>> fs = 44100.0
    >>> t = np.arange(int(0.8 * fs)) / fs
    >>> x = 1e-4 * np.random.default_rng(1).normal(size=t.size)
    >>> for t0 in (0.1, 0.35, 0.575):  # three impacts: damped 3 kHz bursts
    ...     u = np.clip(t - t0, 0, None)
    ...     x += np.where(t > t0, 0.5 * np.exp(-u / 4e-3) * np.sin(2 * np.pi * 3e3 * u), 0)
    >>> table, summary = analyse_signal(x, fs_Hz=fs)
    >>> len(table)
    3
    >>> page = report_html(table, summary, signal=x, fs_Hz=fs, title="clicks")
    >>> page.startswith("<!DOCTYPE html>") and "http://" not in page
    True
    """
    if signal is not None:
        if fs_Hz is None or not fs_Hz > 0:
            raise ParameterError("report: a signal needs its sample rate fs_Hz > 0")
        source = np.asarray(signal, dtype=float).ravel()
        name = title or "signal"
    else:
        recording = recording if recording is not None else summary.get("path")
        if recording is None:
            raise ParameterError("report: give recording= (a file) or signal= and fs_Hz=")
        source = Path(recording)
        fs_Hz = summary.get("fs_Hz")
        name = title or source.name
    data = _payload(
        table, summary, source=source, fs_Hz=fs_Hz, channel=summary.get("channel"), title=name
    )
    # the data go in last, so that nothing in them is taken for a placeholder
    before, after = _asset("report.html").split("/*DATA*/")
    parts = [
        part.replace("/*CSS*/", _asset("report.css"))
        .replace("/*JS*/", _asset("report.js"))
        .replace("__TITLE__", html.escape(name))
        for part in (before, after)
    ]
    return parts[0] + _embed_json(data) + parts[1]


def _write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (a temporary file beside it, then a rename)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_report(path: str | os.PathLike, table: pd.DataFrame, summary: dict, **kwargs) -> Path:
    """Write :func:`report_html` to ``path`` atomically; returns the path.

    Keyword arguments are those of :func:`report_html`.
    """
    return _write_text(path, report_html(table, summary, **kwargs))


def index_html(rows: list[dict], *, title: str = "bouncelab analyse") -> str:
    """An index page of a batch: one line per recording.

    Parameters
    ----------
    rows : list of dict
        Per recording: ``name`` (shown), ``href`` (its report, relative) and either a
        ``summary`` (of :func:`acoustics.pipeline.analyse_recording`) with optional
        ``table``, or ``error`` (the failure message).
    """
    head = ("recording", "impacts", "drops", "median ε", "flagged", "flags", "notes / failure")
    body = []
    for r in rows:
        name = html.escape(str(r.get("name", "")))
        link = f'<a href="{html.escape(r["href"])}">{name}</a>' if r.get("href") else name
        if r.get("error"):
            body.append(
                f'<tr class="failed"><td>{name}</td><td colspan="5">failed</td>'
                f"<td>{html.escape(str(r['error']))}</td></tr>"
            )
            continue
        s = r.get("summary") or {}
        counts: dict[str, int] = {}
        if r.get("table") is not None:
            for f in impact_flags(r["table"]):
                for x in f:
                    counts[x] = counts.get(x, 0) + 1
        flags = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
        med = s.get("eps_median")
        cells = (
            link,
            s.get("n_impacts", ""),
            s.get("n_sequences", ""),
            f"{med:.4f}" if isinstance(med, float) else "–",
            s.get("n_flagged", ""),
            html.escape(flags),
            html.escape("; ".join(s.get("notes", []))),
        )
        body.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{_asset('report.css')}</style></head>"
        f"<body><h1>{html.escape(title)}: {len(rows)} recordings</h1><table class='tab'>"
        "<thead><tr>"
        + "".join(f"<th>{h}</th>" for h in head)
        + "</tr></thead><tbody>"
        + "\n".join(body)
        + "</tbody></table></body></html>\n"
    )


def write_index(path: str | os.PathLike, rows: list[dict], **kwargs) -> Path:
    """Write :func:`index_html` to ``path`` atomically; returns the path."""
    return _write_text(path, index_html(rows, **kwargs))
