"""``bench run`` and ``bench worker``: an experiment's grid of cells, worked off in the queue.

A grid is one study in the job queue (:mod:`quadmimic.experiments.queue`); each cell (one
training run and its evaluations, :mod:`quadmimic.experiments.cells`) is a trial, enqueued
longest first. With ``workers=1`` the cells run in this process; with more, that many
``bench worker`` processes share the grid through the storage (the same way workers on
other machines do); ``workers=0`` only registers the grid for workers started elsewhere.
"""

from __future__ import annotations

import json
import math
import socket
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import optuna
from optuna.trial import TrialState

from quadmimic.agents.run_dir import RunDirectory
from quadmimic.assets.storage import DATA_DIR_ID, runs_dir
from quadmimic.assets.validation import ConfigError
from quadmimic.experiments.catalog import preset
from quadmimic.experiments.cells import SEEDS_LIMIT, Cell, expand, missing_artifacts, run_cell
from quadmimic.experiments.queue import (
    DEFAULT_HEARTBEAT_S,
    WAIT,
    Log,
    bind_data_dir,
    check_workers,
    claim,
    main_log,
    open_storage,
    registry_lock,
    spawn_workers,
    state_counts,
    storage_url,
    work,
)

CELL_ATTR = "cell"
KEY_ATTR = "cell_key"
# Recorded on each completed cell: where it ran and what its final evaluation said, so the
# registry alone tells which machine's data directory holds which run.
HOST_ATTR = "host"
SUMMARY_ATTR = "summary"

# Training time per env step relative to MuJoCo, one physics thread per worker (README, "The
# findings preset"): only the order of the queue depends on it.
BACKEND_COST = {"mujoco": 1.0, "pybullet": 7.0}


@dataclass(frozen=True)
class RunRequest:
    """What ``bench run EXPERIMENT`` (or ``bench worker``) was asked."""

    experiment: str
    """An experiment of the catalogue, or ``all``."""
    preset: str = "smoke"
    """The scale of the run (:data:`~quadmimic.experiments.catalog.PRESETS`)."""
    seeds: int | None = None
    """Seeds per variant (None: the preset's)."""
    backend: str = "mujoco"
    """The training backend of experiments that do not name their own."""
    workers: int = 1
    """Local worker processes; 0: only register the grid (workers elsewhere do the work)."""
    storage: str | None = None
    """The queue's storage URL (default: the SQLite file in the data directory)."""
    frictions: tuple[float, ...] | None = None
    """Replaces the friction grid of evaluations that set explicit frictions."""
    heartbeat_s: int = DEFAULT_HEARTBEAT_S
    """Seconds between a worker's heartbeats; every worker of a grid must use the same."""
    recipe: str | None = None
    """The training recipe every cell starts from (:mod:`quadmimic.agents.recipes`; None:
    the preset's, ``paper`` unless the preset names another); a variant's own keys (an
    ablation's switch) win over it."""

    def __post_init__(self) -> None:
        check_workers(self.workers)
        if self.seeds is not None and not 1 <= self.seeds <= SEEDS_LIMIT:
            raise ConfigError(
                f"--seeds must be in [1, {SEEDS_LIMIT}] (the report reads {SEEDS_LIMIT} seeds "
                f"per variant), got {self.seeds}"
            )
        if self.recipe is None:
            object.__setattr__(self, "recipe", preset(self.preset).recipe)

    def worker_args(self) -> list[str]:
        args = [self.experiment, "--preset", self.preset, "--backend", self.backend]
        # Always explicit: a worker left to the default would take its preset's recipe, which
        # is not this request's where `--recipe paper` overrode a preset's own.
        args += ["--recipe", str(self.recipe)]
        if self.seeds:
            args += ["--seeds", str(self.seeds)]
        if self.storage:
            args += ["--storage", self.storage]
        if self.frictions:
            args += ["--frictions", ",".join(f"{f:g}" for f in self.frictions)]
        return [*args, "--heartbeat", str(self.heartbeat_s)]


def grid_name(
    experiment: str, preset: str, seeds: int, backend: str, frictions=None, recipe: str = "paper"
) -> str:
    name = f"quadmimic/{experiment}/{preset}/seeds{seeds}/{backend}"
    name += f"/mu{'_'.join(f'{f:g}' for f in frictions)}" if frictions else ""
    # The paper recipe keeps the names grids had before recipes existed.
    return name + (f"/recipe-{recipe}" if recipe != "paper" else "")


def expected_cost(cell: Cell) -> float:
    """A cell's training time in MuJoCo env steps (its evaluations are not counted)."""
    return cell.config.total_steps * BACKEND_COST.get(cell.config.backend, 1.0)


def create_grid(
    storage, name: str, cells: Iterable[Cell], runs_root: Path | None = None, log: Log = main_log
) -> optuna.Study:
    """The study ``name`` with one waiting trial per cell not already waiting, running or done.

    A cell done before whose run lacks an artifact now (a deleted checkpoint or evaluation,
    :func:`~quadmimic.experiments.cells.missing_artifacts`) is queued again, and said so.

    Workers claim waiting trials in order, so cells are enqueued longest first: a long cell
    claimed last runs alone while the other workers sit idle. Equal costs keep the
    experiments' order.
    """
    with registry_lock(storage_url(storage)):  # two registrations must not both enqueue
        study = optuna.create_study(
            study_name=name, storage=storage, load_if_exists=True, direction="maximize"
        )
        bind_data_dir(study)  # before any cell is enqueued: a foreign data dir registers none
        live = (TrialState.WAITING, TrialState.RUNNING, TrialState.COMPLETE)
        trials = study.get_trials(deepcopy=False, states=live)
        present = {t.user_attrs.get(KEY_ATTR) for t in trials}
        pending = {t.user_attrs.get(KEY_ATTR) for t in trials if t.state != TrialState.COMPLETE}
        root = Path(runs_root or runs_dir())
        for cell in sorted(cells, key=expected_cost, reverse=True):
            if cell.key in present and cell.key not in pending:
                lacking = missing_artifacts(cell, root)
                if lacking is None:
                    continue
                log(f"grid {name}: cell {cell.key} was done but {lacking}: queued again")
            elif cell.key in present:
                continue
            study.enqueue_trial({}, user_attrs={KEY_ATTR: cell.key, CELL_ATTR: cell.to_json()})
    return study


def final_summary(final: dict) -> dict[str, float]:
    """The numbers of a cell's final evaluation (``eval/…``), rounded, for the registry."""
    return {
        key: round(float(value), 4)
        for key, value in final.items()
        if isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(float(value))
    }


def grid_state(study: optuna.Study) -> dict[str, int]:
    """Trials per state, and cells (distinct keys) done: those whose latest trial completed
    (a cell queued again because its run lost an artifact is not done until that trial is)."""
    trials = study.get_trials(deepcopy=False)
    counts = state_counts(trials)
    latest: dict = {}
    for t in sorted(trials, key=lambda t: t.number):
        latest[t.user_attrs.get(KEY_ATTR)] = t.state
    counts["cells_done"] = sum(state == TrialState.COMPLETE for state in latest.values())
    counts["cells"] = len({t.user_attrs.get(KEY_ATTR) for t in trials})
    return counts


def grid_overview(storage, runs_root: Path | None = None) -> list[dict]:
    """Per grid in ``storage``: its cells, which are done and on which host, and the done
    cells whose run directory this machine's data directory lacks (run elsewhere, on a data
    directory that is not shared)."""
    root = Path(runs_root or runs_dir())
    out = []
    for summary in optuna.get_all_study_summaries(storage, include_best_trial=False):
        if not summary.study_name.startswith("quadmimic/"):
            continue  # sweeps and other studies
        study = optuna.load_study(study_name=summary.study_name, storage=storage)
        done: dict[str, str] = {}
        for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
            done[t.user_attrs.get(KEY_ATTR)] = t.user_attrs.get(HOST_ATTR) or "unknown host"
        hosts: dict[str, int] = {}
        for host in done.values():
            hosts[host] = hosts.get(host, 0) + 1
        out.append(
            {
                "grid": study.study_name,
                "data_dir_id": study.user_attrs.get(DATA_DIR_ID),
                "state": grid_state(study),
                "done_by_host": dict(sorted(hosts.items())),
                "missing_runs": sorted(
                    key for key in done if not RunDirectory(root / str(key)).exists()
                ),
            }
        )
    return out


class CellJobs:
    """The grid's jobs for :func:`~quadmimic.experiments.queue.work`: enqueued cells."""

    outcomes = ("cells", "trained", "failed")
    max_failures_in_row = None  # a failing cell is recorded; the others still run

    def __init__(self, runs_root: Path, after_cell: Callable[[RunDirectory], object] | None):
        self.runs_root, self.after_cell = runs_root, after_cell

    def next_trial(self, study: optuna.Study):
        trial = claim(study)
        if trial is not None:
            return trial
        busy = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
        waiting = study.get_trials(deepcopy=False, states=(TrialState.WAITING,))
        return WAIT if busy or waiting else None

    def run(self, study: optuna.Study, trial: optuna.Trial, who: str, log: Log) -> dict[str, int]:
        frozen = study._storage.get_trial(trial._trial_id)
        cell = Cell.from_json(frozen.user_attrs[CELL_ATTR])
        log(f"{who}: cell {cell.key} {cell.labels[0]} (trial {trial.number})")
        began = time.perf_counter()
        result = run_cell(cell, self.runs_root)
        if self.after_cell is not None:
            self.after_cell(RunDirectory(self.runs_root / cell.key))
        trial.set_user_attr("result", json.dumps(result, default=str))
        trial.set_user_attr("seconds", time.perf_counter() - began)
        final = result.get("final", {}) or {}
        trial.set_user_attr(HOST_ATTR, socket.gethostname())
        trial.set_user_attr(SUMMARY_ATTR, final_summary(final))
        clips = final.get("eval/clips") or 1
        study.tell(trial, float(final.get("eval/survived", 0)) / clips)
        log(
            f"{who}: cell {cell.key} done in {time.perf_counter() - began:.0f} s "
            f"({'trained' if result['trained'] else 'reused'}; "
            f"{len(result['evaluated'])} evaluations)"
        )
        for skipped in result.get("skipped", []):
            log(f"{who}: cell {cell.key}: skipped evaluation {skipped}")
        return {"cells": 1, "trained": int(result["trained"])}


def work_grid(
    study: optuna.Study,
    runs_root: Path | None = None,
    poll_s: float = 1.0,
    log: Log = main_log,
    after_cell: Callable[[RunDirectory], object] | None = None,
) -> dict[str, int]:
    """Run cells of ``study`` until no trial is waiting or running; returns counts.

    ``after_cell(run)`` is called after each cell (the CLI writes its Rerun recordings).
    """
    return work(study, CellJobs(Path(runs_root or runs_dir()), after_cell), poll_s, log)


def prepare(
    request: RunRequest, runs_root: Path | None = None
) -> tuple[list[Cell], optuna.Study]:
    """The request's cells, and its grid in the storage (created or extended)."""
    seeds = request.seeds or preset(request.preset).seeds
    # The cells and the grid's name come from the same choices.
    choices = (request.experiment, request.preset, seeds, request.backend, request.frictions)
    cells = expand(*choices, recipe=request.recipe)
    storage = open_storage(request.storage, request.heartbeat_s)
    name = grid_name(*choices, recipe=request.recipe)
    return cells, create_grid(storage, name, cells, runs_root)


def run(
    request: RunRequest,
    runs_root: Path | None = None,
    after_cell: Callable[[RunDirectory], object] | None = None,
) -> dict:
    """Register the request's grid and work it off (``request.workers``, see the module)."""
    began = time.perf_counter()
    cells, study = prepare(request, runs_root)
    main_log(f"grid {study.study_name}: {len(cells)} cells, {request.workers} worker(s)")
    if request.workers == 0:  # register the grid only; `bench worker` processes do the work
        done = {"cells": 0, "trained": 0, "failed": 0}
    elif request.workers == 1:
        done = work_grid(study, runs_root, after_cell=after_cell)
    else:  # the `bench worker` processes make their own calls of after_cell
        command = ["worker", *request.worker_args()]
        done = {"worker_exit_codes": spawn_workers(command, request.workers)}
    return {
        "grid": study.study_name,
        "cells": len(cells),
        "seconds": round(time.perf_counter() - began, 1),
        "worked": done,
        "trained": done.get("trained"),
        "state": grid_state(study),
    }
