"""Build the A1 MuJoCo model from the URDF with ``MjSpec``.

Kept apart from stepping so model construction (free joint, ground, actuators, sensors) can be
read and tested on its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadmimic.assets.robot.a1 import JOINT_NAMES, TRUNK_LINK
from quadmimic.assets.robot.mjcf import (
    FLOOR,
    FOOT_GEOMS,
    add_floor_contact,
    add_position_servos,
    robot_spec,
)

SENSOR_FLOOR_ALL = "contact_floor_robot"
SENSOR_SELF = "contact_self"
SENSOR_FOOT = tuple(f"contact_floor_{name}" for name in FOOT_GEOMS)

INTEGRATORS = {"euler": 0, "rk4": 1, "implicit": 2, "implicitfast": 3}


@dataclass(frozen=True)
class MujocoModelSpec:
    """What the model needs from the task configuration (see
    :class:`~quadmimic.envs.config.SimConfig` for the reasons of the values)."""

    timestep: float
    """Physics step (s)."""
    friction: float
    """The floor's friction, which alone sets foot-ground friction (contact priority)."""
    kp: float
    """Position actuators' gain (N·m/rad)."""
    kd: float
    """Position actuators' damping (N·m·s/rad)."""
    integrator: str = "implicitfast"
    """MuJoCo integrator: ``implicitfast`` integrates the damping implicitly, which the stiff
    kd term on the light calves needs at this timestep."""
    contact_timeconst: float = 0.005
    """Contact stiffness as MuJoCo's solref time constant; MuJoCo wants it >= 2 x timestep."""

    @classmethod
    def of(cls, sim) -> MujocoModelSpec:
        """The model settings of ``sim``: a :class:`~quadmimic.envs.backends.base.
        BackendParams` or a :class:`~quadmimic.envs.config.SimConfig` (same field names)."""
        return cls(
            sim.timestep, sim.friction, sim.kp, sim.kd, contact_timeconst=sim.contact_timeconst
        )


def build_model(params: MujocoModelSpec):
    """Compile an ``MjModel`` of the A1 on a flat floor.

    - free joint on the trunk; URDF joint ranges kept as hardware stops;
    - position actuators with kp, kd (``biasprm = [0, -kp, -kd]``) and force limits equal to
      the URDF effort limits;
    - the floor has contact priority so its friction alone sets the foot-ground friction
      (MuJoCo would otherwise take the max of the two geoms');
    - contact sensors count floor contacts (all, and per foot) and robot self-contacts, so the
      termination rule reads arrays rather than walking ``data.contact`` per env.
    """
    import mujoco

    spec = robot_spec()
    spec.option.timestep = params.timestep
    spec.option.integrator = INTEGRATORS[params.integrator]
    # NaN or runaway states must surface to the env (which resets and flags that env), not be
    # silently reset to qpos0 inside mj_step.
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET

    add_floor_contact(spec, params.friction, params.contact_timeconst)
    add_position_servos(spec, params.kp, params.kd)

    geom, subtree = mujoco.mjtObj.mjOBJ_GEOM, mujoco.mjtObj.mjOBJ_XBODY
    _add_contact_count(spec, SENSOR_FLOOR_ALL, (geom, FLOOR), (subtree, TRUNK_LINK))
    _add_contact_count(spec, SENSOR_SELF, (subtree, TRUNK_LINK), (subtree, TRUNK_LINK))
    for sensor, foot in zip(SENSOR_FOOT, FOOT_GEOMS, strict=True):
        _add_contact_count(spec, sensor, (geom, FLOOR), (geom, foot))
    model = spec.compile()
    _check_compiled(model)
    return model


def _add_contact_count(spec, name: str, first: tuple, second: tuple) -> None:
    """A contact sensor counting the contacts between two matched sets (geom or subtree)."""
    import mujoco

    spec.add_sensor(
        name=name,
        type=mujoco.mjtSensor.mjSENS_CONTACT,
        objtype=first[0],
        objname=first[1],
        reftype=second[0],
        refname=second[1],
        intprm=[1, 0, 1],  # data="found", no reduction, num=1: only the count is needed
    )


def _check_compiled(model) -> None:
    import mujoco

    names = [
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, model.actuator_trnid[i, 0])
        for i in range(model.nu)
    ]
    if tuple(names) != JOINT_NAMES:
        raise ValueError(f"actuator order {names} differs from {JOINT_NAMES}")
    # qpos layout the backend relies on: 7 free-joint coordinates, then the 12 joints in order.
    addresses = [model.jnt_qposadr[model.joint(name).id] for name in JOINT_NAMES]
    if addresses != list(range(7, 19)) or model.nq != 19 or model.nv != 18:
        raise ValueError("unexpected qpos layout of the compiled A1 model")


def sensor_slices(model) -> dict[str, int]:
    """Sensor name -> address in ``sensordata`` (every sensor here is one number)."""
    return {model.sensor(i).name: int(model.sensor_adr[i]) for i in range(model.nsensor)}


def qpos_qvel_of(state) -> tuple[np.ndarray, np.ndarray]:
    """(n, 19) qpos and (n, 18) qvel of a :class:`~quadmimic.envs.state.SimState` (numpy
    arrays or torch tensors): MuJoCo's free joint takes the angular velocity in the body
    frame."""
    from quadmimic.assets.array_ops import namespace
    from quadmimic.assets.robot.rotations import quat_to_matrix

    xp = namespace(state.base_pos, state.base_quat)
    qpos = xp.concatenate([state.base_pos, state.base_quat, state.joint_pos], axis=1)
    rot = quat_to_matrix(state.base_quat)
    ang_body = xp.einsum("nji,nj->ni", rot, state.base_ang_vel)
    qvel = xp.concatenate([state.base_lin_vel, ang_body, state.joint_vel], axis=1)
    return qpos, qvel


def state_of(qpos: np.ndarray, qvel: np.ndarray):
    """The :class:`~quadmimic.envs.state.SimState` of (n, 19) qpos and (n, 18) qvel: for numpy
    arrays, float64 copies; for torch tensors, views in their dtype on their device (all but
    the angular velocity, which is computed), which the next write to them changes."""
    from quadmimic.assets.array_ops import namespace
    from quadmimic.assets.robot.rotations import quat_to_matrix
    from quadmimic.envs.state import SimState

    xp = namespace(qpos, qvel)
    copies = xp is np
    if copies:
        qpos, qvel = np.asarray(qpos, dtype=np.float64), np.asarray(qvel, dtype=np.float64)

    def take(view):
        return view.copy() if copies else view

    # MuJoCo's free joint keeps the angular velocity in the body frame; the task's is
    # world-frame.
    rot = quat_to_matrix(qpos[:, 3:7])
    return SimState(
        base_pos=take(qpos[:, :3]),
        base_quat=take(qpos[:, 3:7]),
        joint_pos=take(qpos[:, 7:]),
        base_lin_vel=take(qvel[:, :3]),
        base_ang_vel=xp.einsum("nij,nj->ni", rot, qvel[:, 3:6]),
        joint_vel=take(qvel[:, 6:]),
    )


def diverged_rows(qpos: np.ndarray, qvel: np.ndarray, max_joint_speed: float) -> np.ndarray:
    """(n,) bool (numpy arrays or torch tensors): rows whose state is not finite or whose
    generalized velocity is beyond ``max_joint_speed``
    (:class:`~quadmimic.envs.backends.base.BackendParams`): a simulation that diverged, which
    the env resets."""
    from quadmimic.assets.array_ops import namespace

    xp = namespace(qpos, qvel)
    finite = xp.all(xp.isfinite(qpos), axis=1) & xp.all(xp.isfinite(qvel), axis=1)
    return ~finite | xp.any(xp.abs(qvel) > max_joint_speed, axis=1)


def apply_env_params(model, base, params, i: int, kp: float, kd: float, scratch) -> None:
    """Write row ``i`` of ``params`` (:class:`~quadmimic.envs.backends.base.EnvParams`) into
    ``model``, a copy of ``base``: floor friction, trunk mass and CoM, actuator gains, damping
    and force range; then the constants that follow from them (subtree masses, the solver's
    inverse weights), with ``scratch`` an ``MjData`` of the model."""
    import mujoco

    floor, trunk = base.geom(FLOOR).id, base.body(TRUNK_LINK).id
    strength = params.motor_strength[i]
    model.geom_friction[floor, 0] = params.friction[i]
    model.body_mass[trunk] = base.body_mass[trunk] + params.added_mass[i]
    model.body_ipos[trunk] = base.body_ipos[trunk] + params.com_offset[i]
    model.actuator_gainprm[:, 0] = kp * params.kp_scale[i] * strength
    model.actuator_biasprm[:, 1] = -kp * params.kp_scale[i] * strength
    model.actuator_biasprm[:, 2] = -kd * params.kd_scale[i] * strength
    model.actuator_forcerange[:] = base.actuator_forcerange * strength
    mujoco.mj_setConst(model, scratch)


def nominal_qpos(height: float, joint_pos: np.ndarray) -> np.ndarray:
    qpos = np.zeros(19)
    qpos[2] = height
    qpos[3] = 1.0
    qpos[7:] = joint_pos
    return qpos
