from __future__ import annotations

import numpy as np
import pytest

from quadmimic.agents.config import EvalConfig
from quadmimic.agents.evaluate import ClipEvaluator, summarize_by_type
from quadmimic.envs.config import TaskConfig


def hold_nominal(obs: np.ndarray) -> np.ndarray:
    """A policy that only holds the nominal pose (zero offset)."""
    return np.zeros((obs.shape[0], 12))


def flail(obs: np.ndarray) -> np.ndarray:
    """Full-range joint swings: the robot falls and touches the ground with its body."""
    phase = np.sign(np.sin(np.arange(12) + obs[:, :1] * 50.0))
    return np.broadcast_to(phase * 1.5, (obs.shape[0], 12)).copy()


def test_standing_survives_both_clips_but_tracks_only_the_stand(motions):
    evaluator = ClipEvaluator(motions, TaskConfig(), EvalConfig())
    try:
        result = evaluator.run(hold_nominal)
    finally:
        evaluator.close()
    df = result.per_clip.set_index("clip")
    stand, trot = df.loc["stand"], df.loc["trot_0.5mps"]
    assert stand["survived"] and trot["survived"]
    assert stand["end_time_s"] == pytest.approx(10.0, abs=0.03)
    assert stand["com_error_mean"] < 0.03  # kp=50 sags ~2 cm under the reference height
    assert stand["tracked"]
    # The trot reference walks 5 m in 10 s: a robot standing still is 2.5 m behind on average.
    assert trot["com_error_mean"] == pytest.approx(2.5, abs=0.1)
    assert not trot["tracked"]
    by_type = summarize_by_type(result.per_clip)
    assert by_type.loc["all", "survived"] == 2 and by_type.loc["all", "tracked"] == 1


def test_falling_is_an_early_termination_with_its_time(motions):
    evaluator = ClipEvaluator(motions, TaskConfig(), EvalConfig(), friction=0.8)
    try:
        result = evaluator.run(flail, clip_ids=[0], record=[0])
    finally:
        evaluator.close()
    row = result.per_clip.iloc[0]
    assert not row["survived"] and not row["tracked"]
    assert 0.0 < row["end_time_s"] < 5.0
    rollout = result.rollouts[0]
    assert rollout.terminated
    assert len(rollout.time) == round(row["end_time_s"] / 0.02)
    assert rollout.arrays()["base_pos"].shape == (len(rollout.time), 3)


def test_more_clips_than_envs_run_in_waves(motions):
    evaluator = ClipEvaluator(motions, TaskConfig(), EvalConfig(max_envs=1))
    try:
        result = evaluator.run(hold_nominal)
    finally:
        evaluator.close()
    assert result.per_clip["clip_id"].tolist() == [0, 1]
    assert result.per_clip["survived"].all()
