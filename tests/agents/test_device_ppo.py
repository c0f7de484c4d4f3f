"""The device learner: SB3's arithmetic on device tensors, and a device run end to end.

The rollout buffer and the observation normaliser are checked against SB3's own classes on
the same data; a tiny warp run (Warp's CPU device here) trains, counts its episodes, and
resumes from a checkpoint into the very run it would have been.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.running_mean_std import RunningMeanStd

from quadmimic.agents.config import train_config
from quadmimic.agents.device_ppo import DeviceRolloutBuffer
from tests.agents.checkpoint_helpers import TINY, assert_same_tables, copy_run

STEPS, ENVS, OBS = 6, 5, 7


def _fill(buffer, data) -> None:
    for t in range(STEPS):
        row = [data[name][t] for name in ("obs", "actions", "rewards", "starts")]
        value, log_prob = torch.as_tensor(data["values"][t]), torch.as_tensor(data["log_probs"][t])
        if isinstance(buffer, DeviceRolloutBuffer):
            row = [torch.as_tensor(x) for x in row]
        buffer.add(*row, value, log_prob)


def test_the_device_buffer_computes_sb3s_returns_and_advantages():
    rng = np.random.default_rng(0)
    obs_space = spaces.Box(-np.inf, np.inf, (OBS,), np.float32)
    act_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
    data = {
        "obs": rng.normal(size=(STEPS, ENVS, OBS)).astype(np.float32),
        "actions": rng.normal(size=(STEPS, ENVS, 3)).astype(np.float32),
        "rewards": rng.normal(size=(STEPS, ENVS)).astype(np.float32),
        "starts": (rng.random((STEPS, ENVS)) < 0.3).astype(np.float32),
        "values": rng.normal(size=(STEPS, ENVS)).astype(np.float32),
        "log_probs": rng.normal(size=(STEPS, ENVS)).astype(np.float32),
    }
    last_values = torch.as_tensor(rng.normal(size=(ENVS, 1)).astype(np.float32))
    dones = rng.random(ENVS) < 0.5
    kwargs = {"device": "cpu", "gamma": 0.95, "gae_lambda": 0.9, "n_envs": ENVS}
    sb3 = RolloutBuffer(STEPS, obs_space, act_space, **kwargs)
    ours = DeviceRolloutBuffer(STEPS, obs_space, act_space, **kwargs)
    _fill(sb3, data)
    _fill(ours, data)
    sb3.compute_returns_and_advantage(last_values, dones)
    ours.compute_returns_and_advantage(last_values, torch.as_tensor(dones))
    np.testing.assert_allclose(ours.tensors["advantages"].numpy(), sb3.advantages, rtol=1e-6)
    np.testing.assert_allclose(ours.returns, sb3.returns, rtol=1e-6)
    # Minibatches cover every sample once, rows kept together.
    batches = list(ours.get(batch_size=8))
    assert sum(len(b.observations) for b in batches) == STEPS * ENVS
    seen = torch.cat([b.observations for b in batches])
    flat = torch.as_tensor(data["obs"]).reshape(-1, OBS)
    assert sorted(map(tuple, seen.tolist())) == sorted(map(tuple, flat.tolist()))
    sb3_returns = {tuple(o): r for o, r in zip(flat.tolist(), sb3.returns.ravel(), strict=True)}
    for batch in batches:
        for o, r in zip(batch.observations.tolist(), batch.returns.tolist(), strict=True):
            assert r == pytest.approx(sb3_returns[tuple(o)], rel=1e-6)


def test_the_device_normaliser_is_vecnormalizes_running_statistics():
    pytest.importorskip("mujoco_warp")
    from quadmimic.agents.device_vec_env import DeviceObsNormalizer

    class Source:  # what the normaliser reads of a DeviceVecEnv
        device = torch.device("cpu")
        observation_space = spaces.Box(-np.inf, np.inf, (OBS,), np.float32)
        action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        num_envs = ENVS
        render_mode = None

    normalizer = DeviceObsNormalizer(Source())
    reference = RunningMeanStd(shape=(OBS,))
    rng = np.random.default_rng(1)
    for _ in range(5):
        batch = rng.normal(3.0, 2.0, (ENVS, OBS)).astype(np.float32)
        normalizer._update(torch.as_tensor(batch))
        reference.update(batch)
    rms = normalizer.obs_rms
    # SB3 takes a float32 batch's moments in float32, the device normaliser in float64.
    np.testing.assert_allclose(rms.mean, reference.mean, rtol=1e-6)
    np.testing.assert_allclose(rms.var, reference.var, rtol=1e-6)
    assert rms.count == pytest.approx(reference.count)
    obs = rng.normal(3.0, 2.0, (ENVS, OBS)).astype(np.float32)
    expected = np.clip((obs - rms.mean) / np.sqrt(rms.var + 1e-8), -10, 10)  # VecNormalize's
    got = normalizer.normalize(torch.as_tensor(obs))
    assert got.dtype == torch.float32
    np.testing.assert_allclose(got.numpy(), expected, rtol=1e-6, atol=1e-7)


def _device_config():
    # Episodes of 5 control steps (50 Hz): every rollout of 8 steps ends some, truncated
    # (bootstrapped) ones.
    return train_config(
        {**TINY, "backend": "warp", "eval": {"interval": 100}},
        {"task.episode_length_s": 0.1},
    )


def test_a_device_run_trains_counts_its_episodes_and_resumes_exactly(tmp_path):
    pytest.importorskip("mujoco_warp")
    from quadmimic.agents.trainer import train

    config = _device_config()
    base = tmp_path / "base"
    result = train(config, base, progress=False, final_evaluation=False)
    metrics = result.metrics
    assert metrics["iteration"].tolist() == [1, 2, 3, 4]
    assert metrics["timesteps"].tolist() == [32, 64, 96, 128]
    # 4 envs x 32 steps: every env ends at steps 5, 10, ..., 30 (sooner only at a clip's
    # end), each episode logged once.
    assert metrics["train/episodes"].sum() >= 4 * 6
    assert (metrics["train/episodes"] >= 4).all()
    assert metrics["train/episode_length_mean"].between(1, 5).all()
    assert metrics["reward/com"].notna().sum() >= 3
    assert np.isfinite(metrics["train/loss"]).all()
    with np.load(base / "checkpoints" / "iter_000002" / "env_state.npz") as data:
        assert data["sb3/last_obs"].dtype == np.float32
        assert data["env/queue_clips"].shape == (config.steps_per_iteration,)
    run = copy_run(base, tmp_path / "resumed", keep_up_to=2)
    train(config, run, resume=True, progress=False, final_evaluation=False)
    assert_same_tables(base, run)
    assert len(pd.read_csv(run / "metrics.csv")) == 4


def test_the_device_vec_env_keeps_sb3s_numpy_contract(motions):
    pytest.importorskip("mujoco_warp")
    from quadmimic.agents.device_vec_env import DeviceVecEnv
    from quadmimic.envs.config import TaskConfig, override
    from quadmimic.envs.device_env import DeviceImitationEnv

    config = override(TaskConfig(), {"episode_length_s": 0.04})  # two control steps
    venv = DeviceVecEnv(DeviceImitationEnv(config, motions, 3, seed=0, queue_size=16))
    first = venv.reset()
    assert isinstance(first, torch.Tensor) and first.shape == (3, venv.observation_space.shape[0])
    venv.step(np.zeros((3, 12), dtype=np.float32))
    obs, rewards, dones, infos = venv.step(np.zeros((3, 12), dtype=np.float32))
    assert isinstance(obs, np.ndarray) and obs.dtype == np.float32 and rewards.shape == (3,)
    assert dones.all()  # every episode hit its two-step limit
    for i in range(3):
        assert infos[i]["TimeLimit.truncated"] is True
        assert infos[i]["terminal_observation"].shape == obs[i].shape
        assert not np.array_equal(infos[i]["terminal_observation"], obs[i])
    venv.close()


def test_a_randomised_device_run_logs_its_draws_and_resumes_exactly(tmp_path):
    pytest.importorskip("mujoco_warp")
    from quadmimic.agents.trainer import train
    from quadmimic.envs.randomization import RANDOMIZED

    config = train_config(
        {**TINY, "backend": "warp", "eval": {"interval": 100}},
        {**RANDOMIZED, "task.episode_length_s": 0.1, "task.randomization.push_interval_s": 0.1},
    )
    base = tmp_path / "base"
    metrics = train(config, base, progress=False, final_evaluation=False).metrics
    assert metrics["randomization/friction"].between(0.4, 1.25).all()
    assert metrics["randomization/latency_ms"].between(0.0, 20.0).all()
    assert (metrics["randomization/pushes"] > 0).all()  # a push every ~5 steps
    run = copy_run(base, tmp_path / "resumed", keep_up_to=2)
    train(config, run, resume=True, progress=False, final_evaluation=False)
    assert_same_tables(base, run)
