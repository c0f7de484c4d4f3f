"""The SB3 ``VecEnv`` over the batched env, on every backend."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.logger import Logger

from quadmimic.agents.vec_env import ImitationVecEnv
from quadmimic.envs import make
from tests.conftest import BACKENDS

pytestmark = pytest.mark.parametrize("backend", BACKENDS)


def test_sb3_vecenv_autoresets_and_ppo_runs(backend, motions):
    from stable_baselines3 import PPO

    venv = ImitationVecEnv(
        make(
            "a1_imitation", motions, 4, backend=backend, seed=0, overrides={"episode_length_s": 0.2}
        )
    )
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (4, 234)
    for _ in range(10):
        venv.step_async(np.zeros((4, 12), dtype=np.float32))
        obs, _, dones, infos = venv.step_wait()
        if dones.any():
            i = int(np.flatnonzero(dones)[0])
            assert infos[i]["terminal_observation"].shape == (234,)
            assert infos[i]["episode"]["l"] == 10 and "reward/com" in infos[i]["episode"]
            assert infos[i]["TimeLimit.truncated"]
            break
    else:
        pytest.fail("no episode ended within its 10-step limit")
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.set_logger(Logger(None, []))  # SB3's default logger makes a /tmp/SB3-* folder a run
    model.learn(256)
    assert len(model.ep_info_buffer) > 0
    venv.close()


def test_a_policy_trained_on_one_backend_runs_on_the_others(backend, motions):
    """Backends are interchangeable for the same task: equal spaces, and the same seed gives
    the same episodes and the same first observation, so a policy evaluates anywhere."""
    from stable_baselines3 import PPO

    others = [b for b in BACKENDS if b != backend]
    if not others:
        pytest.skip("only one backend is installed")
    overrides = {"episode_length_s": 0.2}
    train = ImitationVecEnv(
        make("a1_imitation", motions, 2, backend=backend, seed=0, overrides=overrides)
    )
    model = PPO("MlpPolicy", train, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.set_logger(Logger(None, []))
    model.learn(32)
    train.seed(5)
    first = train.reset()
    for other in others:
        venv = ImitationVecEnv(
            make("a1_imitation", motions, 2, backend=other, seed=0, overrides=overrides)
        )
        assert venv.observation_space == train.observation_space
        assert venv.action_space == train.action_space
        venv.seed(5)
        obs = venv.reset()
        np.testing.assert_allclose(obs, first, atol=1e-6)
        for _ in range(12):  # past the 10-step episode end: auto-reset works too
            actions, _ = model.predict(obs, deterministic=True)
            obs, rewards, _, _ = venv.step(actions)
            assert obs.shape == first.shape and np.all(np.isfinite(rewards))
        venv.close()
    train.close()
