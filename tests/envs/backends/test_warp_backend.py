"""The warp backend against the MuJoCo C backend it mirrors: same model, float32 physics.

Termination and friction run in tests/envs/test_contacts_and_friction.py (over every backend
with warp); these tests compare the two MuJoCo backends state for state, and on Warp's CPU
device, where it is slow: correctness only.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

if importlib.util.find_spec("mujoco_warp") is None:  # looked up, not imported: collection
    pytest.skip("mujoco_warp is not installed (the gpu extra)", allow_module_level=True)

from quadmimic.assets.motions.builtin import trot_clip
from quadmimic.assets.robot.a1 import NOMINAL_POSE
from quadmimic.assets.robot.rotations import quat_from_axis_angle, quat_multiply
from quadmimic.envs import make
from quadmimic.envs.backends import create_backend, engine_backends
from quadmimic.envs.backends.base import EnvParams
from quadmimic.envs.config import TaskConfig
from quadmimic.envs.motion_library import MotionLibrary
from quadmimic.envs.observation import observation
from quadmimic.envs.state import SimState
from quadmimic.envs.task import query_window, reward_terms, robot_features
from tests.envs.backends.backend_params import backend_params
from tests.envs.random_states import random_states

# float32 of a state, as the task computes with it: position-like values of order 1.
FLOAT32 = 1e-6


def test_it_is_registered_but_not_a_second_engine():
    # "Evaluate on every backend" (sim-to-sim) means every physics engine: warp is MuJoCo's.
    assert "warp" not in engine_backends() and "mujoco" in engine_backends()


def test_state_round_trip_is_float32_exact():
    warp = create_backend("warp", 5, backend_params())
    state = random_states(5)
    warp.set_state(np.arange(5), state)
    back = warp.get_state()
    for name in ("base_pos", "base_quat", "joint_pos", "base_lin_vel", "joint_vel"):
        np.testing.assert_allclose(getattr(back, name), getattr(state, name), atol=FLOAT32)
    np.testing.assert_allclose(back.base_ang_vel, state.base_ang_vel, atol=1e-5)
    # set_state on some worlds leaves the others alone.
    other = random_states(2, seed=1)
    warp.set_state(np.array([1, 3]), other)
    after = warp.get_state()
    np.testing.assert_array_equal(after.joint_pos[[0, 2, 4]], back.joint_pos[[0, 2, 4]])
    np.testing.assert_allclose(after.joint_pos[[1, 3]], other.joint_pos, atol=FLOAT32)


def _task_view(backend: str, motions: MotionLibrary, state: SimState, clip_ids, times):
    """The observation and reward terms the task computes from ``backend`` put in ``state``."""
    config = TaskConfig()
    sim = create_backend(backend, len(clip_ids), backend_params())
    sim.set_state(np.arange(len(clip_ids)), state)
    seen = sim.get_state()
    sim.close()
    features = robot_features(motions.robot, seen)
    ref, window = query_window(motions, clip_ids, times, config.reference_offsets)
    terms = reward_terms(config.reward, features, ref)
    return observation(seen, features, window, config.observation_frame), terms


def test_same_state_gives_the_same_observation_and_reward_as_mujoco(motions):
    clip_ids, times = np.array([0, 1, 1, 0]), np.array([0.3, 0.5, 1.2, 2.0])
    state = motions.query(clip_ids, times).sim_state()
    rng = np.random.default_rng(1)  # off the reference, so every reward term is below its max
    state.base_pos += rng.normal(0.0, 0.03, state.base_pos.shape)
    state.joint_pos += rng.normal(0.0, 0.1, state.joint_pos.shape)
    state.joint_vel += rng.normal(0.0, 0.5, state.joint_vel.shape)
    tilt = quat_from_axis_angle(rng.normal(size=(4, 3)), rng.uniform(0.05, 0.3, 4))
    state.base_quat[:] = quat_multiply(tilt, state.base_quat)
    obs_c, terms_c = _task_view("mujoco", motions, state, clip_ids, times)
    obs_w, terms_w = _task_view("warp", motions, state, clip_ids, times)
    np.testing.assert_allclose(obs_w, obs_c, rtol=1e-5, atol=1e-5)
    assert set(terms_w) == set(terms_c)
    for term, value in terms_c.items():
        assert np.ptp(value) > 1e-3, term  # the envs differ: the comparison is not of constants
        np.testing.assert_allclose(terms_w[term], value, rtol=1e-5, atol=1e-6)


def test_one_control_step_gives_mujocos_reward_to_float32_physics(motions):
    envs = {
        b: make("a1_imitation", motions, num_envs=4, backend=b, seed=3) for b in ("mujoco", "warp")
    }
    for env in envs.values():
        env.reset()
    actions = np.random.default_rng(0).normal(0.0, 0.2, (4, 12))
    steps = {b: env.step(actions) for b, env in envs.items()}
    # Ten physics steps in float32 against float64.
    np.testing.assert_allclose(steps["warp"].reward, steps["mujoco"].reward, atol=2e-3)
    np.testing.assert_array_equal(steps["warp"].terminated, steps["mujoco"].terminated)
    positions = {b: env.backend.get_state().base_pos for b, env in envs.items()}
    np.testing.assert_allclose(positions["warp"], positions["mujoco"], atol=1e-4)
    for env in envs.values():
        env.close()


def test_a_second_of_the_trot_replayed_stays_with_mujoco_c():
    """The trot reference's joint angles as PD targets, from its first frame, for 1 s."""
    clip = MotionLibrary([trot_clip()])
    control_dt = 0.02
    start = clip.query(np.array([0]), np.array([0.0])).sim_state()
    positions = {}
    for name in ("mujoco", "warp"):
        sim = create_backend(name, 1, backend_params())
        sim.set_state(np.array([0]), start)
        trace = []
        for k in range(1, 51):
            target = clip.query(np.array([0]), np.array([k * control_dt])).joint_pos
            contacts = sim.step(target)
            assert not contacts.diverged.any()
            trace.append(sim.get_state().base_pos[0])
        positions[name] = np.array(trace)
        sim.close()
    moved = np.linalg.norm(positions["mujoco"][-1] - positions["mujoco"][0])
    assert moved > 0.03, f"the replay should move the robot, moved {moved:.3f} m"
    gap = np.linalg.norm(positions["warp"] - positions["mujoco"], axis=1)
    # Measured here: 0.0003 mm at most; a wrong gain or friction shows as millimetres.
    assert gap.max() < 5e-4, f"base {gap.max() * 1000:.4f} mm from MuJoCo C"


def test_per_world_parameters_match_mujoco_per_env_models():
    """Friction, mass, CoM and gains drawn per env: the same rollout on both, to float32."""
    n = 3
    params = EnvParams.nominal(n, 0.8)
    params.friction[:] = [0.8, 0.2, 1.4]
    params.added_mass[:] = [0.0, 1.5, -0.5]
    params.com_offset[:] = [[0.0, 0.0, 0.0], [0.03, 0.0, 0.0], [0.0, -0.02, 0.01]]
    params.kp_scale[:] = [1.0, 1.2, 0.8]
    params.motor_strength[:] = [1.0, 0.9, 1.1]
    rng = np.random.default_rng(2)
    start = random_states(n, seed=4)
    start.base_pos[:, 2] = 0.5
    start.base_quat[:] = [1.0, 0.0, 0.0, 0.0]
    targets = [NOMINAL_POSE + rng.normal(0.0, 0.2, (n, 12)) for _ in range(25)]

    def rollout(name: str, with_params: bool) -> SimState:
        sim = create_backend(name, n, backend_params())
        if with_params:
            sim.set_env_params(np.arange(n), params)
        sim.set_state(np.arange(n), start)
        for target in targets:
            sim.step(target)
        final = sim.get_state()
        sim.close()
        return final

    warp, mujoco = rollout("warp", True), rollout("mujoco", True)
    gap = np.abs(warp.base_pos - mujoco.base_pos).max(axis=1)
    # The parameters do something: against a nominal robot, envs 1 and 2 end farther off
    # than warp is from MuJoCo C with the same parameters (env 0 is nominal either way).
    nominal = rollout("warp", False)
    effect = np.abs(nominal.base_pos - warp.base_pos).max(axis=1)
    assert effect[0] < 1e-6
    assert np.all(gap < 5e-4), gap
    assert np.all(effect[1:] > 3 * gap[1:]), (effect, gap)


def test_per_world_friction_changes_sliding_within_one_batch():
    """Two worlds of one Data pushed alike: the low-friction one slides farther."""
    sim = create_backend("warp", 2, backend_params())
    params = EnvParams.nominal(2, 0.8)
    params.friction[:] = [0.3, 1.5]
    sim.set_env_params(np.arange(2), params)
    start = random_states(2)
    start.base_pos[:] = [0.0, 0.0, 0.3]
    start.base_quat[:] = [1.0, 0.0, 0.0, 0.0]
    start.joint_pos[:] = NOMINAL_POSE
    start.base_ang_vel[:] = 0.0
    start.joint_vel[:] = 0.0
    start.base_lin_vel[:] = 0.0
    sim.set_state(np.arange(2), start)
    for _ in range(25):  # settle on the feet
        sim.step(np.tile(NOMINAL_POSE, (2, 1)))
    x0 = sim.get_state().base_pos[:, 0]
    sim.add_base_velocity(np.arange(2), np.array([[1.0, 0.0, 0.0]] * 2))
    for _ in range(50):
        sim.step(np.tile(NOMINAL_POSE, (2, 1)))
    slid = sim.get_state().base_pos[:, 0] - x0
    # Coulomb bound for a block: v² / (2 μ g) = 0.17 m at μ = 0.3, 0.034 m at μ = 1.5.
    assert slid[0] > 0.05 and abs(slid[1]) < 0.03 and slid[0] > slid[1] + 0.05, slid


def test_snapshot_restores_bit_for_bit_and_rejects_malformed():
    sim = create_backend("warp", 3, backend_params())
    sim.set_state(np.arange(3), random_states(3))
    rng = np.random.default_rng(0)
    targets = [NOMINAL_POSE + rng.normal(0.0, 0.2, (3, 12)) for _ in range(6)]
    for target in targets[:3]:
        sim.step(target)
    saved = sim.physics_snapshot()
    for target in targets[3:]:
        sim.step(target)
    first = sim.physics_snapshot()
    assert sim.load_physics_snapshot(saved)
    for target in targets[3:]:
        sim.step(target)
    np.testing.assert_array_equal(sim.physics_snapshot(), first)
    with pytest.raises(ValueError, match="finite"):
        sim.load_physics_snapshot(saved[:, :-1])
    bad = saved.copy()
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match="finite"):
        sim.load_physics_snapshot(bad)


def test_a_nan_state_is_reported_diverged_and_left_finite():
    sim = create_backend("warp", 2, backend_params())
    state = random_states(2)
    state.joint_vel[1, 0] = np.nan
    sim.set_state(np.arange(2), state)
    contacts = sim.step(np.tile(NOMINAL_POSE, (2, 1)))
    assert contacts.diverged.tolist() == [False, True]
    assert not contacts.bad_contact[1]
    after = sim.get_state()
    assert all(np.isfinite(getattr(after, f)).all() for f in ("base_pos", "joint_vel"))


def test_bench_perf_env_prints_the_warp_figures_and_the_device(capsys):
    import json

    from quadmimic.benchmark.cli import main

    args = ["perf", "env", "--backend", "warp", "--json", "--num-envs", "1", "2"]
    assert main([*args, "--seconds", "0.2", "--repeats", "1"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["backend"] == "warp" and result["raw_engine"].startswith("mujoco_warp.step")
    assert "cpu" in result["device"] or "cuda" in result["device"]
    raw = result["raw_steps_per_s"]
    # Both rates are printed to 0.1: a slow machine's raw 3.7 may be 3.75 (engine 37.5).
    engine = pytest.approx(10 * raw, rel=1e-2, abs=10 * 0.05 + 0.05)
    assert raw > 0 and result["raw_engine_steps_per_s"] == engine
    for n in ("1", "2"):
        row = result["num_envs"][n]
        # The device env's rate (the training path), the numpy task's beside it; no physics
        # share (it would need a sync per step).
        assert row["steps_per_s"] > 0 and row["host_steps_per_s"] > 0
        assert row["ratio"] == pytest.approx(row["steps_per_s"] / raw, rel=0.05)
        assert row["physics_share"] is None
    # No one-thread run to compare and no ratio target: said as such, not made up.
    assert result["second_core_speedup"]["ratio"] is None and result["target"]["met"] is None
    assert result["parallelism"] == {"unit": "worlds", "count": 2, "num_envs": 2}
    assert main([*args[:4], "--num-envs", "1", "--seconds", "0.1", "--repeats", "1"]) == 0
    printed = capsys.readouterr().out
    assert f"({result['device']})" in printed and "speed-up" not in printed
    assert "task on the device" in printed and "numpy task" in printed


def test_a_world_that_overflows_its_contacts_is_reported_diverged():
    """A world with more contacts than there is room for simulates without some of them: it
    is reported diverged (the env resets it). The contact buffer is shared by the worlds, so an
    overflow of it flags every world: which world's contacts were dropped is not known."""
    from quadmimic.envs.backends.warp_backend import WarpBackend

    sim = WarpBackend(2, backend_params(), contacts_per_world=4, constraints_per_world=16)
    state = random_states(2)
    state.base_quat[:] = [1.0, 0.0, 0.0, 0.0]
    state.joint_pos[:] = NOMINAL_POSE
    state.base_pos[:] = [[0.0, 0.0, 1.0], [0.0, 0.0, 0.05]]  # in the air; trunk in the floor
    sim.set_state(np.arange(2), state)
    contacts = sim.step(np.tile(NOMINAL_POSE, (2, 1)))
    assert contacts.diverged[1]
    air = state.take(np.array([0, 0]))  # both in the air: the contacts fit again
    sim.set_state(np.arange(2), air)
    assert not sim.step(np.tile(NOMINAL_POSE, (2, 1))).diverged.any()
