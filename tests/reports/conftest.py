from __future__ import annotations

import json
from pathlib import Path

import pytest

from quadmimic.experiments.grid import RunRequest, run
from quadmimic.reports.rerun_rollout import write_recordings

SMOKE_RESULT = "smoke_home.result.json"


@pytest.fixture(scope="session")
def smoke_home(build_once) -> Path:
    """A data directory with the friction_sweep smoke grid and its recordings, trained once
    per session (whichever xdist worker gets there first) for the report's tests (the
    markdown's, the page's and the browser's). Only ``tests/reports/test_html.py``'s first test
    writes in it: its report, into ``reports/`` (a report inside the data directory is what it
    checks). ``SMOKE_RESULT`` beside it holds what that first ``run`` returned."""

    def build(home: Path) -> None:
        with pytest.MonkeyPatch.context() as patch:
            patch.setenv("QUADMIMIC_HOME", str(home))
            result = run(RunRequest("friction_sweep", "smoke"), after_cell=write_recordings)
        (home.parent / SMOKE_RESULT).write_text(json.dumps(result))

    return build_once("smoke_home", build)
