from __future__ import annotations

import pandas as pd
import pytest

from quadmimic.agents.config import train_config
from quadmimic.agents.run_dir import MetricsTable, RunDirectory, RunError


def test_truncate_keeps_whole_rows_up_to_the_checkpoint(tmp_path):
    table = MetricsTable(tmp_path / "metrics.csv", ["iteration", "timesteps", "reward"])
    table.ensure()
    for i in range(1, 6):
        table.append({"iteration": i, "timesteps": 10 * i, "reward": 0.5 * i})
    with open(table.path, "a") as f:
        f.write("6,60,3.")  # a kill mid-write
    assert table.truncate_after(3) == 3
    frame = pd.read_csv(table.path)
    assert frame["iteration"].tolist() == [1, 2, 3]
    table.append({"iteration": 4, "timesteps": 40})
    frame = pd.read_csv(table.path)
    assert frame["iteration"].tolist() == [1, 2, 3, 4]
    assert pd.isna(frame["reward"].iloc[-1])


def test_torn_line_is_dropped_even_without_a_checkpoint_cut(tmp_path):
    table = MetricsTable(tmp_path / "metrics.csv", ["iteration", "x"])
    table.ensure()
    table.append({"iteration": 1, "x": 1.0})
    with open(table.path, "a") as f:
        f.write("2,")
    table.truncate_after(10)
    assert pd.read_csv(table.path)["iteration"].tolist() == [1]


def test_unknown_metric_and_foreign_header_are_refused(tmp_path):
    table = MetricsTable(tmp_path / "metrics.csv", ["iteration", "x"])
    table.ensure()
    with pytest.raises(KeyError, match="y"):
        table.append({"iteration": 1, "y": 2})
    with pytest.raises(RunError, match="another version"):
        MetricsTable(table.path, ["iteration", "z"]).ensure()


def test_a_run_directory_refuses_a_different_config(tmp_path):
    run = RunDirectory(tmp_path / "run")
    run.initialise(train_config(overrides={"seed": 1}))
    run.initialise(train_config(overrides={"seed": 1}))  # same config: fine
    with pytest.raises(RunError, match="different config"):
        run.initialise(train_config(overrides={"seed": 2}))


def test_checkpoints_appear_only_when_complete(tmp_path):
    run = RunDirectory(tmp_path / "run")
    tmp = run.begin_checkpoint(4)
    (tmp / "model.zip").write_bytes(b"partial")
    assert run.latest_checkpoint() is None  # a kill here leaves no iter_000004
    run.commit_checkpoint(tmp, 4)
    assert run.latest_checkpoint() == 4


def test_the_run_contract_status_final_evaluation_and_lock(tmp_path):
    run = RunDirectory(tmp_path / "runs" / "abc")
    assert not run.is_finished() and run.final_eval() is None
    run.initialise(train_config({"clips": "trot", "iterations": 1}))
    run.set_status(state="running", iteration=1)
    assert not run.is_finished()
    run.set_status(state="finished", iteration=1)
    assert run.is_finished()
    run.eval_path("final").parent.mkdir(parents=True)
    run.eval_path("final").write_text('{"eval/clips": 1}')
    assert run.final_eval() == {"eval/clips": 1}
    with run.lock():
        assert (tmp_path / "runs" / ".locks" / "abc.lock").exists()


def test_resume_at_keeps_whole_rows_and_rebuilds_damaged_ones_from_the_copy(tmp_path):
    table = MetricsTable(tmp_path / "metrics.csv", ["iteration", "x"])
    table.ensure()
    for i in (1, 2):
        table.append({"iteration": i, "x": 0.5 * i})
    saved = table.text()
    assert saved == "iteration,x\n1,0.5\n2,1.0\n"
    with open(table.path, "a") as f:
        f.write("3,1.5\n4,2")  # a row past the checkpoint and a torn one
    assert MetricsTable(table.path, table.columns).resume_at(2, saved) is None
    assert table.path.read_text() == saved
    table.path.write_text("iteration,x\n1,0.5\n1,0.5\n")  # row 2 lost, row 1 twice
    resumed = MetricsTable(table.path, table.columns)
    assert "rebuilt from the checkpoint" in resumed.resume_at(2, saved)
    assert table.path.read_text() == resumed.text() == saved
