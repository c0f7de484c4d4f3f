"""PyBullet backend: the same A1, gains, limits, step and contact rule as the MuJoCo backend.

The world (client, ground, robots and every engine setting that makes them MuJoCo's A1) is
built by :mod:`quadmimic.envs.backends.pybullet_model`; this module steps it. What maps how:

- position actuators: the PD torque ``kp (q* - q) - kd q̇``, clipped to the URDF effort
  limits, is computed from the state at the start of every substep and applied with
  ``TORQUE_CONTROL``, which is what MuJoCo's ``biasprm = [0, -kp, -kd]`` actuator with a
  force range does;
- contacts: a contact is a manifold point at distance <= 0, as MuJoCo's (margin 0) contacts
  are; PyBullet also keeps points a little apart, which are not contacts. bad_contact = any
  contact other than foot-ground at any substep; foot_contact = foot-ground contact at the
  last substep;
- base frame: ``SimState`` holds the trunk *link* frame, as MuJoCo does; positions,
  orientations and the linear velocity (of the link origin, not of the centre of mass) are
  converted both ways from PyBullet's inertial frame. PyBullet returns either sign of a
  quaternion; states come back with w >= 0 (the same rotation);
- a trunk CoM offset (``EnvParams.com_offset``) cannot be set on a body PyBullet has built:
  the env's robot is rebuilt from a URDF with the trunk's centre of mass moved
  (:mod:`quadmimic.envs.backends.pybullet_com`), in its state, whenever its offset changes;
- divergence: MuJoCo's rule (non-finite, or a generalized velocity beyond
  ``max_joint_speed``) on the final state, plus a joint-speed check at every substep so a
  runaway is never integrated further. The env is left parked (standing still, nominal pose)
  until the task resets it. Non-finite values never reach PyBullet (it drops a body with a NaN
  bounding box from collision for good); a robot that ran away inside PyBullet is rebuilt.

One ``stepSimulation`` and one ``getContactPoints`` serve all robots of a client; per-robot
calls remain for the PD loop (one ``getJointStates`` and one ``setJointMotorControlArray``
per robot and substep). The slot of env ``i`` is ``i`` whichever process simulates it, so
results do not depend on how envs are split across worker processes
(:mod:`quadmimic.envs.backends.pybullet_workers`): PyBullet holds the GIL, so more than one
core needs more than one process.
"""

from __future__ import annotations

import os
import warnings
import weakref

import numpy as np

from quadmimic.assets.quiet_import import import_pybullet
from quadmimic.assets.robot.model import load_robot
from quadmimic.assets.robot.rotations import cross, quat_to_matrix
from quadmimic.envs.backends.base import BackendParams, EnvParams, StepContacts
from quadmimic.envs.backends.pybullet_com import TrunkVariants, trunk_shift
from quadmimic.envs.backends.pybullet_model import (
    RobotLayout,
    configure_world,
    load_robot_body,
    parked_state,
    slot_group,
    slot_origin,
)
from quadmimic.envs.backends.pybullet_snapshot import (
    pack,
    pack_world,
    restore_world,
    save_world,
    unpack,
    unpack_world,
)
from quadmimic.envs.state import STATE_SIZE, STATE_SLICES, SimState, pack_state, unpack_state

# Beyond this a position is not a simulation any more (slots span at most a few km).
_MAX_COORDINATE = 1e5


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
        self._p = import_pybullet()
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
        self.layout: RobotLayout | None = None  # read from the first robot loaded
        # Per-env parameters (EnvParams.to_array rows) once set_env_params was called; until
        # then the PD loop uses the scalar gains, as it always did.
        self.env_params: np.ndarray | None = None
        self._variants = TrunkVariants(self._urdf)  # URDFs with the trunk CoM moved
        self._poisoned = np.zeros(self.num, dtype=bool)
        self._build()
        self.set_state(np.arange(self.num), np.repeat(self._parked[None], self.num, axis=0))

    def _build(self) -> None:
        """A new client with the ground and every env's robot as first loaded (no CoM shift)."""
        self.client = self._p.connect(self._p.DIRECT)
        # Disconnect when garbage collected without close(): PyBullet has a fixed number of
        # client slots, and a test session makes many envs.
        self._finalizer = weakref.finalize(self, self._p.disconnect, physicsClientId=self.client)
        self.plane = configure_world(self._p, self.client, self.params)
        self.bodies = np.full(self.num, -1, dtype=np.int64)
        self._env_of_body: dict[int, int] = {}
        # Envs whose robots were rebuilt, with the trunk CoM shift each was loaded with, in
        # order: removing and re-adding bodies reorders Bullet's internal arrays, which a world
        # file assumes; a restore replays these.
        self._rebuilds: list[tuple[int, tuple[float, ...]]] = []
        # Each robot's trunk CoM shift (pybullet_com.trunk_shift, link frame) and, where it is
        # not zero, its base inertial origin in the link frame (layout.inertial_pos otherwise).
        self._shift = np.zeros((self.num, 3))
        self._shifted = np.zeros(self.num, dtype=bool)
        self._inertial_pos = np.zeros((self.num, 3))
        for k in range(self.num):
            self._load_robot(k)

    # -- model -------------------------------------------------------------------------------
    @property
    def joint_ids(self) -> list[int]:
        """PyBullet joint index of each of JOINT_NAMES."""
        return self.layout.joint_ids

    def _load_robot(self, k: int, shift: np.ndarray | None = None) -> None:
        """(Re)create env k's robot in its slot (:func:`pybullet_model.load_robot_body`), with
        the trunk CoM shift ``shift`` (default: the one it has)."""
        p, cid = self._p, self.client
        shift = self._shift[k] if shift is None else np.asarray(shift, dtype=np.float64)
        self._shift[k] = shift
        self._shifted[k] = np.any(shift)
        old = int(self.bodies[k])
        if old >= 0:
            p.removeBody(old, physicsClientId=cid)
            del self._env_of_body[old]
            self._rebuilds.append((k, tuple(self._shift[k].tolist())))
        group = slot_group(int(self.slots[k]))
        with self._variants.path(shift) as urdf:
            body, self.layout = load_robot_body(p, cid, urdf, self.origin[k], group, self.layout)
        if self._shifted[k]:
            self._inertial_pos[k] = self.layout.inertial_pos + shift
        self.bodies[k] = body
        self._env_of_body[body] = k
        if self.env_params is not None:  # a rebuilt robot keeps its env's parameters
            self._apply_dynamics(k)

    # -- per-env parameters -------------------------------------------------------------------
    def set_env_params(self, ids: np.ndarray, rows: np.ndarray) -> None:
        """Give envs ``ids`` (local) the parameters ``rows`` (:meth:`EnvParams.to_array`).

        An env whose trunk CoM shift changes gets its robot rebuilt in the state it was in
        (a new body: its contact manifolds start afresh; the task sets the state next anyway).
        """
        params = EnvParams.from_array(rows)
        if self.env_params is None:
            self.env_params = EnvParams.nominal(self.num, self.params.friction).to_array()
            info = self._p.getDynamicsInfo(int(self.bodies[0]), -1, physicsClientId=self.client)
            self._nominal_mass, self._nominal_inertia = info[0], list(info[2])
        ids = np.asarray(ids, dtype=np.int64)
        self.env_params[ids] = params.to_array()
        for k in ids.tolist():
            row = self.env_params[k]
            mass = self._nominal_mass + row[1]
            shift = trunk_shift(row[2:5], mass, self.layout.welded_mass)
            if np.array_equal(shift, self._shift[k]):
                self._apply_dynamics(k)
                continue
            state, poisoned = self.state[k].copy(), self._poisoned[k]
            self._load_robot(k, shift)  # applies the dynamics
            self.set_state(np.array([k]), state[None])
            self._poisoned[k] = poisoned

    def _apply_dynamics(self, k: int) -> None:
        """Env k's friction and trunk mass on its robot (the PD loop reads the gains)."""
        p, cid, body, row = self._p, self.client, int(self.bodies[k]), self.env_params[k]
        # PyBullet multiplies the two frictions and the ground has sim.friction: the robot's
        # links get the ratio, so a robot-ground contact has exactly this env's μ.
        ratio = float(row[0] / self.params.friction)
        for link in range(-1, self.layout.num_links):
            p.changeDynamics(body, link, lateralFriction=ratio, physicsClientId=cid)
        p.changeDynamics(body, -1, mass=float(self._nominal_mass + row[1]), physicsClientId=cid)
        # A new mass makes PyBullet recompute the inertia from the collision shapes; the
        # URDF's is put back (MuJoCo's added mass keeps the inertia too).
        p.changeDynamics(body, -1, localInertiaDiagonal=self._nominal_inertia, physicsClientId=cid)

    def add_base_velocity(self, ids: np.ndarray, delta: np.ndarray) -> None:
        """Add ``delta`` (world frame) to the linear velocity of envs ``ids`` (local): a push.

        The base's centre of mass and its link origin share the angular velocity, so the same
        delta moves both; nothing else of the state (nor the contact caches) is touched.
        """
        p, cid = self._p, self.client
        ids = np.asarray(ids, dtype=np.int64)
        for k, dv in zip(ids.tolist(), np.asarray(delta).tolist(), strict=True):
            body = int(self.bodies[k])
            lin, ang = p.getBaseVelocity(body, physicsClientId=cid)
            new = [a + b for a, b in zip(lin, dv, strict=True)]
            p.resetBaseVelocity(body, new, ang, physicsClientId=cid)
        self.read_state(ids)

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
        offset = self._com_offset(ids, rot)
        com = rows[:, STATE_SLICES["base_pos"]] + offset + self.origin[ids]
        com_quat = _apply(quat, self.layout.times_inertial)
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
        quat = _apply(com_quat, self.layout.times_inertial_inv)
        # PyBullet hands back either sign of its quaternion; one sign (w >= 0) for the same
        # rotation, which is all the task uses (MuJoCo keeps whichever sign it integrates).
        quat *= np.where(quat[:, :1] < 0.0, -1.0, 1.0)
        self._rot = quat_to_matrix(quat)  # of the rows just read; step() reuses it
        offset = self._com_offset(ids, self._rot)
        block = np.empty((len(ids), STATE_SIZE))
        block[:, STATE_SLICES["base_pos"]] = base[:, :3] - offset - self.origin[ids]
        block[:, STATE_SLICES["base_quat"]] = quat
        block[:, STATE_SLICES["joint_pos"]] = joints[:, :, 0]
        block[:, STATE_SLICES["base_lin_vel"]] = base[:, 7:10] - cross(ang, offset)
        block[:, STATE_SLICES["base_ang_vel"]] = ang
        block[:, STATE_SLICES["joint_vel"]] = joints[:, :, 1]
        self.state[ids] = block

    def _com_offset(self, ids: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """Link origin -> base inertial origin (len(ids), 3), world frame, of envs ``ids``
        whose trunk rotations are ``rot``."""
        offset = rot @ self.layout.inertial_pos
        moved = self._shifted[ids]
        if moved.any():
            # Products summed in a fixed order: an env's bits do not depend on the rows beside
            # it; unshifted rows keep the product above, as before shifts existed.
            pos = self._inertial_pos[ids[moved]]
            offset[moved] = (rot[moved] * pos[:, None, :]).sum(axis=2)
        return offset

    def snapshot(self) -> bytes:
        """This world whole (robots, contact manifolds, the robots rebuilt so far, envs
        awaiting a diverged report) as bytes for :meth:`restore`."""
        world = save_world(self._p, self.client)
        return pack_world(self._rebuilds, self.bodies, self._poisoned, world)

    def restore(self, blob: bytes) -> bool:
        """Restore :meth:`snapshot`'s ``blob`` (authenticated by the caller): the saved
        world's robot rebuilds, with their CoM shifts, are replayed first, so Bullet's arrays
        are in the order the world file assumes; a world whose own rebuilds are not the saved
        ones' start (set_env_params rebuilt robots for their CoM) is built anew first. False
        (nothing changed) for another layout or env count, or saved robots of other CoMs than
        this world's parameters give (the caller sets those first: a world file carries
        none); False after the replay for other body ids. The caller then sets the states."""
        saved = unpack_world(blob, self.num)
        if saved is None:
            return False
        final = np.zeros((self.num, 3))
        for k, shift in saved.rebuilds:
            final[k] = shift
        if not np.array_equal(final, self._shift):
            return False
        done = len(self._rebuilds)
        if saved.rebuilds[:done] != self._rebuilds:
            self._finalizer()
            self._build()
            done = 0
        for k, shift in saved.rebuilds[done:]:
            self._load_robot(k, np.array(shift))
        if not np.array_equal(saved.bodies, self.bodies):
            return False
        restore_world(self._p, self.client, saved.world)
        self._poisoned[:] = saved.poisoned
        self.read_state()
        return True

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
        plane, env_of, foot_of = self.plane, self._env_of_body, self.layout.foot_of_link
        bodies = [int(b) for b in self.bodies]
        kp, kd, effort, limit = params.kp, params.kd, self._effort, params.max_joint_speed
        if self.env_params is not None:  # per env: (num, 1) columns broadcast over joints
            strength = self.env_params[:, 7:8]
            kp = kp * self.env_params[:, 5:6] * strength
            kd = kd * self.env_params[:, 6:7] * strength
            effort = effort * strength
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
    hidden_state = True  # contact manifolds (warm starts) outlive set_state

    def __init__(self, num_envs: int, params: BackendParams):
        import_pybullet()  # fail here, not in a worker, when it is missing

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

    def set_env_params(self, env_ids: np.ndarray, params: EnvParams) -> None:
        """Per-robot dynamics (``changeDynamics``: friction, trunk mass) and PD gains."""
        env_ids = np.asarray(env_ids, dtype=np.int64).reshape(-1)
        rows = params.to_array()
        if self._world is not None:
            self._world.set_env_params(env_ids, rows)
        else:
            self._pool.set_env_params(env_ids, rows)

    def add_base_velocity(self, env_ids: np.ndarray, delta: np.ndarray) -> None:
        """A push: ``delta`` (len(env_ids), 3) added to each base's linear velocity."""
        env_ids = np.asarray(env_ids, dtype=np.int64).reshape(-1)
        delta = np.asarray(delta, dtype=np.float64).reshape(len(env_ids), 3)
        if self._world is not None:
            self._world.add_base_velocity(env_ids, delta)
        else:
            self._pool.add_base_velocity(env_ids, delta)

    def get_state(self) -> SimState:
        """Copies of the states after the last ``set_state`` or ``step`` (no engine call)."""
        return unpack_state(self._state)

    def physics_snapshot(self) -> np.ndarray:
        """Every world whole, authenticated (:mod:`~quadmimic.envs.backends.pybullet_snapshot`)."""
        if self._world is not None:
            return pack([self._world.snapshot()])
        return pack(self._pool.snapshot())

    def load_physics_snapshot(self, snapshot: np.ndarray) -> bool:
        """Restore :meth:`physics_snapshot`; False for a snapshot this data directory did not
        write for these worlds (never parsed, nothing changed) or one of other robots (see
        :meth:`PybulletWorld.restore`); the caller then sets the generalized state."""
        worlds = 1 if self._world is not None else len(self._pool.bounds)
        blobs = unpack(snapshot, worlds)
        if blobs is None:
            warnings.warn(
                "the PyBullet snapshot of this checkpoint was not written by this data "
                "directory (or for another worker count): resuming from the saved robot "
                "states, close to but not bit-identical with an uninterrupted run",
                stacklevel=2,
            )
            return False
        if self._world is not None:
            return self._world.restore(blobs[0])
        return self._pool.restore(blobs)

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
