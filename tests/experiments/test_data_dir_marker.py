"""One registry, two data directories: a worker on a data directory the grid was not
registered with refuses in one line; workers on the same one share the grid.

SQLite always; PostgreSQL too when ``QUADMIMIC_TEST_POSTGRES`` names a server (see
``tests/experiments/test_workers.py``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from quadmimic.assets.storage import DATA_DIR_ID, DataDirError, data_dir_id
from quadmimic.experiments.grid import HOST_ATTR, KEY_ATTR, SUMMARY_ATTR, grid_name
from quadmimic.experiments.queue import bind_data_dir, open_storage
from tests.bench_in_process import run_bench
from tests.experiments.test_workers import _postgres_url

GRID = ["obs_window", "--preset", "smoke", "--seeds", "1", "--heartbeat", "1"]
TIMEOUT_S = 600


# The PostgreSQL queue runs the same worker processes as SQLite's, at twice the training: it
# runs nightly (a server in the workflow), SQLite's in the default run.
@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=pytest.mark.slow)])
def storage_url(request, tmp_path):
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'registry.db'}"
    if not os.environ.get("QUADMIMIC_TEST_POSTGRES"):
        pytest.skip("QUADMIMIC_TEST_POSTGRES not set (no PostgreSQL server to test against)")
    return _postgres_url()


def _bench(*args: str) -> list[str]:
    return [sys.executable, "-m", "quadmimic.benchmark.cli", *args]


def _env(home: Path) -> dict[str, str]:
    return {**os.environ, "QUADMIMIC_HOME": str(home)}


def _run(*args: str, home: Path) -> subprocess.CompletedProcess:
    """``bench ARGS`` on data directory ``home``, in the test process (registering, listing,
    a refusal: nothing the check needs a process of its own for; the two workers sharing the
    grid are processes)."""
    return run_bench(*args, home=home, timeout_s=TIMEOUT_S)


def _study(url: str) -> optuna.Study:
    name = grid_name("obs_window", "smoke", 1, "mujoco")
    return optuna.load_study(study_name=name, storage=open_storage(url, heartbeat_s=1))


def test_the_first_opener_binds_the_study_and_a_foreign_directory_is_refused(tmp_path, monkeypatch):
    url = f"sqlite:///{tmp_path / 'registry.db'}"
    study = optuna.create_study(study_name="s", storage=open_storage(url))
    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path / "a"))
    own = bind_data_dir(study)
    assert (tmp_path / "a" / DATA_DIR_ID).read_text().strip() == own == data_dir_id()
    assert study.user_attrs[DATA_DIR_ID] == own
    assert bind_data_dir(study) == own  # the same directory again: accepted, unchanged

    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path / "b"))
    with pytest.raises(DataDirError, match=f"{tmp_path / 'b'}.*no {DATA_DIR_ID} file"):
        bind_data_dir(study)
    (tmp_path / "b").mkdir(exist_ok=True)
    (tmp_path / "b" / DATA_DIR_ID).write_text("another-id\n")
    with pytest.raises(DataDirError, match="another-id"):
        bind_data_dir(study)
    assert not (tmp_path / "b" / "runs").exists()


def test_a_worker_on_another_data_directory_refuses_and_one_on_the_same_shares_the_grid(
    storage_url, tmp_path
):
    shared, other = tmp_path / "shared", tmp_path / "other"
    out = _run("run", *GRID, "--workers", "0", "--storage", storage_url, home=shared)
    assert out.returncode == 0, out.stderr[-3000:]
    marker = (shared / DATA_DIR_ID).read_text().strip()
    assert _study(storage_url).user_attrs[DATA_DIR_ID] == marker

    refused = _run("worker", *GRID, "--storage", storage_url, home=other)
    assert "Traceback" not in refused.stderr, refused.stderr[-3000:]
    lines = [line for line in refused.stderr.splitlines() if line.strip()]
    assert refused.returncode == 2 and len(lines) == 1, refused.stderr[-3000:]
    assert lines[0].startswith("bench: error: data directory ") and str(other) in lines[0]
    assert "mount" in lines[0]
    study = _study(storage_url)
    assert {t.state for t in study.trials} == {TrialState.WAITING}  # nothing was claimed
    assert not (other / "runs").exists()

    # Two workers on the shared directory: every cell done once, each with host and summary.
    workers = [
        subprocess.Popen(
            _bench("worker", *GRID, "--storage", storage_url),
            env=_env(shared),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    for worker in workers:
        _, err = worker.communicate(timeout=TIMEOUT_S)
        assert worker.returncode == 0, err[-3000:]
    study = _study(storage_url)
    complete = [t for t in study.trials if t.state == TrialState.COMPLETE]
    keys = Counter(t.user_attrs[KEY_ATTR] for t in complete)
    assert len(keys) == len(study.trials) and set(keys.values()) == {1}, keys
    for trial in complete:
        assert trial.user_attrs[HOST_ATTR]
        assert trial.user_attrs[SUMMARY_ATTR]["eval/clips"] >= 1
        assert (shared / "runs" / trial.user_attrs[KEY_ATTR] / "config.json").exists()

    # bench list names the host of the done cells; on the other directory, the missing runs.
    listing = _run("list", "--storage", storage_url, home=shared)
    assert listing.returncode == 0, listing.stderr[-3000:]
    assert f"{len(keys)}/{len(keys)} cells done ({len(keys)} on " in listing.stdout
    assert "without a run here" not in listing.stdout
    elsewhere = _run("list", "--storage", storage_url, home=other)
    assert elsewhere.returncode == 0, elsewhere.stderr[-3000:]
    assert f"{len(keys)} done cell(s) without a run here" in elsewhere.stdout
    assert "registered with another data directory" in elsewhere.stdout
