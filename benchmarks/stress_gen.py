"""An independent stress generator of bouncing-ball recordings with exact ground truth.

Written for the detection benchmark of issue 9. It shares no code and no signal model
with :mod:`acoustics.synth` / :mod:`acoustics.plate` (the detector was developed on that
synthesiser): the drop physics, the impact sound and every nuisance are written here.

One recording (:func:`make_stress_recording`) is drawn from a seed; its structure is
random:

Drops (1-3 per file, a "robot" that drops the ball again)
    Drag-free flights, ``g = 9.81 m/s^2``. The COR law is
    ``eps(V) = 1 - delta V^eta`` (``eta`` in 0.2-0.6, ``delta`` from the COR at the
    first impact, 0.8-0.95) plus Gaussian scatter (sigma 0.003-0.02), capped to
    0.3-0.98. A drop starts at the impact speed ``V1`` and continues until the next
    flight would be shorter than ``dt_end`` (5-15 ms). The flight after impact ``i`` is
    ``2 eps_i V_i / g`` and ``V_{i+1} = eps_i V_i``: Eq. (2) of the seed paper is exact.
Impact sound
    1-8 modes (frequencies log-uniform 100 Hz - min(15 kHz, 0.45 fs); in 20 % of the files
    a "basketball on a floor": 1-3 modes at 80-300 Hz), each a damped sinusoid with a 1/e
    decay time of 0.1-3 times the drop's last flight (at least 0.3 ms and 2 periods), so
    the ring-down outlasts the flights late in a drop. Onset shape per file: "step"
    (the struck mode starts with a jump, phase pi/4-3pi/4) or "hertz" (the mode is driven
    by a half-sine force of contact time ``Tc`` = 0.05-0.5 ms at the first impact,
    growing as ``V^(-1/5)`` (Hertz), convolved analytically with the damped sinusoid).
    The impact amplitude scales as ``V^a`` (``a`` 1-1.5), with the drop's first speed
    chosen so that the amplitude falls by ``fall_dB`` = 30-40 dB over a drop; every impact
    gets a small random change of its mode mix (0.2 in log amplitude) and level (1 dB).
Double contacts
    In 30 % of the files, each impact with probability 0.5 has a second contact 0.5-3 ms
    after the first, 0.1-0.5 times as strong. The true ``tau_s`` is the FIRST contact
    (``double`` is True in the truth table).
Nuisances
    White or pink noise; ``noise_dB`` (15-50) is the peak SNR against the noise alone of an
    impact halfway (in dB) between the file's loudest and quietest (peaks of the rendered
    first millisecond), so the loudest impacts lie about ``fall_dB/2`` above it and the
    last ones as far below. Mains hum (60 % of the
    files) at 50 or 60 Hz with 1-6 harmonics, -10 to +20 dB relative to the noise RMS.
    Distractors (0-10 per file, never within 3 ms of an impact onset): clicks (0.05-0.2 ms
    pulse), short broadband bursts (2-20 ms) and a speech-like chirp (harmonic tone,
    fundamental gliding in 100-250 Hz, 100-300 ms), -30 to 0 dB relative to the loudest
    impact. Room reverberation (50 %): the impact and distractor sounds are convolved with
    ``delta + exponentially decaying noise`` (pre-delay 1-5 ms, RT60 0.1-0.6 s,
    direct-to-reverberant ratio 0-15 dB). Clipping (25 %): hard clipping at 0.3-0.9 of the
    loudest impact's peak.
Format
    Sample rate 8 kHz (8-bit unsigned PCM, WAV), 44.1, 48, 96 or 192 kHz (16/24-bit PCM as
    WAV or FLAC, or 32-bit float WAV). Float files carry an arbitrary level: the largest
    sample is ``level`` (1e-6-1, log-uniform; a float WAV in volts is not normalised);
    integer files peak at -30..-1 dBFS (8-bit: -6..-1 dBFS; a clipped file clips at full
    scale) and are quantised with +-1 LSB triangular dither (an ADC's own noise). 15 % of
    the files are stereo: channel 1 holds the same sounds 0.1-0.5 times as strong with its
    own noise; the truth refers to channel 0.

The sound of every impact is evaluated analytically at the sample times ``n / fs - tau``
(no rounding of ``tau``): samples before ``tau`` hold no part of the impact, and ``x`` holds
exactly the values a reader of the written file gets back (the quantisation is applied in
memory).

Truth table (:attr:`StressRecording.truth`, one row per impact, sorted by time)
    ``drop`` (from 0), ``i`` (impact number in its drop, from 1), ``tau_s`` (onset of the
    first contact), ``dtau_s``, ``V_mps`` and ``eps`` (Eq. (2) on the true times:
    ``V_i = (g/2)(tau_i - tau_{i-1})``, ``eps_i = (tau_{i+1} - tau_i)/(tau_i - tau_{i-1})``;
    NaN for the first impact of a drop, eps also for the last), ``V_true_mps`` (the
    impact speed, also of the first impact), ``amplitude`` (peak of the impact's own
    direct sound, first contact, in the first 1 ms, in file units, before clipping),
    ``local_snr_dB``, ``double`` (bool), ``double_dt_s`` (NaN if single), ``clipped``
    (the recording is clipped within 1 ms after the onset).

``local_snr_dB`` = ``20 log10(amplitude / b)`` where ``b`` is the RMS of the recorded
channel-0 samples ``x`` in the 5 ms before the onset (``tau - 5 ms <= t_n < tau``). Since
nothing of the impact is in ``x`` before ``tau``, ``b`` is the RMS of everything else there:
noise, hum, quantisation, ring-downs and reverberation of the previous impacts and any
distractor. Computed from the rendered components, not estimated from the mixture.

Distractor table (:attr:`StressRecording.distractors`)
    ``kind`` ("click", "burst", "chirp"), ``t_s`` (onset), ``duration_s``, ``peak`` (file
    units, dry), ``in_drop`` (between the first and last impact of a drop).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import soundfile as sf
from scipy import signal as sps

__all__ = [
    "StressRecording",
    "make_stress_recording",
    "write_stress_set",
    "read_stress_file",
    "describe",
    "SNR_WINDOW_S",
    "PEAK_WINDOW_S",
]

G_MPS2 = 9.81
SNR_WINDOW_S = 5e-3  # background window before an onset for local_snr_dB
PEAK_WINDOW_S = 1e-3  # peak window after an onset for amplitude / local_snr_dB
MAX_IMPACTS_PER_DROP = 400  # safety bound (the COR law cap keeps drops finite)
RENDER_FLOOR = 1e-4  # a mode is rendered until it decays below this fraction of the noise RMS
EPS_CAP = (0.3, 0.98)  # COR after scatter: a bouncing ball's eps stays below ~0.98
SUBTYPE_BITS = {"PCM_U8": 8, "PCM_16": 16, "PCM_24": 24}

TRUTH_COLUMNS = [
    "drop",
    "i",
    "tau_s",
    "dtau_s",
    "V_mps",
    "eps",
    "V_true_mps",
    "amplitude",
    "local_snr_dB",
    "double",
    "double_dt_s",
    "clipped",
]
DISTRACTOR_COLUMNS = ["kind", "t_s", "duration_s", "peak", "in_drop"]


@dataclass
class StressRecording:
    """One generated recording and its ground truth.

    Attributes
    ----------
    x : ndarray, shape (n,) or (n, 2)
        Samples, float64, exactly as read back from the written file.
    fs_Hz : float
        Sample rate, Hz.
    truth : DataFrame
        One row per impact (columns in the module docstring).
    distractors : DataFrame
        One row per distractor transient.
    params : dict
        Every drawn parameter (JSON-serialisable).
    """

    x: np.ndarray
    fs_Hz: float
    truth: pd.DataFrame
    distractors: pd.DataFrame
    params: dict = field(default_factory=dict)


class _Draw:
    """Draw parameters from ``rng``; an override replaces the value (the draw is still made,
    so the other parameters stay the same as without the override)."""

    def __init__(self, rng: np.random.Generator, overrides: dict):
        self.rng = rng
        self.over = dict(overrides)
        self.used: set = set()
        self.p: dict = {}

    def __call__(self, name, fn):
        v = fn(self.rng)
        if name in self.over:
            v = self.over[name]
            self.used.add(name)
        self.p[name] = v
        return v

    def check(self):
        bad = sorted(set(self.over) - self.used)
        if bad:
            raise ValueError(f"unknown stress_gen override(s) {bad}; known: {sorted(self.p)}")


def _loguniform(lo, hi):
    return lambda r: float(np.exp(r.uniform(np.log(lo), np.log(hi))))


def _uniform(lo, hi):
    return lambda r: float(r.uniform(lo, hi))


def _drop_flights(
    V1: float, delta: float, eta: float, sigma: float, dt_end: float, rng
) -> tuple[np.ndarray, np.ndarray]:
    """Impact times (from 0) and impact speeds of one drop with eps(V) = 1 - delta V^eta."""
    taus = [0.0]
    V = [V1]
    while len(taus) < MAX_IMPACTS_PER_DROP:
        v = V[-1]
        e = 1.0 - delta * v**eta + sigma * rng.standard_normal()
        e = min(max(e, EPS_CAP[0]), EPS_CAP[1])
        dt = 2.0 * e * v / G_MPS2
        if dt < dt_end:
            break
        taus.append(taus[-1] + dt)
        V.append(e * v)
    return np.array(taus), np.array(V)


def _mode_response(u: np.ndarray, f_Hz, T_s, amp, phase, Tc_s, n_keep) -> np.ndarray:
    """Sum of modes at times ``u`` (s, >= 0, increasing) after the onset; shape (len(u),).

    ``Tc_s`` None: step-like onset ``Im[c exp(s u)]`` with ``c = amp exp(i phase)`` and
    ``s = -1/T + 2 pi i f``. Otherwise the response to the half-sine force
    ``sin(pi t / Tc)`` on ``0 <= t <= Tc``, in closed form:
    ``y(u) = Im[c exp(s u) I(min(u, Tc))] / (2 Tc / pi)`` with
    ``I(m) = int_0^m sin(pi t / Tc) exp(-s t) dt`` (``2 Tc / pi`` is the force impulse, so a
    contact much shorter than a period gives the step-like amplitude ``amp``). Mode ``k``
    is evaluated on its first ``n_keep[k]`` samples only (later it is below the render
    floor).
    """
    s = -1.0 / T_s + 2j * np.pi * f_Hz  # (m,)
    c = amp * np.exp(1j * phase)
    out = np.zeros(u.size)
    for k in range(s.size):
        uk = u[: n_keep[k]]
        z = c[k] * np.exp(s[k] * uk)
        if Tc_s is not None:
            a = np.pi / Tc_s
            p, q = 1j * a - s[k], -1j * a - s[k]
            nc = int(np.searchsorted(uk, Tc_s))  # samples inside the contact
            m = np.append(uk[:nc], Tc_s)
            integ = ((np.exp(p * m) - 1) / p - (np.exp(q * m) - 1) / q) / 2j
            integ /= 2.0 / a
            z[:nc] *= integ[:nc]
            z[nc:] *= integ[-1]  # after the contact the integral is constant
        out[: uk.size] += z.imag
    return out


def _pink(rng, n: int) -> np.ndarray:
    """Pink (1/f) noise, unit RMS: white noise through J. O. Smith's 3-pole 1/f filter."""
    b = [0.049922035, -0.095993537, 0.050612699, -0.004408786]
    a = [1.0, -2.494956002, 2.017265875, -0.522189400]
    w = rng.standard_normal(n + 4000)
    y = sps.lfilter(b, a, w)[4000:]
    return y / np.sqrt(np.mean(y**2))


def _click(u, dur):
    """A short broadband pulse: one cycle of a raised sine, ``dur`` long."""
    return np.where(u < dur, np.sin(2 * np.pi * u / dur) * np.sin(np.pi * u / dur), 0.0)


def _burst(rng, u, dur):
    env = np.exp(-u / (dur / 4)) * (u < dur)
    return rng.standard_normal(u.size) * env


def _chirp(rng, u, dur, fs):
    f0a, f0b = rng.uniform(100, 250, 2)
    f0 = f0a + (f0b - f0a) * u / dur
    ph = 2 * np.pi * np.cumsum(f0) / fs
    y = np.zeros(u.size)
    for h in range(1, 12):
        if h * max(f0a, f0b) > 0.45 * fs:
            break
        # formant-like weights around 500 Hz and 1.5 kHz
        fh = h * 0.5 * (f0a + f0b)
        w = np.exp(-(((fh - 500) / 300) ** 2)) + 0.5 * np.exp(-(((fh - 1500) / 500) ** 2)) + 0.05
        y += w * np.sin(h * ph + rng.uniform(0, 2 * np.pi))
    env = np.sin(np.pi * np.clip(u / dur, 0, 1)) ** 2
    return y * env / max(np.abs(y * env).max(), 1e-300)


def _quantise(x: np.ndarray, subtype: str, rng: np.random.Generator) -> np.ndarray:
    """Values a reader of the file gets back (libsndfile reads integer PCM as q / 2^(bits-1))."""
    if subtype == "FLOAT":
        return x.astype(np.float32).astype(np.float64)  # a float WAV stores float32
    if subtype not in SUBTYPE_BITS:
        return x
    full = 2.0 ** (SUBTYPE_BITS[subtype] - 1)
    # TPDF dither of +-1 LSB, as an ADC's own noise: no digital silence below one LSB
    d = rng.random(x.shape) - rng.random(x.shape)
    return np.clip(np.round(x * full + d), -full, full - 1) / full


def make_stress_recording(seed: int, **overrides) -> StressRecording:
    """Draw one stress recording from ``seed``.

    Parameters
    ----------
    seed : int
        Seed of ``numpy.random.default_rng``; the recording is a deterministic function of
        it (and of the overrides).
    **overrides
        Replace drawn parameters by name (the keys of the returned ``params`` that are
        drawn: ``fs_Hz``, ``subtype``, ``container``, ``n_channels``, ``n_drops``,
        ``basketball``, ``n_modes``, ``onset_shape``, ``Tc0_s``, ``fall_dB``, ``amp_exp``,
        ``dt_end_s``, ``eps1``, ``eta``, ``eps_sigma``, ``noise_kind``, ``noise_dB``,
        ``hum``, ``hum_Hz``, ``hum_dB``, ``n_distractors``, ``double_prob``, ``reverb``,
        ``clip``, ``clip_frac``, ``level``, ``peak_dBFS``, ...). Every other draw is made
        as without the override, so e.g. ``level=`` changes nothing but the scale.

    Returns
    -------
    StressRecording

    Examples
    --------
    >>> rec = make_stress_recording(3, fs_Hz=8000, n_drops=1)
    >>> rec.fs_Hz, rec.truth["tau_s"].is_monotonic_increasing
    (8000.0, True)
    """
    rng = np.random.default_rng(seed)
    d = _Draw(rng, overrides)
    fs = float(d("fs_Hz", lambda r: float(r.choice([8000, 44100, 48000, 96000, 192000]))))
    subtype = d(
        "subtype",
        lambda r: "PCM_U8" if fs == 8000 else str(r.choice(["PCM_16", "PCM_24", "FLOAT"])),
    )
    if fs != 8000 and subtype == "PCM_U8":
        raise ValueError("subtype PCM_U8 is only used at fs_Hz=8000")
    d(
        "container",
        lambda r: "WAV" if subtype in ("FLOAT", "PCM_U8") else str(r.choice(["WAV", "FLAC"])),
    )
    n_ch = int(d("n_channels", lambda r: 2 if r.random() < 0.15 else 1))
    n_drops = int(d("n_drops", lambda r: int(r.integers(1, 4))))
    basket = bool(d("basketball", lambda r: bool(r.random() < 0.2)))
    n_modes = int(d("n_modes", lambda r: int(r.integers(1, 4 if basket else 9))))
    fmax = min(15000.0, 0.45 * fs)
    lo, hi = (80.0, 300.0) if basket else (100.0, fmax)
    f_modes = np.sort(
        np.asarray(
            d("mode_f_Hz", lambda r: list(np.exp(r.uniform(np.log(lo), np.log(hi), n_modes)))),
            float,
        )
    )
    dt_end = float(d("dt_end_s", _uniform(5e-3, 15e-3)))
    ring = np.asarray(
        d("ring_ratio", lambda r: list(np.exp(r.uniform(np.log(0.1), np.log(3.0), n_modes)))), float
    )
    T_modes = np.maximum.reduce([ring * dt_end, np.full(n_modes, 3e-4), 2.0 / f_modes])
    amp_modes = np.asarray(
        d("mode_amp", lambda r: list(10 ** (r.uniform(-20, 0, n_modes) / 20))), float
    )
    shape = d("onset_shape", lambda r: str(r.choice(["step", "hertz"])))
    Tc0 = float(d("Tc0_s", _loguniform(5e-5, 5e-4)))
    if shape == "step":
        ph_modes = np.asarray(
            d(
                "mode_phase",
                lambda r: list(
                    r.uniform(np.pi / 4, 3 * np.pi / 4, n_modes) * r.choice([-1, 1], n_modes)
                ),
            ),
            float,
        )
    else:
        ph_modes = np.asarray(
            d("mode_phase", lambda r: list(r.uniform(0, 2 * np.pi, n_modes))), float
        )
    fall_dB = float(d("fall_dB", _uniform(30.0, 40.0)))
    a_exp = float(d("amp_exp", _uniform(1.0, 1.5)))
    eps1 = float(d("eps1", _uniform(0.8, 0.95)))
    eta = float(d("eta", _uniform(0.2, 0.6)))
    sigma = float(d("eps_sigma", _loguniform(0.003, 0.02)))
    robot_jitter = float(d("robot_height_jitter", _uniform(0.0, 0.1)))
    noise_kind = d("noise_kind", lambda r: str(r.choice(["white", "pink"])))
    noise_dB = float(d("noise_dB", _uniform(15.0, 50.0)))
    hum = bool(d("hum", lambda r: bool(r.random() < 0.6)))
    hum_Hz = float(d("hum_Hz", lambda r: float(r.choice([50.0, 60.0]))))
    hum_dB = float(d("hum_dB", _uniform(-10.0, 20.0)))
    n_harm = int(d("hum_harmonics", lambda r: int(r.integers(1, 7))))
    n_dist = int(d("n_distractors", lambda r: int(r.integers(0, 11))))
    double_prob = float(d("double_prob", lambda r: 0.5 if r.random() < 0.3 else 0.0))
    reverb = bool(d("reverb", lambda r: bool(r.random() < 0.5)))
    rt60 = float(d("rt60_s", _uniform(0.1, 0.6)))
    drr_dB = float(d("drr_dB", _uniform(0.0, 15.0)))
    predelay = float(d("predelay_s", _uniform(1e-3, 5e-3)))
    clip = bool(d("clip", lambda r: bool(r.random() < 0.25)))
    clip_frac = float(d("clip_frac", _uniform(0.3, 0.9)))
    level = float(d("level", _loguniform(1e-6, 1.0)))
    peak_dBFS = float(
        d(
            "peak_dBFS",
            (lambda r: float(r.uniform(-6, -1))) if subtype == "PCM_U8" else _uniform(-30.0, -1.0),
        )
    )
    lead_s = float(d("lead_s", _uniform(0.2, 1.0)))
    gap_s = float(d("gap_s", _uniform(0.5, 2.0)))
    gain2 = float(d("gain_ch1", _uniform(0.1, 0.5)))
    max_duration_s = float(d("max_duration_s", lambda r: 90.0 if fs < 96000 else 40.0))

    # ---- drops: V1 so that the amplitude falls by fall_dB from first to last impact
    V_end = 0.5 * G_MPS2 * dt_end
    V1 = V_end * 10 ** (fall_dB / (20 * a_exp))
    delta = (1 - eps1) / V1**eta
    drops = []
    t = lead_s
    tail_s = max(0.3, 10 * T_modes.max())  # quiet after a drop's last impact
    for k in range(n_drops):
        v1 = V1 * (1 + robot_jitter * rng.uniform(-1, 1)) if k else V1
        taus, V = _drop_flights(v1, delta, eta, sigma, dt_end, rng)
        if k and t + taus[-1] + tail_s > max_duration_s:
            break  # bounded length: fewer drops
        drops.append((t + taus, V))
        t += taus[-1] + max(gap_s, tail_s)
    duration = drops[-1][0][-1] + tail_s
    n = int(np.ceil(duration * fs))
    tau = np.concatenate([dd[0] for dd in drops])
    Vt = np.concatenate([dd[1] for dd in drops])
    drop_id = np.concatenate([np.full(dd[0].size, k) for k, dd in enumerate(drops)])
    m = tau.size

    # ---- per-impact level, mode mix, double contact, contact time
    amp_i = (Vt / V1) ** a_exp * 10 ** (rng.normal(0, 1, m) / 20)
    mix = np.exp(0.2 * rng.standard_normal((m, n_modes)))
    is_double = rng.random(m) < double_prob
    ddt = np.where(is_double, rng.uniform(0.5e-3, 3e-3, m), np.nan)
    damp = rng.uniform(0.1, 0.5, m)
    Tc = Tc0 * (Vt / V1) ** (-0.2) if shape == "hertz" else np.full(m, np.nan)

    # ---- render the dry impact sound (unit scale: mode amplitudes ~ 1 at the first impact)
    n_pk = max(1, int(round(PEAK_WINDOW_S * fs)))

    def contact(j, c, n_keep):
        """Samples i0.. of contact c (0 first, 1 double) of impact j, modes cut at n_keep."""
        t0, g = (tau[j], 1.0) if c == 0 else (tau[j] + ddt[j], damp[j])
        i0 = int(np.ceil(t0 * fs))
        i1 = min(n, i0 + int(n_keep.max()))
        u = (np.arange(i0, i1) - t0 * fs) / fs
        u = np.maximum(u, 0.0)  # rounding may give -1e-17 at u = 0
        tc = None if shape == "step" else float(Tc[j])
        A = amp_i[j] * amp_modes * mix[j]
        return i0, _mode_response(u, f_modes, T_modes, g * A, ph_modes, tc, n_keep)

    # pass 1: each impact's peak in its first 1 ms sets the noise level (noise_dB is the
    # peak SNR of an impact halfway in dB between the loudest and the quietest)
    first_ms = np.full(n_modes, n_pk)
    peak_own = np.array([np.abs(contact(j, 0, first_ms)[1]).max() for j in range(m)])
    noise_unit = 10 ** (-noise_dB / 20) * np.sqrt(peak_own.max() * max(peak_own.min(), 1e-300))
    # pass 2: the whole sound, each mode until it is below RENDER_FLOOR * noise
    src = np.zeros(n)
    for j in range(m):
        A = amp_i[j] * amp_modes * mix[j]
        L_k = T_modes * np.log(np.maximum(A, 1e-300) / (RENDER_FLOOR * max(noise_unit, 1e-9)))
        n_keep = np.maximum(np.ceil(np.maximum(L_k, 0) * fs).astype(int), 2 * n_pk)
        for c in (0, 1) if is_double[j] else (0,):
            i0, y = contact(j, c, n_keep)
            src[i0 : i0 + y.size] += y

    # ---- distractors (dry), never within 3 ms of an impact onset
    top = peak_own.max()
    rows = []
    kinds = ["click", "burst", "chirp"]
    for _ in range(n_dist):
        kind = kinds[int(rng.choice(3, p=[0.45, 0.35, 0.2]))]
        for _try in range(50):
            td = rng.uniform(0.1, duration - 0.1)
            if m == 0 or np.min(np.abs(tau - td)) > 3e-3:
                break
        dur = {
            "click": rng.uniform(5e-5, 2e-4),
            "burst": rng.uniform(2e-3, 2e-2),
            "chirp": rng.uniform(0.1, 0.3),
        }[kind]
        pk = top * 10 ** (rng.uniform(-30, 0 if kind != "chirp" else -6) / 20)
        i0 = int(np.ceil(td * fs))
        i1 = min(n, int(np.ceil((td + dur) * fs)) + 1)
        u = np.arange(i0, i1) / fs - td
        u = np.maximum(u, 0.0)
        if kind == "click":
            y = _click(u, max(dur, 2.0 / fs))
        elif kind == "burst":
            y = _burst(rng, u, dur)
        else:
            y = _chirp(rng, u, dur, fs)
        mx = np.abs(y).max() if y.size else 0.0
        if mx > 0:
            src[i0:i1] += pk * y / mx
        in_drop = any(dd[0][0] < td < dd[0][-1] for dd in drops)
        rows.append((kind, float(td), float(dur), float(pk), bool(in_drop)))
    dist = pd.DataFrame(rows, columns=DISTRACTOR_COLUMNS).sort_values("t_s", ignore_index=True)

    # ---- room reverberation of the sounds (not of the noise)
    if reverb:
        nr = int(rt60 * fs)
        tr = np.arange(nr) / fs
        tail = rng.standard_normal(nr) * 10 ** (-3 * tr / rt60) * (tr >= predelay)
        e_tail = np.sqrt(np.sum(tail**2))
        h = tail * (10 ** (-drr_dB / 20) / max(e_tail, 1e-300))
        h[0] += 1.0
        src = sps.oaconvolve(src, h)[:n]

    # ---- channels: noise, hum
    chans = [src] if n_ch == 1 else [src, gain2 * src]
    hum_rms = noise_unit * 10 ** (hum_dB / 20)
    hum_a = rng.uniform(0.1, 1.0, n_harm) / np.arange(1, n_harm + 1)
    hum_a *= hum_rms / np.sqrt(np.sum(hum_a**2) / 2)
    hum_ph = rng.uniform(0, 2 * np.pi, n_harm)
    out = np.empty((n, n_ch))
    tt = np.arange(n) / fs
    for c, s_ in enumerate(chans):
        w = _pink(rng, n) if noise_kind == "pink" else rng.standard_normal(n)
        y = s_ + noise_unit * w
        if hum:
            for h_, (ah, ph) in enumerate(zip(hum_a, hum_ph, strict=True), start=1):
                if h_ * hum_Hz < 0.45 * fs:
                    y += ah * np.sin(2 * np.pi * h_ * hum_Hz * tt + ph)
        out[:, c] = y
    del tt, chans, src

    # ---- clipping, level, quantisation
    clip_at = clip_frac * top if clip else np.inf
    if clip:
        np.clip(out, -clip_at, clip_at, out=out)
    if subtype == "FLOAT":
        scale = level / np.abs(out).max()
    elif clip:
        scale = (1.0 - 2.0 ** (1 - SUBTYPE_BITS[subtype])) / clip_at  # clip at full scale
    else:
        scale = 10 ** (peak_dBFS / 20) / np.abs(out).max()
    out *= scale
    out = _quantise(out, subtype, rng)

    # ---- truth
    x0 = out[:, 0]
    nb = max(1, int(round(SNR_WINDOW_S * fs)))
    snr = np.full(m, np.nan)
    clipped = np.zeros(m, bool)
    for j in range(m):
        i0 = int(np.ceil(tau[j] * fs))
        bg = x0[max(0, i0 - nb) : i0]
        rms = np.sqrt(np.mean(bg**2)) if bg.size else 0.0
        snr[j] = 20 * np.log10(peak_own[j] * scale / rms) if rms > 0 else np.inf
        if clip:
            clipped[j] = np.abs(out[i0 : i0 + n_pk, 0]).max() >= clip_at * scale * (1 - 1e-9)
    truth = _truth_table(tau, Vt, drop_id, peak_own * scale, snr, is_double, ddt, clipped)
    dist["peak"] = dist["peak"] * scale

    d.check()
    params = {k: _jsonable(v) for k, v in d.p.items()}
    params.update(
        seed=int(seed),
        V1_mps=float(V1),
        eps_delta=float(delta),
        mode_T_s=[float(v) for v in T_modes],
        duration_s=n / fs,
        n_impacts=int(m),
        n_drops_rendered=len(drops),
        scale=float(scale),
        noise_rms=float(noise_unit * scale),
        clip_level=float(clip_at * scale) if clip else None,
    )
    x = out[:, 0].copy() if n_ch == 1 else out
    return StressRecording(x=x, fs_Hz=fs, truth=truth, distractors=dist, params=params)


def _truth_table(tau, Vt, drop_id, amp, snr, is_double, ddt, clipped) -> pd.DataFrame:
    m = tau.size
    dtau = np.full(m, np.nan)
    eps = np.full(m, np.nan)
    idx = np.zeros(m, int)
    for k in np.unique(drop_id):
        s = np.flatnonzero(drop_id == k)
        idx[s] = np.arange(1, s.size + 1)
        d = np.diff(tau[s])
        dtau[s[1:]] = d
        if s.size >= 3:
            eps[s[1:-1]] = d[1:] / d[:-1]  # Eq. (2)
    return pd.DataFrame(
        {
            "drop": drop_id.astype(int),
            "i": idx,
            "tau_s": tau,
            "dtau_s": dtau,
            "V_mps": 0.5 * G_MPS2 * dtau,
            "eps": eps,
            "V_true_mps": Vt,
            "amplitude": amp,
            "local_snr_dB": snr,
            "double": is_double,
            "double_dt_s": ddt,
            "clipped": clipped,
        },
        columns=TRUTH_COLUMNS,
    )


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray | list | tuple):
        return [_jsonable(u) for u in v]
    return v


def _to_file_ints(x: np.ndarray, subtype: str) -> np.ndarray:
    """Integer samples whose libsndfile read-back is exactly ``x`` (already quantised)."""
    bits = SUBTYPE_BITS[subtype]
    q = np.round(x * 2.0 ** (bits - 1))
    if bits == 24:
        return (q.astype(np.int32) << 8).astype(np.int32)
    return (q.astype(np.int16) << (16 - bits)).astype(np.int16)


def write_recording(rec: StressRecording, path: str | os.PathLike) -> Path:
    """Write ``rec`` as audio plus ``<stem>_truth.csv``, ``<stem>_distractors.csv`` and
    ``<stem>.json`` beside it (each written atomically). Returns the audio path."""
    path = Path(path)
    p = rec.params
    data = rec.x if p["subtype"] == "FLOAT" else _to_file_ints(rec.x, p["subtype"])
    tmp = path.with_name(path.name + ".part")
    sf.write(tmp, data, int(rec.fs_Hz), subtype=p["subtype"], format=p["container"])
    os.replace(tmp, path)
    stem = path.with_suffix("")
    _atomic_text(Path(f"{stem}_truth.csv"), rec.truth.to_csv(index=False, float_format="%.10g"))
    _atomic_text(
        Path(f"{stem}_distractors.csv"), rec.distractors.to_csv(index=False, float_format="%.10g")
    )
    _atomic_text(Path(f"{stem}.json"), json.dumps(p, indent=1))
    return path


def _atomic_text(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".part")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def set_seeds(n_files: int, seed: int) -> list[int]:
    """Seeds of the files of a stress set: ``1000 seed + k``."""
    return [1000 * int(seed) + k for k in range(n_files)]


def write_stress_set(folder: str | os.PathLike, n_files: int, seed: int, **overrides) -> list[Path]:
    """Write ``n_files`` stress recordings (seeds :func:`set_seeds`) into ``folder``.

    Files are ``stress_<seed>.wav`` / ``.flac`` with ``_truth.csv``, ``_distractors.csv``
    and ``.json`` (params) beside each. ``overrides`` go to every
    :func:`make_stress_recording`. Returns the audio paths.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for s in set_seeds(n_files, seed):
        rec = make_stress_recording(s, **overrides)
        ext = ".flac" if rec.params["container"] == "FLAC" else ".wav"
        paths.append(write_recording(rec, folder / f"stress_{s:06d}{ext}"))
        del rec
    return paths


def read_stress_file(path: str | os.PathLike) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """The truth table, distractor table and params written beside ``path``."""
    stem = Path(path).with_suffix("")
    truth = pd.read_csv(f"{stem}_truth.csv")
    dist = pd.read_csv(f"{stem}_distractors.csv")
    with open(f"{stem}.json") as f:
        params = json.load(f)
    return truth, dist, params


def describe(source, *, file=None) -> pd.DataFrame:
    """Print the parameter spread of a stress set and return one row per file.

    Parameters
    ----------
    source : folder path, list of StressRecording, or list of params dicts
        A folder written by :func:`write_stress_set` (its ``*.json`` and truth files are
        read) or recordings in memory.
    file : file-like, optional
        Where to print (default stdout).
    """
    recs = []
    if isinstance(source, str | os.PathLike):
        for js in sorted(Path(source).glob("stress_*.json")):
            truth, dist, p = read_stress_file(js)
            recs.append((p, truth, dist))
    else:
        for r in source:
            recs.append(
                (r.params, r.truth, r.distractors)
                if isinstance(r, StressRecording)
                else (r, None, None)
            )
    rows = []
    for p, truth, _ in recs:
        row = {
            "seed": p["seed"],
            "fs_Hz": p["fs_Hz"],
            "subtype": p["subtype"],
            "container": p["container"],
            "ch": p["n_channels"],
            "drops": p["n_drops_rendered"],
            "impacts": p["n_impacts"],
            "modes": p["n_modes"],
            "f_lo_Hz": min(p["mode_f_Hz"]),
            "f_hi_Hz": max(p["mode_f_Hz"]),
            "ring/flight_max": max(p["mode_T_s"]) / p["dt_end_s"],
            "shape": p["onset_shape"],
            "fall_dB": p["fall_dB"],
            "noise_dB": p["noise_dB"],
            "noise": p["noise_kind"],
            "hum": p["hum"],
            "reverb": p["reverb"],
            "clip": p["clip"],
            "doubles": p["double_prob"] > 0,
            "distractors": p["n_distractors"],
            "level": p["level"] if p["subtype"] == "FLOAT" else np.nan,
            "duration_s": p["duration_s"],
        }
        if truth is not None:
            s = truth["local_snr_dB"].to_numpy()
            row.update(
                snr_p10=np.percentile(s, 10), snr_p50=np.median(s), snr_p90=np.percentile(s, 90)
            )
        rows.append(row)
    df = pd.DataFrame(rows)
    if len(df) == 0:
        print("empty stress set", file=file)
        return df
    lines = [f"{len(df)} files, {int(df['impacts'].sum())} impacts, {df['duration_s'].sum():.0f} s"]
    for col in (
        "fs_Hz",
        "subtype",
        "container",
        "ch",
        "drops",
        "shape",
        "noise",
        "hum",
        "reverb",
        "clip",
        "doubles",
    ):
        lines.append(
            f"  {col}: "
            + ", ".join(f"{k}: {v}" for k, v in sorted(Counter(df[col]).items(), key=str))
        )
    for col in (
        "modes",
        "f_lo_Hz",
        "f_hi_Hz",
        "ring/flight_max",
        "fall_dB",
        "noise_dB",
        "distractors",
        "impacts",
        "duration_s",
        "level",
    ):
        v = df[col].dropna()
        if len(v):
            lines.append(f"  {col}: min {v.min():.4g}, median {v.median():.4g}, max {v.max():.4g}")
    if "snr_p50" in df:
        allsnr = np.concatenate([t["local_snr_dB"].to_numpy() for _, t, _ in recs if t is not None])
        from benchmarks.peers import recall_vs_snr  # the benchmark's SNR bins

        h = recall_vs_snr(np.zeros(allsnr.size, bool), allsnr)
        lines.append(
            "  local SNR of impacts (dB): "
            + ", ".join(f"{b}: {c}" for b, c in zip(h["bin"], h["n"], strict=True))
        )
    print("\n".join(lines), file=file)
    return df
