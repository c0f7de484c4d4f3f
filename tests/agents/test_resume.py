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

SMALL = {
    "clips": "trot",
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


def test_kill_then_resume_has_every_iteration_once(tmp_path):
    config = tmp_path / "config.json"
    config.write_text(json.dumps(SMALL))
    run = tmp_path / "run"
    proc = subprocess.Popen(
        _bench("train", "--config", str(config), "--run-dir", str(run)),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    metrics = run / "metrics.csv"
    deadline = time.time() + 240
    # Kill once a checkpoint exists and the table has run past it (rows to cut back).
    while time.time() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"training ended before the kill: {proc.stderr.read().decode()}")
        rows = metrics.read_text().count("\n") - 1 if metrics.exists() else 0
        if (run / "checkpoints" / "iter_000006").exists() and rows >= 7:
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    before = pd.read_csv(metrics)
    checkpoints = sorted((run / "checkpoints").glob("iter_*"))
    resumed_from = int(checkpoints[-1].name[5:])
    assert before["iteration"].max() < SMALL["iterations"]

    done = subprocess.run(_bench("train", "--resume", str(run)), capture_output=True, text=True)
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


def test_resume_refuses_a_non_run(tmp_path):
    done = subprocess.run(
        _bench("train", "--resume", str(tmp_path)), capture_output=True, text=True
    )
    assert done.returncode == 2
    assert "no run" in done.stderr
