"""The report's figures (matplotlib, PNG), one function per paper figure."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from quadmimic.assets.robot.kinematics import forward_kinematics
from quadmimic.assets.robot.model import load_robot
from quadmimic.assets.storage import atomic_target
from quadmimic.experiments.stats import mean_ci
from quadmimic.reports.results import CellResult

COLORS = ["tab:green", "tab:red", "tab:purple", "tab:orange", "tab:brown", "tab:cyan"]
FRICTION_COLORS = {0.3: "tab:red", 0.8: "tab:green", 1.5: "tab:blue"}


def save_figure(fig, path: Path) -> Path:
    """Lay out, write as PNG (atomically, as every file) and close ``fig``."""
    fig.tight_layout()
    with atomic_target(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def _by_variant(cells: Sequence[CellResult]) -> dict[str, list[CellResult]]:
    out: dict[str, list[CellResult]] = {}
    for c in cells:
        out.setdefault(c.variant, []).append(c)
    return out


def _curve(cells: Sequence[CellResult], column: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Iterations, mean across seeds and CI half-width of a metrics column."""
    frames = [c.metrics[["iteration", column]].dropna() for c in cells if c.metrics is not None]
    frames = [f for f in frames if len(f)]
    if not frames:
        return np.array([]), np.array([]), np.array([])
    merged = pd.concat([f.set_index("iteration")[column] for f in frames], axis=1).dropna()
    stats = [mean_ci(row) for row in merged.to_numpy()]
    mean = np.array([s[0] for s in stats])
    half = np.array([0.0 if np.isnan(s[1]) else s[1] for s in stats])
    return merged.index.to_numpy(), mean, half


def training_curves(
    cells: Sequence[CellResult], labels: dict[str, str], path: Path, title: str
) -> Path:
    """Paper Fig. 10 layout: average episodic reward (top), failed clips (bottom)."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for i, (variant, group) in enumerate(_by_variant(cells).items()):
        color = COLORS[i % len(COLORS)]
        label = f"{labels.get(variant, variant)} (n={len(group)})"
        x, y, h = _curve(group, "train/episode_reward_mean")
        if len(x):
            top.plot(x, y, color=color, label=label)
            top.fill_between(x, y - h, y + h, color=color, alpha=0.2)
        failed = []
        for c in group:
            if c.metrics is None:
                continue
            m = c.metrics.dropna(subset=["eval/clips"])
            failed.append(m.assign(failed=m["eval/clips"] - m["eval/survived"]))
        if failed:
            merged = pd.concat([f.set_index("iteration")["failed"] for f in failed], axis=1)
            stats = [mean_ci(r) for r in merged.dropna().to_numpy()]
            xs = merged.dropna().index.to_numpy()
            ys = np.array([s[0] for s in stats])
            hs = np.array([0.0 if np.isnan(s[1]) else s[1] for s in stats])
            bottom.plot(xs, ys, "o-", color=color, label=label)
            bottom.fill_between(xs, ys - hs, ys + hs, color=color, alpha=0.2)
    top.set_ylabel("average episodic reward")
    top.set_title(title)
    top.legend(fontsize=8)
    bottom.set_ylabel("failed clips (evaluation)")
    bottom.set_xlabel("policy iteration")
    bottom.legend(fontsize=8)
    return save_figure(fig, path)


def _com_of(rollout: dict) -> np.ndarray:
    kin = forward_kinematics(
        load_robot(), rollout["base_pos"], rollout["base_quat"], rollout["joint_pos"]
    )
    return kin.com


def _reference_com(motions, clip_name: str, times: np.ndarray) -> np.ndarray:
    clip_id = motions.names.index(clip_name)
    return motions.query(np.full(len(times), clip_id), times).com


def band(rollouts: Sequence[dict], series) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time, mean across rollouts and 95 % half-width of ``series(rollout)`` per control step.

    Rollouts of one clip share their time grid; each counts while its episode lasts, so
    after the earlier ends the band is over the seeds still running (no band with one).
    """
    values = [np.asarray(series(r), dtype=float) for r in rollouts]
    longest = max(range(len(rollouts)), key=lambda i: len(values[i]))
    padded = np.full((len(values), len(values[longest])), np.nan)
    for row, v in zip(padded, values, strict=True):
        row[: len(v)] = v
    stats = [mean_ci(column) for column in padded.T]
    mean = np.array([m for m, _ in stats])
    half = np.array([0.0 if np.isnan(h) else h for _, h in stats])
    return np.asarray(rollouts[longest]["time"]), mean, half


def com_height(
    panels: Sequence[tuple[str, Sequence[tuple[str, Sequence[dict]]]]],
    motions,
    path: Path,
) -> Path:
    """Paper Fig. 7: CoM height of a jump clip, reference vs policies (mean ± 95 % band over
    seeds), one panel per checkpoint.

    ``panels``: (title, [(label, [rollout of each seed, ...]), ...]).
    """
    fig, axes = plt.subplots(len(panels), 1, figsize=(7, 2.6 * len(panels)), squeeze=False)
    for ax, (title, curves) in zip(axes[:, 0], panels, strict=True):
        reference_drawn = False
        for i, (label, rollouts) in enumerate(curves):
            clip = rollouts[0]["clip"]
            if not reference_drawn:
                duration = float(motions.duration[motions.names.index(clip)])
                t_ref = np.arange(0.0, duration, 0.02)
                ref = _reference_com(motions, clip, t_ref)
                ax.plot(t_ref, ref[:, 2], ":", color="tab:blue", label="reference")
                reference_drawn = True
            t, mean, half = band(rollouts, lambda r: _com_of(r)[:, 2])
            color = COLORS[i % len(COLORS)]
            ax.plot(t, mean, color=color, label=f"{label} (n={len(rollouts)})")
            ax.fill_between(t, mean - half, mean + half, color=color, alpha=0.2)
        ax.set_title(title, fontsize=9)
        ax.set_ylabel("CoM height (m)")
        ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel("time (s)")
    return save_figure(fig, path)


def friction_tracking(
    curves: Sequence[tuple[str, float, str, Sequence[dict]]], motions, path: Path
) -> Path:
    """Paper Fig. 9: CoM tracking error over time (mean ± 95 % band over seeds) and the path
    on the ground (the first seed's), per friction.

    ``curves``: (variant label, friction, line style, [rollout of each seed]). Circles mark
    where episodes end.
    """
    fig, (err_ax, path_ax) = plt.subplots(1, 2, figsize=(11, 4.2))
    reference_drawn = False
    for label, friction, style, rollouts in curves:
        color = FRICTION_COLORS.get(friction, "tab:gray")
        t, error, half = band(rollouts, lambda r: r["error/com"])
        name = f"{label}, μ={friction:g} (n={len(rollouts)})"
        err_ax.plot(t, error, style, color=color, label=name)
        err_ax.fill_between(t, error - half, error + half, color=color, alpha=0.15)
        for r in rollouts:
            err_ax.plot(r["time"][-1], r["error/com"][-1], "o", color=color, fillstyle="none")
        rollout = rollouts[0]
        com = _com_of(rollout)
        if not reference_drawn:
            duration = float(motions.duration[motions.names.index(rollout["clip"])])
            ref = _reference_com(motions, rollout["clip"], np.arange(0.0, duration, 0.02))
            path_ax.plot(ref[:, 0], ref[:, 1], ":", color="black", label="reference")
            reference_drawn = True
        path_ax.plot(com[:, 0], com[:, 1], style, color=color, label=f"{label}, μ={friction:g}")
        path_ax.plot(com[-1, 0], com[-1, 1], "o", color=color, fillstyle="none", markersize=9)
    err_ax.set_xlabel("time (s)")
    err_ax.set_ylabel("CoM error (m)")
    err_ax.legend(fontsize=7)
    path_ax.set_aspect("equal", adjustable="datalim")
    path_ax.set_xlabel("x (m)")
    path_ax.set_ylabel("y (m)")
    path_ax.set_title("CoM path (first seed); circles: where episodes ended", fontsize=9)
    return save_figure(fig, path)


def success_by_type(table: pd.DataFrame, path: Path, title: str) -> Path:
    """Survived and tracked rate per motion type (bars)."""
    table = table.drop(index="all", errors="ignore")
    fig, ax = plt.subplots(figsize=(max(6, 0.55 * len(table) + 2), 3.6))
    x = np.arange(len(table))
    ax.bar(x - 0.2, table["survived_rate"], 0.4, label="survived (paper's success)")
    ax.bar(x + 0.2, table["tracked_rate"], 0.4, label="tracked (survived and errors < thresholds)")
    ax.set_xticks(x, table.index, rotation=45, ha="right", fontsize=8)
    ax.set_ylim(0, 1.3)  # headroom: the legend sits above the bars
    ax.set_ylabel("share of clips")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7, loc="upper center", ncol=2)
    return save_figure(fig, path)
