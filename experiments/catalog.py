"""The paper's analyses and the presets they run at (``bench list`` prints this)."""

from __future__ import annotations

from quadmimic.envs.config import ConfigError
from quadmimic.envs.randomization import RANDOMIZED
from quadmimic.experiments.spec import (
    Budget,
    Evaluation,
    Experiment,
    Preset,
    ReportSpec,
    Variant,
    by_name,
)
from quadmimic.experiments.verdict import Finding

SMOKE_OVERRIDES = {
    "num_envs": 8,
    "ppo.n_steps": 16,
    "ppo.batch_size": 64,
    "ppo.n_epochs": 2,
    "eval.interval": 2,
    "checkpoint_every": 1,
}

# The findings preset's budget table: iterations and training clips per experiment, chosen
# so that every finding gets 3 seeds per variant within 2.5 h on 2 cores with --workers 2
# (the estimate and its arithmetic: README, "The findings preset"). The four experiments on
# the `findings` set share their cells: ours serves action_prior, friction_sweep, ams and
# diverse.
FINDINGS_BUDGETS = {
    # 20 jump clips to learn jumping from; checkpoints every 10 % for the early one (Fig. 7's
    # 22k of 240k iterations); evaluated on a held-out clip of five jumps (multi_jump).
    "obs_window": Budget(300, {"train": "findings:jump"}, {"checkpoint_every": 30}),
    # PyBullet on one core trains 200 envs at ~560 env steps/s, 7x slower than MuJoCo: the
    # 2x2 matrix gets the 19-clip set and 100 iterations.
    "sim2sim": Budget(100, {"train": "nightly"}),
}
FINDINGS_CLIPS = {
    "train": "findings",
    "validation": "validation:random_mixed",
    "star": "validation:star",
    "multi_jump": "nightly:jump_000",  # five jumps in 10 s, not in any findings training set
}

ROBUSTNESS_SMOKE_GRID = {
    "frictions": (0.3, 1.5),
    "pushes": (0.0, 1.0),
    "latencies_ms": (0.0, 20.0),
}

PRESETS: dict[str, Preset] = by_name(
    Preset(
        "smoke",
        "seconds per cell: CI and the README's first command",
        clips={
            "train": "smoke",
            "validation": "smoke",
            "star": "smoke:random_mixed",  # no 4 s star exists: a mixed clip stands in
            "multi_jump": "smoke:jump",
        },
        iterations=4,
        overrides=SMOKE_OVERRIDES,
        # The corners of the grid only: 2 x 2 x 2 evaluations of the 4 s star stand-in per
        # variant and backend (32 in all, about a second each).
        budgets={"robustness": Budget(4, grid=ROBUSTNESS_SMOKE_GRID)},
    ),
    Preset(
        "findings-smoke",
        "the findings preset's grid and verdicts at smoke budgets: seconds per cell (tests)",
        clips={
            **FINDINGS_CLIPS,
            "train": "smoke",
            "validation": "smoke",
            "star": "smoke:random_mixed",
            "multi_jump": "smoke:jump",
        },
        iterations=4,
        seeds=3,
        overrides=SMOKE_OVERRIDES,
        budgets={
            "obs_window": Budget(4, {"train": "smoke:jump"}),
            "sim2sim": Budget(2, {"train": "smoke:trot"}),
            "robustness": Budget(4, grid=ROBUSTNESS_SMOKE_GRID),
        },
        recipe="tracking",
    ),
    Preset(
        "nightly",
        "the nightly CI: every analysis on the reduced clip set within 60 min on 2 cores",
        clips={
            "train": "nightly",
            "validation": "validation:random_mixed",
            "star": "validation:star",
            "multi_jump": "nightly:jump",
        },
        iterations=300,
        overrides={"eval.interval": 60, "checkpoint_every": 30},
    ),
    Preset(
        "findings",
        "every finding decided: 3 seeds per variant, a verdict each, 2.5 h on 2 cores with "
        "--workers 2",
        clips=FINDINGS_CLIPS,
        iterations=300,
        seeds=3,
        # One physics thread per worker: the throughput the estimate rests on was measured so,
        # and two workers of two threads each would share the 2 cores.
        overrides={"task.sim.num_threads": 1, "checkpoint_every": 100},
        budgets=FINDINGS_BUDGETS,
        recipe="tracking",
    ),
    Preset(
        "paper",
        "the paper's scale: 701 clips, AMS every 200 iterations, 3 seeds (days on 2 cores)",
        clips={
            "train": "paper",
            "validation": "validation:random_mixed",
            "star": "validation:star",
            "multi_jump": "paper:jump",
        },
        iterations=20_000,
        seeds=3,
        overrides={"eval.interval": 200, "checkpoint_every": 500},
    ),
)

OURS = Variant("ours", "ours: past+future window, offsets from nominal, AMS")
ACTION_PRIOR = Variant(
    "action_prior", "offsets from the reference", {"env": "a1_imitation_action_prior"}
)
TRAIN_SET = Evaluation("train", clips="train")
# The paper's friction finding is the push-0, latency-0 row of this grid (on the same star
# evaluations friction_sweep stores, so they are run once).
ROBUSTNESS_GRID = Evaluation(
    "star",
    clips="star",
    frictions=(0.3, 0.8, 1.5),
    pushes=(0.0, 0.5, 1.0),
    latencies_ms=(0.0, 20.0, 40.0),
    backends=("all",),
)

ROBUSTNESS = Experiment(
    "robustness",
    "Robustness: trained with and without domain randomisation, on a disturbance grid",
    "Sec. V-B: trained at friction 0.8 without randomisation, ours completes the star "
    "trace at 0.3 and 1.5 (the grid's push-0, latency-0 row); not in the paper: pushes, "
    "latency and randomised training",
    variants=(
        OURS,
        Variant(
            "randomized",
            "randomized: friction, mass, gains, motors, latency, noise, pushes",
            RANDOMIZED,
        ),
    ),
    evaluations=(ROBUSTNESS_GRID,),
    report=ReportSpec(summary="robustness", training_curves=False, type_table=False),
    # The nightly and findings budgets were measured without it: there it runs by name.
    in_all=("smoke",),
)
EXPERIMENTS: dict[str, Experiment] = by_name(
    Experiment(
        "obs_window",
        "Observation window: past + future reference vs the current frame only",
        "Fig. 7 (Sec. V-A): with the past+future window the CoM height of a five-jump clip "
        "is tracked better already at iteration 22k; at 240k ours tracks all five jumps "
        "while the current-frame policy misses the last one",
        variants=(
            OURS,
            Variant(
                "current_frame",
                "current reference frame only",
                {"env": "a1_imitation_current_frame"},
            ),
        ),
        evaluations=(
            TRAIN_SET,
            Evaluation("multi_jump", clips="multi_jump", checkpoints=(0.1, 1.0), record=1),
        ),
        report=ReportSpec(summary="jump_tracking"),
        findings=(
            Finding(
                "early",
                "the window tracks the jumps' CoM height better early in training",
                "jump_height_error",
                "ours",
                "current_frame",
                direction="less",
                checkpoint=0.1,
            ),
            Finding(
                "final",
                "the window tracks all jumps at the end; the current frame misses one",
                "jump_height_error",
                "ours",
                "current_frame",
                direction="less",
            ),
        ),
    ),
    Experiment(
        "action_prior",
        "Action space: offsets from the nominal pose vs offsets from the reference",
        "Sec. V-B: without the action prior (offsets from the nominal pose) the policy is "
        "much more robust; both trained at friction 0.8 (robustness: friction_sweep)",
        variants=(
            OURS,
            ACTION_PRIOR,
        ),
        evaluations=(TRAIN_SET,),
        findings=(
            Finding(
                "training_clips",
                "offsets from the nominal pose are more robust (here: at the training μ 0.8)",
                "train_tracked",
                "ours",
                "action_prior",
            ),
        ),
    ),
    Experiment(
        "friction_sweep",
        "Friction robustness of both action spaces on the star trace",
        "Fig. 9 (Sec. V-B): trained at friction 0.8, evaluated at 0.3 and 1.5 on the star "
        "trace, ours completes it; the action-prior policy has larger tracking errors and "
        "even ends early",
        variants=(
            OURS,
            ACTION_PRIOR,
        ),
        evaluations=(Evaluation("star", clips="star", frictions=(0.3, 0.8, 1.5), record=1),),
        report=ReportSpec(summary="star_frictions", training_curves=False, type_table=False),
        findings=(
            Finding(
                "completion",
                "at unseen μ 0.3 and 1.5 ours completes the star; the action prior ends early",
                "star_completion",
                "ours",
                "action_prior",
                frictions=(0.3, 1.5),
            ),
            Finding(
                "com_error",
                "at unseen μ 0.3 and 1.5 the action prior has larger tracking errors",
                "star_com_error",
                "ours",
                "action_prior",
                direction="less",
                frictions=(0.3, 1.5),
            ),
        ),
    ),
    Experiment(
        "ams",
        "Adaptive Motion Sampling vs uniform (and prioritized) sampling",
        "Fig. 10 (Sec. V-C): AMS has a slightly lower average episodic reward (it samples "
        "harder clips more often) but far fewer failed clips out of 701 than uniform",
        variants=(
            OURS,
            Variant("uniform", "uniform sampling", {"sampler.name": "uniform"}),
            Variant("prioritized", "failure-prioritized sampling", {"sampler.name": "prioritized"}),
        ),
        evaluations=(TRAIN_SET,),
        report=ReportSpec(summary="sampling"),
        findings=(
            Finding(
                "failed_at_end",
                "AMS fails on far fewer training clips than uniform sampling",
                "failed_clips",
                "ours",
                "uniform",
                direction="less",
            ),
            Finding(
                "failed_over_training",
                "AMS fails on fewer clips throughout training (Fig. 10, bottom)",
                "failed_clips_mean",
                "ours",
                "uniform",
                direction="less",
            ),
            Finding(
                "reward",
                "AMS has a slightly lower average episodic reward (Fig. 10, top)",
                "episode_reward",
                "ours",
                "uniform",
                direction="less",
            ),
        ),
    ),
    Experiment(
        "diverse",
        "One policy for the whole clip set",
        "Sec. IV-B: one policy (AMS) tracks all 701 clips and ≈ 90 % of the 47 long random "
        "mixed validation clips; the 40 s star trace is tracked to its end although "
        "training episodes are 10 s",
        variants=(OURS,),
        evaluations=(
            TRAIN_SET,
            Evaluation("validation", clips="validation"),
            Evaluation("star", clips="star", record=1),
            Evaluation("real_train", clips="real_train"),
            Evaluation("real_heldout", clips="real_heldout"),
        ),
        report=ReportSpec(summary="generalisation", training_curves=False),
        findings=(
            Finding(
                "training_set",
                "one policy tracks all training clips (read: at least 95 % survived)",
                "train_survived",
                "ours",
                threshold=0.95,
            ),
            Finding(
                "validation",
                "≈ 90 % of the long validation clips (read: at least 85 % survived)",
                "validation_survived",
                "ours",
                threshold=0.85,
            ),
        ),
    ),
    Experiment(
        "sim2sim",
        "Sim-to-sim: trained on one physics engine, evaluated on the other",
        "not in the paper (it trains in RaiSim only); here: whether success carries over "
        "between MuJoCo's soft contacts and PyBullet's rigid ones",
        variants=(OURS,),
        evaluations=(Evaluation("train", clips="train", backends=("all",)),),
        train_backends=("mujoco", "pybullet"),
        report=ReportSpec(summary="cross_backend", training_curves=False, type_table=False),
        findings=(
            Finding(
                "transfer",
                "not in the paper; here: a policy keeps its survived share on the other engine "
                "(loses under 10 points)",
                "transfer_gap",
                "ours",
                threshold=-0.10,
            ),
        ),
    ),
    ROBUSTNESS,
)

ALL = "all"


def experiment_names(name: str, preset_name: str | None = None) -> list[str]:
    """``all`` → every experiment (of ``preset_name``'s ``all``, if given: see
    :attr:`Experiment.in_all`); else the one named (ConfigError with the known ones)."""
    if name == ALL:
        return [
            n
            for n, e in EXPERIMENTS.items()
            if preset_name is None or e.in_all is None or preset_name in e.in_all
        ]
    if name not in EXPERIMENTS:
        raise ConfigError(f"unknown experiment {name!r} (known: {', '.join([*EXPERIMENTS, ALL])})")
    return [name]


def preset(name: str) -> Preset:
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})")
    return PRESETS[name]
