"""``bench motions …``: build, check, import, tabulate and show motion datasets (F2)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction, perf_sub: argparse._SubParsersAction) -> None:
    motions = sub.add_parser("motions", help="motion datasets: build, check, import, table, show")
    motions.add_subparsers(dest="motions_command", required=True)
