"""Evaluation: every clip from t = 0 to its end with the deterministic policy.

Per clip: ``survived`` (reached the end without early termination: the paper's success), the
time the episode ended, mean and max CoM error, mean orientation error (geodesic angle), mean
feet error, mean reward, and ``tracked`` (survived and all mean errors under the
:class:`EvalConfig` thresholds). Clips are stepped together in batches of ``max_envs``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from quadmimic.agents.config import EvalConfig
from quadmimic.envs.batched_env import BatchedImitationEnv
from quadmimic.envs.config import TaskConfig, override, require
from quadmimic.envs.motion_library import MotionLibrary
from quadmimic.envs.randomization import RandomizationConfig

Policy = Callable[[np.ndarray], np.ndarray]

PER_CLIP_COLUMNS = [
    "clip_id",
    "clip",
    "motion_type",
    "duration_s",
    "survived",
    "tracked",
    "end_time_s",
    "com_error_mean",
    "com_error_max",
    "orientation_error_mean",
    "feet_error_mean",
    "reward_mean",
]


@dataclass
class Rollout:
    """One evaluated episode, step by step, for recordings and plots."""

    clip_id: int
    time: list[float] = field(default_factory=list)
    base_pos: list[np.ndarray] = field(default_factory=list)
    base_quat: list[np.ndarray] = field(default_factory=list)
    joint_pos: list[np.ndarray] = field(default_factory=list)
    foot_contact: list[np.ndarray] = field(default_factory=list)
    reward_terms: dict[str, list[float]] = field(default_factory=dict)
    errors: dict[str, list[float]] = field(default_factory=dict)
    terminated: bool = False

    def arrays(self) -> dict[str, np.ndarray]:
        out = {
            "time": np.asarray(self.time),
            "base_pos": np.asarray(self.base_pos),
            "base_quat": np.asarray(self.base_quat),
            "joint_pos": np.asarray(self.joint_pos),
            "foot_contact": np.asarray(self.foot_contact),
        }
        out.update({f"reward/{k}": np.asarray(v) for k, v in self.reward_terms.items()})
        out.update({f"error/{k}": np.asarray(v) for k, v in self.errors.items()})
        return out


@dataclass
class EvaluationResult:
    per_clip: pd.DataFrame
    rollouts: dict[int, Rollout]
    diverged: list[int] = field(default_factory=list)
    """Clip ids whose simulation diverged (NaN, Inf or runaway states): failed, their errors
    NaN (a diverged world's errors mean nothing), counted in the summary."""

    @property
    def survived(self) -> np.ndarray:
        return self.per_clip["survived"].to_numpy(bool)

    @property
    def tracked(self) -> np.ndarray:
        return self.per_clip["tracked"].to_numpy(bool)

    def summary(self) -> dict[str, float]:
        df = self.per_clip
        return {
            "eval/clips": len(df),
            "eval/survived": int(df["survived"].sum()),
            "eval/tracked": int(df["tracked"].sum()),
            "eval/com_error": float(df["com_error_mean"].mean()),
            # Only when some did: a summary of a run that never diverged stays as it was.
            **({"eval/diverged": len(self.diverged)} if self.diverged else {}),
        }


def disturbances(
    push: float = 0.0, latency_ms: float = 0.0, push_interval_s: float = 2.0
) -> RandomizationConfig:
    """Fixed disturbances to evaluate at: pushes of ``push`` m/s (directions and times drawn
    from the evaluator's seeded generator, the same on every backend) every ~``push_interval_s``
    and an action latency of ``latency_ms``; zero is off (no draws at all)."""
    require(
        push >= 0 and latency_ms >= 0,
        f"push ({push}) and latency ({latency_ms} ms) must be >= 0",
    )
    return RandomizationConfig(
        push_velocity_range=(push, push) if push > 0 else None,
        push_interval_s=push_interval_s,
        latency_ms_range=(latency_ms, latency_ms) if latency_ms > 0 else None,
    )


def evaluation_task(
    task: TaskConfig,
    motions: MotionLibrary,
    friction: float | None,
    randomization: RandomizationConfig | None = None,
) -> TaskConfig:
    """The task for evaluation: start at t = 0, run to the end of the longest clip.

    Only the paper's contact rule ends an evaluated episode, whatever the recipe trained
    with, so ``survived`` and ``tracked`` mean the same for every recipe. Evaluation is at
    the nominal robot whatever the training randomised, plus ``randomization`` if given (e.g.
    :func:`disturbances`).
    """
    changes = {
        "reference_state_init": False,
        "early_termination": True,
        "termination.com_error": None,
        "termination.orientation_error": None,
        "termination.feet_error": None,
        "episode_length_s": float(motions.duration.max()) + task.sim.control_dt,
    }
    if friction is not None:
        changes["sim.friction"] = friction
    task = dataclasses.replace(task, randomization=randomization or RandomizationConfig())
    return override(task, changes)


class ClipEvaluator:
    """Evaluates policies on a clip set; keeps its env between calls (AMS evaluates often)."""

    def __init__(
        self,
        motions: MotionLibrary,
        task: TaskConfig,
        config: EvalConfig | None = None,
        backend: str = "mujoco",
        friction: float | None = None,
        randomization: RandomizationConfig | None = None,
    ):
        self.motions = motions
        self.config = config = config or EvalConfig()
        self.task = evaluation_task(task, motions, friction, randomization)
        self.num_envs = min(len(motions), config.max_envs)
        self._backend = backend
        self.env = self._new_env()
        self._used = False

    def _new_env(self) -> BatchedImitationEnv:
        return BatchedImitationEnv(
            self.task, self.motions, self.num_envs, backend=self._backend, seed=0
        )

    def run(
        self,
        policy: Policy,
        clip_ids: Sequence[int] | None = None,
        record: Sequence[int] = (),
    ) -> EvaluationResult:
        """Evaluate ``policy`` on ``clip_ids`` (all clips by default)."""
        ids = np.arange(len(self.motions)) if clip_ids is None else np.asarray(clip_ids, int)
        if self._used and getattr(self.env.backend, "hidden_state", False):
            # Resetting the robots would leave the engine's contact warm starts of the last
            # evaluation behind, and a result would depend on what ran before it (a resumed
            # run's evaluator has run less): a new world instead.
            self.env.close()
            self.env = self._new_env()
        self._used = True
        if self.task.randomization.enabled:
            # Every evaluation draws the same pushes, however many ran before it.
            self.env.rng = np.random.default_rng(0)
        rows, rollouts, diverged = [], {}, []
        for start in range(0, len(ids), self.num_envs):
            wave = ids[start : start + self.num_envs]
            wave_rows, wave_rollouts, wave_diverged = self._run_wave(policy, wave, set(record))
            rows += wave_rows
            rollouts.update(wave_rollouts)
            diverged += wave_diverged
        per_clip = pd.DataFrame(rows, columns=PER_CLIP_COLUMNS)
        return EvaluationResult(per_clip, rollouts, diverged)

    def _run_wave(self, policy: Policy, wave: np.ndarray, record: set[int]):
        n, env, motions = len(wave), self.env, self.motions
        # Unused envs repeat the wave's first clip; their results are dropped.
        clips = np.concatenate([wave, np.full(self.num_envs - n, wave[0])])
        obs = env.reset(clip_ids=clips, start_times=np.zeros(self.num_envs))
        alive = np.zeros(self.num_envs, bool)
        alive[:n] = True
        terminated = np.zeros(self.num_envs, bool)
        end_time = np.zeros(self.num_envs)
        steps = np.zeros(self.num_envs)
        sums = {k: np.zeros(self.num_envs) for k in ("com", "orientation", "feet", "reward")}
        com_max = np.zeros(self.num_envs)
        diverged = np.zeros(self.num_envs, bool)
        rollouts = {int(c): Rollout(int(c)) for i, c in enumerate(wave) if int(c) in record}
        slot_of = {int(c): i for i, c in enumerate(wave) if int(c) in rollouts}
        while alive.any():
            result = env.step(policy(obs))
            obs = result.obs
            info = result.info
            for name in ("com", "orientation", "feet"):
                sums[name] += np.where(alive, info[f"{name}_error"], 0.0)
            sums["reward"] += np.where(alive, result.reward, 0.0)
            com_max = np.where(alive, np.maximum(com_max, info["com_error"]), com_max)
            steps += alive
            if rollouts:
                self._record(rollouts, slot_of, alive, result)
            diverged |= alive & info["diverged"]
            failed = result.terminated | info["diverged"]
            ended = alive & (failed | result.truncated)
            terminated |= ended & failed
            end_time[ended] = info["time"][ended]
            alive &= ~ended
        rows = []
        for i, clip in enumerate(wave):
            count = max(steps[i], 1.0)
            means = {k: sums[k][i] / count for k in sums}
            if diverged[i]:
                means = dict.fromkeys(means, math.nan)
                com_max[i] = math.nan
            survived = not terminated[i]
            cfg = self.config
            tracked = (
                survived
                and means["com"] < cfg.com_threshold
                and means["orientation"] < cfg.orientation_threshold
                and means["feet"] < cfg.feet_threshold
            )
            rows.append(
                [
                    int(clip),
                    motions.names[clip],
                    motions.motion_types[clip],
                    float(motions.duration[clip]),
                    bool(survived),
                    bool(tracked),
                    float(end_time[i]),
                    means["com"],
                    float(com_max[i]),
                    means["orientation"],
                    means["feet"],
                    means["reward"],
                ]
            )
            if int(clip) in rollouts:
                rollouts[int(clip)].terminated = bool(terminated[i])
        return rows, rollouts, [int(c) for i, c in enumerate(wave) if diverged[i]]

    def _record(self, rollouts, slot_of, alive, result) -> None:
        state = self.env.backend.get_state()
        for clip, slot in slot_of.items():
            if not alive[slot]:
                continue
            r = rollouts[clip]
            r.time.append(float(result.info["time"][slot]))
            r.base_pos.append(state.base_pos[slot].copy())
            r.base_quat.append(state.base_quat[slot].copy())
            r.joint_pos.append(state.joint_pos[slot].copy())
            r.foot_contact.append(result.info["foot_contact"][slot].copy())
            for name, value in result.reward_terms.items():
                r.reward_terms.setdefault(name, []).append(float(value[slot]))
            for name in ("com", "orientation", "feet"):
                r.errors.setdefault(name, []).append(float(result.info[f"{name}_error"][slot]))

    def close(self) -> None:
        self.env.close()


def summarize_by_type(per_clip: pd.DataFrame) -> pd.DataFrame:
    """Per motion type (and ``all``): clips, survived, tracked, rates and mean errors."""

    def block(df: pd.DataFrame) -> dict[str, float]:
        return {
            "clips": len(df),
            "survived": int(df["survived"].sum()),
            "tracked": int(df["tracked"].sum()),
            "survived_rate": float(df["survived"].mean()),
            "tracked_rate": float(df["tracked"].mean()),
            "com_error_mean": float(df["com_error_mean"].mean()),
            "orientation_error_mean": float(df["orientation_error_mean"].mean()),
            "feet_error_mean": float(df["feet_error_mean"].mean()),
        }

    rows = {t: block(g) for t, g in per_clip.groupby("motion_type", sort=True)}
    rows["all"] = block(per_clip)
    out = pd.DataFrame.from_dict(rows, orient="index")
    out.index.name = "motion_type"
    return out


__all__ = [
    "ClipEvaluator",
    "EvaluationResult",
    "Rollout",
    "disturbances",
    "evaluation_task",
    "summarize_by_type",
]
