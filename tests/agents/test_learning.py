"""One small, real learning run: PPO must learn to follow the 0.5 m/s trot.

At iteration 0 the deterministic policy (zero offsets = standing) survives the clip with a mean
CoM error of 2.5 m: the reference walks away. A trainer that does not learn (no gradient
step, wrong advantage sign, observations shuffled, actions ignored) stays there; the working
one gets under 1.0 m within 70 iterations (224 k env steps, about 2.5 min on one core here;
its curve on 2026-12-20: 2.5 m until iteration 25, 1.1 m at 60, 0.65-0.75 m at 65-70, 0.2-0.5
m from 75 on).

The device path (warp: the task on the device, DevicePPO) must learn the same way; on Warp's
CPU device its run takes about 16 min, so it is a slow test (nightly, which installs the
``gpu`` extra).
"""

from __future__ import annotations

import pytest

from quadmimic.agents.config import train_config
from quadmimic.agents.trainer import train

# The device path keeps the budget it was measured at (its nightly run learned within 100).
ITERATIONS = {"mujoco": 70, "warp": 100}
THRESHOLD_M = 1.0


@pytest.mark.parametrize(
    "backend", ["mujoco", pytest.param("warp", marks=pytest.mark.slow)], ids=lambda b: b
)
def test_ppo_learns_to_follow_the_trot(tmp_path, backend):
    if backend == "warp":
        pytest.importorskip("mujoco_warp")
    iterations = ITERATIONS[backend]
    config = train_config(
        {"clips": "trot", "iterations": iterations, "checkpoint_every": iterations},
        {"sampler.name": "uniform", "eval.interval": 10, "seed": 0, "backend": backend},
    )
    result = train(config, tmp_path / "run", progress=False)
    evals = result.metrics.dropna(subset=["eval/com_error"])
    assert len(evals) == iterations // 10
    first = evals.iloc[0]
    survived = evals[evals["eval/survived"] == 1]
    best = survived["eval/com_error"].min()
    assert first["eval/com_error"] > 2.0, "the untrained policy should lag the reference"
    assert best < THRESHOLD_M, (
        f"best mean CoM error {best:.2f} m after {iterations} iterations; "
        f"curve {evals['eval/com_error'].round(2).tolist()}"
    )
    # Reward rises with tracking: the last iterations earn more per step than the first.
    # Iteration 1 is left out: its episodes all start together at the clip's standing first
    # frame and none has fallen behind yet, so it earns more than any untrained one after it.
    rewards = result.metrics["train/reward_mean"]
    assert rewards.iloc[-10:].mean() > rewards.iloc[1:11].mean() * 1.2
