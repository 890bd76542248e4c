"""Tests of model/calibration.py: schema, law registry, the asymmetric Laplace distribution."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from scipy import stats

from bouncelab.errors import ParameterError
from model import calibration as cal
from model import laplace
from model.cor import eps_pade14


@pytest.fixture
def paper():
    return cal.paper_calibration()


def test_paper_calibration_matches_the_paper(paper):
    V = np.geomspace(1e-6, 20.0, 50)
    vals = cal.evaluate_calibration(paper, V)
    np.testing.assert_allclose(vals["eps_max"], eps_pade14(V, beta=0.0467), rtol=0, atol=1e-15)
    np.testing.assert_allclose(vals["mean"], 1 - 0.05317 * V**0.16, rtol=0, atol=1e-15)
    # Eq. (48): <eps> = eps_max - (sigma_m - sigma_p), to rounding
    np.testing.assert_allclose(
        vals["eps_max"] - vals["sigma_m"] + vals["sigma_p"], vals["mean"], rtol=0, atol=1e-15
    )
    # the shipped JSON is exactly what build_paper_calibration() makes
    assert paper == cal.validate_calibration(cal.build_paper_calibration())


def test_paper_widths_positive_everywhere_dsmc_goes(paper):
    # V -> 0 (far below any DSMC speed: 8 decades of T at T0 = 1 is g_n ~ 1e-4) up to 1e6 m/s
    V = np.geomspace(1e-300, 1e6, 4000)
    cal.check_positive_widths(paper, V)
    vals = cal.evaluate_calibration(paper, V)
    assert np.all(vals["sigma_m"] > 0) and np.all(vals["sigma_p"] > 0)


def test_paper_width_is_a_small_correction_to_the_cooling_rate(paper):
    # <1 - eps^2> = 1 - <eps>^2 - Var eps; the width changes it by a relative O(V^(4/25))
    V = np.array([1e-8, 1e-4, 1.0])
    v = cal.evaluate_calibration(paper, V)
    var = v["sigma_m"] ** 2 + v["sigma_p"] ** 2
    rel = var / (1 - v["mean"] ** 2)
    assert np.all(rel < 5e-3) and np.all(np.diff(rel) > 0)  # shrinks as V -> 0


def test_roundtrip_file(tmp_path, paper):
    p = tmp_path / "c.json"
    p.write_text(json.dumps(paper))
    assert cal.load_calibration(p) == paper


def _bad(path, value):
    d = cal.build_paper_calibration()
    node = d
    for k in path[:-1]:
        node = node[k]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


@pytest.mark.parametrize(
    "path, value, match",
    [
        (("schema",), "other", "schema"),
        (("version",), 2, "version"),
        (("laws", "sigma_p"), KeyError, "missing law"),
        (("laws", "extra"), {"form": "constant", "params": {"value": 1}}, "unknown law"),
        (("laws", "eps_max", "form"), "pade99", "laws.eps_max.form"),
        (("laws", "eps_max", "params"), {"b": 0.1}, "laws.eps_max.params"),
        (("laws", "eps_max", "params", "beta"), float("nan"), "laws.eps_max.params.beta"),
        (("laws", "eps_max", "params", "beta"), -1.0, "laws.eps_max.params.beta"),
        (("laws", "eps_max", "params", "beta"), "0.04", "laws.eps_max.params.beta"),
        (("laws", "sigma_p", "errors"), {"zz": 1.0}, "laws.sigma_p.errors.zz"),
        (("laws", "sigma_p", "errors"), {"a": -1.0}, "laws.sigma_p.errors.a"),
        (("laws", "mean"), {"form": "eq48", "params": {}}, "at most one"),
        (("laws", "eps_max"), {"form": "eq48", "params": {}}, "eps_max.form"),
        (("laws", "sigma_p", "params", "a"), -0.01, "laws.sigma_"),
        (("laws", "sigma_p", "params", "a"), 0.0, "laws.sigma_p"),
        (("V_range_mps",), [2.0, 1.0], "V_range_mps"),
        (("V_range_mps",), [0.0], "V_range_mps"),
        (("V_range_mps",), None, "V_range_mps"),
        (("source",), "x", "source"),
    ],
)
def test_bad_calibrations_name_the_key(path, value, match):
    with pytest.raises(ParameterError, match=match):
        cal.validate_calibration(_bad(path, value))


def test_good_variants_validate():
    d = cal.build_paper_calibration()
    cal.validate_calibration(d)
    # interfaces.md spelling: "power" with delta/eta means 1 - delta V^eta
    d2 = copy.deepcopy(d)
    d2["laws"]["mean"] = {"form": "power", "params": {"delta": 0.05317, "eta": 0.16}}
    c2 = cal.validate_calibration(d2)
    V = np.geomspace(0.01, 10, 7)
    np.testing.assert_allclose(cal.evaluate_calibration(c2, V)["mean"], 1 - 0.05317 * V**0.16)
    # sigma_p derived instead of sigma_m
    d3 = copy.deepcopy(d)
    d3["laws"]["sigma_m"] = {"form": "power", "params": {"a": 0.07, "b": 0.16}}
    d3["laws"]["sigma_p"] = {"form": "eq48", "params": {}}
    c3 = cal.validate_calibration(d3)
    v3 = cal.evaluate_calibration(c3, V)
    np.testing.assert_allclose(
        v3["eps_max"] - v3["sigma_m"] + v3["sigma_p"], v3["mean"], atol=1e-15
    )


def test_load_errors(tmp_path):
    with pytest.raises(ParameterError, match="not found"):
        cal.load_calibration(tmp_path / "nope.json")
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(ParameterError, match="not valid JSON"):
        cal.load_calibration(p)
    p.write_text("[]")
    with pytest.raises(ParameterError, match="JSON object"):
        cal.load_calibration(p)


def test_numba_laws_equal_numpy_laws(paper):
    codes, params = cal.kernel_arrays(paper)
    vals = cal.evaluate_calibration(paper, np.geomspace(1e-8, 50, 40))
    for i, V in enumerate(np.geomspace(1e-8, 50, 40)):
        e, sm, sp = cal.ald_params(codes, params, V)
        assert e == pytest.approx(vals["eps_max"][i], abs=1e-15)
        assert sm == pytest.approx(vals["sigma_m"][i], abs=1e-15)
        assert sp == pytest.approx(vals["sigma_p"][i], abs=1e-15)


def test_evaluate_single_laws():
    assert cal.evaluate({"form": "power", "params": {"a": 2.0, "b": 0.5}}, 4.0) == pytest.approx(
        4.0
    )
    assert cal.evaluate({"form": "constant", "params": {"value": 0.7}}, [1, 2]).tolist() == [
        0.7,
        0.7,
    ]
    with pytest.raises(ParameterError, match="derived"):
        cal.evaluate({"form": "eq48", "params": {}}, 1.0)
    with pytest.raises(ParameterError, match="V_mps"):
        cal.evaluate({"form": "constant", "params": {"value": 0.7}}, [-1.0])
    with pytest.raises(ParameterError, match="V_mps"):
        cal.evaluate({"form": "constant", "params": {"value": 0.7}}, [np.nan])


ALD_CASES = [(0.9, 0.02, 0.01), (0.95, 0.001, 0.03), (0.0, 1.0, 1.0), (1.2, 0.3, 1e-4)]


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # inside scipy
@pytest.mark.parametrize("e, sm, sp", ALD_CASES)
def test_ald_matches_scipy(e, sm, sp):
    ref = laplace.to_scipy(eps_max=e, sigma_m=sm, sigma_p=sp)
    ref2 = stats.laplace_asymmetric(np.sqrt(sm / sp), loc=e, scale=np.sqrt(sm * sp))
    u = np.concatenate([np.linspace(1e-6, 1 - 1e-6, 1001), [1e-15, 1e-300, 1 - 1e-12]])
    t = ref.ppf(u)
    np.testing.assert_allclose(
        laplace.ald_ppf_array(u, eps_max=e, sigma_m=sm, sigma_p=sp),
        t,
        rtol=0,
        atol=1e-12 * max(1.0, sm, sp) * 40,
    )
    scalar = np.array([laplace.ald_ppf(x, e, sm, sp) for x in u])
    np.testing.assert_allclose(
        scalar,
        laplace.ald_ppf_array(u, eps_max=e, sigma_m=sm, sigma_p=sp),
        rtol=0,
        atol=1e-15 * 800,
    )
    np.testing.assert_allclose(scalar[:1001], ref2.ppf(u[:1001]), rtol=0, atol=1e-12)
    x = np.linspace(e - 20 * sm, e + 20 * sp, 777)
    np.testing.assert_allclose(
        laplace.ald_pdf(x, eps_max=e, sigma_m=sm, sigma_p=sp), ref.pdf(x), rtol=1e-12, atol=1e-300
    )
    np.testing.assert_allclose(
        laplace.ald_cdf(x, eps_max=e, sigma_m=sm, sigma_p=sp), ref.cdf(x), rtol=1e-12, atol=1e-15
    )
    m, v = laplace.ald_moments(eps_max=e, sigma_m=sm, sigma_p=sp)
    assert m == pytest.approx(ref.mean(), abs=1e-12)
    assert v == pytest.approx(ref.var(), rel=1e-12)
    # ppf inverts cdf
    np.testing.assert_allclose(laplace.ald_cdf(t, eps_max=e, sigma_m=sm, sigma_p=sp), u, rtol=1e-9)


def test_ppf_ends_are_finite():
    for u in (0.0, 5e-324, 1e-300, 1.0 - 2**-53, 1.0):
        x = laplace.ald_ppf(u, 0.9, 0.02, 0.01)
        y = laplace.ald_ppf_array(u, eps_max=0.9, sigma_m=0.02, sigma_p=0.01)
        assert np.isfinite(x) and np.isfinite(y) and x == pytest.approx(y, abs=1e-13)
    assert laplace.ald_ppf(0.0, 0.9, 0.02, 0.01) == pytest.approx(
        0.9 + 0.02 * (np.log(5e-324) - np.log(2 / 3))
    )
    assert laplace.ald_ppf(1.0, 0.9, 0.02, 0.01) == pytest.approx(
        0.9 - 0.01 * (np.log(2**-53) - np.log(1 / 3))
    )
    # degenerate widths in the kernel (a law extrapolated too far): no NaN
    assert laplace.ald_ppf(0.3, 0.9, 0.0, 0.01) >= 0.9
    assert laplace.ald_ppf(0.3, 0.9, 0.02, 0.0) <= 0.9
    assert laplace.ald_ppf(0.3, 0.9, 0.0, 0.0) == 0.9


def test_sampling_by_ppf_is_the_ald(rng):
    e, sm, sp = 0.93, 0.015, 0.006
    x = np.array([laplace.ald_ppf(u, e, sm, sp) for u in rng.random(20000)])
    res = stats.kstest(x, laplace.to_scipy(eps_max=e, sigma_m=sm, sigma_p=sp).cdf)
    assert res.pvalue > 1e-3


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"eps_max": np.nan, "sigma_m": 0.1, "sigma_p": 0.1}, "eps_max"),
        ({"eps_max": 0.9, "sigma_m": 0.0, "sigma_p": 0.1}, "sigma_m"),
        ({"eps_max": 0.9, "sigma_m": 0.1, "sigma_p": -1.0}, "sigma_p"),
        ({"eps_max": 0.9, "sigma_m": 0.1, "sigma_p": np.inf}, "sigma_p"),
    ],
)
def test_ald_bad_parameters(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        laplace.ald_pdf(0.5, **kwargs)
    with pytest.raises(ParameterError, match=match):
        laplace.ald_ppf_array(0.5, **kwargs)


@pytest.mark.parametrize("u", [-0.1, 1.5, np.nan])
def test_ppf_bad_u(u):
    with pytest.raises(ParameterError, match="u"):
        laplace.ald_ppf_array(u, eps_max=0.9, sigma_m=0.1, sigma_p=0.1)
