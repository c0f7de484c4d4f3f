"""``bench train``, ``bench eval`` and ``bench perf learn``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from quadmimic.agents.config import POLICY_PRECISIONS
from quadmimic.agents.run_dir import RunError
from quadmimic.assets.validation import ConfigError

USER_ERRORS = (RunError,)


def _train(args: argparse.Namespace) -> int:
    from quadmimic.agents.config import config_hash, train_config
    from quadmimic.agents.run_dir import FINAL_TAG, resolve_run
    from quadmimic.agents.trainer import train
    from quadmimic.assets.storage import runs_dir
    from quadmimic.envs.config import ConfigError, parse_overrides
    from quadmimic.reports.rerun_rollout import write_recordings

    overrides = parse_overrides(args.override)
    if args.clips:
        # --clips is a shorthand of -o clips=…: both naming different sets is refused rather
        # than one silently winning.
        if overrides.get("clips", args.clips) != args.clips:
            raise ConfigError(
                f"--clips {args.clips} and -o clips={overrides['clips']} name different clip "
                "sets; give one of them"
            )
        overrides["clips"] = args.clips
    if args.resume:
        if args.config or overrides:
            raise RunError("--resume continues a run with its stored config; drop --config/-o")
        run = resolve_run(args.resume)
        config = run.load_config()
        path = run.path
    else:
        base = {}
        if args.config:
            base = _read_config(Path(args.config))
        config = train_config(base, overrides)
        _check_record_clips(config)
        path = Path(args.run_dir) if args.run_dir else runs_dir() / f"train-{config_hash(config)}"
    if args.wandb:
        from quadmimic.agents.event_log import require_wandb

        require_wandb()  # before anything is written: a missing package is one line
    print(f"run: {path}")
    result = train(
        config,
        path,
        resume=bool(args.resume),
        progress=None,
        allow_failing_clips=args.allow_failing_clips,
        wandb_project=args.wandb,
    )
    write_recordings(result.run)  # of the clips config.record_clips names, if any
    final = result.run.eval_path(FINAL_TAG)
    if final.exists():
        text = final.read_text().strip()
        print(text)
        summary = json.loads(text)
        if _diverged_note(summary.get("eval/diverged", 0), summary.get("eval/clips", 0), final):
            return 1
    return 0


MAX_CONFIG_BYTES = 2**20
"""--config's size: a whole TrainConfig is about 3 kB."""


def _read_config(path: Path) -> dict:
    """The ``--config`` file: a regular file of at most :data:`MAX_CONFIG_BYTES`, a JSON
    object nested at most :data:`~quadmimic.assets.stored.MAX_JSON_DEPTH` deep."""
    from quadmimic.assets.stored import DamagedFileError, read_json
    from quadmimic.envs.config import ConfigError

    try:
        return read_json(path, "--config", limit=MAX_CONFIG_BYTES)
    except DamagedFileError as exc:
        raise ConfigError(str(exc)) from None


def _check_record_clips(config) -> None:
    """Every name of ``record_clips`` is a clip or motion type of the training set: checked
    before training, not in the final evaluation after it."""
    if not config.record_clips:
        return
    from quadmimic.assets.motions.clipsets import load_clip_set

    clips = load_clip_set(config.clips)
    known = {c.name for c in clips} | {c.motion_type for c in clips}
    unknown = [name for name in config.record_clips if name not in known]
    if unknown:
        raise RunError(
            f"record_clips {', '.join(map(repr, unknown))}: neither a clip name nor a motion "
            f"type of {config.clips!r} (have e.g. {sorted(c.name for c in clips)[:5]})"
        )


def _eval(args: argparse.Namespace) -> int:
    from quadmimic.agents.eval_store import check_conditions
    from quadmimic.agents.run_dir import resolve_run
    from quadmimic.reports.rerun_rollout import write_recordings

    if (args.run is None) == (args.policy is None):
        raise RunError("bench eval takes a RUN or --policy FILE.onnx (one of them)")
    check_conditions(args.push, args.latency_ms)  # before a policy or clip set loads
    if args.policy is not None:
        if args.checkpoint is not None or args.precision is not None:
            raise RunError(
                "--checkpoint and --precision are for a RUN: an exported policy is one "
                "checkpoint, computing in the precision it was exported with"
            )
        # The exported file alone: onnxruntime, no torch or SB3 imported on this path.
        from quadmimic.agents.onnx_policy import evaluate_exported
        from quadmimic.agents.run_dir import RunDirectory
        from quadmimic.agents.zoo import resolve_policy

        exported, result = evaluate_exported(
            resolve_policy(args.policy),
            args.clips,
            args.friction,
            args.backend,
            tuple(args.record or ()),
            push=args.push,
            latency_ms=args.latency_ms,
        )
        where = RunDirectory(exported.directory)
    else:
        from quadmimic.agents.eval_run import evaluate_run

        where = resolve_run(args.run)
        result = evaluate_run(
            where,
            checkpoint=args.checkpoint,
            clips=args.clips,
            friction=args.friction,
            backend=args.backend,
            record=tuple(args.record or ()),
            push=args.push,
            latency_ms=args.latency_ms,
            precision=args.precision or "float32",
        )
    recordings = write_recordings(where, result.rollouts)
    diverged = _diverged_note(result.diverged, len(result.per_clip), where.eval_path(result.tag))
    if args.json:
        print(result.by_type.reset_index().to_json(orient="records"))
    else:
        print(f"evaluation {result.tag} of {where.path}")
        print(result.by_type.to_string(float_format=lambda v: f"{v:.3f}"))
        for path in recordings:
            print(f"recording: {path}")
    return 1 if diverged else 0


def _diverged_note(diverged: int, clips: int, summary: Path) -> bool:
    """Say on stderr when an evaluation's simulation diverged (a failed result, not a normal
    one); returns whether it did."""
    if diverged:
        print(
            f"bench: {diverged} of {clips} clip(s) diverged in simulation (NaN, Inf or runaway "
            f"states; MuJoCo may have warned): they count as failed and their errors are "
            f"stored as NaN in {summary.with_suffix('.csv')}; check the physics settings "
            "(e.g. task.sim.friction, timestep)",
            file=sys.stderr,
        )
    return bool(diverged)


def _perf_learn(args: argparse.Namespace) -> int:
    from quadmimic.benchmark import perf_learn
    from quadmimic.envs.config import parse_overrides

    result = perf_learn.run(
        only=args.only,
        trot_minutes=args.trot_minutes,
        nightly_minutes=args.nightly_minutes,
        speed_iterations=args.speed_iterations,
        nightly_clips=args.nightly_clips,
        out_dir=Path(args.out) if args.out else None,
        recipe=args.recipe,
        overrides=parse_overrides(args.override),
        seed=args.seed,
        generalize_minutes=args.generalize_minutes,
        generalize_clips=args.generalize_clips or perf_learn.GENERALIZE_TRAIN_CLIPS,
        backend=args.backend,
        real_minutes=args.real_minutes,
        real_clips=args.real_clips or perf_learn.REAL_TRAIN_CLIPS,
    )
    print(json.dumps(result) if args.json else perf_learn.render(result))
    return 0


def _perf_ablation(args: argparse.Namespace) -> int:
    from quadmimic.benchmark import perf_recipes
    from quadmimic.experiments.queue import check_workers

    check_workers(args.workers)
    if args.workers < 1:
        raise ConfigError(f"--workers must be >= 1 (runs at once), got {args.workers}")
    result = perf_recipes.ablation(
        Path(args.out), args.recipe, args.minutes, args.seeds, args.workers, args.clips
    )
    print(json.dumps(result) if args.json else perf_recipes.render_ablation(result))
    return 0


def _perf_plot_learn(args: argparse.Namespace) -> int:
    from quadmimic.benchmark import perf_recipes

    # FILE=LABEL names a line; a plain FILE is labelled by its recipe and seed.
    pairs = [item.partition("=") for item in args.results]
    files = [Path(name) for name, _, _ in pairs]
    labels = [label or None for _, _, label in pairs]
    print(perf_recipes.plot(files, Path(args.output), labels))
    return 0


def register(sub: argparse._SubParsersAction, perf_sub: argparse._SubParsersAction) -> None:
    from quadmimic.benchmark.cli import add_override_option

    train = sub.add_parser("train", help="train a policy (PPO) into a run directory")
    train.add_argument("--config", help="JSON train config (only the keys that differ)")
    train.add_argument("--clips", help="clip set: dataset name, clip dir/file, or trot|stand")
    train.add_argument("--run-dir", help="where to write (default: runs/train-<config hash>)")
    train.add_argument("--resume", metavar="RUN", help="continue RUN from its last checkpoint")
    train.add_argument(
        "--allow-failing-clips",
        action="store_true",
        help="train even on clips that `bench motions check` fails (refused by default)",
    )
    train.add_argument(
        "--wandb", metavar="PROJECT", help="also log the metrics to this W&B project (needs wandb)"
    )
    add_override_option(train)
    train.set_defaults(func=_train)

    ev = sub.add_parser("eval", help="evaluate a run's policy on every clip of a set")
    ev.add_argument("run", nargs="?", help="run directory or name under runs/")
    ev.add_argument(
        "--policy",
        metavar="FILE",
        help="an exported policy.onnx instead of a run (bench export), or zoo:NAME (bench zoo "
        "list)",
    )
    ev.add_argument("--clips", help="clip set (default: the run's training clips)")
    ev.add_argument("--friction", type=float, help="ground friction μ (default: as trained)")
    ev.add_argument("--backend", help="physics backend (default: as trained)")
    ev.add_argument(
        "--push", type=float, default=0.0, help="pushes of this many m/s every ~2 s (default 0)"
    )
    ev.add_argument(
        "--latency-ms", type=float, default=0.0, help="action latency, whole control steps"
    )
    ev.add_argument("--checkpoint", type=int, help="iteration (default: the latest)")
    ev.add_argument(
        "--precision",
        choices=POLICY_PRECISIONS,
        help="what the policy computes in: float32 as trained (default), or float64, as an "
        "export with --precision float64 does bit for bit",
    )
    ev.add_argument("--record", nargs="*", metavar="CLIP", help="clip names to record (Rerun)")
    ev.add_argument("--json", action="store_true")
    ev.set_defaults(func=_eval)

    learn = perf_sub.add_parser("learn", help="training speed and time-to-learn benchmarks")
    learn.add_argument("--json", action="store_true", help="print one JSON object")
    learn.add_argument(
        "--only", choices=["speed", "trot", "nightly", "generalize", "real"], help="run one part"
    )
    learn.add_argument("--trot-minutes", type=float, default=20.0, help="trot budget")
    learn.add_argument("--nightly-minutes", type=float, default=60.0, help="nightly budget")
    learn.add_argument("--speed-iterations", type=int, default=8)
    learn.add_argument("--nightly-clips", default="nightly", help="clip set of the AMS part")
    learn.add_argument("--out", help="keep the benchmark's runs here (default: a temp dir)")
    learn.add_argument("--generalize-minutes", type=float, default=60.0)
    learn.add_argument(
        "--generalize-clips", default=None, help="training set of the generalize part"
    )
    learn.add_argument("--real-minutes", type=float, default=120.0, help="real part's budget")
    learn.add_argument(
        "--real-clips", default=None, help="training set of the real part (default: the split)"
    )
    learn.add_argument("--recipe", default="paper", help="training recipe of the nightly part")
    learn.add_argument("--seed", type=int, default=0, help="seed of the nightly part")
    learn.add_argument(
        "--backend",
        choices=("mujoco", "pybullet", "warp"),
        default="mujoco",
        help="train every part on this backend; warp: the device path at 4,096 envs",
    )
    add_override_option(learn)
    learn.set_defaults(func=_perf_learn)

    ablation = perf_sub.add_parser(
        "ablation", help="a recipe, then each of its levers switched off alone, over seeds"
    )
    ablation.add_argument("--recipe", default="tracking")
    ablation.add_argument("--minutes", type=float, default=6.0, help="wall budget per run")
    ablation.add_argument("--seeds", type=int, default=2)
    ablation.add_argument("--workers", type=int, default=2, help="runs at once (one core each)")
    ablation.add_argument("--clips", default="nightly")
    ablation.add_argument("--out", required=True, help="where the runs and their JSON go")
    ablation.add_argument("--json", action="store_true")
    ablation.set_defaults(func=_perf_ablation)

    plot = perf_sub.add_parser(
        "plot-learn", help="PNG of tracked clips over wall time from `perf learn --json` files"
    )
    plot.add_argument("results", nargs="+", help="result files, each optionally FILE=LABEL")
    plot.add_argument("-o", "--output", required=True)
    plot.set_defaults(func=_perf_plot_learn)
