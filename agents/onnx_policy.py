"""``bench eval --policy DIR/policy.onnx``: the exported file itself evaluated in simulation.

The sim-to-sim check of the artifact a user puts on a robot: ``onnxruntime`` runs the graph,
and neither torch nor SB3 is imported on this path. The task is rebuilt from ``policy.json``
(:mod:`quadmimic.agents.policy_spec`) and evaluated as ``bench eval`` evaluates a checkpoint;
the results go beside the policy, in ``DIR/eval`` and ``DIR/recordings``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quadmimic.agents.eval_store import (
    EvalRunResult,
    clips_to_record,
    conditions_meta,
    evaluate_policy,
    store_evaluation,
)
from quadmimic.agents.policy_spec import ExportedPolicy, load_spec
from quadmimic.agents.run_dir import RunDirectory, RunError, disturbance_suffix
from quadmimic.envs.motion_library import MotionLibrary


class OnnxPolicy:
    """obs (N, D) → actions (N, 12) float64, from an ONNX file via onnxruntime.

    One CPU thread, as the torch policy evaluates (``torch_threads`` = 1): the graph is a
    few small matrix products, which threads only slow down.
    """

    def __init__(self, path: Path | str, input_name: str = "obs", output_name: str = "action"):
        try:
            import onnxruntime as ort
        except ImportError as exc:
            raise RunError(
                'evaluating an ONNX policy needs onnxruntime: pip install "quadmimic[export]"'
            ) from exc
        options = ort.SessionOptions()
        options.intra_op_num_threads = 1
        options.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(
                str(path), options, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own types for a bad file
            raise RunError(f"{path}: onnxruntime cannot load it: {exc}".splitlines()[0]) from None
        inputs = [i.name for i in self.session.get_inputs()]
        outputs = [o.name for o in self.session.get_outputs()]
        if inputs != [input_name] or outputs != [output_name]:
            raise RunError(
                f"{path}: expected input {input_name!r} and output {output_name!r}, "
                f"got {inputs} and {outputs}"
            )
        self.output_name = output_name
        self.input_name = input_name

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(obs, dtype=np.float32)
        (actions,) = self.session.run([self.output_name], {self.input_name: x})
        return actions.astype(np.float64)


def evaluate_exported(
    policy_path: Path | str,
    clips: str | None = None,
    friction: float | None = None,
    backend: str | None = None,
    record: tuple[str, ...] | list[str] = (),
    tag: str | None = None,
    push: float = 0.0,
    latency_ms: float = 0.0,
) -> tuple[ExportedPolicy, EvalRunResult]:
    """Evaluate an exported policy on ``clips`` (default: the ones it was trained on), under
    a fixed ``push`` (m/s) and ``latency_ms`` if given, as :func:`~quadmimic.agents.eval_run.
    evaluate_run` does."""
    exported = load_spec(policy_path)
    config = exported.config
    policy = OnnxPolicy(exported.policy_path)
    clips = clips or config.clips
    backend = backend or config.backend
    mu = config.task.sim.friction if friction is None else friction
    motions = MotionLibrary.from_clip_set(clips)
    record_ids = clips_to_record(motions, clips, record)
    iteration = exported.spec.get("run", {}).get("iteration")
    if tag is None:
        tag = f"{Path(clips).name}-{backend}-mu{mu:g}-onnx-iter{iteration}"
        tag += disturbance_suffix(push, latency_ms, exported.precision)
    result = evaluate_policy(
        policy, config, motions, backend, friction, record_ids, push, latency_ms
    )
    meta = {
        "policy": exported.policy_path.name,
        "checkpoint": iteration,
        "clips": clips,
        "backend": backend,
        "friction": mu,
        **conditions_meta(push, latency_ms, exported.precision),
    }
    out = RunDirectory(exported.directory)
    return exported, store_evaluation(out, tag, result, meta, motions, record_ids)
