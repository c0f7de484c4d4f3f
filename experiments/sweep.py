"""``bench sweep``: an optuna study over a sweep definition, in the job queue's storage.

Each trial trains one run with the sampled constants (seed fixed by the definition) in its
content-addressed directory ``runs/<config hash>/``, reports ``tracked − 0.5·CoM error`` at
every evaluation so the pruner can stop it, and ends COMPLETE (value from the final
evaluation) or PRUNED. The study lives in the queue beside the experiment grids, with the
same heartbeats:

- resume: a killed worker's RUNNING trial goes stale after the grace period, is failed and
  re-enqueued with its parameters (``RetryHeartbeatStaleTrialCallback``); the retry finds the
  run directory and continues from its last checkpoint. Rerunning the command continues the
  study to its target.
- workers (processes or machines on one ``--storage``) each run the queue's work loop
  (:func:`quadmimic.experiments.queue.work`) over :class:`TrialJobs`: stop when COMPLETE +
  PRUNED reaches the target; wait while RUNNING trials would reach it; else ask for a trial.
  A trial with ``target`` counted trials (COMPLETE, PRUNED, RUNNING) numbered before it is
  surplus, and one with an earlier counted trial of the same run is a duplicate: both are
  told FAIL with a ``skipped`` reason and train nothing, so the study never holds two runs of
  equal params.
- re-training (:func:`compare_with_paper`, :func:`retrain_best`): the best and the paper's
  constants with more seeds, each seed one content-addressed run, for a confidence interval
  of the improvement (``bench sweep --seeds-for-best``, the sweep report).
"""

from __future__ import annotations

import math
import socket
import time
import warnings
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import optuna
import pandas as pd
from optuna.trial import TrialState

from quadmimic.agents.config import config_hash
from quadmimic.agents.eval_run import final_evaluation
from quadmimic.agents.run_dir import RunDirectory, RunError
from quadmimic.agents.trainer import train_to_finish
from quadmimic.assets.storage import runs_dir
from quadmimic.envs.config import ConfigError
from quadmimic.experiments.cells import Cell, run_cell
from quadmimic.experiments.queue import (
    DEFAULT_HEARTBEAT_S,
    SKIPPED,
    WAIT,
    Log,
    bind_data_dir,
    check_workers,
    default_storage_url,
    main_log,
    open_storage,
    registry_lock,
    spawn_workers,
    state_counts,
    work,
)
from quadmimic.experiments.stats import mean_ci
from quadmimic.experiments.sweep_space import (
    STUDY_PREFIX,
    SweepSetup,
    check_pruner,
    make_setup,
    objective_value,
    setup_from_attrs,
)

COUNTED = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING)


@dataclass(frozen=True)
class SweepRequest:
    """What ``bench sweep NAME`` was asked; None means the definition's default for the preset."""

    name: str = "reward_weights"
    """The sweep definition (:data:`~quadmimic.experiments.sweep_space.SWEEPS`)."""
    preset: str = "smoke"
    """The experiment preset whose scale (clips, envs, budget) the trials take."""
    trials: int | None = None
    """Target of COMPLETE + PRUNED trials in the study."""
    clips: str | None = None
    """Clip set to train and score on."""
    budget: int | None = None
    """Training iterations per trial."""
    storage: str | None = None
    """The queue's storage URL (default: the SQLite file in the data directory)."""
    workers: int = 1
    """Local worker processes; 0: create the study only (workers elsewhere add the trials)."""
    study: str | None = None
    """Study name (default: from the sweep, preset, clips, budget and backend)."""
    pruner: str | None = None
    """Pruner (:data:`~quadmimic.experiments.sweep_space.PRUNERS`)."""
    sampler: str | None = None
    """Optuna sampler (:data:`~quadmimic.experiments.sweep_space.OPTUNA_SAMPLERS`)."""
    backend: str = "mujoco"
    """Physics backend the trials train on."""
    heartbeat_s: int = DEFAULT_HEARTBEAT_S
    """Seconds between a worker's heartbeats; every worker of a study must use the same."""

    def __post_init__(self) -> None:
        for option, value, least in (
            ("--trials", self.trials, 1),
            ("--budget", self.budget, 1),
            ("--workers", self.workers, 0),
            ("--heartbeat", self.heartbeat_s, 1),
        ):
            if value is not None and value < least:
                raise ConfigError(f"{option} must be >= {least}, got {value}")
        check_workers(self.workers)
        if self.pruner is not None:
            check_pruner(self.pruner)

    def setup(self) -> SweepSetup:
        return make_setup(
            self.name,
            self.preset,
            self.clips,
            self.budget,
            self.trials,
            self.pruner,
            self.sampler,
            self.backend,
        )


def open_sweep(request: SweepRequest) -> tuple[optuna.Study, SweepSetup]:
    """Create (or load) the study; a new one gets the paper's constants as its first trial."""
    setup = request.setup()
    storage = open_storage(request.storage, request.heartbeat_s)
    with registry_lock(storage.url):  # one data directory id per study, the first opener's
        study = optuna.create_study(
            study_name=request.study or setup.default_study_name(),
            storage=storage,
            load_if_exists=True,
            direction="maximize",
            sampler=setup.make_optuna_sampler(),
            pruner=setup.make_pruner(),
        )
        bind_data_dir(study)
    stored = study.user_attrs.get("base_key")
    if stored is None:
        for key, value in setup.attrs().items():
            study.set_user_attr(key, value)
    elif stored != config_hash(setup.base):
        raise ConfigError(
            f"study {study.study_name} was created for another clip set, budget or backend; "
            "pass --study NAME to start a new one"
        )
    if setup.definition.paper_first and not study.get_trials(deepcopy=False):
        # Two creators racing may enqueue it twice: the duplicate guard skips the second.
        study.enqueue_trial(setup.definition.paper_params(), user_attrs={"paper": True})
    return study, setup


def _states(study: optuna.Study) -> dict[str, int]:
    return state_counts(study.get_trials(deepcopy=False))


def _earlier(study: optuna.Study, trial: optuna.Trial) -> list[optuna.trial.FrozenTrial]:
    return [t for t in study.get_trials(deepcopy=False, states=COUNTED) if t.number < trial.number]


def _duplicate_of(study: optuna.Study, trial: optuna.Trial, key: str) -> int | None:
    return next((t.number for t in _earlier(study, trial) if t.user_attrs.get("run") == key), None)


def _ask(study: optuna.Study, setup: SweepSetup) -> optuna.Trial:
    with warnings.catch_warnings():
        # Heartbeats are recorded by our own thread (registry.Heartbeat), not Study.optimize's.
        warnings.filterwarnings("ignore", message="Heartbeat of storage")
        trial = study.ask(fixed_distributions=setup.definition.distributions())
    study._storage.record_heartbeat(trial._trial_id)
    return trial


class _Reporter:
    """The evaluation callback: reports each evaluation's value; True stops a pruned trial."""

    def __init__(self, trial: optuna.Trial):
        self.trial, self.pruned_at = trial, None

    def __call__(self, iteration: int, row: dict[str, Any]) -> bool:
        tracked = row.get("eval/tracked")
        if tracked is None or (isinstance(tracked, float) and math.isnan(tracked)):
            return False  # not an evaluation iteration
        self.trial.report(objective_value(tracked, row.get("eval/com_error")), iteration)
        if self.trial.should_prune():
            self.pruned_at = iteration
            return True
        return False


def run_trial(trial: optuna.Trial, setup: SweepSetup, runs_root: Path) -> dict[str, Any]:
    """Train (resume, reuse) the trial's run; raises ``optuna.TrialPruned`` if pruned."""
    config = setup.config(trial.params)
    key = config_hash(config)
    run = RunDirectory(runs_root / key)
    reporter = _Reporter(trial)
    with run.lock():
        if run.metrics_path.exists():
            # A retried or reused run: replay its stored evaluations (those train() keeps).
            last = math.inf if run.is_finished() else (run.latest_checkpoint() or 0)
            for row in pd.read_csv(run.metrics_path).to_dict("records"):
                if row["iteration"] <= last and reporter(int(row["iteration"]), row):
                    break
        if reporter.pruned_at is None:
            train_to_finish(config, run.path, progress=False, on_iteration=reporter)
        if reporter.pruned_at is not None:
            trial.set_user_attr("pruned_at", reporter.pruned_at)
            raise optuna.TrialPruned(f"pruned at iteration {reporter.pruned_at}")
        final = final_evaluation(run)
    return {
        "tracked": int(final["eval/tracked"]),
        "clips": int(final["eval/clips"]),
        "com_error": float(final["eval/com_error"]),
    }


def _params_text(params: dict[str, float]) -> str:
    return " ".join(f"{k}={v:.3g}" for k, v in params.items())


def _skip(study: optuna.Study, trial: optuna.Trial, reason: str, log, who: str) -> str:
    trial.set_user_attr(SKIPPED, reason)
    study.tell(trial, state=TrialState.FAIL)
    log(f"{who}: trial {trial.number} skipped ({reason})")
    return "skipped"


def _one_trial(
    study: optuna.Study, setup: SweepSetup, trial: optuna.Trial, runs_root: Path, who: str, log
) -> str:
    """Run one asked trial to its end; returns the outcome (complete, pruned, skipped)."""
    began = time.perf_counter()
    key = config_hash(setup.config(trial.params))
    trial.set_user_attr("run", key)
    trial.set_user_attr("worker", who)
    trial.set_user_attr("host", socket.gethostname())
    if len(_earlier(study, trial)) >= setup.trials:
        return _skip(study, trial, "surplus: other workers reached the target", log, who)
    duplicate = _duplicate_of(study, trial, key)
    if duplicate is not None:
        return _skip(study, trial, f"duplicate of trial {duplicate}", log, who)
    log(f"{who}: trial {trial.number} {_params_text(trial.params)} (run {key})")
    try:
        result = run_trial(trial, setup, runs_root)
    except optuna.TrialPruned as exc:
        trial.set_user_attr("seconds", time.perf_counter() - began)
        study.tell(trial, state=TrialState.PRUNED)
        log(f"{who}: trial {trial.number} {exc} ({time.perf_counter() - began:.1f} s)")
        return "pruned"
    # Checked again at the end: two workers may have popped equal params at the same moment.
    duplicate = _duplicate_of(study, trial, key)
    if duplicate is not None:
        return _skip(study, trial, f"duplicate of trial {duplicate}", log, who)
    for name, value in result.items():
        trial.set_user_attr(name, value)
    trial.set_user_attr("seconds", time.perf_counter() - began)
    value = objective_value(result["tracked"], result["com_error"])
    study.tell(trial, value)
    log(
        f"{who}: trial {trial.number} tracked {result['tracked']}/{result['clips']}, "
        f"CoM error {result['com_error']:.3f} m → {value:.3f} ({time.perf_counter() - began:.1f} s)"
    )
    return "complete"


class TrialJobs:
    """The sweep's jobs for :func:`~quadmimic.experiments.queue.work`: trials asked of the
    study's sampler until COMPLETE + PRUNED reaches the target."""

    outcomes = ("complete", "pruned", "failed", "skipped")
    max_failures_in_row = 3  # a trial failing three times running is a bug, not bad luck

    def __init__(self, setup: SweepSetup, runs_root: Path):
        self.setup, self.runs_root = setup, runs_root

    def next_trial(self, study: optuna.Study):
        counts = _states(study)
        finished = counts["complete"] + counts["pruned"]
        if finished >= self.setup.trials:
            return None
        if finished + counts["running"] >= self.setup.trials:
            return WAIT  # others' trials would reach the target, unless one dies
        return _ask(study, self.setup)

    def run(self, study: optuna.Study, trial: optuna.Trial, who: str, log: Log) -> dict[str, int]:
        return {_one_trial(study, self.setup, trial, self.runs_root, who, log): 1}


def work_sweep(
    study: optuna.Study,
    setup: SweepSetup,
    runs_root: Path | None = None,
    poll_s: float = 1.0,
    log: Log = main_log,
) -> dict[str, int]:
    """Add trials to ``study`` until COMPLETE + PRUNED reaches the target; returns counts."""
    return work(study, TrialJobs(setup, Path(runs_root or runs_dir())), poll_s, log)


def worker_args(request: SweepRequest, study: optuna.Study, setup: SweepSetup) -> list[str]:
    """The ``bench sweep`` arguments of one local worker process (everything resolved)."""
    options = {
        "--preset": setup.preset,
        "--clips": setup.base.clips,
        "--budget": setup.base.iterations,
        "--trials": setup.trials,
        "--storage": request.storage or default_storage_url(),
        "--study": study.study_name,
        "--pruner": setup.pruner,
        "--sampler": setup.sampler,
        "--backend": setup.base.backend,
        "--heartbeat": request.heartbeat_s,
        "--workers": 1,
    }
    return [request.name, *(str(x) for item in options.items() for x in item)]


def run_sweep(request: SweepRequest, runs_root: Path | None = None, log=main_log) -> dict:
    """Run (or continue) a sweep to its target; with ``workers`` > 1 as that many processes."""
    began = time.perf_counter()
    study, setup = open_sweep(request)
    log(
        f"sweep {study.study_name}: target {setup.trials} trials, {request.workers} worker(s), "
        f"{setup.base.iterations} iterations each on {setup.base.clips!r}, "
        f"pruner {setup.pruner}, sampler {setup.sampler}"
    )
    worked: dict[str, Any] = {}
    if request.workers == 1:
        worked = work_sweep(study, setup, runs_root, log=log)
    elif request.workers > 1:
        # Their per-trial lines go to stderr; the summary printed is this process's.
        args = ["sweep", *worker_args(request, study, setup)]
        worked = {"worker_exit_codes": spawn_workers(args, request.workers, quiet=True)}
    result = summarize(study, setup)
    result["worked"] = worked
    result["wall_s"] = round(time.perf_counter() - began, 1)
    return result


def latest_sweep(storage) -> str:
    """The most recently started sweep study in ``storage``."""
    summaries = [
        s
        for s in optuna.get_all_study_summaries(storage, include_best_trial=False)
        if s.study_name.startswith(STUDY_PREFIX)
    ]
    if not summaries:
        raise RunError("no sweep in this storage yet: run `bench sweep reward_weights` first")
    started = [s for s in summaries if s.datetime_start is not None] or summaries
    return max(started, key=lambda s: (s.datetime_start or datetime.min, s._study_id)).study_name


def load_sweep(
    study_name: str | None, storage: str | None = None
) -> tuple[optuna.Study, SweepSetup]:
    """A stored sweep (default: the latest one in ``storage``) and the setup it was made with."""
    rdb = open_storage(storage)
    name = study_name or latest_sweep(rdb)
    try:
        study = optuna.load_study(study_name=name, storage=rdb)
    except KeyError as exc:
        raise RunError(f"no study {name!r} in {storage or default_storage_url()}") from exc
    return study, setup_from_attrs(study.user_attrs)


def _trial_summary(t: optuna.trial.FrozenTrial) -> dict[str, Any]:
    keys = ("tracked", "clips", "com_error", "seconds", "run")
    return {
        "number": t.number,
        "value": t.value,
        "params": dict(t.params),
        **{k: t.user_attrs.get(k) for k in keys},
    }


def summarize(study: optuna.Study, setup: SweepSetup) -> dict[str, Any]:
    """Trials per state, the best trial and the paper's trial (if complete)."""
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    paper = setup.definition.paper_params()
    paper_trial = next((t for t in complete if t.params == paper), None)
    return {
        "study": study.study_name,
        "target": setup.trials,
        "iterations": setup.base.iterations,
        "clips": setup.base.clips,
        "states": _states(study),
        "best": _trial_summary(study.best_trial) if complete else None,
        "paper": _trial_summary(paper_trial) if paper_trial else None,
    }


# -- re-training the best constants with several seeds -----------------------------------------
def compare_with_paper(
    setup: SweepSetup,
    params: dict[str, float],
    seeds: int,
    runs_root: Path | None = None,
    train_missing: bool = True,
    log=main_log,
) -> dict[str, Any]:
    """``params`` vs the paper's constants on the same seeds: tracked clips, mean ± 95 % CI.

    Seeds are ``definition.seed + 0..seeds-1``; the first is the sweep's own run of each
    (reused, not retrained). Without ``train_missing`` a seed with no finished run is not
    trained and its row has ``tracked`` None. The improvement's interval is over the
    per-seed differences (paired by seed).
    """
    root = Path(runs_root or runs_dir())

    def final_rows(constants: dict[str, float], label: str) -> list[dict]:
        """The final evaluation of ``constants`` for every seed (trained if missing)."""
        rows = []
        for seed in range(setup.definition.seed, setup.definition.seed + seeds):
            config = setup.config(constants, seed)
            key = config_hash(config)
            run = RunDirectory(root / key)
            if train_missing and not run.is_finished():
                log(f"retrain {label} seed {seed}: run {key}")
                label_pair = (f"sweep:{setup.definition.name}", label)
                run_cell(Cell(key, config, seed, (label_pair,), ()), root)
            row: dict[str, Any] = {"seed": seed, "run": key, "tracked": None, "com_error": None}
            data = run.final_eval()
            if data is not None:
                row["tracked"], row["clips"] = int(data["eval/tracked"]), int(data["eval/clips"])
                row["com_error"] = float(data["eval/com_error"])
                row["value"] = objective_value(row["tracked"], row["com_error"])
            rows.append(row)
        return rows

    paper = setup.definition.paper_params()
    best = final_rows(params, "best")
    same = params == paper
    base = best if same else final_rows(paper, "paper")
    pairs = [
        (b["tracked"], p["tracked"])
        for b, p in zip(best, base, strict=True)
        if b["tracked"] is not None and p["tracked"] is not None
    ]
    return {
        "seeds": seeds,
        "paired_seeds": len(pairs),
        "best_is_paper": same,
        "best": best,
        "paper": base,
        "best_tracked": mean_ci(b for b, _ in pairs),
        "paper_tracked": mean_ci(p for _, p in pairs),
        "improvement": mean_ci(b - p for b, p in pairs),
    }


def retrain_best(
    study_name: str | None,
    storage: str | None,
    seeds: int,
    runs_root: Path | None = None,
    log: Log = main_log,
) -> dict[str, Any] | None:
    """:func:`compare_with_paper` for a stored sweep's best trial, training what is missing
    (None: the sweep has no complete trial yet)."""
    study, setup = load_sweep(study_name, storage)
    if not study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        return None
    return compare_with_paper(setup, study.best_trial.params, seeds, runs_root, log=log)
