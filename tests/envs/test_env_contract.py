"""Contract of the batched env and its Gymnasium view, over every backend (the SB3 VecEnv:
tests/agents/test_vec_env.py)."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from quadmimic.assets.robot.a1 import JOINT_LOWER, JOINT_UPPER, NOMINAL_POSE
from quadmimic.envs import ENVIRONMENTS, make
from quadmimic.envs.backends import BackendUnavailableError
from quadmimic.envs.gym_env import ImitationGymEnv
from quadmimic.envs.task import REWARD_TERMS
from tests.conftest import BACKENDS

pytestmark = pytest.mark.parametrize("backend", BACKENDS)


def _rollout(env, steps, seed=1):
    rng = np.random.default_rng(seed)
    out = [env.reset()]
    for _ in range(steps):
        result = env.step(rng.normal(0.0, 0.2, (env.num_envs, 12)))
        out.append(result.obs)
        done = result.terminated | result.truncated
        if done.any():
            out.append(env.reset(np.flatnonzero(done)))
    return np.stack(out)


@pytest.mark.parametrize("name", list(ENVIRONMENTS))
def test_shapes_dtypes_and_bounds(backend, name, motions):
    env = make(name, motions, num_envs=3, backend=backend, seed=0)
    obs = env.reset()
    assert obs.shape == (3, env.observation_size) and obs.dtype == np.float32
    for _ in range(20):
        result = env.step(np.random.default_rng(0).normal(0.0, 0.3, (3, 12)))
        assert result.obs.shape == (3, env.observation_size) and np.all(np.isfinite(result.obs))
        assert result.reward.shape == (3,) and result.terminated.dtype == bool
        assert set(result.reward_terms) == set(REWARD_TERMS)
        assert np.all(result.reward >= 0.0) and np.all(result.reward <= 1.35 + 1e-9)
        np.testing.assert_allclose(sum(result.reward_terms.values()), result.reward)
        assert result.info["foot_contact"].shape == (3, 4)
        done = result.terminated | result.truncated
        if done.any():
            env.reset(np.flatnonzero(done))
    env.close()


def test_same_seed_same_rollout(backend, motions):
    a = _rollout(make("a1_imitation", motions, 4, backend=backend, seed=7), 60)
    b = _rollout(make("a1_imitation", motions, 4, backend=backend, seed=7), 60)
    c = _rollout(make("a1_imitation", motions, 4, backend=backend, seed=8), 60)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[0], c[0])


def test_time_limit_is_truncation_not_termination(backend, motions):
    env = make(
        "a1_imitation", motions, 1, backend=backend, seed=0, overrides={"episode_length_s": 1.0}
    )
    env.reset(clip_ids=[0], start_times=[0.0])
    for step in range(1, 51):
        result = env.step(np.zeros((1, 12)))
        assert not result.terminated[0]
        assert result.truncated[0] == (step == 50)
    env.close()


def test_end_of_clip_truncates(backend, motions):
    env = make("a1_imitation", motions, 1, backend=backend, seed=0)
    env.reset(clip_ids=[0], start_times=[9.5])
    steps = 0
    while True:
        steps += 1
        result = env.step(np.zeros((1, 12)))
        if result.truncated[0] or result.terminated[0]:
            break
    assert result.truncated[0] and steps == 25
    env.close()


def test_reference_state_init_vs_evaluation_start(backend, motions):
    train = make("a1_imitation", motions, 64, backend=backend, seed=0)
    train.reset()
    assert np.unique(train.start_times).size == 64 and train.start_times.max() > 1.0
    evaluation = make(
        "a1_imitation",
        motions,
        8,
        backend=backend,
        seed=0,
        overrides={"reference_state_init": False},
    )
    evaluation.reset()
    assert np.all(evaluation.start_times == 0.0)
    train.close()
    evaluation.close()


def sent_targets(env) -> list[np.ndarray]:
    """The PD targets the env hands its backend, one array per step from now on."""
    sent = []
    inner_step = env.backend.step
    env.backend.step = lambda targets: sent.append(targets.copy()) or inner_step(targets)
    return sent


def test_action_pipeline_moving_average_and_bounds(backend, motions):
    env = make("a1_imitation", motions, 2, backend=backend, seed=0)
    sent = sent_targets(env)
    env.reset(clip_ids=[0, 0], start_times=[0.0, 0.0])
    a1 = np.full((2, 12), 0.2)
    a2 = np.full((2, 12), -0.1)
    env.step(a1)
    env.step(a2)
    env.step(np.full((2, 12), 50.0))

    def expect(offset):
        return np.tile(np.clip(NOMINAL_POSE + offset, JOINT_LOWER, JOINT_UPPER), (2, 1))

    np.testing.assert_allclose(sent[0], expect(0.1))  # mean of (0.2, no previous action = 0)
    np.testing.assert_allclose(sent[1], expect(0.05))  # mean of (0.2, -0.1)
    assert np.all(sent[2] <= JOINT_UPPER) and np.all(sent[2] >= JOINT_LOWER)
    with pytest.raises(ValueError, match="non-finite actions for envs \\[1\\]"):
        env.step(np.array([np.zeros(12), np.full(12, np.nan)]))
    with pytest.raises(ValueError, match="actions must have shape"):
        env.step(np.zeros((3, 12)))
    env.close()


def test_action_prior_is_an_offset_from_the_reference(backend, motions):
    env = make("a1_imitation_action_prior", motions, 1, backend=backend, seed=0)
    sent = sent_targets(env)
    env.reset(clip_ids=[1], start_times=[1.0])
    env.step(np.zeros((1, 12)))
    expected = motions.query(np.array([1]), np.array([1.02])).joint_pos
    np.testing.assert_allclose(sent[0], np.clip(expected, JOINT_LOWER, JOINT_UPPER))
    env.close()


def test_diverged_env_is_reset_and_flagged_without_touching_the_others(backend, motions):
    clean = make("a1_imitation", motions, 3, backend=backend, seed=0)
    broken = make("a1_imitation", motions, 3, backend=backend, seed=0)
    clean.reset()
    broken.reset()
    state = broken.backend.get_state().take(np.array([1]))
    state.joint_vel[:] = 1e9
    broken.backend.set_state(np.array([1]), state)
    actions = np.zeros((3, 12))
    a, b = clean.step(actions), broken.step(actions)
    assert b.info["diverged"].tolist() == [False, True, False]
    assert b.truncated[1] and not b.terminated[1] and b.reward[1] == 0.0
    assert np.all(np.isfinite(b.obs[1]))
    np.testing.assert_array_equal(a.obs[[0, 2]], b.obs[[0, 2]])
    assert broken.steps[1] == 0  # already restarted on a fresh episode
    nan_state = broken.backend.get_state().take(np.array([2]))
    nan_state.base_pos[:] = np.nan
    broken.backend.set_state(np.array([2]), nan_state)
    assert broken.step(actions).info["diverged"][2]
    clean.close()
    broken.close()


def test_gymnasium_view_passes_the_env_checker(backend, motions):
    env = ImitationGymEnv(make("a1_imitation", motions, 1, backend=backend, seed=0))
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=3, options={"clip_id": 1, "start_time": 0.0})
    assert info["clip_id"] == 1 and obs.shape == (234,)
    *_, step_info = env.step(env.action_space.sample())
    assert {"reward/com", "reward/orientation", "reward/feet"} <= set(step_info)
    env.close()


def test_unknown_backend_is_a_clear_error(backend, motions):
    with pytest.raises(BackendUnavailableError, match="unknown backend 'bullet'"):
        make("a1_imitation", motions, 1, backend="bullet")


class _RecordingSampler:
    def __init__(self, clip: int):
        self.clip = clip
        self.ended: list[tuple[list[int], list[bool]]] = []

    def sample(self, num, rng):
        return np.full(num, self.clip)

    def record_episodes(self, clip_ids, failed):
        self.ended.append((clip_ids.tolist(), failed.tolist()))


def test_sampler_is_used_and_told_how_episodes_end(backend, motions):
    sampler = _RecordingSampler(clip=1)
    env = make(
        "a1_imitation",
        motions,
        2,
        backend=backend,
        seed=0,
        sampler=sampler,
        overrides={"episode_length_s": 0.1},
    )
    env.reset()
    assert env.clip_ids.tolist() == [1, 1]
    state = env.backend.get_state().take(np.array([0]))
    state.base_pos[:, 2] = 0.0565
    state.base_quat[:] = [0.0, 1.0, 0.0, 0.0]  # upside down on the trunk: terminates
    env.backend.set_state(np.array([0]), state)
    first = env.step(np.zeros((2, 12)))
    assert first.terminated.tolist() == [True, False]
    assert sampler.ended == [([1], [True])]
    env.reset(np.array([0]))
    for _ in range(4):
        env.step(np.zeros((2, 12)))
    assert sampler.ended[-1] == ([1], [False])  # env 1 reached its 5-step limit
    env.close()
