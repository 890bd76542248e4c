"""Open an HTML report in headless Chromium: the DOM after its JavaScript ran, the console.

Used by tests/test_report.py and benchmarks/bench_report.py. ``find_browser()`` is None
where no Chromium is installed (the tests then skip).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
    "--enable-logging=stderr",
    "--v=0",
]


def find_browser() -> str | None:
    """Path of a Chromium executable, or None."""
    for name in _NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


def run_browser(
    page: Path, *, fragment: str = "", screenshot: Path | None = None, size=(1400, 3000)
) -> dict:
    """Load ``page`` (a file) and return ``dom`` (after the scripts ran), ``console``
    (the page's console messages), ``done`` (the data-* attributes of the report's
    ``#report-done`` marker, or None) and ``stderr``. With ``screenshot``, also write a
    PNG of a window of ``size`` pixels (a second run)."""
    exe = find_browser()
    if exe is None:
        raise RuntimeError("no Chromium found")
    url = Path(page).resolve().as_uri() + fragment
    with tempfile.TemporaryDirectory() as prof:
        base = [exe, *_FLAGS, f"--user-data-dir={prof}"]
        run = subprocess.run(
            [*base, "--dump-dom", url], capture_output=True, text=True, timeout=180
        )
        if screenshot is not None:
            subprocess.run(
                [*base, f"--window-size={size[0]},{size[1]}", f"--screenshot={screenshot}", url],
                capture_output=True,
                text=True,
                timeout=180,
            )
    console = [
        m.group(1)
        for m in re.finditer(r":CONSOLE[^\]]*\]\s*(.*)", run.stderr)
        if "file://" in m.group(1) or "source:" in m.group(1)
    ]
    tag = re.search(r'<div id="report-done"([^>]*)>', run.stdout)
    done = dict(re.findall(r'data-([a-z]+)="([^"]*)"', tag.group(1))) if tag else None
    return {"dom": run.stdout, "console": console, "done": done, "stderr": run.stderr}
