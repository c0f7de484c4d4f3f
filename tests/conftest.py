from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from quadmimic.assets.motions.builtin import stand_clip, trot_clip
from quadmimic.envs.backends import available_backends, engine_backends
from quadmimic.envs.motion_library import MotionLibrary

SHARED = Path(__file__).resolve().parents[2] / "shared"
# The contract suite runs on every physics engine (warp, MuJoCo's physics on a Warp device,
# has its own tests: tests/envs/backends/test_warp_backend.py).
BACKENDS = engine_backends()
# Plus the warp backend where mujoco_warp is installed: the termination and friction tests.
WITH_WARP = BACKENDS + (["warp"] if available_backends()["warp"] else [])


@pytest.fixture(autouse=True)
def _isolated_home(tmp_path_factory, monkeypatch):
    """Tests never touch the user's ~/.quadmimic."""
    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path_factory.mktemp("quadmimic_home")))


@pytest.fixture(scope="session")
def motions() -> MotionLibrary:
    """Clip 0: standing still; clip 1: a 0.5 m/s trot. Both 10 s at 60 Hz."""
    return MotionLibrary([stand_clip(), trot_clip()])


@pytest.fixture(scope="session")
def shared_motions() -> Path:
    """The real motion files: ``$QUADMIMIC_REAL_MOTIONS``, else ``shared/motions`` beside
    the checkout (the ``real`` dataset's setting)."""
    path = Path(os.environ.get("QUADMIMIC_REAL_MOTIONS") or SHARED / "motions")
    if not path.is_dir():
        pytest.skip(f"shared motion data not found at {path} (set QUADMIMIC_REAL_MOTIONS)")
    return path


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


os.environ.setdefault("MUJOCO_GL", "egl")
