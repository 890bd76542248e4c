"""Scoring, the phyphox peer and the reference reader of the detection benchmark."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.peers import (
    PeerMissing,
    detect_librosa,
    detect_obspy,
    detect_phyphox,
    load_references,
    recall_vs_snr,
    score,
)


def test_score_is_one_to_one_within_tolerance():
    truth = [1.0, 2.0, 3.0]
    found = [1.0004, 1.0002, 2.0015, 3.0, 5.0]
    sc = score(found, truth, tol_s=1e-3)
    # 1.0002 is the nearer of the two detections at 1.0; 2.0015 is outside 1 ms
    assert sc["pairs"].tolist() == [[0, 1], [2, 3]]
    assert sc["recall"] == pytest.approx(2 / 3) and sc["precision"] == pytest.approx(2 / 5)
    np.testing.assert_allclose(sc["err_s"], [2e-4, 0.0], atol=1e-12)
    assert sc["matched"].tolist() == [True, False, True]
    assert sc["false"].tolist() == [True, False, True, False, True]
    # a per-onset tolerance
    assert score(found, truth, tol_s=[1e-3, 2e-3, 1e-3])["n_matched"] == 3
    empty = score([], truth)
    assert empty["recall"] == 0 and np.isnan(empty["precision"])


def test_recall_vs_snr_bins():
    t = recall_vs_snr(np.array([True, False, True, True]), [-3.0, 2.0, 4.0, 40.0])
    assert t["bin"].tolist() == ["<0", "0-5", "5-10", "10-15", "15-20", "20-30", "30+"]
    assert t["n"].tolist() == [1, 2, 0, 0, 0, 0, 1]
    assert t["recall"].iloc[1] == 0.5 and np.isnan(t["recall"].iloc[2])


def test_phyphox_threshold_and_dead_time():
    fs = 48000.0
    x = np.zeros(int(fs))
    for t0, a in [(0.1012, 1.0), (0.15, 0.9), (0.30, 0.05), (0.5003, 0.5)]:
        x[int(t0 * fs)] = a
    # 0.15 is inside the 0.1 s dead time, 0.30 below 0.1 of the peak
    np.testing.assert_allclose(detect_phyphox(x, fs), [0.1012, 0.5003], atol=1 / fs)
    assert detect_phyphox(1e-3 * x, fs, relative=False).size == 0  # absolute threshold 0.1


@pytest.mark.parametrize(
    # librosa's import and numba compilation take ~15 s: run it with -m slow
    "fn",
    [detect_obspy, pytest.param(detect_librosa, marks=pytest.mark.slow)],
)
def test_library_peers_find_clicks_or_say_skipped(fn):
    fs = 48000.0
    rng = np.random.default_rng(1)
    x = 1e-3 * rng.standard_normal(int(fs))
    t_true = np.array([0.2003, 0.5001, 0.8007])
    n = np.arange(int(0.02 * fs)) / fs
    for t0 in t_true:
        i = int(np.ceil(t0 * fs))
        x[i : i + n.size] += np.exp(-n / 3e-3) * np.sin(2 * np.pi * 3000 * n)
    try:
        found = fn(x, fs)
    except PeerMissing as exc:
        assert str(exc).startswith("skipped:")
        return
    assert score(found, t_true, tol_s=5e-3)["recall"] == 1.0


def test_references_reader(real_dir):
    refs = load_references(real_dir / "references.json")
    assert set(refs) == {"eepsmedia_pingpong", "mth337_pingpong", "mth337_atomic_trampoline"}
    r = refs["mth337_pingpong"]
    assert r.impacts_s.size == r.faint.size == r.uncertainty_s.size == 68
    assert r.faint.sum() == 8 and np.all(np.diff(r.impacts_s) > 0)
    assert len(r.drops) == 1 and r.drops[0].size == 68 and r.path.exists()
    assert 11.83 in r.rejected_s and np.all(r.uncertainty_s > 0)
