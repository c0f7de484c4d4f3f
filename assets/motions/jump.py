"""Jump clips: the whole-robot centre of mass is prescribed, the trunk follows from it.

Each ``jump`` :class:`~quadmimic.assets.motions.commands.CommandEvent` is a crouch, a push-off,
a flight, a landing and a recovery (:func:`quadmimic.assets.motions.gaits.jump_profile`). Between
jumps the robot stands on its last footholds; each landing puts the feet under the hips of the
pose it comes to rest in. In flight the feet move in the trunk frame (from the takeoff stance,
tucked, to the landing stance); in stance they are planted in the world.

The CoM, not the trunk, is ballistic in flight, and the CoM depends on the legs, which depend
on where the trunk is: the trunk position is found by fixed-point iteration,
``base = com_target - com_offset(joints(base))``. The legs carry a small part of the mass, so
the iteration contracts quickly; in flight the joints do not depend on the trunk position at
all, so the CoM there is exactly ballistic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadmimic.assets.motions.commands import CommandEvent, CommandSequence, frame_count, trunk_quat
from quadmimic.assets.motions.footsteps import minimum_jerk, nominal_feet, swing_lift
from quadmimic.assets.motions.gaits import JumpTiming, jump_profile
from quadmimic.assets.robot.a1 import NOMINAL_POSE
from quadmimic.assets.robot.ik import leg_ik
from quadmimic.assets.robot.kinematics import forward_kinematics
from quadmimic.assets.robot.model import RobotDescription
from quadmimic.assets.robot.rotations import quat_to_matrix

JUMP_PARAMS = (
    "crouch",
    "push",
    "flight",
    "land",
    "recover",
    "forward",
    "lateral",
    "turn",
    "tuck",
    "takeoff_height",
)


@dataclass(frozen=True, eq=False)
class JumpMotion:
    """The result: trunk pose, joints and world foot targets per frame, plus flight frames."""

    base_pos: np.ndarray
    base_quat: np.ndarray
    joint_pos: np.ndarray
    feet: np.ndarray
    com_target: np.ndarray
    flights: tuple[tuple[int, int], ...]  # (takeoff frame, touchdown frame) per jump


def jump_timing(event: CommandEvent, fps: float) -> JumpTiming:
    p = event.params
    missing = [k for k in JUMP_PARAMS if k not in p]
    if missing:
        raise ValueError(f"jump event at {event.time} s lacks params {missing}")
    return JumpTiming(
        crouch=round(p["crouch"] * fps),
        push=int(p["push"]),
        flight=int(p["flight"]),
        land=int(p["land"]),
        recover=round(p["recover"] * fps),
        rest=0,
        fps=fps,
    )


def _com_offset(robot: RobotDescription, quat: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """CoM minus trunk position (world axes) for trunk orientations and joint angles."""
    return forward_kinematics(robot, np.zeros((len(quat), 3)), quat, joints).com


def jump_motion(robot: RobotDescription, seq: CommandSequence, base_height: float) -> JumpMotion:
    """Build the jumps of ``seq`` (stand keys plus ``jump`` events) starting at rest."""
    fps, n = seq.fps, frame_count(seq.duration, seq.fps)
    neutral = nominal_feet(robot)
    identity = np.array([[1.0, 0.0, 0.0, 0.0]])
    offset_rest = _com_offset(robot, identity, NOMINAL_POSE[None])[0]
    z_rest = base_height + offset_rest[2]
    com = np.tile([offset_rest[0], offset_rest[1], z_rest], (n, 1))
    yaw = np.zeros(n)
    hold_index = np.zeros(n, dtype=int)  # which foothold set a stance frame stands on
    footholds = [np.column_stack([neutral[:, :2], np.full(4, robot.foot_radius)])]
    flights, tucks = [], []
    cursor = 0
    for event in sorted((e for e in seq.events if e.kind == "jump"), key=lambda e: e.time):
        start = round(event.time * fps)
        if start < cursor:
            raise ValueError(f"jump at {event.time} s starts before the previous one ended")
        timing = jump_timing(event, fps)
        z_takeoff = event.params["takeoff_height"] + offset_rest[2]
        prof = jump_profile(timing, z_rest, z_takeoff)
        end = start + len(prof["z"])
        if end > n:
            raise ValueError(f"jump at {event.time} s does not finish within the clip")
        yaw0, xy0 = yaw[start], com[start, :2].copy()
        c, s = np.cos(yaw0), np.sin(yaw0)
        velocity = np.array(
            [
                c * event.params["forward"] - s * event.params["lateral"],
                s * event.params["forward"] + c * event.params["lateral"],
            ]
        )
        turn_rate = event.params["turn"] / float(prof["s_end"])
        rows = slice(start, end)
        com[rows, :2] = xy0 + velocity * prof["s"][:, None]
        com[rows, 2] = prof["z"]
        yaw[rows] = yaw0 + turn_rate * prof["s"]
        com[end:], yaw[end:] = com[end - 1], yaw[end - 1]
        # Land with the feet under the hips of the pose the robot comes to rest in.
        yaw_end = yaw[end - 1]
        rot = np.array([[np.cos(yaw_end), -np.sin(yaw_end)], [np.sin(yaw_end), np.cos(yaw_end)]])
        base_end = com[end - 1, :2] - rot @ offset_rest[:2]
        landing = np.column_stack(
            [base_end + neutral[:, :2] @ rot.T, np.full(4, robot.foot_radius)]
        )
        takeoff, touchdown = start + int(prof["takeoff"]), start + int(prof["touchdown"])
        hold_index[touchdown:] = len(footholds)
        footholds.append(landing)
        flights.append((takeoff, touchdown))
        tucks.append(event.params["tuck"])
        cursor = end
    quat = trunk_quat(yaw, np.zeros(n), np.zeros(n))
    rot = quat_to_matrix(quat)
    holds = np.stack(footholds)[hold_index]  # (T, 4, 3)
    base = com - rot @ offset_rest
    for _ in range(30):
        local = np.einsum("nji,nkj->nki", rot, holds - base[:, None, :])
        for (takeoff, touchdown), tuck in zip(flights, tucks, strict=True):
            frames = np.arange(takeoff + 1, touchdown)
            s = (frames - takeoff) / (touchdown - takeoff)
            a, b = local[takeoff], local[touchdown]
            local[frames] = a + (b - a) * minimum_jerk(s)[:, None, None]
            local[frames, :, 2] += tuck * swing_lift(s)[:, None]
        joints = leg_ik(robot, local)
        new_base = com - _com_offset(robot, quat, joints)
        change = float(np.abs(new_base - base).max())
        base = new_base
        if change < 1e-12:
            break
    feet = base[:, None, :] + np.einsum("nij,nkj->nki", rot, local)
    return JumpMotion(base, quat, joints, feet, com, tuple(flights))
