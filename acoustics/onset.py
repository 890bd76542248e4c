"""Impact detection with sub-sample onset timing: the detector that chains the stages.

The signal of one impact is a sharp onset followed by a long ring-down; the next impact
may arrive in the tail of the previous one, loud first impacts may clip and late ones
are 30-40 dB weaker. :func:`detect_impacts` (one signal) and :class:`BlockDetector`
(consecutive blocks of a long recording, the same result) run four stages, each a public
function in its own module, tested on its own (as ObsPy's ``classic_sta_lta`` ->
``trigger_onset`` -> ``aic_simple``):

1. **Characteristic functions** (:mod:`acoustics.characteristic`): the causal
   Butterworth high-pass (order 4, default 1 kHz: removes DC, mains hum - >= 40 dB down
   at 300 Hz - and rumble; a causal filter cannot respond before its input, so the onset
   stays where it is) and its energy per hop of 0.25 ms
   (:func:`~acoustics.characteristic.highpass_energy`); the local noise floor, the 2 %
   quantile of 16 ms frame powers over 1 s, at least ``floor_min`` times the loudest of
   those frames (:func:`~acoustics.characteristic.noise_floor`: relative, so the result
   does not depend on the level); inside loud sound, the power of the error of an AR(4)
   linear predictor refitted every ~4 ms on the 2 ms before, the better of the current
   and the previous fit (:func:`~acoustics.characteristic.prediction_error_power`; the
   linear prediction itself: :mod:`acoustics.linear_prediction`).
2. **Triggers** (:mod:`acoustics.trigger`): the energy of a short *forward* window
   (0.5 ms) against a reference plus the floor. Out of quiet (the 1 ms before is within
   20 dB of the floor) the reference is that 1 ms; while busy it is the loudest 1 ms of
   the last 20 ms, so vowels (pitch pulses), machines and ring-downs do not trigger. An
   impact triggers when forward/(reference + floor) >= ``ratio_min`` and forward/floor
   >= ``snr_min`` (:func:`~acoustics.trigger.energy_trigger`). *Inside the ring-down* of
   an impact found this way (up to ``tail_s`` after it, while the tail decays:
   :func:`~acoustics.trigger.gate_tail`) the same test on the prediction error
   (:func:`~acoustics.trigger.residual_trigger`): a ring-down is predictable, a new
   onset is not, even when its waveform cancels the tail's power. Candidates closer than
   ``min_interval_s`` are reduced to the strongest
   (:func:`~acoustics.trigger.suppress_close`: a weak precursor does not shadow the
   onset); after detection, detections 26 dB below a neighbour are clutter
   (:func:`weak_mask`).
3. **Change point**, sample level (:mod:`acoustics.changepoint`): the AIC change point
   (Maeda 1985, :func:`~acoustics.changepoint.aic_pick`) of the high-passed signal from
   the back window before the trigger to the forward window after it (inside a tail:
   the sample before the predictor's error spike).
4. **Sub-sample refinement** (:mod:`acoustics.refine`), by the method chosen:

   ``"aic"`` (precise, default)
       The previous impact's ring-down removed by a linear predictor (AR(16) on the 3 ms
       before), the first half-wave of the new impact fitted by the onset model
       ``r(t) = H(t - t0) [c1 (t - t0) + c2 (t - t0)^2]`` with ``t0`` continuous:
       ``tau_s = t0``, the *arrival* of the wave, independent of the amplitude in the
       noise-free limit (:func:`~acoustics.refine.refine_onsets`).
   ``"threshold"`` (fast)
       The first crossing of half the height of the first extremum, linearly
       interpolated. Also amplitude-invariant, but its reference point is half a rise
       later than the arrival, and it is disturbed by a preceding ring-down.
   ``"xcorr"`` (relative)
       "aic" first; then each clean impact is re-timed against one template impact (the
       first clean one with SNR >= 40 dB) by the sub-sample maximum of the
       cross-correlation of its first millisecond (:func:`~acoustics.refine.xcorr_delay`,
       :meth:`BlockDetector._xcorr`). Best at low SNR when all impacts have the same
       waveform.

   The amplitude is the peak of the high-passed signal from the onset to
   ``amplitude_window_s`` (2 ms) later or to the next onset
   (:func:`~acoustics.refine.peak_amplitude`).

Timing uncertainty ``tau_err_s`` of the detector table: the *noise* part only. For "aic"
the least-squares standard error of ``t0`` from the Jacobian of the onset model, with the
noise level of the 3 ms before the onset (the prediction-error RMS where a tail was
removed) or the fit's residual variance RSS/(N - 3) if that is larger (capped at the fit
window, flag ``pick_failed``, where the fit has fewer samples on the rise than
parameters); for "threshold": noise RMS / slope at the crossing; for "xcorr": the
Cramer-Rao bound of a delay with the noise plus the waveform mismatch to the template.
The error ``bouncelab analyse`` reports adds the onset-shape part, measured per pick by
re-picking sub-sample-shifted copies (:mod:`acoustics.uncertainty`, not for "xcorr").
All are checked against hand-built signals in ``tests/test_onset.py``; each stage
against a naive reference in ``tests/test_stages.py``.

The stage functions and their private kernels are re-exported here under their old
names (``acoustics.onset.highpass``, ``acoustics.onset._refine_kernel``, ...) for the
modules that import them from this one.

References
----------
Seed paper Sec. 1 and Sec. 2.1 (impact times from the sound of the bouncing ball; errors
of a few microseconds on tau are visible on 1 - eps).
H. Maeda, "A method for reading and checking phase times in auto-processing system of
seismic wave data", Zisin 38 (1985) 365-379 (AIC picker without AR fitting).
J. Makhoul, "Linear prediction: a tutorial review", Proc. IEEE 63 (1975) 561-580.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import pandas as pd

from acoustics.changepoint import _aic_kernel, _fit_rss, aic_pick  # noqa: F401 (re-exported)
from acoustics.characteristic import (  # noqa: F401 (re-exported)
    FRAME_HOPS,
    _butter_sos,
    _highpass_sos,
    _hp_energy_kernel,
    highpass,
    highpass_energy,
    noise_floor,
    prediction_error_power,
)
from acoustics.linear_prediction import (  # noqa: F401 (re-exported)
    _autocorr4,
    _hop_error,
    _hop_error4,
    _levinson,
)
from acoustics.refine import (  # noqa: F401 (re-exported)
    PRE_RING,
    _peak_kernel,
    _refine_kernel,
    _xcorr_kernel,
    peak_amplitude,
    refine_onsets,
    xcorr_delay,
)
from acoustics.trigger import (  # noqa: F401 (re-exported)
    _spike_at,
    _trigger_kernel,
    energy_trigger,
    gate_tail,
    residual_trigger,
    suppress_close,
)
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
MEDIAN_FRAMES = 128  # choose_highpass: the background spectrum is the median of 128 frames
# spread over the probe, the impacts' from at most 128 onset frames spread over it
SEEN_SHARE = 0.5  # ... or when half of its onset frames are seen above the default (their
# excess there above the background's power there; noise alone: 0.72 of it, the positive
# part of its scatter about the median). Measured: 0.58-1.0 of the onset frames on the 17
# stress files with < 10 % of the excess above 1 kHz, all found as well or better at 1 kHz;
# 0-0.32 for 80-200 Hz rings with a smooth 2 ms rise at 25-50 dB, which 1 kHz misses


@dataclass(frozen=True)
class DetectorSettings:
    """Tuned defaults of the detector, each with its physical meaning (all SI)."""

    highpass_Hz: float = 1000.0  # removes DC, hum (50/60 Hz + harmonics), rumble; order 4
    adaptive_highpass: bool = True  # lower it for impacts not heard above it (choose_highpass)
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
    double_contacts: bool = False  # test every impact for a second contact (acoustics.double)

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


# --------------------------------------------------------------------------- driver


_FRAME_HOPS = FRAME_HOPS  # hops per noise-floor frame (16 ms at the default hop)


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
        # stage 1: characteristic functions (high-passed energy per hop, noise floor)
        y, e_hop, peak, n_top = highpass_energy(
            x, fs_Hz=self.fs_Hz, hop=hop, cutoff_Hz=self.st.highpass_Hz, sos=self.sos
        )
        floor_hop = noise_floor(
            e_hop,
            hop=hop,
            n_frames=g["nfr"],
            quantile=self.st.floor_quantile,
            floor_min=self.st.floor_min,
            frame_hops=_FRAME_HOPS,
        )
        lo_h = -(-(core_lo - start) // hop)
        hi_h = -(-(core_hi - start) // hop)
        min_gap = max(1, int(round(self.st.min_interval_s * self.fs_Hz / hop)))
        # stage 2: triggers (energy; prediction error inside ring-downs)
        cand, ratio, power = energy_trigger(
            e_hop,
            floor_hop,
            n_forward=g["nf"],
            n_back=g["nb"],
            n_recent=g["nr"],
            ratio_min=self.st.ratio_min,
            snr_min=self.st.snr_min,
            busy_ratio=self.st.busy_ratio,
        )
        src = np.full(cand.size, -1, dtype=np.int64)  # -1: energy trigger (AIC pick)
        if self.st.tail_trigger:
            res, spike, spike_v = prediction_error_power(
                y,
                e_hop,
                floor_hop,
                hop=hop,
                n_back=g["nb"],
                update_hops=g["upd"],
                window=g["win"],
                order=TAIL_TRIGGER_ORDER,
                busy_ratio=self.st.busy_ratio,
            )
            rc, rr, rw = residual_trigger(
                res,
                spike,
                spike_v,
                floor_hop,
                n_forward=g["nfr_res"],
                n_back=g["nb"],
                ratio_min=self.st.tail_ratio_min,
                snr_min=self.st.snr_min,
            )
            # only inside the ring-down of an impact found by the energy trigger (within
            # tail_s after it): voiced speech and tonal machinery have a spiky prediction
            # error too (glottal pulses), but no impulsive onset before it
            cs = np.concatenate([[0.0], np.cumsum(e_hop)])
            if rc.size and cand.size:
                rp = (cs[np.minimum(rc + g["nf"], nh)] - cs[rc]) / g["nf"]
                rb = (cs[rc] - cs[np.maximum(rc - g["nb"], 0)]) / g["nb"]
                rc, rr, rw = gate_tail(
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
        keep = suppress_close(cand, power, min_gap=min_gap)
        keep &= (cand >= lo_h) & (cand < hi_h)
        trig, ratio, src = cand[keep], ratio[keep], src[keep]
        if trig.size == 0:
            return _empty_table()
        # stage 3: sample-level AIC pick around each trigger (back .. forward window)
        ons = np.empty(trig.size, dtype=np.int64)
        prev = np.empty(trig.size, dtype=np.int64)
        _sample_picks(
            y, np.asarray(trig, dtype=np.int64), np.asarray(src, dtype=np.int64),
            int(g["nb"]), int(g["nf"]), hop, int(self._last_onset - start), ons, prev,
        )  # fmt: skip
        if self.clip_level is None:
            # a flat top: >= 3 samples within 0.1 % of the peak value
            clip = 0.999 * peak if n_top >= 3 else 0.0
        else:
            clip = float(self.clip_level)
        floor_s = floor_hop[np.clip(ons // hop, 0, max(nh - 1, 0))] / hop if nh else np.zeros(0)
        self.clip_seen = max(self.clip_seen, clip)
        # stage 4: sub-sample refinement and amplitude
        t, err, amp0, flag = self.pick(y, x, ons, prev, floor_s, clip)
        self._last_onset = int(ons[-1]) + start
        # amplitude: peak |y| from the onset to 2 ms later or to the next onset
        na = int(round(self.st.amplitude_window_s * self.fs_Hz))
        amp, clipped = peak_amplitude(y, ons, n_samples=na, x=x, clip_level=clip)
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

    def pick(self, y, x, ons, prev, floor_s, clip, pre_ring=None):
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
        pre_ring : float, optional
            The picker's first-lobe share (:func:`acoustics.refine.refine_onsets`;
            default :data:`acoustics.refine.PRE_RING`).

        Returns
        -------
        t, err, amp0, flag : ndarray
            Onset (samples into ``y``), its 1-sigma error (samples), the onset amplitude
            and the flag bits (1 clipped, 2 tail removed, 4 pick failed).
        """
        return refine_onsets(
            y,
            ons,
            fs_Hz=self.fs_Hz,
            noise_power=floor_s,
            x=x,
            prev=prev,
            clip_level=clip,
            method="threshold" if self.method == "threshold" else "aic",
            fit_window_s=self.st.fwd_s,
            lpc_order=self.st.lpc_order,
            lpc_window_s=self.st.lpc_window_s,
            pre_ring=PRE_RING if pre_ring is None else pre_ring,
        )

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
        lag, lerr = xcorr_delay(y, tmpl, starts, noise_power=floor_s, half=half)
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


@numba.njit(cache=True)
def _sample_picks(y, trig, src, nb, nf, hop, last, ons, prev):
    """Stage 3 of :meth:`BlockDetector.process`: per trigger hop ``trig[j]`` the AIC pick
    (:func:`acoustics.changepoint.aic_pick`) from the back window to the forward window,
    after the previous pick + 4; inside a ring-down (``src[j] >= 0``) the sample before
    the predictor's error spike. ``prev[j]``: the pick before (``last`` for the first)."""
    n = y.shape[0]
    for j in range(trig.shape[0]):
        k = trig[j]
        lo = max((k - nb) * hop, 0, last + 4)
        hi = min((k + nf) * hop, n)
        if src[j] >= 0:  # inside a ring-down: the prediction error spikes at the onset
            ons[j] = max(src[j] - 1, lo)
        else:
            ons[j] = _aic_kernel(y, lo, hi) if hi - lo > 8 else k * hop
        prev[j] = last
        last = ons[j]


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
    **detector_opts
        Fields of :class:`DetectorSettings` (instead of ``settings``).

    Returns
    -------
    DataFrame
        One row per impact, in time order: ``tau_s`` (onset time, s, from the first
        sample), ``tau_err_s`` (noise part of the 1-sigma timing error, s; the
        reported error adds the onset-shape part: :mod:`acoustics.uncertainty`),
        ``amplitude`` (peak of the high-passed signal from the onset to
        ``amplitude_window_s`` = 2 ms later or to the next onset, whichever comes first;
        file full scale), ``snr_dB`` (amplitude^2 over the local noise power),
        ``onset_amplitude`` (largest residual in the refinement's window),
        ``trigger_ratio``, ``clipped``, ``tail_removed``, ``pick_failed``,
        ``xcorr_skipped`` (method "xcorr": not re-timed, shifted by the median offset).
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

    Examples
    --------
    Three clicks (3 kHz, 4 ms ring-down) in weak noise, 0.2 s apart:

    >>> import numpy as np
    >>> fs = 48000.0
    >>> t = np.arange(int(0.8 * fs)) / fs
    >>> x = 1e-4 * np.random.default_rng(0).normal(size=t.size)
    >>> for t0 in (0.1, 0.3, 0.5):
    ...     u = np.clip(t - t0, 0.0, None)
    ...     x += np.where(t > t0, np.exp(-u / 4e-3) * np.sin(2 * np.pi * 3000 * u), 0.0)
    >>> imp = detect_impacts(x, fs_Hz=fs)
    >>> np.round(imp["tau_s"].to_numpy(), 4).tolist()
    [0.1, 0.3, 0.5]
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
    median spectrum of 128 frames spread evenly over ``x`` (the stationary background:
    noise, hum, rumble; and at most 128 onset frames, spread evenly) is the
    impacts' excess spectrum. If at least 10 % of the excess lies above ``default_Hz``
    the default is kept (the impacts ring high: a 1 kHz high-pass removes only hum and
    rumble); so it is if at least half of the onset frames have more excess power above
    ``default_Hz`` than the background has there (a sharp onset is broadband: the
    detector sees it at the default even when the impact rings at 100 Hz). Otherwise (a
    basketball on a floor rings at ~100 Hz, with a smooth rise) the cutoff is half the
    frequency below which 10 % of the excess lies, at least 20 Hz. A ``x`` with NaN or
    infinite samples keeps the default (the detector then names the bad samples).

    Examples
    --------
    A 120 Hz ring with a smooth 2 ms rise every 0.25 s, 40 dB above the noise, and the
    same ring starting with a jump (phase pi/2: broadband):

    >>> import numpy as np
    >>> fs = 48000.0
    >>> t = np.arange(int(2.0 * fs)) / fs
    >>> def drop(phase, rise_s):
    ...     x = 1e-2 * np.random.default_rng(0).normal(size=t.size)
    ...     for t0 in np.arange(0.1, 1.9, 0.25):
    ...         u = np.clip(t - t0, 0.0, None)
    ...         env = np.exp(-u / 0.03) * (1 - np.exp(-u / rise_s) if rise_s else 1.0)
    ...         x += np.where(t > t0, env * np.sin(2 * np.pi * 120 * u + phase), 0.0)
    ...     return x
    >>> choose_highpass(drop(0.0, 2e-3), fs_Hz=fs) < 100.0
    True
    >>> choose_highpass(drop(np.pi / 2, 0.0), fs_Hz=fs)
    1000.0
    """
    x = np.asarray(x, dtype=np.float64)
    if not np.isfinite(x).all():
        return float(default_Hz)  # the detector names the bad samples; nothing to choose
    nfft = 1 << int(np.ceil(np.log2(max(0.02 * fs_Hz, 16))))
    hop = nfft // 2
    nfr = (x.size - nfft) // hop + 1
    if nfr < 8:
        return float(default_Hz)
    # frame powers (mean removed) from the sums over half-frames: no spectrum of every frame
    blk = x[: (nfr + 1) * hop].reshape(nfr + 1, hop)
    b1 = blk.sum(axis=1)
    b2 = np.einsum("ij,ij->i", blk, blk)
    s1 = b1[:-1] + b1[1:]
    p = b2[:-1] + b2[1:] - s1 * s1 / nfft
    rise = np.zeros(nfr, dtype=bool)
    rise[2:] = (p[2:] > 4 * p[:-2]) & (p[2:] > 4 * np.median(p))
    if rise.sum() < 2:
        return float(default_Hz)
    # spectra of at most MEDIAN_FRAMES onset frames and as many evenly spread frames,
    # whose median is the stationary background's spectrum
    frames = np.lib.stride_tricks.sliding_window_view(x, nfft)[::hop][:nfr]
    win = np.hanning(nfft)

    def spectra(k):
        fr = frames[k]
        return np.abs(np.fft.rfft((fr - fr.mean(axis=1, keepdims=True)) * win, axis=1)) ** 2

    f = np.fft.rfftfreq(nfft, 1 / fs_Hz)
    sub = np.unique(np.linspace(0, nfr - 1, min(nfr, MEDIAN_FRAMES)).astype(np.int64))
    med = np.median(spectra(sub), axis=0)
    on = np.flatnonzero(rise)
    on = on[np.unique(np.linspace(0, on.size - 1, min(on.size, MEDIAN_FRAMES)).astype(np.int64))]
    above = np.maximum(spectra(on) - med, 0.0)
    exc = above.sum(axis=0)
    tot = exc.sum()
    hi = f >= default_Hz
    if not tot > 0 or exc[hi].sum() >= HIGH_SHARE * tot:
        return float(default_Hz)
    # an onset frame is *seen* above the default when its excess there exceeds the
    # background's power there: impacts with a sharp onset are detected at the default
    # even if most of their energy rings low (a step onset is broadband)
    seen = above[:, hi].sum(axis=1) > med[hi].sum()
    if seen.mean() >= SEEN_SHARE:
        return float(default_Hz)
    f10 = f[np.searchsorted(np.cumsum(exc) / tot, 0.1)]
    return float(np.clip(0.5 * f10, 20.0, default_Hz))
