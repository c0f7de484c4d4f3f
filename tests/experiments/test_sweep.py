"""``bench sweep``: an optuna study of reward constants with pruning, resume and several workers.

Every trial is a smoke-preset run (5 clips × 4 s, 8 envs) of 2 or 4 iterations: a second or
two each. Heartbeats every second, so a killed worker's trial goes stale after 3 s.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import optuna
import pandas as pd
import pytest
from optuna.trial import TrialState

from quadmimic.agents.run_dir import RunDirectory
from quadmimic.benchmark.cli import main
from quadmimic.envs.config import ConfigError
from quadmimic.experiments.queue import open_storage
from quadmimic.experiments.sweep import SweepRequest, open_sweep, retrain_best, run_sweep
from quadmimic.experiments.sweep_space import SWEEPS, make_setup, objective_value
from quadmimic.reports.sweep_report import build_sweep_report

PAPER = SWEEPS["reward_weights"].paper_params()
FINISHED = (TrialState.COMPLETE, TrialState.PRUNED)


def _url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'registry.db'}"


def _request(url: str, **kw) -> SweepRequest:
    return SweepRequest(**{"trials": 3, "budget": 2, "storage": url, "heartbeat_s": 1, **kw})


def _study(url: str, request: SweepRequest) -> optuna.Study:
    name = request.setup().default_study_name()
    return optuna.load_study(study_name=name, storage=open_storage(url, heartbeat_s=1))


def _bench(*args: str) -> list[str]:
    return [sys.executable, "-m", "quadmimic.benchmark.cli", *args]


def _cli_args(url: str, trials: int, budget: int, *extra: str) -> list[str]:
    common = ["--trials", str(trials), "--budget", str(budget), "--storage", url]
    return ["sweep", "reward_weights", *common, "--heartbeat", "1", *extra]


def _assert_no_duplicates(study: optuna.Study, target: int) -> None:
    finished = study.get_trials(states=FINISHED)
    assert len(finished) == target, [(t.number, t.state) for t in study.trials]
    runs = Counter(t.user_attrs["run"] for t in finished)
    assert set(runs.values()) == {1}, runs
    params = {tuple(sorted(t.params.items())) for t in finished}
    assert len(params) == target


def _runs() -> Path:
    return Path(os.environ["QUADMIMIC_HOME"]) / "runs"


@pytest.fixture(scope="module")
def smoke_sweep(tmp_path_factory):
    """A 3-trial sweep (no pruner) run twice: the second run adds nothing."""
    home = tmp_path_factory.mktemp("sweep_home")
    with pytest.MonkeyPatch.context() as patch:  # module scope: the autouse home is per test
        patch.setenv("QUADMIMIC_HOME", str(home))
        url = _url(home)
        request = _request(url, pruner="none")
        first = run_sweep(request)
        second = run_sweep(request)
        yield home, url, request, first, second


def test_objective_counts_clips_first_and_breaks_ties_by_error():
    assert objective_value(3, 0.9) > objective_value(2, 0.0)
    assert objective_value(2, 0.1) > objective_value(2, 0.2)
    assert objective_value(2, float("nan")) == objective_value(2, 5.0) == 1.5


def test_smoke_sweep_of_three_trials_completes(smoke_sweep):
    home, url, request, first, second = smoke_sweep
    assert first["states"]["complete"] == 3 and first["worked"]["complete"] == 3
    assert second["worked"] == {"complete": 0, "pruned": 0, "failed": 0, "skipped": 0}
    study = _study(url, request)
    assert len(study.trials) == 3
    assert study.trials[0].params == PAPER  # the paper's constants come first
    _assert_no_duplicates(study, 3)
    for t in study.trials:
        run = RunDirectory(home / "runs" / t.user_attrs["run"])
        assert run.status()["state"] == "finished"
        config = run.load_config()
        assert config.seed == 0 and config.iterations == 2 and config.clips == "smoke"
        assert config.task.reward.com_sensitivity == pytest.approx(t.params["k1"])
        assert sorted(t.intermediate_values) == [2]  # reported at the evaluation
        assert t.value == pytest.approx(
            objective_value(t.user_attrs["tracked"], t.user_attrs["com_error"])
        )


def test_report_has_best_vs_paper_importances_history_and_seed_intervals(smoke_sweep, monkeypatch):
    home, url, _, _, _ = smoke_sweep
    monkeypatch.setenv("QUADMIMIC_HOME", str(home))
    retrain_best(None, url, seeds=2)  # trains seed 1 of both (seed 0 is the sweep's own)
    path = build_sweep_report(None, home / "report", storage=url, seeds=2)
    text = path.read_text()
    for heading in (
        "Best trial vs the paper",
        "Parameter importances",
        "Optimisation history",
        "re-trained with several seeds",
        "## Trials",
    ):
        assert heading in text
    assert "| w1 (`com_weight`) | 0.7 |" in text
    assert re.search(r"improvement \(paired by seed\) \*\*-?\d+\.\d+ ± \d+\.\d+\*\*", text), text
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", text)
    assert len(figures) == 4
    for figure in figures:
        data = (path.parent / figure).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5_000
    # The seed-0 runs are the sweep's own; seed 1 was trained once and is reused next time.
    again = build_sweep_report(None, home / "report2", storage=url, seeds=0)
    assert "improvement (paired by seed)" in again.read_text()


def test_pruned_trials_are_recorded_as_pruned(tmp_path):
    url = _url(tmp_path)
    # threshold:100 prunes every trial tracking fewer than 100 clips at its first evaluation.
    request = _request(url, trials=2, budget=4, pruner="threshold:100")
    result = run_sweep(request)
    assert result["states"]["pruned"] == 2 and result["best"] is None
    for t in _study(url, request).trials:
        assert t.state == TrialState.PRUNED and t.user_attrs["pruned_at"] == 2
        run = RunDirectory(_runs() / t.user_attrs["run"])
        assert run.status()["state"] == "stopped"  # training stopped at the pruned evaluation
        assert pd.read_csv(run.metrics_path)["iteration"].tolist() == [1, 2]


def test_duplicate_params_are_skipped_not_trained(tmp_path):
    url = _url(tmp_path)
    run_sweep(_request(url, trials=1))
    study = _study(url, _request(url))
    study.enqueue_trial(PAPER)  # the paper's constants again: TPE could re-propose them
    result = run_sweep(_request(url, trials=2))
    assert result["worked"]["skipped"] == 1 and result["worked"]["complete"] == 1
    skipped = _study(url, _request(url)).trials[1]
    assert skipped.state == TrialState.FAIL
    assert skipped.user_attrs["skipped"] == "duplicate of trial 0"
    _assert_no_duplicates(_study(url, _request(url)), 2)


# Sweep processes killed and restarted until the target: minutes; the sweep's resume path
# without the kills is test_smoke_sweep_of_three_trials_completes's study.
@pytest.mark.slow
def test_killed_sweep_resumes_to_its_target_without_duplicates(tmp_path):
    url = _url(tmp_path)
    request = _request(url, budget=4, pruner="none")
    open_sweep(request)  # the study (and its SQLite schema) exists before the worker starts
    args = _cli_args(url, 3, 4, "--pruner", "none")
    first = subprocess.Popen(_bench(*args), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    study = _study(url, request)
    victim, deadline = None, time.time() + 120
    while victim is None and time.time() < deadline and first.poll() is None:
        for t in study.get_trials(states=(TrialState.RUNNING,)):
            metrics = _runs() / t.user_attrs.get("run", "-") / "metrics.csv"
            if metrics.exists() and metrics.read_text().count("\n") >= 2:
                victim = t  # mid-training, with a checkpoint at iteration 1 or later
        time.sleep(0.05)
    assert victim is not None, "the sweep never got mid-trial"
    os.kill(first.pid, signal.SIGKILL)
    first.wait()

    second = subprocess.run(_bench(*args), capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr[-3000:]
    assert "wall time:" in second.stdout
    study = _study(url, request)
    _assert_no_duplicates(study, 3)
    states = {t.number: t.state for t in study.trials}
    assert states[victim.number] == TrialState.FAIL  # stale, then retried with its params
    retried = [t for t in study.trials if t.number > victim.number and t.params == victim.params]
    assert [t.state for t in retried] == [TrialState.COMPLETE]
    metrics = pd.read_csv(_runs() / victim.user_attrs["run"] / "metrics.csv")
    assert metrics["iteration"].tolist() == [1, 2, 3, 4]  # resumed, each iteration once


# Two worker processes training six trials: minutes; two grid workers sharing a registry stay
# in the default run (tests/experiments/test_workers.py, SQLite).
@pytest.mark.slow
def test_two_workers_finish_a_six_trial_sweep_without_duplicates(tmp_path):
    url = _url(tmp_path)
    out = subprocess.run(
        _bench(*_cli_args(url, 6, 2, "--workers", "2", "--json")),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["worked"]["worker_exit_codes"] == [0, 0]
    study = _study(url, _request(url))
    _assert_no_duplicates(study, 6)
    workers = {t.user_attrs["worker"] for t in study.get_trials(states=FINISHED)}
    assert len(workers) == 2, workers  # both processes added trials to the one study


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["sweep", "nope"], "unknown sweep 'nope'"),
        (["sweep", "reward_weights", "--trials", "0"], "--trials must be >= 1"),
        (["sweep", "reward_weights", "--pruner", "bogus"], "unknown pruner 'bogus'"),
        (["sweep", "reward_weights", "--sampler", "grid"], "unknown sampler 'grid'"),
        (["sweep", "reward_weights", "--preset", "huge"], "unknown preset 'huge'"),
    ],
)
def test_bad_input_is_one_line_error(args, message, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("bench: error:") and message in err and "\n" not in err


def test_report_without_a_sweep_says_what_to_run(tmp_path, capsys):
    assert main(["sweep", "report", "--storage", _url(tmp_path)]) == 2
    assert "bench sweep reward_weights" in capsys.readouterr().err


def test_a_study_is_not_reused_for_another_budget(tmp_path):
    url = _url(tmp_path)
    open_sweep(_request(url, budget=2, study="mine"))
    with pytest.raises(ConfigError, match="another clip set, budget or backend"):
        open_sweep(_request(url, budget=3, study="mine"))
    assert make_setup("reward_weights", "smoke").base.iterations == 4  # the preset's budget
