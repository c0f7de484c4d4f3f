"""A progress bar with ETA on a terminal (a run's iterations, a dataset's clips); nothing in
CI logs.

The bar is rich's: it redraws from its own thread, sizes itself to the terminal and keeps
the last line when the run ends. The interface is the trainer's (``update(done, text)``,
``close()``), so the training loop does not depend on rich.
"""

from __future__ import annotations

import sys
from typing import TextIO

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.progress import Progress as RichProgress

from quadmimic.assets.quiet_import import verbosity


class Progress:
    """Steps ``start``..``total`` (a run's iterations by default, or what ``label`` names);
    ``enabled`` defaults to whether ``stream`` (stderr) is a terminal, so logs and pipes get
    no bar, and ``bench --quiet`` none either."""

    def __init__(
        self,
        total: int,
        start: int = 0,
        stream: TextIO | None = None,
        enabled=None,
        label: str = "iteration",
    ):
        self.console = Console(file=stream or sys.stderr)
        if enabled is None:  # on a terminal, unless ``bench --quiet``
            enabled = self.console.is_terminal and verbosity() >= 0
        self.enabled = bool(enabled)
        self.bar: RichProgress | None = None
        if self.enabled:
            self.bar = RichProgress(
                TextColumn(label),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                TextColumn("<"),
                TimeRemainingColumn(),
                TextColumn("{task.fields[text]}"),
                console=self.console,
            )
            self.task = self.bar.add_task("train", total=total, completed=start, text="")
            self.bar.start()

    def update(self, done: int, text: str = "") -> None:
        if self.bar is not None:
            self.bar.update(self.task, completed=done, text=text)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()
            self.bar = None
