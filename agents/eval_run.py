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
from quadmimic.agents.eval_store import (
    EvalRunResult,
    clips_to_record,
    conditions_meta,
    evaluate_policy,
    store_evaluation,
)
from quadmimic.agents.run_dir import FINAL_TAG, RunDirectory, disturbance_suffix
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
    push: float = 0.0,
    latency_ms: float = 0.0,
    loaded: dict | None = None,
    precision: str = "float32",
) -> EvalRunResult:
    """Evaluate a checkpoint and store the tables under ``tag``; ``push`` (m/s) and
    ``latency_ms`` evaluate under fixed disturbances (:func:`~quadmimic.agents.evaluate.
    disturbances`; 0: none). ``precision``: what the policy computes in (``"float64"``: as
    an export made with ``--precision float64`` does, bit for bit). ``loaded``: a dict the
    caller keeps across evaluations of one run, so a grid of them loads each checkpoint,
    policy and clip set once."""
    loaded = {} if loaded is None else loaded
    config = run.load_config()
    key = ("checkpoint", checkpoint, precision)
    if key not in loaded:
        ckpt = load_checkpoint(run, checkpoint)
        loaded[key] = (ckpt, load_policy(ckpt, precision))
    ckpt, policy = loaded[key]
    clips = clips or config.clips
    backend = backend or config.backend
    if ("clips", clips) not in loaded:
        loaded[("clips", clips)] = MotionLibrary.from_clip_set(clips)
    motions = loaded[("clips", clips)]
    record_ids = clips_to_record(motions, clips, record, record_first)
    if tag is None:
        mu = config.task.sim.friction if friction is None else friction
        tag = f"{Path(clips).name}-{backend}-mu{mu:g}-iter{ckpt.iteration}"
        tag += disturbance_suffix(push, latency_ms, precision)
    result = evaluate_policy(
        policy, config, motions, backend, friction, record_ids, push, latency_ms
    )
    meta = {
        "checkpoint": ckpt.iteration,
        "clips": clips,
        "backend": backend,
        "friction": config.task.sim.friction if friction is None else friction,
        **conditions_meta(push, latency_ms, precision),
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
