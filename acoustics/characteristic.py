"""Characteristic functions of the detector: what the triggers look at.

Stage 1 of the detection chain (characteristic function -> trigger -> change point ->
sub-sample refinement, as ObsPy's ``classic_sta_lta`` -> ``trigger_onset`` ->
``aic_simple``):

- :func:`highpass_energy`: the signal high-passed (causal Butterworth, order 4: removes
  DC, hum and rumble; a causal filter cannot respond before its input, so the onset stays
  where it is) and its energy summed per hop (0.25 ms by default), with the peak and the
  flat-top count that detect clipping, in one pass.
- :func:`noise_floor`: the local noise power per hop, a low quantile of 16 ms frame powers
  over ~1 s, bounded below relative to the loudest frame (no absolute level).
- :func:`prediction_error_power`: inside loud sound (a ring-down), the power per hop of the
  one-step error of an AR(4) predictor refitted every ~4 ms
  (:mod:`acoustics.linear_prediction`): a ring-down is predictable, a new onset is not.

The triggers on these are in :mod:`acoustics.trigger`.

References
----------
Seed paper Sec. 2.1 (impact times from the sound of a bouncing ball).
J. Makhoul, "Linear prediction: a tutorial review", Proc. IEEE 63 (1975) 561-580.
"""

from __future__ import annotations

import functools

import numba
import numpy as np
from scipy import ndimage, signal

from acoustics.linear_prediction import _autocorr, _autocorr4, _hop_error, _hop_error4, _levinson
from model.errors import ParameterError

__all__ = [
    "highpass",
    "highpass_energy",
    "noise_floor",
    "prediction_error_power",
    "sos_filter",
    "FRAME_HOPS",
]

FRAME_HOPS = 64  # hops per noise-floor frame (16 ms at the default hop of 0.25 ms)


def highpass(x: np.ndarray, *, fs_Hz: float, cutoff_Hz: float = 1000.0) -> np.ndarray:
    """Causal 4th-order Butterworth high-pass (the detector's first stage).

    Parameters
    ----------
    x : ndarray, shape (n,)
        Signal, any unit.
    fs_Hz : float
        Sample rate in Hz.
    cutoff_Hz : float
        -3 dB frequency in Hz (default 1 kHz: hum, its harmonics and rumble are removed,
        >= 40 dB down at 300 Hz).

    Returns
    -------
    y : ndarray, shape (n,)
        Filtered signal (zero initial state), same unit as ``x``.

    Examples
    --------
    A DC offset is removed, a 5 kHz tone passes:

    >>> import numpy as np
    >>> t = np.arange(4800) / 48000.0
    >>> y = highpass(0.3 + np.sin(2 * np.pi * 5000 * t), fs_Hz=48000.0)
    >>> bool(abs(y[2400:].mean()) < 1e-3 and abs(y[2400:].std() - 0.707) < 0.01)
    True
    """
    return signal.sosfilt(_highpass_sos(cutoff_Hz, fs_Hz), x)  # design cached per rate


def sos_filter(x: np.ndarray, sos: np.ndarray) -> np.ndarray:
    """``scipy.signal.sosfilt(sos, x)`` of one channel from rest, the same arithmetic.

    For the many short windows of the guided pass (:mod:`acoustics.guided`), without
    scipy's per-call checks and copies.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Signal, any unit.
    sos : ndarray, shape (n_sections, 6)
        Second-order sections with ``a0 = 1`` (:func:`_highpass_sos`).

    Returns
    -------
    y : ndarray, shape (n,)
        The filtered signal, equal bit for bit to ``scipy.signal.sosfilt(sos, x)``.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy import signal
    >>> x = np.random.default_rng(0).normal(size=500)
    >>> sos = _highpass_sos(1000.0, 48000.0)
    >>> bool(np.array_equal(sos_filter(x, sos), signal.sosfilt(sos, x)))
    True
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    sos = np.ascontiguousarray(sos, dtype=np.float64)
    if x.ndim != 1 or sos.ndim != 2 or sos.shape[1] != 6:
        raise ParameterError(
            f"need x of shape (n,) and sos of shape (k, 6), got {x.shape} and {sos.shape}"
        )
    y = np.empty(x.size)
    _sos_kernel(x, sos, y)
    return y


@functools.lru_cache(maxsize=32)
def _butter_sos(cutoff_Hz: float, fs_Hz: float) -> np.ndarray:
    sos = signal.butter(4, cutoff_Hz, btype="highpass", fs=fs_Hz, output="sos")
    sos.setflags(write=False)
    return sos


def _highpass_sos(cutoff_Hz: float, fs_Hz: float) -> np.ndarray:
    """Sections of the detector's high-pass (designed once per cutoff and rate)."""
    return _butter_sos(float(cutoff_Hz), float(fs_Hz)).copy()


def highpass_energy(x: np.ndarray, *, fs_Hz: float, hop: int, cutoff_Hz: float = 1000.0, sos=None):
    """High-passed signal and its energy per hop, with the clipping statistics, in one pass.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Raw signal, any unit ``U``.
    fs_Hz : float
        Sample rate in Hz.
    hop : int
        Hop length in samples (the detector's: 0.25 ms).
    cutoff_Hz : float
        Cut-off of the high-pass (:func:`highpass`), Hz.
    sos : ndarray, shape (2, 6), optional
        Second-order sections to use instead of that design (the detector passes its
        own, ``BlockDetector.sos``).

    Returns
    -------
    y : ndarray, shape (n,)
        ``highpass(x)`` (the same filter, the same arithmetic as ``scipy.signal.sosfilt``).
    e_hop : ndarray, shape (n // hop,)
        ``sum(y[k*hop:(k+1)*hop]**2)`` per full hop, in ``U^2`` (summed, not averaged).
    peak : float
        ``max |x|``.
    n_top : int
        Samples since the running peak last rose by more than 0.1 % that lie within
        0.1 % of the running peak: >= 3 is a flat top (the recording clips).

    Examples
    --------
    >>> import numpy as np
    >>> x = np.zeros(480)
    >>> x[240] = 1.0
    >>> y, e_hop, peak, n_top = highpass_energy(x, fs_Hz=48000.0, hop=12)
    >>> int(np.argmax(e_hop)), peak, n_top
    (20, 1.0, 1)
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    if hop < 1:
        raise ParameterError(f"hop must be >= 1 sample, got {hop}")
    sos = _highpass_sos(cutoff_Hz, fs_Hz) if sos is None else np.asarray(sos, dtype=np.float64)
    if sos.shape != (2, 6):
        raise ParameterError(f"sos must have shape (2, 6) (order 4), got {sos.shape}")
    y = np.empty(x.size)
    e_hop = np.zeros(x.size // hop)
    peak, n_top = _hp_energy_kernel(x, sos, int(hop), y, e_hop)
    return y, e_hop, peak, n_top


def noise_floor(
    e_hop: np.ndarray,
    *,
    hop: int,
    n_frames: int,
    quantile: float = 0.02,
    floor_min: float = 1e-10,
    frame_hops: int = FRAME_HOPS,
) -> np.ndarray:
    """Local noise power per hop: a low quantile of frame powers around each frame.

    The hops are grouped in frames of ``frame_hops`` (16 ms by default; a last partial
    frame counts as one); the floor of a frame is the ``quantile`` of the mean powers of
    the ``n_frames`` frames centred on it (``scipy.ndimage.percentile_filter``, edges
    repeated), at least ``floor_min`` times the loudest of those frames (a relative bound:
    a recording scaled by any factor gives the same triggers) and at least 1e-300.

    Parameters
    ----------
    e_hop : ndarray, shape (nh,)
        Energy per hop (:func:`highpass_energy`), ``U^2``.
    hop : int
        Hop length in samples.
    n_frames : int
        Frames in the window (odd; 1 s / 16 ms -> 63 by default in the detector).
    quantile : float
        In (0, 1); low (2 %), so that dense ring-downs do not count as noise.
    floor_min : float
        Lower bound relative to the loudest frame of the window (1e-10: 100 dB down).
    frame_hops : int
        Hops per frame.

    Returns
    -------
    floor_hop : ndarray, shape (nh,)
        Noise energy per hop (the unit of ``e_hop``: power per sample times ``hop``).

    Examples
    --------
    White noise of unit power with a loud burst: the floor stays at the noise.

    >>> import numpy as np
    >>> e = np.full(6400, 12.0)  # 12 samples per hop of unit power
    >>> e[3000:3100] = 1e4
    >>> fl = noise_floor(e, hop=12, n_frames=63)
    >>> float(fl[3050])
    12.0
    """
    e_hop = np.ascontiguousarray(e_hop, dtype=np.float64)
    if hop < 1 or n_frames < 1 or frame_hops < 1 or not 0 < quantile < 1:
        raise ParameterError("need hop, n_frames, frame_hops >= 1 and 0 < quantile < 1")
    nh = e_hop.size
    nfh = frame_hops
    nfull = nh // nfh
    if nfull >= 1:
        fr = e_hop[: nfull * nfh].reshape(nfull, nfh).mean(axis=1) / hop
        if nh > nfull * nfh:
            fr = np.append(fr, e_hop[nfull * nfh :].mean() / hop)
    else:
        fr = np.array([e_hop.mean() / hop if nh else 0.0])
    fl = ndimage.percentile_filter(fr, 100 * quantile, size=n_frames, mode="nearest")
    # relative lower bound: the loudest frame within the same window (no absolute
    # level: a recording scaled by any factor gives the same impacts)
    top = ndimage.maximum_filter1d(fr, size=n_frames, mode="nearest")
    fl = np.maximum(fl, np.maximum(floor_min * top, 1e-300))
    floor_hop = np.repeat(fl, nfh)[:nh] * hop  # same units as e_hop (summed power)
    if floor_hop.size < nh:
        floor_hop = np.append(floor_hop, np.full(nh - floor_hop.size, fl[-1] * hop))
    return floor_hop


def prediction_error_power(
    y: np.ndarray,
    e_hop: np.ndarray,
    floor_hop: np.ndarray,
    *,
    hop: int,
    n_back: int,
    update_hops: int,
    window: int,
    order: int = 4,
    busy_ratio: float = 100.0,
):
    """Power of the one-step AR prediction error per hop, inside loud sound.

    Where the energy of the ``n_back`` hops before hop ``k`` exceeds ``busy_ratio`` x the
    floor, an AR(``order``) predictor is fitted (autocorrelation method,
    :func:`acoustics.linear_prediction.levinson`) at each update point -- absolute
    multiples of ``update_hops`` hops, so the result does not depend on where a block
    starts -- on the ``window`` samples before it; hop ``k``'s value is the summed squared
    error of the better (smaller sum) of the current and the previous update's predictor
    (a fit window holding an onset spoils one predictor for a while, not both; the
    previous one counts only if it was fitted at the update point just before).

    Parameters
    ----------
    y : ndarray, shape (n,)
        High-passed signal.
    e_hop, floor_hop : ndarray, shape (nh,)
        Energy and noise energy per hop (:func:`highpass_energy`, :func:`noise_floor`).
    hop : int
        Hop in samples.
    n_back : int
        Hops of the back window that decides "busy".
    update_hops : int
        Hops between refits (~4 ms).
    window : int
        Fitting window in samples (2 ms, at least 64).
    order : int
        AR order (4: two damped modes; the unrolled kernel path).
    busy_ratio : float
        Back-window energy over floor above which the predictor runs (100: 20 dB).

    Returns
    -------
    error_power : ndarray, shape (nh,)
        Summed squared prediction error of each hop (unit of ``e_hop``); -1 where not
        evaluated (quiet, or no full fitting window before the update point).
    spike_at : ndarray of int64, shape (nh,)
        Sample of the largest squared error within the hop (the hop's first sample
        where all errors are 0).
    spike_power : ndarray, shape (nh,)
        That largest squared error.

    Examples
    --------
    A decaying tone is predictable; a second onset inside it, at sample 3000 (hop 250),
    is not:

    >>> import numpy as np
    >>> n = np.arange(4800)
    >>> y = np.exp(-n / 2000.0) * np.sin(0.7 * n)
    >>> u = n[3000:] - 3000
    >>> y[3000:] += 0.1 * np.exp(-u / 200.0) * np.cos(1.9 * u)
    >>> e = np.add.reduceat(y**2, np.arange(0, 4800, 12))
    >>> res, at, _ = prediction_error_power(
    ...     y, e, np.full(e.size, 1e-9), hop=12, n_back=4, update_hops=16, window=96
    ... )
    >>> k = int(np.argmax(res))
    >>> k, bool(res[k] > 1000 * res[k - 1])
    (250, True)
    """
    y = np.ascontiguousarray(y, dtype=np.float64)
    e_hop = np.ascontiguousarray(e_hop, dtype=np.float64)
    floor_hop = np.ascontiguousarray(floor_hop, dtype=np.float64)
    if e_hop.size != floor_hop.size or e_hop.size * hop > y.size:
        raise ParameterError("e_hop and floor_hop need one value per full hop of y")
    if min(hop, n_back, update_hops, window, order) < 1:
        raise ParameterError("hop, n_back, update_hops, window and order must be >= 1")
    return _prediction_error_kernel(
        y, e_hop, floor_hop, int(hop), int(n_back), float(busy_ratio), int(order),
        int(update_hops), int(window),
    )  # fmt: skip


# --------------------------------------------------------------------------- kernels


@numba.njit(cache=True, inline="always")
def _sos2_coefficients(sos):
    """The ten coefficients of a two-section cascade (``a0 = 1``) as a tuple."""
    return (
        sos[0, 0], sos[0, 1], sos[0, 2], sos[0, 4], sos[0, 5],
        sos[1, 0], sos[1, 1], sos[1, 2], sos[1, 4], sos[1, 5],
    )  # fmt: skip


@numba.njit(cache=True, inline="always")
def _sos2_step(v, c, u1, u2, w1, w2):
    """One sample through two biquads (direct form II transposed, scipy's ``_sosfilt``
    arithmetic): ``(output, u1, u2, w1, w2)`` with the sections' states ``u`` and ``w``."""
    b00, b01, b02, a01, a02, b10, b11, b12, a11, a12 = c
    o = b00 * v + u1
    u1 = b01 * v - a01 * o + u2
    u2 = b02 * v - a02 * o
    v = b10 * o + w1
    w1 = b11 * o - a11 * v + w2
    w2 = b12 * o - a12 * v
    return v, u1, u2, w1, w2


@numba.njit(cache=True)
def _sos_kernel(x, sos, y):
    """Biquad cascade, direct form II transposed from rest (scipy's ``_sosfilt``)."""
    ns = sos.shape[0]
    if ns == 2:  # the detector's order 4: coefficients and states in registers
        c = _sos2_coefficients(sos)
        u1 = u2 = w1 = w2 = 0.0
        for i in range(x.shape[0]):
            y[i], u1, u2, w1, w2 = _sos2_step(x[i], c, u1, u2, w1, w2)
        return
    z = np.zeros((ns, 2))
    for i in range(x.shape[0]):
        v = x[i]
        for s in range(ns):
            o = sos[s, 0] * v + z[s, 0]
            z[s, 0] = sos[s, 1] * v - sos[s, 4] * o + z[s, 1]
            z[s, 1] = sos[s, 2] * v - sos[s, 5] * o
            v = o
        y[i] = v


@numba.njit(cache=True)
def _hp_energy_kernel(x, sos, hop, y, e_hop):
    """Two-section biquad cascade (direct form II transposed, zero initial state), hop powers.

    Also returns the peak |x| and the number of samples within 0.1 % of the running
    peak (a flat top: clipping), counted in the same pass.
    """
    n = x.shape[0]
    nh = e_hop.shape[0]
    # two second-order sections (order 4), coefficients and states in scalars
    c = _sos2_coefficients(sos)
    u1 = u2 = w1 = w2 = 0.0
    peak = 0.0
    n_top = 0
    top = 0.0  # 0.999 * peak
    for k in range(nh + 1):
        i0 = k * hop
        i1 = min(i0 + hop, n)
        acc = 0.0
        for i in range(i0, i1):
            v = x[i]
            av = abs(v)
            if av >= top:
                if av > peak:
                    n_top = 1 if 0.999 * av > peak else n_top + 1
                    peak = av
                    top = 0.999 * av
                else:
                    n_top += 1
            v, u1, u2, w1, w2 = _sos2_step(v, c, u1, u2, w1, w2)
            y[i] = v
            acc += v * v
        if k < nh:
            e_hop[k] = acc
    return peak, n_top


@numba.njit(cache=True)
def _prediction_error_kernel(y, e_hop, floor_hop, hop, nb, busy_ratio, p, upd, win):
    """:func:`prediction_error_power` (``error_power``, ``spike_at``, ``spike_power``)."""
    nh = e_hop.shape[0]
    c = np.zeros(nh + 1)
    for k in range(nh):
        c[k + 1] = c[k] + e_hop[k]
    res = np.full(nh, -1.0)
    spike = np.zeros(nh, dtype=np.int64)
    spike_v = np.zeros(nh)
    a = np.zeros(p + 1)
    a_prev = np.zeros(p + 1)
    last_upd = -1
    ac = np.zeros(p + 1)
    for k in range(nb, nh):
        eb = (c[k] - c[k - nb]) / nb
        if eb < busy_ratio * floor_hop[k]:
            continue
        k0 = k - k % upd
        if k0 != last_upd:
            s1 = k0 * hop
            s0 = s1 - win
            if s0 < p:
                continue
            if p == 4:
                _autocorr4(y, s0, s1, ac)
            else:
                _autocorr(y, s0, s1, p, ac)
            a_prev = a if last_upd == k0 - upd else np.zeros(p + 1)
            a, _ = _levinson(ac, p)
            last_upd = k0
        # the error of the better of the current and the previous predictor: a fit window
        # that contains an onset spoils one predictor for a while, not both
        if p == 4:  # the default order, unrolled (same operations in the same order)
            acc, sv, sn, acc_p, sv_p, sn_p = _hop_error4(y, k * hop, (k + 1) * hop, a, a_prev)
        else:
            acc, sv, sn, acc_p, sv_p, sn_p = _hop_error(y, k * hop, (k + 1) * hop, a, a_prev, p)
        if acc_p < acc:
            res[k] = acc_p
            spike_v[k] = sv_p
            spike[k] = sn_p
        else:
            res[k] = acc
            spike_v[k] = sv
            spike[k] = sn
    return res, spike, spike_v
