"""Random keyboard input per motion type: each planner draws a :class:`ClipPlan`.

Every clip starts at rest (a short stand) so the robot can begin from its reference's first
frame. Speeds, turn rates, key durations, postures and gait parameters are drawn from the
``numpy.random.Generator`` given, so a seed gives one plan.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadmimic.assets.motions.commands import CommandEvent, CommandKey, CommandSequence
from quadmimic.assets.motions.gaits import GAITS, GRAVITY, STAND, SegmentParams

Rng = np.random.Generator


@dataclass(frozen=True)
class ClipPlan:
    """A command sequence, one SegmentParams per moving gait segment, the body height."""

    commands: CommandSequence
    segments: tuple[SegmentParams, ...]
    base_height: float
    info: dict[str, Any] = field(default_factory=dict)


def _u(rng: Rng, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _sign(rng: Rng) -> float:
    return 1.0 if rng.random() < 0.5 else -1.0


def _plan(
    rng: Rng,
    keys: list[CommandKey],
    duration: float,
    fps: float,
    events: tuple[CommandEvent, ...] = (),
    ramp_time: float = 0.6,
    base_height: float | None = None,
    **info: Any,
) -> ClipPlan:
    """Draw gait parameters for every run of one moving gait, and the body height."""
    segments, previous = [], STAND
    for key in keys:
        if key.gait != STAND and key.gait != previous:
            gait = GAITS[key.gait]
            segments.append(SegmentParams(_u(rng, *gait.period), _u(rng, *gait.swing_height)))
        previous = key.gait
    seq = CommandSequence(tuple(keys), duration, fps, events, ramp_time=ramp_time)
    gaits = sorted({k.gait for k in keys} - {STAND})
    height = _u(rng, 0.30, 0.315) if base_height is None else base_height
    return ClipPlan(seq, tuple(segments), height, {"gaits": gaits, **info})


def _split(rng: Rng, start: float, end: float, count: int, minimum: float) -> list[float]:
    """``count`` key times from ``start`` splitting [start, end] into random parts >= minimum."""
    count = max(1, min(count, int((end - start) // minimum)))
    spare = (end - start) - count * minimum
    parts = minimum + spare * rng.dirichlet(np.ones(count))
    return [start + float(x) for x in np.concatenate([[0.0], np.cumsum(parts)[:-1]])]


def _locomotion(rng: Rng, duration: float, gait: str, speed, yaw, lateral=None):
    """Keys of one gait: a stand, then 1-4 random key states, sometimes a stop at the end."""
    start = _u(rng, 0.2, 0.6)
    stop = duration - _u(rng, 1.5, 2.2) if rng.random() < 0.25 and duration >= 6 else duration
    keys = [CommandKey(0.0)]
    for t in _split(rng, start, stop, int(rng.integers(1, 5)), 1.5):
        keys.append(
            CommandKey(
                round(t, 3),
                gait,
                forward=speed(),
                lateral=lateral() if lateral else 0.0,
                yaw_rate=yaw(),
                height=_u(rng, -0.015, 0.015),
            )
        )
    if stop < duration:
        keys.append(CommandKey(round(stop, 3)))
    return keys


def plan_stand(rng: Rng, duration: float, fps: float) -> ClipPlan:
    keys = [CommandKey(0.0)]
    for t in _split(rng, 0.5, duration, int(rng.integers(2, 6)), 1.5):
        keys.append(
            CommandKey(
                round(t, 3),
                height=_u(rng, -0.03, 0.02),
                pitch=_u(rng, -0.08, 0.08),
                roll=_u(rng, -0.05, 0.05),
            )
        )
    return _plan(rng, keys, duration, fps, ramp_time=0.9)


def _walk(gait: str, speed: tuple[float, float], yaw: float, lateral: float = 0.0):
    def planner(rng: Rng, duration: float, fps: float) -> ClipPlan:
        keys = _locomotion(
            rng,
            duration,
            gait,
            speed=lambda: _u(rng, *speed),
            yaw=lambda: _u(rng, -yaw, yaw) if rng.random() < 0.5 else 0.0,
            lateral=(lambda: _u(rng, -lateral, lateral) if rng.random() < 0.3 else 0.0)
            if lateral
            else None,
        )
        return _plan(rng, keys, duration, fps)

    return planner


def plan_gallop(rng: Rng, duration: float, fps: float) -> ClipPlan:
    """A trot that speeds up into a gallop (a gallop has no all-feet-down phase to start)."""
    gallop = "gallop" if rng.random() < 0.5 else "gallop_rotary"
    start = _u(rng, 0.2, 0.4)
    change = start + min(_u(rng, 1.2, 1.8), 0.3 * duration)
    keys = [
        CommandKey(0.0),
        CommandKey(round(start, 3), "trot", forward=_u(rng, 0.8, 1.0)),
        CommandKey(round(change, 3), gallop, forward=_u(rng, 1.4, 1.9)),
    ]
    return _plan(rng, keys, duration, fps, lead=gallop)


def _turn(sign: float, in_place: bool):
    def planner(rng: Rng, duration: float, fps: float) -> ClipPlan:
        r = rng.random()
        if in_place:
            gait = "trot" if r < 0.65 else "step"
            rate = (0.6, 2.0) if gait == "trot" else (0.3, 0.6)
            speed = (0.0, 0.0)
        else:
            gait = "trot" if r < 0.5 else ("pace" if r < 0.75 else "step")
            rate = (0.4, 1.2) if gait != "step" else (0.2, 0.5)
            speed = (0.3, 0.9) if gait != "step" else (0.1, 0.22)
        keys = _locomotion(
            rng,
            duration,
            gait,
            speed=lambda: _u(rng, *speed),
            yaw=lambda: sign * _u(rng, *rate),
        )
        return _plan(rng, keys, duration, fps)

    return planner


def _posture_events(
    rng: Rng, duration: float, kind: str, params: Callable[[], dict[str, float]]
) -> tuple[CommandEvent, ...]:
    """As many sit (or lie) events as fit, at least one, with stands in between."""
    events, t = [], _u(rng, 0.3, 0.8)
    while True:
        rise = _u(rng, 0.9, 1.3) if duration >= 6 else _u(rng, 0.7, 0.9)
        hold = _u(rng, 1.0, 3.5) if duration >= 6 else _u(rng, 0.6, 1.0)
        if t + 2 * rise + hold > duration - 0.2:
            if events:
                break
            room = duration - 0.2 - t  # a short clip: one event that fills it
            if room < 1.2:
                raise ValueError(f"a {kind} clip needs at least {t + 1.4:.1f} s")
            rise, hold = room / 3.0, room / 3.0
        events.append(CommandEvent(kind, round(t, 3), rise, hold, params()))
        t = events[-1].end + _u(rng, 0.3, 1.0)
    return tuple(events)


def plan_sit(rng: Rng, duration: float, fps: float) -> ClipPlan:
    """Rear lowered onto bent hind legs, front legs straight, all four feet planted."""
    base = 0.30

    def sit() -> dict[str, float]:
        return {
            "height": _u(rng, 0.277, 0.283) - base,
            "pitch": _u(rng, -0.38, -0.34),
            "shift": _u(rng, -0.115, -0.095),
        }

    events = _posture_events(rng, duration, "sit", sit)
    return _plan(rng, [CommandKey(0.0)], duration, fps, events, base_height=base)


def plan_lie(rng: Rng, duration: float, fps: float) -> ClipPlan:
    """The whole body lowered as far as the calf bound (-2.1 rad) allows, feet planted."""
    base = 0.30

    def lie() -> dict[str, float]:
        return {"height": _u(rng, 0.228, 0.236) - base, "pitch": _u(rng, -0.03, 0.03)}

    events = _posture_events(rng, duration, "lie", lie)
    return _plan(rng, [CommandKey(0.0)], duration, fps, events, base_height=base)


def _jump_event(rng: Rng, t: float, fps: float) -> CommandEvent:
    flight = int(rng.integers(12, 20))  # 0.2-0.32 s in the air at 60 Hz
    vz = 0.5 * GRAVITY * flight / fps
    takeoff = _u(rng, 0.32, 0.34)
    push = int(np.clip(round(2.0 * (takeoff - _u(rng, 0.245, 0.27)) / vz * fps), 6, 14))
    land = int(np.clip(round(2.0 * _u(rng, 0.05, 0.085) / vz * fps), 5, 14))
    r = rng.random()
    forward = _u(rng, 0.2, 1.1) if r < 0.5 else (_u(rng, -0.4, -0.1) if r < 0.6 else 0.0)
    params = {
        "crouch": _u(rng, 0.3, 0.5),
        "push": push,
        "flight": flight,
        "land": land,
        "recover": _u(rng, 0.3, 0.5),
        "forward": forward,
        "lateral": _u(rng, -0.4, 0.4) if rng.random() < 0.2 else 0.0,
        "turn": _u(rng, -0.6, 0.6) if rng.random() < 0.25 else 0.0,
        "tuck": _u(rng, 0.03, 0.07),
        "takeoff_height": takeoff,
    }
    return CommandEvent("jump", round(t, 4), params["crouch"], 0.0, params)


def jump_frames(event: CommandEvent, fps: float) -> int:
    p = event.params
    return (
        round(p["crouch"] * fps) + p["push"] + p["flight"] + p["land"] + round(p["recover"] * fps)
    )


def plan_jump(rng: Rng, duration: float, fps: float) -> ClipPlan:
    """Several jumps (at least one) separated by short stands."""
    if duration < 2.0:
        raise ValueError("a jump clip needs at least 2 s")
    n = round(duration * fps) + 1
    events, t = [], _u(rng, 0.3, 0.6)
    while True:
        event = _jump_event(rng, t, fps)
        end = round(t * fps) + jump_frames(event, fps)
        if end > n - 6:
            if events:
                break
            t = 0.1  # a short clip: one jump, started early
            continue
        events.append(event)
        t = end / fps + _u(rng, 0.15, 0.6)
    return _plan(rng, [CommandKey(0.0)], duration, fps, tuple(events), jumps=len(events))


def _trace(sides: int, turn: float):
    """Walk a polygon: straight sides, an in-place turn of ``turn`` rad at each corner."""

    def planner(rng: Rng, duration: float, fps: float) -> ClipPlan:
        gait = "trot" if duration <= 15 or rng.random() < 0.5 else "step"
        max_rate = 3.0 if gait == "trot" else 0.6
        ramp = min(0.4, 0.04 * duration)
        start, budget = 0.3, duration - 0.3 - 2.0 * ramp - 0.3
        corners = sides - 1  # the last side ends the clip; the path still closes
        gap = 0.5 * ramp
        budget -= 2 * corners * gap
        rate = min(max_rate, turn * corners / (0.45 * budget))
        t_turn = turn / rate
        t_side = (budget - corners * t_turn) / sides
        if t_side < 0.4:
            raise ValueError(f"a {sides}-sided trace needs more than {duration:g} s")
        speed = min(0.7 if gait == "trot" else 0.25, 2.5 / duration * sides)
        # Keys on frame times, and the turn rate fitted to a whole number of frames: the box
        # ramp keeps each key's integral, so every corner turns by exactly ``turn``.
        n_turn = max(1, round(t_turn * fps))
        rate = turn / (n_turn / fps)
        step = [round(x * fps) for x in (start, t_side, gap)]
        keys, k = [CommandKey(0.0)], step[0]
        for side in range(sides):
            # A side, a pause stepping in place, the corner turn, another pause.
            keys.append(CommandKey(k / fps, gait, forward=speed))
            k += step[1]
            if side < corners:
                keys.append(CommandKey(k / fps, gait))
                keys.append(CommandKey((k + step[2]) / fps, gait, yaw_rate=rate))
                keys.append(CommandKey((k + step[2] + n_turn) / fps, gait))
                k += 2 * step[2] + n_turn
        keys.append(CommandKey(k / fps))
        return _plan(rng, keys, duration, fps, ramp_time=ramp, side_s=round(t_side, 3))

    return planner


def plan_random_mixed(rng: Rng, duration: float, fps: float) -> ClipPlan:
    """Transitions between gaits, speeds and turns (and stops) every 1.5-3 s; a clip of 8 s
    or more uses at least two gaits."""
    while True:
        keys = _mixed_keys(rng, duration)
        if duration < 8.0 or len({k.gait for k in keys} - {STAND}) >= 2:
            return _plan(rng, keys, duration, fps)


def _mixed_keys(rng: Rng, duration: float) -> list[CommandKey]:
    speeds = {"step": (0.1, 0.26), "trot": (0.2, 1.2), "pace": (0.3, 1.0), "gallop": (1.3, 1.8)}
    names = ("stand", "step", "trot", "pace", "gallop", "turn")
    weights = np.array([0.12, 0.15, 0.33, 0.2, 0.08, 0.12])
    keys, t, previous, speed = [CommandKey(0.0)], _u(rng, 0.3, 0.8), STAND, 0.0
    while t < duration - 1.0:
        choice = names[int(rng.choice(len(names), p=weights))]
        if previous == STAND and choice == STAND:
            choice = "trot"  # never stand twice in a row (nor at the start: it is a stand)
        gait = "trot" if choice == "turn" else choice
        # A gallop has no all-feet-down phase: it only meets trot or pace.
        if gait == "gallop" and previous in (STAND, "step"):
            gait = "trot"
        if previous == "gallop" and gait in (STAND, "step"):
            gait = "trot"
        # Slow down in the old gait before a gait made for lower speeds takes over.
        limit = speeds["trot" if choice == "turn" else gait][1] if gait != STAND else speed
        if previous != STAND and speed > limit:
            keys.append(CommandKey(round(t, 3), previous, forward=limit))
            t += 1.0
            if t >= duration - 1.0:
                break
        speed = 0.0
        if gait == STAND:
            keys.append(CommandKey(round(t, 3), height=_u(rng, -0.02, 0.01)))
        elif choice == "turn":
            keys.append(CommandKey(round(t, 3), "trot", yaw_rate=_sign(rng) * _u(rng, 0.8, 1.8)))
        else:
            yaw_max = 0.4 if gait == "step" else 1.0
            speed = _u(rng, *speeds[gait])
            keys.append(
                CommandKey(
                    round(t, 3),
                    gait,
                    forward=speed,
                    lateral=_u(rng, -0.2, 0.2) if gait == "trot" and rng.random() < 0.2 else 0.0,
                    yaw_rate=_u(rng, -yaw_max, yaw_max) if rng.random() < 0.5 else 0.0,
                    height=_u(rng, -0.02, 0.015),
                )
            )
        previous = gait
        t += _u(rng, 1.5, 3.0)
    return keys


PLANNERS: dict[str, Callable[[Rng, float, float], ClipPlan]] = {
    "stand": plan_stand,
    "step": _walk("step", (0.1, 0.28), 0.12),
    "pace": _walk("pace", (0.3, 1.0), 0.3, lateral=0.12),
    "trot": _walk("trot", (0.2, 1.2), 0.5, lateral=0.25),
    "gallop": plan_gallop,
    "jump": plan_jump,
    "turn_left": _turn(1.0, in_place=False),
    "turn_right": _turn(-1.0, in_place=False),
    "sit": plan_sit,
    "lie": plan_lie,
    "turn_left_in_place": _turn(1.0, in_place=True),
    "turn_right_in_place": _turn(-1.0, in_place=True),
    "triangle": _trace(3, 2.0 * math.pi / 3.0),
    "star": _trace(5, 4.0 * math.pi / 5.0),
    "random_mixed": plan_random_mixed,
}
