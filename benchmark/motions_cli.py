"""``bench motions …``: build, check, tabulate and list motion datasets.

bench motions build NAME [--force]        generate a dataset (cached; resumes a killed build);
                                          ``real`` imports the real motion files instead
bench motions check SET... [--json]      quality of every clip; exit 1 if any clip fails
bench motions table [NAME|PATH] [--markdown]   Table I recounted from the clips on disk
bench motions list                        the known datasets and whether they are built
bench motions import / show               (quadmimic.benchmark.motions_import_cli)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

from quadmimic.assets.motions.datasets import DatasetError
from quadmimic.benchmark import motions_import_cli

USER_ERRORS: tuple[type[BaseException], ...] = (DatasetError, *motions_import_cli.USER_ERRORS)


def _build_real(force: bool) -> int:
    from quadmimic.assets.motions import real

    start = time.perf_counter()
    before = real.real_status()
    root = real.build_real(force=force)
    done = "up to date" if before == "built" and not force else "built"
    seconds = time.perf_counter() - start
    print(f"real: {done}, {len(real.SOURCES)} clips in {root} ({seconds:.1f} s)")
    return 0


def _build(args: argparse.Namespace) -> int:
    from quadmimic.agents.progress import Progress
    from quadmimic.assets.motions import datasets

    if args.name == "real":
        return _build_real(args.force)
    spec = datasets.get_spec(args.name)
    before = datasets.dataset_status(spec.name, verify=True)
    start = time.perf_counter()
    bar = Progress(spec.num_clips, label=f"{spec.name} clips")
    try:
        root = datasets.build_dataset(
            spec.name, force=args.force, progress=lambda done, total: bar.update(done)
        )
    finally:
        bar.close()
    seconds = time.perf_counter() - start
    done = "up to date" if before == "built" and not args.force else "built"
    print(f"{spec.name}: {done}, {spec.num_clips} clips in {root} ({seconds:.1f} s)")
    return 0


def _note_build(target: str) -> None:
    """Say so on stderr when a dataset named on the command line must be built first."""
    from quadmimic.assets.motions import datasets

    if target in datasets.DATASETS and datasets.dataset_status(target) != "built":
        print(f"bench motions: building dataset {target!r} first", file=sys.stderr)
    if target == "real":
        from quadmimic.assets.motions import real

        if real.real_status() in ("missing", "stale"):
            print("bench motions: building dataset 'real' first", file=sys.stderr)


def _check(args: argparse.Namespace) -> int:
    from quadmimic.assets.motions.clipsets import load_clip_set
    from quadmimic.assets.motions.quality import check_clips, quality_table

    results = []
    for target in args.targets:
        _note_build(target)
        results.extend(check_clips(load_clip_set(target)))
    failed = [r for r in results if not r.passed]
    if args.json:
        print(json.dumps([dataclasses.asdict(r) for r in results], indent=1))
    else:
        print(quality_table(results))
    if failed:
        names = ", ".join(r.name for r in failed)
        print(
            f"bench motions check: {len(failed)} of {len(results)} clips failed: {names}",
            file=sys.stderr,
        )
        return 1
    return 0


def _replay(args: argparse.Namespace) -> int:
    from quadmimic.assets.motions.clipsets import load_clip_set
    from quadmimic.envs.motion_library import MotionLibrary
    from quadmimic.envs.replay import ReplayWindow, replay, standing_windows

    _note_build(args.target)
    motions = MotionLibrary(load_clip_set(args.target))
    if args.standing:
        windows = standing_windows(motions, args.seconds)
    else:
        windows = [
            ReplayWindow(i, t, min(args.seconds, float(motions.duration[i]) - t))
            for i in range(len(motions))
            for t in args.starts
            if t < motions.duration[i]
        ]
    results = replay(motions, windows, args.backend)
    print(f"{'clip':<24} {'start s':>7} {'length s':>8}  result")
    for r in results:
        what = (
            "clean" if r.clean else "diverged" if r.diverged else f"contact at {r.contact_time} s"
        )
        print(f"{r.clip:<24} {r.window.start:>7.2f} {r.window.seconds:>8.2f}  {what}")
    clean = sum(r.clean for r in results)
    kind = "standing segments" if args.standing else "windows"
    print(
        f"{clean} of {len(results)} {kind} clean (PD targets = the reference's joint angles, "
        "started on the reference state; the paper's contact rule)"
    )
    return 0 if clean == len(results) else 1


def _table(args: argparse.Namespace) -> int:
    from quadmimic.assets.motions import datasets
    from quadmimic.reports.tables import frame_table

    _note_build(args.name)
    frame = datasets.table_one(args.name)
    print("\n".join(frame_table(frame)) if args.markdown else frame.to_string(index=False))
    return 0


def _list(args: argparse.Namespace) -> int:
    from quadmimic.assets.motions import datasets

    print(f"{'name':<11} {'clips':>5} {'status':<8} {'seed':>6}  description")
    for name, spec in datasets.DATASETS.items():
        status = datasets.dataset_status(name)
        print(f"{name:<11} {spec.num_clips:>5} {status:<8} {spec.seed:>6}  {spec.description}")
    from quadmimic.assets.motions import real

    print(
        f"{'real':<11} {len(real.SOURCES):>5} {real.real_status():<8} {'-':>6}  the real motion "
        f"files imported (from {real.real_motions_dir()}, ${real.REAL_MOTIONS_ENV})"
    )
    print(f"data directory: {datasets.motions_dir()}")
    return 0


def register(sub: argparse._SubParsersAction, perf_sub: argparse._SubParsersAction) -> None:
    motions = sub.add_parser("motions", help="motion datasets: build, check, import, table, show")
    msub = motions.add_subparsers(dest="motions_command", required=True)

    build = msub.add_parser("build", help="generate a dataset into the data directory (cached)")
    build.add_argument("name", help="dataset name: paper, validation, nightly, smoke, real")
    build.add_argument("--force", action="store_true", help="regenerate every clip")
    build.set_defaults(func=_build)

    check = msub.add_parser("check", help="quality checks per clip; exit 1 if any clip fails")
    check.add_argument(
        "targets",
        nargs="+",
        metavar="NAME|PATH",
        help="dataset names, clip files or directories of clips",
    )
    check.add_argument("--json", action="store_true", help="print one JSON list")
    check.set_defaults(func=_check)

    rep = msub.add_parser(
        "replay",
        help="replay each clip's joint angles as PD targets; exit 1 if a window touches",
    )
    rep.add_argument("target", metavar="SET", help="a clip set")
    rep.add_argument("--seconds", type=float, default=2.0, help="length of each window")
    rep.add_argument(
        "--starts",
        type=lambda text: [float(t) for t in text.split(",")],
        default=[0.0, 2.0, 4.0, 6.0],
        help="comma-separated clip times to start windows at (default 0,2,4,6)",
    )
    rep.add_argument(
        "--standing",
        action="store_true",
        help="one window at the start of each standing segment (root under 0.05 m/s) instead",
    )
    rep.add_argument("--backend", choices=("mujoco", "pybullet"), default="mujoco")
    rep.set_defaults(func=_replay)

    table = msub.add_parser("table", help="Table I (clips per motion type) from the data on disk")
    table.add_argument("name", nargs="?", default="paper", metavar="NAME|PATH")
    table.add_argument("--markdown", action="store_true")
    table.set_defaults(func=_table)

    listing = msub.add_parser("list", help="known datasets and whether they are built")
    listing.set_defaults(func=_list)

    motions_import_cli.register(msub)
