"""The guided test at a reduced rate for impacts that ring below 1 kHz (acoustics/lowfreq.py),
on isolated rings and ring-downs built here (exactly known onsets)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal
from test_onset import burst

from acoustics import lowfreq, onset

FS = 48000.0
HP = 46.875  # the high-pass choose_highpass gives a 120 Hz ring at 48 kHz


def _band(x):
    return signal.sosfilt(onset._highpass_sos(HP, FS), x)


def test_reduction_rate_scales_with_the_highpass():
    q, sos = lowfreq.reduction(HP, FS)
    assert q == 16 and FS / q >= lowfreq.RATE_PER_HZ * HP
    assert lowfreq.reduction(20.0, 8000.0)[0] == 6
    assert lowfreq.reduction(1000.0, 48000.0) == (1, None)  # nothing to reduce
    # the low-pass keeps the band (a 300 Hz mode within 0.1 dB) and removes what aliases
    w, h = signal.sosfreqz(sos, worN=[300.0, FS / q], fs=FS)
    assert abs(20 * np.log10(abs(h[0]))) < 0.1 and 20 * np.log10(abs(h[1])) < -20


@pytest.mark.parametrize(
    ("f_Hz", "rise_s", "lo_s", "hi_s"),
    [
        # measured (six onsets each): -0.17..0.02 ms, 0.03..0.23, 0.12..0.32, -0.24..0.10
        (120.0, 0.0, -2.5e-4, 2.5e-4),  # a jump: the arrival itself (low-pass delay removed)
        (120.0, 2e-3, 0.0, 4e-4),  # a smooth 2 ms rise: the onset model's t0, a bit late
        (80.0, 2e-3, 0.0, 4e-4),
        (200.0, 1e-3, -3e-4, 3e-4),
    ],
)
def test_onset_time_of_an_isolated_ring(f_Hz, rise_s, lo_s, hi_s, rng):
    test = lowfreq.LowBandTest(highpass_Hz=HP, fs_Hz=FS, lpc_order=16)
    t = np.arange(int(0.8 * FS)) / FS
    errs = []
    for _ in range(6):
        t0 = 0.5 + rng.uniform(0.0, 1e-3)
        x = burst(t, t0, 1.0, f_Hz=f_Hz, T_s=0.03, rise_s=rise_s)
        x += rng.normal(0.0, 1e-3, t.size)  # 60 dB below the ring
        a0, b0 = int((t0 - 2e-3) * FS), int((t0 + 2e-3) * FS)
        out = test(_band(x), int(0.3 * FS), a0, b0, 0, 48, 12)
        assert out is not None and out[3] < 1e-10  # found, far above the background
        errs.append(out[0] / FS - t0)
    errs = np.array(errs)
    assert (errs > lo_s).all() and (errs < hi_s).all(), errs * 1e3


def test_background_alone_keeps_the_false_alarm_rate(rng):
    """Windows of a two-mode ring-down plus noise, without an onset: the test accepts
    them at about its stated rate (measured 0.0015 at 1e-3, 0.010 at 1e-2, 0.019 at
    5e-2 over 684 windows of six ring-downs)."""
    test = lowfreq.LowBandTest(highpass_Hz=HP, fs_Hz=FS, lpc_order=16)
    t = np.arange(int(1.0 * FS)) / FS
    t0 = 0.2
    pfa = []
    for _ in range(3):
        x = burst(t, t0, 1.0, f_Hz=120.0, T_s=0.05, rise_s=2e-3)
        x += burst(t, t0, 0.5, f_Hz=190.0, T_s=0.03, rise_s=2e-3, phase=1.0)
        y = _band(x + rng.normal(0.0, 1e-3, t.size))
        for c in np.arange(t0 + 0.02, 0.9, 0.006):  # the fit starts 1 ms after the onset
            out = test(
                y, int((c - 0.019) * FS), int((c - 1e-3) * FS), int((c + 1e-3) * FS), 0, 48, 12
            )
            pfa.append(1.0 if out is None else out[3])
    pfa = np.array(pfa)
    assert pfa.size > 300
    assert (pfa <= 1e-2).mean() < 3e-2
    assert (pfa <= 1e-3).mean() < 1e-2


def test_low_pass_delay_is_the_group_delay():
    q, sos = lowfreq.reduction(HP, FS)
    d = lowfreq.low_pass_delay(sos, 2 * HP, FS)
    # a 4th-order Butterworth delays low frequencies by 2.613 / (2 pi f_c)
    f_c = lowfreq.LOWPASS_FRACTION * 0.5 * FS / q
    assert d == pytest.approx(2.613 / (2 * np.pi * f_c) * FS, rel=0.02)
    assert lowfreq.low_pass_delay(None, 100.0, FS) == 0.0
