"""``bench sweep report`` (and ``bench report sweep``): a sweep's study as markdown + PNG.

Sections: the best trial beside the paper's constants, parameter importances (optuna's
PED-ANOVA), the optimisation history and the evaluations each trial reported (pruned ones
stop early), and the best constants re-trained with several seeds beside the paper's, so the
improvement has a 95 % t-interval. The re-trained runs are content-addressed like every run:
``seeds`` > 0 trains the missing ones; with 0 the report uses whichever are stored.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from datetime import datetime
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import optuna
from matplotlib.ticker import MaxNLocator
from optuna.trial import FrozenTrial, TrialState

from quadmimic.agents.config import config_hash
from quadmimic.agents.run_dir import RunDirectory, RunError, write_atomic
from quadmimic.assets import data_home, runs_dir
from quadmimic.experiments.registry import default_storage_url, open_storage
from quadmimic.experiments.sweep_space import (
    STUDY_PREFIX,
    TIE_BREAK,
    SweepSetup,
    objective_value,
    setup_from_attrs,
)
from quadmimic.experiments.worker import main_log
from quadmimic.reports.figures import save_figure
from quadmimic.reports.results import format_ci, mean_ci

MAX_STORED_SEEDS = 10  # seeds probed for stored re-trained runs when none are trained here


# -- re-training the best constants with several seeds -----------------------------------------
def retrain(
    setup: SweepSetup,
    params: dict[str, float],
    seeds: int,
    runs_root: Path | None = None,
    train_missing: bool = True,
    label: str = "best",
    log=main_log,
) -> list[dict]:
    """Final evaluations of ``params`` with seeds ``definition.seed + 0..seeds-1``.

    The first seed is the sweep's own run of ``params`` (reused, not retrained). Without
    ``train_missing``, a seed with no finished run gives a row with ``tracked`` None.
    """
    from quadmimic.experiments.cells import Cell, run_cell

    root = Path(runs_root or runs_dir())
    rows = []
    for seed in range(setup.definition.seed, setup.definition.seed + seeds):
        config = setup.config(params, seed)
        key = config_hash(config)
        run = RunDirectory(root / key)
        if train_missing and run.status().get("state") != "finished":
            log(f"retrain {label} seed {seed}: run {key}")
            label_pair = (f"sweep:{setup.definition.name}", label)
            run_cell(Cell(key, config, seed, (label_pair,), ()), root)
        row: dict[str, Any] = {"seed": seed, "run": key, "tracked": None, "com_error": None}
        final = run.eval_dir / "final.json"
        if final.exists():
            data = json.loads(final.read_text())
            row["tracked"], row["clips"] = int(data["eval/tracked"]), int(data["eval/clips"])
            row["com_error"] = float(data["eval/com_error"])
            row["value"] = objective_value(row["tracked"], row["com_error"])
        rows.append(row)
    return rows


def compare_with_paper(
    setup: SweepSetup,
    params: dict[str, float],
    seeds: int,
    runs_root: Path | None = None,
    train_missing: bool = True,
    log=main_log,
) -> dict[str, Any]:
    """``params`` vs the paper's constants on the same seeds: tracked clips, mean ± 95 % CI.

    The improvement's interval is over the per-seed differences (paired by seed).
    """
    paper = setup.definition.paper_params()
    best = retrain(setup, params, seeds, runs_root, train_missing, "best", log)
    same = params == paper
    base = best if same else retrain(setup, paper, seeds, runs_root, train_missing, "paper", log)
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


# -- figures -----------------------------------------------------------------------------------
def history_figure(trials: list[FrozenTrial], paper_number: int | None, path: Path) -> Path:
    """Objective per trial (pruned: their last reported value) and the best so far."""
    fig, ax = plt.subplots(figsize=(7, 3.8))
    done = [t for t in trials if t.state == TrialState.COMPLETE]
    pruned = [t for t in trials if t.state == TrialState.PRUNED and t.intermediate_values]
    ax.plot(
        [t.number for t in done], [t.value for t in done], "o", color="tab:blue", label="complete"
    )
    ax.plot(
        [t.number for t in pruned],
        [_last(t) for t in pruned],
        "x",
        color="tab:gray",
        label="pruned (last reported)",
    )
    if done:
        best, xs, ys = -math.inf, [], []
        for t in done:
            best = max(best, t.value)
            xs.append(t.number)
            ys.append(best)
        ax.step(xs, ys, where="post", color="tab:green", label="best so far")
    paper = [t for t in done if t.number == paper_number]
    if paper:
        ax.plot(
            [paper[0].number],
            [paper[0].value],
            "*",
            ms=14,
            color="tab:red",
            label="paper's constants",
        )
    ax.set_xlabel("trial")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel(f"tracked clips − {TIE_BREAK}·CoM error")
    ax.set_title("optimisation history")
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def _last(trial: FrozenTrial) -> float:
    return trial.intermediate_values[max(trial.intermediate_values)]


def intermediate_figure(trials: list[FrozenTrial], path: Path) -> Path:
    """The value each trial reported at every evaluation; pruned trials end early."""
    fig, ax = plt.subplots(figsize=(7, 3.8))
    for t in trials:
        if not t.intermediate_values or t.state not in (TrialState.COMPLETE, TrialState.PRUNED):
            continue
        steps = sorted(t.intermediate_values)
        pruned = t.state == TrialState.PRUNED
        ax.plot(
            steps,
            [t.intermediate_values[s] for s in steps],
            "--" if pruned else "-",
            marker="o",
            ms=3,
            alpha=0.8,
            color="tab:gray" if pruned else None,
        )
    ax.set_xlabel("training iteration")
    ax.set_ylabel("reported value")
    ax.set_title("evaluations reported to the pruner (dashed gray: pruned)")
    return save_figure(fig, path)


def importance_figure(importances: dict[str, float], path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6, 3))
    names = list(importances)[::-1]
    ax.barh(names, [importances[n] for n in names], color="tab:blue")
    ax.set_xlabel("importance (PED-ANOVA, normalised)")
    return save_figure(fig, path)


def seeds_figure(comparison: dict[str, Any], path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for i, label in enumerate(("paper", "best")):
        values = [r["tracked"] for r in comparison[label] if r["tracked"] is not None]
        mean, half = mean_ci(values)
        ax.plot([i] * len(values), values, "o", alpha=0.5, color="tab:gray")
        if not math.isnan(mean):
            ax.errorbar(
                [i + 0.12],
                [mean],
                yerr=[0 if math.isnan(half) else half],
                fmt="s",
                capsize=6,
                color="tab:red" if label == "paper" else "tab:green",
            )
    ax.set_xticks([0, 1], ["paper's constants", "best trial's"])
    ax.set_xlim(-0.5, 1.5)
    ax.set_ylabel("tracked clips (per seed; mean ± 95 % CI)")
    return save_figure(fig, path)


# -- the report --------------------------------------------------------------------------------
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


def _importances(study: optuna.Study, complete: int) -> tuple[dict[str, float], str]:
    if complete < 2:
        return {}, f"too few complete trials ({complete}) for parameter importances"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        importances = optuna.importance.get_param_importances(study)
    notes = sorted({str(w.message) for w in caught if "importance" in str(w.message).lower()})
    return importances, " ".join(notes)


def _fmt(value: float | None, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return f"{value:.{digits}g}"


def _seconds(value: float | None) -> str:
    """Whole seconds past 10 s (``142``, not ``1.4e+02``), one decimal below."""
    if value is None or math.isnan(float(value)):
        return "–"
    return f"{value:.0f}" if value >= 10 else f"{value:.1f}"


def build_sweep_report(
    study_name: str | None,
    out_dir: Path | str | None = None,
    storage: str | None = None,
    seeds: int = 0,
    runs_root: Path | None = None,
) -> Path:
    """Write ``OUT/sweep.md`` and its PNGs for ``study_name`` (default: the latest sweep).

    ``seeds`` > 0 first trains the best and the paper's constants with that many seeds (runs
    already stored are reused); with 0 the re-trained section uses the stored runs only.
    """
    rdb = open_storage(storage)
    name = study_name or latest_sweep(rdb)
    try:
        study = optuna.load_study(study_name=name, storage=rdb)
    except KeyError as exc:
        raise RunError(f"no study {name!r} in {storage or default_storage_url()}") from exc
    setup = setup_from_attrs(study.user_attrs)
    out = Path(out_dir or data_home() / "reports")
    figures = out / "sweep_figures"
    trials = study.get_trials(deepcopy=False)
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    paper = setup.definition.paper_params()
    paper_trial = next((t for t in complete if t.params == paper), None)
    best = study.best_trial if complete else None
    counts: dict[str, int] = {}
    for t in trials:
        state = "skipped" if "skipped" in t.user_attrs else t.state.name.lower()
        counts[state] = counts.get(state, 0) + 1
    seconds = sum(float(t.user_attrs.get("seconds") or 0) for t in trials)
    starts = [t.datetime_start for t in trials if t.datetime_start]
    ends = [t.datetime_complete for t in trials if t.datetime_complete]
    span = (max(ends) - min(starts)).total_seconds() if starts and ends else math.nan
    b = setup.base
    lines = [
        f"# Sweep `{setup.definition.name}`: {setup.definition.title}",
        "",
        f"- study `{name}` ({storage or default_storage_url()})",
        f"- preset `{setup.preset}`, clips `{b.clips}`, {b.iterations} iterations per trial "
        f"({b.num_envs} envs, evaluated every {b.eval.interval}), backend {b.backend}, "
        f"training seed {setup.definition.seed}",
        f"- sampler {setup.sampler}, pruner {setup.pruner}; trials: "
        + ", ".join(f"{n} {s}" for s, n in sorted(counts.items())),
        f"- objective: tracked clips − {TIE_BREAK} × min(mean CoM error / 1 m, 1) on the "
        f"training clips (one more tracked clip outweighs any error difference)",
        f"- wall time from the first trial's start to the last one's end: {span:.0f} s "
        f"(all workers); trial time summed: {seconds:.0f} s",
        "",
        "## Best trial vs the paper's constants",
        "",
    ]
    lines += _best_table(setup, best, paper_trial)
    lines += ["", "## Parameter importances", ""]
    importances, note = _importances(study, len(complete))
    if importances:
        path = importance_figure(importances, figures / "importances.png")
        lines += ["| param | importance |", "|---|---|"]
        lines += [f"| {k} | {v:.3f} |" for k, v in importances.items()]
        lines += ["", _image(path, out, "parameter importances")]
    if note:
        lines += ["", f"*{note}*"]
    lines += ["", "## Optimisation history", ""]
    paper_number = paper_trial.number if paper_trial else None
    lines.append(
        _image(
            history_figure(trials, paper_number, figures / "history.png"),
            out,
            "objective per trial and best so far",
        )
    )
    lines.append(
        _image(
            intermediate_figure(trials, figures / "intermediate.png"),
            out,
            "evaluations reported to the pruner",
        )
    )
    lines += ["", "## Best constants re-trained with several seeds", ""]
    lines += _seeds_section(study, setup, best, seeds, runs_root, figures, out)
    lines += ["", "## Trials", "", *_trials_table(setup, trials)]
    path = out / "sweep.md"
    write_atomic(path, "\n".join(lines) + "\n")
    return path


def _image(path: Path, out: Path, caption: str) -> str:
    return f"![{caption}]({os.path.relpath(path, out)})\n*{caption}*\n"


def _best_table(
    setup: SweepSetup, best: FrozenTrial | None, paper: FrozenTrial | None
) -> list[str]:
    if best is None:
        return ["no complete trial yet"]
    lines = [
        f"| | paper | best (trial {best.number}) | range |",
        "|---|---|---|---|",
    ]
    for p in setup.definition.params:
        scale = "log" if p.log else "linear"
        lines.append(
            f"| {p.name} (`{p.key.split('.')[-1]}`) | {p.paper:g} | "
            f"{best.params[p.name]:.4g} | {p.low:g}–{p.high:g} {scale} |"
        )
    for label, key in (("tracked clips", "tracked"), ("mean CoM error (m)", "com_error")):
        here = paper.user_attrs.get(key) if paper else None
        lines.append(f"| {label} | {_fmt(here)} | {_fmt(best.user_attrs.get(key))} | |")
    lines.append(f"| objective | {_fmt(paper.value if paper else None)} | {_fmt(best.value)} | |")
    if paper is None:
        lines += ["", "*the paper's constants have no complete trial in this study*"]
    return lines


def _seeds_section(
    study: optuna.Study,
    setup: SweepSetup,
    best: FrozenTrial | None,
    seeds: int,
    runs_root: Path | None,
    figures: Path,
    out: Path,
) -> list[str]:
    if best is None:
        return ["no complete trial to re-train"]
    probe = seeds or MAX_STORED_SEEDS
    comparison = compare_with_paper(setup, best.params, probe, runs_root, train_missing=seeds > 0)
    if comparison["paired_seeds"] < 2:
        return [
            f"{comparison['paired_seeds']} seed(s) of both stored: for a confidence interval run "
            f"`bench sweep report --study {study.study_name} --seeds-for-best 3`"
        ]
    lines = [
        "| seed | paper: tracked | best: tracked | paper run | best run |",
        "|---|---|---|---|---|",
    ]
    for p, b in zip(comparison["paper"], comparison["best"], strict=True):
        if p["tracked"] is None or b["tracked"] is None:
            continue
        lines.append(
            f"| {b['seed']} | {p['tracked']} | {b['tracked']} | `{p['run']}` | `{b['run']}` |"
        )
    n = comparison["paired_seeds"]
    lines += [
        "",
        f"Over {n} seeds (mean ± 95 % t-interval): paper "
        f"{format_ci(*comparison['paper_tracked'])} tracked clips, best "
        f"{format_ci(*comparison['best_tracked'])}; improvement (paired by seed) "
        f"**{format_ci(*comparison['improvement'])}** clips.",
    ]
    if comparison["best_is_paper"]:
        lines.append("The best trial is the paper's constants: the improvement is 0 by definition.")
    path = seeds_figure(comparison, figures / "seeds.png")
    return [*lines, "", _image(path, out, "tracked clips per seed, paper vs best")]


def _trials_table(setup: SweepSetup, trials: list[FrozenTrial]) -> list[str]:
    names = [p.name for p in setup.definition.params]
    lines = [
        f"| # | state | {' | '.join(names)} | tracked | CoM err | value | stopped at | s | run |",
        "|" + "---|" * (len(names) + 8),
    ]
    for t in trials:
        state = t.state.name.lower()
        if "skipped" in t.user_attrs:
            state = f"skipped ({t.user_attrs['skipped']})"
        value = t.value if t.state == TrialState.COMPLETE else None
        if value is None and t.intermediate_values:
            value = _last(t)  # a pruned trial's last reported value
        stopped = t.user_attrs.get("pruned_at", "")
        params = " | ".join(_fmt(t.params.get(n), 4) for n in names)
        lines.append(
            f"| {t.number} | {state} | {params} | {_fmt(t.user_attrs.get('tracked'))} | "
            f"{_fmt(t.user_attrs.get('com_error'))} | {_fmt(value)} | {stopped} | "
            f"{_seconds(t.user_attrs.get('seconds'))} | `{t.user_attrs.get('run', '')}` |"
        )
    return lines
