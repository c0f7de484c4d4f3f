"""``bench report``: a markdown report with PNG figures, from stored results alone.

Each experiment's section puts the paper's claim beside what this suite measured ("paper:
…; here: …"), with the preset, the number of seeds and 95 % t-intervals across seeds, both
success metrics (survived: the paper's; tracked: survived with small errors) per motion type,
and links to the Rerun recordings.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from quadmimic.agents.evaluate import summarize_by_type
from quadmimic.agents.run_dir import RunError
from quadmimic.assets.storage import data_home, write_atomic
from quadmimic.envs.motion_library import MotionLibrary
from quadmimic.experiments.catalog import EXPERIMENTS, PRESETS, experiment_names
from quadmimic.experiments.stats import mean_ci
from quadmimic.reports import figures
from quadmimic.reports.results import (
    CellResult,
    Skipped,
    experiments_with_results,
    load_cells,
    presets_with_results,
)
from quadmimic.reports.robustness import robustness_summary
from quadmimic.reports.tables import format_ci, frame_table, markdown_table
from quadmimic.reports.verdicts import final_train, verdict_table

RECIPE_NOTES = {
    "paper": "the paper's observation, reward, termination and sampling",
    "tracking": "the suite's recipe for policies that track; README, 'Recipes'",
    "randomized": "the paper's setup with domain randomisation; envs/randomization.py",
}


class Section:
    """Collects one experiment's markdown; figure paths are written relative to the report."""

    def __init__(
        self,
        name: str,
        preset: str,
        cells: list[CellResult],
        out: Path,
        recipe: str = "paper",
        backend: str = "mujoco",
    ):
        self.name, self.preset, self.cells, self.out = name, preset, cells, out
        self.recipe, self.backend = recipe, backend
        self.experiment = EXPERIMENTS[name]
        self.lines: list[str] = []
        self.labels = {v.name: v.label for v in self.experiment.variants}

    def figure(self, path: Path, caption: str) -> None:
        self.lines += [f"![{caption}]({os.path.relpath(path, self.out)})", f"*{caption}*", ""]

    def link(self, path: Path) -> str:
        """A relative link when the report sits in the data directory; otherwise (a report
        copied elsewhere, e.g. ``reports/examples``) the file's place in the data directory."""
        home = Path(data_home()).resolve()
        path = Path(path).resolve()
        if self.out.resolve().is_relative_to(home) or not path.is_relative_to(home):
            return f"[{path.name}]({os.path.relpath(path, self.out.resolve())})"
        return f"`$QUADMIMIC_HOME/{path.relative_to(home)}`"

    def variants(self) -> dict[str, list[CellResult]]:
        out: dict[str, list[CellResult]] = {}
        for c in self.cells:
            out.setdefault(c.variant, []).append(c)
        return out

    def header(self, here: str) -> list[str]:
        seeds = sorted({c.seed for c in self.cells})
        runs = ", ".join(sorted({c.cell.key for c in self.cells}))
        unfinished = [c.cell.key for c in self.cells if not c.finished]
        preset = PRESETS[self.preset]
        out = [
            f"## {self.name}: {self.experiment.title}",
            "",
            f"- **paper:** {self.experiment.paper_claim}",
            f"- **here:** {here}",
            f"- recipe `{self.recipe}`, trained on `{self.backend}`, preset `{self.preset}` "
            f"({preset.budget(self.name).iterations} iterations, training clips "
            f"`{preset.clip_set('train', self.name)}`), {len(seeds)} seed(s) per variant"
            + ("" if len(seeds) > 1 else " (no interval with one seed)")
            + f"; runs: {runs}",
        ]
        if unfinished:
            out.append(f"- **unfinished runs** (partial results): {', '.join(unfinished)}")
        return [*out, ""]


def _rate_ci(cells: list[CellResult], column: str, frame=final_train) -> tuple[float, float]:
    values = []
    for c in cells:
        df = frame(c)
        if df is not None and len(df):
            values.append(float(df[column].mean()))
    return mean_ci(values)


def _type_table(section: Section) -> list[str]:
    """One row per motion type, one column per variant: survived / tracked (mean CoM error),
    each the mean across seeds, so a variant shared by several experiments is not repeated."""
    columns: dict[str, pd.DataFrame] = {}
    for variant, group in section.variants().items():
        tables = [summarize_by_type(df) for c in group if (df := final_train(c)) is not None]
        if tables:
            columns[variant] = pd.concat(tables).groupby(level=0).mean(numeric_only=True)
    if not columns:
        return ["(no final evaluation stored yet)", ""]
    types = list(dict.fromkeys(t for table in columns.values() for t in table.index))
    types = ["all", *sorted(t for t in types if t != "all")] if "all" in types else sorted(types)
    labels = [section.labels.get(v, v).split(":")[0] for v in columns]  # "ours: …" -> "ours"
    rows = []
    for motion_type in types:
        clips = next(
            int(t.loc[motion_type, "clips"]) for t in columns.values() if motion_type in t.index
        )
        cells = []
        for table in columns.values():
            if motion_type not in table.index:
                cells.append("–")
                continue
            row = table.loc[motion_type]
            cells.append(
                f"{100 * row['survived_rate']:.0f} % / {100 * row['tracked_rate']:.0f} % "
                f"({row['com_error_mean']:.2f} m)"
            )
        rows.append([motion_type, clips, *cells])
    return [
        "Training clips at the final checkpoint, per motion type: survived / tracked "
        "(mean CoM error).",
        "",
        *markdown_table(["motion type", "clips", *labels], rows),
        "",
    ]


def _success_sentence(section: Section) -> str:
    parts = []
    for variant, group in section.variants().items():
        survived = _rate_ci(group, "survived")
        tracked = _rate_ci(group, "tracked")
        parts.append(
            f"{section.labels.get(variant, variant)}: survived "
            f"{format_ci(100 * survived[0], 100 * survived[1], '{:.0f}')} %, tracked "
            f"{format_ci(100 * tracked[0], 100 * tracked[1], '{:.0f}')} %"
        )
    return "; ".join(parts) + " of the training clips"


def _training_figure(section: Section, figures_dir: Path) -> None:
    path = figures.training_curves(
        section.cells,
        section.labels,
        figures_dir / f"{section.name}_training.png",
        section.experiment.title,
    )
    section.figure(path, "average episodic reward (top) and failed clips at each evaluation")


def _jump_tracking(section: Section, figures_dir: Path) -> str:
    panels, errors = [], {}
    motions = None
    for fraction in (0.1, 1.0):
        curves = []
        for variant, group in section.variants().items():
            found = []  # (cell, job, rollout) of every seed with a recording
            for c in group:
                job = next(
                    (j for j in c.jobs("multi_jump") if j.checkpoint_fraction == fraction), None
                )
                rollout = c.rollout(job) if job else None
                if rollout is not None:
                    found.append((c, job, rollout))
            if not found:
                continue
            c, job, rollout = found[0]
            motions = motions or MotionLibrary.from_clip_set(job.clips)
            curves.append((section.labels.get(variant, variant), [r for _, _, r in found]))
            frames = [f.evaluation(j) for f, j, _ in found]
            errors[(fraction, variant)] = (
                mean_ci([float(df["com_error_mean"].iloc[0]) for df in frames]),
                mean_ci([float(df["end_time_s"].iloc[0]) for df in frames]),
            )
            section.lines.append(
                f"- recording ({variant}, seed {c.seed}, {int(fraction * 100)} % of training): "
                f"{section.link(rollout['recording'])}"
            )
        if curves:
            iteration = c.job_tag(job).rsplit("iter", 1)[-1]
            panels.append((f"checkpoint at iteration {iteration}", curves))
    section.lines.append("")
    if panels:
        path = figures.com_height(panels, motions, figures_dir / "obs_window_com_height.png")
        section.figure(path, "CoM height on a jump clip: reference (dotted) vs each policy")
    if not errors:
        return "no jump-clip evaluation stored yet"
    return (
        "; ".join(
            f"{section.labels.get(v, v).split(':')[0]} at {int(f * 100)} % of training: mean CoM "
            f"error {format_ci(*e, '{:.3f}')} m, episode ended at {format_ci(*t, '{:.1f}')} s"
            for (f, v), (e, t) in sorted(errors.items())
        )
        + " (jump clip)"
    )


def _success(section: Section, figures_dir: Path) -> str:
    return _success_sentence(section) + " at the training friction"


def _star_tags(cell: CellResult) -> list[tuple[str, dict]]:
    """Star-trace evaluations of ``cell``, one per friction, sorted by friction.

    ``diverse`` evaluates the star at the training friction and ``friction_sweep`` at an
    explicit grid that includes it: the same rollout, so only the explicit one is kept.
    """

    def rank(item: tuple[str, dict]) -> tuple[int, bool]:  # latest checkpoint, then explicit μ
        tag, meta = item
        return int(meta.get("checkpoint", 0)), "-mutrain-" not in tag

    by_friction: dict[float, tuple[str, dict]] = {}
    for item in cell.meta.items():
        # Not the robustness grid's evaluations on this run: disturbed, or on another engine.
        engine = item[1].get("backend")
        disturbed = "push" in item[1] or (engine is not None and engine != cell.backend)
        if not item[0].startswith("star-") or disturbed:
            continue
        friction = float(item[1]["friction"])
        if friction not in by_friction or rank(item) > rank(by_friction[friction]):
            by_friction[friction] = item
    return [by_friction[f] for f in sorted(by_friction)]


def _star_frictions(section: Section, figures_dir: Path) -> str:
    curves, sentences, motions = [], [], None
    rows = []
    for i, (variant, group) in enumerate(section.variants().items()):
        style = "-" if i == 0 else "--"
        c = group[0]
        for tag, meta in _star_tags(c):
            friction = float(meta["friction"])
            df = c.evals[tag]
            values = [
                (
                    float(g.evals[tag]["end_time_s"].iloc[0]),
                    float(g.evals[tag]["com_error_mean"].iloc[0]),
                )
                for g in group
                if tag in g.evals
            ]
            end = mean_ci([v[0] for v in values])
            err = mean_ci([v[1] for v in values])
            rows.append(
                [
                    section.labels.get(variant, variant),
                    f"{friction:g}",
                    f"{format_ci(*end, '{:.1f}')} / {float(df['duration_s'].iloc[0]):.0f} s",
                    format_ci(*err, "{:.3f}"),
                    f"{df['survived'].mean():.0%}",
                ]
            )
            sentences.append(
                f"{variant} μ={friction:g}: ended {end[0]:.1f} s of "
                f"{float(df['duration_s'].iloc[0]):.0f} s, CoM error {err[0]:.2f} m"
            )
            rollout_job = next((j for j in c.cell.evals if j.evaluation == "star"), None)
            if rollout_job is not None:
                motions = motions or MotionLibrary.from_clip_set(rollout_job.clips)
            rollout = c.stored_rollout(tag)
            if rollout is not None:
                seeds = [r for g in group[1:] if (r := g.stored_rollout(tag)) is not None]
                label = section.labels.get(variant, variant).split(":")[0]
                curves.append((label, friction, style, [rollout, *seeds]))
                section.lines.append(
                    f"- recording ({variant}, μ={friction:g}): {section.link(rollout['recording'])}"
                )
    section.lines.append("")
    if curves and motions is not None:
        path = figures.friction_tracking(curves, motions, figures_dir / "friction_sweep.png")
        section.figure(path, "star trace: CoM error over time and path per friction (solid: ours)")
    if rows:
        header = ["variant", "friction", "episode end (mean)", "mean CoM error (m)", "survived"]
        section.lines += [*markdown_table(header, rows), ""]
    star_set = PRESETS[section.preset].clip_set("star")
    if not sentences:
        return "no star-trace evaluation stored yet"
    return f"on clip set `{star_set}`: " + "; ".join(sentences)


def _sampling(section: Section, figures_dir: Path) -> str:
    parts = []
    for variant, group in section.variants().items():
        last_failed, last_reward = [], []
        for c in group:
            if c.metrics is None:
                continue
            evals = c.metrics.dropna(subset=["eval/clips"])
            if len(evals):
                last_failed.append(
                    float(evals["eval/clips"].iloc[-1] - evals["eval/survived"].iloc[-1])
                )
            tail = c.metrics["train/episode_reward_mean"].dropna().tail(10)
            if len(tail):
                last_reward.append(float(tail.mean()))
        parts.append(
            f"{variant}: {format_ci(*mean_ci(last_failed), '{:.1f}')} failed clips at the last "
            f"evaluation, episodic reward {format_ci(*mean_ci(last_reward), '{:.1f}')}"
        )
    return "; ".join(parts)


def _generalisation(section: Section, figures_dir: Path) -> str:
    group = section.cells
    sentences = [_success_sentence(section)]
    # The held-out generated clips, then the real motion files (when this machine had them):
    # the split's two halves, or the whole set as runs before the split evaluated it.
    for name, label, paper in (
        ("validation", "validation", " (paper ≈ 90 %)"),
        ("real", "real motion", ""),
        ("real_train", "real motion, the training split", ""),
        ("real_heldout", "real motion, held out", ""),
    ):

        def first(c, name=name):
            return next((c.evaluation(j) for j in c.jobs(name)), None)

        val, val_t = _rate_ci(group, "survived", first), _rate_ci(group, "tracked", first)
        if not math.isnan(val[0]):
            sentences.append(
                f"{label}: survived {format_ci(100 * val[0], 100 * val[1], '{:.0f}')} %{paper}, "
                f"tracked {format_ci(100 * val_t[0], 100 * val_t[1], '{:.0f}')} %"
            )
    _real_per_clip(section, group)
    for c in group[:1]:
        for job in c.jobs("star"):
            df = c.evaluation(job)
            if df is not None:
                row = df.iloc[0]
                outcome = "survived" if row["survived"] else "terminated early"
                sentences.append(
                    f"star trace: episode ended at {row['end_time_s']:.1f} of "
                    f"{row['duration_s']:.0f} s ({outcome}), "
                    f"mean CoM error {row['com_error_mean']:.2f} m"
                )
                rollout = c.rollout(job)
                if rollout is not None:
                    section.lines += [
                        f"- star-trace recording: {section.link(rollout['recording'])}",
                        "",
                    ]
        df = final_train(c)
        if df is not None:
            path = figures.success_by_type(
                summarize_by_type(df),
                figures_dir / "diverse_by_type.png",
                "training clips per motion type",
            )
            section.figure(path, "survived and tracked share of the training clips per motion type")
    return "; ".join(sentences)


def _real_per_clip(section: Section, group: list) -> None:
    """A table of the real clips, one row each: in how many seeds it survived and was
    tracked, for the training split and the held-out clips."""
    rows = []
    for name, split in (("real_train", "train"), ("real_heldout", "held out")):
        counts: dict[str, list[int]] = {}
        for c in group:
            df = next((c.evaluation(j) for j in c.jobs(name)), None)
            if df is None or "clip" not in df:
                continue
            for _, row in df.iterrows():
                seen = counts.setdefault(str(row["clip"]), [0, 0, 0])
                seen[0] += 1
                seen[1] += bool(row["survived"])
                seen[2] += bool(row["tracked"])
        rows += [(clip, split, *seen) for clip, seen in counts.items()]
    if rows:
        section.lines += [
            "| real clip | split | survived (seeds) | tracked (seeds) |",
            "|---|---|---|---|",
            *(f"| {c} | {s} | {v}/{n} | {t}/{n} |" for c, s, n, v, t in rows),
            "",
        ]


def _cross_backend(section: Section, figures_dir: Path) -> str:
    """The transfer matrix: trained-on × evaluated-on, each entry the mean ± 95 % CI over
    seeds."""
    shares: dict[tuple[str, str], list[tuple[float, float, float]]] = {}
    for c in section.cells:
        for job in c.jobs("train"):
            df = c.evaluation(job)
            if df is not None:
                shares.setdefault((c.backend, job.backend), []).append(
                    (df["survived"].mean(), df["tracked"].mean(), df["com_error_mean"].mean())
                )
    rows, parts = [], []
    for (trained, evaluated), values in sorted(shares.items()):
        survived, tracked, error = (mean_ci([v[i] for v in values]) for i in range(3))
        survived_text = format_ci(100 * survived[0], 100 * survived[1], "{:.0f}") + " %"
        tracked_text = format_ci(100 * tracked[0], 100 * tracked[1], "{:.0f}") + " %"
        rows.append([trained, evaluated, survived_text, tracked_text, format_ci(*error, "{:.3f}")])
        parts.append(f"{trained}→{evaluated} survived {survived_text}")
    header = ["trained on", "evaluated on", "survived", "tracked", "mean CoM error (m)"]
    section.lines += [*markdown_table(header, rows), ""]
    return "; ".join(parts) if parts else "no cross-backend evaluation stored yet"


# The "here:" summary of each kind an experiment's ReportSpec may name.
SUMMARIES: dict[str, Callable[[Section, Path], str]] = {
    "success": _success,
    "jump_tracking": _jump_tracking,
    "star_frictions": _star_frictions,
    "sampling": _sampling,
    "generalisation": _generalisation,
    "cross_backend": _cross_backend,
    "robustness": robustness_summary,
}


def _table_one(preset_name: str) -> list[str]:
    try:
        from quadmimic.assets.motions.datasets import table_one
    except ImportError:
        return []
    train_set = PRESETS[preset_name].clip_set("train")
    try:
        table = table_one(train_set)
    except Exception as exc:  # a missing dataset must not stop the report
        return [f"(Table I unavailable: {exc})", ""]
    return [f"## Table I: the clip set `{train_set}`", "", *frame_table(table), ""]


def build_report(
    experiments: list[str],
    out_dir: Path | str | None = None,
    preset_name: str | None = None,
    recipe: str | None = None,
    backend: str = "mujoco",
) -> Path:
    """Write ``report.md`` and ``figures/*.png`` to ``out_dir`` from the runs of ``recipe``
    (None: the preset's own recipe if a preset is named, else ``paper``) trained on
    ``backend``; returns the markdown path.

    Damaged stored results never stop it: a damaged file is left out, an experiment whose
    results cannot be summarised says so in its section, and the report ends with a list of
    what it left out and why (also in :data:`LAST_SKIPPED`, for the command line to count).
    """
    recipe = recipe or (PRESETS[preset_name].recipe if preset_name in PRESETS else "paper")
    if experiments in ([], ["all"]):
        names = experiments_with_results(recipe=recipe, backend=backend)
    else:
        names = [n for e in experiments for n in experiment_names(e)]
    if not names:
        raise RunError(
            "no stored results to report (no experiment has every variant trained and "
            "evaluated; `bench report EXPERIMENT` reports a partial one and lists what it left "
            "out); run e.g. `bench run friction_sweep --preset smoke` first"
        )
    out = Path(out_dir) if out_dir else Path(data_home()) / "reports"
    figures_dir = out / "figures"
    body: list[str] = []
    presets_used = []
    reported = []  # (experiment, its cells) for the verdict table
    skipped = Skipped()
    LAST_SKIPPED.clear()
    for name in names:
        presets = (
            [preset_name]
            if preset_name
            else presets_with_results(name, recipe=recipe, backend=backend)
        )
        cells = (
            load_cells(name, presets[0], recipe=recipe, backend=backend, skipped=skipped)
            if presets
            else []
        )
        reported.append((name, cells))
        if not cells:
            again = "" if recipe == "paper" else f" --recipe {recipe}"
            again += "" if backend == "mujoco" else f" --backend {backend}"
            body += [f"## {name}", "", f"no stored results (run `bench run {name}{again}`)", ""]
            continue
        presets_used.append(presets[0])
        section = Section(name, presets[0], cells, out, recipe, backend)
        try:
            body += _section_body(section, figures_dir)
        except DAMAGE as exc:
            # A stored result that parsed but does not hold what a summary needs (a value
            # of the wrong kind, an empty table): the other experiments are still reported.
            why = f"{type(exc).__name__}: {str(exc).splitlines()[0][:160] if str(exc) else ''}"
            skipped.add(
                f"section {name}", f"not summarised, its stored results are damaged ({why})"
            )
            body += [f"## {name}", "", f"not reported: its stored results are damaged ({why})", ""]
    head = [
        "# quadmimic report",
        "",
        f"Training recipe: `{recipe}` ({RECIPE_NOTES.get(recipe, '')}); training backend: "
        f"`{backend}`.",
        "",
        "Generated by `bench report` from the stored runs (no training). *survived*: the clip "
        "reached its end without early termination (the paper's success); *tracked*: survived "
        "and mean CoM / orientation / feet errors under the evaluation thresholds.",
        "",
    ]
    if experiments in ([], ["all"]):  # every finding gets its row, decided or not
        found = dict(reported)
        reported = [(n, found.get(n, [])) for n, e in EXPERIMENTS.items() if e.findings]
    try:
        head += verdict_table(reported)
    except DAMAGE as exc:
        skipped.add("verdict table", f"not written, stored results are damaged ({exc!r:.160})")
    if presets_used:
        head += _table_one(max(presets_used, key=list(PRESETS).index))
    if skipped:
        body += [
            "## Left out",
            "",
            "Stored results that could not be read:",
            "",
            *skipped.lines(),
            "",
        ]
    LAST_SKIPPED.update(skipped)
    path = out / "report.md"
    write_atomic(path, "\n".join(head + body) + "\n")
    return path


# Errors a summary meets in stored data that parsed but is wrong inside (a column of text
# where numbers belong, a missing key of a summary): caught per section, never elsewhere.
DAMAGE = (KeyError, ValueError, TypeError, IndexError, AttributeError, ZeroDivisionError)
LAST_SKIPPED: dict[str, str] = {}
"""What the last :func:`build_report` of this process left out (file -> why)."""


def _section_body(section: Section, figures_dir: Path) -> list[str]:
    """One experiment's markdown: its header with the summary, the type table, the figures."""
    spec = section.experiment.report
    if spec.training_curves:
        _training_figure(section, figures_dir)
    here = SUMMARIES[spec.summary](section, figures_dir)
    missing = {v.name for v in section.experiment.variants} - {
        c.variant for c in section.cells if c.finished
    }
    if missing:
        here += f" (variants without a finished run: {', '.join(sorted(missing))})"
    types = _type_table(section) if spec.type_table else []
    return section.header(here) + types + section.lines
