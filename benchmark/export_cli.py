"""``bench export RUN [--checkpoint N] -o DIR``: the run's policy as ONNX plus its spec."""

from __future__ import annotations

import argparse
import json

from quadmimic.agents.config import POLICY_PRECISIONS


def _export(args: argparse.Namespace) -> int:
    from quadmimic.agents.onnx_export import export_run
    from quadmimic.agents.run_dir import resolve_run

    run = resolve_run(args.run)
    result = export_run(run, args.output, args.checkpoint, args.precision)
    if args.json:
        print(
            json.dumps(
                {
                    "policy": str(result.policy),
                    "spec": str(result.spec),
                    "iteration": result.iteration,
                }
            )
        )
    else:
        print(f"exported iteration {result.iteration} of {run.path}")
        print(f"policy: {result.policy}")
        print(f"spec:   {result.spec}")
        print(f"check it in simulation: bench eval --policy {result.policy}")
    return 0


def register(sub: argparse._SubParsersAction, perf_sub: argparse._SubParsersAction) -> None:
    export = sub.add_parser(
        "export", help="write a run's policy as ONNX (normalisation folded in) plus policy.json"
    )
    export.add_argument("run", help="run directory or name under runs/")
    export.add_argument("--checkpoint", type=int, help="iteration (default: the latest)")
    export.add_argument("-o", "--output", required=True, help="folder to write into")
    export.add_argument(
        "--precision",
        choices=POLICY_PRECISIONS,
        default="float32",
        help="what the graph computes in: float32 as trained (default), or float64, whose "
        "evaluation equals `bench eval RUN --precision float64` bit for bit",
    )
    export.add_argument("--json", action="store_true")
    export.set_defaults(func=_export)
