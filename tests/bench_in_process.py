"""``bench`` in the test process, seen as a subprocess would see it.

A ``python -m quadmimic.benchmark.cli`` subprocess costs seconds of start-up (torch, MuJoCo,
the first optimizer's torch._dynamo) where most error cases fail in well under one.
:func:`run_bench` calls :func:`quadmimic.benchmark.cli.main` here instead and returns what
``subprocess.run(..., capture_output=True, text=True)`` did, keeping what the tests rely on:

- the output is captured at the file descriptors (1 and 2), so what C code writes (PyBullet,
  MuJoCo) counts, as it did in a pipe;
- warnings print to stderr, without pytest's extra filters, and log records reach stderr
  through logging's last resort, as in a fresh process (pytest's own recording of both would
  hide a stray line from "exactly one line" checks);
- an exception ``main`` lets out (a bug, or ``--debug``) is exit status 1 with its traceback
  in stderr, and ``SystemExit`` (argparse) its status;
- a hang fails the test after ``timeout_s`` (SIGALRM, in the main thread, where pytest and
  xdist run tests) instead of stalling the suite;
- what a command changes in the process (``$QUADMIMIC_HOME``, the environment, the working
  directory, torch's thread count, the warnings filters) is put back after it.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import logging
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

DEFAULT_TIMEOUT_S = 240

# What pytest adds to the filters of each test to show every deprecation warning; a process
# of its own runs without them (the interpreter's defaults hide most).
_PYTEST_ADDED = (
    ("always", None, DeprecationWarning, None, 0),
    ("always", None, PendingDeprecationWarning, None, 0),
)


class BenchTimeout(BaseException):
    """Raised by SIGALRM inside ``main``: a BaseException, so its ``except Exception`` (the
    registry's error handling) cannot take it for a command's error."""


def run_bench(
    *args: str, home: Path | str, timeout_s: float = DEFAULT_TIMEOUT_S
) -> subprocess.CompletedProcess:
    """``bench ARGS`` with ``QUADMIMIC_HOME=home``: its exit status, stdout and stderr."""
    from quadmimic.benchmark.cli import main

    return call_as_process(main, [str(arg) for arg in args], home=home, timeout_s=timeout_s)


def call_as_process(
    main: Callable[[list[str]], int | None],
    argv: list[str],
    home: Path | str,
    timeout_s: float = DEFAULT_TIMEOUT_S,
) -> subprocess.CompletedProcess:
    """``main(argv)`` run as :func:`run_bench` runs ``bench`` (its ``args`` are ``argv``)."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        try:
            with (
                _process_state(home),
                _captured(out, err),
                _fresh_warnings_and_logging(),
                _deadline(timeout_s, argv),
            ):
                returncode = _exit_status(main, argv)
        except BenchTimeout:
            pytest.fail(
                f"bench {' '.join(argv)} ran past {timeout_s} s\n"
                f"stdout: {_read(out)[-3000:]}\nstderr: {_read(err)[-3000:]}"
            )
        return subprocess.CompletedProcess(["bench", *argv], returncode, _read(out), _read(err))


def _exit_status(main, argv: list[str]) -> int:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's errors (2) and --help (0)
        code = exc.code
    except Exception:  # what a process would die of: status 1, the traceback on stderr
        traceback.print_exc()
        return 1
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(code, file=sys.stderr)  # sys.exit("message"), as the interpreter does
    return 1


def _read(file) -> str:
    file.seek(0)
    return file.read().decode("utf-8", errors="replace")


def _flush_c_stdio() -> None:
    # C's stdout into a file is fully buffered: flush it before the descriptor moves back.
    with contextlib.suppress(Exception):
        ctypes.CDLL(None).fflush(None)


@contextlib.contextmanager
def _captured(out, err) -> Iterator[None]:
    """Fds 1 and 2 onto ``out`` and ``err``; sys.stdout/sys.stderr new streams on those fds.

    The streams write straight through to the descriptor and are never closed: something that
    kept a reference (a logging handler made during the call) still writes to fd 1 or 2
    afterwards, wherever they point then, instead of failing on a closed file.
    """
    saved_streams = sys.stdout, sys.stderr
    saved_fds: list[tuple[int, int]] = []
    for stream in (*saved_streams, sys.__stdout__, sys.__stderr__):
        with contextlib.suppress(Exception):
            stream.flush()
    _flush_c_stdio()
    try:
        for fd, file in ((1, out), (2, err)):
            saved_fds.append((fd, os.dup(fd)))
            os.dup2(file.fileno(), fd)
        sys.stdout, sys.stderr = _fd_stream(1), _fd_stream(2)
        yield
    finally:
        # sys.__stderr__ too: what writes there (faulthandler, a library) went to fd 2 as well.
        for stream in (sys.stdout, sys.stderr, sys.__stdout__, sys.__stderr__):
            with contextlib.suppress(Exception):
                stream.flush()
        _flush_c_stdio()
        sys.stdout, sys.stderr = saved_streams
        for fd, copy in saved_fds:
            os.dup2(copy, fd)
            os.close(copy)


def _fd_stream(fd: int) -> io.TextIOWrapper:
    """Unbuffered text on ``fd``, with the error handling of Python's own stdout and stderr."""
    return io.TextIOWrapper(
        io.FileIO(fd, "w", closefd=False),
        encoding="utf-8",
        errors="backslashreplace" if fd == 2 else "strict",
        write_through=True,
    )


@contextlib.contextmanager
def _fresh_warnings_and_logging() -> Iterator[None]:
    """Warnings shown on stderr, log records through logging's last resort (the root logger
    without pytest's handlers); both put back afterwards.

    The filters are the test's without pytest's own additions: the interpreter's, plus the
    project's ``filterwarnings`` setting, which stands in for the filters its modules set when
    a process imports them (here they were imported before, during collection, and pytest
    dropped those filters after it).
    """
    root = logging.getLogger()
    saved_handlers, saved_level = root.handlers[:], root.level
    with warnings.catch_warnings():
        kept = [f for f in warnings.filters if f not in _PYTEST_ADDED]
        warnings.resetwarnings()
        for action, message, category, module, lineno in reversed(kept):
            warnings.filterwarnings(action, _pattern(message), category, _pattern(module), lineno)
        warnings.showwarning = _show_warning
        root.handlers[:] = []
        root.setLevel(logging.WARNING)
        try:
            yield
        finally:
            root.handlers[:] = saved_handlers
            root.setLevel(saved_level)


def _pattern(regex) -> str:
    """A filter's message or module as ``filterwarnings`` takes it ("" for any)."""
    return "" if regex is None else getattr(regex, "pattern", regex)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """The interpreter's own display (pytest would record the warning instead)."""
    with contextlib.suppress(OSError):
        (file or sys.stderr).write(
            warnings.formatwarning(message, category, filename, lineno, line)
        )


@contextlib.contextmanager
def _process_state(home: Path | str) -> Iterator[None]:
    """The environment with ``QUADMIMIC_HOME=home`` for the call; the environment, the
    working directory and torch's thread count (``bench train`` sets it) as before after it."""
    import torch  # first, so that the count saved is the one a fresh process starts with

    saved_env, saved_cwd, threads = dict(os.environ), os.getcwd(), torch.get_num_threads()
    os.environ["QUADMIMIC_HOME"] = str(home)
    try:
        yield
    finally:
        for name in set(os.environ) - set(saved_env):
            del os.environ[name]
        for name, value in saved_env.items():
            if os.environ.get(name) != value:
                os.environ[name] = value
        os.chdir(saved_cwd)
        torch.set_num_threads(threads)


@contextlib.contextmanager
def _deadline(timeout_s: float, argv: list[str]) -> Iterator[None]:
    """:class:`BenchTimeout` after ``timeout_s`` (none outside the main thread: no signals)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def expire(signum, frame):
        raise BenchTimeout(f"bench {' '.join(argv)} ran past {timeout_s} s")

    previous = signal.signal(signal.SIGALRM, expire)
    start = time.monotonic()
    outer, _ = signal.setitimer(signal.ITIMER_REAL, timeout_s)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        if outer:  # someone else's alarm was pending: re-arm what is left of it
            signal.setitimer(signal.ITIMER_REAL, max(outer - (time.monotonic() - start), 1e-3))
