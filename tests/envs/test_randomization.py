"""Domain randomisation in the task: the config, each term changing what it should and
nothing else, and the whole of it off leaving the results of the code before it."""

from __future__ import annotations

import numpy as np
import pytest

from quadmimic.envs.batched_env import BatchedImitationEnv
from quadmimic.envs.config import ConfigError, TaskConfig, hash_dict, override
from quadmimic.envs.motion_library import MotionLibrary
from quadmimic.envs.randomization import RANDOMIZED
from tests.conftest import BACKENDS

# A rollout of main before randomisation existed (commit 099f978): 3 envs on the smoke clips,
# seed 7, actions uniform(-0.3, 0.3) from default_rng(1), MuJoCo, one thread. The rewards of
# env 1 over 10 steps, and the env generator's state after them.
MAIN_REWARDS_ENV1 = [
    1.305520916715,
    1.127663903137,
    0.963547760118,
    0.889340529911,
    0.837076440603,
    0.80957173656,
    0.801818540904,
    0.802905379782,
    0.798536717965,
    0.790730806523,
]
MAIN_RNG_STATE = 69277902251545625047243999639177715869


@pytest.fixture(scope="module")
def smoke() -> MotionLibrary:
    return MotionLibrary.from_clip_set("smoke")


def _task(**randomization) -> TaskConfig:
    keys = {f"randomization.{k}": v for k, v in randomization.items()}
    return override(TaskConfig(), {"sim.num_threads": 1, **keys})


def _env(motions, backend="mujoco", n=3, seed=7, **randomization) -> BatchedImitationEnv:
    return BatchedImitationEnv(_task(**randomization), motions, n, backend=backend, seed=seed)


def _actions(n: int, steps: int, seed: int = 1) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.uniform(-0.3, 0.3, (n, 12)) for _ in range(steps)]


# -- config -----------------------------------------------------------------------------------
def test_all_off_by_default_and_out_of_the_hash():
    config = TaskConfig()
    assert not config.randomization.enabled
    assert "randomization" not in hash_dict(config)
    on = override(config, {"randomization.friction_range": "[0.4,1.2]"})
    assert on.randomization.friction_range == (0.4, 1.2) and on.randomization.physical
    assert hash_dict(on)["randomization"] == {"friction_range": [0.4, 1.2]}


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("randomization.friction_range", "[1.2,0.4]", "lo <= hi"),
        ("randomization.friction_range", "[0.4]", r"\(lo, hi\)"),
        ("randomization.friction_range", "[0,1]", r"must be in \(0, 10\]"),
        ("randomization.latency_ms_range", "[0,10]", "multiples of the control period"),
        ("randomization.observation_noise", "-1", "observation_noise must be in"),
    ],
)
def test_bad_values_are_one_line_config_errors(key, value, message):
    with pytest.raises(ConfigError, match=message):
        override(TaskConfig(), {key: value})


def test_the_recipe_ranges_are_valid_config():
    keys = {k.removeprefix("task."): v for k, v in RANDOMIZED.items()}
    config = override(TaskConfig(), keys)
    assert config.randomization.enabled and config.randomization.latency_ms_range == (0.0, 20.0)


# -- off: the code path of before -------------------------------------------------------------
def test_off_is_mains_rollout_and_draws_nothing(smoke):
    env = _env(smoke)
    env.reset()
    rewards = [env.step(a).reward[1] for a in _actions(3, 10)]
    np.testing.assert_allclose(rewards, MAIN_REWARDS_ENV1, rtol=0, atol=1e-9)
    assert env.rng.bit_generator.state["state"]["state"] == MAIN_RNG_STATE
    assert all(m is env.backend.model for m in env.backend._models)  # no per-env copies
    assert env.randomizer.state_dict() == {}
    assert not any(k.startswith("randomization/") for k in env.step(_actions(3, 1)[0]).info)


def test_a_term_draws_after_the_episode_draws_so_episodes_stay_the_same(smoke):
    plain, rand = _env(smoke), _env(smoke, friction_range=(0.4, 1.2))
    plain.reset()
    rand.reset()
    np.testing.assert_array_equal(plain.clip_ids, rand.clip_ids)
    np.testing.assert_array_equal(plain.start_times, rand.start_times)
    # Only friction was drawn: every other parameter is nominal.
    p = rand.randomizer.params
    assert np.all((p.friction >= 0.4) & (p.friction <= 1.2)) and len(set(p.friction)) == 3
    assert np.all(p.added_mass == 0) and np.all(p.kp_scale == 1) and np.all(p.com_offset == 0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_draws_are_the_same_on_every_backend(smoke, backend):
    keys = {k.removeprefix("task.randomization."): v for k, v in RANDOMIZED.items()}
    reference = _env(smoke, **keys)
    env = _env(smoke, backend=backend, **keys)
    reference.reset()
    env.reset()
    np.testing.assert_array_equal(
        env.randomizer.params.to_array(), reference.randomizer.params.to_array()
    )
    np.testing.assert_array_equal(env.randomizer.latency_steps, reference.randomizer.latency_steps)
    np.testing.assert_array_equal(env.randomizer.next_push, reference.randomizer.next_push)
    env.close()


# -- task-level terms -------------------------------------------------------------------------
def _recorded_targets(env: BatchedImitationEnv, actions) -> np.ndarray:
    seen = []
    step = env.backend.step
    env.backend.step = lambda targets: (seen.append(targets.copy()), step(targets))[1]
    env.reset()
    for a in actions:
        env.step(a)
    return np.array(seen)


def test_latency_of_k_steps_delays_the_pd_target_by_k_steps(smoke):
    # Nominal actions: a PD target depends on the actions only, not on where the robot is.
    actions = _actions(3, 8)
    plain = _recorded_targets(_env(smoke), actions)
    delayed = _recorded_targets(_env(smoke, latency_ms_range=(40.0, 40.0)), actions)
    np.testing.assert_array_equal(delayed[2:], plain[:-2])
    np.testing.assert_array_equal(delayed[:2], plain[[0, 0]])  # the first target is held
    assert not np.array_equal(plain[1], plain[0])


def test_push_changes_the_base_velocity_by_the_drawn_amount_at_the_drawn_step(smoke):
    env = _env(smoke, push_velocity_range=(0.7, 0.7), push_interval_s=0.1)
    env.reset()
    due = env.randomizer.next_push.copy()
    assert np.all((due >= 2) & (due <= 8))  # 0.05–0.15 s at 50 Hz
    kicks = []
    add = env.backend.add_base_velocity
    env.backend.add_base_velocity = lambda ids, d: (
        kicks.append((env.steps.copy(), ids, d)),
        add(ids, d),
    )[1]
    for a in _actions(3, int(due.max()) + 1):
        env.step(a)
    first = {}
    for steps, ids, delta in kicks:
        for i, d in zip(ids, delta, strict=True):
            first.setdefault(int(i), (int(steps[i]), d))
    assert sorted(first) == [0, 1, 2]
    for i, (step, delta) in first.items():
        assert step == due[i]
        np.testing.assert_allclose(np.linalg.norm(delta[:2]), 0.7, rtol=1e-12)
        assert delta[2] == 0.0
    assert env.step(_actions(3, 1)[0]).info["randomization/pushes"].min() >= 1


@pytest.mark.parametrize("backend", BACKENDS)
def test_add_base_velocity_changes_that_and_nothing_else(smoke, backend):
    env = _env(smoke, backend=backend, n=2)
    env.reset()
    env.step(_actions(2, 1)[0])
    before = env.backend.get_state()
    delta = np.array([[0.3, -0.4, 0.0]])
    env.backend.add_base_velocity(np.array([1]), delta)
    after = env.backend.get_state()
    np.testing.assert_allclose(after.base_lin_vel[1] - before.base_lin_vel[1], delta[0], atol=1e-9)
    for name in ("base_pos", "base_quat", "joint_pos", "base_ang_vel", "joint_vel"):
        np.testing.assert_allclose(getattr(after, name), getattr(before, name), atol=1e-9)
    np.testing.assert_array_equal(after.base_lin_vel[0], before.base_lin_vel[0])
    env.close()


def test_observation_noise_is_on_the_robot_part_only_and_changes_no_physics(smoke):
    actions = _actions(3, 5)
    plain, noisy = _env(smoke), _env(smoke, observation_noise=0.05)
    plain.reset()
    noisy.reset()
    for a in actions:
        clean, seen = plain.step(a), noisy.step(a)
    robot = plain.layout.robot_size
    diff = seen.obs.astype(np.float64) - clean.obs
    np.testing.assert_array_equal(diff[:, robot:], 0.0)
    assert 0.03 < diff[:, :robot].std() < 0.07
    np.testing.assert_array_equal(seen.reward, clean.reward)  # the policy saw the same actions
    assert np.array_equal(plain.backend.get_state().base_pos, noisy.backend.get_state().base_pos)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_loaded_state_dict_steps_as_the_uninterrupted_env(smoke, backend):
    keys = {k.removeprefix("task.randomization."): v for k, v in RANDOMIZED.items()}
    # Not in the recipe; on PyBullet every draw rebuilds a robot, and a resumed env rebuilds
    # its own before the saved world (and its rebuilds) is restored.
    keys["com_offset_range"] = (-0.03, 0.03)
    keys["push_interval_s"] = 0.1  # pushes due on both sides of the save
    first, second = _actions(3, 12), _actions(3, 12, seed=2)
    env = _env(smoke, backend=backend, **keys)
    env.reset()
    for a in first:
        env.step(a)
    state, rng_state = env.state_dict(), env.rng.bit_generator.state
    assert state["rand/params"].shape == (3, 8) and state["rand/targets"].shape == (3, 2, 12)
    expected = [env.step(a) for a in second]
    resumed = _env(smoke, backend=backend, seed=123, **keys)  # other draws until loaded
    resumed.reset()
    resumed.load_state_dict(state)
    resumed.rng.bit_generator.state = rng_state
    np.testing.assert_array_equal(resumed.randomizer.params.to_array(), state["rand/params"])
    for a, want in zip(second, expected, strict=True):
        got = resumed.step(a)
        np.testing.assert_array_equal(got.obs, want.obs)
        np.testing.assert_array_equal(got.reward, want.reward)
    env.close()
    resumed.close()


def test_a_state_dict_without_the_draws_is_refused(smoke):
    env = _env(smoke, friction_range=(0.5, 1.0))
    env.reset()
    state = env.state_dict()
    del state["rand/params"]
    with pytest.raises(ValueError, match="rand/params"):
        env.load_state_dict(state)
