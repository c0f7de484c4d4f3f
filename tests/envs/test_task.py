"""Reward and observation arithmetic on known states."""

from __future__ import annotations

import numpy as np
import pytest

from quadmimic.assets.robot.rotations import quat_from_yaw, quat_to_matrix
from quadmimic.envs import make
from quadmimic.envs.config import RewardConfig, TaskConfig
from quadmimic.envs.observation import ObservationLayout, observation
from quadmimic.envs.state import SimState
from quadmimic.envs.task import query_window, reward_terms, robot_features


def test_layout_matches_the_paper():
    layout = ObservationLayout(TaskConfig().reference_offsets)
    assert (layout.robot_size, layout.reference_size, layout.size) == (42, 24, 234)
    s = layout.slices()
    assert s["com"] == slice(0, 3) and s["base_rot"] == slice(3, 12)
    assert s["joint_pos"] == slice(12, 24) and s["com_vel"] == slice(24, 27)
    assert s["gyro"] == slice(27, 30) and s["joint_vel"] == slice(30, 42)
    assert s["ref[0].joint_pos"] == slice(42, 54) and s["ref[7].com"] == slice(231, 234)
    assert ObservationLayout((0.0,)).size == 66


def test_perfect_tracking_gives_the_maximum_and_each_term_its_weight(motions):
    cfg = RewardConfig()
    # On frame times (201 / 60 s): between frames the library lerps CoM and feet, which
    # differs from FK of the lerped pose by ~1e-10.
    ref = motions.query(np.array([1, 1, 0]), np.array([0.0, 201 / 60, 5.0]))
    terms = reward_terms(cfg, robot_features(motions.robot, ref.sim_state()), ref)
    np.testing.assert_allclose(terms["com"], 0.7, rtol=1e-12)
    np.testing.assert_allclose(terms["orientation"], 0.5, rtol=1e-12)
    np.testing.assert_allclose(terms["feet"], 0.15, rtol=1e-12)
    np.testing.assert_allclose(sum(terms.values()), 1.35, rtol=1e-12)


def test_reward_terms_decay_with_the_papers_sensitivities(motions):
    ref = motions.query(np.array([0]), np.array([1.0]))
    shifted = ref.sim_state()
    shifted.base_pos = shifted.base_pos + np.array([0.1, 0.0, 0.0])  # whole robot moves 10 cm
    terms = reward_terms(RewardConfig(), robot_features(motions.robot, shifted), ref)
    np.testing.assert_allclose(terms["com"], 0.7 * np.exp(-12.5 * 0.01), rtol=1e-9)
    np.testing.assert_allclose(terms["feet"], 0.15 * np.exp(-40.0 * 4 * 0.01), rtol=1e-9)
    np.testing.assert_allclose(terms["orientation"], 0.5, rtol=1e-12)
    turned = ref.sim_state()
    turned.base_quat = quat_from_yaw(np.array([0.3]))
    r_err = np.sum((quat_to_matrix(turned.base_quat) - np.eye(3)) ** 2)
    terms = reward_terms(RewardConfig(), robot_features(motions.robot, turned), ref)
    np.testing.assert_allclose(terms["orientation"], 0.5 * np.exp(-20.0 * r_err), rtol=1e-9)


def test_observation_slices_hold_the_known_state(motions):
    layout = ObservationLayout(TaskConfig().reference_offsets)
    s = layout.slices()
    yaw = np.pi / 2
    joint_pos = np.linspace(-0.3, 0.3, 12)[None]
    joint_vel = np.arange(12.0)[None]
    state = SimState(
        base_pos=np.array([[1.0, 2.0, 0.3]]),
        base_quat=quat_from_yaw(np.array([yaw])),
        joint_pos=joint_pos,
        base_lin_vel=np.array([[0.5, 0.0, 0.0]]),
        base_ang_vel=np.array([[1.0, 0.0, 0.0]]),  # world x; the base faces world y
        joint_vel=joint_vel,
    )
    features = robot_features(motions.robot, state)
    clip_ids, times = np.array([1]), np.array([0.1])
    _, window = query_window(motions, clip_ids, times, layout.reference_offsets)
    obs = observation(state, features, window)[0]
    assert obs.shape == (234,) and obs.dtype == np.float32
    np.testing.assert_allclose(obs[s["com"]], features.kin.com[0], rtol=1e-6)
    np.testing.assert_allclose(obs[s["base_rot"]], [0, -1, 0, 1, 0, 0, 0, 0, 1], atol=1e-7)
    np.testing.assert_allclose(obs[s["joint_pos"]], joint_pos[0], rtol=1e-6)
    np.testing.assert_allclose(obs[s["gyro"]], [0.0, -1.0, 0.0], atol=1e-7)  # body frame
    np.testing.assert_allclose(obs[s["joint_vel"]], joint_vel[0])
    np.testing.assert_allclose(obs[s["com_vel"]], features.com_vel[0], rtol=1e-6)
    for k, offset in enumerate(layout.reference_offsets):
        ref = motions.query(clip_ids, np.maximum(times + offset, 0.0))
        np.testing.assert_allclose(obs[s[f"ref[{k}].joint_pos"]], ref.joint_pos[0], rtol=1e-6)
        np.testing.assert_allclose(obs[s[f"ref[{k}].base_rot"]], ref.base_rot[0].ravel(), atol=1e-7)
        np.testing.assert_allclose(obs[s[f"ref[{k}].com"]], ref.com[0], rtol=1e-6)
    # t - 1.0, t - 0.5 and t - 0.2 all clamp to the first frame at t = 0.1.
    np.testing.assert_array_equal(obs[s["ref[0].com"]], obs[s["ref[2].com"]])


@pytest.mark.parametrize("name", ["a1_imitation", "a1_imitation_current_frame"])
def test_env_observation_after_reset_is_the_reference(motions, name):
    env = make(name, motions, num_envs=2, seed=0)
    obs = env.reset(clip_ids=[1, 0], start_times=[2.0, 0.0])
    s = env.layout.slices()
    ref = motions.query(np.array([1, 0]), np.array([2.0, 0.0]))
    np.testing.assert_allclose(obs[:, s["com"]], ref.com, rtol=1e-6)
    np.testing.assert_allclose(obs[:, s["joint_pos"]], ref.joint_pos, rtol=1e-6)
    if name == "a1_imitation_current_frame":
        np.testing.assert_allclose(obs[:, s["ref[0].joint_pos"]], ref.joint_pos, rtol=1e-6)
    env.close()
