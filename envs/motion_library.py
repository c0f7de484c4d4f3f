"""All clips packed into flat arrays plus offsets, queried in batch by (clip ids, times).

The one piece of the reference motions on the step path: clips are made offline
(:mod:`quadmimic.assets.motions`) and only read here.

Derived quantities (CoM, rotation matrix, feet by forward kinematics; velocities by finite
differences) are computed once at construction for every frame of every clip.

:meth:`MotionLibrary.query` takes numpy arrays or torch tensors; for tensors it reads a copy
of the packed arrays on their device (:meth:`MotionLibrary.tables`, made once per device and
dtype) and answers with tensors there.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadmimic.assets.array_ops import namespace
from quadmimic.assets.motions.clip import MotionClip, load_clip
from quadmimic.assets.motions.clipsets import load_clip_set
from quadmimic.assets.robot.kinematics import forward_kinematics
from quadmimic.assets.robot.model import RobotDescription, load_robot
from quadmimic.assets.robot.rotations import quat_slerp, quat_to_matrix, quat_to_rotvec_delta
from quadmimic.envs.state import MotionState


@dataclass(frozen=True, eq=False)
class LibraryTables:
    """What :meth:`MotionLibrary.query` reads, as arrays of one library and device."""

    fps: Any  # (C,) floats
    num_frames: Any  # (C,) int64
    start: Any  # (C,) int64: row of each clip's first frame
    duration: Any  # (C,) floats (s)
    base_quat: Any  # (F, 4) floats
    linear: Any  # (F, 48) floats: everything that interpolates linearly


class MotionLibrary:
    """A packed set of clips. ``query`` clamps times before the start and after the end."""

    def __init__(self, clips: Sequence[MotionClip], robot: RobotDescription | None = None):
        if len(clips) == 0:
            raise ValueError("a MotionLibrary needs at least one clip")
        self.robot = robot or load_robot()
        self.clips = tuple(clips)
        self.names = tuple(c.name for c in clips)
        self.motion_types = tuple(c.motion_type for c in clips)
        self.num_frames = np.array([c.num_frames for c in clips])
        self.fps = np.array([c.fps for c in clips])
        self.start = np.concatenate([[0], np.cumsum(self.num_frames)[:-1]])
        self.duration = (self.num_frames - 1) / self.fps
        self.base_pos = np.concatenate([c.root_pos for c in clips])
        self.base_quat = np.concatenate([c.root_quat for c in clips])
        self.joint_pos = np.concatenate([c.joint_pos for c in clips])
        kin = forward_kinematics(self.robot, self.base_pos, self.base_quat, self.joint_pos)
        self.base_rot, self.com, self.feet = kin.base_rot, kin.com, kin.feet
        self.base_lin_vel = np.empty_like(self.base_pos)
        self.base_ang_vel = np.empty_like(self.base_pos)
        self.joint_vel = np.empty_like(self.joint_pos)
        for i, clip in enumerate(clips):
            rows = slice(self.start[i], self.start[i] + clip.num_frames)
            self.base_lin_vel[rows] = _gradient(clip.root_pos, clip.fps)
            self.joint_vel[rows] = _gradient(clip.joint_pos, clip.fps)
            self.base_ang_vel[rows] = _angular_velocity(clip.root_quat, clip.fps)
        # Everything that interpolates linearly, side by side, so a query is one gather + lerp.
        self._linear = np.concatenate(
            [
                self.base_pos,
                self.joint_pos,
                self.base_lin_vel,
                self.base_ang_vel,
                self.joint_vel,
                self.com,
                self.feet.reshape(-1, 12),
            ],
            axis=1,
        )
        self._tables: dict[tuple[str, Any], LibraryTables] = {}

    def sampling_weights(self) -> np.ndarray | None:
        """(num_clips,) int: each clip's weight in the clip set (``SET*N``, kept in its
        ``info["sampling_weight"]``), or None when every clip weighs 1."""
        weights = np.array([int(c.info.get("sampling_weight", 1)) for c in self.clips])
        return None if (weights == 1).all() else weights

    @classmethod
    def from_files(cls, paths: Sequence[str | Path]) -> MotionLibrary:
        return cls([load_clip(p) for p in paths])

    @classmethod
    def from_clip_set(cls, spec: str) -> MotionLibrary:
        """The library of clip set ``spec`` (a dataset, ``SET:types``, a directory, a file;
        see :mod:`quadmimic.assets.motions.clipsets`)."""
        return cls(load_clip_set(spec))

    def __len__(self) -> int:
        return len(self.clips)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no clip named {name!r} (have {len(self.names)} clips)") from None

    def tables(self, xp: Any = np) -> LibraryTables:
        """The packed arrays as namespace ``xp`` computes with them: numpy's own arrays for
        ``numpy``; for a torch namespace, copies on its device in its dtype, made once."""
        if xp is np:
            return LibraryTables(
                self.fps, self.num_frames, self.start, self.duration, self.base_quat, self._linear
            )
        key = (str(xp.device), xp.dtype)
        if key not in self._tables:
            self._tables[key] = LibraryTables(
                xp.asarray(self.fps, dtype=float),
                xp.asarray(self.num_frames, dtype=np.int64),
                xp.asarray(self.start, dtype=np.int64),
                xp.asarray(self.duration, dtype=float),
                xp.asarray(self.base_quat, dtype=float),
                xp.asarray(self._linear, dtype=float),
            )
        return self._tables[key]

    def query(self, clip_ids: np.ndarray, times: np.ndarray) -> MotionState:
        """Interpolated reference at ``times`` (s) of ``clip_ids``; both of shape (B,).

        Numpy arrays give numpy arrays; torch tensors give tensors on their device, in the
        dtype of ``times`` (torch's default float dtype if ``times`` are not floats).
        """
        xp = namespace(clip_ids, times)
        lib = self.tables(xp)
        clip_ids = xp.asarray(clip_ids)
        frames = xp.clip(
            xp.asarray(times, dtype=float) * lib.fps[clip_ids], 0.0, lib.num_frames[clip_ids] - 1
        )
        nearest = xp.round(frames)
        # A time on a frame should return that frame exactly, despite t * fps rounding error.
        frames = xp.where(xp.abs(frames - nearest) < 1e-9, nearest, frames)
        last = lib.num_frames[clip_ids] - 1
        low = xp.astype(xp.minimum(xp.floor(frames), xp.maximum(last - 1, 0)), xp.int64)
        alpha = frames - low
        high = xp.minimum(low + 1, last)
        i0 = lib.start[clip_ids] + low
        i1 = lib.start[clip_ids] + high
        lo = lib.linear[i0]
        v = lo + (lib.linear[i1] - lo) * alpha[:, None]
        quat = quat_slerp(lib.base_quat[i0], lib.base_quat[i1], alpha)
        return MotionState(
            base_pos=v[:, 0:3],
            base_quat=quat,
            joint_pos=v[:, 3:15],
            base_lin_vel=v[:, 15:18],
            base_ang_vel=v[:, 18:21],
            joint_vel=v[:, 21:33],
            base_rot=quat_to_matrix(quat),
            com=v[:, 33:36],
            feet=v[:, 36:48].reshape(-1, 4, 3),
        )


def _gradient(values: np.ndarray, fps: float) -> np.ndarray:
    if len(values) < 2:
        return np.zeros_like(values)
    return np.gradient(values, 1.0 / fps, axis=0)


def _angular_velocity(quat: np.ndarray, fps: float) -> np.ndarray:
    """World-frame angular velocity by central differences of the orientation."""
    n = len(quat)
    if n < 2:
        return np.zeros((n, 3))
    out = np.empty((n, 3))
    out[1:-1] = quat_to_rotvec_delta(quat[:-2], quat[2:]) * (fps / 2.0)
    out[0] = quat_to_rotvec_delta(quat[0], quat[1]) * fps
    out[-1] = quat_to_rotvec_delta(quat[-2], quat[-1]) * fps
    return out
