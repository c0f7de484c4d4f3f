"""Contact phases of the retargeting pipeline: runs, their cleaning, per-run statistics and
the stance locks (one point per contact run, blended across the swings in between)."""

from __future__ import annotations

import numpy as np


def runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Runs of equal values in a 1-D bool array: (starts, ends exclusive, values)."""
    change = np.flatnonzero(np.diff(mask.astype(np.int8))) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(mask)]])
    return starts, ends, mask[starts]


def clean_phases(mask: np.ndarray, min_frames: int) -> np.ndarray:
    """Flip interior runs shorter than ``min_frames``: gaps in contact first, then blips."""
    out = mask.copy()
    for value in (False, True):
        for leg in range(out.shape[1]):
            starts, ends, values = runs(out[:, leg])
            for s, e, v in zip(starts, ends, values, strict=True):
                interior = s > 0 and e < len(out)
                if v == value and e - s < min_frames and interior:
                    out[s:e, leg] = not value
    return out


def run_labels(contacts: np.ndarray) -> np.ndarray:
    """(T, 4) int: the index of each frame's contact run per leg, -1 in swing."""
    labels = np.full(contacts.shape, -1)
    for leg in range(contacts.shape[1]):
        starts, ends, values = runs(contacts[:, leg])
        for run, (s, e) in enumerate(zip(starts[values], ends[values], strict=True)):
            labels[s:e, leg] = run
    return labels


def run_mean(values: np.ndarray, labels: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Per-frame weighted mean over each frame's contact run; ``values`` (T, 4, D)."""
    out = np.zeros_like(values)
    for leg in range(labels.shape[1]):
        inside = labels[:, leg] >= 0
        if not inside.any():
            continue
        ids = labels[inside, leg]
        w = weights[inside, leg]
        total = np.bincount(ids, weights=w)
        for d in range(values.shape[2]):
            sums = np.bincount(ids, weights=w * values[inside, leg, d])
            out[inside, leg, d] = (sums / np.maximum(total, 1e-12))[ids]
    return out


def run_median(values: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Per-frame median over each frame's contact run; ``values`` (T, 4, D)."""
    out = np.zeros_like(values)
    for leg in range(labels.shape[1]):
        for run in range(labels[:, leg].max() + 1):
            rows = labels[:, leg] == run
            out[rows, leg] = np.median(values[rows, leg], axis=0)
    return out


def lock_stance(
    targets: np.ndarray, contacts: np.ndarray, locks: np.ndarray, radius: float
) -> np.ndarray:
    """Put contact frames at ``locks`` (xy, (T, 4, 2)) on the ground; the xy correction
    this makes is interpolated linearly across the swings in between (lift-off and touchdown
    blend into the source's swing)."""
    out = targets.copy()
    frames = np.arange(len(targets))
    for leg in range(targets.shape[1]):
        stance = np.flatnonzero(contacts[:, leg])
        if len(stance) == 0:
            continue
        delta = locks[stance, leg] - targets[stance, leg, :2]
        for axis in range(2):
            out[:, leg, axis] += np.interp(frames, stance, delta[:, axis])
    out[..., 2] = np.where(contacts, radius, out[..., 2])
    return out
