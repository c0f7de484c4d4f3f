"""``bench worker``: take cells from a grid until none is left, with a heartbeat per cell.

A worker keeps polling while other workers' cells are running: if one of them dies, its
trial goes stale after the grace period, is marked failed and re-enqueued (optuna's retry
callback), and a live worker takes it and resumes the run from its last checkpoint.
"""

from __future__ import annotations

import json
import os
import sys
import time
import traceback
from pathlib import Path

import optuna
from optuna.storages import fail_stale_trials
from optuna.trial import TrialState

from quadmimic.assets import runs_dir
from quadmimic.experiments.cells import Cell, run_cell
from quadmimic.experiments.registry import CELL_ATTR, Heartbeat, claim


def work(
    study: optuna.Study,
    runs_root: Path | None = None,
    poll_s: float = 1.0,
    log=print,
) -> dict[str, int]:
    """Run cells of ``study`` until no trial is waiting or running; returns counts."""
    runs_root = Path(runs_root or runs_dir())
    done = {"cells": 0, "trained": 0, "failed": 0}
    who = f"worker {os.getpid()}"
    while True:
        fail_stale_trials(study)
        trial = claim(study)
        if trial is None:
            busy = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
            waiting = study.get_trials(deepcopy=False, states=(TrialState.WAITING,))
            if not busy and not waiting:
                return done
            time.sleep(poll_s)
            continue
        frozen = study._storage.get_trial(trial._trial_id)
        cell = Cell.from_json(frozen.user_attrs[CELL_ATTR])
        log(f"{who}: cell {cell.key} {cell.labels[0]} (trial {trial.number})")
        began = time.perf_counter()
        try:
            with Heartbeat(study._storage, trial._trial_id):
                result = run_cell(cell, runs_root)
        except Exception as exc:  # a failing cell must not take the worker down
            trial.set_user_attr("error", f"{type(exc).__name__}: {exc}")
            trial.set_user_attr("traceback", traceback.format_exc()[-4000:])
            study.tell(trial, state=TrialState.FAIL)
            done["failed"] += 1
            log(f"{who}: cell {cell.key} failed: {type(exc).__name__}: {exc}")
            continue
        trial.set_user_attr("result", json.dumps(result, default=str))
        trial.set_user_attr("seconds", time.perf_counter() - began)
        final = result.get("final", {})
        clips = final.get("eval/clips") or 1
        study.tell(trial, float(final.get("eval/survived", 0)) / clips)
        done["cells"] += 1
        done["trained"] += int(result["trained"])
        log(
            f"{who}: cell {cell.key} done in {time.perf_counter() - began:.0f} s "
            f"({'trained' if result['trained'] else 'reused'}; "
            f"{len(result['evaluated'])} evaluations)"
        )


def main_log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)
