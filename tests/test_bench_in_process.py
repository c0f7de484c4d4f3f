"""The in-process ``bench`` runner sees a command as a subprocess would (tests/bench_in_process)."""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import signal
import sys
import time
import warnings

import pytest
import torch

from tests.bench_in_process import call_as_process, run_bench


def test_output_written_by_python_and_at_the_descriptors_is_captured(tmp_path, capfd):
    def main(argv):
        print("python out")
        print("python err", file=sys.stderr)
        os.write(1, b"fd out\n")
        os.write(2, b"fd err\n")
        ctypes.CDLL(None).printf(b"c stdio out\n")  # buffered in C until the runner flushes
        return 0

    done = call_as_process(main, [], home=tmp_path)
    assert done.returncode == 0
    assert done.stdout.splitlines() == ["python out", "fd out", "c stdio out"]
    assert done.stderr.splitlines() == ["python err", "fd err"]
    print("after")  # pytest's own capture is back
    assert capfd.readouterr() == ("after\n", "")


def test_a_stream_kept_past_the_call_writes_to_the_descriptor_not_a_closed_file(tmp_path, capfd):
    kept = []
    call_as_process(lambda argv: kept.append(sys.stderr), [], home=tmp_path)
    kept[0].write("late\n")  # e.g. a logging handler made during the call
    assert capfd.readouterr().err == "late\n"


def _exits(code):
    return lambda argv: sys.exit(code)


def _fails(argv):
    raise RuntimeError("a bug")


@pytest.mark.parametrize(
    ("main", "status", "in_stderr"),
    [
        (lambda argv: 3, 3, None),
        (lambda argv: None, 0, None),
        (_exits(2), 2, None),
        (_exits(None), 0, None),
        (_exits("bye"), 1, "bye"),
        (_fails, 1, "Traceback"),
    ],
    ids=["return 3", "return None", "exit 2", "exit None", "exit message", "exception"],
)
def test_exit_status_as_a_process_would_have_it(main, status, in_stderr, tmp_path):
    done = call_as_process(main, [], home=tmp_path)
    assert done.returncode == status
    if in_stderr is None:
        assert done.stderr == ""
    else:
        assert in_stderr in done.stderr
    if main is _fails:
        assert "RuntimeError: a bug" in done.stderr


def test_a_hang_fails_the_test_even_where_main_catches_every_exception(tmp_path):
    def main(argv):
        print("started", flush=True)
        end = time.monotonic() + 10  # bounded: a timeout that never came fails, not hangs
        while time.monotonic() < end:
            # As main's registry handling catches Exception: the timeout is none.
            with contextlib.suppress(Exception):
                time.sleep(0.05)
        return 0

    before = signal.getsignal(signal.SIGALRM)
    with pytest.raises(pytest.fail.Exception, match=r"(?s)ran past 0.3 s.*started"):
        call_as_process(main, ["hang"], home=tmp_path, timeout_s=0.3)
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)
    assert signal.getsignal(signal.SIGALRM) is before


def test_the_process_state_a_command_changes_is_put_back(tmp_path):
    home, cwd, threads = os.environ["QUADMIMIC_HOME"], os.getcwd(), torch.get_num_threads()
    seen = {}

    def main(argv):
        seen["home"] = os.environ["QUADMIMIC_HOME"]
        os.environ["QUADMIMIC_TEST_LEFTOVER"] = "1"
        del os.environ["QUADMIMIC_HOME"]
        os.chdir(tmp_path)
        torch.set_num_threads(threads + 1)
        return 0

    assert call_as_process(main, [], home=tmp_path / "home").returncode == 0
    assert seen["home"] == str(tmp_path / "home")
    assert os.environ["QUADMIMIC_HOME"] == home and "QUADMIMIC_TEST_LEFTOVER" not in os.environ
    assert os.getcwd() == cwd and torch.get_num_threads() == threads


def test_warnings_and_log_records_reach_stderr_as_in_a_fresh_process(tmp_path):
    def main(argv):
        warnings.warn("careful", UserWarning, stacklevel=1)
        # Hidden outside __main__ by the interpreter's filters (pytest's would show it).
        warnings.warn("old", DeprecationWarning, stacklevel=1)
        logging.getLogger("quadmimic.test").warning("logged")
        return 0

    done = call_as_process(main, [], home=tmp_path)
    assert "UserWarning: careful" in done.stderr and "logged" in done.stderr
    assert "old" not in done.stderr


def test_bench_itself(tmp_path):
    done = run_bench("info", "--json", "--bogus", home=tmp_path)
    assert done.returncode == 2 and done.args == ["bench", "info", "--json", "--bogus"]
    assert "unrecognized arguments: --bogus" in done.stderr and done.stdout == ""
