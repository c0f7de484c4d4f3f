"""Leg separation of retargeted foot targets: the A1's legs cannot cross as a dog's do.

A turning dog plants a fore paw under the other side of its chest and swings the other fore
leg around it; a galloping one puts a hind paw where its fore paw just was. Mapped onto the
A1 (hips 9.4 cm apart, calves 1.6 cm thick), those legs pass through each other: the
self-collision the quality check reports. The targets are separated before the fit:

- **across**: the left foot of a pair (front or rear) at least ``across`` m to the left of
  the right foot, sideways in the heading frame;
- **along**: a front foot and the rear foot of its side at least ``along`` m apart
  horizontally.

Only a swing foot moves (a stance foot would slip), sideways, by what is missing: outward
across a pair (when both swing they share it); along a side the rear foot (it is the one
that lands into the other), away from the front one; when both stand, nothing moves. The
shift is a smooth curve over time at least the shortfall
(:func:`~quadmimic.assets.motions.retarget_filters.cover`), so a swing bends around the
other leg, faded in after lift-off and out before touchdown over ``ramp_seconds``: contact
frames, and so every stance lock, are left as they are.
"""

from __future__ import annotations

import numpy as np

from quadmimic.assets.motions.retarget_contacts import runs
from quadmimic.assets.motions.retarget_filters import cover

PAIRS_ACROSS = ((0, 1), (2, 3))
"""(right, left) legs of the front and rear pairs (FR, FL, RR, RL order)."""
PAIRS_ALONG = ((0, 2), (1, 3))
"""(front, rear) legs of the right and left sides."""
OUTWARD = np.array([-1.0, 1.0, -1.0, 1.0])
"""Each leg's outward side along the heading frame's left axis."""


def _swing_weight(swing: np.ndarray, ramp: int) -> np.ndarray:
    """(T, 4) in [0, 1]: 0 on contact frames, rising by a smoothstep over ``ramp`` frames
    into each swing and falling likewise out of it (a contact run's lock stays where it is)."""
    frames = len(swing)
    out = np.zeros(swing.shape)
    for leg in range(swing.shape[1]):
        starts, ends, values = runs(swing[:, leg])
        for s, e, v in zip(starts, ends, values, strict=True):
            if not v:
                continue
            k = np.arange(s, e)
            into = (k - s + 1) / (ramp + 1) if s > 0 else np.ones(e - s)
            out_of = (e - k) / (ramp + 1) if e < frames else np.ones(e - s)
            t = np.clip(np.minimum(into, out_of), 0.0, 1.0)
            out[s:e, leg] = t * t * (3.0 - 2.0 * t)
    return out


def separate_feet(
    raw: np.ndarray,
    contacts: np.ndarray,
    pos: np.ndarray,
    side: np.ndarray,
    fps: float,
    across: float,
    along: float,
    ramp_seconds: float = 0.03,
) -> tuple[np.ndarray, np.ndarray]:
    """``raw`` foot targets (T, 4, 3) with swing feet moved outward where legs would cross
    (module docstring); and the sideways shift applied (T, 4) m (0 where none)."""
    lateral = np.einsum("tlj,tj->tl", raw[..., :2] - pos[:, None, :2], side[:, :2])
    outward = np.zeros(raw.shape[:2])  # what each foot must move out (its own side) ...
    inward = np.zeros(raw.shape[:2])  # ... or in, away from a foot further out than it
    swing = ~contacts
    for right, left in PAIRS_ACROSS:
        short = np.maximum(across - (lateral[:, left] - lateral[:, right]), 0.0)
        share = np.where(swing[:, right] & swing[:, left], 0.5, 1.0) * short
        outward[:, right] = np.maximum(outward[:, right], share * swing[:, right])
        outward[:, left] = np.maximum(outward[:, left], share * swing[:, left])
    for front, rear in PAIRS_ALONG:
        gap = np.linalg.norm(raw[:, front, :2] - raw[:, rear, :2], axis=-1)
        short = np.maximum(along - gap, 0.0)
        for mover, other, moves in (
            (rear, front, swing[:, rear]),
            (front, rear, ~swing[:, rear] & swing[:, front]),
        ):
            out_side = (lateral[:, mover] - lateral[:, other]) * OUTWARD[mover] >= 0
            amount = short * moves
            outward[:, mover] = np.maximum(outward[:, mover], amount * out_side)
            inward[:, mover] = np.maximum(inward[:, mover], amount * ~out_side)
    if not (outward > 0).any() and not (inward > 0).any():
        return raw, np.zeros(raw.shape[:2])
    weight = _swing_weight(swing, max(1, round(ramp_seconds * fps)))
    shift = (cover(outward, fps) - cover(inward, fps)) * weight
    out = raw.copy()
    out[..., :2] += (shift * OUTWARD)[..., None] * side[:, None, :2]
    shift = np.abs(shift)
    return out, shift
