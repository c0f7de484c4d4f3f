from __future__ import annotations

import pytest

from quadmimic.experiments.grid import RunRequest, run
from quadmimic.reports.rerun_rollout import write_recordings


@pytest.fixture(scope="session")
def smoke_home(tmp_path_factory):
    """A data directory with the friction_sweep smoke grid and its recordings, trained once
    for the HTML report's tests (the page's and the browser's)."""
    home = tmp_path_factory.mktemp("smoke_home")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("QUADMIMIC_HOME", str(home))
        run(RunRequest("friction_sweep", "smoke"), after_cell=write_recordings)
    return home
