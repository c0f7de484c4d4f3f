"""PyBullet snapshots: a restored world steps bit for bit as the one saved, and bytes this data
directory did not write are never handed to Bullet's loader."""

from __future__ import annotations

import numpy as np
import pytest

from quadmimic.assets.robot.a1 import NOMINAL_POSE
from quadmimic.envs.backends import create_backend, pybullet_snapshot
from quadmimic.envs.backends.base import EnvParams
from quadmimic.envs.state import pack_state
from tests.envs.backends.backend_params import backend_params
from tests.envs.backends.test_pybullet_backend import _standing

pytest.importorskip("pybullet")

NUM_ENVS = 4


def _targets(steps: int) -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    return [NOMINAL_POSE + rng.normal(0.0, 0.25, (NUM_ENVS, 12)) for _ in range(steps)]


def _backend(threads: int):
    backend = create_backend("pybullet", NUM_ENVS, backend_params(num_threads=threads))
    backend.set_state(np.arange(NUM_ENVS), _standing(NUM_ENVS))
    return backend


def _run(backend, targets) -> list[np.ndarray]:
    """Packed states and contact flags after each step."""
    out = []
    for t in targets:
        contacts = backend.step(t)
        out.append(pack_state(backend.get_state()))
        out.append(np.column_stack([contacts.bad_contact, contacts.foot_contact]))
    return out


@pytest.fixture(params=[1, 2], ids=["in_process", "two_workers"])
def saved(request):
    """A backend stepped 30 control steps on the ground, its snapshot, and what 20 more steps
    gave; the backend is still open (at step 50)."""
    backend = _backend(request.param)
    targets = _targets(50)
    _run(backend, targets[:30])
    snapshot = backend.physics_snapshot()
    state = backend.get_state()
    later = _run(backend, targets[30:])
    yield request.param, snapshot, state, targets[30:], later
    backend.close()


def test_a_restored_world_steps_bit_for_bit(saved):
    threads, snapshot, _, targets, later = saved
    fresh = _backend(threads)
    try:
        assert fresh.load_physics_snapshot(snapshot) is True
        again = _run(fresh, targets)
    finally:
        fresh.close()
    assert all(np.array_equal(a, b) for a, b in zip(later, again, strict=True))
    assert any(flags[:, 1:].any() for flags in later[1::2])  # feet were on the ground


def test_the_generalized_state_alone_is_not_exact(saved):
    """Why the world file is saved at all: positions and velocities miss the warm start."""
    threads, _, state, targets, later = saved
    fresh = _backend(threads)
    try:
        fresh.set_state(np.arange(NUM_ENVS), state)
        again = _run(fresh, targets)
    finally:
        fresh.close()
    assert not all(np.array_equal(a, b) for a, b in zip(later, again, strict=True))
    np.testing.assert_allclose(later[0], again[0], atol=1e-6)  # close, though


def _refused(backend, snapshot) -> None:
    before = pack_state(backend.get_state())
    with pytest.warns(UserWarning, match="not written by this data directory"):
        assert backend.load_physics_snapshot(snapshot) is False
    np.testing.assert_array_equal(pack_state(backend.get_state()), before)


def test_an_edited_snapshot_is_never_parsed(saved, monkeypatch):
    threads, snapshot, _, _, _ = saved
    parsed = []
    monkeypatch.setattr(pybullet_snapshot, "restore_world", lambda *args: parsed.append(args))
    fresh = _backend(threads)
    try:
        for position in (0, 40, len(snapshot) // 2, len(snapshot) - 1):
            edited = snapshot.copy()
            edited[position] ^= 0x01
            _refused(fresh, edited)
        _refused(fresh, snapshot[: len(snapshot) // 2])
        _refused(fresh, snapshot.astype(np.float64))
    finally:
        fresh.close()
    assert parsed == []


def test_a_snapshot_of_another_data_directory_is_refused(saved, tmp_path, monkeypatch):
    threads, snapshot, _, _, _ = saved
    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path / "elsewhere"))
    fresh = _backend(threads)
    try:
        _refused(fresh, snapshot)
    finally:
        fresh.close()


def test_a_snapshot_of_another_worker_count_is_refused(saved):
    threads, snapshot, _, _, _ = saved
    fresh = _backend(3 - threads)
    try:
        _refused(fresh, snapshot)
    finally:
        fresh.close()


def test_robots_rebuilt_before_the_snapshot_are_rebuilt_on_restore():
    """Rebuilding a robot (after a divergence) reorders Bullet's arrays; the restore replays
    the rebuilds, without which the world file would put states on the wrong robots."""
    targets = _targets(50)
    saver = _backend(1)
    saver._world._load_robot(1)
    saver._world._load_robot(3)
    saver.set_state(np.arange(NUM_ENVS), _standing(NUM_ENVS))
    _run(saver, targets[:30])
    snapshot = saver.physics_snapshot()
    later = _run(saver, targets[30:])
    saver.close()
    fresh = _backend(1)
    try:
        assert fresh.load_physics_snapshot(snapshot) is True
        again = _run(fresh, targets[30:])
    finally:
        fresh.close()
    assert all(np.array_equal(a, b) for a, b in zip(later, again, strict=True))
    other = _backend(1)
    try:
        other._world._load_robot(2)  # a history the saved one does not start with: built anew
        assert other.load_physics_snapshot(snapshot) is True
        again = _run(other, targets[30:])
    finally:
        other.close()
    assert all(np.array_equal(a, b) for a, b in zip(later, again, strict=True))


def _offsets(moved: dict[int, list[float]]) -> EnvParams:
    params = EnvParams.nominal(NUM_ENVS, 0.8)
    params.added_mass[3] = 0.4
    for env, offset in moved.items():
        params.com_offset[env] = offset
    return params


@pytest.mark.parametrize("threads", [1, 2], ids=["in_process", "two_workers"])
def test_a_world_with_com_offsets_restores_bit_for_bit(threads):
    """CoM rebuilds (offsets given, changed and taken back) are replayed with their shifts. A
    backend given the same parameters first, as a resumed env is (which rebuilds its own
    robots for them, so its world is built anew), steps exactly as the saved one; one whose
    robots have other CoMs refuses the snapshot."""
    targets = _targets(50)
    params = _offsets({1: [0.03, -0.01, 0.0], 3: [-0.02, 0.0, 0.01]})
    saver = _backend(threads)
    saver.set_env_params(np.arange(NUM_ENVS), _offsets({2: [0.01, 0.01, 0.01]}))
    _run(saver, targets[:10])
    saver.set_env_params(np.arange(NUM_ENVS), params)  # env 2 back to 0, envs 1 and 3 moved
    _run(saver, targets[10:30])
    snapshot = saver.physics_snapshot()
    later = _run(saver, targets[30:])
    saver.close()
    fresh = _backend(threads)
    try:
        fresh.set_env_params(np.arange(NUM_ENVS), params)
        assert fresh.load_physics_snapshot(snapshot) is True
        again = _run(fresh, targets[30:])
    finally:
        fresh.close()
    assert all(np.array_equal(a, b) for a, b in zip(later, again, strict=True))
    other = _backend(threads)
    try:
        other.set_env_params(np.arange(NUM_ENVS), _offsets({1: [0.03, -0.01, 0.0]}))
        before = pack_state(other.get_state())
        assert other.load_physics_snapshot(snapshot) is False
        if threads == 1:  # workers: the shards that could restore did (the caller sets states)
            np.testing.assert_array_equal(pack_state(other.get_state()), before)
    finally:
        other.close()


def test_a_snapshot_of_the_older_layout_still_restores_bit_for_bit():
    """A checkpoint written before rebuilds carried CoM shifts (its world blob starts with the
    rebuild count, no layout word) resumes exactly: its rebuilds are replayed unshifted."""
    targets = _targets(40)
    saver = _backend(1)
    saver._world._load_robot(2)
    saver.set_state(np.arange(NUM_ENVS), _standing(NUM_ENVS))
    _run(saver, targets[:20])
    (blob,) = pybullet_snapshot.unpack(saver.physics_snapshot(), 1)
    later = _run(saver, targets[20:])
    saver.close()
    world = pybullet_snapshot.unpack_world(blob, NUM_ENVS)
    assert world.rebuilds == [(2, (0.0, 0.0, 0.0))]
    # The older layout, as that code wrote it: count, rebuilt envs, body ids, flags, world.
    legacy = np.concatenate([[1, 2], world.bodies]).astype("<i8").tobytes()
    legacy += world.poisoned.astype(np.uint8).tobytes() + world.world
    assert pybullet_snapshot.unpack_world(legacy, NUM_ENVS).rebuilds == world.rebuilds
    fresh = _backend(1)
    try:
        assert fresh.load_physics_snapshot(pybullet_snapshot.pack([legacy])) is True
        again = _run(fresh, targets[20:])
    finally:
        fresh.close()
    assert all(np.array_equal(a, b) for a, b in zip(later, again, strict=True))
    # A truncated or out-of-range older blob is refused, not parsed.
    assert pybullet_snapshot.unpack_world(legacy[:40], NUM_ENVS) is None
    bad = np.concatenate([[1, 9], world.bodies]).astype("<i8").tobytes() + legacy[48:]
    assert pybullet_snapshot.unpack_world(bad, NUM_ENVS) is None


def test_the_key_is_private_and_stable(tmp_path, monkeypatch):
    from quadmimic.assets.storage import secret_key

    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path))
    key = secret_key()
    assert len(key) == 32 and secret_key() == key
    assert (tmp_path / "secret_key").stat().st_mode & 0o777 == 0o600
