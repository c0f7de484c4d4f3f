"""Stable-Baselines3 ``VecEnv`` over :class:`BatchedImitationEnv` (SB3's extension point).

Finished envs are reset automatically, as SB3 expects: their last observation goes to
``infos[i]["terminal_observation"]`` and a time-limit end sets ``TimeLimit.truncated``.
Episode return, length and per-term reward sums are reported in ``infos[i]["episode"]``
(``r``, ``l``, ``t`` as SB3's Monitor does, plus ``reward/<term>`` and, with domain
randomisation on, the episode's draws as ``randomization/<name>``), so no Monitor wrapper is
needed.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvStepReturn

from quadmimic.envs.batched_env import BatchedImitationEnv


class BatchView(VecEnv):
    """What an SB3 ``VecEnv`` over one batched env (``self.batched``) answers the same way on
    the CPU and the device path: seeds, attributes and methods go to the batched env."""

    batched: Any
    _seed: int | None

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        self._seed = seed
        return [seed] * self.num_envs

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.batched, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.batched, attr_name, value)

    def env_method(
        self, method_name: str, *method_args, indices=None, **method_kwargs
    ) -> list[Any]:
        result = getattr(self.batched, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


class ImitationVecEnv(BatchView):
    def __init__(self, batched: BatchedImitationEnv):
        self.batched = batched
        observation_space = gym.spaces.Box(-np.inf, np.inf, (batched.observation_size,), np.float32)
        action_space = gym.spaces.Box(
            batched.action_low.astype(np.float32),
            batched.action_high.astype(np.float32),
            dtype=np.float32,
        )
        super().__init__(batched.num_envs, observation_space, action_space)
        self._actions: np.ndarray | None = None
        self._seed: int | None = None
        self._episode_return = np.zeros(self.num_envs)
        # Counted here: an env reset on the spot after a divergence reports steps == 0.
        self._episode_length = np.zeros(self.num_envs, dtype=np.int64)
        self._episode_terms: dict[str, np.ndarray] = {}
        self._episode_start = time.perf_counter()

    def reset(self) -> np.ndarray:
        if self._seed is not None:
            self.batched.rng = np.random.default_rng(self._seed)
            self._seed = None
        self._episode_return[:] = 0.0
        self._episode_length[:] = 0
        self._episode_terms = {}
        return self.batched.reset()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        result = self.batched.step(self._actions)
        self._episode_return += result.reward
        self._episode_length += 1
        for name, value in result.reward_terms.items():
            self._episode_terms.setdefault(name, np.zeros(self.num_envs))
            self._episode_terms[name] += value
        done = result.terminated | result.truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        obs = result.obs
        if done.any():
            ids = np.flatnonzero(done)
            elapsed = round(time.perf_counter() - self._episode_start, 6)
            for i in ids:
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(result.truncated[i])
                episode = {
                    "r": float(self._episode_return[i]),
                    "l": int(self._episode_length[i]),
                    "t": elapsed,
                }
                episode.update({f"reward/{k}": float(v[i]) for k, v in self._episode_terms.items()})
                # The draws of the episode that ended (the reset below draws the next ones).
                episode.update(
                    {
                        k: float(v[i])
                        for k, v in result.info.items()
                        if k.startswith("randomization/")
                    }
                )
                infos[i]["episode"] = episode
                infos[i]["clip_id"] = int(self.batched.clip_ids[i])
                infos[i]["diverged"] = bool(result.info["diverged"][i])
            self._episode_return[ids] = 0.0
            self._episode_length[ids] = 0
            for value in self._episode_terms.values():
                value[ids] = 0.0
            obs = self.batched.reset(ids)
        return obs, result.reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.batched.close()

    def episode_state(self) -> dict[str, np.ndarray]:
        """The running episodes' return, length and per-term sums (the metrics of the
        episodes that end after a resume need them)."""
        return {
            "episode_return": self._episode_return.copy(),
            "episode_length": self._episode_length.copy(),
            **{f"term/{name}": value.copy() for name, value in self._episode_terms.items()},
        }

    def load_episode_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`episode_state`; raises ``ValueError`` (nothing changed) on a mismatch."""
        n = self.num_envs
        for key, value in state.items():
            value = np.asarray(value)
            kind = "i" if key == "episode_length" else "f"
            if value.shape != (n,) or value.dtype.kind != kind or not np.isfinite(value).all():
                raise ValueError(f"episode state {key}: expected finite {kind} ({n},)")
        if "episode_return" not in state or "episode_length" not in state:
            raise ValueError("episode state lacks episode_return or episode_length")
        self._episode_return[:] = state["episode_return"]
        self._episode_length[:] = state["episode_length"]
        self._episode_terms = {
            key[len("term/") :]: np.array(value, dtype=np.float64)
            for key, value in state.items()
            if key.startswith("term/")
        }
