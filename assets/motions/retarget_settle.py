"""Held poses of a retargeted clip and how far they settle short (retargeting, step 3).

See :mod:`quadmimic.assets.motions.retarget` for the pipeline: a held pose (a dog standing)
must stay clear of the floor as the A1 settles on its PD servos
(:mod:`quadmimic.assets.motions.settle`); these helpers find the held frames and measure the
shortfall that the retargeter then removes by moving the feet and lifting the hip pairs.
"""

from __future__ import annotations

import numpy as np

from quadmimic.assets.motions.retarget_contacts import runs
from quadmimic.assets.motions.settle import pair_settled_clearance


def held_frames(
    hips: np.ndarray,
    contacts: np.ndarray,
    fps: float,
    speed: float,
    min_seconds: float = 0.25,
    min_feet: int = 4,
) -> np.ndarray:
    """(T,) bool: frames of a held pose: at least ``min_feet`` feet in contact and the hip
    centroid slower than ``speed`` horizontally (averaged over 0.1 s, as a replay finds
    standing segments), in runs of at least ``min_seconds`` (a gait's four-foot phases are
    not held). With ``min_feet`` 3 a foot stepping in place under a standing trunk stays in
    the held run: on three legs the servos let the trunk tip and sink further."""
    if speed <= 0:
        return np.zeros(len(hips), dtype=bool)
    centre = hips.mean(axis=1)[:, :2]
    moving = np.linalg.norm(np.gradient(centre, 1.0 / fps, axis=0), axis=1)
    width = max(1, round(0.1 * fps))
    slow = np.convolve(moving, np.ones(width) / width, mode="same") < speed
    held = slow & (contacts.sum(1) >= min_feet)
    starts, ends, values = runs(held)
    for s, e, v in zip(starts, ends, values, strict=True):
        if v and e - s < min_seconds * fps:
            held[s:e] = False
    return held


def runs_needing(held: np.ndarray, need: np.ndarray) -> np.ndarray:
    """(T,) bool: the frames of every run of ``held`` that has a frame in ``need``."""
    out = np.zeros(len(held), dtype=bool)
    starts, ends, values = runs(held)
    for s, e, v in zip(starts, ends, values, strict=True):
        if v and need[s:e].any():
            out[s:e] = True
    return out


def settle_deficit(
    pos: np.ndarray,
    quat: np.ndarray,
    joints: np.ndarray,
    held: np.ndarray,
    clearance: float,
    stride: int,
    step: float,
) -> np.ndarray:
    """(T, 2) m: how far each ``held`` frame's front / rear pair's geoms settle below
    ``clearance`` (every ``stride``-th held frame settles, ~20 ms each, linear in between;
    other frames 0), at most ``step``."""
    deficit = np.zeros((len(pos), 2))
    frames = np.flatnonzero(held)
    if len(frames) == 0:
        return deficit
    rows = np.unique(np.append(frames[::stride], frames[-1]))
    short = clearance - pair_settled_clearance(pos[rows], quat[rows], joints[rows])
    for k in range(2):
        deficit[frames, k] = np.interp(frames, rows, short[:, k])
    return np.minimum(deficit, step)
