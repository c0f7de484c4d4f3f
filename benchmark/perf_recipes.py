"""Recipe benchmarks built on ``bench perf learn --only nightly``: ablations and curves.

``ablation``: the recipe, then the recipe with each of its levers (``agents.recipes.LEVERS``)
switched back to the paper's value alone, ``seeds`` runs each at one wall-clock budget. Runs
go to ``workers`` processes at once, each pinned to one physics thread, so the rows share
the machine alike; the table gives tracked clips per row as mean and range over seeds.

``plot``: tracked clips over wall time, one line per result file (``--json`` output of
``bench perf learn --only nightly``).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from quadmimic.agents.recipes import LEVERS
from quadmimic.envs.config import ConfigError


def ablation_jobs(recipe: str, seeds: int) -> list[tuple[str, int, dict[str, Any]]]:
    """(row name, seed, overrides) of every run: the full recipe first, then each lever off."""
    rows = [("full recipe", {})] + [
        (f"without {lever}", dict(keys)) for lever, keys in LEVERS.items()
    ]
    return [(name, seed, overrides) for name, overrides in rows for seed in range(seeds)]


def _run_one(
    out: Path,
    name: str,
    seed: int,
    overrides: dict[str, Any],
    recipe: str,
    minutes: float,
    clips: str,
) -> dict[str, Any]:
    slug = name.replace(" ", "_")
    command = [
        sys.executable,
        "-m",
        "quadmimic.benchmark.cli",
        "perf",
        "learn",
        "--only",
        "nightly",
        "--json",
        "--recipe",
        recipe,
        "--seed",
        str(seed),
        "--nightly-minutes",
        str(minutes),
        "--nightly-clips",
        clips,
        "--out",
        str(out / f"{slug}-s{seed}"),
        "-o",
        "task.sim.num_threads=1",
        *(arg for key, value in overrides.items() for arg in ("-o", f"{key}={value}")),
    ]
    done = subprocess.run(command, capture_output=True, text=True, env=os.environ.copy())
    if done.returncode != 0:
        tail = done.stderr.strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"ablation run {name!r} seed {seed} failed: {tail[0]}")
    result = json.loads(done.stdout.strip().splitlines()[-1])["nightly"]
    (out / f"{slug}-s{seed}.json").write_text(json.dumps(result, indent=2) + "\n")
    return {"row": name, **result}


def ablation(
    out: Path, recipe: str, minutes: float, seeds: int, workers: int, clips: str = "nightly"
) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    jobs = ablation_jobs(recipe, seeds)
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        futures = [
            pool.submit(_run_one, out, name, seed, overrides, recipe, minutes, clips)
            for name, seed, overrides in jobs
        ]
        runs = [f.result() for f in futures]
    return {"recipe": recipe, "minutes": minutes, "seeds": seeds, "rows": summarize(runs)}


def summarize(runs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per ablation row: tracked clips (mean, min, max) and mean CoM error."""
    rows: dict[str, list[dict[str, Any]]] = {}
    for run in runs:
        rows.setdefault(run["row"], []).append(run)
    out = []
    for name, members in rows.items():
        tracked = [m["tracked"] for m in members]
        out.append(
            {
                "row": name,
                "seeds": [m["seed"] for m in members],
                "clips": members[0]["clips"],
                "tracked": tracked,
                "tracked_mean": statistics.fmean(tracked),
                "survived_mean": statistics.fmean(m["survived"] for m in members),
                "com_error_mean": statistics.fmean(m["com_error"] for m in members),
                "env_steps_mean": statistics.fmean(m["env_steps"] for m in members),
            }
        )
    return out


def render_ablation(result: dict[str, Any]) -> str:
    lines = [
        f"recipe {result['recipe']}, {result['minutes']:g} min per run, "
        f"{result['seeds']} seeds per row",
        "",
        "| row | tracked (mean, per seed) | survived (mean) | mean CoM error (m) | env steps |",
        "|---|---|---|---|---|",
    ]
    for row in result["rows"]:
        per_seed = ", ".join(str(t) for t in row["tracked"])
        lines.append(
            f"| {row['row']} | {row['tracked_mean']:.1f} / {row['clips']} ({per_seed}) | "
            f"{row['survived_mean']:.1f} | {row['com_error_mean']:.3f} | "
            f"{row['env_steps_mean'] / 1e6:.1f} M |"
        )
    return "\n".join(lines)


def plot(results: Sequence[Path], path: Path, labels: Sequence[str | None] = ()) -> Path:
    """Tracked clips over wall time, one line per ``bench perf learn --json`` result; a
    line is labelled by its recipe and seed unless ``labels`` names it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from quadmimic.reports.figures import save_figure

    fig, ax = plt.subplots(figsize=(7, 4))
    total = 0
    for index, file in enumerate(results):
        try:
            data = json.loads(Path(file).read_text())
            run = data.get("nightly", data)
            total = max(total, run["clips"])
            minutes = [0.0] + [p["wall_s"] / 60 for p in run["curve"]]
            tracked = [0] + [p["tracked"] for p in run["curve"]]
            given = labels[index] if index < len(labels) else None
            label = given or f"{run['recipe']}, seed {run['seed']}"
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            # A file that is not a `bench perf learn --json` result: name it, not its key.
            raise ConfigError(
                f"{file} is not a `bench perf learn --json` result ({type(exc).__name__}: {exc})"
            ) from None
        ax.step(minutes, tracked, where="post", label=label)
    ax.axhline(total, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("wall time (min)")
    ax.set_ylabel(f"clips tracked (of {total})")
    ax.set_ylim(0, total + 1)
    ax.yaxis.get_major_locator().set_params(integer=True)
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    return save_figure(fig, Path(path))
