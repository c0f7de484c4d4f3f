"""Contact-based termination and ground friction, on real simulated states."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from quadmimic.assets.robot.rotations import quat_from_axis_angle
from quadmimic.envs import make
from quadmimic.envs.backends.mujoco_model import FLOOR
from quadmimic.envs.state import SimState
from tests.conftest import WITH_WARP

UPSIDE_DOWN = quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), np.array(np.pi))
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
# Thighs pointing forward-down and calves folded: the knees (thigh links) rest on the floor.
KNEELING = np.tile([0.0, -1.0, -2.3], 4)
# Front-left hip abducted past the bounds: its thigh hits the trunk (a self-contact).
SELF_CONTACT = np.array([0.22, 0.19, -2.31, -0.77, 1.39, -0.39, 0.17, 1.2, -1.2, 0.7, 1.39, -2.39])
# On Warp's CPU device the 100-step stand and the push-and-slide took 79 s and 60 s in a
# loaded run (2026-12-20): they run nightly (the warp backend's own per-world friction sliding and
# its replay beside MuJoCo run by default, tests/envs/backends/test_warp_backend.py).
WARP_NIGHTLY = [pytest.param(b, marks=pytest.mark.slow) if b == "warp" else b for b in WITH_WARP]


def _state(pos, quat, joints) -> SimState:
    return SimState(
        np.array([pos], float),
        np.array([quat], float),
        np.array([joints], float),
        np.zeros((1, 3)),
        np.zeros((1, 3)),
        np.zeros((1, 12)),
    )


def _mujoco_contacts(state: SimState) -> set[tuple[str, str]]:
    """The body pairs in contact at ``state`` per MuJoCo itself (the test's premise)."""
    from quadmimic.envs.backends.mujoco_model import MujocoModelSpec, build_model

    model = build_model(MujocoModelSpec(timestep=0.002, friction=0.8, kp=50.0, kd=2.0))
    data = mujoco.MjData(model)
    data.qpos[:] = np.concatenate([state.base_pos[0], state.base_quat[0], state.joint_pos[0]])
    mujoco.mj_forward(model, data)

    def label(geom: int) -> str:
        name = model.geom(geom).name
        return (
            name
            if name in (FLOOR,) or name.endswith("_foot")
            else model.body(model.geom_bodyid[geom]).name
        )

    return {tuple(sorted((label(c.geom1), label(c.geom2)))) for c in data.contact[: data.ncon]}


def _first_step(backend, motions, state, overrides=None):
    env = make("a1_imitation", motions, 1, backend=backend, seed=0, overrides=overrides or {})
    env.reset(clip_ids=[0], start_times=[0.0])
    env.backend.set_state(np.array([0]), state)
    result = env.step(np.zeros((1, 12)))
    env.close()
    return result


@pytest.mark.parametrize("backend", WITH_WARP)
def test_trunk_on_the_ground_terminates(backend, motions):
    state = _state([0.0, 0.0, 0.0565], UPSIDE_DOWN, np.tile([0.0, 0.75, -1.5], 4))
    assert _mujoco_contacts(state) == {(FLOOR, "trunk")}
    result = _first_step(backend, motions, state)
    assert result.terminated[0] and result.info["bad_contact"][0] and not result.truncated[0]


@pytest.mark.parametrize("backend", WITH_WARP)
def test_thigh_on_the_ground_terminates(backend, motions):
    state = _state([0.0, 0.0, 0.11], LEVEL, KNEELING)
    pairs = _mujoco_contacts(state)
    assert pairs and all(FLOOR in p and any(b.endswith("_upper") for b in p) for p in pairs)
    assert _first_step(backend, motions, state).terminated[0]


@pytest.mark.parametrize("backend", WITH_WARP)
def test_self_contact_terminates(backend, motions):
    state = _state([0.0, 0.0, 1.0], LEVEL, SELF_CONTACT)
    assert ("FL_upper", "trunk") in _mujoco_contacts(state)
    assert _first_step(backend, motions, state).terminated[0]


@pytest.mark.parametrize("backend", WARP_NIGHTLY)
def test_standing_on_the_feet_does_not_terminate(backend, motions):
    env = make("a1_imitation", motions, 1, backend=backend, seed=0)
    env.reset(clip_ids=[0], start_times=[0.0])
    for _ in range(100):
        result = env.step(np.zeros((1, 12)))
        assert not result.terminated[0]
    assert result.info["foot_contact"].all()
    env.close()


@pytest.mark.parametrize("backend", WITH_WARP)
def test_termination_can_be_disabled(backend, motions):
    state = _state([0.0, 0.0, 0.0565], UPSIDE_DOWN, np.tile([0.0, 0.75, -1.5], 4))
    result = _first_step(backend, motions, state, {"early_termination": False})
    assert result.info["bad_contact"][0] and not result.terminated[0]


def _slide_after_push(backend, motions, friction: float, speed: float = 1.0) -> float:
    """Forward distance of the base 1 s after a push to ``speed`` m/s, holding the nominal pose."""
    overrides = {"sim.friction": friction, "early_termination": False}
    env = make("a1_imitation", motions, 1, backend=backend, seed=0, overrides=overrides)
    env.reset(clip_ids=[0], start_times=[0.0])
    state = env.backend.get_state()
    start = state.base_pos[0, 0]
    state.base_lin_vel[:] = [speed, 0.0, 0.0]
    env.backend.set_state(np.array([0]), state)
    for _ in range(50):
        env.step(np.zeros((1, 12)))
    distance = env.backend.get_state().base_pos[0, 0] - start
    env.close()
    return float(distance)


@pytest.mark.parametrize("backend", WARP_NIGHTLY)
def test_low_friction_slides_farther_under_the_same_push(backend, motions):
    low = _slide_after_push(backend, motions, 0.3)
    high = _slide_after_push(backend, motions, 1.5)
    # Coulomb bound for a block: v² / (2 μ g) = 0.17 m at μ = 0.3, 0.034 m at μ = 1.5.
    assert low > 0.05, low
    assert abs(high) < 0.03, high
    assert low > high + 0.05
