"""TensorBoard event files of a run's metric rows, and W&B when asked for.

Every row that enters ``metrics.csv`` is also written to ``RUN/tensorboard/`` as scalars under
the same namespaced names (``train/…``, ``reward/…``, ``eval/…``, ``ams/…``, ``sampler/…``),
at the row's env-step count, so ``tensorboard --logdir $QUADMIMIC_HOME/runs`` compares runs of
any size by samples. ``metrics.csv`` stays the record: the event files are written beside it
and never read back by training, so they cannot change a run's results.

Resume: a run killed after its last checkpoint has rows in its event file that
``metrics.csv`` drops. The writer of a resumed run starts with TensorBoard's purge marker at
the checkpoint's step, which makes TensorBoard discard those orphaned points, so each
iteration shows once, as in the table. The file is flushed at every checkpoint, so a kill
loses no row the checkpoint keeps.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from quadmimic.envs.config import ConfigError

EVENTS_DIR = "tensorboard"


def is_metric(name: str) -> bool:
    """Namespaced columns are metrics; ``iteration``, ``timesteps``, ``wall_s`` are the axes."""
    return "/" in name


def require_wandb():
    """The ``wandb`` module, or a one-line error saying how to get it."""
    try:
        import wandb
    except ImportError as exc:
        raise ConfigError(
            "--wandb needs the wandb package, which is not installed: pip install wandb"
        ) from exc
    return wandb


class EventLog:
    """Writes metric rows of the run at ``run_dir`` as TensorBoard scalars (and to the W&B
    project ``wandb_project`` if given). ``resume_step``: the env steps at the checkpoint a
    resumed run continues from (None for a new run)."""

    def __init__(
        self,
        run_dir: Path | str,
        resume_step: int | None = None,
        wandb_project: str | None = None,
        wandb_config: Mapping[str, Any] | None = None,
    ):
        from tensorboardX import SummaryWriter

        self.path = Path(run_dir) / EVENTS_DIR
        # purge_step marks every point at or after it as stale; the checkpoint's own row
        # (at resume_step) is kept, the rows a kill left after it are dropped.
        purge = None if resume_step is None else resume_step + 1
        self.writer = SummaryWriter(str(self.path), purge_step=purge, flush_secs=30)
        self.wandb_run = None
        if wandb_project:
            wandb = require_wandb()
            run_name = Path(run_dir).name
            self.wandb_run = wandb.init(
                project=wandb_project,
                name=run_name,
                id=run_name,
                resume="allow",
                dir=str(run_dir),
                config=dict(wandb_config or {}),
            )

    def write(self, row: Mapping[str, Any]) -> None:
        """One metric row: its finite namespaced values at step ``row["timesteps"]``."""
        step = int(row["timesteps"])
        values = {
            k: float(v)
            for k, v in row.items()
            if is_metric(k) and v is not None and math.isfinite(float(v))
        }
        for name, value in values.items():
            self.writer.add_scalar(name, value, global_step=step)
        if self.wandb_run is not None:
            self.wandb_run.log(values, step=step)

    def flush(self) -> None:
        self.writer.flush()

    def _abandon(self) -> None:
        """Stop tensorboardX's writer threads and mark them closed after a failed close, so
        its exit hook does not fail (and print a traceback) the same way again."""
        writers = getattr(self.writer, "all_writers", None) or {}
        for file_writer in list(writers.values()):
            events = getattr(file_writer, "event_writer", None)
            worker = getattr(events, "_worker", None)
            if worker is not None:
                with contextlib.suppress(Exception):
                    worker.stop()
            if events is not None:
                events._closed = True

    def close(self) -> None:
        """Close the event file; a failing close (a full disk) only warns: it runs in the
        trainer's cleanup, where raising would hide the error that stopped training, and the
        metrics table and checkpoints hold everything the event file does."""
        try:
            self.writer.close()
        except OSError as exc:
            print(f"warning: {self.path}: TensorBoard events not closed: {exc}", file=sys.stderr)
            self._abandon()
        if self.wandb_run is not None:
            self.wandb_run.finish()
