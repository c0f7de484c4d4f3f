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


def test_sb3s_update_is_the_same_on_the_device_buffer(motions):
    """PPO.train on DeviceRolloutBuffer and on SB3's RolloutBuffer, from the same weights and
    the same rollout, in one full-batch minibatch (so the sample order cannot matter), moves
    the weights the same way: the device learner's update is SB3's."""
    pytest.importorskip("mujoco_warp")
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import configure

    from quadmimic.agents.device_ppo import DevicePPO
    from quadmimic.agents.device_vec_env import DeviceVecEnv
    from quadmimic.agents.vec_env import ImitationVecEnv
    from quadmimic.envs import make
    from quadmimic.envs.config import TaskConfig
    from quadmimic.envs.device_env import DeviceImitationEnv

    n, steps = 3, 4
    settings = {"n_steps": steps, "batch_size": n * steps, "n_epochs": 1, "seed": 7}
    device_env = DeviceVecEnv(DeviceImitationEnv(TaskConfig(), motions, n, seed=0))
    host_env = ImitationVecEnv(make("a1_imitation", motions, num_envs=n, backend="mujoco"))
    models = [
        DevicePPO("MlpPolicy", device_env, **settings),
        PPO("MlpPolicy", host_env, **settings),
    ]
    for model in models:
        model.set_logger(configure(None, []))
        model._current_progress_remaining = 1.0
    before = [p.detach().clone() for p in models[1].policy.parameters()]
    for a, b in zip(models[0].policy.parameters(), before, strict=True):
        assert torch.equal(a.detach(), b)  # same seed, same initial weights
    rng = np.random.default_rng(3)
    size = device_env.observation_space.shape[0]
    for _ in range(steps):
        obs = rng.normal(size=(n, size)).astype(np.float32)
        actions = rng.normal(0.0, 0.3, (n, 12)).astype(np.float32)
        rewards = rng.normal(size=n).astype(np.float32)
        starts = (rng.random(n) < 0.3).astype(np.float32)
        with torch.no_grad():
            values, log_prob, _ = models[1].policy.evaluate_actions(
                torch.as_tensor(obs), torch.as_tensor(actions)
            )
        models[0].rollout_buffer.add(
            *(torch.as_tensor(x) for x in (obs, actions, rewards, starts)), values, log_prob
        )
        models[1].rollout_buffer.add(obs, actions, rewards, starts, values, log_prob)
    last = torch.as_tensor(rng.normal(size=(n, 1)).astype(np.float32))
    dones = np.zeros(n, dtype=bool)
    models[0].rollout_buffer.compute_returns_and_advantage(last, torch.as_tensor(dones))
    models[1].rollout_buffer.compute_returns_and_advantage(last, dones)
    for model in models:
        model.train()
    moved = 0.0
    for a, b, old in zip(
        models[0].policy.parameters(), models[1].policy.parameters(), before, strict=True
    ):
        np.testing.assert_allclose(a.detach().numpy(), b.detach().numpy(), rtol=1e-5, atol=1e-6)
        moved = max(moved, float((b.detach() - old).abs().max()))
    assert moved > 1e-5  # the update did move the weights
    logged = [m.logger.name_to_value for m in models]
    for key in ("train/value_loss", "train/policy_gradient_loss", "train/explained_variance"):
        assert logged[0][key] == pytest.approx(logged[1][key], rel=1e-4, abs=1e-6), key
    device_env.close()
    host_env.close()


def test_a_device_rollout_is_sb3s_rollout_of_the_same_envs(motions):
    """DevicePPO.collect_rollouts against SB3's own, from the same weights, the same action
    samples and the same first episodes (the device env and the numpy task on warp): the
    buffers agree to float32 up to and including the step where every episode hits its time
    limit, whose reward carries the critic's value of the terminal observation."""
    pytest.importorskip("mujoco_warp")
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import configure

    class Quiet(BaseCallback):
        def _on_step(self) -> bool:
            return True

    from quadmimic.agents.device_ppo import DevicePPO
    from quadmimic.agents.device_vec_env import DeviceVecEnv
    from quadmimic.agents.vec_env import ImitationVecEnv
    from quadmimic.envs import make
    from quadmimic.envs.config import TaskConfig, override
    from quadmimic.envs.device_env import DeviceImitationEnv
    from quadmimic.envs.sampling import UniformClipSampler

    n, limit, steps = 3, 5, 6
    config = override(TaskConfig(), {"episode_length_s": limit * 0.02})
    device_env = DeviceVecEnv(
        DeviceImitationEnv(config, motions, n, sampler=UniformClipSampler(len(motions)), seed=4)
    )
    host_env = ImitationVecEnv(
        make(
            "a1_imitation",
            motions,
            num_envs=n,
            backend="warp",
            config=config,
            sampler=UniformClipSampler(len(motions)),
            seed=4,
        )
    )
    settings = {"n_steps": steps, "batch_size": n * steps, "seed": 7}
    models = [
        DevicePPO("MlpPolicy", device_env, **settings),
        PPO("MlpPolicy", host_env, **settings),
    ]
    buffers = []
    for model in models:
        model.set_logger(configure(None, []))
        _, callback = model._setup_learn(n * steps, Quiet())
        torch.manual_seed(11)  # the same action samples for both
        assert model.collect_rollouts(model.env, callback, model.rollout_buffer, steps)
        buffers.append(model.rollout_buffer)
    device, host = buffers

    def rows(buffer, name):
        data = getattr(buffer, name) if name in ("values", "returns") else None
        if data is None:
            data = buffer.tensors[name] if hasattr(buffer, "tensors") else getattr(buffer, name)
        return np.asarray(data.numpy() if isinstance(data, torch.Tensor) else data)[:limit]

    starts = rows(device, "episode_starts"), rows(host, "episode_starts")
    np.testing.assert_array_equal(starts[0], starts[1])
    # Rows of an env's first episode: a later one is drawn from the queue on the device and
    # by the sampler at once on the host, another clip.
    first = np.cumsum(starts[1][1:], axis=0) == 0
    first = np.concatenate([np.ones((1, n), dtype=bool), first])
    assert first.sum() >= 3 * n  # 14 of the 15 rows here
    for name, tol in (
        ("observations", 2e-4),
        ("actions", 1e-5),
        ("log_probs", 1e-4),
        ("values", 1e-4),
        # Row limit - 1 holds r + γ V(terminal obs) on both paths: SB3 per env, DevicePPO
        # in one batched pass.
        ("rewards", 2e-4),
    ):
        np.testing.assert_allclose(
            rows(device, name)[first], rows(host, name)[first], atol=tol, err_msg=name
        )
    ended = device.tensors["episode_starts"][1 : limit + 1].numpy().any(axis=0)
    assert ended.all()  # every env's first episode ended inside the rollout
    device_env.close()
    host_env.close()
