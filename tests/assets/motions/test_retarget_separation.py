"""Planted feet and feet passing each other: stance locks apart, a swing foot over the other."""

from __future__ import annotations

import numpy as np

from quadmimic.assets.motions.retarget_contacts import run_labels
from quadmimic.assets.motions.retarget_separation import separate_feet, separate_locks
from quadmimic.assets.motions.retarget_settle import held_frames

FRAMES, FPS = 40, 60.0
HEADING = np.tile([1.0, 0.0], (FRAMES, 1))  # +x: left is +y


def _standing_locks() -> np.ndarray:
    """(T, 4, 2) locks of an A1 standing square: fore feet at x = +0.19, hind at -0.19."""
    locks = np.zeros((FRAMES, 4, 2))
    locks[..., 0] = [0.19, 0.19, -0.19, -0.19]
    locks[..., 1] = [-0.13, 0.13, -0.13, 0.13]
    return locks


def test_hind_feet_planted_side_by_side_have_their_locks_moved_apart():
    """The turning dog's hind paws both down 1.8 cm apart (they overlapped, 22 mm deep):
    each lock moves half of what the 6 cm gap lacks, sideways, over its whole run; the fore
    feet, far from everything, keep theirs."""
    contacts = np.ones((FRAMES, 4), dtype=bool)
    contacts[:10, 3] = False  # RL lands at frame 10, beside the planted RR
    locks = _standing_locks()
    locks[:, 2] = [-0.19, -0.009]
    locks[:, 3] = [-0.19, 0.009]
    labels = run_labels(contacts)
    out, moved = separate_locks(locks, labels, HEADING, gap=0.06, window=6)
    assert (out[contacts[:, 3], 3, 1] - out[contacts[:, 3], 2, 1]).min() >= 0.06 - 1e-12
    np.testing.assert_allclose(out[:, 2, 1], -0.03)  # half of the 4.2 cm each
    np.testing.assert_allclose(out[contacts[:, 3], 3, 1], 0.03)
    np.testing.assert_array_equal(out[:, :2], locks[:, :2])
    np.testing.assert_array_equal(out[..., 0], locks[..., 0])  # sideways only
    assert moved[:, 2].all() and moved[contacts[:, 3], 3].all() and not moved[:, :2].any()
    same, none = separate_locks(locks, labels, HEADING, gap=-1.0, window=6)
    assert same is locks and not none.any()  # importer version 4: locks stay


def test_a_hind_paw_landing_where_the_fore_paw_just_lifted_moves_both_locks_fore_and_aft():
    """FR lifts at frame 15, RR lands at frame 18 2 cm behind that spot: within the window,
    so the front lock moves forward and the rear one back; the same landing 20 frames later
    (the fore foot long gone) is left alone."""
    contacts = np.ones((FRAMES, 4), dtype=bool)
    contacts[15:, 0] = False
    contacts[:18, 2] = False
    locks = _standing_locks()
    locks[:, 2] = [0.17, -0.13]
    labels = run_labels(contacts)
    out, moved = separate_locks(locks, labels, HEADING, gap=0.06, window=6)
    front, rear = out[0, 0], out[-1, 2]
    assert front[0] - rear[0] >= 0.06 - 1e-12 and front[1] == rear[1] == -0.13
    np.testing.assert_allclose([front[0], rear[0]], [0.21, 0.15])
    assert moved[:15, 0].all() and moved[18:, 2].all()
    later = contacts.copy()
    later[:38, 2] = False
    kept, none = separate_locks(locks, run_labels(later), HEADING, gap=0.06, window=6)
    np.testing.assert_array_equal(kept, locks)
    assert not none.any()


def test_a_swing_foot_passing_the_other_foot_of_its_side_goes_over_it():
    """FR leaves its spot inward as RR swings in outward across its path, both low, at one
    fore-aft place, where the sideways rule cannot part them (dog_turn00 at frame 650, 24.9
    mm deep): FR, which lands later, rises so the foot centres stay 4.5 cm apart once its
    lift-off has faded in; contact frames and the other legs keep their targets. Without
    the lift they come within 1.6 cm."""
    frames = 20
    pos = np.zeros((frames, 3))
    side = np.tile([0.0, 1.0, 0.0], (frames, 1))
    raw = np.zeros((frames, 4, 3))
    raw[..., 0] = [0.0, 0.19, -0.19, -0.19]
    raw[..., 1] = [-0.16, 0.13, -0.13, 0.13]
    raw[..., 2] = 0.02
    contacts = np.ones((frames, 4), dtype=bool)
    contacts[6:, 0] = False  # FR lifts at frame 6 ...
    contacts[:11, 2] = False  # ... RR lands at frame 11
    lifted = np.maximum(np.arange(frames) - 5, 0)
    raw[:, 0, :2] = np.stack([-0.005 * lifted, -0.16 + 0.008 * lifted], axis=1)
    raw[:, 2, 1] = -0.135 + 0.012 * np.maximum(11 - np.arange(frames), 0)
    raw[:, 2, 0] = -0.025
    raw[6:, 0, 2] = raw[:11, 2, 2] = 0.032  # the swing clearance
    out, shift = separate_feet(raw, contacts, pos, side, FPS, 0.06, 0.06, foot_gap=0.045)
    before, _ = separate_feet(raw, contacts, pos, side, FPS, 0.06, 0.06, foot_gap=-1.0)
    gap, gap_before = (np.linalg.norm(x[:, 0] - x[:, 2], axis=-1) for x in (out, before))
    assert gap_before[8] < 0.02  # the paws pass here
    assert gap[8:].min() >= 0.045 - 1e-9 and (gap >= gap_before - 1e-9).all()
    assert (out[8:11, 0, 2] > out[8:11, 2, 2] + 0.03).all()  # the fore foot goes over
    np.testing.assert_array_equal(out[contacts], raw[contacts])
    np.testing.assert_array_equal(out[:, [1, 3]], raw[:, [1, 3]])
    assert shift[8, 0] > 0.04 and np.abs(np.diff(out[:, 0, 2])).max() < 0.025


def test_a_fore_foot_stepping_in_place_stays_in_the_held_run_with_three_feet():
    """A dog standing 1 s that steps in place with FR for 0.15 s: four feet down splits the
    stand in two held runs without the step; three feet keeps it one run (on three legs the
    servos let the trunk tip and sink, which the settle then sees)."""
    frames = 60
    hips = np.zeros((frames, 4, 3))
    contacts = np.ones((frames, 4), dtype=bool)
    contacts[25:34, 0] = False
    four = held_frames(hips, contacts, FPS, 0.1)
    three = held_frames(hips, contacts, FPS, 0.1, min_feet=3)
    assert not four[25:34].any() and four[:25].all() and four[34:].all()
    assert three.all()
    contacts[25:34, 1] = False  # two feet up: not a held pose
    assert not held_frames(hips, contacts, FPS, 0.1, min_feet=3)[25:34].any()
