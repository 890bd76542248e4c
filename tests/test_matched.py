"""The matched filter of the guided windows (acoustics/matched.py): its template, and its
false-alarm probability checked empirically on generated noise (binomial error bounds)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from acoustics import matched

N_TRIALS = 3000


def _template(n=96):
    k = np.arange(n)
    return np.sin(2 * np.pi * 0.05 * k) * np.exp(-k / 60)


def _binomial_hi(p, n):
    """Upper 3-sigma bound of an empirical rate of ``n`` trials at true rate ``p``."""
    return p + 3 * np.sqrt(p * (1 - p) / n)


def test_fractional_shift_against_the_analytic_signal():
    n = np.arange(400)
    for frac in (0.0, 0.25, 0.5, 0.9):
        for f in (0.01, 0.1, 0.35):
            got = matched.fractional_shift(np.cos(2 * np.pi * f * n), frac)[20:-20]
            want = np.cos(2 * np.pi * f * (n[20:-20] + frac))
            np.testing.assert_allclose(got, want, atol=2e-3)


def test_template_averages_the_isolated_impacts_and_skips_the_others(rng):
    lead, length = 200, 96
    n = np.arange(lead + length + 20)
    wave = np.zeros(n.size)
    wave[lead:] = _template(n.size - lead)
    clean = [wave + 1e-3 * rng.normal(size=n.size) for _ in range(3)]
    buried = wave + 0.3 * rng.normal(size=n.size)  # lead-in ~10 dB below the peak
    tm = matched.build_template(
        [*clean, buried], [0.0] * 4, lead, length, min_isolation=1e3, n_max=4
    )
    ref = _template(length) / np.linalg.norm(_template(length))
    assert tm @ ref > 0.999
    # a sign flip of one impact does not cancel it; no clean impact: no template
    flipped = matched.build_template(
        [clean[0], -clean[1]], [0.0, 0.0], lead, length, min_isolation=1e3, n_max=4
    )
    assert flipped @ ref > 0.999
    assert matched.build_template([buried], [0.0], lead, length, min_isolation=1e3, n_max=4) is None


def test_scan_finds_a_template_far_below_the_noise_power(rng):
    # a copy of the template whose energy is 40 times the noise variance, spread over 96
    # samples: the per-sample power is 0.4 of the noise's, the chi^2_96 energy sum barely
    # notices it (z ~ 2.9), the matched filter does (t ~ 6)
    w = _template()
    e = rng.normal(size=800)
    e[500:596] += np.sqrt(40.0) * w / np.linalg.norm(w)
    pfa, k, length, t = matched.scan(e, w, 400, 600, (48, 96), n_background=400)
    assert pfa < 1e-3 and abs(k - 500) <= 2 and length == 96


@pytest.mark.parametrize("n_background", [0, 300])
def test_scan_keeps_its_false_alarm_probability_on_white_noise(rng, n_background):
    """Background alone (white Gaussian): at one position the stated probability is exact
    (Student's t), over many positions and lengths it is an upper bound (Bonferroni);
    the lead-in's correction (kappa >= 1) only lowers the rate."""
    w = _template()
    alpha = 0.05
    one = many = 0
    for _ in range(N_TRIALS):
        e = rng.normal(size=600)
        one += matched.scan(e, w, 400, 400, (96,), n_background=n_background)[0] <= alpha
        many += matched.scan(e, w, 400, 480, (48, 96), n_background=n_background)[0] <= alpha
    lo = alpha - 3 * np.sqrt(alpha * (1 - alpha) / N_TRIALS)
    if n_background == 0:
        assert lo <= one / N_TRIALS <= _binomial_hi(alpha, N_TRIALS), one
    else:
        assert one / N_TRIALS <= _binomial_hi(alpha, N_TRIALS), one
    assert many / N_TRIALS <= _binomial_hi(alpha, N_TRIALS), many


def test_scan_lead_in_correction_against_a_background_the_template_resembles(rng):
    # a residual that is not white, resonant at the template's frequency (a ring-down
    # or reverberation the AR fit did not remove): uncorrected, nearly every window
    # "matches"; measured on the lead-in, the inflation is divided out (a guard, not
    # exact: the rate stays above the stated one, benchmarks/REPORT.md round 3)
    w = _template()
    a = [1.0, -2 * 0.9 * np.cos(2 * np.pi * 0.05), 0.81]
    raw = corrected = 0
    n = 1000
    for _ in range(n):
        e = signal.lfilter([1.0], a, rng.normal(size=600))
        raw += matched.scan(e, w, 400, 480, (48, 96))[0] <= 0.05
        corrected += matched.scan(e, w, 400, 480, (48, 96), n_background=300)[0] <= 0.05
    assert raw / n > 0.8
    assert corrected / n < 0.25
