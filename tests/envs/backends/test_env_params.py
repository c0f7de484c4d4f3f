"""Per-env physical parameters (``set_env_params``) on every backend: each changes what it
should, on the env it is given to, and the nominal row changes nothing."""

from __future__ import annotations

import numpy as np
import pytest

from quadmimic.assets.robot.a1 import NOMINAL_POSE, TRUNK_LINK
from quadmimic.assets.robot.kinematics import standing_height
from quadmimic.assets.robot.model import load_robot
from quadmimic.assets.robot.rotations import quat_to_matrix
from quadmimic.envs.backends import create_backend
from quadmimic.envs.backends.base import EnvParams
from quadmimic.envs.state import SimState, pack_state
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


def _robot_com(backend, env: int) -> np.ndarray:
    """Centre of mass of env ``env``'s whole robot (world frame, from its slot's origin)."""
    if backend.name == "mujoco":
        import mujoco

        model = backend._models[env]
        data = mujoco.MjData(model)
        data.qpos[:] = backend._state[env, 1:20]
        mujoco.mj_kinematics(model, data)
        return (model.body_mass[:, None] * data.xipos).sum(axis=0) / model.body_mass.sum()
    world = backend._world
    p, body, cid = world._p, int(world.bodies[env]), world.client
    pos = [p.getBasePositionAndOrientation(body, physicsClientId=cid)[0]]
    for link in range(world.layout.num_links):  # link CoMs (linkWorldPosition)
        pos.append(
            p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=cid)[0]
        )
    mass = [p.getDynamicsInfo(body, j, physicsClientId=cid)[0] for j in range(-1, len(pos) - 1)]
    mass = np.array(mass)
    return (mass[:, None] * np.array(pos)).sum(axis=0) / mass.sum() - world.origin[env]


def test_a_com_offset_moves_the_robots_centre_of_mass_by_the_trunks_share(backend):
    """An offset d (trunk frame) moves the trunk's centre of mass by R d, so the robot's by
    (trunk mass / robot mass) R d, with the trunk's added mass counted: on PyBullet too, whose
    trunk link is MuJoCo's trunk body without the 1 g imu link welded to it."""
    sim = create_backend(backend, 2, backend_params())
    state = _sliding(2, speed=0.0)
    quat = np.array([0.9, 0.2, -0.3, 0.25])
    state.base_quat[:] = quat / np.linalg.norm(quat)
    offset = np.array([0.02, -0.01, 0.015])
    params = EnvParams.nominal(2, 0.8)
    params.added_mass[:] = 0.5
    params.com_offset[1] = offset
    sim.set_env_params(np.arange(2), params)
    sim.set_state(np.arange(2), state)  # the same pose in both envs
    robot = load_robot()
    share = (robot.trunk_mass + 0.5) / (robot.total_mass + 0.5)
    expected = share * quat_to_matrix(state.base_quat[0]) @ offset
    np.testing.assert_allclose(_robot_com(sim, 1) - _robot_com(sim, 0), expected, atol=1e-9)
    # The state stays the trunk link's (PyBullet: converted with the moved inertial frame).
    np.testing.assert_allclose(pack_state(sim.get_state()), pack_state(state), atol=1e-12)
    sim.close()


def _nose_down(state: SimState) -> np.ndarray:
    """sin(pitch) of each trunk: how far below the horizon its x axis points."""
    return -quat_to_matrix(state.base_quat)[:, 2, 0]


def test_a_forward_com_pitches_the_standing_robot_nose_down(backend):
    """Standing 0.5 s on PD-held nominal joints: with the CoM 3 cm forward the front legs carry
    more and give more, so the trunk pitches nose down against the nominal robot, and nose up
    with it 3 cm back (MuJoCo: 5.4 and 5.6 mrad; PyBullet 4.5 and 4.5)."""
    sim = create_backend(backend, 3, backend_params())
    params = EnvParams.nominal(3, 0.8)
    params.com_offset[0] = [0.03, 0.0, 0.0]
    params.com_offset[2] = [-0.03, 0.0, 0.0]
    sim.set_env_params(np.arange(3), params)
    forward, nominal, back = _nose_down(_run(sim, _sliding(3, speed=0.0), steps=25))
    assert forward > nominal + 3e-3 and nominal > back + 3e-3
    sim.close()


def test_an_offset_set_back_to_zero_is_the_nominal_robot_bit_for_bit(backend):
    """Offsets given and taken back (PyBullet: env 1's robot rebuilt twice) leave a robot that
    steps exactly like one never offset."""
    sim = create_backend(backend, 2, backend_params())
    fresh = create_backend(backend, 2, backend_params())
    sim.set_env_params(np.array([1]), _with(1, 0, com_offset=[0.02, 0.01, -0.01]))
    _run(sim, _sliding(2, speed=0.0))
    sim.set_env_params(np.arange(2), EnvParams.nominal(2, 0.8))
    if backend == "pybullet":
        assert [k for k, _ in sim._world._rebuilds] == [1, 1]
    a, b = _run(sim, _sliding(2)), _run(fresh, _sliding(2))
    np.testing.assert_array_equal(pack_state(a)[1], pack_state(b)[1])
    sim.close()
    fresh.close()
