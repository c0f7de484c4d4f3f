"""The draws of domain randomisation, per env and episode, and the task-level terms.

:class:`Randomizer` holds each env's current draws as arrays (no per-env objects), draws them
at reset from the env's generator (only the terms that are on, in a fixed order), hands the
physical ones to the backend, and applies the task's own terms: the action latency (a queue of
PD targets), pushes (the base velocity kicked at drawn control steps) and observation noise.
With every term off it draws nothing and changes nothing: the env's stream and results are
those of the code without randomisation.
"""

from __future__ import annotations

import numpy as np

from quadmimic.assets.array_ops import namespace
from quadmimic.envs.backends.base import EnvParams, PhysicsBackend
from quadmimic.envs.randomization import RandomizationConfig
from quadmimic.envs.state import check_saved_arrays

_NEVER = np.iinfo(np.int64).max


class Randomizer:
    """Per-env draws of :class:`RandomizationConfig` for ``num_envs`` envs."""

    def __init__(
        self,
        config: RandomizationConfig,
        num_envs: int,
        control_dt: float,
        friction: float,
        robot_obs_size: int,
    ):
        self.config = config
        self.num_envs = num_envs
        self.control_dt = control_dt
        self.robot_obs_size = robot_obs_size
        self.params = EnvParams.nominal(num_envs, friction)
        latency = config.latency_ms_range or (0.0, 0.0)
        self.latency_bounds = tuple(round(ms / 1000.0 / control_dt) for ms in latency)
        self.latency_steps = np.zeros(num_envs, dtype=np.int64)
        # targets[:, j]: the PD target computed j control steps ago.
        self.targets = np.zeros((num_envs, self.latency_bounds[1] + 1, 12))
        self.next_push = np.full(num_envs, _NEVER, dtype=np.int64)
        self.pushes = np.zeros(num_envs, dtype=np.int64)  # this episode's, for the log
        self.push_speed = np.zeros(num_envs)  # their summed magnitude (m/s)

    @property
    def enabled(self) -> bool:
        return self.config.enabled

    # -- reset -----------------------------------------------------------------------------
    def reset(self, env_ids: np.ndarray, rng: np.random.Generator, backend: PhysicsBackend):
        """Draw the new episodes' parameters of envs ``env_ids``; the physical ones go to the
        backend. Terms that are off draw nothing."""
        cfg, n = self.config, len(env_ids)
        if not cfg.enabled or n == 0:
            return
        p = self.params
        scalar = (
            ("friction_range", p.friction),
            ("added_mass_range", p.added_mass),
            ("kp_scale_range", p.kp_scale),
            ("kd_scale_range", p.kd_scale),
            ("motor_strength_range", p.motor_strength),
        )
        for name, column in scalar:
            bounds = getattr(cfg, name)
            if bounds is not None:
                column[env_ids] = rng.uniform(bounds[0], bounds[1], n)
        if cfg.com_offset_range is not None:
            lo, hi = cfg.com_offset_range
            p.com_offset[env_ids] = rng.uniform(lo, hi, (n, 3))
        if cfg.physical:
            backend.set_env_params(env_ids, p.take(env_ids))
        if cfg.latency_ms_range is not None:
            lo, hi = self.latency_bounds
            self.latency_steps[env_ids] = rng.integers(lo, hi + 1, n)
        self.pushes[env_ids] = 0
        self.push_speed[env_ids] = 0.0
        if cfg.push_velocity_range is not None:
            self.next_push[env_ids] = self._wait(rng, n)

    def _wait(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Control steps to the next push: uniform in [0.5, 1.5] x the interval, >= 1."""
        seconds = self.config.push_interval_s * rng.uniform(0.5, 1.5, n)
        return np.maximum(1, np.round(seconds / self.control_dt)).astype(np.int64)

    # -- step ------------------------------------------------------------------------------
    def delay(self, targets: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """The PD targets to apply now: each env's of ``latency_steps`` control steps ago.

        ``steps`` are the control steps since each env's reset: an env in its first step fills
        its queue with the target just computed, so a delayed env holds its first target
        (rather than a stale one of the last episode) until the queue has caught up.
        """
        if self.config.latency_ms_range is None:
            return targets
        self.targets = np.roll(self.targets, 1, axis=1)
        self.targets[:, 0] = targets
        fresh = steps == 0
        if fresh.any():
            self.targets[fresh] = targets[fresh, None, :]
        return self.targets[np.arange(self.num_envs), self.latency_steps]

    def push(self, steps: np.ndarray, rng: np.random.Generator, backend: PhysicsBackend):
        """Kick the bases of envs whose push is due at control step ``steps`` (horizontal,
        drawn direction and magnitude), and draw each one's next push time."""
        bounds = self.config.push_velocity_range
        if bounds is None:
            return
        due = np.flatnonzero(steps >= self.next_push)
        if len(due) == 0:
            return
        n = len(due)
        speed = rng.uniform(bounds[0], bounds[1], n)
        angle = rng.uniform(0.0, 2.0 * np.pi, n)
        delta = np.stack([speed * np.cos(angle), speed * np.sin(angle), np.zeros(n)], axis=1)
        backend.add_base_velocity(due, delta)
        self.next_push[due] = steps[due] + self._wait(rng, n)
        self.pushes[due] += 1
        self.push_speed[due] += speed

    def observe(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``obs`` (rows of the envs just observed) with noise on its robot part."""
        std = self.config.observation_noise
        if std is None or len(obs) == 0:
            return obs
        obs = obs.copy()
        size = self.robot_obs_size
        obs[:, :size] += rng.normal(0.0, std, (len(obs), size)).astype(obs.dtype)
        return obs

    # -- logging and resume -----------------------------------------------------------------
    def episode_values(self) -> dict[str, np.ndarray]:
        """Each env's current draws under ``randomization/<name>`` (the terms that are on)."""
        return episode_values(
            self.config,
            self.params,
            self.latency_steps,
            self.pushes,
            self.push_speed,
            self.control_dt,
        )

    def state_dict(self) -> dict[str, np.ndarray]:
        """The draws and queues of the running episodes (empty when every term is off)."""
        if not self.enabled:
            return {}
        return {
            "rand/params": self.params.to_array(),
            "rand/latency_steps": self.latency_steps.copy(),
            "rand/targets": self.targets.copy(),
            "rand/next_push": self.next_push.copy(),
            "rand/pushes": self.pushes.copy(),
            "rand/push_speed": self.push_speed.copy(),
        }

    def check_state(self, state: dict[str, np.ndarray]) -> None:
        """Raise ``ValueError`` unless ``state`` is a :meth:`state_dict` of these envs."""
        if not self.enabled:
            return
        n = self.num_envs
        expected = {
            "rand/params": ((n, 8), "f"),
            "rand/latency_steps": ((n,), "i"),
            "rand/targets": (self.targets.shape, "f"),
            "rand/next_push": ((n,), "i"),
            "rand/pushes": ((n,), "i"),
            "rand/push_speed": ((n,), "f"),
        }
        check_saved_arrays(state, expected)
        lo, hi = self.latency_bounds
        latency = np.asarray(state["rand/latency_steps"])
        if np.any((latency < lo) | (latency > hi)):
            raise ValueError("env state rand/latency_steps out of the configured range")

    def load_state_dict(self, state: dict[str, np.ndarray], backend: PhysicsBackend) -> None:
        """Restore :meth:`state_dict` (checked first) and re-apply the physical draws."""
        if not self.enabled:
            return
        self.check_state(state)
        self.params = EnvParams.from_array(state["rand/params"])
        self.latency_steps[:] = state["rand/latency_steps"]
        self.targets[:] = state["rand/targets"]
        self.next_push[:] = state["rand/next_push"]
        self.pushes[:] = state["rand/pushes"]
        self.push_speed[:] = state["rand/push_speed"]
        if self.config.physical:
            backend.set_env_params(np.arange(self.num_envs), self.params)


def episode_values(
    config: RandomizationConfig,
    params: EnvParams,
    latency_steps: np.ndarray,
    pushes: np.ndarray,
    push_speed: np.ndarray,
    control_dt: float,
) -> dict[str, np.ndarray]:
    """The draws of the episodes running now under ``randomization/<name>``, the terms that
    are on, in a fixed order (numpy arrays, or torch tensors on the device env): the CoM
    offset as its length, the latency in ms, the pushes as a float count and summed speed."""
    xp = namespace(params.friction, push_speed)
    p, out = params, {}
    names = (
        ("friction_range", "friction", p.friction),
        ("added_mass_range", "added_mass", p.added_mass),
        ("com_offset_range", "com_offset", xp.linalg.norm(p.com_offset, axis=1)),
        ("kp_scale_range", "kp_scale", p.kp_scale),
        ("kd_scale_range", "kd_scale", p.kd_scale),
        ("motor_strength_range", "motor_strength", p.motor_strength),
    )
    for field_name, key, values in names:
        if getattr(config, field_name) is not None:
            out[f"randomization/{key}"] = values
    if config.latency_ms_range is not None:
        latency = xp.astype(latency_steps, xp.float64)
        out["randomization/latency_ms"] = latency * control_dt * 1000.0
    if config.push_velocity_range is not None:
        out["randomization/pushes"] = xp.astype(pushes, xp.float64)
        out["randomization/push_speed"] = xp.astype(push_speed, xp.float64)
    return out
