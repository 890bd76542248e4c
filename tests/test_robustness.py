"""Robustness battery (issue 11): bad or unusual input to all six commands.

Every case runs the CLI in-process (``bouncelab.cli.main``) on tiny generated inputs and
asserts: the exit status; stderr without "internal error" or "Traceback" and, for a
refused run, exactly one line; no temporary (``*.part*``) file left; every input
unchanged (hash before/after); a refused run creates or changes no file at all.
Interruptions (SIGINT, SIGTERM) run in a subprocess.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import json
import os
import pty
import re
import shutil
import signal
import struct
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import soundfile as sf

from bouncelab.cli import main

ROOT = Path(__file__).resolve().parents[1]

SPHERE = """[ball]
radius_m = 0.003
mass_kg = 0.0009
beta = 0.0467
[drop]
height_m = 0.02
count = 1
v_min_mps = 0.3
"""
SYNTH = SPHERE + "[recording]\nsample_rate_Hz = 8000\n"


def _calibration():
    from model.calibration import paper_calibration

    return paper_calibration()


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """Tiny inputs, made once: a click-train WAV, scenes, a (V, eps) table, a calibration."""
    d = tmp_path_factory.mktemp("base")
    fs = 8000
    x = np.zeros(fs // 2)
    for t in (0.1, 0.2, 0.28, 0.34):
        x[int(t * fs)] = 0.5
    sf.write(d / "rec.wav", x, fs, subtype="PCM_16")
    (d / "s.toml").write_text(SPHERE)
    (d / "synth.toml").write_text(SYNTH)
    rng = np.random.default_rng(0)
    V = rng.uniform(0.1, 1.0, 300)
    e = 0.9 - 0.05 * V + 0.01 * rng.standard_normal(300)
    pd.DataFrame({"V_mps": V, "eps": e}).to_csv(d / "d.csv", index=False)
    (d / "c.json").write_text(json.dumps(_calibration()))
    return d


def _hashes(d: Path) -> dict:
    return {
        str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(d.rglob("*"))
        if p.is_file()
    }


def _run(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


# ------------------------------------------------------------------ the table of cases
# (id, argv with {d} = the case's folder, expected exit status, text stderr must hold,
#  setup: dict of extra files name -> bytes/str, or a callable(d))
CASES: list[tuple] = []


def case(cid, argv, code=2, needle=None, files=None):
    CASES.append((cid, argv, code, needle, files or {}))


BAD_FLOATS = ["nan", "inf", "-inf", "-1", "abc", ""]
A = ["analyse", "{d}/rec.wav", "--out", "{d}/o"]
for opt in (
    "--g",
    "--highpass-Hz",
    "--ratio-min",
    "--snr-min",
    "--min-interval-s",
    "--ball-mass",
    "--ball-radius",
    "--air-density",
    "--air-viscosity",
    "--drag-coefficient",
    "--channel",
):
    for v in BAD_FLOATS:
        case(f"analyse{opt}={v or 'empty'}", [*A, opt, v])
case("analyse-radius-20m", [*A, "--ball-mass", "0.0027", "--ball-radius", "20"], 2, "unit mistake")
case("analyse-mass-1e-12", [*A, "--ball-mass", "1e-12", "--ball-radius", "1"], 2, "unit mistake")
case("analyse-drag-without-mass", [*A, "--air-density", "1.2"], 2)
case("analyse-g-1e4", [*A, "--g", "1e4"], 2)
case("analyse-missing-file", ["analyse", "{d}/nope.wav", "--out", "{d}/o"], 2)
case("analyse-empty-file", ["analyse", "{d}/e.wav", "--out", "{d}/o"], 2, files={"e.wav": b""})
case("analyse-text-as-wav", ["analyse", "{d}/t.wav", "--out", "{d}/o"], 2, files={"t.wav": "hi"})
case(
    "analyse-random-bytes",
    ["analyse", "{d}/r.wav", "--out", "{d}/o"],
    2,
    files={"r.wav": bytes(range(256)) * 8},
)
case(
    "analyse-riff-header-only",
    ["analyse", "{d}/h.wav", "--out", "{d}/o"],
    2,
    files={"h.wav": b"RIFF\x24\x00\x00\x00WAVEfmt "},
)
case("analyse-mp3-garbage", ["analyse", "{d}/x.mp3", "--out", "{d}/o"], 2, files={"x.mp3": b"ID3"})
# a folder is an input since issue 12 (its recordings, searched recursively)
case("analyse-directory-as-input", ["analyse", "{d}", "--out", "{d}/o"], 0)
case(
    "analyse-folder-without-recordings",
    ["analyse", "{d}/empty", "--out", "{d}/o"],
    2,
    "no recordings",
    files={"empty/notes.txt": "no audio here"},
)
case(
    "analyse-into-own-folder-table-input",
    ["analyse", "{d}/impacts.parquet", "--out", "{d}"],
    2,
    "input",
    files={"impacts.parquet": b"PAR1"},
)
case("analyse-out-is-file", [*A[:3], "{d}/s.toml"], 2)
case("analyse-out-under-file", [*A[:3], "{d}/s.toml/x"], 2)
case(
    "analyse-into-own-folder-csv-input",
    ["analyse", "{d}/take.csv", "--out", "{d}"],
    2,
    "input",
    files={"take.csv": "a,b\n"},
)
case(
    "analyse-two-same-stem",
    ["analyse", "{d}/rec.wav", "{d}/sub/rec.wav", "--out", "{d}/o"],
    2,
    files={"sub/rec.wav": b"RIFF"},
)
case("analyse-long-name", [*A[:3], "{d}/" + "n" * 300], 2, "too long")
case(
    "analyse-long-stem",
    ["analyse", "{d}/" + "r" * 250 + ".wav", "--out", "{d}/o"],
    2,
    "Format",
    {"r" * 250 + ".wav": b"RIFF"},
)
case(
    "analyse-batch-one-bad",
    ["analyse", "{d}/rec.wav", "{d}/bad.wav", "--out", "{d}/o"],
    1,
    files={"bad.wav": b"junk"},
)
case("analyse-channel-too-high", [*A, "--channel", "5"], 2)

S = ["simulate", "{d}/s.toml", "--out", "{d}/i.csv"]
for v in ["-1", "abc", "1.5", "nan", ""]:
    case(f"simulate-seed={v or 'empty'}", [*S, "--seed", v])
case("simulate-ok", S, 0)
case("simulate-out=input", ["simulate", "{d}/s.toml", "--out", "{d}/s.toml"], 2, "input")
case("simulate-out-dir", ["simulate", "{d}/s.toml", "--out", "{d}"], 2, "folder")
case("simulate-out-under-file", ["simulate", "{d}/s.toml", "--out", "{d}/s.toml/x.csv"], 2)
case("simulate-plot-is-file", [*S, "--plot", "{d}/s.toml"], 2)
case("simulate-long-name", ["simulate", "{d}/s.toml", "--out", "{d}/" + "x" * 260 + ".csv"], 2)
case("simulate-nested-new-dir", ["simulate", "{d}/s.toml", "--out", "{d}/a/b/i.csv"], 0)

# scene variants: each checked by simulate, synth and budget
BAD_SCENES = {
    "not-toml": "[ball\nradius_m = ",
    "empty": "",
    "binary": b"\x00\xff\xfe\x00",
    "utf16": SPHERE.encode("utf-16"),
    "unknown-section": SPHERE + "[bogus]\nx = 1\n",
    "unknown-key": SPHERE.replace("count = 1", "count = 1\nfoo = 2"),
    "radius-negative": SPHERE.replace("radius_m = 0.003", "radius_m = -1"),
    "radius-zero": SPHERE.replace("radius_m = 0.003", "radius_m = 0"),
    "radius-1e300": SPHERE.replace("radius_m = 0.003", "radius_m = 1e300"),
    "radius-string": SPHERE.replace("radius_m = 0.003", 'radius_m = "3 mm"'),
    "radius-nan": SPHERE.replace("radius_m = 0.003", "radius_m = nan"),
    "radius-inf": SPHERE.replace("radius_m = 0.003", "radius_m = inf"),
    "tiny-radius-and-mass": SPHERE.replace("radius_m = 0.003", "radius_m = 1e-300").replace(
        "mass_kg = 0.0009", "mass_kg = 1e-300"
    ),
    "radius-20m-mass-2.7g": SPHERE.replace("radius_m = 0.003", "radius_m = 20").replace(
        "mass_kg = 0.0009", "mass_kg = 0.0027"
    ),
    "mass-negative": SPHERE.replace("mass_kg = 0.0009", "mass_kg = -0.001"),
    "beta-2": SPHERE.replace("beta = 0.0467", "beta = 2"),
    "height-negative": SPHERE.replace("height_m = 0.02", "height_m = -0.1"),
    "height-reversed": SPHERE.replace("height_m = 0.02", "height_m = [0.2, 0.1]"),
    "height-three": SPHERE.replace("height_m = 0.02", "height_m = [0.1, 0.2, 0.3]"),
    "height-1e6": SPHERE.replace("height_m = 0.02", "height_m = 1e6"),
    "count-zero": SPHERE.replace("count = 1", "count = 0"),
    "count-float": SPHERE.replace("count = 1", "count = 1.5"),
    "count-1e7": SPHERE.replace("count = 1", "count = 10000000"),
    "count-too-big": SPHERE.replace("count = 1", "count = 100000000"),
    "max-impacts-1e8": SPHERE.replace("count = 1", "count = 1\nmax_impacts = 100000000"),
    "v-min-zero": SPHERE.replace("v_min_mps = 0.3", "v_min_mps = 0"),
    "no-drop": SPHERE.split("[drop]")[0],
    "ball-is-value": "ball = 3\n[drop]\nheight_m = 0.1\n",
    "bool-radius": SPHERE.replace("radius_m = 0.003", "radius_m = true"),
    "eps-t-2": SPHERE.replace("beta = 0.0467", "beta = 0.0467\neps_t = 2"),
}
for name, text in BAD_SCENES.items():
    files = {"bad.toml": text}
    case(
        f"simulate-scene-{name}", ["simulate", "{d}/bad.toml", "--out", "{d}/i.csv"], 2, None, files
    )
    case(f"synth-scene-{name}", ["synth", "{d}/bad.toml", "--out", "{d}/r.wav"], 2, None, files)
    case(f"budget-scene-{name}", ["budget", "{d}/bad.toml"], 2, None, files)
case("simulate-missing-scene", ["simulate", "{d}/nope.toml", "--out", "{d}/i.csv"], 2)
case("simulate-scene-is-dir", ["simulate", "{d}", "--out", "{d}/i.csv"], 2)

Y = ["synth", "{d}/synth.toml", "--out", "{d}/r.wav"]
case("synth-ok", [*Y, "--truth", "{d}/t.csv"], 0)
case("synth-out=truth", [*Y, "--truth", "{d}/r.wav"], 2, "also the output")
case("synth-out=scene", ["synth", "{d}/synth.toml", "--out", "{d}/synth.toml"], 2)
case("synth-truth=scene", [*Y, "--truth", "{d}/synth.toml"], 2, "input")
case("synth-out-flac-for-wav", ["synth", "{d}/synth.toml", "--out", "{d}/r.flac"], 2)
case("synth-out-no-ext", ["synth", "{d}/synth.toml", "--out", "{d}/r"], 2)
case("synth-truth-under-file", [*Y, "--truth", "{d}/synth.toml/t.csv"], 2)
case("synth-truth-is-dir", [*Y, "--truth", "{d}"], 2)
case("synth-seed-negative", [*Y, "--seed", "-1"], 2)
case("synth-seed-text", [*Y, "--seed", "x"], 2)
case(
    "synth-day-long",
    [*Y],
    2,
    "limit",
    {"synth.toml": SYNTH.replace("count = 1", "count = 30") + "[drops]\npause_s = 3600\n"},
)
case(
    "synth-huge-wav",
    ["synth", "{d}/big.toml", "--out", "{d}/r.wav"],
    2,
    None,
    {
        "big.toml": SYNTH.replace("count = 1", "count = 40")
        .replace("8000", "768000")
        .replace(
            "[recording]", '[drops]\npause_s = 3600\n[recording]\nchannels = 64\nsubtype = "FLOAT"'
        )
    },
)

F = ["fit", "{d}/d.csv", "--out", "{d}/c2.json"]
for opt, vals in {
    "--dV": ["nan", "inf", "-1", "0", "abc"],
    "--n-boot": ["1000000000", "1e9", "-1", "0", "abc", "10"],
    "--min-samples": ["-1", "0", "abc", "2"],
    "--seed": ["-1", "abc", "1e30"],
    "--bins": ["0", "-1", "abc", "1,0.5", "nan,1", "0.5", "1,,", "100000"],
}.items():
    for v in vals:
        case(f"fit{opt}={v}", [*F, opt, v])
case("fit-ok", F, 0)
case("fit-out=input", ["fit", "{d}/d.csv", "--out", "{d}/d.csv"], 2, "input")
case("fit-out=table", [*F, "--table", "{d}/c2.json"], 2, "also the output")
case("fit-table=input", [*F, "--table", "{d}/d.csv"], 2, "input")
case("fit-plot-is-file", [*F, "--plot", "{d}/d.csv"], 2)
case("fit-out-dir", ["fit", "{d}/d.csv", "--out", "{d}"], 2)
case("fit-missing", ["fit", "{d}/nope.csv", "--out", "{d}/c2.json"], 2)
BAD_CSV = {
    "empty": "",
    "header-only": "V_mps,eps\n",
    "wrong-columns": "a,b\n1,2\n",
    "all-nan": "V_mps,eps\nnan,nan\n,\n",
    "text-values": "V_mps,eps\nfast,high\n",
    "binary": b"\x00\x01\x02\xff" * 50,
    "negative-V": "V_mps,eps\n" + "-1,0.5\n" * 50,
    "few-rows": "V_mps,eps\n0.5,0.9\n0.6,0.9\n",
    "eps-above-1": "V_mps,eps\n"
    + "".join(f"{0.1 + i / 300:.4f},{1.2 + (i % 7) / 100}\n" for i in range(300)),
    "ragged": "V_mps,eps\n1,2,3,4\n5\n",
}
for name, text in BAD_CSV.items():
    case(
        f"fit-csv-{name}",
        ["fit", "{d}/bad.csv", "--out", "{d}/c2.json"],
        2,
        None,
        {"bad.csv": text},
    )

C = ["cool", "--cor", "constant:0.5", "--particles", "200", "--decades", "1", "--out", "{d}/T.csv"]
for opt, vals in {
    "--particles": ["1", "0", "-5", "abc", "nan", "1e12"],
    "--decades": ["nan", "inf", "-1", "0", "abc", "101", "1e300"],
    "--until": ["nan", "2", "0", "-1", "1e-300"],
    "--until-tau": ["nan", "-1", "0", "abc"],
    "--window": ["nan", "-1", "0", "1e300", "abc"],
    "--seed": ["-1", "abc", "1.5"],
}.items():
    for v in vals:
        argv = [a for a in C]
        if opt == "--until":
            argv = argv[:5] + argv[7:]
        if opt == "--particles":
            argv[argv.index("--particles") + 1] = v
        else:
            argv += [opt, v]
        case(f"cool{opt}={v}", argv)
for spec in [
    "constant:",
    "constant:nan",
    "constant:2",
    "constant:-2",
    "constant:abc",
    "viscoelastic:-1",
    "viscoelastic:nan",
    "viscoelastic:abc",
    "unknown:1",
    "",
    "stochastic:{d}/nope.json",
    "stochastic:{d}",
]:
    case(f"cool-cor={spec.replace('{d}', 'D')}", ["cool", "--cor", spec, "--out", "{d}/T.csv"])
case("cool-ok", C, 0)
case("cool-plot-xyz", [*C, "--plot", "{d}/T.xyz"], 2, "unknown format")
case("cool-out=plot", [*C, "--plot", "{d}/T.csv"], 2)
case(
    "cool-out=calibration",
    ["cool", "--cor", "stochastic:{d}/c.json", "--out", "{d}/c.json"],
    2,
    "input",
)
case("cool-out-dir", ["cool", "--cor", "constant:0.5", "--out", "{d}"], 2)
case(
    "cool-over-budget",
    [
        "cool",
        "--cor",
        "constant:0.99",
        "--particles",
        "5000000",
        "--decades",
        "20",
        "--out",
        "{d}/T.csv",
    ],
    2,
    "--force",
)
case("cool-eps1-no-tau", ["cool", "--cor", "constant:1", "--out", "{d}/T.csv"], 2)


def _cal_variant(mut):
    c = _calibration()
    mut(c)
    return json.dumps(c)


BAD_CAL = {
    "empty": "",
    "not-json": "{",
    "array": "[]",
    "wrong-schema": _cal_variant(lambda c: c.update(schema="x")),
    "version-2": _cal_variant(lambda c: c.update(version=2)),
    "no-laws": _cal_variant(lambda c: c.pop("laws")),
    "unknown-form": _cal_variant(lambda c: c["laws"]["mean"].update(form="spline")),
    "range-reversed": _cal_variant(lambda c: c.update(V_range_mps=[2.0, 1.0])),
    "range-nan": json.dumps(_calibration()).replace('"V_range_mps": [', '"V_range_mps": [NaN, '),
    "sigma-p-1e300": _cal_variant(
        lambda c: c["laws"].update(sigma_p={"form": "power", "params": {"a": 1e300, "b": 0.0}})
    ),
    "sigma-m-negative": _cal_variant(
        lambda c: c["laws"].update(sigma_m={"form": "constant", "params": {"value": -0.1}})
    ),
    "eps-max-grows-below": _cal_variant(
        lambda c: c["laws"].update(eps_max={"form": "power", "params": {"a": 0.9, "b": -0.5}})
    ),
    "two-eq48": _cal_variant(
        lambda c: c["laws"].update(
            sigma_m={"form": "eq48", "params": {}}, sigma_p={"form": "eq48", "params": {}}
        )
    ),
    "extrapolation-bogus": _cal_variant(lambda c: c.update(extrapolation={"mode": "spline"})),
}
for name, text in BAD_CAL.items():
    case(
        f"cool-cal-{name}",
        [
            "cool",
            "--cor",
            "stochastic:{d}/bad.json",
            "--particles",
            "200",
            "--decades",
            "1",
            "--out",
            "{d}/T.csv",
        ],
        2,
        None,
        {"bad.json": text},
    )

B = ["budget", "{d}/synth.toml", "--sources", "timing", "--no-total"]
for opt, vals in {
    "--seed": ["-1", "abc"],
    "--drops": ["0", "-1", "abc", "20000000", "10000000"],
    "--bins": ["0", "-1", "abc"],
}.items():
    for v in vals:
        case(f"budget{opt}={v}", [*B, opt, v])
case("budget-report=scene", [*B, "--report", "{d}/synth.toml"], 2, "input")
case(
    "budget-report=recording",
    ["budget", "--recording", "{d}/rec.wav", "--report", "{d}/rec.wav"],
    2,
    "input",
)
case("budget-report-dir", [*B, "--report", "{d}"], 2)
case("budget-report-under-file", [*B, "--report", "{d}/synth.toml/r.md"], 2)
case("budget-plot-is-file", [*B, "--plot", "{d}/synth.toml"], 2)
case("budget-scene-and-recording", [*B, "--recording", "{d}/rec.wav"], 2)
case("budget-nothing", ["budget"], 2)
case("budget-channel-for-scene", [*B, "--channel", "0"], 2)
case("budget-sources-empty", ["budget", "{d}/synth.toml", "--sources", ","], 2)
case("budget-sources-unknown", ["budget", "{d}/synth.toml", "--sources", "magic"], 2)
case("budget-recording-missing", ["budget", "--recording", "{d}/nope.wav"], 2)
case("budget-recording-garbage", ["budget", "--recording", "{d}/g.wav"], 2, None, {"g.wav": b"x"})
case("no-command", [], 2)
case("unknown-command", ["frobnicate"], 2)


@pytest.mark.parametrize(
    ("cid", "argv", "code", "needle", "files"), CASES, ids=[c[0] for c in CASES]
)
def test_bad_or_unusual_input(cid, argv, code, needle, files, base, tmp_path, capsys):
    d = tmp_path / "w"
    shutil.copytree(base, d)
    for name, content in files.items():
        p = d / name
        p.parent.mkdir(parents=True, exist_ok=True)
        (p.write_bytes if isinstance(content, bytes) else p.write_text)(content)
    before = _hashes(d)
    argv = [a.replace("{d}", str(d)) for a in argv]
    got, out, err = _run(argv, capsys)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert got == code, (got, err[-2000:])
    assert "internal error" not in err and "Traceback" not in err, err
    after = _hashes(d)
    assert not [p for p in after if ".part" in p], after  # no temporaries left
    for name, h in before.items():  # inputs (and all earlier files) unchanged
        if got == 0 and name.endswith((".csv", ".json", ".wav", ".png")) and name not in files:
            continue
        assert after.get(name) == h, f"{name} changed or vanished"
    if code == 2:
        assert len(lines) == 1, lines  # one line
        assert after == before  # a refused run changes nothing
        if needle:
            assert needle in err, err


def test_battery_has_at_least_250_cases():
    assert len(CASES) + 4 >= 250  # + the 4 interruption cases below


def test_two_runs_on_the_same_output(base, tmp_path, capsys):
    d = tmp_path / "w"
    shutil.copytree(base, d)
    argv = ["simulate", str(d / "s.toml"), "--out", str(d / "i.csv")]
    assert _run(argv, capsys)[0] == 0
    first = (d / "i.csv").read_bytes()
    assert _run(argv, capsys)[0] == 0
    assert (d / "i.csv").read_bytes() == first
    assert not list(d.glob(".*part*"))


def test_failed_run_keeps_the_previous_outputs(base, tmp_path, capsys):
    d = tmp_path / "w"
    shutil.copytree(base, d)
    assert (
        _run(
            ["fit", str(d / "d.csv"), "--out", str(d / "c2.json"), "--table", str(d / "b.csv")],
            capsys,
        )[0]
        == 0
    )
    before = _hashes(d)
    # the same run with a --plot that is a file: refused, c2.json and b.csv untouched
    code, _, err = _run(
        [
            "fit",
            str(d / "d.csv"),
            "--out",
            str(d / "c2.json"),
            "--table",
            str(d / "b.csv"),
            "--plot",
            str(d / "d.csv"),
        ],
        capsys,
    )
    assert code == 2 and _hashes(d) == before, err


# ------------------------------------------------------------------ interruptions
def _spawn(argv, cwd):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, "-m", "bouncelab", *argv],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


class _Terminal:
    """A pty for a child's stderr, drained all the time by a thread (the child never waits
    on a full terminal buffer: it runs at its own pace)."""

    def __init__(self):
        self.master, self.slave = pty.openpty()
        fcntl.ioctl(self.slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 160, 0, 0))
        self.chunks: list[str] = []
        self.thread = threading.Thread(target=self._drain, daemon=True)

    def _drain(self):
        while True:
            try:
                data = os.read(self.master, 65536)
            except OSError:  # EIO: the child closed the terminal
                return
            if not data:
                return
            self.chunks.append(data.decode(errors="replace"))

    def start(self):
        os.close(self.slave)  # the child holds it now
        self.thread.start()

    def text(self) -> str:
        return "".join(self.chunks)

    def wait_for(self, proc, pattern: re.Pattern, timeout_s: float) -> str:
        """The text so far once ``pattern`` is in it; fails if the child ends first."""
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            text = self.text()
            if pattern.search(text):
                return text
            if proc.poll() is not None:
                break
            time.sleep(0.05)
        pytest.fail(f"no {pattern.pattern!r} on the terminal (exit {proc.poll()}): {text[-500:]!r}")

    def close(self):
        self.thread.join(timeout=10.0)
        os.close(self.master)


def _interrupt_when(proc, sig, ready):
    """Send ``sig`` to ``proc`` once ``ready()`` returns (it fails the test if the child
    ends first): (what ``ready`` returned, stdout, stderr); the child is killed whatever
    happens."""
    try:
        got = ready()
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return got, stdout, stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_interrupted_cool_writes_the_curve_so_far(sig, tmp_path):
    """A run that cannot finish before the signal (12 decades at eps = 0.999 and 10^5
    particles: ~2e9 collisions, minutes at the blocked kernel's 1e7/s; 20000 particles
    ran to its end under load before the signal came) is interrupted once its progress bar shows it
    cooling: exit 130, the curve so far (every output time the bar showed, tau strictly
    increasing, T falling but above the target), the summary and a line saying so, no
    temporaries. stderr is a terminal (a pty) so that the progress bar is drawn."""
    decades = 12
    out = tmp_path / "T.csv"
    argv = ["cool", "--cor", "constant:0.999", "--particles", "100000", "--decades", str(decades)]
    argv += ["--force", "--seed", "2", "--out", str(out), "--json"]
    term = _Terminal()
    proc = subprocess.Popen(
        [sys.executable, "-m", "bouncelab", *argv],
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=term.slave,
        text=True,
    )
    term.start()
    try:
        # running: the bar has shown T below 0.99 (a cold numba cache compiles first). Any
        # such T: under load the bar is redrawn rarely and may jump past 0.90-0.98.
        below = re.compile(r"T = (0\.[0-8]\d*|0\.9(?:[0-8]\d*)?(?!\d)|\d(\.\d+)?e-\d+)")
        running = functools.partial(term.wait_for, proc, below, 240.0)
        text, stdout, _ = _interrupt_when(proc, sig, running)
    finally:
        term.close()
    last = list(re.finditer(r"T = ([-+.0-9e]+), tau = ([-+.0-9e]+)", text))[-1]
    text = term.text()
    assert "Traceback" not in text and "internal error" not in text, text[-2000:]
    assert proc.returncode == 130, text[-2000:]  # bouncelab.cli: 130 = interrupted
    said = re.search(r"interrupted at T = ([-+.0-9e]+): wrote the curve so far to (\S+)", text)
    assert said and said.group(2) == str(out), text[-2000:]
    df = pd.read_csv(out)
    assert list(df.columns) == ["tau", "T", "collisions_per_particle", "T_theory"]
    tau, T, cpp = (df[c].to_numpy() for c in ("tau", "T", "collisions_per_particle"))
    assert np.all(np.isfinite(df.to_numpy())) and tau[0] == 0.0 and T[0] == 1.0
    assert np.all(np.diff(tau) > 0) and np.all(np.diff(cpp) >= 0) and np.all(T > 0)
    assert tau[-1] >= float(last.group(2)) * (1 - 1e-3)  # every time the bar showed
    assert 10.0**-decades < T[-1] < 0.99  # cooled, but stopped before the target
    assert float(said.group(1)) == pytest.approx(T[-1], rel=1e-3)
    summary = json.loads(stdout)
    assert summary["reached_target"] is False
    assert summary["T_final"] == pytest.approx(T[-1], rel=1e-9)
    assert summary["decades_reached"] < decades
    left = [p.name for p in tmp_path.iterdir()]
    assert left == ["T.csv"], left  # no temporaries (.T.csv.*.part*)


def _wait_for_growth(proc, d: Path, keep: set, nbytes: int, timeout_s: float) -> None:
    """Return once a file in ``d`` other than ``keep`` holds more than ``nbytes`` (a
    temporary being written); fails if the child ends first."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        with contextlib.suppress(FileNotFoundError):  # a temporary renamed meanwhile
            if any(p.stat().st_size > nbytes for p in d.iterdir() if p.name not in keep):
                return
        if proc.poll() is not None:
            break
        time.sleep(0.02)
    pytest.fail(f"no temporary of > {nbytes} bytes (exit {proc.poll()}): {sorted(os.listdir(d))}")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_interrupted_synth_leaves_nothing(sig, tmp_path):
    """A recording that cannot be finished before the signal (150 drops at 192 kHz: ~370 s
    of audio, ~140 MB, seconds of rendering) is interrupted once its temporary WAV has
    grown past 1 MB (rendering under way): exit 130, one line saying so, no recording, no
    truth table, no temporaries. Under SIGTERM the previous outputs are there and must be
    left byte for byte."""
    scene = tmp_path / "s.toml"
    scene.write_text(SYNTH.replace("count = 1", "count = 150").replace("8000", "192000"))
    out, truth = tmp_path / "r.wav", tmp_path / "t.csv"
    if sig == signal.SIGTERM:
        out.write_bytes(b"previous recording")
        truth.write_text("previous truth\n")
    before = _listing(tmp_path)
    argv = ["synth", str(scene), "--out", str(out), "--truth", str(truth), "--seed", "3"]
    proc = _spawn(argv, tmp_path)
    rendering = functools.partial(_wait_for_growth, proc, tmp_path, set(before), 1 << 20, 120.0)
    _, stdout, err = _interrupt_when(proc, sig, rendering)
    assert "Traceback" not in err and "internal error" not in err, err
    assert proc.returncode == 130, err  # bouncelab.cli: 130 = interrupted
    assert err.strip() == "bouncelab synth: interrupted" and stdout == "", (stdout, err)
    assert _listing(tmp_path) == before  # nothing half-written, no temporaries


# ------------------------------------------------------------------ permissions
# Root ignores mode bits through its capabilities CAP_DAC_OVERRIDE and CAP_DAC_READ_SEARCH.
# As root the CLI runs with those two dropped from its bounding set (setpriv), so that mode
# bits deny root like any owner; where that is not possible, as the unprivileged user 65534
# (nobody) through setpriv or runuser. Not as root, mode bits deny the access to ourselves.
DAC_CAPS = "-dac_override,-dac_read_search"
NOBODY = 65534
_IMPORTS = "import bouncelab, numba, numpy, pandas, scipy, soundfile, matplotlib, tqdm"


def _drop_privileges() -> list[str] | None:
    """The command prefix that runs a program as user/group 65534, or None if none here."""
    if shutil.which("setpriv"):
        return ["setpriv", f"--reuid={NOBODY}", f"--regid={NOBODY}", "--clear-groups"]
    if shutil.which("runuser"):
        return ["runuser", "-u", "nobody", "--"]
    return None


@functools.cache
def _without_dac_override() -> list[str] | None:
    """The command prefix that runs a program as root without the capabilities that
    override mode bits, or None if setpriv cannot do it here."""
    if not shutil.which("setpriv"):
        return None
    prefix = ["setpriv", f"--bounding-set={DAC_CAPS}"]
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        if subprocess.run([*prefix, "true"], capture_output=True, timeout=30).returncode == 0:
            return prefix
    return None


@functools.cache
def _unprivileged_python(prefix: tuple[str, ...]) -> tuple[str, str]:
    """``(python, PYTHONPATH)`` of a Python the unprivileged user can run (with the
    command ``prefix``) that imports bouncelab and its dependencies; else skip, saying why.

    This interpreter first; if its files are not the user's to read (a venv made from
    an interpreter under /root), the system's python3 of the same version with this
    interpreter's site-packages on PYTHONPATH (same minor version: the same ABI).
    """
    tried = []
    # this process's package folders (a venv's, or those on its PYTHONPATH), not its stdlib
    sites = [p for p in sys.path if Path(p).name in ("site-packages", "dist-packages")]
    path = os.pathsep.join([str(ROOT), *dict.fromkeys(sites)])
    version = f"{sys.version_info[0]}.{sys.version_info[1]}"
    check = f"import sys; assert sys.version_info[:2] == {tuple(sys.version_info[:2])}; {_IMPORTS}"
    candidates = [sys.executable]
    candidates += [p for p in (f"/usr/bin/python{version}", "/usr/bin/python3") if Path(p).exists()]
    env = {"PATH": "/usr/bin:/bin", "HOME": "/tmp", "PYTHONDONTWRITEBYTECODE": "1"}
    for python in dict.fromkeys(candidates):
        r = subprocess.run(
            [*prefix, python, "-c", check],
            env={**env, "PYTHONPATH": path},
            cwd="/tmp",
            capture_output=True,
            text=True,
            timeout=120,
        )
        if r.returncode == 0:
            return python, path
        tried.append(f"{python}: {(r.stderr.strip().splitlines() or ['?'])[-1]}")
    why = "; ".join(tried)
    pytest.skip(f"no Python that the unprivileged user can run imports bouncelab: {why}")


@pytest.fixture
def unprivileged(base):
    """A folder in /tmp that the unprivileged user can enter, and how to run the CLI there.

    ``w``: a folder the user may write; ``ro``: one it may not; readable copies of the
    inputs (rec.wav, synth.toml, c.json) and unreadable ones (secret.*). Yields
    ``(folder, argv start of the CLI, env)``.
    """
    import tempfile

    d = Path(tempfile.mkdtemp(prefix="bouncelab-perm-", dir="/tmp"))
    os.chmod(d, 0o755)  # mkdtemp's 0700 would keep the user out
    root = os.geteuid() == 0
    try:
        for sub in ("w", "ro", "cache"):
            (d / sub).mkdir()
        for name, secret in (("rec.wav", "secret.wav"), ("synth.toml", "secret.toml")):
            shutil.copy(base / name, d / name)
            shutil.copy(base / name, d / secret)
        (d / "c.json").write_text(json.dumps(_calibration()))
        shutil.copy(d / "c.json", d / "secret.json")
        for p in d.iterdir():
            os.chmod(p, 0o644 if p.is_file() else 0o755)
        prefix = _without_dac_override() if root else []
        if prefix is None:  # root, and its mode-bit override cannot be dropped: be nobody
            prefix = _drop_privileges()
            if prefix is None:
                pytest.skip("running as root and neither setpriv nor runuser is installed")
            for sub in ("w", "cache"):
                os.chown(d / sub, NOBODY, NOBODY)  # ro stays root's, 0755
            for p in d.glob("secret.*"):
                os.chmod(p, 0o600)  # root's
        else:  # mode bits deny this user (root without CAP_DAC_OVERRIDE, or not root)
            os.chmod(d / "ro", 0o555)
            for p in d.glob("secret.*"):
                os.chmod(p, 0o000)
        env = {
            "PATH": os.environ.get("PATH", "/usr/bin:/bin"),
            "HOME": str(d / "cache"),
            "LANG": "C.UTF-8",
            "PYTHONDONTWRITEBYTECODE": "1",
            "NUMBA_CACHE_DIR": str(d / "cache" / "numba"),
            "MPLCONFIGDIR": str(d / "cache" / "mpl"),
        }
        python, env["PYTHONPATH"] = _unprivileged_python(tuple(prefix))
        yield d, [*prefix, python, "-m", "bouncelab"], env
    finally:
        for p in (d / "ro", *d.glob("secret.*")):
            with contextlib.suppress(OSError):
                os.chmod(p, 0o755 if p.is_dir() else 0o644)
        shutil.rmtree(d, ignore_errors=True)


COOL_SMALL = ["--particles", "500", "--decades", "1"]
PERMISSION_CASES = [
    # (id, argv, the path the message names)
    ("analyse-out-folder", ["analyse", "rec.wav", "--out", "ro"], "ro"),
    ("analyse-out-subfolder", ["analyse", "rec.wav", "--out", "ro/res"], "ro"),
    ("analyse-input", ["analyse", "secret.wav", "--out", "w/res"], "secret.wav"),
    ("synth-out-folder", ["synth", "synth.toml", "--out", "ro/r.wav"], "ro"),
    ("synth-input", ["synth", "secret.toml", "--out", "w/r.wav"], "secret.toml"),
    ("cool-out-folder", ["cool", "--cor", "constant:0.9", *COOL_SMALL, "--out", "ro/T.csv"], "ro"),
    (
        "cool-input",
        ["cool", "--cor", "stochastic:secret.json", *COOL_SMALL, "--out", "w/T.csv"],
        "secret.json",
    ),
]


@pytest.mark.parametrize(
    ("argv", "named"), [c[1:] for c in PERMISSION_CASES], ids=[c[0] for c in PERMISSION_CASES]
)
def test_permission_denied_is_one_line_and_writes_nothing(argv, named, unprivileged):
    """An output folder the user may not write, an input it may not read: exit 2, one line
    naming the path and "permission denied", no output, no temporary, inputs unchanged."""
    d, cli, env = unprivileged
    before = _listing(d)
    r = subprocess.run([*cli, *argv], cwd=d, env=env, capture_output=True, text=True, timeout=300)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2, r.stderr
    assert len(lines) == 1 and lines[0].startswith(f"bouncelab {argv[0]}: error: "), lines
    assert named in lines[0] and "permission denied" in lines[0].lower(), lines[0]
    assert "internal error" not in r.stderr and "Traceback" not in r.stderr
    assert _listing(d) == before  # nothing written, nothing left, inputs unchanged


def _listing(d: Path) -> dict:
    """Every file and folder under ``d`` (hidden ones too) with its content hash; the
    caches of the unprivileged Python (numba, matplotlib) left out."""
    got = {}
    for p in sorted(d.rglob("*")):
        rel = p.relative_to(d)
        if rel.parts[0] == "cache":
            continue
        is_file = p.is_file() and os.access(p, os.R_OK)
        got[str(rel)] = hashlib.sha256(p.read_bytes()).hexdigest() if is_file else p.is_dir()
    return got


# ------------------------------------------------------------------ property-based tests
from hypothesis import HealthCheck, example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from bouncelab.errors import BounceLabError  # noqa: E402

_toml_scalars = st.one_of(
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=8),
    st.lists(st.floats(-1e3, 1e3), max_size=3),
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.dictionaries(
        st.sampled_from(["ball", "drop", "recording", "plate", "noise", "bogus"]),
        st.dictionaries(
            st.sampled_from(
                [
                    "radius_m",
                    "mass_kg",
                    "density_kgpm3",
                    "beta",
                    "height_m",
                    "count",
                    "sample_rate_Hz",
                    "white_rms",
                    "max_impacts",
                    "v_min_mps",
                    "x",
                ]
            ),
            _toml_scalars,
            max_size=5,
        ),
        max_size=4,
    )
)
def test_scene_validator_accepts_or_names_the_problem(raw):
    """Any document: a validated scene within every declared bound, or a SceneError."""
    from bouncelab.scene import SECTIONS, validate_scene

    try:
        scene = validate_scene(raw)
    except BounceLabError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    for section, values in scene.items():
        for name, value in values.items():
            key = SECTIONS[section][name]
            nums = value if isinstance(value, list | tuple) else [value]
            for v in nums:
                if isinstance(v, int | float) and not isinstance(v, bool):
                    assert np.isfinite(v)
                    if key.lo is not None:
                        assert v >= key.lo
                    if key.hi is not None:
                        assert v <= key.hi
    if "ball" in scene and scene["ball"].get("mass_kg") is not None:
        from model.drag import BALL_DENSITY_RANGE_KGPM3

        r, m = scene["ball"]["radius_m"], scene["ball"]["mass_kg"]
        rho = m / (4 / 3 * np.pi * r**3)
        assert BALL_DENSITY_RANGE_KGPM3[0] <= rho <= BALL_DENSITY_RANGE_KGPM3[1]


_law = st.one_of(
    st.builds(lambda v: {"form": "constant", "params": {"value": v}}, st.floats(-2, 2)),
    st.builds(lambda b: {"form": "pade14", "params": {"beta": b}}, st.floats(-0.1, 0.5)),
    st.builds(
        lambda a, b: {"form": "power", "params": {"a": a, "b": b}},
        st.floats(-1, 1e300),
        st.floats(-3, 3),
    ),
    st.builds(
        lambda d, e: {"form": "power_mean", "params": {"delta": d, "eta": e}},
        st.floats(-1, 1),
        st.floats(-1, 1),
    ),
    st.just({"form": "eq48", "params": {}}),
)


@settings(max_examples=300, deadline=None)
@given(
    eps_max=_law,
    sigma_m=_law,
    sigma_p=_law,
    mean=_law,
    lo=st.floats(0, 2),
    width=st.floats(-1, 3),
)
@example(  # found by hypothesis: V_range_mps = [0, 5e-324] crashed the loader's geomspace
    eps_max={"form": "constant", "params": {"value": 0.0}},
    sigma_m={"form": "constant", "params": {"value": 0.0}},
    sigma_p={"form": "constant", "params": {"value": 0.0}},
    mean={"form": "eq48", "params": {}},
    lo=0.0,
    width=5e-324,
)
def test_calibration_loader_accepts_only_physical_laws(eps_max, sigma_m, sigma_p, mean, lo, width):
    """A calibration is refused with a ParameterError, or it is physical on its range:
    positive widths and finite laws everywhere on V_range_mps."""
    from model.calibration import LAW_NAMES, evaluate_calibration, validate_calibration

    d = {
        "schema": "bouncelab.calibration",
        "version": 1,
        "laws": {"eps_max": eps_max, "sigma_m": sigma_m, "sigma_p": sigma_p, "mean": mean},
        "V_range_mps": [lo, lo + width],
    }
    try:
        c = validate_calibration(d)
    except BounceLabError as exc:
        assert str(exc)
        return
    lo_, hi_ = c["V_range_mps"]
    assert 0 <= lo_ < hi_
    V = np.geomspace(max(lo_, 1e-9 * hi_), hi_, 50)
    vals = evaluate_calibration(c, V)
    for k in LAW_NAMES:
        assert np.all(np.isfinite(vals[k]))
    assert np.all(vals["sigma_m"] > 0) and np.all(vals["sigma_p"] > 0)


def test_truncated_ogg_is_detected(tmp_path):
    from acoustics import io

    x = np.zeros(48000 * 2)
    x[::4800] = 0.5
    sf.write(tmp_path / "a.ogg", x, 48000)
    data = (tmp_path / "a.ogg").read_bytes()
    (tmp_path / "cut.ogg").write_bytes(data[: len(data) * 3 // 4])
    assert not io.ogg_truncated(tmp_path / "a.ogg")
    assert io.ogg_truncated(tmp_path / "cut.ogg")


# ------------------------------------------------------------------ the real pipeline
def test_real_pipeline_refuses_then_runs_with_clamp(real_dir, tmp_path, capsys):
    """analyse -> fit -> cool on the trampoline recording (issue 11): the fitted laws
    (eta < 0, sigma_m ~ V^-1.8) gain energy below the fitted speeds, so cool refuses and
    names the law; --extrapolate clamp runs to the end."""
    rec = real_dir / "mth337_atomic_trampoline.wav"
    if not rec.exists():
        pytest.skip("trampoline recording absent")
    assert main(["analyse", str(rec), "--out", str(tmp_path / "a")]) == 0
    table = tmp_path / "a" / "mth337_atomic_trampoline.csv"
    cal = tmp_path / "calib.json"
    argv = ["fit", str(table), "--bins", "3", "--min-samples", "10", "--out", str(cal)]
    assert main(argv) == 0
    out, _ = capsys.readouterr()
    assert "warning: laws." in out
    assert json.loads(cal.read_text())["extrapolation"]["to_zero_ok"] is False
    cool = [
        "cool",
        "--cor",
        f"stochastic:{cal}",
        "--particles",
        "2000",
        "--out",
        str(tmp_path / "T.csv"),
    ]
    assert main(cool) == 2
    _, err = capsys.readouterr()
    assert "laws.sigma_m" in err and "--extrapolate clamp" in err
    assert not (tmp_path / "T.csv").exists()
    assert main([*cool, "--extrapolate", "clamp"]) == 0
    out, err = capsys.readouterr()
    assert "estimate" in err and "T fell by" in out and "clamped" in out


def test_disk_full_on_one_file_fails_that_file_only(base, tmp_path, capsys, monkeypatch):
    """An environment error (ENOSPC) while writing one recording's outputs is that file's
    failure: the batch goes on, exit 1, one line for it, no temporaries."""
    import errno

    from bouncelab import outputs

    d = tmp_path / "w"
    shutil.copytree(base, d)
    shutil.copy(d / "rec.wav", d / "rec2.wav")
    real_commit = outputs.OutputPlan.commit

    def commit(self):
        if any(p.stem == "rec" for p, _ in self.outputs):
            raise OSError(errno.ENOSPC, "No space left on device", str(d / "o"))
        real_commit(self)

    monkeypatch.setattr(outputs.OutputPlan, "commit", commit)
    code, _, err = _run(
        ["analyse", str(d / "rec.wav"), str(d / "rec2.wav"), "--out", str(d / "o"), "--jobs", "1"],
        capsys,
    )
    assert code == 1, err
    assert "No space left on device" in err and "internal error" not in err
    archive = {"manifest.sqlite", "impacts.parquet"}  # the archive's own files (issue 12)
    names = [p.name for p in (d / "o").iterdir() if not p.name.startswith(".")]
    assert sorted(set(names) - archive) == ["rec2.csv", "rec2.json"]
    assert not [p for p in (d / "o").rglob("*") if ".part" in p.name]
