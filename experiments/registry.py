"""The run registry on an optuna storage: each cell is a trial of a study (one per grid).

optuna gives what a home-made queue would get wrong: an atomic claim of a waiting trial
(``WAITING → RUNNING`` in one guarded update), heartbeats, and a retry of the trials whose
worker died (``fail_stale_trials`` + ``RetryHeartbeatStaleTrialCallback``). The default storage is a
SQLite file in the data directory; ``--storage postgresql+psycopg://…`` lets workers on many
machines share one grid. Creating the schema (optuna's tables) and registering a grid's cells
happen under one registry lock, so any number of ``bench run`` / ``bench worker`` /
``bench sweep`` may start together on a fresh storage: unlocked, two processes creating a
fresh SQLite schema race (``UNIQUE constraint failed: alembic_version.version_num``) and two
registrations may enqueue a cell twice. The lock is a file beside a SQLite database, a
PostgreSQL advisory lock on the server (workers on many machines), and for other URLs a file
in the data directory.
"""

from __future__ import annotations

import contextlib
import hashlib
import threading
import warnings
from collections.abc import Iterable, Iterator
from pathlib import Path

import optuna
import sqlalchemy
from optuna.storages import RDBStorage, RetryHeartbeatStaleTrialCallback
from optuna.trial import FrozenTrial, TrialState

from quadmimic.assets import data_home, file_lock
from quadmimic.experiments.cells import Cell

CELL_ATTR = "cell"
KEY_ATTR = "cell_key"
DEFAULT_HEARTBEAT_S = 20
MAX_RETRIES = 3

optuna.logging.set_verbosity(optuna.logging.WARNING)
# Heartbeats and their retry callback are marked experimental; they are what we rely on.
warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)


def default_storage_url() -> str:
    return f"sqlite:///{Path(data_home()) / 'registry.db'}"


def open_storage(
    url: str | None = None, heartbeat_s: int = DEFAULT_HEARTBEAT_S, grace_s: int | None = None
) -> RDBStorage:
    """The registry storage; every process of one grid must use the same heartbeat."""
    url = url or default_storage_url()
    engine_kwargs = {"connect_args": {"timeout": 60}} if url.startswith("sqlite") else {}
    with registry_lock(url):  # RDBStorage creates the tables of a fresh storage
        return RDBStorage(
            url,
            engine_kwargs=engine_kwargs,
            heartbeat_interval=heartbeat_s,
            grace_period=grace_s if grace_s is not None else 3 * heartbeat_s,
            heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(max_retry=MAX_RETRIES),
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
        with file_lock(Path(path + ".lock")):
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


def storage_url(storage) -> str:
    """The URL of an RDB storage (optuna wraps it in a cache once a study uses it)."""
    backend = getattr(storage, "_backend", storage)
    return str(getattr(backend, "url", ""))


def grid_name(experiment: str, preset: str, seeds: int, backend: str, frictions=None) -> str:
    name = f"quadmimic/{experiment}/{preset}/seeds{seeds}/{backend}"
    return name + (f"/mu{'_'.join(f'{f:g}' for f in frictions)}" if frictions else "")


# Training time per env step relative to MuJoCo: the nightly preset trains at about 5,000
# (MuJoCo) and 1,500 (PyBullet) env steps/s here.
BACKEND_COST = {"mujoco": 1.0, "pybullet": 3.4}


def expected_cost(cell: Cell) -> float:
    """A cell's training time in MuJoCo env steps (its evaluations are not counted)."""
    return cell.config.total_steps * BACKEND_COST.get(cell.config.backend, 1.0)


def create_grid(storage: RDBStorage, name: str, cells: Iterable[Cell]) -> optuna.Study:
    """The study ``name`` with one waiting trial per cell not already waiting, running or done.

    Workers claim waiting trials in order, so cells are enqueued longest first: with two
    workers, a PyBullet cell claimed last ran alone for its last 10 min of the nightly grid.
    Equal costs keep the experiments' order.
    """
    with registry_lock(storage_url(storage)):  # two registrations must not both enqueue
        study = optuna.create_study(
            study_name=name, storage=storage, load_if_exists=True, direction="maximize"
        )
        live = (TrialState.WAITING, TrialState.RUNNING, TrialState.COMPLETE)
        trials = study.get_trials(deepcopy=False, states=live)
        present = {t.user_attrs.get(KEY_ATTR) for t in trials}
        for cell in sorted(cells, key=expected_cost, reverse=True):
            if cell.key not in present:
                study.enqueue_trial({}, user_attrs={KEY_ATTR: cell.key, CELL_ATTR: cell.to_json()})
    return study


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


def trial_state_counts(trials: Iterable[FrozenTrial]) -> dict[str, int]:
    """Trials per state (lower-case state names), zeros included."""
    counts = {state.name.lower(): 0 for state in TrialState}
    for t in trials:
        counts[t.state.name.lower()] += 1
    return counts


def grid_state(study: optuna.Study) -> dict[str, int]:
    """Trials per state, and cells (distinct keys) done."""
    trials = study.get_trials(deepcopy=False)
    counts = trial_state_counts(trials)
    counts["cells_done"] = len(
        {t.user_attrs.get(KEY_ATTR) for t in trials if t.state == TrialState.COMPLETE}
    )
    counts["cells"] = len({t.user_attrs.get(KEY_ATTR) for t in trials})
    return counts
