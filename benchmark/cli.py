"""The ``bench`` command line.

bench info [--json]
bench perf env [--backend mujoco] [--json] [--seconds S] [--repeats R] [-o key=value ...]
"""

from __future__ import annotations

import argparse
import json
import sys

from quadmimic.envs.backends import BackendUnavailableError
from quadmimic.envs.config import ConfigError, parse_overrides
from quadmimic.envs.motion.clip import ClipFormatError

USER_ERRORS = (ConfigError, ClipFormatError, BackendUnavailableError, FileNotFoundError, ValueError)


def _info(args: argparse.Namespace) -> int:
    from quadmimic.benchmark import info

    data = info.collect()
    print(json.dumps(data, indent=2) if args.json else info.render(data))
    return 0


def _perf_env(args: argparse.Namespace) -> int:
    from quadmimic.benchmark import perf_env

    result = perf_env.run(
        backend=args.backend,
        num_envs=tuple(args.num_envs),
        seconds=args.seconds,
        repeats=args.repeats,
        overrides=parse_overrides(args.override),
    )
    print(json.dumps(result) if args.json else perf_env.render(result))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bench", description="quadmimic benchmark suite")
    sub = parser.add_subparsers(dest="command", required=True)

    info = sub.add_parser("info", help="package versions, backends, data locations")
    info.add_argument("--json", action="store_true")
    info.set_defaults(func=_info)

    perf = sub.add_parser("perf", help="speed benchmarks")
    perf_sub = perf.add_subparsers(dest="perf_command", required=True)
    env = perf_sub.add_parser("env", help="env control steps/s vs the engine's raw rate")
    env.add_argument("--backend", default="mujoco")
    env.add_argument("--json", action="store_true", help="print one JSON object")
    env.add_argument("--num-envs", type=int, nargs="+", default=[1, 8, 32])
    env.add_argument("--seconds", type=float, default=1.5, help="per measurement")
    env.add_argument("--repeats", type=int, default=3, help="interleaved rounds (medians)")
    env.add_argument(
        "-o",
        "--override",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="task config override, e.g. sim.timestep=0.001",
    )
    env.set_defaults(func=_perf_env)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except USER_ERRORS as exc:
        print(f"bench: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
