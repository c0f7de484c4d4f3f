"""MuJoCo backend: N robots stepped by ``mujoco.rollout`` on a C thread pool.

The state of every env lives in one (N, nstate) array; a control step is one ``rollout`` call
with the PD targets held for all substeps, so there is no per-env Python loop in the hot path.
"""

from __future__ import annotations

import copy

import numpy as np

from quadmimic.envs.backends.base import BackendParams, EnvParams, StepContacts
from quadmimic.envs.backends.mujoco_model import (
    SENSOR_FLOOR_ALL,
    SENSOR_FOOT,
    SENSOR_SELF,
    MujocoModelSpec,
    apply_env_params,
    build_model,
    diverged_rows,
    qpos_qvel_of,
    sensor_slices,
    state_of,
)
from quadmimic.envs.state import SimState

_QPOS = slice(1, 20)  # mjSTATE_FULLPHYSICS = [time, qpos(19), qvel(18)]
_QVEL = slice(20, 38)


class MujocoBackend:
    """N A1 robots in MuJoCo; see :class:`quadmimic.envs.backends.base.PhysicsBackend`."""

    name = "mujoco"
    hidden_state = False  # set_state fixes everything the next step reads

    def __init__(self, num_envs: int, params: BackendParams):
        import mujoco
        from mujoco import rollout

        self.num_envs = num_envs
        self.params = params
        self.model = build_model(MujocoModelSpec.of(params))
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        nstate = mujoco.mj_stateSize(self.model, self._spec)
        if nstate != 38:
            raise RuntimeError(f"unexpected MuJoCo state size {nstate}")
        nthread = max(1, min(params.num_threads, num_envs))
        self._datas = [mujoco.MjData(self.model) for _ in range(nthread)]
        # nthread=0 runs on the calling thread: no pool hand-off cost for a single worker.
        self._pool = rollout.Rollout(nthread=nthread if nthread > 1 else 0)
        # One shared model; an env gets its own copy only once set_env_params gives it
        # parameters of its own (rollout takes one model per env).
        self._models = [self.model] * num_envs
        self._control = np.zeros((num_envs, params.substeps, self.model.nu))
        self._state = np.zeros((num_envs, nstate))
        self._state[:, _QPOS.start + 3] = 1.0
        self._out_state = np.zeros((num_envs, params.substeps, nstate))
        self._out_sensor = np.zeros((num_envs, params.substeps, self.model.nsensordata))
        adr = sensor_slices(self.model)
        self._floor_all = adr[SENSOR_FLOOR_ALL]
        self._self = adr[SENSOR_SELF]
        self._feet = [adr[name] for name in SENSOR_FOOT]

    # -- state -------------------------------------------------------------------------------
    def set_state(self, env_ids: np.ndarray, state: SimState) -> None:
        env_ids = np.asarray(env_ids)
        qpos, qvel = qpos_qvel_of(state)
        self._state[env_ids, 0] = 0.0
        self._state[env_ids, _QPOS] = qpos
        self._state[env_ids, _QVEL] = qvel

    def get_state(self) -> SimState:
        return state_of(self._state[:, _QPOS], self._state[:, _QVEL])

    def physics_snapshot(self) -> np.ndarray:
        """Every env's mjSTATE_FULLPHYSICS row (time, qpos, qvel): all ``rollout`` starts from."""
        return self._state.copy()

    def load_physics_snapshot(self, snapshot: np.ndarray) -> bool:
        """Restore :meth:`physics_snapshot` (always exact: True); ValueError if malformed."""
        snapshot = np.asarray(snapshot, dtype=np.float64)
        if snapshot.shape != self._state.shape or not np.isfinite(snapshot).all():
            raise ValueError(
                f"a MuJoCo snapshot must be finite, of shape {self._state.shape}, "
                f"got {snapshot.shape}"
            )
        self._state[:] = snapshot
        return True

    # -- per-env parameters -----------------------------------------------------------------
    def set_env_params(self, env_ids: np.ndarray, params: EnvParams) -> None:
        """Write ``params`` into each env's own ``MjModel`` copy (made on first use): floor
        friction, trunk mass and CoM, actuator gains, damping and force range
        (:func:`~quadmimic.envs.backends.mujoco_model.apply_env_params`)."""
        base, kp, kd = self.model, self.params.kp, self.params.kd
        for i, k in enumerate(np.asarray(env_ids).tolist()):
            if self._models[k] is base:
                self._models[k] = copy.copy(base)
            apply_env_params(self._models[k], base, params, i, kp, kd, self._datas[0])

    def add_base_velocity(self, env_ids: np.ndarray, delta: np.ndarray) -> None:
        """Add ``delta`` (world frame) to the free joint's linear velocity: a push."""
        self._state[np.asarray(env_ids), _QVEL.start : _QVEL.start + 3] += delta

    # -- stepping ----------------------------------------------------------------------------
    def step(self, targets: np.ndarray) -> StepContacts:
        self._control[:] = targets[:, None, :]
        began = self._state[:, 0].copy()  # the worlds' clocks: MuJoCo's own reset zeroes one
        # skip_checks: shapes are fixed at construction, and the checks cost more than the
        # physics at small N.
        self._pool.rollout(
            self._models,
            self._datas,
            self._state,
            self._control,
            nstep=self.params.substeps,
            state=self._out_state,
            sensordata=self._out_sensor,
            skip_checks=True,
        )
        final = self._out_state[:, -1]
        sensors = self._out_sensor
        floor_all = sensors[:, :, self._floor_all]
        feet = sensors[:, :, self._feet]
        bad = np.any((floor_all - feet.sum(axis=2) > 0.5) | (sensors[:, :, self._self] > 0.5), 1)
        diverged = diverged_rows(final[:, _QPOS], final[:, _QVEL], self.params.max_joint_speed)
        # MuJoCo resets a world whose accelerations turn NaN, Inf or huge (its "Nan, Inf or
        # huge value" warning) and steps on from the model's initial pose: the state looks
        # finite, but its clock restarted. Such a world diverged as surely as a NaN one.
        elapsed = final[:, 0] - began
        diverged |= np.abs(elapsed - self.params.substeps * self.model.opt.timestep) > (
            0.5 * self.model.opt.timestep
        )
        self._state[:] = final
        if diverged.any():
            # Leave a finite state behind; the env resets these rows before the next step.
            self._state[diverged, 1:] = 0.0
            self._state[diverged, _QPOS.start + 3] = 1.0
        return StepContacts(
            bad_contact=bad & ~diverged, foot_contact=feet[:, -1] > 0.5, diverged=diverged
        )

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None
