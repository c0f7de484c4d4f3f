"""Chaos: a training run SIGKILLed at random moments, resumed each time, ends with the tables
of a run never stopped (every column but the clock's, every evaluation file byte for byte)."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time

import pytest

from quadmimic.agents.trainer import train
from tests.agents.checkpoint_helpers import TINY, assert_same_tables, tiny_config

# Checkpoints at 2, 4, 6, 8 and evaluations at each: a kill lands between them often.
CHAOS = {**TINY, "iterations": 8}
KILLS = 4


def _bench(*args: str) -> list[str]:
    code = "import sys; from quadmimic.benchmark.cli import main; sys.exit(main())"
    return [sys.executable, "-c", code, *args]


def _checkpoints(run) -> int:
    return len(list((run / "checkpoints").glob("iter_*"))) if run.exists() else 0


# A reference, then three SIGKILLs at random moments and a finish: several runs' time.
# The single kill-and-resume checks stay in the default run (tests/agents/test_resume.py,
# tests/experiments/test_workers.py).
@pytest.mark.slow
def test_a_run_killed_at_random_points_ends_as_the_uninterrupted_run(tmp_path):
    reference = tmp_path / "reference"
    train(tiny_config(iterations=CHAOS["iterations"]), reference, progress=False)

    config = tmp_path / "config.json"
    config.write_text(json.dumps(CHAOS))
    run = tmp_path / "chaos"
    rng = random.Random(0)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    kills = 0
    for _ in range(KILLS):
        if run.exists():
            command = _bench("train", "--resume", str(run))
        else:
            command = _bench("train", "--config", str(config), "--run-dir", str(run))
        proc = subprocess.Popen(
            command,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            env=env,
        )
        # Wait for the next checkpoint (progress), then kill at a random moment after it:
        # inside a rollout, an update, an evaluation or a checkpoint write.
        target = _checkpoints(run) + 1
        deadline = time.time() + 300
        while proc.poll() is None and _checkpoints(run) < target and time.time() < deadline:
            time.sleep(0.02)
        if proc.poll() is not None:
            break  # finished before this kill
        time.sleep(rng.uniform(0.0, 1.5))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        kills += 1
    assert kills >= 2, "the run finished before it could be killed twice"
    done = subprocess.run(
        _bench("train", "--resume", str(run)), capture_output=True, text=True, env=env, timeout=600
    )
    assert done.returncode == 0, done.stderr
    assert_same_tables(reference, run)
