"""Quality checks of reference clips: what a tracking policy cannot (or should not) imitate.

Every metric is computed from the clip's own kinematics (batched FK over all frames):

- **ground penetration** (m): the deepest any collision body gets below the ground plane
  z = 0: a foot sphere (``radius - centre height``), a knee (the calf joint origin, a point:
  ``-height``) or a corner of the trunk's collision box (``-height``).
- **foot slip** (m/s): the fastest horizontal speed of a stance foot. A foot is in stance at
  a frame when its sphere centre is below ``radius + contact_margin``; the speed between frames
  t and t+1 counts only when the foot is in stance at both, so a foot lifting off or touching
  down is never mistaken for skating.
- **joint-bound violation** (rad): how far any joint goes outside the paper's bounds
  (Sec. III-B: hip [-0.5, 0.5], thigh [-0.1, 1.5], calf [-2.1, -0.5]; ``robot.JOINT_LOWER`` /
  ``JOINT_UPPER``). The policy's action space cannot reach beyond them.
- **peak joint speed** (rad/s): the largest forward-difference joint speed.
- **CoM height range** (m): min and max of the whole-robot centre of mass height.
- **physical feasibility** (:mod:`quadmimic.assets.motions.feasibility`, in the simulator's
  own MuJoCo model): the floor clearance of every non-foot collision geom (trunk, hips,
  thighs, calves) at the reference pose, the same with the trunk sunk by ``sag_margin`` and
  the stance feet held, and self-collision. A clip whose calf lies just above the floor
  passes the kinematic checks and still ends every episode on the first step the PD joints
  give.

A clip passes when every metric is within :class:`QualityThresholds`; a failing clip keeps its
numbers and lists every failed check, so callers report it instead of dropping it.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, fields

import numpy as np

from quadmimic.assets.motions.clip import MotionClip
from quadmimic.assets.motions.feasibility import Feasibility, feasibility
from quadmimic.assets.robot.a1 import (
    JOINT_LOWER,
    JOINT_NAMES,
    JOINT_UPPER,
    LEGS,
    MOTOR_SPEED_LIMIT,
)
from quadmimic.assets.robot.kinematics import forward_kinematics, trunk_corners
from quadmimic.assets.robot.model import load_robot
from quadmimic.assets.validation import ConfigError, require_numbers


class ClipQualityError(ConfigError):
    """Clips meant for training fail the quality check (a user error: one line, exit 2)."""


@dataclass(frozen=True)
class QualityThresholds:
    """Limits a clip must respect; all lengths in m, angles in rad, speeds per second."""

    max_penetration: float = 0.005
    """A quarter of the foot radius: below what a contact solver resolves in one control
    step."""
    contact_margin: float = 0.01
    """A foot centre within this of its resting height is treated as touching the ground."""
    max_foot_slip: float = 0.1
    """Over a typical 0.2 s stance a foot slipping this fast drifts 2 cm, the foot radius."""
    joint_bound_tolerance: float = 0.01
    """How far past the paper's joint bounds a clip may go: far below the policy's tracking
    error."""
    max_joint_speed: float = MOTOR_SPEED_LIMIT
    """The thigh and calf motors' velocity limit in a1.urdf (they bind before the hip's)."""
    com_height_min: float = 0.05
    """A lying A1 still has its CoM about half the trunk height (0.057 m) up."""
    com_height_max: float = 0.8
    """Well above any A1 jump."""
    sag_margin: float = 0.02
    """m the trunk may sink below the reference, stance feet held, with every non-foot geom
    still clear of the floor. kp = 50 is soft: standing, the knees give under the 12.5 kg
    trunk and the base settles 1.8 cm below the reference (tests/envs/test_timestep.py), and a
    tracking policy sits about that low; a reference leaving less room is touched by its own
    tracker, which the paper's contact rule terminates."""
    check_feasibility: bool = True
    """Run the feasibility metrics (a MuJoCo pose per frame: about 20 us a frame)."""

    def __post_init__(self) -> None:
        require_numbers(
            "QualityThresholds",
            {f.name: getattr(self, f.name) for f in fields(self) if f.name != "check_feasibility"},
            minimum=0,
        )
        if not isinstance(self.check_feasibility, bool):
            raise ValueError("QualityThresholds.check_feasibility must be True or False")
        if self.com_height_min >= self.com_height_max:
            raise ValueError(
                f"QualityThresholds: com_height_min ({self.com_height_min}) must be below "
                f"com_height_max ({self.com_height_max})"
            )


@dataclass(frozen=True)
class ClipQuality:
    """The metrics of one clip, whether it passed, and one line per failed check."""

    name: str
    motion_type: str
    num_frames: int
    max_penetration: float
    max_foot_slip: float
    joint_bound_violation: float
    peak_joint_speed: float
    com_height_min: float
    com_height_max: float
    clearance: float
    """m: the smallest floor clearance of a non-foot geom at the reference pose."""
    clearance_geom: str
    clearance_frame: int
    sag_clearance: float
    """m: the same with the trunk sunk by ``sag_margin`` (stance feet held); < 0 fails."""
    sag_geom: str
    sag_frame: int
    self_collision_frames: int
    """Frames where two robot geoms overlap; any fails."""
    self_collision_pair: str
    self_collision_frame: int
    sag_margin: float
    passed: bool
    failures: tuple[str, ...]
    """Every failed check: the kinematic ones, then the feasibility ones."""
    kinematic_failures: tuple[str, ...] = ()
    """The failed checks that make training on the clip meaningless (penetration, slip,
    bounds, speed, CoM height): what :func:`require_passing_clips` refuses. A clip that is
    only infeasible still teaches a policy everything but the moment it touches."""


def _penetration(robot, kin, base_pos: np.ndarray) -> tuple[float, str, int]:
    """Deepest penetration over feet, knees and trunk corners: (depth, body, frame)."""
    feet = robot.foot_radius - kin.feet[..., 2]  # (N, 4)
    knees = -kin.joint_pos_world[:, :, 2, 2]  # (N, 4) calf joint origins
    trunk = -trunk_corners(kin, base_pos)[..., 2].min(axis=1)[:, None]
    depth = np.concatenate([feet, knees, trunk], axis=1)  # (N, 9)
    names = [f"{leg} foot" for leg in LEGS] + [f"{leg} knee" for leg in LEGS] + ["trunk"]
    frame, body = np.unravel_index(int(np.argmax(depth)), depth.shape)
    return max(float(depth[frame, body]), 0.0), names[body], int(frame)


def _foot_slip(robot, feet: np.ndarray, fps: float, margin: float) -> tuple[float, str, int]:
    """Peak horizontal speed of a foot in stance at two consecutive frames."""
    if len(feet) < 2:
        return 0.0, LEGS[0], 0
    stance = feet[..., 2] < robot.foot_radius + margin  # (N, 4)
    both = stance[1:] & stance[:-1]
    speed = np.linalg.norm(np.diff(feet[..., :2], axis=0), axis=-1) * fps  # (N-1, 4)
    speed = np.where(both, speed, 0.0)
    frame, leg = np.unravel_index(int(np.argmax(speed)), speed.shape)
    return float(speed[frame, leg]), LEGS[leg], int(frame)


def check_clip(clip: MotionClip, thresholds: QualityThresholds | None = None) -> ClipQuality:
    """Compute every metric of ``clip`` and compare it with ``thresholds``."""
    limits = thresholds or QualityThresholds()
    robot = load_robot()
    kin = forward_kinematics(robot, clip.root_pos, clip.root_quat, clip.joint_pos)
    depth, depth_body, depth_frame = _penetration(robot, kin, clip.root_pos)
    slip, slip_leg, slip_frame = _foot_slip(robot, kin.feet, clip.fps, limits.contact_margin)
    over = np.maximum(JOINT_LOWER - clip.joint_pos, clip.joint_pos - JOINT_UPPER)
    bound_frame, bound_joint = np.unravel_index(int(np.argmax(over)), over.shape)
    bound = max(float(over[bound_frame, bound_joint]), 0.0)
    if clip.num_frames > 1:
        speeds = np.abs(np.diff(clip.joint_pos, axis=0)) * clip.fps
        speed_frame, speed_joint = np.unravel_index(int(np.argmax(speeds)), speeds.shape)
        peak_speed = float(speeds[speed_frame, speed_joint])
    else:
        speed_frame, speed_joint, peak_speed = 0, 0, 0.0
    com_z = kin.com[:, 2]
    com_min, com_max = float(com_z.min()), float(com_z.max())

    failures = []
    if depth > limits.max_penetration:
        failures.append(
            f"ground penetration {depth * 1000:.1f} mm > {limits.max_penetration * 1000:.1f} mm "
            f"({depth_body}, frame {depth_frame})"
        )
    if slip > limits.max_foot_slip:
        failures.append(
            f"foot slip {slip:.3f} m/s > {limits.max_foot_slip:.3f} m/s "
            f"({slip_leg} foot, frames {slip_frame}-{slip_frame + 1})"
        )
    if bound > limits.joint_bound_tolerance:
        failures.append(
            f"joint bound exceeded by {bound:.3f} rad > {limits.joint_bound_tolerance:.3f} rad "
            f"({JOINT_NAMES[bound_joint]} = {clip.joint_pos[bound_frame, bound_joint]:.3f}, "
            f"frame {bound_frame})"
        )
    if peak_speed > limits.max_joint_speed:
        failures.append(
            f"joint speed {peak_speed:.1f} rad/s > {limits.max_joint_speed:.1f} rad/s "
            f"({JOINT_NAMES[speed_joint]}, frames {speed_frame}-{speed_frame + 1})"
        )
    if com_min < limits.com_height_min:
        failures.append(f"CoM height {com_min:.3f} m < {limits.com_height_min:.3f} m")
    if com_max > limits.com_height_max:
        failures.append(f"CoM height {com_max:.3f} m > {limits.com_height_max:.3f} m")
    kinematic = tuple(failures)
    if limits.check_feasibility:
        feasible = feasibility(
            clip.root_pos, clip.root_quat, clip.joint_pos, limits.sag_margin, limits.contact_margin
        )
    else:
        feasible = Feasibility(np.nan, "", 0, np.nan, "", 0, 0, 0.0, "", 0)
    if feasible.sag_clearance < 0:
        failures.append(
            f"{feasible.sag_geom} {-feasible.sag_clearance * 1000:.1f} mm into the floor at frame "
            f"{feasible.sag_frame} once the trunk sinks {limits.sag_margin * 1000:.0f} mm "
            f"(sag margin; {feasible.clearance * 1000:.1f} mm least clearance at the "
            "reference pose)"
        )
    if feasible.self_collision_frames:
        failures.append(
            f"self-collision {feasible.self_collision_pair} "
            f"{feasible.self_collision_depth * 1000:.1f} mm deep at frame "
            f"{feasible.self_collision_frame} ({feasible.self_collision_frames} frames)"
        )
    return ClipQuality(
        name=clip.name,
        motion_type=clip.motion_type,
        num_frames=clip.num_frames,
        max_penetration=depth,
        max_foot_slip=slip,
        joint_bound_violation=bound,
        peak_joint_speed=peak_speed,
        com_height_min=com_min,
        com_height_max=com_max,
        clearance=feasible.clearance,
        clearance_geom=feasible.clearance_geom,
        clearance_frame=feasible.clearance_frame,
        sag_clearance=feasible.sag_clearance,
        sag_geom=feasible.sag_geom,
        sag_frame=feasible.sag_frame,
        self_collision_frames=feasible.self_collision_frames,
        self_collision_pair=feasible.self_collision_pair,
        self_collision_frame=feasible.self_collision_frame,
        sag_margin=limits.sag_margin,
        passed=not failures,
        failures=tuple(failures),
        kinematic_failures=kinematic,
    )


def check_clips(
    clips: Iterable[MotionClip], thresholds: QualityThresholds | None = None
) -> list[ClipQuality]:
    """:func:`check_clip` for each clip, in order (failing clips included)."""
    return [check_clip(clip, thresholds) for clip in clips]


def require_passing_clips(
    clips: Iterable[MotionClip],
    clip_set: str,
    thresholds: QualityThresholds | None = None,
    override_hint: str = "--allow-failing-clips (train(..., allow_failing_clips=True))",
) -> list[ClipQuality]:
    """The quality of every clip; :class:`ClipQualityError` if any fails.

    Training on a clip the check fails (a root 1e30 m up, a foot through the ground) gives a
    policy and numbers that mean nothing, with exit status 0; this refuses it up front. The
    message names the first failing clip and its failed checks, how many others fail, and
    how to train anyway. Only the kinematic checks gate (``thresholds`` None: the defaults
    without the feasibility metrics, whose per-frame MuJoCo poses would add minutes to the
    start of a run on the 701-clip set): an infeasible clip is one a policy cannot follow
    perfectly, which the evaluation measures.
    """
    limits = thresholds or QualityThresholds(check_feasibility=False)
    results = check_clips(clips, limits)
    failed = [r for r in results if r.kinematic_failures]
    if failed:
        first = failed[0]
        others = f"; {len(failed) - 1} more of {len(results)} clips fail" if len(failed) > 1 else ""
        raise ClipQualityError(
            f"clip set {clip_set!r}: clip {first.name!r} fails the quality check "
            f"({'; '.join(first.kinematic_failures)}){others} "
            f"(bench motions check {clip_set} lists them); to train on failing clips anyway "
            f"pass {override_hint}"
        )
    return results


_COLUMNS = (
    ("clip", "<", 24),
    ("type", "<", 19),
    ("frames", ">", 6),
    ("pen mm", ">", 7),
    ("slip m/s", ">", 8),
    ("bound rad", ">", 9),
    ("qd rad/s", ">", 8),
    ("com z m", ">", 11),
    ("clear mm", ">", 8),
    ("sag mm", ">", 6),
    ("nearest geom (sag)", "<", 18),
    ("self", ">", 4),
    ("result", "<", 6),
)


def quality_table(results: Iterable[ClipQuality]) -> str:
    """A fixed-width table, one row per clip, then every failure of every failing clip."""
    results = list(results)
    header = "  ".join(f"{title:{align}{width}}" for title, align, width in _COLUMNS)
    lines = [header, "-" * len(header)]
    for r in results:
        name = r.name if len(r.name) <= 24 else r.name[:23] + "…"
        cells = (
            name,
            r.motion_type,
            str(r.num_frames),
            f"{r.max_penetration * 1000:.1f}",
            f"{r.max_foot_slip:.3f}",
            f"{r.joint_bound_violation:.3f}",
            f"{r.peak_joint_speed:.1f}",
            f"{r.com_height_min:.2f}-{r.com_height_max:.2f}",
            f"{r.clearance * 1000:.1f}",
            f"{r.sag_clearance * 1000:.1f}",
            f"{r.sag_geom} f{r.sag_frame}" if r.sag_geom else "-",
            str(r.self_collision_frames),
            "ok" if r.passed else "FAIL",
        )
        lines.append("  ".join(f"{c:{a}{w}}" for c, (_, a, w) in zip(cells, _COLUMNS, strict=True)))
    failed = [r for r in results if not r.passed]
    margins = sorted({r.sag_margin for r in results})
    lines.append(
        f"{len(results) - len(failed)} of {len(results)} clips passed "
        f"(sag mm: least clearance of a non-foot geom with the trunk "
        f"{', '.join(f'{m * 1000:.0f}' for m in margins)} mm low, stance feet held; "
        "self: frames with a self-collision)"
    )
    for r in failed:
        lines.append(f"{r.name}:")
        lines.extend(f"  - {failure}" for failure in r.failures)
    return "\n".join(lines)
