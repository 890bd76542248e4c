"""docs/tutorial.md runs: its ```python blocks, in order, on the real recording it names.

The tutorial's recording (eepsmedia's pingpong.wav) is read from the shared folder of
real recordings (``real_dir``; the test skips without it); the block that says where the
file is gets that path instead. The blocks run in a temporary working folder (they
write figures and a calibration there); then the quantities they print are checked to be
physical.
"""

from __future__ import annotations

import contextlib
import io
import math
import re
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")

TUTORIAL = Path(__file__).resolve().parents[1] / "docs" / "tutorial.md"
RECORDING_LINE = re.compile(r'^RECORDING = Path\("pingpong\.wav"\).*$', re.MULTILINE)


def python_blocks(text: str) -> list[str]:
    """The code of the ```python fenced blocks of a Markdown text, in order."""
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.MULTILINE | re.DOTALL)


def test_tutorial_runs_and_is_physical(real_dir, tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    blocks = python_blocks(TUTORIAL.read_text(encoding="utf-8"))
    assert len(blocks) >= 5
    wav = real_dir / "eepsmedia_pingpong.wav"
    code, n = RECORDING_LINE.subn(f"RECORDING = Path({str(wav)!r})", "\n".join(blocks))
    assert n == 1, 'the tutorial must set RECORDING = Path("pingpong.wav") once'
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": "__tutorial__"}
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out):
            exec(compile(code, str(TUTORIAL), "exec"), ns)
    finally:
        plt.close("all")
    printed = out.getvalue()
    # 1. impacts and eps(V): a ping-pong ball on a hard floor keeps ~95 % of its speed
    s = ns["result"].summary
    assert s["n_impacts"] >= 25 and s["n_eps"] >= 20
    assert 0 < s["eps_median"] < 1 and 0.9 < s["eps_median"] < 0.99
    eps = ns["result"].impacts["eps"].dropna().to_numpy()
    assert np.all((eps > 0) & (eps < 1.1))
    # drag removes energy in flight: the drag-corrected COR is the higher one
    assert ns["s"]["eps_median"] > ns["plain"].summary["eps_median"]
    assert f"median eps = {s['eps_median']:.4f}" in printed
    # 2. the asymmetric Laplace fit: finite parameters, widths positive and small
    calib = ns["calib"]
    params = [v for law in calib.laws.values() for v in law.values()]
    assert params and all(math.isfinite(v) for v in params)
    t = calib.bins.table
    assert ((t["sigma_m"] > 0) & (t["sigma_m"] < 0.05) & (t["sigma_p"] > 0)).all()
    assert ((t["eps_max"] > 0.9) & (t["eps_max"] < 1)).all()
    # 3. the cooling gas: T fell two decades, the exponent near kinetic theory's
    g = ns["gas"].summary
    assert g["decades_reached"] >= 2 and g["reached_target"]
    assert math.isfinite(g["k"]) and abs(g["k"] - g["k_theory_window"]) < 0.15
    assert g["max_rel_dev_from_theory"] < 0.1
    for name in (
        "pingpong_analysis.png",
        "pingpong_laplace.png",
        "pingpong_cooling.png",
        "pingpong_calibration.json",
    ):
        assert (tmp_path / name).stat().st_size > 0, name
