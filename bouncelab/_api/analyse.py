"""``bouncelab.analyse``: impact times, speeds and the COR of every bounce of a recording."""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd

from acoustics.onset import DetectorSettings
from acoustics.speed import SpeedModel
from model.constants import G_MPS2
from model.errors import ParameterError

__all__ = ["AnalysisResult", "DetectorSettings", "SpeedModel", "TimingErrors", "analyse"]

METHODS = ("aic", "threshold", "xcorr")
SPLITS = ("track", "gap")
G_MAX_MPS2 = 1e3  # a hundred g: no bouncing experiment happens there; a unit mistake


@dataclasses.dataclass(frozen=True)
class TimingErrors:
    """How the timing error ``tau_err_s`` of each impact is estimated.

    Attributes
    ----------
    error_method : {"shift", "bootstrap"}
        "shift": the pick's spread over sub-sample shifts plus the least-squares noise
        (fast, the default); "bootstrap": re-picks with the local background resampled
        (:mod:`acoustics.uncertainty`).
    n_boot : int
        Bootstrap replicates per impact (2..10000; 40 give sigma to ~11 %).
    faint_onset_error : bool
        Add to the ``tau_err_s`` of guided (``faint``) picks the onset stage's own measured
        error (SIMEX re-picks with doubled background plus an independent picker's
        disagreement, :class:`acoustics.guided.WindowSearch`). Off by default: on the
        stress set it brings the faint picks' +-1 sigma coverage from 0.47 to 0.72, but it
        over-states the faint picks of two real recordings by ~1.6x.
    faint_repick_error : bool
        Add to the ``tau_err_s`` of guided (``faint``) picks the error of their whole pick:
        16 re-picks from scratch (the sample-level stage included) of copies with the
        local background (its AR spectrum and level) added, half their variance plus their
        mean move squared (:func:`acoustics.pipeline._with_repick_error`). Off by default:
        on the stress set it brings the faint picks' +-1 sigma / +-2 sigma / RMS z from
        0.57 / 0.75 / 5.24 to 0.77 / 0.92 / 1.40 (target 0.60-0.76, 0.92-0.98, 0.8-1.25),
        and one real recording's faint picks come out over-stated (RMS z 0.83).
    precursor_error : bool
        Where a significant precursor precedes the fitted onset (a weak first arrival, as
        in a modal wave field), add the AIC change point's disagreement with the pick
        (:func:`acoustics.uncertainty.pick_uncertainty`). Off by default: it halves the
        stress set's eps RMS z (3.31 -> 1.91) but makes eps too conservative on modal
        scenes and over-states a real trampoline recording.
    lobe_error : bool
        Add to the first pass's ``tau_err_s`` the lobe-choice term: where the pick re-made
        with the picker's window half a fit window earlier departs from the pick by more
        than on the recording's other impacts (a soft onset whose first lobe the window's
        start decides: the pick a whole lobe late), that departure
        (:func:`acoustics.uncertainty.with_shape_bias`). Off by default: on the stress set
        it brings the first-pass picks' RMS z from 4.64 to 3.37 (pooled 4.85 to 4.09) but
        leaves the sample scenes' counts in target as they were (tau 7/54, eps 23/54).

    Examples
    --------
    >>> TimingErrors().error_method
    'shift'
    """

    error_method: str = "shift"
    n_boot: int = 40  # 40 replicates: the standard deviation to ~11 % (1/sqrt(2(n-1)))
    faint_onset_error: bool = False
    faint_repick_error: bool = False
    precursor_error: bool = False
    lobe_error: bool = False

    def check(self) -> None:
        """Raise ParameterError (naming the field) for a value out of range."""
        if self.error_method not in ("shift", "bootstrap"):
            raise ParameterError(f"error_method: 'shift' or 'bootstrap', got {self.error_method!r}")
        if isinstance(self.n_boot, bool) or not isinstance(self.n_boot, (int, np.integer)):
            raise ParameterError(f"n_boot: must be an integer, got {self.n_boot!r}")
        if not 2 <= self.n_boot <= 10_000:
            raise ParameterError(f"n_boot: must be in 2..10000, got {self.n_boot}")
        for name in ("faint_onset_error", "faint_repick_error", "precursor_error", "lobe_error"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ParameterError(f"{name}: must be True or False, got {getattr(self, name)!r}")

    def options(self) -> dict:
        """The keyword options of :func:`acoustics.pipeline.analyse_recording`."""
        opts = {"error_method": self.error_method, "n_boot": self.n_boot}
        names = ("faint_onset_error", "faint_repick_error", "precursor_error", "lobe_error")
        for name in names:
            if getattr(self, name):  # only when on: the settings of a default run are unchanged
                opts[name] = True
        return opts


@dataclasses.dataclass
class AnalysisResult:
    """Impacts and summary of one analysed recording, with its figure and files.

    Attributes
    ----------
    impacts : DataFrame
        One row per impact, the columns of the CSV of ``bouncelab analyse``
        (:data:`acoustics.pipeline.TABLE_COLUMNS`: ``sequence, i, tau_s, tau_err_s,
        dtau_s, V_mps, V_err_mps, eps, eps_err, amplitude, snr_dB, pfa, flag``, and
        ``double, double_gap_s`` with ``DetectorSettings(double_contacts=True)``; NaN
        where undefined, e.g. the eps of the last impact of a drop).
    summary : dict
        The JSON summary of ``bouncelab analyse`` (counts, ``eps_median``, detector
        settings, ``speed_model``, notes, timing).
    recording : Path or None
        The file analysed, or None for a signal in memory;
    signal : ndarray, shape (n,), or None
        the analysed channel of a signal in memory, sampled at
    fs_Hz : float
        the sample rate in Hz.
    """

    impacts: pd.DataFrame
    summary: dict
    recording: Path | None = None
    signal: np.ndarray | None = None
    fs_Hz: float | None = None

    @property
    def name(self) -> str:
        """The recording's file name (``"signal"`` for a signal in memory)."""
        return self.recording.name if self.recording is not None else "signal"

    def plot(self, *, title: str | None = None):
        """The figure of ``bouncelab analyse --plot``: waveform with the impacts (top) and
        eps against V with its running median and 5 %/95 % quantiles (bottom).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from acoustics import io
        from acoustics.figures import analysis_figure

        if self.signal is not None:
            wave = (np.arange(self.signal.size) / self.fs_Hz, self.signal)
        else:
            wave = io.read_envelope(self.recording, channel=self.summary.get("channel"))
        title = title or f"{self.name}: {len(self.impacts)} impacts"
        return analysis_figure(self.impacts, waveform=wave, title=title)

    def report_html(self) -> str:
        """The HTML page of every pick (:func:`acoustics.report.report_html`)."""
        from acoustics.report import report_html

        if self.signal is not None:
            src = {"signal": self.signal, "fs_Hz": self.fs_Hz}
        else:
            src = {"recording": self.recording}
        return report_html(self.impacts, self.summary, **src)

    def save(
        self,
        out_dir: str | os.PathLike,
        *,
        stem: str | None = None,
        plot: bool = False,
        report: bool = False,
    ) -> list[Path]:
        """Write the files of ``bouncelab analyse`` into ``out_dir``, atomically.

        Parameters
        ----------
        out_dir : str or Path
            Folder (created if needed).
        stem : str, optional
            File name stem; default the recording's stem (``"signal"`` in memory).
        plot, report : bool
            Also write ``<stem>.png`` (:meth:`plot`) and ``<stem>.html``.

        Returns
        -------
        list of Path
            ``<stem>.csv`` (the impacts, empty cells where undefined, 10 significant
            digits), ``<stem>.json`` (the summary) and the optional files.

        Raises
        ------
        OutputError
            A file that cannot be written (message naming it).
        """
        from bouncelab.outputs import OutputPlan, save_figure, write_csv, write_json, write_text

        out = Path(out_dir)
        stem = stem or (self.recording.stem if self.recording is not None else "signal")
        plan = OutputPlan(inputs=[self.recording] if self.recording is not None else [])
        paths = [plan.add(out / f"{stem}.csv", option="out_dir")]
        if plot:
            paths.append(plan.add(out / f"{stem}.png", option="plot", formats="plot"))
        if report:
            paths.append(plan.add(out / f"{stem}.html", option="report"))
        paths.append(plan.add(out / f"{stem}.json", option="out_dir"))
        plan.check()
        with plan:
            write_csv(self.impacts, paths[0], plan=plan, na_rep="", float_format="%.10g")
            if plot:
                save_figure(self.plot(), out / f"{stem}.png", plan=plan)
            if report:
                write_text(self.report_html(), out / f"{stem}.html", plan=plan)
            write_json(self.summary, out / f"{stem}.json", plan=plan)
        return [Path(p) for p in paths]


def _signal_channel(x: np.ndarray, fs_Hz: float, channel: int | None) -> tuple[np.ndarray, int]:
    """One channel of a signal of shape (n,) or (n, channels)."""
    from acoustics.io import impulsiveness

    if x.ndim == 1:
        if channel not in (None, 0):
            raise ParameterError(f"channel: a 1-D signal has only channel 0, got {channel}")
        return x, 0
    if x.ndim != 2 or x.shape[1] == 0:
        raise ParameterError(
            f"source: a signal must have shape (n,) or (n, channels), got {x.shape}"
        )
    if channel is None:  # the most impulsive channel, as for a file
        channel = int(np.argmax([impulsiveness(x[:, c], fs_Hz=fs_Hz) for c in range(x.shape[1])]))
    elif not 0 <= channel < x.shape[1]:
        raise ParameterError(f"channel: must be in 0..{x.shape[1] - 1}, got {channel}")
    return np.ascontiguousarray(x[:, channel]), channel


def _check(fs_Hz, channel, method, g_mps2, split, detector, errors, speed) -> None:
    if fs_Hz is not None and not (
        isinstance(fs_Hz, (int, float, np.number)) and math.isfinite(fs_Hz) and fs_Hz > 0
    ):
        raise ParameterError(f"fs_Hz: must be a sample rate > 0 in Hz, got {fs_Hz!r}")
    if channel is not None and (
        isinstance(channel, bool) or not isinstance(channel, (int, np.integer)) or channel < 0
    ):
        raise ParameterError(f"channel: must be a channel index >= 0, got {channel!r}")
    if method not in METHODS:
        raise ParameterError(f"method: one of {', '.join(METHODS)}, got {method!r}")
    if split not in SPLITS:
        raise ParameterError(f"split: one of {', '.join(SPLITS)}, got {split!r}")
    if not (isinstance(g_mps2, (int, float, np.number)) and 0 < g_mps2 < G_MAX_MPS2):
        raise ParameterError(
            f"g_mps2: must be a positive acceleration in m/s^2 (Earth: 9.81), got {g_mps2!r}"
        )
    for name, value, cls in (
        ("detector", detector, DetectorSettings),
        ("errors", errors, TimingErrors),
        ("speed", speed, SpeedModel),
    ):
        if not isinstance(value, cls):
            raise ParameterError(f"{name}: must be a {cls.__name__}, got {type(value).__name__}")
    errors.check()
    speed.check(g_mps2=g_mps2)


def analyse(
    source: str | os.PathLike | np.ndarray,
    *,
    fs_Hz: float | None = None,
    channel: int | None = None,
    method: str = "aic",
    g_mps2: float = G_MPS2,
    split: str = "track",
    detector: DetectorSettings | None = None,
    errors: TimingErrors | None = None,
    speed: SpeedModel | None = None,
    allow_truncated: bool = False,
    threads: int | None = None,
) -> AnalysisResult:
    """Find the impacts of a recording and the COR of every bounce.

    Detects the impacts (onsets timed to a fraction of a sample), splits them into drop
    sequences and computes per impact ``V_i = (g/2) dtau_i`` and
    ``eps_i = dtau_{i+1} / dtau_i`` with their uncertainties (seed paper Eq. (2); with
    ``speed`` the flight with air drag instead). The same numbers as
    ``bouncelab analyse FILE --out DIR``.

    Parameters
    ----------
    source : str, Path or ndarray, shape (n,) or (n, channels)
        A WAV/FLAC/OGG file, or samples in memory (any scale).
    fs_Hz : float, optional
        Sample rate in Hz: required for samples, not allowed for a file (read from it).
    channel : int, optional
        Channel index from 0; default the most impulsive channel.
    method : {"aic", "threshold", "xcorr"}
        Onset timing: "aic" precise (default), "threshold" fast, "xcorr" relative to a
        template impact (:mod:`acoustics.onset`).
    g_mps2 : float
        Gravitational acceleration in m/s^2.
    split : {"track", "gap"}
        Sequences: "track" follows bouncing chains, rejecting echoes and clicks;
        "gap" takes every detection as an impact.
    detector : DetectorSettings, optional
        Detector thresholds and windows (:class:`acoustics.onset.DetectorSettings`).
    errors : TimingErrors, optional
        How ``tau_err_s`` is estimated.
    speed : SpeedModel, optional
        Eq. (2) (default) or a flight with air drag (:class:`acoustics.speed.SpeedModel`).
    allow_truncated : bool
        Analyse the part present of a WAV cut short (default: an AudioError).
    threads : int, optional
        Threads of the analysis (default: numba's count, all cores unless the variable
        ``NUMBA_NUM_THREADS`` says otherwise; 1: one thread). The result does not depend
        on it.

    Returns
    -------
    AnalysisResult
        ``.impacts`` (DataFrame, one row per impact), ``.summary`` (dict), ``.plot()``,
        ``.save(out_dir)``.

    Raises
    ------
    ParameterError
        A parameter out of range (the message names it), samples without ``fs_Hz`` or a
        file with it.
    AudioError
        An unreadable file, NaN/inf samples, a channel the file does not have.

    See Also
    --------
    bouncelab.fit : the asymmetric-Laplace fit of the (V, eps) pairs.
    bouncelab.budget : the error budget of a recording.
    acoustics.pipeline.analyse_recording : the pipeline underneath.

    Examples
    --------
    Three clicks 0.25 s and 0.225 s apart: one drop, two flights, one COR.

    >>> import numpy as np
    >>> import bouncelab
    >>> fs = 44100.0
    >>> t = np.arange(int(0.8 * fs)) / fs
    >>> x = 1e-4 * np.random.default_rng(1).normal(size=t.size)
    >>> for t0 in (0.1, 0.35, 0.575):
    ...     u = np.clip(t - t0, 0, None)
    ...     x += np.where(t > t0, 0.5 * np.exp(-u / 4e-3) * np.sin(2 * np.pi * 3e3 * u), 0)
    >>> result = bouncelab.analyse(x, fs_Hz=fs)
    >>> len(result.impacts), result.summary["n_sequences"]
    (3, 1)
    >>> round(float(result.impacts["eps"].iloc[1]), 3)
    0.9
    >>> bouncelab.analyse(x)
    Traceback (most recent call last):
    ...
    model.errors.ParameterError: fs_Hz: samples need their sample rate in Hz
    """
    from acoustics.pipeline import analyse_recording, analyse_signal

    detector = DetectorSettings() if detector is None else detector
    errors = TimingErrors() if errors is None else errors
    speed = SpeedModel() if speed is None else speed
    _check(fs_Hz, channel, method, g_mps2, split, detector, errors, speed)
    hooks = speed.hooks(g_mps2=g_mps2)
    options = {
        "method": method,
        "g_mps2": g_mps2,
        "split": split,
        "speed_from_dtau": hooks.speed_from_dtau,
        "launch_speed_from_dtau": hooks.launch_speed_from_dtau,
        "speed_variants": hooks.variants,
        "threads": threads,
        **dataclasses.asdict(detector),
        **errors.options(),
    }
    if isinstance(source, (str, os.PathLike)):
        if fs_Hz is not None:
            raise ParameterError(
                "fs_Hz: the sample rate is read from the file; give it for samples"
            )
        table, summary = analyse_recording(
            source, channel=channel, allow_truncated=allow_truncated, **options
        )
        summary["speed_model"] = hooks.description
        return AnalysisResult(table, summary, recording=Path(source), fs_Hz=summary["fs_Hz"])
    if not isinstance(source, np.ndarray):
        raise ParameterError(
            f"source: give a file path or an array of samples, got {type(source).__name__}"
        )
    if fs_Hz is None:
        raise ParameterError("fs_Hz: samples need their sample rate in Hz")
    x = np.asarray(source, dtype=float)
    x, ch = _signal_channel(x, float(fs_Hz), channel)
    table, summary = analyse_signal(x, fs_Hz=float(fs_Hz), **options)
    summary["channel"] = ch
    summary["speed_model"] = hooks.description
    return AnalysisResult(table, summary, signal=x, fs_Hz=float(fs_Hz))
