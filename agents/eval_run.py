"""``bench eval``: evaluate a run's checkpoint on any clip set, friction and backend.

Results go to ``RUN/eval/<tag>.csv`` (per clip) and ``<tag>_by_type.csv``; recordings of the
chosen clips to ``RUN/recordings/<tag>/<clip>.rrd`` with the rollout's arrays beside them
(``<clip>.npz``: time, base pose, joints, contacts, reward terms, errors). A policy trained
on one backend is evaluated on another by passing ``backend`` (the task, and so the
observation, is the same).
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from quadmimic.agents.checkpoint import load_checkpoint, load_policy
from quadmimic.agents.clipsets import load_clips
from quadmimic.agents.evaluate import ClipEvaluator, summarize_by_type
from quadmimic.agents.run_dir import RunDirectory, RunError, write_atomic


@dataclass
class EvalRunResult:
    tag: str
    per_clip: pd.DataFrame
    by_type: pd.DataFrame
    recordings: list[Path]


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
    motions = load_clips(clips)
    names = list(motions.names)
    record_ids = [_clip_index(motions, clips, item) for item in record]
    record_ids += [i for i in range(min(record_first, len(motions))) if i not in record_ids]
    if tag is None:
        mu = config.task.sim.friction if friction is None else friction
        tag = f"{Path(clips).name}-{backend}-mu{mu:g}-iter{ckpt.iteration}"

    evaluator = ClipEvaluator(motions, config.task, config.eval, backend=backend, friction=friction)
    try:
        result = evaluator.run(load_policy(ckpt), record=record_ids)
    finally:
        evaluator.close()
    by_type = summarize_by_type(result.per_clip)
    write_atomic(run.eval_dir / f"{tag}.csv", result.per_clip.to_csv(index=False))
    write_atomic(run.eval_dir / f"{tag}_by_type.csv", by_type.to_csv())
    meta = {
        "tag": tag,
        "checkpoint": ckpt.iteration,
        "clips": clips,
        "backend": backend,
        "friction": config.task.sim.friction if friction is None else friction,
        **{k: v for k, v in result.summary().items()},
    }
    write_atomic(run.eval_dir / f"{tag}.json", json.dumps(meta, indent=2) + "\n")

    recordings = []
    if record_ids:
        from quadmimic.reports.rerun_rollout import write_rollout_recording

        for clip_id in record_ids:
            path = run.recordings / tag / f"{names[clip_id]}.rrd"
            rollout = result.rollouts[clip_id]
            write_rollout_recording(path, rollout, motions, clip_id)
            # The same rollout as arrays, for plots (reports read these, not the .rrd).
            buffer = io.BytesIO()
            np.savez(buffer, **{k.replace("/", "__"): v for k, v in rollout.arrays().items()})
            write_atomic(path.with_suffix(".npz"), buffer.getvalue())
            recordings.append(path)
    return EvalRunResult(tag, result.per_clip, by_type, recordings)


def _clip_index(motions, clips: str, item: str) -> int:
    """A clip by name, or the first clip of a motion type."""
    if item in motions.names:
        return motions.names.index(item)
    if item in motions.motion_types:
        return motions.motion_types.index(item)
    raise RunError(
        f"clip to record {item!r} is neither a clip name nor a motion type of {clips!r} "
        f"(have e.g. {list(motions.names[:5])})"
    )
