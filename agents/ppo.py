"""Building the SB3 PPO learner and the deterministic policy from a :class:`TrainConfig`."""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from quadmimic.agents.config import POLICY_PRECISIONS, PPOConfig, TrainConfig

ACTIVATIONS: dict[str, type[torch.nn.Module]] = {
    "leaky_relu": torch.nn.LeakyReLU,
    "tanh": torch.nn.Tanh,
    "relu": torch.nn.ReLU,
    "elu": torch.nn.ELU,
}


def policy_kwargs(ppo: PPOConfig) -> dict:
    arch = list(ppo.net_arch)
    return {
        "net_arch": {"pi": arch, "vf": arch},  # separate policy and value networks (paper)
        "activation_fn": ACTIVATIONS[ppo.activation],
        "log_std_init": ppo.log_std_init,
    }


DEVICE_BACKENDS = ("warp",)
"""Backends whose training runs on the device path: the task as tensor ops where the physics
is (:mod:`quadmimic.envs.device_env`) and :class:`~quadmimic.agents.device_ppo.DevicePPO`."""


def on_device(config: TrainConfig) -> bool:
    """Whether ``config`` trains on the device path (its backend is in DEVICE_BACKENDS)."""
    return config.backend in DEVICE_BACKENDS


def wrap_env(venv: VecEnv, config: TrainConfig) -> VecEnv:
    """Observation normalisation (SB3's VecNormalize, or its device twin on the device path)
    when the config asks for it."""
    if not config.ppo.normalize_observations:
        return venv
    if on_device(config):
        from quadmimic.agents.device_vec_env import DeviceObsNormalizer

        return DeviceObsNormalizer(venv, clip_obs=10.0)
    return VecNormalize(
        venv, norm_obs=True, norm_reward=False, clip_obs=10.0, gamma=config.ppo.gamma
    )


class AdaptiveKLRate:
    """The ``adaptive_kl`` learning rate (rsl_rl's rule), all of it.

    After each update, the rate is divided by ``FACTOR`` if the update's approximate KL
    exceeded 2 x ``desired_kl``, multiplied by it if the KL stayed under ``desired_kl`` / 2,
    and kept within [``MIN_RATE``, ``MAX_RATE``]. SB3 sets the optimizer's rate from
    ``lr_schedule(progress)`` at the start of every ``train()``, so this object is the
    schedule SB3 calls, and :func:`adapt_learning_rate` moves it after each update.
    Its rate is saved in each checkpoint's state.json (SB3's pickled copy in model.zip is
    never loaded), so a resumed run continues with the rate it had.
    """

    MIN_RATE, MAX_RATE, FACTOR = 1e-5, 1e-2, 1.5

    def __init__(self, initial: float, desired_kl: float):
        self.rate = float(initial)
        self.desired_kl = float(desired_kl)

    def __call__(self, progress_remaining: float) -> float:
        return self.rate

    def update(self, approx_kl: float) -> None:
        if approx_kl > 2.0 * self.desired_kl:
            self.rate = max(self.rate / self.FACTOR, self.MIN_RATE)
        elif approx_kl < 0.5 * self.desired_kl:
            self.rate = min(self.rate * self.FACTOR, self.MAX_RATE)


def learning_rate(ppo: PPOConfig) -> float | AdaptiveKLRate:
    """What SB3's ``learning_rate`` gets: the schedule for ``adaptive_kl``, else the constant."""
    if ppo.learning_rate_schedule == "adaptive_kl":
        return AdaptiveKLRate(ppo.learning_rate, ppo.desired_kl)
    return ppo.learning_rate


def adapt_learning_rate(model: PPO, logged: Mapping[str, float]) -> float | None:
    """After an update: the rate it used, with the rate of the next update moved by the KL
    it logged. None when the rate is a constant (or no KL was logged)."""
    schedule = getattr(model.lr_schedule, "value_schedule", model.lr_schedule)
    if not hasattr(schedule, "update") or "train/approx_kl" not in logged:
        return None
    used = schedule.rate
    schedule.update(float(logged["train/approx_kl"]))
    return used


def build_ppo(config: TrainConfig, venv: VecEnv) -> PPO:
    """SB3's PPO on the CPU; on the device path, :class:`DevicePPO` on the env's device."""
    ppo = config.ppo
    algorithm, device = PPO, "cpu"
    if on_device(config):
        from quadmimic.agents.device_ppo import DevicePPO

        algorithm, device = DevicePPO, venv.device
    return algorithm(
        "MlpPolicy",
        venv,
        learning_rate=learning_rate(ppo),
        n_steps=ppo.n_steps,
        batch_size=ppo.batch_size,
        n_epochs=ppo.n_epochs,
        gamma=ppo.gamma,
        gae_lambda=ppo.gae_lambda,
        clip_range=ppo.clip_range,
        ent_coef=ppo.ent_coef,
        vf_coef=ppo.vf_coef,
        max_grad_norm=ppo.max_grad_norm,
        target_kl=ppo.target_kl,
        policy_kwargs=policy_kwargs(ppo),
        seed=config.seed,
        device=device,
        verbose=0,
    )


def deterministic_policy(
    model: PPO,
    obs_mean: np.ndarray | None,
    obs_var: np.ndarray | None,
    clip_obs: float = 10.0,
    precision: str = "float32",
) -> Callable[[np.ndarray], np.ndarray]:
    """obs (N, D) → actions (N, 12): the policy's mean action, with the training-time
    observation normalisation frozen.

    ``precision`` ``"float32"`` is how the policy trains and the evaluations during training
    run. ``"float64"`` runs a double copy of the network and rounds the action to float32:
    two float64 implementations of the same products differ far below float32's last bit, so
    this is the arithmetic an exported float64 graph reproduces exactly
    (:mod:`quadmimic.agents.onnx_export`).
    """
    if precision not in POLICY_PRECISIONS:
        raise ValueError(f"precision {precision!r}: one of {POLICY_PRECISIONS}")
    policy = model.policy
    policy.set_training_mode(False)
    double = precision == "float64"
    if double:
        policy = copy.deepcopy(policy).double()
    dtype = torch.float64 if double else torch.float32
    low, high = model.action_space.low, model.action_space.high

    def act(obs: np.ndarray) -> np.ndarray:
        x = obs.astype(np.float32)
        if obs_mean is not None:
            centred = x.astype(np.float64) - obs_mean if double else x - obs_mean
            x = np.clip(centred / np.sqrt(obs_var + 1e-8), -clip_obs, clip_obs)
        with torch.no_grad():
            # On the policy's device (the device path trains on a GPU), the actions back.
            x = torch.as_tensor(x, dtype=dtype, device=policy.device)
            if double:  # SB3's _predict casts observations to float32; its mode is the mean
                latent = policy.mlp_extractor.forward_actor(policy.pi_features_extractor(x))
                actions = policy.action_net(latent).cpu().numpy().astype(np.float32)
            else:
                actions = policy._predict(x, deterministic=True).cpu().numpy()
        return np.clip(actions.astype(np.float64), low, high)

    return act


def normalizer_of(venv: VecEnv):
    """The observation normaliser of ``venv`` (VecNormalize or the device path's
    DeviceObsNormalizer; both have ``obs_rms``), or None."""
    if isinstance(venv, VecNormalize) or hasattr(venv, "load_obs_rms"):
        return venv
    return None


def set_obs_rms(normalizer, mean: np.ndarray, var: np.ndarray, count: float) -> None:
    """Give a normaliser of :func:`normalizer_of` saved running statistics."""
    if isinstance(normalizer, VecNormalize):
        rms = normalizer.obs_rms
        rms.mean, rms.var, rms.count = mean, var, count
    else:
        normalizer.load_obs_rms(mean, var, count)
