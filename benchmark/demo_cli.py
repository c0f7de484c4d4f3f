"""``bench demo [--policy NAME] [-o DIR] [--no-real]``: a zoo policy played, nothing trained.

The logic is :mod:`quadmimic.reports.demo`; this prints what it made and how to open it.
"""

from __future__ import annotations

import argparse
import json

from quadmimic.assets.policies import zoo_names


def _demo(args: argparse.Namespace) -> int:
    from quadmimic.reports.demo import run_demo

    result = run_demo(args.policy, args.out, include_real=not args.no_real)
    if args.json:
        print(
            json.dumps(
                {
                    "folder": str(result.folder),
                    "page": str(result.page),
                    "recordings": [str(p) for p in result.recordings],
                    "clips": result.per_clip[["clip", "survived", "tracked"]].to_dict("records"),
                    "real_note": result.real_note,
                    "seconds": round(result.seconds, 1),
                }
            )
        )
        return 0
    print(f"demo: zoo:{args.policy} on {len(result.per_clip)} clips in {result.seconds:.1f} s")
    for _, row in result.per_clip.iterrows():
        verdict = "tracked" if row["tracked"] else "survived" if row["survived"] else "fell"
        print(
            f"  {row['clip']:<18} {verdict:<9} {row['end_time_s']:5.1f} / {row['duration_s']:.0f}"
            f" s, mean CoM error {row['com_error_mean']:.3f} m"
        )
    if result.real_note:
        print(f"  (no real clip: {result.real_note})")
    print(f"page:       {result.page}")
    print(f"open it:    bench report serve {result.folder}   (then the printed address)")
    for path in result.recordings:
        print(f"recording:  {path}   (or: rerun {path})")
    return 0


def register(sub: argparse._SubParsersAction, perf_sub: argparse._SubParsersAction) -> None:
    demo = sub.add_parser(
        "demo",
        help="play a zoo policy on the star, a validation and a real clip: Rerun + HTML page",
    )
    demo.add_argument(
        "--policy",
        default="tracking",
        help=f"zoo policy (default: tracking; the zoo has: {', '.join(zoo_names()) or 'none'})",
    )
    demo.add_argument("-o", "--out", help="folder to write into (default: DATA/demo/POLICY)")
    demo.add_argument(
        "--no-real", action="store_true", help="leave the real clip out even if its files exist"
    )
    demo.add_argument("--json", action="store_true", help="print one JSON object")
    demo.set_defaults(func=_demo)
