"""Resuming from checkpoints loaded without SB3's ``PPO.load``, and from damaged run directories.

The reference is the loading code this project used before (``PPO.load``, which unpickles the
zip's ``data``; here only on files this test wrote): a run resumed through the new loader must
give byte-identical metrics and evaluation tables. A truncated or stray latest checkpoint falls
back to the newest one that validates; a deleted or damaged ``metrics.csv`` is rebuilt from the
rows the checkpoint carries, or refused when the checkpoint predates them.
"""

from __future__ import annotations

import base64
import json

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from quadmimic.agents import eval_run, trainer
from quadmimic.agents.checkpoint import (
    Checkpoint,
    CheckpointError,
    load_checkpoint,
    policy_spaces,
)
from quadmimic.agents.checkpoint import restore_training as trainer_restore
from quadmimic.agents.config import train_config
from quadmimic.agents.ppo import deterministic_policy
from quadmimic.agents.run_dir import RunDirectory, RunError
from quadmimic.agents.trainer import train
from quadmimic.benchmark.cli import main
from tests.agents.checkpoint_helpers import (
    TINY,
    assert_same_tables,
    copy_run,
    tables,
    tiny_config,
    training_env,
)


# -- the loading code before this change (PPO.load), as the reference ---------------------
def _sb3_restore_latest(run, config, venv, sampler, owner):
    iteration = run.latest_checkpoint()
    path = run.checkpoint_dir(iteration)
    state = json.loads((path / "state.json").read_text())
    model = PPO.load(path / "model.zip", env=venv, device="cpu")
    if isinstance(venv, VecNormalize):
        with np.load(path / "obs_norm.npz") as data:
            mean, var, count = data["mean"], data["var"], data["count"]
        venv.obs_rms.mean, venv.obs_rms.var, venv.obs_rms.count = mean, var, float(count)
    sampler.load_state_dict(state["sampler"])
    if "start_sampler" in state:
        owner.start_sampler.load_state_dict(state["start_sampler"])
    owner.rng = np.random.default_rng()
    owner.rng.bit_generator.state = state["env_rng"]
    _sb3_restore_episodes(path, model, owner)
    torch_state = np.frombuffer(base64.b64decode(state["torch_rng"]), dtype=np.uint8)
    torch.set_rng_state(torch.from_numpy(torch_state.copy()))
    keys = state["numpy_global_rng"]
    np.random.set_state((keys[0], np.asarray(keys[1], dtype=np.uint32), *keys[2:]))
    return model, Checkpoint(iteration, path, state)


def _sb3_restore_episodes(path, model, owner):
    """The running episodes, read here without the loader under test."""
    with np.load(path / "env_state.npz") as data:
        arrays = {key: data[key] for key in data.files}
    part = {
        p: {k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith(p + "/")}
        for p in ("env", "episode", "sb3")
    }
    owner.load_state_dict(part["env"])
    model.get_env().venv.load_episode_state(part["episode"])
    model._last_obs = part["sb3"]["last_obs"]
    model._last_episode_starts = part["sb3"]["last_episode_starts"]


def _sb3_load_policy(checkpoint, precision="float32"):
    model = PPO.load(checkpoint.path / "model.zip", device="cpu")
    mean = var = None
    if (checkpoint.path / "obs_norm.npz").exists():
        with np.load(checkpoint.path / "obs_norm.npz") as data:
            mean, var = data["mean"].astype(np.float32), data["var"]
    return deterministic_policy(model, mean, var, precision=precision)


@pytest.fixture(scope="module")
def base(tiny_run, tmp_path_factory):
    """A finished tiny run (checkpoints at 2 and 4), trained uninterrupted."""
    return copy_run(tiny_run, tmp_path_factory.mktemp("base") / "run")


@pytest.fixture(scope="module")
def resumed(base, tmp_path_factory):
    """``base`` resumed from its iteration-2 checkpoint through the new loader."""
    run = copy_run(base, tmp_path_factory.mktemp("resumed") / "run", keep_up_to=2)
    train(tiny_config(), run, resume=True, progress=False)
    return run


def test_resume_is_byte_identical_to_the_ppo_load_path(base, resumed, tmp_path, monkeypatch):
    state = json.loads((base / "checkpoints" / "iter_000002" / "state.json").read_text())
    assert state["learning_rate"] != TINY.get("ppo", {}).get("learning_rate", 3e-4)  # adapted
    assert state["n_updates"] > 0
    monkeypatch.setattr(trainer, "restore_latest", _sb3_restore_latest)
    monkeypatch.setattr(eval_run, "load_policy", _sb3_load_policy)
    reference = copy_run(base, tmp_path / "sb3", keep_up_to=2)
    train(tiny_config(), reference, resume=True, progress=False)
    assert_same_tables(resumed, reference)
    metrics, evals = tables(resumed)
    assert metrics["iteration"].tolist() == [1, 2, 3, 4]
    assert {"eval/final.csv", "eval/training/iter_000004.csv"} <= set(evals)


def test_a_resumed_run_is_the_uninterrupted_run(base, resumed):
    """The episodes running at the checkpoint continue: every table but the clock's equal."""
    assert_same_tables(base, resumed)


def test_env_state_refuses_foreign_arrays(base, tmp_path):
    run = copy_run(base, tmp_path / "run", keep_up_to=2)
    path = run / "checkpoints" / "iter_000002" / "env_state.npz"
    with np.load(path) as data:
        arrays = {key: data[key] for key in data.files}
    np.savez(path, **arrays, extra=np.array(["x"]))
    with pytest.raises(CheckpointError, match="unexpected array 'extra'"):
        load_checkpoint(RunDirectory(run), 2)
    arrays["env/steps"] = arrays["env/steps"][:1]
    np.savez(path, **arrays)
    config, checkpoint = tiny_config(), load_checkpoint(RunDirectory(run), 2)
    venv, sampler, batched = training_env(config)
    before = batched.state_dict()
    with pytest.raises(CheckpointError, match=r"env_state\.npz: env state steps"):
        trainer_restore(checkpoint, venv, sampler, batched, config)
    after = batched.state_dict()
    assert all(np.array_equal(before[k], after[k]) for k in before)  # nothing changed
    venv.close()


def test_a_checkpoint_from_before_resumes_the_same(base, resumed, tmp_path):
    """No counters in state.json and no metrics copy: the rate comes from data's plain field."""
    run = copy_run(base, tmp_path / "legacy", keep_up_to=2)
    checkpoint = run / "checkpoints" / "iter_000002"
    state = json.loads((checkpoint / "state.json").read_text())
    del state["learning_rate"], state["n_updates"]
    (checkpoint / "state.json").write_text(json.dumps(state))
    (checkpoint / "metrics.csv").unlink()
    train(tiny_config(), run, resume=True, progress=False)
    assert_same_tables(resumed, run)


@pytest.mark.parametrize(
    "overrides",
    [{}, {"task.action_mode": "reference"}, {"recipe": "tracking"}],
    ids=["paper", "reference_actions", "tracking"],
)
def test_policy_spaces_are_the_envs(overrides):
    config = train_config(TINY, overrides)
    venv, _, _ = training_env(config)
    try:
        obs_space, action_space = policy_spaces(config)
        assert obs_space.shape == venv.observation_space.shape
        assert action_space.dtype == venv.action_space.dtype == np.float32
        np.testing.assert_array_equal(action_space.low, venv.action_space.low)
        np.testing.assert_array_equal(action_space.high, venv.action_space.high)
    finally:
        venv.close()


# -- damaged latest checkpoints: fall back to the newest that validates --------------------
def _truncate(path, keep=0.5):
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


DAMAGE = {
    "truncated_model_zip": lambda c: _truncate(c / "model.zip"),
    "model_zip_without_policy": lambda c: _rezip_without(c / "model.zip", "policy.pth"),
    "truncated_obs_norm": lambda c: _truncate(c / "obs_norm.npz"),
    "truncated_state_json": lambda c: _truncate(c / "state.json"),
    "state_json_a_list": lambda c: (c / "state.json").write_text("[1, 2, 3]"),
    "state_json_timesteps_a_string": lambda c: _edit_state(c, num_timesteps="128"),
    "state_json_rng_cut": lambda c: _edit_state(c, torch_rng="AAAA"),
    "damaged_metrics_copy": lambda c: (c / "metrics.csv").write_text("iteration\n1\n"),
    "stray_empty_folder": lambda c: [p.unlink() for p in c.iterdir()],
}


def _rezip_without(path, member):
    import zipfile

    with zipfile.ZipFile(path) as archive:
        members = {n: archive.read(n) for n in archive.namelist() if n != member}
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)


def _edit_state(checkpoint, **changes):
    state = json.loads((checkpoint / "state.json").read_text())
    state.update(changes)
    (checkpoint / "state.json").write_text(json.dumps(state))


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_resume_falls_back_to_the_last_valid_checkpoint(base, resumed, tmp_path, damage, capfd):
    run = copy_run(base, tmp_path / "run")
    checkpoint = run / "checkpoints" / "iter_000004"
    DAMAGE[damage](checkpoint)
    with pytest.raises(RunError) as refused:  # bench eval: the latest, or a one-line error
        load_checkpoint(RunDirectory(run))
    assert isinstance(refused.value, CheckpointError) and "iter_000004" in str(refused.value)
    assert "\n" not in str(refused.value)
    capfd.readouterr()
    train(tiny_config(), run, resume=True, progress=False)
    warnings = [line for line in capfd.readouterr().err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and "iter_000004" in warnings[0], warnings
    assert (run / "checkpoints" / ".invalid_iter_000004").is_dir()
    assert RunDirectory(run).list_checkpoints() == [2, 4]  # iteration 4 written anew
    assert_same_tables(resumed, run)


def test_bench_eval_refuses_a_damaged_latest_checkpoint_in_one_line(base, tmp_path, capsys):
    run = copy_run(base, tmp_path / "run")
    _truncate(run / "checkpoints" / "iter_000004" / "model.zip")
    assert main(["eval", str(run)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("bench: error:") and "\n" not in err and "model.zip" in err
    assert main(["eval", str(run), "--checkpoint", "2"]) == 0


def test_no_valid_checkpoint_left_starts_over(base, tmp_path, capfd):
    run = copy_run(base, tmp_path / "run")
    for iteration in (2, 4):
        _truncate(run / "checkpoints" / f"iter_{iteration:06d}" / "model.zip")
    result = train(tiny_config(), run, resume=True, progress=False, final_evaluation=False)
    warnings = [line for line in capfd.readouterr().err.splitlines() if "warning" in line]
    assert len(warnings) == 2
    assert result.metrics["iteration"].tolist() == [1, 2, 3, 4]
    assert RunDirectory(run).list_checkpoints() == [2, 4]


# -- damaged metrics.csv: rebuilt from the checkpoint's rows --------------------------------
def _drop_row(path, iteration):
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(line for line in lines if not line.startswith(f"{iteration},")))


def _garble_row(path, iteration):
    lines = path.read_text().splitlines(keepends=True)
    lines[iteration] = "1,not,a,row\n"
    path.write_text("".join(lines))


METRICS_DAMAGE = {
    "deleted": lambda p: p.unlink(),
    "emptied": lambda p: p.write_text(""),
    "row_2_missing": lambda p: _drop_row(p, 2),
    "row_1_malformed": lambda p: _garble_row(p, 1),
    "header_damaged": lambda p: p.write_text("iter" + p.read_text()[9:]),
}


@pytest.mark.parametrize("damage", sorted(METRICS_DAMAGE))
def test_damaged_metrics_are_rebuilt_from_the_checkpoint(base, resumed, tmp_path, damage, capfd):
    run = copy_run(base, tmp_path / "run", keep_up_to=2)
    METRICS_DAMAGE[damage](run / "metrics.csv")
    capfd.readouterr()
    train(tiny_config(), run, resume=True, progress=False)
    warnings = [line for line in capfd.readouterr().err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and "rebuilt from the checkpoint" in warnings[0], warnings
    assert_same_tables(resumed, run)
    head = (base / "metrics.csv").read_text().splitlines()[:3]
    assert (run / "metrics.csv").read_text().splitlines()[:3] == head  # rows 1, 2 verbatim


@pytest.mark.parametrize("damage", ["deleted", "row_2_missing", "row_1_malformed"])
def test_damaged_metrics_without_a_saved_copy_are_refused(base, tmp_path, damage):
    run = copy_run(base, tmp_path / "run", keep_up_to=2)
    (run / "checkpoints" / "iter_000002" / "metrics.csv").unlink()  # a checkpoint from before
    METRICS_DAMAGE[damage](run / "metrics.csv")
    with pytest.raises(RunError, match=r"not rows 1\.\.2") as refused:
        train(tiny_config(), run, resume=True, progress=False)
    assert "\n" not in str(refused.value)


def test_bench_eval_of_a_checkpoint_gives_the_training_evaluation(base):
    """The final evaluation loads the last checkpoint; training evaluated the same policy at
    that iteration: the per-clip tables agree to the last digit."""
    training = (base / "eval" / "training" / "iter_000004.csv").read_text()
    assert (base / "eval" / "final.csv").read_text() == training


# Two PyBullet worker processes train the same envs (tests/envs/backends/test_pybullet_backend.py
# checks their rollouts equal one process's): that resume runs nightly.
@pytest.mark.parametrize(
    "threads", [1, pytest.param(2, marks=pytest.mark.slow)], ids=["in_process", "two_workers"]
)
def test_a_resumed_pybullet_run_is_the_uninterrupted_run(threads, tmp_path):
    """PyBullet's world file (contact warm starts included) is in the checkpoint too."""
    pytest.importorskip("pybullet")
    config = train_config({**TINY, "backend": "pybullet"}, {"task.sim.num_threads": threads})
    base = tmp_path / "base"
    train(config, base, progress=False)
    with np.load(base / "checkpoints" / "iter_000002" / "env_state.npz") as data:
        assert data["env/physics"].dtype == np.uint8
    run = copy_run(base, tmp_path / "resumed", keep_up_to=2)
    train(config, run, resume=True, progress=False)
    assert_same_tables(base, run)
