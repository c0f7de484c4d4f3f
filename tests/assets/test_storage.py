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


# -- planted links and damaged keys (a data directory someone else can write into) ------------


def test_a_target_that_is_a_link_is_refused_and_its_file_kept(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    link = tmp_path / "data" / "report.md"
    link.parent.mkdir()
    link.symlink_to(victim)
    with pytest.raises(OSError, match="symbolic link"):
        write_atomic(link, "report")
    assert victim.read_text() == "precious" and link.is_symlink()


def test_a_planted_temporary_is_never_written_through(tmp_path, monkeypatch):
    from quadmimic.assets import storage

    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    target = tmp_path / "a.json"
    planted = tmp_path / ".a.json.tmp-planted"
    planted.symlink_to(victim)
    names = iter([planted, tmp_path / ".a.json.tmp-fresh"])
    monkeypatch.setattr(storage, "temporary_name", lambda path: next(names))
    write_atomic(target, "new")  # the planted name exists: O_EXCL skips it
    assert victim.read_text() == "precious" and target.read_text() == "new"
    assert planted.is_symlink()


def test_a_lock_file_is_neither_truncated_nor_followed(tmp_path):
    lock = tmp_path / "job.lock"
    lock.write_text("someone's data")
    with file_lock(lock):
        pass
    assert lock.read_text() == "someone's data"
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    link = tmp_path / "link.lock"
    link.symlink_to(victim)
    with pytest.raises(OSError, match="symbolic link"), file_lock(link):
        pass
    assert victim.read_text() == "precious"


# Fixed random-looking keys: parameters drawn at collection would differ between xdist
# workers, which then refuse to run the suite.
_KEY = bytes(range(7, 7 + 32 * 5, 5))


@pytest.mark.parametrize(
    "key, mode, message",
    [
        (b"\0" * 32, 0o600, "one byte repeated"),
        (_KEY, 0o666, "others may read"),
        (_KEY, 0o644, "others may read"),
        (_KEY[:31], 0o600, "not a 32-byte key"),
    ],
    ids=["repeated", "mode-666", "mode-644", "short"],
)
def test_an_untrustworthy_secret_key_is_refused(tmp_path, monkeypatch, key, mode, message):
    from quadmimic.assets.storage import DataDirError, secret_key

    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path))
    path = tmp_path / "secret_key"
    path.write_bytes(key)
    path.chmod(mode)
    with pytest.raises(DataDirError, match=message) as err:
        secret_key()
    assert str(path) in str(err.value) and "remove it" in str(err.value)


def test_a_secret_key_planted_as_a_link_is_refused(tmp_path, monkeypatch):
    from quadmimic.assets.storage import DataDirError, secret_key

    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path / "home"))
    other = tmp_path / "other_key"
    other.write_bytes(os.urandom(32))
    other.chmod(0o600)
    (tmp_path / "home").mkdir()
    (tmp_path / "home" / "secret_key").symlink_to(other)
    with pytest.raises(DataDirError, match="symbolic link"):
        secret_key()


def test_a_new_secret_key_is_private_and_random(tmp_path, monkeypatch):
    from quadmimic.assets.storage import secret_key

    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path))
    key = secret_key()
    assert len(key) == 32 and secret_key() == key
    assert (tmp_path / "secret_key").stat().st_mode & 0o777 == 0o600


def test_a_read_only_data_directory_is_still_returned_for_reading(tmp_path, monkeypatch):
    import errno
    import tempfile

    from quadmimic.assets import storage

    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path))
    monkeypatch.setattr(storage, "_usable", set())

    def read_only(*args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(tempfile, "TemporaryFile", read_only)
    assert storage.data_home() == tmp_path
    (tmp_path / "file").write_text("x")  # a file, not a directory: still refused
    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path / "file"))
    with pytest.raises(storage.DataDirError, match="is not a directory"):
        storage.data_home()
