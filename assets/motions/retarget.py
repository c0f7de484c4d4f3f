"""Keypoint retargeting onto the A1: hips and toes of a source animal or robot -> a clip.

The algorithm follows Peng et al. 2020, which the paper uses (Sec. III-A): corresponding hip
and toe keypoints, scaled by 0.825, drive an inverse-kinematics fit of the A1; then the
artifacts the paper names are removed (ground penetration, foot skating, jitter), with
sitting handled. Frames and conventions:

- Input keypoints are world positions, **z-up**, metres at the source's size, legs in the
  A1 order FR, FL, RR, RL; ``hips`` are rigid on the source's trunk (shoulder / hip joints).
- The output follows :mod:`quadmimic.assets.motions.clip`: the root is the A1 trunk frame (its
  origin is the centroid of the four hip joints); feet are foot-sphere centres, so a foot on
  the ground has its centre at ``robot.foot_radius`` (0.02 m).
- The clip starts at the origin facing +x: the first hip centroid is moved to x = y = 0 and
  the first heading turned to yaw 0 (``info["source_transform"]``).

Pipeline (all frames at once; loops only over legs, contact runs and solver iterations):

1. resample to ``fps`` (linear), scale about the world origin, zero-phase low-pass (a
   Gaussian whose -3 dB point is ``cutoff_hz`` = 8 Hz: above a run's 3 Hz stride and its
   first harmonics, below capture jitter);
2. trunk: x axis from the rear to the front hip midpoints (heading and pitch), y axis from
   the right to the left hips (roll), origin at the hip centroid;
3. sitting: the A1's front and rear hip pairs are kept above a floor (a smooth max; the
   trunk pivots about the other pair). A sitting dog has its rear hips ~3 cm up, where the
   A1's folded rear legs would bury knees and trunk. The floor is ``sit_min_hip_height``
   (0.12 m) for motion types ``sit`` / ``lie`` and ``min_hip_height`` (0.16 m) otherwise;
   then any knee (calf joint) below ``knee_clearance`` raises its pair's floor by the
   deficit around that frame and the fit runs again. With the paper's calf bound (-2.1 rad,
   a fold of at least 60 deg) an A1 with a knee on the ground cannot have that hip lower
   than ~0.19 m, which is where sits end up (nose up, rear knees just above the ground);
4. foot targets: the A1 hip + the source's hip-to-toe vector + ``lateral_offset`` sideways
   in the heading frame (a source foot under its hip maps to an A1 foot under its thigh
   joint); height above that foot's resting height (a low percentile of its track) plus the
   foot radius; then moved into the A1's bounded workspace (the dog reaches further);
5. foot skating: a foot is in contact when near its resting height and slow (runs shorter
   than ``min_phase_frames`` removed); each contact run is locked to one point on the
   ground (its median, moved until the leg reaches it all along), the correction is
   interpolated across the swings in between (lift-off and touchdown blend), and swing
   feet stay ``swing_clearance`` up, above the quality check's contact margin;
6. IK under the paper's joint bounds (:mod:`quadmimic.assets.motions.retarget_ik`): where a
   stance foot is out of reach the trunk moves a little (whole-body IK, its correction
   low-passed at ``trunk_cutoff_hz`` = 3 Hz); a stance foot that cannot reach down lifts in
   place, one that still cannot hold its lock becomes a short step
   (``info["unheld_contact_frames"]``);
7. where a source foot was out of reach, the IK can jump off a joint bound in one frame:
   leg steps over ``max_joint_speed`` are blended over the frames around them
   (:mod:`quadmimic.assets.motions.retarget_speed`; ``info["reach_adjusted_frames"]``);
8. the root is lifted wherever a foot, knee or trunk corner would still be below the ground
   (a smoothed lift that never undershoots).

Step 3's refits also keep every non-foot collision geom (trunk, hips, thighs, calves) clear
of the floor the way the quality check measures it (:mod:`quadmimic.assets.motions.
feasibility`, the simulator's MuJoCo geoms): with the trunk sunk by the check's sag margin and
the stance feet held, each geom must stay ``geom_clearance`` up, else its hip pair is lifted
by the shortfall around that frame (a smooth bump over the capture's own heights, which
straightens the legs and raises the knees, not a floor) and the fit runs again. A dog
standing with its rear calves almost flat, which the A1's PD sag would put on the floor,
comes out standing a little taller. ``info["clearance_adjusted_frames"]`` counts the frames
the lift changed.

Held poses (three or four feet down (``settle_feet``: a fore foot stepping in place under a
standing trunk stays in the run), the source's trunk under ``settle_speed``, for 0.25 s or more)
must also stay clear as the robot settles on its PD servos (:mod:`quadmimic.assets.motions.
settle`, simulated from rest): a dog stands with its hind paws ~10 cm forward of its hips,
over which the A1 on kp = 50 tips back until a calf meets the floor. A held run that does not
settle clear first moves its feet toward under their hips (``stance_tuck``, half the way per
refit, blended in and out over ~0.2 s), then lifts its pairs by what is still missing
(``settle_step`` at most per refit); runs that settle clear keep the source's placement
(``info["settle_adjusted_frames"]``).

After the stance locks, legs that would pass through each other (a turning dog's crossed
fore legs, a hind paw landing on the fore paw) have their swing feet moved sideways around
the other leg (:mod:`quadmimic.assets.motions.retarget_separation`; stance feet stay;
``info["separation_adjusted_frames"]``). Planted feet cannot move around each other, so
before that the stance locks of a pair or a side that are down together (or one just after
the other: a hind paw landing in the fore paw's print) and nearer than ``stance_gap`` move
apart, each by half of what is missing (step 5, inside the lock fit;
``info["lock_separation_adjusted_frames"]``); and a swing foot that passes the other foot of
its side at one fore-aft place, where no sideways move parts them, rises over it
(``foot_gap``; counted with the swing separation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from quadmimic.assets.motions.clip import MotionClip
from quadmimic.assets.motions.feasibility import pair_sag_clearance
from quadmimic.assets.motions.quality import QualityThresholds
from quadmimic.assets.motions.retarget_contacts import clean_phases, run_labels
from quadmimic.assets.motions.retarget_filters import cover, gaussian_lowpass, resample, smooth_max
from quadmimic.assets.motions.retarget_ik import STANCE_WEIGHTS, SWING_WEIGHTS, bounded_leg_ik
from quadmimic.assets.motions.retarget_separation import separate_feet
from quadmimic.assets.motions.retarget_settle import held_frames, runs_needing, settle_deficit
from quadmimic.assets.motions.retarget_speed import limit_joint_speed
from quadmimic.assets.motions.retarget_stance import project_reachable, reachable_locks
from quadmimic.assets.robot.kinematics import forward_kinematics, trunk_corners
from quadmimic.assets.robot.model import RobotDescription, load_robot
from quadmimic.assets.robot.rotations import matrix_to_quat
from quadmimic.assets.validation import require_numbers

SIT_MOTION_TYPES = ("sit", "lie")


@dataclass(frozen=True)
class RetargetConfig:
    """Parameters of :func:`retarget_keypoints`; lengths in m (A1 size), times in s. The
    module docstring walks through the pipeline step that uses each."""

    scale: float = 0.825
    """Keypoint scale from the source to the A1 (Peng et al. 2020 and the paper's Fig. 3)."""
    lateral_offset: float | None = None
    """Sideways shift of a foot target from the source's hip-to-toe vector; None: the A1's
    hip-to-thigh offset (0.085 m), which puts a foot under its hip where the source's is."""
    fps: float = 60.0
    """Frame rate of the clip: the generated datasets' rate."""
    cutoff_hz: float = 8.0
    """-3 dB point of the zero-phase low-pass of the keypoints: above a run's 3 Hz stride and
    its first harmonics, below capture jitter."""
    trunk_cutoff_hz: float = 3.0
    """Low-pass of the whole-body IK's trunk correction: slower than a stride, so the trunk
    does not bob with each step."""
    ground_percentile: float = 10.0
    """A foot's resting height is this low percentile of its height track (robust to a few
    low outliers)."""
    contact_height: float = 0.02
    """A source foot within this of its resting height may be in contact (see
    ``contact_speed``)."""
    contact_speed: float = 0.4
    """A source foot near its resting height and slower than this (m/s) is in contact; a
    swinging foot moves faster."""
    min_phase_frames: int = 3
    """Contact or swing runs shorter than this are flicker, not steps, and are removed."""
    swing_clearance: float = 0.012
    """Swing feet stay this far up: above the quality check's contact margin."""
    min_hip_height: float = 0.16
    """Floor of the front and rear hip pairs: a sitting dog's hips come lower than an A1's
    folded legs allow without burying knees and trunk."""
    sit_min_hip_height: float = 0.12
    """The hips' floor for ``sit`` and ``lie`` clips, which are meant to come down."""
    knee_clearance: float = 0.02
    """A knee (calf joint) lower than this raises its hip pair's floor and the fit runs again."""
    knee_iterations: int = 8
    """At most this many such refits: each raises the floor (or lifts the pair) by the
    deficit, so few suffice."""
    geom_clearance: float = 0.004
    """Every non-foot geom is kept this far from the floor under the quality check's sag
    (:attr:`~quadmimic.assets.motions.quality.QualityThresholds.sag_margin`, stance feet
    held): the check passes with 4 mm to spare for the IK's and the smoothing's error. A
    negative value never lifts (importer version 2's clips)."""
    settle_speed: float = 0.1
    """m/s: frames whose source trunk moves slower than this (horizontally, over 0.1 s) are
    held poses, which must also stay ``geom_clearance`` clear when the robot settles on its
    PD servos (:mod:`quadmimic.assets.motions.settle`); zero or less: no settle (importer
    version 3's clips)."""
    leg_across: float = 0.06
    """m: the least sideways gap between the left and right feet of a pair, and (``leg_along``)
    between a front and a rear foot of a side: a swing foot moves out around the other leg
    (:mod:`quadmimic.assets.motions.retarget_separation`). Negative: legs may cross
    (importer version 3's clips)."""
    leg_along: float = 0.06
    stance_gap: float = 0.06
    """m: planted feet of a pair or a side (their contact runs overlapping in time, or within
    0.1 s of it: a hind paw landing where the fore paw just lifted) have their stance locks
    moved apart to at least this (:func:`~quadmimic.assets.motions.retarget_separation.
    separate_locks`), where swing separation cannot help. Negative: locks stay (importer
    version 4's clips)."""
    foot_gap: float = 0.045
    """m: a swing foot nearer than this to the other foot of its side (the 2 cm foot spheres
    plus 5 mm) also rises over it: a hind paw landing across the path of the fore paw
    leaving, where no sideways move parts them. Negative: not (importer version 4's
    clips)."""
    stance_tuck: float = 1.0
    """Held frames move each foot this fraction of its fore-aft offset from its hip toward
    under the hip (blended in and out over ~0.2 s). A dog stands with its hind paws tucked
    ~10 cm forward of its hips; the A1 on soft servos tips back over feet placed so. 0: the
    source's placement."""
    settle_feet: int = 3
    """Held poses have at least this many feet down: 3 keeps a fore foot stepping in place
    under a standing trunk in the held run (on three legs the trunk tips and sinks further);
    4: importer version 4's clips."""
    settle_stride: int = 6
    """Every this many held frames settle (the rest interpolate): a pose settles in ~20 ms."""
    settle_step: float = 0.01
    """m: the most one refit lifts a pair for the settle. A crouch the servos cannot hold
    folds all the way (its calf would sink 10 cm), which says to lift, not by how much."""
    max_joint_speed: float = 24.0
    """rad/s: a leg step faster than this (an out-of-reach foot's IK jumping off a joint
    bound) is blended away (:mod:`quadmimic.assets.motions.retarget_speed`); the generator's
    limit, under the quality check's 28.6 rad/s."""

    def __post_init__(self) -> None:
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        if values["lateral_offset"] is None:  # None: the A1's own offset
            del values["lateral_offset"]
        require_numbers("RetargetConfig", values)
        for name in ("scale", "fps", "cutoff_hz", "trunk_cutoff_hz", "max_joint_speed"):
            if getattr(self, name) <= 0:
                raise ValueError(f"RetargetConfig.{name} must be positive")
        if not 0.0 <= self.ground_percentile <= 100.0:
            raise ValueError("RetargetConfig.ground_percentile must be in [0, 100]")
        if self.settle_feet not in (3, 4):
            raise ValueError("RetargetConfig.settle_feet must be 3 or 4")
        if self.settle_stride < 1 or self.settle_step <= 0:
            raise ValueError("RetargetConfig: settle_stride >= 1 and settle_step > 0")
        if self.min_phase_frames < 1 or self.knee_iterations < 0:
            raise ValueError("RetargetConfig: min_phase_frames >= 1 and knee_iterations >= 0")


@dataclass(frozen=True, eq=False)
class Keypoints:
    """Source keypoints: ``hips`` and ``toes`` (T, 4, 3), world z-up, legs FR, FL, RR, RL."""

    hips: np.ndarray
    toes: np.ndarray
    fps: float
    source: str = "<memory>"

    def __post_init__(self) -> None:
        hips = np.asarray(self.hips, dtype=float)
        toes = np.asarray(self.toes, dtype=float)
        for key, arr in (("hips", hips), ("toes", toes)):
            if arr.ndim != 3 or arr.shape[1:] != (4, 3):
                raise ValueError(f"{self.source}: {key} has shape {arr.shape}, expected (T, 4, 3)")
            if not np.isfinite(arr).all():
                raise ValueError(f"{self.source}: {key} has non-finite values")
        if hips.shape != toes.shape or len(hips) < 2:
            raise ValueError(f"{self.source}: hips and toes need the same frames, at least 2")
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"{self.source}: fps must be positive, got {self.fps!r}")
        object.__setattr__(self, "hips", hips)
        object.__setattr__(self, "toes", toes)
        object.__setattr__(self, "fps", float(self.fps))


@dataclass(frozen=True, eq=False)
class RetargetResult:
    """The clip plus what produced it, in the clip's (canonical) world frame."""

    clip: MotionClip
    hips: np.ndarray  # (T, 4, 3) scaled, smoothed source hips
    toes: np.ndarray  # (T, 4, 3) scaled, smoothed source toes
    foot_targets: np.ndarray  # (T, 4, 3) the IK targets after skating / penetration removal
    contacts: np.ndarray  # (T, 4) bool, contact phases used for the foot locks
    info: dict[str, Any] = field(default_factory=dict)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _root_frame(
    hips: np.ndarray, half_length: float, floors: np.ndarray, lift: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Trunk position (T, 3) and rotation (T, 3, 3) from source hips, with hip floors
    (T, 2) and then a lift (T, 2) of the front and rear hip pairs."""
    front = hips[:, :2].mean(axis=1)
    rear = hips[:, 2:].mean(axis=1)
    centre = hips.mean(axis=1)
    forward = _unit(front - rear)
    z_front = smooth_max(centre[:, 2] + half_length * forward[:, 2], floors[:, 0]) + lift[:, 0]
    z_rear = smooth_max(centre[:, 2] - half_length * forward[:, 2], floors[:, 1]) + lift[:, 1]
    # Pivot the trunk so the A1's hip pairs sit at the floored heights; heading is kept.
    pitch_sin = np.clip((z_front - z_rear) / (2.0 * half_length), -0.95, 0.95)
    horizontal = _unit(forward[:, :2]) * np.sqrt(1.0 - pitch_sin**2)[:, None]
    x_axis = np.concatenate([horizontal, pitch_sin[:, None]], axis=1)
    left = 0.5 * ((hips[:, 1] - hips[:, 0]) + (hips[:, 3] - hips[:, 2]))
    y_axis = _unit(left - np.sum(left * x_axis, axis=1, keepdims=True) * x_axis)
    z_axis = np.cross(x_axis, y_axis)
    rot = np.stack([x_axis, y_axis, z_axis], axis=-1)
    pos = centre.copy()
    pos[:, 2] = 0.5 * (z_front + z_rear)
    return pos, rot


def _canonical(hips: np.ndarray, toes: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
    """Move the first hip centroid to x = y = 0 and turn the first heading to +x."""
    forward = hips[0, :2].mean(axis=0) - hips[0, 2:].mean(axis=0)
    yaw = float(np.arctan2(forward[1], forward[0]))
    offset = hips[0].mean(axis=0) * np.array([1.0, 1.0, 0.0])
    c, s = math.cos(-yaw), math.sin(-yaw)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    moved = [(points - offset) @ turn.T for points in (hips, toes)]
    return moved[0], moved[1], {"yaw": yaw, "offset_xy": offset[:2].tolist()}


def _knee_and_depth(
    robot: RobotDescription, pos: np.ndarray, quat: np.ndarray, joints: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Knee heights (T, 4) and the per-frame deepest penetration (T,) of feet/knees/trunk."""
    kin = forward_kinematics(robot, pos, quat, joints)
    knees = kin.joint_pos_world[:, :, 2, 2]
    corners = trunk_corners(kin, pos)
    depth = np.concatenate(
        [robot.foot_radius - kin.feet[..., 2], -knees, -corners[..., 2]], axis=1
    ).max(axis=1)
    return knees, depth


def retarget_keypoints(
    keypoints: Keypoints,
    name: str,
    motion_type: str = "imported",
    config: RetargetConfig | None = None,
    info: dict[str, Any] | None = None,
) -> RetargetResult:
    """Retarget source ``keypoints`` onto the A1 (see the module docstring for the steps)."""
    cfg = config or RetargetConfig()
    robot = load_robot()
    fps = cfg.fps
    hips = resample(keypoints.hips, keypoints.fps, fps) * cfg.scale
    toes = resample(keypoints.toes, keypoints.fps, fps) * cfg.scale
    hips, toes, transform = _canonical(hips, toes)
    hips = gaussian_lowpass(hips, fps, cfg.cutoff_hz)
    toes = gaussian_lowpass(toes, fps, cfg.cutoff_hz)
    frames = len(hips)
    radius = robot.foot_radius

    hip_origin = robot.joint_origin[:, 0]  # (4, 3) A1 hip joints in the trunk frame
    half_length = float(np.abs(hip_origin[:, 0]).mean())
    thigh_side = robot.joint_origin[:, 1, 1]  # signed hip-to-thigh offsets (-y right)
    lateral = np.sign(thigh_side) * (
        np.abs(thigh_side) if cfg.lateral_offset is None else cfg.lateral_offset
    )

    # Foot heights above each foot's own resting height, and contact phases.
    ground = np.percentile(toes[..., 2], cfg.ground_percentile, axis=0)
    height = toes[..., 2] - ground
    speed = np.linalg.norm(np.gradient(toes[..., :2], 1.0 / fps, axis=0), axis=-1)
    contacts = (height < cfg.contact_height) & (speed < cfg.contact_speed)
    contacts = clean_phases(contacts, cfg.min_phase_frames)
    floor_height = (
        cfg.sit_min_hip_height if motion_type in SIT_MOTION_TYPES else (cfg.min_hip_height)
    )
    floors = np.full((frames, 2), floor_height)  # front pair, rear pair
    lift = np.zeros((frames, 2))
    limits = QualityThresholds()

    labels = run_labels(contacts)
    sitting = motion_type in SIT_MOTION_TYPES  # a sit is meant to bring knees and calves down
    still = held_frames(
        hips, contacts, fps, -1.0 if sitting else cfg.settle_speed, min_feet=cfg.settle_feet
    )
    settle_lifted = np.zeros(frames, dtype=bool)
    tuck_level = np.zeros(frames)  # per held run: 0 (the source's feet) .. 1 (stance_tuck)
    tuck = np.zeros(frames)
    for _ in range(cfg.knee_iterations + 1):
        pos, rot = _root_frame(hips, half_length, floors, lift)
        quat = matrix_to_quat(rot)
        heading = _unit(rot[:, :2, 0])
        side = np.stack([-heading[:, 1], heading[:, 0], np.zeros(frames)], axis=1)
        a1_hips = pos[:, None, :] + np.einsum("nij,lj->nli", rot, hip_origin)
        offset = toes - hips
        ahead = np.einsum("tlj,tj->tl", offset[..., :2], heading)
        offset[..., :2] -= (tuck[:, None] * ahead)[..., None] * heading[:, None, :]
        raw = a1_hips + offset + side[:, None, :] * lateral[None, :, None]
        raw[..., 2] = radius + np.maximum(height, cfg.swing_clearance)
        raw = project_reachable(robot, raw, contacts, pos, rot, quat, cfg.swing_clearance)
        targets, pos, rot, joints, held, gapped = reachable_locks(
            robot,
            raw,
            contacts,
            labels,
            pos,
            rot,
            fps,
            cfg.trunk_cutoff_hz,
            stance_gap=cfg.stance_gap,
            gap_window=max(1, round(0.1 * fps)),
        )
        # Legs that would cross: their swing feet move out around the other leg (the stance
        # feet and their locks stay), and only those legs are solved again.
        targets, spread = separate_feet(
            targets,
            held,
            pos,
            side,
            fps,
            cfg.leg_across,
            cfg.leg_along,
            foot_gap=cfg.foot_gap,
        )
        if (spread > 0).any():
            weights = np.where(held[..., None], STANCE_WEIGHTS, SWING_WEIGHTS)
            feet_base = np.einsum("nji,nlj->nli", rot, targets - pos[:, None, :])
            moved = np.repeat(spread > 0, 3, axis=1)
            joints = np.where(moved, bounded_leg_ik(robot, feet_base, weights, rot), joints)
        quat = matrix_to_quat(rot)
        knees, _ = _knee_and_depth(robot, pos, quat, joints)
        deficit = cfg.knee_clearance - knees  # (T, 4)
        pair_deficit = np.stack([deficit[:, :2].max(1), deficit[:, 2:].max(1)], axis=1)
        geom_deficit = cfg.geom_clearance - pair_sag_clearance(
            robot, pos, quat, joints, limits.sag_margin, limits.contact_margin
        )
        settle_short = settle_deficit(
            pos, quat, joints, still, cfg.geom_clearance, cfg.settle_stride, cfg.settle_step
        )
        # A held run that does not settle clear first moves its feet toward under the hips
        # (half the way per refit); once they are there, its pairs lift instead.
        tucking = runs_needing(still, (settle_short > 1e-4).any(axis=1)) & (tuck_level < 1.0)
        tucking &= cfg.stance_tuck > 0
        if tucking.any():
            tuck_level = np.where(tucking, np.minimum(tuck_level + 0.5, 1.0), tuck_level)
            tuck = cfg.stance_tuck * np.clip(gaussian_lowpass(tuck_level, fps, 2.0), 0.0, 1.0)
            settle_short = np.where(tucking[:, None], 0.0, settle_short)
        settle_lifted |= (settle_short > 1e-4).any(axis=1) | tucking
        geom_deficit = np.maximum(geom_deficit, settle_short)
        if max(pair_deficit.max(), geom_deficit.max()) <= 1e-4 and not tucking.any():
            break
        if pair_deficit.max() > 1e-4:
            floors = floors + cover(pair_deficit, fps) + 1e-3
        if geom_deficit.max() > 1e-4:
            # A sit is meant to bring its knees and calves down: its own floors hold it.
            short = np.where((geom_deficit > 1e-4) & (not sitting), geom_deficit + 1e-3, 0.0)
            lift = lift + cover(short, fps)

    # An out-of-reach foot's IK jumps off a joint bound in one frame: blend it over a few.
    joints, adjusted = limit_joint_speed(joints, fps, cfg.max_joint_speed)
    # Whatever still reaches below the ground (a clipped joint, a steep trunk) lifts the root.
    _, depth = _knee_and_depth(robot, pos, quat, joints)
    pos = pos.copy()
    pos[:, 2] += cover(depth, fps)

    clip_info = dict(info or {})
    clip_info.update(
        {
            "retarget": {k: getattr(cfg, k) for k in (f.name for f in fields(cfg))},
            "source_transform": transform,
            "source_fps": keypoints.fps,
            "unheld_contact_frames": int((contacts & ~held).sum()),
            "reach_adjusted_frames": adjusted,
            "clearance_adjusted_frames": int((lift > 1e-9).any(axis=1).sum()),
            "settle_adjusted_frames": int(settle_lifted.sum()),
            "separation_adjusted_frames": int((spread > 1e-9).any(axis=1).sum()),
            "lock_separation_adjusted_frames": int(gapped.any(axis=1).sum()),
        }
    )
    clip = MotionClip(name, motion_type, fps, pos, quat, joints, clip_info, keypoints.source)
    return RetargetResult(
        clip,
        hips,
        toes,
        targets,
        held,
        {"floors": floors, "unheld_contact_frames": clip_info["unheld_contact_frames"]},
    )
