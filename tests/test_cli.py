"""The command-line dispatcher: every subcommand is registered and usage errors are one line."""

import subprocess
import sys

import pytest

from bouncelab.cli import COMMANDS, build_parser, main


def test_all_subcommands_registered():
    build_parser()  # imports every command module
    out = subprocess.run(
        [sys.executable, "-m", "bouncelab", "--help"], capture_output=True, text=True
    )
    assert out.returncode == 0
    for name in COMMANDS:
        assert name in out.stdout


@pytest.mark.parametrize("argv", [["nonsense"], [], ["analyse", "--no-such-option"]])
def test_usage_errors_are_one_line(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0]
