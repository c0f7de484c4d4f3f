"""Markdown tables and the "mean ± 95 % CI" cells in them: the one renderer of every table
in ``bench report``, the sweep report and ``bench motions table --markdown``."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence


def format_ci(mean: float, half: float, fmt: str = "{:.2f}") -> str:
    """``mean ± half`` (``–`` for no value; the mean alone when there is no interval)."""
    if math.isnan(mean):
        return "–"
    return fmt.format(mean) + ("" if math.isnan(half) else f" ± {fmt.format(half)}")


def markdown_table(header: Sequence[object], rows: Iterable[Sequence[object]]) -> list[str]:
    """A GitHub markdown table, one line per row (cells as ``str`` gives them)."""
    lines = ["| " + " | ".join(str(c) for c in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines


def frame_table(frame) -> list[str]:
    """A pandas DataFrame (its columns, not its index) as a markdown table."""
    return markdown_table(list(frame.columns), frame.itertuples(index=False))
