"""Does a detection ring down like the recording's impacts? (a click does not)

An impact sets the plate (or the floor, the ball) ringing in its modes: after the first
millisecond of a bounce its sound goes on, decaying over the modes' decay times, which are
properties of the plate and so the same for every impact of one recording. A click (an
electrical pop, a tap of a cable, a mouse button) is a pulse of a fraction of a millisecond
and then nothing, or only the room's diffuse tail, far below it. So the share of a
detection's energy that comes *after* its first millisecond tells the two apart, measured
against the same share in the recording's own impacts rather than against a fixed number.

Per detection at onset ``tau`` (the detector's band, ``sos``; the background power ``B``
per sample from ``LEAD_S`` before the onset, the previous impacts' ring-down plus the
noise):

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
background after the onset. Measured on the stress generator's first-pass detections
(80 files, benchmarks/REPORT.md "Issue 9, round 5"): flagged 81 of its clicks and 2
detections inside speech-like chirps, none of the 4585 impacts in tracked drops; on the
three shared real recordings no reference bounce comes within 5.5 dB of the share of
ring-down its recording's impacts have.

References
----------
Seed paper Sec. 2 (the impact's sound: the plate's damped modes).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import signal

__all__ = ["ring_energies", "ring_reference", "no_ring", "RingChecked"]

DIRECT_S = 1e-3  # the direct sound: the first millisecond after the onset
RING_END_S = 4e-3  # the ring-down measured from 1 ms to 4 ms after it (modes of >= 0.3 ms)
LEAD_S = (3e-3, 2.5e-4)  # the background: from 3 ms to 0.25 ms before the onset
NO_RING_DB = 15.0  # 15 dB less ring-down than the recording's impacts: not an impact
REF_SNR_DB = 20.0  # reference impacts: at least 20 dB above their background
MIN_REF = 3  # ... at least three of them, else no test


def ring_energies(
    read: Callable,
    n_samples: int,
    tau_s: np.ndarray,
    *,
    fs_Hz: float,
    sos: np.ndarray,
    warm_s: float = 0.02,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Direct and ring-down energies of each detection, and the background's in the ring.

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
    E_d, R, bg_r : ndarray, shape (n,)
        The direct sound's energy less the background's (``E_d``), all the energy in the
        ring-down window (``R``; module docstring; squared sample units) and the
        background's energy over a window of that length (``B n_r``); NaN where the
        windows leave the recording.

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
    >>> E_d, R, bg = ring_energies(lambda a, b: x[a:b], x.size, np.array([0.05, 7800 / fs]),
    ...                            fs_Hz=fs, sos=sos)
    >>> bool(R[0] / E_d[0] > 0.3), bool(R[1] / E_d[1] < 0.01)
    (True, True)
    """
    t = np.asarray(tau_s, dtype=float).ravel()
    ms = lambda v: int(round(v * fs_Hz))  # noqa: E731
    warm, lead, lead_end = ms(warm_s), ms(LEAD_S[0]), ms(LEAD_S[1])
    n_d, n_end = max(ms(DIRECT_S), 1), max(ms(RING_END_S), 2)
    n0 = np.floor(t * fs_Hz).astype(np.int64)
    ok = (n0 - lead - warm >= 0) & (n0 + n_end <= n_samples)
    E_d, R, bg = (np.full(t.size, np.nan) for _ in range(3))
    if not ok.any():
        return E_d, R, bg
    width = warm + lead + n_end
    seg = np.stack([np.asarray(read(a - lead - warm, a + n_end), dtype=np.float64) for a in n0[ok]])
    y2 = signal.sosfilt(sos, seg.reshape(-1, width), axis=-1)[:, warm:] ** 2
    B = y2[:, : lead - lead_end].mean(axis=1)
    E_d[ok] = y2[:, lead : lead + n_d].sum(axis=1) - B * n_d
    R[ok] = y2[:, lead + n_d : lead + n_end].sum(axis=1)
    bg[ok] = B * (n_end - n_d)
    return E_d, R, bg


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
        :func:`ring_energies`.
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


class RingChecked:
    """A guided search (:class:`acoustics.guided.WindowSearch`) whose hits must ring down
    like the recording's impacts: a hit :func:`no_ring` flags is not an impact (None).

    Parameters
    ----------
    search : callable
        ``search(lo_s, hi_s, prev_s)`` -> dict with ``tau_s`` or None; its other
        attributes are read through.
    ring : callable
        ``ring(tau_s)`` -> ``(E_d, R, bg_r)`` (:func:`ring_energies` on the recording).
    q_ref : float
        The recording's ring fraction (:func:`ring_reference`).
    """

    def __init__(self, search: Callable, ring: Callable, q_ref: float):
        self._search, self._ring, self.q_ref = search, ring, float(q_ref)
        self.n_no_ring = 0  # hits refused

    def __getattr__(self, name):
        return getattr(self._search, name)

    def __call__(self, lo_s: float, hi_s: float, prev_s: float) -> dict | None:
        hit = self._search(lo_s, hi_s, prev_s)
        if hit is None or not self.q_ref > 0:
            return hit
        E_d, R, _ = self._ring(np.array([hit["tau_s"]]))
        if no_ring(E_d, R, self.q_ref)[0]:
            self.n_no_ring += 1
            return None
        return hit
