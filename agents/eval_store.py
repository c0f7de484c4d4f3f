"""Where an evaluation's results go: ``DIR/eval/<tag>.csv`` (per clip), ``<tag>_by_type.csv``,
``<tag>.json`` (the summary) and ``DIR/recordings/<tag>/<clip>.npz`` (the recorded rollouts),
for a run directory or an exported policy's folder alike. Nothing here imports torch."""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from quadmimic.agents.config import TrainConfig
from quadmimic.agents.evaluate import (
    ClipEvaluator,
    EvaluationResult,
    Policy,
    disturbances,
    summarize_by_type,
)
from quadmimic.agents.run_dir import RunDirectory, RunError
from quadmimic.assets.storage import write_atomic
from quadmimic.assets.stored import child_path, safe_name
from quadmimic.assets.validation import require_finite_range
from quadmimic.envs.motion_library import MotionLibrary


@dataclass
class EvalRunResult:
    tag: str
    per_clip: pd.DataFrame
    by_type: pd.DataFrame
    rollouts: list[Path]  # the stored rollout of every recorded clip (.npz)
    diverged: int = 0  # clips whose simulation diverged (failed, errors NaN)


def clips_to_record(
    motions: MotionLibrary, clips: str, record: tuple[str, ...] | list[str], first: int = 0
) -> list[int]:
    """Clip ids of the names or motion types in ``record`` (a type: its first clip), then the
    first ``first`` clips."""
    ids = [_clip_index(motions, clips, item) for item in record]
    return ids + [i for i in range(min(first, len(motions))) if i not in ids]


def check_conditions(push: float, latency_ms: float) -> None:
    """``push`` (m/s) and ``latency_ms`` are finite and >= 0: a negative one is refused, not
    evaluated (and stored) as the undisturbed 0; the upper bounds are the randomization's."""
    require_finite_range("--push", push, 0.0, 5.0, "m/s: a hard shove is ~1 m/s")
    require_finite_range("--latency-ms", latency_ms, 0.0, 200.0, "ms: 10 control steps at 50 Hz")


def conditions_meta(push: float, latency_ms: float, precision: str = "float32") -> dict:
    """The summary JSON's entries for the conditions
    :func:`~quadmimic.agents.run_dir.disturbance_suffix` names (none for an undisturbed
    float32 evaluation, whose JSON stays as it always was)."""
    disturbed = push > 0 or latency_ms > 0
    return {
        **({"push": push, "latency_ms": latency_ms} if disturbed else {}),
        **({"precision": precision} if precision != "float32" else {}),
    }


def evaluate_policy(
    policy: Policy,
    config: TrainConfig,
    motions: MotionLibrary,
    backend: str,
    friction: float | None,
    record_ids: list[int],
    push: float = 0.0,
    latency_ms: float = 0.0,
) -> EvaluationResult:
    """``policy`` on every clip of ``motions`` with ``config``'s task, under a fixed ``push``
    (m/s) and ``latency_ms`` when either is positive: a checkpoint and an exported file are
    evaluated by this one function."""
    check_conditions(push, latency_ms)
    disturbed = push > 0 or latency_ms > 0
    evaluator = ClipEvaluator(
        motions,
        config.task,
        config.eval,
        backend=backend,
        friction=friction,
        randomization=disturbances(push, latency_ms) if disturbed else None,
    )
    try:
        return evaluator.run(policy, record=record_ids)
    finally:
        evaluator.close()


def store_evaluation(
    out: RunDirectory,
    tag: str,
    result: EvaluationResult,
    meta: dict[str, Any],
    motions: MotionLibrary,
    record_ids: list[int],
) -> EvalRunResult:
    """Write ``result`` under ``out`` as ``tag`` (``meta`` heads the summary JSON).

    The tag and the recorded clips' names become file names: each must be one plain name
    (:func:`~quadmimic.assets.stored.safe_name`), so nothing is written outside ``out``.
    """
    safe_name(tag, "evaluation tag")
    folder = child_path(out.recordings, tag, "evaluation tag")
    paths = [
        child_path(folder, f"{motions.names[i]}.npz", "recorded clip name")
        for i in record_ids
    ]
    by_type = summarize_by_type(result.per_clip)
    write_atomic(out.eval_dir / f"{tag}.csv", result.per_clip.to_csv(index=False))
    write_atomic(out.eval_dir / f"{tag}_by_type.csv", by_type.to_csv())
    summary = {"tag": tag, **meta, **result.summary()}
    write_atomic(out.eval_path(tag), json.dumps(summary, indent=2) + "\n")
    rollouts = []
    for clip_id, path in zip(record_ids, paths, strict=True):
        arrays = result.rollouts[clip_id].arrays()
        buffer = io.BytesIO()
        np.savez(buffer, **{k.replace("/", "__"): v for k, v in arrays.items()})
        rollouts.append(write_atomic(path, buffer.getvalue()))
    return EvalRunResult(tag, result.per_clip, by_type, rollouts, len(result.diverged))


def _clip_index(motions: MotionLibrary, clips: str, item: str) -> int:
    """A clip by name, or the first clip of a motion type."""
    if item in motions.names:
        return motions.names.index(item)
    if item in motions.motion_types:
        return motions.motion_types.index(item)
    raise RunError(
        f"clip to record {item!r} is neither a clip name nor a motion type of {clips!r} "
        f"(have e.g. {list(motions.names[:5])})"
    )
