"""SB3's ``VecEnv`` view of :class:`~quadmimic.envs.device_env.DeviceImitationEnv`, and the
observation normaliser of the device path.

:class:`DevicePPO <quadmimic.agents.device_ppo.DevicePPO>` steps these through
``step_tensors`` (device tensors in and out, nothing copied to the host). The numpy
``step_async`` / ``step_wait`` of the VecEnv contract stay for any SB3 tool that calls them:
they copy, as a CPU VecEnv would.

:class:`DeviceObsNormalizer` is SB3 ``VecNormalize``'s observation normalisation (running mean
and variance from every observation the env hands out, ``clip((obs - mean) / sqrt(var +
1e-8), ±10)``, reward untouched) on the device in float64. Its ``obs_rms`` is an SB3
``RunningMeanStd`` copy on the host, which checkpoints and the deterministic policy read.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn, VecEnvWrapper

from quadmimic.agents.vec_env import BatchView
from quadmimic.envs.device_env import DeviceImitationEnv, DeviceStep


class DeviceVecEnv(BatchView):
    """The device env as an SB3 ``VecEnv`` (it resets ended envs itself, as SB3 expects)."""

    def __init__(self, env: DeviceImitationEnv):
        self.batched = env
        self.device = env.device
        observation_space = gym.spaces.Box(-np.inf, np.inf, (env.observation_size,), np.float32)
        action_space = gym.spaces.Box(
            env.action_low.astype(np.float32), env.action_high.astype(np.float32), dtype=np.float32
        )
        super().__init__(env.num_envs, observation_space, action_space)
        self._actions: np.ndarray | None = None
        self._seed: int | None = None

    # -- the device path ---------------------------------------------------------------------
    def reset(self) -> torch.Tensor:
        if self._seed is not None:
            self.batched.rng = np.random.default_rng(self._seed)
            self._seed = None
        return self.batched.reset()

    def step_tensors(self, actions: torch.Tensor) -> DeviceStep:
        return self.batched.step(actions)

    def begin_rollout(self) -> None:
        self.batched.begin_rollout()

    def end_rollout(self) -> dict[str, np.ndarray]:
        return self.batched.end_rollout()

    # -- the numpy VecEnv contract -----------------------------------------------------------
    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        step = self.step_tensors(torch.as_tensor(np.asarray(self._actions), device=self.device))
        return _host_step(step)

    def close(self) -> None:
        self.batched.close()


def _host_step(step: DeviceStep) -> VecEnvStepReturn:
    """A device step as SB3's numpy step return (infos with the terminal observations)."""
    done = (step.terminated | step.truncated).cpu().numpy()
    truncated = step.truncated.cpu().numpy()
    terminal = step.terminal_obs.cpu().numpy()
    infos: list[dict[str, Any]] = [{} for _ in range(len(done))]
    for i in np.flatnonzero(done):
        infos[i]["terminal_observation"] = terminal[i].copy()
        infos[i]["TimeLimit.truncated"] = bool(truncated[i])
    return step.obs.cpu().numpy(), step.reward.cpu().numpy(), done, infos


class DeviceObsNormalizer(VecEnvWrapper):
    """VecNormalize's observation normalisation over a :class:`DeviceVecEnv`, on its device."""

    def __init__(self, venv: DeviceVecEnv, clip_obs: float = 10.0, epsilon: float = 1e-8):
        super().__init__(venv)
        self.device = venv.device
        self.clip_obs = clip_obs
        self.epsilon = epsilon
        self.training = True
        size = venv.observation_space.shape[0]
        f64 = torch.float64
        self._mean = torch.zeros(size, dtype=f64, device=self.device)
        self._var = torch.ones(size, dtype=f64, device=self.device)
        self._count = torch.full((), 1e-4, dtype=f64, device=self.device)  # RunningMeanStd's

    @property
    def obs_rms(self) -> RunningMeanStd:
        """The running statistics as SB3's host object (a copy: set them with
        :meth:`load_obs_rms`)."""
        rms = RunningMeanStd(shape=tuple(self._mean.shape))
        rms.mean = self._mean.cpu().numpy()
        rms.var = self._var.cpu().numpy()
        rms.count = float(self._count)
        return rms

    def load_obs_rms(self, mean: np.ndarray, var: np.ndarray, count: float) -> None:
        self._mean = torch.as_tensor(np.asarray(mean), dtype=torch.float64, device=self.device)
        self._var = torch.as_tensor(np.asarray(var), dtype=torch.float64, device=self.device)
        self._count.fill_(float(count))

    def _update(self, obs: torch.Tensor) -> None:
        # RunningMeanStd.update_from_moments, in float64 on the device.
        x = obs.to(torch.float64)
        batch_mean = x.mean(dim=0)
        batch_var = x.var(dim=0, unbiased=False)
        batch_count = x.shape[0]
        delta = batch_mean - self._mean
        total = self._count + batch_count
        m_2 = self._var * self._count + batch_var * batch_count
        m_2 = m_2 + delta.square() * self._count * batch_count / total
        self._mean = self._mean + delta * batch_count / total
        self._var = m_2 / total
        self._count = total

    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        centred = (obs.to(torch.float64) - self._mean) / torch.sqrt(self._var + self.epsilon)
        return torch.clamp(centred, -self.clip_obs, self.clip_obs).to(torch.float32)

    def reset(self) -> torch.Tensor:
        obs = self.venv.reset()
        if self.training:
            self._update(obs)
        return self.normalize(obs)

    def step_tensors(self, actions: torch.Tensor) -> DeviceStep:
        step = self.venv.step_tensors(actions)
        if self.training:
            self._update(step.obs)
        step.obs = self.normalize(step.obs)
        step.terminal_obs = self.normalize(step.terminal_obs)
        return step

    def begin_rollout(self) -> None:
        self.venv.begin_rollout()

    def end_rollout(self) -> dict[str, np.ndarray]:
        return self.venv.end_rollout()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        step = self.step_tensors(torch.as_tensor(np.asarray(self._actions), device=self.device))
        return _host_step(step)
