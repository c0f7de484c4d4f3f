"""One small, real learning run: PPO must learn to follow the 0.5 m/s trot.

The untrained deterministic policy (zero offsets = standing) survives the clip with a mean
CoM error of 2.5 m: the reference walks away. A trainer that does not learn (no gradient
step, wrong advantage sign, observations shuffled, actions ignored) stays there; the working
one gets under 1.0 m within 90 iterations of 16 envs (46 k env steps; pytest 81 s on one
core of the 2-core machine, shared and loaded, on 2026-12-20, where the 70 iterations of the
defaults' 100 envs, 224 k steps, took 203 s). Its curves that day, evaluated every 15
iterations (seed 0 is the test's): seed 0 2.51 2.46 2.32 1.82 0.70 2.05 m, seed 1 2.65 2.66
2.54 2.47 1.92 0.72, seed 2 2.53 2.36 2.16 1.60 1.08 0.76 (seeds 3 and 4: best 0.83 and
0.47): flat until iteration ~45, then the drop. The same config with a constant learning
rate of 1e-10 stays at 2.54 m at every evaluation, its reward ratio 1.01; with PPO's
advantages negated, the test fails at its first check.

What makes it cheap, each a training-only setting (the evaluation runs the whole 10 s clip
from its start as always): 2 s training episodes, so that most samples come from the first
seconds after a reference state start, where the robot is still near the reference and the
CoM reward has a gradient (a standing robot is out of its reach after about 1 s); 16 envs of
32 steps in 2 minibatches, 6 times the policy updates per sample of the defaults' 100 envs
(3 times the gradient steps); a smaller initial σ (e^-1.5 ≈ 0.22 rad) and a longer horizon
(γ 0.98); 128-unit layers.

The device path (warp: the task on the device, DevicePPO) must learn the same way, at the
defaults it was measured at; on Warp's CPU device its run takes about 16 min, so it is a
slow test (nightly, which installs the ``gpu`` extra).
"""

from __future__ import annotations

import pytest

from quadmimic.agents.config import train_config
from quadmimic.agents.trainer import train

# Per backend: iterations, evaluation interval and the training settings on top of the
# defaults. The device path keeps the budget it was measured at (its nightly run learned
# within 100 iterations of the defaults).
BUDGETS = {
    "mujoco": (
        90,
        15,
        {
            "num_envs": 16,
            "ppo.batch_size": 256,
            "ppo.net_arch": (128, 128),
            "ppo.desired_kl": 0.02,
            "ppo.log_std_init": -1.5,
            "ppo.gamma": 0.98,
            "task.episode_length_s": 2.0,
        },
    ),
    "warp": (100, 10, {}),
}
THRESHOLD_M = 1.0


@pytest.mark.parametrize(
    "backend", ["mujoco", pytest.param("warp", marks=pytest.mark.slow)], ids=lambda b: b
)
def test_ppo_learns_to_follow_the_trot(tmp_path, backend):
    if backend == "warp":
        pytest.importorskip("mujoco_warp")
    iterations, interval, settings = BUDGETS[backend]
    config = train_config(
        {"clips": "trot", "iterations": iterations, "checkpoint_every": iterations},
        {
            "sampler.name": "uniform",
            "eval.interval": interval,
            "seed": 0,
            "backend": backend,
            **settings,
        },
    )
    result = train(config, tmp_path / "run", progress=False)
    evals = result.metrics.dropna(subset=["eval/com_error"])
    assert len(evals) == iterations // interval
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
