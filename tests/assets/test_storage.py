"""The one way files are written and jobs are serialised."""

from __future__ import annotations

import os
import threading
import time

import pytest

from quadmimic.assets.storage import atomic_target, file_lock, temporary_name, write_atomic


def test_write_atomic_replaces_the_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "deep" / "a.json"
    write_atomic(path, "one\n")
    write_atomic(path, b"two\n")
    assert path.read_bytes() == b"two\n"
    assert [p.name for p in path.parent.iterdir()] == ["a.json"]


def test_the_temporary_name_holds_the_writers_pid_and_cannot_be_guessed(tmp_path):
    first, second = (temporary_name(tmp_path / "x.npz").name for _ in range(2))
    assert first.startswith(f".x.npz.tmp{os.getpid()}-") and first != second


def test_a_failed_write_keeps_the_old_file(tmp_path):
    path = tmp_path / "a.txt"
    write_atomic(path, "old")
    with pytest.raises(RuntimeError), atomic_target(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed mid-write")
    assert path.read_text() == "old" and sorted(tmp_path.iterdir()) == [path]


def test_file_lock_lets_one_holder_in_at_a_time(tmp_path):
    inside, overlaps = [], []

    def job():
        with file_lock(tmp_path / "job.lock"):
            if inside:
                overlaps.append(True)
            inside.append(True)
            time.sleep(0.05)
            inside.pop()

    threads = [threading.Thread(target=job) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not overlaps
