"""Domain randomisation on the device env: the draws of :class:`~quadmimic.envs.randomizer.
Randomizer`, applied as tensor ops on the device.

Per-episode draws come from the host ``Randomizer`` itself (the same code, the same order:
physical terms, latency, first push), made for a batch of episodes ahead, beside the device
env's queue of clips: each queued episode carries its parameters, its latency, its first push
time and the batched model rows (:meth:`WarpBackend.model_rows`: MuJoCo's ``mj_setConst``
constants included) its world takes when the episode starts. What happens within an episode
runs on the device from a ``torch.Generator`` seeded by the env's seed: each push's speed,
direction and next time, and the observation noise. So the first episodes of a seed are the
CPU env's; the pushes and the noise are the same distributions, not the same numbers.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from quadmimic.envs.backends.base import EnvParams
from quadmimic.envs.randomization import RandomizationConfig
from quadmimic.envs.randomizer import Randomizer, episode_values
from quadmimic.envs.state import check_saved_arrays

_NEVER = np.iinfo(np.int64).max


class _ModelRows:
    """A backend stand-in for a drawing ``Randomizer``: keeps the model rows of its draws."""

    def __init__(self, backend):
        self.backend = backend
        self.rows: dict[str, np.ndarray] = {}

    def set_env_params(self, env_ids, params: EnvParams) -> None:
        self.rows = self.backend.model_rows(params)


class DeviceRandomizer:
    """The randomised terms of ``num_envs`` device envs: see the module docstring."""

    def __init__(
        self,
        config: RandomizationConfig,
        num_envs: int,
        control_dt: float,
        friction: float,
        robot_obs_size: int,
        backend,
        device: torch.device,
        seed: int | None,
    ):
        self.config = config
        self.num_envs = num_envs
        self.control_dt = control_dt
        self.friction = friction
        self.robot_obs_size = robot_obs_size
        self.backend = backend
        self.device = device
        probe = Randomizer(config, 1, control_dt, friction, robot_obs_size)
        self.latency_bounds = probe.latency_bounds
        self.keys = tuple(probe.episode_values())
        """The ``randomization/<name>`` values logged per ended episode."""
        self.generator = torch.Generator(device=device)
        self.generator.manual_seed(int(seed or 0))
        n, f32, f64, long = num_envs, torch.float32, torch.float64, torch.int64
        self.params = torch.zeros((n, 8), dtype=f64, device=device)
        self.latency_steps = torch.zeros(n, dtype=long, device=device)
        self.targets = torch.zeros((n, self.latency_bounds[1] + 1, 12), dtype=f32, device=device)
        self.next_push = torch.full((n,), _NEVER, dtype=long, device=device)
        self.pushes = torch.zeros(n, dtype=long, device=device)
        self.push_speed = torch.zeros(n, dtype=f64, device=device)
        self.queue: dict[str, torch.Tensor] = {}

    # -- host draws ------------------------------------------------------------------------
    def draw(self, n: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        """``n`` episodes' draws, by the host Randomizer from ``rng``, on the device."""
        host = Randomizer(self.config, n, self.control_dt, self.friction, self.robot_obs_size)
        rows = _ModelRows(self.backend)
        host.reset(np.arange(n), rng, rows)
        out = {
            "params": host.params.to_array(),
            "latency_steps": host.latency_steps,
            "first_push": host.next_push,
            **{f"model.{f}": v for f, v in rows.rows.items()},
        }
        return {k: torch.as_tensor(v, device=self.device) for k, v in out.items()}

    def keep_and_append(self, used: int, drawn: dict[str, torch.Tensor]) -> None:
        """The queue's unused entries (after the first ``used``) in front, ``drawn`` behind."""
        if not self.queue:
            self.queue = drawn
            return
        self.queue = {k: torch.cat([self.queue[k][used:], drawn[k]]) for k in drawn}

    # -- episodes on the device --------------------------------------------------------------
    def start(self, mask: torch.Tensor, draws: dict[str, torch.Tensor]) -> None:
        """Envs where ``mask`` is set start episodes with ``draws`` (one row per env)."""
        self.params = torch.where(mask[:, None], draws["params"], self.params)
        self.latency_steps = torch.where(mask, draws["latency_steps"], self.latency_steps)
        self.next_push = torch.where(mask, draws["first_push"], self.next_push)
        self.pushes = self.pushes.masked_fill(mask, 0)
        self.push_speed = self.push_speed.masked_fill(mask, 0.0)
        if self.config.physical:
            models = {k[len("model.") :]: v for k, v in draws.items() if k.startswith("model.")}
            self.backend.set_model_rows_tensors(mask, models)

    def from_queue(self, slot: torch.Tensor) -> dict[str, torch.Tensor]:
        return {k: v[slot] for k, v in self.queue.items()}

    def delay(self, targets: torch.Tensor, steps: torch.Tensor) -> torch.Tensor:
        """The PD targets of ``latency_steps`` control steps ago (a fresh episode's first
        target fills its queue), as ``Randomizer.delay``."""
        if self.config.latency_ms_range is None:
            return targets
        queue = torch.cat([targets[:, None], self.targets[:, :-1]], dim=1)
        fresh = (steps == 0)[:, None, None]
        self.targets = torch.where(fresh, targets[:, None], queue)
        index = self.latency_steps[:, None, None].expand(-1, 1, 12)
        return torch.gather(self.targets, 1, index)[:, 0]

    def push(self, steps: torch.Tensor) -> None:
        """Kick the bases whose push is due (horizontal, drawn speed and direction) and draw
        their next push time, as ``Randomizer.push``."""
        bounds = self.config.push_velocity_range
        if bounds is None:
            return
        due = steps >= self.next_push
        n, f64 = self.num_envs, torch.float64
        u = torch.rand((3, n), generator=self.generator, device=self.device, dtype=f64)
        speed = bounds[0] + (bounds[1] - bounds[0]) * u[0]
        angle = 2.0 * math.pi * u[1]
        delta = torch.stack([speed * torch.cos(angle), speed * torch.sin(angle), 0.0 * speed], 1)
        self.backend.add_base_velocity_tensors(due, delta.to(torch.float32))
        seconds = self.config.push_interval_s * (0.5 + u[2])
        wait = torch.clamp(torch.round(seconds / self.control_dt), min=1).to(torch.int64)
        self.next_push = torch.where(due, steps + wait, self.next_push)
        self.pushes += due
        self.push_speed += speed * due

    def observe(self, obs: torch.Tensor) -> torch.Tensor:
        """``obs`` with Gaussian noise on its robot part."""
        std = self.config.observation_noise
        if std is None:
            return obs
        size = self.robot_obs_size
        noise = torch.randn(
            (len(obs), size), generator=self.generator, device=self.device, dtype=obs.dtype
        )
        return torch.cat([obs[:, :size] + std * noise, obs[:, size:]], dim=1)

    def episode_values(self) -> dict[str, torch.Tensor]:
        """Each env's current draws under :attr:`keys` (``Randomizer.episode_values``)."""
        p = self.params
        params = EnvParams(p[:, 0], p[:, 1], p[:, 2:5], p[:, 5], p[:, 6], p[:, 7])
        return episode_values(
            self.config,
            params,
            self.latency_steps,
            self.pushes,
            self.push_speed,
            self.control_dt,
        )

    # -- resume ------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, np.ndarray]:
        """The running episodes' draws, the queued ones (without their model rows: they are
        recomputed from the parameters) and the generator."""
        state = {
            "rand/params": self.params,
            "rand/latency_steps": self.latency_steps,
            "rand/targets": self.targets,
            "rand/next_push": self.next_push,
            "rand/pushes": self.pushes,
            "rand/push_speed": self.push_speed,
            "rand/generator": self.generator.get_state(),
            **{f"rand/queue_{k}": v for k, v in self.queue.items() if not k.startswith("model.")},
        }
        return {k: v.cpu().numpy() for k, v in state.items()}

    def load_state_dict(self, state: dict[str, np.ndarray], queue_size: int) -> None:
        """Restore :meth:`state_dict`; ``ValueError`` (nothing changed) on a mismatch."""
        n, q = self.num_envs, queue_size
        check_saved_arrays(
            state,
            {
                "rand/params": ((n, 8), "f"),
                "rand/latency_steps": ((n,), "i"),
                "rand/targets": (tuple(self.targets.shape), "f"),
                "rand/next_push": ((n,), "i"),
                "rand/pushes": ((n,), "i"),
                "rand/push_speed": ((n,), "f"),
                "rand/queue_params": ((q, 8), "f"),
                "rand/queue_latency_steps": ((q,), "i"),
                "rand/queue_first_push": ((q,), "i"),
            },
        )
        lo, hi = self.latency_bounds
        for key in ("rand/latency_steps", "rand/queue_latency_steps"):
            latency = np.asarray(state[key])
            if np.any((latency < lo) | (latency > hi)):
                raise ValueError(f"env state {key} out of the configured range")
        generator = np.asarray(state.get("rand/generator", np.zeros(0)))
        if generator.dtype != np.uint8 or generator.shape != tuple(
            self.generator.get_state().shape
        ):
            raise ValueError("env state rand/generator is not this device's generator state")
        on = self.device
        f32, f64, long = torch.float32, torch.float64, torch.int64

        def tensor(key, dtype):
            return torch.as_tensor(np.asarray(state[key]), dtype=dtype, device=on)

        self.generator.set_state(torch.as_tensor(generator))
        self.params = tensor("rand/params", f64)
        self.latency_steps = tensor("rand/latency_steps", long)
        self.targets = tensor("rand/targets", f32)
        self.next_push = tensor("rand/next_push", long)
        self.pushes = tensor("rand/pushes", long)
        self.push_speed = tensor("rand/push_speed", f64)
        queue = {
            "params": tensor("rand/queue_params", f64),
            "latency_steps": tensor("rand/queue_latency_steps", long),
            "first_push": tensor("rand/queue_first_push", long),
        }
        if self.config.physical:
            params = EnvParams.from_array(np.asarray(state["rand/queue_params"]))
            rows = self.backend.model_rows(params)
            queue.update({f"model.{f}": torch.as_tensor(v, device=on) for f, v in rows.items()})
            current = self.backend.model_rows(EnvParams.from_array(state["rand/params"]))
            everyone = torch.ones(n, dtype=torch.bool, device=on)
            self.backend.set_model_rows_tensors(
                everyone, {f: torch.as_tensor(v, device=on) for f, v in current.items()}
            )
        self.queue = queue
