"""``bench list``, ``bench run``, ``bench worker`` and ``bench report``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from quadmimic.envs.config import ConfigError

USER_ERRORS = ()
MAX_FRICTIONS = 32


def _frictions(text: str | None) -> tuple[float, ...] | None:
    """``--frictions``: None when not given; given, one or more numbers in (0, 10] (an empty
    list is refused, not run as the default grid)."""
    if text is None:
        return None
    parts = [v.strip() for v in text.split(",")]
    if not text.strip() or any(not v for v in parts):
        raise ConfigError(
            f"--frictions must be one or more numbers separated by commas, got {text!r}"
        )
    try:
        values = tuple(float(v) for v in parts)
    except ValueError as exc:
        raise ConfigError(f"--frictions must be numbers separated by commas, got {text!r}") from exc
    if len(values) > MAX_FRICTIONS:
        raise ConfigError(
            f"--frictions takes at most {MAX_FRICTIONS} values (an evaluation each per cell), "
            f"got {len(values)}"
        )
    if any(not 0 < v <= 10 for v in values):
        raise ConfigError(f"--frictions must be in (0, 10], got {text!r}")
    return values


def _check_backend(backend: str) -> None:
    from quadmimic.envs.backends import BACKENDS

    if backend not in BACKENDS:
        raise ConfigError(f"--backend must be one of {', '.join(BACKENDS)}, got {backend!r}")


def _check_grid_options(args: argparse.Namespace) -> None:
    """Options checked before anything is registered: a grid of cells that can only fail
    (an unknown backend) or of no cells (no seeds) must not reach the registry."""
    # --seeds is a count (seeds 0..N-1 of each variant); 0 used to fall back to the preset's.
    if args.seeds is not None and args.seeds < 1:
        raise ConfigError(
            f"--seeds is a count of seeds per variant, must be >= 1, got {args.seeds}"
        )
    _check_backend(args.backend)
    if not 1 <= args.heartbeat_s <= 3600:
        raise ConfigError(f"--heartbeat must be in [1, 3600] seconds, got {args.heartbeat_s}")


def _request(args: argparse.Namespace):
    from quadmimic.agents.recipes import recipe_overrides
    from quadmimic.benchmark.cli import request_from
    from quadmimic.experiments.grid import RunRequest

    if args.recipe is not None:  # an unknown recipe is refused before anything registers
        recipe_overrides(args.recipe)
    _check_grid_options(args)
    return request_from(
        RunRequest, args, workers=getattr(args, "workers", 1), frictions=_frictions(args.frictions)
    )


def _record(run) -> None:
    """After each cell: the Rerun recordings of the rollouts its evaluations stored."""
    from quadmimic.reports.rerun_rollout import write_recordings

    write_recordings(run)


def _list(args: argparse.Namespace) -> int:
    from quadmimic.experiments.catalog import EXPERIMENTS, PRESETS

    for e in EXPERIMENTS.values():
        print(f"{e.name:15s} {e.title}")
        print(f"{'':15s}   variants: {', '.join(v.name for v in e.variants)}")
        print(f"{'':15s}   paper: {e.paper_claim}")
    print(f"{'all':15s} every experiment above (shared runs trained once)")
    print("\npresets:")
    for p in PRESETS.values():
        print(f"  {p.name:8s} {p.iterations:>6} iterations, {p.seeds} seed(s): {p.description}")
        if p.recipe != "paper":
            print(f"  {'':8s} recipe {p.recipe} unless --recipe says otherwise")
        for name, budget in p.budgets:
            print(
                f"  {'':8s} {name}: {budget.iterations} iterations on {p.clip_set('train', name)}"
            )
    _list_grids(args.storage)
    return 0


def _list_grids(url: str | None) -> None:
    """The registry's grids: cells done per host, and done cells whose run directory is not
    in this data directory (a worker elsewhere on a data directory that is not shared)."""
    from quadmimic.assets.storage import data_dir_id
    from quadmimic.experiments.grid import grid_overview
    from quadmimic.experiments.queue import default_storage_url, open_storage

    if url is None:
        url = default_storage_url()
        if not Path(url[len("sqlite:///") :]).exists():
            return  # no registry yet: creating one just to list nothing would be a side effect
    grids = grid_overview(open_storage(url))
    own = data_dir_id()
    print("\ngrids in the registry:")
    if not grids:
        print("  none")
    for g in grids:
        state = g["state"]
        hosts = ", ".join(f"{n} on {host}" for host, n in g["done_by_host"].items()) or "none"
        print(f"  {g['grid']}: {state['cells_done']}/{state['cells']} cells done ({hosts})")
        if g["data_dir_id"] and g["data_dir_id"] != own:
            print(f"    registered with another data directory (id {g['data_dir_id']})")
        if g["missing_runs"]:
            missing = ", ".join(g["missing_runs"])
            print(f"    {len(g['missing_runs'])} done cell(s) without a run here: {missing}")


def _run(args: argparse.Namespace) -> int:
    from quadmimic.experiments.grid import run
    from quadmimic.experiments.queue import check_workers

    check_workers(args.workers)
    request = _request(args)
    result = run(request, after_cell=_record)
    if args.json:
        print(json.dumps(result))
    else:
        from quadmimic.benchmark.run_summary import print_summary
        from quadmimic.experiments.queue import default_storage_url, open_storage

        print_summary(result, open_storage(request.storage or default_storage_url()))
    unfinished = result["state"]["cells"] - result["state"]["cells_done"]
    if args.workers and unfinished:
        print(f"bench: {unfinished} cell(s) failed; see the log above", file=sys.stderr)
        return 1
    return 0


def _worker(args: argparse.Namespace) -> int:
    from quadmimic.experiments.grid import prepare, work_grid
    from quadmimic.experiments.queue import main_log

    _, study = prepare(_request(args))
    done = work_grid(study, after_cell=_record)
    main_log(f"worker finished: {done}")
    return 0


def _report(args: argparse.Namespace) -> int:
    from quadmimic.agents.recipes import recipe_overrides
    from quadmimic.reports.report import build_report

    if args.recipe is not None:
        recipe_overrides(args.recipe)
    _check_backend(args.backend)
    experiments = list(args.experiments)
    if experiments[:1] == ["serve"]:
        return _serve(experiments[1:], args)
    if "sweep" in experiments:  # the latest sweep's report
        from quadmimic.reports.sweep_report import build_sweep_report

        experiments.remove("sweep")
        print(f"report: {build_sweep_report(None, args.out)}")
        if not experiments:
            return 0
    path = build_report(
        experiments or ["all"],
        out_dir=args.out,
        preset_name=args.preset,
        recipe=args.recipe,
        backend=args.backend,
    )
    print(f"report: {path}")
    if args.html:
        from quadmimic.reports.html import build_html

        print(f"html: {build_html(path)}")
    from quadmimic.reports.report import LAST_SKIPPED

    if LAST_SKIPPED:
        print(
            f"bench report: left out {len(LAST_SKIPPED)} damaged stored result(s), listed at "
            f"the end of {path}; first: {next(iter(sorted(LAST_SKIPPED.items())))[1]}",
            file=sys.stderr,
        )
    _warn_missing_runs()
    return 0


def _serve(folders: list[str], args: argparse.Namespace) -> int:
    """``bench report serve [DIR]``: serve an HTML report folder until interrupted."""
    from quadmimic.assets.storage import data_home
    from quadmimic.reports.serve import make_server, page_url

    if len(folders) > 1:
        raise ConfigError(f"bench report serve takes one folder, got {len(folders)}")
    if not 0 <= args.port <= 65535:
        raise ConfigError(f"--port must be in [0, 65535], got {args.port}")
    folder = Path(folders[0] if folders else args.out or Path(data_home()) / "reports")
    server = make_server(folder, args.port)
    print(f"serving {folder} at {page_url(server)} (Ctrl-C stops)", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return 0


def _warn_missing_runs() -> None:
    """A report reads this data directory only: say so when the registry knows of finished
    cells whose runs are elsewhere."""
    from quadmimic.experiments.grid import grid_overview
    from quadmimic.experiments.queue import default_storage_url, open_storage

    url = default_storage_url()
    if not Path(url[len("sqlite:///") :]).exists():
        return
    try:
        missing = sum(len(g["missing_runs"]) for g in grid_overview(open_storage(url)))
    except Exception as exc:  # the report is written: a damaged registry only loses this note
        from quadmimic.benchmark.cli import one_line, registry_error

        print(f"bench report: {registry_error(exc) or one_line(exc)}", file=sys.stderr)
        return
    if missing:
        print(
            f"bench report: {missing} cell(s) the registry marks done have no run directory "
            "here and are not in the report (see bench list)",
            file=sys.stderr,
        )


def _grid_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("experiment", help="experiment name (bench list) or all")
    parser.add_argument(
        "--preset", default="smoke", help="smoke | nightly | findings | findings-smoke | paper"
    )
    parser.add_argument("--seeds", type=int, help="seeds per variant (default: the preset's)")
    parser.add_argument("--backend", default="mujoco", help="physics backend for training")
    parser.add_argument("--storage", help="optuna storage URL (default: SQLite in the data dir)")
    parser.add_argument("--frictions", help="friction_sweep grid, e.g. 0.2,0.3,0.5,0.8,1.5")
    parser.add_argument(
        "--recipe",
        help="training recipe of every cell: paper | tracking (default: the preset's; paper, "
        "findings: tracking)",
    )
    parser.add_argument(
        "--heartbeat",
        dest="heartbeat_s",
        type=int,
        default=20,
        help="seconds between worker heartbeats",
    )


def register(sub: argparse._SubParsersAction, perf_sub: argparse._SubParsersAction) -> None:
    ls = sub.add_parser("list", help="experiments, presets, and the registry's grids")
    ls.add_argument("--storage", help="optuna storage URL (default: SQLite in the data dir)")
    ls.set_defaults(func=_list)

    run = sub.add_parser("run", help="run an experiment's grid (train, evaluate, reuse)")
    _grid_options(run)
    run.add_argument(
        "--workers", type=int, default=1, help="local worker processes (0: only register the grid)"
    )
    run.add_argument(
        "--json", action="store_true", help="print the result as one JSON object (no table)"
    )
    run.set_defaults(func=_run)

    worker = sub.add_parser("worker", help="work off cells of a grid shared through --storage")
    _grid_options(worker)
    worker.set_defaults(func=_worker)

    report = sub.add_parser(
        "report",
        help="markdown + PNG report from stored results (--html: and a page with replays)",
        description="bench report [EXPERIMENT ...] [--html]; bench report serve [DIR] [--port P]",
    )
    report.add_argument(
        "experiments",
        nargs="*",
        help="experiments, or sweep (default: all with results); `serve [DIR]` serves an HTML "
        "report folder (default: the -o folder, else DATA/reports) on 127.0.0.1",
    )
    report.add_argument(
        "--html",
        action="store_true",
        help="also report.html with sortable tables and in-page Rerun replays (+ viewer/)",
    )
    report.add_argument("--port", type=int, default=8000, help="serve: port (0: any free one)")
    report.add_argument("-o", "--out", help="output directory (default: DATA/reports)")
    report.add_argument(
        "--backend", default="mujoco", help="report the runs trained on this backend"
    )
    report.add_argument("--preset", help="preset whose runs to report (default: the largest found)")
    report.add_argument(
        "--recipe", help="recipe whose runs to report (default: --preset's, else paper)"
    )
    report.set_defaults(func=_report)
