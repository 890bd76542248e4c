"""The real recordings in ../shared/real/ (other people's balls and microphones).

What "every audible bounce" means was decided by looking at the waveforms:

* eepsmedia_pingpong: bounces from 0.127 s to ~3.0 s, each followed by room echoes
  ~10 and ~21 ms later; the author's annotation lists the first 30 (1 ms binned).
* mth337_pingpong: 2 s of near-silence with a few handling clicks 40 dB down, then a
  bounce sequence from 2.20 s (the first seven clipped) with echoes at 6.4, 14.4 and
  23 ms; the bounces fade into the reverberation near 10.8 s.
* mth337_atomic_trampoline: a steel ball on a metallic-glass plate, COR ~0.987, from a
  video soundtrack; clean bounces to ~8.35 s, then a buzz of unresolvable rapid bounces.
"""

from __future__ import annotations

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
    assert 40 <= t.size <= 50
    eps = main["eps"].dropna().to_numpy()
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
