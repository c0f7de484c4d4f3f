"""The exported ONNX policy: same actions as the torch policy, its spec, and ``bench eval
--policy`` on the exported file giving the checkpoint's evaluation."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from quadmimic.agents.checkpoint import load_checkpoint, load_policy
from quadmimic.agents.eval_run import evaluate_run
from quadmimic.agents.onnx_export import ONNX_ACTIVATIONS, PolicyWeights, build_graph, export_run
from quadmimic.agents.onnx_policy import OnnxPolicy, evaluate_exported
from quadmimic.agents.policy_spec import load_spec
from quadmimic.agents.run_dir import RunDirectory, RunError
from quadmimic.envs.batched_env import BatchedImitationEnv
from quadmimic.envs.motion_library import MotionLibrary
from tests.agents.checkpoint_helpers import copy_run
from tests.conftest import BACKENDS

pytest.importorskip("onnxruntime")


@pytest.fixture(scope="module")
def exported(tiny_run, tmp_path_factory) -> tuple[RunDirectory, Path]:
    root = tmp_path_factory.mktemp("export")
    run = RunDirectory(copy_run(tiny_run, root / "run"))
    result = export_run(run, root / "exported")
    return run, result.policy


def recorded_observations(run: RunDirectory, steps: int = 30) -> np.ndarray:
    """Observations the policy meets: its own rollout on the training clips."""
    config = run.load_config()
    policy = load_policy(load_checkpoint(run))
    env = BatchedImitationEnv(
        config.task, MotionLibrary.from_clip_set(config.clips), num_envs=8, seed=3
    )
    try:
        obs, seen = env.reset(), []
        for _ in range(steps):
            seen.append(obs)
            obs = env.step(policy(obs)).obs
    finally:
        env.close()
    return np.concatenate(seen)


def test_onnx_actions_match_the_torch_policy(exported):
    run, policy_path = exported
    obs = recorded_observations(run)
    # Far-out inputs too: the normalisation's clip at ±10 and the action bounds must fold in.
    obs = np.concatenate([obs, obs[:16] * 50.0, -obs[:16] * 50.0]).astype(np.float32)
    torch_actions = load_policy(load_checkpoint(run))(obs)
    onnx_actions = OnnxPolicy(policy_path)(obs)
    assert onnx_actions.shape == torch_actions.shape == (len(obs), 12)
    assert np.max(np.abs(onnx_actions - torch_actions)) <= 1e-5
    config = run.load_config()
    spec = load_spec(policy_path).spec
    low, high = np.array(spec["action"]["low"]), np.array(spec["action"]["high"])
    assert np.all(onnx_actions >= low - 1e-6) and np.all(onnx_actions <= high + 1e-6)
    # The scaled inputs drive some joints onto a bound: the clip is exercised, not vacuous.
    assert (
        np.isclose(onnx_actions, low, atol=1e-6).any()
        or np.isclose(onnx_actions, high, atol=1e-6).any()
    )
    assert spec["run"]["config_hash"] and spec["run"]["recipe"] == config.recipe


def test_the_spec_names_every_slice_and_what_the_robot_does(exported):
    run, policy_path = exported
    config = run.load_config()
    spec = json.loads(policy_path.with_name("policy.json").read_text())
    slices = spec["observation"]["slices"]
    # The slices tile the observation exactly.
    covered = sorted((a, b) for a, b in slices.values())
    assert covered[0][0] == 0 and covered[-1][1] == spec["observation"]["size"]
    assert all(b == c for (_, b), (c, _) in itertools.pairwise(covered))
    assert spec["action"]["moving_average_window"] == config.task.action_filter_window
    assert spec["control"]["rate_hz"] == pytest.approx(1 / config.task.sim.control_dt)
    assert len(spec["joints"]["order"]) == 12 and len(spec["joints"]["effort_limits_nm"]) == 12
    assert spec["joints"]["kp"] == config.task.sim.kp
    assert spec["onnx"]["opset"] == 17
    assert load_spec(policy_path).config == config


ERROR_COLUMNS = [
    "com_error_mean",
    "com_error_max",
    "orientation_error_mean",
    "feet_error_mean",
    "reward_mean",
]


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_exported_file_reproduces_the_checkpoint_evaluation(exported, backend):
    run, policy_path = exported
    from_checkpoint = evaluate_run(run, backend=backend, tag=f"torch-{backend}").per_clip
    _, from_onnx = evaluate_exported(policy_path, backend=backend, tag=f"onnx-{backend}")
    assert (policy_path.parent / "eval" / f"onnx-{backend}.csv").exists()
    pd.testing.assert_frame_equal(
        from_onnx.per_clip.drop(columns=ERROR_COLUMNS),
        from_checkpoint.drop(columns=ERROR_COLUMNS),
        check_exact=True,
    )
    # The matrix products round differently in the last bit; the rollouts carry that
    # into the ninth decimal of the errors, not further.
    pd.testing.assert_frame_equal(from_onnx.per_clip, from_checkpoint, rtol=1e-6, atol=1e-7)


@pytest.fixture(scope="module")
def exported64(exported, tmp_path_factory) -> Path:
    run, _ = exported
    return export_run(run, tmp_path_factory.mktemp("export64"), precision="float64").policy


def test_float64_actions_are_the_checkpoints_bit_for_bit(exported, exported64):
    run, _ = exported
    obs = recorded_observations(run)
    obs = np.concatenate([obs, obs[:16] * 50.0]).astype(np.float32)
    torch64 = load_policy(load_checkpoint(run), precision="float64")(obs)
    np.testing.assert_array_equal(OnnxPolicy(exported64)(obs), torch64)
    # Not the float32 policy's actions under another name: the two precisions do differ.
    assert not np.array_equal(torch64, load_policy(load_checkpoint(run))(obs))
    assert load_spec(exported64).precision == "float64"


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_float64_export_reproduces_the_checkpoint_evaluation_exactly(
    exported, exported64, backend
):
    run, _ = exported
    torch64 = evaluate_run(run, backend=backend, precision="float64")
    _, onnx64 = evaluate_exported(exported64, backend=backend)
    assert torch64.tag.endswith("-f64") and "-onnx-" in onnx64.tag
    pd.testing.assert_frame_equal(onnx64.per_clip, torch64.per_clip, check_exact=True)
    pd.testing.assert_frame_equal(onnx64.by_type, torch64.by_type, check_exact=True)


@pytest.mark.parametrize("activation", sorted(ONNX_ACTIVATIONS))
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_every_activation_exports_in_either_precision(activation, precision):
    import torch

    from quadmimic.agents.ppo import ACTIVATIONS

    rng = np.random.default_rng(5)
    sizes = [7, 16, 16, 12]
    layers = tuple(
        (rng.normal(0, 0.7, (b, a)).astype(np.float32), rng.normal(0, 0.3, b).astype(np.float32))
        for a, b in itertools.pairwise(sizes)
    )
    bound = np.full(12, 1.5, dtype=np.float32)
    weights = PolicyWeights(layers, activation, -bound, bound)
    graph = build_graph(weights, sizes[0], precision).SerializeToString()
    obs = rng.normal(0, 2.0, (64, sizes[0])).astype(np.float32)
    import onnxruntime as ort

    (onnx_actions,) = ort.InferenceSession(graph, providers=["CPUExecutionProvider"]).run(
        None, {"obs": obs}
    )
    dtype = torch.float64 if precision == "float64" else torch.float32
    x = torch.as_tensor(obs, dtype=dtype)
    with torch.no_grad():
        for i, (w, b) in enumerate(layers):
            x = x @ torch.as_tensor(w, dtype=dtype).T + torch.as_tensor(b, dtype=dtype)
            if i < len(layers) - 1:
                x = ACTIVATIONS[activation]()(x)
    expected = np.clip(x.numpy().astype(np.float32), -bound, bound)
    assert onnx_actions.dtype == np.float32
    if precision == "float64":
        np.testing.assert_array_equal(onnx_actions, expected)
    else:
        np.testing.assert_allclose(onnx_actions, expected, rtol=0, atol=1e-5)
    assert np.any(np.abs(expected) == bound)  # the bounds are exercised


def test_bench_eval_of_the_policy_imports_neither_torch_nor_sb3(exported):
    _, policy_path = exported
    code = (
        "import sys\n"
        "from quadmimic.benchmark.cli import main\n"
        f"rc = main(['eval', '--policy', {str(policy_path)!r}, '--json'])\n"
        "assert rc == 0, rc\n"
        "loaded = [m for m in ('torch', 'stable_baselines3') if m in sys.modules]\n"
        "assert not loaded, loaded\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    rows = json.loads(done.stdout.strip().splitlines()[-1])
    assert rows and {"motion_type", "survived"} <= rows[0].keys()


def test_a_tampered_policy_or_spec_is_refused(exported, tmp_path):
    _, policy_path = exported
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "policy.onnx").write_bytes(policy_path.read_bytes()[:-7] + b"\x00" * 7)
    (copy / "policy.json").write_bytes(policy_path.with_name("policy.json").read_bytes())
    with pytest.raises(RunError, match="SHA-256"):
        load_spec(copy / "policy.onnx")
    (copy / "policy.onnx").write_bytes(policy_path.read_bytes())
    spec = json.loads((copy / "policy.json").read_text())
    spec["train_config"]["ppo"]["no_such_key"] = 1
    (copy / "policy.json").write_text(json.dumps(spec))
    with pytest.raises(RunError, match="train_config"):
        load_spec(copy / "policy.onnx")
    (copy / "policy.json").write_text("{not json")
    with pytest.raises(RunError, match="not JSON"):
        load_spec(copy / "policy.onnx")
    (copy / "policy.json").unlink()
    with pytest.raises(RunError, match="missing"):
        load_spec(copy / "policy.onnx")


def test_bench_export_and_its_errors(exported, tmp_path, capsys):
    from quadmimic.benchmark.cli import main

    run, policy_path = exported
    assert main(["export", str(run.path), "-o", str(tmp_path / "again"), "--json"]) == 0
    written = json.loads(capsys.readouterr().out)
    # The same checkpoint exports to the same bytes: the file is a function of the weights.
    assert Path(written["policy"]).read_bytes() == policy_path.read_bytes()
    assert main(["eval", str(run.path), "--policy", str(policy_path)]) == 2
    assert "one of them" in capsys.readouterr().err
    assert main(["eval", "--policy", str(tmp_path / "nothing.onnx")]) == 2
    assert "no such policy file" in capsys.readouterr().err
    assert main(["eval", "--policy", str(policy_path), "--precision", "float64"]) == 2
    assert "precision it was exported with" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["export", str(run.path), "-o", str(tmp_path / "x"), "--precision", "float16"])
