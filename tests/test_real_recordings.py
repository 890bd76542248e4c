"""The real recordings in ../shared/real/ (other people's balls and microphones).

What "every audible bounce" means was decided by looking at the waveforms:

* eepsmedia_pingpong: bounces from 0.127 s to ~3.0 s, each followed by room echoes
  ~10 and ~21 ms later; the author's annotation lists the first 30 (1 ms binned).
* mth337_pingpong: 2 s of near-silence with a few handling clicks 40 dB down, then a
  bounce sequence from 2.20 s (the first seven clipped) with echoes at 6.4, 14.4 and
  23 ms; the bounces fade into the reverberation near 10.8 s.
* mth337_atomic_trampoline: a steel ball on a metallic-glass plate, COR ~0.987, from a
  video soundtrack; clean bounces to ~8.35 s, then a buzz of unresolvable rapid bounces.

The second half scores every file against the complete reference annotation
(``references.json``: every bounce a careful listener accepts, the faint ones marked,
each with its uncertainty), matched within max(1 ms, its uncertainty).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from acoustics.pipeline import analyse_recording


def _main_sequence(tab: pd.DataFrame) -> pd.DataFrame:
    k = tab["sequence"].value_counts().idxmax()
    return tab[tab["sequence"] == k]


@pytest.fixture(scope="module")
def results(request):
    from conftest import SHARED_REAL

    if not (SHARED_REAL / "SOURCES.md").exists():
        pytest.skip(f"real recordings not available at {SHARED_REAL}")
    out = {}
    for name in ("eepsmedia_pingpong", "mth337_pingpong", "mth337_atomic_trampoline"):
        out[name] = analyse_recording(SHARED_REAL / f"{name}.wav")
    return out


def test_eepsmedia_against_annotation(results, real_dir):
    tab, summ = results["eepsmedia_pingpong"]
    ann = pd.read_csv(real_dir / "eepsmedia_pingpong_30bounces_annotation.csv")
    t_ann = ann["time"].to_numpy() / 1000.0
    main = _main_sequence(tab)
    t = main["tau_s"].to_numpy()
    # every annotated bounce found, in order, as consecutive impacts of one sequence. The
    # annotation marks the loudest 1 ms bin, which follows the onset by up to ~4 ms (the
    # loudest part of a ping-pong bounce comes 1-4 ms after its first arrival):
    # onset - annotation in [-4.5 ms, +1 ms], median within 1.5 ms
    j = np.searchsorted(t, t_ann[0] - 0.003)
    assert t.size >= j + t_ann.size
    d = t[j : j + t_ann.size] - t_ann
    assert np.all((d > -4.5e-3) & (d < 1e-3)), d
    assert abs(np.median(d)) < 1.5e-3
    # no spurious impact among them: the sequence starts at the first annotated bounce
    assert j == 0
    eps = main["eps"].to_numpy()[1 : t_ann.size - 1]
    assert np.all((eps > 0.9) & (eps < 0.97))
    assert summ["n_impacts"] - len(main) <= 6  # a few isolated late clicks, flagged
    assert set(tab.loc[tab["sequence"] != main["sequence"].iloc[0], "flag"]) <= {
        "isolated",
        "short",
        "short;end",
    }


def test_mth337_pingpong(results):
    tab, _ = results["mth337_pingpong"]
    main = _main_sequence(tab)
    t = main["tau_s"].to_numpy()
    assert abs(t[0] - 2.2017) < 1.5e-3  # first bounce after the 2 s of silence
    assert 68 <= t.size <= 72  # the 68 reference bounces and a few beyond (see below)
    # eps over the bounces a listener accepts (to 10.808 s; a few later ones follow)
    eps = main.loc[main["tau_s"] < 10.8, "eps"].dropna().to_numpy()
    assert np.all((eps > 0.85) & (eps < 1.0))
    # eps rises slowly as the bounces get slower (monotone-ish trend)
    assert np.median(eps[:8]) < np.median(eps[-8:])
    assert main["flag"].str.contains("clipped").sum() >= 5
    # the handling clicks in the first 2 s are never part of a sequence
    early = tab[tab["tau_s"] < 2.1]
    assert (early["flag"] == "isolated").all()


def test_atomic_trampoline(results):
    tab, _ = results["mth337_atomic_trampoline"]
    main = _main_sequence(tab)
    assert len(main) >= 80
    eps = main["eps"].to_numpy()[1:75]
    assert np.median(eps) == pytest.approx(0.986, abs=0.003)
    assert np.mean((eps > 0.97) & (eps < 1.0)) > 0.95
    # clean stop: no impact of the sequence after the buzz begins
    assert main["tau_s"].max() < 8.8


# ------------------------------------------------ against the complete reference annotation

NAMES = ("eepsmedia_pingpong", "mth337_pingpong", "mth337_atomic_trampoline")


def _reference(real_dir, name):
    ref = json.loads((real_dir / "references.json").read_text())
    t = np.asarray(ref["impacts"][name])
    tol = np.maximum(1e-3, np.asarray(ref["uncertainty_ms"][name]) * 1e-3)
    return t, tol, np.asarray(ref["faint"].get(name, []))


def _nearest(tab, t_ref):
    t = tab["tau_s"].to_numpy()
    j = np.clip(np.searchsorted(t, t_ref), 1, t.size - 1)
    return np.where(np.abs(t[j - 1] - t_ref) < np.abs(t[j] - t_ref), j - 1, j)


MISSING: dict = {}  # name -> reason, for a reference bounce not found (none since issue 9 f9)


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=f"not met: {MISSING[n]}"))
        if n in MISSING
        else n
        for n in NAMES
    ],
)
def test_every_reference_bounce_found_in_its_drop(results, real_dir, name):
    tab, _ = results[name]
    t_ref, tol, _ = _reference(real_dir, name)
    j = _nearest(tab, t_ref)
    d = tab["tau_s"].to_numpy()[j] - t_ref
    assert np.all(np.abs(d) <= tol), t_ref[np.abs(d) > tol]
    assert np.unique(j).size == j.size
    assert (
        tab["sequence"].to_numpy()[j].tolist() == [_main_sequence(tab)["sequence"].iloc[0]] * j.size
    )


@pytest.mark.parametrize("name", NAMES)
def test_found_reference_bounces_in_one_drop_sequence(results, real_dir, name):
    """The bounces found (all but MISSING's) are consecutive impacts of the drop sequence,
    and no other impact lies inside the reference's span of the drop."""
    tab, _ = results[name]
    t_ref, tol, _ = _reference(real_dir, name)
    main = _main_sequence(tab)
    t = main["tau_s"].to_numpy()
    j = _nearest(main, t_ref)
    ok = np.abs(t[j] - t_ref) <= tol
    assert ok.sum() >= t_ref.size - (1 if name in MISSING else 0)
    inside = t[(t >= t_ref[0] - 1e-3) & (t <= t_ref[-1] + 1e-3)]
    assert inside.size == ok.sum()  # nothing else in the drop


@pytest.mark.parametrize("name", ["eepsmedia_pingpong", "mth337_pingpong"])
def test_faint_bounces_are_flagged(results, real_dir, name):
    tab, _ = results[name]
    t_ref, tol, faint = _reference(real_dir, name)
    j = _nearest(tab, faint)
    ok = np.abs(tab["tau_s"].to_numpy()[j] - faint) <= 1e-3
    assert all("faint" in f for f in tab["flag"].to_numpy()[j[ok]])
    assert ok.sum() >= faint.size - (1 if name in MISSING else 0)


def test_drop_sequences_past_the_reference_end(results, real_dir):
    """Measured (not met: "no other impact inside the drop sequences"): the guided walk
    goes on past the annotator's stop in mth337_pingpong (at 10.808 s; intervals of
    11-8 ms there, each burst significant at the stated false-alarm rate, which the
    annotator judged indistinguishable from the ring-down): at most 4, all ``faint``; and
    in eepsmedia_pingpong the low band of the guided test (which finds the reference's
    last faint bounce, 3.3745 s) goes on to the two candidates the annotator names and did
    not accept ("3.382, 3.390 ... at the noise level of the ring-down"): at most 2."""
    beyond = {"mth337_pingpong": 4, "eepsmedia_pingpong": 2}
    for name in NAMES:
        tab, _ = results[name]
        t_ref, _, _ = _reference(real_dir, name)
        main = _main_sequence(tab)
        after = main[main["tau_s"] > t_ref[-1] + 1e-3]
        assert len(after) <= beyond.get(name, 0), name
        assert after["flag"].str.contains("faint").all()
