"""Rerun recordings of evaluation rollouts: the simulated robot beside its reference.

Entities (timeline ``time``, seconds of clip time):
- ``world/robot/a1``, ``world/reference/a1``: the A1 meshes from the URDF, animated (with
  ``meshes=False``, only the skeletons below);
- ``world/robot/legs``, ``world/reference/legs``: each leg as a line strip hip → thigh → calf
  → foot from forward kinematics, plus the trunk outline through the four hips; the
  reference overlays the robot in the same frame (toggle either in the viewer);
- ``world/*/com`` (moving point) and ``world/*/com_trace`` (the whole path, static);
- ``world/*/feet`` coloured by contact (robot: simulator contact; reference: foot height);
- ``plots/reward/<term>``, ``plots/error/<term>``, ``plots/contact/<robot|reference>/<foot>``.

Everything is sent column-wise (``send_columns``), one call per entity.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quadmimic.agents.evaluate import Rollout
from quadmimic.envs.kinematics import forward_kinematics
from quadmimic.envs.motion.clip import MotionClip
from quadmimic.envs.motion.library import MotionLibrary
from quadmimic.reports.rerun_motion import log_robot

FOOT_NAMES = ("FR", "FL", "RR", "RL")
ROBOT_COLOR = (230, 120, 40)
REFERENCE_COLOR = (70, 140, 230)
CONTACT_COLOR = (40, 200, 90)
STANCE_MARGIN = 0.005  # m above the foot radius that still counts as reference contact


def _skeleton(kin) -> np.ndarray:
    """(T, 5, 4, 3): four legs (hip, thigh, calf, foot) and the trunk through the hips."""
    legs = np.concatenate([kin.joint_pos_world, kin.feet[:, :, None, :]], axis=2)  # (T,4,4,3)
    hips = kin.joint_pos_world[:, [0, 1, 3, 2], 0]  # FR, FL, RL, RR: a closed-ish loop
    return np.concatenate([legs, hips[:, None]], axis=1)


def _send_body(rec, rr, prefix: str, times, kin, contact: np.ndarray, color) -> None:
    index = [rr.TimeColumn("time", duration=times)]
    steps = len(times)
    strips = _skeleton(kin).reshape(steps * 5, 4, 3)
    rec.send_columns(
        f"world/{prefix}/legs",
        indexes=index,
        columns=rr.LineStrips3D.columns(strips=list(strips)).partition([5] * steps),
    )
    rec.log(f"world/{prefix}/legs", rr.LineStrips3D.from_fields(colors=[color]), static=True)
    rec.send_columns(
        f"world/{prefix}/com",
        indexes=index,
        columns=rr.Points3D.columns(positions=kin.com).partition([1] * steps),
    )
    rec.log(
        f"world/{prefix}/com_trace", rr.LineStrips3D([kin.com], colors=[color]), static=True
    )
    colors = np.where(contact.reshape(-1, 1), CONTACT_COLOR, color).astype(np.uint8)
    rec.send_columns(
        f"world/{prefix}/feet",
        indexes=index,
        columns=rr.Points3D.columns(positions=kin.feet.reshape(-1, 3), colors=colors).partition(
            [4] * steps
        ),
    )
    for foot, name in enumerate(FOOT_NAMES):
        rec.send_columns(
            f"plots/contact/{prefix}/{name}",
            indexes=index,
            columns=rr.Scalars.columns(scalars=contact[:, foot].astype(float)),
        )


def _as_clip(name: str, motion_type: str, times, base_pos, base_quat, joint_pos) -> MotionClip:
    fps = 1.0 / float(np.median(np.diff(times))) if len(times) > 1 else 50.0
    return MotionClip(name, motion_type, fps, base_pos, base_quat, joint_pos)


def write_rollout_recording(
    path: Path | str,
    rollout: Rollout,
    motions: MotionLibrary,
    clip_id: int,
    meshes: bool = True,
) -> Path:
    """Write ``rollout`` (of clip ``clip_id`` in ``motions``) to an ``.rrd`` file."""
    import rerun as rr

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = rollout.arrays()
    times = data["time"]
    if len(times) == 0:
        raise ValueError(f"rollout of clip {clip_id} has no steps to record")
    robot = motions.robot
    sim_kin = forward_kinematics(robot, data["base_pos"], data["base_quat"], data["joint_pos"])
    ref = motions.query(np.full(len(times), clip_id), times)
    ref_kin = forward_kinematics(robot, ref.base_pos, ref.base_quat, ref.joint_pos)
    ref_contact = ref.feet[..., 2] < robot.foot_radius + STANCE_MARGIN

    tmp = path.with_name(f".{path.name}.tmp")
    rec = rr.RecordingStream("quadmimic", recording_id=f"{motions.names[clip_id]}-{path.stem}")
    rec.save(str(tmp))
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(
        "info",
        rr.TextDocument(
            f"clip {motions.names[clip_id]} ({motions.motion_types[clip_id]}); "
            f"{'terminated early' if rollout.terminated else 'survived'} at {times[-1]:.2f} s"
        ),
        static=True,
    )
    if meshes:
        name, motion_type = motions.names[clip_id], motions.motion_types[clip_id]
        sim_clip = _as_clip(
            name, motion_type, times, data["base_pos"], data["base_quat"], data["joint_pos"]
        )
        ref_clip = _as_clip(name, motion_type, times, ref.base_pos, ref.base_quat, ref.joint_pos)
        index = [rr.TimeColumn("time", duration=times)]
        log_robot(rec, sim_clip, index, root="world/robot/a1", color=ROBOT_COLOR)
        log_robot(rec, ref_clip, index, root="world/reference/a1", color=REFERENCE_COLOR)
    _send_body(rec, rr, "robot", times, sim_kin, data["foot_contact"].astype(bool), ROBOT_COLOR)
    _send_body(rec, rr, "reference", times, ref_kin, ref_contact, REFERENCE_COLOR)
    index = [rr.TimeColumn("time", duration=times)]
    for key, values in data.items():
        if key.startswith(("reward/", "error/")):
            rec.send_columns(
                f"plots/{key}", indexes=index, columns=rr.Scalars.columns(scalars=values)
            )
    rec.flush()
    del rec
    tmp.replace(path)
    return path
