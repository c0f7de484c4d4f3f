"""The generalisation line of ``diverse``: validation and real-motion rates, when present."""

from __future__ import annotations

from types import SimpleNamespace

import pandas as pd

from quadmimic.reports.report import Section, _generalisation


class _Cell:
    """A stored cell with one evaluation table per evaluation name (or none)."""

    variant, seed, backend, evals = "ours", 0, "mujoco", {}

    def __init__(self, tables: dict[str, pd.DataFrame]):
        self.tables = tables

    def jobs(self, name: str) -> list:
        return [SimpleNamespace(name=name, backend="mujoco")] if name in self.tables else []

    def evaluation(self, job) -> pd.DataFrame | None:
        return self.tables.get(job.name)

    def rollout(self, job) -> None:
        return None


def _table(survived: list[bool], tracked: list[bool]) -> pd.DataFrame:
    return pd.DataFrame({"survived": survived, "tracked": tracked})


def test_real_motion_rates_follow_the_validation_ones(tmp_path):
    tables = {
        "validation": _table([True, True, False, False], [True, False, False, False]),
        "real": _table([True] * 7 + [False] * 3, [True] * 2 + [False] * 8),
    }
    section = Section("diverse", "smoke", [_Cell(tables)], tmp_path)
    text = _generalisation(section, tmp_path)
    assert "validation: survived 50 % (paper ≈ 90 %), tracked 25 %" in text
    assert "real motion: survived 70 %, tracked 20 %" in text
    assert text.index("validation:") < text.index("real motion:")


def test_without_a_real_evaluation_the_line_says_nothing_of_it(tmp_path):
    tables = {"validation": _table([True], [True])}
    text = _generalisation(Section("diverse", "smoke", [_Cell(tables)], tmp_path), tmp_path)
    assert "validation: survived 100 %" in text and "real motion" not in text


def test_the_real_split_has_its_rates_and_a_row_per_clip(tmp_path):
    def clips(names, survived, tracked):
        return pd.DataFrame({"clip": names, "survived": survived, "tracked": tracked})

    tables = {
        "validation": _table([True], [True]),
        "real_train": clips(["a", "b"], [True, True], [True, False]),
        "real_heldout": clips(["c"], [False], [False]),
    }
    section = Section("diverse", "smoke", [_Cell(tables)], tmp_path)
    text = _generalisation(section, tmp_path)
    assert "real motion, the training split: survived 100 %, tracked 50 %" in text
    assert "real motion, held out: survived 0 %, tracked 0 %" in text
    table = "\n".join(section.lines)
    assert "| a | train | 1/1 | 1/1 |" in table and "| b | train | 1/1 | 0/1 |" in table
    assert "| c | held out | 0/1 | 0/1 |" in table
