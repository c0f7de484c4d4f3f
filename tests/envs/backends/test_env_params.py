"""Per-env physical parameters (``set_env_params``) on every backend: each changes what it
should, on the env it is given to, and the nominal row changes nothing."""

from __future__ import annotations

import numpy as np
import pytest

from quadmimic.assets.robot.a1 import NOMINAL_POSE, TRUNK_LINK
from quadmimic.assets.robot.kinematics import standing_height
from quadmimic.envs.backends import create_backend
from quadmimic.envs.backends.base import EnvParams
from quadmimic.envs.state import SimState
from tests.conftest import BACKENDS
from tests.envs.backends.backend_params import backend_params

pytestmark = pytest.mark.parametrize("backend", BACKENDS)


def _sliding(n: int, speed: float = 1.5) -> SimState:
    """Standing in the nominal pose, the whole robot moving sideways at ``speed``."""
    return SimState(
        np.tile([0.0, 0.0, standing_height()], (n, 1)),
        np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
        np.tile(NOMINAL_POSE, (n, 1)),
        np.tile([0.0, speed, 0.0], (n, 1)),
        np.zeros((n, 3)),
        np.zeros((n, 12)),
    )


def _run(backend, state: SimState, steps: int = 10) -> SimState:
    backend.set_state(np.arange(backend.num_envs), state)
    targets = np.tile(NOMINAL_POSE, (backend.num_envs, 1))
    for _ in range(steps):
        backend.step(targets)
    return backend.get_state()


def _with(n: int, env: int, **values) -> EnvParams:
    params = EnvParams.nominal(n, 0.8)
    for name, value in values.items():
        getattr(params, name)[env] = value
    return params


def test_the_nominal_row_changes_nothing(backend):
    plain, nominal = (
        create_backend(backend, 2, backend_params()),
        create_backend(backend, 2, backend_params()),
    )
    nominal.set_env_params(np.arange(2), EnvParams.nominal(2, 0.8))
    a, b = _run(plain, _sliding(2)), _run(nominal, _sliding(2))
    for name in ("base_pos", "base_lin_vel", "joint_pos", "joint_vel"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=0, atol=1e-12)
    plain.close()
    nominal.close()


def test_a_friction_draw_changes_sliding_as_that_ground_friction_would(backend):
    drawn = create_backend(backend, 2, backend_params())
    drawn.set_env_params(np.array([1]), _with(1, 0, friction=0.2))
    low = create_backend(backend, 1, backend_params(friction=0.2))
    state = _run(drawn, _sliding(2))
    slid = state.base_pos[:, 1]
    assert slid[1] > slid[0] + 0.02  # the slippery env slides farther
    # Env 1 is a world of ground friction 0.2 (PyBullet: 0.8 x 0.25, hence a tolerance).
    np.testing.assert_allclose(slid[1], _run(low, _sliding(1)).base_pos[0, 1], atol=1e-6)
    drawn.close()
    low.close()


def _trunk_mass(backend, env: int) -> float:
    if backend.name == "mujoco":
        model = backend._models[env]
        return float(model.body_mass[model.body(TRUNK_LINK).id])
    world = backend._world
    return world._p.getDynamicsInfo(int(world.bodies[env]), -1, physicsClientId=world.client)[0]


def test_a_trunk_mass_draw_changes_that_robots_mass_only(backend):
    sim = create_backend(backend, 2, backend_params())
    nominal = _trunk_mass(sim, 0)
    sim.set_env_params(np.array([1]), _with(1, 0, added_mass=0.75))
    assert _trunk_mass(sim, 1) == pytest.approx(nominal + 0.75, abs=1e-12)
    assert _trunk_mass(sim, 0) == nominal
    if backend == "mujoco":
        assert sim._models[0] is sim.model  # env 0 keeps the shared model
    # Heavier on the same PD servos: the trunk sags lower.
    state = _run(sim, _sliding(2, speed=0.0), steps=25)
    assert state.base_pos[1, 2] < state.base_pos[0, 2] - 1e-4
    sim.close()


def test_gain_scales_are_those_gains(backend):
    scaled = create_backend(backend, 1, backend_params())
    scaled.set_env_params(np.array([0]), _with(1, 0, kp_scale=1.5, kd_scale=0.5))
    stiff = create_backend(backend, 1, backend_params(kp=75.0, kd=1.0))
    a, b = _run(scaled, _sliding(1)), _run(stiff, _sliding(1))
    np.testing.assert_allclose(a.joint_pos, b.joint_pos, rtol=0, atol=1e-12)
    scaled.close()
    stiff.close()


def test_motor_strength_scales_gains_and_torque_limit(backend):
    weak = create_backend(backend, 1, backend_params())
    weak.set_env_params(np.array([0]), _with(1, 0, motor_strength=0.5, kp_scale=2.0, kd_scale=2.0))
    plain = create_backend(backend, 1, backend_params())
    a, b = _run(weak, _sliding(1, 0.0), 25), _run(plain, _sliding(1, 0.0), 25)
    # Same PD law (0.5 x 2 x kp), half the effort limit: no difference while unsaturated, so
    # only the limit is checked here.
    np.testing.assert_allclose(a.joint_pos, b.joint_pos, atol=1e-3)
    if backend == "mujoco":
        np.testing.assert_allclose(
            weak._models[0].actuator_forcerange, 0.5 * weak.model.actuator_forcerange
        )
    else:
        effort = weak._world._effort
        assert np.all(weak._world.env_params[:, 7] == 0.5) and np.all(effort > 0)
    weak.close()
    plain.close()


def test_com_offset_moves_the_mujoco_trunk_and_pybullet_refuses_it(backend):
    sim = create_backend(backend, 1, backend_params())
    params = _with(1, 0, com_offset=[0.02, 0.0, -0.01])
    if backend == "mujoco":
        sim.set_env_params(np.array([0]), params)
        trunk = sim.model.body(TRUNK_LINK).id
        shift = sim._models[0].body_ipos[trunk] - sim.model.body_ipos[trunk]
        np.testing.assert_allclose(shift, [0.02, 0.0, -0.01], atol=1e-15)
    else:
        with pytest.raises(ValueError, match="MuJoCo only"):
            sim.set_env_params(np.array([0]), params)
    sim.close()
