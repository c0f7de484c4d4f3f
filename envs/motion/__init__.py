"""Reference motions: clip schema and files, the packed motion library, built-in clips."""

from quadmimic.envs.motion.clip import (
    CLIP_FORMAT_VERSION,
    MOTION_TYPES,
    ClipFormatError,
    MotionClip,
    load_clip,
    save_clip,
)
from quadmimic.envs.motion.library import MotionLibrary, MotionState

__all__ = [
    "CLIP_FORMAT_VERSION",
    "MOTION_TYPES",
    "ClipFormatError",
    "MotionClip",
    "MotionLibrary",
    "MotionState",
    "load_clip",
    "save_clip",
]
