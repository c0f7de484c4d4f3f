from __future__ import annotations

from pathlib import Path

import pytest

from quadmimic.benchmark.cli import main
from tests.benchmark.test_train_cli import TINY


@pytest.fixture(scope="session")
def cli_trained(build_once) -> Path:
    """``bench train`` (in-process) of the tiny CLI config, once per session for the CLI tests
    that read or damage a trained run. Read-only: copy it before use."""

    def build(folder: Path) -> None:
        assert main(["train", *TINY, "--run-dir", str(folder / "run")]) == 0

    return build_once("cli_trained", build) / "run"
