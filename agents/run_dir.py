"""A training run on disk; nothing in it is ever half-written.

::

    RUN/
      config.json          the TrainConfig (its hash names the run by default)
      metrics.csv          one row per policy iteration (pandas.read_csv)
      checkpoints/iter_000050/  model.zip (policy + optimizer), obs_norm.npz, state.json
      eval/                per-clip and per-type evaluation tables (CSV)
      eval/training/       per-clip results of every evaluation during training (AMS's)
      recordings/<tag>/    rollouts of recorded evaluation clips (.npz; .rrd beside them
                           once the Rerun writer of quadmimic.reports has run)
      status.json          running | stopped | finished, last iteration

Beside the run, ``.locks/<run name>.lock`` serialises the processes that train or evaluate it.

:class:`RunDirectory` owns this contract: paths, the config, the status (``is_finished``),
the final evaluation (``final_eval``) and the lock (``lock``). Checkpoints are written into a
temporary directory and renamed into place, so a directory named ``iter_*`` is complete
(one that does not validate is set aside on resume).
Metric rows are appended and flushed one by one; on resume rows after the checkpoint's
iteration (and a torn last line from a kill) are dropped, so every iteration appears exactly
once. Each checkpoint carries the rows up to it:
a deleted or damaged ``metrics.csv`` is rebuilt from them rather than losing history.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import shutil
from pathlib import Path
from typing import Any

from quadmimic.agents.config import TrainConfig, load_config_text, save_config
from quadmimic.assets.storage import file_lock, naming, runs_dir, write_atomic
from quadmimic.assets.stored import MAX_JSON_BYTES, DamagedFileError, parse_json, read_bounded
from quadmimic.envs.config import ConfigError

FINISHED = "finished"
FINAL_TAG = "final"  # the evaluation on the training clips after the last iteration


def disturbance_suffix(push: float, latency_ms: float, precision: str = "float32") -> str:
    """The tag suffix of an evaluation under fixed disturbances and of a float64 policy ('' for
    an undisturbed float32 one, the default)."""
    suffix = f"-push{push:g}-lat{latency_ms:g}" if push > 0 or latency_ms > 0 else ""
    return suffix + ("-f64" if precision == "float64" else "")


class RunError(RuntimeError):
    """A run directory is missing, foreign, or does not match the requested config."""


class MetricsTable:
    """Append-only CSV with a fixed header; one row per iteration."""

    def __init__(self, path: Path, columns: list[str]):
        self.path = path
        self.columns = columns
        self.rows: list[str] = []  # the rows written or kept by this process, as CSV lines

    def text(self) -> str:
        """The table as this process wrote and kept it (what a checkpoint saves)."""
        return "".join(f"{line}\n" for line in [",".join(self.columns), *self.rows])

    def ensure(self) -> None:
        if not self.path.exists():
            write_atomic(self.path, ",".join(self.columns) + "\n")
            return
        header = self.path.read_text().split("\n", 1)[0].split(",")
        if header != self.columns:
            raise RunError(
                f"{self.path} has columns {header[:4]}…, this run writes {self.columns[:4]}…; "
                "it belongs to another version of the trainer"
            )

    def append(self, row: dict[str, Any]) -> None:
        unknown = set(row) - set(self.columns)
        if unknown:
            raise KeyError(f"metric(s) not in the table's columns: {sorted(unknown)}")
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerow([_cell(row.get(c)) for c in self.columns])
        with naming(self.path), open(self.path, "a") as f:
            f.write(buffer.getvalue())
            f.flush()
            os.fsync(f.fileno())
        self.rows.append(buffer.getvalue().rstrip("\n"))

    def truncate_after(self, iteration: int) -> int:
        """Keep rows with ``iteration <= iteration`` (and only whole rows); returns kept rows."""
        text = self.path.read_text() if self.path.exists() else ""
        lines = text.split("\n")
        header, body = lines[0], lines[1:]
        complete = text.endswith("\n")
        if not complete:
            body = body[:-1]  # torn last line: the process died mid-write
        kept = []
        for line in body:
            if not line:
                continue
            number = _row_iteration(line, len(self.columns))
            if number is None or number > iteration:
                break
            kept.append(line)
        write_atomic(self.path, "\n".join([header, *kept]) + "\n")
        self.rows = kept
        return len(kept)

    def resume_at(self, iteration: int, saved: str | None) -> str | None:
        """Rows 1..``iteration`` exactly, on disk and in memory, for a resume from a checkpoint
        that saved ``saved`` (its copy of the table; None for checkpoints that predate it).

        Rows that are missing or malformed are rebuilt from the copy (the return value says
        so, for a warning); without a copy they are refused rather than silently dropped.
        """
        if saved is None:
            self.ensure()
            self.truncate_after(iteration)
            numbers = [_row_iteration(line, len(self.columns)) for line in self.rows]
            if numbers != list(range(1, iteration + 1)):
                raise RunError(
                    f"{self.path} holds {len(numbers)} whole rows up to iteration {iteration}, "
                    f"not rows 1..{iteration} (a row is missing or malformed), and the "
                    "checkpoint predates saved metrics: restore the file or start a new run"
                )
            return None
        lines = saved.rstrip("\n").split("\n")
        if lines[0].split(",") != self.columns:
            raise RunError(
                f"the checkpoint's metrics have columns {lines[0].split(',')[:4]}…, this run "
                f"writes {self.columns[:4]}…; it belongs to another version of the trainer"
            )
        current = self.path.read_text() if self.path.exists() else ""
        prefix = "".join(f"{line}\n" for line in lines)
        if current.startswith(prefix):
            self.truncate_after(iteration)  # only rows after the checkpoint (or a torn one) go
            if self.rows == lines[1:]:
                return None
        self.rows = lines[1:]
        write_atomic(self.path, prefix)
        return (
            f"{self.path}: rows up to iteration {iteration} were missing or malformed; "
            "rebuilt from the checkpoint"
        )


def _row_iteration(line: str, width: int) -> int | None:
    """The iteration of a whole, well-formed row; None for anything else."""
    try:
        fields = next(csv.reader([line]))
    except (csv.Error, StopIteration):
        return None
    if len(fields) != width or not fields[0].isdigit():
        return None
    return int(fields[0])


def _cell(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


class _Entry:
    """A file or folder of the run directory, read as a path: ``run.eval_dir``."""

    def __init__(self, name: str):
        self.name = name

    def __get__(self, run: RunDirectory, owner: type | None = None) -> Path:
        return run.path / self.name


class RunDirectory:
    """Paths and bookkeeping of one run."""

    # -- layout (see the module docstring) ---------------------------------------------------
    config_path = _Entry("config.json")
    metrics_path = _Entry("metrics.csv")
    checkpoints = _Entry("checkpoints")
    eval_dir = _Entry("eval")
    recordings = _Entry("recordings")

    def __init__(self, path: Path | str):
        self.path = Path(path)

    # -- config ----------------------------------------------------------------------------
    def exists(self) -> bool:
        return self.config_path.exists()

    def load_config(self) -> TrainConfig:
        if not self.config_path.exists():
            raise RunError(f"{self.path} is not a run directory (no config.json)")
        try:
            text = read_bounded(self.config_path, MAX_JSON_BYTES, "config.json").decode()
            parse_json(text, self.config_path)  # depth and syntax, before the config parser
            return load_config_text(text)
        except (DamagedFileError, RecursionError) as exc:
            raise RunError(f"{exc}; restore it or start a new run") from None
        except (ConfigError, UnicodeDecodeError) as exc:
            raise RunError(f"{self.config_path}: {exc}") from exc

    def initialise(self, config: TrainConfig) -> None:
        """Create the run, or accept an existing one with the same config."""
        if self.exists():
            existing = self.load_config()
            if existing != config:
                raise RunError(
                    f"{self.path} holds a run with a different config; use --resume to continue "
                    "it, or another directory"
                )
            return
        self.path.mkdir(parents=True, exist_ok=True)
        write_atomic(self.config_path, save_config(config))

    # -- status, final evaluation, lock ------------------------------------------------------
    def status(self) -> dict[str, Any]:
        path = self.path / "status.json"
        return _json_object(path) if path.exists() else {"state": "new"}

    def set_status(self, **fields: Any) -> None:
        write_atomic(self.path / "status.json", json.dumps(fields, indent=2) + "\n")

    def is_finished(self) -> bool:
        """Trained to its last iteration (its final evaluation may still be missing)."""
        return self.status().get("state") == FINISHED

    def eval_path(self, tag: str) -> Path:
        """The summary (JSON) of evaluation ``tag``; its tables sit beside it."""
        return self.eval_dir / f"{tag}.json"

    def final_eval(self) -> dict[str, Any] | None:
        """The summary of the final evaluation on the training clips, if it is stored."""
        path = self.eval_path(FINAL_TAG)
        return _json_object(path) if path.exists() else None

    def lock(self):
        """An exclusive lock on this run (a context manager): one process trains or evaluates
        it at a time, whichever grid, sweep or command asked."""
        return file_lock(self.path.parent / ".locks" / f"{self.path.name}.lock")

    # -- checkpoints -----------------------------------------------------------------------
    def checkpoint_dir(self, iteration: int) -> Path:
        return self.checkpoints / f"iter_{iteration:06d}"

    def list_checkpoints(self) -> list[int]:
        if not self.checkpoints.is_dir():
            return []
        return sorted(
            int(p.name[5:])
            for p in self.checkpoints.iterdir()
            if p.is_dir() and p.name.startswith("iter_") and p.name[5:].isdigit()
        )

    def latest_checkpoint(self) -> int | None:
        found = self.list_checkpoints()
        return found[-1] if found else None

    def begin_checkpoint(self, iteration: int) -> Path:
        tmp = self.checkpoints / f".tmp_iter_{iteration:06d}"
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir(parents=True)
        return tmp

    def set_aside_checkpoint(self, iteration: int) -> Path:
        """Rename a checkpoint that does not validate to ``.invalid_iter_*`` (kept, ignored)."""
        source = self.checkpoint_dir(iteration)
        target = self.checkpoints / f".invalid_{source.name}"
        n = 1
        while target.exists():
            target = self.checkpoints / f".invalid_{source.name}.{n}"
            n += 1
        os.replace(source, target)
        return target

    def commit_checkpoint(self, tmp: Path, iteration: int) -> Path:
        final = self.checkpoint_dir(iteration)
        if final.exists():  # re-reached after a resume: the new one replaces it
            shutil.rmtree(final)
        os.replace(tmp, final)
        return final


def _json_object(path: Path) -> dict[str, Any]:
    """A JSON object file of the run; anything else (damaged, a list) is a :class:`RunError`
    naming the file, not a traceback from whoever reads a key of it."""
    try:
        data = json.loads(path.read_text())
    except (ValueError, RecursionError) as exc:  # JSONDecodeError, UnicodeDecodeError
        raise RunError(f"{path} is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise RunError(f"{path} must hold a JSON object, got {type(data).__name__}")
    return data


def resolve_run(spec: str | Path) -> RunDirectory:
    """A run by path, or by name under the data directory's ``runs/``."""
    path = Path(spec)
    if not path.exists() and not path.is_absolute():
        path = runs_dir() / spec
    run = RunDirectory(path)
    if not run.exists():
        raise RunError(f"no run at {spec!r} (looked in {path})")
    return run
