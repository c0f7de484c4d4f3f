"""The backend settings the backend tests start from."""

from __future__ import annotations

from quadmimic.envs.backends import BackendParams


def backend_params(**changes) -> BackendParams:
    """The suite's simulation defaults at one thread, with ``changes`` applied."""
    base = dict(
        timestep=0.002,
        substeps=10,
        friction=0.8,
        kp=50.0,
        kd=2.0,
        contact_timeconst=0.005,
        num_threads=1,
    )
    return BackendParams(**{**base, **changes})
