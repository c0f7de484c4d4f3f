"""The A1 motion-imitation task and its simulator backends.

>>> from quadmimic.envs import make, MotionLibrary
>>> from quadmimic.assets.motions.builtin import trot_clip
>>> env = make("a1_imitation", MotionLibrary([trot_clip()]), num_envs=8)
"""

from quadmimic.assets.motions.clip import ClipFormatError, MotionClip, load_clip, save_clip
from quadmimic.envs.batched_env import BatchedImitationEnv, StepResult
from quadmimic.envs.config import ConfigError, RewardConfig, SimConfig, TaskConfig, override
from quadmimic.envs.motion_library import MotionLibrary
from quadmimic.envs.observation import ObservationLayout
from quadmimic.envs.registry import ENVIRONMENTS, default_config, make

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
