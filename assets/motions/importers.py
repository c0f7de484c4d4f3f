"""Import real motion files as A1 clips (``bench motions import``).

Formats (sample files of each, and their licences, are kept outside the repository, in
``../shared/motions/`` and the pybullet wheel; everything needed to read them is described
here and in :mod:`quadmimic.assets.motions.deepmimic`). Without ``fmt``,
:func:`detect_format` tells them apart by their content.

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
  The files say nothing about looping: ``--cycles`` / ``--duration`` repeat one as a cycle
  carried forward by its own displacement (``--cycle-offset`` to choose otherwise).
- ``motion-imitation``: the JSON clips of Peng et al. 2020 for the Laikago (``--robot
  laikago``): an object with ``FrameDuration`` (s) and ``Frames``, each frame 19 numbers
  [root xyz, root quaternion xyzw, 12 joint angles FR, FL, RR, RL x (hip, upper, lower)];
  ``LoopMode`` (``Wrap`` or ``Clamp``) and ``EnableCycleOffsetPosition`` / ``Rotation``
  say how ``--cycles`` / ``--duration`` repeat it (:mod:`quadmimic.assets.motions.loops`).
  The values are set directly on ``pybullet_data/laikago/laikago_toes_limits.urdf``, whose
  base frame and joint zeros are not the A1's, so the Laikago's hips and toes are found by
  forward kinematics (:mod:`quadmimic.assets.motions.laikago`), then retargeted like the
  dog; the lateral offset is corrected by the Laikago's own (scaled) hip-to-toe offset,
  since its toes already sit outside its hips.
- ``deepmimic``: the Laikago walk in pybullet's data (``data/motions/laikago_walk.txt``):
  per-frame durations, ``"Loop": "wrap"``, z-up heading +y, motor angles
  (:mod:`quadmimic.assets.motions.deepmimic`).

Looping (``cycles`` or ``duration``) repeats the source cycle before retargeting, so stance
phases that span a join get one foot lock; ``duration`` then cuts the clip to that length.
Any problem with a file raises :class:`ClipFormatError` naming the file and what is wrong.
"""

from __future__ import annotations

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
from quadmimic.assets.motions.deepmimic import read_deepmimic
from quadmimic.assets.motions.laikago import (
    LAIKAGO_FRAME_WIDTH,
    laikago_config,
    laikago_keypoints,
)
from quadmimic.assets.motions.loops import LoopSpec, cycles_for, head, loop_keypoints
from quadmimic.assets.motions.retarget import Keypoints, RetargetConfig, retarget_keypoints
from quadmimic.assets.validation import require_finite_range

__all__ = ["import_motion", "laikago_config", "read_dog_keypoints", "read_motion_imitation"]

FORMATS = ("dog-keypoints", "motion-imitation", "deepmimic")
ROBOTS = ("laikago",)
IMPORTER_VERSION = 5
"""Recorded in every imported clip's info: 2 added loops, DeepMimic files and reach limits; 3 keeps
every non-foot geom clear of the floor under the quality check's sag; 4 puts held (standing)
poses' feet under their hips and keeps them clear as they settle on the servos; 5 moves the
stance locks of planted feet of a pair or a side apart (``RetargetConfig.stance_gap``)."""
CYCLE_OFFSETS = ("file", "none", "position", "heading")
"""``file``: what the file says (dog captures: position); ``heading``: position and turn."""
MAX_DURATION = 3600.0
"""s: an hour of looped motion is beyond any evaluation (and 216,000 frames at 60 Hz)."""
DOG_FPS = 60.0
DOG_CLIPS_INFO = "dog_clips_info.txt"
DOG_NUM_KEYPOINTS = 27
# Upstream lists FR, RR, FL, RL; these are reordered to the A1's FR, FL, RR, RL.
DOG_HIPS = (6, 11, 16, 20)
DOG_TOES = (10, 15, 19, 23)
FRAME_DURATION_RANGE = (1.0 / FPS_RANGE[1], 1.0 / FPS_RANGE[0])
"""s per frame: the clip format's fps range, 1 Hz to 1 kHz."""
MAX_SOURCE_VALUE = MAX_ROOT_DISTANCE
"""Any coordinate or angle of a source file: metres from the origin bound everything."""


def detect_format(path: str | os.PathLike) -> str:
    """The format of a motion file from its content: JSON with ``FrameDuration`` is
    motion-imitation, JSON whose frames carry their own durations (``Loop``) is DeepMimic,
    comma-separated rows are dog keypoints."""
    path = Path(path)
    text = _read_text(path)
    if not text.lstrip().startswith("{"):
        return "dog-keypoints"
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise ClipFormatError(f"{path}: looks like JSON but does not parse ({exc})") from exc
    if isinstance(data, dict) and "FrameDuration" in data:
        return "motion-imitation"
    if isinstance(data, dict) and "Frames" in data and "Loop" in data:
        return "deepmimic"
    raise ClipFormatError(
        f"{path}: cannot tell its format (JSON without 'FrameDuration' or 'Loop'); "
        f"pass --format ({', '.join(FORMATS)})"
    )


def _loop_spec(file_loop: LoopSpec | None, cycle_offset: str, source: str) -> LoopSpec:
    if cycle_offset not in CYCLE_OFFSETS:
        raise ValueError(f"unknown cycle offset {cycle_offset!r} (known: {CYCLE_OFFSETS})")
    if cycle_offset == "file":
        return file_loop or LoopSpec("wrap", offset_position=True)
    if file_loop is not None and file_loop.mode != "wrap":
        raise ClipFormatError(f"{source}: the clip does not loop (loop mode {file_loop.mode!r})")
    return LoopSpec("wrap", cycle_offset != "none", cycle_offset == "heading")


def _read(path: Path, fmt: str, robot: str | None) -> tuple[Keypoints, dict, LoopSpec | None]:
    if fmt == "dog-keypoints":
        if robot is not None:
            raise ValueError(f"--robot applies to Laikago files, not {fmt}")
        return read_dog_keypoints(path), {}, None
    robot = robot or "laikago"
    if robot not in ROBOTS:
        raise ValueError(f"unknown robot {robot!r} for {fmt} clips (supported: {ROBOTS})")
    if fmt == "deepmimic":
        return read_deepmimic(path)
    keypoints, info = read_motion_imitation(path)
    return keypoints, info, motion_imitation_loop(info)


def import_motion(
    path: str | os.PathLike,
    fmt: str | None = None,
    robot: str | None = None,
    motion_type: str = "imported",
    name: str | None = None,
    config: RetargetConfig | None = None,
    trim: str | tuple[int, int | None] | None = None,
    cycles: int | None = None,
    duration: float | None = None,
    cycle_offset: str = "file",
) -> MotionClip:
    """Read ``path`` in format ``fmt`` (None: :func:`detect_format`) and retarget it.

    ``trim`` keeps source frames ``[start, end)`` (``end`` None: to the end); ``"auto"``
    takes them from ``dog_clips_info.txt`` beside the file (its trim points; a session
    without any is kept whole). ``cycles`` repeats a looping clip that many times,
    ``duration`` (s) as often as needed and cuts it to that length; ``cycle_offset``
    overrides the file's cycle offsets (:data:`CYCLE_OFFSETS`).
    """
    path = Path(path)
    fmt = detect_format(path) if fmt is None else fmt
    if fmt not in FORMATS:
        raise ClipFormatError(f"{path}: unknown format {fmt!r} (known: {', '.join(FORMATS)})")
    if motion_type not in MOTION_TYPES:
        raise ValueError(f"unknown motion type {motion_type!r} (known: {', '.join(MOTION_TYPES)})")
    if cycles is not None and duration is not None:
        raise ValueError("give --cycles or --duration, not both")
    if duration is not None:
        require_finite_range("--duration", duration, 0.0, MAX_DURATION, "s", lo_open=True)
    keypoints, info, file_loop = _read(path, fmt, robot)
    if fmt != "dog-keypoints":
        config = config or laikago_config()
    clip_name = name or _default_name(path)
    if trim is not None:
        start, end = read_trim_points(path) if trim == "auto" else trim
        keypoints = _trimmed(keypoints, start, end)
        info["source_frames"] = [start, end]
    if cycles is not None or duration is not None:
        spec = _loop_spec(file_loop, cycle_offset, str(path))
        count = cycles if cycles is not None else cycles_for(keypoints, duration)
        keypoints, info["loop"] = loop_keypoints(keypoints, spec, count)
    elif file_loop is not None:
        info["loop"] = {**file_loop.to_json(), "cycles": 1}
    info = {
        "source_file": path.name,
        "source_format": fmt,
        "importer_version": IMPORTER_VERSION,
        **info,
    }
    if fmt != "dog-keypoints":
        info["source_robot"] = robot or "laikago"
    clip = retarget_keypoints(keypoints, clip_name, motion_type, config, info).clip
    return clip if duration is None else head(clip, duration)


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
            hint = (
                " (its frames carry their own durations: a DeepMimic file? use --format "
                "deepmimic, or leave --format out)"
                if key == "FrameDuration" and "Loop" in data
                else ""
            )
            raise ClipFormatError(f"{path}: missing key {key!r}{hint}")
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
    mode = extra.get("LoopMode", "Clamp")
    if not isinstance(mode, str) or mode.lower() not in ("wrap", "clamp"):
        raise ClipFormatError(f"{path}: 'LoopMode' must be 'Wrap' or 'Clamp', got {mode!r}")
    for key in ("EnableCycleOffsetPosition", "EnableCycleOffsetRotation"):
        if key in data:
            if not isinstance(data[key], bool):
                raise ClipFormatError(f"{path}: {key!r} must be true or false, got {data[key]!r}")
            extra[key] = data[key]
    return array, float(duration), extra


def read_motion_imitation(path: str | os.PathLike) -> tuple[Keypoints, dict]:
    """Parse a motion-imitation Laikago clip into hips and toes (source size, its own fps)."""
    path = Path(path)
    frames, duration, extra = _motion_imitation_frames(path)
    hips, toes = laikago_keypoints(frames)
    return Keypoints(hips=hips, toes=toes, fps=1.0 / duration, source=str(path)), extra


def motion_imitation_loop(info: dict) -> LoopSpec:
    """The loop a motion-imitation clip declares (its ``LoopMode`` and cycle offsets)."""
    return LoopSpec(
        "wrap" if str(info.get("LoopMode", "Clamp")).lower() == "wrap" else "clamp",
        bool(info.get("EnableCycleOffsetPosition", False)),
        bool(info.get("EnableCycleOffsetRotation", False)),
    )
