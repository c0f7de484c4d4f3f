"""PyBullet backend: the same A1, gains, limits, step and contact rule as the MuJoCo backend.

What maps how (MuJoCo backend -> here):

- the one ``a1.urdf``, loaded with its own inertias (``URDF_USE_INERTIA_FROM_FILE``; PyBullet
  would otherwise recompute them from the collision boxes) and no linear/angular link damping
  (PyBullet's default is 0.04; MuJoCo has none). URDF joint limits stay hardware stops, as in
  MuJoCo. PyBullet's clamp of joint speeds at 100 rad/s is lifted: MuJoCo has none, and the
  divergence rule (|joint velocity| > ``max_joint_speed``) needs to see a runaway;
- position actuators: the PD torque ``kp (q* - q) - kd q̇``, clipped to the URDF effort
  limits, is computed from the state at the start of every substep and applied with
  ``TORQUE_CONTROL`` (PyBullet's default velocity motors are switched off first), which is
  what MuJoCo's ``biasprm = [0, -kp, -kd]`` actuator with a force range does;
- ground friction: PyBullet multiplies the two bodies' lateral frictions, MuJoCo takes the
  floor's (it has contact priority). Every robot link gets friction 1 and the ground
  ``friction``, so each robot-ground contact has exactly ``friction``; a self-contact gets
  1 x 1 = 1 = MuJoCo's max(1, 1). No rolling or spinning friction (MuJoCo's condim 3);
- contacts: self-collision is on, minus the pairs MuJoCo never collides: links of the same
  MuJoCo body (fixed-joint links such as ``FR_toe`` or ``FR_upper_shoulder`` are merged into
  their moving parent there) and parent-child bodies. A contact is a manifold point at
  distance <= 0, as MuJoCo's (margin 0) contacts are; PyBullet also keeps points a little
  apart, which are not contacts. The feet are the ``*_toe`` links: the r = 0.02 sphere at
  (0, 0, -0.2) on the calf, the geom MuJoCo names ``*_foot``. bad_contact = any other contact
  at any substep; foot_contact = foot-ground contact at the last substep;
- ``contact_timeconst`` is not used. PyBullet's contact is a hard LCP constraint (feet sink
  at most 0.5 mm replaying the trot; MuJoCo's soft contact, 1.3 mm); its compliant option,
  per-link contact stiffness and damping, needs an absolute stiffness where MuJoCo's time
  constant scales with the effective mass, and with the stiffness MuJoCo's feet show under
  load (1.4e5 N/m, critically damped) and 3x either side it moved the parity gaps of
  tests/envs/backends/test_parity.py by under 1 mm. So PyBullet's default is kept;
- base frame: PyBullet places a body at its base's *inertial* frame, whose origin is the
  trunk's URDF centre of mass and whose axes are the inertia's principal axes. ``SimState``
  holds the trunk *link* frame, as MuJoCo does; positions, orientations and the linear
  velocity (of the link origin, not of the centre of mass) are converted both ways. PyBullet
  returns either sign of a quaternion; states come back with w >= 0 (the same rotation);
- divergence: MuJoCo's rule (non-finite, or a generalized velocity beyond
  ``max_joint_speed``) on the final state, plus a joint-speed check at every substep so a
  runaway is never integrated further. The env is left parked (standing still, nominal pose)
  until the task resets it. Non-finite values never reach PyBullet (it drops a body with a NaN
  bounding box from collision for good); a robot that ran away inside PyBullet is rebuilt.

Engine layout: one DIRECT physics client holds many robots, each in its own slot (a grid
50 m apart, robots of neighbouring slots in different collision groups so they can never
touch). One ``stepSimulation`` and one ``getContactPoints`` then serve all robots of the
client; per-robot calls remain for the PD loop (one ``getJointStates`` and one
``setJointMotorControlArray`` per robot and substep). The slot of env ``i`` is ``i``
whichever process simulates it, so results do not depend on how envs are split across
worker processes (:mod:`quadmimic.envs.backends.pybullet_workers`): PyBullet holds the GIL,
so more than one core needs more than one process.
"""

from __future__ import annotations

import os
import weakref

import numpy as np

from quadmimic.envs.backends.base import BackendParams, SimState, StepContacts
from quadmimic.envs.robot import FOOT_LINKS, JOINT_NAMES, NOMINAL_POSE, load_robot
from quadmimic.envs.rotations import cross, quat_multiply, quat_to_matrix

GRAVITY = 9.81  # MuJoCo's default, which the MuJoCo model keeps
SLOT_SPACING = 50.0  # m between the robots of one client: more than any episode travels
SLOTS_PER_ROW = 64
# Robots in one collision group are at least _COLOURS slots (200 m) apart in x or y.
_COLOURS = 4
_STATIC_GROUP = 2  # Bullet's StaticFilter: the group PyBullet gives mass-0 bodies
_ROBOT_GROUP_SHIFT = 2  # robot groups use bits 2 .. 17
# Beyond this a position is not a simulation any more (slots span at most a few km).
_MAX_COORDINATE = 1e5
_MAX_JOINT_VELOCITY = 1e30  # "no clamp" for PyBullet's per-body joint speed limit

# Layout of one env's row in the packed state (N, STATE_SIZE), field order of SimState.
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


def pack_state(state: SimState) -> np.ndarray:
    """(N, STATE_SIZE) float64 rows of a SimState, fields in STATE_FIELDS order."""
    return np.concatenate(
        [np.asarray(getattr(state, name), dtype=np.float64) for name, _ in STATE_FIELDS], axis=1
    )


def unpack_state(rows: np.ndarray) -> SimState:
    """A SimState with copies of the fields of (N, STATE_SIZE) rows."""
    return SimState(*(rows[:, STATE_SLICES[name]].copy() for name, _ in STATE_FIELDS))


def slot_origin(slot: np.ndarray) -> np.ndarray:
    """World position (N, 3) of the origin of each slot: a grid, SLOTS_PER_ROW wide."""
    slot = np.asarray(slot)
    out = np.zeros((*slot.shape, 3))
    out[..., 0] = (slot % SLOTS_PER_ROW) * SLOT_SPACING
    out[..., 1] = (slot // SLOTS_PER_ROW) * SLOT_SPACING
    return out


def _slot_group(slot: int) -> int:
    colour = (slot % SLOTS_PER_ROW) % _COLOURS + _COLOURS * ((slot // SLOTS_PER_ROW) % _COLOURS)
    return 1 << (_ROBOT_GROUP_SHIFT + colour)


def parked_state(num: int) -> np.ndarray:
    """Packed rows (num, STATE_SIZE): the nominal pose standing still, the state left behind
    in an env whose simulation diverged (the env resets it before its next step)."""
    from quadmimic.envs.motion.builtin import standing_height

    rows = np.zeros((num, STATE_SIZE))
    rows[:, STATE_SLICES["base_pos"].start + 2] = standing_height()
    rows[:, STATE_SLICES["base_quat"].start] = 1.0
    rows[:, STATE_SLICES["joint_pos"]] = NOMINAL_POSE
    return rows


def _apply(rows: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """``rows @ matrix`` with a per-row summation order that does not depend on len(rows)."""
    return (rows[:, :, None] * matrix[None]).sum(axis=1)


class PybulletWorld:
    """One PyBullet physics client with the robots of the given slots (one per env).

    Works on packed state rows; :class:`PybulletBackend` (in-process) and the worker
    processes both drive one of these. ``state`` is the cache of every robot's state after
    the last ``set_state`` or ``step``; it may be handed in (a view of shared memory).
    """

    def __init__(self, params: BackendParams, slots: np.ndarray, state: np.ndarray | None = None):
        import pybullet

        self._p = pybullet
        self.params = params
        self.slots = np.asarray(slots, dtype=np.int64)
        self.num = len(self.slots)
        self.origin = slot_origin(self.slots)
        self.state = np.zeros((self.num, STATE_SIZE)) if state is None else state
        if self.state.shape != (self.num, STATE_SIZE):
            raise ValueError(f"state buffer must be ({self.num}, {STATE_SIZE})")
        robot = load_robot()
        self._urdf = str(robot.urdf_path)
        self._effort = robot.effort_limit.copy()
        self._parked = parked_state(1)[0]
        self.joint_ids: list[int] = []  # PyBullet joint index of each of JOINT_NAMES
        self.client = pybullet.connect(pybullet.DIRECT)
        cid = self.client
        # Disconnect when garbage collected without close(): PyBullet has a fixed number of
        # client slots, and a test session makes many envs.
        self._finalizer = weakref.finalize(self, pybullet.disconnect, physicsClientId=cid)
        pybullet.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=cid)
        pybullet.setTimeStep(params.timestep, physicsClientId=cid)
        # One stepSimulation is one substep. Solver settings stay PyBullet's: each robot is
        # its own simulation island and is solved on its own, so an env's result does not
        # depend on its neighbours (tests/envs/backends/test_pybullet_backend.py checks this
        # bit for bit, and that it does not depend on the split across processes).
        pybullet.setPhysicsEngineParameter(
            numSubSteps=0, deterministicOverlappingPairs=1, physicsClientId=cid
        )
        plane_shape = pybullet.createCollisionShape(pybullet.GEOM_PLANE, physicsClientId=cid)
        self.plane = pybullet.createMultiBody(0.0, plane_shape, physicsClientId=cid)
        pybullet.changeDynamics(
            self.plane,
            -1,
            lateralFriction=params.friction,
            rollingFriction=0.0,
            spinningFriction=0.0,
            restitution=0.0,
            physicsClientId=cid,
        )
        self.bodies = np.full(self.num, -1, dtype=np.int64)
        self._env_of_body: dict[int, int] = {}
        for k in range(self.num):
            self._load_robot(k)
        self._poisoned = np.zeros(self.num, dtype=bool)
        self.set_state(np.arange(self.num), np.repeat(self._parked[None], self.num, axis=0))

    # -- model -------------------------------------------------------------------------------
    def _load_robot(self, k: int) -> None:
        """(Re)create env k's robot in its slot, with every setting described above."""
        p, cid = self._p, self.client
        old = int(self.bodies[k])
        if old >= 0:
            p.removeBody(old, physicsClientId=cid)
            del self._env_of_body[old]
        flags = p.URDF_USE_SELF_COLLISION | p.URDF_USE_INERTIA_FROM_FILE
        flags |= getattr(p, "URDF_IGNORE_VISUAL_SHAPES", 0)  # 10x faster to load
        body = p.loadURDF(self._urdf, self.origin[k].tolist(), flags=flags, physicsClientId=cid)
        self.bodies[k] = body
        self._env_of_body[body] = k
        if not self.joint_ids:
            self._read_layout(body)
        # Whole-body settings: PyBullet ignores the entire call if these go with a link >= 0.
        p.changeDynamics(
            body,
            -1,
            linearDamping=0.0,
            angularDamping=0.0,
            maxJointVelocity=_MAX_JOINT_VELOCITY,
            physicsClientId=cid,
        )
        group = _slot_group(int(self.slots[k]))
        for link in range(-1, self._num_links):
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
            p.setCollisionFilterGroupMask(
                body, link, group, group | _STATIC_GROUP, physicsClientId=cid
            )
        for a, b in self._excluded_pairs:
            p.setCollisionFilterPair(body, body, a, b, 0, physicsClientId=cid)
        p.setJointMotorControlArray(
            body, self.joint_ids, p.VELOCITY_CONTROL, forces=[0.0] * 12, physicsClientId=cid
        )

    def _read_layout(self, body: int) -> None:
        """Joint and link indices by name, the pairs MuJoCo excludes, the inertial frame."""
        p, cid = self._p, self.client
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
            raise ValueError(f"{self._urdf}: no joint or link named {missing}")
        self._num_links = num_links
        self.joint_ids = [joint_index[n] for n in JOINT_NAMES]
        self._foot_of_link = {link_index[n]: f for f, n in enumerate(FOOT_LINKS)}

        def body_of(link: int) -> int:
            # MuJoCo's body of a link: fixed-joint links belong to their moving ancestor.
            while link >= 0 and fixed[link]:
                link = parent[link]
            return link

        def parent_body(b: int) -> int | None:
            return None if b < 0 else body_of(parent[b])

        links = list(range(-1, num_links))
        self._excluded_pairs = []
        for i, a in enumerate(links):
            for b in links[i + 1 :]:
                ba, bb = body_of(a), body_of(b)
                if ba == bb or parent_body(ba) == bb or parent_body(bb) == ba:
                    self._excluded_pairs.append((a, b))
        dyn = p.getDynamicsInfo(body, -1, physicsClientId=cid)
        # Link -> inertial frame of the base: origin c (link frame), rotation Q (wxyz).
        self._inertial_pos = np.array(dyn[3])
        x, y, z, w = dyn[4]
        self._inertial_quat = np.array([w, x, y, z])
        # q ⊗ Q and q ⊗ Q⁻¹ as linear maps (row i is e_i ⊗ Q): cheaper at small N. Applied
        # by _apply, not matmul, whose BLAS kernels round differently for different N.
        self._times_inertial = quat_multiply(np.eye(4), self._inertial_quat)
        self._times_inertial_inv = quat_multiply(np.eye(4), np.array([w, -x, -y, -z]))

    # -- state -------------------------------------------------------------------------------
    def set_state(self, ids: np.ndarray, rows: np.ndarray) -> None:
        """Place envs ``ids`` (local indices) in packed states ``rows``.

        Rows with a non-finite entry never reach PyBullet (a NaN position makes it drop the
        body from the simulation for good): the env is parked and its next step reports it
        diverged, as MuJoCo's would.
        """
        p, cid = self._p, self.client
        ids = np.asarray(ids, dtype=np.int64)
        rows = np.array(rows, dtype=np.float64)
        bad = ~np.all(np.isfinite(rows), axis=1)
        self._poisoned[ids] = bad
        rows[bad] = self._parked
        # PyBullet wants unit quaternions.
        quat = rows[:, STATE_SLICES["base_quat"]]
        quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
        rot = quat_to_matrix(quat)
        offset = rot @ self._inertial_pos
        com = rows[:, STATE_SLICES["base_pos"]] + offset + self.origin[ids]
        com_quat = _apply(quat, self._times_inertial)
        ang = rows[:, STATE_SLICES["base_ang_vel"]]
        com_vel = rows[:, STATE_SLICES["base_lin_vel"]] + cross(ang, offset)
        joint_pos = rows[:, STATE_SLICES["joint_pos"]]
        joint_vel = rows[:, STATE_SLICES["joint_vel"]]
        for i, k in enumerate(ids):
            body = int(self.bodies[k])
            w, x, y, z = com_quat[i]
            p.resetBasePositionAndOrientation(
                body, com[i].tolist(), [x, y, z, w], physicsClientId=cid
            )
            p.resetBaseVelocity(body, com_vel[i].tolist(), ang[i].tolist(), physicsClientId=cid)
            p.resetJointStatesMultiDof(
                body,
                self.joint_ids,
                joint_pos[i][:, None].tolist(),
                joint_vel[i][:, None].tolist(),
                physicsClientId=cid,
            )
        self.read_state(ids)

    def read_state(self, ids: np.ndarray | None = None) -> None:
        """Refresh ``state`` rows of envs ``ids`` (all by default) from PyBullet."""
        p, cid, jids = self._p, self.client, self.joint_ids
        ids = np.arange(self.num) if ids is None else np.asarray(ids, dtype=np.int64)
        base, joints = [], []
        for k in ids.tolist():
            body = int(self.bodies[k])
            pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
            lin, ang = p.getBaseVelocity(body, physicsClientId=cid)
            base.append((*pos, orn[3], orn[0], orn[1], orn[2], *lin, *ang))
            joints.extend(s[:2] for s in p.getJointStates(body, jids, physicsClientId=cid))
        base = np.array(base).reshape(len(ids), 13)
        joints = np.array(joints).reshape(len(ids), 12, 2)
        com_quat, ang = base[:, 3:7], base[:, 10:13]
        quat = _apply(com_quat, self._times_inertial_inv)
        # PyBullet hands back either sign of its quaternion; one sign (w >= 0) for the same
        # rotation, which is all the task uses (MuJoCo keeps whichever sign it integrates).
        quat *= np.where(quat[:, :1] < 0.0, -1.0, 1.0)
        self._rot = quat_to_matrix(quat)  # of the rows just read; step() reuses it
        offset = self._rot @ self._inertial_pos
        block = np.empty((len(ids), STATE_SIZE))
        block[:, STATE_SLICES["base_pos"]] = base[:, :3] - offset - self.origin[ids]
        block[:, STATE_SLICES["base_quat"]] = quat
        block[:, STATE_SLICES["joint_pos"]] = joints[:, :, 0]
        block[:, STATE_SLICES["base_lin_vel"]] = base[:, 7:10] - cross(ang, offset)
        block[:, STATE_SLICES["base_ang_vel"]] = ang
        block[:, STATE_SLICES["joint_vel"]] = joints[:, :, 1]
        self.state[ids] = block

    # -- stepping ----------------------------------------------------------------------------
    def _joint_states(self, bodies: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles and velocities (num, 12) of every robot: one call per robot."""
        p, cid, jids = self._p, self.client, self.joint_ids
        flat = [s for body in bodies for s in p.getJointStates(body, jids, physicsClientId=cid)]
        shape = (len(bodies), 12)
        q = np.array([s[0] for s in flat]).reshape(shape)
        qd = np.array([s[1] for s in flat]).reshape(shape)
        return q, qd

    def step(self, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Hold PD targets (num, 12) for one control step; (bad, foot, diverged) per env."""
        p, cid, params = self._p, self.client, self.params
        jids, torque_mode = self.joint_ids, p.TORQUE_CONTROL
        plane, env_of, foot_of = self.plane, self._env_of_body, self._foot_of_link
        bodies = [int(b) for b in self.bodies]
        kp, kd, effort, limit = params.kp, params.kd, self._effort, params.max_joint_speed
        diverged = self._poisoned.copy()
        self._poisoned[:] = False
        bad = np.zeros(self.num, dtype=bool)
        foot = np.zeros((self.num, 4), dtype=bool)
        if diverged.any():
            self._park(np.flatnonzero(diverged), rebuild=False)
        for sub in range(params.substeps):
            q, qd = self._joint_states(bodies)
            # A runaway is caught at the first substep it shows, before PyBullet integrates it
            # further (MuJoCo looks at the final state only; a runaway does not come back).
            # One scalar test in the common case; NaN fails it too.
            speed = np.abs(qd)
            if not speed.max() <= limit:
                runaway = ~diverged & ~(speed.max(axis=1) <= limit)
                if runaway.any():
                    # At substep 0 the state came from set_state and was never integrated.
                    self._park(np.flatnonzero(runaway), rebuild=sub > 0)
                    diverged |= runaway
                q[diverged] = 0.0
                qd[diverged] = 0.0
            torque = kp * (targets - q) - kd * qd
            np.clip(torque, -effort, effort, out=torque)
            if diverged.any():
                torque[diverged] = 0.0
            for body, tau in zip(bodies, torque.tolist(), strict=True):
                p.setJointMotorControlArray(
                    body, jids, torque_mode, forces=tau, physicsClientId=cid
                )
            p.stepSimulation(physicsClientId=cid)
            last = sub == params.substeps - 1
            for point in p.getContactPoints(physicsClientId=cid):
                if point[8] > 0.0:  # kept by PyBullet while apart: not a contact
                    continue
                body_a, body_b, link_a, link_b = point[1], point[2], point[3], point[4]
                if body_a == plane or body_b == plane:
                    robot, link = (body_b, link_b) if body_a == plane else (body_a, link_a)
                    k = env_of[robot]
                    f = foot_of.get(link)
                    if f is None:
                        bad[k] = True
                    elif last:
                        foot[k, f] = True
                else:  # self-contact (robots of other slots cannot touch)
                    bad[env_of[body_a]] = True
                    bad[env_of[body_b]] = True
        self.read_state()
        rows = self.state
        # MuJoCo's rule on the final state: non-finite, or any generalized velocity (base
        # linear world, base angular body frame, joints) beyond the limit; plus positions
        # too far out for PyBullet's broadphase.
        ang_body = np.einsum("nji,nj->ni", self._rot, rows[:, STATE_SLICES["base_ang_vel"]])
        speed = np.concatenate(
            [rows[:, STATE_SLICES["base_lin_vel"]], ang_body, rows[:, STATE_SLICES["joint_vel"]]],
            axis=1,
        )
        final_bad = ~diverged & ~(
            np.all(np.isfinite(rows), axis=1)
            & (np.abs(speed).max(axis=1) <= limit)
            & (np.abs(rows[:, STATE_SLICES["base_pos"]]).max(axis=1) < _MAX_COORDINATE)
        )
        if final_bad.any():
            self._park(np.flatnonzero(final_bad), rebuild=True)
            diverged |= final_bad
        bad &= ~diverged
        foot &= ~diverged[:, None]
        return bad, foot, diverged

    def _park(self, ids: np.ndarray, rebuild: bool) -> None:
        """Leave envs ``ids`` in the parked state; rebuild their robots when PyBullet may have
        seen non-finite values (it may then have removed links from collision for good)."""
        if rebuild:
            for k in ids:
                self._load_robot(int(k))
        poisoned = self._poisoned[ids].copy()
        self.set_state(ids, np.repeat(self._parked[None], len(ids), axis=0))
        self._poisoned[ids] = poisoned

    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        self._finalizer()
        self.client = None


class PybulletBackend:
    """N A1 robots in PyBullet; see :class:`quadmimic.envs.backends.base.PhysicsBackend`.

    ``num_threads`` sets the worker processes: min(num_threads, CPU count, num_envs). With
    one, the envs run in this process; with more, each worker process runs one physics client
    with a contiguous shard of the envs (:mod:`quadmimic.envs.backends.pybullet_workers`).
    """

    name = "pybullet"

    def __init__(self, num_envs: int, params: BackendParams):
        import pybullet  # noqa: F401  (fail here, not in a worker, when it is missing)

        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = num_envs
        self.params = params
        self.num_workers = max(1, min(params.num_threads, os.cpu_count() or 1, num_envs))
        self._world: PybulletWorld | None = None
        self._pool = None
        if self.num_workers == 1:
            self._world = PybulletWorld(params, np.arange(num_envs))
            self._state = self._world.state
        else:
            from quadmimic.envs.backends.pybullet_workers import WorkerPool

            self._pool = WorkerPool(num_envs, params, self.num_workers)
            self._state = self._pool.state

    def set_state(self, env_ids: np.ndarray, state: SimState) -> None:
        """Overwrite the state of envs ``env_ids`` (``state`` has one row per id)."""
        env_ids = np.asarray(env_ids, dtype=np.int64).reshape(-1)
        rows = pack_state(state)
        if rows.shape != (len(env_ids), STATE_SIZE):
            raise ValueError(f"state has {rows.shape[0]} rows for {len(env_ids)} env ids")
        if np.any((env_ids < 0) | (env_ids >= self.num_envs)):
            raise IndexError(f"env ids out of range [0, {self.num_envs}): {env_ids.tolist()}")
        if self._world is not None:
            self._world.set_state(env_ids, rows)
        else:
            self._pool.set_state(env_ids, rows)

    def get_state(self) -> SimState:
        """Copies of the states after the last ``set_state`` or ``step`` (no engine call)."""
        return unpack_state(self._state)

    def step(self, targets: np.ndarray) -> StepContacts:
        """Hold PD targets (N, 12) for one control step (all substeps)."""
        targets = np.asarray(targets, dtype=np.float64)
        if self._world is not None:
            bad, foot, diverged = self._world.step(targets)
        else:
            bad, foot, diverged = self._pool.step(targets)
        return StepContacts(bad_contact=bad, foot_contact=foot, diverged=diverged)

    def close(self) -> None:
        """Disconnect the client or stop and join the worker processes."""
        if self._world is not None:
            self._world.close()
            self._world = None
        if self._pool is not None:
            self._pool.close()
            self._pool = None
