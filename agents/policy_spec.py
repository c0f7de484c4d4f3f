"""``policy.json``: what a program running ``policy.onnx`` on a robot must do around it.

Written by :mod:`quadmimic.agents.onnx_export`, read back by :func:`load_spec` (which
``bench eval --policy`` uses to rebuild the task the policy was trained on). Its sections:

- ``onnx``: the file, its SHA-256 (a spec never runs beside another policy file), the opset,
  the input and output names and shapes, the precision the graph computes in.
- ``observation``: size, every named slice (``[start, stop)``), the frame, the reference
  offsets (s) the window samples, and that normalisation is folded into the graph.
- ``action``: how the network's output becomes a PD target: ``clip(nominal_pose +
  mean(last window actions), joint_lower, joint_upper)`` (or the reference pose in place of
  the nominal one for ``mode = reference``), with the bounds of the raw action.
- ``joints``: the order of the 12 joints, PD gains, effort limits.
- ``control``: the control period and rate, the physics step and substeps.
- ``run``: where it came from: run path, config hash, recipe, iteration, clips, backend, seed.
- ``train_config``: the whole training config, so the task can be rebuilt exactly.

Nothing here imports torch or SB3.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadmimic.agents.config import POLICY_PRECISIONS, TrainConfig, load_config_text
from quadmimic.agents.run_dir import RunError
from quadmimic.assets.robot.a1 import JOINT_LOWER, JOINT_NAMES, JOINT_UPPER, NOMINAL_POSE
from quadmimic.assets.robot.model import load_robot
from quadmimic.envs.config import ConfigError, to_dict
from quadmimic.envs.observation import ObservationLayout

SPEC_FORMAT = "quadmimic-policy"
SPEC_VERSION = 1
OPSET = 17
"""ONNX opset of the exported graph: every node it uses (Gemm, Sub, Div, Cast, Clip, Max, Min,
the activations) is unchanged since opset 13, and onnxruntime has read 17 since 1.11."""
POLICY_FILE = "policy.onnx"
SPEC_FILE = "policy.json"
MAX_SPEC_BYTES = 1 << 20


def action_bounds(config: TrainConfig) -> tuple[np.ndarray, np.ndarray]:
    """The raw action's bounds, as the env clips it (offsets from the nominal pose, or from
    the reference pose by up to the joint range)."""
    if config.task.action_mode == "nominal":
        return JOINT_LOWER - NOMINAL_POSE, JOINT_UPPER - NOMINAL_POSE
    width = JOINT_UPPER - JOINT_LOWER
    return -width, width


def policy_spec(
    config: TrainConfig,
    *,
    onnx_sha256: str,
    normalised: bool,
    run: dict[str, Any],
    precision: str = "float32",
) -> dict[str, Any]:
    """The ``policy.json`` of an export of ``config``'s run."""
    task, sim = config.task, config.task.sim
    layout = ObservationLayout(task.reference_offsets)
    low, high = action_bounds(config)
    return {
        "format": SPEC_FORMAT,
        "version": SPEC_VERSION,
        "onnx": {
            "file": POLICY_FILE,
            "sha256": onnx_sha256,
            "opset": OPSET,
            "input": {"name": "obs", "shape": ["batch", layout.size], "dtype": "float32"},
            "output": {"name": "action", "shape": ["batch", 12], "dtype": "float32"},
            "deterministic": True,
            "precision": precision,
        },
        "observation": {
            "size": layout.size,
            "slices": {name: [s.start, s.stop] for name, s in layout.slices().items()},
            "frame": task.observation_frame,
            "reference_offsets_s": list(task.reference_offsets),
            "normalisation": "folded into the graph" if normalised else "none",
        },
        "action": {
            "mode": task.action_mode,
            "low": low.tolist(),
            "high": high.tolist(),
            "nominal_pose": NOMINAL_POSE.tolist(),
            "moving_average_window": task.action_filter_window,
            "target": (
                "clip(base + mean(last moving_average_window actions), joint_lower, "
                "joint_upper); base = nominal_pose, or the reference joint angles at the end "
                "of the control step for mode 'reference'"
            ),
            "joint_lower": JOINT_LOWER.tolist(),
            "joint_upper": JOINT_UPPER.tolist(),
        },
        "joints": {
            "order": list(JOINT_NAMES),
            "kp": sim.kp,
            "kd": sim.kd,
            "effort_limits_nm": load_robot().effort_limit.tolist(),
        },
        "control": {
            "dt_s": sim.control_dt,
            "rate_hz": 1.0 / sim.control_dt,
            "physics_timestep_s": sim.timestep,
            "substeps": sim.substeps,
        },
        "run": run,
        "train_config": to_dict(config),
    }


@dataclass(frozen=True)
class ExportedPolicy:
    """A checked export: its folder, its spec, and the training config it was made from."""

    policy_path: Path
    spec: dict[str, Any]
    config: TrainConfig

    @property
    def directory(self) -> Path:
        return self.policy_path.parent

    @property
    def precision(self) -> str:
        """What the graph computes in (specs that predate the field are float32)."""
        return self.spec["onnx"].get("precision", "float32")


def load_spec(policy_path: Path | str) -> ExportedPolicy:
    """Read and check the ``policy.json`` beside ``policy_path``; ``RunError`` naming the file
    if it is missing, malformed, of another format, or made for another ONNX file."""
    policy_path = Path(policy_path)
    spec_path = policy_path.with_name(SPEC_FILE)
    if not policy_path.is_file():
        raise RunError(f"{policy_path}: no such policy file")
    if not spec_path.is_file():
        raise RunError(f"{spec_path}: missing (bench export writes it beside {policy_path.name})")
    raw = spec_path.read_bytes()
    if len(raw) > MAX_SPEC_BYTES:
        raise RunError(f"{spec_path}: larger than {MAX_SPEC_BYTES} bytes, not a policy spec")
    try:
        spec = json.loads(raw)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunError(f"{spec_path}: not JSON ({exc})") from None
    if not isinstance(spec, dict) or spec.get("format") != SPEC_FORMAT:
        raise RunError(f"{spec_path}: not a {SPEC_FORMAT} spec")
    if spec.get("version") != SPEC_VERSION:
        raise RunError(f"{spec_path}: version {spec.get('version')!r}, this reads {SPEC_VERSION}")
    digest = hashlib.sha256(policy_path.read_bytes()).hexdigest()
    if not isinstance(spec.get("onnx"), dict) or spec["onnx"].get("sha256") != digest:
        raise RunError(
            f"{spec_path}: made for another {policy_path.name} (its SHA-256 differs): export again"
        )
    try:
        config = load_config_text(json.dumps(spec.get("train_config")))
    except ConfigError as exc:
        raise RunError(f"{spec_path}: train_config: {exc}") from None
    if spec["onnx"].get("precision", "float32") not in POLICY_PRECISIONS:
        raise RunError(f"{spec_path}: onnx.precision must be one of {POLICY_PRECISIONS}")
    size = ObservationLayout(config.task.reference_offsets).size
    if spec.get("observation", {}).get("size") != size:
        raise RunError(f"{spec_path}: observation size does not match its train_config")
    return ExportedPolicy(policy_path, spec, config)
