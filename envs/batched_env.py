"""N imitation envs stepped at once: the task of :mod:`quadmimic.envs.task` on a backend.

``step`` does not reset finished envs (the Gymnasium and SB3 views decide that); an env whose
simulation diverged is the exception: it is reset on the spot, flagged ``diverged`` and
reported as truncated, so one NaN never stops a run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadmimic.assets.robot.a1 import JOINT_LOWER, JOINT_UPPER, NOMINAL_POSE
from quadmimic.envs.backends import BackendParams, create_backend
from quadmimic.envs.config import TaskConfig
from quadmimic.envs.motion_library import MotionLibrary
from quadmimic.envs.observation import ObservationLayout, observation
from quadmimic.envs.randomizer import Randomizer
from quadmimic.envs.sampling import ClipSampler, StartTimeSampler, UniformClipSampler
from quadmimic.envs.state import STATE_SIZE, check_saved_arrays, pack_state, unpack_state
from quadmimic.envs.task import (
    early_termination,
    query_window,
    reward_terms,
    robot_features,
    tracking_errors,
)


@dataclass
class StepResult:
    obs: np.ndarray  # (N, obs_size) float32
    reward: np.ndarray  # (N,)
    terminated: np.ndarray  # (N,) bool: forbidden contact (an MDP end)
    truncated: np.ndarray  # (N,) bool: time limit, end of clip, or diverged simulation
    reward_terms: dict[str, np.ndarray]
    info: dict[str, np.ndarray]


def action_bounds(config: TaskConfig) -> tuple[np.ndarray, np.ndarray]:
    """(12,) lower and upper action bounds: offsets from the nominal pose that stay in the
    joint range, or (action prior) offsets of up to a joint's whole range."""
    if config.action_mode == "nominal":
        return JOINT_LOWER - NOMINAL_POSE, JOINT_UPPER - NOMINAL_POSE
    width = JOINT_UPPER - JOINT_LOWER
    return -width, width


class BatchedImitationEnv:
    """The motion-imitation task for ``num_envs`` A1 robots on one backend."""

    render_mode = None  # nothing renders in-process; Rerun recordings are written offline

    def __init__(
        self,
        config: TaskConfig,
        motions: MotionLibrary,
        num_envs: int = 1,
        backend: str = "mujoco",
        sampler: ClipSampler | None = None,
        seed: int | None = None,
    ):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.config = config
        self.motions = motions
        self.num_envs = num_envs
        self.layout = ObservationLayout(config.reference_offsets)
        self.sampler = sampler or UniformClipSampler(len(motions))
        self.rng = np.random.default_rng(seed)
        sim = config.sim
        self.backend_name = backend
        self.backend = create_backend(backend, num_envs, BackendParams.from_sim_config(sim))
        self.control_dt = sim.control_dt
        self.start_sampler = StartTimeSampler(
            config.start_sampling, motions.duration, self.control_dt
        )
        self.action_low, self.action_high = action_bounds(config)
        self.clip_ids = np.zeros(num_envs, dtype=np.int64)
        self.start_times = np.zeros(num_envs)
        self.steps = np.zeros(num_envs, dtype=np.int64)
        self.action_history = np.zeros((num_envs, config.action_filter_window, 12))
        self._obs = np.zeros((num_envs, self.layout.size), dtype=np.float32)
        self.randomizer = Randomizer(
            config.randomization, num_envs, self.control_dt, sim.friction, self.layout.robot_size
        )

    @property
    def observation_size(self) -> int:
        return self.layout.size

    @property
    def times(self) -> np.ndarray:
        """Clip time of each env's reference now."""
        return self.start_times + self.steps * self.control_dt

    # -- reset ---------------------------------------------------------------------------
    def reset(
        self,
        env_ids: np.ndarray | None = None,
        clip_ids: np.ndarray | None = None,
        start_times: np.ndarray | None = None,
    ) -> np.ndarray:
        """Start new episodes in ``env_ids`` (all by default); returns all observations.

        Clips come from the sampler unless given; start times are uniform over the clip
        (reference state initialisation) when the config asks for it, else 0.
        """
        env_ids = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids)
        if len(env_ids) == 0:
            return self._obs.copy()
        n = len(env_ids)
        if clip_ids is None:
            clip_ids = self.sampler.sample(n, self.rng)
        clip_ids = np.broadcast_to(np.asarray(clip_ids, dtype=np.int64), (n,)).copy()
        if np.any((clip_ids < 0) | (clip_ids >= len(self.motions))):
            raise IndexError(f"clip ids out of range [0, {len(self.motions)}): {clip_ids}")
        if start_times is None:
            if self.config.reference_state_init:
                start_times = self.start_sampler.sample(clip_ids, self.rng)
            else:
                start_times = np.zeros(n)
        start_times = np.broadcast_to(np.asarray(start_times, dtype=float), (n,)).copy()
        self.clip_ids[env_ids] = clip_ids
        self.start_times[env_ids] = start_times
        self.steps[env_ids] = 0
        self.action_history[env_ids] = 0.0
        # After the clip and start draws: a run with randomisation samples the same episodes.
        self.randomizer.reset(env_ids, self.rng, self.backend)
        ref = self.motions.query(clip_ids, start_times)
        self.backend.set_state(env_ids, ref.sim_state())
        self._refresh_observation(env_ids)
        return self._obs.copy()

    # -- step ----------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> StepResult:
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.num_envs, 12):
            raise ValueError(f"actions must have shape ({self.num_envs}, 12), got {actions.shape}")
        if not np.all(np.isfinite(actions)):
            bad = np.flatnonzero(~np.all(np.isfinite(actions), axis=1))
            raise ValueError(f"non-finite actions for envs {bad.tolist()}: the policy diverged")
        actions = np.clip(actions, self.action_low, self.action_high)

        # Moving average of the last `window` actions, then offset and clip to joint bounds.
        self.action_history = np.roll(self.action_history, 1, axis=1)
        self.action_history[:, 0] = actions
        smoothed = self.action_history.mean(axis=1)
        if self.config.action_mode == "nominal":
            base = NOMINAL_POSE
        else:
            # The pose the reference asks for at the end of this control step.
            base = self.motions.query(self.clip_ids, self.times + self.control_dt).joint_pos
        targets = np.clip(base + smoothed, JOINT_LOWER, JOINT_UPPER)
        targets = self.randomizer.delay(targets, self.steps)
        self.randomizer.push(self.steps, self.rng, self.backend)

        contacts = self.backend.step(targets)
        episode_starts = self.start_times.copy()  # a diverged env's reset below replaces it
        self.steps += 1
        times = self.times

        state = self.backend.get_state()
        features = robot_features(self.motions.robot, state)
        ref, window = query_window(
            self.motions, self.clip_ids, times, self.layout.reference_offsets
        )
        terms = reward_terms(self.config.reward, features, ref)
        errors = tracking_errors(features, ref)
        reward = sum(terms.values())

        terminated = early_termination(self.config, contacts.bad_contact, errors)
        clip_over = times >= self.motions.duration[self.clip_ids] - 1e-9
        truncated = ~terminated & ((self.steps >= self.config.max_episode_steps) | clip_over)
        diverged = contacts.diverged
        obs = observation(state, features, window, self.config.observation_frame)
        obs = self.randomizer.observe(obs, self.rng)
        self._obs[:] = obs
        if diverged.any():
            ids = np.flatnonzero(diverged)
            for terms_array in terms.values():
                terms_array[ids] = 0.0
            reward = np.where(diverged, 0.0, reward)
            terminated = terminated & ~diverged
            truncated = truncated | diverged
            self.reset(ids, clip_ids=self.clip_ids[ids])
            obs = self._obs.copy()
        record = getattr(self.sampler, "record_episodes", None)
        ended = terminated | truncated
        if ended.any():
            if record is not None:
                record(self.clip_ids[ended], terminated[ended])
            self.start_sampler.record(
                self.clip_ids[ended], episode_starts[ended], times[ended], terminated[ended]
            )
        info = {
            "clip_id": self.clip_ids.copy(),
            "time": times,
            "foot_contact": contacts.foot_contact,
            "bad_contact": contacts.bad_contact,
            "diverged": diverged,
            **{f"{name}_error": value for name, value in errors.items()},
            **self.randomizer.episode_values(),
        }
        return StepResult(obs, reward, terminated, truncated, terms, info)

    def _refresh_observation(self, env_ids: np.ndarray) -> None:
        state = self.backend.get_state().take(env_ids)
        features = robot_features(self.motions.robot, state)
        _, window = query_window(
            self.motions, self.clip_ids[env_ids], self.times[env_ids], self.layout.reference_offsets
        )
        obs = observation(state, features, window, self.config.observation_frame)
        self._obs[env_ids] = self.randomizer.observe(obs, self.rng)

    # -- exact resume ------------------------------------------------------------------------
    def state_dict(self) -> dict[str, np.ndarray]:
        """The running episodes as arrays: which clip and time each env is at, its action
        history, its last observation and the simulator state.

        With :meth:`load_state_dict` (and the RNG and sampler states, which their owners
        save) a resumed run steps exactly as one that was never stopped: both backends save
        a ``physics_snapshot`` that restores bit for bit; one that cannot be used (PyBullet's
        from another data directory) resumes from the generalized state.
        """
        snapshot = getattr(self.backend, "physics_snapshot", None)
        return {
            "clip_ids": self.clip_ids.copy(),
            "start_times": self.start_times.copy(),
            "steps": self.steps.copy(),
            "action_history": self.action_history.copy(),
            "obs": self._obs.copy(),
            "sim_state": pack_state(self.backend.get_state()),
            **({"physics": snapshot()} if snapshot is not None else {}),
            **self.randomizer.state_dict(),
        }

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict`; raises ``ValueError`` (nothing changed) on a mismatch."""
        n, window = self.num_envs, self.config.action_filter_window
        expected = {
            "clip_ids": ((n,), "i"),
            "start_times": ((n,), "f"),
            "steps": ((n,), "i"),
            "action_history": ((n, window, 12), "f"),
            "obs": ((n, self.layout.size), "f"),
            "sim_state": ((n, STATE_SIZE), "f"),
        }
        check_saved_arrays(state, expected)
        clip_ids, steps = np.asarray(state["clip_ids"]), np.asarray(state["steps"])
        if np.any((clip_ids < 0) | (clip_ids >= len(self.motions))) or np.any(steps < 0):
            raise ValueError("env state: clip ids or steps out of range")
        self.randomizer.check_state(state)
        # The per-env parameters first: a world file carries no masses or frictions.
        self.randomizer.load_state_dict(state, self.backend)
        load = getattr(self.backend, "load_physics_snapshot", None)
        exact = load is not None and "physics" in state and load(np.asarray(state["physics"]))
        if not exact:
            self.backend.set_state(np.arange(n), unpack_state(np.asarray(state["sim_state"])))
        self.clip_ids[:] = clip_ids
        self.start_times[:] = state["start_times"]
        self.steps[:] = steps
        self.action_history[:] = state["action_history"]
        self._obs[:] = state["obs"]

    def close(self) -> None:
        self.backend.close()
