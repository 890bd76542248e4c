"""The result of analysing one recording, with its report and its figure.

:func:`analyse` runs :func:`acoustics.pipeline.analyse_recording` (a file) or
:func:`acoustics.pipeline.analyse_signal` (a signal in memory) and returns an
:class:`AnalysisResult`: ``result.table``, ``result.summary``, ``result.report(path)``
(the HTML page of :mod:`acoustics.report`) and ``result.plot()`` (the figure of
``bouncelab analyse --plot``). A small interim object: the public API of the package
front door is designed separately.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from model.errors import ParameterError

__all__ = ["AnalysisResult", "analyse"]


@dataclass
class AnalysisResult:
    """Impact table and summary of one recording, and where its samples are.

    Attributes
    ----------
    table : DataFrame
        One row per impact (:data:`acoustics.pipeline.TABLE_COLUMNS`).
    summary : dict
        Counts, settings, notes, speed (:func:`acoustics.pipeline.analyse_recording`).
    recording : Path, optional
        The file analysed; or
    signal : ndarray, shape (n,), optional
        the analysed channel in memory, sampled at
    fs_Hz : float, optional
        its sample rate in Hz.
    """

    table: pd.DataFrame
    summary: dict
    recording: Path | None = None
    signal: np.ndarray | None = None
    fs_Hz: float | None = None

    def _source(self) -> dict:
        if self.signal is not None:
            return {"signal": self.signal, "fs_Hz": self.fs_Hz}
        return {"recording": self.recording}

    def report(self, path: str | os.PathLike, *, title: str | None = None) -> Path:
        """Write the HTML report of every pick to ``path`` (``report.write_report``)."""
        from acoustics.report import write_report

        return write_report(path, self.table, self.summary, title=title, **self._source())

    def plot(self, *, title: str | None = None):
        """Waveform with the impacts and eps against V (:func:`acoustics.figures.analysis_figure`).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from acoustics import io
        from acoustics.figures import analysis_figure

        if self.signal is not None:
            x = np.asarray(self.signal, dtype=float)
            wave = (np.arange(x.size) / self.fs_Hz, x)
            name = "signal"
        else:
            wave = io.read_envelope(self.recording, channel=self.summary.get("channel"))
            name = Path(self.recording).name
        return analysis_figure(
            self.table, waveform=wave, title=title or f"{name}: {len(self.table)} impacts"
        )


def analyse(
    source: str | os.PathLike | np.ndarray, *, fs_Hz: float | None = None, **options
) -> AnalysisResult:
    """Analyse a recording file, or a signal in memory with its ``fs_Hz``.

    Parameters
    ----------
    source : str, Path or ndarray, shape (n,)
        A WAV/FLAC/OGG file, or one channel of samples.
    fs_Hz : float, optional
        Sample rate in Hz; required for a signal, not allowed for a file.
    **options
        Options of :func:`acoustics.pipeline.analyse_recording` (``channel``, ``method``,
        ``g_mps2``, detector and sequence options).

    Returns
    -------
    AnalysisResult

    Examples
    --------
    >>> import numpy as np
    >>> fs = 44100.0
    >>> t = np.arange(int(0.8 * fs)) / fs
    >>> x = 1e-4 * np.random.default_rng(1).normal(size=t.size)
    >>> for t0 in (0.1, 0.35, 0.575):
    ...     u = np.clip(t - t0, 0, None)
    ...     x += np.where(t > t0, 0.5 * np.exp(-u / 4e-3) * np.sin(2 * np.pi * 3e3 * u), 0)
    >>> result = analyse(x, fs_Hz=fs)
    >>> len(result.table), result.summary["n_sequences"]
    (3, 1)
    """
    from acoustics.pipeline import analyse_recording, analyse_signal

    if isinstance(source, np.ndarray):
        if fs_Hz is None:
            raise ParameterError("analyse: a signal needs its sample rate fs_Hz")
        x = np.asarray(source, dtype=float)
        table, summary = analyse_signal(x, fs_Hz=fs_Hz, **options)
        return AnalysisResult(table, summary, signal=x, fs_Hz=float(fs_Hz))
    if fs_Hz is not None:
        raise ParameterError("analyse: fs_Hz is read from the file; give it only for a signal")
    table, summary = analyse_recording(source, **options)
    return AnalysisResult(table, summary, recording=Path(source), fs_Hz=summary["fs_Hz"])
