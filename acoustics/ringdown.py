"""Does a detection sound like the recording's impacts? (a click, a noise burst do not)

An impact sets the plate (or the floor, the ball) ringing in its modes: after the first
millisecond of a bounce its sound goes on, decaying over the modes' decay times, at the
modes' frequencies, both properties of the plate and so the same for every impact of one
recording. A click (an electrical pop, a tap of a cable, a mouse button) is a pulse of a
fraction of a millisecond and then nothing, or only the room's diffuse tail, far below
it; a noise burst (handling, a rustle) or speech rings, but not at the plate's modes.
Both are measured against the recording's own impacts, not against fixed numbers.

Ring-down. Per detection at onset ``tau`` (the detector's band, ``sos``; the background
power ``B`` per sample from ``LEAD_S`` before the onset, the previous impacts' ring-down
plus the noise):

    E_d = sum over [tau, tau + DIRECT_S) of y^2 - B n_d      (the direct sound, less the background)
    R = sum over [tau + DIRECT_S, tau + RING_END_S) of y^2   (all that is heard in the ring-down)

The recording's own ring fraction ``q_ref`` is the median of ``(R - B n_r) / E_d`` over the
impacts given as reference (those of the tracked drops, at least ``REF_SNR_DB`` above
their background). A detection does not ring like an impact when

    R < q_ref E_d 10^(-NO_RING_DB / 10):

everything recorded in its ring-down window, background included, is ``NO_RING_DB``
(15 dB) below the ring-down that this recording's impacts have after a direct sound as
strong. The background can only add to ``R`` (whatever it does after the onset: the
previous ring-down decays, the noise goes on), so a faint impact inside a loud
ring-down is never flagged for want of a ring, and the test needs no estimate of the
background after the onset.

Modes. The power spectrum of the ``SPEC_S`` (4 ms) from the onset less that of as long
before it is the detection's excess spectrum; the reference impacts' median (normalised)
excess spectrum defines the modes' bins, the fewest holding ``MODE_SHARE`` (80 %) of it,
and ``f_ref``, the median share of the references' own excess energy in those bins. A
detection whose excess is ``SPEC_EXCESS_DB`` above the background's and whose share ``f``
is nearer (in log) to a broadband sound's, the share ``c`` of the bins the modes cover,
than to ``f_ref`` (``f < sqrt(c f_ref)``) is not at the modes (:func:`off_modes`).
Clipped detections are not tested (clipping spreads an impact's energy over harmonics).

Measured (benchmarks/REPORT.md, "Issue 9, round 5: clicks and bursts"), on the first-pass
detections of the stress generator's kept sets (seeds 1 and 2, 80 files): flagged 82 of
149 clicks, 87 of 112 noise bursts, 2 of 90 detections inside speech-like chirps, and 4 of
5018 impacts (three in one file, two modes at 4.4 and 9.1 kHz, found again by the guided
walk); the lowest ring-down of an impact was 10.6 dB below its recording's. On the three
shared real recordings, none of their 171 first-pass reference bounces is flagged (the
lowest ring-down 5.5 dB below its recording's; the lowest mode share 0.39 where the
threshold is 0.33, in ``eepsmedia_pingpong``).

References
----------
Seed paper Sec. 2 (the impact's sound: the plate's damped modes).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
from scipy import signal

from acoustics.characteristic import sos_filter

__all__ = [
    "ring_energies",
    "ring_reference",
    "no_ring",
    "mode_reference",
    "off_modes",
    "not_impacts",
    "RingChecked",
]

DIRECT_S = 1e-3  # the direct sound: the first millisecond after the onset
RING_END_S = 4e-3  # the ring-down measured from 1 ms to 4 ms after it (modes of >= 0.3 ms)
LEAD_S = (3e-3, 2.5e-4)  # the background: from 3 ms to 0.25 ms before the onset
NO_RING_DB = 15.0  # 15 dB less ring-down than the recording's impacts: not an impact
REF_SNR_DB = 20.0  # reference impacts: at least 20 dB above their background
MIN_REF = 3  # ... at least three of them, else no test
SPEC_S = 4e-3  # the spectrum of the first 4 ms after the onset (the modes' ring) ...
MODE_SHARE = 0.8  # ... the bins holding 80 % of the reference impacts' are the modes
SPEC_EXCESS_DB = 10.0  # the spectrum is compared where it is 10 dB above the background's


@functools.lru_cache(maxsize=8)
def _geometry(fs_Hz: float, warm_s: float) -> tuple:
    """The windows of :func:`ring_energies` in samples: ``(warm, lead, after, n_d, n_end,
    n_s, lead_end, n_lead)``."""
    ms = lambda v: int(round(v * fs_Hz))  # noqa: E731
    warm, lead_end = ms(warm_s), ms(LEAD_S[1])
    n_d, n_end, n_s = max(ms(DIRECT_S), 1), max(ms(RING_END_S), 2), max(ms(SPEC_S), 8)
    lead = max(ms(LEAD_S[0]), n_s + lead_end)  # samples read before the onset
    return warm, lead, max(n_end, n_s), n_d, n_end, n_s, lead_end, ms(LEAD_S[0])


@functools.lru_cache(maxsize=8)
def _hann(n: int) -> np.ndarray:
    """``np.hanning(n)``, made once (read-only)."""
    w = np.hanning(n)
    w.flags.writeable = False
    return w


def ring_energies(
    read: Callable,
    n_samples: int,
    tau_s: np.ndarray,
    *,
    fs_Hz: float,
    sos: np.ndarray,
    warm_s: float = 0.02,
) -> dict:
    """What each detection sounds like: its direct sound, ring-down and spectrum.

    Parameters
    ----------
    read : callable
        ``read(lo, hi)`` -> raw samples ``[lo, hi)`` of the analysed channel.
    n_samples : int
        Length of the recording (samples).
    tau_s : ndarray, shape (n,)
        Onset times, s.
    fs_Hz : float
        Sample rate, Hz.
    sos : ndarray
        The detector's band (second-order sections).
    warm_s : float
        The filter's warm-up read before each window, s.

    Returns
    -------
    dict of ndarray
        ``E_d``, ``R``, ``bg_r``, shape (n,): the direct sound's energy less the
        background's, all the energy in the ring-down window (module docstring; squared
        sample units) and the background's energy over a window of that length
        (``B n_r``); ``P_on``, ``P_bg``, shape (n, n_bins): Hann-windowed power spectra
        (zero-padded to 4 x ``SPEC_S``) of the ``SPEC_S`` from the onset and of as long
        before ``LEAD_S[1]`` before it (the background). NaN where the windows leave the
        recording.

    Examples
    --------
    >>> import numpy as np
    >>> from acoustics import onset
    >>> fs = 48000.0
    >>> x = np.random.default_rng(0).standard_normal(9600) * 1e-3
    >>> u = np.arange(4800) / fs
    >>> x[2400:7200] += np.sin(2 * np.pi * 3000 * u) * np.exp(-u / 3e-3)  # an impact
    >>> x[7800] += 1.0  # a click
    >>> sos = onset._highpass_sos(1000.0, fs)
    >>> s = ring_energies(lambda a, b: x[a:b], x.size, np.array([0.05, 7800 / fs]),
    ...                   fs_Hz=fs, sos=sos)
    >>> q = s["R"] / s["E_d"]
    >>> bool(q[0] > 0.3), bool(q[1] < 0.01)
    (True, True)
    """
    t = np.asarray(tau_s, dtype=float).ravel()
    warm, lead, after, n_d, n_end, n_s, lead_end, n_lead = _geometry(fs_Hz, warm_s)
    n0 = np.floor(t * fs_Hz).astype(np.int64)
    ok = (n0 - lead - warm >= 0) & (n0 + after <= n_samples)
    out = {k: np.full(t.size, np.nan) for k in ("E_d", "R", "bg_r")}
    out["P_on"] = np.full((t.size, 2 * n_s + 1), np.nan)
    out["P_bg"] = out["P_on"].copy()
    if not ok.any():
        return out
    if t.size == 1:  # a guided hit: without scipy's per-call cost (the same values)
        a = int(n0[0])
        x = np.asarray(read(a - lead - warm, a + after), dtype=np.float64)
        y = sos_filter(x, sos)[None, warm:]
    else:
        seg = np.stack(
            [np.asarray(read(a - lead - warm, a + after), dtype=np.float64) for a in n0[ok]]
        )
        y = signal.sosfilt(sos, seg, axis=-1)[:, warm:]
    y2 = y**2
    B = y2[:, lead - n_lead : lead - lead_end].mean(axis=1)
    out["E_d"][ok] = y2[:, lead : lead + n_d].sum(axis=1) - B * n_d
    out["R"][ok] = y2[:, lead + n_d : lead + n_end].sum(axis=1)
    out["bg_r"][ok] = B * (n_end - n_d)
    # both spectra (the background's rows, then the onset's) in one transform
    k = y.shape[0]
    w = _hann(n_s)
    z = np.empty((2 * k, n_s))
    np.multiply(y[:, lead - lead_end - n_s : lead - lead_end], w, out=z[:k])
    np.multiply(y[:, lead : lead + n_s], w, out=z[k:])
    P = np.abs(np.fft.rfft(z, 4 * n_s, axis=-1)) ** 2
    out["P_bg"][ok] = P[:k]
    out["P_on"][ok] = P[k:]
    return out


def ring_reference(E_d: np.ndarray, R: np.ndarray, bg_r: np.ndarray, ref: np.ndarray) -> float:
    """The recording's ring fraction ``q_ref``: the median ``(R - bg_r) / E_d`` of the
    reference impacts ``ref`` (NaN with fewer than ``MIN_REF`` of them with a positive
    ``E_d``).

    Examples
    --------
    >>> import numpy as np
    >>> ring_reference(np.array([1.0, 2.0, 1.5, 1.0]), np.array([0.6, 1.1, 0.7, 0.1]),
    ...                np.full(4, 0.1), np.array([True, True, True, False]))
    0.5
    """
    E_d, R, bg_r = (np.asarray(v, dtype=float) for v in (E_d, R, bg_r))
    r = np.asarray(ref, dtype=bool) & (E_d > 0) & np.isfinite(R)
    if r.sum() < MIN_REF:
        return np.nan
    return float(np.median((R[r] - bg_r[r]) / E_d[r]))


def no_ring(E_d: np.ndarray, R: np.ndarray, q_ref: float) -> np.ndarray:
    """Detections that do not ring down like the recording's impacts (module docstring).

    Parameters
    ----------
    E_d, R : ndarray, shape (n,)
        From :func:`ring_energies`.
    q_ref : float
        The recording's ring fraction (:func:`ring_reference`; NaN or <= 0: nothing is
        flagged).

    Returns
    -------
    ndarray of bool, shape (n,)
        True where all the energy of the ring-down window is ``NO_RING_DB`` below the
        ring-down of an impact of the recording with that direct energy.

    Examples
    --------
    >>> import numpy as np
    >>> E_d = np.array([1.0, 2.0, 1.0, 1.0])
    >>> R = np.array([0.5, 0.9, 0.001, 0.1])  # the last: the background fills its ring-down
    >>> no_ring(E_d, R, 0.5).tolist()
    [False, False, True, False]
    """
    E_d, R = np.asarray(E_d, dtype=float), np.asarray(R, dtype=float)
    if not q_ref > 0:
        return np.zeros(E_d.size, dtype=bool)
    with np.errstate(invalid="ignore"):
        return (E_d > 0) & (R < q_ref * E_d * 10 ** (-NO_RING_DB / 10))


def mode_reference(P_on: np.ndarray, P_bg: np.ndarray, ref: np.ndarray) -> tuple | None:
    """The recording's modes: ``(mask, f_ref)``, the frequency bins that hold
    ``MODE_SHARE`` of the reference impacts' median excess spectrum and the median share
    of their own excess energy in them (None with fewer than ``MIN_REF`` references).

    Examples
    --------
    >>> import numpy as np
    >>> P_bg = np.full((4, 8), 1e-3)
    >>> P_on = P_bg.copy(); P_on[:3, 2] = 1.0; P_on[3] = 1.0  # three rings at bin 2, noise
    >>> mask, f_ref = mode_reference(P_on, P_bg, np.array([True, True, True, False]))
    >>> np.flatnonzero(mask).tolist(), round(f_ref, 3)
    ([2], 1.0)
    """
    ex = np.maximum(P_on - P_bg, 0.0)
    tot = ex.sum(axis=1)
    r = np.asarray(ref, dtype=bool) & (tot > 0) & np.isfinite(tot)
    if r.sum() < MIN_REF:
        return None
    R = np.median(ex[r] / tot[r, None], axis=0)
    order = np.argsort(R)[::-1]
    cum = np.cumsum(R[order]) / max(R.sum(), 1e-300)
    mask = np.zeros(R.size, dtype=bool)
    mask[order[: int(np.searchsorted(cum, MODE_SHARE)) + 1]] = True
    f_ref = float(np.median(ex[r][:, mask].sum(axis=1) / tot[r]))
    return mask, f_ref


def off_modes(P_on: np.ndarray, P_bg: np.ndarray, modes: tuple | None) -> np.ndarray:
    """Detections whose sound is not at the recording's modes (a noise burst, speech).

    The share ``f`` of a detection's excess energy (its spectrum less the background's)
    in the modes' bins is compared with two hypotheses: an impact of this recording
    (``f_ref``) and a broadband sound (the share of the bins the modes cover, ``c``). A
    detection is flagged where ``f`` lies below their geometric mean ``sqrt(c f_ref)``
    (nearer the broadband sound's, in log) and its excess energy is at least
    ``SPEC_EXCESS_DB`` above the background's (a spectrum measured above the noise).

    Examples
    --------
    >>> import numpy as np
    >>> P_bg = np.full((5, 8), 1e-3)
    >>> P_on = P_bg.copy(); P_on[:4, 2] = 1.0; P_on[4] = 1.0  # four rings at bin 2, noise
    >>> modes = mode_reference(P_on, P_bg, np.array([True, True, True, False, False]))
    >>> off_modes(P_on, P_bg, modes).tolist()
    [False, False, False, False, True]
    """
    n = P_on.shape[0]
    if modes is None:
        return np.zeros(n, dtype=bool)
    mask, f_ref = modes
    ex = np.maximum(P_on - P_bg, 0.0)
    tot = ex.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        f = ex[:, mask].sum(axis=1) / tot
        loud = tot >= P_bg.sum(axis=1) * 10 ** (SPEC_EXCESS_DB / 10)
        return loud & (f < np.sqrt(mask.mean() * f_ref)) & np.isfinite(f)


def not_impacts(m: dict, q_ref: float, modes: tuple | None, clipped: np.ndarray) -> np.ndarray:
    """Detections that do not sound like the recording's impacts: :func:`no_ring`, or
    :func:`off_modes` unless ``clipped`` (clipping spreads an impact over harmonics).

    ``m``: :func:`ring_energies` of the detections; ``q_ref``: :func:`ring_reference`;
    ``modes``: :func:`mode_reference`; ``clipped``: bool per detection.
    """
    off = off_modes(m["P_on"], m["P_bg"], modes) & ~np.asarray(clipped, dtype=bool)
    return no_ring(m["E_d"], m["R"], q_ref) | off


class RingChecked:
    """A guided search (:class:`acoustics.guided.WindowSearch`) whose hits must sound like
    the recording's impacts: a hit :func:`no_ring` or :func:`off_modes` flags (the latter
    not for a clipped hit) is not an impact (None).

    Parameters
    ----------
    search : callable
        ``search(lo_s, hi_s, prev_s)`` -> dict with ``tau_s`` or None; its other
        attributes are read through.
    measure : callable
        ``measure(tau_s)`` -> :func:`ring_energies` on the recording.
    q_ref : float
        The recording's ring fraction (:func:`ring_reference`).
    modes : tuple or None
        :func:`mode_reference` (None: the modes are not tested).
    """

    def __init__(self, search: Callable, measure: Callable, q_ref: float, modes: tuple | None):
        self._search, self._measure = search, measure
        self.q_ref, self.modes = float(q_ref), modes
        self.n_refused = 0  # hits refused

    def __getattr__(self, name):
        return getattr(self._search, name)

    def __call__(self, lo_s: float, hi_s: float, prev_s: float) -> dict | None:
        return self._checked(self._search(lo_s, hi_s, prev_s))

    def best(self, lo_s: float, hi_s: float, prev_s: float) -> dict | None:
        """The search's best candidate however weak
        (:meth:`acoustics.guided.WindowSearch.best`), None where it does not sound like
        an impact (the walk's tentative continuation then ends)."""
        return self._checked(self._search.best(lo_s, hi_s, prev_s))

    def _checked(self, hit: dict | None) -> dict | None:
        """``hit``, or None where it does not ring like the impacts or is not at their
        modes (counted in ``n_refused``)."""
        if hit is None:
            return hit
        m = self._measure(np.array([hit["tau_s"]]))
        clipped = np.array([bool(hit.get("clipped", False))])
        if not_impacts(m, self.q_ref, self.modes, clipped)[0]:
            self.n_refused += 1
            return None
        return hit
