"""The A1 world in PyBullet: the client, the ground and the robots, set up as MuJoCo's model.

Kept apart from stepping (:mod:`quadmimic.envs.backends.pybullet_backend`), as
:mod:`~quadmimic.envs.backends.mujoco_model` is from the MuJoCo backend. What maps how:

- the one ``a1.urdf``, loaded with its own inertias (``URDF_USE_INERTIA_FROM_FILE``; PyBullet
  would otherwise recompute them from the collision boxes) and no linear/angular link damping
  (PyBullet's default is 0.04; MuJoCo has none). URDF joint limits stay hardware stops, as in
  MuJoCo. PyBullet's clamp of joint speeds at 100 rad/s is lifted: MuJoCo has none, and the
  divergence rule (|joint velocity| > ``max_joint_speed``) needs to see a runaway. The
  default velocity motors are switched off, so the backend's PD torques act alone;
- ground friction: PyBullet multiplies the two bodies' lateral frictions, MuJoCo takes the
  floor's (it has contact priority). Every robot link gets friction 1 and the ground
  ``friction``, so each robot-ground contact has exactly ``friction``; a self-contact gets
  1 x 1 = 1 = MuJoCo's max(1, 1). No rolling or spinning friction (MuJoCo's condim 3);
- contacts: self-collision is on, minus the pairs MuJoCo never collides: links of the same
  MuJoCo body (fixed-joint links such as ``FR_toe`` or ``FR_upper_shoulder`` are merged into
  their moving parent there) and parent-child bodies. The feet are the ``*_toe`` links: the
  r = 0.02 sphere at (0, 0, -0.2) on the calf, the geom MuJoCo names ``*_foot``;
- ``contact_timeconst`` is not used: PyBullet's contact is a hard LCP constraint, and its
  compliant option (per-link contact stiffness and damping) needs an absolute stiffness where
  MuJoCo's time constant scales with the effective mass; it barely moved the parity gaps of
  tests/envs/backends/test_parity.py (README), so PyBullet's default is kept;
- base frame: PyBullet places a body at its base's *inertial* frame, whose origin is the
  trunk's URDF centre of mass and whose axes are the inertia's principal axes.
  :class:`RobotLayout` holds that frame, so the backend can convert states to the trunk
  *link* frame that ``SimState`` (and MuJoCo) use.

Engine layout: one DIRECT physics client holds many robots, each in its own slot (a grid
50 m apart, robots of neighbouring slots in different collision groups so they can never
touch). The slot of env ``i`` is ``i`` whichever process simulates it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadmimic.assets.robot.a1 import FOOT_LINKS, JOINT_NAMES, NOMINAL_POSE
from quadmimic.assets.robot.kinematics import standing_height
from quadmimic.assets.robot.rotations import quat_multiply
from quadmimic.envs.backends.base import BackendParams
from quadmimic.envs.state import STATE_SIZE, STATE_SLICES

GRAVITY = 9.81  # MuJoCo's default, which the MuJoCo model keeps
SLOT_SPACING = 50.0  # m between the robots of one client: more than any episode travels
SLOTS_PER_ROW = 64
# Robots in one collision group are at least _COLOURS slots (200 m) apart in x or y.
_COLOURS = 4
_STATIC_GROUP = 2  # Bullet's StaticFilter: the group PyBullet gives mass-0 bodies
_ROBOT_GROUP_SHIFT = 2  # robot groups use bits 2 .. 17
_MAX_JOINT_VELOCITY = 1e30  # "no clamp" for PyBullet's per-body joint speed limit


def slot_origin(slot: np.ndarray) -> np.ndarray:
    """World position (N, 3) of the origin of each slot: a grid, SLOTS_PER_ROW wide."""
    slot = np.asarray(slot)
    out = np.zeros((*slot.shape, 3))
    out[..., 0] = (slot % SLOTS_PER_ROW) * SLOT_SPACING
    out[..., 1] = (slot // SLOTS_PER_ROW) * SLOT_SPACING
    return out


def slot_group(slot: int) -> int:
    """The collision group (one bit) of a slot's robot."""
    colour = (slot % SLOTS_PER_ROW) % _COLOURS + _COLOURS * ((slot // SLOTS_PER_ROW) % _COLOURS)
    return 1 << (_ROBOT_GROUP_SHIFT + colour)


def parked_state(num: int) -> np.ndarray:
    """Packed rows (num, STATE_SIZE): the nominal pose standing still, the state left behind
    in an env whose simulation diverged (the env resets it before its next step)."""
    rows = np.zeros((num, STATE_SIZE))
    rows[:, STATE_SLICES["base_pos"].start + 2] = standing_height()
    rows[:, STATE_SLICES["base_quat"].start] = 1.0
    rows[:, STATE_SLICES["joint_pos"]] = NOMINAL_POSE
    return rows


def configure_world(p, cid: int, params: BackendParams) -> int:
    """Gravity, timestep and solver settings of client ``cid``, and the ground; returns it."""
    p.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=cid)
    p.setTimeStep(params.timestep, physicsClientId=cid)
    # One stepSimulation is one substep. Solver settings stay PyBullet's: each robot is
    # its own simulation island and is solved on its own, so an env's result does not
    # depend on its neighbours (tests/envs/backends/test_pybullet_backend.py checks this
    # bit for bit, and that it does not depend on the split across processes).
    p.setPhysicsEngineParameter(numSubSteps=0, deterministicOverlappingPairs=1, physicsClientId=cid)
    plane_shape = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
    plane = p.createMultiBody(0.0, plane_shape, physicsClientId=cid)
    p.changeDynamics(
        plane,
        -1,
        lateralFriction=params.friction,
        rollingFriction=0.0,
        spinningFriction=0.0,
        restitution=0.0,
        physicsClientId=cid,
    )
    return plane


@dataclass(frozen=True, eq=False)
class RobotLayout:
    """What the backend needs to know about a loaded A1, the same for every robot."""

    joint_ids: list[int]  # PyBullet joint index of each of JOINT_NAMES
    num_links: int
    foot_of_link: dict[int, int]  # link index of each foot -> foot number (FOOT_LINKS order)
    excluded_pairs: list[tuple[int, int]]  # link pairs MuJoCo never collides
    inertial_pos: np.ndarray  # (3,) origin of the base's inertial frame in the link frame
    inertial_quat: np.ndarray  # (4,) its rotation, wxyz
    welded_mass: float  # kg of the links welded to the base: part of MuJoCo's trunk body
    # q ⊗ Q and q ⊗ Q⁻¹ as linear maps (row i is e_i ⊗ Q): cheaper at small N. Applied
    # by the backend's _apply, not matmul, whose BLAS kernels round differently for
    # different N.
    times_inertial: np.ndarray
    times_inertial_inv: np.ndarray


def read_layout(p, cid: int, body: int, urdf: str) -> RobotLayout:
    """Joint and link indices by name, the pairs MuJoCo excludes, the inertial frame."""
    num_links = p.getNumJoints(body, physicsClientId=cid)
    joint_index, link_index, parent, fixed = {}, {}, {}, {}
    for j in range(num_links):
        info = p.getJointInfo(body, j, physicsClientId=cid)
        joint_index[info[1].decode()] = j
        link_index[info[12].decode()] = j
        parent[j] = info[16]
        fixed[j] = info[2] == p.JOINT_FIXED
    missing = [n for n in JOINT_NAMES if n not in joint_index]
    missing += [n for n in FOOT_LINKS if n not in link_index]
    if missing:
        raise ValueError(f"{urdf}: no joint or link named {missing}")

    def body_of(link: int) -> int:
        # MuJoCo's body of a link: fixed-joint links belong to their moving ancestor.
        while link >= 0 and fixed[link]:
            link = parent[link]
        return link

    def parent_body(b: int) -> int | None:
        return None if b < 0 else body_of(parent[b])

    links = list(range(-1, num_links))
    excluded = []
    for i, a in enumerate(links):
        for b in links[i + 1 :]:
            ba, bb = body_of(a), body_of(b)
            if ba == bb or parent_body(ba) == bb or parent_body(bb) == ba:
                excluded.append((a, b))
    welded = [j for j in range(num_links) if body_of(j) < 0]
    welded_mass = sum(p.getDynamicsInfo(body, j, physicsClientId=cid)[0] for j in welded)
    dyn = p.getDynamicsInfo(body, -1, physicsClientId=cid)
    # Link -> inertial frame of the base: origin c (link frame), rotation Q (wxyz).
    x, y, z, w = dyn[4]
    return RobotLayout(
        joint_ids=[joint_index[n] for n in JOINT_NAMES],
        num_links=num_links,
        foot_of_link={link_index[n]: f for f, n in enumerate(FOOT_LINKS)},
        excluded_pairs=excluded,
        inertial_pos=np.array(dyn[3]),
        inertial_quat=np.array([w, x, y, z]),
        welded_mass=float(welded_mass),
        times_inertial=quat_multiply(np.eye(4), np.array([w, x, y, z])),
        times_inertial_inv=quat_multiply(np.eye(4), np.array([w, -x, -y, -z])),
    )


def load_robot_body(
    p, cid: int, urdf: str, origin: np.ndarray, group: int, layout: RobotLayout | None
) -> tuple[int, RobotLayout]:
    """Load one A1 at ``origin`` in collision ``group`` with every setting described above.

    ``layout`` is the one read from an earlier robot (None: read it from this one).
    """
    flags = p.URDF_USE_SELF_COLLISION | p.URDF_USE_INERTIA_FROM_FILE
    flags |= getattr(p, "URDF_IGNORE_VISUAL_SHAPES", 0)  # 10x faster to load
    body = p.loadURDF(urdf, origin.tolist(), flags=flags, physicsClientId=cid)
    if layout is None:
        layout = read_layout(p, cid, body, urdf)
    # Whole-body settings: PyBullet ignores the entire call if these go with a link >= 0.
    p.changeDynamics(
        body,
        -1,
        linearDamping=0.0,
        angularDamping=0.0,
        maxJointVelocity=_MAX_JOINT_VELOCITY,
        physicsClientId=cid,
    )
    for link in range(-1, layout.num_links):
        p.changeDynamics(
            body,
            link,
            lateralFriction=1.0,
            rollingFriction=0.0,
            spinningFriction=0.0,
            restitution=0.0,
            jointDamping=0.0,
            physicsClientId=cid,
        )
        p.setCollisionFilterGroupMask(body, link, group, group | _STATIC_GROUP, physicsClientId=cid)
    for a, b in layout.excluded_pairs:
        p.setCollisionFilterPair(body, body, a, b, 0, physicsClientId=cid)
    p.setJointMotorControlArray(
        body, layout.joint_ids, p.VELOCITY_CONTROL, forces=[0.0] * 12, physicsClientId=cid
    )
    return body, layout
