"""Physics backends, imported lazily by name so a missing engine only fails when asked for."""

from __future__ import annotations

import importlib
import importlib.util

from quadmimic.assets.quiet_import import native_output_silenced
from quadmimic.envs.backends.base import BackendParams, PhysicsBackend, StepContacts
from quadmimic.envs.state import SimState

# name -> (module, class, engine module whose presence makes the backend available)
BACKENDS = {
    "mujoco": ("quadmimic.envs.backends.mujoco_backend", "MujocoBackend", "mujoco"),
    "pybullet": ("quadmimic.envs.backends.pybullet_backend", "PybulletBackend", "pybullet"),
    # MuJoCo's physics again, on a Warp device: pip install -e ".[gpu]".
    "warp": ("quadmimic.envs.backends.warp_backend", "WarpBackend", "mujoco_warp"),
}
ENGINE_OF = {"mujoco": "mujoco", "pybullet": "bullet", "warp": "mujoco"}
"""The physics engine each backend runs: "every engine" (sim-to-sim, the contract suite) means
one backend per engine, the first installed in :data:`BACKENDS` order."""


class BackendUnavailableError(RuntimeError):
    """The requested backend's engine is not installed, or the name is unknown."""


def available_backends() -> dict[str, bool]:
    """Backend name -> whether its engine can be imported here (without importing it)."""
    return {
        name: importlib.util.find_spec(engine) is not None
        for name, (_, _, engine) in BACKENDS.items()
    }


def engine_backends() -> list[str]:
    """One installed backend per physics engine (MuJoCo C, Bullet): what "evaluate on every
    backend" means. The warp backend is MuJoCo's physics on another device, not a second
    engine, and on a CPU far slower; it is asked for by name."""
    chosen: dict[str, str] = {}
    for name, ok in available_backends().items():
        if ok:
            chosen.setdefault(ENGINE_OF[name], name)
    return list(chosen.values())


def backend_import_status() -> dict[str, str]:
    """Backend name -> "ok" or the import error, by importing each backend for real."""
    status = {}
    for name, (module_name, class_name, engine) in BACKENDS.items():
        try:
            getattr(importlib.import_module(module_name), class_name)
            with native_output_silenced():  # PyBullet's build-time banner
                importlib.import_module(engine)
            status[name] = "ok"
        except Exception as exc:  # any import failure is what we want to report
            status[name] = f"{type(exc).__name__}: {exc}"
    return status


def create_backend(name: str, num_envs: int, params: BackendParams) -> PhysicsBackend:
    if name not in BACKENDS:
        raise BackendUnavailableError(f"unknown backend {name!r} (known: {', '.join(BACKENDS)})")
    module_name, class_name, engine = BACKENDS[name]
    if importlib.util.find_spec(engine) is None:
        raise BackendUnavailableError(f"backend {name!r} needs the '{engine}' package")
    backend_class = getattr(importlib.import_module(module_name), class_name)
    return backend_class(num_envs, params)


__all__ = [
    "BACKENDS",
    "BackendParams",
    "BackendUnavailableError",
    "PhysicsBackend",
    "SimState",
    "StepContacts",
    "available_backends",
    "backend_import_status",
    "create_backend",
    "engine_backends",
]
