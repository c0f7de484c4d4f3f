"""``bench perf learn``: how fast training runs here, and how fast it learns.

- ``speed``: end-to-end training env steps/s with the project's PPO settings and the share of
  wall time in the learner (``model.train``), beside SB3's default PPO update (10 epochs of 64)
  on the same env, and with 2 torch threads instead of 1; medians over iterations.
- ``trot``: one 0.5 m/s trot clip; wall time and env steps until the deterministic policy
  survives the full 10 s from t = 0 with a mean CoM error under 0.1 m (checked every 10
  iterations). Target: 15 min and 3 M env steps.
- ``nightly``: the ``nightly`` clip set with AMS for a fixed wall-clock budget (60 min), then
  every clip evaluated: clips survived and clips tracked.
- ``generalize``: a paper-style generated set for a budget, then the held-out validation clips
  and the star trace at three frictions.
- ``real``: one policy on the real training split (``real_train``, weighted) plus the generated
  set of ``generalize``, for a budget (120 min), then per clip on the real training clips,
  the held-out real clips (``real_heldout``), the 47 validation clips and the star at
  μ 0.3 / 0.8 / 1.5.

``--backend warp`` runs every part on the device path (the task on the device, DevicePPO) at
:data:`DEVICE_SCALE` (``-o`` overrides it, in every part); ``speed`` then measures the
project's settings alone (SB3's default update and torch's thread count are CPU questions),
and the result names the device.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

from quadmimic.agents.config import TrainConfig, train_config
from quadmimic.agents.eval_run import evaluate_run
from quadmimic.agents.ppo import DEVICE_BACKENDS
from quadmimic.agents.trainer import train

TROT_TARGET_S = 15 * 60
TROT_TARGET_STEPS = 3_000_000
TROT_COM_THRESHOLD = 0.1
SB3_DEFAULT_UPDATE = {"ppo.n_epochs": 10, "ppo.batch_size": 64}
DEVICE_SCALE = {"num_envs": 4096, "ppo.n_steps": 24, "ppo.batch_size": 24576}
"""The device path's batch in ``perf learn --backend warp``: legged_gym / rsl_rl's scale
(4,096 envs x 24 steps per iteration, four minibatches)."""


def _speed(out: Path, iterations: int, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    results = {}
    variants: tuple[tuple[str, dict[str, Any]], ...] = (("ours", {}),)
    if extra is None:
        variants += (
            ("sb3_default_update", SB3_DEFAULT_UPDATE),
            ("two_torch_threads", {"torch_threads": 2}),
        )
    for label, overrides in variants:
        config = train_config(
            {"clips": "trot", "iterations": iterations, "checkpoint_every": 10_000},
            {"sampler.name": "uniform", "eval.interval": 10_000, **(extra or {}), **overrides},
        )
        result = train(config, out / f"speed_{label}", progress=False, final_evaluation=False)
        rows = result.metrics.iloc[1:]  # the first iteration includes warm-up
        per_step_update = rows["train/update_s"] / config.steps_per_iteration * 1e6
        results[label] = {
            "steps_per_s": float(statistics.median(rows["train/steps_per_s"])),
            "learner_share": float(statistics.median(rows["train/learner_share"])),
            "learner_us_per_step": float(statistics.median(per_step_update)),
        }
    ours = results["ours"]
    torch.set_num_threads(1)
    if extra is not None:
        return {
            "train_steps_per_s": ours["steps_per_s"],
            "learner_share": ours["learner_share"],
            "learner_us_per_step": ours["learner_us_per_step"],
        }
    default = results["sb3_default_update"]
    return {
        "train_steps_per_s": ours["steps_per_s"],
        "learner_share": ours["learner_share"],
        "learner_us_per_step": ours["learner_us_per_step"],
        "sb3_default_update": default,
        "learner_speedup_vs_sb3_default": default["learner_us_per_step"]
        / ours["learner_us_per_step"],
        "two_torch_threads": results["two_torch_threads"],
    }


def _curve_point(iteration: int, row: dict[str, Any], wall: float) -> dict[str, Any]:
    """One training evaluation of a benchmark's curve."""
    return {
        "iteration": iteration,
        "env_steps": int(row["timesteps"]),
        "wall_s": round(wall, 1),
        "survived": int(row["eval/survived"]),
        "com_error": round(float(row["eval/com_error"]), 4),
    }


def _trot(out: Path, minutes: float, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    config = train_config(
        {"clips": "trot", "iterations": 100_000, "checkpoint_every": 100},
        {"sampler.name": "uniform", "eval.interval": 10, **(extra or {})},
    )
    began = time.perf_counter()
    curve: list[dict[str, float]] = []
    reached: dict[str, Any] = {}

    def check(iteration: int, row: dict[str, Any]) -> bool:
        wall = time.perf_counter() - began
        if "eval/survived" in row:
            curve.append(
                {**_curve_point(iteration, row, wall), "survived": bool(row["eval/survived"])}
            )
            if row["eval/survived"] == 1 and row["eval/com_error"] < TROT_COM_THRESHOLD:
                reached.update(curve[-1])
                return True
        return wall > minutes * 60

    train(config, out / "trot", progress=None, on_iteration=check, final_evaluation=False)
    wall = reached.get("wall_s", time.perf_counter() - began)
    steps = reached.get("env_steps", curve[-1]["env_steps"] if curve else 0)
    return {
        "wall_s": round(float(wall), 1),
        "env_steps": int(steps),
        "reached": bool(reached),
        "target_met": bool(reached) and wall <= TROT_TARGET_S and steps <= TROT_TARGET_STEPS,
        "curve": curve,
    }


def _budget_config(
    clips: str, recipe: str, overrides: dict[str, Any] | None, seed: int
) -> TrainConfig:
    """An AMS run on ``clips`` with no iteration limit: the wall-clock budget stops it."""
    return train_config(
        {"clips": clips, "iterations": 1_000_000, "checkpoint_every": 100, "recipe": recipe},
        {"sampler.name": "ams", "seed": seed, **(overrides or {})},
    )


def _nightly(
    out: Path,
    minutes: float,
    clips: str,
    recipe: str = "paper",
    overrides: dict[str, Any] | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """Train ``recipe`` on ``clips`` for ``minutes`` of wall time; the tracked-clip curve.

    The curve has one point per training evaluation (every ``eval.interval`` iterations):
    wall time, env steps, survived and tracked clips. The clock excludes nothing: the
    evaluations are part of the wall budget, as they are of every training run.
    """
    config = _budget_config(clips, recipe, overrides, seed)
    began = time.perf_counter()
    curve: list[dict[str, Any]] = []

    def check(iteration: int, row: dict[str, Any]) -> bool:
        wall = time.perf_counter() - began
        if "eval/tracked" in row:
            curve.append(
                {**_curve_point(iteration, row, wall), "tracked": int(row["eval/tracked"])}
            )
        return wall > minutes * 60

    result = train(
        config,
        out / f"nightly-{recipe}-s{seed}",
        progress=None,
        on_iteration=check,
        final_evaluation=False,
    )
    evaluation = evaluate_run(result.run, tag="final")
    per_clip = evaluation.per_clip
    num_clips = len(per_clip)
    curve.append(
        {
            "iteration": result.iterations,
            "env_steps": int(result.metrics["timesteps"].iloc[-1]),
            "wall_s": round(time.perf_counter() - began, 1),
            "survived": int(per_clip["survived"].sum()),
            "tracked": int(per_clip["tracked"].sum()),
            "com_error": round(float(per_clip["com_error_mean"].mean()), 4),
            "final": True,
        }
    )

    def minutes_to(count: int) -> float | None:
        hit = next((p for p in curve if p["tracked"] >= count), None)
        return None if hit is None else round(hit["wall_s"] / 60, 2)

    return {
        "recipe": recipe,
        "seed": seed,
        "overrides": {k: str(v) for k, v in (overrides or {}).items()},
        "clips": num_clips,
        "survived": int(per_clip["survived"].sum()),
        "tracked": int(per_clip["tracked"].sum()),
        "com_error": float(per_clip["com_error_mean"].mean()),
        "minutes": minutes,
        "iterations": result.iterations,
        "env_steps": int(result.metrics["timesteps"].iloc[-1]),
        "minutes_to_15": minutes_to(min(15, num_clips)),
        "minutes_to_all": minutes_to(num_clips),
        "curve": curve,
        "by_type": evaluation.by_type[["clips", "survived", "tracked"]].to_dict(orient="index"),
        "run": str(result.run.path),
    }


GENERALIZE_FRICTIONS = (0.3, 0.8, 1.5)
# Walking, turning and gait changes of the paper-style set: what the held-out clips are made
# of (the validation set is random-mixed clips and a star trace), minus jumps and postures.
GENERALIZE_TRAIN_CLIPS = "paper:random_mixed,star,triangle,turn_left,turn_right"


def _train_for(config: TrainConfig, run_dir: Path, minutes: float):
    """Train ``config`` into ``run_dir`` until ``minutes`` of wall time have passed (no final
    evaluation: the caller evaluates on the sets it reports)."""
    began = time.perf_counter()
    return train(
        config,
        run_dir,
        progress=None,
        on_iteration=lambda i, row: time.perf_counter() - began > minutes * 60,
        final_evaluation=False,
    )


def _generalize(
    out: Path,
    minutes: float,
    clips: str,
    recipe: str = "paper",
    overrides: dict[str, Any] | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """Train on ``clips`` for ``minutes``, then evaluate on clips it never saw.

    The held-out set is the 47 ``validation`` random-mixed clips of 30 s and the 40 s star
    trace at three frictions (the paper's Sec. V-B / V-C checks).
    """
    began = time.perf_counter()
    result = _train_for(
        _budget_config(clips, recipe, overrides, seed),
        out / f"generalize-{recipe}-s{seed}",
        minutes,
    )
    train_wall = time.perf_counter() - began
    training = evaluate_run(result.run, tag="final").per_clip
    validation = evaluate_run(result.run, clips="validation:random_mixed", tag="validation")
    per_clip = validation.per_clip
    star = {}
    for mu in GENERALIZE_FRICTIONS:
        row = evaluate_run(result.run, clips="validation:star", friction=mu, tag=f"star-mu{mu:g}")
        clip = row.per_clip.iloc[0]
        star[f"{mu:g}"] = {
            "survived": bool(clip["survived"]),
            "tracked": bool(clip["tracked"]),
            "end_time_s": round(float(clip["end_time_s"]), 2),
            "com_error": round(float(clip["com_error_mean"]), 4),
        }
    return {
        "recipe": recipe,
        "seed": seed,
        "train_clips": clips,
        "overrides": {k: str(v) for k, v in (overrides or {}).items()},
        "minutes": minutes,
        "train_wall_s": round(train_wall, 1),
        "iterations": result.iterations,
        "env_steps": int(result.metrics["timesteps"].iloc[-1]),
        "train_set": {
            "clips": len(training),
            "survived": int(training["survived"].sum()),
            "tracked": int(training["tracked"].sum()),
        },
        "validation": {
            "clips": len(per_clip),
            "survived": int(per_clip["survived"].sum()),
            "tracked": int(per_clip["tracked"].sum()),
            "com_error": round(float(per_clip["com_error_mean"].mean()), 4),
        },
        "star": star,
        "run": str(result.run.path),
    }


REAL_WEIGHT = 3
"""Each real training clip weighs this many generated clips in the sampler: 11 real clips
beside 196 generated ones would otherwise get 5 % of the draws of the set they must still be
learnt from (AMS spreads its unsuccessful share evenly over the clips in it)."""
REAL_TRAIN_CLIPS = f"real_train*{REAL_WEIGHT}+{GENERALIZE_TRAIN_CLIPS}"


def _clip_rows(per_clip) -> list[dict[str, Any]]:
    """One row per clip: survived, tracked, when it ended and its mean CoM error."""
    return [
        {
            "clip": str(row["clip"]),
            "survived": bool(row["survived"]),
            "tracked": bool(row["tracked"]),
            "end_time_s": round(float(row["end_time_s"]), 2),
            "com_error": round(float(row["com_error_mean"]), 4),
        }
        for _, row in per_clip.iterrows()
    ]


def _counts(rows: list[dict[str, Any]]) -> dict[str, int]:
    return {
        "clips": len(rows),
        "survived": sum(r["survived"] for r in rows),
        "tracked": sum(r["tracked"] for r in rows),
    }


def _real(
    out: Path,
    minutes: float,
    clips: str,
    recipe: str = "tracking",
    overrides: dict[str, Any] | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """Train on ``clips`` (real training split + generated) for ``minutes``, then evaluate
    per clip on the real training clips, the held-out real clips, the validation clips and
    the star at :data:`GENERALIZE_FRICTIONS`."""
    began = time.perf_counter()
    result = _train_for(
        _budget_config(clips, recipe, overrides, seed), out / f"real-{recipe}-s{seed}", minutes
    )
    train_wall = time.perf_counter() - began
    loaded: dict = {}
    sets = {}
    for name, spec in (
        ("real_train", "real_train"),
        ("real_heldout", "real_heldout"),
        ("validation", "validation:random_mixed"),
    ):
        evaluation = evaluate_run(result.run, clips=spec, tag=name, loaded=loaded)
        rows = _clip_rows(evaluation.per_clip)
        sets[name] = {**_counts(rows), "per_clip": rows}
    star = {}
    for mu in GENERALIZE_FRICTIONS:
        evaluation = evaluate_run(
            result.run, clips="validation:star", friction=mu, tag=f"star-mu{mu:g}", loaded=loaded
        )
        star[f"{mu:g}"] = _clip_rows(evaluation.per_clip)[0]
    return {
        "recipe": recipe,
        "seed": seed,
        "train_clips": clips,
        "overrides": {k: str(v) for k, v in (overrides or {}).items()},
        "minutes": minutes,
        "train_wall_s": round(train_wall, 1),
        "wall_s": round(time.perf_counter() - began, 1),
        "iterations": result.iterations,
        "env_steps": int(result.metrics["timesteps"].iloc[-1]),
        **sets,
        "star": star,
        "run": str(result.run.path),
    }


def run(
    only: str | None = None,
    trot_minutes: float = 20.0,
    nightly_minutes: float = 60.0,
    speed_iterations: int = 8,
    nightly_clips: str = "nightly",
    out_dir: Path | None = None,
    recipe: str = "paper",
    overrides: dict[str, Any] | None = None,
    seed: int = 0,
    generalize_minutes: float = 60.0,
    generalize_clips: str = GENERALIZE_TRAIN_CLIPS,
    backend: str = "mujoco",
    real_minutes: float = 120.0,
    real_clips: str = REAL_TRAIN_CLIPS,
) -> dict[str, Any]:
    """The parts of ``only`` (None: speed, trot and nightly) on ``backend``; a device backend
    trains at :data:`DEVICE_SCALE` with ``overrides`` on top in every part."""
    extra = None  # the CPU benchmark's speed and trot parts take no overrides
    if backend in DEVICE_BACKENDS:
        extra = {"backend": backend, **DEVICE_SCALE, **(overrides or {})}
        overrides = extra
    elif backend != "mujoco":
        extra = {"backend": backend}
        overrides = {**extra, **(overrides or {})}
    with tempfile.TemporaryDirectory(prefix="quadmimic_perf_learn_") as tmp:
        out = Path(out_dir) if out_dir else Path(tmp)
        result: dict[str, Any] = {"backend": backend}
        if backend in DEVICE_BACKENDS:
            from quadmimic.envs.backends.warp_backend import device_name, warp_device

            result["device"] = device_name(warp_device())
        if only in (None, "speed"):
            result.update(_speed(out, speed_iterations, extra))
        if only in (None, "trot"):
            result["trot"] = _trot(out, trot_minutes, extra)
        if only in (None, "nightly"):
            result["nightly"] = _nightly(
                out, nightly_minutes, nightly_clips, recipe, overrides, seed
            )
        if only == "generalize":
            result["generalize"] = _generalize(
                out, generalize_minutes, generalize_clips, recipe, overrides, seed
            )
        if only == "real":
            result["real"] = _real(out, real_minutes, real_clips, recipe, overrides, seed)
    return result


def render(result: dict[str, Any]) -> str:
    lines = []
    if "device" in result:
        lines.append(f"backend {result['backend']} on {result['device']} (the device path)")
    if "train_steps_per_s" in result and "sb3_default_update" not in result:
        lines.append(
            f"training: {result['train_steps_per_s']:,.0f} env steps/s end to end, "
            f"learner {100 * result['learner_share']:.0f} % of the time "
            f"({result['learner_us_per_step']:.2f} µs/step)"
        )
    elif "train_steps_per_s" in result:
        d = result["sb3_default_update"]
        lines += [
            f"training: {result['train_steps_per_s']:,.0f} env steps/s end to end, "
            f"learner {100 * result['learner_share']:.0f} % of the time "
            f"({result['learner_us_per_step']:.0f} µs/step)",
            f"SB3 default update (10 epochs × 64): {d['steps_per_s']:,.0f} steps/s, learner "
            f"{100 * d['learner_share']:.0f} % ({d['learner_us_per_step']:.0f} µs/step); ours is "
            f"×{result['learner_speedup_vs_sb3_default']:.1f} faster per step",
            f"torch threads 2 instead of 1: learner "
            f"{result['two_torch_threads']['learner_us_per_step']:.0f} µs/step",
        ]
    if "trot" in result:
        t = result["trot"]
        verdict = "reached" if t["reached"] else "NOT reached"
        lines.append(
            f"trot 0.5 m/s: {verdict} after {t['wall_s'] / 60:.1f} min and "
            f"{t['env_steps'] / 1e6:.2f} M env steps (target 15 min, 3 M: "
            f"{'met' if t['target_met'] else 'not met'})"
        )
    if "nightly" in result:
        n = result["nightly"]
        lines.append(
            f"{n['clips']} clips, recipe {n['recipe']}, seed {n['seed']}, AMS, "
            f"{n['minutes']:g} min: {n['survived']}/{n['clips']} survived, "
            f"{n['tracked']}/{n['clips']} tracked, mean CoM error {n['com_error']:.3f} m "
            f"({n['env_steps'] / 1e6:.1f} M env steps); minutes to 15 tracked: "
            f"{n['minutes_to_15']}, to all: {n['minutes_to_all']}"
        )
        for p in n["curve"]:
            lines.append(
                f"  {p['wall_s'] / 60:6.1f} min  {p['env_steps'] / 1e6:6.2f} M steps  "
                f"survived {p['survived']:3d}  tracked {p['tracked']:3d}  "
                f"CoM {p['com_error']:.3f} m"
            )
    if "generalize" in result:
        g = result["generalize"]
        v, t = g["validation"], g["train_set"]
        lines.append(
            f"generalize: recipe {g['recipe']}, seed {g['seed']}, trained on {g['train_clips']} "
            f"for {g['minutes']:g} min ({g['env_steps'] / 1e6:.1f} M env steps): training set "
            f"{t['tracked']}/{t['clips']} tracked; validation {v['tracked']}/{v['clips']} "
            f"tracked ({100 * v['tracked'] / v['clips']:.0f} %), {v['survived']} survived, mean "
            f"CoM error {v['com_error']:.3f} m"
        )
        for mu, star in g["star"].items():
            lines.append(
                f"  40 s star at μ {mu}: {'tracked' if star['tracked'] else 'not tracked'}, "
                f"ended at {star['end_time_s']} s, mean CoM error {star['com_error']:.3f} m"
            )
    if "real" in result:
        r = result["real"]
        lines.append(
            f"real: recipe {r['recipe']}, seed {r['seed']}, trained on {r['train_clips']} for "
            f"{r['minutes']:g} min ({r['iterations']} iterations, {r['env_steps'] / 1e6:.1f} M "
            "env steps)"
        )
        for name in ("real_train", "real_heldout", "validation"):
            part = r[name]
            lines.append(
                f"  {name}: {part['tracked']}/{part['clips']} tracked, "
                f"{part['survived']}/{part['clips']} survived"
            )
            if name != "validation":
                for row in part["per_clip"]:
                    lines.append(
                        f"    {row['clip']:<18} {'tracked' if row['tracked'] else '-':<8} "
                        f"{'survived' if row['survived'] else 'ended at ' + str(row['end_time_s'])}"
                        f"  CoM {row['com_error']:.3f} m"
                    )
        for mu, row in r["star"].items():
            lines.append(
                f"  40 s star at μ {mu}: {'tracked' if row['tracked'] else 'not tracked'}, "
                f"ended at {row['end_time_s']} s, mean CoM error {row['com_error']:.3f} m"
            )
    return "\n".join(lines)
