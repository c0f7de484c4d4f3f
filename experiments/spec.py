"""Experiments as data: variants × seeds × a preset's budget × evaluations.

An :class:`Experiment` names the training variants it compares (dotted overrides of the
baseline :class:`~quadmimic.agents.config.TrainConfig`) and the evaluations it needs. A
:class:`Preset` fixes the budget and which clip set plays each role (``train``,
``validation``, ``star``, ``multi_jump``; ``real`` is the same set under every preset).
Expanding an experiment under a preset gives cells, one per (variant, seed); a cell's
training run is addressed by its config's hash, so two
experiments that ask for the same training share one run.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from quadmimic.envs.config import require
from quadmimic.experiments.verdict import Finding

CLIP_ROLES = ("train", "validation", "star", "multi_jump", "real", "real_train", "real_heldout")
GRID_AXES = ("frictions", "pushes", "latencies_ms")
"""The :class:`Evaluation` fields a :class:`Budget` may replace."""
FIXED_CLIP_SETS = {"real": "real", "real_train": "real_train", "real_heldout": "real_heldout"}
"""Roles played by the same clip set under every preset (a preset may still name its own):
``real``, the real motion files (:mod:`quadmimic.assets.motions.real`), and its fixed split
into training and held-out clips."""


def by_name(*items: Any) -> dict[str, Any]:
    """``{item.name: item}`` in order: a catalogue of presets, experiments or sweeps."""
    out = {item.name: item for item in items}
    require(len(out) == len(items), f"two entries share a name: {[i.name for i in items]}")
    return out


def _frozen_items(mapping: Mapping[str, Any] | tuple) -> tuple[tuple[str, Any], ...]:
    items = mapping.items() if isinstance(mapping, Mapping) else mapping
    return tuple(sorted((str(k), v) for k, v in items))


@dataclass(frozen=True)
class Variant:
    """One training setting of an experiment."""

    name: str
    """Short name: the report's column and the cell's label."""
    label: str
    """Legend label of figures (the part before ``:`` names the variant in tables)."""
    overrides: tuple[tuple[str, Any], ...] = ()
    """Dotted overrides of the baseline ``TrainConfig`` (a mapping is accepted)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "overrides", _frozen_items(self.overrides))


@dataclass(frozen=True)
class Evaluation:
    """Evaluate each cell's policy on a clip role, at frictions, on backends, at checkpoints."""

    name: str
    """Names the evaluation's tags (``<name>-<backend>-mu<friction>-iter<checkpoint>``)."""
    clips: str = "train"
    """The clip role (:data:`CLIP_ROLES`); the preset says which clip set plays it."""
    frictions: tuple[float | None, ...] = (None,)
    """Ground frictions; None is the training friction."""
    pushes: tuple[float, ...] = (0.0,)
    """Push magnitudes (m/s) to evaluate at, with seeded directions and times
    (:func:`~quadmimic.agents.evaluate.disturbances`); 0 is none."""
    latencies_ms: tuple[float, ...] = (0.0,)
    """Action latencies (ms, whole control steps) to evaluate at; 0 is none."""
    backends: tuple[str, ...] = ("train",)
    """``"train"``: the backend the cell trained on; ``"all"``: one installed backend per
    physics engine (:func:`~quadmimic.envs.backends.engine_backends`)."""
    checkpoints: tuple[float, ...] = (1.0,)
    """Fractions of the training budget (1.0: the final policy); the latest checkpoint at or
    before each is used."""
    record: int = 0
    """How many clips of the role (the first ones) to store rollouts of, for Rerun."""

    def __post_init__(self) -> None:
        require(self.record >= 0, f"evaluation {self.name}: record must be >= 0")
        require(self.clips in CLIP_ROLES, f"evaluation {self.name}: unknown role {self.clips!r}")
        require(
            all(0.0 < c <= 1.0 for c in self.checkpoints),
            f"evaluation {self.name}: checkpoints are fractions in (0, 1]",
        )
        require(
            all(v >= 0 for v in (*self.pushes, *self.latencies_ms)),
            f"evaluation {self.name}: pushes and latencies are >= 0",
        )


@dataclass(frozen=True)
class Budget:
    """One experiment's own budget inside a preset: iterations, clip sets, config keys."""

    iterations: int
    """Training iterations of the experiment's cells."""
    clips: tuple[tuple[str, str], ...] = ()
    """Role -> clip set for the roles that differ from the preset's (a mapping is accepted)."""
    overrides: tuple[tuple[str, Any], ...] = ()
    """Dotted config keys on top of the preset's (e.g. a denser checkpoint interval)."""
    grid: tuple[tuple[str, tuple[float, ...]], ...] = ()
    """Evaluation axes that differ from the experiment's, by :class:`Evaluation` field
    (``frictions``, ``pushes``, ``latencies_ms``; a mapping is accepted): a smaller grid at
    a smaller scale."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "clips", _frozen_items(self.clips))
        object.__setattr__(self, "overrides", _frozen_items(self.overrides))
        object.__setattr__(self, "grid", _frozen_items(self.grid))
        bad_axes = [a for a, _ in self.grid if a not in GRID_AXES]
        require(not bad_axes, f"budget: unknown grid axes {bad_axes} (known: {GRID_AXES})")
        unknown = [r for r, _ in self.clips if r not in CLIP_ROLES]
        require(not unknown, f"budget: unknown clip roles {unknown}")
        require(
            isinstance(self.iterations, int) and self.iterations >= 1,
            f"budget: iterations must be an int >= 1, got {self.iterations!r}",
        )


@dataclass(frozen=True)
class Preset:
    """Budget and clip sets of a scale of run (smoke, nightly, paper)."""

    name: str
    """``--preset NAME``."""
    description: str
    """One line for ``bench list``."""
    clips: tuple[tuple[str, str], ...]
    """Role -> clip set (a mapping is accepted): every role of :data:`CLIP_ROLES`."""
    iterations: int
    """Training iterations of every cell."""
    seeds: int = 1
    """Seeds per variant, unless ``--seeds`` says otherwise."""
    overrides: tuple[tuple[str, Any], ...] = ()
    """Dotted overrides of every cell's config (envs, batch, evaluation interval)."""
    budgets: tuple[tuple[str, Budget], ...] = ()
    """Experiment name -> its own :class:`Budget` (a mapping is accepted); experiments not
    named train ``iterations`` on the preset's clip sets."""
    recipe: str = "paper"
    """The training recipe ``bench run`` and ``bench report`` use unless ``--recipe`` says
    otherwise."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "clips", _frozen_items(self.clips))
        object.__setattr__(self, "overrides", _frozen_items(self.overrides))
        object.__setattr__(self, "budgets", _frozen_items(self.budgets))
        roles = dict(self.clips)
        missing = [r for r in CLIP_ROLES if r not in roles and r not in FIXED_CLIP_SETS]
        require(not missing, f"preset {self.name}: no clip set for roles {missing}")
        require(self.iterations >= 1 and self.seeds >= 1, f"preset {self.name}: bad budget")
        require(
            all(isinstance(b, Budget) for _, b in self.budgets),
            f"preset {self.name}: budgets must be Budget values",
        )

    def budget(self, experiment: str) -> Budget:
        """The budget of ``experiment``: its own, or the preset's iterations and clips."""
        return dict(self.budgets).get(experiment) or Budget(self.iterations)

    def clip_set(self, role: str, experiment: str | None = None) -> str:
        """The clip set playing ``role`` (for ``experiment``, if its budget names one; the
        fixed sets of :data:`FIXED_CLIP_SETS` unless the preset names its own)."""
        own = dict(self.budget(experiment).clips) if experiment else {}
        return own.get(role) or {**FIXED_CLIP_SETS, **dict(self.clips)}[role]


# The kinds of "here:" summary ``bench report`` writes (quadmimic.reports.report.SUMMARIES):
REPORT_SUMMARIES = (
    "success",  # survived / tracked share of the training clips per variant
    "jump_tracking",  # CoM height on the jump clip at each checkpoint of "multi_jump"
    "star_frictions",  # the "star" evaluations per friction: episode end, CoM error, paths
    "sampling",  # failed clips at the last evaluation and the episodic reward per variant
    "generalisation",  # training clips, the "validation" set and the "star" trace
    "cross_backend",  # every "train" evaluation as trained-on x evaluated-on
    "robustness",  # tracked / survived share over friction x push x latency, per backend
)


@dataclass(frozen=True)
class ReportSpec:
    """How ``bench report`` presents an experiment: a new experiment picks these, nothing in
    the report keys on experiment names."""

    summary: str = "success"
    """The kind of the section's "here:" line, with the figures and tables that belong to it
    (one of :data:`REPORT_SUMMARIES`)."""
    training_curves: bool = True
    """The reward and failed-clips curves of every variant (paper Fig. 10's layout): they say
    something wherever the variants differ in how they train."""
    type_table: bool = True
    """Survived / tracked per motion type of the training clips at the final checkpoint, one
    column per variant; off where the experiment is about other clips (the star trace) or
    other engines."""

    def __post_init__(self) -> None:
        require(
            self.summary in REPORT_SUMMARIES,
            f"report summary {self.summary!r} is not one of {', '.join(REPORT_SUMMARIES)}",
        )


@dataclass(frozen=True)
class Experiment:
    """One analysis: the variants it compares, what it evaluates and how it is reported."""

    name: str
    """``bench run NAME``."""
    title: str
    """The report section's heading."""
    paper_claim: str
    """What the paper found, set beside what was measured here."""
    variants: tuple[Variant, ...]
    """The training settings compared."""
    evaluations: tuple[Evaluation, ...] = ()
    """What each variant's policy is evaluated on."""
    train_backends: tuple[str, ...] = ("default",)
    """Engines to train each variant on; ``"default"``: the ``--backend`` of ``bench run``."""
    report: ReportSpec = field(default_factory=ReportSpec)
    """How the report presents it."""
    findings: tuple[Finding, ...] = ()
    """The claims it decides, each with its metric, side and rule (the verdict table)."""
    in_all: tuple[str, ...] | None = None
    """The presets whose ``bench run all`` includes it (None: every preset); an experiment
    added after a preset's budget was measured names the presets it fits in, and is run
    elsewhere by name."""

    def __post_init__(self) -> None:
        names = [v.name for v in self.variants]
        require(len(names) == len(set(names)), f"experiment {self.name}: duplicate variants")
        require(bool(self.variants), f"experiment {self.name}: no variants")
        for finding in self.findings:
            compared = [finding.variant] + ([finding.baseline] if finding.baseline else [])
            unknown = [v for v in compared if v not in names]
            require(
                not unknown,
                f"experiment {self.name}, finding {finding.name}: unknown variants {unknown}",
            )
