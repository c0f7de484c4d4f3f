"""CLI smoke runs at tiny budgets, in the test process as a subprocess would see them
(:func:`tests.bench_in_process.run_bench`; the installed console script itself runs in
tests/benchmark/test_motions_cli.py)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

from quadmimic.benchmark.cli import _loudness, main
from tests.bench_in_process import run_bench


def _bench(*args: str, home):
    return run_bench(*args, home=home, timeout_s=300)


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


@pytest.mark.parametrize("level", [-1, 0, 1])
def test_a_filter_set_by_an_import_during_a_command_outlives_it(level):
    # The job queue's module sets one when a command first imports it: a second command in
    # the same process must not show what the first hid. The command's own filter goes.
    with warnings.catch_warnings():
        before = list(warnings.filters)
        with _loudness(level):
            warnings.filterwarnings("ignore", message="set on import", category=UserWarning)
        assert warnings.filters[1:] == before
        action, message, category, module, lineno = warnings.filters[0]
        assert (action, message.pattern, category, module, lineno) == (
            "ignore",
            "set on import",
            UserWarning,
            None,
            0,
        )
