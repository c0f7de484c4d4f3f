"""The SB3 callback that turns PPO's loop into policy iterations with metrics, AMS
evaluations and checkpoints.

SB3 calls ``_on_rollout_start`` after every ``train()``; that is the iteration boundary, where
the model, the optimizer and the sampler are consistent. There the callback, in order:
evaluates the whole clip set every ``eval.interval`` iterations (and lets the sampler
reclassify: AMS), writes the iteration's metrics row, and checkpoints every
``checkpoint_every`` iterations. The last iteration is closed in ``_on_training_end``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from quadmimic.agents.config import TrainConfig
from quadmimic.agents.ppo import adapt_learning_rate
from quadmimic.agents.run_dir import MetricsTable

TRAIN_KEYS = (
    "train/loss",
    "train/policy_gradient_loss",
    "train/value_loss",
    "train/entropy_loss",
    "train/approx_kl",
    "train/clip_fraction",
    "train/explained_variance",
    "train/std",
    "train/learning_rate",
)
EVAL_KEYS = ("eval/clips", "eval/survived", "eval/tracked", "eval/com_error", "eval/seconds")


def metric_columns(
    reward_terms: tuple[str, ...],
    sampler_keys: tuple[str, ...],
    randomization_keys: tuple[str, ...] = (),
) -> list[str]:
    """The columns of ``metrics.csv``; ``randomization_keys`` (``randomization/<name>``, the
    mean draw of the iteration's ended episodes) only where randomisation is on, so the
    tables of every other run keep their columns."""
    return [
        "iteration",
        "timesteps",
        "wall_s",
        "train/steps_per_s",
        "train/rollout_s",
        "train/update_s",
        "train/learner_share",
        "train/reward_mean",
        "train/episode_reward_mean",
        "train/episode_length_mean",
        "train/episodes",
        "train/failed_episodes",
        "train/failed_clips",
        *(f"reward/{t}" for t in reward_terms),
        *TRAIN_KEYS,
        *sampler_keys,
        *EVAL_KEYS,
        *randomization_keys,
    ]


class IterationCallback(BaseCallback):
    def __init__(
        self,
        config: TrainConfig,
        metrics: MetricsTable,
        sampler: Any,
        evaluate: Callable[[int], dict[str, float]],
        checkpoint: Callable[[int], None],
        start_iteration: int,
        wall_offset: float = 0.0,
        progress: Any = None,
        on_iteration: Callable[[int, dict[str, Any]], bool] | None = None,
        events: Any = None,
    ):
        super().__init__()
        self.config = config
        self.metrics = metrics
        self.sampler = sampler
        self.evaluate = evaluate
        self.checkpoint = checkpoint
        self.iteration = start_iteration
        self.wall_offset = wall_offset
        self.progress = progress
        self.on_iteration = on_iteration
        self.events = events  # an EventLog: each row again, as TensorBoard scalars
        self.began = time.perf_counter()
        self._rollout_start = self._rollout_end = None
        self._stop = False
        self._reset_rollout_stats()

    def _reset_rollout_stats(self) -> None:
        self.step_rewards: list[float] = []
        self.episodes: list[dict[str, float]] = []
        self.failed_clips: set[int] = set()

    # -- SB3 hooks -------------------------------------------------------------------------
    def _on_rollout_start(self) -> None:
        now = time.perf_counter()
        if self._rollout_end is not None:
            self._close_iteration(now)
        self._rollout_start = time.perf_counter()

    def _on_step(self) -> bool:
        if self.locals["rewards"] is None:  # the device learner reports per rollout
            return not self._stop
        self.step_rewards.append(float(np.mean(self.locals["rewards"])))
        for info in self.locals["infos"]:
            episode = info.get("episode")
            if episode is None:
                continue
            failed = not info.get("TimeLimit.truncated", False)
            self.episodes.append({**episode, "failed": failed})
            if failed:
                self.failed_clips.add(int(info["clip_id"]))
        return not self._stop

    def record_rollout(self, reward_mean: float, episodes: dict[str, np.ndarray]) -> None:
        """The device learner's rollout at once: its mean step reward and the episodes that
        ended in it (:data:`~quadmimic.envs.device_env.LOG_COLUMNS`), what ``_on_step``
        gathers from each step's infos on the CPU path."""
        self.step_rewards.append(reward_mean)
        failed = episodes["terminated"] > 0.5
        terms = [key for key in episodes if key.startswith(("reward/", "randomization/"))]
        for i in range(len(failed)):
            episode = {"r": float(episodes["return"][i]), "l": int(episodes["length"][i])}
            episode.update({key: float(episodes[key][i]) for key in terms})
            self.episodes.append({**episode, "failed": bool(failed[i])})
        self.failed_clips.update(episodes["clip_id"][failed].astype(int).tolist())

    def _on_rollout_end(self) -> None:
        self._rollout_end = time.perf_counter()

    def _on_training_end(self) -> None:
        if self._rollout_end is not None and self._rollout_end > self._rollout_start:
            self._close_iteration(time.perf_counter())
            self._rollout_end = None
        if self.progress is not None:
            self.progress.close()

    # -- one iteration ---------------------------------------------------------------------
    def _close_iteration(self, update_end: float) -> None:
        self.iteration += 1
        rollout_s = self._rollout_end - self._rollout_start
        update_s = update_end - self._rollout_end
        row: dict[str, Any] = {
            "iteration": self.iteration,
            "timesteps": int(self.model.num_timesteps),
            "train/rollout_s": rollout_s,
            "train/update_s": update_s,
            "train/steps_per_s": self.config.steps_per_iteration / (rollout_s + update_s),
            "train/learner_share": update_s / (rollout_s + update_s),
            "train/reward_mean": float(np.mean(self.step_rewards)) if self.step_rewards else None,
            "train/episodes": len(self.episodes),
            "train/failed_episodes": sum(1 for e in self.episodes if e["failed"]),
            "train/failed_clips": len(self.failed_clips),
        }
        if self.episodes:
            row["train/episode_reward_mean"] = float(np.mean([e["r"] for e in self.episodes]))
            row["train/episode_length_mean"] = float(np.mean([e["l"] for e in self.episodes]))
            for key in self.episodes[0]:
                if key.startswith(("reward/", "randomization/")):
                    row[key] = float(np.mean([e[key] for e in self.episodes]))
        logged = self.model.logger.name_to_value
        row.update({k: float(logged[k]) for k in TRAIN_KEYS if k in logged})
        used_rate = adapt_learning_rate(self.model, logged)
        if used_rate is not None:
            row["train/learning_rate"] = used_rate  # the rate this update used
        if self.iteration % self.config.eval.interval == 0:
            eval_start = time.perf_counter()
            row.update(self.evaluate(self.iteration))
            row["eval/seconds"] = time.perf_counter() - eval_start
        row.update(self.sampler.stats())
        row["wall_s"] = self.wall_offset + time.perf_counter() - self.began
        self.metrics.append(row)
        if self.events is not None:
            self.events.write(row)
        self._stop = self.on_iteration is not None and bool(self.on_iteration(self.iteration, row))
        if (
            self._stop
            or self.iteration % self.config.checkpoint_every == 0
            or self.iteration >= self.config.iterations
        ):
            self.checkpoint(self.iteration)
            if self.events is not None:
                self.events.flush()  # a kill after this keeps every row the checkpoint has
        self._reset_rollout_stats()
        if self.progress is not None:
            self.progress.update(
                self.iteration,
                f"reward {row.get('train/episode_reward_mean') or 0:.1f}  "
                f"{row['train/steps_per_s']:.0f} steps/s",
            )
