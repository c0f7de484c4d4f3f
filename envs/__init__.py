"""The A1 motion-imitation task and its simulator backends.

>>> from quadmimic.envs import make, MotionLibrary
>>> from quadmimic.envs.motion.builtin import trot_clip
>>> env = make("a1_imitation", MotionLibrary([trot_clip()]), num_envs=8)
"""

from quadmimic.envs.batched_env import BatchedImitationEnv, StepResult
from quadmimic.envs.config import ConfigError, RewardConfig, SimConfig, TaskConfig, override
from quadmimic.envs.motion import ClipFormatError, MotionClip, MotionLibrary, load_clip, save_clip
from quadmimic.envs.registry import ENVIRONMENTS, default_config, make
from quadmimic.envs.task import ObservationLayout

__all__ = [
    "ENVIRONMENTS",
    "BatchedImitationEnv",
    "ClipFormatError",
    "ConfigError",
    "MotionClip",
    "MotionLibrary",
    "ObservationLayout",
    "RewardConfig",
    "SimConfig",
    "StepResult",
    "TaskConfig",
    "default_config",
    "load_clip",
    "make",
    "override",
    "save_clip",
]
