"""Looping source clips: one gait cycle repeated with its cycle offsets, seamless at the joins.

Many real clips are a single cycle meant to repeat: motion-imitation's ``"LoopMode": "Wrap"``
(with ``EnableCycleOffsetPosition`` / ``EnableCycleOffsetRotation``), DeepMimic's ``"Loop":
"wrap"``. Conventions, as upstream's players use them:

- a cycle of N frames lasts N - 1 frame durations: its last frame *is* the next cycle's first
  frame, carried forward by the cycle offset (so the repeat has (N - 1) k + 1 frames);
- the cycle offset is a planar rigid motion T that takes the first frame's root onto the last
  frame's: the horizontal displacement (``offset_position``) and the change of heading
  (``offset_rotation``); height is never carried. Cycle k is the source moved by T^k.

Upstream rotates cycle k about the world origin and adds k rotated deltas, which equals T^k
only when the first frame sits at the origin; T^k is what makes the joins exact anywhere.

The root here is measured on the source's hip keypoints (their centroid, and the heading of
the rear-to-front hip axis): what the retargeting builds the A1's trunk from. A real cycle does
not close exactly (its last frame is not quite its first moved by T, in leg pose or height);
that residual is spread linearly over the cycle, so each cycle ends exactly where the next
begins, and the mismatch of its end and start velocities by a parabola that is zero at both
ends (:func:`_close`), so the velocity does not step at a join either. Both corrections are
spread over the whole cycle: a small constant velocity and acceleration, nothing local.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadmimic.assets.motions.clip import ClipFormatError, MotionClip
from quadmimic.assets.motions.retarget import Keypoints

LOOP_MODES = ("wrap", "clamp")
MAX_CYCLES = 10_000
"""More repeats than any clip needs: 10,000 cycles of a 0.6 s pace are 1.7 h."""


@dataclass(frozen=True)
class LoopSpec:
    """Whether a source clip repeats, and which cycle offsets carry it forward."""

    mode: str = "clamp"
    """``wrap``: the clip is one cycle of a repeating motion; ``clamp``: it plays once."""
    offset_position: bool = False
    """Each cycle starts where the previous one ended (horizontally), not at the start."""
    offset_rotation: bool = False
    """Each cycle also starts with the heading the previous one ended with (a turn)."""

    def __post_init__(self) -> None:
        if self.mode not in LOOP_MODES:
            raise ValueError(f"LoopSpec: mode must be one of {LOOP_MODES}, got {self.mode!r}")
        for name in ("offset_position", "offset_rotation"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"LoopSpec: {name} must be a bool")

    def to_json(self) -> dict:
        return {
            "mode": self.mode,
            "offset_position": self.offset_position,
            "offset_rotation": self.offset_rotation,
        }


def _root_xy_heading(hips: np.ndarray) -> tuple[np.ndarray, float]:
    """Hip centroid (2,) and heading (rad) of one frame of hips (4, 3), legs FR, FL, RR, RL."""
    forward = hips[:2, :2].mean(axis=0) - hips[2:, :2].mean(axis=0)
    return hips[:, :2].mean(axis=0), math.atan2(forward[1], forward[0])


def _planar(points: np.ndarray, turn: float, pivot: np.ndarray, to: np.ndarray) -> np.ndarray:
    """Rotate ``points`` (..., 3) by ``turn`` about z through ``pivot`` (2,), then move the
    pivot to ``to`` (2,); heights unchanged."""
    c, s = math.cos(turn), math.sin(turn)
    xy = points[..., :2] - pivot
    out = points.copy()
    out[..., 0] = c * xy[..., 0] - s * xy[..., 1] + to[0]
    out[..., 1] = s * xy[..., 0] + c * xy[..., 1] + to[1]
    return out


def cycle_offset(keypoints: Keypoints, spec: LoopSpec) -> tuple[float, np.ndarray]:
    """The cycle offset T as (heading change in rad, horizontal displacement (2,) of the
    hip centroid), from the first and last frames."""
    start, heading0 = _root_xy_heading(keypoints.hips[0])
    end, heading1 = _root_xy_heading(keypoints.hips[-1])
    turn = (heading1 - heading0 + math.pi) % (2.0 * math.pi) - math.pi
    turn = turn if spec.offset_rotation else 0.0
    shift = end - start if spec.offset_position else np.zeros(2)
    return turn, shift


def _close(
    points: np.ndarray, turn: float, start: np.ndarray, shift: np.ndarray
) -> tuple[np.ndarray, float]:
    """The cycle ``points`` (N, 4, 3) corrected so that it closes under the offset, in
    position and velocity; and the largest position residual (m) it had.

    Position: the residual ``e`` is removed by a linear ramp ``s e`` (s = frame / period).
    Velocity: a parabola ``a (s^2 - s)``, zero at both ends, adds ``-a`` to the start
    velocity and ``+a`` to the end one; ``a`` solves R (v0 - a) = v1 + a for the source's
    start and end velocities (3-frame differences, robust to capture jitter) with R the
    offset's turn. Both corrections are smooth over the cycle, so the joins need no blend.
    """
    frames = len(points)
    s = (np.arange(frames) / (frames - 1))[:, None, None]
    error = points[-1] - _planar(points[0], turn, start, start + shift)
    fixed = points - s * error
    if frames >= 5:
        c, sn = math.cos(turn), math.sin(turn)
        rot = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
        v0 = 0.5 * (fixed[2] - fixed[0])
        v1 = 0.5 * (fixed[-1] - fixed[-3])
        mismatch = v0 @ rot.T - v1  # (4, 3) per frame
        a = np.linalg.solve(np.eye(3) + rot, mismatch.T).T * (frames - 1)
        fixed = fixed + (s**2 - s) * a
    return fixed, float(np.linalg.norm(error, axis=-1).max())


def cycles_for(keypoints: Keypoints, duration: float) -> int:
    """How many cycles of ``keypoints`` last at least ``duration`` seconds."""
    period = (len(keypoints.hips) - 1) / keypoints.fps
    return max(1, math.ceil(duration / period - 1e-9))


def loop_keypoints(keypoints: Keypoints, spec: LoopSpec, cycles: int) -> tuple[Keypoints, dict]:
    """``cycles`` repeats of a looping clip, each moved by the cycle offset; and what was done
    (for the clip's info). The seam residual (module docstring) is spread over each cycle."""
    if spec.mode != "wrap":
        raise ClipFormatError(
            f"{keypoints.source}: the clip does not loop (loop mode {spec.mode!r}); "
            "--cycles / --duration repeat looping clips only"
        )
    if isinstance(cycles, bool) or not isinstance(cycles, int) or not 1 <= cycles <= MAX_CYCLES:
        raise ClipFormatError(f"{keypoints.source}: cycles must be in [1, {MAX_CYCLES}]")
    frames = len(keypoints.hips)
    period = frames - 1
    turn, shift = cycle_offset(keypoints, spec)
    start, _ = _root_xy_heading(keypoints.hips[0])
    closed = []
    residual = 0.0
    for points in (keypoints.hips, keypoints.toes):
        fixed, error = _close(points, turn, start, shift)
        residual = max(residual, error)
        closed.append(fixed)
    parts: list[list[np.ndarray]] = [[], []]
    pivot, to, angle = start, start.copy(), 0.0
    for k in range(cycles):
        for out, points in zip(parts, closed, strict=True):
            moved = _planar(points, angle, pivot, to)
            out.append(moved if k == 0 else moved[1:])
        # T^(k+1): rotate the base cycle by (k+1) turns about its start, placed where the
        # k-th cycle's (moved) start is carried by one more offset.
        to = to + np.array(
            [
                math.cos(angle) * shift[0] - math.sin(angle) * shift[1],
                math.sin(angle) * shift[0] + math.cos(angle) * shift[1],
            ]
        )
        angle += turn
    looped = Keypoints(
        np.concatenate(parts[0]), np.concatenate(parts[1]), keypoints.fps, keypoints.source
    )
    info = {
        **spec.to_json(),
        "cycles": cycles,
        "cycle_frames": period,
        "cycle_seconds": period / keypoints.fps,
        "cycle_offset": {"heading": turn, "xy": [float(shift[0]), float(shift[1])]},
        "seam_residual_m": residual,
    }
    return looped, info


def head(clip: MotionClip, duration: float) -> MotionClip:
    """The first ``duration`` seconds of ``clip`` (all of it if shorter)."""
    frames = min(clip.num_frames, max(2, round(duration * clip.fps) + 1))
    return MotionClip(
        clip.name,
        clip.motion_type,
        clip.fps,
        clip.root_pos[:frames],
        clip.root_quat[:frames],
        clip.joint_pos[:frames],
        clip.info,
        clip.source,
    )
