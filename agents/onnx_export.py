"""``bench export``: a run's policy as one ONNX file plus the JSON a robot-side program needs.

The graph is built from the checkpoint's weights with ``onnx.helper`` rather than traced by
``torch.onnx``: the network is a plain MLP, and writing its few nodes keeps the arithmetic
the same as the torch policy's, step by step (below), with no exporter version in between.

``policy.onnx``: input ``obs`` (batch, D) float32, output ``action`` (batch, 12) float32, the
deterministic (mean) action, already clipped to the action bounds. The observation
normalisation is folded in, computed as :func:`quadmimic.agents.ppo.deterministic_policy`
computes it: ``obs - mean`` in float32, divided by ``sqrt(var + 1e-8)`` and clipped to ±10
in float64, then cast to float32; so only the matrix products round differently from torch,
in float32's last bits, which a rollout carries into the errors' ninth decimal.

``precision="float64"`` computes the whole graph in float64 (weights upcast exactly) and
rounds the action to float32, as ``deterministic_policy(precision="float64")`` does: two
float64 implementations of the products differ some 1e-16, far below float32's last bit, so
the rounded actions, and an evaluation of the file, are the checkpoint's bit for bit.

``policy.json`` (:mod:`quadmimic.agents.policy_spec`): everything else the robot side does
with the action (offsets from the nominal pose, the moving average, joint bounds, PD gains,
effort limits, control rate), the observation layout slice by slice, and the run it came from.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadmimic.agents.checkpoint import CheckpointError, load_checkpoint
from quadmimic.agents.config import POLICY_PRECISIONS, config_hash
from quadmimic.agents.policy_spec import OPSET, POLICY_FILE, SPEC_FILE, policy_spec
from quadmimic.agents.run_dir import RunDirectory, RunError
from quadmimic.assets.storage import write_atomic

ONNX_ACTIVATIONS = {"leaky_relu": "LeakyRelu", "tanh": "Tanh", "relu": "Relu", "elu": "Elu"}
# torch's defaults for the activations that take a parameter (LeakyReLU(0.01), ELU(1.0)).
ACTIVATION_ATTRIBUTES = {"leaky_relu": {"alpha": 0.01}, "elu": {"alpha": 1.0}}
NORM_EPSILON = 1e-8  # VecNormalize's, as deterministic_policy uses it


@dataclass(frozen=True)
class PolicyWeights:
    """What the ONNX graph is made of: the actor MLP and the frozen normalisation."""

    layers: tuple[tuple[np.ndarray, np.ndarray], ...]
    """(weight (out, in), bias (out,)) float32 per hidden layer, then the action layer."""
    activation: str
    """Key of :data:`ONNX_ACTIVATIONS`, applied after every hidden layer."""
    action_low: np.ndarray
    """(12,) float32 lower bound the action is clipped to."""
    action_high: np.ndarray
    """(12,) float32 upper bound."""
    obs_mean: np.ndarray | None = None
    """(D,) float32 running mean of the observations (None: no normalisation)."""
    obs_var: np.ndarray | None = None
    """(D,) float64 running variance."""
    clip_obs: float = 10.0
    """Normalised observations are clipped to ±this (VecNormalize's ``clip_obs``)."""


@dataclass(frozen=True)
class ExportResult:
    policy: Path
    spec: Path
    iteration: int


def policy_weights(checkpoint) -> PolicyWeights:
    """The actor's weights and normalisation of a loaded checkpoint."""
    from quadmimic.agents.checkpoint import _loaded, _policy_from

    checkpoint = _loaded(checkpoint)
    config = checkpoint.config
    policy = _policy_from(
        config, checkpoint.policy, checkpoint.optimizer, checkpoint.path / "model.zip"
    )
    modules = [*policy.mlp_extractor.policy_net, policy.action_net]
    linears = [m for m in modules if hasattr(m, "weight")]
    if len(linears) != len(config.ppo.net_arch) + 1:
        raise CheckpointError(f"{checkpoint.path}: the actor is not the configured MLP")
    layers = tuple(
        (
            m.weight.detach().numpy().astype(np.float32),
            m.bias.detach().numpy().astype(np.float32),
        )
        for m in linears
    )
    mean = var = None
    if checkpoint.obs_norm is not None:
        mean, var, _ = checkpoint.obs_norm
        mean, var = mean.astype(np.float32), np.asarray(var, dtype=np.float64)
    elif config.ppo.normalize_observations:
        raise CheckpointError(f"{checkpoint.path / 'obs_norm.npz'} is missing")
    space = policy.action_space
    return PolicyWeights(
        layers,
        config.ppo.activation,
        space.low.astype(np.float32),
        space.high.astype(np.float32),
        mean,
        var,
    )


def build_graph(weights: PolicyWeights, observation_size: int, precision: str = "float32"):
    """The ONNX model (``onnx.ModelProto``) of ``weights`` computed in ``precision``, checked
    by ``onnx.checker``."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    if precision not in POLICY_PRECISIONS:
        raise ValueError(f"precision {precision!r}: one of {POLICY_PRECISIONS}")
    double = precision == "float64"
    inits, nodes = [], []

    def const(name: str, value: np.ndarray) -> str:
        inits.append(numpy_helper.from_array(np.ascontiguousarray(value), name))
        return name

    def weight(value: np.ndarray) -> np.ndarray:
        return value.astype(np.float64) if double else value

    x = "obs"
    if double:
        nodes.append(helper.make_node("Cast", [x], ["obs64"], to=TensorProto.DOUBLE))
        x = "obs64"
    if weights.obs_mean is not None:
        std = np.sqrt(weights.obs_var + NORM_EPSILON)
        clip = weights.clip_obs
        # float32: the centring in float32, the scaling and clip in float64 (as torch does
        # it); float64: all of it in float64, the input already cast.
        nodes.append(
            helper.make_node("Sub", [x, const("obs_mean", weight(weights.obs_mean))], ["centred"])
        )
        centred = "centred"
        if not double:
            nodes.append(helper.make_node("Cast", [centred], ["centred64"], to=TensorProto.DOUBLE))
            centred = "centred64"
        nodes.append(helper.make_node("Div", [centred, const("obs_std", std)], ["scaled64"]))
        bounds = [const("clip_low", np.array(-clip)), const("clip_high", np.array(clip))]
        nodes.append(helper.make_node("Clip", ["scaled64", *bounds], ["clipped64"]))
        x = "clipped64"
        if not double:
            nodes.append(helper.make_node("Cast", [x], ["normalised"], to=TensorProto.FLOAT))
            x = "normalised"
    for i, (w, b) in enumerate(weights.layers):
        out = f"linear{i}"
        w_name, b_name = const(f"w{i}", weight(w)), const(f"b{i}", weight(b))
        nodes.append(helper.make_node("Gemm", [x, w_name, b_name], [out], transB=1))
        x = out
        if i < len(weights.layers) - 1:
            nodes += _activation(weights.activation, x, f"hidden{i}", double, const)
            x = f"hidden{i}"
    if double:
        nodes.append(helper.make_node("Cast", [x], ["mean32"], to=TensorProto.FLOAT))
        x = "mean32"
    bounds = [const("action_low", weights.action_low), const("action_high", weights.action_high)]
    # Clip's min/max are scalars in ONNX: per-joint bounds are Max then Min.
    nodes += [
        helper.make_node("Max", [x, bounds[0]], ["above_low"]),
        helper.make_node("Min", ["above_low", bounds[1]], ["action"]),
    ]
    actions = weights.layers[-1][0].shape[0]
    graph = helper.make_graph(
        nodes,
        "quadmimic_policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", observation_size])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", actions])],
        inits,
    )
    model = helper.make_model(
        graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="quadmimic"
    )
    model.ir_version = 8  # what onnxruntime releases of the last years all read
    onnx.checker.check_model(model)
    return model


def _activation(name: str, x: str, out: str, double: bool, const) -> list:
    """The nodes of activation ``name`` from ``x`` to ``out``.

    In float64 the activations with a parameter are written out with it as a float64
    constant, as torch applies it: an ONNX attribute is float32 (LeakyRelu's 0.01 would be
    0.00999999977), and onnxruntime has no float64 Elu.
    """
    from onnx import helper

    attributes = ACTIVATION_ATTRIBUTES.get(name, {})
    if not (double and attributes):
        return [helper.make_node(ONNX_ACTIVATIONS[name], [x], [out], **attributes)]
    alpha = const(f"{out}_alpha", np.array(attributes["alpha"], dtype=np.float64))
    zero = const(f"{out}_zero", np.array(0.0))
    nodes = [helper.make_node("Greater", [x, zero], [f"{out}_positive"])]
    if name == "elu":  # x > 0 ? x : alpha (exp(x) - 1)
        nodes += [
            helper.make_node("Exp", [x], [f"{out}_exp"]),
            helper.make_node(
                "Sub", [f"{out}_exp", const(f"{out}_one", np.array(1.0))], [f"{out}_em1"]
            ),
            helper.make_node("Mul", [f"{out}_em1", alpha], [f"{out}_negative"]),
        ]
    else:  # leaky_relu: x > 0 ? x : alpha x
        nodes.append(helper.make_node("Mul", [x, alpha], [f"{out}_negative"]))
    nodes.append(helper.make_node("Where", [f"{out}_positive", x, f"{out}_negative"], [out]))
    return nodes


def export_run(
    run: RunDirectory, out_dir: Path, checkpoint: int | None = None, precision: str = "float32"
) -> ExportResult:
    """Write ``policy.onnx`` and ``policy.json`` of ``run``'s checkpoint into ``out_dir``, the
    graph computing in ``precision`` (float32 as trained, or float64: exact, see above)."""
    try:
        import onnx  # noqa: F401
    except ImportError as exc:
        raise RunError('bench export needs onnx: pip install "quadmimic[export]"') from exc
    ckpt = load_checkpoint(run, checkpoint)
    config = ckpt.config
    weights = policy_weights(ckpt)
    size = weights.layers[0][0].shape[1]
    model_bytes = build_graph(weights, size, precision).SerializeToString()
    out_dir = Path(out_dir)
    policy_path = write_atomic(out_dir / POLICY_FILE, model_bytes)
    spec = policy_spec(
        config,
        onnx_sha256=hashlib.sha256(model_bytes).hexdigest(),
        normalised=weights.obs_mean is not None,
        precision=precision,
        run={
            "path": str(run.path.resolve()),
            "config_hash": config_hash(config),
            "recipe": config.recipe,
            "iteration": ckpt.iteration,
            "clips": config.clips,
            "backend": config.backend,
            "seed": config.seed,
        },
    )
    spec_path = write_atomic(out_dir / SPEC_FILE, json.dumps(spec, indent=2) + "\n")
    return ExportResult(policy_path, spec_path, ckpt.iteration)
