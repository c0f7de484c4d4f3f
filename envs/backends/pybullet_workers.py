"""Worker processes of the PyBullet backend: one physics client per process.

PyBullet holds the GIL through ``stepSimulation``, so threads cannot use a second core;
processes can. Each worker owns a :class:`~quadmimic.envs.backends.pybullet_backend.
PybulletWorld` with a contiguous shard of the envs. The parent and the workers share three
arrays (states, PD targets, contact flags) in shared memory, so a control step moves no
arrays through pipes: the parent writes the targets, sends one short message to every worker,
and each worker steps its shard and writes states and flags in place before it answers.

Workers start from a fork server (``forkserver``; ``spawn`` where there is none) rather
than by forking the caller, which may run threads (MuJoCo's pool, torch) that a fork would
copy mid-flight. As with any such start method, a script that creates the envs at import
time needs the ``if __name__ == "__main__":`` guard. Workers are daemons, ``close`` joins
them, and a worker whose parent disappears sees its pipe close and exits.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import traceback
import weakref

import numpy as np

from quadmimic.envs.backends.base import BackendParams
from quadmimic.envs.backends.pybullet_backend import PybulletWorld
from quadmimic.envs.state import STATE_SIZE

_FLAGS = 6  # bad contact, 4 feet, diverged
_EXITED = (
    "a worker process exited (its error, if any, is on stderr). A script that creates "
    'PyBullet envs with num_threads > 1 must do so under `if __name__ == "__main__":`, '
    "since workers import the main module."
)
_JOIN_TIMEOUT = 5.0


def _context() -> multiprocessing.context.BaseContext:
    methods = multiprocessing.get_all_start_methods()
    if "forkserver" in methods:
        ctx = multiprocessing.get_context("forkserver")
        # The fork server imports PyBullet and this module once; every worker then starts
        # in milliseconds. (Only takes effect if the server is not running yet.)
        ctx.set_forkserver_preload(["pybullet", __name__])
        return ctx
    return multiprocessing.get_context("spawn")


def _views(buffers, num_envs: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    state_buf, targets_buf, flags_buf = buffers
    state = np.frombuffer(state_buf, dtype=np.float64).reshape(num_envs, STATE_SIZE)
    targets = np.frombuffer(targets_buf, dtype=np.float64).reshape(num_envs, 12)
    flags = np.frombuffer(flags_buf, dtype=np.uint8).reshape(num_envs, _FLAGS)
    return state, targets, flags


def _worker_main(conn, buffers, num_envs: int, lo: int, hi: int, params: BackendParams) -> None:
    """Serve ``("step",)``, ``("set", local_ids)``, ``("params", local_ids, rows)``,
    ``("push", local_ids, delta)``, ``("snapshot",)``, ``("restore", blob)`` and
    ``("close",)`` for envs lo..hi-1."""
    state, targets, flags = _views(buffers, num_envs)
    try:
        world = PybulletWorld(params, np.arange(lo, hi), state=state[lo:hi])
    except Exception:
        conn.send(("error", traceback.format_exc()))
        conn.close()
        return
    conn.send(("ok", None))
    try:
        while True:
            try:
                message = conn.recv()
            except (EOFError, OSError):  # the parent is gone
                break
            if message[0] == "close":
                break
            try:
                reply = None
                if message[0] == "step":
                    bad, foot, diverged = world.step(targets[lo:hi])
                    flags[lo:hi, 0] = bad
                    flags[lo:hi, 1:5] = foot
                    flags[lo:hi, 5] = diverged
                elif message[0] == "set":
                    ids = message[1]
                    world.set_state(ids, state[lo + ids])
                elif message[0] == "params":
                    world.set_env_params(message[1], message[2])
                elif message[0] == "push":
                    world.add_base_velocity(message[1], message[2])
                elif message[0] == "snapshot":
                    reply = world.snapshot()
                elif message[0] == "restore":
                    reply = world.restore(message[1])
                else:
                    raise ValueError(f"unknown command {message[0]!r}")
                conn.send(("ok", reply))
            except Exception:
                conn.send(("error", traceback.format_exc()))
    finally:
        world.close()
        conn.close()


class WorkerError(RuntimeError):
    """A PyBullet worker process failed; the message carries its traceback."""


class WorkerPool:
    """``num_workers`` processes stepping ``num_envs`` envs behind one batched interface.

    ``state`` is the shared (num_envs, STATE_SIZE) state array, current after every
    ``set_state`` and ``step``.
    """

    def __init__(self, num_envs: int, params: BackendParams, num_workers: int):
        ctx = _context()
        self.num_envs = num_envs
        buffers = (
            ctx.RawArray("d", num_envs * STATE_SIZE),
            ctx.RawArray("d", num_envs * 12),
            ctx.RawArray("B", num_envs * _FLAGS),
        )
        self.state, self._targets, self._flags = _views(buffers, num_envs)
        shards = np.array_split(np.arange(num_envs), num_workers)
        self.bounds = [(int(s[0]), int(s[-1]) + 1) for s in shards]
        self._conns = []
        self._procs = []
        try:
            for index, (lo, hi) in enumerate(self.bounds):
                parent_end, child_end = ctx.Pipe()
                proc = ctx.Process(
                    target=_worker_main,
                    args=(child_end, buffers, num_envs, lo, hi, params),
                    name=f"quadmimic-pybullet-{index}",
                    daemon=True,
                )
                proc.start()
                child_end.close()
                self._conns.append(parent_end)
                self._procs.append(proc)
            self._collect(self._conns)
        except BaseException:
            self.close()
            raise
        # Workers go when the pool is garbage collected without close().
        self._finalizer = weakref.finalize(self, _shutdown, self._conns, self._procs)

    @property
    def pids(self) -> list[int]:
        return [proc.pid for proc in self._procs]

    def _collect(self, conns) -> list:
        """Every worker's answer, in order; raises :class:`WorkerError` if one failed."""
        errors, replies = [], []
        for conn in conns:
            try:
                status, detail = conn.recv()
            except (EOFError, OSError):
                status, detail = "error", _EXITED
            if status != "ok":
                errors.append(detail)
            replies.append(detail)
        if errors:
            raise WorkerError("PyBullet worker failed:\n" + "\n".join(errors))
        return replies

    def set_state(self, env_ids: np.ndarray, rows: np.ndarray) -> None:
        self.state[env_ids] = rows
        busy = []
        for conn, (lo, hi) in zip(self._conns, self.bounds, strict=True):
            local = env_ids[(env_ids >= lo) & (env_ids < hi)] - lo
            if len(local):
                conn.send(("set", local))
                busy.append(conn)
        self._collect(busy)

    def _per_shard(self, command: str, env_ids: np.ndarray, rows: np.ndarray) -> None:
        """Send ``(command, local_ids, rows)`` to the workers owning some of ``env_ids``."""
        busy = []
        for conn, (lo, hi) in zip(self._conns, self.bounds, strict=True):
            mine = (env_ids >= lo) & (env_ids < hi)
            if mine.any():
                conn.send((command, env_ids[mine] - lo, rows[mine]))
                busy.append(conn)
        self._collect(busy)

    def set_env_params(self, env_ids: np.ndarray, rows: np.ndarray) -> None:
        """Per-env parameter rows (``EnvParams.to_array``) to the workers that own them."""
        self._per_shard("params", env_ids, rows)

    def add_base_velocity(self, env_ids: np.ndarray, delta: np.ndarray) -> None:
        """Pushes to the workers that own them; the state array is current afterwards."""
        self._per_shard("push", env_ids, delta)

    def step(self, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        self._targets[:] = targets
        for conn in self._conns:
            conn.send(("step",))
        self._collect(self._conns)
        flags = self._flags.astype(bool)
        return flags[:, 0], flags[:, 1:5], flags[:, 5]

    def snapshot(self) -> list[bytes]:
        """Each worker's :meth:`PybulletWorld.snapshot`, in shard order."""
        for conn in self._conns:
            conn.send(("snapshot",))
        return self._collect(self._conns)

    def restore(self, blobs: list[bytes]) -> bool:
        """Restore :meth:`snapshot`'s blobs; False if any shard's robots differ from the saved
        ones (the caller then sets every env's generalized state, the same in each shard)."""
        for conn, blob in zip(self._conns, blobs, strict=True):
            conn.send(("restore", blob))
        return all(self._collect(self._conns))

    def close(self) -> None:
        finalizer = getattr(self, "_finalizer", None)
        if finalizer is not None:
            finalizer()
        else:
            _shutdown(self._conns, self._procs)


def _shutdown(conns, procs) -> None:
    for conn in conns:
        with contextlib.suppress(BrokenPipeError, OSError):  # already gone
            conn.send(("close",))
    for proc in procs:
        proc.join(_JOIN_TIMEOUT)
        if proc.is_alive():
            proc.terminate()
            proc.join(_JOIN_TIMEOUT)
    for conn in conns:
        conn.close()
    conns.clear()
    procs.clear()
