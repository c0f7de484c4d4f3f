from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
import pytest

from quadmimic.assets.motions import real
from quadmimic.assets.motions.builtin import trot_clip
from quadmimic.assets.motions.clip import ClipFormatError, load_clip
from quadmimic.assets.motions.importers import (
    import_motion,
    laikago_config,
    read_dog_keypoints,
    read_motion_imitation,
    read_trim_points,
)
from quadmimic.assets.motions.quality import check_clip, quality_table
from quadmimic.assets.motions.retarget import (
    Keypoints,
    RetargetConfig,
    gaussian_lowpass,
    retarget_keypoints,
)
from quadmimic.assets.motions.retarget_ik import bounded_leg_ik
from quadmimic.assets.robot.a1 import JOINT_LOWER, JOINT_UPPER
from quadmimic.assets.robot.kinematics import forward_kinematics
from quadmimic.assets.robot.model import load_robot

DOG = ("dog_pace", "dog_trot", "dog_walk00", "dog_walk03", "dog_run00", "dog_turn00")
LAIKAGO = ("dog_pace", "dog_trot", "dog_spin", "hopturn")
SOURCES = [("dog-keypoints", name) for name in DOG] + [
    ("motion-imitation", name) for name in LAIKAGO
]
SLOW = pytest.mark.slow


def _path(shared: Path, fmt: str, name: str) -> Path:
    if fmt == "dog-keypoints":
        return shared / "dog_keypoints" / f"{name}_joint_pos.txt"
    return shared / "laikago_clips" / f"{name}.txt"


# One file of each format runs by default (the real build of tests/conftest.py's
# ``real_home`` imports all 15 real files, these among them, with the dataset's settings);
# the other eight with the importer's defaults are nightly: about 6 s each.
QUICK = {("dog-keypoints", "dog_walk00"), ("motion-imitation", "hopturn")}
SOURCE_PARAMS = [
    pytest.param(fmt, name, id=f"{fmt}/{name}", marks=() if (fmt, name) in QUICK else [SLOW])
    for fmt, name in SOURCES
]


def _in_real_build(fmt: str, name: str) -> bool:
    """Whether the ``real`` dataset imports this file exactly as the importer's defaults do
    (a whole dog session of its own name and no declared type: not looped, not trimmed)."""
    whole = [s.name for s in real.SOURCES if s.motion_type == "imported" and not s.loop]
    defaults = [s.name for s in real.SOURCES if s.trim is None and s.fmt == "dog-keypoints"]
    return fmt == "dog-keypoints" and name in whole and name in defaults


@functools.cache
def _imported(shared: Path, fmt: str, name: str):
    """The shared file imported with the importer's defaults, once per test process."""
    robot = "laikago" if fmt == "motion-imitation" else None
    return import_motion(_path(shared, fmt, name), fmt, robot=robot)


def _clip(request, shared: Path, fmt: str, name: str):
    """The default import of a shared file: the session's ``real`` build's clip where that
    build made the same import (its 15 imports run once per session anyway), else imported."""
    if not _in_real_build(fmt, name):
        return _imported(shared, fmt, name)
    home = request.getfixturevalue("real_home")
    return load_clip(home / "motions" / real.REAL_DATASET / f"{name}.npz")


@pytest.mark.parametrize(("fmt", "name"), SOURCE_PARAMS)
def test_every_shared_clip_imports_and_passes_the_quality_checks(
    request, shared_motions, fmt, name
):
    clip = _clip(request, shared_motions, fmt, name)
    result = check_clip(clip)
    # Every clip passes, dog_turn00 too since importer 5 (its feet met in 7 frames of the
    # turn before: both planted, or a fore foot leaving where a hind one lands).
    assert result.passed, quality_table([result])
    assert not result.kinematic_failures and result.sag_clearance >= 0
    assert clip.name == name and clip.motion_type == "imported" and clip.fps == 60.0
    assert clip.info["source_format"] == fmt
    # Canonical start: at the origin, heading +x.
    np.testing.assert_allclose(clip.root_pos[0, :2], 0.0, atol=0.02)
    heading = forward_kinematics(
        load_robot(), clip.root_pos[:1], clip.root_quat[:1], clip.joint_pos[:1]
    ).base_rot[0, :2, 0]
    assert heading[0] > 0.95 * np.linalg.norm(heading)


def test_clip_lengths_follow_the_source(request, shared_motions):
    # The dog captures are 60 Hz already; hopturn is 24 Hz and is resampled to 60 Hz.
    rows = (shared_motions / "dog_keypoints" / "dog_walk00_joint_pos.txt").read_text()
    walk = _clip(request, shared_motions, "dog-keypoints", "dog_walk00")
    assert walk.num_frames == len(rows.splitlines())
    frames = len(
        json.loads((shared_motions / "laikago_clips" / "hopturn.txt").read_text())["Frames"]
    )
    hopturn = _imported(shared_motions, "motion-imitation", "hopturn")
    assert hopturn.num_frames == (frames - 1) * 60 // 24 + 1


def test_trim_points_are_read_and_a_trim_outside_the_file_is_refused(shared_motions):
    walk = shared_motions / "dog_keypoints" / "dog_walk00_joint_pos.txt"
    turn = shared_motions / "dog_keypoints" / "dog_turn00_joint_pos.txt"
    assert read_trim_points(walk) == (90, None)
    assert read_trim_points(turn) == (326, 747)
    assert read_trim_points(shared_motions / "dog_keypoints" / "dog_pace_joint_pos.txt") == (
        0,
        None,
    )
    assert import_motion(walk, "dog-keypoints", trim=(100, 130)).num_frames == 30
    with pytest.raises(ClipFormatError, match="outside its 593 frames"):
        import_motion(walk, "dog-keypoints", trim=(500, 900))


# Nightly: the import is ~17 s; by default the real build's five trimmed sessions (trim
# "auto", their source frames and their quality checked in test_real.py) cover the trim.
@SLOW
def test_the_trimmed_turn_passes_too(shared_motions):
    turn = shared_motions / "dog_keypoints" / "dog_turn00_joint_pos.txt"
    clip = import_motion(turn, "dog-keypoints", trim="auto")
    assert clip.num_frames == 747 - 326 and clip.info["source_frames"] == [326, 747]
    quality = check_clip(clip)  # the turn's crossed fore legs are inside the trim
    assert quality.passed and quality.sag_clearance >= 0, quality.failures


@pytest.mark.parametrize(
    ("fmt", "name"), [("dog-keypoints", "dog_walk03"), ("motion-imitation", "dog_spin")]
)
def test_ik_follows_its_targets_and_the_root_follows_the_hips(shared_motions, fmt, name):
    """Where reachable the pose meets the foot targets; the trunk sits on the source hips.

    Tolerances: feet within 1 mm of their IK targets at the median frame and 5 mm at the
    95th percentile (the rest are targets outside the A1's bounded workspace); the trunk
    origin on the scaled hip centroid within 1 mm at the median frame, 8 cm at worst (the
    whole-body IK shifts the trunk where a stance foot would be out of reach).
    """
    path = _path(shared_motions, fmt, name)
    if fmt == "dog-keypoints":
        keypoints, config = read_dog_keypoints(path), None
    else:
        keypoints, config = read_motion_imitation(path)[0], laikago_config()
    result = retarget_keypoints(keypoints, name, config=config)
    clip = result.clip
    kin = forward_kinematics(load_robot(), clip.root_pos, clip.root_quat, clip.joint_pos)
    miss = np.linalg.norm(kin.feet - result.foot_targets, axis=-1)
    assert np.median(miss) < 1e-3 and np.percentile(miss, 95) < 5e-3
    root = np.linalg.norm(clip.root_pos[:, :2] - result.hips.mean(axis=1)[:, :2], axis=-1)
    assert np.median(root) < 1e-3 and root.max() < 0.08
    # Stance feet sit on the ground and do not move.
    stance = result.contacts[1:] & result.contacts[:-1]
    step = np.linalg.norm(np.diff(kin.feet[..., :2], axis=0), axis=-1)
    assert stance.mean() > 0.4 and step[stance].max() * clip.fps < 0.1


def test_dog_keypoint_legs_land_on_their_own_sides(shared_motions):
    keypoints = read_dog_keypoints(shared_motions / "dog_keypoints" / "dog_trot_joint_pos.txt")
    result = retarget_keypoints(keypoints, "dog_trot")
    # Canonical frame: heading +x, so the right legs (FR, RR) have the smaller y.
    assert (result.hips[:, 0, 1] < result.hips[:, 1, 1]).all()
    assert (result.hips[:, 2, 1] < result.hips[:, 3, 1]).all()
    assert (result.hips[:, :2, 0] > result.hips[:, 2:, 0]).all()  # front ahead of rear


def test_round_trip_of_an_a1_trot_reproduces_it():
    """A1 hips and feet of a planted-feet trot, fed back as keypoints (scale 1, no lateral
    offset): root within 1 mm, joints within 0.01 rad, feet within 2 mm."""
    robot = load_robot()
    source = trot_clip(speed=0.5, duration=2.0)
    kin = forward_kinematics(robot, source.root_pos, source.root_quat, source.joint_pos)
    keypoints = Keypoints(hips=kin.joint_pos_world[:, :, 0], toes=kin.feet, fps=source.fps)
    config = RetargetConfig(scale=1.0, lateral_offset=0.0, cutoff_hz=20.0)
    clip = retarget_keypoints(keypoints, "round_trip", config=config).clip
    np.testing.assert_allclose(clip.root_pos, source.root_pos, atol=1e-3)
    np.testing.assert_allclose(clip.joint_pos, source.joint_pos, atol=0.01)
    again = forward_kinematics(robot, clip.root_pos, clip.root_quat, clip.joint_pos)
    assert np.abs(again.feet - kin.feet).max() < 2e-3


def _sitting_keypoints(frames: int = 150, fps: float = 60.0) -> Keypoints:
    """A dog-like sit: rear hips sink from 0.30 m to 0.03 m, rear paws slide forward."""
    t = np.clip(np.arange(frames) / fps, 0.0, 1.0)
    s = t * t * (3.0 - 2.0 * t)
    x = np.array([0.183, 0.183, -0.183, -0.183])
    y = np.array([-0.047, 0.047, -0.047, 0.047])
    hips = np.zeros((frames, 4, 3))
    hips[..., 0], hips[..., 1] = x, y
    hips[:, :2, 2] = 0.30
    hips[:, 2:, 2] = (0.30 - 0.27 * s)[:, None]
    toes = hips.copy()
    toes[..., 2] = 0.02
    toes[:, 2:, 0] += (0.12 * s)[:, None]
    return Keypoints(hips, toes, fps)


@pytest.mark.parametrize("motion_type", ["sit", "imported"])
def test_sitting_keeps_knees_and_trunk_above_the_ground(motion_type):
    result = retarget_keypoints(_sitting_keypoints(), "sit", motion_type, RetargetConfig(scale=1))
    clip = result.clip
    quality = check_clip(clip)
    assert not quality.kinematic_failures, quality.failures
    kin = forward_kinematics(load_robot(), clip.root_pos, clip.root_quat, clip.joint_pos)
    assert kin.joint_pos_world[:, :, 2, 2].min() > 0.015  # knees
    rear_hips = kin.joint_pos_world[-1, 2:, 0, 2]
    front_hips = kin.joint_pos_world[-1, :2, 0, 2]
    # Still a sit: the rear is well below the front (nose up), but not on the ground. An
    # imported clip of no declared type is kept clear of the floor under sag, which lifts a
    # sitting rear (to about level); only a clip declared `sit` keeps its nose-up posture.
    assert (rear_hips > 0.15).all()
    if motion_type == "sit":
        assert (front_hips - rear_hips > 0.05).all()


def test_gaussian_lowpass_keeps_trends_and_cuts_at_its_cutoff():
    fps, cutoff = 60.0, 8.0
    t = np.arange(600) / fps
    line = 0.3 + 2.0 * t
    np.testing.assert_allclose(gaussian_lowpass(line, fps, cutoff), line, atol=1e-9)
    wave = np.sin(2 * np.pi * cutoff * t)
    gain = np.abs(gaussian_lowpass(wave, fps, cutoff)[100:-100]).max()
    assert gain == pytest.approx(2**-0.5, abs=0.02)
    slow = np.sin(2 * np.pi * 1.0 * t)
    assert np.abs(gaussian_lowpass(slow, fps, cutoff) - slow).max() < 0.02


def test_bounded_leg_ik_is_exact_when_reachable_and_bounded_always():
    robot = load_robot()
    rng = np.random.default_rng(0)
    joints = rng.uniform(JOINT_LOWER, JOINT_UPPER, size=(200, 12))
    identity = np.tile([1.0, 0.0, 0.0, 0.0], (200, 1))
    feet = forward_kinematics(robot, np.zeros((200, 3)), identity, joints).feet
    np.testing.assert_allclose(bounded_leg_ik(robot, feet), joints, atol=1e-6)
    far = feet * 3.0  # mostly out of reach
    solved = bounded_leg_ik(robot, far)
    assert (solved >= JOINT_LOWER - 1e-12).all() and (solved <= JOINT_UPPER + 1e-12).all()
    start = bounded_leg_ik(robot, far, iterations=0)  # the joint-by-joint clamped start

    def cost(q):  # the swing weighting: z counts five times
        foot = forward_kinematics(robot, np.zeros((200, 3)), identity, q).feet
        return np.sum((np.array([1.0, 1.0, 5.0]) * (foot - far)) ** 2, axis=-1)

    # The refinement only ever improves on its start.
    assert (cost(solved) <= cost(start) + 1e-12).all() and cost(solved).mean() < cost(start).mean()


def test_config_and_keypoints_are_validated():
    with pytest.raises(ValueError, match="scale"):
        RetargetConfig(scale=0.0)
    with pytest.raises(ValueError, match="must be a number"):
        RetargetConfig(cutoff_hz="fast")
    with pytest.raises(ValueError, match="settle_feet must be 3 or 4"):
        RetargetConfig(settle_feet=2)
    with pytest.raises(ValueError, match=r"expected \(T, 4, 3\)"):
        Keypoints(np.zeros((5, 3, 3)), np.zeros((5, 3, 3)), 60.0)
    with pytest.raises(ValueError, match="non-finite"):
        Keypoints(np.full((5, 4, 3), np.nan), np.zeros((5, 4, 3)), 60.0)


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _dog_line(values: int = 81, value: str = "0.1") -> str:
    return ",\t".join([value] * values)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (f"{_dog_line()}\n{_dog_line(80)}\n", "line 2 has 80 values, expected 81"),
        (f"{_dog_line()}\n{_dog_line(81, 'abc')}\n", "line 2: not a number"),
        (f"{_dog_line()}\n{_dog_line(81, 'nan')}\n", "line 2 has a non-finite value"),
        (f"{_dog_line()}\n", "needs at least 2 frames"),
        ('{"Frames": []}', "looks like JSON"),
    ],
)
def test_malformed_dog_keypoints_name_the_file_and_the_problem(tmp_path, text, message):
    path = _write(tmp_path, "bad.txt", text)
    with pytest.raises(ClipFormatError, match=message) as info:
        import_motion(path, "dog-keypoints")
    assert str(path) in str(info.value)


_FRAME = [0.0, 0.0, 0.44, 0.5, 0.5, 0.5, 0.5] + [0.0, 0.3, -0.9] * 4


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (_dog_line(), "not a motion-imitation JSON file"),
        (json.dumps({"FrameDuration": 0.0167}), "missing key 'Frames'"),
        (json.dumps({"Frames": [_FRAME, _FRAME]}), "missing key 'FrameDuration'"),
        (
            json.dumps({"FrameDuration": -1, "Frames": [_FRAME, _FRAME]}),
            r"'FrameDuration' must be in \[0.001, 1\] s",
        ),
        (
            json.dumps({"FrameDuration": 0.02, "Frames": [_FRAME, _FRAME[:18]]}),
            "frame 1 has 18 values, expected 19",
        ),
        (
            json.dumps({"FrameDuration": 0.02, "Frames": [_FRAME, [*_FRAME[:18], "x"]]}),
            "frame 1 has a value that is not a number",
        ),
        (json.dumps({"FrameDuration": 0.02, "Frames": [_FRAME]}), "at least 2 frames"),
        (json.dumps([1, 2]), "expected a JSON object"),
    ],
)
def test_malformed_motion_imitation_files_name_the_file_and_the_problem(tmp_path, data, message):
    path = _write(tmp_path, "bad.json", data)
    with pytest.raises(ClipFormatError, match=message) as info:
        import_motion(path, "motion-imitation", robot="laikago")
    assert str(path) in str(info.value)


def test_unknown_format_robot_type_and_missing_file(tmp_path):
    path = _write(tmp_path, "clip.txt", _dog_line())
    with pytest.raises(ClipFormatError, match="unknown format 'bvh'") as info:
        import_motion(path, "bvh")
    assert str(path) in str(info.value)
    with pytest.raises(ValueError, match="unknown robot 'a1'"):
        import_motion(path, "motion-imitation", robot="a1")
    with pytest.raises(ValueError, match="unknown motion type"):
        import_motion(path, "dog-keypoints", motion_type="dance")
    with pytest.raises(ClipFormatError, match="no such file"):
        import_motion(tmp_path / "missing.txt", "dog-keypoints")


def test_a_tiny_valid_laikago_file_imports(tmp_path):
    frames = [list(_FRAME) for _ in range(30)]
    for i, frame in enumerate(frames):
        frame[0] = 0.01 * i  # walk forward without moving the feet: they slide
    path = _write(tmp_path, "tiny.json", json.dumps({"FrameDuration": 1 / 30, "Frames": frames}))
    clip = import_motion(path, "motion-imitation", robot="laikago", motion_type="stand")
    assert clip.motion_type == "stand" and clip.name == "tiny"
    assert clip.num_frames == 59 and clip.info["source_robot"] == "laikago"
