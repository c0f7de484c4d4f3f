"""Rerun recordings of reference clips (``bench motions show CLIP -o FILE.rrd``).

Entities (timelines ``time``, seconds of clip time, and ``frame``):

- ``world/a1/trunk/...``: the A1 from its URDF. Every link with a mesh visual gets its mesh
  once (static ``Asset3D`` under ``<link>/visual``, placed by the URDF visual origin); the
  link transforms follow the URDF tree (trunk -> hip -> thigh -> calf) and are animated per
  frame: the trunk by the clip's root pose, each link by its joint origin and the joint's
  rotation about its axis, so the viewer composes the same forward kinematics as
  :mod:`quadmimic.assets.robot.kinematics`. With ``meshes=False`` the legs are line strips instead.
- ``world/feet`` (moving foot-sphere centres, green in contact) and ``world/traces/<leg>``,
  ``world/com`` and ``world/traces/com``: the whole paths as static line strips.
- ``plots/contact/<leg>``: contact phases as 0/1 scalars (foot centre below
  ``radius + contact_margin`` of the default quality thresholds, the quality check's rule);
  ``plots/com_height`` and ``plots/joints/<joint>``.

Everything animated is sent column-wise (``send_columns``), one call per entity.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from quadmimic.assets.motions.clip import MotionClip
from quadmimic.assets.motions.quality import QualityThresholds
from quadmimic.assets.robot.a1 import JOINT_NAMES, LEGS, TRUNK_LINK
from quadmimic.assets.robot.kinematics import forward_kinematics
from quadmimic.assets.robot.model import load_robot
from quadmimic.assets.robot.rotations import (
    matrix_to_quat,
    quat_from_axis_angle,
    quat_multiply,
    rpy_to_matrix,
)
from quadmimic.assets.robot.urdf import UrdfJoint, a1_urdf_path, parse_urdf
from quadmimic.assets.storage import atomic_target
from quadmimic.envs.motion_library import MotionLibrary

LINK_COLOR = (230, 120, 40)
CONTACT_COLOR = (40, 200, 90)
SWING_COLOR = (70, 140, 230)
COM_COLOR = (200, 40, 160)


@contextlib.contextmanager
def recording_file(path: Path, recording_id: str, info: str) -> Iterator:
    """A Rerun recording stream saved to ``path``: world axes z-up and ``info`` logged first.

    The file is written beside ``path`` and renamed into place when the block ends
    (:func:`~quadmimic.assets.storage.atomic_target`), so a failed write leaves nothing.
    """
    import rerun as rr

    with atomic_target(path) as tmp:
        rec = rr.RecordingStream("quadmimic", recording_id=recording_id)
        rec.save(str(tmp))
        try:
            rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            rec.log("info", rr.TextDocument(info), static=True)
            yield rec
            rec.flush()
        finally:
            rec.disconnect()  # closes the file before it is renamed (or removed)


def _entity_paths(joints: Iterable[UrdfJoint], root: str = "world/a1") -> dict[str, str]:
    """Entity path of every link reachable from the trunk, following the URDF tree."""
    joints = list(joints)
    paths = {TRUNK_LINK: f"{root}/{TRUNK_LINK}"}
    frontier = [TRUNK_LINK]
    while frontier:
        parent = frontier.pop()
        for joint in joints:
            if joint.parent == parent and joint.child not in paths:
                paths[joint.child] = f"{paths[parent]}/{joint.child}"
                frontier.append(joint.child)
    return paths


def _xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    return quat_wxyz[..., [1, 2, 3, 0]]


def _rpy_quat(rpy: np.ndarray) -> np.ndarray:
    """URDF rpy as a wxyz quaternion (through the matrix: rpy_to_matrix is the reference)."""
    return matrix_to_quat(rpy_to_matrix(rpy))


def _resolve(clip: MotionClip | tuple[MotionLibrary, int | str]) -> MotionClip:
    if isinstance(clip, MotionClip):
        return clip
    library, which = clip
    index = library.index(which) if isinstance(which, str) else int(which)
    return library.clips[index]


def robot_transforms(
    clip: MotionClip, root: str = "world/a1"
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Entity path -> (translation (T, 3), quaternion xyzw (T, 4)) of every A1 link frame
    relative to its parent entity (the trunk's relative to the world), as recorded."""
    joints = parse_urdf(a1_urdf_path())[1].values()
    paths = _entity_paths(joints, root)
    frames = clip.num_frames
    out = {paths[TRUNK_LINK]: (clip.root_pos, _xyzw(clip.root_quat))}
    for joint in joints:
        if joint.child not in paths:
            continue
        quat = np.tile(_rpy_quat(joint.rpy), (frames, 1))
        if joint.kind in ("revolute", "continuous") and joint.name in JOINT_NAMES:
            angle = clip.joint_pos[:, JOINT_NAMES.index(joint.name)]
            axis = joint.axis / np.linalg.norm(joint.axis)
            quat = quat_multiply(quat, quat_from_axis_angle(axis, angle))
        out[paths[joint.child]] = (np.tile(joint.origin, (frames, 1)), _xyzw(quat))
    return out


def log_robot(
    rec, clip: MotionClip, index, meshes: bool = True, root: str = "world/a1", color=None
) -> None:
    """Log the A1 of ``clip`` under ``root``: link transforms per frame (columns on ``index``),
    and, with ``meshes``, each link's URDF mesh once. Rollout recordings use it twice, for
    the simulated robot and for its reference."""
    import rerun as rr

    color = LINK_COLOR if color is None else color
    for entity, (translation, quat) in robot_transforms(clip, root).items():
        if np.ptp(translation, axis=0).max() == 0 and np.ptp(quat, axis=0).max() == 0:
            # Fixed joints (and joints that never move): one static transform.
            rec.log(
                entity, rr.Transform3D(translation=translation[0], quaternion=quat[0]), static=True
            )
        else:
            rec.send_columns(
                entity,
                indexes=index,
                columns=rr.Transform3D.columns(translation=translation, quaternion=quat),
            )
    if not meshes:
        return
    links, joints = parse_urdf(a1_urdf_path())
    paths = _entity_paths(joints.values(), root)
    for link, description in links.items():
        if link not in paths:
            continue
        # Only mesh visuals are listed: the imu box and the toe spheres have none, the feet
        # are drawn as points.
        for k, visual in enumerate(description.visuals):
            entity = f"{paths[link]}/visual" + (f"_{k}" if k else "")
            rec.log(
                entity,
                rr.Transform3D(
                    translation=visual.xyz,
                    quaternion=_xyzw(_rpy_quat(visual.rpy)),
                    scale=visual.scale,
                ),
                static=True,
            )
            rec.log(entity, rr.Asset3D(path=visual.mesh, albedo_factor=color), static=True)


def _log_skeleton(rec, rr, kin, index) -> None:
    """Legs as line strips hip -> thigh -> calf -> foot (the meshless view)."""
    frames = len(kin.feet)
    legs = np.concatenate([kin.joint_pos_world, kin.feet[:, :, None, :]], axis=2)  # (T,4,4,3)
    rec.send_columns(
        "world/legs",
        indexes=index,
        columns=rr.LineStrips3D.columns(strips=list(legs.reshape(frames * 4, 4, 3))).partition(
            [4] * frames
        ),
    )
    rec.log("world/legs", rr.LineStrips3D.from_fields(colors=[LINK_COLOR]), static=True)


def write_motion_recording(
    clip: MotionClip | tuple[MotionLibrary, int | str],
    path: str | Path,
    meshes: bool = True,
) -> Path:
    """Write a Rerun recording (``.rrd``) of a reference clip; returns the path.

    ``clip`` is a :class:`MotionClip` or ``(library, clip index or name)``; a failed write
    leaves nothing behind (:func:`recording_file`).
    """
    import rerun as rr

    clip = _resolve(clip)
    path = Path(path)
    robot = load_robot()
    kin = forward_kinematics(robot, clip.root_pos, clip.root_quat, clip.joint_pos)
    margin = QualityThresholds().contact_margin
    contact = kin.feet[..., 2] < robot.foot_radius + margin
    frames = clip.num_frames
    times = np.arange(frames) / clip.fps
    index = [
        rr.TimeColumn("time", duration=times),
        rr.TimeColumn("frame", sequence=np.arange(frames)),
    ]

    info = (
        f"clip {clip.name} ({clip.motion_type}): {frames} frames at {clip.fps:g} Hz, "
        f"{clip.duration:.2f} s; source {clip.source}"
    )
    with recording_file(path, f"motion-{clip.name}", info) as rec:
        log_robot(rec, clip, index, meshes)
        if not meshes:
            _log_skeleton(rec, rr, kin, index)
        colors = np.where(contact.reshape(-1, 1), CONTACT_COLOR, SWING_COLOR).astype(np.uint8)
        rec.send_columns(
            "world/feet",
            indexes=index,
            columns=rr.Points3D.columns(positions=kin.feet.reshape(-1, 3), colors=colors).partition(
                [4] * frames
            ),
        )
        rec.log("world/feet", rr.Points3D.from_fields(radii=[robot.foot_radius]), static=True)
        rec.send_columns(
            "world/com",
            indexes=index,
            columns=rr.Points3D.columns(positions=kin.com).partition([1] * frames),
        )
        rec.log(
            "world/com", rr.Points3D.from_fields(colors=[COM_COLOR], radii=[0.015]), static=True
        )
        for leg, name in enumerate(LEGS):
            rec.log(
                f"world/traces/{name}",
                rr.LineStrips3D([kin.feet[:, leg]], colors=[SWING_COLOR]),
                static=True,
            )
            rec.send_columns(
                f"plots/contact/{name}",
                indexes=index,
                columns=rr.Scalars.columns(scalars=contact[:, leg].astype(float)),
            )
        rec.log("world/traces/com", rr.LineStrips3D([kin.com], colors=[COM_COLOR]), static=True)
        rec.send_columns(
            "plots/com_height", indexes=index, columns=rr.Scalars.columns(scalars=kin.com[:, 2])
        )
        for j, name in enumerate(JOINT_NAMES):
            rec.send_columns(
                f"plots/joints/{name}",
                indexes=index,
                columns=rr.Scalars.columns(scalars=clip.joint_pos[:, j]),
            )
    return path
