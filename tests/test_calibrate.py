"""Tests of model/calibrate.py: smooth laws from per-bin ALD fits, the calibration file.

Statistical claims: the paper's delta and eta (and beta) are recovered within their 95 %
confidence intervals from paper-like simulated data; the coverage of those intervals over
40 independent data sets is >= 0.85 (binomial sd 0.034 at a true 0.95; the error inflation
by sqrt(chi2/dof) makes them if anything conservative).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from bouncelab.errors import FitError, ParameterError
from bouncelab.outputs import write_json
from model.calibrate import _bin_averaged, calibrate, fit_laws
from model.calibration import (
    PAPER_BETA,
    PAPER_DELTA,
    PAPER_ETA,
    law_power_mean,
    load_calibration,
    paper_calibration,
    sample_bouncing,
    validate_calibration,
)

Z95 = 1.959964


def _z(law, name, truth):
    return (law["params"][name] - truth) / law["errors"][name]


def test_sample_bouncing_is_paper_like(rng):
    V, eps = sample_bouncing(paper_calibration(), n_sequences=200, rng=rng)
    assert V.size == eps.size > 200 * 30
    assert V.min() >= 0.1 and V.max() < 1.5  # eps > 1 happens
    # speeds are spread like a bouncing experiment: more impacts at low speed
    assert np.sum(V < 0.4) > np.sum(V > 1.0)
    with pytest.raises(ParameterError):
        sample_bouncing(paper_calibration(), n_sequences=0, rng=rng)
    with pytest.raises(ParameterError):
        sample_bouncing(paper_calibration(), n_sequences=5, rng=None)


def test_paper_like_data_gives_back_delta_eta_beta(rng, tmp_path):
    V, eps = sample_bouncing(paper_calibration(), n_sequences=1500, rng=rng)
    cal = calibrate(V, eps, bins=12, n_boot=100, rng=rng, source={"files": ["simulated"]})
    mean, emax = cal["laws"]["mean"], cal["laws"]["eps_max"]
    assert mean["form"] == "power_mean" and emax["form"] == "pade14"
    assert abs(_z(mean, "eta", PAPER_ETA)) < Z95
    assert abs(_z(mean, "delta", PAPER_DELTA)) < Z95
    assert abs(_z(emax, "beta", PAPER_BETA)) < Z95
    # the errors are small enough to mean something: eta to better than 3 %
    assert mean["errors"]["eta"] < 0.03 * PAPER_ETA
    for k in ("sigma_m", "sigma_p"):
        law = cal["laws"][k]
        assert law["form"] == "power" and law["params"]["a"] > 0
        assert set(law["errors"]) == {"a", "b"}
    # sigma_p of the paper calibration is a power law: recovered too
    assert abs(_z(cal["laws"]["sigma_p"], "b", PAPER_ETA)) < 3
    src = cal["source"]
    assert src["files"] == ["simulated"] and src["n_points"] == V.size
    assert len(src["bins"]) == 12 and src["eq48_max_residual"] < 2e-3
    assert cal["V_range_mps"][0] == pytest.approx(V.min())
    # file round trip through E's schema validation
    write_json(cal, tmp_path / "c.json")
    back = load_calibration(tmp_path / "c.json")
    assert back["laws"] == cal["laws"]
    assert validate_calibration(back) == back


def test_confidence_interval_coverage(rng):
    """40 data sets of 400 drops: coverage of the 95 % CIs of eta, delta, beta."""
    cal0 = paper_calibration()
    z = []
    for _ in range(40):
        V, eps = sample_bouncing(cal0, n_sequences=400, rng=rng)
        cal = calibrate(V, eps, bins=10, n_boot=30, rng=rng)
        m, e = cal["laws"]["mean"], cal["laws"]["eps_max"]
        z.append([_z(m, "eta", PAPER_ETA), _z(m, "delta", PAPER_DELTA), _z(e, "beta", PAPER_BETA)])
    z = np.abs(np.array(z))
    coverage = (z < Z95).mean(axis=0)
    assert np.all(coverage >= 0.85), coverage


def test_bin_average_removes_curvature_bias():
    nodes = [np.linspace(0.1, 0.2, 201), np.linspace(0.5, 0.7, 201)]
    model = _bin_averaged(law_power_mean, nodes)
    got = model(None, PAPER_DELTA, PAPER_ETA)
    ref = [np.mean(law_power_mean(a, PAPER_DELTA, PAPER_ETA)) for a in nodes]
    np.testing.assert_allclose(got, ref, rtol=1e-15)
    # and it differs from the value at the mean speed (the bias being removed)
    at_mean = law_power_mean(np.array([0.15, 0.6]), PAPER_DELTA, PAPER_ETA)
    assert got[0] - at_mean[0] > 5e-5


def test_evaluate_gives_the_paper_laws_in_closed_form():
    """The laws the fits use as models (model.calibration.law_*) are those of the file."""
    from model.calibration import evaluate
    from model.cor import eps_pade14

    V = np.linspace(0.1, 1.4, 7)
    laws = paper_calibration()["laws"]
    np.testing.assert_allclose(
        evaluate(laws["mean"], V), 1.0 - PAPER_DELTA * V**PAPER_ETA, rtol=1e-14
    )
    np.testing.assert_allclose(
        evaluate(laws["sigma_p"], V), 0.25 * PAPER_DELTA * V**PAPER_ETA, rtol=1e-14
    )
    np.testing.assert_allclose(
        evaluate(laws["eps_max"], V), eps_pade14(V, beta=PAPER_BETA), rtol=1e-14
    )


def _table(V, **cols):
    n = len(V)
    base = {
        "V_mean": V,
        "eps_max": np.full(n, 0.95),
        "sigma_m": np.full(n, 0.01),
        "sigma_p": np.full(n, 0.01),
        "mean": np.full(n, 0.95),
    }
    base.update(cols)
    return pd.DataFrame(base)


@pytest.mark.parametrize(
    "table",
    [
        _table([0.2, 0.5]),  # too few bins
        _table([0.0, 0.5, 0.9]),  # V = 0: power law singular
        _table([0.2, 0.5, 0.9], sigma_m=np.array([-0.01, -0.02, -0.01])),  # no positive width
    ],
)
def test_fit_laws_bad(table):
    with pytest.raises(FitError):
        fit_laws(table)


def test_calibrate_errors(rng):
    V = rng.uniform(0.1, 1.0, 100)
    eps = 0.9 + 0.01 * rng.laplace(size=100)
    with pytest.raises(ParameterError):
        calibrate(V, eps, rng=None)
    with pytest.raises(FitError):  # 100 points in 12 bins: every bin below 20 -> no law bins
        calibrate(V, eps, bins=12, n_boot=20, rng=rng)
    with pytest.raises(FitError):
        calibrate([], [], n_boot=20, rng=rng)
