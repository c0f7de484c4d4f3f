"""``bench run``: expand an experiment into cells, register them, and work them off.

With ``workers=1`` the cells run in this process; with more, that many ``bench worker``
processes share the grid through the storage (the same way workers on other machines do);
``workers=0`` only registers the grid for workers started elsewhere.
"""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from quadmimic.experiments.cells import expand
from quadmimic.experiments.registry import (
    DEFAULT_HEARTBEAT_S,
    create_grid,
    grid_name,
    grid_state,
    open_storage,
)
from quadmimic.experiments.worker import main_log, work


@dataclass(frozen=True)
class RunRequest:
    experiment: str
    preset: str = "smoke"
    seeds: int | None = None
    backend: str = "mujoco"
    workers: int = 1
    storage: str | None = None
    frictions: tuple[float, ...] | None = None
    heartbeat_s: int = DEFAULT_HEARTBEAT_S

    def worker_args(self) -> list[str]:
        args = [self.experiment, "--preset", self.preset, "--backend", self.backend]
        if self.seeds:
            args += ["--seeds", str(self.seeds)]
        if self.storage:
            args += ["--storage", self.storage]
        if self.frictions:
            args += ["--frictions", ",".join(f"{f:g}" for f in self.frictions)]
        return [*args, "--heartbeat", str(self.heartbeat_s)]


def prepare(request: RunRequest):
    from quadmimic.experiments.catalog import preset

    seeds = request.seeds or preset(request.preset).seeds
    cells = expand(request.experiment, request.preset, seeds, request.backend, request.frictions)
    storage = open_storage(request.storage, request.heartbeat_s)
    name = grid_name(request.experiment, request.preset, seeds, request.backend, request.frictions)
    return cells, create_grid(storage, name, cells)


def run(request: RunRequest, runs_root: Path | None = None) -> dict:
    began = time.perf_counter()
    cells, study = prepare(request)
    main_log(f"grid {study.study_name}: {len(cells)} cells, {request.workers} worker(s)")
    if request.workers == 0:  # register the grid only; `bench worker` processes do the work
        done = {"cells": 0, "trained": 0, "failed": 0}
    elif request.workers == 1:
        done = work(study, runs_root, log=main_log)
    else:
        command = [sys.executable, "-m", "quadmimic.benchmark.cli", "worker"]
        procs = [
            subprocess.Popen([*command, *request.worker_args()]) for _ in range(request.workers)
        ]
        codes = [p.wait() for p in procs]
        done = {"worker_exit_codes": codes}
    state = grid_state(study)
    return {
        "grid": study.study_name,
        "cells": len(cells),
        "seconds": round(time.perf_counter() - began, 1),
        "worked": done,
        "trained": done.get("trained"),
        "state": state,
    }
