"""The command-driven kinematic motion generator (stands in for the paper's neural generator).

Pipeline, per clip: a random keyboard-like :class:`CommandSequence` for the motion type
(:mod:`quadmimic.assets.motions.planners`) -> per-frame commands (ramped, smoothed) -> root path
by integrating them -> gait schedule -> footholds and swing paths -> analytic A1 leg IK
(:mod:`quadmimic.assets.motions.footsteps`). Jumps prescribe the centre of mass instead
(:mod:`quadmimic.assets.motions.jump`). Sit and lie are posture events on a standing robot.

A draw that breaks the generator's own limits (:class:`~footsteps.Limits`: a target out of
reach, a joint near its bound, a fast joint, a knee near the ground) is redrawn from the same
random stream, so a seed still gives one clip; the number of draws is kept in ``info``.
"""

from __future__ import annotations

import numpy as np

from quadmimic.assets.motions.clip import MotionClip
from quadmimic.assets.motions.commands import CommandError, integrate_root, interpolate
from quadmimic.assets.motions.footsteps import nominal_feet, plan_feet, problems, solve_joints
from quadmimic.assets.motions.gaits import GaitError, plan_schedule
from quadmimic.assets.motions.jump import jump_motion
from quadmimic.assets.motions.planners import PLANNERS, ClipPlan
from quadmimic.assets.robot.a1 import HIP_RADIUS
from quadmimic.assets.robot.model import RobotDescription, load_robot

# Bump when a change alters generated clips: dataset caches compare it.
GENERATOR_VERSION = 1
GENERATED_TYPES = tuple(PLANNERS)
MAX_ATTEMPTS = 25


class GenerationError(RuntimeError):
    """No valid clip within MAX_ATTEMPTS draws (a generator bug, never expected)."""


def realise(robot: RobotDescription, plan: ClipPlan) -> tuple[np.ndarray, ...]:
    """Trunk position, quaternion, joints and world foot targets for a plan."""
    seq = plan.commands
    if any(e.kind == "jump" for e in seq.events):
        jump = jump_motion(robot, seq, plan.base_height)
        return jump.base_pos, jump.base_quat, jump.joint_pos, jump.feet
    cmd = interpolate(seq)
    root = integrate_root(cmd, plan.base_height)
    # How fast the hips move over the ground: the stride frequency must keep up with it.
    speed = np.hypot(cmd.forward, cmd.lateral) + np.abs(cmd.yaw_rate) * HIP_RADIUS
    schedule = plan_schedule(cmd.gait, speed, seq.fps, cmd.settle_time, list(plan.segments))
    offsets = nominal_feet(robot)[:, :2]
    feet = plan_feet(root, schedule, offsets, robot)
    joints = solve_joints(robot, root.pos, root.quat, feet)
    return root.pos, root.quat, joints, feet


def generate_clip(
    motion_type: str,
    rng: np.random.Generator,
    duration: float = 10.0,
    fps: float = 60.0,
    name: str | None = None,
) -> MotionClip:
    """One random clip of ``motion_type`` (any of :data:`GENERATED_TYPES`)."""
    if motion_type not in PLANNERS:
        raise ValueError(
            f"no generator for motion type {motion_type!r} (known: {', '.join(PLANNERS)})"
        )
    robot = load_robot()
    last: list[str] = []
    for attempt in range(1, MAX_ATTEMPTS + 1):
        plan = PLANNERS[motion_type](rng, duration, fps)
        try:
            pos, quat, joints, feet = realise(robot, plan)
        except (GaitError, CommandError, ValueError) as exc:
            last = [str(exc)]
            continue
        last = problems(robot, pos, quat, joints, feet, fps)
        if not last:
            return MotionClip(
                name=name or motion_type,
                motion_type=motion_type,
                fps=fps,
                root_pos=pos,
                root_quat=quat,
                joint_pos=joints,
                info={
                    # The name every generated clip has carried since version 1 (an
                    # identifier in the file, not an import path): builds stay byte-identical.
                    "generator": "quadmimic.envs.motion.generator",
                    "generator_version": GENERATOR_VERSION,
                    "attempts": attempt,
                    **plan.info,
                },
            )
    raise GenerationError(
        f"{motion_type}: no valid clip in {MAX_ATTEMPTS} draws (last: {'; '.join(last)})"
    )
