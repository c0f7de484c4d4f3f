"""Chaos: ``bench run`` of a grid SIGKILLed at random moments, run again each time, ends with
the tables of a grid never stopped, run by run (every column but the clock's, every
evaluation file byte for byte)."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.agents.checkpoint_helpers import assert_same_tables

KILLS = 3
# A 1 s heartbeat: the cell a killed run left RUNNING goes stale after 3 s and is retried.
GRID = ["run", "friction_sweep", "--preset", "smoke", "--heartbeat", "1"]


def _bench(home: Path, *args: str):
    code = "import sys; from quadmimic.benchmark.cli import main; sys.exit(main())"
    env = {**os.environ, "QUADMIMIC_HOME": str(home), "OMP_NUM_THREADS": "1"}
    return [sys.executable, "-c", code, *args], env


def _checkpoints(home: Path) -> int:
    return len(list((home / "runs").glob("*/checkpoints/iter_*")))


def _runs(home: Path) -> list[Path]:
    return sorted(p for p in (home / "runs").iterdir() if (p / "config.json").exists())


# A reference, then three SIGKILLs at random moments and a finish: several runs' time.
# The single kill-and-resume checks stay in the default run (tests/agents/test_resume.py,
# tests/experiments/test_workers.py).
@pytest.mark.slow
def test_a_grid_killed_at_random_points_ends_as_the_uninterrupted_grid(tmp_path):
    reference = tmp_path / "reference"
    command, env = _bench(reference, *GRID)
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr

    home = tmp_path / "chaos"
    rng = random.Random(0)
    kills = 0
    for _ in range(KILLS):
        command, env = _bench(home, *GRID)
        proc = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        target = _checkpoints(home) + 1  # progress since the last kill, then a random moment
        deadline = time.time() + 300
        while proc.poll() is None and _checkpoints(home) < target and time.time() < deadline:
            time.sleep(0.02)
        if proc.poll() is not None:
            break
        time.sleep(rng.uniform(0.0, 2.0))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        kills += 1
    assert kills >= 2, "the grid finished before it could be killed twice"
    command, env = _bench(home, *GRID)
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr

    runs = _runs(reference)
    assert [p.name for p in _runs(home)] == [p.name for p in runs]
    for run in runs:
        assert_same_tables(run, home / "runs" / run.name)
