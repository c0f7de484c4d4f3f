"""Import real motion files as A1 clips (``bench motions import``).

Formats (sample files of both, and their licences, are kept outside the repository in
``../shared/motions/``; everything needed to read them is described here):

- ``dog-keypoints``: dog motion capture, one frame per line, 81 comma-separated numbers
  (27 keypoints x xyz, metres, **y-up**, 60 Hz; a trailing comma is allowed). Hips are
  keypoints 6, 16, 11, 20 and toes 10, 19, 15, 23, listed FR, RR, FL, RL (pelvis 0, neck 3).
  The capture comes from AI4Animation, a Unity project: Unity's frame is *left-handed* y-up,
  so the conversion to the right-handed z-up world swaps y and z, (x, y, z) -> (x, z, y).
  Only then do the FR/FL keypoints land on the right/left of the dog's heading (upstream's
  +90 deg rotation about x keeps the handedness and so retargets the mirror image of the
  dog: its FR keypoint ends up on the left). A file named ``NAME_joint_pos.txt`` is clip
  ``NAME``; ``--trim auto`` reads its trim points from ``dog_clips_info.txt`` beside it: a
  header line, then rows ``original_name new_name [start_s (start_frame) [end_s
  (end_frame)]]`` whose frame numbers in parentheses are used (:func:`read_trim_points`).
- ``motion-imitation``: the JSON clips of Peng et al. 2020 for the Laikago (``--robot
  laikago``): an object with ``FrameDuration`` (s) and ``Frames``, each frame 19 numbers
  [root xyz, root quaternion xyzw, 12 joint angles FR, FL, RR, RL x (hip, upper, lower)];
  ``LoopMode`` is kept in the clip's info, ``EnableCycleOffsetPosition`` / ``Rotation`` are
  ignored. The values are set directly on ``pybullet_data/laikago/laikago_toes_limits.urdf``
  (shipped with pybullet), whose base frame is not the A1's (upright it is z forward, y up,
  x left: the root quaternion of a standing frame is about (0.5, 0.5, 0.5, 0.5)) and whose
  joint zeros and directions differ, so the angles are not copied: the Laikago's own hips
  and toes are found by forward kinematics (pybullet, DIRECT mode), then retargeted like
  the dog; the lateral offset is corrected by the Laikago's own (scaled) hip-to-toe offset,
  since its toes already sit outside its hips.

Any problem with a file raises :class:`ClipFormatError` naming the file and what is wrong.
"""

from __future__ import annotations

import functools
import json
import math
import os
from pathlib import Path

import numpy as np

from quadmimic.assets.motions.clip import (
    FPS_RANGE,
    MAX_ROOT_DISTANCE,
    MOTION_TYPES,
    ClipFormatError,
    MotionClip,
)
from quadmimic.assets.motions.retarget import Keypoints, RetargetConfig, retarget_keypoints

FORMATS = ("dog-keypoints", "motion-imitation")
ROBOTS = ("laikago",)
DOG_FPS = 60.0
DOG_CLIPS_INFO = "dog_clips_info.txt"
DOG_NUM_KEYPOINTS = 27
# Upstream lists FR, RR, FL, RL; these are reordered to the A1's FR, FL, RR, RL.
DOG_HIPS = (6, 11, 16, 20)
DOG_TOES = (10, 15, 19, 23)
LAIKAGO_URDF = ("laikago", "laikago_toes_limits.urdf")
LAIKAGO_FRAME_WIDTH = 19
_LAIKAGO_JOINTS = (0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14)  # pybullet joint indices
_LAIKAGO_HIP_LINKS = (0, 4, 8, 12)
_LAIKAGO_TOE_LINKS = (3, 7, 11, 15)
FRAME_DURATION_RANGE = (1.0 / FPS_RANGE[1], 1.0 / FPS_RANGE[0])
"""s per frame: the clip format's fps range, 1 Hz to 1 kHz."""
MAX_SOURCE_VALUE = MAX_ROOT_DISTANCE
"""Any coordinate or angle of a source file: metres from the origin bound everything."""


def import_motion(
    path: str | os.PathLike,
    fmt: str,
    robot: str | None = None,
    motion_type: str = "imported",
    name: str | None = None,
    config: RetargetConfig | None = None,
    trim: str | tuple[int, int | None] | None = None,
) -> MotionClip:
    """Read ``path`` in format ``fmt`` and retarget it onto the A1.

    ``trim`` keeps source frames ``[start, end)`` (``end`` None: to the end); ``"auto"``
    takes them from ``dog_clips_info.txt`` beside the file (its trim points; a session
    without any is kept whole).
    """
    path = Path(path)
    if fmt not in FORMATS:
        raise ClipFormatError(f"{path}: unknown format {fmt!r} (known: {', '.join(FORMATS)})")
    if motion_type not in MOTION_TYPES:
        raise ValueError(f"unknown motion type {motion_type!r} (known: {', '.join(MOTION_TYPES)})")
    if fmt == "dog-keypoints":
        if robot is not None:
            raise ValueError(f"--robot applies to motion-imitation files, not {fmt}")
        keypoints, info = read_dog_keypoints(path), {}
    else:
        robot = robot or "laikago"
        if robot not in ROBOTS:
            raise ValueError(
                f"unknown robot {robot!r} for motion-imitation clips (supported: "
                f"{', '.join(ROBOTS)})"
            )
        keypoints, info = read_motion_imitation(path)
        config = config or laikago_config()
    clip_name = name or _default_name(path)
    if trim is not None:
        start, end = read_trim_points(path) if trim == "auto" else trim
        keypoints = _trimmed(keypoints, start, end)
        info["source_frames"] = [start, end]
    info = {"source_file": path.name, "source_format": fmt, **info}
    if robot:
        info["source_robot"] = robot
    return retarget_keypoints(keypoints, clip_name, motion_type, config, info).clip


def _trimmed(keypoints: Keypoints, start: int, end: int | None) -> Keypoints:
    frames = len(keypoints.hips)
    stop = frames if end is None else end
    if not (0 <= start < stop <= frames) or stop - start < 2:
        raise ClipFormatError(
            f"{keypoints.source}: trim [{start}, {end}) is outside its {frames} frames "
            "(or keeps fewer than 2)"
        )
    return Keypoints(
        keypoints.hips[start:stop], keypoints.toes[start:stop], keypoints.fps, keypoints.source
    )


def read_trim_points(path: str | os.PathLike) -> tuple[int, int | None]:
    """Trim frames of a dog capture from ``dog_clips_info.txt`` in the same directory.

    Rows are ``original_name new_name [start_s (start_frame) [end_s (end_frame)]]``; the
    frame numbers in parentheses are used. A clip without trim points, without a row, or
    without an info file beside it is kept whole: ``(0, None)``.
    """
    path = Path(path)
    info = path.parent / DOG_CLIPS_INFO
    if not info.is_file():
        return 0, None
    name = _default_name(path)
    for line in info.read_text(encoding="utf-8").splitlines()[1:]:
        tokens = line.split()
        if len(tokens) >= 2 and tokens[1] == name:
            try:
                frames = [int(t.strip("()")) for t in tokens[2:] if t.startswith("(")]
            except ValueError as exc:
                raise ClipFormatError(
                    f"{info}: row of {name!r}: a trim frame is not an integer"
                ) from exc
            start = frames[0] if frames else 0
            return start, (frames[1] if len(frames) > 1 else None)
    return 0, None


def _default_name(path: Path) -> str:
    stem = path.stem
    return stem[: -len("_joint_pos")] if stem.endswith("_joint_pos") else stem


def _read_text(path: Path) -> str:
    if not path.is_file():
        raise ClipFormatError(f"{path}: no such file")
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ClipFormatError(f"{path}: not a text file ({exc})") from exc


def read_dog_keypoints(path: str | os.PathLike) -> Keypoints:
    """Parse a dog keypoint file into z-up hips and toes (source size, 60 Hz)."""
    path = Path(path)
    text = _read_text(path)
    if text.lstrip().startswith("{"):
        raise ClipFormatError(
            f"{path}: looks like JSON, not dog keypoints (is it a motion-imitation clip? "
            "use --format motion-imitation)"
        )
    width = DOG_NUM_KEYPOINTS * 3
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        cells = [c.strip() for c in line.split(",")]
        if cells and cells[-1] == "":  # a trailing comma
            cells = cells[:-1]
        if len(cells) != width:
            raise ClipFormatError(
                f"{path}: line {number} has {len(cells)} values, expected {width} "
                f"({DOG_NUM_KEYPOINTS} keypoints x 3)"
            )
        try:
            values = [float(c) for c in cells]
        except ValueError as exc:
            raise ClipFormatError(f"{path}: line {number}: not a number ({exc})") from exc
        if not all(math.isfinite(v) for v in values):
            raise ClipFormatError(f"{path}: line {number} has a non-finite value")
        if max(abs(v) for v in values) > MAX_SOURCE_VALUE:
            raise ClipFormatError(
                f"{path}: line {number} has a value beyond ±{MAX_SOURCE_VALUE:g} m "
                "(metres from the origin; is the file in another unit?)"
            )
        rows.append(values)
    if len(rows) < 2:
        raise ClipFormatError(f"{path}: needs at least 2 frames, found {len(rows)}")
    points = np.array(rows).reshape(len(rows), DOG_NUM_KEYPOINTS, 3)
    z_up = points[..., [0, 2, 1]]  # left-handed y-up -> right-handed z-up
    return Keypoints(
        hips=z_up[:, list(DOG_HIPS)], toes=z_up[:, list(DOG_TOES)], fps=DOG_FPS, source=str(path)
    )


def _motion_imitation_frames(path: Path) -> tuple[np.ndarray, float, dict]:
    text = _read_text(path)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ClipFormatError(f"{path}: not a motion-imitation JSON file ({exc})") from exc
    if not isinstance(data, dict):
        raise ClipFormatError(f"{path}: expected a JSON object with 'Frames'")
    for key in ("FrameDuration", "Frames"):
        if key not in data:
            raise ClipFormatError(f"{path}: missing key {key!r}")
    duration = data["FrameDuration"]
    if isinstance(duration, bool) or not isinstance(duration, (int, float)):
        raise ClipFormatError(f"{path}: 'FrameDuration' must be a number, got {duration!r}")
    lo, hi = FRAME_DURATION_RANGE
    # float() of a JSON integer beyond a float raises; such a duration is out of range anyway.
    try:
        seconds = float(duration)
    except OverflowError:
        seconds = math.inf
    if not (math.isfinite(seconds) and lo <= seconds <= hi):
        raise ClipFormatError(
            f"{path}: 'FrameDuration' must be in [{lo:g}, {hi:g}] s (the clip format's "
            f"{FPS_RANGE[0]:g} to {FPS_RANGE[1]:g} fps), got {duration!r}"
        )
    frames = data["Frames"]
    if not isinstance(frames, list) or len(frames) < 2:
        raise ClipFormatError(f"{path}: 'Frames' must be a list of at least 2 frames")
    for i, frame in enumerate(frames):
        if not isinstance(frame, list) or len(frame) != LAIKAGO_FRAME_WIDTH:
            size = len(frame) if isinstance(frame, list) else type(frame).__name__
            raise ClipFormatError(
                f"{path}: frame {i} has {size} values, expected {LAIKAGO_FRAME_WIDTH} "
                "(root xyz, quaternion xyzw, 12 joint angles)"
            )
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in frame):
            raise ClipFormatError(f"{path}: frame {i} has a value that is not a number")
    try:
        array = np.array(frames, dtype=float)
    except OverflowError as exc:  # a JSON integer beyond a float
        raise ClipFormatError(f"{path}: a frame has a number too large for a float") from exc
    if not np.isfinite(array).all():
        raise ClipFormatError(
            f"{path}: frame {int(np.argwhere(~np.isfinite(array))[0, 0])} has a non-finite value"
        )
    if np.abs(array).max() > MAX_SOURCE_VALUE:
        frame = int(np.argwhere(np.abs(array) > MAX_SOURCE_VALUE)[0, 0])
        raise ClipFormatError(
            f"{path}: frame {frame} has a value beyond ±{MAX_SOURCE_VALUE:g} (m or rad)"
        )
    norms = np.linalg.norm(array[:, 3:7], axis=1)
    if (norms < 1e-6).any():
        raise ClipFormatError(f"{path}: frame {int(np.argmin(norms))} has a zero quaternion")
    extra = {k: data[k] for k in ("LoopMode",) if k in data}
    return array, float(duration), extra


class _Laikago:
    """The Laikago in a private pybullet DIRECT client (closed on exit)."""

    def __enter__(self):
        import pybullet
        import pybullet_data

        self.p = pybullet
        self.client = pybullet.connect(pybullet.DIRECT)
        urdf = Path(pybullet_data.getDataPath()).joinpath(*LAIKAGO_URDF)
        self.body = pybullet.loadURDF(str(urdf), physicsClientId=self.client)
        return self

    def __exit__(self, *exc) -> None:
        self.p.disconnect(physicsClientId=self.client)

    def keypoints(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p, c, body = self.p, self.client, self.body
        p.resetBasePositionAndOrientation(body, frame[:3], frame[3:7], physicsClientId=c)
        for joint, angle in zip(_LAIKAGO_JOINTS, frame[7:], strict=True):
            p.resetJointState(body, joint, float(angle), physicsClientId=c)
        links = _LAIKAGO_HIP_LINKS + _LAIKAGO_TOE_LINKS
        states = p.getLinkStates(body, links, computeForwardKinematics=1, physicsClientId=c)
        world = np.array([s[4] for s in states])  # link frame origins = joint positions
        return world[:4], world[4:]


def laikago_keypoints(frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Laikago hip joints and toes (T, 4, 3), world, for motion-imitation frames (T, 19)."""
    with _Laikago() as laikago:
        pairs = [laikago.keypoints(frame) for frame in frames]  # pybullet FK: one per frame
    return np.stack([h for h, _ in pairs]), np.stack([t for _, t in pairs])


@functools.lru_cache(maxsize=4)
def _laikago_lateral_offset(scale: float = RetargetConfig.scale) -> float:
    """A1 hip-to-thigh offset minus the Laikago's (scaled) sideways hip-to-toe offset."""
    from quadmimic.assets.robot.model import load_robot

    # Base upright (its frame is z forward, y up, x left): all joints at zero.
    upright = np.array([0.0, 0.0, 1.0, 0.5, 0.5, 0.5, 0.5] + [0.0] * 12)
    hips, toes = laikago_keypoints(upright[None])
    laikago_side = float(np.abs(toes[0, :, 1] - hips[0, :, 1]).mean())
    return float(np.abs(load_robot().joint_origin[:, 1, 1]).mean() - scale * laikago_side)


def laikago_config(scale: float = RetargetConfig.scale) -> RetargetConfig:
    """The retargeting config for Laikago clips: its toes already sit outside its hips, so
    the sideways offset is the A1's hip-to-thigh offset minus the Laikago's (scaled)."""
    return RetargetConfig(scale=scale, lateral_offset=_laikago_lateral_offset(scale))


def read_motion_imitation(path: str | os.PathLike) -> tuple[Keypoints, dict]:
    """Parse a motion-imitation Laikago clip into hips and toes (source size, its own fps)."""
    path = Path(path)
    frames, duration, extra = _motion_imitation_frames(path)
    hips, toes = laikago_keypoints(frames)
    return Keypoints(hips=hips, toes=toes, fps=1.0 / duration, source=str(path)), extra
