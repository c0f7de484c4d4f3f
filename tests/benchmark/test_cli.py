"""CLI smoke runs at tiny budgets, through the installed console script."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from quadmimic.benchmark.cli import main


def _bench(*args: str, home) -> subprocess.CompletedProcess:
    exe = shutil.which("bench") or f"{sys.executable} -m quadmimic.benchmark.cli"
    env = {**os.environ, "QUADMIMIC_HOME": str(home)}
    return subprocess.run(
        [*exe.split(), *args], capture_output=True, text=True, env=env, timeout=300, check=False
    )


def test_info_json_names_versions_backends_and_data_home(tmp_path):
    out = _bench("info", "--json", home=tmp_path / "home")
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    assert info["backends"]["mujoco"] == "ok"
    assert info["packages"]["mujoco"] and info["packages"]["quadmimic"]
    assert info["data_home"] == str(tmp_path / "home")
    assert info["a1_urdf"].endswith("a1.urdf")
    real = Path(info["real_motions"])
    assert info["real_motions_found"] is (real / "laikago_clips" / "hopturn.txt").is_file()


def test_perf_env_json_reports_ratios(tmp_path):
    out = _bench(
        "perf",
        "env",
        "--json",
        "--num-envs",
        "1",
        "4",
        "--seconds",
        "0.2",
        "--repeats",
        "1",
        home=tmp_path,
    )
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    for n in ("1", "4"):
        row = result["num_envs"][n]
        assert row["steps_per_s"] > 0 and row["raw_steps_per_s"] > 0
        assert row["ratio"] == pytest.approx(row["steps_per_s"] / row["raw_steps_per_s"], rel=0.5)
        assert 0.0 < row["physics_share"] <= 1.0
    assert result["substeps"] == 10 and result["second_core_speedup"]["num_envs"] == 4


def test_bad_override_is_a_clear_error(capsys):
    code = main(["perf", "env", "-o", "sim.fricton=0.3", "--seconds", "0.05", "--repeats", "1"])
    assert code == 2
    assert "did you mean sim.friction" in capsys.readouterr().err
