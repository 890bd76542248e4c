"""Sequences, Eq. (2) and its error propagation: exact identities and property tests."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acoustics.sequence import FLAGS, eps_and_error, impact_table, track_sequences
from bouncelab.errors import ParameterError


def geometric(t0: float, dtau0: float, eps: float, n: int) -> np.ndarray:
    d = dtau0 * eps ** np.arange(n - 1)
    return t0 + np.concatenate([[0.0], np.cumsum(d)])


seq_params = dict(
    t0=st.floats(0.0, 100.0),
    dtau0=st.floats(0.05, 0.6),
    eps=st.floats(0.35, 0.99),
    n=st.integers(3, 40),
)


@settings(max_examples=60, deadline=None)
@given(**seq_params)
def test_geometric_sequence_recovered_exactly(t0, dtau0, eps, n):
    t = geometric(t0, dtau0, eps, n)
    t = t[np.diff(t, prepend=-np.inf) > 3e-3]  # keep flights the detector resolves
    tab = impact_table(t, resolve_s=0.0)
    assert tab["sequence"].nunique() == 1
    assert list(tab["i"]) == list(range(1, t.size + 1))
    e = tab["eps"].to_numpy()
    assert np.isnan(e[0]) and np.isnan(e[-1])
    np.testing.assert_allclose(e[1:-1], eps, rtol=1e-9)  # 1e-9: t0 up to 100 s in float64
    np.testing.assert_allclose(tab["V_mps"].to_numpy()[1:], 0.5 * 9.81 * np.diff(t), rtol=1e-12)


@settings(max_examples=40, deadline=None)
@given(**seq_params, scale=st.floats(0.1, 10.0))
def test_eps_err_linear_in_tau_err(t0, dtau0, eps, n, scale):
    t = geometric(t0, dtau0, eps, n)
    t = t[np.diff(t, prepend=-np.inf) > 3e-3]
    s = np.full(t.size, 1e-6)
    a = eps_and_error(t, s)[4]
    b = eps_and_error(t, scale * s)[4]
    np.testing.assert_allclose(b[1:-1], scale * a[1:-1], rtol=1e-12)


@settings(max_examples=40, deadline=None)
@given(**seq_params, shift=st.floats(-50.0, 50.0), seed=st.integers(0, 2**31))
def test_translation_and_permutation_invariance(t0, dtau0, eps, n, shift, seed):
    t = geometric(t0 + 60.0, dtau0, eps, n)
    t = t[np.diff(t, prepend=-np.inf) > 3e-3]
    s = np.linspace(1e-6, 5e-6, t.size)
    ref = impact_table(t, s, resolve_s=0.0)
    perm = np.random.default_rng(seed).permutation(t.size)
    p = impact_table(t[perm], s[perm], resolve_s=0.0)
    cols = ["tau_s", "dtau_s", "eps", "eps_err", "V_mps"]
    np.testing.assert_array_equal(p[cols].to_numpy(), ref[cols].to_numpy())
    sh = impact_table(t + shift, s, resolve_s=0.0)
    np.testing.assert_allclose(sh["eps"].to_numpy()[1:-1], ref["eps"].to_numpy()[1:-1], rtol=1e-9)
    np.testing.assert_allclose(
        sh["eps_err"].to_numpy()[1:-1], ref["eps_err"].to_numpy()[1:-1], rtol=1e-6
    )


def test_eps_err_formula_against_monte_carlo(rng):
    """The derived propagation (t2 correlated into both intervals) against Monte Carlo."""
    t = np.array([0.0, 0.2, 0.37])
    s = np.array([3e-6, 5e-6, 2e-6])
    err = eps_and_error(t, s)[4][1]
    draws = t + rng.normal(size=(200_000, 3)) * s
    e = (draws[:, 2] - draws[:, 1]) / (draws[:, 1] - draws[:, 0])
    assert np.std(e) == pytest.approx(err, rel=0.01)
    # and not the naive formula with independent interval errors
    d1, d2 = 0.2, 0.17
    naive = (d2 / d1) * np.hypot(np.hypot(s[0], s[1]) / d1, np.hypot(s[1], s[2]) / d2)
    assert abs(naive - err) / err > 0.05


def test_speed_hook_default_equivalent_and_propagated():
    t = geometric(0.1, 0.3, 0.9, 8)
    s = np.full(t.size, 2e-6)
    ref = eps_and_error(t, s)
    hook = eps_and_error(t, s, speed_from_dtau=lambda d: 0.5 * 9.81 * d)
    for a, b in zip(ref, hook, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-8, equal_nan=True)
    # a nonlinear map: V = c d^2, launch L = c2 d -> eps = c2 d2 / (c d1^2)
    c, c2 = 3.0, 4.0
    out = eps_and_error(
        t, s, speed_from_dtau=lambda d: c * d**2, launch_speed_from_dtau=lambda d: c2 * d
    )
    d = np.diff(t)
    np.testing.assert_allclose(out[3][1:-1], c2 * d[1:] / (c * d[:-1] ** 2), rtol=1e-12)
    # analytic error: de/dd1 = -2 e/d1, de/dd2 = e/d2
    e = out[3][1:-1]
    g1, g2 = -2 * e / d[:-1], e / d[1:]
    ref_err = np.sqrt((g1 * s[:-2]) ** 2 + ((g1 - g2) * s[1:-1]) ** 2 + (g2 * s[2:]) ** 2)
    np.testing.assert_allclose(out[4][1:-1], ref_err, rtol=1e-6)


def test_eps_above_one_and_low_kept_not_clipped():
    d = np.array([0.3, 0.27, 0.30, 0.2, 0.19])  # eps = 0.9, 1.111, 0.667, 0.95
    t = np.concatenate([[0.0], np.cumsum(d)])
    tab = impact_table(t, split="gap")
    np.testing.assert_allclose(tab["eps"].to_numpy()[1:-1], d[1:] / d[:-1], rtol=1e-12)
    assert "eps>1" in tab["flag"].iloc[2]


def test_missed_impact_flagged():
    t = geometric(0.2, 0.3, 0.9, 14)
    t = np.delete(t, 7)
    tab = impact_table(t)
    assert tab["sequence"].nunique() == 1
    assert "missed?" in tab["flag"].iloc[7]
    assert (tab["flag"].iloc[1:6] == "").all()


def test_double_hit_flagged_or_rejected():
    t = geometric(0.2, 0.3, 0.9, 14)
    extra = np.sort(np.append(t, t[6] + 0.004))  # a 4 ms double hit after impact 7
    gap = impact_table(extra, split="gap")
    assert "double?" in gap["flag"].iloc[7]
    tr = impact_table(extra)  # tracking rejects it and lists it
    assert len(tr) == t.size
    assert tr.attrs["rejected_tau_s"] == pytest.approx([t[6] + 0.004])


def test_drops_split_with_pickup_noise_between(rng):
    a = geometric(1.0, 0.28, 0.92, 25)
    b = geometric(a[-1] + 4.0, 0.27, 0.93, 25)
    clicks = a[-1] + np.array([0.9, 1.7, 2.1])  # pick-up noise
    t = np.concatenate([a, clicks, b])
    tab = impact_table(t)
    main = tab[tab["flag"] != "isolated"]
    assert main["sequence"].nunique() == 2
    for k, ref in zip(sorted(main["sequence"].unique()), (0.92, 0.93), strict=True):
        e = main.loc[main["sequence"] == k, "eps"].dropna().to_numpy()
        np.testing.assert_allclose(e, ref, rtol=1e-9)
    iso = tab[tab["flag"] == "isolated"]
    assert np.allclose(np.sort(iso["tau_s"]), clicks)


def test_echoes_rejected_by_tracking():
    """A room echo 10 ms after every impact is not taken as an impact."""
    t = geometric(0.1, 0.2, 0.94, 30)
    echo = t + 0.0104
    tab = impact_table(np.concatenate([t, echo]), amplitude=np.r_[np.ones(30), 0.5 * np.ones(30)])
    main = tab[tab["sequence"] == 0]
    np.testing.assert_allclose(main["tau_s"].to_numpy()[:25], t[:25])
    np.testing.assert_allclose(main["eps"].to_numpy()[1:24], 0.94, rtol=1e-9)


def test_periodic_clicks_are_not_a_sequence():
    lab = track_sequences(np.arange(20) * 0.1)
    assert np.unique(lab).size == 20  # each its own (isolated) sequence


def test_unresolved_end_flagged():
    t = geometric(0.1, 0.05, 0.8, 12)
    tab = impact_table(t, resolve_s=0.01)
    first = int(np.flatnonzero(np.diff(t) < 0.01)[0]) + 1
    assert all("unresolved" in f for f in tab["flag"].iloc[first:])
    assert "unresolved" not in tab["flag"].iloc[first - 1]


def test_flag_vocabulary_documented():
    t = np.concatenate([geometric(0.1, 0.2, 0.9, 10), [30.0]])
    tab = impact_table(t)
    used = {f for cell in tab["flag"] for f in cell.split(";") if f}
    assert used <= set(FLAGS)


@pytest.mark.parametrize(
    "tau, err, kw, exc",
    [
        ([0.0, 0.1, 0.19], None, {}, None),
        ([], None, {}, None),
        ([0.5], None, {}, None),
        ([0.0, np.nan, 0.2], None, {}, ParameterError),
        ([0.0, 0.1, 0.2], [1e-6, -1e-6, 1e-6], {}, ParameterError),
        ([0.0, 0.1, 0.2], [1e-6, 1e-6], {}, ParameterError),
        ([0.0, 0.1, 0.1], None, {}, ParameterError),
        ([0.0, 0.1, 0.2], None, {"g_mps2": -9.81}, ParameterError),
        ([0.0, 0.1, 0.2], None, {"split": "magic"}, ParameterError),
        ([0.0, 0.1, 0.2], None, {"eps_range": (1.2, 2.0)}, ParameterError),
    ],
)
def test_bad_and_degenerate_inputs(tau, err, kw, exc):
    if exc is None:
        tab = impact_table(tau, err, **kw)
        assert len(tab) == len(tau)
        if len(tau) == 1:
            assert tab["flag"].iloc[0] == "isolated" and np.isnan(tab["dtau_s"].iloc[0])
    else:
        with pytest.raises(exc):
            impact_table(tau, err, **kw)
