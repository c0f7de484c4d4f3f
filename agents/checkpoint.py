"""Checkpoints: everything needed to continue a run as if it had never stopped.

``model.zip`` is SB3's save (policy, value net, optimizer state, timestep counter);
``obs_norm.npz`` the observation statistics; ``state.json`` the iteration, the counters, the
sampler's sets and history, and the RNG states (env, torch, numpy's global) as plain JSON;
``metrics.csv`` the metric rows up to the checkpoint (a damaged table is rebuilt from it);
``env_state.npz`` the running episodes (clip, time, step and action history of every env, the
simulator state, the episode sums, SB3's last observation), so a resumed run continues the
very episodes the killed one was in: its tables are those of a run never stopped.

Loading runs no code from any of these files. SB3's ``PPO.load`` is not used: it unpickles
every ``":serialized:"`` item of the zip's ``data``. Instead the model is rebuilt from the run's
config (:func:`build_ppo`), its tensors come from the zip's ``policy.pth`` and
``policy.optimizer.pth`` through ``torch.load(weights_only=True)``, and the counters from
``state.json`` (for older checkpoints: plain JSON items of ``data``, read with ``json.loads``).
The items SB3 always writes serialised (spaces, classes, schedules, buffers) are never decoded;
a serialised item under any other name, an unexpected zip member, or a file that fails its
checks is refused with a :class:`CheckpointError` naming the file.
"""

from __future__ import annotations

import base64
import binascii
import copy
import csv
import io
import json
import math
import pickle
import re
import sys
import types
import warnings
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from quadmimic.agents.config import TrainConfig
from quadmimic.agents.ppo import (
    build_ppo,
    deterministic_policy,
    normalizer_of,
    policy_kwargs,
    set_obs_rms,
)
from quadmimic.agents.run_dir import RunDirectory, RunError
from quadmimic.agents.vec_env import ImitationVecEnv
from quadmimic.assets.storage import naming, write_atomic

# The members of SB3's model.zip: those read, and those never read (SB3 writes them too).
MODEL_READ = ("data", "policy.pth", "policy.optimizer.pth")
MODEL_UNREAD = ("pytorch_variables.pth", "_stable_baselines3_version", "system_info.txt")
# ``data`` items SB3's save writes as cloudpickle blobs for a PPO of this project. They are
# tolerated and never decoded: the model is rebuilt from the config instead.
SB3_SERIALIZED = frozenset(
    {
        "policy_class",
        "policy_kwargs",
        "learning_rate",
        "lr_schedule",
        "clip_range",
        "clip_range_vf",
        "observation_space",
        "action_space",
        "rollout_buffer_class",
        "rollout_buffer_kwargs",
        "action_noise",
        "_last_obs",
        "_last_episode_starts",
        "_last_original_obs",
        "ep_info_buffer",
        "ep_success_buffer",
    }
)
MAX_MEMBER_BYTES = 1 << 30  # per zip member, uncompressed: far above any policy of ours


class CheckpointError(RunError):
    """A checkpoint is incomplete, damaged, or carries content that is never loaded."""

    def __init__(self, message: str):
        text = " ".join(str(message).split())  # one line, whatever the cause said
        super().__init__(text if len(text) <= 400 else text[:397] + "...")


@dataclass
class Checkpoint:
    iteration: int
    path: Path
    state: dict[str, Any]
    config: TrainConfig | None = None
    data: dict[str, Any] | None = None  # the plain JSON items of model.zip's data
    policy: dict[str, torch.Tensor] | None = None
    optimizer: dict[str, Any] | None = None
    obs_norm: tuple[np.ndarray, np.ndarray, float] | None = None
    metrics: str | None = None  # metrics.csv as it was at the checkpoint (None: older ones)
    env_state: dict[str, np.ndarray] | None = None  # env_state.npz (None: older ones)


def save_checkpoint(
    run: RunDirectory,
    iteration: int,
    model: PPO,
    normalizer: VecNormalize | None,
    sampler: Any,
    env_rng: np.random.Generator,
    env: Any = None,
    metrics: str | None = None,
) -> Path:
    tmp = run.begin_checkpoint(iteration)
    with naming(tmp / "model.zip"):  # SB3's zip write on a full disk names no file
        model.save(tmp / "model.zip")
    if normalizer is not None:
        rms = normalizer.obs_rms
        buffer = io.BytesIO()
        np.savez(buffer, mean=rms.mean, var=rms.var, count=np.asarray(rms.count))
        write_atomic(tmp / "obs_norm.npz", buffer.getvalue())
    state = {
        "iteration": iteration,
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(model._n_updates),
        "sampler": sampler.state_dict(),
        "env_rng": env_rng.bit_generator.state,
        "torch_rng": base64.b64encode(torch.get_rng_state().numpy().tobytes()).decode(),
        **_device_rng(model),
        "numpy_global_rng": _jsonable(np.random.get_state()),
    }
    schedule = _adaptive_rate(model)
    if schedule is not None:
        state["learning_rate"] = float(schedule.rate)
    start_sampler = getattr(env, "start_sampler", None)
    if start_sampler is not None and start_sampler.adaptive:
        state["start_sampler"] = start_sampler.state_dict()
    write_atomic(tmp / "state.json", json.dumps(state))
    if metrics is not None:
        write_atomic(tmp / "metrics.csv", metrics)
    arrays = _env_arrays(model, env)
    if arrays:
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)  # PyBullet world files shrink ~9x
        write_atomic(tmp / "env_state.npz", buffer.getvalue())
    return run.commit_checkpoint(tmp, iteration)


def _imitation_env(model: PPO) -> ImitationVecEnv | None:
    venv = model.get_env()
    while not isinstance(venv, ImitationVecEnv) and hasattr(venv, "venv"):
        venv = venv.venv
    return venv if isinstance(venv, ImitationVecEnv) else None


def _env_arrays(model: PPO, env: Any) -> dict[str, np.ndarray]:
    """The running episodes, namespaced: ``env/`` the batched env, ``episode/`` the episode
    sums of the SB3 view, ``sb3/`` the observation the next rollout starts from."""
    if env is None or not hasattr(env, "state_dict"):
        return {}
    arrays = {f"env/{key}": value for key, value in env.state_dict().items()}
    vec = _imitation_env(model)
    if vec is not None:
        arrays.update({f"episode/{key}": value for key, value in vec.episode_state().items()})
    last_obs = model._last_obs
    if isinstance(last_obs, torch.Tensor):  # the device learner's, on its device
        last_obs = last_obs.cpu().numpy()
    if isinstance(last_obs, np.ndarray):
        starts = model._last_episode_starts
        if isinstance(starts, torch.Tensor):
            starts = starts.cpu().numpy()
        arrays["sb3/last_obs"] = last_obs
        arrays["sb3/last_episode_starts"] = np.asarray(starts, dtype=bool)
    return arrays


def load_checkpoint(run: RunDirectory, iteration: int | None = None) -> Checkpoint:
    """A checkpoint (default: the latest), every file read and checked; nothing unpickled."""
    if iteration is None:
        iteration = run.latest_checkpoint()
        if iteration is None:
            raise RunError(f"{run.path} has no checkpoint yet")
    path = run.checkpoint_dir(iteration)
    if not path.is_dir():
        raise RunError(f"no checkpoint at iteration {iteration} in {run.path}")
    if not (path / "state.json").is_file() or not (path / "model.zip").is_file():
        raise CheckpointError(f"{path} is incomplete (no state.json or model.zip)")
    config = run.load_config()
    state = _read_state(path / "state.json", iteration, config)
    data, tensors, optimizer = _read_model(path / "model.zip")
    _check_policy_kwargs(config, data, path / "model.zip")
    _policy_from(config, tensors, optimizer, path / "model.zip")  # shapes match the config
    obs_norm = None
    if config.ppo.normalize_observations:
        obs_norm = _read_obs_norm(path / "obs_norm.npz", policy_spaces(config)[0].shape[0])
    metrics = None
    if (path / "metrics.csv").exists():
        metrics = _read_metrics(path / "metrics.csv", iteration)
    env_state = None
    if (path / "env_state.npz").exists():
        env_state = _read_env_state(path / "env_state.npz", config)
    return Checkpoint(
        iteration, path, state, config, data, tensors, optimizer, obs_norm, metrics, env_state
    )


def restore_latest(
    run: RunDirectory, config: TrainConfig, venv: VecEnv, sampler: Any, env_rng_owner: Any
) -> tuple[PPO, Checkpoint] | None:
    """Restore the newest checkpoint that validates; ones that do not are set aside.

    A checkpoint truncated by a full disk, a stray empty ``iter_*`` folder or a tampered file
    must not block a resume: each is renamed ``.invalid_iter_*`` (kept for inspection) with a
    one-line warning, and the next older one is tried. None when no checkpoint is left.
    """
    for iteration in reversed(run.list_checkpoints()):
        try:
            checkpoint = load_checkpoint(run, iteration)
            return restore_training(checkpoint, venv, sampler, env_rng_owner, config), checkpoint
        except CheckpointError as exc:
            aside = run.set_aside_checkpoint(iteration)
            print(
                f"warning: {exc}; moved to {aside.name}, resuming from an earlier checkpoint",
                file=sys.stderr,
                flush=True,
            )
    return None


def restore_training(
    checkpoint: Checkpoint,
    venv: VecEnv,
    sampler: Any,
    env_rng_owner: Any,
    config: TrainConfig | None = None,
) -> PPO:
    """The PPO model with its optimizer, plus sampler, normaliser and RNG states, in place."""
    checkpoint = _loaded(checkpoint)
    config = config or checkpoint.config
    state = checkpoint.state
    # Everything that can still fail is checked before anything is changed.
    trial = copy.deepcopy(sampler)
    try:
        trial.load_state_dict(state["sampler"])
        _check_sampler(trial)
        if "start_sampler" in state:
            copy.deepcopy(env_rng_owner.start_sampler).load_state_dict(state["start_sampler"])
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise CheckpointError(f"{checkpoint.path / 'state.json'}: sampler state: {exc}") from None
    if normalizer_of(venv) is not None and checkpoint.obs_norm is None:
        raise CheckpointError(f"{checkpoint.path} has no obs_norm.npz; this run normalises")
    episodes = _split(checkpoint.env_state)
    if episodes is not None:
        # Validates before it changes anything; the env is rebuilt on any later failure.
        try:
            env_rng_owner.load_state_dict(episodes["env"])
        except ValueError as exc:
            raise CheckpointError(f"{checkpoint.path / 'env_state.npz'}: {exc}") from None

    model = build_ppo(config, venv)
    try:
        model.set_parameters(
            {"policy": checkpoint.policy, "policy.optimizer": checkpoint.optimizer},
            exact_match=True,
        )
    except (RuntimeError, ValueError, KeyError) as exc:
        raise CheckpointError(f"{checkpoint.path / 'model.zip'}: {exc}") from None
    model.num_timesteps = state["num_timesteps"]
    model._n_updates = _counter(checkpoint, "n_updates", "_n_updates")
    model._episode_num = _counter(checkpoint, None, "_episode_num")
    schedule = _adaptive_rate(model)
    if schedule is not None:
        schedule.rate = _saved_rate(checkpoint)
    if normalizer_of(venv) is not None:  # shapes checked against the config on loading
        set_obs_rms(normalizer_of(venv), *checkpoint.obs_norm)
    if episodes is not None:
        vec = _imitation_env(model)
        if vec is not None and episodes["episode"]:
            try:
                vec.load_episode_state(episodes["episode"])
            except ValueError as exc:
                raise CheckpointError(f"{checkpoint.path / 'env_state.npz'}: {exc}") from None
        if episodes["sb3"]:
            # SB3 resets the envs at the start of learn() unless it has a last observation.
            model._last_obs = episodes["sb3"]["last_obs"]
            model._last_episode_starts = episodes["sb3"]["last_episode_starts"]
    sampler.load_state_dict(state["sampler"])
    if "start_sampler" in state:
        env_rng_owner.start_sampler.load_state_dict(state["start_sampler"])
    env_rng_owner.rng = np.random.default_rng()
    env_rng_owner.rng.bit_generator.state = state["env_rng"]
    torch.set_rng_state(_torch_rng(state["torch_rng"]))
    if "torch_cuda_rng" in state and model.device.type == "cuda":
        raw = base64.b64decode(state["torch_cuda_rng"])  # checked by _read_state
        generator = torch.from_numpy(np.frombuffer(raw, np.uint8).copy())
        torch.cuda.set_rng_state(generator, model.device)
    np.random.set_state(_from_jsonable(state["numpy_global_rng"]))
    return model


def load_policy(checkpoint: Checkpoint, precision: str = "float32"):
    """The deterministic policy of a checkpoint: obs (N, D) → actions (N, 12), computed in
    ``precision`` (:func:`quadmimic.agents.ppo.deterministic_policy`)."""
    checkpoint = _loaded(checkpoint)
    policy = _policy_from(
        checkpoint.config, checkpoint.policy, checkpoint.optimizer, checkpoint.path / "model.zip"
    )
    mean = var = None
    if checkpoint.obs_norm is not None:
        mean, var, _ = checkpoint.obs_norm
        # float32 as the evaluations during training take it: a clip near a threshold flips
        # on rounding, and `bench eval` of a checkpoint must give that training's numbers.
        mean = mean.astype(np.float32)
    elif checkpoint.config.ppo.normalize_observations:
        # The policy was trained on normalised observations: raw ones give it other inputs
        # and a wrong evaluation with exit status 0.
        raise CheckpointError(
            f"{checkpoint.path / 'obs_norm.npz'} is missing; this run normalises its "
            "observations (ppo.normalize_observations), so its policy cannot be evaluated "
            "without them"
        )
    model = types.SimpleNamespace(policy=policy, action_space=policy.action_space)
    return deterministic_policy(model, mean, var, precision=precision)


# -- reading -------------------------------------------------------------------------------
def _loaded(checkpoint: Checkpoint) -> Checkpoint:
    if checkpoint.policy is not None and checkpoint.config is not None:
        return checkpoint
    return load_checkpoint(RunDirectory(checkpoint.path.parents[1]), checkpoint.iteration)


def _read_model(path: Path) -> tuple[dict[str, Any], dict[str, torch.Tensor], dict[str, Any]]:
    try:
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
            names = [info.filename for info in infos]
            unexpected = sorted(set(names) - set(MODEL_READ) - set(MODEL_UNREAD))
            if unexpected:
                raise CheckpointError(f"{path}: unexpected member(s) {unexpected}")
            if len(names) != len(set(names)):
                raise CheckpointError(f"{path}: a member appears twice")
            missing = [name for name in MODEL_READ if name not in names]
            if missing:
                raise CheckpointError(f"{path}: member(s) {missing} missing")
            for info in infos:
                if info.file_size > MAX_MEMBER_BYTES:
                    raise CheckpointError(f"{path}: member {info.filename} is too large")
            data = _plain_data(path, archive.read("data"))
            policy = _tensors(path, "policy.pth", archive.read("policy.pth"))
            optimizer = _tensors(path, "policy.optimizer.pth", archive.read("policy.optimizer.pth"))
    except (zipfile.BadZipFile, zlib.error, OSError, EOFError, NotImplementedError) as exc:
        raise CheckpointError(f"{path} is not a readable zip: {exc}") from None
    if not isinstance(policy, dict) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in policy.items()
    ):
        raise CheckpointError(f"{path}: policy.pth is not a state dict of tensors")
    for name, tensor in policy.items():
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            raise CheckpointError(f"{path}: policy.pth: {name} is not finite")
    if not isinstance(optimizer, dict) or set(optimizer) != {"state", "param_groups"}:
        raise CheckpointError(f"{path}: policy.optimizer.pth is not an optimizer state dict")
    return data, policy, optimizer


def _plain_data(path: Path, raw: bytes) -> dict[str, Any]:
    """``data``'s items as JSON; of a serialised item only its plain (readable) fields."""
    try:
        data = json.loads(raw)
    except (ValueError, RecursionError) as exc:
        raise CheckpointError(f"{path}: data is not JSON: {exc}") from None
    if not isinstance(data, dict):
        raise CheckpointError(f"{path}: data is not a JSON object")
    plain = {}
    for key, item in data.items():
        if isinstance(item, dict) and ":serialized:" in item:
            if key not in SB3_SERIALIZED:
                raise CheckpointError(
                    f"{path}: data item {key!r} is a serialised object, which SB3 never "
                    "writes there; refusing the checkpoint"
                )
            item = {k: v for k, v in item.items() if k != ":serialized:"}
        plain[key] = item
    return plain


def _check_policy_kwargs(config: TrainConfig, data: dict[str, Any], path: Path) -> None:
    """The network the zip says it holds (SB3's plain fields beside its serialised
    ``policy_kwargs``) is the config's: a config.json edited after training is caught."""
    saved = data.get("policy_kwargs")
    if not isinstance(saved, dict):
        return
    expected = policy_kwargs(config.ppo)
    checks = {
        "net_arch": expected["net_arch"],
        "log_std_init": expected["log_std_init"],
        "activation_fn": str(expected["activation_fn"]),
    }
    for key, value in checks.items():
        if key in saved and saved[key] != value:
            raise CheckpointError(
                f"{path} was saved with {key} {saved[key]!r}; the run's config says {value!r}"
            )


def _tensors(path: Path, member: str, raw: bytes) -> Any:
    try:
        with warnings.catch_warnings():  # torch's notes on odd pickles: the error says it all
            warnings.simplefilter("ignore")
            return torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:  # torch's weights-only unpickler said no
        found = re.search(r"WeightsUnpickler error:\s*(.*?)(?: was not an allowed|\n|$)", str(exc))
        detail = found.group(1).strip() if found and found.group(1).strip() else "refused"
        raise CheckpointError(
            f"{path}: {member} holds more than tensors ({detail}); refusing the checkpoint"
        ) from None
    except Exception as exc:  # whatever the bytes are, they must only be refused
        raise CheckpointError(
            f"{path}: {member} is not a readable tensor file ({type(exc).__name__}: {exc})"
        ) from None


def _policy_from(
    config: TrainConfig, tensors: dict[str, torch.Tensor], optimizer: dict, path: Path
) -> ActorCriticPolicy:
    """The actor-critic of ``config`` with the checkpoint's tensors (strict: every name and
    shape must match), built as PPO builds it but without an env."""
    obs_space, action_space = policy_spaces(config)
    rate = config.ppo.learning_rate
    with torch.random.fork_rng(devices=[]):  # the init draws must not move the global RNG
        policy = ActorCriticPolicy(
            obs_space, action_space, lambda _: rate, **policy_kwargs(config.ppo)
        )
    try:
        policy.load_state_dict(tensors, strict=True)
        policy.optimizer.load_state_dict(optimizer)
    except (RuntimeError, ValueError, KeyError, TypeError, IndexError) as exc:
        raise CheckpointError(f"{path}: does not fit this run's network: {exc}") from None
    for group in policy.optimizer.param_groups:
        for param in group["params"]:
            for value in policy.optimizer.state.get(param, {}).values():
                if isinstance(value, torch.Tensor) and value.ndim and value.shape != param.shape:
                    raise CheckpointError(f"{path}: optimizer state does not fit the network")
    return policy


def policy_spaces(config: TrainConfig) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """The observation and action spaces :class:`ImitationVecEnv` gives a run's policy, from
    the config alone (as BatchedImitationEnv defines them; a test compares the two)."""
    from quadmimic.assets.robot.a1 import JOINT_LOWER, JOINT_UPPER, NOMINAL_POSE
    from quadmimic.envs.observation import ObservationLayout

    task = config.task
    size = ObservationLayout(task.reference_offsets).size
    if task.action_mode == "nominal":
        low, high = JOINT_LOWER - NOMINAL_POSE, JOINT_UPPER - NOMINAL_POSE
    else:
        width = JOINT_UPPER - JOINT_LOWER
        low, high = -width, width
    obs_space = gym.spaces.Box(-np.inf, np.inf, (size,), np.float32)
    action_space = gym.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
    return obs_space, action_space


def _read_state(path: Path, iteration: int, config: TrainConfig) -> dict[str, Any]:
    try:
        state = json.loads(path.read_text())
    except (OSError, ValueError, RecursionError) as exc:
        raise CheckpointError(f"{path} is not readable JSON: {exc}") from None

    def fail(what: str):
        raise CheckpointError(f"{path}: {what}")

    if not isinstance(state, dict):
        fail(f"expected a JSON object, got {type(state).__name__}")
    if state.get("iteration") != iteration or not _is_int(state.get("iteration")):
        fail(f"iteration {state.get('iteration')!r} is not this folder's ({iteration})")
    for key in ("num_timesteps", "n_updates"):
        if (key in state or key == "num_timesteps") and not (
            _is_int(state.get(key)) and state[key] >= 0
        ):
            fail(f"{key} must be a non-negative integer, got {state.get(key)!r}")
    if state["num_timesteps"] != iteration * config.steps_per_iteration:
        fail(f"num_timesteps {state['num_timesteps']} does not match iteration {iteration}")
    if "learning_rate" in state and not _is_rate(state["learning_rate"]):
        fail(f"learning_rate must be a positive finite number, got {state['learning_rate']!r}")
    for key, kind in (("sampler", dict), ("env_rng", dict), ("torch_rng", str)):
        if not isinstance(state.get(key), kind):
            fail(f"{key} must be a JSON {kind.__name__}")
    if "start_sampler" in state and not isinstance(state["start_sampler"], dict):
        fail("start_sampler must be a JSON object")
    if "torch_cuda_rng" in state:
        try:
            base64.b64decode(state["torch_cuda_rng"], validate=True)
        except (binascii.Error, ValueError, TypeError) as exc:
            fail(f"torch_cuda_rng is not base64: {exc}")
    try:  # each RNG state is tried on a scratch generator first
        np.random.default_rng().bit_generator.state = state["env_rng"]
        torch.Generator().set_state(_torch_rng(state["torch_rng"]))
        np.random.RandomState().set_state(_from_jsonable(state["numpy_global_rng"]))
    except (KeyError, TypeError, ValueError, RuntimeError, OverflowError) as exc:
        fail(f"an RNG state is malformed: {exc}")
    return state


def _read_obs_norm(path: Path, size: int) -> tuple[np.ndarray, np.ndarray, float]:
    if not path.is_file():
        raise CheckpointError(f"{path} is missing; this run normalises its observations")
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise ValueError("not an .npz archive")
        with data:
            mean, var, count = (np.asarray(data[key]) for key in ("mean", "var", "count"))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise CheckpointError(f"{path} is not a readable npz of mean/var/count: {exc}") from None
    ok = (
        mean.dtype.kind == "f"
        and var.dtype == mean.dtype
        and mean.shape == var.shape == (size,)
        and count.shape == ()
        and count.dtype.kind in "fiu"
        and np.isfinite(mean).all()
        and np.isfinite(var).all()
        and (var >= 0).all()
        and math.isfinite(float(count))
        and float(count) > 0
    )
    if not ok:
        raise CheckpointError(
            f"{path}: mean/var must be finite float arrays of shape ({size},), var >= 0, "
            f"count a positive number"
        )
    return mean, var, float(count)


ENV_STATE_KEYS = re.compile(r"(env|episode|sb3)/[A-Za-z0-9_./]+")


def _read_env_state(path: Path, config: TrainConfig) -> dict[str, np.ndarray]:
    """The arrays of ``env_state.npz``: plain numeric arrays under known prefixes, SB3's
    observation of the config's shape; the env checks its own part when it loads it."""
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise ValueError("not an .npz archive")
        with data:
            arrays = {key: np.asarray(data[key]) for key in data.files}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise CheckpointError(f"{path} is not a readable npz: {exc}") from None
    for key, value in arrays.items():
        if not ENV_STATE_KEYS.fullmatch(key) or value.dtype.kind not in "biuf":
            raise CheckpointError(f"{path}: unexpected array {key!r} ({value.dtype})")
    if "sb3/last_obs" in arrays:
        shape = (config.num_envs, policy_spaces(config)[0].shape[0])
        obs, starts = arrays["sb3/last_obs"], arrays.get("sb3/last_episode_starts")
        ok = obs.shape == shape and obs.dtype == np.float32 and np.isfinite(obs).all()
        ok = ok and starts is not None and starts.shape == shape[:1] and starts.dtype == bool
        if not ok:
            raise CheckpointError(f"{path}: sb3/last_obs must be finite float32 {shape}")
    return arrays


def _split(arrays: dict[str, np.ndarray] | None) -> dict[str, dict[str, np.ndarray]] | None:
    if arrays is None:
        return None
    parts: dict[str, dict[str, np.ndarray]] = {"env": {}, "episode": {}, "sb3": {}}
    for key, value in arrays.items():
        prefix, name = key.split("/", 1)
        parts[prefix][name] = value
    return parts if parts["env"] else None


def _read_metrics(path: Path, iteration: int) -> str:
    """The metric rows saved with a checkpoint: a header and iterations 1..iteration."""
    try:
        text = path.read_text()
        rows = list(csv.reader(io.StringIO(text)))
    except (OSError, ValueError, csv.Error) as exc:
        raise CheckpointError(f"{path} is not readable CSV: {exc}") from None
    ok = len(rows) == iteration + 1 == text.count("\n") and text.endswith("\n")
    ok = ok and all(len(r) == len(rows[0]) for r in rows)
    ok = ok and [r[0] for r in rows[1:]] == [str(i) for i in range(1, iteration + 1)]
    if not ok:
        raise CheckpointError(f"{path}: expected the rows of iterations 1..{iteration}")
    return text


# -- counters ------------------------------------------------------------------------------
def _adaptive_rate(model: PPO):
    """The adaptive-KL rate object of a model, or None for a constant rate."""
    schedule = getattr(model.lr_schedule, "value_schedule", model.lr_schedule)
    return schedule if hasattr(schedule, "update") and hasattr(schedule, "rate") else None


def _saved_rate(checkpoint: Checkpoint) -> float:
    """The adaptive rate: from state.json, or (older checkpoints) the plain ``rate`` field SB3
    writes beside the serialised schedule in ``data``."""
    if "learning_rate" in checkpoint.state:
        return float(checkpoint.state["learning_rate"])
    item = checkpoint.data.get("learning_rate")
    rate = item.get("rate") if isinstance(item, dict) else None
    if not _is_rate(rate):
        raise CheckpointError(f"{checkpoint.path}: no learning rate of the adaptive-KL rule")
    return float(rate)


def _counter(checkpoint: Checkpoint, state_key: str | None, data_key: str) -> int:
    if state_key is not None and state_key in checkpoint.state:
        return checkpoint.state[state_key]
    value = checkpoint.data.get(data_key, 0)
    if not (_is_int(value) and value >= 0):
        raise CheckpointError(f"{checkpoint.path / 'model.zip'}: {data_key} {value!r}")
    return value


def _check_sampler(sampler: Any) -> None:
    for name in ("draws", "episodes", "episode_failures", "failure_rate", "successful"):
        value = getattr(sampler, name, None)
        if value is not None and np.shape(value) != (sampler.num_clips,):
            raise ValueError(f"{name} has shape {np.shape(value)}, not ({sampler.num_clips},)")


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_rate(value: Any) -> bool:
    return (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(value)
        and value > 0
    )


def _device_rng(model: PPO) -> dict[str, str]:
    """The CUDA generator of a learner on a GPU (the device path samples its actions and
    minibatches there), as ``torch_cuda_rng``."""
    if model.device.type != "cuda":
        return {}
    raw = torch.cuda.get_rng_state(model.device).numpy().tobytes()
    return {"torch_cuda_rng": base64.b64encode(raw).decode()}


def _torch_rng(text: str) -> torch.Tensor:
    try:
        raw = base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError) as exc:
        raise ValueError(f"torch_rng is not base64: {exc}") from None
    if len(raw) != torch.get_rng_state().numel():
        raise ValueError(f"torch_rng has {len(raw)} bytes, not {torch.get_rng_state().numel()}")
    return torch.from_numpy(np.frombuffer(raw, dtype=np.uint8).copy())


def _jsonable(state: tuple) -> list:
    name, keys, pos, has_gauss, cached = state
    return [name, keys.tolist(), int(pos), int(has_gauss), float(cached)]


def _from_jsonable(state: list) -> tuple:
    if not isinstance(state, list) or len(state) != 5:
        raise ValueError("numpy_global_rng must be a list of 5 items")
    name, keys, pos, has_gauss, cached = state
    return (name, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached)
