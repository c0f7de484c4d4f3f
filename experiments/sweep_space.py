"""Sweep definitions as data (search space, objective, pruner, sampler, budgets) and setups.

``reward_weights`` searches the six constants of the paper's reward (Eq. 1)

    r = w1 exp(-k1 |x̄-x|²) + w2 exp(-k2 |R̄-R|²_F) + w3 exp(-k3 |ē-e|²)

with the paper's values (0.7, 0.5, 0.15; 12.5, 20, 40) inside every range and as the first
trial of a new study. Weights are searched on a linear scale, sensitivities on a log scale
(they are inverse squared length scales: doubling k halves the error that costs e⁻¹).

The objective is one number to maximise: the clips tracked on the training set (survived with
small errors, see :class:`~quadmimic.agents.config.EvalConfig`), ties broken by the mean CoM
error, ``tracked − 0.5 · min(com_error / 1 m, 1)``. The tie-break term lies in [0, 0.5], so one
more tracked clip always outweighs any difference in error, whatever the size of the clip set.

A :class:`SweepSetup` is a definition under a preset with its clip set, budget and backend
resolved into the base :class:`~quadmimic.agents.config.TrainConfig` of every trial.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import optuna
from optuna.distributions import FloatDistribution
from optuna.samplers import BaseSampler, RandomSampler, TPESampler

from quadmimic.agents.config import TrainConfig, config_hash, train_config
from quadmimic.envs.config import ConfigError, to_dict
from quadmimic.experiments.spec import by_name

TIE_BREAK = 0.5  # weight of the capped mean CoM error (m) subtracted from the tracked count


def objective_value(tracked: float, com_error: float | None) -> float:
    """Tracked clips, minus ``TIE_BREAK`` × the mean CoM error capped at 1 m (NaN counts as 1)."""
    error = 1.0 if com_error is None or not math.isfinite(com_error) else min(com_error, 1.0)
    return float(tracked) - TIE_BREAK * max(error, 0.0)


@dataclass(frozen=True)
class SearchParam:
    """One searched constant."""

    name: str
    """The optuna parameter's name (``w1``)."""
    key: str
    """The dotted config key it sets (``task.reward.com_weight``)."""
    low: float
    """Lower end of the range; it must hold the paper's value."""
    high: float
    """Upper end of the range."""
    log: bool
    """Search on a log scale (sensitivities: inverse squared length scales)."""
    paper: float
    """The paper's value: the first trial of a new study."""

    def __post_init__(self) -> None:
        if not (0 <= self.low < self.high) or (self.log and self.low <= 0):
            raise ConfigError(f"search param {self.name}: bad range [{self.low}, {self.high}]")
        if not self.low <= self.paper <= self.high:
            raise ConfigError(f"search param {self.name}: paper value outside its range")

    def distribution(self) -> FloatDistribution:
        return FloatDistribution(self.low, self.high, log=self.log)


@dataclass(frozen=True)
class SweepBudget:
    """A preset's scale of sweep."""

    trials: int
    """Target of COMPLETE + PRUNED trials."""
    iterations: int
    """Training iterations per trial."""
    overrides: tuple[tuple[str, Any], ...] = ()
    """Dotted overrides on top of the experiment preset's."""
    startup_trials: int = 5
    """TPE's random trials, and the median pruner's unpruned ones: both need a few complete
    trials before their judgement means anything."""
    warmup_iterations: int = 0
    """The median pruner never prunes at or before this iteration: early evaluations of any
    constants look alike."""

    @classmethod
    def every(cls, interval: int, trials: int, iterations: int, startup: int, warmup: int):
        """A budget that evaluates (and checkpoints) every ``interval`` iterations."""
        overrides = (("eval.interval", interval), ("checkpoint_every", interval))
        return cls(trials, iterations, overrides, startup, warmup)


@dataclass(frozen=True)
class SweepDefinition:
    """A sweep as data: what it searches, at which budgets, with which sampler and pruner."""

    name: str
    """``bench sweep NAME``."""
    title: str
    """The report's heading."""
    params: tuple[SearchParam, ...]
    """The searched constants."""
    budgets: tuple[tuple[str, SweepBudget], ...]
    """Experiment preset name -> the sweep's budget at that scale."""
    seed: int = 0
    """Every trial trains with this seed: equal params, equal run directory."""
    sampler: str = "tpe"
    """Default optuna sampler (:data:`OPTUNA_SAMPLERS`)."""
    sampler_seed: int = 0
    """Trial n samples with seed ``sampler_seed + n``."""
    pruner: str = "median"
    """Default pruner (:data:`PRUNERS`)."""
    paper_first: bool = True
    """A new study's first trial is the paper's constants, so the sweep has its baseline."""

    def budget(self, preset: str) -> SweepBudget:
        budgets = dict(self.budgets)
        if preset not in budgets:
            known = ", ".join(budgets)
            raise ConfigError(
                f"sweep {self.name}: no budget for preset {preset!r} (known: {known})"
            )
        return budgets[preset]

    def distributions(self) -> dict[str, FloatDistribution]:
        return {p.name: p.distribution() for p in self.params}

    def paper_params(self) -> dict[str, float]:
        return {p.name: p.paper for p in self.params}

    def overrides(self, params: dict[str, float]) -> dict[str, float]:
        """The dotted config overrides of a trial's parameters."""
        return {p.key: float(params[p.name]) for p in self.params}


REWARD = "task.reward."
SWEEPS: dict[str, SweepDefinition] = by_name(
    SweepDefinition(
        "reward_weights",
        "Reward weights w1..w3 and sensitivities k1..k3 of Eq. 1",
        params=(
            SearchParam("w1", REWARD + "com_weight", 0.1, 1.5, False, 0.7),
            SearchParam("w2", REWARD + "orientation_weight", 0.05, 1.0, False, 0.5),
            SearchParam("w3", REWARD + "feet_weight", 0.01, 0.5, False, 0.15),
            SearchParam("k1", REWARD + "com_sensitivity", 1.0, 100.0, True, 12.5),
            SearchParam("k2", REWARD + "orientation_sensitivity", 2.0, 200.0, True, 20.0),
            SearchParam("k3", REWARD + "feet_sensitivity", 4.0, 400.0, True, 40.0),
        ),
        budgets=(
            # smoke: seconds per trial (the smoke preset's 4 iterations, eval every 2).
            ("smoke", SweepBudget(trials=3, iterations=4, startup_trials=2)),
            # nightly: 12 half-length nightly runs (150 of the preset's 300 iterations),
            # evaluated every 30 so the pruner can stop a trial after 60.
            ("nightly", SweepBudget.every(30, trials=12, iterations=150, startup=4, warmup=30)),
            ("paper", SweepBudget.every(200, trials=60, iterations=2000, startup=10, warmup=400)),
        ),
    ),
)


def sweep_definition(name: str) -> SweepDefinition:
    if name not in SWEEPS:
        raise ConfigError(f"unknown sweep {name!r} (known: {', '.join(SWEEPS)})")
    return SWEEPS[name]


PRUNERS = ("median", "halving", "threshold:LOWER", "none")


def check_pruner(spec: str) -> str:
    """``spec`` if it names a pruner of :data:`PRUNERS` with a finite threshold; checked
    before a study is created (NaN compares false with every value: the pruner would never
    prune, silently)."""
    name, _, arg = str(spec).partition(":")
    if name == "threshold":
        try:
            lower = float(arg)
        except ValueError:
            lower = None
        if lower is not None and not math.isfinite(lower):
            raise ConfigError(f"pruner {spec!r}: LOWER must be a finite number, got {arg!r}")
        if lower is not None:
            return spec
    elif name in ("median", "halving", "none") and not arg:
        return spec
    raise ConfigError(f"unknown pruner {spec!r} (known: {', '.join(PRUNERS)})")


def make_pruner(spec: str, budget: SweepBudget, interval: int) -> optuna.pruners.BasePruner:
    """``median`` | ``halving`` | ``threshold:LOWER`` (prune below LOWER) | ``none``.

    ``interval`` is the evaluation interval: successive halving's first rung is the first
    evaluation, so no trial is judged before it has been evaluated once.
    """
    name, _, arg = check_pruner(spec).partition(":")
    if name == "median" and not arg:
        return optuna.pruners.MedianPruner(
            n_startup_trials=budget.startup_trials, n_warmup_steps=budget.warmup_iterations
        )
    if name == "halving" and not arg:
        return optuna.pruners.SuccessiveHalvingPruner(min_resource=interval, reduction_factor=3)
    if name == "none" and not arg:
        return optuna.pruners.NopPruner()
    if name == "threshold":
        return optuna.pruners.ThresholdPruner(lower=float(arg))
    raise ConfigError(f"unknown pruner {spec!r} (known: {', '.join(PRUNERS)})")


OPTUNA_SAMPLERS = ("tpe", "random")


class TrialSeededSampler(BaseSampler):
    """Delegates to a sampler built afresh for each trial, seeded with ``seed + trial number``.

    Why: workers each hold their own sampler object; seeded once per process, two workers
    would draw the same random start-up points. Seeding per trial number makes every trial's
    draw reproducible from the study's history and different from every other trial's.
    """

    def __init__(self, factory: Callable[[int], BaseSampler], seed: int):
        self._factory, self._seed = factory, seed
        self._inner = factory(seed)

    def before_trial(self, study, trial) -> None:
        self._inner = self._factory(self._seed + trial.number)
        self._inner.before_trial(study, trial)

    def infer_relative_search_space(self, study, trial):
        return self._inner.infer_relative_search_space(study, trial)

    def sample_relative(self, study, trial, search_space):
        return self._inner.sample_relative(study, trial, search_space)

    def sample_independent(self, study, trial, param_name, param_distribution):
        return self._inner.sample_independent(study, trial, param_name, param_distribution)

    def after_trial(self, study, trial, state, values) -> None:
        self._inner.after_trial(study, trial, state, values)

    def reseed_rng(self) -> None:
        """Seeds come from trial numbers; nothing to reseed."""


def make_optuna_sampler(spec: str, budget: SweepBudget, seed: int) -> BaseSampler:
    """``tpe`` (constant liar, so parallel workers spread out) or ``random``; seeded per trial."""
    if spec == "tpe":
        return TrialSeededSampler(
            lambda s: TPESampler(n_startup_trials=budget.startup_trials, seed=s, multivariate=True),
            seed,
        )
    if spec == "random":
        return TrialSeededSampler(lambda s: RandomSampler(seed=s), seed)
    raise ConfigError(f"unknown sampler {spec!r} (known: {', '.join(OPTUNA_SAMPLERS)})")


STUDY_PREFIX = "quadmimic/sweep/"


@dataclass(frozen=True)
class SweepSetup:
    """A study's definition, preset, base config (clips, budget, backend), target and methods.

    Stored in the study's user attributes, so reports and retraining rebuild every trial's
    config from the study alone.
    """

    definition: SweepDefinition
    preset: str
    base: TrainConfig
    trials: int
    pruner: str
    sampler: str

    @property
    def budget(self) -> SweepBudget:
        return self.definition.budget(self.preset)

    def config(self, params: dict[str, float], seed: int | None = None) -> TrainConfig:
        """The training config of ``params`` (and ``seed``; default: the definition's)."""
        overrides: dict[str, Any] = dict(self.definition.overrides(params))
        if seed is not None:
            overrides["seed"] = seed
        return train_config(to_dict(self.base), overrides)

    def default_study_name(self) -> str:
        b = self.base
        return (
            f"{STUDY_PREFIX}{self.definition.name}/{self.preset}/{b.clips}/it{b.iterations}/"
            f"{b.backend}"
        )

    def attrs(self) -> dict[str, Any]:
        return {
            "sweep": self.definition.name,
            "preset": self.preset,
            "base_config": json.dumps(to_dict(self.base), sort_keys=True),
            "base_key": config_hash(self.base),
            "pruner": self.pruner,
            "sampler": self.sampler,
        }

    def make_pruner(self) -> optuna.pruners.BasePruner:
        return make_pruner(self.pruner, self.budget, self.base.eval.interval)

    def make_optuna_sampler(self) -> BaseSampler:
        return make_optuna_sampler(self.sampler, self.budget, self.definition.sampler_seed)


def make_setup(
    name: str,
    preset_name: str = "smoke",
    clips: str | None = None,
    iterations: int | None = None,
    trials: int | None = None,
    pruner: str | None = None,
    sampler: str | None = None,
    backend: str = "mujoco",
) -> SweepSetup:
    """The base config of every trial: the preset's settings with the sweep's budget on top."""
    from quadmimic.experiments.catalog import preset

    definition = sweep_definition(name)
    p = preset(preset_name)
    budget = definition.budget(preset_name)
    iterations = iterations or budget.iterations
    overrides = {**dict(p.overrides), **dict(budget.overrides)}
    # Capped at the budget so that every trial reports to the pruner at least once.
    overrides["eval.interval"] = min(int(overrides.get("eval.interval", iterations)), iterations)
    overrides.update({"seed": definition.seed, "backend": backend})
    base = train_config(
        {"clips": clips or p.clip_set("train"), "iterations": iterations}, overrides
    )
    setup = SweepSetup(
        definition,
        preset_name,
        base,
        trials or budget.trials,
        pruner or definition.pruner,
        sampler or definition.sampler,
    )
    setup.make_pruner()  # a bad name fails here, before any study is touched
    setup.make_optuna_sampler()
    return setup


def setup_from_attrs(attrs: dict[str, Any], trials: int | None = None) -> SweepSetup:
    """The setup a stored study was created with (``trials``: default the preset's)."""
    if "sweep" not in attrs:
        raise ConfigError("this study is not a quadmimic sweep (no 'sweep' attribute)")
    definition = sweep_definition(attrs["sweep"])
    return SweepSetup(
        definition,
        attrs["preset"],
        train_config(json.loads(attrs["base_config"])),
        trials or definition.budget(attrs["preset"]).trials,
        attrs["pruner"],
        attrs["sampler"],
    )
