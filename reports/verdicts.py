"""The report's verdict table: every finding of the catalogue, decided from stored runs.

Each :class:`~quadmimic.experiments.verdict.Finding` names a metric; :data:`METRICS` computes
it for one run (one value per seed and engine), and the decision rule of
:mod:`quadmimic.experiments.verdict` turns the values of the two variants into the effect,
its 95 % interval and the verdict. A metric a run lacks (an evaluation not stored yet, a
preset that records no rollout) is left out, so a finding with fewer than two runs on a side
reads *inconclusive* rather than a number from one seed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import lru_cache

import numpy as np
import pandas as pd

from quadmimic.agents.run_dir import FINAL_TAG
from quadmimic.assets.robot.kinematics import forward_kinematics
from quadmimic.assets.robot.model import load_robot
from quadmimic.envs.motion_library import MotionLibrary
from quadmimic.experiments.catalog import EXPERIMENTS, PRESETS
from quadmimic.experiments.verdict import (
    CONTRADICTED,
    INCONCLUSIVE,
    REPRODUCED,
    Effect,
    Finding,
    decide_finding,
)
from quadmimic.reports.results import CellResult
from quadmimic.reports.tables import markdown_table


def final_train(c: CellResult) -> pd.DataFrame | None:
    """The run's final evaluation on its training clips, on the engine it trained on."""
    jobs = c.jobs("train")
    matching = [j for j in jobs if j.backend == c.backend] or jobs
    for job in matching:
        df = c.evaluation(job)
        if df is not None:
            return df
    return c.evals.get(FINAL_TAG)


def _share(column: str) -> Callable[[CellResult, Finding], float | None]:
    def value(c: CellResult, finding: Finding) -> float | None:
        df = final_train(c)
        return None if df is None or not len(df) else float(df[column].mean())

    return value


def _failed(c: CellResult, finding: Finding) -> float | None:
    df = final_train(c)
    return None if df is None or not len(df) else float((~df["survived"].astype(bool)).sum())


def _failed_mean(c: CellResult, finding: Finding) -> float | None:
    if c.metrics is None or "eval/clips" not in c.metrics:
        return None
    evals = c.metrics.dropna(subset=["eval/clips"])
    if not len(evals):
        return None
    return float((evals["eval/clips"] - evals["eval/survived"]).mean())


def _reward(c: CellResult, finding: Finding) -> float | None:
    if c.metrics is None:
        return None
    tail = c.metrics["train/episode_reward_mean"].dropna().tail(10)
    return float(tail.mean()) if len(tail) else None


def _validation(c: CellResult, finding: Finding) -> float | None:
    for job in c.jobs("validation"):
        df = c.evaluation(job)
        if df is not None and len(df):
            return float(df["survived"].mean())
    return None


def _star(column: str) -> Callable[[CellResult, Finding], float | None]:
    """Mean over the finding's frictions of a star-trace number (None if one is missing)."""

    def value(c: CellResult, finding: Finding) -> float | None:
        jobs = [j for j in c.jobs("star") if j.checkpoint_fraction == 1.0]
        wanted = finding.frictions or tuple(j.friction for j in jobs)
        numbers = []
        for friction in wanted:
            job = next((j for j in jobs if j.friction == friction), None)
            df = c.evaluation(job) if job else None
            if df is None or not len(df):
                return None
            row = df.iloc[0]
            numbers.append(
                row["end_time_s"] / row["duration_s"] if column == "completion" else row[column]
            )
        return float(np.mean(numbers)) if numbers else None

    return value


@lru_cache(maxsize=8)
def _library(clips: str) -> MotionLibrary:
    return MotionLibrary.from_clip_set(clips)


def height_error(rollout: dict, motions: MotionLibrary) -> float:
    """Mean |CoM height − reference| over the whole clip; after an early end the robot
    counts as lying on the ground (error = the reference height), so ending early never
    lowers the error."""
    clip_id = motions.names.index(rollout["clip"])
    times = np.asarray(rollout["time"], dtype=float)
    kin = forward_kinematics(
        load_robot(), rollout["base_pos"], rollout["base_quat"], rollout["joint_pos"]
    )
    reference = motions.query(np.full(len(times), clip_id), times).com[:, 2]
    errors = list(np.abs(kin.com[:, 2] - reference))
    dt = float(np.median(np.diff(times))) if len(times) > 1 else 0.02
    duration = float(motions.duration[clip_id])
    last = float(times[-1]) if len(times) else 0.0
    missing = last + dt * np.arange(1, int(max(0.0, duration - last) / dt + 1e-6) + 1)
    if len(missing):
        errors += list(motions.query(np.full(len(missing), clip_id), missing).com[:, 2])
    return float(np.mean(errors))


def _jump(c: CellResult, finding: Finding) -> float | None:
    job = next(
        (j for j in c.jobs("multi_jump") if j.checkpoint_fraction == finding.checkpoint), None
    )
    rollout = c.rollout(job) if job else None
    return None if rollout is None else height_error(rollout, _library(job.clips))


def _transfer(c: CellResult, finding: Finding) -> float | None:
    own = other = None
    for job in c.jobs("train"):
        df = c.evaluation(job)
        if df is None or not len(df):
            continue
        if job.backend == c.backend:
            own = float(df["survived"].mean())
        else:
            other = float(df["survived"].mean())
    return None if own is None or other is None else other - own


# metric -> (value of one run, description, scale for display, unit of a level)
METRICS: dict[str, tuple[Callable[[CellResult, Finding], float | None], str, float, str]] = {
    "train_survived": (_share("survived"), "training clips survived", 100, "%"),
    "train_tracked": (_share("tracked"), "training clips tracked", 100, "%"),
    "failed_clips": (_failed, "failed training clips at the end", 1, " clips"),
    "failed_clips_mean": (_failed_mean, "failed clips, mean over training evaluations", 1, ""),
    "episode_reward": (_reward, "average episodic reward, last 10 iterations", 1, ""),
    "validation_survived": (_validation, "validation clips survived", 100, "%"),
    "star_completion": (_star("completion"), "star trace completed (end / length)", 100, "%"),
    "star_com_error": (_star("com_error_mean"), "star-trace mean CoM error", 1, " m"),
    "jump_height_error": (_jump, "jump-clip mean CoM-height error", 1, " m"),
    "transfer_gap": (_transfer, "survived on the other engine − on its own", 100, " pp"),
}


def finding_values(finding: Finding, cells: Sequence[CellResult]) -> tuple[list, list]:
    """Per-run values of the finding's variant and of its baseline (empty without one)."""
    value = METRICS[finding.metric][0]

    def of(variant: str | None) -> list:
        return [value(c, finding) for c in cells if c.variant == variant and c.finished]

    return of(finding.variant), of(finding.baseline) if finding.baseline else []


def _effect_text(finding: Finding, effect: Effect) -> str:
    if math.isnan(effect.mean):
        return "–"
    _, _, scale, unit = METRICS[finding.metric]
    difference = finding.baseline is not None or unit == " pp"
    if finding.baseline is not None and unit == "%":
        unit = " pp"  # a difference of shares: percentage points
    unit = " %" if unit == "%" else unit
    digits = 3 if unit == " m" else 1
    mean = f"{scale * effect.mean:{'+' if difference else ''}.{digits}f}"
    return f"{mean} ± {scale * effect.half_width:.{digits}f}{unit}"


def _expected(finding: Finding) -> str:
    """The paper's side in the units the effect is shown in, e.g. ``ours > 85 %``."""
    _, _, scale, unit = METRICS[finding.metric]
    if finding.threshold == 0:
        return finding.expected()
    side = ">" if finding.direction == "greater" else "<"
    unit = " %" if unit == "%" else unit
    lhs = finding.variant if finding.baseline is None else f"{finding.variant} − {finding.baseline}"
    return f"{lhs} {side} {scale * finding.threshold:g}{unit}"


def _budget_text(cells: Sequence[CellResult]) -> str:
    if not cells:
        return "–"
    configs = {
        (c.cell.config.iterations, c.cell.config.num_envs, c.cell.config.clips) for c in cells
    }
    paper = PRESETS["paper"].iterations
    parts = []
    for iterations, envs, clips in sorted(configs):
        parts.append(
            f"{iterations} it × {envs} envs on `{clips}` ({100 * iterations / paper:.2g} % "
            f"of the paper preset's {paper:,} it)"
        )
    engines = sorted({c.backend for c in cells})
    return "; ".join(parts) + (f"; trained on {' and '.join(engines)}" if len(engines) > 1 else "")


def _verdict_text(effect: Effect) -> str:
    text = f"**{effect.verdict}**" if effect.verdict in (REPRODUCED, CONTRADICTED) else INCONCLUSIVE
    return text + (f" ({effect.reason})" if effect.reason else "")


def verdict_rows(name: str, cells: Sequence[CellResult]) -> list[list[str]]:
    """One table row per finding of experiment ``name``."""
    rows = []
    for finding in EXPERIMENTS[name].findings:
        values, baseline = finding_values(finding, cells)
        effect = decide_finding(finding, values, baseline)
        if not cells:
            effect = Effect(math.nan, math.nan, math.nan, (), INCONCLUSIVE, "no stored runs")
        seeds = " vs ".join(str(n) for n in effect.seeds) if effect.seeds else "–"
        engines = {c.backend for c in cells}
        if effect.seeds and len(engines) > 1:  # one run per seed and engine
            seeds += f" runs ({len(engines)} engines)"
        metric = f"{METRICS[finding.metric][1]}; paper: {_expected(finding)}"
        rows.append(
            [
                f"{name}: {finding.name}",
                finding.claim,
                metric,
                _effect_text(finding, effect),
                seeds,
                _budget_text(cells),
                _verdict_text(effect),
            ]
        )
    return rows


def verdict_table(sections: Sequence[tuple[str, Sequence[CellResult]]]) -> list[str]:
    """The verdict table (markdown lines) of the experiments reported, in their order."""
    rows = [row for name, cells in sections for row in verdict_rows(name, cells)]
    if not rows:
        return []
    header = [
        "finding",
        "paper's claim",
        "our metric",
        "effect (mean ± 95 % CI)",
        "seeds",
        "budget",
        "verdict",
    ]
    return [
        "## Verdicts",
        "",
        "Each finding's effect is the difference of the variants' means over seeds (Welch "
        "95 % t-interval) or one variant's mean against the stated level (one-sample t): "
        "*reproduced* when the whole interval lies on the paper's side, *contradicted* when it "
        "lies on the other, *inconclusive* otherwise or with fewer than 2 seeds on a side. "
        "The rule and each finding's side are declared in `experiments/catalog.py` before "
        "anything runs.",
        "",
        *markdown_table(header, rows),
        "",
    ]
