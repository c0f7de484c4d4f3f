"""Cells: one training run (content-addressed by its config) and the evaluations asked of it.

``expand`` turns experiments × preset × seeds into cells, merging those whose training config
is the same (``friction_sweep`` and ``action_prior`` share their two runs). ``run_cell``
trains (or resumes, or reuses a finished run) and then runs every evaluation not yet on disk.
Both are idempotent: running a cell twice does no work the second time.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from quadmimic.agents.config import TrainConfig, config_hash, train_config
from quadmimic.agents.run_dir import RunDirectory, RunError, disturbance_suffix
from quadmimic.assets.motions.real import RealMotionsMissing
from quadmimic.envs.backends import engine_backends
from quadmimic.envs.config import to_dict
from quadmimic.experiments.catalog import EXPERIMENTS, experiment_names, preset
from quadmimic.experiments.spec import Evaluation, Experiment, Preset

SEEDS_LIMIT = 10
"""Seeds per variant at most: the report reads seeds 0..9 of a cell, so an 11th would be
trained and never reported."""


@dataclass(frozen=True)
class EvalJob:
    evaluation: str
    clips: str
    friction: float | None
    backend: str
    checkpoint_fraction: float
    record: int = 0  # the first clips of the set to record
    push: float = 0.0  # m/s, seeded directions and times (agents.evaluate.disturbances)
    latency_ms: float = 0.0

    def tag(self, iteration: int) -> str:
        mu = "train" if self.friction is None else f"{self.friction:g}"
        # Undisturbed evaluations keep the tags they had before disturbances existed.
        tag = f"{self.evaluation}-{self.backend}-mu{mu}-iter{iteration}"
        return tag + disturbance_suffix(self.push, self.latency_ms)


@dataclass(frozen=True)
class Cell:
    key: str  # the training config's hash: the run directory's name
    config: TrainConfig
    seed: int
    labels: tuple[tuple[str, str], ...]  # (experiment, variant) pairs this run serves
    evals: tuple[EvalJob, ...]

    def to_json(self) -> str:
        return json.dumps(
            {
                "key": self.key,
                "config": to_dict(self.config),
                "seed": self.seed,
                "labels": [list(x) for x in self.labels],
                "evals": [_job_dict(e) for e in self.evals],
            },
            sort_keys=True,
        )

    @classmethod
    def from_json(cls, text: str) -> Cell:
        data = json.loads(text)
        config = train_config(data["config"])
        evals = tuple(EvalJob(**e) for e in data["evals"])
        if config_hash(config) != data["key"]:
            raise ValueError(f"cell {data['key']}: its config hashes differently here")
        return cls(data["key"], config, data["seed"], tuple(map(tuple, data["labels"])), evals)


def _job_dict(job: EvalJob) -> dict[str, Any]:
    """``asdict(job)`` without undisturbed push and latency: a cell's JSON (in the job
    queue) stays what it was for every evaluation of before."""
    out = asdict(job)
    for key in ("push", "latency_ms"):
        if out[key] == 0.0:
            del out[key]
    return out


def variant_config(
    experiment: Experiment,
    variant_name: str,
    preset_: Preset,
    seed: int,
    backend: str,
    recipe: str = "paper",
) -> TrainConfig:
    variant = next(v for v in experiment.variants if v.name == variant_name)
    budget = preset_.budget(experiment.name)
    data = {"clips": preset_.clip_set("train", experiment.name), "iterations": budget.iterations}
    if recipe != "paper":  # the paper's configs (and hashes) stay as they were
        data["recipe"] = recipe
    overrides = {**dict(preset_.overrides), **dict(budget.overrides), **dict(variant.overrides)}
    overrides.update({"seed": seed, "backend": backend})
    return train_config(data, overrides)


def expand(
    name: str,
    preset_name: str,
    seeds: int | None = None,
    backend: str = "mujoco",
    frictions: tuple[float, ...] | None = None,
    recipe: str | None = None,
) -> list[Cell]:
    """The cells of experiment ``name`` (or ``all``) under a preset and a training recipe
    (None: the preset's), merged by config."""
    p = preset(preset_name)
    seeds = seeds or p.seeds
    recipe = recipe or p.recipe
    installed = engine_backends()
    merged: dict[str, dict[str, Any]] = {}
    for exp_name in experiment_names(name, preset_name):
        experiment = EXPERIMENTS[exp_name]
        train_backends = [backend if b == "default" else b for b in experiment.train_backends]
        for train_backend in train_backends:
            for variant in experiment.variants:
                for seed in range(seeds):
                    config = variant_config(
                        experiment, variant.name, p, seed, train_backend, recipe
                    )
                    key = config_hash(config)
                    entry = merged.setdefault(
                        key, {"config": config, "seed": seed, "labels": [], "evals": []}
                    )
                    label = (exp_name, variant.name)
                    if label not in entry["labels"]:
                        entry["labels"].append(label)
                    for evaluation in experiment.evaluations:
                        for job in _eval_jobs(
                            evaluation, p, exp_name, train_backend, installed, frictions
                        ):
                            if job not in entry["evals"]:
                                entry["evals"].append(job)
    return [
        Cell(key, e["config"], e["seed"], tuple(e["labels"]), tuple(e["evals"]))
        for key, e in merged.items()
    ]


def _eval_jobs(
    evaluation: Evaluation,
    p: Preset,
    exp_name: str,
    train_backend: str,
    installed: list[str],
    frictions: tuple[float, ...] | None,
) -> list[EvalJob]:
    """The jobs of one evaluation: backends x frictions x pushes x latencies x checkpoints,
    on the axes the preset's budget replaces, with ``frictions`` (``--frictions``) last."""
    grid = dict(p.budget(exp_name).grid)
    eval_frictions = grid.get("frictions", evaluation.frictions)
    if frictions and any(f is not None for f in eval_frictions):
        eval_frictions = tuple(frictions)
    pushes = grid.get("pushes", evaluation.pushes)
    latencies = grid.get("latencies_ms", evaluation.latencies_ms)
    clips = p.clip_set(evaluation.clips, exp_name)
    return [
        EvalJob(evaluation.name, clips, friction, backend, fraction, evaluation.record, push, lat)
        for backend in _eval_backends(evaluation.backends, train_backend, installed)
        for friction in eval_frictions
        for push in pushes
        for lat in latencies
        for fraction in evaluation.checkpoints
    ]


def _eval_backends(spec: tuple[str, ...], train_backend: str, installed: list[str]) -> list[str]:
    out: list[str] = []
    for item in spec:
        names = [train_backend] if item == "train" else installed if item == "all" else [item]
        out += [n for n in names if n not in out]
    return out


def checkpoint_for(run: RunDirectory, fraction: float, iterations: int) -> int:
    """The latest checkpoint at or before ``fraction`` of the budget (the first if none)."""
    available = run.list_checkpoints()
    target = fraction * iterations
    before = [c for c in available if c <= target + 1e-9]
    return before[-1] if before else available[0]


def missing_artifacts(cell: Cell, runs_root: Path) -> str | None:
    """What a cell's run lacks of what a done cell has (its directory, a finished status,
    its checkpoints, every evaluation's summary and table); None when nothing is missing.

    The registry only says a cell was done once: a run deleted or damaged since then is
    found here, and its cell queued again rather than reported as done.
    """
    run = RunDirectory(runs_root / cell.key)
    if not run.exists():
        return f"no run directory {run.path}"
    try:
        if not run.is_finished():
            return f"{run.path} is not finished"
    except RunError as exc:
        return str(exc)
    if not run.list_checkpoints():
        return f"{run.checkpoints} holds no checkpoint"
    for job in cell.evals:
        tag = job.tag(checkpoint_for(run, job.checkpoint_fraction, cell.config.iterations))
        for path in (run.eval_path(tag), run.eval_dir / f"{tag}.csv"):
            if not path.is_file():
                return f"evaluation {tag} has no {path.name} in {run.eval_dir}"
    return None


def run_cell(cell: Cell, runs_root: Path, progress: bool | None = False) -> dict[str, Any]:
    """Train (resume / reuse) and evaluate one cell; returns what was done and the results.

    Only data is written (the rollouts of recorded clips included); the Rerun recordings of
    those rollouts are made by :mod:`quadmimic.reports.recordings`.
    """
    # Here, not at the top: reading results back (reports) must not import torch and SB3.
    from quadmimic.agents.eval_run import evaluate_run
    from quadmimic.agents.trainer import train_to_finish

    run = RunDirectory(runs_root / cell.key)
    done: dict[str, Any] = {"key": cell.key, "trained": False, "evaluated": []}
    with run.lock():  # two grids (or a grid and a sweep) may share a run
        done["trained"] = train_to_finish(cell.config, run.path, progress=progress)
        if run.is_finished() and not run.list_checkpoints():
            raise RunError(
                f"{run.path} is finished but its checkpoints are gone, so its evaluations "
                f"cannot be made: move the run aside (mv {run.path} {run.path}.old) and run "
                "again to train it anew"
            )
        loaded: dict = {}  # checkpoints, policies and clip sets, loaded once per cell
        for job in cell.evals:
            iteration = checkpoint_for(run, job.checkpoint_fraction, cell.config.iterations)
            tag = job.tag(iteration)
            if run.eval_path(tag).exists():
                continue
            try:
                evaluate_run(
                    run,
                    checkpoint=iteration,
                    clips=job.clips,
                    friction=job.friction,
                    backend=job.backend,
                    record_first=job.record,
                    tag=tag,
                    push=job.push,
                    latency_ms=job.latency_ms,
                    loaded=loaded,
                )
            except RealMotionsMissing as exc:
                # Real motion files are public data kept outside the project: a machine
                # without them still runs every other evaluation (the next run adds this one).
                done.setdefault("skipped", []).append(f"{tag}: {exc}")
                continue
            done["evaluated"].append(tag)
    final = run.final_eval()
    if final is not None:
        done["final"] = final
    return done
