"""Size and load time of the ``analyse --report`` page for a 10-minute, 1000-impact recording.

Run: ``python benchmarks/bench_report.py`` (about 1-2 minutes; needs Chromium for the
load times, else it prints the sizes only).

Recording: ``sample_data/rough_steel.wav`` (9.5 s, two drops, 56 impacts) repeated 18
times, each copy followed by quiet (white noise at the file's own floor) up to 33.3 s:
600 s at 48 kHz, 1008 impacts, written as PCM-16 WAV to a temporary folder.

Figures: the time to analyse (``analyse_recording``) and to write the report (Python);
the page size; in headless Chromium (``tests/browser.py``) the time from navigation
start to the page's "done" marker (``performance.now()`` when its script has built
the overview, the plots, the table and the 1000 panels, drawing the visible ones), the
same with every panel drawn at load (``#drawall``), and the browser process's wall time
for this page and for an empty page (its start-up). Also the size one matplotlib PNG
per panel would take (one 280x120 px panel of two traces, times the number of impacts):
why the page draws on <canvas> from embedded samples instead.
"""

from __future__ import annotations

import io as _io
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import soundfile as sf

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
from browser import find_browser, run_browser  # noqa: E402

from acoustics.pipeline import analyse_recording  # noqa: E402
from acoustics.report import write_report  # noqa: E402

COPIES = 18
PERIOD_S = 600.0 / COPIES


def make_recording(path: Path) -> None:
    x, fs = sf.read(ROOT / "sample_data" / "rough_steel.wav", dtype="float64")
    x = x if x.ndim == 1 else x[:, 0]
    floor = np.std(x[: int(0.1 * fs)])  # the quiet before the first impact
    rng = np.random.default_rng(2026)
    gap = int(PERIOD_S * fs) - x.size
    with sf.SoundFile(path, "w", samplerate=int(fs), channels=1, subtype="PCM_16") as f:
        for _ in range(COPIES):
            f.write(x)
            f.write(rng.normal(0.0, floor, gap))


def png_panel_bytes(win: np.ndarray, hp: np.ndarray) -> int:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2.8, 1.2), dpi=100)
    ax = fig.add_axes([0, 0, 1, 1])
    t = np.arange(win.size)
    ax.plot(t, win - win.mean(), lw=0.8, color="0.6")
    ax.plot(t, hp, lw=0.8, color="k")
    ax.axvline(win.size // 2, color="r")
    buf = _io.BytesIO()
    fig.savefig(buf, format="png")
    return len(buf.getvalue())


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        rec = tmp / "ten_minutes.wav"
        make_recording(rec)
        t0 = time.perf_counter()
        table, summary = analyse_recording(rec)
        t_an = time.perf_counter() - t0
        t0 = time.perf_counter()
        page = write_report(tmp / "ten_minutes.html", table, summary)
        t_rep = time.perf_counter() - t0
        size = page.stat().st_size
        print(
            f"recording {summary['duration_s']:.0f} s at {summary['fs_Hz']:.0f} Hz, "
            f"{len(table)} impacts in {summary['n_sequences']} drops"
        )
        print(f"analyse_recording {t_an:.2f} s; write_report {t_rep:.2f} s")
        print(
            f"page size {size / 1e6:.2f} MB ({size / max(1, len(table)) / 1e3:.2f} kB per impact)"
        )
        x, fs = sf.read(rec, start=0, stop=int(2 * 48000), dtype="float64")
        from acoustics.characteristic import highpass

        j = int(table["tau_s"][0] * fs)
        win = x[j - 96 : j + 97]
        hp = highpass(x[: j + 97], fs_Hz=fs)[j - 96 :]
        png = png_panel_bytes(win, hp)
        print(
            f"one matplotlib PNG panel {png / 1e3:.1f} kB -> {png * len(table) / 1e6:.1f} MB "
            f"for {len(table)} panels (base64 x1.33 more)"
        )
        if find_browser() is None:
            print("no Chromium: load times not measured")
            return
        empty = tmp / "empty.html"
        empty.write_text("<!DOCTYPE html><html><body>empty</body></html>")
        for label, frag in (
            ("visible panels drawn", ""),
            ("all panels drawn (#drawall)", "#drawall"),
        ):
            best = None
            for _ in range(3):
                t0 = time.perf_counter()
                got = run_browser(page, fragment=frag)
                wall = time.perf_counter() - t0
                assert got["done"] is not None and got["done"]["errors"] == "0", got["console"]
                assert int(got["done"]["panels"]) == len(table)
                nav = float(got["done"]["nav"]) / 1e3
                load = float(got["done"].get("load", "nan")) / 1e3
                best = (nav, load, wall) if best is None or nav < best[0] else best
            print(
                f"Chromium, {label}: done {best[0]:.2f} s, load event {best[1]:.2f} s after "
                f"navigation start (browser process {best[2]:.2f} s), best of 3"
            )
        t0 = time.perf_counter()
        run_browser(empty)
        print(f"Chromium process for an empty page: {time.perf_counter() - t0:.2f} s")


if __name__ == "__main__":
    main()
