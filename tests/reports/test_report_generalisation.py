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
