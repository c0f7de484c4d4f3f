"""A tiny trained run, copies of it, and the tables two runs are compared by."""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd

from quadmimic.agents.config import TrainConfig, train_config

# Two checkpoints (iterations 2 and 4), AMS evaluations at both, observation normalisation
# and the adaptive-KL rate on (the defaults): every kind of state a resume restores. The
# built-in clips at 2 s, not 10: each evaluation then costs a fifth, and it is most of a
# tiny run.
TINY = {
    "clips": "stand_trot_2s",
    "num_envs": 4,
    "iterations": 4,
    "checkpoint_every": 2,
    "sampler": {"name": "ams"},
    "eval": {"interval": 2},
    "ppo": {"n_steps": 8, "batch_size": 32},
}
# Wall-clock columns: the only ones two runs of the same computation may differ in.
TIMING = [
    "wall_s",
    "train/steps_per_s",
    "train/rollout_s",
    "train/update_s",
    "train/learner_share",
    "eval/seconds",
]


def tiny_config(**changes) -> TrainConfig:
    return train_config({**TINY, **changes}, {})


def copy_run(source: Path, target: Path, keep_up_to: int | None = None) -> Path:
    """A copy of a run; with ``keep_up_to`` the later checkpoints are gone (as after a kill)."""
    shutil.copytree(source, target)
    if keep_up_to is not None:
        for path in (target / "checkpoints").glob("iter_*"):
            if int(path.name[5:]) > keep_up_to:
                shutil.rmtree(path)
    return target


def tables(run: Path) -> tuple[pd.DataFrame, dict[str, bytes]]:
    """The metrics without wall-clock columns, and every evaluation file's bytes."""
    metrics = pd.read_csv(run / "metrics.csv").drop(columns=TIMING)
    files = sorted(p for p in (run / "eval").rglob("*") if p.is_file())
    return metrics, {p.relative_to(run).as_posix(): p.read_bytes() for p in files}


def assert_same_tables(a: Path, b: Path) -> None:
    (metrics_a, evals_a), (metrics_b, evals_b) = tables(a), tables(b)
    pd.testing.assert_frame_equal(metrics_a, metrics_b, check_exact=True)
    assert evals_a.keys() == evals_b.keys()
    for name in evals_a:
        assert evals_a[name] == evals_b[name], f"{name} differs"


def training_env(config: TrainConfig):
    """The venv, sampler and batched env ``train`` builds (for restore_training directly)."""
    from quadmimic.agents.trainer import build_training_env

    _, sampler, batched, venv = build_training_env(config)
    return venv, sampler, batched
