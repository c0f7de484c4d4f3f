"""The ``bench`` command line.

Each command group lives in its own module with ``register(subparsers)``; this file only wires
them together and turns user errors into one line and exit status 2: the error types below
(raised where a bad input enters, each naming the file or option), and as a last resort an
``OSError`` (a path that is a directory, a full disk), whose message names the file.
``bench --debug …`` re-raises instead, with the traceback.

bench [--debug] [-q | -v] COMMAND ...   (the CLI reference page lists every command's --help)
bench info [--json]
bench perf env [--backend mujoco|pybullet] [--json] [--seconds S] [--repeats R] [-o key=value ...]
bench motions ...            (quadmimic.benchmark.motions_cli)
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import errno
import importlib
import json
import os
import sys
import warnings

from quadmimic.assets.motions.clip import ClipFormatError
from quadmimic.assets.quiet_import import VERBOSITY_ENV
from quadmimic.assets.storage import DataDirError, StorageURLError
from quadmimic.assets.stored import DamagedFileError
from quadmimic.envs.backends import BackendUnavailableError
from quadmimic.envs.config import ConfigError, parse_overrides

USER_ERRORS: tuple[type[BaseException], ...] = (
    ConfigError,
    ClipFormatError,
    BackendUnavailableError,
    DataDirError,
    StorageURLError,
    DamagedFileError,
    FileNotFoundError,
    ValueError,
)

# Modules with ``register(subparsers, perf_subparsers)`` and optionally ``USER_ERRORS``.
COMMAND_MODULES = (
    "quadmimic.benchmark.motions_cli",
    "quadmimic.benchmark.train_cli",
    "quadmimic.benchmark.experiments_cli",
    "quadmimic.benchmark.sweep_cli",
    "quadmimic.benchmark.export_cli",
    "quadmimic.benchmark.zoo_cli",
    "quadmimic.benchmark.demo_cli",
)


def add_override_option(parser: argparse.ArgumentParser) -> None:
    """``-o key=value`` (repeatable): a dotted task-config override."""
    parser.add_argument(
        "-o",
        "--override",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="task config override, e.g. sim.timestep=0.001",
    )


def request_from(cls, args: argparse.Namespace, **values):
    """A request dataclass from parsed options: each field from the option of its name,
    unless given in ``values``."""
    names = [f.name for f in dataclasses.fields(cls)]
    return cls(**{name: values[name] if name in values else getattr(args, name) for name in names})


def _info(args: argparse.Namespace) -> int:
    from quadmimic.benchmark import info

    data = info.collect()
    print(json.dumps(data, indent=2) if args.json else info.render(data))
    return 0


def _perf_env(args: argparse.Namespace) -> int:
    from quadmimic.assets.validation import require_finite_range
    from quadmimic.benchmark import perf_env

    # Bounded before the work: 1e9 seconds is a hang, not a benchmark.
    require_finite_range("--seconds", args.seconds, 0.0, 3600.0, "s per measurement", lo_open=True)
    require_finite_range("--repeats", args.repeats, 1, 100, "interleaved rounds")
    for n in args.num_envs:
        require_finite_range("--num-envs", n, 1, 16384, "envs: the task's own bound")
    result = perf_env.run(
        backend=args.backend,
        num_envs=tuple(args.num_envs),
        seconds=args.seconds,
        repeats=args.repeats,
        overrides=parse_overrides(args.override),
    )
    print(json.dumps(result) if args.json else perf_env.render(result))
    return 0


def _command_modules():
    return [importlib.import_module(name) for name in COMMAND_MODULES]


QUIET_HELP = "no progress bars and no warnings; results and errors still print"
VERBOSE_HELP = (
    "show what is hidden by default: warnings every time, and the simulators' native "
    "start-up lines (PyBullet's build banner, Warp's CUDA-driver message)"
)


def add_loudness_options(parser: argparse.ArgumentParser, command: bool = False) -> None:
    """``-q/--quiet`` and ``-v/--verbose``, on ``bench`` and on every command, so both
    ``bench -q run …`` and ``bench run … -q`` work. A command's copy has no default, so
    leaving it out keeps what was given before the command."""
    unset = {"default": argparse.SUPPRESS} if command else {}
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-q", "--quiet", action="store_true", help=QUIET_HELP, **unset)
    group.add_argument(
        "-v", "--verbose", action="count", help=VERBOSE_HELP, **(unset or {"default": 0})
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bench", description="quadmimic benchmark suite")
    parser.add_argument(
        "--debug", action="store_true", help="on an error, show the traceback (re-raise)"
    )
    add_loudness_options(parser)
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
    add_override_option(env)
    env.set_defaults(func=_perf_env)

    for module in _command_modules():
        module.register(sub, perf_sub)
    from quadmimic.benchmark.cli_reference import walk

    for command, depth in walk(parser):
        if depth:
            add_loudness_options(command, command=True)
    return parser


def verbosity_of(args: argparse.Namespace) -> int:
    """-1 for ``--quiet``, else the count of ``-v``."""
    return -1 if args.quiet else args.verbose


@contextlib.contextmanager
def _loudness(level: int):
    """The verbosity in ``$QUADMIMIC_VERBOSITY`` (read where the output is made, and inherited
    by worker processes) and the warnings filter, for one command; both restored after it.
    A filter that a module sets when the command first imports it (the job queue's, for
    optuna's experimental heartbeats) is kept, as a module imported before the command keeps
    it: else a second command in the same process (``main`` called again) would show them."""
    previous = os.environ.get(VERBOSITY_ENV)
    os.environ[VERBOSITY_ENV] = str(level)
    imported: list[tuple] = []
    try:
        with warnings.catch_warnings():
            if level < 0:
                warnings.simplefilter("ignore")
            elif level > 0:
                warnings.simplefilter("always")
            ours = list(warnings.filters)
            try:
                yield
            finally:
                imported = [f for f in warnings.filters if f not in ours]
    finally:
        for action, message, category, module, lineno in reversed(imported):
            warnings.filterwarnings(
                action,
                message.pattern if message is not None else "",
                category,
                module.pattern if module is not None else "",
                lineno,
            )
        if previous is None:
            os.environ.pop(VERBOSITY_ENV, None)
        else:
            os.environ[VERBOSITY_ENV] = previous


TORCH_CACHE_ENV = "TORCHINDUCTOR_CACHE_DIR"


def keep_torch_cache_out_of_tmp() -> None:
    """Point torch's compile cache at ``~/.cache/torch/inductor`` unless it is set.

    torch creates that cache (``$TMPDIR/torchinductor_$USER`` by default) the first time it
    imports ``torch._dynamo``, which every optimizer does, though nothing here compiles: a
    ``bench`` command would leave a folder in the temp directory. Where the cache folder
    cannot be made, torch's default stays."""
    if os.environ.get(TORCH_CACHE_ENV):
        return
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    folder = os.path.join(base, "torch", "inductor")
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError:
        return
    os.environ[TORCH_CACHE_ENV] = folder


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    keep_torch_cache_out_of_tmp()
    if args.quiet and args.verbose:  # one given before the command, the other after it
        parser.error("argument -q/--quiet: not allowed with argument -v/--verbose")
    errors = USER_ERRORS + tuple(
        error for module in _command_modules() for error in getattr(module, "USER_ERRORS", ())
    )
    try:
        with _loudness(verbosity_of(args)):
            return args.func(args)
    except (*errors, OSError) as exc:
        # OSError last: the typed errors above say more, but a path a user gave that turns
        # out to be a directory or on a full disk is still their input, not a bug.
        if args.debug:
            raise
        print(f"bench: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:
        # The job queue's database (registry.db) damaged, locked or on a full disk:
        # SQLAlchemy's errors, named here without importing it on every command.
        message = registry_error(exc)
        if message is None or args.debug:
            raise
        print(f"bench: error: {message}", file=sys.stderr)
        return 2


def registry_error(exc: BaseException) -> str | None:
    """One line for a database error of the job queue's registry; None for anything else."""
    optuna = sys.modules.get("optuna")
    if optuna is not None and isinstance(exc, optuna.exceptions.StorageInternalError):
        # optuna's wrapper of the database's own error (a damaged page met mid-query).
        exc = exc.__cause__ or exc.__context__ or exc
    sqlalchemy = sys.modules.get("sqlalchemy")
    if sqlalchemy is None or not isinstance(
        exc, (sqlalchemy.exc.SQLAlchemyError, *_optuna_storage_errors())
    ):
        return None
    from quadmimic.experiments.queue import registry_damage_message

    return registry_damage_message(exc)


def _optuna_storage_errors() -> tuple[type[BaseException], ...]:
    optuna = sys.modules.get("optuna")
    return (optuna.exceptions.StorageInternalError,) if optuna is not None else ()


def one_line(exc: BaseException) -> str:
    """The error's message on one line (a multi-line message keeps its first line)."""
    text = str(exc).strip() or type(exc).__name__
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        names = f"{exc.filename} -> {exc.filename2}" if exc.filename2 else f"{exc.filename}"
        text = f"{names}: {exc.strerror}"  # not "[Errno 28] ...: 'path'"
    elif isinstance(exc, OSError) and exc.filename is not None and str(exc.filename) not in text:
        text = f"{exc.filename}: {text}"
    if isinstance(exc, OSError) and exc.errno == errno.ENOSPC:
        text += " (the disk is full: free space and run the command again; finished work is kept)"
    text = "; ".join(line.strip() for line in text.splitlines() if line.strip())
    return text + _read_only_hint(text)


_REFUSED_WRITES = ("Permission denied", "Read-only file system", "Operation not permitted")


def _read_only_hint(text: str) -> str:
    """A write refused inside the data directory: commands that only read work there, the
    others need a writable one (said once, naming the variable)."""
    import os

    from quadmimic.assets.storage import HOME_ENV

    home = os.environ.get(HOME_ENV)
    if home and home in text and any(word in text for word in _REFUSED_WRITES):
        return (
            f" (the data directory {HOME_ENV}={home} cannot be written: set {HOME_ENV} to a "
            "writable directory)"
        )
    return ""


if __name__ == "__main__":
    sys.exit(main())
