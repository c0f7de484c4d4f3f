"""Domain randomisation of the task (``task.randomization.*``): which terms are drawn, from what.

Every term is off by default (``None``), and the paper trains without any, so its runs keep
their config hashes (the section and each field are ``NEW_SWITCH``es). A term that is on is
drawn per episode, at reset, from the env's seeded generator; a term that is off draws
nothing, so the generator's stream, and with it every result, is the one without the term.
The physical terms reach the backend through
:meth:`~quadmimic.envs.backends.base.PhysicsBackend.set_env_params`; latency, observation
noise and pushes are the task's own (:mod:`quadmimic.envs.randomizer`), written once for every
backend.

:data:`RANDOMIZED` is the suite's recipe of ranges (``agents.recipes``, ``randomized``), with
why each range.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from quadmimic.assets.validation import NEW_SWITCH, bounded, check_fields, require


def _range(lo: float, hi: float, why: str, **kw: Any) -> dict[str, Any]:
    return bounded(lo, hi, why, **kw, **NEW_SWITCH)


RANGES = (
    "friction_range",
    "added_mass_range",
    "com_offset_range",
    "kp_scale_range",
    "kd_scale_range",
    "motor_strength_range",
    "latency_ms_range",
    "push_velocity_range",
)
PHYSICAL = RANGES[:6]
"""The terms that change the simulated robot or ground (the backend's per-env parameters)."""


@dataclass(frozen=True)
class RandomizationConfig:
    """Per-episode draws of physics, latency, sensing and disturbances (all off: the paper).

    Each ``*_range`` is ``(lo, hi)``, drawn uniformly per env and episode, or ``None`` (off);
    ``lo == hi`` fixes the value (what a robustness grid evaluates at).
    """

    friction_range: tuple[float, ...] | None = field(
        default=None, metadata=_range(0.0, 10.0, "μ: rubber on concrete is ~1", lo_open=True)
    )
    """Foot-ground friction μ, replacing ``sim.friction`` for the episode."""
    added_mass_range: tuple[float, ...] | None = field(
        default=None, metadata=_range(-3.0, 10.0, "kg on the 4.7 kg trunk: it stays > 1 kg")
    )
    """Mass added to the trunk (kg): a payload, or a battery lighter than the model's."""
    com_offset_range: tuple[float, ...] | None = field(
        default=None, metadata=_range(-0.1, 0.1, "m: the trunk is 0.27 m long")
    )
    """Shift of the trunk's centre of mass (m, trunk frame), drawn per axis (x, y, z) from
    this range; mass and inertia about the centre of mass are kept. Both backends: PyBullet
    cannot move a link's inertial frame (``changeDynamics`` has no such argument), so it
    rebuilds the env's robot from a URDF with the trunk's CoM moved whenever the draw changes
    (about 10 ms per reset, :mod:`~quadmimic.envs.backends.pybullet_com`)."""
    kp_scale_range: tuple[float, ...] | None = field(
        default=None, metadata=_range(0.0, 10.0, "x sim.kp", lo_open=True)
    )
    """Factor on the PD position gain ``sim.kp``, one per env for all joints."""
    kd_scale_range: tuple[float, ...] | None = field(
        default=None, metadata=_range(0.0, 10.0, "x sim.kd")
    )
    """Factor on the PD damping ``sim.kd``, one per env for all joints."""
    motor_strength_range: tuple[float, ...] | None = field(
        default=None, metadata=_range(0.0, 2.0, "x the torque the motor gives", lo_open=True)
    )
    """Factor on the torque every motor delivers, its effort limit included: RMA's motor
    strength (a weaker motor is a weaker PD servo that also saturates earlier)."""
    latency_ms_range: tuple[float, ...] | None = field(
        default=None, metadata=_range(0.0, 200.0, "ms: 10 control steps at 50 Hz")
    )
    """Action latency (ms): the PD target applied is the one of k control steps ago, k drawn
    uniformly from the whole steps in this range. Both ends must be multiples of
    ``sim.control_dt`` (at 50 Hz, 0–20 ms is a delay of 0 or 1 step); a delay inside a
    control step would need per-substep targets, which the backends do not take."""
    observation_noise: float | None = field(
        default=None, metadata=_range(0.0, 1.0, "std in the observation's units", lo_open=True)
    )
    """Standard deviation of Gaussian noise added to the robot part of every observation the
    policy sees (the reference window is known exactly), drawn every step."""
    push_velocity_range: tuple[float, ...] | None = field(
        default=None, metadata=_range(0.0, 5.0, "m/s: a hard shove is ~1 m/s")
    )
    """Pushes: the base's linear velocity jumps by this much (m/s), horizontally, in a
    uniformly drawn direction, at random times (``push_interval_s``)."""
    push_interval_s: float = field(
        default=2.0, metadata=_range(0.02, 60.0, "s: from every control step to a minute")
    )
    """Mean time between pushes (s): each wait is drawn uniformly in [0.5, 1.5] x this, the
    first from the episode's start. 2 s puts at least one push into the 4 s smoke clips."""

    def __post_init__(self) -> None:
        check_fields(self, "task.randomization.")
        for name in RANGES:
            value = getattr(self, name)
            if value is None:
                continue
            require(
                len(value) == 2 and value[0] <= value[1],
                f"task.randomization.{name} must be (lo, hi) with lo <= hi, got {value}",
            )

    @property
    def enabled(self) -> bool:
        """True when any term is drawn."""
        return self.physical or any(
            getattr(self, n) is not None
            for n in ("latency_ms_range", "observation_noise", "push_velocity_range")
        )

    @property
    def physical(self) -> bool:
        """True when the backend's per-env parameters are drawn."""
        return any(getattr(self, n) is not None for n in PHYSICAL)


RANDOMIZED: Mapping[str, Any] = MappingProxyType(
    {
        # legged_gym (Rudin et al. 2022) draws 0.5–1.25; down to 0.4 covers wet or dusty
        # floors, and the paper's 0.3 and 1.5 stay outside: the grid tests extrapolation.
        "task.randomization.friction_range": (0.4, 1.25),
        # legged_gym's ±1 kg on the base: a payload of a fifth of the A1's trunk.
        "task.randomization.added_mass_range": (-1.0, 1.0),
        # No CoM shift: the recipe was fixed (and its runs made) while PyBullet could not
        # move one, and on PyBullet each new draw rebuilds the robot (~10 ms a reset).
        # Legged-robot work shifts it 2–5 cm (Walk These Ways, mjlab's velocity task): add
        # task.randomization.com_offset_range=[-0.03,0.03] (either backend).
        # ±10 % on the gains: the servo's gains are set in firmware, but its delivered
        # stiffness depends on temperature and gearbox friction (RMA, legged_gym).
        "task.randomization.kp_scale_range": (0.9, 1.1),
        "task.randomization.kd_scale_range": (0.9, 1.1),
        # RMA's 0.9–1.1 motor strength.
        "task.randomization.motor_strength_range": (0.9, 1.1),
        # 0–20 ms: the A1's measured control-loop delay is 10–20 ms; one 50 Hz step.
        "task.randomization.latency_ms_range": (0.0, 20.0),
        # 1 cm, 0.01 rad, 0.01 m/s: IMU and encoder noise of the order of their resolution.
        "task.randomization.observation_noise": 0.01,
        # Up to 0.5 m/s every ~2 s: the shoves of legged_gym (1 m/s every 15 s), milder and
        # more often, since the clips are 4–10 s long.
        "task.randomization.push_velocity_range": (0.0, 0.5),
    }
)
"""The suite's randomised-training ranges (the ``randomized`` recipe); each says why."""
