"""The task on the warp backend's device against the same task on the host.

:class:`DeviceImitationEnv` computes in float32 torch ops what
:class:`BatchedImitationEnv` computes in float64 numpy from the same float32 warp physics: the
same seed gives the same first episodes, and the same actions the same step to float32
rounding. The queue of draws, the episode log and the exact resume are checked on their own.
On this machine the device is Warp's CPU device (torch CPU tensors): correctness only.
"""

from __future__ import annotations

import dataclasses
import importlib.util

import numpy as np
import pytest

if importlib.util.find_spec("mujoco_warp") is None:  # looked up, not imported: collection
    pytest.skip("mujoco_warp is not installed (the gpu extra)", allow_module_level=True)
torch = pytest.importorskip("torch")

from quadmimic.envs import make  # noqa: E402
from quadmimic.envs.config import TaskConfig, override  # noqa: E402
from quadmimic.envs.device_env import LOG_COLUMNS, DeviceImitationEnv  # noqa: E402
from quadmimic.envs.sampling import SamplerConfig, make_sampler  # noqa: E402

N = 4


def _pair(motions, config: TaskConfig, seed: int = 3, queue_size: int = 64):
    host = make(
        "a1_imitation",
        motions,
        num_envs=N,
        backend="warp",
        config=config,
        sampler=make_sampler(SamplerConfig(name="uniform"), len(motions)),
        seed=seed,
    )
    device = DeviceImitationEnv(
        config,
        motions,
        num_envs=N,
        sampler=make_sampler(SamplerConfig(name="uniform"), len(motions)),
        seed=seed,
        queue_size=queue_size,
    )
    return host, device


@pytest.mark.parametrize("frame", ["world", "heading"])
def test_the_device_step_is_the_host_step_to_float32(motions, frame):
    config = override(TaskConfig(), {"observation_frame": frame})
    host, device = _pair(motions, config)
    obs_host = host.reset()
    obs_device = device.reset()
    np.testing.assert_array_equal(device.clip_ids.numpy(), host.clip_ids)
    np.testing.assert_allclose(device.start_times.numpy(), host.start_times, rtol=0, atol=0)
    np.testing.assert_allclose(obs_device.numpy(), obs_host, rtol=1e-4, atol=1e-4)
    rng = np.random.default_rng(0)
    alive = np.ones(N, dtype=bool)
    compared = 0
    for _ in range(12):
        actions = rng.normal(0.0, 0.1, (N, 12))
        want = host.step(actions)
        got = device.step(torch.as_tensor(actions, dtype=torch.float32))
        rows = alive
        np.testing.assert_allclose(
            got.terminal_obs.numpy()[rows], want.obs[rows], rtol=1e-4, atol=2e-4
        )
        np.testing.assert_allclose(got.reward.numpy()[rows], want.reward[rows], atol=1e-4)
        for name, value in want.reward_terms.items():
            np.testing.assert_allclose(got.reward_terms[name].numpy()[rows], value[rows], atol=1e-4)
        np.testing.assert_array_equal(got.terminated.numpy()[rows], want.terminated[rows])
        np.testing.assert_array_equal(got.truncated.numpy()[rows], want.truncated[rows])
        compared += int(rows.sum())
        # Where an episode ended the two envs draw the next one differently (queue vs now).
        alive &= ~(want.terminated | want.truncated)
        host.reset(np.flatnonzero(want.terminated | want.truncated))
    assert compared >= 12 * N // 2
    host.close()
    device.close()


def test_the_action_prior_mode_offsets_from_the_reference(motions):
    config = override(TaskConfig(), {"action_mode": "reference"})
    host, device = _pair(motions, config)
    host.reset()
    device.reset()
    actions = np.full((N, 12), 0.05)
    want = host.step(actions)
    got = device.step(torch.as_tensor(actions, dtype=torch.float32))
    np.testing.assert_allclose(got.terminal_obs.numpy(), want.obs, rtol=1e-4, atol=2e-4)
    np.testing.assert_allclose(got.reward.numpy(), want.reward, atol=1e-4)


def _ending_every_step(motions, sampler=None, queue_size=16):
    # A CoM bound nobody meets: every episode terminates after one step.
    config = override(TaskConfig(), {"termination.com_error": 1e-6})
    return DeviceImitationEnv(config, motions, N, sampler=sampler, seed=1, queue_size=queue_size)


def test_ended_envs_take_the_queue_in_order_and_the_log_tells_the_sampler(motions):
    sampler = make_sampler(SamplerConfig(name="prioritized"), len(motions))
    env = _ending_every_step(motions, sampler)
    env.reset()
    queue = env._queue_clips.clone(), env._queue_starts.clone()
    zeros = torch.zeros((N, 12))
    for k in range(3):
        step = env.step(zeros)
        assert step.terminated.all() and not step.truncated.any()
        np.testing.assert_array_equal(env.clip_ids.numpy(), queue[0][k * N : (k + 1) * N].numpy())
        np.testing.assert_array_equal(
            env.start_times.numpy(), queue[1][k * N : (k + 1) * N].numpy()
        )
        assert (env.steps == 0).all()
        # The observation handed on is the new episode's, the terminal one the old's.
        assert not torch.equal(step.obs, step.terminal_obs)
    records = env.end_rollout()
    assert set(records) == set(LOG_COLUMNS)
    assert len(records["clip_id"]) == 3 * N
    assert (records["terminated"] == 1).all() and (records["length"] == 1).all()
    np.testing.assert_array_equal(records["clip_id"][N:], queue[0][: 2 * N].numpy())
    assert sampler.episodes.sum() == 3 * N and sampler.episode_failures.sum() == 3 * N
    assert env.end_rollout()["clip_id"].size == 0  # the log was emptied
    # The next rollout keeps the 4 unused pairs in front and draws the 12 used anew.
    env.begin_rollout()
    np.testing.assert_array_equal(env._queue_clips[:4].numpy(), queue[0][12:].numpy())


def test_the_queue_is_drawn_anew_after_an_evaluation(motions):
    sampler = make_sampler(SamplerConfig(name="ams"), len(motions))
    env = _ending_every_step(motions, sampler, queue_size=64)
    env.reset()
    env.step(torch.zeros((N, 12)))
    env.end_rollout()
    sampler.update_from_evaluation(np.array([True, False]), iteration=1)
    env.begin_rollout()
    # AMS with clip 1 alone unsuccessful: 70 % of the draws are clip 1; had the 60 unused
    # pairs from before been kept, half would be clip 0.
    share = float((env._queue_clips == 1).double().mean())
    assert 0.55 < share < 0.85


def test_non_finite_actions_are_reported_as_on_the_host(motions):
    env = _ending_every_step(motions)
    env.reset()
    actions = torch.zeros((N, 12))
    actions[2, 3] = float("nan")
    step = env.step(actions)
    assert torch.isfinite(step.obs).all()
    with pytest.raises(ValueError, match=r"non-finite actions for envs \[2\]"):
        env.end_rollout()


def test_a_diverged_world_ends_truncated_with_no_reward(motions):
    env = DeviceImitationEnv(TaskConfig(), motions, N, seed=2)
    env.reset()
    qvel = env.backend.d.qvel
    import warp as wp

    wp.to_torch(qvel)[1, 0] = float("nan")
    step = env.step(torch.zeros((N, 12)))
    assert step.truncated[1] and not step.terminated[1] and step.reward[1] == 0.0
    assert torch.isfinite(step.obs).all()
    records = env.end_rollout()
    assert records["diverged"].tolist() == [1.0]


@pytest.mark.parametrize("randomised", [False, True], ids=["plain", "randomised"])
def test_state_dict_resumes_bit_for_bit(motions, randomised):
    from quadmimic.envs.randomization import RANDOMIZED

    terms = {k.removeprefix("task."): v for k, v in RANDOMIZED.items()} if randomised else {}
    config = override(TaskConfig(), {**terms, "termination.com_error": 0.3})

    def build():
        sampler = make_sampler(SamplerConfig(name="ams"), len(motions))
        env = DeviceImitationEnv(config, motions, N, sampler=sampler, seed=5, queue_size=32)
        return env, sampler

    rng = np.random.default_rng(1)
    actions = [torch.as_tensor(rng.normal(0, 0.3, (N, 12)), dtype=torch.float32) for _ in range(8)]
    first, sampler = build()
    first.reset()
    for a in actions[:4]:
        first.step(a)
    saved = first.state_dict()
    second, second_sampler = build()
    second.reset()
    second.load_state_dict(saved)
    second_sampler.load_state_dict(sampler.state_dict())
    second.rng.bit_generator.state = first.rng.bit_generator.state
    for a in actions[4:]:
        x, y = first.step(a), second.step(a)
        for field in dataclasses.fields(x):
            if field.name != "reward_terms":
                assert torch.equal(getattr(x, field.name), getattr(y, field.name)), field.name
    assert {k: v.tolist() for k, v in first.end_rollout().items()} == {
        k: v.tolist() for k, v in second.end_rollout().items()
    }
    bad = dict(saved, queue_clips=saved["queue_clips"] + 100)
    with pytest.raises(ValueError, match="queue_clips out of range"):
        second.load_state_dict(bad)


PHYSICAL_AND_LATENCY = {
    "randomization.friction_range": (0.4, 1.25),
    "randomization.added_mass_range": (-1.0, 1.0),
    "randomization.com_offset_range": (-0.03, 0.03),
    "randomization.kp_scale_range": (0.9, 1.1),
    "randomization.kd_scale_range": (0.9, 1.1),
    "randomization.motor_strength_range": (0.9, 1.1),
    "randomization.latency_ms_range": (0.0, 40.0),
}


def test_randomised_first_episodes_and_steps_are_the_host_envs(motions):
    """The host Randomizer draws both envs' first episodes: the same parameters, the same
    MuJoCo model rows in every world, the same latency; then the same steps to float32."""
    from quadmimic.envs.backends.warp_backend import BATCHED_FIELDS

    config = override(TaskConfig(), PHYSICAL_AND_LATENCY)
    host, device = _pair(motions, config)
    host.reset()
    device.reset()
    np.testing.assert_array_equal(
        device.randomizer.params.numpy(), host.randomizer.params.to_array()
    )
    np.testing.assert_array_equal(
        device.randomizer.latency_steps.numpy(), host.randomizer.latency_steps
    )
    assert len(set(host.randomizer.latency_steps.tolist())) > 1  # the envs differ
    for field in BATCHED_FIELDS:
        np.testing.assert_array_equal(
            getattr(device.backend.m, field).numpy(), getattr(host.backend.m, field).numpy()
        )
    rng = np.random.default_rng(0)
    for _ in range(6):  # episodes last longer: no reset
        actions = rng.normal(0.0, 0.2, (N, 12))
        want = host.step(actions)
        got = device.step(torch.as_tensor(actions, dtype=torch.float32))
        np.testing.assert_allclose(got.obs.numpy(), want.obs, rtol=1e-4, atol=2e-4)
        np.testing.assert_allclose(got.reward.numpy(), want.reward, atol=1e-4)


def test_queued_episodes_bring_their_world_parameters(motions):
    from quadmimic.envs.backends.warp_backend import BATCHED_FIELDS

    config = override(TaskConfig(), {**PHYSICAL_AND_LATENCY, "termination.com_error": 1e-6})
    env = DeviceImitationEnv(config, motions, N, seed=1, queue_size=16)
    env.reset()
    queued = env.randomizer.queue
    env.step(torch.zeros((N, 12)))  # every env ends and takes queue entries 0..N-1
    np.testing.assert_array_equal(env.randomizer.params.numpy(), queued["params"][:N].numpy())
    for field in BATCHED_FIELDS:
        np.testing.assert_array_equal(
            getattr(env.backend.m, field).numpy(), queued[f"model.{field}"][:N].numpy()
        )
    records = env.end_rollout()
    assert records["randomization/friction"].shape == (N,)
    assert {"randomization/latency_ms", "randomization/com_offset"} <= set(records)


def test_pushes_kick_the_base_and_noise_touches_the_robot_part_only(motions):
    pushed = override(
        TaskConfig(),
        {"randomization.push_velocity_range": (0.3, 0.5), "randomization.push_interval_s": 0.04},
    )
    env = DeviceImitationEnv(pushed, motions, N, seed=2)
    env.reset()
    for _ in range(8):  # a push every 1-3 control steps
        env.step(torch.zeros((N, 12)))
    r = env.randomizer
    assert (r.pushes >= 2).all()
    per_push = (r.push_speed / r.pushes).numpy()
    assert ((per_push >= 0.3) & (per_push <= 0.5)).all()

    plain = DeviceImitationEnv(TaskConfig(), motions, N, seed=2)
    noisy = DeviceImitationEnv(
        override(TaskConfig(), {"randomization.observation_noise": 0.01}), motions, N, seed=2
    )
    clean, with_noise = plain.reset(), noisy.reset()
    size = plain.layout.robot_size
    difference = (with_noise - clean)[:, :size]
    assert 0.005 < float(difference.std()) < 0.02
    assert torch.equal(with_noise[:, size:], clean[:, size:])


def test_a_step_reads_nothing_back_to_the_host(motions, monkeypatch):
    """Every way a tensor or a Warp array reaches the host raises during the steps: what
    passes here makes no per-step device → host copy on a GPU either."""
    import warp as wp

    config = override(TaskConfig(), {"termination.com_error": 1e-6})  # every step resets
    env = DeviceImitationEnv(config, motions, N, seed=4, queue_size=64)
    env.reset()
    env.step(torch.zeros((N, 12)))  # builds the cached device constants

    def refuse(*args, **kwargs):
        raise AssertionError("a host read inside the device step")

    for name in ("item", "tolist", "numpy", "cpu", "__bool__", "__int__", "__float__"):
        monkeypatch.setattr(torch.Tensor, name, refuse)
    monkeypatch.setattr(wp.array, "numpy", refuse)
    monkeypatch.setattr(np, "asarray", refuse)
    for _ in range(6):
        env.step(0.3 * torch.randn((N, 12)))
    monkeypatch.undo()
    assert len(env.end_rollout()["clip_id"]) == 7 * N  # every step ended and reset each env
