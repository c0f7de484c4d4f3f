"""Frozen, validated configuration of the imitation task, with dotted-key overrides.

Every number of the paper's Sec. III-B lives here with its default; nothing is a string that
gets evaluated. ``override(cfg, {"reward.com_weight": 0.5, "sim.friction": 0.3})`` returns a
new config; an unknown key or an invalid value raises :class:`ConfigError` naming the key.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, get_args, get_origin

from quadmimic.assets.validation import (
    NEW_SWITCH,
    ConfigError,
    bounded,
    check_fields,
    require,
    shown,
)
from quadmimic.envs.randomization import RandomizationConfig
from quadmimic.envs.sampling import StartSamplingConfig

PAPER_REFERENCE_OFFSETS = (-1.0, -0.5, -0.2, -0.02, 0.02, 0.2, 0.5, 1.0)

# The bounds of the task's numbers, each with why (printed in the error a bad value raises).
_WEIGHT = bounded(0.0, 1e3, "a reward weight; the paper's are below 1, 1e3 leaves room to sweep")
_SENSITIVITY = bounded(0.0, 1e4, "1/m² or 1/rad²: 1e4 halves the term at 1 cm, finer than tracking")
TIMESTEP_BOUND = bounded(1e-4, 0.01, "physics step (s): 10 kHz to 100 Hz; finer never ends a step")
CONTROL_DT_BOUND = bounded(1e-3, 0.1, "control period (s): 1 kHz to 10 Hz")
MAX_NUM_ENVS = 16384
"""Envs of one batch: memory (each holds a physics model and its observation history)."""
MAX_ACTION_FILTER_WINDOW = 50
"""Control steps averaged at most: 50 steps = 1 s at 50 Hz; a longer filter is no policy."""
MAX_EPISODE_LENGTH_S = 3600.0
"""An hour: the longest clip is 40 s, and the step counters must stay small integers."""
MAX_REFERENCE_OFFSET_S = 10.0
"""Seconds of look-ahead or look-behind: the paper's window is ±1 s, a clip lasts 10 s."""


@dataclass(frozen=True)
class RewardConfig:
    """r = w1 exp(-k1 |x̄-x|²) + w2 exp(-k2 |R̄-R|²_F) + w3 exp(-k3 |ē-e|²) (paper Eq. 1).

    Every constant is the paper's; ``bench sweep reward_weights`` searches around them.
    """

    com_weight: float = field(default=0.7, metadata=_WEIGHT)
    """w1, the CoM term's weight (paper): the largest, where the body goes is the motion."""
    orientation_weight: float = field(default=0.5, metadata=_WEIGHT)
    """w2, the base orientation term's weight (paper)."""
    feet_weight: float = field(default=0.15, metadata=_WEIGHT)
    """w3, the feet term's weight (paper): the smallest, feet follow the body's path."""
    com_sensitivity: float = field(default=12.5, metadata=_SENSITIVITY)
    """k1 (1/m², paper): the CoM term halves at an error of about 0.24 m."""
    orientation_sensitivity: float = field(default=20.0, metadata=_SENSITIVITY)
    """k2 (paper): the orientation term halves at a squared Frobenius error of about 0.035,
    a rotation of about 7.5°."""
    feet_sensitivity: float = field(default=40.0, metadata=_SENSITIVITY)
    """k3 (1/m², on the sum over the four feet; paper): the feet term halves at 0.017 m², one
    foot 0.13 m off or all four 0.066 m."""

    def __post_init__(self) -> None:
        check_fields(self, "reward.")

    @property
    def maximum(self) -> float:
        return self.com_weight + self.orientation_weight + self.feet_weight


@dataclass(frozen=True)
class SimConfig:
    """Physics settings shared by every backend (what each maps to: README, "The robot")."""

    timestep: float = field(default=0.002, metadata=TIMESTEP_BOUND)
    """Physics step (s), 10 substeps per control step: the coarsest step whose replay of a
    reference stays close to a much finer one (tests/envs/test_timestep.py holds the bounds;
    README the comparison with MuJoCo's default and the paper's 1 kHz)."""
    control_dt: float = field(default=0.02, metadata=CONTROL_DT_BOUND)
    """Control period (s): the paper's 50 Hz policy. A multiple of ``timestep``."""
    friction: float = field(
        default=0.8, metadata=bounded(0.0, 10.0, "μ: rubber on concrete is ~1", lo_open=True)
    )
    """Foot-ground friction μ: the paper trains at 0.8 and evaluates robustness at 0.3 and 1.5."""
    kp: float = field(
        default=50.0,
        metadata=bounded(0.0, 1e4, "N·m/rad: stiffer is unstable at any timestep", lo_open=True),
    )
    """Position gain of every joint's PD servo (N·m/rad): the policy acts through it. The paper
    does not give its gains; these are the suite's one actuator model for every backend."""
    kd: float = field(default=2.0, metadata=bounded(0.0, 1e3, "N·m·s/rad: 500x the default"))
    """Damping of the PD servos (N·m·s/rad). Large for the light calves, hence MuJoCo's
    ``implicitfast`` integration."""
    contact_timeconst: float = field(
        default=0.005, metadata=bounded(0.0, 1.0, "s: a softer contact lets the feet sink")
    )
    """MuJoCo's contact time constant (solref, s): as stiff as stability allows (it must be
    >= 2 x ``timestep``), so standing feet sink millimetres, not centimetres. PyBullet's
    contact is rigid and ignores it."""
    num_threads: int = field(default=2, metadata=bounded(1, 256, "threads or processes"))
    """Threads (MuJoCo) or worker processes (PyBullet) that step the batch: one per core
    of the 2-core machine this suite is measured on."""

    def __post_init__(self) -> None:
        check_fields(self, "sim.")
        ratio = self.control_dt / self.timestep
        require(
            self.control_dt > 0 and abs(ratio - round(ratio)) < 1e-6,
            f"sim.control_dt ({self.control_dt}) must be a multiple of "
            f"sim.timestep ({self.timestep})",
        )
        require(
            0.0 < self.friction <= 10.0, f"sim.friction must be in (0, 10], got {self.friction}"
        )
        require(
            self.kp > 0 and self.kd >= 0,
            f"sim.kp must be > 0 and sim.kd >= 0, got {self.kp}, {self.kd}",
        )
        require(
            self.contact_timeconst >= 2.0 * self.timestep - 1e-12,
            f"sim.contact_timeconst ({self.contact_timeconst}) must be >= 2 x sim.timestep "
            f"({self.timestep}) for a stable contact; raise it together with the timestep",
        )
        require(self.num_threads >= 1, f"sim.num_threads must be >= 1, got {self.num_threads}")

    @property
    def substeps(self) -> int:
        return round(self.control_dt / self.timestep)


@dataclass(frozen=True)
class TerminationConfig:
    """Episode ends on tracking error, on top of the paper's contact rule (off in the paper).

    A policy that falls behind its reference keeps "surviving" under contact-only termination
    and learns to stand; ending the episode once the robot is far from the reference cuts
    those samples off, as PHC (body distance > 0.5 m), DeepMimic and mjlab's tracking task
    (anchor height and orientation) do. ``None`` disables a bound.
    """

    com_error: float | None = field(
        default=None, metadata=bounded(0.0, 100.0, "m: farther is never reached", lo_open=True)
    )
    """End when the CoM is farther than this from the reference CoM (m)."""
    orientation_error: float | None = field(
        default=None,
        metadata=bounded(0.0, math.pi, "rad: a rotation is at most π", lo_open=True),
    )
    """End when the base is rotated more than this from the reference (geodesic, rad)."""
    feet_error: float | None = field(
        default=None,
        metadata=bounded(0.0, 10.0, "m: farther is never reached", lo_open=True, **NEW_SWITCH),
    )
    """End when the mean foot distance from the reference feet exceeds this (m): the
    end-effector bound of DeepMimic-style tracking, for clips whose body the policy follows
    while its feet drift (fast gaits)."""

    def __post_init__(self) -> None:
        check_fields(self, "termination.")

    @property
    def active(self) -> bool:
        return any(v is not None for v in (self.com_error, self.orientation_error, self.feet_error))


@dataclass(frozen=True)
class TaskConfig:
    """The motion-imitation task (paper Sec. III-B)."""

    reference_offsets: tuple[float, ...] = field(
        default=PAPER_REFERENCE_OFFSETS,
        metadata=bounded(
            -MAX_REFERENCE_OFFSET_S, MAX_REFERENCE_OFFSET_S, "s: the window is ±1 s (paper)"
        ),
    )
    """Times (s) around now at which the observation shows the reference: the paper's past and
    future window, with no current frame; ``(0.0,)`` is the current-frame ablation."""
    action_mode: Literal["nominal", "reference"] = "nominal"
    """``nominal``: actions are offsets from the fixed nominal pose (paper); ``reference``:
    offsets from the reference's joint angles (the action-prior ablation)."""
    action_filter_window: int = field(
        default=2, metadata=bounded(1, MAX_ACTION_FILTER_WINDOW, "control steps: 50 = 1 s")
    )
    """Actions averaged over this many control steps before they become PD targets (paper:
    2), which smooths the 50 Hz targets."""
    episode_length_s: float = field(
        default=10.0,
        metadata=bounded(0.0, MAX_EPISODE_LENGTH_S, "s: at most an hour", lo_open=True),
    )
    """Length of a training episode (s): the paper's clip length."""
    reference_state_init: bool = True
    """Start a training episode at a random time of its clip with the reference's velocities
    (reference state initialisation), so late parts of a clip are practised from the start;
    False starts at t = 0, as evaluation does."""
    early_termination: bool = True
    """End an episode at any contact but foot-ground (paper): a fall is not imitated."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """The constants of the reward (paper Eq. 1)."""
    sim: SimConfig = field(default_factory=SimConfig)
    """Physics settings every backend honours."""
    observation_frame: Literal["world", "heading"] = field(default="world", metadata=NEW_SWITCH)
    """``world``: positions, orientations and the CoM velocity in the origin frame (paper).
    ``heading``: robot and reference quantities relative to the robot, in the yaw frame of its
    base (the robot's CoM becomes its height, the reference CoM a vector from the robot's
    CoM, rotations lose the robot's yaw), so a clip's observation stays bounded however far
    the clip travels, and a path walked east looks like the same path walked north. The
    body-frame reference of DeepMimic, PHC and mjlab's tracking task."""
    termination: TerminationConfig = field(default_factory=TerminationConfig, metadata=NEW_SWITCH)
    """Tracking-error bounds that end an episode on top of the contact rule (off: the paper)."""
    start_sampling: StartSamplingConfig = field(
        default_factory=StartSamplingConfig, metadata=NEW_SWITCH
    )
    """Where in its clip a training episode starts (uniform: the paper)."""
    randomization: RandomizationConfig = field(
        default_factory=RandomizationConfig, metadata=NEW_SWITCH
    )
    """Domain randomisation drawn per episode (all off: the paper)."""

    def __post_init__(self) -> None:
        check_fields(self, "")
        latency = self.randomization.latency_ms_range
        steps = [ms / 1000.0 / self.sim.control_dt for ms in latency or ()]
        require(
            all(abs(k - round(k)) < 1e-6 for k in steps),
            f"task.randomization.latency_ms_range {latency} must be multiples of the control "
            f"period ({self.sim.control_dt * 1000:g} ms): latency is whole control steps",
        )
        require(
            self.observation_frame in ("world", "heading"),
            f"observation_frame must be 'world' or 'heading', got {self.observation_frame!r}",
        )
        offsets = self.reference_offsets
        require(len(offsets) >= 1, "reference_offsets must name at least one offset")
        require(
            all(math.isfinite(o) for o in offsets), f"reference_offsets must be finite: {offsets}"
        )
        require(
            list(offsets) == sorted(set(offsets)),
            f"reference_offsets must be increasing: {offsets}",
        )
        require(
            self.action_mode in ("nominal", "reference"),
            f"action_mode must be 'nominal' or 'reference', got {self.action_mode!r}",
        )
        require(
            self.action_filter_window >= 1,
            f"action_filter_window must be >= 1, got {self.action_filter_window}",
        )
        require(
            self.max_episode_steps >= 1,
            f"episode_length_s ({self.episode_length_s}) must last at least one control step "
            f"(sim.control_dt = {self.sim.control_dt})",
        )

    @property
    def max_episode_steps(self) -> int:
        return round(self.episode_length_s / self.sim.control_dt)


def to_dict(config: Any) -> dict[str, Any]:
    """Nested plain dict (JSON-ready) of a config dataclass."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        out[f.name] = (
            to_dict(value)
            if dataclasses.is_dataclass(value)
            else (list(value) if isinstance(value, tuple) else value)
        )
    return out


def hash_dict(config: Any) -> dict[str, Any]:
    """:func:`to_dict` without the switches (``NEW_SWITCH``) that still hold their default."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if f.metadata.get("omit_default_from_hash") and value == _default_of(f):
            continue
        out[f.name] = (
            hash_dict(value)
            if dataclasses.is_dataclass(value)
            else (list(value) if isinstance(value, tuple) else value)
        )
    return out


def _default_of(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    return f.default_factory()  # type: ignore[misc]


def from_dict(cls: type, data: Mapping[str, Any], prefix: str = "") -> Any:
    """Build ``cls`` from a nested dict, rejecting unknown keys."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        if key not in names:
            raise ConfigError(_unknown(prefix + key, [prefix + n for n in names]))
        hint = hints[key]
        if dataclasses.is_dataclass(hint):
            require(isinstance(value, Mapping), f"{prefix}{key} must be a mapping")
            kwargs[key] = from_dict(hint, value, f"{prefix}{key}.")
        else:
            kwargs[key] = _coerce(prefix + key, hint, value)
    return cls(**kwargs)


def override(config: Any, overrides: Mapping[str, Any]) -> Any:
    """A copy of ``config`` with dotted keys replaced; values may be strings from a CLI."""
    for dotted, value in overrides.items():
        config = _set(config, dotted.split("."), value, "")
    return config


def parse_overrides(items: list[str]) -> dict[str, str]:
    """``["reward.com_weight=0.5", ...]`` -> dict (values stay strings until coerced)."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        require(bool(sep) and bool(key), f"override {item!r} is not of the form key=value")
        out[key.strip()] = value.strip()
    return out


def keys(config: Any, prefix: str = "") -> list[str]:
    out = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            out += keys(value, f"{prefix}{f.name}.")
        else:
            out.append(prefix + f.name)
    return out


def _set(config: Any, path: list[str], value: Any, prefix: str) -> Any:
    names = {f.name for f in dataclasses.fields(config)}
    head = path[0]
    if head not in names:
        raise ConfigError(_unknown(prefix + ".".join(path), keys(config, prefix)))
    current = getattr(config, head)
    if len(path) > 1:
        if not dataclasses.is_dataclass(current):
            raise ConfigError(
                f"{prefix}{head} is a value, not a section: cannot set {'.'.join(path)}"
            )
        new = _set(current, path[1:], value, f"{prefix}{head}.")
    elif dataclasses.is_dataclass(current):
        raise ConfigError(
            f"{prefix}{head} is a section; set one of its keys, e.g. "
            f"{keys(current, prefix + head + '.')[0]}"
        )
    else:
        new = _coerce(prefix + head, typing.get_type_hints(type(config))[head], value)
    try:
        return dataclasses.replace(config, **{head: new})
    except ConfigError:
        raise
    except TypeError as exc:
        raise ConfigError(f"{prefix}{head}: {exc}") from exc


def _unknown(key: str, valid: list[str]) -> str:
    close = difflib.get_close_matches(key, valid, n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    return f"unknown config key {key!r}{hint} (valid keys: {', '.join(sorted(valid))})"


def _coerce(key: str, hint: Any, value: Any) -> Any:
    """Convert ``value`` (possibly a CLI string) to the annotated type, or raise."""
    origin = get_origin(hint)
    try:
        if origin is Literal:
            choices = get_args(hint)
            require(value in choices, f"{key} must be one of {choices}, got {value!r}")
            return value
        if origin is tuple:
            items = value
            if isinstance(value, str):
                text = value.strip().strip("()[]")
                items = [v for v in text.split(",") if v.strip()] if text else []
            (item_type, *_rest) = get_args(hint)
            return tuple(_coerce(key, item_type, v) for v in items)
        if origin in (typing.Union, types.UnionType):
            options = [a for a in get_args(hint) if a is not type(None)]
            if value is None or (isinstance(value, str) and value.lower() == "none"):
                require(type(None) in get_args(hint), f"{key} may not be None")
                return None
            return _coerce(key, options[0], value)
        if hint is bool:
            if isinstance(value, str):
                lowered = value.lower()
                require(
                    lowered in ("true", "false", "1", "0", "yes", "no"),
                    f"{key} must be a boolean, got {value!r}",
                )
                return lowered in ("true", "1", "yes")
            require(isinstance(value, bool), f"{key} must be a boolean, got {value!r}")
            return value
        if hint is int:
            require(not isinstance(value, bool), f"{key} must be an integer, got {value!r}")
            as_float = float(value)
            require(as_float.is_integer(), f"{key} must be an integer, got {value!r}")
            return int(as_float)
        if hint is float:
            require(not isinstance(value, bool), f"{key} must be a number, got {value!r}")
            return float(value)
        if hint is str:
            return str(value)
    except (TypeError, ValueError, OverflowError) as exc:
        # OverflowError: a JSON integer beyond a float (10**400) read as a number.
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{key}: cannot read {shown(value)} as {hint}") from exc
    raise ConfigError(f"{key}: unsupported config type {hint}")
