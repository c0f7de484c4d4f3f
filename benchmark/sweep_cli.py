"""``bench sweep NAME`` (an optuna sweep, e.g. ``reward_weights``) and ``bench sweep report``.

One parser for both, because a sweep's name is data (``experiments/sweep_space.py``): an
unknown name is a one-line ``bench: error`` like any other bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import time

from quadmimic.envs.config import ConfigError

REPORT = "report"
USER_ERRORS = ()


def _request(args: argparse.Namespace):
    from quadmimic.benchmark.cli import request_from
    from quadmimic.experiments.sweep import SweepRequest

    return request_from(SweepRequest, args, name=args.sweep)


def _trial_line(label: str, trial: dict | None) -> str:
    if trial is None:
        return f"{label}: no complete trial"
    params = " ".join(f"{k}={v:.4g}" for k, v in trial["params"].items())
    return (
        f"{label}: trial {trial['number']}, tracked {trial['tracked']}/{trial['clips']} clips, "
        f"mean CoM error {trial['com_error']:.3f} m (objective {trial['value']:.3f}): {params}"
    )


def _ci(pair: tuple[float, float]) -> str:
    mean, half = pair
    return f"{mean:.2f}" + ("" if math.isnan(half) else f" ± {half:.2f}")


def render(result: dict) -> str:
    states = result["states"]
    lines = [
        f"study {result['study']}: {states['complete']} complete, {states['pruned']} pruned, "
        f"{states['fail']} failed, {states['skipped']} skipped, {states['running']} running, "
        f"{states['waiting']} waiting (target {result['target']} complete + pruned; "
        f"{result['iterations']} iterations each on {result['clips']!r})",
        _trial_line("best", result["best"]),
        _trial_line("paper's constants", result["paper"]),
    ]
    retrained = result.get("retrained")
    if retrained:
        lines.append(
            f"re-trained with {retrained['paired_seeds']} seeds (mean ± 95 % CI of tracked "
            f"clips): paper {_ci(retrained['paper_tracked'])}, best "
            f"{_ci(retrained['best_tracked'])}, improvement {_ci(retrained['improvement'])}"
        )
    lines.append(f"wall time: {result['wall_s']:.1f} s")
    return "\n".join(lines)


def _sweep(args: argparse.Namespace) -> int:
    began = time.perf_counter()
    if args.sweep == REPORT:
        from quadmimic.experiments.sweep import retrain_best
        from quadmimic.reports.sweep_report import build_sweep_report

        if args.seeds_for_best > 0:  # train the missing seeds first; the report only reads
            retrain_best(args.study, args.storage, args.seeds_for_best)
        path = build_sweep_report(args.study, args.out, args.storage, seeds=args.seeds_for_best)
        print(f"report: {path}")
        return 0

    from quadmimic.experiments.sweep import compare_with_paper, run_sweep

    if args.seeds_for_best < 0:
        raise ConfigError(f"--seeds-for-best must be >= 0, got {args.seeds_for_best}")
    request = _request(args)
    result = run_sweep(request)
    if args.seeds_for_best and result["best"]:
        setup = request.setup()
        result["retrained"] = compare_with_paper(
            setup, result["best"]["params"], args.seeds_for_best
        )
    result["wall_s"] = round(time.perf_counter() - began, 1)
    print(json.dumps(result, default=str) if args.json else render(result), flush=True)
    codes = result["worked"].get("worker_exit_codes", [])
    return 1 if any(codes) else 0


def register(sub: argparse._SubParsersAction, perf_sub: argparse._SubParsersAction) -> None:
    sweep = sub.add_parser(
        "sweep",
        help="optuna sweep of training constants (reward_weights), or its report",
        description="bench sweep reward_weights [options] | bench sweep report [--study] [-o]",
    )
    sweep.add_argument("sweep", help="sweep name (reward_weights), or 'report'")
    sweep.add_argument("--preset", default="smoke", help="smoke | nightly | paper")
    sweep.add_argument("--trials", type=int, help="target complete + pruned trials in the study")
    sweep.add_argument("--clips", help="clip set to train and score on (default: the preset's)")
    sweep.add_argument("--budget", type=int, help="training iterations per trial")
    sweep.add_argument("--storage", help="optuna storage URL (default: the registry's SQLite)")
    sweep.add_argument("--workers", type=int, default=1, help="local worker processes (0: create)")
    sweep.add_argument("--study", help="study name (default: from sweep, preset, clips, budget)")
    sweep.add_argument("--pruner", help="median | halving | threshold:LOWER | none")
    sweep.add_argument("--sampler", help="tpe | random")
    sweep.add_argument("--backend", default="mujoco", help="physics backend for training")
    sweep.add_argument(
        "--heartbeat", dest="heartbeat_s", type=int, default=20, help="seconds between heartbeats"
    )
    sweep.add_argument(
        "--seeds-for-best",
        type=int,
        default=0,
        help="re-train the best and the paper's constants with K seeds (95 %% CI)",
    )
    sweep.add_argument("--json", action="store_true", help="print one JSON object")
    sweep.add_argument("-o", "--out", help="report: output directory (default: DATA/reports)")
    sweep.set_defaults(func=_sweep)
