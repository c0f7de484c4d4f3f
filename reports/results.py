"""Stored results of an experiment, read back from the run directories (no training).

The cells are recomputed from the experiment catalogue (pure config), so the report finds
exactly the runs ``bench run`` wrote: ``runs/<config hash>/``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from quadmimic.agents.run_dir import RunDirectory
from quadmimic.assets.storage import runs_dir
from quadmimic.experiments.catalog import EXPERIMENTS, PRESETS
from quadmimic.experiments.cells import Cell, EvalJob, checkpoint_for, expand

MAX_SEEDS = 10  # seeds probed for stored runs of a cell


@dataclass
class CellResult:
    experiment: str
    variant: str
    seed: int
    backend: str
    cell: Cell
    run: RunDirectory
    metrics: pd.DataFrame | None
    finished: bool
    evals: dict[str, pd.DataFrame] = field(default_factory=dict)  # tag -> per clip
    meta: dict[str, dict] = field(default_factory=dict)  # tag -> eval json

    def jobs(self, evaluation: str) -> list[EvalJob]:
        return [j for j in self.cell.evals if j.evaluation == evaluation]

    def job_tag(self, job: EvalJob) -> str | None:
        if not self.run.list_checkpoints():
            return None
        return job.tag(
            checkpoint_for(self.run, job.checkpoint_fraction, self.cell.config.iterations)
        )

    def evaluation(self, job: EvalJob) -> pd.DataFrame | None:
        tag = self.job_tag(job)
        return self.evals.get(tag) if tag else None

    def rollout(self, job: EvalJob) -> dict | None:
        """The recorded rollout of the job's first recorded clip (arrays), if any."""
        tag = self.job_tag(job)
        return None if tag is None else self.stored_rollout(tag)

    def stored_rollout(self, tag: str) -> dict | None:
        """The first rollout stored for evaluation ``tag`` (:func:`load_rollout`), if any."""
        found = sorted((self.run.recordings / tag).glob("*.npz"))
        return load_rollout(found[0]) if found else None


def load_rollout(path: Path) -> dict:
    """A stored rollout: its arrays (``time``, ``base_pos``, ``reward/com``, ...), the clip's
    name (``clip``) and where its Rerun recording goes (``recording``)."""
    with np.load(path) as data:
        out = {k.replace("__", "/"): data[k] for k in data.files}
    out["clip"] = path.stem
    out["recording"] = path.with_suffix(".rrd")
    return out


def load_cells(
    experiment: str,
    preset_name: str,
    root: Path | None = None,
    recipe: str = "paper",
    backend: str = "mujoco",
) -> list[CellResult]:
    """Every stored cell of ``experiment`` under ``preset_name`` and ``recipe`` trained on
    ``backend`` (any number of seeds)."""
    root = Path(root or runs_dir())
    out = []
    for cell in expand(experiment, preset_name, seeds=MAX_SEEDS, backend=backend, recipe=recipe):
        run = RunDirectory(root / cell.key)
        if not run.exists():
            continue
        for exp_name, variant in cell.labels:
            if exp_name != experiment:
                continue
            metrics = pd.read_csv(run.metrics_path) if run.metrics_path.exists() else None
            result = CellResult(
                experiment,
                variant,
                cell.seed,
                cell.config.backend,
                cell,
                run,
                metrics,
                run.is_finished(),
            )
            for path in sorted(run.eval_dir.glob("*.json")):
                tag = path.stem
                csv_path = run.eval_dir / f"{tag}.csv"
                if csv_path.exists():
                    result.evals[tag] = pd.read_csv(csv_path)
                    result.meta[tag] = json.loads(path.read_text())
            out.append(result)
    return out


def presets_with_results(
    experiment: str,
    root: Path | None = None,
    complete: bool = False,
    recipe: str = "paper",
    backend: str = "mujoco",
) -> list[str]:
    """Presets for which ``experiment`` has a finished run (``complete``: for every variant),
    largest first."""
    found = []
    for name in reversed(list(PRESETS)):
        if complete:
            ok = _complete(experiment, name, root, recipe, backend)
        else:
            ok = any(c.finished for c in load_cells(experiment, name, root, recipe, backend))
        if ok:
            found.append(name)
    return found


def _complete(
    experiment: str, preset_name: str, root: Path | None, recipe: str, backend: str
) -> bool:
    """Seed 0 of every cell trained and every evaluation the experiment asks for stored."""
    root = Path(root or runs_dir())
    for cell in expand(experiment, preset_name, seeds=1, backend=backend, recipe=recipe):
        run = RunDirectory(root / cell.key)
        if not run.is_finished():
            return False
        for job in cell.evals:
            iteration = checkpoint_for(run, job.checkpoint_fraction, cell.config.iterations)
            if not run.eval_path(job.tag(iteration)).exists():
                return False
    return True


def experiments_with_results(
    root: Path | None = None, recipe: str = "paper", backend: str = "mujoco"
) -> list[str]:
    """Experiments whose every variant has a finished run of ``recipe`` on ``backend`` under
    some preset.

    A run shared with another experiment (the baseline is in most of them) does not make an
    experiment appear on its own.
    """
    return [
        name
        for name in EXPERIMENTS
        if presets_with_results(name, root, complete=True, recipe=recipe, backend=backend)
    ]
