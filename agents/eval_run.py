"""``bench eval``: evaluate a run's checkpoint on any clip set, friction and backend.

Results go to ``RUN/eval/<tag>.csv`` (per clip), ``<tag>_by_type.csv`` and ``<tag>.json``
(the summary); the rollouts of the chosen clips to ``RUN/recordings/<tag>/<clip>.npz`` (time,
base pose, joints, contacts, reward terms, errors). This writes data only: the Rerun
recordings (``<clip>.rrd``) are made from these files by :mod:`quadmimic.reports.recordings`.
A policy trained on one backend is evaluated on another by passing ``backend`` (the task,
and so the observation, is the same).
"""

from __future__ import annotations

from pathlib import Path

from quadmimic.agents.checkpoint import load_checkpoint, load_policy
from quadmimic.agents.eval_store import EvalRunResult, clips_to_record, store_evaluation
from quadmimic.agents.evaluate import ClipEvaluator
from quadmimic.agents.run_dir import FINAL_TAG, RunDirectory
from quadmimic.envs.motion_library import MotionLibrary

__all__ = ["EvalRunResult", "evaluate_run", "final_evaluation"]


def evaluate_run(
    run: RunDirectory,
    checkpoint: int | None = None,
    clips: str | None = None,
    friction: float | None = None,
    backend: str | None = None,
    record: tuple[str, ...] | list[str] = (),  # clip names or motion types (first clip)
    tag: str | None = None,
    record_first: int = 0,
) -> EvalRunResult:
    config = run.load_config()
    ckpt = load_checkpoint(run, checkpoint)
    clips = clips or config.clips
    backend = backend or config.backend
    motions = MotionLibrary.from_clip_set(clips)
    record_ids = clips_to_record(motions, clips, record, record_first)
    if tag is None:
        mu = config.task.sim.friction if friction is None else friction
        tag = f"{Path(clips).name}-{backend}-mu{mu:g}-iter{ckpt.iteration}"

    evaluator = ClipEvaluator(motions, config.task, config.eval, backend=backend, friction=friction)
    try:
        result = evaluator.run(load_policy(ckpt), record=record_ids)
    finally:
        evaluator.close()
    meta = {
        "checkpoint": ckpt.iteration,
        "clips": clips,
        "backend": backend,
        "friction": config.task.sim.friction if friction is None else friction,
    }
    return store_evaluation(run, tag, result, meta, motions, record_ids)


def final_evaluation(run: RunDirectory) -> dict:
    """The summary of the run's final evaluation; evaluated now if the run finished without
    one (killed after its last checkpoint, before the evaluation was written)."""
    final = run.final_eval()
    if final is None:
        evaluate_run(run, tag=FINAL_TAG)
        final = run.final_eval()
    return final
