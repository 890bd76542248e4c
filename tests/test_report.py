"""The HTML report of every pick (acoustics/report.py) and its Python/CLI entry points.

The signals are built here (tests/test_onset.py's bursts at known times). The page is
checked as text (structure, one window per impact holding the samples, no network
reference) and, where Chromium is installed, in a real headless browser: it renders,
its JavaScript builds one panel per impact, and the console stays empty.
"""

from __future__ import annotations

import base64
import json
import re
from html.parser import HTMLParser

import numpy as np
import pandas as pd
import pytest
import soundfile as sf
from browser import find_browser, run_browser
from test_onset import bouncing_signal

from acoustics import onset, report
from acoustics.pipeline import analyse_signal
from bouncelab import AnalysisResult, analyse
from bouncelab.cli import main
from bouncelab.errors import ParameterError

FS = 44100.0
VOID = {"meta", "br", "input", "img", "link", "hr", "wbr", "source"}


class _TagChecker(HTMLParser):
    """Every non-void element closed, in order."""

    def __init__(self):
        super().__init__()
        self.stack, self.errors, self.ids = [], [], []

    def handle_starttag(self, tag, attrs):
        if dict(attrs).get("id"):
            self.ids.append(dict(attrs)["id"])
        if tag not in VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1:]}")
        else:
            self.stack.pop()


def check_html(page: str) -> _TagChecker:
    assert page.startswith("<!DOCTYPE html>")
    p = _TagChecker()
    p.feed(page)
    p.close()
    assert p.errors == [] and p.stack == []
    assert len(p.ids) == len(set(p.ids)), "duplicate ids"
    return p


def payload(page: str) -> dict:
    m = re.search(r'<script type="application/json" id="report-data">(.*?)</script>', page, re.S)
    return json.loads(m.group(1))


def decode(b64: str, scale: float) -> np.ndarray:
    return np.frombuffer(base64.b64decode(b64), dtype="<i2").astype(float) * scale


@pytest.fixture(scope="module")
def drop():
    """A recording of one drop with a click 20 ms after its 5th impact; table, summary."""
    rng = np.random.default_rng(13)
    x, times, _ = bouncing_signal(rng, fs_Hz=FS, snr_dB=40.0)
    table, summary = analyse_signal(x, fs_Hz=FS)
    return x, table, summary


def test_page_structure_one_window_per_impact(drop):
    x, table, summary = drop
    page = report.report_html(table, summary, signal=x, fs_Hz=FS, title="drop <1>")
    check_html(page)
    assert "<title>drop &lt;1&gt; — bouncelab report</title>" in page
    d = payload(page)
    n_other = len(summary["rejected_tau_s"]) + len(summary["clutter_tau_s"])
    assert len(table) > 10
    assert len(d["windows"]) == len(table) + n_other
    assert sorted(d["order"]) == list(range(len(table)))
    assert d["columns"]["tau_s"] == pytest.approx(table["tau_s"].tolist(), rel=1e-11)
    assert set(d["columns"]) == set(table.columns)


def test_self_contained_no_network(drop):
    x, table, summary = drop
    page = report.report_html(table, summary, signal=x, fs_Hz=FS)
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", page, re.I)
    assert not re.search(r"<link|@import|url\(|<iframe|fetch\(|XMLHttpRequest", page, re.I)
    assert "http://" not in page and "https://" not in page


def test_windows_hold_the_raw_and_highpassed_samples(drop):
    x, table, summary = drop
    d = payload(report.report_html(table, summary, signal=x, fs_Hz=FS))
    y = onset.highpass(x, fs_Hz=FS, cutoff_Hz=summary["detector"]["highpass_Hz"])
    half = d["half"]
    assert half == round(2e-3 * FS)
    for j, w in enumerate(d["windows"][: len(table)]):
        s = w["s"]
        assert s == int(np.floor(table["tau_s"][j] * FS)) - half  # tau at the window centre
        raw, hp = decode(w["raw"], w["sr"]), decode(w["hp"], w["sh"])
        assert raw.size == hp.size == 2 * half + 1
        # int16 quantisation to the window's peak: half a step
        assert np.max(np.abs(raw - x[s : s + raw.size])) <= 0.51 * w["sr"]
        # 30 ms of context: the filter has forgotten what came before (1e-4 of the peak)
        ref = y[s : s + hp.size]
        assert np.max(np.abs(hp - ref)) <= 0.51 * w["sh"] + 1e-4 * np.max(np.abs(ref))


def test_envelope_is_the_min_max_per_bucket(drop):
    x, table, summary = drop
    d = payload(report.report_html(table, summary, signal=x, fs_Hz=FS))
    e = d["env"]
    b = e["bucket"]
    mn, mx = decode(e["mn"], e["scale"]), decode(e["mx"], e["scale"])
    n = x.size // b
    assert mn.size == -(-x.size // b)
    ref = x[: n * b].reshape(n, b)
    tol = 0.51 * e["scale"]
    assert np.max(np.abs(mn[:n] - ref.min(axis=1))) <= tol
    assert np.max(np.abs(mx[:n] - ref.max(axis=1))) <= tol


def test_file_read_blockwise_equals_memory(drop, tmp_path, monkeypatch):
    x, table, summary = drop
    wav = tmp_path / "drop.wav"
    sf.write(wav, x, int(FS), subtype="FLOAT")
    x32, _ = sf.read(wav, dtype="float64")
    mem = payload(report.report_html(table, summary, signal=x32, fs_Hz=FS))
    monkeypatch.setattr(report, "_BLOCK_FRAMES", 3000)  # many block boundaries
    summ = {**summary, "path": str(wav), "channel": 0}
    page = report.report_html(table, summ)
    assert "<title>drop.wav" in page
    f = payload(page)
    assert f["windows"] == mem["windows"]
    assert f["env"] == mem["env"]


def test_flags_from_flag_and_boolean_columns_order_the_gallery(drop):
    x, table, summary = drop
    tab = table.copy()
    tab["faint"] = False
    tab.loc[[3, 7], "faint"] = True
    tab.loc[10, "flag"] = "double?"
    tab["significance"] = np.linspace(1, 2, len(tab))  # an extra column is shown
    d = payload(report.report_html(tab, summary, signal=x, fs_Hz=FS))
    assert "faint" in d["flags"][3] and "double?" in d["flags"][10]
    assert d["order"][:3] == [10, 3, 7]  # suspect, then faint, each in time order
    assert "significance" in d["columns"] and "faint" in d["columns"]
    assert report.impact_flags(tab)[7] == [f for f in tab["flag"][7].split(";") if f] + ["faint"]


def test_silence_gives_an_empty_gallery():
    x = np.zeros(int(0.5 * FS))
    table, summary = analyse_signal(x, fs_Hz=FS)
    page = report.report_html(table, summary, signal=x, fs_Hz=FS)
    check_html(page)
    d = payload(page)
    assert d["windows"] == [] and d["quantiles"] is None


@pytest.mark.parametrize(
    "kwargs, ok",
    [
        ({"signal": np.zeros(100), "fs_Hz": FS}, True),
        ({"signal": np.zeros(100)}, False),
        ({}, False),
    ],
)
def test_bad_input_is_a_parameter_error_and_writes_nothing(tmp_path, kwargs, ok):
    table, summary = analyse_signal(np.zeros(100), fs_Hz=FS)
    summary.pop("path", None)
    out = tmp_path / "r.html"
    if ok:
        assert report.write_report(out, table, summary, **kwargs) == out and out.exists()
    else:
        with pytest.raises(ParameterError):
            report.write_report(out, table, summary, **kwargs)
        assert list(tmp_path.iterdir()) == []


def test_index_page_one_line_per_recording(drop):
    _, table, summary = drop
    rows = [
        {"name": "a.wav", "href": "a.html", "summary": summary, "table": table},
        {"name": "b<x>.wav", "error": "b.wav: no such file"},
    ]
    page = report.index_html(rows)
    check_html(page)
    assert page.count("<tr") == 3 and 'href="a.html"' in page
    assert "b&lt;x&gt;.wav" in page and "no such file" in page
    assert f"{summary['eps_median']:.4f}" in page and "end 1" in page


def test_cli_report_and_index(drop, tmp_path):
    x = drop[0]
    for name in ("a", "b"):
        sf.write(tmp_path / f"{name}.wav", x, int(FS), subtype="PCM_24")
    out = tmp_path / "out"
    assert main(["analyse", str(tmp_path / "a.wav"), "--out", str(out), "--report"]) == 0
    assert (out / "a.html").exists() and not (out / "index.html").exists()
    recs = [str(tmp_path / "a.wav"), str(tmp_path / "b.wav"), str(tmp_path / "none.wav")]
    assert main(["analyse", *recs, "--out", str(out), "--report"]) == 1
    index = (out / "index.html").read_text()
    assert 'href="a.html"' in index and 'href="b.html"' in index and "none.wav" in index
    n = len(pd.read_csv(out / "b.csv"))
    assert len(payload((out / "b.html").read_text())["order"]) == n


def test_result_object_report_and_plot(drop, tmp_path):
    x = drop[0]
    res = analyse(x, fs_Hz=FS)
    assert isinstance(res, AnalysisResult) and len(res.impacts) == len(drop[1])
    res.save(tmp_path, stem="mem", report=True)
    assert (tmp_path / "mem.html").exists()
    wav = tmp_path / "d.wav"
    sf.write(wav, x, int(FS), subtype="PCM_24")
    res_f = analyse(wav)
    res_f.save(tmp_path, stem="file", report=True)
    page = (tmp_path / "file.html").read_text()
    assert len(payload(page)["order"]) == len(res_f.impacts)
    assert res_f.plot().axes and res.plot().axes
    with pytest.raises(ParameterError):
        analyse(x)
    with pytest.raises(ParameterError):
        analyse(wav, fs_Hz=FS)


needs_browser = pytest.mark.skipif(
    find_browser() is None,
    reason="no Chromium installed (apt-get install chromium): the browser test is skipped",
)


@needs_browser
def test_report_renders_in_headless_chromium(drop, tmp_path):
    x, table, summary = drop
    tab = table.copy()
    tab.loc[4, "flag"] = "missed?"
    tab["faint"] = tab.index == 20  # a boolean column (a flag) and an extra number column
    tab["significance"] = 3.0
    page = report.write_report(tmp_path / "r.html", tab, summary, signal=x, fs_Hz=FS)
    shot = tmp_path / "r.png"
    got = run_browser(page, screenshot=shot, size=(1200, 1600))
    assert got["done"] is not None, got["stderr"][-2000:]
    assert got["done"]["errors"] == "0" and got["console"] == []
    assert int(got["done"]["panels"]) == len(table)
    assert got["dom"].count('class="panel impact') == len(table)
    assert len(re.findall(r"<tr data-i=\"[0-9]+\"", got["dom"])) == len(table)
    assert '<pre id="js-errors" hidden="">' in got["dom"]
    assert 'data-flag="faint"' in got["dom"] and 'data-flag="missed?"' in got["dom"]
    assert shot.read_bytes()[:4] == b"\x89PNG" and shot.stat().st_size > 20_000
    zoomed = run_browser(page, fragment="#t=0.5,1.25")  # the overview opened on 0.5-1.25 s
    assert zoomed["done"]["errors"] == "0" and zoomed["console"] == []
    assert '<span id="ov-range" class="muted">0.5 – 1.25 s</span>' in zoomed["dom"]


@needs_browser
def test_browser_check_sees_a_script_error(drop, tmp_path):
    """The check above can fail: a page whose script throws is caught."""
    x, table, summary = drop
    page = report.report_html(table, summary, signal=x, fs_Hz=FS)
    broken = page.replace('"use strict";', '"use strict";\nnotAFunction();', 1)
    assert broken != page
    (tmp_path / "bad.html").write_text(broken)
    got = run_browser(tmp_path / "bad.html")
    assert got["done"] is None
    assert any("notAFunction" in c for c in got["console"])
    assert "JavaScript error" in got["dom"]
