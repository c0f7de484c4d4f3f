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
frames, and so every stance lock, are left as they are. Two more cases (importer version 5):

- a swing foot passing the other foot of its side at one fore-aft place (a hind paw landing
  across the path of the fore paw leaving, as the paws swap sides in a fast turn) cannot be
  parted sideways: the foot that lands later rises over the other (``foot_gap``, 3-D);
- planted feet cannot move at all, so where two of a pair or a side are down together (or
  one just after the other) too close, their stance locks move apart
  (:func:`separate_locks`, called inside the lock fit).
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
LIFT_SECONDS = 0.05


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
    foot_gap: float = -1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """``raw`` foot targets (T, 4, 3) with swing feet moved outward where legs would cross
    (module docstring); and the shift applied (T, 4) m (0 where none: sideways, or up where
    larger).
    ``foot_gap`` > 0: a swing foot nearer than that to the other foot of its side also rises
    over it (:func:`_handover_lift`; <= 0: not, importer version 4's clips)."""
    lateral = np.einsum("tlj,tj->tl", raw[..., :2] - pos[:, None, :2], side[:, :2])
    outward = np.zeros(raw.shape[:2])  # what each foot must move out (its own side) ...
    inward = np.zeros(raw.shape[:2])  # ... or in, away from a foot further out than it
    swing = ~contacts
    weight = _swing_weight(swing, max(1, round(ramp_seconds * fps)))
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
    out, shift = raw, np.zeros(raw.shape[:2])
    if (outward > 0).any() or (inward > 0).any():
        shift = (cover(outward, fps) - cover(inward, fps)) * weight
        out = raw.copy()
        out[..., :2] += (shift * OUTWARD)[..., None] * side[:, None, :2]
        shift = np.abs(shift)
    if foot_gap > 0:  # what the sideways moves leave: over the other foot
        need = _handover_lift(out, swing, foot_gap)
        if (need > 0).any():
            lift = cover(need, fps, LIFT_SECONDS) * weight
            out = out + lift[..., None] * np.array([0.0, 0.0, 1.0])
            shift = np.maximum(shift, lift)
    return out, shift


def _handover_lift(raw: np.ndarray, swing: np.ndarray, gap: float) -> np.ndarray:
    """(T, 4) m: how far each swing foot must rise to stay ``gap`` from the other foot of its
    side (3-D, foot centres) where they are nearer than that horizontally: sideways moves
    cannot part paws that pass each other at one fore-aft place (a hind paw landing across
    the path of the fore paw leaving); the foot that lands later goes over."""
    need = np.zeros(raw.shape[:2])
    frames = np.arange(len(swing))
    landing = np.empty(swing.shape)  # per frame, the leg's next contact frame
    for leg in range(swing.shape[1]):
        down = np.append(np.flatnonzero(~swing[:, leg]), np.inf)  # inf: it never lands
        landing[:, leg] = down[np.searchsorted(down, frames)]
    for front, rear in PAIRS_ALONG:
        apart = np.linalg.norm(raw[:, front, :2] - raw[:, rear, :2], axis=-1)
        over = np.sqrt(np.maximum(gap**2 - apart**2, 0.0))  # height difference wanted
        front_goes = landing[:, front] >= landing[:, rear]
        for mover, other, goes in ((front, rear, front_goes), (rear, front, ~front_goes)):
            rise = over - (raw[:, mover, 2] - raw[:, other, 2])
            near = goes & swing[:, mover] & (apart < gap)
            need[:, mover] = np.maximum(need[:, mover], rise * near)
    return need


def _contact_spans(labels: np.ndarray) -> list[list[tuple[int, int, int]]]:
    """Per leg, its contact runs as (run id, first frame, end frame exclusive)."""
    spans = []
    for leg in range(labels.shape[1]):
        starts, ends, values = runs(labels[:, leg] >= 0)
        pairs = zip(starts[values], ends[values], strict=True)
        spans.append([(int(labels[s, leg]), int(s), int(e)) for s, e in pairs])
    return spans


def separate_locks(
    locks: np.ndarray,
    labels: np.ndarray,
    heading: np.ndarray,
    gap: float,
    window: int,
    passes: int = 2,
) -> tuple[np.ndarray, np.ndarray]:
    """Stance locks (T, 4, 2) with planted feet of a pair or a side at least ``gap`` apart;
    and (T, 4) bool, the contact frames whose lock moved.

    :func:`separate_feet` moves swing feet only; two feet that are planted at the same time
    (a turning dog's hind paws side by side), or one after the other within ``window`` frames
    (a hind paw landing where its fore paw just lifted), stand where their contact runs'
    locks are, so those locks themselves move apart, each by half of what is missing: a pair
    sideways in the heading frame (the left foot to the left), a side fore and aft (the
    front foot forward, the rear one back). Locks further apart than ``gap`` stay; ``gap``
    <= 0 moves nothing. ``heading`` (T, 2) is the trunk's unit heading per frame."""
    moved = np.zeros(labels.shape, dtype=bool)
    if gap <= 0:
        return locks, moved
    out = locks.copy()
    spans = _contact_spans(labels)
    for _ in range(passes):
        for (a, b), across in [(pair, True) for pair in PAIRS_ACROSS] + [
            (pair, False) for pair in PAIRS_ALONG
        ]:
            for run_a, start_a, end_a in spans[a]:
                for run_b, start_b, end_b in spans[b]:
                    if start_b >= end_a + window or start_a >= end_b + window:
                        continue  # apart in time: the feet are never down together
                    d = out[start_b, b] - out[start_a, a]
                    if np.hypot(*d) >= gap:
                        continue
                    # The heading where they meet: over the frames both are down, else
                    # over the handover (a turning trunk's heading sweeps through a run).
                    meet = slice(min(end_a, end_b) - 1, max(start_a, start_b) + 1)
                    if max(start_a, start_b) < min(end_a, end_b):
                        meet = slice(max(start_a, start_b), min(end_a, end_b))
                    h = heading[meet].mean(axis=0)
                    h = h / max(np.hypot(*h), 1e-12)
                    s = np.array([-h[1], h[0]])  # the heading frame's left
                    if across:  # a right, b left: b must be enough to the left of a
                        need = np.sqrt(max(gap**2 - float(d @ h) ** 2, 0.0))
                        short, axis = need - float(d @ s), s
                    else:  # a front, b rear: a must be enough ahead of b
                        need = np.sqrt(max(gap**2 - float(d @ s) ** 2, 0.0))
                        short, axis = need + float(d @ h), -h
                    if short <= 0:
                        continue
                    rows_a, rows_b = labels[:, a] == run_a, labels[:, b] == run_b
                    out[rows_a, a] -= 0.5 * short * axis
                    out[rows_b, b] += 0.5 * short * axis
                    moved[rows_a, a] = moved[rows_b, b] = True
    return out, moved
