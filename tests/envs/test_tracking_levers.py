"""The tracking recipe's task switches on known states: heading-frame observation,
tracking-error termination, failure-binned start times."""

from __future__ import annotations

import numpy as np
import pytest

from quadmimic.assets.robot.rotations import quat_from_yaw, quat_multiply, quat_to_matrix
from quadmimic.envs import make
from quadmimic.envs.config import TaskConfig, override
from quadmimic.envs.observation import ObservationLayout, heading_rotation, observation
from quadmimic.envs.sampling import StartSamplingConfig, StartTimeSampler
from quadmimic.envs.task import query_window, robot_features


def _turned_and_moved(state, window, yaw: float, shift: np.ndarray):
    """The same scene rotated about the world z axis by ``yaw`` and shifted by ``shift``."""
    q = quat_from_yaw(np.array([yaw]))
    rot = quat_to_matrix(q)[0]
    new_state = state.take(np.arange(len(state.base_pos)))
    new_state.base_pos = state.base_pos @ rot.T + shift
    new_state.base_quat = quat_multiply(np.repeat(q, len(state.base_quat), 0), state.base_quat)
    new_state.base_lin_vel = state.base_lin_vel @ rot.T
    new_state.base_ang_vel = state.base_ang_vel @ rot.T
    moved = type(window)(
        base_pos=window.base_pos @ rot.T + shift,
        base_quat=window.base_quat,
        joint_pos=window.joint_pos,
        base_lin_vel=window.base_lin_vel,
        base_ang_vel=window.base_ang_vel,
        joint_vel=window.joint_vel,
        base_rot=rot @ window.base_rot,
        com=window.com @ rot.T + shift,
        feet=window.feet,
    )
    return new_state, moved


def test_heading_observation_is_invariant_to_where_and_which_way_the_scene_is(motions):
    layout = ObservationLayout(TaskConfig().reference_offsets)
    clip_ids, times = np.array([1, 1]), np.array([2.0, 4.5])
    ref, window = query_window(motions, clip_ids, times, layout.reference_offsets)
    state = ref.sim_state()
    state.base_pos = state.base_pos + np.array([0.05, -0.03, 0.01])  # off the reference
    state.base_lin_vel = state.base_lin_vel + np.array([0.2, 0.1, 0.0])
    obs = observation(state, robot_features(motions.robot, state), window, "heading")
    turned, turned_window = _turned_and_moved(state, window, 2.1, np.array([7.0, -3.0, 0.0]))
    obs_turned = observation(
        turned, robot_features(motions.robot, turned), turned_window, "heading"
    )
    np.testing.assert_allclose(obs_turned, obs, atol=2e-5)
    world = observation(state, robot_features(motions.robot, state), window, "world")
    world_turned = observation(
        turned, robot_features(motions.robot, turned), turned_window, "world"
    )
    assert np.abs(world_turned - world).max() > 1.0  # the paper's frame is not invariant


def test_heading_observation_of_a_robot_on_its_reference(motions):
    """On the reference, the current-time reference CoM is zero in the robot's frame."""
    layout = ObservationLayout((0.0,))
    s = layout.slices()
    ref, window = query_window(motions, np.array([1]), np.array([3.0]), (0.0,))
    state = ref.sim_state()
    features = robot_features(motions.robot, state)
    obs = observation(state, features, window, "heading")[0]
    np.testing.assert_allclose(obs[s["ref[0].com"]], 0.0, atol=1e-6)
    np.testing.assert_allclose(obs[s["com"]][:2], 0.0)
    np.testing.assert_allclose(obs[s["com"]][2], features.kin.com[0, 2], rtol=1e-6)
    # The base rotation without its yaw: its first column has no y component.
    base = obs[s["base_rot"]].reshape(3, 3)
    assert abs(base[1, 0]) < 1e-6 and base[0, 0] > 0
    np.testing.assert_allclose(obs[s["ref[0].base_rot"]], base.ravel(), atol=1e-6)


def test_heading_rotation_is_the_yaw_alone():
    yaw = np.array([0.4, -2.9])
    rot = quat_to_matrix(quat_from_yaw(yaw))
    np.testing.assert_allclose(heading_rotation(rot), rot, atol=1e-12)


@pytest.mark.parametrize(("offset", "ends"), [(0.4, False), (0.6, True)])
def test_a_com_error_beyond_the_bound_terminates(motions, offset, ends):
    config = override(TaskConfig(), {"termination.com_error": 0.5})
    env = make("a1_imitation", motions, num_envs=1, config=config, seed=0)
    env.reset(clip_ids=[0], start_times=[1.0])
    state = env.backend.get_state()
    state.base_pos = state.base_pos + np.array([offset, 0.0, 0.0])  # stand beside the clip
    env.backend.set_state(np.array([0]), state)
    result = env.step(np.zeros((1, 12)))
    assert bool(result.terminated[0]) is ends
    assert result.info["com_error"][0] == pytest.approx(offset, abs=0.02)
    env.close()


def test_an_orientation_error_beyond_the_bound_terminates(motions):
    config = override(TaskConfig(), {"termination.orientation_error": 1.0})
    env = make("a1_imitation", motions, num_envs=2, config=config, seed=0)
    env.reset(clip_ids=[0, 0], start_times=[1.0, 1.0])
    state = env.backend.get_state()
    state.base_quat = quat_from_yaw(np.array([0.5, 1.3]))  # turned on the spot
    env.backend.set_state(np.arange(2), state)
    result = env.step(np.zeros((2, 12)))
    assert result.terminated.tolist() == [False, True]
    env.close()


@pytest.mark.parametrize(("bound", "ends"), [(0.5, False), (0.3, True)])
def test_a_feet_error_beyond_the_bound_terminates(motions, bound, ends):
    """The whole robot 0.4 m beside its clip: every foot is 0.4 m off."""
    config = override(TaskConfig(), {"termination.feet_error": bound})
    env = make("a1_imitation", motions, num_envs=1, config=config, seed=0)
    env.reset(clip_ids=[0], start_times=[1.0])
    state = env.backend.get_state()
    state.base_pos = state.base_pos + np.array([0.0, 0.4, 0.0])
    env.backend.set_state(np.array([0]), state)
    result = env.step(np.zeros((1, 12)))
    assert result.info["feet_error"][0] == pytest.approx(0.4, abs=0.03)
    assert bool(result.terminated[0]) is ends
    env.close()


def test_without_bounds_the_same_offset_survives(motions):
    env = make("a1_imitation", motions, num_envs=1, seed=0)
    env.reset(clip_ids=[0], start_times=[1.0])
    state = env.backend.get_state()
    state.base_pos = state.base_pos + np.array([0.6, 0.0, 0.0])
    env.backend.set_state(np.array([0]), state)
    assert not env.step(np.zeros((1, 12))).terminated[0]
    env.close()


def test_uniform_start_times_are_the_papers_draw():
    durations = np.array([10.0, 4.0])
    sampler = StartTimeSampler(StartSamplingConfig(), durations, 0.02)
    clips = np.array([0, 1, 1, 0])
    got = sampler.sample(clips, np.random.default_rng(3))
    want = np.random.default_rng(3).uniform(0.0, 1.0, 4) * (durations[clips] - 0.02)
    np.testing.assert_array_equal(got, want)


def test_adaptive_start_times_gather_where_episodes_fail():
    config = StartSamplingConfig(mode="adaptive", bin_s=1.0, decay=1.0, uniform_share=0.2)
    sampler = StartTimeSampler(config, np.array([10.02]), 0.02)  # 10 bins of 1 s
    rng = np.random.default_rng(0)
    starts = sampler.sample(np.zeros(2000, dtype=np.int64), rng)
    assert np.histogram(starts, bins=10, range=(0, 10))[0].min() > 150  # uniform at first
    # Every episode started anywhere fails at t = 6.5 s.
    sampler.record(np.zeros(500, np.int64), starts[:500], np.full(500, 6.5), np.ones(500, bool))
    probs = sampler.bin_probabilities(0)
    np.testing.assert_allclose(probs.sum(), 1.0)
    np.testing.assert_allclose(probs[6], 0.8 + 0.02, rtol=1e-9)
    np.testing.assert_allclose(np.delete(probs, 6), 0.02, rtol=1e-9)
    starts = sampler.sample(np.zeros(4000, dtype=np.int64), rng)
    share = np.mean((starts >= 6.0) & (starts < 7.0))
    assert share == pytest.approx(0.82, abs=0.03)
    state = sampler.state_dict()
    fresh = StartTimeSampler(config, np.array([10.02]), 0.02)
    fresh.load_state_dict(state)
    np.testing.assert_array_equal(fresh.bin_probabilities(0), probs)


def test_adaptive_start_sampling_learns_inside_the_env(motions):
    """A clip the policy cannot follow early on: the env's sampler sees the failures."""
    config = override(
        TaskConfig(),
        {
            "termination.com_error": 0.05,
            "start_sampling.mode": "adaptive",
            "start_sampling.decay": 1.0,
        },
    )
    env = make("a1_imitation", motions, num_envs=8, config=config, seed=0)
    env.reset(clip_ids=np.ones(8, dtype=np.int64))
    for _ in range(40):
        result = env.step(np.zeros((8, 12)))  # the nominal pose cannot trot: it falls behind
        ended = np.flatnonzero(result.terminated | result.truncated)
        env.reset(ended, clip_ids=np.ones(len(ended), dtype=np.int64))
    sampler = env.start_sampler
    clip = slice(sampler.bin_start[1], sampler.bin_start[1] + sampler.num_bins[1])
    assert sampler.attempts[clip].sum() > 8 and sampler.failures[clip].sum() > 8
    env.close()
