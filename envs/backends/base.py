"""The contract between the task and a physics engine.

A backend only simulates: it holds N robots, accepts a generalized state, applies PD targets
for one control step and says which contacts happened. Observation, reward, termination and
clip sampling live in the task and are written once for every backend.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from quadmimic.envs.state import SimState


@dataclass
class StepContacts:
    """What happened during one control step, per env."""

    bad_contact: np.ndarray  # (N,) bool: a contact other than foot-ground at any substep
    foot_contact: np.ndarray  # (N, 4) bool: foot-ground contact at the last substep
    diverged: np.ndarray  # (N,) bool: NaN or runaway state; the env must be reset


class PhysicsBackend(Protocol):
    """What a simulator provides. Implementations import their engine lazily."""

    num_envs: int
    hidden_state: bool
    """True when ``set_state`` leaves engine caches (PyBullet's contact warm starts) that the
    next steps read: then only a new backend, or a physics snapshot, repeats a computation."""

    def set_state(self, env_ids: np.ndarray, state: SimState) -> None:
        """Overwrite the state of the given envs (``state`` has len(env_ids) rows)."""

    def get_state(self) -> SimState:
        """The current state of all envs."""

    def step(self, targets: np.ndarray) -> StepContacts:
        """Hold PD targets (N, 12) for one control step (all substeps)."""

    def set_env_params(self, env_ids: np.ndarray, params: EnvParams) -> None:
        """Give envs ``env_ids`` their own ground and robot parameters (``params`` has one
        row per id); until called, every env has the nominal ones of :class:`BackendParams`."""

    def add_base_velocity(self, env_ids: np.ndarray, delta: np.ndarray) -> None:
        """Add ``delta`` (len(env_ids), 3) to the base's linear velocity (world frame, m/s),
        touching nothing else of the state: a push."""

    def close(self) -> None:
        """Release engine resources."""


class ExactStateBackend(Protocol):
    """A backend that saves its whole simulator state as one array (optional).

    :meth:`~quadmimic.envs.batched_env.BatchedImitationEnv.state_dict` uses it to make a
    resumed run step exactly as the uninterrupted one; without it (or when a snapshot cannot
    be used) a run resumes from its :class:`SimState`, the same robot state up to rounding and
    the engine's hidden caches (contact warm starts).
    """

    def physics_snapshot(self) -> np.ndarray:
        """A copy of every env's full simulator state (MuJoCo: (N, nstate) float64; PyBullet:
        authenticated world files, uint8)."""

    def load_physics_snapshot(self, snapshot: np.ndarray) -> bool:
        """Restore what :meth:`physics_snapshot` returned; False when this snapshot cannot be
        used here (the caller then sets every env's generalized state)."""


ENV_PARAM_FIELDS = (
    "friction",
    "added_mass",
    "com_offset",
    "kp_scale",
    "kd_scale",
    "motor_strength",
)


@dataclass(frozen=True, eq=False)
class EnvParams:
    """Per-env physical parameters, one row per env (what domain randomisation draws).

    The nominal row (:meth:`nominal`) is the robot of :class:`BackendParams`: set on an env,
    it changes nothing of what that env computes.
    """

    friction: np.ndarray
    """(n,) foot-ground friction μ."""
    added_mass: np.ndarray
    """(n,) kg added to the trunk."""
    com_offset: np.ndarray
    """(n, 3) shift of the trunk's centre of mass in its link frame (m)."""
    kp_scale: np.ndarray
    """(n,) factor on the PD position gain."""
    kd_scale: np.ndarray
    """(n,) factor on the PD damping."""
    motor_strength: np.ndarray
    """(n,) factor on the delivered torque and its limit."""

    @classmethod
    def nominal(cls, n: int, friction: float) -> EnvParams:
        """``n`` rows of the unrandomised robot on ground of friction ``friction``."""
        ones = np.ones(n)
        return cls(ones * friction, np.zeros(n), np.zeros((n, 3)), ones, ones.copy(), ones.copy())

    def take(self, ids: np.ndarray) -> EnvParams:
        """The rows ``ids`` (copies)."""
        return EnvParams(*(getattr(self, f)[ids].copy() for f in ENV_PARAM_FIELDS))

    def to_array(self) -> np.ndarray:
        """(n, 8) float64: friction, added mass, CoM offset (3), kp, kd, strength."""
        columns = [getattr(self, f).reshape(len(self.friction), -1) for f in ENV_PARAM_FIELDS]
        return np.concatenate(columns, axis=1).astype(np.float64)

    @classmethod
    def from_array(cls, rows: np.ndarray) -> EnvParams:
        """Inverse of :meth:`to_array`."""
        rows = np.asarray(rows, dtype=np.float64)
        if rows.ndim != 2 or rows.shape[1] != 8:
            raise ValueError(f"env params must be (n, 8), got {rows.shape}")
        r = rows.copy()
        return cls(r[:, 0], r[:, 1], r[:, 2:5], r[:, 5], r[:, 6], r[:, 7])

    def __setitem__(self, ids: np.ndarray, other: EnvParams) -> None:
        for f in ENV_PARAM_FIELDS:
            getattr(self, f)[ids] = getattr(other, f)


@dataclass(frozen=True)
class BackendParams:
    """Simulation settings every backend honours: :class:`~quadmimic.envs.config.SimConfig`'s
    (whose fields say why they have their values), plus the divergence limit."""

    timestep: float
    """Physics step (s)."""
    substeps: int
    """Physics steps per control step."""
    friction: float
    """Foot-ground friction μ."""
    kp: float
    """PD position gain (N·m/rad)."""
    kd: float
    """PD damping (N·m·s/rad)."""
    contact_timeconst: float
    """MuJoCo's contact time constant (s)."""
    num_threads: int
    """Threads or worker processes stepping the batch."""
    max_joint_speed: float = 1000.0
    """A generalized velocity beyond this (rad/s, m/s) means the simulation diverged: far above
    what the motors reach (``a1.MOTOR_SPEED_LIMIT``), so only a runaway state crosses it."""

    @classmethod
    def from_sim_config(cls, sim) -> BackendParams:
        """The backend settings of a :class:`~quadmimic.envs.config.SimConfig`."""
        return cls(
            sim.timestep,
            sim.substeps,
            sim.friction,
            sim.kp,
            sim.kd,
            sim.contact_timeconst,
            sim.num_threads,
        )
