"""``bench run`` prints a table of the grid's cells for people, and with ``--json`` the
machine result it always printed (one line, the same keys)."""

from __future__ import annotations

import json

from quadmimic.benchmark.cli import main


def test_table_for_people_json_for_machines(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path))
    monkeypatch.setenv("COLUMNS", "200")  # rich sizes the table to the terminal
    # --workers 0 registers the grid without training: its cells wait.
    assert main(["run", "friction_sweep", "--workers", "0"]) == 0
    out = capsys.readouterr().out
    assert "quadmimic/friction_sweep/smoke/seeds1/mujoco" in out
    assert "friction_sweep/ours" in out and "friction_sweep/action_prior" in out
    assert out.count("waiting") == 2 and "0/2 cells done" in out
    assert not out.lstrip().startswith("{")

    assert main(["run", "friction_sweep", "--workers", "0", "--json"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1
    result = json.loads(lines[0])
    assert set(result) == {"grid", "cells", "seconds", "worked", "trained", "state"}
    assert result["cells"] == 2 and result["state"]["waiting"] == 2
