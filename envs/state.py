"""The states the task passes around: simulated robots and reference motions.

Neutral ground between the backends (which produce :class:`SimState`) and the motion
library (which answers queries with :class:`MotionState`); neither imports the other.
Quaternions are wxyz; both base velocities are world-frame (the base angular velocity in the
body frame, what a gyro reads, is ``R.T @ base_ang_vel``).

The fields are numpy arrays, or torch tensors of one device where the state lives on a GPU
(:mod:`quadmimic.assets.array_ops`); :meth:`_Batch.take`, :func:`pack_state` and
:func:`unpack_state` accept both.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadmimic.assets.array_ops import namespace

# Layout of one env's row in a packed state (N, STATE_SIZE): the fields of SimState in order.
STATE_FIELDS = (
    ("base_pos", 3),
    ("base_quat", 4),
    ("joint_pos", 12),
    ("base_lin_vel", 3),
    ("base_ang_vel", 3),
    ("joint_vel", 12),
)
STATE_SLICES: dict[str, slice] = {}
_start = 0
for _name, _size in STATE_FIELDS:
    STATE_SLICES[_name] = slice(_start, _start + _size)
    _start += _size
STATE_SIZE = _start
del _start, _name, _size


class _Batch:
    """A dataclass of arrays whose first axis is the batch."""

    def take(self, rows: Any):
        """The same state for the given rows (indices, a mask or a slice); numpy indices or
        masks also select rows of tensors, on the tensors' device."""
        cls = type(self)
        values = [getattr(self, f.name) for f in dataclasses.fields(self)]
        xp = namespace(values[0])
        if xp is not np and isinstance(rows, (np.ndarray, list)):
            rows = xp.asarray(rows)
        return cls(*(value[rows] for value in values))


@dataclass
class SimState(_Batch):
    """Generalized state of N robots; the schema the reference clips also use."""

    base_pos: np.ndarray  # (N, 3)
    base_quat: np.ndarray  # (N, 4)
    joint_pos: np.ndarray  # (N, 12)
    base_lin_vel: np.ndarray  # (N, 3)
    base_ang_vel: np.ndarray  # (N, 3)
    joint_vel: np.ndarray  # (N, 12)


@dataclass(frozen=True, eq=False)
class MotionState(_Batch):
    """Reference state of B queries: the SimState fields plus FK-derived quantities."""

    base_pos: np.ndarray  # (B, 3)
    base_quat: np.ndarray  # (B, 4) wxyz
    joint_pos: np.ndarray  # (B, 12)
    base_lin_vel: np.ndarray  # (B, 3) world
    base_ang_vel: np.ndarray  # (B, 3) world
    joint_vel: np.ndarray  # (B, 12)
    base_rot: np.ndarray  # (B, 3, 3)
    com: np.ndarray  # (B, 3)
    feet: np.ndarray  # (B, 4, 3)

    def sim_state(self) -> SimState:
        """The reference as a simulator state (to start an episode on it)."""
        return SimState(*(getattr(self, name) for name, _ in STATE_FIELDS))


def pack_state(state: SimState) -> np.ndarray:
    """(N, STATE_SIZE) float64 rows of a SimState, fields in STATE_FIELDS order."""
    xp = namespace(state.base_pos)
    return xp.concatenate(
        [xp.asarray(getattr(state, name), dtype=xp.float64) for name, _ in STATE_FIELDS], axis=1
    )


def unpack_state(rows: np.ndarray) -> SimState:
    """A SimState with copies of the fields of (N, STATE_SIZE) rows."""
    return SimState(*(_copy(rows[:, STATE_SLICES[name]]) for name, _ in STATE_FIELDS))


def _copy(array):
    return array.copy() if isinstance(array, np.ndarray) else array.clone()


def check_saved_arrays(
    state: dict[str, np.ndarray], expected: dict[str, tuple[tuple[int, ...], str]]
) -> None:
    """``ValueError`` unless each ``state[key]`` has the shape and dtype kind of
    ``expected[key]`` (and, for floats, is finite): what a checkpoint's env state must pass
    before any of it is loaded."""
    for key, (shape, kind) in expected.items():
        value = np.asarray(state.get(key))
        if value.shape != shape or value.dtype.kind != kind:
            raise ValueError(f"env state {key}: expected {kind} {shape}, got {value.shape}")
        if kind == "f" and not np.isfinite(value).all():
            raise ValueError(f"env state {key} is not finite")
