"""How a held pose settles on the simulator's PD servos: the floor clearance it sinks to.

A reference pose the robot holds (a dog standing) is tracked by joint servos of finite
stiffness: under its weight every stance joint gives until the servo torque carries the load,
so the trunk sinks. How far depends on the posture: a nominal A1 stance sinks about 1.7 cm
(first peak) on the suite's kp = 50 N·m/rad, a dog's crouch with its rear knees folded to
-1.75 rad sinks 3.5-4.5 cm, where a rear calf lying 1 cm above the floor meets it. A fixed
sag margin cannot cover both without flagging the one or missing the other, and a static
spring model (joint deflection J^T f / kp) misses the first overshoot and the foot's roll.

So the pose is simply simulated: the robot is put at rest on the frame's pose, its servos
hold the frame's joint angles, and it settles for :attr:`ServoModel.seconds`; the clearance
of every non-foot collision geom is sampled along the way and its minimum kept. Only the feet
collide while settling (nothing else touches the floor or another link), so a calf that would
land on the floor passes through it and reports how deep it goes: the lift it needs. The model is
the simulator's own geometry (:func:`quadmimic.assets.robot.mjcf.robot_spec`) with position
servos, contact softness, friction, integrator and timestep as
:mod:`quadmimic.envs.backends.mujoco_model` builds them; :class:`ServoModel`'s defaults are
:class:`~quadmimic.envs.config.SimConfig`'s (a test holds them equal: this module sits below
``envs`` and cannot read them).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import lru_cache

import numpy as np

from quadmimic.assets.motions.feasibility import collision_model, pose_contacts
from quadmimic.assets.robot.mjcf import (
    FLOOR,
    FOOT_GEOMS,
    add_floor_contact,
    add_position_servos,
    robot_spec,
)
from quadmimic.assets.validation import require_numbers


@dataclass(frozen=True)
class ServoModel:
    """The simulator's servos and contact (defaults: the env's ``SimConfig``) and the settle."""

    kp: float = 50.0
    """N·m/rad: the PD servos' position gain."""
    kd: float = 2.0
    """N·m·s/rad: their damping."""
    timestep: float = 0.002
    """s: the physics step."""
    friction: float = 0.8
    """Foot-floor friction."""
    contact_timeconst: float = 0.005
    """s: MuJoCo's contact time constant (solref)."""
    seconds: float = 0.4
    """s: how long a pose settles: past the first (deepest) sink, which peaks at 0.2-0.35 s
    on these servos."""
    sample_seconds: float = 0.01
    """s: the clearance is sampled this often while settling."""

    def __post_init__(self) -> None:
        require_numbers("ServoModel", {f.name: getattr(self, f.name) for f in fields(self)})
        for f in fields(self):
            if getattr(self, f.name) <= 0 and f.name != "kd":
                raise ValueError(f"ServoModel.{f.name} must be positive")
        if self.kd < 0:
            raise ValueError("ServoModel.kd must be >= 0")


@lru_cache(maxsize=4)
def servo_model(servos: ServoModel) -> tuple[object, object]:
    """The compiled A1 with position servos on every joint, and an ``MjData`` of it."""
    import mujoco

    spec = robot_spec()
    spec.option.timestep = servos.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    add_floor_contact(spec, servos.friction, servos.contact_timeconst)
    # Only the feet meet the floor: a calf that sinks through it reports how deep it would
    # go, where a collision would stop it at the surface and hide what lift it needs.
    feet = set(FOOT_GEOMS)
    for geom in spec.geoms:
        if geom.name != FLOOR and geom.name not in feet:
            geom.contype, geom.conaffinity = 0, 0
    add_position_servos(spec, servos.kp, servos.kd)
    model = spec.compile()
    return model, mujoco.MjData(model)


def settled_clearance(
    root_pos: np.ndarray,
    root_quat: np.ndarray,
    joint_pos: np.ndarray,
    servos: ServoModel | None = None,
) -> np.ndarray:
    """(F, ngeom) m: per pose (frames (F, ...)), each geom's least floor clearance while the
    robot, put at rest on the pose, settles with its servos holding the pose's joint angles
    (columns as :attr:`~quadmimic.assets.motions.feasibility.PoseContacts.clearance`)."""
    import mujoco

    servos = servos or ServoModel()
    model, data = servo_model(servos)
    every = max(1, round(servos.sample_seconds / servos.timestep))
    samples = max(1, round(servos.seconds / servos.timestep) // every)
    frames = len(root_pos)
    if frames == 0:
        return np.full((0, collision_model().model.ngeom), np.inf)
    trace = np.empty((frames, samples + 1, model.nq))
    for f in range(frames):
        mujoco.mj_resetData(model, data)
        data.qpos[:3], data.qpos[3:7], data.qpos[7:] = root_pos[f], root_quat[f], joint_pos[f]
        data.ctrl[:] = joint_pos[f]
        trace[f, 0] = data.qpos
        for k in range(samples):
            mujoco.mj_step(model, data, every)
            trace[f, k + 1] = data.qpos
        if not np.isfinite(trace[f]).all():
            raise ValueError(f"the settle of pose {f} diverged")
    # Every sample of every pose in one pass of the collision check.
    flat = trace.reshape(frames * (samples + 1), model.nq)
    clear = pose_contacts(flat[:, :3], flat[:, 3:7], flat[:, 7:]).clearance
    return clear.reshape(frames, samples + 1, -1).min(axis=1)


def pair_settled_clearance(
    root_pos: np.ndarray,
    root_quat: np.ndarray,
    joint_pos: np.ndarray,
    servos: ServoModel | None = None,
) -> np.ndarray:
    """(F, 2) m: per pose, the least settled clearance of the front / rear hip pair's
    non-foot geoms (trunk geoms count for both), as the retargeter lifts them."""
    cm = collision_model()
    clear = settled_clearance(root_pos, root_quat, joint_pos, servos)[:, cm.checked]
    pairs = cm.pair_of[cm.checked]
    return np.stack([clear[:, pairs[:, k]].min(axis=1) for k in range(2)], axis=1)
