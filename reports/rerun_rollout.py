"""Rerun recordings of evaluation rollouts: the simulated robot beside its reference.

Made from the rollouts evaluations store (``RUN/recordings/<tag>/<clip>.npz``, written by
:func:`quadmimic.agents.eval_run.evaluate_run`): :func:`write_recordings` writes the ``.rrd``
beside stored rollouts that have none; the commands that evaluate
(``bench run``, ``bench worker``, ``bench eval``, ``bench train``) call it afterwards.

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

import json
from pathlib import Path

import numpy as np
import pandas as pd

from quadmimic.agents.run_dir import RunDirectory
from quadmimic.assets.motions.clip import MotionClip
from quadmimic.assets.robot.a1 import LEGS
from quadmimic.assets.robot.kinematics import forward_kinematics
from quadmimic.envs.motion_library import MotionLibrary
from quadmimic.reports.rerun_motion import log_robot, recording_file
from quadmimic.reports.results import load_rollout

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
    rec.log(f"world/{prefix}/com_trace", rr.LineStrips3D([kin.com], colors=[color]), static=True)
    colors = np.where(contact.reshape(-1, 1), CONTACT_COLOR, color).astype(np.uint8)
    rec.send_columns(
        f"world/{prefix}/feet",
        indexes=index,
        columns=rr.Points3D.columns(positions=kin.feet.reshape(-1, 3), colors=colors).partition(
            [4] * steps
        ),
    )
    for foot, name in enumerate(LEGS):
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
    data: dict[str, np.ndarray],
    terminated: bool,
    motions: MotionLibrary,
    clip_id: int,
    meshes: bool = True,
) -> Path:
    """Write a rollout (``data``: the arrays of :meth:`~quadmimic.agents.evaluate.Rollout.
    arrays`, of clip ``clip_id`` in ``motions``) to an ``.rrd`` file."""
    import rerun as rr

    path = Path(path)
    times = data["time"]
    if len(times) == 0:
        raise ValueError(f"rollout of clip {clip_id} has no steps to record")
    robot = motions.robot
    sim_kin = forward_kinematics(robot, data["base_pos"], data["base_quat"], data["joint_pos"])
    ref = motions.query(np.full(len(times), clip_id), times)
    ref_kin = forward_kinematics(robot, ref.base_pos, ref.base_quat, ref.joint_pos)
    ref_contact = ref.feet[..., 2] < robot.foot_radius + STANCE_MARGIN

    name, motion_type = motions.names[clip_id], motions.motion_types[clip_id]
    outcome = "terminated early" if terminated else "survived"
    info = f"clip {name} ({motion_type}); {outcome} at {times[-1]:.2f} s"
    with recording_file(path, f"{name}-{path.stem}", info) as rec:
        if meshes:
            sim_clip = _as_clip(
                name, motion_type, times, data["base_pos"], data["base_quat"], data["joint_pos"]
            )
            ref_clip = _as_clip(
                name, motion_type, times, ref.base_pos, ref.base_quat, ref.joint_pos
            )
            index = [rr.TimeColumn("time", duration=times)]
            log_robot(rec, sim_clip, index, root="world/robot/a1", color=ROBOT_COLOR)
            log_robot(rec, ref_clip, index, root="world/reference/a1", color=REFERENCE_COLOR)
        contact = data["foot_contact"].astype(bool)
        _send_body(rec, rr, "robot", times, sim_kin, contact, ROBOT_COLOR)
        _send_body(rec, rr, "reference", times, ref_kin, ref_contact, REFERENCE_COLOR)
        index = [rr.TimeColumn("time", duration=times)]
        for key, values in data.items():
            if key.startswith(("reward/", "error/")):
                rec.send_columns(
                    f"plots/{key}", indexes=index, columns=rr.Scalars.columns(scalars=values)
                )
    return path


def write_recordings(
    run: RunDirectory, rollouts: list[Path] | None = None, meshes: bool = True
) -> list[Path]:
    """The Rerun recording of each stored rollout of ``run`` (default: every one that has no
    ``.rrd`` yet); returns the recordings written.

    A rollout's evaluation summary names its clip set, its per-clip table whether the
    episode survived: everything the recording shows besides the arrays.
    """
    if rollouts is None:
        found = sorted(run.recordings.glob("*/*.npz"))
        rollouts = [p for p in found if not p.with_suffix(".rrd").exists()]
    libraries: dict[str, MotionLibrary] = {}
    written = []
    for rollout in rollouts:
        tag = rollout.parent.name
        clips = json.loads(run.eval_path(tag).read_text())["clips"]
        if clips not in libraries:
            libraries[clips] = MotionLibrary.from_clip_set(clips)
        motions = libraries[clips]
        per_clip = pd.read_csv(run.eval_dir / f"{tag}.csv")
        survived = bool(per_clip.loc[per_clip["clip"] == rollout.stem, "survived"].iloc[0])
        data = {k: v for k, v in load_rollout(rollout).items() if isinstance(v, np.ndarray)}
        path = rollout.with_suffix(".rrd")
        clip_id = motions.index(rollout.stem)
        written.append(write_rollout_recording(path, data, not survived, motions, clip_id, meshes))
    return written
