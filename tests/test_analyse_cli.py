"""`bouncelab analyse`: outputs, batches, bad inputs, atomicity."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import soundfile as sf
from test_io import _bad_file
from test_onset import bouncing_signal, burst, match

from bouncelab.cli import main

FS = 48000
COLUMNS = [
    "sequence",
    "i",
    "tau_s",
    "tau_err_s",
    "dtau_s",
    "V_mps",
    "eps",
    "eps_err",
    "flag",
    "amplitude",
]


@pytest.fixture
def good_wav(tmp_path, rng):
    x, times, _ = bouncing_signal(rng, fs_Hz=FS, snr_dB=50.0)
    p = tmp_path / "drop.wav"
    sf.write(str(p), x, FS, subtype="PCM_24")
    return p, times


def test_good_file_outputs(tmp_path, good_wav, capsys):
    p, times = good_wav
    out = tmp_path / "res"
    assert main(["analyse", str(p), "--out", str(out), "--plot", "--json"]) == 0
    tab = pd.read_csv(out / "drop.csv", keep_default_na=False, na_values=[""])
    assert set(COLUMNS) <= set(tab.columns)
    assert len(tab) == times.size
    assert match(tab["tau_s"].to_numpy(), times)[:2] == (1.0, 1.0)
    # empty cells where undefined: dtau/V of the first, eps of the first and last
    assert np.isnan(tab["dtau_s"].iloc[0]) and np.isnan(tab["eps"].iloc[-1])
    np.testing.assert_allclose(tab["eps"].iloc[1:-1], 0.9, atol=3e-4)
    raw = (out / "drop.csv").read_text().splitlines()[1]
    assert ",," in raw
    summ = json.loads((out / "drop.json").read_text())
    for k in (
        "n_impacts",
        "n_sequences",
        "detector",
        "fs_Hz",
        "duration_s",
        "channel",
        "elapsed_s",
        "method",
    ):
        assert k in summ
    assert summ["n_impacts"] == times.size and summ["n_sequences"] == 1
    assert (out / "drop.png").stat().st_size > 10_000
    printed = json.loads(capsys.readouterr().out)
    assert printed["n_impacts"] == times.size
    assert not list(out.glob("*.part*"))  # atomic writes leave no temporary files


def test_method_and_g_options(tmp_path, good_wav):
    p, times = good_wav
    out = tmp_path / "r"
    assert main(["analyse", str(p), "--out", str(out), "--method", "threshold", "--g", "9.80"]) == 0
    tab = pd.read_csv(out / "drop.csv")
    np.testing.assert_allclose(tab["V_mps"].iloc[1:], 4.90 * tab["dtau_s"].iloc[1:], rtol=1e-9)
    assert json.loads((out / "drop.json").read_text())["method"] == "threshold"


def test_silence_is_not_an_error(tmp_path, capsys):
    p = tmp_path / "quiet.wav"
    sf.write(str(p), np.zeros(FS), FS, subtype="PCM_16")
    assert main(["analyse", str(p), "--out", str(tmp_path / "o"), "--plot"]) == 0
    assert (tmp_path / "o" / "quiet.png").exists()
    tab = pd.read_csv(tmp_path / "o" / "quiet.csv")
    assert len(tab) == 0 and "tau_s" in tab.columns
    summ = json.loads((tmp_path / "o" / "quiet.json").read_text())
    assert summ["n_impacts"] == 0 and summ["notes"]
    assert "note" in capsys.readouterr().err


def test_single_impact(tmp_path, capsys):
    t = np.arange(FS) / FS
    p = tmp_path / "one.wav"
    sf.write(str(p), burst(t, 0.3 + 0.2 / FS, 0.5), FS, subtype="PCM_24")
    assert main(["analyse", str(p), "--out", str(tmp_path / "o")]) == 0
    tab = pd.read_csv(tmp_path / "o" / "one.csv")
    assert len(tab) == 1 and abs(tab["tau_s"].iloc[0] - 0.3) < 1e-4
    assert "single impact" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["missing", "empty", "text", "header_only", "nan", "inf"])
def test_bad_input_single_file_one_line_exit_2(tmp_path, kind, capsys):
    p = _bad_file(tmp_path, kind)
    assert main(["analyse", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error" in err and "Traceback" not in err
    assert not (tmp_path / "o" / f"{p.stem}.csv").exists()


def test_bad_channel_exit_2(tmp_path, good_wav, capsys):
    p, _ = good_wav
    assert main(["analyse", str(p), "--out", str(tmp_path / "o"), "--channel", "3"]) == 2
    assert "channel 3" in capsys.readouterr().err


def test_batch_continues_after_bad_file(tmp_path, good_wav, capsys):
    p, times = good_wav
    bad = _bad_file(tmp_path, "text")
    other = tmp_path / "second.wav"
    other.write_bytes(p.read_bytes())
    before = {q: q.read_bytes() for q in (p, bad, other)}
    out = tmp_path / "o"
    assert main(["analyse", str(p), str(bad), str(other), "--out", str(out)]) == 1
    assert (out / "drop.csv").exists() and (out / "second.csv").exists()
    assert not (out / "text.csv").exists()
    err = capsys.readouterr().err
    assert "text.wav" in err and "1 of 3" in err
    assert all(q.read_bytes() == b for q, b in before.items())  # inputs never modified


def test_duplicate_stems_and_bad_g(tmp_path, good_wav, capsys):
    p, _ = good_wav
    (tmp_path / "sub").mkdir()
    q = tmp_path / "sub" / "drop.wav"
    q.write_bytes(p.read_bytes())
    assert main(["analyse", str(p), str(q), "--out", str(tmp_path / "o")]) == 2
    assert main(["analyse", str(p), "--out", str(tmp_path / "o"), "--g", "-1"]) == 2
    assert main(["analyse", str(p), "--out", str(tmp_path / "o"), "--ratio-min", "0.5"]) == 2


def test_double_contacts_option_adds_its_two_columns_and_nothing_else(tmp_path):
    rec = Path(__file__).resolve().parents[1] / "sample_data" / "rough_steel.wav"
    for extra, name in (([], "off"), (["--double-contacts"], "on")):
        assert main(["analyse", str(rec), "--out", str(tmp_path / name), *extra]) == 0
    off = pd.read_csv(tmp_path / "off" / "rough_steel.csv")
    on = pd.read_csv(tmp_path / "on" / "rough_steel.csv")
    assert list(on.columns) == [*off.columns, "double", "double_gap_s"]
    pd.testing.assert_frame_equal(on[off.columns], off)
    summ = json.loads((tmp_path / "on" / "rough_steel.json").read_text())
    assert summ["detector"]["double_contacts"] is True
