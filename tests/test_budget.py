"""Error budgets (acoustics/budget.py, recording_budget.py, budget_report.py).

Arithmetic, definitions, physics claims, bad input.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from acoustics import budget as B
from acoustics import budget_report as report
from acoustics import recording_budget as RB
from bouncelab.errors import FitError, ParameterError, SceneError
from bouncelab.scene import validate_scene

G = 9.81


# ------------------------------------------------------------------ Eq. (2) arithmetic
def _ballistic_times(V1, eps, n):
    """Impact times of a perfect bounce sequence with constant eps (release at t = 0)."""
    t = [V1 / G]
    v = V1
    for _ in range(n - 1):
        v *= eps
        t.append(t[-1] + 2 * v / G)
    return np.array(t)


def test_eq2_recovers_constant_eps_and_splits_sequences():
    t1 = _ballistic_times(1.3, 0.9, 8)
    t2 = _ballistic_times(1.0, 0.8, 5) + 100.0
    seq = np.r_[np.zeros(8, int), np.ones(5, int)]
    eps = B.eq2_eps(seq, np.r_[t1, t2])
    assert np.isnan(eps[[0, 7, 8, 12]]).all()
    np.testing.assert_allclose(eps[1:7], 0.9, rtol=1e-12)
    np.testing.assert_allclose(eps[9:12], 0.8, rtol=1e-12)


def test_eq2_missing_time_gives_nan_neighbours():
    t = _ballistic_times(1.0, 0.9, 7)
    t[3] = np.nan
    eps = B.eq2_eps(np.zeros(7), t)
    assert np.isnan(eps[[0, 2, 3, 4, 6]]).all()
    np.testing.assert_allclose(eps[[1, 5]], 0.9, rtol=1e-12)
    assert np.isnan(B.eq2_eps([0, 0], [0.1, 0.2])).all()
    assert B.eq2_eps([], []).shape == (0,)


def test_merge_close_contacts_keeps_first_contact():
    df = pd.DataFrame(
        {
            "sequence": [0, 0, 0, 0, 1],
            "i": [1, 2, 3, 4, 1],
            "t_s": [0.1, 0.3, 0.3004, 0.5, 0.1],
            "V_mps": [1.0, 0.9, 0.01, 0.8, 1.0],
        }
    )
    out = B.merge_close_contacts(df, merge_s=1e-3)
    assert out["t_s"].tolist() == [0.1, 0.3, 0.5, 0.1]
    assert out["V_mps"].tolist() == [1.0, 0.9, 0.8, 1.0]
    assert out["n_contacts"].tolist() == [1, 2, 1, 1]
    assert len(B.merge_close_contacts(df.iloc[:0])) == 0


def test_bin_errors_definitions():
    rng = np.random.default_rng(1)
    V = np.r_[np.full(400, 0.3), np.full(400, 0.8), np.full(3, 1.2)]
    ref = np.where(V < 0.5, 0.97, 0.95)
    err = np.where(V < 0.5, 2e-3, -1e-3) + rng.normal(0, 1e-3, V.size)
    st = B.bin_errors(V, err, ref, np.array([0.1, 0.5, 1.0, 1.5]), min_per_bin=5)
    assert st["n"] == [400, 400, 3]
    sel = V == 0.3
    assert st["eps_bias"][0] == pytest.approx(err[sel].mean(), rel=1e-12)
    assert st["eps_std"][0] == pytest.approx(err[sel].std(ddof=1), rel=1e-12)
    assert st["rel_err_1m_eps"][0] == pytest.approx(
        math.hypot(err[sel].mean(), err[sel].std(ddof=1)) / 0.03, rel=1e-12
    )
    assert st["eps_ref"][1] == pytest.approx(0.95)
    assert math.isnan(st["eps_std"][2]) and math.isnan(st["rel_err_1m_eps"][2])
    assert st["V_mps"][0] == pytest.approx(math.sqrt(0.05))


# ------------------------------------------------------------------------- scenes
BALL = {"radius_m": 0.001, "density_kgpm3": 2500.0, "beta": 0.0467}
DROP = {"height_m": 0.05, "count": 2, "v_min_mps": 0.3}


def _scene(**sections):
    raw = {"ball": dict(BALL), "drop": dict(DROP)}
    raw.update(sections)
    return validate_scene(raw)


@pytest.mark.parametrize(
    "sections, expected",
    [
        ({}, []),
        ({"air": {}}, ["air_drag"]),
        ({"eccentricity": {"L_over_R": 0.02}}, ["eccentricity"]),
        ({"eccentricity": {"L_over_R": 0.02}, "plate": {}}, ["location", "eccentricity"]),
        ({"plate": {}}, []),  # a perfect sphere dropped straight down never moves sideways
        ({"recording": {}, "plate": {}}, ["timing"]),
        (
            {"roughness": {"n_asperities": 1000, "asperity_radius_m": 1e-6}, "air": {}},
            ["air_drag", "roughness"],
        ),
    ],
)
def test_declared_sources(sections, expected):
    assert B.declared_sources(_scene(**sections)) == expected


def test_json_schema_is_exact():
    part = {
        "V_mps": [0.5],
        "n": [10],
        "eps_bias": [0.0],
        "eps_bias_err": [0.0],
        "eps_std": [1e-3],
        "eps_ref": [0.95],
        "rel_err_1m_eps": [0.02],
        "seconds": 0.1,
        "info": {},
    }
    obj = report.budget_json({"sources": {"wear": part, "air_drag": part}, "total": part})
    assert set(obj) == {"sources", "total"}
    assert set(obj["sources"]) == {"wear", "air_drag"}
    for p in [*obj["sources"].values(), obj["total"]]:
        assert set(p) == {"V_mps", "eps_bias", "eps_std", "rel_err_1m_eps", "seconds"}


# ------------------------------------------------------------------ real recordings
def _recording_table(rng, *, n, sigma_t, sigma_p, delta=0.05, eta=0.16):
    V = np.geomspace(0.2, 1.2, n)
    eps = 1 - delta * V**eta + rng.normal(0, sigma_t, n) + rng.normal(0, sigma_p, n)
    return pd.DataFrame(
        {
            "sequence": 0,
            "i": np.arange(n) + 2,
            "V_mps": V,
            "eps": eps,
            "eps_err": np.full(n, sigma_t),
            "flag": "",
        }
    )


def test_recording_budget_timing_explains_all(rng):
    rb = RB.recording_budget(_recording_table(rng, n=3000, sigma_t=1e-3, sigma_p=0.0))
    o = rb["overall"]
    assert o["timing_explains_all"] is True
    assert o["eps_pick_std"] == pytest.approx(1e-3, rel=1e-12)
    assert o["eps_resid_std"] == pytest.approx(1e-3, rel=0.05)
    assert o["particle_upper"] < 0.4e-3  # ≈95 % bound, well below the timing part
    assert "explains all" in rb["verdict"]
    assert rb["fit"]["eta"] == pytest.approx(0.16, abs=0.02)


def test_recording_budget_finds_the_particle_part(rng):
    rb = RB.recording_budget(_recording_table(rng, n=3000, sigma_t=1e-3, sigma_p=3e-3))
    o = rb["overall"]
    assert o["timing_explains_all"] is False
    assert abs(o["particle_std"] - 3e-3) < 3 * o["particle_std_err"]
    assert o["particle_std_err"] < 1e-4
    assert all(x is False for x in rb["timing_explains_all"])
    assert "left for the particle" in rb["verdict"]


def test_recording_budget_ignores_flagged_and_missing_rows(rng):
    tab = _recording_table(rng, n=200, sigma_t=1e-3, sigma_p=0.0)
    bad = tab.iloc[:20].copy()
    bad["eps"] = 5.0  # a missed impact doubles an interval: flagged, must not count
    bad["flag"] = "missed?"
    bad["sequence"] = 1
    nan = tab.iloc[:5].copy()
    nan["eps"] = np.nan
    nan["sequence"] = 2
    rb = RB.recording_budget(pd.concat([tab, bad, nan], ignore_index=True))
    assert rb["n_used"] == 200 and rb["n_rows"] == 225
    assert rb["overall"]["eps_resid_std"] < 2e-3
    # a suspicious flight spoils both ε that use it: the impact before is dropped too
    tab.loc[50, "flag"] = "double?"
    tab.loc[120, "flag"] = "eps>1"  # legitimate measurement: kept
    assert RB.recording_budget(tab)["n_used"] == 198


@pytest.mark.parametrize(
    "table, err",
    [
        ("not a table", ParameterError),
        (pd.DataFrame({"V_mps": [1.0], "eps": [0.9]}), ParameterError),
        (pd.DataFrame({"V_mps": [1.0] * 3, "eps": [0.9] * 3, "eps_err": [1e-4] * 3}), FitError),
        (pd.DataFrame({"V_mps": [np.nan] * 9, "eps": [0.9] * 9, "eps_err": [1e-4] * 9}), FitError),
        (pd.DataFrame(columns=["V_mps", "eps", "eps_err"]), FitError),
    ],
)
def test_recording_budget_bad_input(table, err):
    with pytest.raises(err):
        RB.recording_budget(table)


def test_recording_budget_good_input_beside_bad(rng):
    rb = RB.recording_budget(_recording_table(rng, n=40, sigma_t=1e-3, sigma_p=0.0), V_bins=2)
    assert len(rb["V_mps"]) == 2 and sum(rb["n"]) == 40
    with pytest.raises(ParameterError):
        RB.recording_budget(_recording_table(rng, n=40, sigma_t=1e-3, sigma_p=0.0), V_bins=0)
    assert "Verdict" in report.recording_markdown(rb)
    assert set(report.recording_json(rb)["sources"]) == {"timing"}


def test_recording_budget_default_bins_span_the_measured_speeds(rng):
    """V_bins=None is the default: 4 logarithmic bins over the measured V range."""
    tab = _recording_table(rng, n=200, sigma_t=1e-3, sigma_p=0.0)
    rb = RB.recording_budget(tab, V_bins=None)
    assert rb["V_mps"] == RB.recording_budget(tab)["V_mps"] and len(rb["V_mps"]) == 4
    V = tab["V_mps"].to_numpy(float)
    assert V.min() < rb["V_mps"][0] < rb["V_mps"][-1] < V.max() and sum(rb["n"]) == 200


# --------------------------------------------------------------------- bad scenes
@pytest.mark.parametrize(
    "kwargs, err",
    [
        ({"sources": ["eccentricity"]}, ParameterError),  # not declared by this scene
        ({"sources": ["nonsense"]}, ParameterError),
        ({"V_bins": 0}, ParameterError),
        ({"V_bins": [1.0, 0.5]}, ParameterError),
        ({"V_bins": [0.1, np.nan]}, ParameterError),
        ({"min_per_bin": 1}, ParameterError),
        ({"merge_s": -1.0}, ParameterError),
        ({"rng": 3}, ParameterError),
    ],
)
def test_error_budget_bad_arguments(kwargs, err):
    scene = _scene(air={})
    kw = {"rng": np.random.default_rng(0), **kwargs}
    with pytest.raises(err):
        B.error_budget(scene, **kw)


def test_error_budget_bad_scenes():
    with pytest.raises(ParameterError):
        B.error_budget("scene.toml", rng=np.random.default_rng(0))
    with pytest.raises(SceneError):
        B.error_budget({"drop": dict(DROP)}, rng=np.random.default_rng(0))
    scene = _scene()
    scene["drop"]["v_min_mps"] = 5.0  # above the first impact speed of a 5 cm drop
    with pytest.raises(SceneError):
        B.error_budget(scene, rng=np.random.default_rng(0))


# ------------------------------------------------------- end-to-end physics, per source
PINGPONG = {"radius_m": 0.02, "mass_kg": 0.0027, "beta": 0.0467}


def _run(scene, seed=7, **kw):
    return B.error_budget(scene, rng=np.random.default_rng(seed), keep_impacts=True, **kw)


def test_ideal_measurement_is_exact():
    """Wear at rate 0 is the ideal perfect sphere: Eq. (2) on its impact times is Eq. (9)."""
    r = _run(_scene(wear={"beta_rate_per_impact": 0.0}), total=False)
    imp = r["sources"]["wear"]["impacts"]
    assert np.isfinite(imp["err"]).sum() > 20
    assert np.nanmax(np.abs(imp["err"])) < 1e-12
    assert np.nanmax(np.abs(r["sources"]["wear"]["eps_std"])) < 1e-12


def test_air_drag_row_is_the_eq2_bias_of_drag_flights():
    """err_i = T(V'_i)/T(V'_{i-1}) − V'_i/V_i with T the drag flight time of model/drag.py."""
    from model.drag import drag_constants, vertical_flight_time

    scene = validate_scene(
        {"ball": PINGPONG, "air": {}, "drop": {"height_m": 0.3, "count": 2, "v_min_mps": 0.4}}
    )
    r = _run(scene, total=False)
    part = r["sources"]["air_drag"]
    imp = part["impacts"]
    k1, k2 = drag_constants(mass_kg=PINGPONG["mass_kg"], radius_m=PINGPONG["radius_m"])
    T = vertical_flight_time(imp["Vpost_mps"].to_numpy(), k1=k1, k2=k2)
    same = imp["sequence"].to_numpy()[1:] == imp["sequence"].to_numpy()[:-1]
    expect = np.full(len(imp), np.nan)
    expect[1:][same] = (
        T[1:][same] / T[:-1][same] - (imp["Vpost_mps"] / imp["V_mps"]).to_numpy()[1:][same]
    )
    ok = np.isfinite(imp["err"].to_numpy())
    assert ok.sum() > 20
    # RK4 flights of the simulation against the closed-form flights of model/drag.py
    np.testing.assert_allclose(imp["err"].to_numpy()[ok], expect[ok], rtol=0, atol=2e-7)
    bias = np.array(part["eps_bias"])
    good = np.isfinite(bias)
    assert good.sum() >= 3
    assert np.all(bias[good] < 0)  # drag shortens the flight after more than before
    assert np.all(np.diff(np.abs(bias[good])) > 0)  # and more so at high speed


def test_wear_row_is_the_drift_of_beta():
    rate = 2e-4
    r = _run(_scene(wear={"beta_rate_per_impact": rate}), total=False)
    imp = r["sources"]["wear"]["impacts"]
    from model.cor import eps_pade14

    beta0 = BALL["beta"]
    beta = imp["beta"].to_numpy()
    assert beta[0] >= beta0 and np.all(np.diff(beta) > 0)  # grows over the run
    V = imp["V_mps"].to_numpy()
    expect = np.array([eps_pade14(v, beta=b) for v, b in zip(V, beta, strict=True)]) - eps_pade14(
        V, beta=beta0
    )
    ok = np.isfinite(imp["err"].to_numpy())
    np.testing.assert_allclose(imp["err"].to_numpy()[ok], expect[ok], rtol=0, atol=1e-12)
    assert np.all(
        np.array(r["sources"]["wear"]["eps_bias"])[np.isfinite(r["sources"]["wear"]["eps_bias"])]
        < 0
    )


def _ecc_plate_scene(wave_speed):
    return validate_scene(
        {
            "ball": {"radius_m": 0.003, "density_kgpm3": 2500.0, "beta": 0.0467},
            "eccentricity": {"L_over_R": 0.02},
            "drop": {"height_m": [0.09, 0.1], "count": 3, "v_min_mps": 0.15},
            "plate": {"length_x_m": 0.6, "length_y_m": 0.6, "wave_speed_mps": wave_speed},
        }
    )


def test_location_row_scales_with_travel_time():
    """Travel delays d/c enter ε linearly: doubling the wave speed halves the error."""
    slow = _run(_ecc_plate_scene(300.0), sources=["location"], total=False)
    fast = _run(_ecc_plate_scene(600.0), sources=["location"], total=False)
    e1 = slow["sources"]["location"]["impacts"]["err"].to_numpy()
    e2 = fast["sources"]["location"]["impacts"]["err"].to_numpy()
    ok = np.isfinite(e1) & (np.abs(e1) > 1e-9)
    assert ok.sum() > 20
    np.testing.assert_allclose(e1[ok] / e2[ok], 2.0, rtol=2e-3)  # first order in d/c
    info = slow["sources"]["location"]["info"]
    assert info["travel_time_spread_s"] > 0
    assert list(slow["sources"]) == ["location"]


def _glass_bead(count=30):
    return validate_scene(
        {
            "ball": {"radius_m": 0.003, "density_kgpm3": 2500.0, "beta": 0.0467},
            "eccentricity": {"L_over_R": 0.02},
            "drop": {"height_m": [0.09, 0.1], "count": count, "v_min_mps": 0.1},
        }
    )


def test_eccentric_glass_bead_sigma_is_a_few_per_mille():
    """Sec. 2.3.2 / Fig. 9: L/R̃ = 0.02 glass bead, σ ≈ 1…5 × 10⁻³, rising towards small V.

    Reduced size: 30 drops of a bead released at rest in a random orientation.
    """
    r = B.error_budget(_glass_bead(), rng=np.random.default_rng(11), total=False)
    part = r["sources"]["eccentricity"]
    std = np.array(part["eps_std"])
    rel = np.array(part["rel_err_1m_eps"])
    assert np.all(np.isfinite(std)) and min(part["n"]) >= 50
    assert np.all((std[:3] > 1e-3) & (std[:3] < 1e-2))  # a few 1e-3 below 0.4 m/s
    assert std[0] > 3 * std[-1]  # σ rises towards small V (Fig. 9)
    # the relative error of 1 − ε is several per cent (20–50 % is NOT reached: next test)
    assert np.all(rel[:3] > 0.02)
    assert abs(part["eps_bias"][0]) < 3 * part["eps_bias_err"][0] + 1e-4


@pytest.mark.xfail(
    strict=True,
    reason=(
        "seed paper Sec. 2.3.2: 20-50 % of 1 - eps for L/R~ = 0.02. Measured (model/ dumbbell, "
        "beta = 0.0467, so 1 - eps = 0.035-0.05; 30 drops, seed 11): 6.2, 4.6, 3.4 % at "
        "V = 0.12, 0.19, 0.30 m/s (sigma 2.2, 1.8, 1.4e-3 via Eq. (2); "
        "4.0, 2.6, 1.6e-3 via Eq. (1)); "
        "20 % would need sigma >= 7e-3 or 1 - eps <= 0.015"
    ),
)
def test_eccentric_glass_bead_reaches_20_to_50_percent():
    r = B.error_budget(_glass_bead(), rng=np.random.default_rng(11), total=False)
    rel = np.array(r["sources"]["eccentricity"]["rel_err_1m_eps"])
    assert 0.2 <= rel[0] <= 0.5


def test_only_declared_sources_and_reproducible_subsets():
    scene = validate_scene(
        {
            "ball": PINGPONG,
            "air": {},
            "wear": {"beta_rate_per_impact": 1e-4},
            "drop": {"height_m": 0.3, "count": 2, "v_min_mps": 0.4},
        }
    )
    full = B.error_budget(scene, rng=np.random.default_rng(5))
    assert list(full["sources"]) == ["air_drag", "wear"]
    assert full["total"]["info"]["sources"] == ["air_drag", "wear"]
    one = B.error_budget(scene, rng=np.random.default_rng(5), sources=["wear"], total=False)
    assert list(one["sources"]) == ["wear"] and one["total"] is None
    assert one["sources"]["wear"]["eps_bias"] == full["sources"]["wear"]["eps_bias"]
    # drag and wear bias add up (to first order) in the total
    tb = np.array(full["total"]["eps_bias"])
    sb = np.array(full["sources"]["air_drag"]["eps_bias"]) + np.array(
        full["sources"]["wear"]["eps_bias"]
    )
    ok = np.isfinite(tb) & np.isfinite(sb)
    np.testing.assert_allclose(tb[ok], sb[ok], rtol=0.05)
    md = report.budget_markdown(full)
    assert "| air_drag |" in md and "| wear |" in md and "**total**" in md
    assert "eccentricity" not in md and "timing" not in md.split("\n\n")[1]
    obj = report.budget_json(full)
    assert set(obj["sources"]) == {"air_drag", "wear"}
    assert len(obj["total"]["V_mps"]) == len(full["V_edges_mps"]) - 1


# ---------------------------------------------------------------------- timing
def test_timing_row_propagates_a_known_onset_jitter(monkeypatch):
    """With a stand-in detector (true arrivals + Gaussian jitter σ_t; the samples are not
    rendered) the timing std is the
    Eq. (2) propagation of σ_t (acoustics.sequence.eps_and_error)."""
    import acoustics.pipeline
    import acoustics.synth
    from acoustics.sequence import eps_and_error

    sigma_t = 2e-6
    real_render = acoustics.synth.render_recording
    seen = {}

    def render(impacts, scene, *, rng):
        _blocks, fs, truth = real_render(impacts, scene, rng=rng)
        seen["truth"] = truth
        return np.zeros(10), fs, truth

    def analyse(x, *, fs_Hz, method, settings=None, **kw):
        tau = np.sort(seen["truth"]["tau_s"].to_numpy())
        jit = np.random.default_rng(3).normal(0.0, sigma_t, tau.size)
        return pd.DataFrame({"tau_s": tau + jit, "tau_err_s": np.full(tau.size, sigma_t)})

    monkeypatch.setattr(acoustics.synth, "render_recording", render)
    monkeypatch.setattr(acoustics.pipeline, "detect_with_errors", analyse)
    scene = _scene(plate={}, recording={"sample_rate_Hz": 96000})
    scene["drop"]["count"] = 6
    r = _run(scene, sources=["timing"], total=False)
    part = r["sources"]["timing"]
    assert part["info"]["n_missed"] == 0 and part["info"]["n_spurious"] == 0
    imp = part["impacts"]
    pred = np.full(len(imp), np.nan)
    for _, g in imp.groupby("sequence"):
        pred[g.index] = eps_and_error(g["t_s"].to_numpy(), np.full(len(g), sigma_t))[4]
    z = (imp["err"] / pred).to_numpy()
    z = z[np.isfinite(z)]
    assert z.size > 100
    # errors normalised by the propagated σ: unit std (neighbours share times: ±15 %)
    assert np.std(z) == pytest.approx(1.0, abs=0.15)
    assert abs(np.mean(z)) < 0.2
    assert part["info"]["eps_err_coverage"] == pytest.approx(0.68, abs=0.07)


def _clean_96k_glass(count=3):
    from bouncelab.scene import load_scene

    scene = load_scene(
        Path(__file__).resolve().parents[1] / "sample_data" / "eccentric_glass_budget.toml"
    )
    assert "noise" not in scene and scene["recording"]["sample_rate_Hz"] == 96000
    scene["drop"]["count"] = count
    return scene


def test_timing_row_of_a_clean_96k_recording():
    """Real synthesiser + real detector: nearly every onset found, the row is finite.
    On the ``modal`` field ([plate] field; the coherent default:
    test_timing_row_on_the_coherent_field)."""
    scene = _clean_96k_glass()
    scene["plate"]["field"] = "modal"
    r = B.error_budget(scene, rng=np.random.default_rng(2), sources=["timing"], total=False)
    part = r["sources"]["timing"]
    info = part["info"]
    assert info["fs_Hz"] == 96000
    assert info["n_missed"] <= 0.05 * info["n_impacts"]
    assert np.isfinite(part["eps_std"]).sum() >= 4
    assert info["onset_jitter_s"] < 1e-3
    # the detector's own eps_err (what --recording relies on) is roughly calibrated
    assert 0.4 < info["eps_err_coverage"] < 0.95


def _timing_row(field, seed):
    scene = _clean_96k_glass()
    scene["plate"]["field"] = field
    return B.error_budget(scene, rng=np.random.default_rng(seed), sources=["timing"], total=False)[
        "sources"
    ]["timing"]


@pytest.mark.parametrize("seed", [2, 3])
def test_timing_row_on_the_coherent_field(seed):
    """The coherent field (sharp onset at the true arrival): the onsets are picked ~12 us
    after it with ~2 us jitter (measured 12.3, 12.4 us and 2.2, 2.0 us at seeds 2, 3;
    the modal field: 129 us and 14.6, 16.1 us)."""
    part = _timing_row("coherent", seed)
    info = part["info"]
    assert info["n_missed"] <= 0.05 * info["n_impacts"]
    assert 0.0 < info["onset_offset_median_s"] < 20e-6
    assert info["onset_jitter_s"] < 4e-6
    modal = _timing_row("modal", seed)["info"]
    assert info["onset_jitter_s"] < 0.25 * modal["onset_jitter_s"]


def test_eps_err_is_roughly_calibrated_on_the_coherent_field():
    assert 0.4 < _timing_row("coherent", 2)["info"]["eps_err_coverage"] < 0.95


@pytest.mark.xfail(
    strict=True,
    reason=(
        "issue 5: the timing part of a clean 96 kHz recording should be orders of magnitude "
        "below the eccentricity part. Measured (acoustics.onset 'aic' on the acoustics.synth glass "
        "plate, coherent field, default 1 % detuning, 3 drops, seed 2): timing/eccentricity std = "
        "0.070, 0.043, 0.039, 0.021, 0.022, 0.018 at V = 0.12 ... 1.1 m/s (ideal plate, seed 2: "
        "0.061, 0.075, 0.035, 0.018, 0.022, 0.018; seed 3: 0.13, 0.13, 0.077, 0.061, 0.044, "
        "0.024), onset jitter 2.0-2.2 us std: one to two orders, not below 0.01. (Modal field, "
        "seed 2: 0.66, 0.77, 0.22, 0.025, 0.012, 0.028, jitter 14.6 us.)"
    ),
)
def test_timing_is_orders_of_magnitude_below_eccentricity():
    r = B.error_budget(
        _clean_96k_glass(),
        rng=np.random.default_rng(2),
        sources=["timing", "eccentricity"],
        total=False,
    )
    t = np.array(r["sources"]["timing"]["eps_std"])
    e = np.array(r["sources"]["eccentricity"]["eps_std"])
    ok = np.isfinite(t) & np.isfinite(e)
    assert ok.sum() >= 4
    assert np.all(t[ok] < 0.01 * e[ok])


def test_recording_budget_outliers_are_named_not_fitted(rng):
    tab = _recording_table(rng, n=400, sigma_t=1e-3, sigma_p=0.0)
    clean = RB.recording_budget(tab)
    tab.loc[::40, "eps"] += 0.3  # 10 wild values (another ball, a rattle)
    rb = RB.recording_budget(tab)
    assert rb["fit"]["delta"] == pytest.approx(clean["fit"]["delta"], rel=0.05)
    assert rb["fit"]["eta"] == pytest.approx(clean["fit"]["eta"], abs=0.02)
    o = rb["overall"]
    assert o["eps_resid_robust_std"] == pytest.approx(1e-3, rel=0.15)
    assert o["eps_resid_std"] > 20 * o["eps_resid_robust_std"]
    assert "outliers" in rb["verdict"]
    assert "outliers" not in clean["verdict"]


def test_recording_budget_smooth_choices(rng):
    """The running median follows any smooth trend; the power law only its own form."""
    n = 3000
    V = np.geomspace(0.2, 1.0, n)
    trend = 0.98 - 0.05 * (V - 0.6) ** 2  # falls towards both ends: not 1 − δV^η
    tab = pd.DataFrame(
        {"V_mps": V, "eps": trend + rng.normal(0, 1e-3, n), "eps_err": np.full(n, 1e-3)}
    )
    med = RB.recording_budget(tab)
    assert med["smooth"] == "median"
    assert med["overall"]["eps_resid_std"] == pytest.approx(1e-3, rel=0.05)
    assert med["overall"]["timing_explains_all"] is True
    pw = RB.recording_budget(tab, smooth="power")
    assert pw["overall"]["eps_resid_std"] > 2e-3  # the trend leaks into the residual
    pure = _recording_table(rng, n=n, sigma_t=1e-3, sigma_p=0.0)
    assert RB.recording_budget(pure, smooth="power")["overall"]["eps_resid_std"] == pytest.approx(
        1e-3, rel=0.05
    )
    with pytest.raises(ParameterError):
        RB.recording_budget(tab, smooth="spline")


def test_loo_running_median_leaves_the_point_out():
    V = np.arange(12.0)
    eps = np.zeros(12)
    eps[5] = 100.0
    m = RB.loo_running_median(V, eps, k=4)
    assert m[5] == 0.0  # its own value is not in its window
    assert np.all(m[[0, 11]] == 0.0)


def test_recording_budget_overestimated_pick_error(rng):
    """eps_err three times the real scatter: the bound falls back on the scatter itself."""
    tab = _recording_table(rng, n=1000, sigma_t=1e-3, sigma_p=0.0)
    tab["eps_err"] = 3e-3
    o = RB.recording_budget(tab)["overall"]
    assert o["timing_explains_all"] is True
    assert o["particle_upper"] == pytest.approx(o["eps_resid_std"] + 2 * o["eps_resid_std_err"])


def test_figures_return_figures(rng):
    from matplotlib.figure import Figure

    from acoustics.figures_budget import budget_figure, recording_budget_figure

    r = B.error_budget(_scene(wear={"beta_rate_per_impact": 1e-4}), rng=np.random.default_rng(0))
    fig = budget_figure(r, title="t")
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    assert all(ax.get_yscale() == "log" for ax in fig.axes)
    tab = _recording_table(rng, n=60, sigma_t=1e-3, sigma_p=1e-3)
    fig2 = recording_budget_figure(tab, RB.recording_budget(tab))
    assert isinstance(fig2, Figure) and fig2.axes[1].get_yscale() == "log"


# ------------------------------------------------------------------ issue 11 regression
# The scene of issue 11: no [plate] section, so the synthesiser's default 0.3 m plate is
# used; a dumbbell that wanders off it used to crash the budget with "the synthesiser's
# table lost impacts (sequence, i)" (budget only cut off-plate impacts when [plate] was
# given, the synthesiser always does).
ISSUE11_SCENE = """
[ball]
radius_m = 0.001
density_kgpm3 = 2500
beta = 0.02
[eccentricity]
L_over_R = 0.02
[drop]
height_m = [0.09, 0.10]
count = 40
v_min_mps = 0.1
[recording]
sample_rate_Hz = 96000
"""


def test_budget_cuts_drops_that_leave_the_default_plate(monkeypatch):
    import tomllib

    scene = validate_scene(tomllib.loads(ISSUE11_SCENE))
    scene["drop"]["count"] = 2
    real = B._simulate

    def wandering(sc, rng):
        df = real(sc, rng)
        # the second drop's ball rolls off the plate after its third impact
        last = (df["sequence"] == df["sequence"].max()) & (df["i"] >= 3)
        df.loc[last, "x_m"] = 1.0
        return df

    monkeypatch.setattr(B, "_simulate", wandering)
    res = B.error_budget(scene, rng=np.random.default_rng(0), sources=["timing"], total=False)
    assert res["sources"]["timing"]["info"]["n_drops_off_plate"] == 1


@pytest.mark.slow
def test_budget_of_the_issue11_scene_runs():
    import tomllib

    scene = validate_scene(tomllib.loads(ISSUE11_SCENE))
    res = B.error_budget(scene, rng=np.random.default_rng(0))
    assert "timing" in res["sources"]
