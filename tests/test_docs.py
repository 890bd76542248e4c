"""The documentation: the Sphinx build (warnings are errors), the README, the doctests.

* ``test_docs_build`` runs exactly the build of ``docs/`` that the README and
  ``docs/install.md`` give (``sphinx-build -W --keep-going -b html docs OUT``); it skips,
  saying so, where the ``docs`` extra (Sphinx, numpydoc, myst-parser) is not installed.
  CI installs it (``.ci/run``), so there the build is checked.
* The README is the front door: at most 150 lines, and every relative link in it names a
  file of the repository.
* Every ``Examples`` section of the four packages runs as a doctest (one test per module
  that has one; a module found by its files, so a module added later is tested too).
"""

from __future__ import annotations

import doctest
import importlib
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("bouncelab", "model", "acoustics", "dsmc")
README_MAX_LINES = 150
DOCS_EXTRA = ("sphinx", "numpydoc", "myst_parser")


def test_docs_build(tmp_path):
    missing = [name for name in DOCS_EXTRA if importlib.util.find_spec(name) is None]
    if missing:
        names = ", ".join(missing)
        pytest.skip(f"the docs extra is not installed ({names}): pip install -e '.[docs]'")
    path = os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])
    env = dict(os.environ, PYTHONPATH=path)
    env["MPLBACKEND"] = "Agg"
    out = tmp_path / "html"
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html"]
    cmd += ["docs", str(out)]
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, (
        f"sphinx-build failed:\n{proc.stdout[-4000:]}\n{proc.stderr[-8000:]}"
    )
    for page in ("index", "install", "quickstart", "cli", "api", "physics", "accuracy", "speed"):
        assert (out / f"{page}.html").is_file(), page
    cli = (out / "cli.html").read_text(encoding="utf-8")
    for command in ("analyse", "simulate", "synth", "fit", "budget", "cool"):
        assert f"bouncelab {command}" in cli, command
    assert "--ball-mass" in cli  # an option of a subcommand, rendered from the parser


def _readme() -> str:
    return (REPO / "README.md").read_text(encoding="utf-8")


def test_readme_is_short():
    n = len(_readme().splitlines())
    assert n <= README_MAX_LINES, (
        f"README.md has {n} lines (at most {README_MAX_LINES}): move text to docs/"
    )


_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)|<img[^>]*\bsrc=\"([^\"]+)\"")


def _relative_links(text: str) -> list[str]:
    text = re.sub(r"```.*?```", "", text, flags=re.S)  # links in code blocks are code
    out = []
    for m in _LINK.finditer(text):
        target = m.group(1) or m.group(2)
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue  # a URL (http:, mailto:) or an anchor of the README itself
        out.append(target.split("#", 1)[0])
    return out


def test_relative_links_parser():
    text = (
        "[a](docs/x.md) [b](https://e.org) [c](#here) ![d](docs/_static/f.png) [e](y.md#s)"
        "\n```\n[f](nope.md)\n```"
    )
    assert _relative_links(text) == ["docs/x.md", "docs/_static/f.png", "y.md"]


def test_readme_links_resolve():
    links = _relative_links(_readme())
    assert links, "the README links into the docs"
    missing = [link for link in links if not (REPO / link).exists()]
    assert not missing, f"README.md links to files that do not exist: {missing}"


def _modules_with_examples() -> list[str]:
    """Dotted names of the modules of PACKAGES whose source has a doctest (``>>>``)."""
    names = []
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            if path.name == "__main__.py" or ">>>" not in path.read_text(encoding="utf-8"):
                continue
            parts = path.relative_to(REPO).with_suffix("").parts
            names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


@pytest.mark.parametrize("module_name", _modules_with_examples())
def test_doctests(module_name, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    monkeypatch.chdir(REPO)  # examples name files as from the repository root (sample_data/...)
    module = importlib.import_module(module_name)
    flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    failed, attempted = doctest.testmod(module, optionflags=flags, report=True)
    assert attempted > 0, f"{module_name}: '>>>' in the source but no doctest found"
    assert failed == 0, f"{module_name}: {failed} of {attempted} examples failed (output above)"


def test_every_option_is_in_its_guide():
    """Every ``--option`` of every subcommand is explained on that command's guide page."""
    import argparse

    from bouncelab.cli import build_parser

    parser = build_parser()
    (subparsers,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    missing = {}
    for name, sub in subparsers.choices.items():
        guide = (REPO / "docs" / "guide" / f"{name}.md").read_text(encoding="utf-8")
        absent = [
            opt
            for action in sub._actions
            for opt in action.option_strings
            if opt.startswith("--") and opt != "--help" and opt not in guide
        ]
        if absent:
            missing[f"docs/guide/{name}.md"] = absent
    assert not missing, f"options not explained in their guide page: {missing}"
