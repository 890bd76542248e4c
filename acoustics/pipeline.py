"""From a recording (or a signal in memory) to the impact table and its summary.

:func:`analyse_recording` is what ``bouncelab analyse`` does for one file: it reads the
file block-wise (bounded memory for any length), detects the impacts
(:mod:`acoustics.onset`), splits them into drop sequences and computes Eq. (2)
(:mod:`acoustics.sequence`). :func:`analyse_signal` does the same for a signal in memory.
Both return ``(table, summary)``. The stages of :func:`analyse_recording` are public so
that blocks can be detected in other processes (:mod:`bouncelab.archive`):
:func:`plan_recording` (checks, channel, blocks) -> :func:`detect_blocks` (per block,
with a :class:`acoustics.onset.BlockDetector` carried along) -> :func:`finish_recording`
(table and summary).
"""

from __future__ import annotations

import contextlib
import dataclasses
import inspect
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
import pandas as pd

from acoustics import double, guided, io, onset, refine, ringdown, sequence, uncertainty
from model.constants import G_MPS2
from model.errors import AudioError, ParameterError

__all__ = [
    "analyse_recording",
    "analyse_signal",
    "TABLE_COLUMNS",
    "DOUBLE_COLUMNS",
    "finish_table",
    "RecordingPlan",
    "RecordingDetector",
    "plan_recording",
    "detect_blocks",
    "finish_recording",
]

# Columns of the impact table, in order (units in the names; see README "bouncelab analyse").
TABLE_COLUMNS = [
    "sequence",
    "i",
    "tau_s",
    "tau_err_s",
    "dtau_s",
    "V_mps",
    "V_err_mps",
    "eps",
    "eps_err",
    "amplitude",
    "snr_dB",
    "pfa",
    "flag",
    "double",
    "double_gap_s",
]
DOUBLE_COLUMNS = ("double", "double_gap_s")  # only where the double-contact test ran

_ERROR_OPTS = (
    *("error_method", "n_shift", "n_boot", "interp", "seed", "faint_onset_error"),
    *("faint_repick_error", "precursor_error", "lobe_error"),
)
_GUIDED_ERROR_OPTS = ("faint_onset_error", "faint_repick_error")  # the guided pass's own
_SEQUENCE_OPTS = (
    "split",
    "eps_range",
    "split_factor",
    "max_flight_s",
    "missed_factor",
    "double_factor",
)


def _stage_opts(err_opts: dict) -> dict:
    """The options of :func:`acoustics.uncertainty.with_pick_uncertainty` among ``err_opts``."""
    return {k: v for k, v in err_opts.items() if k not in _GUIDED_ERROR_OPTS}


def _split_opts(opts: dict) -> tuple[dict, dict, dict]:
    seq = {k: opts.pop(k) for k in list(opts) if k in _SEQUENCE_OPTS}
    err = {k: opts.pop(k) for k in list(opts) if k in _ERROR_OPTS}
    return opts, seq, err


def detect_with_errors(
    x: np.ndarray,
    *,
    fs_Hz: float,
    method: str = "aic",
    settings: onset.DetectorSettings | None = None,
    return_detector: bool = False,
    **error_opts,
) -> pd.DataFrame | tuple[pd.DataFrame, onset.BlockDetector]:
    """:func:`acoustics.onset.detect_impacts` with ``tau_err_s`` from
    :func:`acoustics.uncertainty.pick_uncertainty` (before the clutter is removed, as
    :func:`analyse_recording` does block by block). With ``return_detector`` the
    :class:`~acoustics.onset.BlockDetector` is returned too (for the guided pass)."""
    imp, det, _ = _detect(x, fs_Hz, method, settings, error_opts)
    return (imp, det) if return_detector else imp


def _detect(x, fs_Hz, method, settings, error_opts, pool=None, threads=1):
    """:func:`detect_with_errors` -> ``(impacts, detector, pending)``; with a ``pool`` the
    error stage is submitted to it (``threads`` threads) and the impacts are without
    their errors, with a column ``_row``, ``pending()`` the table with them (as
    :func:`finish_recording`'s ``pending``); else ``pending`` is None."""
    settings = settings or onset.DetectorSettings()
    det = onset.BlockDetector(fs_Hz=fs_Hz, method=method, settings=settings)
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1:
        raise ParameterError(f"x must be one channel (1-D), got shape {x.shape}")
    if not np.isfinite(x).all():
        raise AudioError(f"signal contains {np.count_nonzero(~np.isfinite(x))} NaN/inf samples")
    imp = det.process(x, 0, 0, x.size) if x.size else onset._empty_table()
    task = uncertainty._error_task(
        imp if pool is None else imp.copy(), x, fs_Hz, method, det.st, 0, None, threads, error_opts
    )
    pending = None
    if pool is None:
        imp = task()
    else:
        done = pool.submit(task)

        def pending():
            return [done.result()]

        imp = imp.assign(_row=np.arange(len(imp)))
    imp = det.finalize(imp)
    imp, _ = onset.remove_clutter(imp, det.st)
    return imp, det, pending


def finish_table(
    impacts: pd.DataFrame,
    *,
    g_mps2: float = G_MPS2,
    resolve_s: float = 2.5e-3,
    speed_from_dtau=None,
    launch_speed_from_dtau=None,
    speed_variants=(),
    labels=None,
    samples=None,
    **sequence_opts,
) -> pd.DataFrame:
    """Impact table (Eq. (2), flags) from detected impacts (``tau_s``, ``tau_err_s``, ...).

    Detector columns ``amplitude``, ``snr_dB`` are carried over; a ``clipped`` impact gets
    the flag ``clipped`` added. ``impacts`` must be sorted by ``tau_s``.
    ``speed_variants``: ``(speed_from_dtau, launch_speed_from_dtau)`` pairs of the drag
    model with one parameter moved by its 1-sigma error; the change of ``V`` and ``eps``
    under each is added in quadrature to ``V_err_mps`` and ``eps_err`` (first order; these
    errors are common to all impacts of a recording, not independent like the timing).
    Detector column ``pfa`` is carried over too; one found only by the guided search
    (column ``faint``) gets the flag ``faint``.
    ``labels``: sequence labels per impact (:func:`acoustics.guided.walk_chains`).
    ``samples``: ``(read, n_samples, fs_Hz, sos)``, the analysed channel's reader and the
    detector's band: the columns ``double`` and ``double_gap_s`` of
    :func:`acoustics.double.double_contacts` (without it the table has neither).
    """
    impacts = uncertainty.with_shape_bias(impacts)  # per-impact onset-shape bias (issue 10)
    amp = impacts["amplitude"].to_numpy() if "amplitude" in impacts else None
    # numpy columns, one DataFrame at the end
    cols, rejected = sequence._impact_columns(
        impacts["tau_s"].to_numpy(),
        impacts["tau_err_s"].to_numpy(),
        **_impact_options(
            amplitude=amp,
            g_mps2=g_mps2,
            resolve_s=resolve_s,
            speed_from_dtau=speed_from_dtau,
            launch_speed_from_dtau=launch_speed_from_dtau,
            labels=labels,
            **sequence_opts,
        ),
    )
    rows = cols["row"]  # impact_table sorts its input; impacts are sorted already
    for col in ("amplitude", "snr_dB", "pfa"):
        cols[col] = impacts[col].to_numpy()[rows] if col in impacts else np.full(rows.size, np.nan)
    for col in ("clipped", "faint"):
        if col in impacts and rows.size:
            marked = np.flatnonzero(impacts[col].to_numpy()[rows])
            if marked.size:
                flag = cols["flag"].astype(object)
                for j in marked:
                    flag[j] = f"{flag[j]};{col}" if flag[j] else col
                cols["flag"] = flag
    if speed_variants and rows.size:
        _add_model_errors(cols, speed_variants, g_mps2)
    if samples is not None:
        cols["double"], cols["double_gap_s"] = (
            np.zeros(rows.size, dtype=bool),
            np.full(rows.size, np.nan),
        )
        if rows.size:
            read, n_samples, fs_Hz, sos = samples
            cols["double"], cols["double_gap_s"], _ = double.double_contacts(
                read, n_samples, fs_Hz, cols["tau_s"], sos
            )
    out = pd.DataFrame({c: cols[c] for c in TABLE_COLUMNS if c in cols})
    out.attrs["rejected_tau_s"] = rejected
    return out


def _add_model_errors(cols: dict, variants, g_mps2: float) -> None:
    """Add the drag parameters' errors (one model per varied parameter) in quadrature."""
    t, seq = cols["tau_s"], cols["sequence"]
    dV2 = np.zeros(t.size)
    de2 = np.zeros(t.size)
    for speed, launch in variants:
        for k in np.unique(seq):
            m = np.flatnonzero(seq == k)
            _, V, _, eps, _ = sequence.eps_and_error(
                t[m],
                np.zeros(m.size),
                speed_from_dtau=speed,
                launch_speed_from_dtau=launch,
                g_mps2=g_mps2,
            )
            dV2[m] += np.nan_to_num((V - cols["V_mps"][m]) ** 2)
            de2[m] += np.nan_to_num((eps - cols["eps"][m]) ** 2)
    cols["V_err_mps"] = np.sqrt(cols["V_err_mps"] ** 2 + dV2)
    cols["eps_err"] = np.sqrt(cols["eps_err"] ** 2 + de2)


def _impact_options(**opts) -> dict:
    """The keyword options of :func:`acoustics.sequence.impact_table` with its defaults."""
    bad = sorted(set(opts) - set(_IMPACT_DEFAULTS))
    if bad:
        raise TypeError(f"impact_table() got unexpected keyword argument(s) {bad}")
    return {**_IMPACT_DEFAULTS, **opts}


_IMPACT_DEFAULTS = {
    k: p.default
    for k, p in inspect.signature(sequence.impact_table).parameters.items()
    if p.kind is inspect.Parameter.KEYWORD_ONLY
}


HIGHPASS_PROBE_S = 30.0  # the adaptive high-pass is chosen on the first 30 s


def _adapt(settings: onset.DetectorSettings, x: np.ndarray, fs_Hz: float):
    """Settings with the high-pass chosen from the first 30 s (:func:`onset.choose_highpass`)."""
    if not settings.adaptive_highpass:
        return settings
    x = np.asarray(x[: int(HIGHPASS_PROBE_S * fs_Hz)], dtype=np.float64)
    f_c = onset.choose_highpass(x, fs_Hz=fs_Hz, default_Hz=settings.highpass_Hz)
    return dataclasses.replace(settings, highpass_Hz=f_c)


def _guided_pass(
    imp: pd.DataFrame,
    det: onset.BlockDetector,
    read,
    n_samples: int,
    seq_opts: dict,
    *,
    method: str = "aic",
    err_opts: dict | None = None,
    pending=None,
    threads: int = 1,
) -> tuple[pd.DataFrame, np.ndarray | None]:
    """First-pass impacts plus those of the guided walk (:mod:`acoustics.guided`).

    Returns the impacts (sorted, with columns ``pfa`` and ``faint``; the ``attrs`` of
    ``imp`` kept, plus ``n_guided_windows``, the number of windows the walk's tests
    searched, not counting the tentative continuation's, ``WindowSearch.n_tentative``)
    and their sequence labels (None: no walk, the tracker of :func:`finish_table` decides). The
    impacts the walk adds get ``tau_err_s`` from the same stage as the first pass
    (:func:`acoustics.uncertainty.with_pick_uncertainty`), on a window of the recording
    read around each of them (``read(lo, hi)`` returns samples lo..hi), in ``threads``
    threads. ``pending``: the first pass's timing errors are still being measured (in
    another thread, while the walk runs); ``imp`` has a column ``_row`` and ``pending()``
    returns the parts with their errors (:func:`_attach_errors`).
    """
    st = det.st
    attrs = dict(imp.attrs)  # pd.concat below drops attrs the new rows do not share
    imp = imp.copy()
    n_fwd = max(1, int(round(st.fwd_s * det.fs_Hz)))
    imp["pfa"] = guided.first_pass_pfa(imp["trigger_ratio"].to_numpy(), n_fwd)
    imp["faint"] = np.zeros(len(imp), dtype=bool)
    opts = _impact_options(**seq_opts)
    if not st.guided or opts["split"] != "track" or len(imp) < guided.MIN_CHAIN:
        imp = _attach_errors(imp, pending)
        imp.attrs = {**attrs, "n_guided_windows": 0}
        return imp, None
    t = imp["tau_s"].to_numpy()
    amp = imp["amplitude"].to_numpy()
    labels = sequence.track_sequences(
        t, amp, eps_range=opts["eps_range"], max_flight_s=opts["max_flight_s"]
    )
    floor = amp**2 / 10 ** (imp["snr_dB"].to_numpy() / 10)

    def floor_at(tau_s: float) -> float:
        j = min(max(int(np.searchsorted(t, tau_s)), 1), t.size - 1)  # np.clip's value
        return float(floor[j - 1] if tau_s - t[j - 1] < t[j] - tau_s else floor[j])

    onset_err = bool((err_opts or {}).get("faint_onset_error", False))
    repick_err = bool((err_opts or {}).get("faint_repick_error", False))
    search = guided.WindowSearch(
        det,
        read,
        n_samples,
        floor_at,
        st.guided_pfa,
        onset_error=onset_err,
        repick_error=repick_err,
    )
    clipped = imp["clipped"].to_numpy(bool)
    click, ring = _clicks(t, labels, imp["snr_dB"].to_numpy(), clipped, det, read, n_samples)
    if ring is not None:  # the guided hits must sound like impacts too
        search = ringdown.RingChecked(search, *ring)
    if click.any():  # the drops tracked and walked again without the clicks
        keep = ~click
        labels = sequence.track_sequences(
            t[keep], amp[keep], eps_range=opts["eps_range"], max_flight_s=opts["max_flight_s"]
        )
    else:
        keep = slice(None)
    lab, found = guided.walk_chains(
        t[keep],
        labels,
        search,
        resolve_s=st.min_interval_s,
        amplitude=amp[keep],
        clipped=clipped[keep],
    )
    if click.any():
        lab = _with_clicks(lab, click, t, [f["tau_s"] for f in found])
    if found:
        new = pd.DataFrame(found)
        if det.method == "xcorr" and det._xcorr_diffs:
            new["tau_s"] += float(np.median(det._xcorr_diffs)) / det.fs_Hz
        err_opts = err_opts or {}
        new = _guided_errors(
            new, t, det, read, n_samples, method, _stage_opts(err_opts), threads=threads
        )
        if err_opts.get("faint_onset_error", False):
            new["tau_err_s"] = _with_onset_error(new)
        if repick_err:
            new["tau_err_s"] = _with_repick_error(new)
        imp = _attach_errors(imp, pending)
        imp = pd.concat([imp, new[imp.columns]], ignore_index=True)
        order = np.argsort(imp["tau_s"].to_numpy(), kind="stable")
        imp = imp.iloc[order].reset_index(drop=True)
        lab = lab[order]
    else:
        imp = _attach_errors(imp, pending)
    imp.attrs = {**attrs, "n_guided_windows": search.n_windows}
    return imp, lab


def _attach_errors(imp: pd.DataFrame, pending) -> pd.DataFrame:
    """``imp`` (rows ``imp["_row"]`` of the first pass's parts, in its order) as it is
    with the parts' timing errors measured before their rows were selected: the columns
    of ``pending()`` (the parts with errors, as :func:`detect_blocks` yields them) at those
    rows, then ``imp``'s own columns (``pfa``, ``faint``), attrs kept. None: ``imp``."""
    if pending is None:
        return imp
    parts = pending()
    full = pd.concat(parts, ignore_index=True) if parts else onset._empty_table()
    rows = imp["_row"].to_numpy()
    out = pd.DataFrame({c: full[c].to_numpy()[rows] for c in full.columns})
    for c in imp.columns:
        if c not in out and c != "_row":
            out[c] = imp[c].to_numpy()
    out.attrs = dict(imp.attrs)
    return out


def _clicks(t, labels, snr_dB, clipped, det, read, n_samples) -> tuple[np.ndarray, tuple | None]:
    """First-pass detections that do not sound like the recording's impacts: no ring-down
    (a click) or, unless clipped, not at its modes (a noise burst, speech)
    (:mod:`acoustics.ringdown`; the reference: the tracked drops' members at least
    ``ringdown.REF_SNR_DB`` above their background, not clipped for the modes), and the
    arguments of :class:`acoustics.ringdown.RingChecked` for the guided hits' test (None:
    too few reference impacts)."""
    lab = np.asarray(labels)
    size = np.bincount(lab[lab >= 0], minlength=1)[np.maximum(lab, 0)] * (lab >= 0)
    ref = (size >= guided.MIN_CHAIN) & (snr_dB >= ringdown.REF_SNR_DB)
    none = np.zeros(t.size, dtype=bool)
    if ref.sum() < ringdown.MIN_REF:
        return none, None
    warm_s = max(0.02, 20.0 / det.st.highpass_Hz)  # the band filter's warm-up (as the walk's)

    def measure(tau_s):
        return ringdown.ring_energies(
            read, n_samples, tau_s, fs_Hz=det.fs_Hz, sos=det.sos, warm_s=warm_s
        )

    m = measure(t)
    q_ref = ringdown.ring_reference(m["E_d"], m["R"], m["bg_r"], ref)
    if not q_ref > 0:
        return none, None
    modes = ringdown.mode_reference(m["P_on"], m["P_bg"], ref & ~clipped)
    return ringdown.not_impacts(m, q_ref, modes, clipped), (measure, q_ref, modes)


def _with_clicks(lab: np.ndarray, click: np.ndarray, t: np.ndarray, t_new: list) -> np.ndarray:
    """Labels of every first-pass detection (then of the walk's new impacts) from those of
    the walk without the clicks: a click inside a walked drop is rejected (-1), one outside
    is its own sequence (flagged ``isolated``); sequences renumbered in time order."""
    nk = int((~click).sum())
    det_lab = np.full(t.size, -1, dtype=np.int64)
    det_lab[~click] = lab[:nk]
    all_lab = np.concatenate([det_lab, lab[nk:]])
    all_t = np.concatenate([t, np.asarray(t_new, dtype=float)])
    walked = [u for u in np.unique(lab[lab >= 0]) if (lab == u).sum() >= guided.MIN_CHAIN]
    spans = [(all_t[all_lab == u].min(), all_t[all_lab == u].max()) for u in walked]
    nxt = int(all_lab.max(initial=-1)) + 1
    for j in np.flatnonzero(click):
        if not any(lo <= t[j] <= hi for lo, hi in spans):
            all_lab[j] = nxt
            nxt += 1
    return guided.renumber_in_time(all_lab, all_t)


class _ChunkedReader:
    """``read(lo, hi)`` from aligned chunks of ``chunk`` frames, the last ``keep`` kept.

    The guided pass reads a few hundred short, overlapping, mostly increasing windows;
    each chunk is decoded once instead of once per window (memory: ``keep * chunk``
    samples, whatever the recording's length). ``preload``: ``(start, x)``, samples
    ``[start, start + len(x))`` decoded already (the first pass's last block), from which
    the windows inside it are read without decoding them again (the same values: the
    samples are lossless).
    """

    def __init__(self, read, n_samples: int, *, chunk: int = 1 << 16, keep: int = 8, preload=None):
        self._read, self.n, self.chunk, self.keep = read, int(n_samples), int(chunk), int(keep)
        self._cache: dict[int, np.ndarray] = {}
        self._pre_lo, self._pre = 0, np.zeros(0)
        if preload is not None:
            self._pre_lo, self._pre = int(preload[0]), np.asarray(preload[1], dtype=np.float64)

    def _get(self, k: int) -> np.ndarray:
        c = self._cache.pop(k, None)
        if c is None:
            lo = k * self.chunk
            c = np.asarray(self._read(lo, min(self.n, lo + self.chunk)), dtype=np.float64)
            while len(self._cache) >= self.keep:
                self._cache.pop(next(iter(self._cache)))  # the least recently used
        self._cache[k] = c
        return c

    def __call__(self, lo: int, hi: int) -> np.ndarray:
        lo, hi = max(0, int(lo)), min(self.n, int(hi))
        if hi <= lo:
            return np.zeros(0)
        if self._pre_lo <= lo and hi <= self._pre_lo + self._pre.size:
            return self._pre[lo - self._pre_lo : hi - self._pre_lo].copy()
        k0, k1 = lo // self.chunk, (hi - 1) // self.chunk
        if k0 == k1:
            return self._get(k0)[lo - k0 * self.chunk : hi - k0 * self.chunk].copy()
        x = np.concatenate([self._get(k) for k in range(k0, k1 + 1)])
        return x[lo - k0 * self.chunk : hi - k0 * self.chunk]


def _with_onset_error(new: pd.DataFrame) -> np.ndarray:
    """``tau_err_s`` of the guided picks with their onset stage's own error added.

    ``tau_err_onset_s`` (SIMEX re-picks, :class:`acoustics.guided.WindowSearch`) and the
    disagreement ``tau_alt_onset_s`` with an independent picker about its median over
    the recording's guided picks (the two definitions' constant offset removed, as
    :func:`acoustics.uncertainty.with_shape_bias` does): half its square, as two
    pickers with errors of one variance, added in quadrature.
    """
    r = new["tau_alt_onset_s"].to_numpy(float)
    r = r - np.median(r)
    return np.sqrt(new["tau_err_s"] ** 2 + new["tau_err_onset_s"] ** 2 + 0.5 * r**2)


def _with_repick_error(new: pd.DataFrame) -> np.ndarray:
    """``tau_err_s`` of the guided picks with the error of their whole pick added.

    What is estimated: the error of the guided pick as a whole, its sample-level stage
    (where the onset emerges from the AR prediction error, or the template's best start)
    included, which the error stage (a re-fit of the sub-sample pick about the same
    sample) does not see. Each pick is made again from scratch on
    :data:`acoustics.guided.N_REPICK` copies of its window with a realisation of the
    locally measured background added (its AR spectrum and level; parametric bootstrap,
    :meth:`acoustics.guided.WindowSearch._repicks`), at twice the background power. Half
    the re-picks' variance ``v`` is the scatter at the recorded level (a pick's variance
    grows with the noise power); their mean move ``m`` is the noise-induced bias at the
    recorded level (SIMEX with the linear extrapolant: the pick moves as much from no
    noise to the recorded noise as from it to twice it), its square less its own variance
    ``v / N_REPICK``. Both are added in quadrature:
    ``sqrt(tau_err_s^2 + v / 2 + max(m^2 - v / N_REPICK, 0))``. Why it should be
    calibrated: the copies are draws of the same background the pick saw, so a pick that
    a noise realisation can move by a lobe (a soft onset near the threshold) moves in the
    copies as well; nothing in it is fitted to a recording. What it does not see: a pick
    late by a lobe for a reason the noise does not change (the definition of the onset
    in the prediction error of a slow rise); measured in benchmarks/REPORT.md (issue 10).
    Rows without re-picks (the low band's test at a reduced rate) keep ``tau_err_s``.
    """
    te = new["tau_err_s"].to_numpy(float)
    if "tau_repick_move_s" not in new:
        return te
    m = new["tau_repick_move_s"].to_numpy(float)
    v = new["tau_repick_var_s2"].to_numpy(float)
    add = 0.5 * v + np.maximum(m * m - v / guided.N_REPICK, 0.0)
    return np.where(np.isfinite(add), np.sqrt(te**2 + np.nan_to_num(add)), te)


GUIDED_ERR_BEFORE_S = 0.05  # samples read before a guided pick for its error (> warm-up + 3 ms)
GUIDED_ERR_AFTER_S = 0.01  # and after it (> the 0.5 ms fit window)


def _guided_errors(new, t_first, det, read, n_samples, method, err_opts, threads=1) -> pd.DataFrame:
    """``tau_err_s`` of the guided walk's picks ``new``, all in one call of the error stage.

    Each pick sees the recording from ``GUIDED_ERR_BEFORE_S`` before it to
    ``GUIDED_ERR_AFTER_S`` after it (:func:`acoustics.uncertainty.with_pick_uncertainty_read`),
    its predictor window limited by the previous pick of either pass.
    """
    fs = det.fs_Hz
    tau = new["tau_s"].to_numpy(float)
    every = np.sort(np.r_[t_first, tau])  # first-pass and guided picks
    lo = np.maximum(0, np.floor((tau - GUIDED_ERR_BEFORE_S) * fs)).astype(np.int64)
    hi = np.minimum(n_samples, np.ceil((tau + GUIDED_ERR_AFTER_S) * fs)).astype(np.int64)
    k = np.searchsorted(every, tau) - 1  # the previous pick, of either pass
    before = np.where(k >= 0, every[np.maximum(k, 0)], np.nan)
    # not the lobe-choice term: a guided pick's lobe is chosen by the guided search's own
    # sample-level stage, which faint_repick_error re-makes (measured: with the term the
    # faint picks of mth337_atomic_trampoline.wav make the propagated pick error of eps
    # exceed its whole scatter; benchmarks/REPORT.md, "Issue 10: the lobe-choice term")
    return uncertainty.with_pick_uncertainty_read(
        new.reset_index(drop=True),
        read,
        fs_Hz=fs,
        bounds=(lo, hi),
        before_s=before,
        method=method,
        settings=det.st,
        pre_ring=refine.PRE_RING_GUIDED,
        threads=threads,
        **{**err_opts, "lobe_error": False},
    )


def _summary(
    tab: pd.DataFrame,
    imp: pd.DataFrame,
    *,
    fs_Hz: float,
    n_samples: int,
    method: str,
    settings: onset.DetectorSettings,
    g_mps2: float,
    elapsed_s: float,
) -> dict:
    rejected = list(tab.attrs.get("rejected_tau_s", []))
    tab = tab.copy(deep=False)  # a view without attrs (pandas deep-copies attrs per access)
    tab.attrs = {}
    notes = []
    if len(tab) == 0:
        notes.append("no impacts found (silence or only non-impact sounds)")
    elif len(tab) == 1:
        notes.append("a single impact: no flight time, no COR")
    eps = tab["eps"].to_numpy(dtype=float)
    n_flagged = int((tab["flag"] != "").sum()) if len(tab) else 0
    return {
        "n_impacts": int(len(tab)),
        "n_sequences": int(tab["sequence"].nunique()) if len(tab) else 0,
        "n_eps": int(np.isfinite(eps).sum()),
        "eps_median": float(np.nanmedian(eps)) if np.isfinite(eps).any() else None,
        "n_flagged": n_flagged,
        "fs_Hz": fs_Hz,
        "n_samples": int(n_samples),
        "duration_s": n_samples / fs_Hz,
        "g_mps2": g_mps2,
        "method": method,
        "detector": settings.as_dict(),
        "elapsed_s": elapsed_s,
        "x_real_time": (n_samples / fs_Hz) / elapsed_s if elapsed_s > 0 else None,
        "n_clutter_removed": int(imp.attrs.get("n_clutter_removed", 0)),
        "n_faint": int(imp["faint"].sum()) if "faint" in imp else 0,
        "n_guided_windows": int(imp.attrs.get("n_guided_windows", 0)),
        "n_rejected": len(rejected),
        "rejected_tau_s": rejected,
        "clutter_tau_s": list(imp.attrs.get("clutter_tau_s", [])),
        "notes": notes,
    }


def analyse_signal(
    x: np.ndarray,
    *,
    fs_Hz: float,
    method: str = "aic",
    g_mps2: float = G_MPS2,
    speed_from_dtau=None,
    launch_speed_from_dtau=None,
    speed_variants=(),
    threads: int | None = None,
    **detector_opts,
) -> tuple[pd.DataFrame, dict]:
    """Impact table and summary of a signal in memory (whole-signal processing).

    Parameters
    ----------
    x : ndarray, shape (n,)
        One channel.
    fs_Hz : float
        Sample rate, Hz.
    method : {"aic", "threshold", "xcorr"}
        Onset method (:mod:`acoustics.onset`).
    g_mps2 : float
        Gravitational acceleration for Eq. (2).
    speed_from_dtau, launch_speed_from_dtau : callable, optional
        Drag hook of :func:`acoustics.sequence.impact_table`.
    speed_variants : sequence of (callable, callable)
        The drag hook with one parameter at +1 sigma each (:func:`finish_table`).
    threads : int, optional
        Threads of the analysis, as :func:`analyse_recording` (the result does not
        depend on it).
    **detector_opts
        :class:`acoustics.onset.DetectorSettings` fields, the sequence options
        ``split_factor``, ``max_flight_s``, ``missed_factor``, ``double_factor``, and the
        error options ``error_method``, ``n_shift``, ``n_boot``, ``seed`` of
        :func:`acoustics.uncertainty.pick_uncertainty`, and ``faint_onset_error``
        (default False): add to the guided (``faint``) picks' ``tau_err_s`` their onset
        stage's own error (:func:`_with_onset_error`; measured in benchmarks/REPORT.md,
        issue 10: calibrates them better on the stress generator, over-states them
        ~1.6x on two of the three real recordings); ``faint_repick_error`` (default
        False): add to them the error of the whole guided pick, re-made from scratch on
        copies with the local background added (:func:`_with_repick_error`).

    Returns
    -------
    table : DataFrame
        Columns :data:`TABLE_COLUMNS`.
    summary : dict
        ``n_impacts``, ``n_sequences``, ``fs_Hz``, ``duration_s``, detector settings, ...
    """
    t0 = time.perf_counter()
    n_threads = _threads(threads)
    det_opts, seq_opts, err_opts = _split_opts(dict(detector_opts))
    settings = onset.settings_from_options(**det_opts)
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1 and x.size:
        settings = _adapt(settings, x, fs_Hz)
    n_threads = 1 if method == "xcorr" else n_threads  # xcorr: no error stage
    with ThreadPoolExecutor(1) if n_threads > 1 else contextlib.nullcontext() as pool:
        # more threads: the first pass's error stage runs while the guided walk does
        imp, det, pending = _detect(
            x, fs_Hz, method, settings, _stage_opts(err_opts), pool, max(1, n_threads - 1)
        )
        imp, labels = _guided_pass(
            imp,
            det,
            lambda lo, hi: x[lo:hi],
            x.size,
            seq_opts,
            method=method,
            err_opts=err_opts,
            pending=pending,
            threads=n_threads,
        )
    tab = finish_table(
        imp,
        labels=labels,
        g_mps2=g_mps2,
        resolve_s=settings.min_interval_s,
        speed_from_dtau=speed_from_dtau,
        launch_speed_from_dtau=launch_speed_from_dtau,
        speed_variants=speed_variants,
        samples=(lambda lo, hi: x[lo:hi], x.size, fs_Hz, det.sos)
        if settings.double_contacts
        else None,
        **seq_opts,
    )
    summ = _summary(
        tab,
        imp,
        fs_Hz=fs_Hz,
        n_samples=np.asarray(x).size,
        method=method,
        settings=settings,
        g_mps2=g_mps2,
        elapsed_s=time.perf_counter() - t0,
    )
    summ["tau_err"] = _error_summary(err_opts)
    return tab, summ


def _error_summary(err_opts: dict) -> dict:
    """How ``tau_err_s`` was estimated (acoustics.uncertainty), for the JSON summary."""
    em = err_opts.get("error_method", "shift")
    out = {"error_method": em, "interp": err_opts.get("interp", "auto")}
    if em == "bootstrap":
        out.update(n_boot=err_opts.get("n_boot", 40), seed=err_opts.get("seed", 0))
    else:
        out.update(n_shift=err_opts.get("n_shift", 4))
    for name in _GUIDED_ERROR_OPTS:
        if err_opts.get(name, False):
            out[name] = True
    if err_opts.get("precursor_error", False):
        out["precursor_error"] = True
    if err_opts.get("lobe_error", uncertainty.LOBE_ERROR):
        out["lobe_error"] = True
    return out


def analyse_recording(
    path: str | os.PathLike,
    *,
    channel: int | None = None,
    method: str = "aic",
    g_mps2: float = G_MPS2,
    block_s: float = 60.0,
    speed_from_dtau=None,
    launch_speed_from_dtau=None,
    speed_variants=(),
    allow_truncated: bool = False,
    threads: int | None = None,
    **detector_opts,
) -> tuple[pd.DataFrame, dict]:
    """Impact table and summary of a recording file, processed block-wise.

    Parameters
    ----------
    path : str or Path
        WAV/FLAC/OGG file (see :mod:`acoustics.io`).
    channel : int, optional
        Channel index (from 0); default the most impulsive channel.
    method, g_mps2, speed_from_dtau, launch_speed_from_dtau, **detector_opts
        As :func:`analyse_signal`.
    allow_truncated : bool
        A WAV whose sample data is cut short (:func:`acoustics.io.wav_truncation`) is an
        :class:`AudioError` unless this is true; then the part present is analysed and
        the summary's notes say how much is missing.
    block_s : float
        Nominal block length in seconds for a mono file, divided by the number of
        channels (60 s at 96 kHz = 46 MB of float64 per block plus ~1.3 s of overlap on
        each side); the result does not depend on it.
    threads : int, optional
        Threads of the analysis (default: numba's count, all cores unless the variable
        ``NUMBA_NUM_THREADS`` says otherwise; 1: everything in the calling thread). With
        more, the timing errors of the first pass's picks are measured while the guided
        walk runs and the walk's picks' errors in all threads; the result does not
        depend on it (bit for bit).

    Returns
    -------
    table, summary
        As :func:`analyse_signal`; the summary also has ``path``, ``channel``,
        ``n_channels``, ``subtype``.

    Raises
    ------
    AudioError
        Unreadable file, NaN/inf samples, bad channel index (:mod:`acoustics.io`).
    ParameterError
        Unknown method or option.
    """
    t0 = time.perf_counter()
    n_threads = _threads(threads)
    plan = plan_recording(
        path,
        channel=channel,
        method=method,
        g_mps2=g_mps2,
        block_s=block_s,
        allow_truncated=allow_truncated,
        **detector_opts,
    )
    det = plan.detector()
    parts, n_total, last_block = [], 0, []
    finish = dict(
        speed_from_dtau=speed_from_dtau,
        launch_speed_from_dtau=launch_speed_from_dtau,
        speed_variants=speed_variants,
        t0=t0,
    )
    if n_threads == 1 or plan.method == "xcorr":  # xcorr: no error stage
        for _k, part, n_end, _last in detect_blocks(plan, det, keep=last_block):
            parts.append(part)
            n_total = max(n_total, n_end)
        samples = last_block[0] if last_block else None
        return finish_recording(plan, parts, det, n_total, samples=samples, **finish)
    # more threads: each block's error stage runs in a thread of its own while the next
    # blocks are detected and the guided walk runs (neither reads the errors); the
    # walk's own picks' errors are measured in all threads after it
    with ThreadPoolExecutor(1) as pool:
        done = []
        for _k, part, x, start, before, n_end, _last in _first_pass(plan, det, keep=last_block):
            task = uncertainty._error_task(
                part.copy(),  # its own copy: the other thread writes columns to it
                x,
                plan.info.fs_Hz,
                plan.method,
                det.st,
                start,
                before,
                n_threads - 1,  # the walk has one
                _stage_opts(plan.err_opts),
            )
            done.append(pool.submit(task))
            parts.append(part)
            n_total = max(n_total, n_end)
        return finish_recording(
            plan,
            parts,
            det,
            n_total,
            samples=last_block[0] if last_block else None,
            pending=lambda: [d.result() for d in done],
            threads=n_threads,
            **finish,
        )


def _threads(threads) -> int:
    """The number of threads of one analysis (None: numba's, all cores unless the
    variable ``NUMBA_NUM_THREADS`` sets it, as for the DSMC)."""
    if threads is None:
        return int(numba.config.NUMBA_NUM_THREADS)
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise ParameterError(f"threads: must be an integer >= 1, got {threads!r}")
    return int(threads)


@dataclass(frozen=True)
class RecordingPlan:
    """How :func:`analyse_recording` cuts one recording into blocks (plain, picklable data).

    ``block`` frames per block (block ``k`` nominally ``[k*block, (k+1)*block)``), read
    with ``overlap`` frames on each side; ``n_blocks`` blocks if the file decodes in
    full; ``splittable``: blocks can be detected in separate processes and merged
    exactly (uncompressed or lossless samples, not truncated, method not ``"xcorr"``,
    whose template is the recording's first clean impact).
    """

    path: str
    info: io.AudioInfo
    cut: tuple | None
    channel: int
    method: str
    settings: onset.DetectorSettings
    seq_opts: dict
    err_opts: dict
    g_mps2: float
    block: int
    overlap: int

    @property
    def block_s(self) -> float:
        return self.block / self.info.fs_Hz

    @property
    def n_blocks(self) -> int:
        # the last block runs to the end: it absorbs a remainder within the overlap
        return max(1, -(-(self.info.n_frames - self.overlap) // self.block))

    @property
    def exact_reads(self) -> bool:
        """Uncompressed or lossless samples: any segment reads the same values however
        the file is cut (a lossy codec's decoding may depend on where it starts)."""
        return self.info.subtype.startswith(("PCM", "FLOAT", "DOUBLE", "ULAW", "ALAW"))

    @property
    def splittable(self) -> bool:
        return self.cut is None and self.method != "xcorr" and self.exact_reads

    def detector(self) -> RecordingDetector:
        """A fresh detector for the blocks of this recording."""
        return RecordingDetector(fs_Hz=self.info.fs_Hz, method=self.method, settings=self.settings)


class RecordingDetector(onset.BlockDetector):
    """The block detector of :func:`detect_blocks` with the state of the uncertainty stage.

    ``last_pick_s``: ``tau_s`` of the last pick of the blocks so far (None before the
    first), which limits the next pick's predictor window in
    :func:`acoustics.uncertainty.with_pick_uncertainty`. Being an attribute, it is part
    of the state :mod:`bouncelab.archive` compares at the seams of segments.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.last_pick_s: float | None = None


def plan_recording(
    path: str | os.PathLike,
    *,
    channel: int | None = None,
    method: str = "aic",
    g_mps2: float = G_MPS2,
    block_s: float = 60.0,
    allow_truncated: bool = False,
    **detector_opts,
) -> RecordingPlan:
    """Check a recording and the options, choose the channel and the blocks (no detection).

    Arguments as :func:`analyse_recording`; raises its errors.
    """
    info = io.probe(path)
    cut = io.wav_truncation(path)
    if cut is not None and not allow_truncated:
        raise AudioError(
            f"{info.path}: truncated WAV: the header declares {cut[0]} bytes of samples, the "
            f"file holds {cut[1]} ({100 * cut[1] / cut[0]:.1f} %); analyse the part present "
            "with `allow_truncated=True`"
        )
    det_opts, seq_opts, err_opts = _split_opts(dict(detector_opts))
    settings = onset.settings_from_options(**det_opts)
    settings.validate(info.fs_Hz)
    if not (np.isfinite(block_s) and block_s > 0):
        raise ParameterError(f"block_s must be > 0, got {block_s!r}")
    if channel is not None:
        ch = io._check_channel(channel, info.n_channels, info.path)
    else:  # select_channel reads the file; a mono file has one choice
        ch = 0 if info.n_channels == 1 else io.select_channel(path)
    if settings.adaptive_highpass:
        with io.SegmentReader(path, ch, info) as read:
            settings = _adapt(settings, read(0, int(HIGHPASS_PROBE_S * info.fs_Hz)), info.fs_Hz)
    det = onset.BlockDetector(fs_Hz=info.fs_Hz, method=method, settings=settings)
    frame = det.geo["frame"]
    # soundfile decodes all channels of a block: keep the block's memory independent of them
    block = max(frame, int(block_s * info.fs_Hz / info.n_channels) // frame * frame)
    return RecordingPlan(
        path=str(path),
        info=info,
        cut=cut,
        channel=ch,
        method=method,
        settings=settings,
        seq_opts=seq_opts,
        err_opts=err_opts,
        g_mps2=g_mps2,
        block=block,
        overlap=det.context,
    )


def detect_blocks(
    plan: RecordingPlan, det: RecordingDetector, first: int = 0, stop=None, *, keep=None
):
    """Detect block by block from block ``first`` (to ``stop`` or the end) with ``det``.

    Yields ``(k, impacts, n_end, is_last)`` per block ``k``: the impacts triggered in its
    nominal range (:meth:`acoustics.onset.BlockDetector.process`) with ``tau_err_s``
    measured on the block's samples (:func:`acoustics.uncertainty.with_pick_uncertainty`:
    each pick's random stream is seeded by its sample index, so no result depends on the
    cut into blocks) and the end of the samples read (frames). ``det`` carries its state
    (:class:`RecordingDetector`) from block to block, so blocks must
    come in order; started at ``first > 0`` with a fresh detector, the result equals the
    serial one only where the state agrees (see :mod:`bouncelab.archive`).
    ``keep``: a list that holds ``(start, samples)`` of the latest block (for
    :func:`finish_recording`'s ``samples``).
    """
    for k, part, x, start, before, n_end, last in _first_pass(plan, det, first, stop, keep):
        part = uncertainty.with_pick_uncertainty(
            part,
            x,
            fs_Hz=plan.info.fs_Hz,
            method=plan.method,
            settings=det.st,
            start=start,
            before_s=before,
            **_stage_opts(plan.err_opts),
        )
        yield k, part, n_end, last


def _first_pass(plan: RecordingPlan, det: RecordingDetector, first=0, stop=None, keep=None):
    """:func:`detect_blocks` without the error stage: yields ``(k, impacts, x, start,
    before_s, n_end, is_last)``, the block's samples ``x`` from ``start`` and the last
    pick before the block's (``det.last_pick_s`` before it: the error stage's
    ``before_s``)."""
    blocks = io.iter_blocks(
        plan.path,
        channel=plan.channel,
        block_frames=plan.block,
        overlap_frames=plan.overlap,
        info=plan.info,
        first_block=first,
    )
    for k, (start, x, last) in enumerate(blocks, start=first):
        if stop is not None and k >= stop:
            break
        core_lo = k * plan.block  # the nominal range of block k; the last one runs to the end
        core_hi = start + x.size if last else core_lo + plan.block
        part = det.process(x, start, core_lo, core_hi)
        before = det.last_pick_s
        if len(part):
            det.last_pick_s = float(part["tau_s"].iloc[-1])
        if keep is not None:
            keep[:] = [(start, x)]
        yield k, part, x, start, before, start + x.size, last


def finish_recording(
    plan: RecordingPlan,
    parts: list,
    det: onset.BlockDetector,
    n_total: int,
    *,
    speed_from_dtau=None,
    launch_speed_from_dtau=None,
    speed_variants=(),
    t0: float | None = None,
    samples=None,
    pending=None,
    threads: int = 1,
) -> tuple[pd.DataFrame, dict]:
    """Impact table and summary from the per-block detections of :func:`detect_blocks`.

    ``det`` is the detector after the last block, ``n_total`` the frames decoded,
    ``t0`` the :func:`time.perf_counter` at the start (for ``elapsed_s``); the speed
    options as :func:`analyse_recording`. ``samples``: ``(start, x)``, samples of the
    analysed channel decoded already (the last block, ``detect_blocks(..., keep=)``); the
    guided pass reads its windows inside them from there instead of decoding them again
    (lossless recordings only; the result is the same). ``pending``: ``parts`` are
    without their timing errors, ``pending()`` returns them with (:func:`_attach_errors`;
    waited for after the guided walk); ``threads``: those of the guided picks' errors.
    """
    t0 = time.perf_counter() if t0 is None else t0
    settings, info, cut = plan.settings, plan.info, plan.cut
    imp = pd.concat(parts, ignore_index=True) if parts else onset._empty_table()
    if pending is not None:
        imp["_row"] = np.arange(len(imp))
    imp = det.finalize(imp)
    imp = imp[imp["tau_s"].notna()].sort_values("tau_s", kind="stable").reset_index(drop=True)
    imp, _ = onset.remove_clutter(imp, settings)
    # the guided second pass runs on the whole recording after the blocks are merged: the
    # same result however the blocks were detected (serially or in segments)
    with io.SegmentReader(plan.path, plan.channel, info) as seg_read:
        # lossless samples are the same however they are read: read them in chunks once
        read = _ChunkedReader(seg_read, n_total, preload=samples) if plan.exact_reads else seg_read
        imp, labels = _guided_pass(
            imp,
            det,
            read,
            n_total,
            plan.seq_opts,
            method=plan.method,
            err_opts=plan.err_opts,
            pending=pending,
            threads=threads,
        )
        tab = finish_table(
            imp,
            labels=labels,
            g_mps2=plan.g_mps2,
            resolve_s=settings.min_interval_s,
            speed_from_dtau=speed_from_dtau,
            launch_speed_from_dtau=launch_speed_from_dtau,
            speed_variants=speed_variants,
            samples=(read, n_total, info.fs_Hz, det.sos) if settings.double_contacts else None,
            **plan.seq_opts,
        )
    summ = _summary(
        tab,
        imp,
        fs_Hz=info.fs_Hz,
        n_samples=n_total,
        method=plan.method,
        settings=settings,
        g_mps2=plan.g_mps2,
        elapsed_s=time.perf_counter() - t0,
    )
    if cut is not None:
        summ["notes"].append(
            f"truncated WAV: only {cut[1]} of the {cut[0]} bytes of samples the header "
            "declares are present; the part present was analysed"
        )
    if io.ogg_truncated(plan.path):
        summ["notes"].append(
            "truncated Ogg file: the last page has no end-of-stream flag; the part present "
            "was analysed"
        )
    if n_total < info.n_frames:
        summ["notes"].append(
            f"only {n_total} of the {info.n_frames} frames in the header could be decoded "
            "(truncated file?)"
        )
    summ.update(
        path=str(Path(plan.path)),
        channel=int(plan.channel),
        n_channels=info.n_channels,
        subtype=info.subtype,
    )
    summ["tau_err"] = _error_summary(plan.err_opts)
    return tab, summ
