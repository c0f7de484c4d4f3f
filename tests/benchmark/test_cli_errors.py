"""Hostile inputs: each is one line ``bench: error: …`` naming the file or option, exit status
2, and no traceback; ``bench --debug`` shows the traceback. Every case runs the command line
in the test process (:func:`tests.bench_in_process.run_bench`: a subprocess's start-up, torch
and MuJoCo imported again, cost seconds where most of these commands fail in well under one),
with its output captured at the file descriptors as a subprocess's would be, and with a
timeout, so a hang fails the test instead of stalling the suite."""

from __future__ import annotations

import json
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from quadmimic.assets.motions.builtin import trot_clip
from quadmimic.assets.motions.clip import save_clip
from tests.bench_in_process import run_bench
from tests.benchmark.test_train_cli import TINY

TIMEOUT_S = 240


def _bench(*args: str, home: Path | str) -> subprocess.CompletedProcess:
    return run_bench(*args, home=home, timeout_s=TIMEOUT_S)


def assert_one_line_error(out: subprocess.CompletedProcess, *names: str) -> str:
    """Exit status 2, stderr one line ``bench: error: …`` mentioning each of ``names``."""
    assert "Traceback" not in out.stderr, out.stderr[-3000:]
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert out.returncode == 2, (out.returncode, out.stderr[-3000:])
    assert len(lines) == 1 and lines[0].startswith("bench: error: "), out.stderr[-3000:]
    for name in names:
        assert str(name) in lines[0], (name, lines[0])
    return lines[0]


@pytest.fixture
def home(tmp_path) -> Path:
    return tmp_path / "home"


@pytest.fixture
def a_file(tmp_path) -> Path:
    path = tmp_path / "a_file"
    path.write_text("not a directory\n")
    return path


# -- the data directory --------------------------------------------------------------------


@pytest.mark.parametrize(
    "args",
    [["info"], ["motions", "list"], ["list"], ["run", "obs_window", "--workers", "0"]],
    ids=lambda a: " ".join(a),
)
def test_a_data_directory_that_is_a_file(args, a_file):
    line = assert_one_line_error(_bench(*args, home=a_file), a_file, "QUADMIMIC_HOME")
    assert "not a directory" in line


def test_a_data_directory_below_a_file(a_file):
    assert_one_line_error(_bench("train", *TINY, home=a_file / "sub"), a_file / "sub")


@pytest.mark.parametrize("home", ["/sys/quadmimic", "/proc/quadmimic"])
def test_a_data_directory_that_cannot_be_created(home):
    assert_one_line_error(_bench("info", home=home), home, "QUADMIMIC_HOME")


def test_a_data_directory_that_cannot_be_written_serves_reads_only():
    # /sys/kernel exists and can be read: commands that only read work, a write is refused.
    assert _bench("info", home="/sys/kernel").returncode == 0
    assert_one_line_error(
        _bench("train", *TINY, home="/sys/kernel"), "/sys/kernel", "QUADMIMIC_HOME"
    )


def test_debug_shows_the_traceback(a_file):
    out = _bench("--debug", "info", home=a_file)
    assert out.returncode != 0 and "Traceback" in out.stderr and "DataDirError" in out.stderr


# -- output paths, clip files, JSON shapes ------------------------------------------------


def test_a_recording_output_that_is_a_directory(tmp_path, home):
    clip = save_clip(trot_clip(), tmp_path / "trot.npz")
    out = _bench("motions", "show", str(clip), "-o", str(tmp_path), "--no-meshes", home=home)
    assert_one_line_error(out, tmp_path)


LEARN_RESULT = {"clips": 2, "curve": [{"wall_s": 60, "tracked": 1}], "recipe": "paper", "seed": 0}


def test_a_plot_output_that_is_a_directory(tmp_path, home):
    results = tmp_path / "learn.json"
    results.write_text(json.dumps(LEARN_RESULT))
    out = _bench("perf", "plot-learn", str(results), "-o", str(tmp_path), home=home)
    assert_one_line_error(out, tmp_path)


@pytest.mark.parametrize("text", ["[1, 2]", "{}", "not json"])
def test_a_plot_input_that_is_not_a_learn_result(text, tmp_path, home):
    results = tmp_path / "learn.json"
    results.write_text(text)
    out = _bench("perf", "plot-learn", str(results), "-o", str(tmp_path / "p.png"), home=home)
    assert_one_line_error(out, results)


@pytest.mark.parametrize("members", [{"readme.txt": "hi"}, {"meta": "{}"}, {"meta.npy": "x"}])
def test_a_renamed_zip_as_a_clip(members, tmp_path, home):
    clip = tmp_path / "renamed.npz"
    with zipfile.ZipFile(clip, "w") as archive:
        for name, text in members.items():
            archive.writestr(name, text)
    assert_one_line_error(_bench("motions", "check", str(clip), home=home), clip)


def test_a_train_config_that_is_not_an_object(tmp_path, home):
    config = tmp_path / "config.json"
    config.write_text("[1, 2]")
    assert_one_line_error(_bench("train", "--config", str(config), home=home), config)


def test_a_train_config_that_is_a_directory(tmp_path, home):
    assert_one_line_error(_bench("train", "--config", str(tmp_path), home=home), tmp_path)


# -- storage URLs ---------------------------------------------------------------------------


@pytest.mark.parametrize("url", ["notaurl://x", "::::", "mysql://u@h/db", "sqlite:///FILE/r.db"])
@pytest.mark.parametrize("command", ["run", "worker", "sweep", "list"])
def test_a_storage_url_that_does_not_open(command, url, home, a_file):
    url = url.replace("FILE", str(a_file))  # a database below a plain file
    args = {
        "run": ["run", "obs_window", "--workers", "0"],
        "worker": ["worker", "obs_window"],
        "sweep": ["sweep", "reward_weights", "--workers", "0"],
        "list": ["list"],
    }[command]
    assert_one_line_error(_bench(*args, "--storage", url, home=home), "--storage")


def test_an_unreachable_server_is_a_clear_error(home):
    url = "postgresql+psycopg://user@127.0.0.1:1/db"  # port 1: connection refused at once
    out = _bench("run", "obs_window", "--workers", "0", "--storage", url, home=home)
    assert_one_line_error(out, "--storage", "127.0.0.1")


# -- grid and train options -----------------------------------------------------------------


@pytest.mark.parametrize("seeds", ["-2", "0"])
def test_seeds_must_be_a_positive_count(seeds, home):
    out = _bench("run", "obs_window", "--seeds", seeds, "--workers", "0", home=home)
    assert_one_line_error(out, "--seeds")
    assert not (home / "registry.db").exists()  # nothing registered


def test_an_unknown_backend_is_refused_before_registering(home):
    out = _bench("run", "obs_window", "--backend", "gazebo", "--workers", "0", home=home)
    assert_one_line_error(out, "--backend", "gazebo")
    assert not (home / "registry.db").exists()


def test_record_clips_are_checked_before_training(home):
    out = _bench("train", *TINY, "-o", "record_clips=typo", home=home)
    assert_one_line_error(out, "record_clips", "typo")
    assert not (home / "runs").exists() or not any((home / "runs").iterdir())


def test_clips_and_a_clips_override_that_disagree(home):
    out = _bench("train", "--clips", "smoke", "-o", "clips=stand", home=home)
    assert_one_line_error(out, "--clips", "clips=stand")


# -- damaged checkpoints --------------------------------------------------------------------


@pytest.fixture(scope="module")
def trained(cli_trained) -> Path:
    return cli_trained  # only copied (``_damaged``)


def _damaged(trained: Path, tmp_path: Path, name: str, text: bytes | None = None) -> Path:
    """A copy of the trained run with ``name`` of every checkpoint replaced (None: cut)."""
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    for checkpoint in (run / "checkpoints").iterdir():
        path = checkpoint / name
        path.write_bytes(path.read_bytes()[:50] if text is None else text)
    return run


def test_a_truncated_obs_norm(trained, tmp_path, home):
    run = _damaged(trained, tmp_path, "obs_norm.npz")
    out = _bench("eval", str(run), "--checkpoint", "3", home=home)
    assert_one_line_error(out, "obs_norm.npz")


@pytest.mark.parametrize("command", ["eval", "train"])
def test_a_state_json_of_the_wrong_type(command, trained, tmp_path, home):
    run = _damaged(trained, tmp_path, "state.json", b"[1, 2]")
    args = ["eval", str(run), "--checkpoint", "3"] if command == "eval" else []
    if command == "train":
        (run / "status.json").write_text('{"state": "stopped"}')
        args = ["train", "--resume", str(run)]
    out = _bench(*args, home=home)
    if command == "eval":
        assert_one_line_error(out, "state.json", "JSON object")
    else:  # resume sets each bad checkpoint aside (warning), then refuses to start over
        assert out.returncode != 0 or "state.json" in out.stderr, out.stderr[-3000:]
        assert "Traceback" not in out.stderr
