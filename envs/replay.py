"""Reference replay: hold a clip's own joint angles as PD targets and see what touches.

A window starts on the reference state at a clip time and holds the reference's joint angles
(the action-prior env with zero actions) for some seconds, with early termination off. It is
clean when the paper's contact rule saw nothing but feet on the floor. A clip a perfect
tracker cannot even stand through (a calf that the PD sag puts on the floor) fails here
within a few control steps; :mod:`quadmimic.assets.motions.feasibility` predicts the same
from the geometry alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from quadmimic.envs.motion_library import MotionLibrary

STANDING_SPEED = 0.05
"""m/s: a reference whose root moves slower than this (horizontally) stands."""


@dataclass(frozen=True)
class ReplayWindow:
    """One replay: clip ``clip_id`` from ``start`` s for ``seconds``."""

    clip_id: int
    start: float
    seconds: float


@dataclass(frozen=True)
class ReplayResult:
    """What one window gave: the clip time of the first forbidden contact (None: none) and
    whether the simulation diverged."""

    window: ReplayWindow
    clip: str
    contact_time: float | None
    diverged: bool

    @property
    def clean(self) -> bool:
        return self.contact_time is None and not self.diverged


def standing_windows(
    motions: MotionLibrary, seconds: float = 2.0, min_seconds: float = 0.25
) -> list[ReplayWindow]:
    """A window at the start of every standing segment of every clip: runs of frames whose
    root speed (horizontal, averaged over 0.1 s) is under :data:`STANDING_SPEED`, lasting at
    least ``min_seconds``; each replays ``seconds``, or to the clip's end if that is sooner."""
    windows = []
    for clip_id, clip in enumerate(motions.clips):
        if clip.num_frames < 2:
            continue
        speed = np.linalg.norm(np.diff(clip.root_pos[:, :2], axis=0), axis=1) * clip.fps
        width = max(1, round(0.1 * clip.fps))
        speed = np.convolve(speed, np.ones(width) / width, mode="same")
        still = np.concatenate([speed < STANDING_SPEED, [False]])
        edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(int)])))
        for begin, end in zip(edges[::2], edges[1::2], strict=True):
            if (end - begin) / clip.fps >= min_seconds:
                start = begin / clip.fps
                length = min(seconds, clip.duration - start)
                if length > 0:
                    windows.append(ReplayWindow(clip_id, start, length))
    return windows


def replay(
    motions: MotionLibrary, windows: Sequence[ReplayWindow], backend: str = "mujoco"
) -> list[ReplayResult]:
    """Every window at once, one env each; the first forbidden contact of each."""
    from quadmimic.envs.registry import make

    if not windows:
        return []
    env = make(
        "a1_imitation_action_prior",
        motions,
        len(windows),
        backend=backend,
        seed=0,
        overrides={"early_termination": False},
    )
    try:
        clip_ids = np.array([w.clip_id for w in windows])
        starts = np.array([w.start for w in windows])
        steps = np.array([round(w.seconds / env.control_dt) for w in windows])
        env.reset(clip_ids=clip_ids, start_times=starts)
        contact = np.full(len(windows), -1)
        diverged = np.zeros(len(windows), dtype=bool)
        zeros = np.zeros((len(windows), 12))
        for k in range(int(steps.max())):
            result = env.step(zeros)
            live = (k < steps) & (contact < 0) & ~diverged
            contact[live & result.info["bad_contact"]] = k + 1
            diverged |= live & result.info["diverged"]
    finally:
        env.close()
    return [
        ReplayResult(
            w,
            motions.names[w.clip_id],
            None if contact[i] < 0 else round(w.start + contact[i] * env.control_dt, 4),
            bool(diverged[i]),
        )
        for i, w in enumerate(windows)
    ]
