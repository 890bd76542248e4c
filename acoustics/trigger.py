"""Triggers: where on the hop grid a new impact may start.

Stage 2 of the detection chain (:mod:`acoustics.characteristic` -> trigger ->
:mod:`acoustics.changepoint` -> :mod:`acoustics.refine`):

- :func:`energy_trigger`: the mean energy of a short *forward* window (0.5 ms) against a
  reference plus the local noise floor. Out of quiet (the 1 ms before is within 20 dB of
  the floor) the reference is that 1 ms; while busy it is the loudest 1 ms of the last
  20 ms, so vowels (pitch pulses), machines and ring-downs do not trigger. A run of hops
  meeting ``forward / (reference + floor) >= ratio_min`` and ``forward / floor >=
  snr_min`` gives one candidate, its hop of largest ratio (an STA/LTA trigger with
  ``trigger_onset``'s on/off logic folded into one threshold).
- :func:`residual_trigger`: the same test on the AR prediction-error power
  (:func:`acoustics.characteristic.prediction_error_power`), 0.25 ms forward against 1 ms
  back, for onsets inside ring-downs; it also gives the sample of the largest error.
- :func:`gate_tail`: residual candidates count only inside the decaying ring-down of an
  accepted candidate (voiced speech and tonal machinery have a spiky prediction error
  too, but no impulsive onset before it).
- :func:`suppress_close`: of candidates closer than the shortest resolved flight, the
  strongest is kept (a weak precursor does not shadow the onset).

References
----------
Seed paper Sec. 2.1. R. V. Allen, "Automatic earthquake recognition and timing from
single traces", Bull. Seismol. Soc. Am. 68 (1978) 1521-1532 (STA/LTA trigger).
"""

from __future__ import annotations

import bisect

import numba
import numpy as np

from model.errors import ParameterError

__all__ = ["energy_trigger", "residual_trigger", "gate_tail", "suppress_close"]


def _hops(**counts) -> None:
    for name, v in counts.items():
        if int(v) < 1:
            raise ParameterError(f"{name} must be >= 1 hop, got {v!r}")


def energy_trigger(
    e_hop: np.ndarray,
    floor_hop: np.ndarray,
    *,
    n_forward: int,
    n_back: int,
    n_recent: int,
    ratio_min: float = 10.0,
    snr_min: float = 10.0,
    busy_ratio: float = 100.0,
):
    """Candidate onsets from a jump of energy over what precedes it and over the floor.

    With ``F_k`` the mean of ``e_hop[k:k+n_forward]``, ``B_k`` that of
    ``e_hop[k-n_back:k]`` and ``f_k = floor_hop[k]``, the reference is ``R_k = B_k`` if
    ``B_k < busy_ratio f_k`` (quiet before) else ``max(B_j, k - n_recent < j <= k)``
    (with ``B_j = 0`` for ``j < n_back``). Hop ``k`` (``n_back <= k <= nh - n_forward``)
    meets the test when ``F_k / (R_k + f_k) >= ratio_min`` and ``F_k >= snr_min f_k``;
    each run of consecutive such hops gives its hop of largest ratio (the first on ties).

    Parameters
    ----------
    e_hop, floor_hop : ndarray, shape (nh,)
        Energy and noise energy per hop (same unit: :mod:`acoustics.characteristic`).
    n_forward, n_back, n_recent : int
        Forward, back and "recent" windows in hops (0.5 ms, 1 ms, 20 ms in the detector).
    ratio_min, snr_min, busy_ratio : float
        Power ratios (10 dB, 10 dB, 20 dB by default).

    Returns
    -------
    hops : ndarray of int64, shape (m,)
        Candidate hops, increasing.
    ratio : ndarray, shape (m,)
        ``F / (R + f)`` at each.
    power : ndarray, shape (m,)
        ``F`` at each (mean energy per hop).

    Examples
    --------
    A step of energy at hop 50 triggers at hop 50:

    >>> import numpy as np
    >>> e = np.ones(100)
    >>> e[50:] = 1000.0
    >>> hops, ratio, power = energy_trigger(e, np.ones(100), n_forward=2, n_back=4, n_recent=80)
    >>> hops.tolist(), ratio.tolist(), power.tolist()
    ([50], [500.0], [1000.0])
    """
    e_hop = np.ascontiguousarray(e_hop, dtype=np.float64)
    floor_hop = np.ascontiguousarray(floor_hop, dtype=np.float64)
    if e_hop.shape != floor_hop.shape or e_hop.ndim != 1:
        raise ParameterError("e_hop and floor_hop must be 1-D of the same length")
    _hops(n_forward=n_forward, n_back=n_back, n_recent=n_recent)
    return _trigger_kernel(
        e_hop, floor_hop, int(n_forward), int(n_back), int(n_recent), float(ratio_min),
        float(snr_min), float(busy_ratio),
    )  # fmt: skip


def residual_trigger(
    error_power: np.ndarray,
    spike_at: np.ndarray,
    spike_power: np.ndarray,
    floor_hop: np.ndarray,
    *,
    n_forward: int,
    n_back: int,
    ratio_min: float = 16.0,
    snr_min: float = 10.0,
):
    """Candidate onsets inside ring-downs, from a jump of the prediction-error power.

    As :func:`energy_trigger` on ``error_power`` (no busy reference): hop ``k`` meets the
    test when every hop of ``[k - n_back, k + n_forward)`` has a prediction and
    ``Ef / (Eb + f_k) >= ratio_min`` and ``Ef >= snr_min f_k`` (``Ef``, ``Eb``: mean error
    power of the forward and back windows). Per run, the hop of largest ratio; its onset
    sample is the ``spike_at`` of the largest ``spike_power`` within its forward window.

    Parameters
    ----------
    error_power, spike_at, spike_power : ndarray, shape (nh,)
        From :func:`acoustics.characteristic.prediction_error_power` (-1: no prediction).
    floor_hop : ndarray, shape (nh,)
        Noise energy per hop.
    n_forward, n_back : int
        Windows in hops (0.25 ms and 1 ms in the detector).
    ratio_min, snr_min : float
        Power ratios (12 dB and 10 dB by default).

    Returns
    -------
    hops : ndarray of int64, shape (m,)
        Candidate hops, increasing.
    ratio : ndarray, shape (m,)
        ``Ef / (Eb + f)`` at each.
    sample : ndarray of int64, shape (m,)
        Sample of the largest prediction error in the candidate's forward window.

    Examples
    --------
    >>> import numpy as np
    >>> res = np.ones(40)
    >>> res[20] = 500.0
    >>> at = 12 * np.arange(40) + 5
    >>> residual_trigger(res, at, res, np.ones(40), n_forward=1, n_back=4)
    (array([20]), array([250.]), array([245]))
    """
    error_power = np.ascontiguousarray(error_power, dtype=np.float64)
    spike_at = np.ascontiguousarray(spike_at, dtype=np.int64)
    spike_power = np.ascontiguousarray(spike_power, dtype=np.float64)
    floor_hop = np.ascontiguousarray(floor_hop, dtype=np.float64)
    nh = error_power.size
    if not spike_at.size == spike_power.size == floor_hop.size == nh:
        raise ParameterError("the per-hop arrays must have the same length")
    _hops(n_forward=n_forward, n_back=n_back)
    return _residual_trigger_kernel(
        error_power, spike_at, spike_power, floor_hop, int(n_forward), int(n_back),
        float(ratio_min), float(snr_min),
    )  # fmt: skip


def gate_tail(cand, cpow, rc, rr, rw, rback, rpow, tail_hops):
    """Keep residual candidates inside the ring-down of an accepted candidate.

    A residual candidate is kept when it lies within ``tail_hops`` after the latest
    accepted candidate at or before it (energy candidates, or residual ones kept already:
    a run of close impacts is followed) and the energy before it (``rback``) is at most
    the forward energy of that candidate (``cpow``/``rpow``): a ring-down decays, a vowel
    or a machine sustains.

    Parameters
    ----------
    cand, cpow : ndarray, shape (m,)
        Energy candidates (hops, increasing) and their forward energies.
    rc, rr, rw : ndarray, shape (q,)
        Residual candidates (hops, increasing), their ratios and onset samples.
    rback, rpow : ndarray, shape (q,)
        Back-window and forward-window energy at each residual candidate.
    tail_hops : int
        Longest distance after the anchor, in hops (``tail_s`` = 0.25 s).

    Returns
    -------
    rc : ndarray of int64, shape (k,)
        The kept residual candidates' hops.
    rr : ndarray, shape (k,)
        Their ratios.
    rw : ndarray of int64, shape (k,)
        Their onset samples.

    Examples
    --------
    >>> import numpy as np
    >>> rc = np.array([30, 900])
    >>> kept = gate_tail(np.array([10]), np.array([5.0]), rc, np.ones(2), rc * 12,
    ...                  np.array([1.0, 1.0]), np.array([2.0, 2.0]), 100)
    >>> kept[0].tolist()
    [30]
    """
    keep = np.zeros(rc.size, dtype=bool)
    j = 0
    last, last_pow = -(10**18), 0.0
    for i in range(rc.size):
        while j < cand.size and cand[j] <= rc[i]:
            last, last_pow = int(cand[j]), float(cpow[j])
            j += 1
        if rc[i] - last <= tail_hops and rback[i] <= last_pow:
            keep[i] = True
            last, last_pow = int(rc[i]), float(rpow[i])
    return rc[keep], rr[keep], rw[keep]


def suppress_close(hops: np.ndarray, power: np.ndarray, *, min_gap: int) -> np.ndarray:
    """Non-maximum suppression: of candidates closer than ``min_gap`` keep the strongest.

    In order of decreasing ``power`` (the earlier on ties), a candidate is kept unless a
    kept one is less than ``min_gap`` hops away. A weak precursor (the air pushed ahead
    of the ball, a scrape) just before a strong onset is dropped instead of shadowing it.

    Parameters
    ----------
    hops : ndarray of int, shape (m,)
        Candidate hops.
    power : ndarray, shape (m,)
        Their strength (forward energy).
    min_gap : int
        Shortest distance in hops between kept candidates (``min_interval_s`` = 2.5 ms).

    Returns
    -------
    keep : ndarray of bool, shape (m,)
        True for the candidates kept.

    Examples
    --------
    >>> import numpy as np
    >>> suppress_close(np.array([10, 12, 30]), np.array([1.0, 5.0, 1.0]), min_gap=10).tolist()
    [False, True, True]
    """
    k = np.asarray(hops)
    keep = np.zeros(k.size, dtype=bool)
    taken: list[int] = []  # sorted hop indices of the kept candidates
    for j in np.argsort(-np.asarray(power), kind="stable"):
        kj = int(k[j])
        pos = bisect.bisect_left(taken, kj)
        if pos > 0 and kj - taken[pos - 1] < min_gap:
            continue
        if pos < len(taken) and taken[pos] - kj < min_gap:
            continue
        taken.insert(pos, kj)
        keep[j] = True
    return keep


# --------------------------------------------------------------------------- kernels


@numba.njit(cache=True)
def _trigger_kernel(e_hop, floor_hop, nf, nb, nr, ratio_min, snr_min, busy_ratio):
    """:func:`energy_trigger`: hops, ratios and forward powers of the candidates."""
    nh = e_hop.shape[0]
    c = np.zeros(nh + 1)
    for k in range(nh):
        c[k + 1] = c[k] + e_hop[k]
    ebk = np.zeros(nh)
    for k in range(nb, nh):
        ebk[k] = (c[k] - c[k - nb]) / nb
    # running maximum of ebk over (k - nr, k] with a monotone deque
    ref = np.zeros(nh)
    dq = np.empty(nh, dtype=np.int64)
    head = 0
    tail = 0
    for k in range(nh):
        while tail > head and ebk[dq[tail - 1]] <= ebk[k]:
            tail -= 1
        dq[tail] = k
        tail += 1
        while dq[head] <= k - nr:
            head += 1
        ref[k] = ebk[dq[head]]
    out = np.empty(nh, dtype=np.int64)
    ratio = np.empty(nh, dtype=np.float64)
    power = np.empty(nh, dtype=np.float64)
    m = 0
    best_k = -1
    best_d = 0.0
    best_e = 0.0
    for k in range(nb, nh - nf + 1):
        ef = (c[k + nf] - c[k]) / nf
        fl = floor_hop[k]
        eb = ebk[k] if ebk[k] < busy_ratio * fl else ref[k]
        d = ef / (eb + fl)
        if d >= ratio_min and ef >= snr_min * fl:
            if best_k < 0 or d > best_d:
                best_k = k
                best_d = d
                best_e = ef
        elif best_k >= 0:
            out[m] = best_k
            ratio[m] = best_d
            power[m] = best_e
            m += 1
            best_k = -1
    if best_k >= 0:
        out[m] = best_k
        ratio[m] = best_d
        power[m] = best_e
        m += 1
    return out[:m], ratio[:m], power[:m]


@numba.njit(cache=True)
def _residual_trigger_kernel(res, spike, spike_v, floor_hop, nfr, nbr, ratio_min, snr_min):
    """:func:`residual_trigger`: hops, ratios and onset samples of the candidates."""
    nh = res.shape[0]
    out = np.empty(nh, dtype=np.int64)
    ratio = np.empty(nh)
    where = np.empty(nh, dtype=np.int64)
    # prefix sums of the error power and of the hops without a prediction
    cr = np.zeros(nh + 1)
    cb = np.zeros(nh + 1, dtype=np.int64)
    for k in range(nh):
        cr[k + 1] = cr[k] + (res[k] if res[k] >= 0.0 else 0.0)
        cb[k + 1] = cb[k] + (1 if res[k] < 0.0 else 0)
    m = 0
    best_k = -1
    best_d = 0.0
    for k in range(nbr, nh - nfr + 1):
        ok = cb[k + nfr] - cb[k - nbr] == 0
        d = 0.0
        rf = 0.0
        if ok:
            rf = (cr[k + nfr] - cr[k]) / nfr
            rb = (cr[k] - cr[k - nbr]) / nbr
            d = rf / (rb + floor_hop[k])
        if ok and d >= ratio_min and rf >= snr_min * floor_hop[k]:
            if best_k < 0 or d > best_d:
                best_k = k
                best_d = d
        elif best_k >= 0:
            out[m] = best_k
            ratio[m] = best_d
            where[m] = _spike_at(spike, spike_v, best_k, nfr)
            m += 1
            best_k = -1
    if best_k >= 0:
        out[m] = best_k
        ratio[m] = best_d
        where[m] = _spike_at(spike, spike_v, best_k, nfr)
        m += 1
    return out[:m], ratio[:m], where[:m]


@numba.njit(cache=True)
def _spike_at(spike, spike_v, k, nfr):
    """Sample of the largest prediction error in hops k .. k+nfr-1."""
    best = -1.0
    at = spike[k]
    for i in range(k, k + nfr):
        if spike_v[i] > best:
            best = spike_v[i]
            at = spike[i]
    return at
