"""DeepMimic-style motion files of the Laikago (``--format deepmimic``).

The one such file this reads is ``pybullet_data/data/motions/laikago_walk.txt`` (shipped in
the pybullet wheel; pybullet's ``deep_mimic/env/testLaikago.py`` plays it). Layout:

- a JSON object with ``"Loop"`` (``"wrap"``: one cycle that repeats; ``"none"`` /
  ``"clamp"``: plays once) and ``"Frames"``; optional ``EnableCycleOffsetPosition`` /
  ``EnableCycleOffsetRotation`` booleans (DeepMimic's defaults: position on, rotation off);
- each frame 20 numbers: **its duration** (s, the time to the next frame; the last frame's is
  not used), root position xyz, root quaternion **xyzw**, 12 motor angles FR, FL, RR, RL x
  (hip, upper, lower);
- axes: the world is **z-up** (the root is ~0.48 m up) and the walk heads **+y**; the
  quaternion is that of ``laikago.urdf``'s base (upright it is (0, 0.707, 0.707, 0): a half
  turn about (0, 1, 1), the pose pybullet's Laikago examples load it in). Read as wxyz
  instead, the toes end up 0.2-0.6 m above the ground; as xyzw they touch it, stance toes
  still (0.05 m/s) while swing toes move at 0.6 m/s;
- motor angles map to URDF angles as ``direction * angle + offset``, direction -1 for the
  right hips, offsets (0, -0.7, 0.7) per leg (:func:`quadmimic.assets.motions.laikago.
  motor_to_urdf`).

Frames with unequal durations are resampled to the clip frame rate (linear, on the Laikago's
hip and toe positions); equal durations keep the source rate, which the retargeting resamples.
The cycle lasts the durations of all frames but the last (the last frame is the first of the
next cycle), as pybullet's ``MotionCaptureData.getCycleTime`` has it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from quadmimic.assets.motions.clip import FPS_RANGE, MAX_FRAMES, ClipFormatError
from quadmimic.assets.motions.laikago import laikago_keypoints, motor_to_urdf
from quadmimic.assets.motions.loops import LoopSpec
from quadmimic.assets.motions.retarget import Keypoints
from quadmimic.assets.motions.retarget_filters import resample_times
from quadmimic.assets.validation import require_finite_range

DEEPMIMIC_FRAME_WIDTH = 20
"""duration, root xyz, root quaternion xyzw, 12 motor angles."""
DURATION_RANGE = (1.0 / FPS_RANGE[1], 1.0 / FPS_RANGE[0])
"""s per frame: the clip format's fps range, 1 Hz to 1 kHz."""
MAX_VALUE = 1e4
"""Any coordinate or angle: metres from the origin bound everything (the clip format's)."""
_LOOP_MODES = {"wrap": "wrap", "none": "clamp", "clamp": "clamp"}


def _read_json(path: Path) -> dict:
    if not path.is_file():
        raise ClipFormatError(f"{path}: no such file")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ClipFormatError(f"{path}: not a DeepMimic JSON file ({exc})") from exc
    if not isinstance(data, dict) or "Frames" not in data:
        raise ClipFormatError(f"{path}: expected a JSON object with 'Frames' (DeepMimic)")
    return data


def _flag(path: Path, data: dict, key: str, default: bool) -> bool:
    value = data.get(key, default)
    if not isinstance(value, bool):
        raise ClipFormatError(f"{path}: {key!r} must be true or false, got {value!r}")
    return value


def deepmimic_loop(path: Path, data: dict) -> LoopSpec:
    """The loop of a DeepMimic file: its ``Loop`` mode and cycle-offset switches."""
    mode = data.get("Loop", "none")
    if not isinstance(mode, str) or mode.lower() not in _LOOP_MODES:
        raise ClipFormatError(
            f"{path}: 'Loop' must be one of {', '.join(_LOOP_MODES)}, got {mode!r}"
        )
    return LoopSpec(
        _LOOP_MODES[mode.lower()],
        _flag(path, data, "EnableCycleOffsetPosition", True),
        _flag(path, data, "EnableCycleOffsetRotation", False),
    )


def deepmimic_frames(path: str | Path) -> tuple[np.ndarray, np.ndarray, LoopSpec]:
    """Parse and check a DeepMimic Laikago file: frame times (T,) from 0 s, frames (T, 19) as
    motion-imitation frames (root xyz, quaternion xyzw, URDF angles), and its loop."""
    path = Path(path)
    data = _read_json(path)
    loop = deepmimic_loop(path, data)
    frames = data["Frames"]
    if not isinstance(frames, list) or not 2 <= len(frames) <= MAX_FRAMES:
        raise ClipFormatError(f"{path}: 'Frames' must be a list of 2 to {MAX_FRAMES} frames")
    for i, frame in enumerate(frames):
        if not isinstance(frame, list) or len(frame) != DEEPMIMIC_FRAME_WIDTH:
            size = len(frame) if isinstance(frame, list) else type(frame).__name__
            raise ClipFormatError(
                f"{path}: frame {i} has {size} values, expected {DEEPMIMIC_FRAME_WIDTH} "
                "(duration, root xyz, quaternion xyzw, 12 joint angles: the Laikago's layout; "
                "other robots' DeepMimic files are not supported)"
            )
        for j, value in enumerate(frame):
            lo, hi, why = (
                (*DURATION_RANGE, "s: the clip format's 1 Hz to 1 kHz")
                if j == 0 and i < len(frames) - 1
                else (-MAX_VALUE, MAX_VALUE, "m or rad: metres from the origin bound all")
            )
            require_finite_range(
                f"{path}: frame {i} value {j}", value, lo, hi, why, error=ClipFormatError
            )
    array = np.array(frames, dtype=float)
    norms = np.linalg.norm(array[:, 4:8], axis=1)
    if (norms < 1e-6).any():
        raise ClipFormatError(f"{path}: frame {int(np.argmin(norms))} has a zero quaternion")
    times = np.concatenate([[0.0], np.cumsum(array[:-1, 0])])
    converted = np.concatenate(
        [array[:, 1:4], array[:, 4:8] / norms[:, None], motor_to_urdf(array[:, 8:])], axis=1
    )
    return times, converted, loop


def read_deepmimic(path: str | Path, fps: float = 60.0) -> tuple[Keypoints, dict, LoopSpec]:
    """Hips and toes of a DeepMimic Laikago file (source size; its own rate when the frame
    durations are equal, else resampled to ``fps``), its info and its loop."""
    path = Path(path)
    times, frames, loop = deepmimic_frames(path)
    hips, toes = laikago_keypoints(frames)
    steps = np.diff(times)
    if np.ptp(steps) <= 1e-9 * steps.max():
        rate = 1.0 / float(steps.mean())
    else:
        rate = fps
        hips, toes = (resample_times(x, times, fps) for x in (hips, toes))
    info = {"source_frame_durations": [float(steps.min()), float(steps.max())]}
    if not math.isfinite(rate):
        raise ClipFormatError(f"{path}: frame durations give no frame rate")
    return Keypoints(hips, toes, rate, str(path)), info, loop
