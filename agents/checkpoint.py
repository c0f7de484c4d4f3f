"""Checkpoints: everything needed to continue a run as if it had never stopped.

``model.zip`` is SB3's save (policy, value net, optimizer state, timestep counter);
``obs_norm.npz`` the observation statistics; ``state.json`` the iteration, the sampler's
sets and history, and the RNG states (env, torch, numpy's global) as plain JSON.
"""

from __future__ import annotations

import base64
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from quadmimic.agents.ppo import deterministic_policy
from quadmimic.agents.run_dir import RunDirectory, RunError
from quadmimic.assets.storage import write_atomic


@dataclass
class Checkpoint:
    iteration: int
    path: Path
    state: dict[str, Any]


def save_checkpoint(
    run: RunDirectory,
    iteration: int,
    model: PPO,
    normalizer: VecNormalize | None,
    sampler: Any,
    env_rng: np.random.Generator,
    env: Any = None,
) -> Path:
    tmp = run.begin_checkpoint(iteration)
    model.save(tmp / "model.zip")
    if normalizer is not None:
        rms = normalizer.obs_rms
        buffer = io.BytesIO()
        np.savez(buffer, mean=rms.mean, var=rms.var, count=np.asarray(rms.count))
        write_atomic(tmp / "obs_norm.npz", buffer.getvalue())
    state = {
        "iteration": iteration,
        "num_timesteps": int(model.num_timesteps),
        "sampler": sampler.state_dict(),
        "env_rng": env_rng.bit_generator.state,
        "torch_rng": base64.b64encode(torch.get_rng_state().numpy().tobytes()).decode(),
        "numpy_global_rng": _jsonable(np.random.get_state()),
    }
    start_sampler = getattr(env, "start_sampler", None)
    if start_sampler is not None and start_sampler.adaptive:
        state["start_sampler"] = start_sampler.state_dict()
    write_atomic(tmp / "state.json", json.dumps(state))
    return run.commit_checkpoint(tmp, iteration)


def load_checkpoint(run: RunDirectory, iteration: int | None = None) -> Checkpoint:
    iteration = run.latest_checkpoint() if iteration is None else iteration
    if iteration is None:
        raise RunError(f"{run.path} has no checkpoint yet")
    path = run.checkpoint_dir(iteration)
    if not (path / "state.json").exists():
        raise RunError(f"no checkpoint at iteration {iteration} in {run.path}")
    return Checkpoint(iteration, path, json.loads((path / "state.json").read_text()))


def restore_training(checkpoint: Checkpoint, venv: VecEnv, sampler: Any, env_rng_owner: Any) -> PPO:
    """The PPO model with its optimizer, plus sampler, normaliser and RNG states, in place."""
    model = PPO.load(checkpoint.path / "model.zip", env=venv, device="cpu")
    if isinstance(venv, VecNormalize):
        mean, var, count = _obs_stats(checkpoint.path)
        venv.obs_rms.mean, venv.obs_rms.var, venv.obs_rms.count = mean, var, float(count)
    state = checkpoint.state
    sampler.load_state_dict(state["sampler"])
    if "start_sampler" in state:
        env_rng_owner.start_sampler.load_state_dict(state["start_sampler"])
    env_rng_owner.rng = np.random.default_rng()
    env_rng_owner.rng.bit_generator.state = state["env_rng"]
    torch_state = np.frombuffer(base64.b64decode(state["torch_rng"]), dtype=np.uint8)
    torch.set_rng_state(torch.from_numpy(torch_state.copy()))
    np.random.set_state(_from_jsonable(state["numpy_global_rng"]))
    return model


def load_policy(checkpoint: Checkpoint):
    """The deterministic policy of a checkpoint: obs (N, D) → actions (N, 12)."""
    model = PPO.load(checkpoint.path / "model.zip", device="cpu")
    mean = var = None
    if (checkpoint.path / "obs_norm.npz").exists():
        mean, var, _ = _obs_stats(checkpoint.path)
    return deterministic_policy(model, mean, var)


def _obs_stats(path: Path):
    with np.load(path / "obs_norm.npz") as data:
        return data["mean"], data["var"], data["count"]


def _jsonable(state: tuple) -> list:
    name, keys, pos, has_gauss, cached = state
    return [name, keys.tolist(), int(pos), int(has_gauss), float(cached)]


def _from_jsonable(state: list) -> tuple:
    name, keys, pos, has_gauss, cached = state
    return (name, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached)
