from __future__ import annotations

from pathlib import Path

import pytest

from quadmimic.agents.trainer import train
from tests.agents.checkpoint_helpers import tiny_config


@pytest.fixture(scope="session")
def tiny_run(build_once) -> Path:
    """``tiny_config()`` trained to its end, final evaluation included: built once per session
    for every module that starts from it. Read-only: copy it (``copy_run``) before use."""

    def build(folder: Path) -> None:
        train(tiny_config(), folder / "run", progress=False)

    return build_once("tiny_run", build) / "run"
