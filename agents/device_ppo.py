"""SB3's PPO with rollout and update on the env's device: the learner of the warp backend.

The update is SB3's own ``PPO.train`` (same losses, clipping, KL stop, logging). What changes
is the data path, through SB3's two extension points for it:

- :class:`DeviceRolloutBuffer` (``rollout_buffer_class``): the rollout's tensors stay on the
  device; returns and GAE advantages are computed there and minibatches are index gathers.
- :meth:`DevicePPO.collect_rollouts`: the policy acts on the device env's observation tensor,
  the env steps on the device (:class:`~quadmimic.agents.device_vec_env.DeviceVecEnv`), and
  a time-limit end is bootstrapped with the critic's value of the terminal observation, as
  SB3 does, as one batched forward pass instead of a per-env loop. Per step nothing is copied
  to the host; per rollout, once, the env's episode log (for the samplers and the metrics).

Callbacks see the usual ``on_rollout_start`` / ``on_step`` / ``on_rollout_end``; per-step
``infos`` are empty (there is no host copy to make them from). A callback with a
``record_rollout(reward_mean, episodes)`` method gets the rollout's mean step reward and its
ended episodes (:data:`~quadmimic.envs.device_env.LOG_COLUMNS`) before ``on_rollout_end``.
"""

from __future__ import annotations

from collections.abc import Generator

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import RolloutBufferSamples


class DeviceRolloutBuffer(RolloutBuffer):
    """SB3's ``RolloutBuffer`` with its arrays as tensors on the buffer's device
    (:attr:`tensors`). ``values`` and ``returns`` read as host copies: ``PPO.train`` takes
    them once per update for the explained variance, a numpy function."""

    FIELDS = (
        "observations",
        "actions",
        "rewards",
        "returns",
        "episode_starts",
        "values",
        "log_probs",
        "advantages",
    )

    def reset(self) -> None:
        shape = (self.buffer_size, self.n_envs)
        tails = {"observations": self.obs_shape, "actions": (self.action_dim,)}
        self.tensors = {
            name: torch.zeros(
                (*shape, *tails.get(name, ())), dtype=torch.float32, device=self.device
            )
            for name in self.FIELDS
        }
        self.pos = 0
        self.full = False
        self.generator_ready = False

    @property
    def values(self) -> np.ndarray:
        return self.tensors["values"].cpu().numpy()

    @property
    def returns(self) -> np.ndarray:
        return self.tensors["returns"].cpu().numpy()

    def add(self, obs, action, reward, episode_start, value, log_prob) -> None:  # type: ignore[override]
        t, pos = self.tensors, self.pos
        t["observations"][pos] = obs
        t["actions"][pos] = action.reshape(self.n_envs, self.action_dim)
        t["rewards"][pos] = reward
        t["episode_starts"][pos] = episode_start
        t["values"][pos] = value.flatten()
        t["log_probs"][pos] = log_prob.flatten()
        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True

    def compute_returns_and_advantage(self, last_values: torch.Tensor, dones) -> None:  # type: ignore[override]
        """SB3's GAE(λ), step for step, on the device."""
        t = self.tensors
        dones = torch.as_tensor(dones, device=self.device).to(torch.float32)
        last_gae = torch.zeros(self.n_envs, dtype=torch.float32, device=self.device)
        for step in reversed(range(self.buffer_size)):
            if step == self.buffer_size - 1:
                next_non_terminal = 1.0 - dones
                next_values = last_values.flatten()
            else:
                next_non_terminal = 1.0 - t["episode_starts"][step + 1]
                next_values = t["values"][step + 1]
            bootstrap = self.gamma * next_values * next_non_terminal
            delta = t["rewards"][step] + bootstrap - t["values"][step]
            last_gae = delta + self.gamma * self.gae_lambda * next_non_terminal * last_gae
            t["advantages"][step] = last_gae
        t["returns"] = t["advantages"] + t["values"]

    def get(self, batch_size: int | None = None) -> Generator[RolloutBufferSamples, None, None]:
        assert self.full, "the rollout is not complete"
        total = self.buffer_size * self.n_envs
        # Env-major, as SB3's swap_and_flatten orders the samples before its permutation.
        names = ("observations", "actions", "values", "log_probs", "advantages", "returns")
        flat = [self.tensors[name].transpose(0, 1).reshape(total, -1) for name in names]
        indices = torch.randperm(total, device=self.device)
        batch_size = batch_size or total
        for start in range(0, total, batch_size):
            idx = indices[start : start + batch_size]
            obs, actions, *scalars = (x[idx] for x in flat)
            yield RolloutBufferSamples(obs, actions, *(x.flatten() for x in scalars))


class DevicePPO(PPO):
    """PPO whose rollouts never leave the device; see the module docstring."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("rollout_buffer_class", DeviceRolloutBuffer)
        super().__init__(*args, **kwargs)

    def _maybe_recommend_cpu(self, mlp_class_name: str = "ActorCriticPolicy") -> None:
        pass  # SB3 warns against MLPs on a GPU: here the env lives there too

    def collect_rollouts(
        self,
        env,
        callback: BaseCallback,
        rollout_buffer: RolloutBuffer,
        n_rollout_steps: int,
    ) -> bool:
        self.policy.set_training_mode(False)
        rollout_buffer.reset()
        callback.on_rollout_start()
        env.begin_rollout()
        obs = torch.as_tensor(self._last_obs, device=self.device).to(torch.float32)
        starts = torch.as_tensor(self._last_episode_starts, device=self.device).to(torch.float32)
        low = torch.as_tensor(self.action_space.low, device=self.device)
        high = torch.as_tensor(self.action_space.high, device=self.device)
        reward_sum = torch.zeros((), dtype=torch.float64, device=self.device)
        for _ in range(n_rollout_steps):
            with torch.no_grad():
                actions, values, log_probs = self.policy(obs)
                step = env.step_tensors(torch.clamp(actions, low, high))
                # Time-limit ends keep the value of where they stopped (SB3 issue #633).
                terminal_values = self.policy.predict_values(step.terminal_obs).flatten()
            self.num_timesteps += env.num_envs
            callback.update_locals({"rewards": None, "infos": (), "dones": None})
            if not callback.on_step():
                return False
            reward_sum += step.reward.mean()
            rewards = step.reward + self.gamma * terminal_values * step.truncated
            rollout_buffer.add(obs, actions, rewards, starts, values, log_probs)
            obs = step.obs
            starts = (step.terminated | step.truncated).to(torch.float32)
        with torch.no_grad():
            last_values = self.policy.predict_values(obs)
        rollout_buffer.compute_returns_and_advantage(last_values, starts)
        self._last_obs, self._last_episode_starts = obs, starts.bool()
        episodes = env.end_rollout()
        record = getattr(callback, "record_rollout", None)
        if record is not None:
            record(float(reward_sum) / n_rollout_steps, episodes)
        callback.on_rollout_end()
        return True
