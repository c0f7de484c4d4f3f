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
