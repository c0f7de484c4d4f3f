"""The imitation task on the device of the warp backend, with no host copy per step.

:class:`DeviceImitationEnv` is :class:`~quadmimic.envs.batched_env.BatchedImitationEnv`'s step
as torch tensor ops over the warp backend's state (``WarpBackend.*_tensors``): the robot
features, reference queries (the motion library's packed arrays on the device), reward,
termination, observation and resets are the functions :mod:`quadmimic.envs.task` and
:mod:`quadmimic.envs.observation` write once for numpy and torch. This module only keeps the
episodes' bookkeeping as device tensors. What still runs on the host runs once per rollout:

- **Draws.** The same samplers (uniform, AMS, prioritized; uniform or adaptive start times)
  draw a queue of (clip, start time) pairs on the host at :meth:`begin_rollout`; an env that
  ends takes the next pair on the device. Unused pairs carry over to the next rollout, except
  after a full-set evaluation (AMS reclassifies there), when the queue is drawn anew.
- **Episode records.** Each episode that ends writes a row (:data:`LOG_COLUMNS`) to a device
  log; :meth:`end_rollout` copies the log to the host once, tells the samplers in step order,
  and returns the rows for the metrics.

Two differences from the CPU env follow, both documented in README: a rollout's draws come
from the samplers' state at its start (the CPU env updates them after every step), and an env
whose simulation diverged takes the next queued pair (the CPU env restarts the same clip).
Non-finite actions are zeroed on the device and reported by :meth:`end_rollout` as the same
``ValueError`` the CPU env raises at once. Domain randomisation runs on the device too
(:mod:`quadmimic.envs.device_randomizer`): its per-episode draws ride in the queue.

:meth:`step` resets the envs that ended, as an SB3 ``VecEnv`` does, and returns both the
observation the next step starts from and the one each ended episode ended in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from quadmimic.assets.robot.a1 import JOINT_LOWER, JOINT_UPPER, NOMINAL_POSE
from quadmimic.envs.backends.base import BackendParams
from quadmimic.envs.batched_env import action_bounds
from quadmimic.envs.config import TaskConfig
from quadmimic.envs.motion_library import MotionLibrary
from quadmimic.envs.observation import ObservationLayout, observation
from quadmimic.envs.sampling import ClipSampler, StartTimeSampler, UniformClipSampler
from quadmimic.envs.state import STATE_SIZE, check_saved_arrays, pack_state, unpack_state
from quadmimic.envs.task import (
    REWARD_TERMS,
    early_termination,
    query_window,
    reward_terms,
    robot_features,
    tracking_errors,
)

LOG_COLUMNS = (
    "clip_id",
    "terminated",
    "truncated",
    "diverged",
    "start_time",
    "end_time",
    "return",
    "length",
    *(f"reward/{term}" for term in REWARD_TERMS),
)
"""One row per ended episode in the device log (float64; flags are 0 / 1)."""


@dataclass
class DeviceStep:
    """One step of all envs, device tensors."""

    obs: torch.Tensor
    """(N, obs) float32: what the next step starts from (a new episode's first, where one ended)."""
    reward: torch.Tensor
    """(N,) float32."""
    terminated: torch.Tensor
    """(N,) bool: forbidden contact or a tracking bound (an MDP end)."""
    truncated: torch.Tensor
    """(N,) bool: time limit, end of clip, or diverged simulation."""
    terminal_obs: torch.Tensor
    """(N, obs) float32: the observation this step ended in, before any reset."""
    reward_terms: dict[str, torch.Tensor]
    """(N,) float32 each, ``reward`` their sum."""


class DeviceImitationEnv:
    """The motion-imitation task for ``num_envs`` A1 robots in MuJoCo Warp, on its device."""

    render_mode = None

    def __init__(
        self,
        config: TaskConfig,
        motions: MotionLibrary,
        num_envs: int = 1,
        sampler: ClipSampler | None = None,
        seed: int | None = None,
        device: str | None = None,
        queue_size: int | None = None,
    ):
        from quadmimic.envs.backends.warp_backend import WarpBackend, wp

        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.config = config
        self.motions = motions
        self.num_envs = num_envs
        self.layout = ObservationLayout(config.reference_offsets)
        self.sampler = sampler or UniformClipSampler(len(motions))
        self.rng = np.random.default_rng(seed)
        sim = config.sim
        self.backend_name = "warp"
        self.backend = WarpBackend(num_envs, BackendParams.from_sim_config(sim), device)
        self.device = torch.device(wp.device_to_torch(self.backend.device))
        self.control_dt = sim.control_dt
        self.start_sampler = StartTimeSampler(
            config.start_sampling, motions.duration, self.control_dt
        )
        # Each env ends at most once per step: a queue and a log of num_envs x rollout length
        # never wrap within a rollout (beyond it, e.g. in a benchmark, the queue is reused).
        self.queue_size = int(queue_size or 32 * num_envs)
        low, high = action_bounds(config)
        self.action_low, self.action_high = low, high  # numpy, as the CPU env's
        f32, f64, long = torch.float32, torch.float64, torch.int64
        on = self._on
        self._action_low, self._action_high = on(low, f32), on(high, f32)
        self._joint_low, self._joint_high = on(JOINT_LOWER, f32), on(JOINT_UPPER, f32)
        self._nominal = on(NOMINAL_POSE, f32)
        self._durations = on(motions.duration, f64)
        # On the device once: a tuple would be copied there at every query.
        self._offsets = on(self.layout.reference_offsets, f32)
        self.randomizer = None
        if config.randomization.enabled:
            from quadmimic.envs.device_randomizer import DeviceRandomizer

            self.randomizer = DeviceRandomizer(
                config.randomization,
                num_envs,
                self.control_dt,
                sim.friction,
                self.layout.robot_size,
                self.backend,
                self.device,
                seed,
            )
        self.log_columns = LOG_COLUMNS + (self.randomizer.keys if self.randomizer else ())
        """The device log's columns: :data:`LOG_COLUMNS`, then ``randomization/<name>``."""
        n, q = num_envs, self.queue_size
        self.clip_ids = torch.zeros(n, dtype=long, device=self.device)
        self.start_times = torch.zeros(n, dtype=f64, device=self.device)
        self.steps = torch.zeros(n, dtype=long, device=self.device)
        self.action_history = torch.zeros(
            (n, config.action_filter_window, 12), dtype=f32, device=self.device
        )
        self._obs = torch.zeros((n, self.layout.size), dtype=f32, device=self.device)
        self.episode_return = torch.zeros(n, dtype=f64, device=self.device)
        self.episode_length = torch.zeros(n, dtype=long, device=self.device)
        self.episode_terms = torch.zeros((n, len(REWARD_TERMS)), dtype=f64, device=self.device)
        self._queue_clips = torch.zeros(q, dtype=long, device=self.device)
        self._queue_starts = torch.zeros(q, dtype=f64, device=self.device)
        self._queue_next = torch.zeros((), dtype=long, device=self.device)
        self._evaluations_seen = self._evaluations()
        # Row q is scratch: the envs that did not end write there.
        self._log = torch.zeros((q + 1, len(self.log_columns)), dtype=f64, device=self.device)
        self._log_count = torch.zeros((), dtype=long, device=self.device)
        self._bad_actions = torch.zeros(n, dtype=torch.bool, device=self.device)

    def _on(self, array, dtype) -> torch.Tensor:
        return torch.as_tensor(np.asarray(array), dtype=dtype, device=self.device)

    def _evaluations(self) -> int:
        return len(getattr(self.sampler, "evaluations", ()))

    @property
    def observation_size(self) -> int:
        return self.layout.size

    @property
    def times(self) -> torch.Tensor:
        """(N,) float64: clip time of each env's reference now."""
        return self.start_times + self.steps * self.control_dt

    # -- reset -----------------------------------------------------------------------------
    def reset(self) -> torch.Tensor:
        """New episodes in every env, drawn as the CPU env's ``reset()`` draws them (the same
        seed gives the same clips and start times); the queue is drawn anew. Returns the
        observations (a copy)."""
        n = self.num_envs
        clip_ids = self.sampler.sample(n, self.rng)
        if self.config.reference_state_init:
            start_times = self.start_sampler.sample(clip_ids, self.rng)
        else:
            start_times = np.zeros(n)
        draws = self.randomizer.draw(n, self.rng) if self.randomizer else None
        everyone = torch.ones(n, dtype=torch.bool, device=self.device)
        clip_ids, start_times = (
            self._on(clip_ids, torch.int64),
            self._on(start_times, torch.float64),
        )
        self._start(everyone, clip_ids, start_times, draws)
        self._queue_next.fill_(self.queue_size)  # nothing of an older queue is kept
        self._refill()
        self._obs = self._noisy(self._observe())
        return self._obs.clone()

    def _noisy(self, obs: torch.Tensor) -> torch.Tensor:
        return obs if self.randomizer is None else self.randomizer.observe(obs)

    def _start(self, mask, clip_ids, start_times, draws=None) -> None:
        """Envs where ``mask`` is set start episodes at (``clip_ids``, ``start_times``), given
        for every env (the other rows are ignored), with randomisation ``draws``."""
        if draws is not None:
            self.randomizer.start(mask, draws)
        self.clip_ids = torch.where(mask, clip_ids, self.clip_ids)
        self.start_times = torch.where(mask, start_times, self.start_times)
        self.steps = self.steps.masked_fill(mask, 0)
        self.action_history = self.action_history.masked_fill(mask[:, None, None], 0.0)
        self.episode_return = self.episode_return.masked_fill(mask, 0.0)
        self.episode_length = self.episode_length.masked_fill(mask, 0)
        self.episode_terms = self.episode_terms.masked_fill(mask[:, None], 0.0)
        ref = self.motions.query(self.clip_ids, self.start_times.to(torch.float32))
        self.backend.set_state_tensors(mask, ref.sim_state())

    def _observe(self) -> torch.Tensor:
        state = self.backend.state_tensors()
        features = robot_features(self.motions.robot, state)
        _, window = query_window(
            self.motions,
            self.clip_ids,
            self.times.to(torch.float32),
            self._offsets,
        )
        return observation(state, features, window, self.config.observation_frame)

    # -- the queue of draws and the log of ended episodes (host, once per rollout) ----------
    def begin_rollout(self) -> None:
        """Top the queue up with new draws (all new after a full-set evaluation)."""
        self._refill()

    def _refill(self) -> None:
        q = self.queue_size
        consumed = min(int(self._queue_next), q)
        used = consumed
        if self._evaluations() != self._evaluations_seen:
            used = q  # the clip draws follow the new classification; the others stand
            self._evaluations_seen = self._evaluations()
        if used > 0:
            clip_ids = self.sampler.sample(used, self.rng)
            if self.config.reference_state_init:
                start_times = self.start_sampler.sample(clip_ids, self.rng)
            else:
                start_times = np.zeros(used)
            # The unused pairs move to the front, in their order; the new ones follow.
            self._queue_clips = torch.cat(
                [self._queue_clips[used:], self._on(clip_ids, torch.int64)]
            )
            self._queue_starts = torch.cat(
                [self._queue_starts[used:], self._on(start_times, torch.float64)]
            )
        if self.randomizer is not None and consumed > 0:
            # Randomisation draws depend on no sampler: only the consumed ones are redrawn
            # (each costs a host mj_setConst).
            self.randomizer.keep_and_append(consumed, self.randomizer.draw(consumed, self.rng))
        self._queue_next.zero_()

    def end_rollout(self) -> dict[str, np.ndarray]:
        """The episodes that ended since the last call, one host copy: the samplers are told
        (in step order, env order within a step) and the rows returned, by
        :data:`LOG_COLUMNS`. Raises ``ValueError`` if the policy gave non-finite actions."""
        if bool(self._bad_actions.any()):
            bad = torch.nonzero(self._bad_actions).flatten().tolist()
            self._bad_actions.zero_()
            raise ValueError(f"non-finite actions for envs {bad}: the policy diverged")
        count = int(self._log_count)
        rows = self._log[: min(count, self.queue_size)].cpu().numpy()
        self._log_count.zero_()
        records = {name: rows[:, i].copy() for i, name in enumerate(self.log_columns)}
        if count > self.queue_size:
            raise RuntimeError(
                f"{count} episodes ended in one rollout, more than the log holds "
                f"({self.queue_size}): give the env queue_size >= num_envs x rollout steps"
            )
        if len(rows):
            clips = records["clip_id"].astype(np.int64)
            failed = records["terminated"] > 0.5
            record = getattr(self.sampler, "record_episodes", None)
            if record is not None:
                record(clips, failed)
            self.start_sampler.record(clips, records["start_time"], records["end_time"], failed)
        return records

    # -- step ------------------------------------------------------------------------------
    def step(self, actions: torch.Tensor) -> DeviceStep:
        """(N, 12) actions on the device → every env one control step on, ended ones reset."""
        config, n = self.config, self.num_envs
        actions = torch.as_tensor(actions, device=self.device).to(torch.float32)
        if actions.shape != (n, 12):
            raise ValueError(f"actions must have shape ({n}, 12), got {tuple(actions.shape)}")
        finite = torch.isfinite(actions).all(dim=1)
        self._bad_actions |= ~finite
        actions = torch.where(finite[:, None], actions, 0.0)
        actions = torch.clamp(actions, self._action_low, self._action_high)

        # Moving average of the last `window` actions, then offset and clip to joint bounds.
        self.action_history = torch.cat([actions[:, None], self.action_history[:, :-1]], dim=1)
        smoothed = self.action_history.mean(dim=1)
        if config.action_mode == "nominal":
            base = self._nominal
        else:
            ahead = (self.times + self.control_dt).to(torch.float32)
            base = self.motions.query(self.clip_ids, ahead).joint_pos
        targets = torch.clamp(base + smoothed, self._joint_low, self._joint_high)
        if self.randomizer is not None:
            targets = self.randomizer.delay(targets, self.steps)
            self.randomizer.push(self.steps)
        bad_contact, _, diverged = self.backend.step_tensors(targets)
        self.steps = self.steps + 1
        times = self.times

        state = self.backend.state_tensors()
        features = robot_features(self.motions.robot, state)
        ref, window = query_window(
            self.motions, self.clip_ids, times.to(torch.float32), self._offsets
        )
        terms = reward_terms(config.reward, features, ref)
        errors = tracking_errors(features, ref)
        obs = self._noisy(observation(state, features, window, config.observation_frame))

        terminated = early_termination(config, bad_contact, errors)
        clip_over = times >= self._durations[self.clip_ids] - 1e-9
        truncated = ~terminated & ((self.steps >= config.max_episode_steps) | clip_over)
        # A diverged env earns nothing and ends truncated, as on the CPU.
        terms = {name: value.masked_fill(diverged, 0.0) for name, value in terms.items()}
        reward = sum(terms.values())
        terminated = terminated & ~diverged
        truncated = truncated | diverged
        ended = terminated | truncated

        self.episode_return += reward
        self.episode_length += 1
        self.episode_terms += torch.stack(list(terms.values()), dim=1)
        self._log_ended(ended, terminated, truncated, diverged, times)

        # Resets: the k-th env that ended this step takes the k-th next pair of the queue.
        q = self.queue_size
        rank = torch.cumsum(ended, dim=0) - 1
        slot = (self._queue_next + rank) % q
        self._queue_next += ended.sum()
        draws = self.randomizer.from_queue(slot) if self.randomizer else None
        self._start(ended, self._queue_clips[slot], self._queue_starts[slot], draws)
        next_obs = torch.where(ended[:, None], self._noisy(self._observe()), obs)
        self._obs = next_obs
        return DeviceStep(next_obs, reward, terminated, truncated, obs, terms)

    def _log_ended(self, ended, terminated, truncated, diverged, end_times) -> None:
        q = self.queue_size
        position = self._log_count + torch.cumsum(ended, dim=0) - 1
        position = torch.where(ended & (position < q), position, q)
        f64 = torch.float64
        flags = [
            self.clip_ids.to(f64),
            terminated.to(f64),
            truncated.to(f64),
            diverged.to(f64),
            self.start_times,
            end_times,
            self.episode_return,
            self.episode_length.to(f64),
        ]
        columns = [torch.stack(flags, dim=1), self.episode_terms]
        if self.randomizer is not None:  # the ended episodes' draws
            columns.append(torch.stack(list(self.randomizer.episode_values().values()), dim=1))
        rows = torch.cat(columns, dim=1)
        self._log[position] = rows
        self._log_count += ended.sum()

    # -- exact resume ----------------------------------------------------------------------
    def state_dict(self) -> dict[str, np.ndarray]:
        """The running episodes, the queue of draws and the unread log, as host arrays, with
        the warp backend's exact physics snapshot."""
        count = min(int(self._log_count), self.queue_size)
        return {
            "clip_ids": self.clip_ids.cpu().numpy(),
            "start_times": self.start_times.cpu().numpy(),
            "steps": self.steps.cpu().numpy(),
            "action_history": self.action_history.cpu().numpy(),
            "obs": self._obs.cpu().numpy(),
            "sim_state": pack_state(self.backend.state_tensors()).cpu().numpy(),
            "physics": self.backend.physics_snapshot(),
            "episode_return": self.episode_return.cpu().numpy(),
            "episode_length": self.episode_length.cpu().numpy(),
            "episode_terms": self.episode_terms.cpu().numpy(),
            "queue_clips": self._queue_clips.cpu().numpy(),
            "queue_starts": self._queue_starts.cpu().numpy(),
            "queue_next": np.asarray([int(self._queue_next), self._evaluations_seen]),
            "log": self._log[:count].cpu().numpy(),
            **(self.randomizer.state_dict() if self.randomizer else {}),
        }

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict`; raises ``ValueError`` (nothing changed) on a mismatch."""
        n, q, window = self.num_envs, self.queue_size, self.config.action_filter_window
        terms = len(REWARD_TERMS)
        check_saved_arrays(
            state,
            {
                "clip_ids": ((n,), "i"),
                "start_times": ((n,), "f"),
                "steps": ((n,), "i"),
                "action_history": ((n, window, 12), "f"),
                "obs": ((n, self.layout.size), "f"),
                "sim_state": ((n, STATE_SIZE), "f"),
                "episode_return": ((n,), "f"),
                "episode_length": ((n,), "i"),
                "episode_terms": ((n, terms), "f"),
                "queue_clips": ((q,), "i"),
                "queue_starts": ((q,), "f"),
                "queue_next": ((2,), "i"),
            },
        )
        width = len(self.log_columns)
        log = np.asarray(state.get("log", np.zeros((0, width))))
        if log.ndim != 2 or log.shape[1] != width or len(log) > q:
            raise ValueError(f"env state: log must be (<= {q}, {width})")
        num_clips = len(self.motions)
        for key in ("clip_ids", "queue_clips"):
            ids = np.asarray(state[key])
            if np.any((ids < 0) | (ids >= num_clips)):
                raise ValueError(f"env state: {key} out of range [0, {num_clips})")
        next_slot = int(state["queue_next"][0])
        if np.any(np.asarray(state["steps"]) < 0) or not 0 <= next_slot <= 10 * q:
            raise ValueError("env state: steps or queue position out of range")
        if self.randomizer is not None:  # checks its part, then sets the worlds' models
            self.randomizer.load_state_dict(state, q)
        if not ("physics" in state and self.backend.load_physics_snapshot(state["physics"])):
            self.backend.set_state(np.arange(n), unpack_state(np.asarray(state["sim_state"])))
        on = self._on
        f32, f64, long = torch.float32, torch.float64, torch.int64
        self.clip_ids = on(state["clip_ids"], long)
        self.start_times = on(state["start_times"], f64)
        self.steps = on(state["steps"], long)
        self.action_history = on(state["action_history"], f32)
        self._obs = on(state["obs"], f32)
        self.episode_return = on(state["episode_return"], f64)
        self.episode_length = on(state["episode_length"], long)
        self.episode_terms = on(state["episode_terms"], f64)
        self._queue_clips = on(state["queue_clips"], long)
        self._queue_starts = on(state["queue_starts"], f64)
        self._queue_next.fill_(next_slot)
        self._evaluations_seen = int(state["queue_next"][1])
        self._log.zero_()
        self._log[: len(log)] = on(log, f64)
        self._log_count.fill_(len(log))

    def close(self) -> None:
        self.backend.close()
