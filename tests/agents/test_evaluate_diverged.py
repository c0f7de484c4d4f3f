"""A simulation that diverges is a failed, counted result, never a normal-looking error."""

from __future__ import annotations

import math

import numpy as np

from quadmimic.agents.config import EvalConfig
from quadmimic.agents.evaluate import ClipEvaluator
from quadmimic.assets.motions.builtin import trot_clip
from quadmimic.envs.config import TaskConfig
from quadmimic.envs.motion_library import MotionLibrary


def test_a_frictionless_floor_diverges_and_is_counted_not_averaged():
    # μ = 1e-300 makes MuJoCo's contact solver blow up: it warns and resets the world to the
    # model's initial pose, a state that looks finite.
    motions = MotionLibrary([trot_clip(duration=1.0)])
    evaluator = ClipEvaluator(motions, TaskConfig(), EvalConfig(), friction=1e-300)
    try:
        result = evaluator.run(lambda obs: np.zeros((len(obs), 12)))
    finally:
        evaluator.close()
    row = result.per_clip.iloc[0]
    assert result.diverged == [0] and not row["survived"] and not row["tracked"]
    assert math.isnan(row["com_error_mean"]) and math.isnan(row["reward_mean"])
    summary = result.summary()
    assert summary["eval/diverged"] == 1 and math.isnan(summary["eval/com_error"])


def test_an_evaluation_that_did_not_diverge_keeps_its_summary_keys():
    motions = MotionLibrary([trot_clip(duration=0.5)])
    evaluator = ClipEvaluator(motions, TaskConfig(), EvalConfig())
    try:
        result = evaluator.run(lambda obs: np.zeros((len(obs), 12)))
    finally:
        evaluator.close()
    assert result.diverged == [] and "eval/diverged" not in result.summary()
    assert np.isfinite(result.per_clip["com_error_mean"]).all()
