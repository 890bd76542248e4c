"""Round trip: synthesise a multi-drop recording, analyse it, compare with the truth.

``bouncelab analyse`` (acoustics.pipeline.analyse_recording) must find every impact of
every drop, keep the drops apart, and report eps with a calibrated uncertainty: about
68 % of the true eps (from the true arrival times, Eq. (2)) lie within +-eps_err. With
~170 eps values whose errors are correlated between neighbours (they share impact
times) the coverage fraction is tested in [0.55, 0.80] (68 % +- ~3.5 binomial sigma).

Two renderings ([plate] field, acoustics.synth): eps_err (from acoustics.uncertainty) is
tested on both; the ``"coherent"`` field (sharp onset at the true arrival) is where the
per-impact timing is checked against the truth.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from acoustics.synth import synthesise_scene
from bouncelab.scene import validate_scene

SCENE = {
    "ball": {"radius_m": 0.003, "mass_kg": 0.0009, "beta": 0.0467},
    "material": {"youngs_modulus_Pa": 200e9, "poisson_ratio": 0.29},
    "drop": {"height_m": [0.09, 0.10], "count": 6, "v_min_mps": 0.3, "horizontal_spread_m": 0.01},
    # the modal field of the ideal plate
    "plate": {
        "sensor_x_m": [0.0354],
        "sensor_y_m": [0.0354],
        "field": "modal",
        "frequency_jitter": 0.0,
    },
    "recording": {"sample_rate_Hz": 48000, "subtype": "PCM_16"},
    "noise": {"white_rms": 1e-3, "pink_rms": 1e-3, "hum_amplitude": 1e-3},
    "drops": {"pause_s": 1.0, "pickup_noise_rms": 0.005},
}
MATCH_S = 1e-3  # a detection within 1 ms of a true arrival is that impact


def _synth_and_analyse(tmp, scene, seed):
    from acoustics.pipeline import analyse_recording

    wav, csv = tmp / "rec.wav", tmp / "truth.csv"
    synthesise_scene(
        validate_scene(scene), rng=np.random.default_rng(seed), out_path=wav, truth_path=csv
    )
    table, _ = analyse_recording(wav)
    return table, pd.read_csv(csv)


@pytest.fixture(scope="module")
def roundtrip(tmp_path_factory):
    return _synth_and_analyse(tmp_path_factory.mktemp("rt"), SCENE, 11)


COHERENT = {**SCENE, "plate": {**SCENE["plate"], "field": "coherent", "frequency_jitter": 0.01}}


@pytest.fixture(scope="module")
def roundtrip_coherent(tmp_path_factory):
    return _synth_and_analyse(tmp_path_factory.mktemp("rtc"), COHERENT, 11)


def _match(table, truth):
    d = np.abs(table["tau_s"].to_numpy()[:, None] - truth["tau_s"].to_numpy()[None, :])
    j = d.argmin(axis=0)
    return j, d[j, np.arange(truth.shape[0])]


@pytest.mark.parametrize("which", ["roundtrip", "roundtrip_coherent"])
def test_every_impact_of_every_drop_is_found(which, request):
    table, truth = request.getfixturevalue(which)
    assert truth["sequence"].nunique() == 6 and len(truth) > 100
    j, dist = _match(table, truth)
    missed = truth[dist > MATCH_S]
    assert missed.empty, f"missed {len(missed)} impacts:\n{missed[['sequence', 'i', 'tau_s']]}"
    assert np.unique(j).size == j.size  # one detection per impact
    # no extra detection inside a drop (pick-up noise in the pauses may be flagged 'short')
    extra = np.setdiff1d(np.arange(len(table)), j)
    for _, grp in truth.groupby("sequence"):
        lo, hi = grp["tau_s"].min(), grp["tau_s"].max()
        inside = table["tau_s"].to_numpy()[extra]
        assert not np.any((inside > lo) & (inside < hi))
    # the drops are kept apart: each true drop is one detected sequence
    seq = table["sequence"].to_numpy()[j]
    for s in truth["sequence"].unique():
        assert np.unique(seq[truth["sequence"].to_numpy() == s]).size == 1


def _coverage(table, truth):
    j, dist = _match(table, truth)
    eps_m = table["eps"].to_numpy()[j]
    err = table["eps_err"].to_numpy()[j]
    eps_t = truth["eps"].to_numpy()
    ok = np.isfinite(eps_m) & np.isfinite(eps_t) & np.isfinite(err) & (dist <= MATCH_S)
    cover = float(np.mean(np.abs(eps_m[ok] - eps_t[ok]) <= err[ok]))
    return cover, ok, eps_m, eps_t, err


def _z_checks(eps_m, eps_t, err):
    """Issue 10's targets for +-2 sigma and the RMS of normalised errors (measured at seed
    11: modal 0.955 and 1.00, coherent 0.932 and 1.14)."""
    z = (eps_m - eps_t) / err
    assert 0.92 <= np.mean(np.abs(z) <= 2) <= 0.98
    assert 0.8 <= np.sqrt(np.mean(z**2)) <= 1.25


def test_eps_err_is_calibrated(roundtrip):
    cover, ok, eps_m, eps_t, err = _coverage(*roundtrip)
    assert ok.sum() > 100
    _z_checks(eps_m[ok], eps_t[ok], err[ok])
    assert 0.55 <= cover <= 0.80, (
        f"eps_err coverage {cover:.3f} over {ok.sum()} eps (calibrated: 0.68); median "
        f"|error|/eps_err = {np.median(np.abs(eps_m[ok] - eps_t[ok]) / err[ok]):.3f}"
    )


def test_coherent_field_onsets_are_timed_at_the_true_arrival(roundtrip_coherent):
    """With a sharp onset at tau_s the "aic" pick is a few us after the true arrival, the
    same for every impact. Measured (seeds 11, 12, 13): mean offset 6.6-7.3 us, RMS about
    the mean 3.1-3.4 us, largest deviation 8.5 us, eps RMS error 5.9-6.4e-5 (the modal
    field: offset 149-152 us, RMS 7.7-13.7 us, eps RMS error 0.6-1.5e-4)."""
    table, truth = roundtrip_coherent
    j, dist = _match(table, truth)
    assert np.all(dist <= MATCH_S)
    off = table["tau_s"].to_numpy()[j] - truth["tau_s"].to_numpy()
    assert 0.0 < off.mean() < 15e-6
    assert off.std() < 5e-6
    assert np.max(np.abs(off - off.mean())) < 15e-6
    cover, ok, eps_m, eps_t, err = _coverage(table, truth)
    assert ok.sum() > 100
    assert np.sqrt(np.mean((eps_m[ok] - eps_t[ok]) ** 2)) < 1e-4


def test_eps_err_is_calibrated_on_the_coherent_field(roundtrip_coherent):
    cover, ok, eps_m, eps_t, err = _coverage(*roundtrip_coherent)
    _z_checks(eps_m[ok], eps_t[ok], err[ok])
    assert 0.55 <= cover <= 0.80, f"eps_err coverage {cover:.3f} over {ok.sum()} eps"


@pytest.mark.slow
def test_eps_err_is_calibrated_long_run(tmp_path):
    """30 drops (~900 eps): the coverage within 0.68 +- 0.06."""
    scene = {**SCENE, "drop": {**SCENE["drop"], "count": 30}}
    table, truth = _synth_and_analyse(tmp_path, scene, 12)
    j, dist = _match(table, truth)
    assert np.all(dist <= MATCH_S)
    cover, ok, *_ = _coverage(table, truth)
    assert ok.sum() > 700
    assert 0.62 <= cover <= 0.74, f"eps_err coverage {cover:.3f} over {ok.sum()} eps"
