"""Gait schedules: which foot is in the air when, per motion type; and the jump's flight.

A gait is a touchdown phase per leg (FR, FL, RR, RL, fraction of a stride) and a duty factor
(the stance fraction of a stride). One global stride phase ``phi(t)`` advances at the stride
frequency; leg ``i`` is at phase ``p_i = frac(phi - touchdown_i)``, in stance while
``p_i < duty`` and in swing after, with swing progress ``(p_i - duty) / (1 - duty)``.

- ``step``: 4-beat walk, footfalls LH, LF, RH, RF a quarter stride apart; duty 0.8, so at
  most one foot swings at a time.
- ``trot``: diagonal pairs (FR+RL, FL+RR) half a stride apart.
- ``pace``: lateral pairs (FR+RR, FL+RL) half a stride apart.
- ``gallop`` (transverse: LH, RH, LF, RF) and ``gallop_rotary`` (LH, RH, RF, LF): four
  distinct touchdowns, duty 0.25, and a quarter stride with all feet off the ground (the
  gathered suspension after the front feet push off).

Gait changes inside a moving stretch blend the touchdown phases (shortest way round, after
shifting the new pattern to the closest alignment) and the duty factor over a window long
enough that every leg's phase keeps advancing. A stretch that ends in ``stand`` is retimed so
the stride phase stops where all four feet are down; a stretch that starts from ``stand``
starts there. The stride frequency is the gait's own, raised where the commanded speed would
make a stance foot travel more than ``max_stride`` under the hip.

Jumps (:func:`ballistic`, :class:`JumpTiming`): the centre of mass follows
``z(t) = z0 + vz t - g t^2 / 2`` exactly while all feet are off the ground.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadmimic.assets.motions.commands import gaussian_smooth, smoothstep5

GRAVITY = 9.81
STAND = "stand"
FAST_SPEED = 1.2  # m/s: hip speed at which a gait's duty factor reaches its fast_duty


class GaitError(ValueError):
    """A schedule cannot be built (e.g. a gait with no all-feet-down phase must stop)."""


@dataclass(frozen=True)
class Gait:
    """A footfall pattern and the ranges its random parameters are drawn from."""

    name: str
    touchdown: tuple[float, float, float, float]  # stride phase of touchdown, FR FL RR RL
    duty: float
    period: tuple[float, float]  # stride period range (s)
    swing_height: tuple[float, float]  # foot apex above the ground (m)
    max_stride: float = 0.20  # planned stance-foot travel relative to the hip (m)
    # Faster strides spend less of the stride on the ground (longer swings, slower legs):
    # the duty factor falls linearly to ``fast_duty`` at FAST_SPEED (m/s of the hips).
    fast_duty: float | None = None

    def __post_init__(self) -> None:
        if len(self.touchdown) != 4 or not all(0.0 <= x < 1.0 for x in self.touchdown):
            raise ValueError(f"gait {self.name}: four touchdown phases in [0, 1) needed")
        if not 0.0 < self.duty < 1.0:
            raise ValueError(f"gait {self.name}: duty must be in (0, 1)")
        for lo, hi in (self.period, self.swing_height):
            if not 0.0 < lo <= hi:
                raise ValueError(f"gait {self.name}: ranges must satisfy 0 < low <= high")
        if self.max_stride <= 0:
            raise ValueError(f"gait {self.name}: max_stride must be > 0")
        if self.fast_duty is not None and not 0.0 < self.fast_duty <= self.duty:
            raise ValueError(f"gait {self.name}: fast_duty must be in (0, duty]")


GAITS: dict[str, Gait] = {
    g.name: g
    for g in (
        # Footfalls RL (LH) 0, FL (LF) 0.25, RR (RH) 0.5, FR (RF) 0.75.
        Gait("step", (0.75, 0.25, 0.5, 0.0), 0.8, (0.8, 1.1), (0.04, 0.06)),
        Gait("trot", (0.0, 0.5, 0.5, 0.0), 0.58, (0.32, 0.45), (0.05, 0.08), 0.24, 0.5),
        Gait("pace", (0.0, 0.5, 0.0, 0.5), 0.58, (0.32, 0.45), (0.05, 0.08), 0.24, 0.5),
        # Footfalls RL 0, RR 0.1, FL 0.4, FR 0.5 (transverse); rotary swaps the front pair.
        # With duty 0.25 all feet are off from 0.75 to 1: the gathered suspension.
        Gait("gallop", (0.5, 0.4, 0.1, 0.0), 0.25, (0.3, 0.36), (0.06, 0.09), 0.22),
        Gait("gallop_rotary", (0.4, 0.5, 0.1, 0.0), 0.25, (0.3, 0.36), (0.06, 0.09), 0.22),
    )
}


def check_gait(name: str) -> None:
    if name != STAND and name not in GAITS:
        raise GaitError(f"unknown gait {name!r} (known: {STAND}, {', '.join(GAITS)})")


def circular_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a - b wrapped to [-0.5, 0.5) (phases are fractions of a stride)."""
    return (np.asarray(a) - np.asarray(b) + 0.5) % 1.0 - 0.5


def rest_phase(touchdown: np.ndarray, duty: float, margin: float = 0.01) -> float | None:
    """Middle of the longest stride-phase window with all four feet down, or None (gallop)."""
    grid = (np.arange(2000) + 0.5) / 2000
    leg = (grid[:, None] - np.asarray(touchdown)[None]) % 1.0
    down = np.all(leg < duty - margin, axis=1)
    if not down.any():
        return None
    if down.all():
        return 0.0
    start = int(np.argmin(down))  # a frame in the air: unroll the circle from there
    rolled = np.roll(down, -start)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], rolled.astype(int), [0]])))
    runs = edges.reshape(-1, 2)
    lo, hi = runs[np.argmax(runs[:, 1] - runs[:, 0])]
    return float(grid[(start + (lo + hi - 1) // 2) % len(grid)])


def best_alignment(new: np.ndarray, old: np.ndarray) -> np.ndarray:
    """``new + c`` (mod 1) for the shift c that moves the legs least from ``old``."""
    shifts = np.arange(100) / 100
    cost = np.abs(circular_diff(new[None] + shifts[:, None], old[None])).sum(axis=1)
    return (new + shifts[int(np.argmin(cost))]) % 1.0


@dataclass(frozen=True)
class SegmentParams:
    """Random per-segment gait parameters (drawn by the generator)."""

    period: float
    swing_height: float

    def __post_init__(self) -> None:
        if not (self.period > 0 and self.swing_height > 0):
            raise ValueError(f"SegmentParams: period and swing_height must be > 0, got {self}")


@dataclass(frozen=True, eq=False)
class GaitSchedule:
    """Per-frame stride phase and per-leg contact state of one clip."""

    phase: np.ndarray  # (T,) global stride phase (cycles)
    frequency: np.ndarray  # (T,) stride frequency (Hz), 0 while standing
    duty: np.ndarray  # (T,)
    swing: np.ndarray  # (T, 4) bool: foot in the air
    progress: np.ndarray  # (T, 4) swing progress in [0, 1] (0 in stance)
    swing_height: np.ndarray  # (T,)


def gait_segments(names: tuple[str, ...]) -> list[tuple[int, int, str]]:
    """Maximal runs of one gait: (first frame, end frame exclusive, name)."""
    out, start = [], 0
    for i in range(1, len(names) + 1):
        if i == len(names) or names[i] != names[start]:
            out.append((start, i, names[start]))
            start = i
    return out


def _fill_params(names, fps, params):
    """Per-frame touchdown phases, duty, base frequency, swing height (blends at changes)."""
    n = len(names)
    segs = gait_segments(names)
    moving = [s for s in segs if s[2] != STAND]
    if len(params) != len(moving):
        raise GaitError(f"need one SegmentParams per moving segment ({len(moving)})")
    touch, duty = np.zeros((n, 4)), np.ones(n)
    base_f, height, drop = np.zeros(n), np.zeros(n), np.zeros(n)
    prev = None  # (end, touchdown, duty, frequency, height, drop) of the last moving segment
    for (start, end, name), p in zip(moving, params, strict=True):
        gait = GAITS[name]
        new = np.array(gait.touchdown)
        f_new = 1.0 / p.period
        if prev is not None and prev[0] == start:
            # Unwrapped (no jump by a whole stride), so leg phases stay continuous.
            new = prev[1] + circular_diff(best_alignment(new, prev[1]), prev[1])
        fast = gait.duty - (gait.fast_duty if gait.fast_duty is not None else gait.duty)
        touch[start:end], duty[start:end] = new, gait.duty
        base_f[start:end], height[start:end] = f_new, p.swing_height
        drop[start:end] = fast
        if prev is not None and prev[0] == start:
            # Blend long enough that no leg phase runs backwards: dphi/dt - do/dt > 0.
            delta = circular_diff(new, prev[1])
            f_min = min(f_new, prev[3])
            seconds = min(2.5, max(0.6, 3.0 * float(np.abs(delta).max()) / f_min))
            window = min(end - start, round(fps * seconds))
            w = smoothstep5(np.arange(window) / max(window, 1))[:, None]
            rows = slice(start, start + window)
            touch[rows] = prev[1] + delta * w
            duty[rows] = prev[2] + (gait.duty - prev[2]) * w[:, 0]
            base_f[rows] = prev[3] + (f_new - prev[3]) * w[:, 0]
            height[rows] = prev[4] + (p.swing_height - prev[4]) * w[:, 0]
            drop[rows] = prev[5] + (fast - prev[5]) * w[:, 0]
        prev = (end, new, gait.duty, f_new, p.swing_height, fast)
    # Standing frames keep the neighbouring moving segment's values (used while settling).
    for start, end, name in segs:
        if name == STAND:
            src = start - 1 if start > 0 else min(end, n - 1)
            touch[start:end], duty[start:end] = touch[src], duty[src]
            base_f[start:end], height[start:end] = base_f[src], height[src]
            drop[start:end] = drop[src]
    return touch, duty, base_f, height, drop


def plan_schedule(
    names: tuple[str, ...],
    foot_speed: np.ndarray,
    fps: float,
    settle_time: float,
    params: list[SegmentParams],
) -> GaitSchedule:
    """Stride phase and contacts for per-frame gait ``names`` and the speed of the hips
    relative to the ground ``foot_speed`` (T,) m/s; ``params`` per moving gait segment."""
    for name in set(names):
        check_gait(name)
    n = len(names)
    touch, duty, base_f, height, drop = _fill_params(names, fps, params)
    duty = duty - drop * np.clip(foot_speed / FAST_SPEED, 0.0, 1.0)
    moving = np.array([name != STAND for name in names])
    # A stop keeps stepping until the ramped velocity has settled to zero.
    settle = round(settle_time * fps) + 1
    last_moving = np.maximum.accumulate(np.where(moving, np.arange(n), -(10**9)))
    active = moving | (np.arange(n) - last_moving <= settle)
    stride = np.array([GAITS[nm].max_stride if nm != STAND else 0.2 for nm in names])
    needed = 1.1 * foot_speed * duty / stride
    freq = np.where(active, np.maximum(base_f, needed), 0.0)
    # Smooth, then restore the minimum: the stride frequency must never drop below `needed`.
    freq = np.where(active, np.maximum(gaussian_smooth(freq, 0.15 * fps), needed), 0.0)
    phase = np.full(n, np.nan)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], active.astype(int), [0]]))).reshape(-1, 2)
    for a, e in edges:
        start = rest_phase(touch[a], duty[a])
        if start is None:
            raise GaitError(f"gait at frame {a} has no phase with all feet down to start from")
        advance = np.concatenate([[0.0], np.cumsum(0.5 * (freq[a + 1 : e] + freq[a : e - 1]))])
        advance /= fps
        if e < n:  # stops before the end: retime so the stride ends with all feet down
            stop = rest_phase(touch[e - 1], duty[e - 1])
            if stop is None:
                raise GaitError(f"gait at frame {e - 1} has no phase with all feet down to stop")
            total = advance[-1]
            target = total + (stop - start - total) % 1.0
            advance = advance * (target / total) if total > 1e-9 else advance
        phase[a:e] = start + advance
    # Standing frames hold the last phase (all feet down); frames before any step hold 0.
    known = np.where(np.isnan(phase), -1, np.arange(n))
    phase = np.where(np.isnan(phase), np.nan_to_num(phase)[np.maximum.accumulate(known)], phase)
    phase[np.maximum.accumulate(known) < 0] = 0.0
    leg = phase[:, None] - touch
    if np.any(np.diff(leg, axis=0)[active[1:] & active[:-1]] < -1e-9):
        raise GaitError("a leg phase runs backwards (gait blend too fast for the stride rate)")
    p = leg % 1.0
    swing = active[:, None] & (p >= duty[:, None])
    air = np.maximum(1.0 - duty[:, None], 1e-9)  # duty is 1 only where nothing moves
    progress = np.where(swing, (p - duty[:, None]) / air, 0.0)
    return GaitSchedule(phase, freq, duty, swing, np.clip(progress, 0.0, 1.0), height)


def ballistic(z0: float, vz0: float, t: np.ndarray) -> np.ndarray:
    """Height of a body in free fall: ``z0 + vz0 t - g t^2 / 2``."""
    return z0 + vz0 * t - 0.5 * GRAVITY * t * t


@dataclass(frozen=True)
class JumpTiming:
    """Frame counts of one jump's phases at ``fps``: crouch, push-off (constant upward
    acceleration), flight (ballistic), landing (constant deceleration), recovery, rest."""

    crouch: int
    push: int
    flight: int
    land: int
    recover: int
    rest: int
    fps: float

    def __post_init__(self) -> None:
        for name in ("crouch", "push", "flight", "land", "recover"):
            if int(getattr(self, name)) < 2:
                raise ValueError(f"JumpTiming.{name} must be at least 2 frames")
        if self.rest < 0 or self.fps <= 0:
            raise ValueError("JumpTiming: rest must be >= 0 and fps > 0")

    @property
    def flight_time(self) -> float:
        return self.flight / self.fps

    @property
    def takeoff_speed(self) -> float:
        """Vertical CoM speed at takeoff for a flight that lands at the takeoff height."""
        return 0.5 * GRAVITY * self.flight_time

    @property
    def frames(self) -> int:
        return self.crouch + self.push + self.flight + self.land + self.recover + self.rest


def jump_profile(timing: JumpTiming, z_rest: float, z_takeoff: float) -> dict[str, np.ndarray]:
    """Vertical CoM height and a unit horizontal displacement profile over one jump.

    ``z`` (F,): rest -> crouch (quintic) -> push-off (constant acceleration up to the takeoff
    speed at ``z_takeoff``) -> flight (ballistic, back to ``z_takeoff``) -> landing (constant
    deceleration) -> recovery to rest. ``s`` (F,): displacement for a horizontal speed of
    1 m/s in flight (accelerating during push-off, decelerating during landing), so the
    horizontal path is ``v * s`` and, like z, ballistic in flight. ``flight`` (F,) bool.
    """
    fps = timing.fps
    vz = timing.takeoff_speed
    t_push, t_land = timing.push / fps, timing.land / fps
    z_crouch = z_takeoff - 0.5 * vz * t_push
    z_land = z_takeoff - 0.5 * vz * t_land
    parts_z, parts_s, parts_f = [], [], []

    def add(z, s, flight=False):
        parts_z.append(z)
        parts_s.append(s)
        parts_f.append(np.full(len(z), flight))

    c = np.arange(timing.crouch) / timing.crouch
    add(z_rest + (z_crouch - z_rest) * smoothstep5(c), np.zeros(timing.crouch))
    tp = np.arange(timing.push) / fps
    add(z_crouch + 0.5 * (vz / t_push) * tp**2, 0.5 * tp**2 / t_push)
    s_takeoff = 0.5 * t_push
    tf = np.arange(timing.flight) / fps
    add(ballistic(z_takeoff, vz, tf), s_takeoff + tf, flight=True)
    s_touch = s_takeoff + timing.flight_time
    tl = np.arange(timing.land) / fps
    add(z_takeoff - vz * tl + 0.5 * (vz / t_land) * tl**2, s_touch + tl - 0.5 * tl**2 / t_land)
    s_end = s_touch + 0.5 * t_land
    r = np.arange(timing.recover) / timing.recover
    add(z_land + (z_rest - z_land) * smoothstep5(r), np.full(timing.recover, s_end))
    add(np.full(timing.rest, z_rest), np.full(timing.rest, s_end))
    # Frame 0 of the flight part is the takeoff instant (feet still down): not airborne.
    flight = np.concatenate(parts_f)
    first = int(np.argmax(flight))
    flight[first] = False
    return {
        "z": np.concatenate(parts_z),
        "s": np.concatenate(parts_s),
        "flight": flight,
        "z_crouch": np.array(z_crouch),
        "z_land": np.array(z_land),
        "s_end": np.array(s_end),
        "vz": np.array(vz),
        "takeoff": np.array(first),
        "touchdown": np.array(first + timing.flight),
    }
