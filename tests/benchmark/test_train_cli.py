"""``bench train`` / ``bench eval`` / ``bench perf learn`` at tiny budgets, in-process."""

from __future__ import annotations

import json
import shutil

import pandas as pd
import pytest

from quadmimic.benchmark.cli import main

TINY = [
    "--clips",
    "stand_trot_2s",
    "-o",
    "num_envs=4",
    "-o",
    "iterations=3",
    "-o",
    "ppo.n_steps=8",
    "-o",
    "ppo.batch_size=32",
    "-o",
    "checkpoint_every=2",
    "-o",
    "eval.interval=2",
]


@pytest.fixture(scope="module")
def trained(cli_trained, tmp_path_factory):
    # A copy: these tests evaluate and record into it.
    return shutil.copytree(cli_trained, tmp_path_factory.mktemp("cli") / "run")


def test_train_writes_config_metrics_checkpoints_and_final_eval(trained):
    metrics = pd.read_csv(trained / "metrics.csv")
    assert metrics["iteration"].tolist() == [1, 2, 3]
    assert {"reward/com", "train/learner_share", "ams/unsuccessful"} <= set(metrics.columns)
    assert sorted(p.name for p in (trained / "checkpoints").iterdir()) == [
        "iter_000002",
        "iter_000003",
    ]
    final = json.loads((trained / "eval" / "final.json").read_text())
    assert final["eval/clips"] == 2


def test_eval_at_another_friction_prints_per_type_json(trained, capsys):
    assert main(["eval", str(trained), "--friction", "0.3", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {r["motion_type"] for r in rows} == {"stand", "trot", "all"}
    assert (trained / "eval" / "stand_trot_2s-mujoco-mu0.3-iter3.csv").exists()


def test_user_errors_exit_2_with_one_line(trained, tmp_path, capsys):
    assert main(["eval", str(tmp_path / "nothing")]) == 2
    assert "no run" in capsys.readouterr().err
    assert main(["eval", str(trained), "--backend", "isaacgym"]) == 2
    assert "unknown backend" in capsys.readouterr().err
    assert main(["train", "--clips", "trot", "-o", "ppo.epochs=3"]) == 2
    assert "did you mean ppo.n_epochs" in capsys.readouterr().err
    assert main(["train", *TINY, "--run-dir", str(trained)]) == 2  # has checkpoints already
    assert "--resume" in capsys.readouterr().err
    assert main(["eval", str(trained), "--record", "no_such_clip"]) == 2
    assert "no_such_clip" in capsys.readouterr().err


PERF_LEARN_BUDGETS = ["--trot-minutes", "0.01", "--nightly-minutes", "0.01"]


@pytest.mark.parametrize("part", ["trot", "nightly"])
def test_perf_learn_json_of_one_part_has_its_documented_keys(part, tmp_path, capsys):
    args = ["perf", "learn", "--json", "--only", part, *PERF_LEARN_BUDGETS]
    assert main([*args, "--nightly-clips", "stand_trot_2s", "--out", str(tmp_path)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) == {"backend", part}
    if part == "trot":
        assert {"wall_s", "env_steps", "reached"} <= set(result["trot"])
    else:
        assert result["nightly"]["clips"] == 2
        assert {"survived", "tracked"} <= set(result["nightly"])


# The speed part trains SB3's default update (10 epochs of 64-sample minibatches) and two
# torch threads beside ours at the benchmark's full size: 40-50 s here, so the whole JSON is
# checked nightly; its trot and nightly parts above, by default.
@pytest.mark.slow
def test_perf_learn_json_has_the_documented_keys(tmp_path, capsys):
    code = main(
        [
            "perf",
            "learn",
            "--json",
            "--speed-iterations",
            "2",
            *PERF_LEARN_BUDGETS,
            "--nightly-clips",
            "stand_trot_2s",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert result["train_steps_per_s"] > 0 and 0 < result["learner_share"] < 1
    assert {"wall_s", "env_steps", "reached"} <= set(result["trot"])
    assert result["nightly"]["clips"] == 2
    assert {"survived", "tracked"} <= set(result["nightly"])


def test_eval_records_the_chosen_clip(trained, capsys):
    assert main(["eval", str(trained), "--record", "trot_0.5mps"]) == 0
    out = capsys.readouterr().out
    recordings = list((trained / "recordings").rglob("trot_0.5mps.rrd"))
    assert len(recordings) == 1 and str(recordings[0]) in out


def test_perf_learn_on_the_device_path_names_its_device(tmp_path, capsys):
    pytest.importorskip("mujoco_warp")
    small = ["-o", "num_envs=4", "-o", "ppo.n_steps=8", "-o", "ppo.batch_size=32"]
    args = ["perf", "learn", "--only", "speed", "--backend", "warp", "--speed-iterations", "2"]
    assert main([*args, "--json", "--out", str(tmp_path), *small]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["backend"] == "warp" and "cpu" in result["device"]
    assert result["train_steps_per_s"] > 0 and 0 < result["learner_share"] < 1
    # SB3's default update and torch's threads are CPU questions: not run on the device path.
    assert "sb3_default_update" not in result and "two_torch_threads" not in result
    config = json.loads((tmp_path / "speed_ours" / "config.json").read_text())
    assert config["backend"] == "warp" and config["num_envs"] == 4
