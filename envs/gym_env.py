"""Gymnasium view of one env (``num_envs=1``) of :class:`BatchedImitationEnv`."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from quadmimic.envs.batched_env import BatchedImitationEnv


class ImitationGymEnv(gym.Env):
    """Single A1 imitation env. ``reset(options={"clip_id": i, "start_time": t})`` pins a clip."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, batched: BatchedImitationEnv):
        if batched.num_envs != 1:
            raise ValueError("ImitationGymEnv wraps a BatchedImitationEnv with num_envs=1")
        self.batched = batched
        self.observation_space = gym.spaces.Box(
            -np.inf, np.inf, (batched.observation_size,), np.float32
        )
        self.action_space = gym.spaces.Box(
            batched.action_low.astype(np.float32),
            batched.action_high.astype(np.float32),
            dtype=np.float32,
        )

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.batched.rng = np.random.default_rng(seed)
        options = options or {}
        clip = options.get("clip_id")
        start = options.get("start_time")
        obs = self.batched.reset(
            clip_ids=None if clip is None else np.array([clip]),
            start_times=None if start is None else np.array([start]),
        )
        return obs[0], {"clip_id": int(self.batched.clip_ids[0])}

    def step(self, action):
        result = self.batched.step(np.asarray(action, dtype=np.float64)[None])
        info = {f"reward/{k}": float(v[0]) for k, v in result.reward_terms.items()}
        info.update({k: v[0] for k, v in result.info.items()})
        return (
            result.obs[0],
            float(result.reward[0]),
            bool(result.terminated[0]),
            bool(result.truncated[0]),
            info,
        )

    def close(self) -> None:
        self.batched.close()
