"""Several ``bench worker`` processes share one grid through an optuna storage.

Runs against a local SQLite file, and against PostgreSQL when ``QUADMIMIC_TEST_POSTGRES``
names a server (``.ci/run`` starts one): a URL like
``postgresql+psycopg://user@127.0.0.1:5432/postgres``; each test gets a fresh database.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from collections import Counter

import optuna
import pandas as pd
import pytest
from optuna.trial import TrialState

from quadmimic.experiments.grid import KEY_ATTR, RunRequest, grid_name, prepare
from quadmimic.experiments.queue import open_storage
from tests.bench_in_process import run_bench

GRID = ["obs_window", "--preset", "smoke", "--seeds", "2", "--heartbeat", "1"]
# The killed worker's grid: one seed, two cells (the victim's and one more), each trained once.
KILLED_GRID = ["obs_window", "--preset", "smoke", "--seeds", "1", "--heartbeat", "1"]
SMOKE_ITERATIONS = 4


def _postgres_url() -> str:
    base = os.environ["QUADMIMIC_TEST_POSTGRES"]
    import psycopg

    name = f"quadmimic_test_{uuid.uuid4().hex[:10]}"
    plain = base.replace("postgresql+psycopg://", "postgresql://")
    with psycopg.connect(plain, autocommit=True) as conn:
        conn.execute(f"CREATE DATABASE {name}")
    return base.rsplit("/", 1)[0] + f"/{name}"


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


def _run_bench(*args: str) -> subprocess.CompletedProcess:
    """``bench ARGS`` to its end, its output captured."""
    return subprocess.run(_bench(*args), capture_output=True, text=True, timeout=600)


def _study(url: str, seeds: int = 2) -> optuna.Study:
    name = grid_name("obs_window", "smoke", seeds, "mujoco")
    return optuna.load_study(study_name=name, storage=open_storage(url, heartbeat_s=1))


def _assert_each_cell_done_once(study: optuna.Study, cells: int = 4) -> None:
    complete = [t for t in study.trials if t.state == TrialState.COMPLETE]
    keys = Counter(t.user_attrs[KEY_ATTR] for t in complete)
    assert len(keys) == cells and set(keys.values()) == {1}, keys


def _assert_metrics_once(run_dir) -> None:
    metrics = pd.read_csv(run_dir / "metrics.csv")
    assert metrics["iteration"].tolist() == list(range(1, SMOKE_ITERATIONS + 1))


# `bench run --workers 2` on SQLite is what `.ci/run` does with the smoke grid of every
# experiment; two `bench worker` processes sharing one grid are tests/experiments/
# test_data_dir_marker.py's, by default. This one runs nightly.
@pytest.mark.slow
def test_two_workers_complete_a_four_cell_grid(storage_url, tmp_path):
    out = _run_bench("run", *GRID, "--workers", "2", "--storage", storage_url, "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    study = _study(storage_url)
    _assert_each_cell_done_once(study)
    assert not [t for t in study.trials if t.state == TrialState.FAIL]
    # Each cell trained exactly once: one "trained" line per cell across both workers.
    assert out.stderr.count("(trained;") == 4, out.stderr[-3000:]
    runs = os.environ["QUADMIMIC_HOME"] + "/runs"
    for trial in study.trials:
        _assert_metrics_once(__import__("pathlib").Path(runs) / trial.user_attrs[KEY_ATTR])


def test_a_killed_workers_cell_is_finished_by_another(storage_url):
    request = RunRequest("obs_window", "smoke", seeds=1, storage=storage_url, heartbeat_s=1)
    prepare(request)  # the grid exists before any worker starts (SQLite schema race)
    first = subprocess.Popen(
        _bench("worker", *KILLED_GRID, "--storage", storage_url),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    study = _study(storage_url, seeds=1)
    runs = __import__("pathlib").Path(os.environ["QUADMIMIC_HOME"]) / "runs"
    victim = None
    deadline = time.time() + 300
    while time.time() < deadline and victim is None:
        for trial in study.get_trials(states=(TrialState.RUNNING,)):
            metrics = runs / trial.user_attrs[KEY_ATTR] / "metrics.csv"
            if metrics.exists() and metrics.read_text().count("\n") >= 2:  # mid-training
                victim = trial
        time.sleep(0.05)
    assert victim is not None, "the first worker never got mid-cell"
    os.kill(first.pid, signal.SIGKILL)
    first.wait()

    # The finishing worker runs in this process (the one killed had to be a process of its own).
    second = run_bench(
        "worker", *KILLED_GRID, "--storage", storage_url, home=os.environ["QUADMIMIC_HOME"]
    )
    assert second.returncode == 0, second.stderr[-3000:]
    study = _study(storage_url, seeds=1)
    _assert_each_cell_done_once(study, cells=2)
    states = {t.number: t.state for t in study.trials}
    assert states[victim.number] == TrialState.FAIL  # marked stale, then retried
    retried = [
        t
        for t in study.trials
        if t.user_attrs[KEY_ATTR] == victim.user_attrs[KEY_ATTR] and t.number != victim.number
    ]
    assert [t.state for t in retried] == [TrialState.COMPLETE]
    _assert_metrics_once(runs / victim.user_attrs[KEY_ATTR])
