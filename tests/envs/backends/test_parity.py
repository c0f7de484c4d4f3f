"""MuJoCo and PyBullet simulate the same robot: same states in, the same task quantities out,
and close trajectories from the same initial state under the same PD targets.

Tolerances and why (measured gaps in brackets, dt 0.002 s, μ 0.8):

- observation and reward of one state: 1e-6 [float32 rounding]. The task computes both from
  the generalized state, so this checks that the two backends hand back the same state;
- standing still 2 s: CoM height within 1 cm [2.0 mm], CoM horizontal within 1 cm [1.9 mm].
  MuJoCo's contacts are soft (feet sink 0.2 mm, and its soft friction lets the feet creep
  while kp = 50 lets the knees give), PyBullet's are hard (LCP);
- trot replay 1 s (the reference's joint angles as PD targets, no policy): CoM height within
  1 cm [2.8 mm], CoM horizontal within 4 cm [2.7 cm forward, 1.3 cm sideways]. The replay is
  open loop and the trunk sags below the reference, so swing feet scuff the ground: how far the
  robot gets depends on the stick-slip of those scuffs, where MuJoCo's soft pyramidal friction
  and Bullet's hard implicit-cone friction differ most; the gap grows steadily (~2.5 cm/s
  forward), it is not a divergence. With μ = 1.5 (no slip) the gap is 7 mm;
- foot contact phases in the trot replay: the same foot-ground contact state in at least 90 %
  of (control step, foot) pairs [94.5 %], each foot at least 85 % [92-98 %], the differences
  at touchdown and lift-off (one control step early or late);
- sliding 1 s after a 1 m/s push at μ 0.3: distances within 3 cm [11.0 vs 12.4 cm] (this is
  what caught PyBullet dropping the foot friction to its default 0.5, which doubled the slide);
- the trunk CoM 3 cm forward vs 3 cm back, standing 0.5 s on PD-held joints: the pitch between
  the two within 30 % [11.0 vs 9.0 mrad nose down], the feet's compliance at the contact
  differing as above.
"""

from __future__ import annotations

import numpy as np
import pytest

from quadmimic.assets.robot.a1 import LEGS
from quadmimic.envs import make
from quadmimic.envs.backends import create_backend
from quadmimic.envs.backends.base import EnvParams
from quadmimic.envs.observation import observation
from quadmimic.envs.task import query_window, reward_terms, robot_features
from tests.conftest import BACKENDS
from tests.envs.backends.backend_params import backend_params
from tests.envs.backends.test_env_params import _nose_down, _run, _sliding

pytestmark = pytest.mark.skipif(
    not {"mujoco", "pybullet"} <= set(BACKENDS), reason="needs both MuJoCo and PyBullet"
)
PAIR = ("mujoco", "pybullet")


def _replay(backend, motions, clip: int, seconds: float, overrides=None):
    """From the clip's first frame, hold the env's PD targets with zero actions: the nominal
    pose for ``a1_imitation``, the reference joint angles for the action-prior env."""
    name = "a1_imitation" if clip == 0 else "a1_imitation_action_prior"
    env = make(
        name,
        motions,
        1,
        backend=backend,
        seed=0,
        overrides={"early_termination": False, **(overrides or {})},
    )
    env.reset(clip_ids=[clip], start_times=[0.0])
    com, contact, bad = [], [], []
    for _ in range(round(seconds / env.control_dt)):
        result = env.step(np.zeros((1, 12)))
        com.append(robot_features(motions.robot, env.backend.get_state()).kin.com[0])
        contact.append(result.info["foot_contact"][0])
        bad.append(result.info["bad_contact"][0] or result.info["diverged"][0])
    env.close()
    return np.array(com), np.array(contact), np.array(bad)


def test_same_state_gives_the_same_observation_and_reward(motions):
    """Reference states of both clips with their velocities, plus perturbed ones off the
    reference (tilted, turning, joints off), set in both backends."""
    envs = {b: make("a1_imitation", motions, 6, backend=b, seed=0) for b in PAIR}
    clips = np.array([0, 1, 1, 1, 0, 1])
    times = np.array([0.0, 0.0, 0.37, 2.71, 5.0, 9.9])
    rng = np.random.default_rng(3)
    states = motions.query(clips, times).sim_state()
    states.base_pos = states.base_pos + rng.normal(0.0, 0.02, (6, 3))
    tilt = rng.normal(0.0, 0.1, (6, 4))
    tilt[:, 0] = 1.0
    states.base_quat = states.base_quat + 0.2 * tilt
    states.base_quat /= np.linalg.norm(states.base_quat, axis=1, keepdims=True)
    states.joint_pos = states.joint_pos + rng.normal(0.0, 0.1, (6, 12))
    states.base_ang_vel = states.base_ang_vel + rng.normal(0.0, 1.0, (6, 3))
    states.joint_vel = states.joint_vel + rng.normal(0.0, 2.0, (6, 12))
    obs, rewards = {}, {}
    for name, env in envs.items():
        reset_obs = env.reset(clip_ids=clips, start_times=times)  # the clips' own states
        env.backend.set_state(np.arange(6), states)
        state = env.backend.get_state()
        features = robot_features(motions.robot, state)
        ref, window = query_window(motions, clips, times, env.layout.reference_offsets)
        obs[name] = (reset_obs, observation(state, features, window))
        rewards[name] = reward_terms(env.config.reward, features, ref)
        env.close()
    for a, b in zip(obs["mujoco"], obs["pybullet"], strict=True):
        np.testing.assert_allclose(a, b, atol=1e-6)
    for term in rewards["mujoco"]:
        np.testing.assert_allclose(rewards["mujoco"][term], rewards["pybullet"][term], atol=1e-6)


def test_standing_still_two_seconds(motions):
    runs = {b: _replay(b, motions, clip=0, seconds=2.0) for b in PAIR}
    (com_m, contact_m, bad_m), (com_b, contact_b, bad_b) = runs["mujoco"], runs["pybullet"]
    assert not bad_m.any() and not bad_b.any()
    assert np.abs(com_m[:, 2] - com_b[:, 2]).max() < 0.01  # 2.0 mm measured
    assert np.abs(com_m[:, :2] - com_b[:, :2]).max() < 0.01  # 1.9 mm measured
    assert contact_m.all() and contact_b.all()  # all four feet down throughout


def test_trot_replay_one_second(motions):
    runs = {b: _replay(b, motions, clip=1, seconds=1.0) for b in PAIR}
    (com_m, contact_m, bad_m), (com_b, contact_b, bad_b) = runs["mujoco"], runs["pybullet"]
    assert not bad_m.any() and not bad_b.any()
    gap = np.abs(com_m - com_b)
    assert gap[:, 2].max() < 0.01, gap.max(axis=0)  # 2.8 mm measured
    assert gap[:, :2].max() < 0.04, gap.max(axis=0)  # 2.7 cm forward, 1.3 cm sideways
    same = contact_m == contact_b
    assert same.mean() >= 0.9, same.mean()  # 94.5 % measured
    assert same.mean(axis=0).min() >= 0.85, dict(zip(LEGS, same.mean(axis=0), strict=True))
    # Both trot: the diagonal pairs (FR, RL) and (FL, RR) land and lift together, and each
    # foot spends time in the air.
    for contact in (contact_m, contact_b):
        fr, fl, rr, rl = contact.T
        assert (fr == rl).mean() >= 0.75 and (fl == rr).mean() >= 0.75  # 0.82-0.90
        assert not contact.all(axis=0).any()


def test_low_friction_slide_agrees(motions):
    slides = {}
    for name in PAIR:
        env = make(
            "a1_imitation",
            motions,
            1,
            backend=name,
            seed=0,
            overrides={"sim.friction": 0.3, "early_termination": False},
        )
        env.reset(clip_ids=[0], start_times=[0.0])
        state = env.backend.get_state()
        start = state.base_pos[0, 0]
        state.base_lin_vel[:] = [1.0, 0.0, 0.0]
        env.backend.set_state(np.array([0]), state)
        for _ in range(50):
            env.step(np.zeros((1, 12)))
        slides[name] = env.backend.get_state().base_pos[0, 0] - start
        env.close()
    assert slides["mujoco"] > 0.05 and slides["pybullet"] > 0.05
    assert abs(slides["mujoco"] - slides["pybullet"]) < 0.03, slides  # 11.0 vs 12.4 cm


def test_a_com_offset_pitches_both_robots_alike():
    """The same draw is the same robot: the CoM offset's pitch agrees in sign and size."""
    pitch = {}
    for name in PAIR:
        sim = create_backend(name, 2, backend_params())
        params = EnvParams.nominal(2, 0.8)
        params.com_offset[:, 0] = [0.03, -0.03]
        sim.set_env_params(np.arange(2), params)
        forward, back = _nose_down(_run(sim, _sliding(2, speed=0.0), steps=25))
        pitch[name] = forward - back
        sim.close()
    assert pitch["mujoco"] > 5e-3 and pitch["pybullet"] > 5e-3
    np.testing.assert_allclose(pitch["pybullet"], pitch["mujoco"], rtol=0.3)
