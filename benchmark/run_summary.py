"""The human summary ``bench run`` prints: one row per cell of the grid, then the totals.

Read from the registry (what ``bench list`` and optuna-dashboard read too); ``bench run
--json`` prints the machine result instead, unchanged.
"""

from __future__ import annotations

import json
from typing import Any

import optuna
from rich.console import Console
from rich.table import Table

from quadmimic.experiments.grid import CELL_ATTR, HOST_ATTR, KEY_ATTR, SUMMARY_ATTR


def _labels(trial: optuna.trial.FrozenTrial) -> str:
    try:
        labels = json.loads(trial.user_attrs.get(CELL_ATTR, "{}")).get("labels", [])
    except json.JSONDecodeError:
        return "?"
    return ", ".join("/".join(map(str, label)) for label in labels)


def _share(summary: dict[str, Any], key: str) -> str:
    clips = summary.get("eval/clips")
    return f"{summary[key]:.0f}/{clips:.0f}" if clips and key in summary else "–"


def cell_table(study: optuna.Study) -> Table:
    """One row per trial (a cell, or a retry of one) of a grid's study."""
    table = Table(title=study.study_name, title_justify="left")
    for column in ("cell", "experiment/variant", "state", "host", "seconds"):
        table.add_column(column)
    for column in ("survived", "tracked", "CoM error (m)"):
        table.add_column(column, justify="right")
    for trial in study.get_trials(deepcopy=False):
        summary = trial.user_attrs.get(SUMMARY_ATTR) or {}
        seconds = trial.user_attrs.get("seconds")
        com = summary.get("eval/com_error")
        table.add_row(
            str(trial.user_attrs.get(KEY_ATTR, "?")),
            _labels(trial),
            trial.state.name.lower(),
            str(trial.user_attrs.get(HOST_ATTR, "")),
            f"{float(seconds):.0f}" if seconds is not None else "",
            _share(summary, "eval/survived"),
            _share(summary, "eval/tracked"),
            f"{com:.3f}" if com is not None else "–",
        )
    return table


def print_summary(result: dict[str, Any], storage, console: Console | None = None) -> None:
    """``result``: what :func:`quadmimic.experiments.grid.run` returned."""
    console = console or Console()
    study = optuna.load_study(study_name=result["grid"], storage=storage)
    console.print(cell_table(study))
    state = result["state"]
    trained = result.get("trained")
    console.print(
        f"{state['cells_done']}/{state['cells']} cells done"
        + (f", {trained} trained here" if trained is not None else "")
        + f", {result['seconds']:.1f} s (final evaluation on the training clips; "
        "bench report for the experiment's own numbers)"
    )
