"""The ``robustness`` section: survived / tracked share over friction x push x latency.

One heat map per variant, backend and latency (friction across, push magnitude up) for each
share, and the push-0, latency-0 row as a table: the paper's friction finding as one slice
of the grid.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from quadmimic.reports.figures import save_figure
from quadmimic.reports.tables import markdown_table

if TYPE_CHECKING:  # the section's class; report.py imports this module
    from quadmimic.reports.report import Section

GRID_COLUMNS = ["variant", "backend", "friction", "push", "latency_ms", "survived", "tracked"]


def grid_frame(section: Section) -> pd.DataFrame:
    """One row per variant, backend and grid point: the shares, mean over seeds."""
    rows = []
    for variant, group in section.variants().items():
        for c in group:
            seen = set()
            for job in c.jobs(section.experiment.evaluations[0].name):
                point = (job.backend, job.friction, job.push, job.latency_ms)
                df = c.evaluation(job)
                if df is None or point in seen or job.friction is None:
                    continue
                seen.add(point)
                shares = [df["survived"].mean(), df["tracked"].mean()]
                rows.append([variant, *point, *map(float, shares)])
    frame = pd.DataFrame(rows, columns=GRID_COLUMNS)
    if frame.empty:
        return frame
    keys = GRID_COLUMNS[:5]
    return frame.groupby(keys, as_index=False, sort=True)[["survived", "tracked"]].mean()


def heatmaps(frame: pd.DataFrame, share: str, labels: dict[str, str], path: Path) -> Path:
    """Panels: one row per (variant, backend), one column per latency; friction across,
    push magnitude up, colour the ``share`` (0–1), each cell's value written in it."""
    pairs = list(dict.fromkeys(zip(frame["variant"], frame["backend"], strict=True)))
    latencies = sorted(frame["latency_ms"].unique())
    frictions = sorted(frame["friction"].unique())
    pushes = sorted(frame["push"].unique())
    fig, axes = plt.subplots(
        len(pairs),
        len(latencies),
        figsize=(2.2 + 2.0 * len(latencies), 0.6 + 1.9 * len(pairs)),
        squeeze=False,
    )
    for r, (variant, backend) in enumerate(pairs):
        for k, latency in enumerate(latencies):
            ax = axes[r][k]
            part = frame[
                (frame["variant"] == variant)
                & (frame["backend"] == backend)
                & (frame["latency_ms"] == latency)
            ]
            grid = np.full((len(pushes), len(frictions)), np.nan)
            for row in part.itertuples():
                grid[pushes.index(row.push), frictions.index(row.friction)] = getattr(row, share)
            ax.imshow(grid, origin="lower", vmin=0.0, vmax=1.0, cmap="viridis")
            for (i, j), value in np.ndenumerate(grid):
                if not np.isnan(value):
                    colour = "black" if value > 0.6 else "white"
                    ax.text(j, i, f"{100 * value:.0f}", ha="center", va="center", color=colour)
            ax.set_xticks(range(len(frictions)), [f"{f:g}" for f in frictions])
            ax.set_yticks(range(len(pushes)), [f"{p:g}" for p in pushes])
            ax.set_xlabel("friction μ")
            if k == 0:
                name = labels.get(variant, variant).split(":")[0]
                ax.set_ylabel(f"{name}, {backend}\npush (m/s)")
            ax.set_title(f"latency {latency:g} ms", fontsize=9)
    # No colour bar (tight_layout cannot place one beside a grid): each cell has its number.
    fig.suptitle(f"robustness: {share} share (%) of the clips (colour: 0 dark, 100 light)")
    return save_figure(fig, path)


def friction_slice(frame: pd.DataFrame, labels: dict[str, str]) -> list[str]:
    """The push-0, latency-0 row: survived / tracked per variant, backend and friction."""
    part = frame[(frame["push"] == 0.0) & (frame["latency_ms"] == 0.0)]
    frictions = sorted(part["friction"].unique())
    rows = []
    for (variant, backend), group in part.groupby(["variant", "backend"], sort=False):
        by_mu = {float(r.friction): r for r in group.itertuples()}
        cells = [
            f"{100 * by_mu[f].survived:.0f} % / {100 * by_mu[f].tracked:.0f} %"
            if f in by_mu
            else "–"
            for f in frictions
        ]
        rows.append([labels.get(variant, variant).split(":")[0], backend, *cells])
    return [
        "The paper's friction finding as one slice (no push, no latency): survived / tracked.",
        "",
        *markdown_table(["variant", "backend", *[f"μ {f:g}" for f in frictions]], rows),
        "",
    ]


def robustness_summary(section: Section, figures_dir: Path) -> str:
    """The section's heat maps and slice; returns its "here:" sentence (mean shares)."""
    frame = grid_frame(section)
    if frame.empty:
        return "no grid evaluation stored yet"
    for share in ("tracked", "survived"):
        path = heatmaps(frame, share, section.labels, figures_dir / f"robustness_{share}.png")
        section.figure(path, f"{share} share over friction x push x latency, per backend")
    section.lines += friction_slice(frame, section.labels)
    parts = []
    means = frame.groupby(["variant", "backend"], sort=False)[["survived", "tracked"]].mean()
    for (variant, backend), row in means.iterrows():
        parts.append(
            f"{variant} on {backend}: survived {100 * row['survived']:.0f} %, "
            f"tracked {100 * row['tracked']:.0f} %"
        )
    points = frame.groupby(["friction", "push", "latency_ms"]).ngroups
    return "mean over the grid's " + f"{points} points: " + "; ".join(parts)
