"""The detection stages one by one: each fast kernel against its naive reference
(tests/naive.py) and each public stage function on a signal with a known answer.

Tolerances, two tiers:

- **exact** (``==``) where the kernel and the reference do the same arithmetic in the same
  order (the unrolled AR(4) path against the general one; selections, counts and
  indices), and where the inputs are chosen so that both are exact (integer-valued
  energies: every sum and mean is an exact binary fraction, so even ties at the thresholds
  must agree);
- **relative 1e-12** where only the summation order differs (filter, hop energies, noise
  floor, peak, cross-correlation sums);
- **relative 1e-8 .. 1e-9** where the reference solves the linear algebra another way
  (Levinson against a dense least squares or ``scipy.linalg.solve_toeplitz``; running
  prefix sums against direct sums on real-valued inputs: the kernels difference
  prefix sums, which cancels ~``eps * n`` of the total; the AR test signals are
  noise-like, so their normal equations are well conditioned);
- the sub-sample picker with the tail predictor: the free-running AR(16) extrapolation
  of a ring-down amplifies the difference of the two solvers; stated at 1e-6 sample.
"""

from __future__ import annotations

import doctest
import os

import naive
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import linalg, special

from acoustics import changepoint, characteristic, guided, linear_prediction, onset, refine, trigger
from acoustics.linear_prediction import _autocorr, _autocorr4, _hop_error, _hop_error4
from model.errors import ParameterError

FS = 48000.0
SOS = characteristic._highpass_sos(1000.0, FS)


def close(a, b, rtol):
    """``|a - b| <= rtol * max|b|`` elementwise (relative to the scale of the array)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    scale = np.max(np.abs(b)) if b.size else 0.0
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * scale)


@pytest.mark.parametrize(
    "module", [characteristic, linear_prediction, trigger, changepoint, refine, onset]
)
def test_examples_run(module):
    """The ``Examples`` sections of the stage modules run as doctests."""
    res = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert res.attempted > 0 and res.failed == 0, res


def test_old_names_still_importable_from_onset():
    """guided, uncertainty, pipeline and the benchmarks import these from acoustics.onset."""
    for name in (
        "highpass", "_highpass_sos", "_levinson", "_aic_kernel", "_peak_kernel",
        "_refine_kernel", "_empty_table", "DetectorSettings", "BlockDetector",
        "detect_impacts", "remove_clutter", "weak_mask", "choose_highpass",
        "settings_from_options", "METHODS",
    ):  # fmt: skip
        assert hasattr(onset, name), name
    assert onset._refine_kernel is refine._refine_kernel
    assert onset._levinson is linear_prediction._levinson


# ------------------------------------------------------------------ characteristic


def _signals(rng):
    n = 2000
    t = np.arange(n) / FS
    clipped = np.clip(np.sin(2 * np.pi * 440 * t) * 2.0, -1.0, 1.0)
    yield "noise", rng.normal(size=n)
    yield "constant", np.full(n, 0.3)
    yield "zeros", np.zeros(n)
    yield "clipped", clipped
    yield "short", rng.normal(size=7)  # shorter than a hop
    yield "empty", np.zeros(0)
    yield "impulse at the end", np.r_[np.zeros(n - 1), 1.0]


def test_highpass_energy_matches_naive(rng):
    """Filter and hop energies to 1e-12 relative (scipy.signal.sosfilt's arithmetic, the
    hop sums in another order); peak and flat-top count exactly."""
    for name, x in _signals(rng):
        y, e, peak, n_top = characteristic.highpass_energy(x, fs_Hz=FS, hop=12)
        yr, er, peak_r, n_top_r = naive.highpass_energy(x, SOS, 12)
        close(y, yr, 1e-12)
        close(e, er, 1e-12)
        assert (peak, n_top) == (peak_r, n_top_r), name


def test_highpass_energy_flags_a_flat_top():
    """A decaying burst has one peak; clipped, its top is flat (>= 3 samples)."""
    u = np.arange(4800.0)
    s = np.exp(-u / 400) * np.sin(0.39 * u)
    assert characteristic.highpass_energy(s, fs_Hz=FS, hop=12)[3] < 3
    assert characteristic.highpass_energy(np.clip(s, -0.5, 0.5), fs_Hz=FS, hop=12)[3] >= 3


def test_highpass_removes_hum():
    t = np.arange(int(FS)) / FS
    y = characteristic.highpass(np.sin(2 * np.pi * 50 * t), fs_Hz=FS)
    assert np.sqrt(np.mean(y[4800:] ** 2)) < 1e-4 * np.sqrt(0.5)  # > 80 dB down at 50 Hz


@pytest.mark.parametrize("nh", [0, 1, 63, 64, 65, 500, 4100])
def test_noise_floor_matches_naive(rng, nh):
    e = rng.exponential(size=nh) * 12
    e[nh // 3 : nh // 3 + nh // 10] *= 1e4  # a loud stretch
    fast = characteristic.noise_floor(e, hop=12, n_frames=7, quantile=0.2, floor_min=1e-10)
    close(fast, naive.noise_floor(e, 12, 7, 0.2, 1e-10, characteristic.FRAME_HOPS), 1e-12)


def test_noise_floor_is_the_noise_under_bursts(rng):
    e = np.add.reduceat(rng.normal(size=48000 * 2) ** 2, np.arange(0, 96000, 12))
    e[::400] *= 1e6  # a click every 100 ms
    fl = characteristic.noise_floor(e, hop=12, n_frames=63)
    # unit noise power per sample; the 2 % quantile of 768-sample frame means lies
    # ~2 standard deviations (2 x 5 %) below it
    assert np.all((fl / 12 > 0.8) & (fl / 12 < 1.0))


def _busy_signal(rng, n=6000):
    """Noise with a loud decaying stretch (where the predictor runs) and an onset in it."""
    u = np.arange(n)
    y = rng.normal(size=n) * 1e-3
    y[1000:] += np.exp(-(u[1000:] - 1000) / 1500) * rng.normal(size=n - 1000)
    y[3500:] += 0.5 * np.exp(-(u[3500:] - 3500) / 300) * np.sin(1.3 * (u[3500:] - 3500))
    return y


@pytest.mark.parametrize("order", [4, 6])  # the unrolled path and the general one
def test_prediction_error_power_matches_naive(rng, order):
    """AR fits by Levinson against scipy.linalg.solve_toeplitz: error powers to 1e-8
    relative; spike samples exactly."""
    y = _busy_signal(rng)
    hop = 12
    e = np.add.reduceat(y**2, np.arange(0, y.size, hop))[: y.size // hop]
    fl = np.full(e.size, 12e-6)
    kw = dict(hop=hop, n_back=4, update_hops=16, window=96, order=order, busy_ratio=100.0)
    res, spike, spike_v = characteristic.prediction_error_power(y, e, fl, **kw)
    r2, s2, v2 = naive.prediction_error_power(y, e, fl, hop, 4, 100.0, order, 16, 96)
    assert (res >= 0).sum() > 100 and (res < 0).sum() > 50  # both regimes tested
    close(res, r2, 1e-8)
    close(spike_v, v2, 1e-8)
    assert (spike == s2).all()


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n0=st.integers(4, 40),
    length=st.integers(0, 30),
    neg_zero=st.booleans(),
)
def test_unrolled_ar4_equals_general_path(seed, n0, length, neg_zero):
    """``_hop_error4`` and ``_autocorr4`` do the general path's operations in the same
    order: bitwise equal (also with -0.0 samples and empty hops)."""
    r = np.random.default_rng(seed)
    y = r.normal(size=n0 + length + 4)
    if neg_zero:
        y[r.integers(0, y.size, 5)] = -0.0
    a = np.r_[0.0, r.normal(size=4)]
    b = np.r_[0.0, r.normal(size=4)]
    assert _hop_error4(y, n0, n0 + length, a, b) == _hop_error(y, n0, n0 + length, a, b, 4)
    ac4, ac = np.zeros(5), np.zeros(5)
    _autocorr4(y, n0 - 4, n0 + length, ac4)
    _autocorr(y, n0 - 4, n0 + length, 4, ac)
    assert (ac4 == ac).all()


def test_hop_error_matches_naive(rng):
    y = rng.normal(size=200)
    for p in (2, 4, 7):
        a, b = np.r_[0.0, rng.normal(size=p)], np.r_[0.0, rng.normal(size=p)]
        fast = _hop_error4(y, 50, 80, a, b) if p == 4 else _hop_error(y, 50, 80, a, b, p)
        ref = naive.hop_error(y, 50, 80, a, b)
        np.testing.assert_allclose(fast, ref, rtol=1e-12)


# ------------------------------------------------------------------ linear prediction


@pytest.mark.parametrize("p", [2, 4, 8, 16])
def test_levinson_matches_toeplitz_and_least_squares(rng, p):
    """Three independent solutions of the autocorrelation method: Levinson (fast), the
    dense normal equations, solve_toeplitz and the zero-padded least-squares problem."""
    seg = np.convolve(rng.normal(size=400), [1.0, 0.6, -0.3], mode="same")
    r = linear_prediction.autocorrelation(seg, p)
    np.testing.assert_allclose(r, naive.autocorrelation(seg, 0, seg.size, p), rtol=1e-12)
    a, err = linear_prediction.levinson(r)
    a_ls, err_ls = naive.levinson(r, p)
    np.testing.assert_allclose(a, a_ls, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(a[1:], linalg.solve_toeplitz(r[:p], r[1:]), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(a, naive.ar_least_squares(seg, p), rtol=1e-9, atol=1e-12)
    assert err == pytest.approx(err_ls, rel=1e-9)


def test_levinson_edge_cases():
    a, err = linear_prediction.levinson(np.zeros(5))  # a silent window
    assert (a == 0).all() and err == 0.0
    a, err = linear_prediction.levinson(np.ones(3))  # a constant: |k_1| = 1, singular
    assert a[1] == 1.0 and a[2] == 0.0 and err == 1e-300
    with pytest.raises(ParameterError):
        linear_prediction.levinson(np.ones(3), 3)


def test_levinson_recovers_an_ar2_process(rng):
    """y[n] = 1.6 y[n-1] - 0.8 y[n-2] + noise: the coefficients to 1 % from 2e5 samples."""
    from scipy import signal

    y = signal.lfilter([1.0], [1.0, -1.6, 0.8], rng.normal(size=200_000))
    a, _ = linear_prediction.levinson(linear_prediction.autocorrelation(y, 2))
    np.testing.assert_allclose(a[1:], [1.6, -0.8], rtol=0.01)


# ------------------------------------------------------------------ trigger


_ints = st.lists(st.integers(0, 50), min_size=0, max_size=80)


@settings(max_examples=150, deadline=None)
@given(e=_ints, nf=st.integers(1, 4), nb=st.integers(1, 5), nr=st.integers(1, 12))
def test_energy_trigger_equals_naive_on_integer_energies(e, nf, nb, nr):
    """Integer-valued energies: every sum is exact, so the decisions (ties included)
    and the ratios agree exactly."""
    e = np.array(e, dtype=float)
    fl = np.ones(e.size)
    fast = trigger.energy_trigger(
        e, fl, n_forward=nf, n_back=nb, n_recent=nr, ratio_min=3.0, snr_min=2.0, busy_ratio=4.0
    )
    ref = naive.energy_trigger(e, fl, nf, nb, nr, 3.0, 2.0, 4.0)
    for f, r in zip(fast, ref, strict=True):
        assert f.tolist() == r.tolist()


def test_energy_trigger_matches_naive_on_real_energies(rng):
    e = rng.exponential(size=3000) * np.repeat(rng.choice([1.0, 1e3], 60), 50)
    fl = rng.uniform(0.5, 2.0, 3000)
    fast = trigger.energy_trigger(e, fl, n_forward=2, n_back=4, n_recent=80)
    ref = naive.energy_trigger(e, fl, 2, 4, 80, 10.0, 10.0, 100.0)
    assert fast[0].size > 5 and fast[0].tolist() == ref[0].tolist()
    np.testing.assert_allclose(fast[1], ref[1], rtol=1e-9)
    np.testing.assert_allclose(fast[2], ref[2], rtol=1e-9)


@pytest.mark.parametrize("k_step", [4, 37, 95])
def test_energy_trigger_fires_at_the_step(k_step):
    e = np.ones(100)
    e[k_step:] = 1e3
    hops, _, power = trigger.energy_trigger(e, np.ones(100), n_forward=2, n_back=4, n_recent=80)
    expected = [k_step] if k_step <= 98 else []
    assert hops.tolist() == expected and (power == 1e3).all()


def test_energy_trigger_ignores_pulses_while_busy():
    """A train of pulses after a loud onset (a vowel, a machine) triggers once."""
    e = np.ones(400)
    e[100:] = 200.0
    e[100::20] = 3000.0
    hops, _, _ = trigger.energy_trigger(e, np.ones(400), n_forward=2, n_back=4, n_recent=80)
    assert hops.tolist() == [100]


@settings(max_examples=150, deadline=None)
@given(
    res=st.lists(st.integers(-1, 40), min_size=0, max_size=60),
    nf=st.integers(1, 3),
    nb=st.integers(1, 5),
)
def test_residual_trigger_equals_naive_on_integer_powers(res, nf, nb):
    res = np.array(res, dtype=float)
    spike = np.arange(res.size, dtype=np.int64) * 12 + 3
    spike_v = np.abs(res) + (np.arange(res.size) % 3)
    fl = np.ones(res.size)
    fast = trigger.residual_trigger(
        res, spike, spike_v, fl, n_forward=nf, n_back=nb, ratio_min=3.0, snr_min=2.0
    )
    ref = naive.residual_trigger(res, spike, spike_v, fl, nf, nb, 3.0, 2.0)
    for f, r in zip(fast, ref, strict=True):
        assert f.tolist() == r.tolist()


def test_residual_trigger_finds_an_onset_inside_a_ring_down(rng):
    """A second impact 13 dB below the ring-down it arrives in: the energy trigger misses
    it, the prediction-error chain finds it at its hop."""
    n = np.arange(24000)
    y = np.exp(-n / 6000) * np.sin(0.4 * n) + 1e-5 * rng.normal(size=n.size)
    u = n[12000:] - 12000
    y[12000:] += 0.03 * np.exp(-u / 200) * np.cos(1.7 * u)
    hop = 12
    e = np.add.reduceat(y**2, np.arange(0, y.size, hop))
    fl = np.full(e.size, hop * 1e-10)  # the noise floor (the recording is all ring-down)
    cand, _, _ = trigger.energy_trigger(e, fl, n_forward=2, n_back=4, n_recent=80)
    assert cand.tolist() == []  # the loud tone starts at sample 0: no quiet before it
    res, spike, spike_v = characteristic.prediction_error_power(
        y, e, fl, hop=hop, n_back=4, update_hops=16, window=96
    )
    k, _, at = trigger.residual_trigger(res, spike, spike_v, fl, n_forward=1, n_back=4)
    assert k.tolist() == [1000]  # the hop of the onset (sample 12000)
    assert 12000 <= int(at[0]) < 12012  # its largest prediction error, within that hop


@settings(max_examples=150, deadline=None)
@given(
    cand=st.lists(st.integers(0, 300), max_size=8, unique=True),
    rc=st.lists(st.integers(0, 300), max_size=12, unique=True),
    seed=st.integers(0, 1000),
    tail=st.integers(1, 100),
)
def test_gate_tail_equals_naive(cand, rc, seed, tail):
    r = np.random.default_rng(seed)
    cand, rc = np.sort(cand).astype(np.int64), np.sort(rc).astype(np.int64)
    cpow = r.integers(1, 5, cand.size).astype(float)
    rr, rw = r.uniform(size=rc.size), rc * 12
    rback, rpow = r.integers(1, 5, rc.size).astype(float), r.integers(1, 5, rc.size) * 1.0
    fast = trigger.gate_tail(cand, cpow, rc, rr, rw, rback, rpow, tail)
    ref = naive.gate_tail(cand, cpow, rc, rr, rw, rback, rpow, tail)
    for f, g in zip(fast, ref, strict=True):
        assert f.tolist() == g.tolist()


@settings(max_examples=150, deadline=None)
@given(
    k=st.lists(st.integers(0, 200), max_size=30),
    seed=st.integers(0, 1000),
    gap=st.integers(1, 30),
)
def test_suppress_close_equals_naive(k, seed, gap):
    """Ties of power included (integer powers): the earlier candidate wins in both."""
    k = np.sort(np.array(k, dtype=np.int64))
    power = np.random.default_rng(seed).integers(1, 4, k.size).astype(float)
    fast = trigger.suppress_close(k, power, min_gap=gap)
    assert fast.tolist() == naive.suppress(k, power, gap).tolist()
    kept = k[fast]
    assert (np.diff(kept) >= gap).all()


# ------------------------------------------------------------------ change point


def test_aic_pick_matches_naive(rng):
    """Random windows (with and without a change), short windows, a constant (0.25: all
    sums exact, both variances exactly 0 -> 1e-300) and windows at the array ends."""
    y = np.concatenate([rng.normal(0, 0.1, 300), rng.normal(0, 1.0, 300)])
    cases = [(0, 600), (5, 220), (250, 600), (590, 600), (0, 9)]
    cases += [(lo, lo + n) for lo in (0, 100, 594) for n in range(0, 7)]
    for lo, hi in cases:
        assert changepoint.aic_pick(y, lo, hi) == naive.aic_pick(y, lo, hi), (lo, hi)
    for c in (np.zeros(50), np.full(50, 0.25)):
        assert changepoint.aic_pick(c) == naive.aic_pick(c, 0, 50) == 2


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("k_true", [40, 150, 260])
def test_aic_pick_finds_a_change_of_variance(seed, k_true):
    r = np.random.default_rng(seed)
    y = np.concatenate([r.normal(0, 0.05, k_true), r.normal(0, 1.0, 300 - k_true)])
    assert abs(changepoint.aic_pick(y) - k_true) <= 2


@pytest.mark.parametrize("t0", [3.0, 9.37, 12.5, 18.99, 19.5, 25.0])
def test_onset_model_fit_matches_least_squares(rng, t0):
    """Normal equations (fast) against numpy.linalg.lstsq and (J^T J)^-1: 1e-9 relative;
    t0 past the window (no sample after it) and one sample after it included."""
    r = rng.normal(size=30)
    r[10:] += 0.5 * np.arange(20)
    fast = changepoint.onset_model_fit(r, 4, 19, t0, variance=True)
    ref = naive.onset_model_fit(r, 4, 19, t0)
    np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-12)


def test_onset_model_fit_is_exact_on_the_model():
    n = np.arange(40.0)
    u = np.clip(n - 17.3, 0.0, None)
    r = 0.7 * u - 0.02 * u * u
    rss, c1, c2, var = changepoint.onset_model_fit(r, 10, 30, 17.3, variance=True)
    assert rss < 1e-24 and c1 == pytest.approx(0.7, rel=1e-12)
    assert c2 == pytest.approx(-0.02, rel=1e-10) and 0 < var < 1e300


# ------------------------------------------------------------------ refinement


def _impact(n, t0, amp, *, f=0.39, T=200.0):
    u = np.clip(np.arange(n) - t0, 0.0, None)
    return np.where(u > 0, amp * np.exp(-u / T) * np.sin(f * u), 0.0)


def _refine_cases(rng):
    """(y, x, onsets, prev, floor, clip): quiet onsets; onsets in a loud ring-down (the
    tail predictor runs); a clipped one; onsets near the array ends."""
    n = 3000
    noise = 1e-4 * rng.normal(size=n)
    y = noise + _impact(n, 600.37, 1.0) + _impact(n, 1500.81, 0.3) + _impact(n, 1700.1, 0.05)
    yield y, y, [601, 1501, 1701], [-(10**15), 601, 1501], 1e-8, 0.0
    yc = np.clip(noise + _impact(n, 800.6, 2.0, f=0.1), -1.0, 1.0)
    yield yc, yc, [801], [-(10**15)], 1e-8, 0.999
    ye = noise + _impact(n, 2.4, 1.0) + _impact(n, n - 6.5, 1.0)
    yield ye, ye, [3, n - 6], [-(10**15), 3], 1e-8, 0.0


@pytest.mark.parametrize("method", [0, 1])  # "aic", "threshold"
def test_refine_kernel_matches_naive(rng, method):
    """The picker against its plain rewrite: to 1e-9 sample on quiet onsets, 1e-6 sample
    where the AR(16) tail predictor runs (another solver, extrapolated ~30 samples);
    flags exactly."""
    w_post, k_pre, p, lpc_len = 24, 3, 16, 144
    n_tail = 0
    for y, x, ons, prev, floor, clip in _refine_cases(rng):
        ons = np.array(ons, dtype=np.int64)
        t = np.empty(ons.size)
        err, amp, flag = np.empty(ons.size), np.empty(ons.size), np.zeros(ons.size, np.int64)
        refine._refine_kernel(
            y, x, ons, np.array(prev, dtype=np.int64), np.full(ons.size, floor), clip,
            method, w_post, k_pre, p, lpc_len, t, err, amp, flag, refine.PRE_RING,
        )  # fmt: skip
        for j in range(ons.size):
            ref = naive.refine_onset(
                y, x, ons[j], prev[j], floor, clip, method, w_post, k_pre, p, lpc_len
            )
            tol = 1e-6 if flag[j] & 2 else 1e-9
            n_tail += bool(flag[j] & 2)
            assert flag[j] == ref[3]
            assert t[j] == pytest.approx(ref[0], abs=tol)
            assert err[j] == pytest.approx(ref[1], rel=1e-6)
            assert amp[j] == pytest.approx(ref[2], rel=1e-9)
    assert n_tail >= (2 if method == 0 else 0)  # the tail path is exercised


@pytest.mark.parametrize("method", ["aic", "threshold"])
def test_refine_onsets_follows_a_shift(rng, method):
    """The same impact (3 kHz at 48 kHz, starting hard) shifted by whole samples: the pick
    moves by exactly that (to 1e-9); by a fraction delta: it moves by delta to 0.15 sample
    (3 us; measured 0.12 for "aic"). That remainder is the onset-shape error: a hard onset
    is not band-limited, its samples change shape with the sub-sample position
    (:mod:`acoustics.uncertainty` measures it per pick)."""
    n = 2000
    t_ref = None
    for delta in [0.0, 1.0, 7.0, 0.1, 0.3, 0.5, 0.7, 0.9, 3.5]:
        y = _impact(n, 1000.0 + delta, 1.0)
        t, err, _, flag = refine.refine_onsets(
            y, [1001 + int(delta)], fs_Hz=FS, noise_power=1e-8, method=method
        )
        t_ref = t[0] if t_ref is None else t_ref
        tol = 1e-9 if delta == int(delta) else 0.15
        assert t[0] - t_ref == pytest.approx(delta, abs=tol)
        assert flag[0] == 0 and 0 < err[0] < 0.05


def test_refine_onsets_removes_a_ring_down(rng):
    """An onset arriving in a ring-down as loud as itself (another frequency) is timed as
    in quiet, to 0.05 sample (measured 0.017)."""
    n = 4000
    noise = 1e-5 * rng.normal(size=n)
    y0 = noise + _impact(n, 2000.43, 0.1)
    y1 = y0 + _impact(n, 1000.0, 1.0, f=0.21, T=450.0)
    t0 = refine.refine_onsets(y0, [2001], fs_Hz=FS, noise_power=1e-10)
    t1 = refine.refine_onsets(y1, [2001], fs_Hz=FS, noise_power=1e-10, prev=[1001])
    assert t1[3][0] == 2 and t0[3][0] == 0  # the tail predictor ran (and only there)
    assert t1[0][0] == pytest.approx(t0[0][0], abs=0.05)


@pytest.mark.parametrize(
    "kw, msg",
    [
        (dict(method="fit"), "unknown method"),
        (dict(fs_Hz=-1.0), "fs_Hz"),
        (dict(onsets=[5000]), "onsets"),
    ],
)
def test_refine_onsets_rejects_bad_input(kw, msg):
    args = dict(onsets=[10], fs_Hz=FS, noise_power=1.0)
    args.update(kw)
    ons = args.pop("onsets")
    with pytest.raises(ParameterError, match=msg):
        refine.refine_onsets(np.zeros(100), ons, **args)
    good = refine.refine_onsets(np.zeros(100), [10], fs_Hz=FS, noise_power=1.0)
    assert good[3][0] & 4  # silence: no rise, pick failed (not an exception)


def test_xcorr_kernel_matches_naive(rng):
    """Correlation sums in another order: delays and errors to 1e-9 relative (the
    parabola's denominator cancels); windows leaving the array: NaN in both."""
    y = rng.normal(size=500)
    tmpl = rng.normal(size=40)
    starts = np.array([0, 2, 3, 100, 250, 457, 458, 470])
    sig2 = rng.uniform(0.1, 1.0, starts.size)
    d, e = refine.xcorr_delay(y, tmpl, starts, noise_power=sig2, half=3)
    d2, e2 = naive.xcorr_delay(y, tmpl, starts, 3, sig2)
    np.testing.assert_allclose(d, d2, rtol=1e-9, equal_nan=True)
    np.testing.assert_allclose(e, e2, rtol=1e-9, equal_nan=True)
    assert np.isnan(d[[0, 1, 7]]).all() and np.isfinite(d[2:6]).all()


@pytest.mark.parametrize("shift", [-1.7, -0.25, 0.0, 0.4, 2.3])
def test_xcorr_delay_recovers_a_known_shift(shift):
    n = np.arange(300.0)
    pulse = lambda t0: np.exp(-0.5 * ((n - t0) / 3.0) ** 2) * np.cos(0.5 * (n - t0))  # noqa: E731
    d, e = refine.xcorr_delay(pulse(150.0 + shift), pulse(150.0)[130:170], [130], noise_power=1e-8)
    # the error includes the mismatch of the sub-sample-shifted waveform to the template
    assert d[0] == pytest.approx(shift, abs=0.05) and 0 < e[0] < 0.1


def test_peak_kernel_matches_naive(rng):
    """Exactly (selections): onsets at both ends, negative, past the end, closer than
    the window, with and without a clip level."""
    y = rng.normal(size=300)
    x = np.clip(y * 3, -2.0, 2.0)
    ons = np.array([-5, 0, 3, 4, 150, 299, 300, 305], dtype=np.int64)
    for clip in (0.0, 2.0):
        fast = refine.peak_amplitude(y, ons, n_samples=20, x=x, clip_level=clip)
        ref = naive.peak_amplitude(y, x, ons, 20, clip)
        assert fast[0].tolist() == ref[0].tolist() and fast[1].tolist() == ref[1].tolist()


# ------------------------------------------------------------------ guided pass


def test_first_pass_pfa_matches_scipy_stats():
    r = np.array([0.0, 0.5, 1.0, 3.0, 10.0, 40.0])
    for n in (12, 24, 96):
        np.testing.assert_allclose(
            guided.first_pass_pfa(r, n), naive.first_pass_pfa(r, n), rtol=1e-12, atol=1e-300
        )


@settings(max_examples=100, deadline=None)
@given(
    n=st.integers(2, 30),
    eps=st.floats(0.5, 0.95),
    seed=st.integers(0, 1000),
    resolve=st.sampled_from([1e-3, 2.5e-3, 0.05]),
)
def test_predict_matches_naive(n, eps, seed, resolve):
    r = np.random.default_rng(seed)
    d = 0.3 * eps ** np.arange(n) * np.exp(0.02 * r.normal(size=n))
    times = list(np.concatenate([[0.1], 0.1 + np.cumsum(d)]))
    fast = guided._predict(times, resolve)
    ref = naive.predict(times, resolve)
    if ref is None:
        assert fast is None
    else:
        np.testing.assert_allclose(fast, ref, rtol=1e-12)


def test_window_statistic_matches_naive(rng):
    """The guided test's statistic (order, largest chi^2 sum, its scale, false-alarm
    probability) against a plain rewrite: AR fit by solve_toeplitz, errors by explicit
    sums; 1e-9 relative on the statistic, 1e-6 on the probability (a chi^2 tail)."""
    n = 6000
    y = 1e-3 * rng.normal(size=n) + _impact(n, 300.0, 1.0, T=800.0)
    y_hit = y + _impact(n, 3000.3, 0.02)
    det = onset.BlockDetector(fs_Hz=FS)
    for sig, hit in ((y, False), (y_hit, True)):
        search = guided.WindowSearch(det, lambda lo, hi, v=sig: v[lo:hi], n, lambda s: 1e-6, 1e-3)
        f0, a0, b0 = 1400, 2950, 3050
        search._test(sig, sig, f0, a0, b0, 300, 0)
        p, s_max, m, pfa = search.dbg
        ref = naive.window_statistic(
            sig, f0, a0, b0, det.st.lpc_order, search.gap, search.m, search.lag, guided.TRIM
        )
        assert (p, m) == (ref[0], ref[2])
        assert s_max == pytest.approx(round(ref[1], 1), abs=1e-9)
        assert pfa == pytest.approx(ref[3], rel=1e-6, abs=1e-300)
        assert (pfa < 1e-3) == hit
    assert special.chdtrc(1, 0.0) == 1.0  # (scipy's chi^2 tail used by both)


# ------------------------------------------------ kernels of the speed-up (issues 9/10)


@pytest.mark.parametrize("p", [2, 3, 4, 5, 7, 8, 16, 17, 20, 64])
@pytest.mark.parametrize("length", [0, 1, 2, 3, 5, 64, 144, 300])
def test_autocorr_four_lags_per_pass_equals_naive(p, length):
    """``_autocorr`` (four lags per pass) sums every lag in the naive order: equal."""
    y = np.random.default_rng(p * 1000 + length).normal(size=length + 80)
    ac = np.zeros(p + 1)
    _autocorr(y, 70, 70 + length, p, ac)
    ref = naive.autocorrelation(y, 70, 70 + length, p)
    assert np.array_equal(ac, np.asarray(ref, dtype=float))


@pytest.mark.parametrize("cut_Hz, fs", [(1000.0, 48000.0), (80.0, 48000.0), (20.0, 8000.0)])
@pytest.mark.parametrize("n", [1, 7, 4800])
def test_sos_filter_equals_scipy(rng, cut_Hz, fs, n):
    from scipy import signal

    sos = characteristic._highpass_sos(cut_Hz, fs)
    x = rng.normal(size=n) * 10.0 ** rng.uniform(-6, 0)
    assert np.array_equal(characteristic.sos_filter(x, sos), signal.sosfilt(sos, x))
    band = signal.butter(3, [300.0, 3000.0], btype="band", fs=48000.0, output="sos")
    assert np.array_equal(characteristic.sos_filter(x, band), signal.sosfilt(band, x))


@pytest.mark.parametrize("n", [1, 33, 34, 35, 36, 37, 229])
@pytest.mark.parametrize("delta", [0.0, 0.125, 0.5, 0.875])
def test_sinc_delay_equals_naive(rng, n, delta):
    """Four outputs per pass over the taps: each summed in the naive order (equal); the
    taps as numpy computes them to 1e-12."""
    from acoustics import uncertainty

    half = uncertainty.SHIFT_HALF
    y = rng.normal(size=n)
    h = uncertainty._sinc_taps(delta, half)
    close(h, naive.sinc_taps(delta, half), 1e-12)
    out = np.empty(n)
    uncertainty._apply_taps(y, h, half, out)
    assert np.array_equal(out, naive.apply_taps(y, h, half))
    uncertainty._frac_delay(y, delta, half, out)
    assert np.array_equal(out, naive.apply_taps(y, h, half))


def test_median_equals_numpy(rng):
    from acoustics import sequence

    for n in list(range(1, 30)) * 20:
        v = rng.normal(size=n) * 10.0 ** rng.uniform(-300, 300)
        if rng.random() < 0.3:
            v[rng.integers(0, n, 2)] = rng.choice([0.0, -0.0])
        if rng.random() < 0.05:
            v[:] = -0.0
        if rng.random() < 0.05:
            v[rng.integers(0, n)] = np.nan
        a, b = np.median(v), sequence._median(v)
        assert (np.isnan(a) and np.isnan(b)) or np.float64(a).tobytes() == np.float64(b).tobytes()


def test_first_arrivals_equals_naive(rng):
    from acoustics import sequence

    for _ in range(200):
        t = np.sort(rng.uniform(0, 2.0, 60))
        a = 10.0 ** rng.uniform(-2, 0, 60)
        alive = rng.random(60) < 0.9
        ch = np.sort(rng.choice(60, 12, replace=False))
        got = sequence._first_arrivals(ch, t, a, alive, window_s=0.05)
        assert np.array_equal(got, naive.first_arrivals(ch, t, a, alive, window_s=0.05))


@pytest.mark.parametrize("n", [0, 1, 7, 8, 9, 127, 128, 129, 300, 1960, 5000])
def test_guided_error_power_equals_numpy(rng, n):
    """``guided._error_power``: numpy's trimmed mean (pairwise sum) and cumsum, equal."""
    e = rng.normal(size=n) * 10.0 ** rng.uniform(-8, 2)
    s2, c = guided._error_power(e, guided.TRIM, guided._TRIM_MEAN)
    e2 = e * e
    z = np.sort(e2)[: int(guided.TRIM * e2.size)]
    s2_ref = float(z.mean()) / guided._TRIM_MEAN if z.size else 0.0
    assert s2 == s2_ref
    if s2_ref > 0:
        assert np.array_equal(c, np.concatenate([[0.0], np.cumsum(e2 / s2_ref)]))


def test_sample_picks_equal_naive(rng):
    y = rng.normal(size=6000) * np.repeat(10.0 ** rng.uniform(-2, 0, 60), 100)
    hop = 12
    trig = np.sort(rng.choice(np.arange(5, 490), 40, replace=False)).astype(np.int64)
    src = np.where(rng.random(40) < 0.3, trig * hop + rng.integers(0, 12, 40), -1)
    for last in (-(10**15), 100, 3000):
        ons = np.empty(40, dtype=np.int64)
        prev = np.empty(40, dtype=np.int64)
        onset._sample_picks(y, trig, src, 4, 2, hop, last, ons, prev)
        ref_ons, ref_prev = naive.sample_picks(y, trig, src, 4, 2, hop, last)
        assert np.array_equal(ons, ref_ons) and np.array_equal(prev, ref_prev)


def test_gather_windows_equals_fancy_indexing(rng):
    from acoustics import uncertainty

    x = rng.normal(size=500)
    starts = np.array([-50, -3, 0, 10, 480, 499, 520], dtype=np.int64)
    out = np.zeros((starts.size, 40))
    uncertainty._gather_windows(x, starts, out)
    idx = starts[:, None] + np.arange(40)[None, :]
    ref = np.where((idx >= 0) & (idx < x.size), x[np.clip(idx, 0, x.size - 1)], 0.0)
    assert np.array_equal(out, ref)


def test_walk_searches_equal_naive(rng):
    for _ in range(300):
        t = np.sort(rng.uniform(0, 1, 50))
        t[rng.integers(0, 49)] = t[rng.integers(0, 49)]  # ties
        t.sort()
        used = rng.random(50) < 0.4
        tp, half = rng.uniform(-0.1, 1.1), rng.uniform(0.0, 0.2)
        assert guided._next_member(t, used, tp, half) == naive.next_member(t, used, tp, half)
        rest = np.sort(rng.choice(50, 20, replace=False)).astype(np.int64)
        after = rng.uniform(0, 1)
        ref = [int(j) for j in rest if not used[j] and t[j] > after][:1]
        assert guided._first_later(rest, used, t, after) == ref
    for n in range(1, 12):
        v = list(rng.normal(size=n))
        import statistics

        assert guided._median(v) == statistics.median(v)


@pytest.mark.parametrize("p", [1, 2, 3, 4, 5, 16, 17, 33])
def test_levinson_in_place_equals_the_recursion_through_a_copy(rng, p):
    for _ in range(20):
        y = rng.normal(size=200) * 10.0 ** rng.uniform(-5, 5)
        r = naive.autocorrelation(y, 0, 200, p)
        a, err = linear_prediction._levinson(np.asarray(r, dtype=float), p)
        a_ref, err_ref = naive.levinson_recursion(np.asarray(r, dtype=float), p)
        assert np.array_equal(a, a_ref) and err == err_ref


def test_sos_rows_equal_scipy(rng):
    from scipy import signal

    from acoustics import uncertainty

    X = rng.normal(size=(7, 469))
    assert np.array_equal(uncertainty._sos_rows(X, SOS), signal.sosfilt(SOS, X, axis=1))


def test_warm_up_loads_the_stage_kernels(monkeypatch):
    """bouncelab._warm (the process pool's forkserver) loads every kernel the detector
    calls from Python (the kernels those call are compiled into them)."""
    # importing _warm sets NUMBA_NUM_THREADS=1 where unset (for the forkserver): undone
    # after the test, else numba refuses to compile anything later in this process once
    # its threads run with the default count
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        if var not in os.environ:
            monkeypatch.setenv(var, "1")  # records "unset": restored after the test
            monkeypatch.delenv(var)
    from bouncelab import _warm

    _warm._warm()  # raises if a kernel it checks was not compiled or loaded
    for kernel in (
        characteristic._hp_energy_kernel,
        characteristic._prediction_error_kernel,
        trigger._trigger_kernel,
        trigger._residual_trigger_kernel,
        changepoint._aic_kernel,
        refine._refine_kernel,
        refine._peak_kernel,
    ):
        assert kernel.signatures, kernel


def _bits_equal(a: dict, b: dict) -> bool:
    """Every column of two dicts of float arrays equal bit for bit (NaN patterns too)."""
    return a.keys() == b.keys() and all(
        np.array_equal(np.asarray(a[k]).view(np.int64), np.asarray(b[k]).view(np.int64)) for k in a
    )


@pytest.mark.parametrize(
    "opts",
    [
        {},
        {"interp": "sinc"},
        {"interp": "causal", "precursor_error": True},
        {"error_method": "bootstrap", "n_boot": 6, "seed": 3},
    ],
)
@pytest.mark.parametrize("threads", [2, 3, 7])
def test_error_stage_in_threads_equals_one_call(opts, threads):
    """acoustics.uncertainty's kernel run on row ranges in threads (_over_rows) gives the
    values of one call over all picks, bit for bit (each pick its own rows and stream)."""
    import soundfile as sf

    from acoustics import uncertainty

    x, fs = sf.read(os.path.join(os.path.dirname(__file__), "..", "sample_data", "rough_steel.wav"))
    det = onset.BlockDetector(fs_Hz=fs)
    imp = det.process(x, 0, 0, x.size)
    assert len(imp) >= threads * uncertainty.MIN_ROWS_PER_THREAD
    o = uncertainty._error_options("aic", opts)
    tau = imp["tau_s"].to_numpy()
    noise = uncertainty._noise_power(imp)
    clipped = imp["clipped"].to_numpy(bool).copy()
    clipped[::5] = True  # the clipped path's rows too

    def run(n):
        return uncertainty._pick_errors(x, fs, tau, det.st, noise, clipped, None, 0, o, n)

    assert len(uncertainty._row_ranges(len(tau), threads)) == threads  # threads did run
    assert _bits_equal(run(threads), run(1))


@pytest.mark.parametrize("m, threads", [(0, 2), (1, 1), (7, 2), (16, 2), (17, 2), (100, 3)])
def test_row_ranges_cover_the_rows_once(m, threads):
    from acoustics import uncertainty

    r = uncertainty._row_ranges(m, threads)
    assert np.array_equal(np.concatenate([np.arange(m)[s] for s in r]), np.arange(m))
    assert len(r) == max(1, min(threads, m // uncertainty.MIN_ROWS_PER_THREAD))


def _tables_equal(a, b) -> bool:
    """Two tables with the same columns, every value equal bit for bit."""
    if list(a.columns) != list(b.columns) or len(a) != len(b):
        return False
    for c in a.columns:
        u, v = a[c].to_numpy(), b[c].to_numpy()
        if u.dtype.kind == "f":
            if not np.array_equal(u.view(np.int64), v.view(np.int64)):
                return False
        elif not np.array_equal(u, v):
            return False
    return True


def test_analyse_in_threads_equals_one_thread(tmp_path):
    """acoustics.pipeline with threads (the first pass's error stage while the guided walk
    runs, the guided picks' errors split): the tables and summaries of one thread, bit for
    bit, on a stress recording whose walk finds faint impacts (file and signal paths)."""
    import soundfile as sf

    from acoustics import pipeline
    from benchmarks.stress_gen import make_stress_recording

    rec = make_stress_recording(1, fs_Hz=48000.0, n_channels=1, n_drops=3)
    path = tmp_path / "stress.wav"
    sf.write(path, rec.x, 48000, subtype="FLOAT")
    runs = {}
    for n in (1, 2, 3):
        for kind, f in (
            ("file", lambda n=n: pipeline.analyse_recording(path, threads=n)),
            ("signal", lambda n=n: pipeline.analyse_signal(rec.x, fs_Hz=48000.0, threads=n)),
        ):
            tab, summ = f()
            for k in ("elapsed_s", "x_real_time"):
                summ.pop(k)
            runs[kind, n] = (tab, summ)
    assert runs["file", 1][1]["n_faint"] > 0  # the walk found impacts: its errors ran too
    for kind in ("file", "signal"):
        for n in (2, 3):
            assert _tables_equal(runs[kind, n][0], runs[kind, 1][0]), (kind, n)
            assert runs[kind, n][1] == runs[kind, 1][1], (kind, n)


@pytest.mark.parametrize("bad", [0, -1, 1.5, "2", True])
def test_analyse_threads_must_be_a_positive_integer(bad):
    from acoustics import pipeline

    x = np.zeros(4800)
    with pytest.raises(ParameterError, match="threads"):
        pipeline.analyse_signal(x, fs_Hz=FS, threads=bad)
    pipeline.analyse_signal(x, fs_Hz=FS, threads=1)  # good input beside the bad
