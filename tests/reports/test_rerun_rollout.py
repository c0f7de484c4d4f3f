from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadmimic.agents.evaluate import ClipEvaluator
from quadmimic.envs.config import TaskConfig
from quadmimic.reports.rerun_rollout import write_rollout_recording


def _rerun_cli() -> str:
    beside = Path(sys.executable).with_name("rerun")
    found = str(beside) if beside.exists() else shutil.which("rerun")
    if found is None:
        pytest.skip("the rerun CLI is not installed")
    return found


def test_rollout_recording_verifies(motions, tmp_path):
    evaluator = ClipEvaluator(motions, TaskConfig())
    try:
        result = evaluator.run(lambda obs: np.zeros((obs.shape[0], 12)), record=[1])
    finally:
        evaluator.close()
    rollout = result.rollouts[1]
    path = write_rollout_recording(
        tmp_path / "trot.rrd", rollout.arrays(), rollout.terminated, motions, 1
    )
    assert path.stat().st_size > 10_000
    assert not list(tmp_path.glob(".*.tmp*"))
    verify = subprocess.run([_rerun_cli(), "rrd", "verify", str(path)], capture_output=True)
    assert verify.returncode == 0, verify.stderr.decode()
