"""A command's output is ours alone: no simulator banner or driver warning, and the global
``--quiet`` / ``-v`` flags do what their help says."""

from __future__ import annotations

import ctypes
import io
import os
import shutil
import subprocess
import sys

import pytest

from quadmimic.agents.progress import Progress
from quadmimic.assets.quiet_import import VERBOSITY_ENV, native_output_silenced
from quadmimic.benchmark.cli import build_parser, main, verbosity_of

BANNER = "pybullet build time"


def _bench(*args: str, home) -> subprocess.CompletedProcess:
    exe = shutil.which("bench") or f"{sys.executable} -m quadmimic.benchmark.cli"
    env = {k: v for k, v in os.environ.items() if k != VERBOSITY_ENV}
    env["QUADMIMIC_HOME"] = str(home)
    return subprocess.run(
        [*exe.split(), *args], capture_output=True, text=True, env=env, timeout=300, check=False
    )


PERF = ("perf", "env", "--num-envs", "1", "--seconds", "0.05", "--repeats", "1")


@pytest.mark.parametrize(
    "args",
    [("info",), (*PERF, "--backend", "mujoco"), (*PERF, "--backend", "pybullet")],
    ids=["info", "perf-env-mujoco", "perf-env-pybullet"],
)
def test_no_pybullet_banner_in_a_command_s_output(args, tmp_path):
    # `bench info` imports every backend's engine; the pybullet perf run simulates on it.
    out = _bench(*args, home=tmp_path)
    assert out.returncode == 0, out.stderr
    assert BANNER not in out.stdout + out.stderr
    assert "Warp CUDA warning" not in out.stdout + out.stderr


def test_verbose_shows_the_banner_the_default_hides(tmp_path):
    # The silencing is what removes it: with -v the same command prints it.
    out = _bench("-v", "info", home=tmp_path)
    assert out.returncode == 0, out.stderr
    assert BANNER in out.stdout + out.stderr


def test_native_writes_to_both_descriptors_are_silenced_and_restored(capfd, monkeypatch):
    monkeypatch.delenv(VERBOSITY_ENV, raising=False)
    libc = ctypes.CDLL(None)
    with native_output_silenced():
        libc.printf(b"from C stdout\n")  # buffered by C: flushed before the restore
        os.write(2, b"from fd 2\n")
    os.write(1, b"after\n")
    out, err = capfd.readouterr()
    assert out == "after\n" and err == ""


def test_verbose_lets_native_writes_through(capfd, monkeypatch):
    monkeypatch.setenv(VERBOSITY_ENV, "1")
    with native_output_silenced():
        os.write(2, b"shown\n")
    assert capfd.readouterr().err == "shown\n"


def test_quiet_and_verbose_exclude_each_other(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["-q", "-v", "info"])
    assert exc.value.code == 2
    assert "not allowed with" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "level"),
    [
        (["info"], 0),
        (["-q", "info"], -1),
        (["info", "--quiet"], -1),
        (["-v", "perf", "env"], 1),
        (["perf", "env", "-v"], 1),
        (["-vv", "info"], 2),
    ],
)
def test_the_flags_work_before_and_after_the_command(argv, level):
    assert verbosity_of(build_parser().parse_args(argv)) == level


def test_quiet_before_and_verbose_after_the_command_is_an_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["-q", "info", "-v"])
    assert exc.value.code == 2
    assert "not allowed with" in capsys.readouterr().err


def test_the_verbosity_lasts_one_command(monkeypatch, capsys):
    monkeypatch.delenv(VERBOSITY_ENV, raising=False)
    assert main(["-q", "info", "--json"]) == 0
    assert VERBOSITY_ENV not in os.environ


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_quiet_turns_the_progress_bar_off(monkeypatch):
    monkeypatch.delenv(VERBOSITY_ENV, raising=False)
    monkeypatch.delenv("TTY_COMPATIBLE", raising=False)
    bar = Progress(10, stream=_Terminal())
    assert bar.enabled
    bar.close()
    monkeypatch.setenv(VERBOSITY_ENV, "-1")
    assert not Progress(10, stream=_Terminal()).enabled


def test_warp_initialises_without_its_driver_message():
    # On a machine without a CUDA driver Warp's native library writes a warning at init.
    pytest.importorskip("mujoco_warp")
    code = "from quadmimic.envs.backends.warp_backend import warp_device; print(warp_device())"
    env = {k: v for k, v in os.environ.items() if k != VERBOSITY_ENV}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )
    assert out.returncode == 0, out.stderr
    assert out.stderr == ""
    assert out.stdout.strip() in ("cpu", "cuda:0")
