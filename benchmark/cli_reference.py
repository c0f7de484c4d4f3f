"""The CLI reference page, generated from ``bench``'s own argparse parsers.

``docs/hooks/cli_reference.py`` calls :func:`markdown` when the documentation site is built,
so the page cannot drift from the options the command really takes: every parser and
subparser (``bench``, ``bench run``, ``bench perf env``, …) gets a section with its
``--help`` text, rendered at a fixed width.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterator

WIDTH = 100
"""Columns argparse wraps the help text at (its default is the terminal's width)."""


def _subcommands(parser: argparse.ArgumentParser) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    for action in parser._actions:  # argparse has no public walk of its subparsers
        if isinstance(action, argparse._SubParsersAction):
            seen: set[int] = set()
            for name, sub in action.choices.items():
                if id(sub) not in seen:  # an alias maps to the same parser
                    seen.add(id(sub))
                    yield name, sub


def walk(
    parser: argparse.ArgumentParser,
) -> Iterator[tuple[argparse.ArgumentParser, int]]:
    """Every parser under ``parser``, depth first, with its depth (the root is 0)."""
    stack = [(parser, 0)]
    while stack:
        current, depth = stack.pop()
        yield current, depth
        children = [(sub, depth + 1) for _, sub in _subcommands(current)]
        stack.extend(reversed(children))


def _help(parser: argparse.ArgumentParser) -> str:
    previous = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(WIDTH)
    try:
        return parser.format_help().rstrip()
    finally:
        if previous is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = previous


def markdown(parser: argparse.ArgumentParser | None = None) -> str:
    """The reference page: one section per command, its ``--help`` in a text block."""
    if parser is None:
        from quadmimic.benchmark.cli import build_parser

        parser = build_parser()
    lines = [
        "# CLI reference",
        "",
        "Generated from the argparse parsers of `benchmark/cli.py` each time the site is built",
        "(`quadmimic.benchmark.cli_reference`), so it is the `--help` of the installed code.",
        "`--debug` goes before the command (`bench --debug run …`); `-q` / `-v` go before or",
        "after it (`bench -q run …`, `bench run … -q`).",
        "",
    ]
    for sub, depth in walk(parser):
        lines += [f"{'#' * min(depth + 2, 6)} `{sub.prog}`", "", "```text", _help(sub), "```", ""]
    return "\n".join(lines)
