"""Why the simulation step is 0.002 s (SimConfig's docstring has the numbers)."""

from __future__ import annotations

import numpy as np
import pytest

from quadmimic.assets.robot.kinematics import standing_height
from quadmimic.envs import make
from quadmimic.envs.task import robot_features
from tests.conftest import BACKENDS


def _replay_trot(backend, motions, timestep: float, seconds: float = 2.0):
    """Hold the trot reference's joint angles as PD targets; CoM and foot heights per step."""
    overrides = {"sim.timestep": timestep, "early_termination": False}
    env = make(
        "a1_imitation_action_prior", motions, 1, backend=backend, seed=0, overrides=overrides
    )
    env.reset(clip_ids=[1], start_times=[0.0])
    com, lowest_foot = [], []
    for _ in range(round(seconds / 0.02)):
        env.step(np.zeros((1, 12)))
        features = robot_features(motions.robot, env.backend.get_state())
        com.append(features.kin.com[0])
        lowest_foot.append(features.kin.feet[0, :, 2].min())
    env.close()
    return np.array(com), np.array(lowest_foot)


@pytest.mark.parametrize("backend", BACKENDS)
def test_default_step_converges_to_a_fine_step(backend, motions):
    fine, _ = _replay_trot(backend, motions, 0.0005)
    chosen, lowest = _replay_trot(backend, motions, 0.002)
    assert np.abs(chosen - fine).max() < 0.005  # measured 2 mm
    assert lowest.min() > motions.robot.foot_radius - 0.004  # feet sink < 4 mm (2.5 measured)


@pytest.mark.parametrize("backend", BACKENDS)
def test_standing_ten_seconds_is_stable(backend, motions):
    env = make("a1_imitation", motions, 1, backend=backend, seed=0)
    env.reset(clip_ids=[0], start_times=[0.0])
    heights = []
    for _ in range(499):
        result = env.step(np.zeros((1, 12)))
        assert not (result.terminated[0] or result.info["diverged"][0])
        heights.append(env.backend.get_state().base_pos[0, 2])
    heights = np.array(heights)
    assert np.ptp(heights[100:]) < 0.002  # settled: no drift or jitter
    # kp = 50 is soft: the knees give under the 12.5 kg trunk and the base sits 1.8 cm lower.
    assert 0.0 < standing_height() - heights[-1] < 0.03


@pytest.mark.parametrize("backend", BACKENDS)
def test_drop_lands_and_settles(backend, motions):
    env = make("a1_imitation", motions, 1, backend=backend, seed=0)
    env.reset(clip_ids=[0], start_times=[0.0])
    state = env.backend.get_state()
    state.base_pos[0, 2] += 0.15
    env.backend.set_state(np.array([0]), state)
    for _ in range(100):
        result = env.step(np.zeros((1, 12)))
        assert not result.info["diverged"][0] and not result.terminated[0]
    assert result.info["foot_contact"].all()
    assert abs(env.backend.get_state().base_pos[0, 2] - standing_height()) < 0.03
    env.close()
