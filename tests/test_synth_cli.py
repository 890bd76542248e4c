"""`bouncelab synth`: files, formats, determinism, errors; the sample data regenerate."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import soundfile as sf

from bouncelab.cli import main

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_data"

SCENE = """
[ball]
radius_m = 0.003
mass_kg = 0.0009
beta = 0.0467
[material]
youngs_modulus_Pa = 200e9
poisson_ratio = 0.29
[drop]
height_m = [0.09, 0.10]
count = 2
v_min_mps = 0.9
[plate]
sensor_x_m = [0.05, 0.25]
sensor_y_m = [0.05, 0.05]
[recording]
format = "{fmt}"
subtype = "{subtype}"
channels = 2
sample_rate_Hz = 32000
[noise]
white_rms = 1e-4
[drops]
pause_s = 0.4
pickup_noise_rms = 0.01
"""


def write_scene(tmp_path, fmt="WAV", subtype="PCM_16", extra=""):
    p = tmp_path / "scene.toml"
    p.write_text(SCENE.format(fmt=fmt, subtype=subtype) + extra)
    return p


@pytest.mark.parametrize(
    "fmt, subtype, suffix",
    [("WAV", "PCM_16", ".wav"), ("FLAC", "PCM_24", ".flac"), ("WAV", "FLOAT", ".wav")],
)
def test_synth_writes_recording_and_truth(tmp_path, capsys, fmt, subtype, suffix):
    scene = write_scene(tmp_path, fmt, subtype)
    out, truth = tmp_path / f"rec{suffix}", tmp_path / "truth.csv"
    assert main(["synth", str(scene), "--out", str(out), "--truth", str(truth), "--seed", "5"]) == 0
    assert "2 drop(s)" in capsys.readouterr().out
    info = sf.info(str(out))
    assert (info.samplerate, info.channels, info.subtype, info.format) == (32000, 2, subtype, fmt)
    t = pd.read_csv(truth)
    for col in (
        "sequence",
        "i",
        "tau_s",
        "dtau_s",
        "V_mps",
        "eps",
        "t_impact_s",
        "x_m",
        "y_m",
        "eps_true",
        "V_true_mps",
        "tau_ch1_s",
        "amplitude",
    ):
        assert col in t.columns
    assert sorted(t["sequence"].unique()) == [0, 1]
    assert info.duration == pytest.approx(t["tau_s"].max() + 0.3, abs=2e-4)
    assert np.all(t["tau_s"] > t["t_impact_s"])  # travel delay to the sensor
    assert not list(tmp_path.glob(".*.part*"))  # no temporary files left


def test_same_seed_same_bytes(tmp_path):
    scene = write_scene(tmp_path)
    outs = []
    for k, seed in enumerate(("3", "3", "4")):
        out = tmp_path / f"r{k}.wav"
        assert main(["synth", str(scene), "--out", str(out), "--seed", seed]) == 0
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]
    assert outs[0] != outs[2]


@pytest.mark.parametrize(
    "argv_tail, extra, message",
    [
        ([], "", None),  # good beside the bad
        (["--seed", "-1"], "", "--seed must be >= 0"),
        (["--out-suffix", ".flac"], "", "must end in .wav"),
        ([], "[plate]\n", "not valid TOML"),  # duplicate table
        ([], "[planet]\nx = 1\n", "unknown section [planet]"),
        ([], "[tail]\n", "unknown section [tail]"),
        (["--missing-scene"], "", "no such file"),
    ],
)
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, argv_tail, extra, message):
    scene = write_scene(tmp_path, extra=extra)
    out = tmp_path / "rec.wav"
    tail = list(argv_tail)
    if "--out-suffix" in tail:
        out = tmp_path / "rec.flac"
        tail = []
    if "--missing-scene" in tail:
        scene = tmp_path / "nope.toml"
        tail = []
    rc = main(["synth", str(scene), "--out", str(out), *tail])
    err = capsys.readouterr().err.strip().splitlines()
    if message is None:
        assert rc == 0 and out.exists() and not err
        return
    assert rc == 2 and len(err) == 1 and message in err[0], err
    assert not out.exists()


def test_too_loud_without_clip_level_leaves_no_file(tmp_path, capsys):
    scene = tmp_path / "loud.toml"
    scene.write_text(
        SCENE.format(fmt="WAV", subtype="PCM_16").replace(
            "channels = 2", "channels = 2\ngain = 3e7"
        )
    )
    out = tmp_path / "rec.wav"
    assert main(["synth", str(scene), "--out", str(out)]) == 2
    assert "[recording] gain" in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.glob(".*part*"))


def test_truth_marks_clipped_impacts(tmp_path):
    """Loud first impacts clip at clip_level and are marked; the quiet late ones are not."""
    from acoustics.synth import synthesise_scene
    from bouncelab.scene import load_scene

    scene = load_scene(write_scene(tmp_path, subtype="FLOAT"))
    scene["recording"].update(gain=1.5e5, clip_level=0.8)
    scene["drop"]["v_min_mps"] = 0.4  # quiet late impacts
    scene["noise"]["white_rms"] = 0.0
    out = tmp_path / "clip.wav"
    synthesise_scene(
        scene, rng=np.random.default_rng(0), out_path=out, truth_path=tmp_path / "t.csv"
    )
    x, fs = sf.read(str(out))
    t = pd.read_csv(tmp_path / "t.csv")
    assert np.abs(x).max() == pytest.approx(0.8, abs=1e-7)
    for _, r in t.iterrows():
        n = int(np.ceil(r["tau_s"] * fs))
        seg = np.abs(x[n : n + int(0.02 * fs), 0])
        nxt = t["tau_s"][t["tau_s"] > r["tau_s"]].min()
        if np.isfinite(nxt):
            seg = seg[: max(0, int(np.ceil(nxt * fs)) - n)]
        assert r["clipped"] == bool(np.any(seg >= 0.8 - 1e-7))
    assert t["clipped"].any() and not t["clipped"].all()


def _make_sample_module():
    spec = importlib.util.spec_from_file_location(
        "make_sample_data", REPO / "scripts" / "make_sample_data.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_sample_data_is_small_and_complete():
    mod = _make_sample_module()
    for name in mod.SEEDS:
        for suffix in (".toml", ".wav", "_truth.csv"):
            assert (SAMPLE / f"{name}{suffix}").exists(), name + suffix
        assert (SAMPLE / f"{name}.wav").stat().st_size <= 1.5e6


def _same_libraries_or_skip(mod):
    """Bit-for-bit is a claim for the library versions the sample data was made with."""
    import json

    made = json.loads((SAMPLE / "VERSIONS.json").read_text())
    now = mod.library_versions()
    if made != now:
        diff = {k: (made.get(k), now.get(k)) for k in now if made.get(k) != now.get(k)}
        pytest.skip(
            f"sample_data was made with other library versions {diff}; "
            "rerun scripts/make_sample_data.py to refresh it"
        )


def test_sample_data_regenerates_bit_for_bit(tmp_path):
    """The smallest example, regenerated, has the same bytes as the shipped one."""
    mod = _make_sample_module()
    _same_libraries_or_skip(mod)
    name = min(mod.SEEDS, key=lambda n: (SAMPLE / f"{n}.wav").stat().st_size)
    mod.make(name, tmp_path)
    assert (tmp_path / f"{name}.wav").read_bytes() == (SAMPLE / f"{name}.wav").read_bytes()
    assert (tmp_path / f"{name}_truth.csv").read_bytes() == (
        SAMPLE / f"{name}_truth.csv"
    ).read_bytes()


def test_modal_field_gives_the_recording_shipped_before_the_option(tmp_path):
    """[plate] field = "modal" is the rendering from before the option, bit for bit: the
    eccentric_glass example (seed 2) has the SHA-256 of the file shipped then (same
    library versions and platform, as the regeneration test above)."""
    import hashlib

    from acoustics.synth import synthesise_scene
    from bouncelab.scene import load_scene

    _same_libraries_or_skip(_make_sample_module())
    scene = load_scene(SAMPLE / "eccentric_glass.toml")
    assert "field" not in (SAMPLE / "eccentric_glass.toml").read_text()  # the default
    scene["plate"]["field"] = "modal"
    scene["plate"]["frequency_jitter"] = 0.0  # the ideal plate of then
    synthesise_scene(
        scene,
        rng=np.random.default_rng(2),
        out_path=tmp_path / "m.wav",
        truth_path=tmp_path / "m.csv",
    )

    def sha(p):
        return hashlib.sha256(p.read_bytes()).hexdigest()

    assert (
        sha(tmp_path / "m.wav")
        == "de720cf78d66447c8938d9a996efeb572f96e71c45b320905f9fa0d02a2daa89"
    )
    assert (
        sha(tmp_path / "m.csv")
        == "9a5ae6efa21fb101e66d68a2ce2f823e438cb0966e011fb2525a5453854a37ea"
    )
    # the impact times do not depend on the field nor on the plate's modes; the samples do
    cols = ["sequence", "i", "tau_s", "dtau_s", "V_mps", "eps", "t_impact_s", "x_m", "y_m"]
    pd.testing.assert_frame_equal(
        pd.read_csv(tmp_path / "m.csv")[cols],
        pd.read_csv(SAMPLE / "eccentric_glass_truth.csv")[cols],
    )
    assert sha(tmp_path / "m.wav") != sha(SAMPLE / "eccentric_glass.wav")
