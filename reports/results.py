"""Stored results of an experiment, read back from the run directories (no training).

The cells are recomputed from the experiment catalogue (pure config), so the report finds
exactly the runs ``bench run`` wrote: ``runs/<config hash>/``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from quadmimic.agents.evaluate import PER_CLIP_COLUMNS
from quadmimic.agents.run_dir import RunDirectory, RunError
from quadmimic.assets.storage import runs_dir
from quadmimic.assets.stored import DamagedFileError, read_json, read_npz
from quadmimic.experiments.catalog import EXPERIMENTS, PRESETS
from quadmimic.experiments.cells import SEEDS_LIMIT, Cell, EvalJob, checkpoint_for, expand

MAX_SEEDS = SEEDS_LIMIT  # seeds probed for stored runs of a cell
MAX_TABLE_BYTES = 256 * 2**20  # one stored CSV (the paper set's per-clip table is ~100 kB)
METRIC_COLUMNS = ("iteration", "train/episode_reward_mean", "eval/clips")  # the report's
MAX_ROLLOUT_BYTES = 2**30


class Skipped(dict):
    """What a report left out, file -> why (damaged, missing a part); one entry per file."""

    def add(self, path: Path | str, why: str) -> None:
        self.setdefault(str(path), why)

    def lines(self) -> list[str]:
        return [f"- `{path}`: {why}" for path, why in sorted(self.items())]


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
    skipped: Skipped = field(default_factory=lambda: Skipped())  # what was left out, shared

    def jobs(self, evaluation: str) -> list[EvalJob]:
        return [j for j in self.cell.evals if j.evaluation == evaluation]

    def job_tag(self, job: EvalJob) -> str | None:
        if not self.run.list_checkpoints():  # deleted: no job can be matched to a tag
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
        """The first rollout stored for evaluation ``tag`` (:func:`load_rollout`), if any; a
        damaged one is left out (and listed in :attr:`skipped`)."""
        folder = self.run.recordings / tag
        found = sorted(folder.glob("*.npz")) if folder.is_dir() else []
        if not found:
            return None
        try:
            return load_rollout(found[0])
        except DamagedFileError as exc:
            self.skipped.add(found[0], f"rollout not shown: {exc}")
            return None


def load_rollout(path: Path) -> dict:
    """A stored rollout: its arrays (``time``, ``base_pos``, ``reward/com``, ...), the clip's
    name (``clip``) and where its Rerun recording goes (``recording``).

    A damaged file raises :class:`~quadmimic.assets.stored.DamagedFileError` naming it."""
    path = Path(path)
    try:
        data = read_npz(path, limit=MAX_ROLLOUT_BYTES)
    except FileNotFoundError as exc:
        raise DamagedFileError(f"{path}: no such rollout file") from exc
    out: dict = {k.replace("__", "/"): v for k, v in data.items()}
    out["clip"] = path.stem
    out["recording"] = path.with_suffix(".rrd")
    return out


def read_table(path: Path, columns: tuple[str, ...] | list[str], numeric: bool = False):
    """A stored CSV with at least ``columns`` (``numeric``: every column numbers); anything
    else (empty, not UTF-8, torn, too large, other columns) raises
    :class:`~quadmimic.assets.stored.DamagedFileError` naming the file."""
    try:
        if path.stat().st_size > MAX_TABLE_BYTES:
            raise DamagedFileError(f"{path}: larger than {MAX_TABLE_BYTES} bytes")
        frame = pd.read_csv(path)
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError, OSError) as exc:
        # EmptyDataError is a ValueError; OSError: a directory where the file should be.
        first = (str(exc).strip() or type(exc).__name__).splitlines()[0][:160]
        raise DamagedFileError(f"{path}: not a readable table ({first})") from None
    lacking = [c for c in columns if c not in frame.columns]
    if lacking:
        raise DamagedFileError(f"{path}: lacks the column(s) {', '.join(lacking[:4])}")
    if numeric:
        wrong = [c for c in frame.columns if not pd.api.types.is_numeric_dtype(frame[c])]
        if wrong:
            raise DamagedFileError(f"{path}: column(s) {', '.join(wrong[:4])} are not numbers")
    return frame


def load_cells(
    experiment: str,
    preset_name: str,
    root: Path | None = None,
    recipe: str = "paper",
    backend: str = "mujoco",
    skipped: Skipped | None = None,
) -> list[CellResult]:
    """Every stored cell of ``experiment`` under ``preset_name`` and ``recipe`` trained on
    ``backend`` (any number of seeds).

    Damage is left out, never raised: a run whose status cannot be read is skipped, a
    damaged metrics table or evaluation (summary or table) is dropped from its run, and
    each goes into ``skipped`` (file -> why) for the report to list.
    """
    root = Path(root or runs_dir())
    skipped = skipped if skipped is not None else Skipped()
    out = []
    for cell in expand(experiment, preset_name, seeds=MAX_SEEDS, backend=backend, recipe=recipe):
        run = RunDirectory(root / cell.key)
        if not run.exists():
            continue
        try:
            finished = run.is_finished()
        except (RunError, OSError) as exc:
            skipped.add(run.path / "status.json", f"run left out: {exc}")
            continue
        if finished and not run.list_checkpoints():
            why = "run left out: its checkpoints are gone (`bench run` says how to redo it)"
            skipped.add(run.checkpoints, why)
            continue
        metrics = _metrics(run, skipped)
        evals, meta = _evaluations(run, skipped)
        for exp_name, variant in cell.labels:
            if exp_name != experiment:
                continue
            result = CellResult(
                experiment,
                variant,
                cell.seed,
                cell.config.backend,
                cell,
                run,
                metrics,
                finished,
                dict(evals),
                dict(meta),
                skipped,
            )
            out.append(result)
    return out


def _metrics(run: RunDirectory, skipped: Skipped) -> pd.DataFrame | None:
    if not run.metrics_path.exists():
        return None
    try:
        return read_table(run.metrics_path, METRIC_COLUMNS, numeric=True)
    except DamagedFileError as exc:
        skipped.add(run.metrics_path, f"training curves left out: {exc}")
        return None


def _evaluations(run: RunDirectory, skipped: Skipped) -> tuple[dict, dict]:
    evals, meta = {}, {}
    paths = sorted(run.eval_dir.glob("*.json")) if run.eval_dir.is_dir() else []
    for path in paths:
        tag = path.stem
        csv_path = run.eval_dir / f"{tag}.csv"
        if not csv_path.exists():
            continue
        try:
            summary = read_json(path, "evaluation summary")
        except (DamagedFileError, OSError) as exc:
            skipped.add(path, f"evaluation left out: {exc}")
            continue
        try:
            table = read_table(csv_path, PER_CLIP_COLUMNS)
        except DamagedFileError as exc:
            skipped.add(csv_path, f"evaluation left out: {exc}")
            continue
        evals[tag], meta[tag] = table, summary
    return evals, meta


def presets_with_results(
    experiment: str,
    root: Path | None = None,
    complete: bool = False,
    recipe: str = "paper",
    backend: str = "mujoco",
) -> list[str]:
    """Presets for which ``experiment`` has a finished run (``complete``: for every variant),
    largest first.

    Two presets can name the very same runs (``findings-smoke`` under the paper recipe is
    ``smoke``'s grid): the report is then labelled with the one whose own recipe is
    ``recipe``, the preset that ran them, not the larger namesake.
    """
    found = []
    for name in reversed(list(PRESETS)):
        if complete:
            ok = _complete(experiment, name, root, recipe, backend)
        else:
            ok = any(c.finished for c in load_cells(experiment, name, root, recipe, backend))
        if ok:
            found.append(name)
    keys = {name: _cell_keys(experiment, name, recipe, backend) for name in found}
    return [
        name
        for name in found
        if PRESETS[name].recipe == recipe
        or not any(
            keys[other] == keys[name] and PRESETS[other].recipe == recipe
            for other in found
            if other != name
        )
    ]


def _cell_keys(experiment: str, preset_name: str, recipe: str, backend: str) -> frozenset[str]:
    cells = expand(experiment, preset_name, seeds=MAX_SEEDS, backend=backend, recipe=recipe)
    return frozenset(c.key for c in cells)


def _complete(
    experiment: str, preset_name: str, root: Path | None, recipe: str, backend: str
) -> bool:
    """Seed 0 of every cell trained and every evaluation the experiment asks for stored."""
    root = Path(root or runs_dir())
    for cell in expand(experiment, preset_name, seeds=1, backend=backend, recipe=recipe):
        run = RunDirectory(root / cell.key)
        try:
            if not run.is_finished() or not run.list_checkpoints():
                return False
        except (RunError, OSError):  # a damaged status: load_cells lists it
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
