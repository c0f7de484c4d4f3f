"""A training run killed with SIGKILL mid-way resumes with every iteration exactly once."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from tests.bench_in_process import run_bench

SMALL = {
    "clips": "trot_2s",
    "num_envs": 8,
    "iterations": 14,
    "checkpoint_every": 3,
    "sampler": {"name": "ams"},
    "eval": {"interval": 4},
    "ppo": {"n_steps": 16, "batch_size": 64, "n_epochs": 2},
}


def _bench(*args: str) -> list[str]:
    code = "import sys; from quadmimic.benchmark.cli import main; sys.exit(main())"
    return [sys.executable, "-c", code, *args]


def _train_then_kill(tmp_path, config: dict, checkpoint: int):
    """``bench train`` of ``config`` killed with SIGKILL once checkpoint ``checkpoint`` exists
    and the table has run past it (rows to cut back): the run, its table then, and the
    newest checkpoint's iteration."""
    path = tmp_path / "config.json"
    path.write_text(json.dumps(config))
    run = tmp_path / "run"
    proc = subprocess.Popen(
        _bench("train", "--config", str(path), "--run-dir", str(run)),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    metrics = run / "metrics.csv"
    deadline = time.time() + 240
    while time.time() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"training ended before the kill: {proc.stderr.read().decode()}")
        rows = metrics.read_text().count("\n") - 1 if metrics.exists() else 0
        if (run / "checkpoints" / f"iter_{checkpoint:06d}").exists() and rows > checkpoint:
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    before = pd.read_csv(metrics)
    resumed_from = int(sorted((run / "checkpoints").glob("iter_*"))[-1].name[5:])
    assert before["iteration"].max() < config["iterations"]
    return run, before, resumed_from


def test_kill_then_resume_has_every_iteration_once(tmp_path):
    run, before, resumed_from = _train_then_kill(tmp_path, SMALL, checkpoint=6)
    metrics = run / "metrics.csv"

    # The resume needs no process of its own (the kill did): it runs in the test process.
    done = run_bench("train", "--resume", str(run), home=os.environ["QUADMIMIC_HOME"])
    assert done.returncode == 0, done.stderr
    after = pd.read_csv(metrics)
    assert after["iteration"].tolist() == list(range(1, SMALL["iterations"] + 1))
    steps_per_iteration = SMALL["num_envs"] * SMALL["ppo"]["n_steps"]
    np.testing.assert_array_equal(after["timesteps"], after["iteration"] * steps_per_iteration)
    assert after["wall_s"].is_monotonic_increasing
    # Rows up to the checkpoint it resumed from are the original ones, untouched.
    pd.testing.assert_frame_equal(after.iloc[:resumed_from], before.iloc[:resumed_from])
    # AMS evaluations happened at 4, 8, 12 exactly once each, with the sets carried over.
    assert after["eval/clips"].notna().sum() == 3
    state = json.loads((run / "status.json").read_text())
    assert state["state"] == "finished" and state["iteration"] == SMALL["iterations"]
    assert (run / "eval" / "final.csv").exists()


# Warp's CPU device makes this minutes (kernel launches of the whole MuJoCo Warp step); the
# device path's resume in-process is tests/agents/test_device_ppo.py's, kept in the default run.
@pytest.mark.slow
def test_a_killed_device_run_resumes_with_every_iteration_once(tmp_path):
    """The device path (warp, here on Warp's CPU device): SIGKILL after a checkpoint, then
    ``bench train --resume`` finishes the run, each iteration recorded once."""
    pytest.importorskip("mujoco_warp")
    small = {
        **SMALL,
        "clips": "smoke:trot",
        "backend": "warp",
        "num_envs": 4,
        "iterations": 8,
        "eval": {"interval": 100},
        "ppo": {"n_steps": 8, "batch_size": 32, "n_epochs": 2},
    }
    run, before, resumed_from = _train_then_kill(tmp_path, small, checkpoint=3)
    metrics = run / "metrics.csv"
    done = subprocess.run(_bench("train", "--resume", str(run)), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    after = pd.read_csv(metrics)
    assert after["iteration"].tolist() == list(range(1, small["iterations"] + 1))
    pd.testing.assert_frame_equal(after.iloc[:resumed_from], before.iloc[:resumed_from])
    assert json.loads((run / "status.json").read_text())["state"] == "finished"
    assert (run / "eval" / "final.csv").exists()


def test_resume_refuses_a_non_run(tmp_path):
    done = run_bench("train", "--resume", str(tmp_path), home=tmp_path / "home")
    assert done.returncode == 2
    assert "no run" in done.stderr
