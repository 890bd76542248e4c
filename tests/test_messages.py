"""Library messages speak of parameters; the command line shows them as its flags."""

from __future__ import annotations

import ast
import doctest
import re
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from bouncelab import messages
from bouncelab.cli import main
from bouncelab.messages import FLAGS, flag_words

ROOT = Path(__file__).resolve().parents[1]
FLAG = re.compile(r"(?<![\w-])--[a-zA-Z][a-zA-Z0-9-]*")


def _string_constants(tree):
    """Every string literal of ``tree`` except docstrings, with its line."""
    docstrings = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                docstrings.add(id(body[0].value))
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            if id(node) not in docstrings:
                yield node.lineno, node.value


def test_library_strings_name_no_cli_flag():
    """No string a library builds (messages, warnings) names a ``--flag`` of the CLI."""
    found = []
    for pkg in ("model", "acoustics", "dsmc"):
        for path in sorted((ROOT / pkg).rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            for line, text in _string_constants(tree):
                if FLAG.search(text):
                    found.append(f"{path.relative_to(ROOT)}:{line}: {text!r}")
    assert not found, "\n".join(found)


def test_the_flag_scan_sees_a_flag():
    """The scan above is not vacuous: it finds a flag in a message and not in a docstring."""
    tree = ast.parse('"""Run `x --plot`."""\ndef f():\n    raise ValueError("use --bins")\n')
    hits = [(line, t) for line, t in _string_constants(tree) if FLAG.search(t)]
    assert hits == [(3, "use --bins")]


@pytest.mark.parametrize(
    ("message", "command", "expected"),
    [
        ("analyse the part present with `allow_truncated=True`", "analyse", "--allow-truncated"),
        (
            "use other bins (`bins`), a lower `min_samples`",
            "fit",
            "(--bins), a lower --min-samples",
        ),
        ("give `tau_max`", "cool", "give --until-tau"),
        ("give `tau_max`", "fit", "give `tau_max`"),  # not in fit's table: unchanged
        ("`bouncelab cool` refuses", "fit", "`bouncelab cool` refuses"),  # not a parameter
        ("no parameter here", "analyse", "no parameter here"),
        ("x `bins`", "no-such-command", "x `bins`"),
    ],
)
def test_flag_words(message, command, expected):
    assert expected in flag_words(message, command)


def test_every_flag_in_the_tables_is_a_flag_of_bouncelab():
    """Each flag a table shows is accepted by the command line (the table is not stale)."""
    from bouncelab.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices
    for command, table in FLAGS.items():
        for shown in table.values():
            for flag in FLAG.findall(shown):
                owner = "cool" if "extrapolate" in flag else command
                options = {o for a in sub[owner]._actions for o in a.option_strings}
                assert flag in options, (command, flag)


def test_the_doctests_of_messages_run():
    assert doctest.testmod(messages).failed == 0


def test_truncated_wav_names_the_flag_on_the_command_line(tmp_path, capsys):
    """The library says `allow_truncated=True`; `bouncelab analyse` says --allow-truncated."""
    fs = 48000
    x = 0.01 * np.random.default_rng(0).standard_normal(2 * fs)
    p = tmp_path / "t.wav"
    sf.write(p, x, fs, subtype="PCM_16")
    raw = p.read_bytes()
    p.write_bytes(raw[: 44 + 2 * fs])  # the header still declares 2 s
    assert main(["analyse", str(p), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "truncated WAV" in err and "with --allow-truncated" in err and "`" not in err
    assert "\n" not in err
