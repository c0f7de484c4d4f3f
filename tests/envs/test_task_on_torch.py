"""The task's math on torch tensors gives its numpy results, on the tensors' device and dtype.

One implementation serves both (quadmimic.assets.array_ops): float64 tensors must agree with
numpy to rounding (1e-12), float32 tensors to float32 rounding. Outputs must be tensors of the
inputs' device and dtype, never a silent round trip through numpy.
"""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from quadmimic.assets.array_ops import TorchNamespace, namespace  # noqa: E402
from quadmimic.assets.robot.a1 import NOMINAL_POSE  # noqa: E402
from quadmimic.assets.robot.kinematics import (  # noqa: E402
    com_velocity,
    forward_kinematics,
    trunk_corners,
)
from quadmimic.envs.config import RewardConfig  # noqa: E402
from quadmimic.envs.observation import observation  # noqa: E402
from quadmimic.envs.state import MotionState, SimState, pack_state, unpack_state  # noqa: E402
from quadmimic.envs.task import (  # noqa: E402
    query_window,
    reward_terms,
    robot_features,
    tracking_errors,
)
from tests.envs.random_states import random_states  # noqa: E402

DEVICES = [torch.device("cpu")] + ([torch.device("cuda")] if torch.cuda.is_available() else [])
DTYPES = [torch.float64, torch.float32]
# Agreement with numpy: rounding of float64, of float32 (values of order 1, some ulp of
# float32 through a dozen chained operations).
TOLERANCE = {torch.float64: 1e-12, torch.float32: 1e-5}
OFFSETS = (0.0, 1 / 30, 0.1, 0.5)
STATE_NAMES = ("base_pos", "base_quat", "joint_pos", "base_lin_vel", "base_ang_vel", "joint_vel")
MOTION_NAMES = (*STATE_NAMES, "base_rot", "com", "feet")

on_devices = pytest.mark.parametrize(
    "device, dtype", [(d, t) for d in DEVICES for t in DTYPES], ids=lambda v: str(v)
)


def _tensor(array, device, dtype=None):
    tensor = torch.as_tensor(np.asarray(array), device=device)
    return tensor.to(dtype) if dtype is not None and tensor.is_floating_point() else tensor


def _state_on(state, device, dtype):
    return type(state)(*(_tensor(getattr(state, n), device, dtype) for n in _names(state)))


def _names(state):
    return MOTION_NAMES if isinstance(state, MotionState) else STATE_NAMES


def _check(out, expected, device, dtype, scale=1.0):
    """``out`` is a tensor of ``device`` and ``dtype`` equal to ``expected`` to rounding;
    ``scale`` sizes the absolute tolerance to the values' magnitude."""
    assert isinstance(out, torch.Tensor), type(out)
    assert out.device.type == device.type and out.dtype == dtype
    tol = TOLERANCE[dtype]
    np.testing.assert_allclose(out.cpu().numpy(), expected, rtol=tol, atol=tol * scale)


def _queries(motions, n=120, seed=0):
    """Random (clip, time) pairs, with times on frames, at and past each end of the clips."""
    rng = np.random.default_rng(seed)
    clips = rng.integers(0, len(motions), n)
    fps = motions.fps[clips]
    times = rng.uniform(-0.5, 11.0, n)
    times[:30] = rng.integers(0, motions.num_frames[clips[:30]]) / fps[:30]  # on frames
    times[30:35] = motions.duration[clips[30:35]]  # the last frame
    times[35:40] = [10.5, 12.0, 20.0, -1.0, 0.0]  # past the end, before the start
    return clips, times


def _tracking_states(motions, n=64, seed=1):
    """States near the reference (rewards of order 1) and the reference they track."""
    rng = np.random.default_rng(seed)
    clips = rng.integers(0, len(motions), n)
    times = rng.uniform(0.0, 9.0, n)
    ref = motions.query(clips, times)
    sim = ref.sim_state()
    quat = sim.base_quat + rng.normal(0.0, 0.05, (n, 4))
    state = SimState(
        sim.base_pos + rng.normal(0.0, 0.03, (n, 3)),
        quat / np.linalg.norm(quat, axis=1, keepdims=True),
        sim.joint_pos + rng.normal(0.0, 0.1, (n, 12)),
        sim.base_lin_vel + rng.normal(0.0, 0.3, (n, 3)),
        sim.base_ang_vel + rng.normal(0.0, 0.3, (n, 3)),
        sim.joint_vel + rng.normal(0.0, 1.0, (n, 12)),
    )
    return clips, times, state


def _random_states(n=64, seed=2):
    return random_states(n, seed, height=0.3, joint_spread=0.5, ang_vel=1.0, joint_vel=3.0)


@on_devices
def test_the_namespace_follows_the_inputs(device, dtype):
    assert namespace(np.zeros(3), 1.0) is np
    x = torch.zeros(3, device=device, dtype=dtype)
    xp = namespace(torch.arange(3, device=device), x)
    assert isinstance(xp, TorchNamespace) and xp.dtype == dtype
    assert xp is namespace(x)  # one namespace per device and dtype
    made = [xp.empty((2, 3)), xp.zeros(4), xp.eye(3), xp.asarray([0.5, 1.5]), xp.asarray(2.0)]
    for array in made:
        assert array.device.type == device.type and array.dtype == dtype
    a = torch.tensor([[0.2, 1.7], [3.0, -1.0]], device=device, dtype=dtype)
    # numpy's signatures: bounds mixing numbers and integer arrays, axis names, repeats.
    high = torch.tensor([1, 2], device=device)
    _check(xp.clip(a, 0.0, high), np.clip(a.cpu().numpy(), 0.0, [1, 2]), device, dtype)
    _check(xp.repeat(a, 2, axis=0), np.repeat(a.cpu().numpy(), 2, axis=0), device, dtype)
    _check(xp.trace(a[None], axis1=1, axis2=2), [float(a[0, 0] + a[1, 1])], device, dtype)
    norm = np.linalg.norm(a.cpu().numpy(), axis=1, keepdims=True)
    _check(xp.linalg.norm(a, axis=1, keepdims=True), norm, device, dtype)
    _check(xp.maximum(a, 0.5), np.maximum(a.cpu().numpy(), 0.5), device, dtype)
    assert xp.astype(a, xp.int64).dtype == torch.int64


@on_devices
def test_query_matches_numpy_on_frames_between_them_and_past_the_end(motions, device, dtype):
    clips, times = _queries(motions)
    expected = motions.query(clips, times)
    # float32 times are not the float64 ones: compare with numpy at the same (rounded) times.
    if dtype == torch.float32:
        expected = motions.query(clips, times.astype(np.float32).astype(np.float64))
    got = motions.query(_tensor(clips, device), _tensor(times, device, dtype))
    for name in MOTION_NAMES:
        value = getattr(expected, name)
        # Velocities (finite differences, up to tens of rad/s) are sized to their magnitude;
        # in float32, t * fps itself is rounded to ~1e-5 of a frame near the clip end.
        scale = max(1.0, float(np.abs(value).max()))
        _check(getattr(got, name), value, device, dtype, scale)
    # The library's arrays went to the device once.
    xp = namespace(_tensor(times, device, dtype))
    assert motions.tables(xp) is motions.tables(xp)
    assert motions.tables(xp).linear.device.type == device.type


@on_devices
def test_query_on_a_frame_returns_that_frame(motions, device, dtype):
    clip = 1
    frames = np.array([0, 1, 7, 59, 300, motions.num_frames[clip] - 1])
    times = frames / motions.fps[clip]
    got = motions.query(_tensor(np.full(len(frames), clip), device), _tensor(times, device, dtype))
    rows = motions.start[clip] + frames
    _check(got.joint_pos, motions.joint_pos[rows], device, dtype)
    _check(got.base_pos, motions.base_pos[rows], device, dtype)
    _check(got.feet, motions.feet[rows], device, dtype)


@on_devices
def test_query_window_matches_numpy(motions, device, dtype):
    clips, times = _queries(motions, n=40, seed=3)
    times = times.astype(np.float32).astype(np.float64)  # exact in both dtypes
    current, window = query_window(motions, clips, times, OFFSETS)
    got_current, got_window = query_window(
        motions, _tensor(clips, device), _tensor(times, device, dtype), OFFSETS
    )
    assert got_window.com.shape == (40 * len(OFFSETS), 3)
    for expected, got in ((current, got_current), (window, got_window)):
        for name in ("joint_pos", "base_rot", "com", "feet", "base_quat"):
            _check(getattr(got, name), getattr(expected, name), device, dtype)


@on_devices
def test_forward_kinematics_and_com_velocity_match_numpy(motions, device, dtype):
    state = _random_states()
    kin = forward_kinematics(motions.robot, state.base_pos, state.base_quat, state.joint_pos)
    vel = com_velocity(
        motions.robot, kin, state.base_pos, state.base_lin_vel, state.base_ang_vel, state.joint_vel
    )
    t = _state_on(state, device, dtype)
    got = forward_kinematics(motions.robot, t.base_pos, t.base_quat, t.joint_pos)
    got_vel = com_velocity(
        motions.robot, got, t.base_pos, t.base_lin_vel, t.base_ang_vel, t.joint_vel
    )
    for name in ("base_rot", "com", "feet", "joint_pos_world", "joint_axis_world"):
        _check(getattr(got, name), getattr(kin, name), device, dtype)
    _check(got.link_com_world, kin.link_com_world, device, dtype)
    _check(got_vel, vel, device, dtype, scale=float(np.abs(vel).max()))
    _check(trunk_corners(got, t.base_pos), trunk_corners(kin, state.base_pos), device, dtype)


@on_devices
def test_features_rewards_errors_and_observations_match_numpy(motions, device, dtype):
    clips, times, state = _tracking_states(motions)
    times = times.astype(np.float32).astype(np.float64)
    config = RewardConfig()
    features = robot_features(motions.robot, state)
    ref, window = query_window(motions, clips, times, OFFSETS)
    terms = reward_terms(config, features, ref)
    errors = tracking_errors(features, ref)

    t = _state_on(state, device, dtype)
    got_features = robot_features(motions.robot, t)
    got_ref, got_window = query_window(
        motions, _tensor(clips, device), _tensor(times, device, dtype), OFFSETS
    )
    got_terms = reward_terms(config, got_features, got_ref)
    got_errors = tracking_errors(got_features, got_ref)

    _check(got_features.com_vel, features.com_vel, device, dtype, scale=10.0)
    _check(got_features.gyro, features.gyro, device, dtype)
    assert min(float(v.min()) for v in terms.values()) > 1e-3  # rewards that mean something
    for name, value in terms.items():
        # exp(-k e) moves by k e' per unit of error: sensitivities up to ~100 scale rounding.
        _check(got_terms[name], value, device, dtype, scale=100.0)
    for name, value in errors.items():
        _check(got_errors[name], value, device, dtype, scale=10.0)
    for frame in ("world", "heading"):
        expected = observation(state, features, window, frame)
        got = observation(t, got_features, got_window, frame)
        # The observation is float32 whatever the state's dtype, as on numpy.
        assert isinstance(got, torch.Tensor) and got.dtype == torch.float32
        assert got.device.type == device.type and got.shape == expected.shape
        tol = max(TOLERANCE[dtype], 1e-6)  # float32 output: its own rounding at least
        scale = float(np.abs(expected).max())
        np.testing.assert_allclose(got.cpu().numpy(), expected, rtol=tol, atol=tol * scale)


@on_devices
def test_the_references_own_state_gets_the_maximum_reward(motions, device, dtype):
    # On frames: between them the reference's CoM and feet are interpolated, not the FK of
    # its interpolated pose, so even its own state misses them by a little there.
    rng = np.random.default_rng(4)
    clips = rng.integers(0, len(motions), 32)
    times = rng.integers(0, motions.num_frames[clips]) / motions.fps[clips]
    ref = motions.query(_tensor(clips, device), _tensor(times, device, dtype))
    features = robot_features(motions.robot, ref.sim_state())
    config = RewardConfig()
    reward = sum(reward_terms(config, features, ref).values())
    best = config.com_weight + config.orientation_weight + config.feet_weight
    _check(reward, np.full(32, best), device, dtype)
    for value in tracking_errors(features, ref).values():
        # arccos near 1 turns rounding e into sqrt(2 e): 2e-8 rad in float64, 5e-4 in float32.
        atol = 1e-7 if dtype == torch.float64 else 1e-3
        assert float(value.abs().max()) < atol


@on_devices
def test_states_take_pack_and_unpack_tensors(device, dtype):
    state = _state_on(_random_states(n=6), device, dtype)
    for rows in (np.array([4, 0, 4]), np.arange(6) % 2 == 0, slice(1, 3)):
        picked = state.take(rows)
        assert picked.base_pos.device.type == device.type
        np.testing.assert_array_equal(picked.joint_vel.cpu(), state.joint_vel.cpu()[rows])
    packed = pack_state(state)
    assert packed.dtype == torch.float64 and packed.shape == (6, 37)
    back = unpack_state(packed)
    assert back.joint_pos.data_ptr() != packed.data_ptr()  # copies, as for numpy
    np.testing.assert_array_equal(back.base_quat.cpu(), state.base_quat.double().cpu())


def test_the_task_on_the_warp_state_tensors_matches_its_numpy_state(motions):
    pytest.importorskip("mujoco_warp")
    import warp as wp

    from quadmimic.envs.backends import create_backend
    from tests.envs.backends.backend_params import backend_params

    n = 5
    warp = create_backend("warp", n, backend_params())
    # Warp's state is float32 on its device (the CPU here, a GPU where there is one).
    dtype = torch.float32
    device = wp.to_torch(warp.d.qpos).device
    clips, times, state = _tracking_states(motions, n=n, seed=5)
    warp.set_state(np.arange(n), state)
    warp.step(np.tile(NOMINAL_POSE, (n, 1)))  # a state the simulator made
    tensors = warp.state_tensors()
    host = warp.get_state()
    config = RewardConfig()
    ref, window = query_window(motions, clips, times, OFFSETS)
    got_ref, got_window = query_window(
        motions, _tensor(clips, device), _tensor(times, device, dtype), OFFSETS
    )
    features = robot_features(motions.robot, host)
    got_features = robot_features(motions.robot, tensors)
    for name in STATE_NAMES:
        _check(getattr(tensors, name), getattr(host, name), device, dtype, scale=10.0)
    terms = reward_terms(config, features, ref)
    for name, value in reward_terms(config, got_features, got_ref).items():
        _check(value, terms[name], device, dtype, scale=100.0)
    expected = observation(host, features, window, "heading")
    got = observation(tensors, got_features, got_window, "heading")
    assert got.device == device
    np.testing.assert_allclose(got.cpu().numpy(), expected, rtol=1e-5, atol=1e-5 * 10.0)
    # Views of the device arrays, not copies: a new state shows through.
    warp.set_state(np.arange(n), state)
    np.testing.assert_allclose(tensors.joint_pos.cpu().numpy(), state.joint_pos, atol=1e-6)
    warp.close()
