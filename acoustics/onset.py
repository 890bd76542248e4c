"""Impact detection with sub-sample onset timing.

The signal of one impact is a sharp onset followed by a long ring-down; the next impact
may arrive in the tail of the previous one, loud first impacts may clip and late ones
are 30-40 dB weaker. The detector works in three stages:

1. **High-pass** (causal Butterworth, order 4, default 1 kHz): removes DC, mains hum
   (50/60 Hz and harmonics: >= 40 dB down at 300 Hz) and rumble. A causal filter cannot
   respond before its input, so the onset stays where it is.
2. **Trigger** on a hop grid (hop 0.25 ms): the mean power of the high-passed signal
   in a short *forward* window (0.5 ms) against a reference plus the local noise floor
   (2 % quantile of 16 ms frame powers over 1 s, at least ``floor_min`` times the
   loudest of those frames: relative, so the result does not depend on the level). Out
   of quiet (the 1 ms before is
   within 20 dB of the floor) the reference is that 1 ms; while busy it is the loudest
   1 ms of the last 20 ms, so vowels (pitch pulses), machines and ring-downs do not
   trigger. An impact triggers when forward/(reference + floor) >= ``ratio_min`` and
   forward/floor >= ``snr_min``. *Inside the ring-down* of an impact found this way
   (up to ``tail_s`` after it, while the tail decays) a second trigger watches the
   error of an AR(4) linear predictor refitted every ~4 ms on the 2 ms before (the
   better of the current and the previous fit): a ring-down is predictable, a new
   onset is not, even when its waveform cancels the tail's power. Candidates closer
   than ``min_interval_s`` are reduced to the strongest (a weak precursor does not
   shadow the onset); detections 26 dB below a neighbour are clutter.
3. **Onset pick**, sample level by the AIC change point (Maeda 1985) of the high-passed
   signal in a window around the trigger (inside a tail: the predictor's error spike),
   then sub-sample by the method chosen:

   ``"aic"`` (precise, default)
       The ring-down of the previous impact (if any is above the floor) is removed by a
       linear predictor (autoregressive model, Levinson-Durbin, fitted on the 3 ms
       before the onset and run forward across it: a sum of damped modes is exactly
       linearly predictable). On the residual, the first half-wave of the new impact
       (to one sample past its first extremum) is fitted by
       ``r(t) = H(t - t0) [c1 (t - t0) + c2 (t - t0)^2]`` in least squares, with ``t0``
       continuous (grid + parabolic refinement). ``tau_s = t0``:
       the *arrival* of the wave. The model is linear in amplitude, so in the
       noise-free limit ``t0`` does not depend on the amplitude of the impact (a
       constant offset that depends on the waveform only cancels in Eq. (2)).
       Clipped samples are excluded from the fit.
   ``"threshold"`` (fast)
       No predictor and no fit: the time at which the high-passed signal first crosses
       half the height of the first extremum of the impact, linearly interpolated.
       Also amplitude-invariant, but its reference point is half a rise later than the
       arrival, and it is disturbed by a preceding ring-down.
   ``"xcorr"`` (relative)
       "aic" first; then each clean impact is re-timed against one template impact (the
       first clean one with SNR >= 40 dB) by the sub-sample maximum of the
       cross-correlation of its first millisecond (:meth:`BlockDetector._xcorr`). Best
       at low SNR when all impacts have the same waveform.

Timing uncertainty ``tau_err_s`` of the detector table: the *noise* part only. For "aic"
the least-squares standard error of ``t0`` from the Jacobian of the onset model, with the
noise level of the 3 ms before the onset (the prediction-error RMS where a tail was
removed) or the fit's residual variance RSS/(N - 3) if that is larger (capped at the fit
window, flag ``pick_failed``, where the fit has fewer samples on the rise than
parameters); for "threshold": noise RMS / slope at the crossing; for "xcorr": the
Cramer-Rao bound of a delay with the noise plus the waveform mismatch to the template.
The error ``bouncelab analyse`` reports adds the onset-shape part, measured per pick by
re-picking sub-sample-shifted copies (:mod:`acoustics.uncertainty`, not for "xcorr").
All are checked against hand-built signals in ``tests/test_onset.py``.

References
----------
Seed paper Sec. 1 and Sec. 2.1 (impact times from the sound of the bouncing ball; errors
of a few microseconds on tau are visible on 1 - eps).
H. Maeda, "A method for reading and checking phase times in auto-processing system of
seismic wave data", Zisin 38 (1985) 365-379 (AIC picker without AR fitting).
J. Makhoul, "Linear prediction: a tutorial review", Proc. IEEE 63 (1975) 561-580.
"""

from __future__ import annotations

import bisect
import functools
from dataclasses import dataclass

import numba
import numpy as np
import pandas as pd
from scipy import ndimage, signal

from model.errors import AudioError, ParameterError

__all__ = [
    "DetectorSettings",
    "METHODS",
    "detect_impacts",
    "highpass",
    "BlockDetector",
    "remove_clutter",
    "weak_mask",
    "settings_from_options",
    "choose_highpass",
]

METHODS = ("aic", "threshold", "xcorr")
TAIL_TRIGGER_ORDER = 4  # AR order of the in-tail trigger (2 modes; the fit uses lpc_order)
HIGH_SHARE = 0.1  # choose_highpass keeps the default when this share of the impacts is above


@dataclass(frozen=True)
class DetectorSettings:
    """Tuned defaults of the detector, each with its physical meaning (all SI)."""

    highpass_Hz: float = 1000.0  # removes DC, hum (50/60 Hz + harmonics), rumble; order 4
    adaptive_highpass: bool = False  # lower it for impacts that ring low (choose_highpass)
    hop_s: float = 2.5e-4  # trigger grid; sample-level pick follows, so only speed matters
    fwd_s: float = 5e-4  # forward window: an onset reaches its first peaks within 0.5 ms
    back_s: float = 1e-3  # back window: what precedes the onset (noise or the previous tail)
    recent_s: float = 0.02  # when busy, an onset must exceed the loudest back window of 20 ms
    busy_ratio: float = 100.0  # "busy" (a ring-down, sustained sound): 20 dB above the floor
    ratio_min: float = 10.0  # 10 dB jump of power over what precedes: a new onset
    tail_ratio_min: float = 16.0  # 12 dB jump of the prediction error inside a ring-down
    snr_min: float = 10.0  # 10 dB above the noise floor in power
    floor_window_s: float = 1.0  # noise floor: 2 % quantile of 16 ms frames over 1 s
    floor_quantile: float = 0.02  # low: dense ring-downs must not count as noise
    floor_min: float = 1e-10  # floor >= 1e-10 x the loudest 16 ms frame within the floor
    # window (100 dB down; relative, so the detector does not depend on the level)
    min_interval_s: float = 2.5e-3  # shortest flight resolved (forward + back windows)
    lpc_order: int = 16  # autoregressive order of the tail predictor (8 damped modes)
    tail_trigger: bool = True  # also trigger on the prediction error inside loud ring-downs
    tail_s: float = 0.25  # ... up to 0.25 s after an impact found by the energy trigger
    lpc_window_s: float = 3e-3  # fitting window of the tail predictor
    clip_level: float | None = None  # |x| at which the recording clips; None: auto
    amplitude_window_s: float = 2e-3  # amplitude = peak |high-passed| within 2 ms of the onset
    weak_dB: float = 26.0  # drop detections this much weaker than a neighbour (see below)
    weak_before_s: float = 0.1  # ... than one in the 100 ms before (clutter in a loud tail)
    weak_after_s: float = 5e-3  # ... or in the 5 ms after (precursor of a loud onset)
    guided: bool = True  # second pass where each drop's chain predicts the next bounce
    guided_pfa: float = 1e-3  # ... accepting a window's best onset at this false-alarm rate

    def validate(self, fs_Hz: float) -> DetectorSettings:
        for name in (
            "highpass_Hz",
            "hop_s",
            "fwd_s",
            "back_s",
            "floor_window_s",
            "min_interval_s",
            "lpc_window_s",
            "amplitude_window_s",
            "weak_before_s",
            "weak_after_s",
            "tail_s",
            "recent_s",
        ):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise ParameterError(f"detector setting {name} must be > 0, got {v!r}")
        if not 0 < self.floor_quantile < 1:
            raise ParameterError("floor_quantile must be in (0, 1)")
        if (
            self.ratio_min <= 1
            or self.snr_min <= 1
            or self.tail_ratio_min <= 1
            or self.busy_ratio <= 1
        ):
            raise ParameterError("ratio_min and snr_min must be > 1 (they are power ratios)")
        if self.highpass_Hz >= 0.45 * fs_Hz:
            raise ParameterError(
                f"highpass_Hz = {self.highpass_Hz} Hz must be below 0.45 fs = {0.45 * fs_Hz} Hz"
            )
        if not 0 < self.guided_pfa < 1:
            raise ParameterError(f"guided_pfa must be in (0, 1), got {self.guided_pfa!r}")
        if not 2 <= self.lpc_order <= 64:
            raise ParameterError("lpc_order must be in 2..64")
        if self.clip_level is not None and not self.clip_level > 0:
            raise ParameterError("clip_level must be > 0 or None")
        return self

    def as_dict(self) -> dict:
        # the fields are numbers, bools or None: no deep copy needed (asdict's is slow)
        return {f: getattr(self, f) for f in self.__dataclass_fields__}


def highpass(x: np.ndarray, *, fs_Hz: float, cutoff_Hz: float = 1000.0) -> np.ndarray:
    """Causal 4th-order Butterworth high-pass (the detector's first stage)."""
    return signal.sosfilt(_highpass_sos(cutoff_Hz, fs_Hz), x)  # design cached per rate


@functools.lru_cache(maxsize=32)
def _butter_sos(cutoff_Hz: float, fs_Hz: float) -> np.ndarray:
    sos = signal.butter(4, cutoff_Hz, btype="highpass", fs=fs_Hz, output="sos")
    sos.setflags(write=False)
    return sos


def _highpass_sos(cutoff_Hz: float, fs_Hz: float) -> np.ndarray:
    """Sections of the detector's high-pass (designed once per cutoff and rate)."""
    return _butter_sos(float(cutoff_Hz), float(fs_Hz)).copy()


# --------------------------------------------------------------------------- kernels


@numba.njit(cache=True)
def _hp_energy_kernel(x, sos, hop, y, e_hop):
    """Two-section biquad cascade (direct form II transposed, zero initial state), hop powers.

    Also returns the peak |x| and the number of samples within 0.1 % of the running
    peak (a flat top: clipping), counted in the same pass.
    """
    n = x.shape[0]
    nh = e_hop.shape[0]
    # two second-order sections (order 4), coefficients and states in scalars
    b00, b01, b02, a01, a02 = sos[0, 0], sos[0, 1], sos[0, 2], sos[0, 4], sos[0, 5]
    b10, b11, b12, a11, a12 = sos[1, 0], sos[1, 1], sos[1, 2], sos[1, 4], sos[1, 5]
    u1 = 0.0
    u2 = 0.0
    w1 = 0.0
    w2 = 0.0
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
            o = b00 * v + u1
            u1 = b01 * v - a01 * o + u2
            u2 = b02 * v - a02 * o
            v = b10 * o + w1
            w1 = b11 * o - a11 * v + w2
            w2 = b12 * o - a12 * v
            y[i] = v
            acc += v * v
        if k < nh:
            e_hop[k] = acc
    return peak, n_top


@numba.njit(cache=True)
def _trigger_kernel(e_hop, floor_hop, nf, nb, nr, ratio_min, snr_min, busy_ratio):
    """Candidate onsets: per run of hops meeting the condition, the hop of largest ratio.

    e_hop: summed power per hop; floor_hop: noise power per hop (same units). The
    reference of hop k is its back-window power when that is within ``busy_ratio`` of the
    floor (an onset out of quiet), else the largest back-window power of the ``nr`` hops
    up to k (during activity a pitch-pulse train or a loud ring-down is not a new onset;
    onsets inside ring-downs are the residual trigger's job). Returns
    the hop index, the ratio forward/(reference + floor) and the forward power.
    """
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
def _residual_trigger_kernel(
    y, e_hop, floor_hop, hop, nb, busy_ratio, p, upd, win, nfr, nbr, ratio_min, snr_min
):
    """Candidate onsets inside loud ring-downs, from the linear-prediction error.

    A ring-down (a sum of damped modes) is linearly predictable; the onset of a new impact
    is not, even when its waveform cancels the tail's power. Where the back-window power
    exceeds ``busy_ratio`` x floor, an AR(p) predictor is fitted (autocorrelation method)
    every ``upd`` hops on the ``win`` samples before the update point and the prediction
    error power per hop is accumulated; a candidate is a hop where the error power of the
    next ``nfr`` hops exceeds ``ratio_min`` x (that of the ``nbr`` hops before + floor) and
    ``snr_min`` x floor; it also returns the sample of the largest error (the onset).
    Update points are at absolute multiples of ``upd`` hops (block-independent).
    """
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
                for lag in range(p + 1):
                    acc = 0.0
                    for i in range(s0 + lag, s1):
                        acc += y[i] * y[i - lag]
                    ac[lag] = acc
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
def _autocorr4(y, s0, s1, ac):
    """``ac[lag] = sum(y[i] * y[i - lag] for i in s0 + lag .. s1 - 1)``, lag 0..4.

    The five sums run interleaved in one pass (independent chains, each summed in the
    same order as one sum after the other: the same values).
    """
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    c3 = 0.0
    c4 = 0.0
    for i in range(s0, s1):
        yi = y[i]
        c0 += yi * yi
        if i >= s0 + 1:
            c1 += yi * y[i - 1]
        if i >= s0 + 2:
            c2 += yi * y[i - 2]
        if i >= s0 + 3:
            c3 += yi * y[i - 3]
        if i >= s0 + 4:
            c4 += yi * y[i - 4]
    ac[0] = c0
    ac[1] = c1
    ac[2] = c2
    ac[3] = c3
    ac[4] = c4


@numba.njit(cache=True)
def _hop_error(y, n0, n1, a, a_prev, p):
    """Squared AR(p) prediction errors of y[n0:n1] with predictors ``a`` and ``a_prev``.

    Returns (sum, max, argmax) for ``a``, then the same for ``a_prev``.
    """
    acc = 0.0
    acc_p = 0.0
    sv = 0.0
    sn = n0
    sv_p = 0.0
    sn_p = n0
    for n in range(n0, n1):
        pred = 0.0
        pred_p = 0.0
        for q in range(1, p + 1):
            pred += a[q] * y[n - q]
            pred_p += a_prev[q] * y[n - q]
        e = y[n] - pred
        e = e * e
        acc += e
        if e > sv:
            sv = e
            sn = n
        ep = y[n] - pred_p
        ep = ep * ep
        acc_p += ep
        if ep > sv_p:
            sv_p = ep
            sn_p = n
    return acc, sv, sn, acc_p, sv_p, sn_p


@numba.njit(cache=True)
def _hop_error4(y, n0, n1, a, a_prev):
    """:func:`_hop_error` for p = 4 with the coefficients and past samples in registers."""
    a1, a2, a3, a4 = a[1], a[2], a[3], a[4]
    b1, b2, b3, b4 = a_prev[1], a_prev[2], a_prev[3], a_prev[4]
    y1, y2, y3, y4 = y[n0 - 1], y[n0 - 2], y[n0 - 3], y[n0 - 4]
    acc = 0.0
    acc_p = 0.0
    sv = 0.0
    sn = n0
    sv_p = 0.0
    sn_p = n0
    for n in range(n0, n1):
        y0 = y[n]
        pred = 0.0 + a1 * y1  # not folded: 0.0 + x differs from x for x = -0.0
        pred = pred + a2 * y2
        pred = pred + a3 * y3
        pred = pred + a4 * y4
        pred_p = 0.0 + b1 * y1
        pred_p = pred_p + b2 * y2
        pred_p = pred_p + b3 * y3
        pred_p = pred_p + b4 * y4
        e = y0 - pred
        e = e * e
        acc += e
        gt = e > sv  # running maximum without branches (selects)
        sn = n if gt else sn
        sv = e if gt else sv
        ep = y0 - pred_p
        ep = ep * ep
        acc_p += ep
        gt = ep > sv_p
        sn_p = n if gt else sn_p
        sv_p = ep if gt else sv_p
        y4 = y3
        y3 = y2
        y2 = y1
        y1 = y0
    return acc, sv, sn, acc_p, sv_p, sn_p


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


def _gate_tail(cand, cpow, rc, rr, rw, rback, rpow, tail_hops):
    """Keep residual candidates inside the ring-down of an accepted candidate.

    A residual candidate is kept when it lies within ``tail_hops`` after an accepted
    candidate (energy candidates, or residual ones kept already: a run of close impacts
    is followed) and the power before it (``rback``) is below the forward power of that
    candidate (``cpow``/``rpow``): a ring-down decays, a vowel or a machine sustains.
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


def _suppress(k: np.ndarray, power: np.ndarray, min_gap: int) -> np.ndarray:
    """Non-maximum suppression: of candidates closer than ``min_gap`` keep the strongest.

    A weak precursor (the air pushed ahead of the ball, a scrape) just before a strong
    onset is dropped instead of shadowing it.
    """
    keep = np.zeros(k.size, dtype=bool)
    taken: list[int] = []  # sorted hop indices of the kept candidates
    for j in np.argsort(-power, kind="stable"):
        kj = int(k[j])
        pos = bisect.bisect_left(taken, kj)
        if pos > 0 and kj - taken[pos - 1] < min_gap:
            continue
        if pos < len(taken) and taken[pos] - kj < min_gap:
            continue
        taken.insert(pos, kj)
        keep[j] = True
    return keep


@numba.njit(cache=True)
def _xcorr_kernel(y, tmpl, t_in, starts, half, sig2, out_t, out_err):
    """Relative timing against a template by cross-correlation (see ``method="xcorr"``).

    ``starts[j]`` is the sample where impact j's window would start if it were aligned
    like the template; the normalised cross-correlation is evaluated at integer lags
    -half..half and the peak refined by a parabola. ``out_t[j]`` is the shift in samples
    (fractional) to add to the template's time offset; ``out_err[j]`` its 1-sigma error
    from the noise and the waveform mismatch (Cramer-Rao for a delay).
    """
    n = y.shape[0]
    M = tmpl.shape[0]
    tt = 0.0
    dd = 0.0
    for m in range(M):
        tt += tmpl[m] * tmpl[m]
        if m > 0:
            d = tmpl[m] - tmpl[m - 1]
            dd += d * d
    nl = 2 * half + 1
    c = np.empty(nl)
    for j in range(starts.shape[0]):
        s0 = starts[j]
        out_t[j] = np.nan
        out_err[j] = np.nan
        if s0 - half < 0 or s0 + half + M > n or tt <= 0.0:
            continue
        best = -1e300
        bl = 0
        for li in range(nl):
            acc = 0.0
            for m in range(M):
                acc += tmpl[m] * y[s0 + li - half + m]
            c[li] = acc
            if acc > best:
                best = acc
                bl = li
        delta = 0.0
        if 0 < bl < nl - 1:
            den = c[bl - 1] - 2.0 * c[bl] + c[bl + 1]
            if den < 0.0:
                delta = 0.5 * (c[bl - 1] - c[bl + 1]) / den
        out_t[j] = bl - half + delta
        a = best / tt  # amplitude relative to the template
        if a <= 0.0:
            continue
        res = 0.0
        for m in range(M):
            r = y[s0 + bl - half + m] - a * tmpl[m]
            res += r * r
        noise2 = sig2[j] + res / M  # noise plus mismatch per sample
        out_err[j] = np.sqrt(noise2 / (a * a * dd))


@numba.njit(cache=True)
def _peak_kernel(y, x, ons, na, clip):
    """Peak |y| from each onset to ``na`` samples later or the next onset; clipped flag."""
    n = y.shape[0]
    m = ons.shape[0]
    amp = np.zeros(m)
    clipped = np.zeros(m, dtype=np.int64)
    for j in range(m):
        a = ons[j] if ons[j] > 0 else 0
        b = a + na
        if j + 1 < m and ons[j + 1] < b:
            b = ons[j + 1]
        if b > n:
            b = n
        if b <= a:
            b = a + 1 if a + 1 <= n else n
        pk = 0.0
        cl = 0
        for i in range(a, b):
            v = abs(y[i])
            if v > pk:
                pk = v
            if clip > 0.0 and abs(x[i]) >= clip:
                cl = 1
        amp[j] = pk
        clipped[j] = cl
    return amp, clipped


@numba.njit(cache=True)
def _aic_kernel(y, lo, hi):
    """Index in [lo, hi) minimising Maeda's AIC: k log var(y[lo:k]) + (N-k) log var(y[k:hi])."""
    n = hi - lo
    c1 = np.zeros(n + 1)
    c2 = np.zeros(n + 1)
    for i in range(n):
        v = y[lo + i]
        c1[i + 1] = c1[i] + v
        c2[i + 1] = c2[i] + v * v
    best = 1e300
    arg = lo + n // 2
    for k in range(2, n - 2):
        m1 = c1[k] / k
        v1 = c2[k] / k - m1 * m1
        m2 = (c1[n] - c1[k]) / (n - k)
        v2 = (c2[n] - c2[k]) / (n - k) - m2 * m2
        if v1 <= 0.0:
            v1 = 1e-300
        if v2 <= 0.0:
            v2 = 1e-300
        a = k * np.log(v1) + (n - k - 1) * np.log(v2)
        if a < best:
            best = a
            arg = lo + k
    return arg


@numba.njit(cache=True)
def _levinson(r, p):
    """AR coefficients a[1..p] (x[n] ~ sum a_j x[n-j]) and the prediction-error power."""
    a = np.zeros(p + 1)
    tmp = np.zeros(p + 1)
    err = r[0]
    if err <= 0.0:
        return a, 0.0
    for i in range(1, p + 1):
        acc = r[i]
        for j in range(1, i):
            acc -= a[j] * r[i - j]
        k = acc / err
        for j in range(1, i):
            tmp[j] = a[j] - k * a[i - j]
        for j in range(1, i):
            a[j] = tmp[j]
        a[i] = k
        err *= 1.0 - k * k
        if err <= 0.0:
            err = 1e-300
            break
    return a, err


@numba.njit(cache=True)
def _fit_rss(r, s0, s1, t0, want_jac):
    """Least-squares fit of H(u)(c1 u + c2 u^2), u = n - t0, to r[s0:s1+1]."""
    s11 = 0.0
    s12 = 0.0
    s22 = 0.0
    b1 = 0.0
    b2 = 0.0
    rr = 0.0
    for n in range(s0, s1 + 1):
        v = r[n]
        rr += v * v
        u = n - t0
        if u > 0.0:
            u2 = u * u
            s11 += u2
            s12 += u2 * u
            s22 += u2 * u2
            b1 += u * v
            b2 += u2 * v
    det = s11 * s22 - s12 * s12
    if s11 <= 0.0:
        return rr, 0.0, 0.0, 0.0
    if det <= 1e-12 * s11 * s22:
        c1 = b1 / s11
        c2 = 0.0
    else:
        c1 = (s22 * b1 - s12 * b2) / det
        c2 = (s11 * b2 - s12 * b1) / det
    rss = 0.0
    for n in range(s0, s1 + 1):
        u = n - t0
        m = 0.0
        if u > 0.0:
            m = c1 * u + c2 * u * u
        d = r[n] - m
        rss += d * d
    var_t0 = 0.0
    if want_jac:
        # Gauss-Newton covariance (per unit noise variance) of (t0, c1, c2).
        j00 = 0.0
        j01 = 0.0
        j02 = 0.0
        for n in range(s0, s1 + 1):
            u = n - t0
            if u > 0.0:
                g = -(c1 + 2.0 * c2 * u)
                j00 += g * g
                j01 += g * u
                j02 += g * u * u
        # Schur complement of the (c1, c2) block
        if det > 1e-12 * s11 * s22:
            i11 = s22 / det
            i12 = -s12 / det
            i22 = s11 / det
            sch = j00 - (j01 * (i11 * j01 + i12 * j02) + j02 * (i12 * j01 + i22 * j02))
        else:
            sch = j00 - j01 * j01 / s11
        if sch > 0.0:
            var_t0 = 1.0 / sch
        else:
            var_t0 = 1e300
    return rss, c1, c2, var_t0


@numba.njit(cache=True)
def _refine_kernel(
    y,
    x,
    onsets,
    prev,
    floor_s,
    clip_level,
    method,
    w_post,
    k_pre,
    lpc_order,
    lpc_len,
    out_t,
    out_err,
    out_amp,
    out_flag,
):
    """Sub-sample onset of each sample-level pick ``onsets[j]`` (see module docstring).

    method 0 = "aic" (tail predictor + onset fit), 1 = "threshold".
    out_flag bit 1: clipped samples excluded; bit 2: tail predictor used.
    """
    n = y.shape[0]
    p = lpc_order
    for j in range(onsets.shape[0]):
        na = onsets[j]
        sig2 = floor_s[j]
        flag = 0
        # --- window for the residual
        g0 = na - k_pre - 2
        if g0 < 1:
            g0 = 1
        e0 = na + w_post
        if e0 > n - 1:
            e0 = n - 1
        m = e0 - g0 + 1
        r = np.empty(m)
        for i in range(m):
            r[i] = y[g0 + i]
        pre_lo = g0 - lpc_len
        lim = prev[j] + 4
        if pre_lo < lim:
            pre_lo = lim
        if pre_lo < 0:
            pre_lo = 0
        npre = g0 - pre_lo
        if npre > 0:
            ss = 0.0
            for i in range(pre_lo, g0):
                ss += y[i] * y[i]
            pre_pow = ss / npre
        else:
            pre_pow = 0.0
        if method == 0 and npre >= 4 * p and pre_pow > 4.0 * sig2:
            # autocorrelation of the pre-window (autocorrelation method: stable predictor)
            ac = np.zeros(p + 1)
            for lag in range(p + 1):
                acc = 0.0
                for i in range(pre_lo + lag, g0):
                    acc += y[i] * y[i - lag]
                ac[lag] = acc
            a, perr = _levinson(ac, p)
            # run the predictor forward from the pre-window across the onset window
            hist = np.empty(p + m)
            for i in range(p):
                hist[i] = y[g0 - p + i]
            for i in range(m):
                pred = 0.0
                for q in range(1, p + 1):
                    pred += a[q] * hist[p + i - q]
                hist[p + i] = pred
                r[i] = y[g0 + i] - pred
            e1 = perr / npre
            if e1 > sig2:
                sig2 = e1
            flag |= 2
        elif npre > 8 and pre_pow > sig2:
            sig2 = pre_pow
        sig = np.sqrt(sig2)
        # --- first extremum of the impact
        ia = na - g0  # index of the AIC pick in r
        amax = 0.0
        for i in range(ia, m):
            v = abs(r[i])
            if v > amax:
                amax = v
        thr = 0.3 * amax
        if thr < 4.0 * sig:
            thr = 4.0 * sig
        i0 = -1
        start = ia - k_pre
        if start < 0:
            start = 0
        for i in range(start, m):
            if abs(r[i]) >= thr:
                i0 = i
                break
        if i0 < 0:
            out_t[j] = na
            out_err[j] = 1.0 * k_pre
            out_amp[j] = amax
            out_flag[j] = flag | 4
            continue
        ipk = i0
        sgn = 1.0 if r[i0] > 0 else -1.0
        while ipk + 1 < m and sgn * r[ipk + 1] > sgn * r[ipk]:
            ipk += 1
        # clipped samples end the usable rise
        if clip_level > 0.0:
            for i in range(start, ipk + 1):
                if abs(x[g0 + i]) >= clip_level:
                    if i - 1 < ipk:
                        ipk = i - 1
                        flag |= 1
                    break
            if ipk < i0:
                ipk = i0
        out_amp[j] = amax
        if method == 1:
            # half-height crossing of the first extremum, linearly interpolated
            level = 0.5 * sgn * r[ipk]
            ic = ipk
            while ic > 0 and sgn * r[ic - 1] >= level:
                ic -= 1
            if ic == 0:
                out_t[j] = g0
                out_err[j] = 1.0
                out_flag[j] = flag | 4
                continue
            v0 = sgn * r[ic - 1]
            v1 = sgn * r[ic]
            frac = (level - v0) / (v1 - v0)
            out_t[j] = g0 + ic - 1 + frac
            slope = v1 - v0
            out_err[j] = sig / slope if slope > 0 else 1.0
            out_flag[j] = flag
            continue
        # --- fit start: back from the first threshold crossing to the noise, k_pre more
        s0 = i0
        while s0 > 0 and abs(r[s0 - 1]) > 2.0 * sig:
            s0 -= 1
        s0 -= k_pre
        if s0 < 0:
            s0 = 0
        # one sample past the first extremum: measured on hand-built bursts at 44.1 kHz this
        # halves the dependence of t0 on the sub-sample position (0.3 vs 2.8 us at 4 kHz)
        s1 = ipk + 1 if (flag & 1) == 0 else ipk
        if s1 > m - 1:
            s1 = m - 1
        if s1 - s0 < 3:
            s1 = s0 + 3
            if s1 > m - 1:
                s1 = m - 1
        # grid search of t0 in [s0 - 1, s1): step 0.25 sample, then 0.05 sample around the
        # best, then a parabola through the three best fine points
        lo_t = s0 - 1.0
        hi_t = float(s1)
        best = 1e300
        bt = lo_t
        nc = int((hi_t - lo_t) / 0.25) + 1
        for g in range(nc):
            t0 = lo_t + g * 0.25
            rss, c1, c2, vt = _fit_rss(r, s0, s1, t0, False)
            if rss < best:
                best = rss
                bt = t0
        step = 0.05
        f0 = bt - 0.3
        ng = 13
        rs = np.empty(ng)
        for g in range(ng):
            t0 = f0 + g * step
            rss, c1, c2, vt = _fit_rss(r, s0, s1, t0, False)
            rs[g] = rss
            if rss < best:
                best = rss
                bt = t0
        gi = int(round((bt - f0) / step))
        if 0 < gi < ng - 1 and abs(f0 + gi * step - bt) < 1e-9:
            den = rs[gi - 1] - 2.0 * rs[gi] + rs[gi + 1]
            if den > 0.0:
                bt = bt + 0.5 * step * (rs[gi - 1] - rs[gi + 1]) / den
        rss, c1, c2, vt = _fit_rss(r, s0, s1, bt, True)
        out_t[j] = g0 + bt
        # least-squares standard error of t0 with the residual variance s^2 = RSS/(N-3)
        # when it exceeds the noise (an onset the model does not fit is less well timed);
        # the sub-sample-position error is measured by acoustics.uncertainty
        npts = s1 - s0 + 1
        if npts > 3 and rss / (npts - 3) > sig2:
            sig2 = rss / (npts - 3)
        e = np.sqrt(sig2 * vt) if vt < 1e299 else 1e300
        cap = float(s1 - s0 + 1)  # never more uncertain than the fitted window
        if e > cap:
            e = cap
            flag |= 4
        out_err[j] = e
        out_flag[j] = flag


# --------------------------------------------------------------------------- driver


_FRAME_HOPS = 64  # hops per noise-floor frame (16 ms at the default hop)


def _geometry(fs_Hz: float, st: DetectorSettings) -> dict:
    hop = max(1, int(round(st.hop_s * fs_Hz)))
    nf = max(1, int(round(st.fwd_s * fs_Hz / hop)))
    nb = max(1, int(round(st.back_s * fs_Hz / hop)))
    frame = _FRAME_HOPS * hop
    nfr = max(3, int(round(st.floor_window_s * fs_Hz / frame)) | 1)
    # tail predictor update every ~4 ms: a power of two of hops dividing _FRAME_HOPS
    upd = int(min(_FRAME_HOPS, 2 ** max(0, round(np.log2(max(4e-3 * fs_Hz / hop, 1.0))))))
    win = max(int(round(2e-3 * fs_Hz)), 64)  # ... fitted on the 2 ms before
    nfr_res = max(1, int(round(2.5e-4 * fs_Hz / hop)))  # 0.25 ms forward window of the error
    nr = max(nb, int(round(st.recent_s * fs_Hz / hop)))
    context = (
        (nfr // 2 + 2) * frame
        + (nb + nf + 2) * hop
        + int(0.01 * fs_Hz)
        + win
        + int(st.recent_s * fs_Hz)
    )
    context = -(-context // frame) * frame  # a multiple of the frame: blocks stay aligned
    return dict(
        hop=hop,
        nf=nf,
        nb=nb,
        frame=frame,
        nfr=nfr,
        context=context,
        upd=upd,
        win=win,
        nfr_res=nfr_res,
        nr=nr,
    )


class BlockDetector:
    """Detection on consecutive overlapping blocks; equal to whole-signal detection.

    Used by :func:`detect_impacts` (one block) and :func:`acoustics.pipeline.analyse_recording`
    (blocks from :func:`acoustics.io.iter_blocks`). Every quantity at a sample depends only
    on samples within ``context`` of it, so blocks with ``overlap = context`` reproduce
    the whole-signal result; each block reports only the impacts triggered in its core.
    """

    def __init__(
        self, *, fs_Hz: float, method: str = "aic", settings: DetectorSettings | None = None
    ):
        if method not in METHODS:
            raise ParameterError(f"unknown detection method {method!r}; choose one of {METHODS}")
        if not np.isfinite(fs_Hz) or fs_Hz <= 0:
            raise ParameterError(f"fs_Hz must be > 0, got {fs_Hz!r}")
        self.fs_Hz = float(fs_Hz)
        self.method = method
        self.st = (settings or DetectorSettings()).validate(self.fs_Hz)
        self.geo = _geometry(self.fs_Hz, self.st)
        self.sos = _highpass_sos(self.st.highpass_Hz, self.fs_Hz)
        assert self.sos.shape == (2, 6)  # _hp_energy_kernel is written for two sections
        self._last_onset = -(10**15)  # absolute sample index of the last accepted onset
        self._template = None  # method "xcorr": (waveform, tau_s, window start in s)
        self._xcorr_diffs: list = []  # method "xcorr": (xcorr - aic) of the first clean ones
        self.clip_level = self.st.clip_level
        self.clip_seen = 0.0  # the largest clip level of the blocks so far (0: none)

    @property
    def context(self) -> int:
        return self.geo["context"]

    def process(self, x: np.ndarray, start: int, core_lo: int, core_hi: int) -> pd.DataFrame:
        """Impacts whose trigger falls in absolute samples ``[core_lo, core_hi)``.

        ``x`` covers absolute samples ``[start, start + len(x))``; ``start`` must be a
        multiple of ``geo['frame']`` (true for blocks cut by :func:`iter_blocks` with
        block and overlap sizes that are multiples of it).
        """
        g = self.geo
        x = np.ascontiguousarray(x, dtype=np.float64)
        n = x.size
        hop = g["hop"]
        nh = n // hop
        y = np.empty(n)
        e_hop = np.zeros(nh)
        peak, n_top = _hp_energy_kernel(x, self.sos, hop, y, e_hop)
        # noise floor per hop: low quantile of frame powers over floor_window_s
        nfh = _FRAME_HOPS
        nfull = nh // nfh
        if nfull >= 1:
            fr = e_hop[: nfull * nfh].reshape(nfull, nfh).mean(axis=1) / hop
            if nh > nfull * nfh:
                fr = np.append(fr, e_hop[nfull * nfh :].mean() / hop)
        else:
            fr = np.array([e_hop.mean() / hop if nh else 0.0])
        fl = ndimage.percentile_filter(
            fr, 100 * self.st.floor_quantile, size=g["nfr"], mode="nearest"
        )
        # relative lower bound: the loudest frame within the same window (no absolute
        # level: a recording scaled by any factor gives the same impacts)
        top = ndimage.maximum_filter1d(fr, size=g["nfr"], mode="nearest")
        fl = np.maximum(fl, np.maximum(self.st.floor_min * top, 1e-300))
        floor_hop = np.repeat(fl, nfh)[:nh] * hop  # same units as e_hop (summed power)
        if floor_hop.size < nh:
            floor_hop = np.append(floor_hop, np.full(nh - floor_hop.size, fl[-1] * hop))
        lo_h = -(-(core_lo - start) // hop)
        hi_h = -(-(core_hi - start) // hop)
        min_gap = max(1, int(round(self.st.min_interval_s * self.fs_Hz / hop)))
        cand, ratio, power = _trigger_kernel(
            e_hop,
            floor_hop,
            g["nf"],
            g["nb"],
            g["nr"],
            self.st.ratio_min,
            self.st.snr_min,
            self.st.busy_ratio,
        )
        src = np.full(cand.size, -1, dtype=np.int64)  # -1: energy trigger (AIC pick)
        if self.st.tail_trigger:
            rc, rr, rw = _residual_trigger_kernel(
                y,
                e_hop,
                floor_hop,
                hop,
                g["nb"],
                self.st.busy_ratio,
                TAIL_TRIGGER_ORDER,
                g["upd"],
                g["win"],
                g["nfr_res"],
                g["nb"],
                self.st.tail_ratio_min,
                self.st.snr_min,
            )
            # only inside the ring-down of an impact found by the energy trigger (within
            # tail_s after it): voiced speech and tonal machinery have a spiky prediction
            # error too (glottal pulses), but no impulsive onset before it
            cs = np.concatenate([[0.0], np.cumsum(e_hop)])
            if rc.size and cand.size:
                rp = (cs[np.minimum(rc + g["nf"], nh)] - cs[rc]) / g["nf"]
                rb = (cs[rc] - cs[np.maximum(rc - g["nb"], 0)]) / g["nb"]
                rc, rr, rw = _gate_tail(
                    cand, power, rc, rr, rw, rb, rp, int(self.st.tail_s * self.fs_Hz / hop)
                )
            else:
                rc = rc[:0]
            if rc.size:
                rp = (cs[np.minimum(rc + g["nf"], nh)] - cs[rc]) / g["nf"]
                # an energy candidate at the same onset wins (slightly larger power)
                cand = np.concatenate([cand, rc])
                ratio = np.concatenate([ratio, rr])
                power = np.concatenate([power, rp * (1 - 1e-9)])
                src = np.concatenate([src, rw])
                order = np.argsort(cand, kind="stable")
                cand, ratio, power, src = cand[order], ratio[order], power[order], src[order]
        keep = _suppress(cand, power, min_gap)
        keep &= (cand >= lo_h) & (cand < hi_h)
        trig, ratio, src = cand[keep], ratio[keep], src[keep]
        if trig.size == 0:
            return _empty_table()
        # sample-level AIC pick around each trigger (window: back window .. forward window)
        ons = np.empty(trig.size, dtype=np.int64)
        prev = np.empty(trig.size, dtype=np.int64)
        last = self._last_onset - start
        for j, k in enumerate(trig):
            lo = max(int(k - g["nb"]) * hop, 0, int(last) + 4)
            hi = min(int(k + g["nf"]) * hop, n)
            if src[j] >= 0:  # inside a ring-down: the prediction error spikes at the onset
                ons[j] = max(int(src[j]) - 1, lo)
            else:
                ons[j] = _aic_kernel(y, lo, hi) if hi - lo > 8 else k * hop
            prev[j] = last
            last = ons[j]
        if self.clip_level is None:
            # a flat top: >= 3 samples within 0.1 % of the peak value
            clip = 0.999 * peak if n_top >= 3 else 0.0
        else:
            clip = float(self.clip_level)
        floor_s = floor_hop[np.clip(ons // hop, 0, max(nh - 1, 0))] / hop if nh else np.zeros(0)
        self.clip_seen = max(self.clip_seen, clip)
        t, err, amp0, flag = self.pick(y, x, ons, prev, floor_s, clip)
        self._last_onset = int(ons[-1]) + start
        # amplitude: peak |y| from the onset to 2 ms later or to the next onset
        na = int(round(self.st.amplitude_window_s * self.fs_Hz))
        amp, clipped = _peak_kernel(y, x, ons, na, clip)
        flag |= clipped
        snr = 10 * np.log10(np.maximum(amp**2, 1e-300) / np.maximum(floor_s, 1e-300))
        if self.method == "xcorr":
            self._xcorr(y, start, t, err, flag, snr, floor_s)
        df = pd.DataFrame(
            {
                "tau_s": (t + start) / self.fs_Hz,
                "tau_err_s": err / self.fs_Hz,
                "amplitude": amp,
                "snr_dB": snr,
                "onset_amplitude": amp0,
                "trigger_ratio": ratio,
                "clipped": (flag & 1).astype(bool),
                "tail_removed": (flag & 2).astype(bool),
                "pick_failed": (flag & 4).astype(bool),
                "xcorr_skipped": (flag & 8).astype(bool),
            }
        )
        return df

    def pick(self, y, x, ons, prev, floor_s, clip):
        """Sub-sample onsets of sample-level picks (the method's picker, any caller).

        Parameters
        ----------
        y, x : ndarray
            High-passed and raw signal (same samples).
        ons, prev : ndarray of int64
            Sample-level picks and, per pick, the previous onset (index into ``y``; the
            tail predictor is fitted after it).
        floor_s : ndarray
            Noise power per sample at each pick.
        clip : float
            ``|x|`` at which the recording clips (0: none).

        Returns
        -------
        t, err, amp0, flag : ndarray
            Onset (samples into ``y``), its 1-sigma error (samples), the onset amplitude
            and the flag bits (1 clipped, 2 tail removed, 4 pick failed).
        """
        ons = np.ascontiguousarray(ons, dtype=np.int64)
        t = np.empty(ons.size)
        err = np.empty(ons.size)
        amp0 = np.empty(ons.size)
        flag = np.zeros(ons.size, dtype=np.int64)
        w_post = max(4, int(round(self.st.fwd_s * self.fs_Hz)))
        k_pre = max(3, int(round(2e-5 * self.fs_Hz)))
        lpc_len = max(4 * self.st.lpc_order, int(round(self.st.lpc_window_s * self.fs_Hz)))
        _refine_kernel(
            np.ascontiguousarray(y, dtype=np.float64),
            np.ascontiguousarray(x, dtype=np.float64),
            ons,
            np.ascontiguousarray(prev, dtype=np.int64),
            np.ascontiguousarray(floor_s, dtype=np.float64),
            float(clip),
            1 if self.method == "threshold" else 0,
            w_post,
            k_pre,
            self.st.lpc_order,
            lpc_len,
            t,
            err,
            amp0,
            flag,
        )
        return t, err, amp0, flag

    def finalize(self, impacts: pd.DataFrame) -> pd.DataFrame:
        """Last step after all blocks: ``xcorr`` impacts not re-timed get the offset."""
        if self.method == "xcorr" and len(impacts) and self._xcorr_diffs:
            off = float(np.median(self._xcorr_diffs)) / self.fs_Hz
            impacts = impacts.copy()
            impacts.loc[impacts["xcorr_skipped"], "tau_s"] += off
        return impacts

    def _xcorr(self, y, start, t, err, flag, snr, floor_s) -> None:
        """``method="xcorr"``: re-time clean impacts against one template impact, in place.

        The template is the first impact of the recording that is clean (no tail, not
        clipped, fit not failed) with SNR >= 40 dB (else the best in the first block
        with impacts), a window from 0.1 ms before to 1 ms after its "aic" onset; it is
        kept for all later blocks, so block-wise and whole-signal results agree. Each
        clean impact's time is the template's "aic" time plus the sub-sample lag of the
        cross-correlation maximum (parabola through the top three lags): a *relative*
        timing with one consistent reference point, insensitive to small changes of the
        onset's fine structure between impacts. Impacts in a tail or clipped keep their
        "aic" time, shifted in :meth:`finalize` by the median (xcorr - aic) difference of
        the first 16 clean impacts (flag bit 8: not re-timed).
        """
        fs = self.fs_Hz
        pre = max(2, int(round(1e-4 * fs)))
        post = max(8, int(round(1e-3 * fs)))
        clean = (flag & 7) == 0
        if self._template is None:
            cand = np.flatnonzero(clean & (snr >= 40.0))
            if cand.size == 0:
                cand = np.flatnonzero(clean)
                cand = cand[np.argsort(-snr[cand])][:1]
            if cand.size == 0:
                flag |= 8
                return
            k = int(cand[0])
            n0 = int(np.floor(t[k]))
            if n0 - pre < 0 or n0 + post > y.size:
                flag |= 8
                return
            self._template = (
                y[n0 - pre : n0 + post].copy(),
                (start + t[k]) / fs,
                (start + n0) / fs,
            )
        tmpl, t_tau, t_start = self._template
        n_j = np.floor(t).astype(np.int64)
        starts = n_j - pre
        half = 3
        lag = np.empty(t.size)
        lerr = np.empty(t.size)
        _xcorr_kernel(y, tmpl, t, starts, half, floor_s, lag, lerr)
        ok = clean & np.isfinite(lag) & np.isfinite(lerr)
        # time of impact j = template time + (start of j's aligned window - template's)
        tx = (t_tau - t_start) * fs + n_j[ok] + lag[ok]
        # (xcorr - aic) of the first clean impacts of the recording: their median is added
        # to the impacts that cannot be re-timed (finalize), one reference point for all
        need = 16 - len(self._xcorr_diffs)
        if need > 0:
            self._xcorr_diffs.extend((tx - t[ok])[:need].tolist())
        t[ok] = tx
        err[ok] = lerr[ok]
        flag[~ok] |= 8


def _empty_table() -> pd.DataFrame:
    return pd.DataFrame(
        {
            "tau_s": np.zeros(0),
            "tau_err_s": np.zeros(0),
            "amplitude": np.zeros(0),
            "snr_dB": np.zeros(0),
            "onset_amplitude": np.zeros(0),
            "trigger_ratio": np.zeros(0),
            "clipped": np.zeros(0, bool),
            "tail_removed": np.zeros(0, bool),
            "pick_failed": np.zeros(0, bool),
            "xcorr_skipped": np.zeros(0, bool),
        }
    )


def weak_mask(
    tau_s: np.ndarray,
    amplitude: np.ndarray,
    *,
    weak_dB: float = 26.0,
    before_s: float = 0.1,
    after_s: float = 5e-3,
) -> np.ndarray:
    """True for detections ``weak_dB`` weaker than a detection in the ``before_s`` before
    them or in the ``after_s`` after them (``tau_s`` sorted).

    Impacts of one drop change amplitude by a few dB from one to the next, so a
    detection 26 dB below its neighbour is clutter in a loud ring-down (a rattle, a
    reflection) or the precursor of a loud onset (the air pushed ahead of the ball).
    """
    t = np.asarray(tau_s, dtype=float)
    a = np.asarray(amplitude, dtype=float)
    lim = a * 10 ** (weak_dB / 20)
    lo = np.searchsorted(t, t - before_s, side="left")
    hi = np.searchsorted(t, t + after_s, side="right")
    weak = np.zeros(t.size, dtype=bool)
    for j in range(t.size):
        if lo[j] < j and a[lo[j] : j].max() >= lim[j]:
            weak[j] = True
        elif hi[j] > j + 1 and a[j + 1 : hi[j]].max() >= lim[j]:
            weak[j] = True
    return weak


def remove_clutter(impacts: pd.DataFrame, settings: DetectorSettings):
    """Drop weak clutter (:func:`weak_mask`) from a detector table; ``(table, n_removed)``.

    The returned table records ``attrs["n_clutter_removed"]`` and ``attrs["clutter_tau_s"]``
    (the removed detections' times: ``bouncelab analyse --report`` shows them).
    """
    n0 = len(impacts)
    removed = np.zeros(0)
    if n0 and np.isfinite(settings.weak_dB):
        w = weak_mask(
            impacts["tau_s"].to_numpy(),
            impacts["amplitude"].to_numpy(),
            weak_dB=settings.weak_dB,
            before_s=settings.weak_before_s,
            after_s=settings.weak_after_s,
        )
        removed = impacts["tau_s"].to_numpy()[w]
        impacts = impacts[~w].reset_index(drop=True)
    impacts.attrs.update(n_clutter_removed=int(removed.size), clutter_tau_s=removed.tolist())
    return impacts, n0 - len(impacts)


def settings_from_options(**detector_opts) -> DetectorSettings:
    """A :class:`DetectorSettings` from keyword options; unknown names are an error."""
    known = set(DetectorSettings.__dataclass_fields__)
    bad = sorted(set(detector_opts) - known)
    if bad:
        raise ParameterError(f"unknown detector option(s) {bad}; known: {sorted(known)}")
    return DetectorSettings(**detector_opts)


def detect_impacts(
    x: np.ndarray,
    *,
    fs_Hz: float,
    method: str = "aic",
    settings: DetectorSettings | None = None,
    return_detector: bool = False,
    **detector_opts,
) -> pd.DataFrame:
    """Detect the impacts in a signal and time their onsets to a fraction of a sample.

    Parameters
    ----------
    x : ndarray, shape (n,)
        One channel, any scale (DC offset and hum are removed by the high-pass).
    fs_Hz : float
        Sample rate in Hz.
    method : {"aic", "threshold", "xcorr"}
        Sub-sample onset method (see the module docstring): "aic" precise, "threshold"
        fast, "xcorr" relative to a template impact.
    settings : DetectorSettings, optional
        Detector parameters; or give them as keyword options (``ratio_min=...``).
    return_detector : bool
        Also return the :class:`BlockDetector` (its picker and state, for the guided
        pass of :mod:`acoustics.guided`).

    Returns
    -------
    DataFrame
        One row per impact, in time order: ``tau_s`` (onset time, s, from the first
        sample), ``tau_err_s`` (noise part of the 1-sigma timing error, s; the
        reported error adds the onset-shape part: :mod:`acoustics.uncertainty`),
        ``amplitude`` (peak of the high-passed signal in the 0.5 ms after the onset, file
        full scale), ``snr_dB`` (amplitude^2 over the local noise power),
        ``trigger_ratio``, ``clipped``, ``tail_removed``, ``pick_failed``.
        ``attrs["n_clutter_removed"]`` counts the detections dropped as weak clutter
        (:func:`weak_mask`), ``attrs["clutter_tau_s"]`` lists their times.

    Raises
    ------
    ParameterError
        Unknown method or option, bad settings.
    AudioError
        NaN or infinite samples.

    References
    ----------
    Seed paper Sec. 1, Eq. (2) (what the times are for); see the module docstring.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1:
        raise ParameterError(f"x must be one channel (1-D), got shape {x.shape}")
    if not np.isfinite(x).all():
        raise AudioError(f"signal contains {np.count_nonzero(~np.isfinite(x))} NaN/inf samples")
    if settings is None:
        settings = settings_from_options(**detector_opts)
    elif detector_opts:
        raise ParameterError("give either settings or detector options, not both")
    det = BlockDetector(fs_Hz=fs_Hz, method=method, settings=settings)
    imp = det.finalize(det.process(x, 0, 0, x.size)) if x.size else _empty_table()
    imp, _ = remove_clutter(imp, det.st)
    return (imp, det) if return_detector else imp


def choose_highpass(x: np.ndarray, *, fs_Hz: float, default_Hz: float = 1000.0) -> float:
    """High-pass cutoff from the recording's own impact spectrum (Hz).

    Frames of ~20 ms (half overlap) whose power rises 4x over the frame two before and
    exceeds 4x the median frame power are onset frames; their power spectrum minus the
    median spectrum of all frames (the stationary background: noise, hum, rumble) is the
    impacts' excess spectrum. If at least 10 % of the excess lies above ``default_Hz``
    the default is kept (the impacts ring high: a 1 kHz high-pass removes only hum and
    rumble); otherwise (a basketball on a floor rings at ~100 Hz) the cutoff is half the
    frequency below which 10 % of the excess lies, at least 20 Hz.
    """
    x = np.asarray(x, dtype=np.float64)
    nfft = 1 << int(np.ceil(np.log2(max(0.02 * fs_Hz, 16))))
    hop = nfft // 2
    nfr = (x.size - nfft) // hop + 1
    if nfr < 8:
        return float(default_Hz)
    idx = np.arange(nfft)[None, :] + hop * np.arange(nfr)[:, None]
    fr = x[idx]
    fr = fr - fr.mean(axis=1, keepdims=True)
    spec = np.abs(np.fft.rfft(fr * np.hanning(nfft), axis=1)) ** 2
    f = np.fft.rfftfreq(nfft, 1 / fs_Hz)
    p = spec.sum(axis=1)
    rise = np.zeros(nfr, dtype=bool)
    rise[2:] = (p[2:] > 4 * p[:-2]) & (p[2:] > 4 * np.median(p))
    if rise.sum() < 2:
        return float(default_Hz)
    exc = np.maximum(spec[rise] - np.median(spec, axis=0), 0.0).sum(axis=0)
    tot = exc.sum()
    if not tot > 0 or exc[f >= default_Hz].sum() >= HIGH_SHARE * tot:
        return float(default_Hz)
    f10 = f[np.searchsorted(np.cumsum(exc) / tot, 0.1)]
    return float(np.clip(0.5 * f10, 20.0, default_Hz))
