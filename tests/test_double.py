"""Double contacts (acoustics/double.py): a second contact 0.4-3.2 ms after the first is
flagged ``double`` with its gap; ``tau_s`` stays the first contact; single impacts are not
flagged."""

from __future__ import annotations

import numpy as np
import pandas as pd
from test_onset import bouncing_times, burst, match

from acoustics.pipeline import analyse_signal

FS = 48000.0
DOUBLES = {6: (0.9e-3, 0.4), 14: (2.1e-3, 0.3)}  # impact index: (gap s, relative strength)


def _drop_with_doubles(rng, doubles=DOUBLES):
    """A drop of damped 3 kHz rings (random phase per impact), 30 dB amplitude fall, noise
    40 dB below the last; impacts in ``doubles`` get a copy of themselves ``gap`` later."""
    times = bouncing_times(eps=0.9, dtau_min=0.02) + rng.uniform(0, 1 / FS)
    amps = 0.5 * np.geomspace(1.0, 10 ** (-30 / 20), times.size)
    n = int((times[-1] + 0.2) * FS)
    t = np.arange(n) / FS
    x = rng.normal(0.0, amps.min() / 10 ** (40 / 20), n)
    for j, (t0, a) in enumerate(zip(times, amps, strict=True)):
        phase = rng.uniform(0, np.pi)
        x += burst(t, t0, a, phase=phase)
        if j in doubles:
            gap, g = doubles[j]
            x += burst(t, t0 + gap, g * a, phase=phase)
    return x, times


ON = {"double_contacts": True}  # the test is off by default


def test_double_contacts_flagged_with_their_gap_and_timed_at_the_first_contact(rng):
    x, times = _drop_with_doubles(rng)
    tab, _ = analyse_signal(x, fs_Hz=FS, **ON)
    rec, prec, err = match(tab["tau_s"].to_numpy(), times, tol_s=2e-4)
    assert rec == 1.0 and prec == 1.0  # one impact per double contact
    assert np.max(np.abs(err)) < 1e-4  # tau_s: the first contact (the second is >= 0.9 ms)
    near = np.abs(tab["tau_s"].to_numpy()[:, None] - times[None, :]).argmin(axis=1)
    flagged = sorted(near[tab["double"].to_numpy()].tolist())
    assert flagged == sorted(DOUBLES)  # the doubles, and no single impact
    for j, (gap, _) in DOUBLES.items():
        row = tab.iloc[int(np.flatnonzero(near == j)[0])]
        # gap within 50 us: whole-sample lags (21 us at 48 kHz) from a pick ~10 us off
        assert abs(row["double_gap_s"] - gap) < 5e-5
    assert tab.loc[~tab["double"], "double_gap_s"].isna().all()


def test_single_contacts_are_not_flagged(rng):
    x, times = _drop_with_doubles(rng, doubles={})
    tab, _ = analyse_signal(x, fs_Hz=FS, **ON)
    assert len(tab) == times.size
    assert not tab["double"].any()
    assert tab["double_gap_s"].isna().all()


def test_double_contact_test_is_off_by_default_and_changes_no_other_column(rng):
    x, _ = _drop_with_doubles(rng)
    off, _ = analyse_signal(x, fs_Hz=FS)
    on, _ = analyse_signal(x, fs_Hz=FS, **ON)
    assert "double" not in off and "double_gap_s" not in off
    pd.testing.assert_frame_equal(on.drop(columns=["double", "double_gap_s"]), off)
