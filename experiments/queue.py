"""The job queue on an optuna storage: grids and sweeps both run their jobs as trials.

optuna gives what a home-made queue would get wrong: an atomic claim of a waiting trial
(``WAITING → RUNNING`` in one guarded update), heartbeats, and a retry of the trials whose
worker died (``fail_stale_trials`` + ``RetryHeartbeatStaleTrialCallback``). The default
storage is a SQLite file in the data directory; ``--storage postgresql+psycopg://…`` lets
workers on many machines share one queue. Creating the schema (optuna's tables) and
registering a grid's cells happen under one :func:`registry_lock`, so any number of ``bench
run`` / ``bench worker`` / ``bench sweep`` may start together on a fresh storage: unlocked,
two processes creating a fresh SQLite schema race (``UNIQUE constraint failed:
alembic_version.version_num``) and two registrations may enqueue a cell twice. The lock is a
file beside a SQLite database, a PostgreSQL advisory lock on the server (workers on many
machines), and for other URLs a file in the data directory.

Here: the storage (:func:`open_storage`), the claim of an enqueued trial (:func:`claim`),
the heartbeat of a running one (:class:`Heartbeat`), trials per state
(:func:`state_counts`), the one work loop (:func:`work`) that runs any :class:`Jobs` (a
grid's cells, :mod:`~quadmimic.experiments.grid`; a sweep's trials,
:mod:`~quadmimic.experiments.sweep`) and the one spawner of local worker processes
(:func:`spawn_workers`).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import socket
import subprocess
import sys
import threading
import time
import traceback
import warnings
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Protocol

import optuna
import sqlalchemy
from optuna.storages import RDBStorage, RetryHeartbeatStaleTrialCallback, fail_stale_trials
from optuna.trial import FrozenTrial, TrialState

from quadmimic.assets.storage import (
    DATA_DIR_ID,
    HOME_ENV,
    DataDirError,
    StorageURLError,
    data_dir_id,
    data_home,
    file_lock,
)
from quadmimic.assets.validation import ConfigError

DEFAULT_HEARTBEAT_S = 20
MAX_RETRIES = 3
# User attribute of a trial a worker told FAIL without running it (a surplus or a duplicate).
SKIPPED = "skipped"

optuna.logging.set_verbosity(optuna.logging.WARNING)
# Heartbeats and their retry callback are marked experimental; they are what we rely on.
warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)

Log = Callable[[str], None]


def main_log(message: str) -> None:
    """The workers' log: one line on stderr (stdout carries a command's result)."""
    print(message, file=sys.stderr, flush=True)


def default_storage_url() -> str:
    return f"sqlite:///{Path(data_home()) / 'registry.db'}"


# What SQLAlchemy raises for a URL a user mistyped or a database that is not there: a URL it
# cannot parse (ArgumentError), an unknown dialect (NoSuchModuleError, a subclass), a server
# or SQLite file it cannot open (OperationalError, also from the lock's connection); a missing
# driver (psycopg) is an ImportError.
_URL_ERRORS = (
    sqlalchemy.exc.ArgumentError,
    sqlalchemy.exc.OperationalError,
    sqlalchemy.exc.InterfaceError,
    ImportError,
)


def _shown(url: str) -> str:
    """``url`` for a message, its password masked."""
    try:
        return sqlalchemy.engine.make_url(url).render_as_string(hide_password=True)
    except sqlalchemy.exc.ArgumentError:
        return url


def registry_damage_message(exc: BaseException, url: str | None = None) -> str:
    """One line for a database error of the registry (a SQLAlchemy error): which database,
    what happened, and what to do."""
    reason = str(getattr(exc, "orig", None) or exc).strip().splitlines()[0][:200]
    url = url or _url_of(exc) or default_storage_url()
    where = url[len("sqlite:///") :] if url.startswith("sqlite:///") else _shown(url)
    lowered = reason.lower()
    if "disk is full" in lowered or "disk i/o" in lowered:
        advice = "free disk space and run the command again (finished runs are kept)"
    elif "locked" in lowered or "readonly" in lowered or "read-only" in lowered:
        advice = "another process holds it, or it cannot be written; try again"
    else:
        advice = (
            "it is damaged or not a registry: move it aside (the next `bench run` registers "
            "its grids again and reuses the finished runs)"
        )
    return f"registry {where}: {type(exc).__name__}: {reason}; {advice}"


def _url_of(exc: BaseException) -> str | None:
    """The database URL a SQLAlchemy error came from, when it says (rarely)."""
    url = getattr(getattr(exc, "connection_invalidated", None), "url", None)
    return str(url) if url else None


def open_storage(
    url: str | None = None, heartbeat_s: int = DEFAULT_HEARTBEAT_S, grace_s: int | None = None
) -> RDBStorage:
    """The queue's storage; every process of one grid or sweep must use the same heartbeat.

    A URL that does not open raises :class:`StorageURLError` naming it (password masked).
    """
    url = url or default_storage_url()
    engine_kwargs = {"connect_args": {"timeout": 60}} if url.startswith("sqlite") else {}
    try:
        with registry_lock(url):  # RDBStorage creates the tables of a fresh storage
            return RDBStorage(
                url,
                engine_kwargs=engine_kwargs,
                heartbeat_interval=heartbeat_s,
                grace_period=grace_s if grace_s is not None else 3 * heartbeat_s,
                heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(
                    max_retry=MAX_RETRIES
                ),
            )
    except sqlalchemy.exc.DatabaseError as exc:
        if not isinstance(exc, sqlalchemy.exc.OperationalError) or _damaged(exc):
            raise StorageURLError(registry_damage_message(exc, url)) from exc
        reason = str(getattr(exc, "orig", None) or exc).strip().splitlines()[0]
        raise StorageURLError(
            f"--storage {_shown(url)}: cannot open the registry ({type(exc).__name__}: "
            f"{reason}); expected e.g. sqlite:///PATH or postgresql+psycopg://USER@HOST/DB"
        ) from exc
    except _URL_ERRORS as exc:
        reason = str(getattr(exc, "orig", None) or exc).strip().splitlines()[0]
        raise StorageURLError(
            f"--storage {_shown(url)}: cannot open the registry ({type(exc).__name__}: "
            f"{reason}); expected e.g. sqlite:///PATH or postgresql+psycopg://USER@HOST/DB"
        ) from exc
    except OSError as exc:  # the lock file beside a SQLite database (a missing folder, …)
        raise StorageURLError(f"--storage {_shown(url)}: {exc}") from exc


def _damaged(exc: BaseException) -> bool:
    """An error of an opened database (damage, a full disk, a lock), not of a URL."""
    reason = str(getattr(exc, "orig", None) or exc).lower()
    return any(
        word in reason for word in ("malformed", "not a database", "disk", "locked", "corrupt")
    )


# Any fixed 64-bit key: the PostgreSQL advisory lock every quadmimic process agrees on.
ADVISORY_LOCK_KEY = 0x71756164_6D696D69  # "quadmimi"


@contextlib.contextmanager
def registry_lock(url: str) -> Iterator[None]:
    """Hold the lock that serialises schema creation and grid registration on ``url``."""
    if url.startswith("sqlite"):
        path = url.split("///", 1)[1].split("?", 1)[0] if "///" in url else ""
        if path in ("", ":memory:"):  # an in-memory database is this process's own
            yield
            return
        with _sqlite_lock(Path(path)):
            yield
        return
    if url.startswith("postgresql"):
        engine = sqlalchemy.create_engine(url, poolclass=sqlalchemy.pool.NullPool)
        try:
            with engine.connect() as conn:
                lock = sqlalchemy.text("SELECT pg_advisory_lock(:key)")
                conn.execute(lock, {"key": ADVISORY_LOCK_KEY})
                try:
                    yield
                finally:
                    unlock = sqlalchemy.text("SELECT pg_advisory_unlock(:key)")
                    conn.execute(unlock, {"key": ADVISORY_LOCK_KEY})
        finally:
            engine.dispose()
        return
    digest = hashlib.sha256(url.encode()).hexdigest()[:16]
    with file_lock(data_home() / ".locks" / f"registry-{digest}.lock"):
        yield


@contextlib.contextmanager
def _sqlite_lock(database: Path) -> Iterator[None]:
    """The lock file beside a SQLite registry; none when neither it nor the database can be
    written here (a read-only data directory: this process can only read, so it needs no
    lock, and ``bench list`` still works)."""
    lock = Path(f"{database}.lock")
    try:
        held = file_lock(lock)
        held.__enter__()
    except OSError as exc:
        read_only = exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM)
        if not (read_only and database.is_file() and not os.access(database, os.W_OK)):
            raise
        held = None
    try:
        yield
    finally:
        if held is not None:
            held.__exit__(None, None, None)


def bind_data_dir(study: optuna.Study) -> str:
    """Tie ``study`` to this machine's data directory, or refuse a foreign one; returns the id.

    The registry holds only keys: the runs, checkpoints and evaluations of a grid or sweep
    live in the data directory of whichever machine ran them. Every machine working on one
    study must therefore see one shared data directory (an NFS or cluster mount). The first
    process to open the study records its data directory's :data:`DATA_DIR_ID` in the study;
    a process whose data directory has no id or another one raises :class:`DataDirError`
    instead of training where nobody will find the result. Call under :func:`registry_lock`,
    so two first openers cannot record two ids.
    """
    stored = study.user_attrs.get(DATA_DIR_ID)
    if stored is None:
        own = data_dir_id(create=True)
        study.set_user_attr(DATA_DIR_ID, own)
        return own
    own = data_dir_id()
    if own != stored:
        home = data_home()
        found = f"its {DATA_DIR_ID} is {own}" if own else f"it has no {DATA_DIR_ID} file"
        raise DataDirError(
            f"data directory {home} is not the one {study.study_name} was registered with "
            f"({found}, the registry wants {stored}): mount the registering machine's data "
            f"directory (its {HOME_ENV}) at {home}, or set {HOME_ENV} to where it is mounted"
        )
    return own


def storage_url(storage) -> str:
    """The URL of an RDB storage (optuna wraps it in a cache once a study uses it)."""
    backend = getattr(storage, "_backend", storage)
    return str(getattr(backend, "url", ""))


def claim(study: optuna.Study) -> optuna.Trial | None:
    """Atomically take one waiting trial (the same guarded update ``Study.ask`` uses).

    PostgreSQL makes the update atomic with a row lock; SQLite has no ``SELECT … FOR
    UPDATE``, so two processes could both see a trial waiting and both take it (seen in
    CI): on SQLite, claims are serialised by a file lock beside the database.
    """
    backend = getattr(study._storage, "_backend", study._storage)  # optuna wraps RDB in a cache
    url = str(getattr(backend, "url", ""))
    if url.startswith("sqlite:///"):
        with file_lock(Path(url[len("sqlite:///") :] + ".claim.lock")):
            return _claim(study)
    return _claim(study)


def _claim(study: optuna.Study) -> optuna.Trial | None:
    storage = study._storage
    for frozen in study.get_trials(deepcopy=False, states=(TrialState.WAITING,)):
        try:
            if storage.set_trial_state_values(frozen._trial_id, state=TrialState.RUNNING):
                storage.record_heartbeat(frozen._trial_id)
                return optuna.Trial(study, frozen._trial_id)
        except optuna.exceptions.UpdateFinishedTrialError:
            continue
    return None


class Heartbeat:
    """Records a trial's heartbeat every interval until stopped (a dead worker stops too)."""

    def __init__(self, storage: RDBStorage, trial_id: int):
        self.storage, self.trial_id = storage, trial_id
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, daemon=True)

    def _beat(self) -> None:
        interval = self.storage.get_heartbeat_interval() or DEFAULT_HEARTBEAT_S
        while not self._stop.wait(interval):
            self.storage.record_heartbeat(self.trial_id)

    def __enter__(self) -> Heartbeat:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()


def state_counts(trials: Iterable[FrozenTrial]) -> dict[str, int]:
    """Trials per state (lower-case state names, zeros included); a FAIL trial a worker
    skipped counts as ``skipped``, not ``fail``."""
    counts = {state.name.lower(): 0 for state in TrialState}
    counts[SKIPPED] = 0
    for t in trials:
        skipped = t.state == TrialState.FAIL and SKIPPED in t.user_attrs
        counts[SKIPPED if skipped else t.state.name.lower()] += 1
    return counts


class _Wait:
    def __repr__(self) -> str:
        return "WAIT"


WAIT = _Wait()  # Jobs.next_trial: nothing to take now, but other workers' trials may fail


class Jobs(Protocol):
    """What :func:`work` runs: which trial is next, and how to run one to its end."""

    outcomes: tuple[str, ...]  # the counts work() returns, in order ("failed": by work)
    max_failures_in_row: int | None  # re-raise after this many failing trials in a row

    def next_trial(self, study: optuna.Study) -> optuna.Trial | _Wait | None:
        """A trial to run (RUNNING, heartbeat recorded), WAIT, or None: no work is left."""

    def run(self, study: optuna.Study, trial: optuna.Trial, who: str, log: Log) -> dict[str, int]:
        """Run ``trial`` and tell the study its result; returns increments of the counts."""


def worker_name() -> str:
    return f"worker {socket.gethostname()}:{os.getpid()}"


def work(study: optuna.Study, jobs: Jobs, poll_s: float = 1.0, log: Log = main_log) -> dict:
    """Run ``jobs`` of ``study`` until none is left; returns the outcome counts.

    A worker keeps polling while other workers' trials are running: if one of them dies, its
    trial goes stale after the grace period, is marked failed and re-enqueued (optuna's retry
    callback), and a live worker takes it and resumes its run from the last checkpoint. A
    failing trial is told FAIL (with the error) and the worker goes on.
    """
    who = worker_name()
    done = dict.fromkeys(jobs.outcomes, 0)
    done.setdefault("failed", 0)
    failures = 0
    while True:
        fail_stale_trials(study)
        trial = jobs.next_trial(study)
        if trial is None:
            return done
        if trial is WAIT:
            time.sleep(poll_s)
            continue
        try:
            with Heartbeat(study._storage, trial._trial_id):
                outcome = jobs.run(study, trial, who, log)
        except optuna.exceptions.UpdateFinishedTrialError:
            # Another worker saw no heartbeat for the grace period and failed (and
            # re-enqueued) this trial; the retry reuses the run this worker trained.
            log(f"{who}: trial {trial.number} was failed as stale meanwhile; retried")
            continue
        except Exception as exc:  # one failing trial must not take the worker down
            with contextlib.suppress(optuna.exceptions.UpdateFinishedTrialError):
                trial.set_user_attr("error", f"{type(exc).__name__}: {exc}")
                trial.set_user_attr("traceback", traceback.format_exc()[-4000:])
                study.tell(trial, state=TrialState.FAIL)
            done["failed"] += 1
            failures += 1
            log(f"{who}: trial {trial.number} failed: {type(exc).__name__}: {exc}")
            if jobs.max_failures_in_row and failures >= jobs.max_failures_in_row:
                raise
            continue
        failures = 0
        for key, count in outcome.items():
            done[key] += count


MAX_WORKERS_ENV = "QUADMIMIC_MAX_WORKERS"
WORKER_LIMIT = 256
"""Local worker processes at most, whatever :data:`MAX_WORKERS_ENV` says: each is a Python
process of a few hundred MB with its own simulator."""


def max_workers() -> int:
    """Local worker processes allowed: the core count, or ``$QUADMIMIC_MAX_WORKERS`` (up to
    :data:`WORKER_LIMIT`) for a machine that should run more (workers waiting on I/O)."""
    text = os.environ.get(MAX_WORKERS_ENV, "").strip()
    if not text:
        return max(1, os.cpu_count() or 1)
    if not text.isdigit() or not 1 <= int(text) <= WORKER_LIMIT:
        raise ConfigError(
            f"{MAX_WORKERS_ENV} must be a whole number in [1, {WORKER_LIMIT}], got {text!r}"
        )
    return int(text)


def check_workers(count: object, option: str = "--workers") -> None:
    """``count`` local workers is a whole number in [0, :func:`max_workers`]: checked before
    anything is registered or forked (100000 workers is a fork bomb, not a grid)."""
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise ConfigError(f"{option} must be a whole number >= 0, got {count!r}")
    limit = max_workers()
    if count > limit:
        raise ConfigError(
            f"{option} {count} is more than this machine's {limit} (its cores; set "
            f"{MAX_WORKERS_ENV}, at most {WORKER_LIMIT}, to allow more)"
        )


def spawn_workers(command: list[str], count: int, quiet: bool = False) -> list[int]:
    """Run ``count`` local worker processes ``bench COMMAND…`` (the command a user runs on
    another machine) to their end; their exit codes. ``quiet`` drops their stdout."""
    check_workers(count)
    argv = [sys.executable, "-m", "quadmimic.benchmark.cli", *command]
    stdout = subprocess.DEVNULL if quiet else None
    procs = [subprocess.Popen(argv, stdout=stdout) for _ in range(count)]
    return [p.wait() for p in procs]
