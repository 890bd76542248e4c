"""The ``bouncelab`` command-line tool.

Each subcommand lives in ``bouncelab/commands/<name>.py`` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a function
``run(args) -> int`` (the exit status). This module only dispatches and turns
errors into one line on stderr:

* exit 0: success;
* exit 1: a batch in which some inputs failed (the others were processed);
* exit 2: bad input or parameters (:class:`bouncelab.errors.BounceLabError`, usage errors),
  and what the environment refuses (permission denied, disk full, out of memory: one
  line naming the file and the reason);
* exit 3: an unexpected internal error (set ``BOUNCELAB_DEBUG=1`` for the traceback);
* exit 130: interrupted (Ctrl-C or SIGTERM: temporaries are removed, outputs untouched).
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys

from bouncelab import __version__
from bouncelab.errors import BounceLabError
from bouncelab.messages import environment_error, flag_words, one_line

COMMANDS = ("analyse", "simulate", "synth", "fit", "budget", "cool")


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line (no usage dump)."""

    def error(self, message):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="bouncelab",
        description="Coefficient of restitution from the sound of a bouncing ball.",
    )
    parser.add_argument("--version", action="version", version=f"bouncelab {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMANDS:
        module = importlib.import_module(f"bouncelab.commands.{name}")
        module.register(sub)
    return parser


def _sigterm(signum, frame):
    """SIGTERM as Ctrl-C: unwinds through the ``finally`` blocks that remove temporaries."""
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)  # a usage error: one line and SystemExit(2)
    try:
        previous = signal.signal(signal.SIGTERM, _sigterm)
    except ValueError:  # not the main thread: leave SIGTERM alone
        previous = None
    try:
        return _dispatch(args)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _dispatch(args) -> int:
    try:
        return int(args.func(args) or 0)
    except BounceLabError as exc:
        # the library speaks of its parameters; the command shows them as its flags
        message = flag_words(one_line(exc), args.command)
        print(f"bouncelab {args.command}: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"bouncelab {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of stdout went away (`bouncelab ... | head`): not an error of ours
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except Exception as exc:  # never a traceback for the user
        if os.environ.get("BOUNCELAB_DEBUG"):
            raise
        env = environment_error(exc)
        if env is not None:
            print(f"bouncelab {args.command}: error: {env}", file=sys.stderr)
            return 2
        print(
            f"bouncelab {args.command}: internal error: {type(exc).__name__}: {exc} "
            "(set BOUNCELAB_DEBUG=1 for the traceback and please report it)",
            file=sys.stderr,
        )
        return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
