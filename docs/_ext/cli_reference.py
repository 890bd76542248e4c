"""Sphinx extension: the command-line reference, rendered from ``bouncelab.cli``'s parser.

``.. bouncelab-cli::`` (in MyST: a ```` ```{bouncelab-cli} ```` block) builds the argparse
parser of the ``bouncelab`` tool at documentation build time and renders, for every
subcommand, its description, its usage line and every option with its help text (defaults
expanded as ``--help`` shows them). The page therefore lists exactly the options the
installed tool accepts: an option added to a command appears without editing the docs.
The text is put into docutils nodes as plain text (never parsed as markup), so no help
string can produce a markup warning.
"""

from __future__ import annotations

import argparse
import os

from docutils import nodes
from docutils.parsers.rst import Directive

WIDTH = 80  # usage lines wrapped as on an 80-column terminal, whatever the build machine's


def _subcommands(parser: argparse.ArgumentParser) -> list[tuple[str, str, argparse.ArgumentParser]]:
    """``(name, one-line help, parser)`` of every subcommand, in the tool's order."""
    out = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help or "" for a in action._choices_actions}
            for name, sub in action.choices.items():
                out.append((name, helps.get(name, ""), sub))
    return out


def _invocation(action: argparse.Action) -> str:
    """How an option is written: ``-j N, --jobs N`` or a positional's metavar."""
    formatter = argparse.HelpFormatter("bouncelab")
    return formatter._format_action_invocation(action)


def _help(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    """The option's help with ``%(default)s`` and friends expanded, as ``--help`` prints it."""
    if not action.help:
        return ""
    return " ".join(parser._get_formatter()._expand_help(action).split())


def _literal(text: str) -> nodes.literal_block:
    block = nodes.literal_block(text=text)
    block["language"] = "text"  # a usage line, not code: no highlighting
    return block


def _section(document, title: str, ident: str) -> nodes.section:
    section = nodes.section(ids=[ident], names=[nodes.fully_normalize_name(title)])
    section += nodes.title(text=title)
    document.note_implicit_target(section)
    return section


def _options(parser: argparse.ArgumentParser) -> list[nodes.Node]:
    """One rubric and one definition list per argument group of ``parser``."""
    out: list[nodes.Node] = []
    for group in parser._action_groups:
        actions = [
            a
            for a in group._group_actions
            if a.help is not argparse.SUPPRESS and not isinstance(a, argparse._HelpAction)
        ]
        if not actions:
            continue
        out.append(nodes.rubric(text=group.title or "options"))
        items = nodes.definition_list()
        for action in actions:
            item = nodes.definition_list_item()
            term = nodes.term()
            term += nodes.literal(text=_invocation(action))
            item += term
            definition = nodes.definition()
            definition += nodes.paragraph(text=_help(parser, action) or "(no help text)")
            item += definition
            items += item
        out.append(items)
    return out


class BouncelabCli(Directive):
    """Render every subcommand of ``bouncelab.cli.build_parser()``."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        from bouncelab.cli import build_parser

        old = os.environ.get("COLUMNS")
        os.environ["COLUMNS"] = str(WIDTH)
        try:
            parser = build_parser()
            document = self.state.document
            result: list[nodes.Node] = []
            top = _literal(parser.format_usage().strip())
            result.append(top)
            for name, summary, sub in _subcommands(parser):
                section = _section(document, f"bouncelab {name}", f"cli-{name}")
                if summary:
                    section += nodes.paragraph(text=summary)
                if sub.description and sub.description != summary:
                    section += nodes.paragraph(text=" ".join(sub.description.split()))
                section += _literal(sub.format_usage().strip())
                section.extend(_options(sub))
                if sub.epilog:
                    section += nodes.paragraph(text=" ".join(sub.epilog.split()))
                result.append(section)
            return result
        finally:
            if old is None:
                os.environ.pop("COLUMNS", None)
            else:
                os.environ["COLUMNS"] = old


def setup(app):
    app.add_directive("bouncelab-cli", BouncelabCli)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
