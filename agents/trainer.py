"""Training, top to bottom: clips → sampler → env → PPO → learn with the iteration callback.

``train(config, run_dir)`` starts or continues a run; ``resume=True`` continues from the last
checkpoint that validates (after a kill at any moment) with the metrics table cut back to that
checkpoint (or rebuilt from its copy of the rows), so every iteration is recorded exactly once.
After the last iteration the final policy is evaluated on the training clips and the result
written to ``eval/``.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import torch
from stable_baselines3.common.logger import configure as configure_sb3_logger

from quadmimic.agents.callbacks import IterationCallback, metric_columns
from quadmimic.agents.checkpoint import restore_latest, save_checkpoint
from quadmimic.agents.config import TrainConfig, save_config
from quadmimic.agents.evaluate import ClipEvaluator
from quadmimic.agents.event_log import EVENTS_DIR, EventLog
from quadmimic.agents.ppo import (
    build_ppo,
    deterministic_policy,
    normalizer_of,
    on_device,
    wrap_env,
)
from quadmimic.agents.progress import Progress
from quadmimic.agents.run_dir import FINAL_TAG, FINISHED, MetricsTable, RunDirectory, RunError
from quadmimic.agents.vec_env import ImitationVecEnv
from quadmimic.assets.motions.quality import require_passing_clips
from quadmimic.assets.storage import write_atomic
from quadmimic.envs.motion_library import MotionLibrary
from quadmimic.envs.registry import make
from quadmimic.envs.sampling import make_sampler
from quadmimic.envs.task import REWARD_TERMS


@dataclass
class TrainResult:
    run: RunDirectory
    iterations: int
    stopped_early: bool
    metrics: pd.DataFrame


def build_training_env(config: TrainConfig, motions: MotionLibrary | None = None):
    """The clips, the sampler that picks them, the batched env and its SB3 view of a run
    (``motions``: the clips already loaded, else loaded from ``config.clips``); on the device
    path (:func:`~quadmimic.agents.ppo.on_device`) the device env and its view."""
    motions = motions if motions is not None else MotionLibrary.from_clip_set(config.clips)
    sampler = make_sampler(config.sampler, len(motions), motions.sampling_weights())
    if on_device(config):
        # The task on the device where the physics is, stepped by DevicePPO.
        from quadmimic.agents.device_vec_env import DeviceVecEnv
        from quadmimic.envs.device_env import DeviceImitationEnv

        batched = DeviceImitationEnv(
            config.task,
            motions,
            num_envs=config.num_envs,
            sampler=sampler,
            seed=config.seed,
            queue_size=config.steps_per_iteration,
        )
        return motions, sampler, batched, wrap_env(DeviceVecEnv(batched), config)
    batched = make(
        config.env,
        motions,
        num_envs=config.num_envs,
        backend=config.backend,
        config=config.task,
        sampler=sampler,
        seed=config.seed,
    )
    return motions, sampler, batched, wrap_env(ImitationVecEnv(batched), config)


def train(
    config: TrainConfig,
    run_dir: Path | str,
    resume: bool = False,
    progress: bool | None = None,
    on_iteration: Callable[[int, dict[str, Any]], bool] | None = None,
    final_evaluation: bool = True,
    allow_failing_clips: bool = False,
    wandb_project: str | None = None,
) -> TrainResult:
    """Train ``config`` in ``run_dir``; ``on_iteration(i, row)`` returning True stops early.

    Metric rows go to ``metrics.csv`` and, as TensorBoard scalars, to ``tensorboard/`` (and
    to the W&B project ``wandb_project`` if given; it is no part of the config or its hash).

    Clips that fail the quality check (:func:`~quadmimic.assets.motions.quality.check_clip`)
    raise :class:`~quadmimic.assets.motions.quality.ClipQualityError` before anything is
    written, unless ``allow_failing_clips``.
    """
    torch.set_num_threads(config.torch_threads)
    # Clips first: a refused clip set leaves no run directory behind.
    motions = MotionLibrary.from_clip_set(config.clips)
    if not allow_failing_clips:
        require_passing_clips(motions.clips, config.clips)
    run = RunDirectory(run_dir)
    if resume:
        if not run.exists():
            raise RunError(f"nothing to resume at {run.path}")
        stored = run.load_config()
        if stored != config:
            raise RunError(f"{run.path} was started with another config; resume it as it is")
    else:
        if run.exists() and run.latest_checkpoint() is not None:
            raise RunError(f"{run.path} already has checkpoints; pass resume=True (--resume)")
        run.initialise(config)

    # The clips, the sampler that picks them, and the batched env on the chosen backend.
    motions, sampler, batched, venv = build_training_env(config, motions)
    evaluator = ClipEvaluator(motions, config.task, config.eval, backend=config.backend)

    randomizer = getattr(batched, "randomizer", None)  # the device env's: None if off
    drawn = tuple(randomizer.episode_values()) if randomizer is not None else ()
    columns = metric_columns(REWARD_TERMS, tuple(sampler.stats()), drawn)
    metrics = MetricsTable(run.metrics_path, columns)
    start_iteration, wall_offset = 0, 0.0
    checkpoint = None
    if resume and run.latest_checkpoint() is not None:
        restored = restore_latest(run, config, venv, sampler, batched)
        if restored is not None:
            model, checkpoint = restored
    if checkpoint is not None:
        start_iteration = checkpoint.iteration
        repaired = metrics.resume_at(start_iteration, checkpoint.metrics)
        if repaired:
            print(f"warning: {repaired}", file=sys.stderr, flush=True)
        previous = pd.read_csv(run.metrics_path)
        wall_offset = float(previous["wall_s"].iloc[-1]) if len(previous) else 0.0
    else:
        model = build_ppo(config, venv)
        metrics.ensure()
        metrics.truncate_after(0)
    # Without a logger of its own, SB3 makes an empty SB3-<date> folder in the system temp
    # directory on every learn(); ours lives in the run and writes no files (log_interval is
    # None; the callback reads its values and our EventLog writes them).
    model.set_logger(configure_sb3_logger(str(run.path / EVENTS_DIR), []))
    events = EventLog(
        run.path,
        resume_step=start_iteration * config.steps_per_iteration if checkpoint else None,
        wandb_project=wandb_project,
        wandb_config=json.loads(save_config(config)) if wandb_project else None,
    )
    normalizer = normalizer_of(venv)

    def policy():
        if normalizer is None:
            return deterministic_policy(model, None, None)
        rms = normalizer.obs_rms
        return deterministic_policy(model, rms.mean.astype("float32"), rms.var)

    def evaluate(iteration: int) -> dict[str, float]:
        result = evaluator.run(policy())
        successful = result.tracked if config.sampler.success == "tracked" else result.survived
        sampler.update_from_evaluation(successful, iteration)
        # Each clip's history: one per-clip table per evaluation (rewritten if re-reached).
        write_atomic(
            run.eval_dir / "training" / f"iter_{iteration:06d}.csv",
            result.per_clip.to_csv(index=False),
        )
        return result.summary()

    def checkpoint_at(iteration: int) -> None:
        save_checkpoint(
            run, iteration, model, normalizer, sampler, batched.rng, batched, metrics.text()
        )
        run.set_status(state="running", iteration=iteration, checkpoint=iteration)

    bar = Progress(config.iterations, start_iteration, enabled=progress)
    callback = IterationCallback(
        config,
        metrics,
        sampler,
        evaluate,
        checkpoint_at,
        start_iteration,
        wall_offset,
        bar,
        on_iteration,
        events,
    )
    remaining = config.total_steps - start_iteration * config.steps_per_iteration
    began = time.perf_counter()
    try:
        if remaining > 0:
            model.learn(
                remaining,
                callback=callback,
                reset_num_timesteps=checkpoint is None,
                log_interval=None,
            )
    finally:
        events.close()
        evaluator.close()
        venv.close()
    stopped_early = callback.iteration < config.iterations
    run.set_status(
        state="stopped" if stopped_early else FINISHED,
        iteration=callback.iteration,
        checkpoint=run.latest_checkpoint(),
        train_seconds=time.perf_counter() - began,
    )
    if final_evaluation and not stopped_early:
        from quadmimic.agents.eval_run import evaluate_run

        evaluate_run(run, tag=FINAL_TAG, record=config.record_clips)
    return TrainResult(run, callback.iteration, stopped_early, pd.read_csv(run.metrics_path))


def train_to_finish(
    config: TrainConfig,
    run_dir: Path | str,
    progress: bool | None = False,
    on_iteration: Callable[[int, dict[str, Any]], bool] | None = None,
    allow_failing_clips: bool = False,
) -> bool:
    """Train ``config`` in ``run_dir`` unless that run finished already: a new run starts, a
    partial one resumes from its last checkpoint. Returns whether it trained.

    Grids and sweeps share runs (equal configs, one directory): call this holding
    :meth:`RunDirectory.lock`.
    """
    run = RunDirectory(run_dir)
    if run.is_finished():
        if run.final_eval() is None:
            # Killed between the last checkpoint and the final evaluation: finish that part.
            from quadmimic.agents.eval_run import evaluate_run

            evaluate_run(run, tag=FINAL_TAG, record=config.record_clips)
        return False
    train(
        config,
        run.path,
        resume=run.exists(),
        progress=progress,
        on_iteration=on_iteration,
        allow_failing_clips=allow_failing_clips,
    )
    return True
