"""Each motion type shows its signature, measured from the arrays (FK of the joint angles),
never from the labels: footfall patterns, flight phases, turning, sitting, the star's points.

A foot is in stance when its centre is within 1 cm of its resting height and it moves
slower than 0.1 m/s horizontally (the quality check's contact rule plus a speed test).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from quadmimic.assets.motions.gaits import GRAVITY
from quadmimic.assets.motions.generator import GENERATED_TYPES, generate_clip
from quadmimic.assets.robot.kinematics import forward_kinematics
from quadmimic.envs.motion_library import MotionLibrary

FR, FL, RR, RL = range(4)
DURATION = {"star": 10.0, "triangle": 10.0, "gallop": 6.0, "random_mixed": 10.0}


@pytest.fixture(scope="module")
def clips() -> dict[str, MotionLibrary]:
    """One clip per type (4 s unless DURATION says otherwise), seed 7."""
    return {
        kind: MotionLibrary(
            [generate_clip(kind, np.random.default_rng(7), duration=DURATION.get(kind, 4.0))]
        )
        for kind in GENERATED_TYPES
    }


def stance(lib: MotionLibrary) -> np.ndarray:
    feet = lib.feet
    speed = np.linalg.norm(np.gradient(feet[..., :2], 1.0 / lib.fps[0], axis=0), axis=-1)
    return (feet[..., 2] < lib.robot.foot_radius + 0.01) & (speed < 0.1)


def stepping(contact: np.ndarray) -> np.ndarray:
    """Frames with at least one foot in the air."""
    return ~contact.all(axis=1)


def touchdowns(contact: np.ndarray, leg: int) -> np.ndarray:
    c = contact[:, leg]
    return np.flatnonzero(c[1:] & ~c[:-1]) + 1


def runs(mask: np.ndarray) -> np.ndarray:
    return np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]]))).reshape(-1, 2)


DIAGONAL = ((FR, RL), (FL, RR))
LATERAL = ((FR, RR), (FL, RL))


def in_phase(c: np.ndarray, pairs) -> np.ndarray:
    """Frames where both legs of each pair are in the same phase (both down or both up)."""
    (a, b), (d, e) = pairs
    return (c[:, a] == c[:, b]) & (c[:, d] == c[:, e])


@pytest.mark.parametrize(
    ("gait", "together", "apart"), [("trot", DIAGONAL, LATERAL), ("pace", LATERAL, DIAGONAL)]
)
def test_trot_and_pace_move_their_pairs_together(clips, gait, together, apart):
    """Trot: diagonal pairs (FR+RL, FL+RR) in phase; pace: lateral pairs (FR+RR, FL+RL)."""
    c = stance(clips[gait])
    moving = stepping(c)
    assert moving.mean() > 0.5
    assert in_phase(c, together)[moving].mean() > 0.97
    assert in_phase(c, apart)[moving].mean() < 0.1


def test_step_is_a_four_beat_walk(clips):
    c = stance(clips["step"])
    moving = stepping(c)
    in_air = (~c).sum(axis=1)
    assert np.all(in_air[moving] == 1)  # one foot at a time
    # Footfalls cycle LH (RL), LF (FL), RH (RR), RF (FR).
    events = sorted((t, leg) for leg in range(4) for t in touchdowns(c, leg))
    order = [leg for _, leg in events]
    following = {RL: FL, FL: RR, RR: FR, FR: RL}
    assert len(order) >= 8
    assert all(following[a] == b for a, b in itertools.pairwise(order))


def test_gallop_has_four_distinct_touchdowns_per_stride_and_a_flight(clips):
    lib = clips["gallop"]
    c = stance(lib)
    late = round(0.5 * len(c))  # the first part is the trot it speeds up from
    hind = touchdowns(c, RL)
    hind = hind[hind > late]
    strides = 0
    for a, b in itertools.pairwise(hind):
        times = [a]
        for leg in (RR, FL, FR):
            td = touchdowns(c, leg)
            inside = td[(td >= a) & (td < b)]
            assert len(inside) == 1, "each leg lands once per stride"
            times.append(int(inside[0]))
        assert len(set(times)) == 4  # four beats
        assert times[1] < min(times[2:])  # hind pair first, then the fore pair
        strides += 1
    assert strides >= 4
    airborne = (lib.feet[late:, :, 2] > lib.robot.foot_radius + 0.01).all(axis=1)
    assert airborne.mean() > 0.03


def test_jump_flights_are_ballistic(clips):
    lib = clips["jump"]
    airborne = (lib.feet[..., 2] > lib.robot.foot_radius + 0.01).all(axis=1)
    flights = runs(airborne)
    assert len(flights) >= 1
    for a, b in flights:
        assert b - a >= 6
        t = np.arange(a, b) / lib.fps[0]
        acc = 2.0 * np.polyfit(t, lib.com[a:b, 2], 2)[0]
        assert abs(acc + GRAVITY) < 0.1 * GRAVITY
        # Horizontal CoM motion is uniform in flight (no forces).
        for axis in (0, 1):
            assert abs(np.polyfit(t, lib.com[a:b, axis], 2)[0]) < 1e-6
    rest = lib.com[0, 2]
    assert lib.com[:, 2].max() > rest + 0.05


def test_ten_second_jump_clips_jump_several_times():
    lib = MotionLibrary([generate_clip("jump", np.random.default_rng(1), duration=10.0)])
    airborne = (lib.feet[..., 2] > lib.robot.foot_radius + 0.01).all(axis=1)
    assert len(runs(airborne)) >= 3


def _hips(lib: MotionLibrary) -> np.ndarray:
    kin = forward_kinematics(lib.robot, lib.base_pos, lib.base_quat, lib.joint_pos)
    return kin.joint_pos_world[:, :, 1, :]  # thigh joints (N, 4, 3)


def test_sit_lowers_the_rear_with_front_feet_planted(clips):
    lib = clips["sit"]
    hips = _hips(lib)
    rear = hips[:, [RR, RL], 2].mean(axis=1)
    front = hips[:, [FR, FL], 2].mean(axis=1)
    deepest = int(np.argmin(rear))
    assert rear[0] - rear[deepest] > 0.07
    assert front[deepest] > front[0] - 0.01  # the front does not go down
    # Nose up: the trunk's x axis points up.
    assert lib.base_rot[deepest, 2, 0] > np.sin(0.25)
    front_feet = lib.feet[:, [FR, FL]]
    assert np.abs(front_feet - front_feet[0]).max() < 1e-6
    assert rear[-1] == pytest.approx(rear[0], abs=0.01)  # stands back up


def test_lie_lowers_the_whole_body(clips):
    lib = clips["lie"]
    hips = _hips(lib)
    low = int(np.argmin(lib.com[:, 2]))
    assert lib.com[0, 2] - lib.com[low, 2] > 0.05
    assert np.all(hips[0, :, 2] - hips[low, :, 2] > 0.05)
    assert np.abs(lib.feet - lib.feet[0]).max() < 1e-6


@pytest.mark.parametrize(
    ("kind", "sign"),
    [("turn_left", 1), ("turn_right", -1), ("turn_left_in_place", 1), ("turn_right_in_place", -1)],
)
def test_turns_have_the_right_yaw_rate_sign(clips, kind, sign):
    lib = clips[kind]
    rate = lib.base_ang_vel[:, 2]
    turning = np.abs(rate) > 0.05
    assert turning.mean() > 0.5
    assert np.all(np.sign(rate[turning]) == sign)
    heading = np.unwrap(np.arctan2(lib.base_rot[:, 1, 0], lib.base_rot[:, 0, 0]))
    assert sign * (heading[-1] - heading[0]) > 0.5


@pytest.mark.parametrize("kind", ["turn_left_in_place", "turn_right_in_place"])
def test_in_place_turns_keep_the_com_within_3_cm(clips, kind):
    com = clips[kind].com[:, :2]
    assert np.linalg.norm(com - com[0], axis=1).max() < 0.03
    assert np.linalg.norm(clips["turn_left"].com[-1, :2] - clips["turn_left"].com[0, :2]) > 0.3


def _hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (Andrew's monotone chain), counter-clockwise."""
    pts = sorted(map(tuple, points))

    def turn(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half(seq):
        out: list[tuple] = []
        for p in seq:
            while len(out) >= 2 and turn(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out[:-1]

    return np.array(half(pts) + half(pts[::-1]))


def corners(path: np.ndarray, merge: float) -> np.ndarray:
    """The path's convex-hull vertices, merging those closer than ``merge`` (one corner)."""
    groups: list[list[np.ndarray]] = []
    for p in _hull(path[::2]):
        if groups and np.linalg.norm(p - groups[-1][-1]) < merge:
            groups[-1].append(p)
        else:
            groups.append([p])
    if len(groups) > 1 and np.linalg.norm(groups[0][0] - groups[-1][-1]) < merge:
        groups[0] = groups.pop() + groups[0]
    return np.array([np.mean(g, axis=0) for g in groups])


def test_star_trace_draws_five_points(clips):
    com = clips["star"].com[:, :2]
    tips = corners(com, merge=0.1)
    assert len(tips) == 5
    # A regular pentagon of tips: equal distances from their centre, 72 degrees apart.
    centre = tips.mean(axis=0)
    radius = np.linalg.norm(tips - centre, axis=1)
    assert radius.std() < 0.1 * radius.mean()
    angles = np.sort(np.arctan2(*(tips - centre).T[::-1]))
    np.testing.assert_allclose(np.diff(angles), 2 * np.pi / 5, atol=0.2)
    # Four corners of 144 degrees each.
    rot = clips["star"].base_rot
    heading = np.unwrap(np.arctan2(rot[:, 1, 0], rot[:, 0, 0]))
    assert heading[-1] - heading[0] == pytest.approx(4 * 0.8 * np.pi, abs=1e-6)


def test_triangle_trace_draws_three_corners(clips):
    tips = corners(clips["triangle"].com[:, :2], merge=0.15)
    assert len(tips) == 3
    sides = np.linalg.norm(tips - np.roll(tips, 1, axis=0), axis=1)
    assert sides.std() < 0.1 * sides.mean()


def test_stand_keeps_every_foot_planted(clips):
    lib = clips["stand"]
    assert np.abs(lib.feet - lib.feet[0]).max() < 1e-6
    assert np.ptp(lib.com[:, 2]) > 0.005  # but the body moves


def test_random_mixed_changes_speed_and_gait(clips):
    lib = clips["random_mixed"]
    c = stance(lib)
    speed = np.linalg.norm(lib.base_lin_vel[:, :2], axis=1)
    assert np.ptp(speed) > 0.3
    moving = stepping(c)
    diagonal = (c[:, FR] == c[:, RL]) & (c[:, FL] == c[:, RR])
    # More than one footfall pattern: not everything that steps is a trot.
    assert moving.mean() > 0.3 and diagonal[moving].mean() < 0.97
