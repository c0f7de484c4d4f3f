"""Hostile options and damaged stored state at the command line: one line naming the file or
option, exit status 2, nothing registered, trained or forked first. In-process (``main``):
every case is refused before any work, so none can hang."""

from __future__ import annotations

import errno
import json
import os

import pytest

from quadmimic.benchmark.cli import main, one_line


@pytest.fixture()
def home(tmp_path, monkeypatch):
    path = tmp_path / "home"
    path.mkdir()
    monkeypatch.setenv("QUADMIMIC_HOME", str(path))
    return path


def _error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("bench: error: "), err
    return err[0]


@pytest.mark.parametrize(
    "damage",
    [
        lambda p: p.write_bytes(os.urandom(20_000)),
        lambda p: p.write_text("hello, not a database\n"),
        lambda p: p.write_bytes(b"SQLite format 3\0" + b"\xff" * 5000),
    ],
)
def test_a_damaged_registry_is_one_line_naming_it(home, capsys, damage):
    registry = home / "registry.db"
    damage(registry)
    line = _error(capsys, ["list"])
    assert str(registry) in line and "move it aside" in line


@pytest.mark.parametrize(
    "argv, message",
    [
        (["eval", "run", "--push", "-1"], r"--push must be in \[0, 5\]"),
        (["eval", "run", "--push", "nan"], "--push must be finite"),
        (["eval", "run", "--latency-ms", "-5"], r"--latency-ms must be in \[0, 200\]"),
        (["run", "friction_sweep", "--frictions", ""], "--frictions must be one or more"),
        (["run", "friction_sweep", "--frictions", "0.3,,1"], "--frictions must be one or more"),
        (["run", "friction_sweep", "--workers", "100000"], "QUADMIMIC_MAX_WORKERS"),
        (["run", "friction_sweep", "--workers", "-1"], "--workers must be"),
        (["sweep", "reward_weights", "--pruner", "threshold:nan"], "LOWER must be a finite"),
        (
            [
                "train",
                *("-o", "task.reward.com_weight=0", "-o", "task.reward.orientation_weight=0"),
                *("-o", "task.reward.feet_weight=0"),
            ],
            "are all 0",
        ),
    ],
)
def test_values_that_would_give_a_wrong_result_are_refused(home, capsys, argv, message):
    import re

    line = _error(capsys, argv)
    assert re.search(message, line), line
    assert not (home / "registry.db").exists()  # refused before anything registered


def test_more_workers_are_allowed_up_to_the_documented_limit(monkeypatch):
    from quadmimic.envs.config import ConfigError
    from quadmimic.experiments.queue import WORKER_LIMIT, check_workers

    monkeypatch.setenv("QUADMIMIC_MAX_WORKERS", "8")
    check_workers(8)
    with pytest.raises(ConfigError, match="more than this machine's 8"):
        check_workers(9)
    monkeypatch.setenv("QUADMIMIC_MAX_WORKERS", str(WORKER_LIMIT + 1))
    with pytest.raises(ConfigError, match="QUADMIMIC_MAX_WORKERS must be"):
        check_workers(1)


@pytest.mark.parametrize(
    "text",
    ['{"a":' * 5000 + "1" + "}" * 5000, "[" * 100 + "]" * 100, '{"a": "' + "x" * 2_000_000 + '"}'],
)
def test_a_config_nested_too_deep_or_too_large_is_refused(home, tmp_path, capsys, text):
    path = tmp_path / "config.json"
    path.write_text(text)
    line = _error(capsys, ["train", "--config", str(path)])
    assert str(path) in line and ("too deep" in line or "larger than" in line)


def test_a_config_that_never_ends_is_refused(home, capsys):
    line = _error(capsys, ["train", "--config", "/dev/zero"])
    assert "/dev/zero" in line and "not a regular file" in line


def test_a_full_disk_names_the_file_and_says_work_is_kept(tmp_path):
    from quadmimic.assets.storage import naming

    with pytest.raises(OSError) as err, naming(tmp_path / "model.zip"):
        raise OSError(errno.ENOSPC, "No space left on device")
    line = one_line(err.value)
    assert str(tmp_path / "model.zip") in line and "the disk is full" in line


def test_a_registry_of_a_read_only_data_directory_is_read_without_its_lock(tmp_path, monkeypatch):
    from quadmimic.experiments import queue

    database = tmp_path / "registry.db"
    database.write_bytes(b"")

    def refuse(path):
        raise OSError(errno.EROFS, "Read-only file system", str(path))

    monkeypatch.setattr(queue, "file_lock", refuse)
    monkeypatch.setattr(queue.os, "access", lambda path, mode: False)
    with queue.registry_lock(f"sqlite:///{database}"):
        pass
    monkeypatch.setattr(queue.os, "access", lambda path, mode: True)  # writable: a real error
    with pytest.raises(OSError, match="Read-only"), queue.registry_lock(f"sqlite:///{database}"):
        pass
    assert json.dumps(str(database))


def test_a_registry_damaged_inside_is_one_line_naming_it(home, capsys):
    # A registry that opens but whose pages are damaged fails mid-query, inside optuna.
    import optuna

    from quadmimic.experiments.queue import open_storage

    registry = home / "registry.db"
    optuna.create_study(study_name="quadmimic/x", storage=open_storage(f"sqlite:///{registry}"))
    assert registry.stat().st_size > 8192
    with open(registry, "r+b") as f:
        f.seek(4096)
        f.write(b"\0" * 4096)
    line = _error(capsys, ["list"])
    assert str(registry) in line and "move it aside" in line
