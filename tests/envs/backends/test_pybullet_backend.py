"""The PyBullet backend on its own: frames, model settings, contacts, divergence, workers."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from quadmimic.assets.robot.a1 import FOOT_LINKS, JOINT_NAMES, NOMINAL_POSE
from quadmimic.assets.robot.kinematics import forward_kinematics, standing_height
from quadmimic.assets.robot.model import load_robot
from quadmimic.assets.robot.rotations import quat_from_axis_angle, quat_multiply, quat_normalize
from quadmimic.envs.backends import backend_import_status, create_backend
from quadmimic.envs.backends.base import EnvParams
from quadmimic.envs.state import SimState, pack_state

p = pytest.importorskip("pybullet")
from quadmimic.envs.backends.pybullet_backend import PybulletWorld  # noqa: E402  (pybullet)
from quadmimic.envs.backends.pybullet_model import slot_origin  # noqa: E402
from quadmimic.envs.backends.pybullet_workers import WorkerError  # noqa: E402
from tests.envs.backends.backend_params import backend_params  # noqa: E402

ROBOT = load_robot()


def _random_state(n: int, seed: int = 0, height: float = 1.0) -> SimState:
    rng = np.random.default_rng(seed)
    quat = quat_normalize(rng.normal(size=(n, 4))) * rng.choice([-1.0, 1.0], (n, 1))
    return SimState(
        base_pos=rng.normal(0.0, 0.3, (n, 3)) + np.array([0.0, 0.0, height]),
        base_quat=quat,
        joint_pos=rng.uniform(ROBOT.urdf_joint_lower, ROBOT.urdf_joint_upper, (n, 12)),
        base_lin_vel=rng.normal(0.0, 1.0, (n, 3)),
        base_ang_vel=rng.normal(0.0, 2.0, (n, 3)),
        joint_vel=rng.normal(0.0, 3.0, (n, 12)),
    )


def _standing(n: int) -> SimState:
    return SimState(
        np.tile([0.0, 0.0, standing_height()], (n, 1)),
        np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
        np.tile(NOMINAL_POSE, (n, 1)),
        np.zeros((n, 3)),
        np.zeros((n, 3)),
        np.zeros((n, 12)),
    )


@pytest.fixture
def world():
    w = PybulletWorld(backend_params(), np.arange(3))
    yield w
    w.close()


def _link_index(world: PybulletWorld, name: str) -> int:
    body = int(world.bodies[0])
    if name == "trunk":
        return -1
    for j in range(p.getNumJoints(body, physicsClientId=world.client)):
        if p.getJointInfo(body, j, physicsClientId=world.client)[12].decode() == name:
            return j
    raise KeyError(name)


def test_backend_is_registered_and_imports():
    assert backend_import_status()["pybullet"] == "ok"


def test_state_round_trip_is_exact():
    backend = create_backend("pybullet", 5, backend_params())
    state = _random_state(5)
    backend.set_state(np.arange(5), state)
    back = backend.get_state()
    # Through PyBullet's inertial frame and back: rounding only. The quaternion comes back
    # with w >= 0 (the same rotation).
    state.base_quat = quat_normalize(state.base_quat)
    for field in state.__dataclass_fields__:
        np.testing.assert_allclose(getattr(back, field), getattr(state, field), atol=1e-12)
    backend.close()


def test_link_frames_and_velocities_match_the_task_kinematics(world):
    """PyBullet's own link poses agree with the numpy FK the task uses: the base is the trunk
    link frame (not PyBullet's inertial frame), joints are in JOINT_NAMES order, and the linear
    velocity is that of the trunk origin."""
    state = _random_state(3, seed=1)
    world.set_state(np.arange(3), pack_state(state))
    dt = 1e-6
    omega = np.linalg.norm(state.base_ang_vel, axis=1)
    turn = quat_from_axis_angle(state.base_ang_vel / omega[:, None], omega * dt)
    later_quat = quat_multiply(turn, state.base_quat)  # world-frame angular velocity
    now = forward_kinematics(ROBOT, state.base_pos, state.base_quat, state.joint_pos)
    later = forward_kinematics(
        ROBOT,
        state.base_pos + dt * state.base_lin_vel,
        later_quat,
        state.joint_pos + dt * state.joint_vel,
    )
    foot_vel = (later.feet - now.feet) / dt
    for k in range(3):
        for f, name in enumerate(FOOT_LINKS):
            link = p.getLinkState(
                int(world.bodies[k]),
                _link_index(world, name),
                computeLinkVelocity=1,
                computeForwardKinematics=1,
                physicsClientId=world.client,
            )
            pos = np.array(link[4]) - slot_origin(k)
            # PyBullet reports link states in single precision, and robot k's slot is 50 k m
            # out: 4e-6 m resolution at 50 m.
            np.testing.assert_allclose(pos, now.feet[k, f], atol=2e-5)
            np.testing.assert_allclose(link[6], foot_vel[k, f], atol=1e-4)


def test_model_matches_the_urdf_and_the_mujoco_settings(world):
    body, cid = int(world.bodies[0]), world.client
    num_links = p.getNumJoints(body, physicsClientId=cid)
    masses = [p.getDynamicsInfo(body, j, physicsClientId=cid)[0] for j in range(-1, num_links)]
    assert sum(masses) == pytest.approx(ROBOT.total_mass, abs=1e-9)
    # Base inertial frame = the trunk's own URDF inertial origin (imu_link is its own link).
    trunk_com = p.getDynamicsInfo(body, -1, physicsClientId=cid)[3]
    np.testing.assert_allclose(trunk_com, [0.012731, 0.002186, 0.000515], atol=1e-12)
    # Friction: PyBullet multiplies the two bodies' values; every link 1, the ground mu.
    # (Friction of links >= 0 is silently dropped if set together with body-wide settings.)
    for link in range(-1, num_links):
        assert p.getDynamicsInfo(body, link, physicsClientId=cid)[1] == 1.0
    assert p.getDynamicsInfo(world.plane, -1, physicsClientId=cid)[1] == 0.8
    names = [p.getJointInfo(body, j, physicsClientId=cid)[1].decode() for j in world.joint_ids]
    assert tuple(names) == JOINT_NAMES
    effort = [p.getJointInfo(body, j, physicsClientId=cid)[10] for j in world.joint_ids]
    np.testing.assert_array_equal(effort, ROBOT.effort_limit)


def _dynamics(world: PybulletWorld, env: int) -> tuple[list[tuple], np.ndarray]:
    """Dynamics info of every link and joint info of every joint (less the joint's pose in
    its parent's inertial frame, which moves with it), and the links' frames (slot frame)."""
    body, cid = int(world.bodies[env]), world.client
    links = range(-1, world.layout.num_links)
    info = [p.getDynamicsInfo(body, j, physicsClientId=cid) for j in links]
    for j in links[1:]:
        joint = p.getJointInfo(body, j, physicsClientId=cid)
        info.append(joint[:14] + joint[16:])
    # Each link's centre of mass frame (the link frames PyBullet reports in single precision).
    now = [
        p.getLinkState(body, j, computeForwardKinematics=True, physicsClientId=cid)
        for j in links[1:]
    ]
    frames = [np.concatenate(link[:2]) for link in now]
    return info, np.array(frames) - np.append(world.origin[env], [0.0] * 4)


def test_a_com_offset_rebuilds_the_robot_with_only_its_trunk_com_moved(world):
    """Env 1's robot comes back from a URDF variant: every link and joint as env 0's robot with
    the same parameters, but the trunk's inertial origin, moved by the offset scaled for the
    1 g imu link welded to the trunk; same principal axes, same state and link frames, other
    envs untouched."""
    offset = np.array([0.02, -0.01, 0.03])
    params = EnvParams.nominal(2, 0.8)
    params.friction[:] = 0.5
    params.added_mass[:] = 0.3
    params.com_offset[1] = offset
    state = _random_state(1)
    world.set_state(np.arange(3), np.repeat(pack_state(state), 3, axis=0))
    before, bodies = world.state.copy(), world.bodies.copy()
    world.set_env_params(np.arange(2), params.to_array())
    assert [k for k, _ in world._rebuilds] == [1]
    assert world.bodies[0] == bodies[0] and world.bodies[2] == bodies[2]
    np.testing.assert_allclose(world.state, before, rtol=0, atol=1e-12)
    (nominal, frames), (moved, moved_frames) = _dynamics(world, 0), _dynamics(world, 1)
    np.testing.assert_allclose(moved_frames, frames, rtol=0, atol=1e-12)
    trunk = ROBOT.trunk_mass - 0.001 + 0.3  # PyBullet's trunk link, with the added mass
    assert nominal[0][0] == pytest.approx(trunk, abs=1e-12) and nominal[0][1] == 0.5 / 0.8
    assert moved[1:] == nominal[1:] and moved[0][4] == nominal[0][4]  # rotation Q too
    assert moved[0][:3] == nominal[0][:3] and moved[0][5:] == nominal[0][5:]
    shift = np.subtract(moved[0][3], nominal[0][3])
    np.testing.assert_allclose(shift, offset * (trunk + 0.001) / trunk, rtol=0, atol=1e-15)


def test_excluded_collision_pairs_are_mujocos(world):
    """MuJoCo merges fixed links into their moving parent and skips parent-child bodies."""
    excluded = {
        frozenset((_name(world, a), _name(world, b))) for a, b in world.layout.excluded_pairs
    }
    for pair in [
        ("FR_upper_shoulder", "FR_upper"),  # the shoulder cap belongs to FR_hip
        ("FR_toe", "FR_upper"),  # the toe belongs to FR_lower, a child of FR_upper
        ("FR_upper_shoulder", "trunk"),
        ("imu_link", "FL_hip"),
        ("FR_toe", "FR_lower"),
        ("FR_hip", "trunk"),
    ]:
        assert frozenset(pair) in excluded, pair
    for pair in [
        ("FR_lower", "trunk"),
        ("FL_upper", "trunk"),
        ("FR_toe", "FL_toe"),
        ("FR_upper", "RR_upper"),
        ("FR_lower", "FR_hip"),
        ("FR_toe", "FR_hip"),
    ]:
        assert frozenset(pair) not in excluded, pair


def _name(world: PybulletWorld, link: int) -> str:
    if link < 0:
        return "trunk"
    return p.getJointInfo(int(world.bodies[0]), link, physicsClientId=world.client)[12].decode()


def test_self_contacts_agree_with_mujoco_over_random_poses(world):
    """Over random joint angles in the air, every self-contact deeper than 2 mm in one engine
    is a contact in the other (shallower ones differ where PyBullet's convex cylinders and
    MuJoCo's exact ones disagree by a fraction of a millimetre)."""
    import mujoco

    from quadmimic.envs.backends.mujoco_model import MujocoModelSpec, build_model

    model = build_model(MujocoModelSpec(timestep=0.002, friction=0.8, kp=50.0, kd=2.0))
    data = mujoco.MjData(model)
    body, cid = int(world.bodies[0]), world.client
    links = range(-1, p.getNumJoints(body, physicsClientId=cid))
    mj_body = {j: _mujoco_body(world, j) for j in links}
    rng = np.random.default_rng(0)
    seen = 0
    for _ in range(150):
        q = rng.uniform(ROBOT.urdf_joint_lower, ROBOT.urdf_joint_upper)
        data.qpos[:] = np.concatenate([[0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0], q])
        mujoco.mj_forward(model, data)
        ours: dict[frozenset, float] = {}
        for c in data.contact[: data.ncon]:
            pair = frozenset(model.body(model.geom_bodyid[g]).name for g in (c.geom1, c.geom2))
            ours[pair] = min(ours.get(pair, 0.0), c.dist)
        state = _standing(1)
        state.base_pos[:] = [0.0, 0.0, 1.0]
        state.joint_pos[:] = q
        world.set_state(np.arange(1), pack_state(state))
        p.performCollisionDetection(physicsClientId=cid)
        theirs: dict[frozenset, float] = {}
        for c in p.getContactPoints(body, body, physicsClientId=cid):
            if c[8] <= 0.0:
                pair = frozenset((mj_body[c[3]], mj_body[c[4]]))
                theirs[pair] = min(theirs.get(pair, 0.0), c[8])
        seen += bool(ours)
        assert {k for k, d in ours.items() if d < -0.002} <= set(theirs), (q, ours, theirs)
        assert {k for k, d in theirs.items() if d < -0.002} <= set(ours), (q, ours, theirs)
    assert seen > 20  # the poses do collide (35 of 150 with this seed)


def _mujoco_body(world: PybulletWorld, link: int) -> str:
    body, cid = int(world.bodies[0]), world.client
    while link >= 0 and p.getJointInfo(body, link, physicsClientId=cid)[2] == p.JOINT_FIXED:
        link = p.getJointInfo(body, link, physicsClientId=cid)[16]
    return _name(world, link)


def test_joint_speed_is_not_clamped():
    """PyBullet clamps joint speeds at 100 rad/s by default; MuJoCo does not."""
    world = PybulletWorld(backend_params(substeps=1), np.arange(1))
    state = _standing(1)
    state.base_pos[:, 2] = 1.0
    state.joint_vel[0, 0] = 300.0  # FR hip, 0.6 rad of its 0.8 rad range in one substep
    world.set_state(np.arange(1), pack_state(state))
    world.step(state.joint_pos)
    # PD (20 N·m at most on ~0.01 kg m²) takes off a few rad/s in 2 ms, not 200.
    assert world.state[0, 25] > 250.0
    world.close()


def test_divergence_parks_the_env_and_a_rebuilt_robot_behaves_like_a_new_one():
    backend = create_backend("pybullet", 2, backend_params())
    fresh = create_backend("pybullet", 2, backend_params())
    state = _standing(2)
    wild = _standing(2)
    wild.joint_vel[0] = 1e9  # caught before PyBullet integrates it
    wild.base_ang_vel[1] = [0.0, 0.0, 5e3]  # integrated, caught on the final state: rebuilt
    backend.set_state(np.arange(2), wild)
    loads = []
    load = backend._world._load_robot
    backend._world._load_robot = lambda k: loads.append(k) or load(k)
    out = backend.step(np.tile(NOMINAL_POSE, (2, 1)))
    assert out.diverged.tolist() == [True, True] and not out.bad_contact.any()
    assert np.all(np.isfinite(pack_state(backend.get_state())))
    assert loads == [1]
    nan = _standing(2)
    nan.base_pos[1] = np.nan
    backend.set_state(np.arange(2), nan)  # never reaches PyBullet
    assert np.all(np.isfinite(pack_state(backend.get_state())))
    assert backend.step(np.tile(NOMINAL_POSE, (2, 1))).diverged.tolist() == [False, True]
    # After all that, both robots (one rebuilt) simulate exactly like new ones.
    backend.set_state(np.arange(2), state)
    fresh.set_state(np.arange(2), state)
    for _ in range(25):
        a = backend.step(np.tile(NOMINAL_POSE, (2, 1)))
        b = fresh.step(np.tile(NOMINAL_POSE, (2, 1)))
        np.testing.assert_array_equal(a.foot_contact, b.foot_contact)
        assert a.foot_contact.all() and not a.bad_contact.any() and not a.diverged.any()
    np.testing.assert_array_equal(pack_state(backend.get_state()), pack_state(fresh.get_state()))
    backend.close()
    fresh.close()


def _trot_rollout(motions, num_envs: int, num_threads: int, steps: int = 25) -> np.ndarray:
    backend = create_backend("pybullet", num_envs, backend_params(num_threads=num_threads))
    clips = np.ones(num_envs, dtype=np.int64)
    times = 0.13 * np.arange(num_envs)
    backend.set_state(np.arange(num_envs), motions.query(clips, times).sim_state())
    out = []
    for k in range(steps):
        contacts = backend.step(motions.query(clips, times + 0.02 * (k + 1)).joint_pos)
        out.append(np.concatenate([pack_state(backend.get_state()), contacts.foot_contact], 1))
    backend.close()
    return np.array(out)


def test_results_do_not_depend_on_neighbours_or_worker_processes(motions):
    """Env i sits in slot i whichever process simulates it, and robots never interact: one
    client with 4 robots, two workers with 2 each, and a robot alone agree bit for bit."""
    together = _trot_rollout(motions, 4, num_threads=1)
    split = _trot_rollout(motions, 4, num_threads=2)
    alone = _trot_rollout(motions, 1, num_threads=1)
    np.testing.assert_array_equal(together, split)
    np.testing.assert_array_equal(together[:, 0], alone[:, 0])


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _wait_gone(pids, timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if not any(_alive(pid) for pid in pids):
            return True
        time.sleep(0.05)
    return False


def test_workers_start_per_shard_and_close_joins_them():
    if (os.cpu_count() or 1) < 2:
        pytest.skip("one core: the backend runs in-process")
    backend = create_backend("pybullet", 5, backend_params(num_threads=2))
    assert backend.num_workers == 2 and backend._pool.bounds == [(0, 3), (3, 5)]
    pids = backend._pool.pids
    assert os.getpid() not in pids and all(_alive(pid) for pid in pids)
    with pytest.raises(IndexError, match="out of range"):
        backend.set_state(np.array([5]), _standing(1))
    backend._pool._conns[1].send(("bogus",))
    with pytest.raises(WorkerError, match="unknown command 'bogus'"):
        backend._pool._collect(backend._pool._conns[1:])
    backend.close()
    assert _wait_gone(pids)


def test_workers_exit_when_the_parent_is_killed(tmp_path):
    if (os.cpu_count() or 1) < 2:
        pytest.skip("one core: the backend runs in-process")
    script = tmp_path / "parent.py"
    script.write_text(
        "import os, signal\n"
        "from quadmimic.envs.backends import BackendParams, create_backend\n"
        "if __name__ == '__main__':\n"
        "    b = create_backend('pybullet', 2, BackendParams(0.002, 10, 0.8, 50, 2, 0.005, 2))\n"
        "    print(*b._pool.pids, flush=True)\n"
        "    os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    out = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=60, check=False
    )
    assert out.returncode == -signal.SIGKILL, out.stderr
    pids = [int(pid) for pid in out.stdout.split()]
    assert len(pids) == 2
    assert _wait_gone(pids), "worker processes outlived their parent"


def test_mujoco_alone_never_imports_pybullet():
    code = (
        "import sys, numpy as np\n"
        "from quadmimic.envs import make, MotionLibrary\n"
        "from quadmimic.assets.motions.builtin import stand_clip\n"
        "env = make('a1_imitation', MotionLibrary([stand_clip()]), 2, backend='mujoco')\n"
        "env.reset(); env.step(np.zeros((2, 12))); env.close()\n"
        "assert 'pybullet' not in sys.modules, 'pybullet was imported'\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert out.returncode == 0, out.stderr


def test_bench_perf_env_reports_pybullet_ratios(capsys):
    import json

    from quadmimic.benchmark.cli import main

    args = ["perf", "env", "--backend", "pybullet", "--json", "--num-envs", "1", "2"]
    assert main([*args, "--seconds", "0.1", "--repeats", "1"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["backend"] == "pybullet" and result["substeps"] == 10
    assert result["raw_engine"].startswith("stepSimulation")
    raw = result["raw_steps_per_s"]
    assert result["raw_engine_steps_per_s"] == pytest.approx(10 * raw, rel=1e-3)
    for n in ("1", "2"):
        row = result["num_envs"][n]
        assert row["ratio"] == pytest.approx(row["steps_per_s"] / raw, rel=0.05)
        assert 0.0 < row["physics_share"] <= 1.0
    assert result["parallelism"] == {
        "unit": "processes",
        "count": min(2, os.cpu_count() or 1),
        "num_envs": 2,
    }
