"""``bench sweep report`` (and ``bench report sweep``): a sweep's study as markdown + PNG.

Sections: the best trial beside the paper's constants, parameter importances (optuna's
PED-ANOVA), the optimisation history and the evaluations each trial reported (pruned ones
stop early), and the best constants re-trained with several seeds beside the paper's, so the
improvement has a 95 % t-interval. The report only reads: the re-trained runs are trained by
:func:`quadmimic.experiments.sweep.retrain_best` (``bench sweep report --seeds-for-best K``
calls it first); content-addressed like every run, they are found by their config.
"""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import optuna
from matplotlib.ticker import MaxNLocator
from optuna.trial import FrozenTrial, TrialState

from quadmimic.assets.storage import data_home, write_atomic
from quadmimic.experiments.queue import SKIPPED, default_storage_url, state_counts
from quadmimic.experiments.stats import mean_ci
from quadmimic.experiments.sweep import compare_with_paper, load_sweep
from quadmimic.experiments.sweep_space import TIE_BREAK, SweepSetup
from quadmimic.reports.figures import save_figure
from quadmimic.reports.tables import format_ci, markdown_table

MAX_STORED_SEEDS = 10  # seeds probed for stored re-trained runs when none are asked for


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

    The re-trained section compares the stored runs of ``seeds`` seeds (0: as many as are
    stored, up to ``MAX_STORED_SEEDS``); nothing is trained here.
    """
    study, setup = load_sweep(study_name, storage)
    name = study.study_name
    out = Path(out_dir or data_home() / "reports")
    figures = out / "sweep_figures"
    trials = study.get_trials(deepcopy=False)
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    paper = setup.definition.paper_params()
    paper_trial = next((t for t in complete if t.params == paper), None)
    best = study.best_trial if complete else None
    counts = {state: n for state, n in state_counts(trials).items() if n}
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
        lines += markdown_table(
            ["param", "importance"], [(k, f"{v:.3f}") for k, v in importances.items()]
        )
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
    comparison = compare_with_paper(setup, best.params, probe, runs_root, train_missing=False)
    if comparison["paired_seeds"] < 2:
        return [
            f"{comparison['paired_seeds']} seed(s) of both stored: for a confidence interval run "
            f"`bench sweep report --study {study.study_name} --seeds-for-best 3`"
        ]
    rows = [
        (b["seed"], p["tracked"], b["tracked"], f"`{p['run']}`", f"`{b['run']}`")
        for p, b in zip(comparison["paper"], comparison["best"], strict=True)
        if p["tracked"] is not None and b["tracked"] is not None
    ]
    header = ["seed", "paper: tracked", "best: tracked", "paper run", "best run"]
    lines = markdown_table(header, rows)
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
    rows = []
    for t in trials:
        state = t.state.name.lower()
        if SKIPPED in t.user_attrs:
            state = f"skipped ({t.user_attrs[SKIPPED]})"
        value = t.value if t.state == TrialState.COMPLETE else None
        if value is None and t.intermediate_values:
            value = _last(t)  # a pruned trial's last reported value
        rows.append(
            [
                t.number,
                state,
                *(_fmt(t.params.get(n), 4) for n in names),
                _fmt(t.user_attrs.get("tracked")),
                _fmt(t.user_attrs.get("com_error")),
                _fmt(value),
                t.user_attrs.get("pruned_at", ""),
                _seconds(t.user_attrs.get("seconds")),
                f"`{t.user_attrs.get('run', '')}`",
            ]
        )
    header = ["#", "state", *names, "tracked", "CoM err", "value", "stopped at", "s", "run"]
    return markdown_table(header, rows)
