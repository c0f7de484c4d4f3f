from __future__ import annotations

from pathlib import Path

import pytest

from quadmimic.experiments.grid import RunRequest, run
from quadmimic.reports.rerun_rollout import write_recordings


@pytest.fixture(scope="session")
def smoke_home(build_once) -> Path:
    """A data directory with the friction_sweep smoke grid and its recordings, trained once
    per session (whichever xdist worker gets there first) for the HTML report's tests (the
    page's and the browser's). Only ``tests/reports/test_html.py``'s first test writes in it:
    its report, into ``reports/`` (a report inside the data directory is what it checks)."""

    def build(home: Path) -> None:
        with pytest.MonkeyPatch.context() as patch:
            patch.setenv("QUADMIMIC_HOME", str(home))
            run(RunRequest("friction_sweep", "smoke"), after_cell=write_recordings)

    return build_once("smoke_home", build)
