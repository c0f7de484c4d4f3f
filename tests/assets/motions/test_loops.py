"""Looping a source cycle: offsets, exact joins, no velocity step at a join."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from quadmimic.assets.motions.clip import ClipFormatError
from quadmimic.assets.motions.importers import import_motion
from quadmimic.assets.motions.loops import LoopSpec, cycles_for, loop_keypoints
from quadmimic.assets.motions.quality import check_clip
from quadmimic.assets.motions.retarget import Keypoints

FPS = 60.0
HIP_X = np.array([0.2, 0.2, -0.2, -0.2])
HIP_Y = np.array([-0.05, 0.05, -0.05, 0.05])


def _cycle(frames: int = 37, speed: float = 0.6, turn: float = 0.0, open_by: float = 0.0):
    """One trot-like cycle: hips moving at ``speed`` (and turning ``turn`` rad over it), feet
    swinging on a sine; ``open_by`` (m) raises the toes of the last frames linearly so the
    cycle does not close (a real clip's residual)."""
    t = np.arange(frames) / FPS
    period = t[-1]
    yaw = turn * t / period
    hips = np.zeros((frames, 4, 3))
    centre = np.stack([speed * t, np.zeros(frames)], axis=1)
    for leg in range(4):
        hips[:, leg, 0] = centre[:, 0] + np.cos(yaw) * HIP_X[leg] - np.sin(yaw) * HIP_Y[leg]
        hips[:, leg, 1] = centre[:, 1] + np.sin(yaw) * HIP_X[leg] + np.cos(yaw) * HIP_Y[leg]
    hips[..., 2] = 0.3
    toes = hips.copy()
    phase = 2 * np.pi * t / period + np.array([0.0, np.pi, np.pi, 0.0])[:, None]
    toes[..., 0] += 0.05 * np.sin(phase.T)
    toes[..., 2] = 0.02 + 0.03 * np.maximum(np.sin(phase.T), 0.0) + open_by * (t / period)[:, None]
    return Keypoints(hips, toes, FPS)


def test_cycles_repeat_with_the_position_offset_and_join_exactly():
    cycle = _cycle()
    looped, info = loop_keypoints(cycle, LoopSpec("wrap", offset_position=True), 4)
    assert len(looped.hips) == 4 * 36 + 1 and info["cycles"] == 4
    shift = cycle.hips[-1, :, :2].mean(0) - cycle.hips[0, :, :2].mean(0)
    np.testing.assert_allclose(info["cycle_offset"]["xy"], shift)
    for k in range(4):  # cycle k is the source moved by k offsets
        part = looped.hips[36 * k : 36 * k + 37]
        np.testing.assert_allclose(part[..., :2], cycle.hips[..., :2] + k * shift, atol=1e-12)
    assert info["seam_residual_m"] < 1e-9  # this synthetic cycle closes exactly
    # Without the offset every cycle starts where the first one did.
    still, _ = loop_keypoints(cycle, LoopSpec("wrap"), 3)
    np.testing.assert_allclose(still.hips[72], cycle.hips[0], atol=1e-12)


def test_the_rotation_offset_turns_each_cycle_by_the_source_turn():
    cycle = _cycle(turn=0.5)
    looped, info = loop_keypoints(cycle, LoopSpec("wrap", True, True), 5)
    assert info["cycle_offset"]["heading"] == pytest.approx(0.5, abs=1e-9)
    forward = looped.hips[:, :2, :2].mean(1) - looped.hips[:, 2:, :2].mean(1)
    heading = np.unwrap(np.arctan2(forward[:, 1], forward[:, 0]))
    np.testing.assert_allclose(heading[::36], 0.5 * np.arange(6), atol=1e-9)
    # The trunk turns at one rate throughout (within 1 %: the velocity closure bends this
    # straight-moving synthetic path a little): no kink in heading at a join.
    np.testing.assert_allclose(np.diff(heading), 0.5 / 36, rtol=0.01)
    # Rotation off: heading back to 0 at each join (the turn is not carried).
    flat, _ = loop_keypoints(cycle, LoopSpec("wrap", True, False), 2)
    forward = flat.hips[36, :2, :2].mean(0) - flat.hips[36, 2:, :2].mean(0)
    assert abs(math.atan2(forward[1], forward[0])) < 1e-9


def _velocity_steps(points: np.ndarray, joins: list[int]) -> tuple[float, float]:
    """Largest change of per-frame velocity (m/frame) at the joins and within the cycles."""
    dv = np.abs(np.diff(points, n=2, axis=0)).max(axis=(1, 2))  # dv[i]: at frame i + 1
    at = max(dv[j - 2 : j + 1].max() for j in joins)
    inside = np.ones(len(dv), dtype=bool)
    for j in joins:
        inside[j - 3 : j + 2] = False
    return float(at), float(dv[inside].max())


def test_a_cycle_that_does_not_close_is_closed_without_a_velocity_step():
    cycle = _cycle(open_by=0.04)  # toes end 4 cm above where the next cycle starts them
    looped, info = loop_keypoints(cycle, LoopSpec("wrap", offset_position=True), 4)
    assert info["seam_residual_m"] == pytest.approx(0.04, abs=1e-9)
    joins = [36, 72, 108]
    at, inside = _velocity_steps(looped.toes, joins)
    assert at <= inside
    # The same cycles simply concatenated step by the full 4 cm at every join.
    shift = np.concatenate([info["cycle_offset"]["xy"], [0.0]])
    naive = np.concatenate([cycle.toes] + [cycle.toes[1:] + k * shift for k in (1, 2, 3)])
    naive_at, naive_inside = _velocity_steps(naive, joins)
    assert naive_at > 0.04 > 5 * naive_inside


def test_a_clamped_clip_is_not_looped_and_cycles_cover_a_duration():
    cycle = _cycle()
    with pytest.raises(ClipFormatError, match="does not loop"):
        loop_keypoints(cycle, LoopSpec("clamp"), 2)
    with pytest.raises(ClipFormatError, match="cycles must be in"):
        loop_keypoints(cycle, LoopSpec("wrap"), 0)
    assert cycles_for(cycle, 10.0) == math.ceil(10.0 / (36 / FPS))
    assert cycles_for(cycle, 0.6) == 1  # 36 frames are exactly 0.6 s


def _join_velocity_steps(clip) -> dict[str, tuple[float, float]]:
    loop = clip.info["loop"]
    period = loop["cycle_seconds"] * clip.fps
    joins = [round(k * period) for k in range(1, loop["cycles"])]
    joins = [j for j in joins if 3 <= j < clip.num_frames - 3]
    out = {}
    for key, values in (("root", clip.root_pos), ("joints", clip.joint_pos)):
        dv = np.abs(np.diff(values, n=2, axis=0)).max(axis=1) * clip.fps
        at = max(dv[j - 2 : j + 1].max() for j in joins)
        inside = np.ones(len(dv), dtype=bool)
        for j in joins:
            inside[j - 3 : j + 2] = False
        out[key] = (float(at), float(dv[inside].max()))
    return out


@pytest.mark.parametrize("name", ["dog_pace", "dog_trot", "dog_spin", "hopturn"])
def test_laikago_cycles_loop_to_ten_seconds_seamlessly(shared_motions, name):
    """Root and joint velocity change across a join no more than within a cycle (measured:
    pace root 0.024 vs 0.079 m/s per frame, joints 3.2 vs 16.3 rad/s per frame)."""
    path = shared_motions / "laikago_clips" / f"{name}.txt"
    clip = import_motion(path, duration=10.0)
    assert clip.duration == pytest.approx(10.0) and check_clip(clip).passed
    data = json.loads(path.read_text())
    loop = clip.info["loop"]
    assert loop["offset_position"] is data["EnableCycleOffsetPosition"]
    assert loop["offset_rotation"] is data["EnableCycleOffsetRotation"]
    assert loop["cycles"] == math.ceil(10.0 / ((len(data["Frames"]) - 1) * data["FrameDuration"]))
    for key, (at, inside) in _join_velocity_steps(clip).items():
        assert at <= inside, (key, at, inside)
    if name in ("dog_pace", "dog_trot"):  # carried forward: about 1 m/s for 10 s
        assert clip.root_pos[-1, 0] - clip.root_pos[0, 0] > 5.0
