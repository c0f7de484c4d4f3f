"""TensorBoard event files hold metrics.csv's namespaced columns, read back the way
``tensorboard --logdir`` reads them; a resumed run shows each iteration once; W&B is opt-in;
training leaves nothing in the system temp directory."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import types

import pandas as pd
import pytest

from quadmimic.agents.event_log import EVENTS_DIR, is_metric
from quadmimic.agents.trainer import train
from quadmimic.benchmark.cli import main
from tests.agents.checkpoint_helpers import TINY, copy_run, tiny_config


def _scalars(run) -> dict[str, list[tuple[int, float]]]:
    """Every scalar of the run's event files, through TensorBoard's own loader (the one its
    server uses, with its purge of points a restart marks stale)."""
    accumulator = pytest.importorskip(
        "tensorboard.backend.event_processing.event_accumulator"
    ).EventAccumulator(str(run / EVENTS_DIR), size_guidance={"scalars": 0})
    accumulator.Reload()
    return {
        tag: [(e.step, e.value) for e in accumulator.Scalars(tag)]
        for tag in accumulator.Tags()["scalars"]
    }


def _expected(run) -> dict[str, list[tuple[int, float]]]:
    metrics = pd.read_csv(run / "metrics.csv")
    out = {}
    for column in filter(is_metric, metrics.columns):
        pairs = zip(metrics["timesteps"], metrics[column], strict=True)
        points = [(int(t), float(v)) for t, v in pairs]
        points = [p for p in points if math.isfinite(p[1])]
        if points:
            out[column] = points
    return out


def _assert_same(scalars, expected) -> None:
    assert scalars.keys() == expected.keys()
    for tag, points in expected.items():
        got = scalars[tag]
        assert [s for s, _ in got] == [s for s, _ in points], tag
        # Event files store float32: equal to the table's value at that precision.
        assert [v for _, v in got] == pytest.approx([v for _, v in points], rel=1e-6), tag


@pytest.fixture(scope="module")
def base(tiny_run, tmp_path_factory):
    return copy_run(tiny_run, tmp_path_factory.mktemp("events") / "run")


def test_event_files_hold_the_namespaced_metrics_of_the_table(base):
    scalars = _scalars(base)
    namespaced = {"train/loss", "train/reward_mean", "eval/survived", "ams/unsuccessful"}
    assert namespaced <= scalars.keys()
    assert not {"iteration", "timesteps", "wall_s"} & scalars.keys()
    _assert_same(scalars, _expected(base))


def test_a_resumed_run_shows_each_iteration_once(base, tmp_path):
    # The copy keeps the event file with all 4 rows but only the checkpoint at 2, as after a
    # kill late in the run: the rows 3 and 4 are trained and written again.
    run = copy_run(base, tmp_path / "run", keep_up_to=2)
    train(tiny_config(), run, resume=True, progress=False)
    assert len(list((run / EVENTS_DIR).glob("events.out.tfevents.*"))) == 2
    _assert_same(_scalars(run), _expected(run))
    assert len(pd.read_csv(run / "metrics.csv")) == TINY["iterations"]


def test_wandb_gets_the_same_rows_when_asked(tmp_path, monkeypatch):
    calls = {"init": [], "log": [], "finish": 0}

    class FakeRun:
        def log(self, values, step):
            calls["log"].append((step, values))

        def finish(self):
            calls["finish"] += 1

    def init(**kwargs):
        calls["init"].append(kwargs)
        return FakeRun()

    monkeypatch.setitem(sys.modules, "wandb", types.SimpleNamespace(init=init))
    run = tmp_path / "run"
    train(tiny_config(iterations=2), run, progress=False, wandb_project="quadmimic-test")
    assert calls["init"][0]["project"] == "quadmimic-test"
    assert calls["init"][0]["config"]["num_envs"] == TINY["num_envs"]
    assert calls["finish"] == 1
    metrics = pd.read_csv(run / "metrics.csv")
    assert [step for step, _ in calls["log"]] == metrics["timesteps"].tolist()
    first = calls["log"][0][1]["train/reward_mean"]
    assert first == pytest.approx(metrics["train/reward_mean"].iloc[0])


def test_wandb_missing_is_one_line_before_anything_is_written(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "wandb", None)  # import wandb raises ImportError
    config = tmp_path / "config.json"
    config.write_text(json.dumps(TINY))
    run = tmp_path / "run"
    assert main(["train", "--config", str(config), "--run-dir", str(run), "--wandb", "p"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("bench: error:") and "pip install wandb" in err
    assert len(err.splitlines()) == 1
    assert not run.exists()


def test_bench_train_leaves_nothing_in_the_temp_directory(tmp_path):
    temp = tmp_path / "tmp"
    temp.mkdir()
    config = tmp_path / "config.json"
    config.write_text(json.dumps({**TINY, "iterations": 2}))
    code = "import sys; from quadmimic.benchmark.cli import main; sys.exit(main())"
    env = {**os.environ, "TMPDIR": str(temp), "OMP_NUM_THREADS": "1"}
    env.pop("SB3_LOGDIR", None)  # SB3's own override would hide what it does by default
    done = subprocess.run(
        [sys.executable, "-c", code, "train", "--config", str(config), "--run-dir",
         str(tmp_path / "run")],
        capture_output=True, text=True, env=env, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in temp.iterdir()) == []
    assert (tmp_path / "run" / EVENTS_DIR).is_dir()
