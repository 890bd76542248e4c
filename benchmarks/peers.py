"""Peer impact detectors, scoring against ground truth, and the real-recording references.

Peers (each ``detect_<peer>(x, fs_Hz) -> ndarray`` of onset times in s, channel 0 of ``x``;
each raises :class:`PeerMissing` ("skipped: <peer> not installed") when its library is
absent; ``obspy`` and ``librosa`` are the optional ``bench`` dependency group):

``detect_obspy``
    ObsPy's textbook seismic picker on a 4th-order Butterworth high-pass at 100 Hz (keeps
    a basketball's 100-300 Hz modes, removes most of the mains hum):
    ``obspy.signal.trigger.recursive_sta_lta`` (STA 1 ms, LTA 20 ms), ``trigger_onset``
    (on 3.0, off 1.5), then each trigger re-picked as the minimum of
    ``obspy.signal.trigger.aic_simple`` on the window from 10 ms before the trigger (but
    not before the previous trigger's end) to 2 ms after it.
``detect_librosa``
    ``librosa.onset.onset_detect(y=x, sr=fs, units="time", backtrack=True,
    hop_length=h)`` with otherwise default parameters (spectral-flux onset strength of a
    mel spectrogram, peak picking, back-tracked to the preceding energy minimum), ``h`` =
    128 samples at 48 kHz scaled with the sample rate to a power of two (2.7 ms).
``detect_phyphox``
    phyphox's "(In)elastic collision" experiment (``inelastic_collision.phyphox`` of the
    phyphox/phyphox-experiments repository, and its instructions in
    phyphox/experiment-collection ``en/instructions/inelastic-collision``): the microphone
    samples (normalised to -1..1) arrive in chunks; per chunk the app takes the largest
    sample (``<max>``: signed, not absolute) and its position; if that maximum exceeds
    the threshold (default 0.1 "on a scale from zero to one") and its time is at least the
    "minimum delay" (default 0.1 s) after the previous event, the time of that largest
    sample is an event. The app keeps only six events (t0..t5, for its display); here every
    event is kept. Chunk length: 0.1 s (the app processes whatever the audio buffer holds
    per analysis cycle; 4800 samples at 48 kHz was used by the older ``bench_detect.py``).
    The threshold is taken relative to the file's largest absolute sample (a phone's
    recording sits near full scale; a float file in volts does not, and a user tunes
    the threshold until the bounces trigger); ``relative=False`` gives the app's absolute
    threshold.

Scoring: :func:`score` (one-to-one matching within a tolerance), :func:`recall_vs_snr`.
References of the shared real recordings: :func:`load_references`.
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import signal as sps

__all__ = [
    "PeerMissing",
    "PEERS",
    "detect_obspy",
    "detect_librosa",
    "detect_phyphox",
    "score",
    "recall_vs_snr",
    "RealReference",
    "load_references",
    "SNR_BINS_DB",
]

SNR_BINS_DB = (0.0, 5.0, 10.0, 15.0, 20.0, 30.0, np.inf)  # local SNR bins of the benchmark
REFERENCES_JSON = Path(__file__).resolve().parents[2] / "shared" / "real" / "references.json"


class PeerMissing(RuntimeError):
    """A peer's library is not installed (the benchmark prints "skipped")."""


def _channel0(x) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    return x[:, 0] if x.ndim == 2 else x


def _import(name: str):
    try:
        return __import__(name)
    except ImportError as exc:
        raise PeerMissing(f"skipped: {name} not installed (pip install {name})") from exc


# ---------------------------------------------------------------- ObsPy STA/LTA + AIC
OBSPY_HP_HZ = 100.0  # high-pass corner: keeps 100-300 Hz floor impacts, cuts most hum
OBSPY_STA_S = 1e-3  # short-term average: about one impact's first ms
OBSPY_LTA_S = 20e-3  # long-term average: shorter than the shortest flights we score (5 ms x 4)
OBSPY_ON, OBSPY_OFF = 3.0, 1.5  # textbook trigger thresholds of the STA/LTA ratio
OBSPY_AIC_PRE_S, OBSPY_AIC_POST_S = 10e-3, 2e-3  # AIC re-pick window around a trigger


def detect_obspy(
    x,
    fs_Hz: float,
    *,
    hp_Hz: float = OBSPY_HP_HZ,
    sta_s: float = OBSPY_STA_S,
    lta_s: float = OBSPY_LTA_S,
    on: float = OBSPY_ON,
    off: float = OBSPY_OFF,
) -> np.ndarray:
    """Onsets by recursive STA/LTA + trigger_onset + AIC re-pick (module docstring).

    Parameters
    ----------
    x : ndarray, shape (n,) or (n, ch)
        Samples (channel 0 is used).
    fs_Hz : float
        Sample rate, Hz.

    Returns
    -------
    ndarray, shape (k,)
        Onset times in s, sorted.
    """
    _import("obspy")
    from obspy.signal.trigger import aic_simple, recursive_sta_lta, trigger_onset

    y = _channel0(x)
    sos = sps.butter(4, hp_Hz, "highpass", fs=fs_Hz, output="sos")
    y = sps.sosfilt(sos, y)
    scale = np.max(np.abs(y)) if y.size else 0.0
    if scale == 0:
        return np.array([])
    y = np.ascontiguousarray(y / scale)  # STA/LTA is scale-free; avoid denormals
    nsta = max(1, int(round(sta_s * fs_Hz)))
    nlta = max(nsta + 1, int(round(lta_s * fs_Hz)))
    cft = recursive_sta_lta(y, nsta, nlta)
    cft[:nlta] = 0.0  # the LTA is not yet settled
    trig = trigger_onset(cft, on, off)
    out = []
    prev_end = 0
    pre, post = int(OBSPY_AIC_PRE_S * fs_Hz), int(OBSPY_AIC_POST_S * fs_Hz)
    for t_on, t_off in trig:
        lo, hi = max(prev_end, t_on - pre), min(y.size, t_on + post)
        prev_end = t_off
        if hi - lo < 8:
            out.append(t_on / fs_Hz)
            continue
        aic = aic_simple(y[lo:hi])
        k = int(np.argmin(aic[2:-2])) + 2  # the ends are degenerate (variance of 1 sample)
        out.append((lo + k) / fs_Hz)
    return np.array(out)


# ---------------------------------------------------------------- librosa onset_detect
LIBROSA_HOP_48K = 128  # hop at 48 kHz: 2.7 ms


def detect_librosa(x, fs_Hz: float, *, hop_length: int | None = None) -> np.ndarray:
    """Onsets by ``librosa.onset.onset_detect(units="time", backtrack=True)``.

    Parameters
    ----------
    x : ndarray, shape (n,) or (n, ch)
        Samples (channel 0 is used).
    fs_Hz : float
        Sample rate, Hz.
    hop_length : int, optional
        Default 128 at 48 kHz, scaled with ``fs_Hz`` to the nearest power of two.

    Returns
    -------
    ndarray, shape (k,)
        Onset times in s.
    """
    _import("librosa")
    import librosa.onset

    y = _channel0(x)
    if hop_length is None:
        hop_length = int(2 ** round(np.log2(LIBROSA_HOP_48K * fs_Hz / 48000.0)))
    peak = np.max(np.abs(y)) if y.size else 0.0
    if peak == 0:
        return np.array([])
    # librosa works in float32: bring a 1e-6 V float file to unit scale first
    with warnings.catch_warnings():  # "empty filters" of the mel basis at 8 kHz
        warnings.simplefilter("ignore", UserWarning)
        t = librosa.onset.onset_detect(
            y=(y / peak).astype(np.float32),
            sr=int(round(fs_Hz)),
            units="time",
            backtrack=True,
            hop_length=hop_length,
        )
    return np.asarray(t, dtype=float)


# ---------------------------------------------------------------- phyphox
PHYPHOX_THRESHOLD = 0.1  # app default "Threshold" (0..1 of full scale)
PHYPHOX_MIN_DELAY_S = 0.1  # app default "Minimum Delay"
PHYPHOX_CHUNK_S = 0.1  # samples per analysis cycle (see module docstring)


def detect_phyphox(
    x,
    fs_Hz: float,
    *,
    threshold: float = PHYPHOX_THRESHOLD,
    min_delay_s: float = PHYPHOX_MIN_DELAY_S,
    chunk_s: float = PHYPHOX_CHUNK_S,
    relative: bool = True,
) -> np.ndarray:
    """Events of phyphox's "(In)elastic collision" experiment (module docstring).

    Parameters
    ----------
    x : ndarray, shape (n,) or (n, ch)
        Samples (channel 0 is used).
    fs_Hz : float
        Sample rate, Hz.
    threshold : float
        Trigger level; relative to the largest absolute sample if ``relative``.
    min_delay_s : float
        Dead time after an event, s.
    chunk_s : float
        Length of one analysis chunk, s.

    Returns
    -------
    ndarray, shape (k,)
        Event times in s (the time of each accepted chunk's largest sample).
    """
    y = _channel0(x)
    if y.size == 0:
        return np.array([])
    thr = threshold * np.max(np.abs(y)) if relative else threshold
    n = max(1, int(round(chunk_s * fs_Hz)))
    n_chunks = -(-y.size // n)
    pad = np.full(n_chunks * n, -np.inf)
    pad[: y.size] = y
    blocks = pad.reshape(n_chunks, n)
    pos = np.argmax(blocks, axis=1)
    mx = blocks[np.arange(n_chunks), pos]
    out = []
    last = -np.inf
    for k in np.flatnonzero(mx > thr):
        t = (k * n + pos[k]) / fs_Hz
        if t >= last + min_delay_s:  # the app: "if limit <= t" with limit = last + mindelay
            out.append(t)
            last = t
    return np.array(out)


PEERS = {"obspy": detect_obspy, "librosa": detect_librosa, "phyphox": detect_phyphox}


# ---------------------------------------------------------------- scoring
def score(found_s, truth_s, tol_s: float = 1e-3) -> dict:
    """One-to-one matching of detections to true onsets within ``tol_s``.

    Pairs are taken greedily in order of increasing ``|found - truth|`` (each detection and
    each true onset used at most once), which is the optimal assignment when the true
    onsets are more than ``2 tol_s`` apart.

    Parameters
    ----------
    found_s, truth_s : array_like
        Detected and true onset times, s.
    tol_s : float or array_like, shape (n_true,)
        Largest accepted ``|found - truth|``, s (one value, or one per true onset).

    Returns
    -------
    dict
        ``recall``, ``precision`` (NaN when undefined), ``n_true``, ``n_found``,
        ``n_matched``, ``pairs`` (int array (k, 2): truth index, found index, sorted by
        truth index), ``err_s`` (found - truth of each pair), ``matched`` (bool per true
        onset), ``found_of_truth`` (index of the matched detection per true onset, -1 if
        none), ``false`` (bool per detection: unmatched).
    """
    f = np.asarray(found_s, dtype=float).ravel()
    t = np.asarray(truth_s, dtype=float).ravel()
    fo = np.argsort(f, kind="stable")
    fs_ = f[fo]
    tol = np.broadcast_to(np.asarray(tol_s, dtype=float), t.shape)
    cand = []
    for i, ti in enumerate(t):
        lo = np.searchsorted(fs_, ti - tol[i], side="left")
        hi = np.searchsorted(fs_, ti + tol[i], side="right")
        for j in range(lo, hi):
            cand.append((abs(fs_[j] - ti), i, fo[j]))
    cand.sort()
    used_t = np.zeros(t.size, bool)
    used_f = np.zeros(f.size, bool)
    pairs = []
    for _, i, j in cand:
        if not used_t[i] and not used_f[j]:
            used_t[i] = used_f[j] = True
            pairs.append((i, j))
    pairs = np.array(sorted(pairs), dtype=int).reshape(-1, 2)
    fot = np.full(t.size, -1)
    fot[pairs[:, 0]] = pairs[:, 1]
    k = len(pairs)
    return {
        "recall": k / t.size if t.size else np.nan,
        "precision": k / f.size if f.size else np.nan,
        "n_true": int(t.size),
        "n_found": int(f.size),
        "n_matched": k,
        "pairs": pairs,
        "err_s": f[pairs[:, 1]] - t[pairs[:, 0]],
        "matched": used_t,
        "found_of_truth": fot,
        "false": ~used_f,
    }


def recall_vs_snr(matches, truth_snr_dB, bins=SNR_BINS_DB) -> pd.DataFrame:
    """Recall of the true onsets in bins of their local SNR.

    Parameters
    ----------
    matches : dict from :func:`score`, or bool array (per true onset: found)
    truth_snr_dB : array_like
        Local SNR of each true onset, dB (same order).
    bins : sequence of float
        Bin edges in dB; a bin holds ``lo <= snr < hi``. Onsets below the first edge are
        counted in a first bin ``< bins[0]``.

    Returns
    -------
    DataFrame
        Columns ``bin`` (label), ``lo_dB``, ``hi_dB``, ``n``, ``n_found``, ``recall``.
    """
    m = matches["matched"] if isinstance(matches, dict) else np.asarray(matches, bool)
    s = np.asarray(truth_snr_dB, dtype=float)
    edges = [-np.inf, *bins] if bins[0] > -np.inf else list(bins)
    rows = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (s >= lo) & (s < hi)
        n = int(sel.sum())
        rows.append(
            {
                "bin": _bin_label(lo, hi),
                "lo_dB": lo,
                "hi_dB": hi,
                "n": n,
                "n_found": int(m[sel].sum()),
                "recall": m[sel].mean() if n else np.nan,
            }
        )
    return pd.DataFrame(rows)


def _bin_label(lo, hi) -> str:
    if not np.isfinite(lo):
        return f"<{hi:g}"
    if not np.isfinite(hi):
        return f"{lo:g}+"
    return f"{lo:g}-{hi:g}"


# ---------------------------------------------------------------- real references
@dataclass
class RealReference:
    """The reference annotation of one shared real recording.

    Attributes
    ----------
    name : str
        File stem (``eepsmedia_pingpong``).
    path : Path
        The WAV file.
    impacts_s : ndarray, shape (n,)
        Every impact a careful listener accepts, sorted, s.
    faint : ndarray of bool, shape (n,)
        Impact visible only where the sequence predicts it.
    uncertainty_s : ndarray, shape (n,)
        Per-impact uncertainty of the reference time, s.
    rejected_s : ndarray
        Transients judged not to be bounces, s.
    precursors_s : ndarray
        Weak arrivals 8-9 ms before some loud bounces (either may be taken as the impact).
    drops : list of ndarray
        Indices into ``impacts_s`` of each drop sequence (a new drop where a flight exceeds
        3 times the previous one; each of the three shared files is one drop).
    note : str
        The annotator's note on the file.
    """

    name: str
    path: Path
    impacts_s: np.ndarray
    faint: np.ndarray
    uncertainty_s: np.ndarray
    rejected_s: np.ndarray
    precursors_s: np.ndarray
    drops: list
    note: str


def load_references(path: str | os.PathLike | None = None) -> dict[str, RealReference]:
    """Read ``references.json`` (default ``../shared/real/references.json``).

    Returns
    -------
    dict
        File stem -> :class:`RealReference`, for every file with an ``impacts`` list.
    """
    path = Path(path) if path is not None else REFERENCES_JSON
    with open(path) as f:
        ref = json.load(f)
    out = {}
    for name, times in ref["impacts"].items():
        t = np.asarray(times, dtype=float)
        order = np.argsort(t, kind="stable")
        t = t[order]
        unc = np.asarray(ref.get("uncertainty_ms", {}).get(name, [np.nan] * t.size), float)
        unc = unc[order] * 1e-3
        faint_t = np.asarray(ref.get("faint", {}).get(name, []), dtype=float)
        faint = np.isin(t, faint_t)
        if faint.sum() != faint_t.size:
            raise ValueError(f"{path}: {name}: a 'faint' time is not among its impacts")
        out[name] = RealReference(
            name=name,
            path=path.parent / f"{name}.wav",
            impacts_s=t,
            faint=faint,
            uncertainty_s=unc,
            rejected_s=np.sort(np.asarray(ref.get("rejected", {}).get(name, []), float)),
            precursors_s=np.sort(np.asarray(ref.get("precursors", {}).get(name, []), float)),
            drops=_split_drops(t),
            note=ref.get("notes", {}).get(name, ""),
        )
    return out


def _split_drops(t: np.ndarray, factor: float = 3.0) -> list:
    if t.size == 0:
        return []
    d = np.diff(t)
    starts = [0] + [i + 1 for i in range(1, d.size) if d[i] > factor * d[i - 1]]
    ends = starts[1:] + [t.size]
    return [np.arange(a, b) for a, b in zip(starts, ends, strict=True)]
