"""Keyboard-like command sequences, their interpolation to frames, and the root trajectory.

The paper drives its motion generator with random keyboard input interpolated to the clip's
600 steps. Here a :class:`CommandSequence` is the list of key states (:class:`CommandKey`,
each held until the next one) plus body events (:class:`CommandEvent`: sit, lie, jump).
:func:`interpolate` turns it into one value per frame the way a held key drives a game
character: a change ramps linearly over ``ramp_time`` (a causal box filter of the held values),
then a short Gaussian (delayed by its 3-sigma radius, so causal) removes the corners. Both
filters preserve the integral of a channel, so a turn key held for ``D`` seconds at ``w``
rad/s still turns exactly ``w * D``.
:func:`integrate_root` integrates the velocity channels into the travelled path (planar
position and heading) and adds the posture channels (height, pitch, roll, forward shift).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadmimic.assets.robot.rotations import quat_from_axis_angle, quat_multiply
from quadmimic.assets.validation import require_numbers

# Channels that keys hold and the ramp/smoothing filters act on, in FrameCommands order.
KEY_CHANNELS = ("forward", "lateral", "yaw_rate", "height", "pitch", "roll")
EVENT_KINDS = ("sit", "lie", "jump")
# Posture channels an event of kind sit/lie sets (m, rad, rad, m); a jump carries its own.
POSTURE_CHANNELS = ("height", "pitch", "roll", "shift")


class CommandError(ValueError):
    """A command sequence is malformed (times out of order, unknown gait or event, ...)."""


def _finite(where: str, **values: float) -> None:
    require_numbers(where, values, error=CommandError)


@dataclass(frozen=True)
class CommandKey:
    """One key state, held from ``time`` until the next key."""

    time: float
    """When the key is pressed (s)."""
    gait: str = "stand"
    """The footfall pattern (:data:`quadmimic.assets.motions.gaits.GAITS`); ``"stand"`` keeps
    every foot down."""
    forward: float = 0.0
    """Forward speed (m/s) in the heading frame."""
    lateral: float = 0.0
    """Sideways speed (m/s) in the heading frame, positive to the left."""
    yaw_rate: float = 0.0
    """Turn rate (rad/s), positive to the left."""
    height: float = 0.0
    """Offset (m) of the nominal body height."""
    pitch: float = 0.0
    """Trunk pitch (rad, about +y: positive is nose down)."""
    roll: float = 0.0
    """Trunk roll (rad)."""

    def __post_init__(self) -> None:
        _finite("CommandKey", time=self.time, **{c: getattr(self, c) for c in KEY_CHANNELS})
        if self.time < 0:
            raise CommandError(f"CommandKey: time must be >= 0, got {self.time}")
        if not isinstance(self.gait, str) or not self.gait:
            raise CommandError(f"CommandKey: gait must be a non-empty string, got {self.gait!r}")
        if self.gait == "stand" and (self.forward or self.lateral or self.yaw_rate):
            raise CommandError("CommandKey: a 'stand' key cannot command a velocity")


@dataclass(frozen=True)
class CommandEvent:
    """A body event: it reaches its pose, holds it and goes back."""

    kind: str
    """``sit``, ``lie`` or ``jump`` (:data:`EVENT_KINDS`)."""
    time: float
    """When the event starts (s)."""
    rise: float = 1.0
    """Seconds to reach the pose, and again to return from it."""
    hold: float = 1.0
    """Seconds the pose is held."""
    params: dict[str, Any] = field(default_factory=dict)
    """Kind-specific: for sit / lie the posture offsets ``height``, ``pitch``, ``roll``,
    ``shift``; for jump see :mod:`quadmimic.assets.motions.jump`."""

    def __post_init__(self) -> None:
        if self.kind not in EVENT_KINDS:
            raise CommandError(
                f"CommandEvent: unknown kind {self.kind!r} (known: {', '.join(EVENT_KINDS)})"
            )
        _finite("CommandEvent", time=self.time, rise=self.rise, hold=self.hold)
        if self.time < 0 or self.rise <= 0 or self.hold < 0:
            raise CommandError("CommandEvent: need time >= 0, rise > 0 and hold >= 0")
        if self.kind in ("sit", "lie"):
            unknown = set(self.params) - set(POSTURE_CHANNELS)
            if unknown:
                raise CommandError(f"CommandEvent {self.kind}: unknown params {sorted(unknown)}")
        object.__setattr__(self, "params", dict(self.params))

    @property
    def end(self) -> float:
        return self.time + 2.0 * self.rise + self.hold


@dataclass(frozen=True)
class CommandSequence:
    """The keys and events of one clip."""

    keys: tuple[CommandKey, ...]
    """Key states, sorted by time, the first at t = 0."""
    duration: float
    """Length of the clip (s)."""
    fps: float = 60.0
    """Frame rate of the clip."""
    events: tuple[CommandEvent, ...] = ()
    """Body events (sit, lie, jump)."""
    ramp_time: float = 0.6
    """A key change ramps in over this (s), as a game character speeds up."""
    smooth_sigma: float = 0.08
    """Width (s) of the Gaussian that rounds the ramps' corners."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "keys", tuple(self.keys))
        object.__setattr__(self, "events", tuple(self.events))
        _finite(
            "CommandSequence",
            duration=self.duration,
            fps=self.fps,
            ramp_time=self.ramp_time,
            smooth_sigma=self.smooth_sigma,
        )
        if self.duration <= 0 or self.fps <= 0 or self.ramp_time < 0 or self.smooth_sigma < 0:
            raise CommandError("CommandSequence: duration and fps must be > 0, filters >= 0")
        if not self.keys or self.keys[0].time != 0.0:
            raise CommandError("CommandSequence: the first key must be at time 0")
        times = [k.time for k in self.keys]
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise CommandError(f"CommandSequence: key times must increase, got {times}")
        if times[-1] > self.duration:
            raise CommandError("CommandSequence: a key starts after the end of the clip")

    @property
    def num_frames(self) -> int:
        return frame_count(self.duration, self.fps)


def frame_count(duration: float, fps: float) -> int:
    """Frames of a clip lasting ``duration`` s (first to last frame), e.g. 10 s at 60 Hz: 601."""
    return round(duration * fps) + 1


@dataclass(frozen=True, eq=False)
class FrameCommands:
    """Per-frame commands: ``gait`` names (T,), each channel (T,), posture from events."""

    time: np.ndarray
    gait: tuple[str, ...]
    forward: np.ndarray
    lateral: np.ndarray
    yaw_rate: np.ndarray
    height: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray
    shift: np.ndarray
    fps: float
    settle_time: float  # how long after a key change its filtered value keeps moving (s)


def smoothstep5(x: np.ndarray) -> np.ndarray:
    """Quintic 0 -> 1 on [0, 1] with zero velocity and acceleration at both ends."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


def box_ramp(values: np.ndarray, width: int) -> np.ndarray:
    """Causal moving average over ``width`` frames (first value held before the start): a step
    becomes a linear ramp of ``width`` frames that starts at the step."""
    if width <= 1:
        return values.astype(float, copy=True)
    padded = np.concatenate([np.full(width - 1, values[0]), values]).astype(float)
    csum = np.concatenate([[0.0], np.cumsum(padded)])
    return (csum[width:] - csum[:-width]) / width


def gaussian_smooth(values: np.ndarray, sigma_frames: float, axis: int = 0) -> np.ndarray:
    """Zero-phase Gaussian filter truncated at 3 sigma, edges held (reflecting the end values)."""
    if sigma_frames <= 0:
        return np.array(values, dtype=float)
    radius = max(1, math.ceil(3.0 * sigma_frames))
    offsets = np.arange(-radius, radius + 1)
    kernel = np.exp(-0.5 * (offsets / sigma_frames) ** 2)
    kernel /= kernel.sum()
    values = np.moveaxis(np.asarray(values, dtype=float), axis, 0)
    padded = np.concatenate(
        [np.repeat(values[:1], radius, 0), values, np.repeat(values[-1:], radius, 0)]
    )
    out = np.zeros_like(values)
    for k, weight in zip(offsets, kernel, strict=True):
        out += weight * padded[radius + k : radius + k + len(values)]
    return np.moveaxis(out, 0, axis)


def event_profile(event: CommandEvent, time: np.ndarray) -> np.ndarray:
    """0 -> 1 (quintic over ``rise``), held ``hold`` s, 1 -> 0 over ``rise``."""
    up = smoothstep5((time - event.time) / event.rise)
    down = smoothstep5((time - event.time - event.rise - event.hold) / event.rise)
    return up - down


def interpolate(seq: CommandSequence) -> FrameCommands:
    """Held keys -> ramped, smoothed per-frame channels; sit / lie events -> posture channels."""
    n = seq.num_frames
    time = np.arange(n) / seq.fps
    key_times = np.array([k.time for k in seq.keys])
    # Frame i takes the last key pressed at or before it (a tiny tolerance for t * fps rounding).
    index = np.searchsorted(key_times, time + 1e-9, side="right") - 1
    width = max(1, round(seq.ramp_time * seq.fps))
    sigma = seq.smooth_sigma * seq.fps
    # The Gaussian is delayed by its radius, so nothing moves before its key is pressed.
    delay = math.ceil(3.0 * sigma) if sigma > 0 else 0
    channels = {}
    for name in KEY_CHANNELS:
        held = np.array([getattr(k, name) for k in seq.keys])[index]
        smooth = gaussian_smooth(box_ramp(held, width), sigma)
        channels[name] = np.concatenate([np.full(delay, smooth[0]), smooth[: n - delay]])
    shift = np.zeros(n)
    for event in seq.events:
        if event.kind in ("sit", "lie"):
            profile = event_profile(event, time)
            for name in ("height", "pitch", "roll"):
                channels[name] = channels[name] + event.params.get(name, 0.0) * profile
            shift = shift + event.params.get("shift", 0.0) * profile
    settle = (width - 1 + 2 * delay) / seq.fps
    return FrameCommands(
        time=time,
        gait=tuple(seq.keys[i].gait for i in index),
        shift=shift,
        fps=seq.fps,
        settle_time=settle,
        **channels,
    )


@dataclass(frozen=True, eq=False)
class RootTrajectory:
    """The travelled path (``travel`` (T, 2), ``yaw`` (T,)), which footholds follow, and the
    trunk pose (``pos`` (T, 3), ``quat`` (T, 4) wxyz) that adds the posture channels."""

    travel: np.ndarray
    yaw: np.ndarray
    velocity: np.ndarray  # (T, 2) world-frame planar velocity of the travel point
    pos: np.ndarray
    quat: np.ndarray


def cumtrapz(values: np.ndarray, dt: float) -> np.ndarray:
    """Cumulative trapezoid integral along axis 0, starting at 0."""
    steps = 0.5 * (values[1:] + values[:-1]) * dt
    return np.concatenate([np.zeros((1, *values.shape[1:])), np.cumsum(steps, axis=0)])


def trunk_quat(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """Z-Y-X (yaw, then pitch, then roll) Euler angles -> wxyz quaternions."""
    qz = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw)
    qy = quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), pitch)
    qx = quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), roll)
    return quat_multiply(quat_multiply(qz, qy), qx)


def integrate_root(
    cmd: FrameCommands,
    base_height: float,
    start_xy: tuple[float, float] = (0.0, 0.0),
    start_yaw: float = 0.0,
) -> RootTrajectory:
    """Integrate heading-frame velocities into the world path; add height / pitch / shift."""
    dt = 1.0 / cmd.fps
    yaw = start_yaw + cumtrapz(cmd.yaw_rate, dt)
    cos, sin = np.cos(yaw), np.sin(yaw)
    velocity = np.stack(
        [cos * cmd.forward - sin * cmd.lateral, sin * cmd.forward + cos * cmd.lateral], axis=1
    )
    travel = np.asarray(start_xy, dtype=float) + cumtrapz(velocity, dt)
    pos = np.column_stack(
        [
            travel[:, 0] + cos * cmd.shift,
            travel[:, 1] + sin * cmd.shift,
            base_height + cmd.height,
        ]
    )
    return RootTrajectory(
        travel=travel,
        yaw=yaw,
        velocity=velocity,
        pos=pos,
        quat=trunk_quat(yaw, cmd.pitch, cmd.roll),
    )
