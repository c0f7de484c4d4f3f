"""Concurrent registration of a grid on a fresh data directory.

Every ``bench run`` / ``bench worker`` first creates the registry's schema (optuna's tables)
and registers the grid's cells. Four processes doing that at once on a fresh SQLite file used
to fail with ``UNIQUE constraint failed: alembic_version.version_num`` or ``table studies
already exists``, or to register a cell twice. Here: rounds of four processes, each on a new
directory (and, with ``QUADMIMIC_TEST_POSTGRES``, a new PostgreSQL database), released
together by a barrier; no error and every cell exactly once.
"""

from __future__ import annotations

import gc
import multiprocessing
import os
import subprocess
import sys
import traceback
import uuid
from collections import Counter
from pathlib import Path

import optuna
import pytest

from quadmimic.experiments.grid import KEY_ATTR, RunRequest, prepare
from quadmimic.experiments.queue import open_storage

ROUNDS, PROCESSES = 10, 4


def _request(url: str | None) -> RunRequest:
    return RunRequest("friction_sweep", preset="smoke", workers=0, storage=url)


def _register(home: str, url: str | None, barrier, errors) -> None:
    os.environ["QUADMIMIC_HOME"] = home
    try:
        barrier.wait(timeout=60)
        prepare(_request(url))
    except BaseException:
        errors.put(traceback.format_exc())
        raise SystemExit(1) from None


def _error_line(text: str) -> str:
    lines = [line for line in text.strip().splitlines() if "Error" in line]
    return lines[-1] if lines else text.strip().splitlines()[-1]


def _cells_per_key(url: str) -> list[Counter]:
    storage = open_storage(url)
    counts = []
    for summary in optuna.get_all_study_summaries(storage):
        study = optuna.load_study(study_name=summary.study_name, storage=storage)
        counts.append(Counter(t.user_attrs.get(KEY_ATTR) for t in study.get_trials(deepcopy=False)))
    return counts


def _fresh_postgres_database() -> str:
    import psycopg

    base = os.environ["QUADMIMIC_TEST_POSTGRES"]
    name = f"quadmimic_test_{uuid.uuid4().hex[:10]}"
    with psycopg.connect(
        base.replace("postgresql+psycopg://", "postgresql://"), autocommit=True
    ) as c:
        c.execute(f"CREATE DATABASE {name}")
    return base.rsplit("/", 1)[0] + f"/{name}"


# PostgreSQL's variant runs nightly (a server in the workflow); SQLite's in the default run.
@pytest.mark.parametrize("backend", ["sqlite", pytest.param("postgresql", marks=pytest.mark.slow)])
def test_four_processes_register_one_grid_on_fresh_directories(tmp_path, monkeypatch, backend):
    if backend == "postgresql" and not os.environ.get("QUADMIMIC_TEST_POSTGRES"):
        pytest.skip("QUADMIMIC_TEST_POSTGRES not set (no PostgreSQL server to test against)")
    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path / "reference"))
    expected = len(prepare(_request(None))[0])
    context = multiprocessing.get_context("fork")  # no re-import: registration only
    failures = []
    for round_ in range(ROUNDS):
        home = tmp_path / f"round{round_}"
        url = _fresh_postgres_database() if backend == "postgresql" else None
        barrier, errors = context.Barrier(PROCESSES), context.Queue()
        procs = [
            context.Process(target=_register, args=(str(home), url, barrier, errors))
            for _ in range(PROCESSES)
        ]
        # A fork child that garbage-collects what this worker's earlier tests left for the
        # collector can hang: a MuJoCo rollout's destructor waited forever in
        # pthread_cond_destroy on a thread pool that exists only in the parent (seen
        # 2026-12-20). Collect here, and freeze what is left so the children never scan it.
        gc.collect()
        gc.freeze()
        try:
            for p in procs:
                p.start()
        finally:
            gc.unfreeze()
        for p in procs:
            p.join(timeout=120)
        codes = [p.exitcode for p in procs]
        while not errors.empty():
            failures.append(f"round {round_}: {_error_line(errors.get())}")
        counts = _cells_per_key(url or f"sqlite:///{home / 'registry.db'}")
        assert len(counts) == 1, f"round {round_}: {len(counts)} studies"
        twice = {k: n for k, n in counts[0].items() if n != 1}
        if codes != [0] * PROCESSES or twice or len(counts[0]) != expected:
            failures.append(f"round {round_}: exit codes {codes}, cells {len(counts[0])}, {twice}")
    assert not failures, "\n".join(failures)


def test_concurrent_bench_run_register_only(tmp_path, processes=PROCESSES):
    """The same through the command line: ``bench run … --workers 0`` started together."""
    env = {**os.environ, "QUADMIMIC_HOME": str(tmp_path), "OMP_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "quadmimic.benchmark.cli", "run", "friction_sweep"]
    command += ["--preset", "smoke", "--workers", "0", "--json"]
    procs = [
        subprocess.Popen(
            command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for _ in range(processes)
    ]
    results = [p.communicate(timeout=180) for p in procs]
    for p, (_, err) in zip(procs, results, strict=True):
        assert p.returncode == 0 and "Traceback" not in err, err
    (counts,) = _cells_per_key(f"sqlite:///{Path(tmp_path) / 'registry.db'}")
    assert set(counts.values()) == {1}, counts
