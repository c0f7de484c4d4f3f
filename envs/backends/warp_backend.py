"""MuJoCo Warp backend: the MuJoCo backend's model, N worlds in one ``mujoco_warp`` Data.

The model is the one :func:`~quadmimic.envs.backends.mujoco_model.build_model` compiles from
``MjSpec``, put on a Warp device (a GPU when there is one, else Warp's CPU device, where it
is slow: for correctness checks). The per-env parameters domain randomisation draws are
batched model fields (one row per world), written from a host ``MjModel`` copy after
``mj_setConst`` so every derived constant is MuJoCo's. The termination rule reads the same
contact sensors as the MuJoCo backend, accumulated on the device at every substep by one small
kernel, so a control step is a fixed sequence of launches: on a GPU it is captured once as a
CUDA graph and replayed.

Warp computes in float32: the same state gives the MuJoCo backend's step to float32 rounding,
and a rollout stays within millimetres of it (tests/envs/backends/test_warp_backend.py).
The :class:`~quadmimic.envs.backends.base.PhysicsBackend` methods hand the task numpy arrays
(one host copy of the batch per control step). The ``*_tensors`` methods are the same
operations on torch tensors on the device, views of Warp's arrays with no host copy: the
device env (:mod:`quadmimic.envs.device_env`) steps through them. On a GPU, Warp's stream is a
blocking one, which orders its launches against torch's default stream without a sync.
"""

from __future__ import annotations

import copy
import os

import numpy as np
import warp as wp

from quadmimic.assets.quiet_import import native_output_silenced
from quadmimic.assets.robot.a1 import NOMINAL_POSE
from quadmimic.assets.robot.kinematics import standing_height
from quadmimic.envs.backends.base import BackendParams, EnvParams, StepContacts
from quadmimic.envs.backends.mujoco_model import (
    SENSOR_FLOOR_ALL,
    SENSOR_FOOT,
    SENSOR_SELF,
    MujocoModelSpec,
    apply_env_params,
    build_model,
    diverged_rows,
    nominal_qpos,
    qpos_qvel_of,
    sensor_slices,
    state_of,
)
from quadmimic.envs.state import SimState

DEVICE_ENV = "QUADMIMIC_WARP_DEVICE"
"""Environment variable naming the Warp device ("cpu", "cuda:0", ...); default: the first
GPU if Warp sees one, else the CPU."""

# Model fields that get one row per world: what EnvParams changes, and the constants
# mj_setConst derives from it.
BATCHED_FIELDS = (
    "geom_friction",
    "body_mass",
    "body_ipos",
    "body_subtreemass",
    "body_invweight0",
    "dof_invweight0",
    "actuator_gainprm",
    "actuator_biasprm",
    "actuator_forcerange",
)
# Per-world capacities. MuJoCo C, over 300 random tumbles of 200 steps with random targets,
# peaked at 40 contacts and 160 constraint rows; both have room to spare. Warp drops what does
# not fit and flags the world: step() reports such a world diverged (its physics left out
# contacts), so the env resets it, as after a NaN. The contact buffer (contacts x worlds) is
# shared, so its overflow flags every world: whose contacts were dropped is not known.
CONTACTS_PER_WORLD = 64
CONSTRAINTS_PER_WORLD = 256
SNAPSHOT_WIDTH = 1 + 19 + 18 + 18  # time, qpos, qvel, qacc_warmstart


@wp.kernel
def _flag_bad_contacts(
    sensordata: wp.array2d(dtype=float),
    floor_all: int,
    self_contacts: int,
    foot0: int,
    foot1: int,
    foot2: int,
    foot3: int,
    bad: wp.array(dtype=int),
):
    # The MuJoCo backend's rule: a floor contact of the robot that is not a foot, or any
    # self-contact, at this substep.
    w = wp.tid()
    feet = sensordata[w, foot0] + sensordata[w, foot1] + sensordata[w, foot2]
    feet += sensordata[w, foot3]
    if sensordata[w, floor_all] - feet > 0.5 or sensordata[w, self_contacts] > 0.5:
        bad[w] = 1


def warp_device(name: str | None = None):
    """The Warp device to simulate on: ``name``, else ``$QUADMIMIC_WARP_DEVICE``, else the
    first GPU, else the CPU."""
    wp.config.quiet = True  # no banner
    wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)  # nor a line per module
    with native_output_silenced():  # Warp's native "no CUDA driver" line, on a CPU machine
        wp.init()
    name = name or os.environ.get(DEVICE_ENV)
    if name is None:
        name = "cuda:0" if wp.is_cuda_available() else "cpu"
    return wp.get_device(name)


def device_name(device) -> str:
    """What a figure measured on ``device`` must say: the GPU's name, or the CPU."""
    if device.is_cuda:
        return f"{device.alias} ({device.name})"
    return f"{device.alias} (Warp's CPU device)"


class WarpBackend:
    """N A1 robots in MuJoCo Warp; see :class:`quadmimic.envs.backends.base.PhysicsBackend`."""

    name = "warp"
    hidden_state = False  # set_state also clears the solver's warm start of those worlds

    def __init__(
        self,
        num_envs: int,
        params: BackendParams,
        device: str | None = None,
        contacts_per_world: int = CONTACTS_PER_WORLD,
        constraints_per_world: int = CONSTRAINTS_PER_WORLD,
    ):
        import mujoco
        import mujoco_warp as mjw

        self._mjw = mjw
        self.num_envs = num_envs
        self.params = params
        self.device = warp_device(device)
        self.model = build_model(MujocoModelSpec.of(params))
        # MuJoCo Warp never auto-resets (and refuses the flag): a NaN world stays NaN and
        # step() reports it, as the MuJoCo backend does with the flag set.
        self._host = copy.copy(self.model)
        self._host.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        self._scratch_model = copy.copy(self._host)
        self._scratch_data = mujoco.MjData(self._host)
        adr = sensor_slices(self.model)
        self._sensors = (adr[SENSOR_FLOOR_ALL], adr[SENSOR_SELF], *(adr[s] for s in SENSOR_FOOT))
        self._feet = [adr[s] for s in SENSOR_FOOT]
        with wp.ScopedDevice(self.device):
            self.m = mjw.put_model(self._host, {f: num_envs for f in BATCHED_FIELDS})
            # Overflows are read from d.overflow and reported (below), not printed per kernel.
            self.m.opt.warn_overflow = 0
            self.d = mjw.put_data(
                self._host,
                mujoco.MjData(self._host),
                nworld=num_envs,
                nconmax=contacts_per_world,
                njmax=constraints_per_world,
            )
            self._bad = wp.zeros(num_envs, dtype=int)
        # One world's row of each batched field, vector elements included (vec3 -> 3).
        self._row_shapes = {f: getattr(self.m, f).numpy().shape[1:] for f in BATCHED_FIELDS}
        self._graph = None
        self._on_device = None  # torch copies of constants, made on first use
        self._views: dict = {}  # torch views of the Data arrays, made on first use
        self._parked = nominal_qpos(standing_height(), NOMINAL_POSE)
        self._park(np.arange(num_envs))

    # -- state -------------------------------------------------------------------------------
    def _write(self, env_ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Put rows of qpos / qvel into worlds ``env_ids``: time and warm start cleared."""
        for array, rows in (
            (self.d.qpos, qpos),
            (self.d.qvel, qvel),
            (self.d.qacc_warmstart, 0.0),
            (self.d.time, 0.0),
        ):
            host = array.numpy()  # a view on the CPU device, a copy on a GPU
            host[env_ids] = rows
            array.assign(host)

    def _park(self, env_ids: np.ndarray) -> None:
        """Worlds ``env_ids`` standing still in the nominal pose: a finite state clear of the
        floor, since the worlds share one contact buffer that a robot inside the floor fills."""
        rows = np.repeat(self._parked[None], len(env_ids), axis=0)
        self._write(env_ids, rows, np.zeros((len(env_ids), 18)))

    def set_state(self, env_ids: np.ndarray, state: SimState) -> None:
        qpos, qvel = qpos_qvel_of(state)
        self._write(np.asarray(env_ids), qpos, qvel)

    def get_state(self) -> SimState:
        return state_of(self.d.qpos.numpy(), self.d.qvel.numpy())

    def state_tensors(self) -> SimState:
        """:meth:`get_state` as float32 torch tensors on the Warp device, no host copy (needs
        torch). All fields but the angular velocity are views of the device arrays: the next
        step or ``set_state`` changes them, so clone what must outlive it."""
        return state_of(self._tensor("qpos"), self._tensor("qvel"))

    def set_state_tensors(self, rows, state: SimState) -> None:
        """Worlds where the (N,) bool tensor ``rows`` is set take ``state`` (N rows, float32
        tensors on the device; the other rows are ignored), time and warm start cleared."""
        self._write_tensors(rows, *qpos_qvel_of(state))

    def _write_tensors(self, rows, qpos, qvel) -> None:
        """:meth:`_write` on the device: worlds where ``rows`` is set take rows of ``qpos`` /
        ``qvel`` (tensors or numbers), time and warm start cleared."""
        import torch

        mask = rows[:, None]
        for name, new in (("qpos", qpos), ("qvel", qvel), ("qacc_warmstart", 0.0)):
            view = self._tensor(name)
            view.copy_(torch.where(mask, new, view))
        self._tensor("time").masked_fill_(rows, 0.0)

    def step_tensors(self, targets):
        """:meth:`step` with (N, 12) float32 targets on the device; returns ``bad_contact``,
        ``foot_contact``, ``diverged`` as bool tensors on the device, diverged worlds parked
        (as :meth:`step` does), with no host copy."""
        self._tensor("ctrl").copy_(targets)
        # Warp launches on its own stream, torch on CUDA's legacy default stream. Warp's
        # streams are blocking, so the two are ordered with no host sync; torch's default
        # stream could not host the graph capture.
        self._launch()
        qpos, qvel = self._tensor("qpos"), self._tensor("qvel")
        diverged = diverged_rows(qpos, qvel, self.params.max_joint_speed)
        diverged |= self._tensor("overflow") != 0
        parked, feet = self._device_constants(qpos)
        self._write_tensors(diverged, parked, 0.0)  # as _park does on the host
        sensors = self._tensor("sensordata")
        bad = (self._tensor("bad") != 0) & ~diverged
        return bad, sensors[:, feet] > 0.5, diverged

    def _device_constants(self, like):
        """The parked pose and the foot sensors' columns as device tensors, made once (a
        Python list index is copied to the device at every use)."""
        cached = self._on_device
        if cached is None:
            import torch

            cached = (
                torch.as_tensor(self._parked, dtype=like.dtype, device=like.device),
                torch.as_tensor(self._feet, device=like.device),
            )
            self._on_device = cached
        return cached

    def _tensor(self, name: str):
        """The torch view of Data array ``name`` (``bad``: the contact flags; ``model.<f>``:
        a batched model field), made once: the arrays are written in place, never
        reallocated, so a view stays valid."""
        view = self._views.get(name)
        if view is None:
            if name == "bad":
                array = self._bad
            elif name.startswith("model."):
                array = getattr(self.m, name[len("model.") :])
            else:
                array = getattr(self.d, name)
            view = wp.to_torch(array)
            self._views[name] = view
        return view

    def physics_snapshot(self) -> np.ndarray:
        """(N, 56) float64: every world's time, qpos, qvel and solver warm start, the whole of
        what the next step reads (float32 values, so the round trip is exact)."""
        d = self.d
        return np.concatenate(
            [
                d.time.numpy()[:, None],
                d.qpos.numpy(),
                d.qvel.numpy(),
                d.qacc_warmstart.numpy(),
            ],
            axis=1,
        ).astype(np.float64)

    def load_physics_snapshot(self, snapshot: np.ndarray) -> bool:
        """Restore :meth:`physics_snapshot` (exact: True); ValueError if malformed."""
        snapshot = np.asarray(snapshot, dtype=np.float64)
        if snapshot.shape != (self.num_envs, SNAPSHOT_WIDTH) or not np.isfinite(snapshot).all():
            raise ValueError(
                f"a warp snapshot must be finite, of shape {(self.num_envs, SNAPSHOT_WIDTH)}, "
                f"got {snapshot.shape}"
            )
        parts = np.split(snapshot, [1, 20, 38], axis=1)
        arrays = (self.d.time, self.d.qpos, self.d.qvel, self.d.qacc_warmstart)
        for array, part in zip(arrays, parts, strict=True):
            array.assign(part.reshape(array.shape).astype(np.float32))
        return True

    # -- per-env parameters -----------------------------------------------------------------
    def set_env_params(self, env_ids: np.ndarray, params: EnvParams) -> None:
        """Each env's row of the batched model fields, as the MuJoCo backend's per-env model
        copy has them (:func:`~quadmimic.envs.backends.mujoco_model.apply_env_params`)."""
        ids = np.asarray(env_ids).reshape(-1)
        rows = self.model_rows(params)
        for f in BATCHED_FIELDS:
            host = getattr(self.m, f).numpy()
            host[ids] = rows[f]
            getattr(self.m, f).assign(host)

    def model_rows(self, params: EnvParams) -> dict[str, np.ndarray]:
        """The batched model fields' rows (float32, one per row of ``params``) that
        :meth:`set_env_params` writes: MuJoCo's per-env model copy, ``mj_setConst`` included."""
        n = len(params.friction)
        shapes = self._row_shapes
        rows = {f: np.empty((n, *shape), dtype=np.float32) for f, shape in shapes.items()}
        model, base = self._scratch_model, self._host
        for i in range(n):
            apply_env_params(
                model, base, params, i, self.params.kp, self.params.kd, self._scratch_data
            )
            for f in BATCHED_FIELDS:
                rows[f][i] = getattr(model, f).reshape(shapes[f])
        return rows

    def set_model_rows_tensors(self, rows, values: dict) -> None:
        """Worlds where the (N,) bool tensor ``rows`` is set take the model rows ``values``
        (field -> (N, ...) float32 tensors on the device, as :meth:`model_rows` makes them)."""
        import torch

        for f in BATCHED_FIELDS:
            view = self._tensor(f"model.{f}")
            mask = rows.reshape(-1, *([1] * (view.dim() - 1)))
            view.copy_(torch.where(mask, values[f], view))

    def add_base_velocity_tensors(self, rows, delta) -> None:
        """:meth:`add_base_velocity` on the device: worlds where ``rows`` is set get the
        (N, 3) world-frame ``delta`` added to their linear velocity."""
        qvel = self._tensor("qvel")
        qvel[:, :3] += delta * rows[:, None]

    def add_base_velocity(self, env_ids: np.ndarray, delta: np.ndarray) -> None:
        """Add ``delta`` (world frame) to the free joint's linear velocity: a push."""
        qvel = self.d.qvel.numpy()
        qvel[np.asarray(env_ids), :3] += np.asarray(delta, dtype=np.float32)
        self.d.qvel.assign(qvel)

    # -- stepping ----------------------------------------------------------------------------
    def _substeps(self) -> None:
        self._bad.zero_()
        self.d.overflow.zero_()  # Warp only ever sets its bits
        for _ in range(self.params.substeps):
            self._mjw.step(self.m, self.d)
            wp.launch(
                _flag_bad_contacts,
                dim=self.num_envs,
                inputs=[self.d.sensordata, *self._sensors, self._bad],
            )

    def _launch(self) -> None:
        """One control step's launches; on a GPU, replays of a CUDA graph."""
        with wp.ScopedDevice(self.device):
            if not self.device.is_cuda:
                self._substeps()
            else:
                if self._graph is None:  # the first step compiles; capture the second
                    self._substeps()
                    with wp.ScopedCapture() as capture:
                        self._substeps()
                    self._graph = capture.graph
                    # The capture ran nothing: the step above was the real one.
                else:
                    wp.capture_launch(self._graph)

    def step(self, targets: np.ndarray) -> StepContacts:
        self.d.ctrl.assign(np.asarray(targets, dtype=np.float32))
        self._launch()
        diverged = diverged_rows(
            self.d.qpos.numpy(), self.d.qvel.numpy(), self.params.max_joint_speed
        )
        diverged |= self.d.overflow.numpy() != 0
        if diverged.any():
            # Leave a finite state behind; the env resets these rows before the next step.
            self._park(np.flatnonzero(diverged))
        sensors = self.d.sensordata.numpy()
        bad = self._bad.numpy().astype(bool)
        return StepContacts(
            bad_contact=bad & ~diverged,
            foot_contact=sensors[:, self._feet] > 0.5,
            diverged=diverged,
        )

    def close(self) -> None:
        self._graph = None
