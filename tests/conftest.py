from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from quadmimic.assets.motions.builtin import stand_clip, trot_clip
from quadmimic.assets.storage import file_lock
from quadmimic.envs.backends import available_backends, engine_backends
from quadmimic.envs.motion_library import MotionLibrary

SHARED = Path(__file__).resolve().parents[2] / "shared"
# The contract suite runs on every physics engine (warp, MuJoCo's physics on a Warp device,
# has its own tests: tests/envs/backends/test_warp_backend.py).
BACKENDS = engine_backends()
# Plus the warp backend where mujoco_warp is installed: the termination and friction tests.
WITH_WARP = BACKENDS + (["warp"] if available_backends()["warp"] else [])


# The modules of half a minute or more on one worker (2026-12-20, `-n 2`; each figure depends
# on what runs beside it): the learning run about 80 s, the real build about 70 s, the worker
# processes 45-90 s, then 25-70 s each (Warp's only with the gpu extra). They run first,
# longest first: a long module drawn last leaves one worker alone with it while the other
# idles (the learning run did, for 3 of the suite's 12 min). Within each group the order
# stays pytest-randomly's shuffle.
LONG_MODULES = (
    "tests/agents/test_learning.py",
    "tests/assets/motions/test_real.py",
    "tests/experiments/test_workers.py",
    "tests/experiments/test_data_dir_marker.py",
    "tests/agents/test_checkpoint_resume.py",
    "tests/agents/test_resume.py",
    "tests/envs/backends/test_warp_backend.py",
    "tests/experiments/test_sweep.py",
    "tests/agents/test_checkpoint_payloads.py",
    "tests/experiments/test_registry_concurrency.py",
    "tests/assets/motions/test_retarget.py",
)


def pytest_configure(config: pytest.Config) -> None:
    # pytest-xdist's `--dist loadscope` hands out modules by their number of tests, most first,
    # unless told not to: the order below (long modules first) is what it should follow.
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Long modules first (a stable sort, so a random order stays random within groups)."""
    rank = {path: i for i, path in enumerate(LONG_MODULES)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::", 1)[0], len(rank)))


@pytest.fixture(autouse=True)
def _isolated_home(tmp_path_factory, monkeypatch):
    """Tests never touch the user's ~/.quadmimic."""
    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path_factory.mktemp("quadmimic_home")))


@pytest.fixture(scope="session")
def build_once(tmp_path_factory) -> Callable[[str, Callable[[Path], object]], Path]:
    """``build_once(name, build)``: a folder that ``build(folder)`` fills once per test session.

    Expensive setup (a trained run, a smoke grid) is shared by every module that needs it and,
    under pytest-xdist, by every worker: the first to ask builds under a file lock, the others
    wait on it and reuse the folder. Users must treat the folder as read-only (copy it to
    change it). Without xdist it lives in the session's base temp dir; with xdist in the one
    above the workers' (the controller's, unique to this session). The build sees a data
    directory of its own, whichever test happened to ask first.
    """
    base = tmp_path_factory.getbasetemp()
    root = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "built_once"

    def get(name: str, build: Callable[[Path], object]) -> Path:
        folder, done = root / name, root / f"{name}.done"
        with file_lock(root / f"{name}.lock"):
            if not done.exists():
                shutil.rmtree(folder, ignore_errors=True)  # a build that failed part-way
                folder.mkdir(parents=True)
                with pytest.MonkeyPatch.context() as patch:
                    patch.setenv("QUADMIMIC_HOME", str(root / f"{name}.home"))
                    build(folder)
                done.touch()
        return folder

    return get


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


REAL_CACHE_ENV = "QUADMIMIC_TEST_REAL_CACHE"
"""A data directory for the tests' ``real`` build, kept between runs (``.ci/run`` names its
own, whose smoke step then finds the dataset built)."""


@pytest.fixture(scope="session")
def real_home(build_once, shared_motions) -> Path:
    """A data directory with the ``real`` dataset built from ``shared_motions``, once per
    session (its 15 imports are minutes). Read-only: copy it to change it.

    With ``$QUADMIMIC_TEST_REAL_CACHE`` set, the build goes into that data directory and a
    build already there is reused while its sources and the importer's version are those of
    this checkout (``build_real`` checks both, as it does for any data directory)."""
    from quadmimic.assets.motions import real

    cache = os.environ.get(REAL_CACHE_ENV)

    def build_into(home: Path) -> None:
        with pytest.MonkeyPatch.context() as patch:
            patch.setenv("QUADMIMIC_HOME", str(home))
            patch.setenv(real.REAL_MOTIONS_ENV, str(shared_motions))
            real.build_real()

    if cache:
        build_once("real_home_cached", lambda _: build_into(Path(cache)))
        return Path(cache)
    return build_once("real_home", build_into)


SMOKE_RESULT = "smoke_home.result.json"


@pytest.fixture(scope="session")
def smoke_home(build_once) -> Path:
    """A data directory with the friction_sweep smoke grid and its recordings, trained once
    per session (whichever xdist worker gets there first) for the report's tests (the
    markdown's, the page's and the browser's) and those that read its registry. Only
    ``tests/reports/test_html.py``'s first test writes in it: its report, into ``reports/`` (a
    report inside the data directory is what it checks). ``SMOKE_RESULT`` beside it holds what
    that first ``run`` returned."""

    from quadmimic.experiments.grid import RunRequest, run
    from quadmimic.reports.rerun_rollout import write_recordings

    def build(home: Path) -> None:
        with pytest.MonkeyPatch.context() as patch:
            patch.setenv("QUADMIMIC_HOME", str(home))
            result = run(RunRequest("friction_sweep", "smoke"), after_cell=write_recordings)
        (home.parent / SMOKE_RESULT).write_text(json.dumps(result))

    return build_once("smoke_home", build)


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


os.environ.setdefault("MUJOCO_GL", "egl")
