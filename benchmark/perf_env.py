"""``bench perf env``: env control steps/s against the engine's raw stepping rate.

One run measures, in interleaved rounds so machine noise hits all alike:
- raw: the engine stepping the same robot on one core (the physical limit), expressed as
  control steps/s = engine steps/s ÷ substeps. MuJoCo: ``mj_step`` of the compiled model.
  PyBullet: ``stepSimulation`` of one robot in one client with the backend's settings, the PD
  torque computed per substep as the backend does (``getJointStates``, PD in numpy,
  ``setJointMotorControlArray``) but no contact query or divergence check;
- the batched env at each N (random actions around the nominal pose, finished envs reset),
  with its ratio to raw and the share of its time spent inside the physics call;
- the speed-up at the largest N from the configured parallelism (MuJoCo: threads; PyBullet:
  worker processes) over one thread / one in-process client.
Reported numbers are medians over rounds; ratios are medians of per-round ratios.

The warp backend has no single-core limit: its raw rate is ``mujoco_warp.step`` of all the
largest N worlds on its device (world steps/s), the contact kernel included and no host copy.
Its env figure is the device env's (:mod:`quadmimic.envs.device_env`: the task as tensor ops
on the device, ended envs reset there, random actions drawn there; the clock stops after a
device sync), the path training takes, so the ratio says what the task costs beside the
physics. ``host_steps_per_s`` beside it is the same backend under the numpy task (one host
copy of the batch per step). Its parallelism is the worlds of one launch: there is no
one-thread run to compare, no physics share (timing the physics alone would need a sync per
step) and no ratio target.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np

from quadmimic.assets.motions.builtin import stand_clip, trot_clip
from quadmimic.assets.robot.a1 import NOMINAL_POSE
from quadmimic.envs.config import TaskConfig, override
from quadmimic.envs.motion_library import MotionLibrary
from quadmimic.envs.registry import make

TARGET_N = 32
TARGET_RATIO = 0.75


def _raw_mujoco_rate(config: TaskConfig, seconds: float, num_envs: int) -> float:
    import mujoco

    from quadmimic.assets.robot.kinematics import standing_height
    from quadmimic.envs.backends.mujoco_model import MujocoModelSpec, build_model, nominal_qpos

    sim = config.sim
    model = build_model(MujocoModelSpec.of(sim))
    data = mujoco.MjData(model)
    data.qpos[:] = nominal_qpos(standing_height(), NOMINAL_POSE)
    rng = np.random.default_rng(0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        data.ctrl[:] = NOMINAL_POSE + rng.normal(0.0, 0.1, 12)
        mujoco.mj_step(model, data, sim.substeps)
        steps += sim.substeps
    return steps / (time.perf_counter() - start)


def _raw_pybullet_rate(config: TaskConfig, seconds: float, num_envs: int) -> float:
    from quadmimic.assets.quiet_import import import_pybullet
    from quadmimic.assets.robot.model import load_robot
    from quadmimic.envs.backends.pybullet_backend import PybulletWorld
    from quadmimic.envs.backends.pybullet_model import parked_state

    p = import_pybullet()
    sim = config.sim
    world = PybulletWorld(_backend_params(config), np.arange(1))
    try:
        world.set_state(np.arange(1), parked_state(1))
        body, joints, cid = int(world.bodies[0]), world.joint_ids, world.client
        effort = load_robot().effort_limit
        rng = np.random.default_rng(0)
        steps, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            target = NOMINAL_POSE + rng.normal(0.0, 0.1, 12)
            for _ in range(sim.substeps):
                state = p.getJointStates(body, joints, physicsClientId=cid)
                q = np.array([s[0] for s in state])
                qd = np.array([s[1] for s in state])
                torque = np.clip(sim.kp * (target - q) - sim.kd * qd, -effort, effort)
                p.setJointMotorControlArray(
                    body, joints, p.TORQUE_CONTROL, forces=torque.tolist(), physicsClientId=cid
                )
                p.stepSimulation(physicsClientId=cid)
            steps += sim.substeps
        return steps / (time.perf_counter() - start)
    finally:
        world.close()


def _raw_warp_rate(config: TaskConfig, seconds: float, num_envs: int) -> float:
    """World physics steps/s of ``mujoco_warp.step`` on ``num_envs`` worlds (the device's)."""
    import warp as wp

    from quadmimic.envs.backends.warp_backend import WarpBackend

    sim = config.sim
    backend = WarpBackend(num_envs, _backend_params(config))  # its worlds start standing
    try:
        backend.step(np.tile(NOMINAL_POSE, (num_envs, 1)))  # compiles (and captures) first
        steps, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            with wp.ScopedDevice(backend.device):
                backend._substeps()
            wp.synchronize_device(backend.device)
            steps += sim.substeps * num_envs
        return steps / (time.perf_counter() - start)
    finally:
        backend.close()


def _backend_params(config: TaskConfig):
    from quadmimic.envs.backends import BackendParams

    return BackendParams.from_sim_config(config.sim)


# backend -> (raw rate, what "raw" steps, unit of parallelism)
RAW_ENGINES = {
    "mujoco": (_raw_mujoco_rate, "mj_step", "threads"),
    "pybullet": (_raw_pybullet_rate, "stepSimulation + PD torque per substep", "processes"),
    "warp": (_raw_warp_rate, "mujoco_warp.step of all worlds", "worlds"),
}
SINGLE_ENGINE = ("mujoco", "pybullet")  # backends whose raw rate is one robot on one core


class _TimedBackend:
    """Wraps a backend to accumulate the time spent in its step call."""

    def __init__(self, inner):
        self.inner = inner
        self.seconds = 0.0

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def step(self, targets):
        start = time.perf_counter()
        out = self.inner.step(targets)
        self.seconds += time.perf_counter() - start
        return out


def _env_rate(env, seconds: float) -> tuple[float, float]:
    rng = np.random.default_rng(0)
    env.reset()
    timed = _TimedBackend(env.backend)
    env.backend = timed
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        result = env.step(rng.normal(0.0, 0.1, (env.num_envs, 12)))
        done = result.terminated | result.truncated
        if done.any():
            env.reset(np.flatnonzero(done))
        steps += env.num_envs
    elapsed = time.perf_counter() - start
    env.backend = timed.inner
    return steps / elapsed, timed.seconds / elapsed


def _device_env_rate(env, seconds: float) -> float:
    """Env steps/s of a :class:`~quadmimic.envs.device_env.DeviceImitationEnv`."""
    import torch
    import warp as wp

    generator = torch.Generator(device=env.device).manual_seed(0)
    env.reset()
    shape = (env.num_envs, 12)

    def sync() -> None:
        wp.synchronize_device(env.backend.device)
        if env.device.type == "cuda":
            torch.cuda.synchronize(env.device)

    env.step(torch.zeros(shape, device=env.device))  # a GPU compiles and captures here
    sync()
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(10):  # the clock is read between batches of launches, not per step
            actions = 0.1 * torch.randn(shape, generator=generator, device=env.device)
            env.step(actions)
            steps += env.num_envs
        sync()
        if steps // env.num_envs % 320 == 0:
            env.end_rollout()  # empties the episode log, as training does per rollout
            env.begin_rollout()
    sync()
    return steps / (time.perf_counter() - start)


def run(
    backend: str = "mujoco",
    num_envs: tuple[int, ...] = (1, 8, 32),
    seconds: float = 1.5,
    repeats: int = 3,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    if backend not in RAW_ENGINES:
        raise ValueError(
            f"bench perf env: no raw rate for backend {backend!r} (known: {', '.join(RAW_ENGINES)})"
        )
    raw_rate, raw_engine, parallel_unit = RAW_ENGINES[backend]
    config = override(TaskConfig(), overrides or {})
    motions = MotionLibrary([stand_clip(), trot_clip()])
    substeps = config.sim.substeps
    largest = max(num_envs)
    envs = {
        n: make("a1_imitation", motions, num_envs=n, backend=backend, config=config, seed=0)
        for n in num_envs
    }
    single = None
    if backend in SINGLE_ENGINE:
        single = make(
            "a1_imitation",
            motions,
            num_envs=largest,
            backend=backend,
            seed=0,
            config=override(config, {"sim.num_threads": 1}),
        )
    raw_rates, rates, shares, ratios, single_rates = (
        [],
        {n: [] for n in num_envs},
        {n: [] for n in num_envs},
        {n: [] for n in num_envs},
        [],
    )
    # What the configured parallelism came to at the largest N (threads or worker processes).
    parallel_count = getattr(envs[largest].backend, "num_workers", None) or min(
        config.sim.num_threads, largest
    )
    if single is None:
        parallel_count = largest
    try:
        for _ in range(repeats):
            raw = raw_rate(config, seconds, largest) / substeps
            raw_rates.append(raw)
            for n, env in envs.items():
                rate, share = _env_rate(env, seconds)
                rates[n].append(rate)
                shares[n].append(share)
                ratios[n].append(rate / raw)
            if single is not None:
                single_rates.append(_env_rate(single, seconds)[0])
    finally:
        for env in (*envs.values(), single):
            if env is not None:
                env.close()
    raw_median = statistics.median(raw_rates)
    per_n = {
        str(n): {
            "steps_per_s": round(statistics.median(rates[n]), 1),
            "raw_steps_per_s": round(raw_median, 1),
            "ratio": round(statistics.median(ratios[n]), 3),
            "physics_share": round(statistics.median(shares[n]), 3),
        }
        for n in num_envs
    }
    speedup = None
    if single_rates:
        pairs = zip(rates[largest], single_rates, strict=True)
        speedup = round(statistics.median(r / s for r, s in pairs), 3)
    target_met = None
    if str(TARGET_N) in per_n and backend in SINGLE_ENGINE:
        target_met = per_n[str(TARGET_N)]["ratio"] >= TARGET_RATIO
    result = {
        "backend": backend,
        "timestep": config.sim.timestep,
        "substeps": substeps,
        "threads": config.sim.num_threads,
        "repeats": repeats,
        "seconds_per_measurement": seconds,
        "raw_engine": raw_engine,
        "raw_engine_steps_per_s": round(raw_median * substeps, 1),
        "raw_steps_per_s": round(raw_median, 1),
        "num_envs": per_n,
        "parallelism": {"unit": parallel_unit, "count": parallel_count, "num_envs": largest},
        "second_core_speedup": {"num_envs": largest, "ratio": speedup},
        "target": {"num_envs": TARGET_N, "ratio": TARGET_RATIO, "met": target_met},
    }
    if backend == "mujoco":
        result["raw_mj_steps_per_s"] = result["raw_engine_steps_per_s"]  # its first JSON key
    if backend == "warp":
        from quadmimic.envs.backends.warp_backend import device_name

        result["device"] = device_name(envs[largest].backend.device)
        _device_figures(result, config, motions, num_envs, seconds, repeats, raw_rates)
    return result


def _device_figures(result, config, motions, num_envs, seconds, repeats, raw_rates) -> None:
    """The warp rows as the device env's rates; the numpy task's become host_steps_per_s."""
    from quadmimic.envs.device_env import DeviceImitationEnv

    raw = statistics.median(raw_rates)
    for n in num_envs:
        env = DeviceImitationEnv(config, motions, n, seed=0, queue_size=320 * n)
        try:
            rates = [_device_env_rate(env, seconds) for _ in range(repeats)]
        finally:
            env.close()
        row = result["num_envs"][str(n)]
        row["host_steps_per_s"] = row["steps_per_s"]
        row["steps_per_s"] = round(statistics.median(rates), 1)
        row["ratio"] = round(statistics.median(r / raw for r in rates), 3)
        row["physics_share"] = None


def render(result: dict[str, Any]) -> str:
    lines = [
        f"backend {result['backend']}: timestep {result['timestep']} s, {result['substeps']} "
        f"substeps per control step, {result['threads']} threads, medians of {result['repeats']}",
        f"raw {result['raw_engine']} ({result.get('device', '1 core')}): "
        f"{result['raw_engine_steps_per_s']:.0f} steps/s "
        f"= {result['raw_steps_per_s']:.0f} control steps/s",
        f"{'N':>4} {'env steps/s':>12} {'ratio to raw':>13} {'physics share':>14}",
    ]
    device = "host_steps_per_s" in next(iter(result["num_envs"].values()))
    if device:
        lines[-1] = (
            f"{'N':>5} {'env steps/s (task on the device)':>33} {'ratio to raw':>13} "
            f"{'numpy task':>11}"
        )
    for n, row in result["num_envs"].items():
        if device:
            lines.append(
                f"{n:>5} {row['steps_per_s']:>33.0f} {row['ratio']:>13.2f} "
                f"{row['host_steps_per_s']:>11.0f}"
            )
            continue
        lines.append(
            f"{n:>4} {row['steps_per_s']:>12.0f} {row['ratio']:>13.2f} "
            f"{row['physics_share']:>14.2f}"
        )
    sc, par = result["second_core_speedup"], result["parallelism"]
    if sc["ratio"] is not None:
        lines.append(
            f"speed-up at N={sc['num_envs']} from {par['count']} {par['unit']} over 1: "
            f"x{sc['ratio']:.2f}"
        )
    target = result["target"]
    if target["met"] is not None:
        lines.append(
            f"target ratio >= {target['ratio']} at N={target['num_envs']}: "
            f"{'met' if target['met'] else 'NOT met'}"
        )
    return "\n".join(lines)
