"""Model cards of the zoo's policies: facts and evaluation figures written by code, never typed.

:func:`evaluate_card` evaluates an exported policy (``policy.onnx`` + ``policy.json``) the
way ``bench eval --policy`` does, on

- its own training clips (the spec's clip set; skipped when that needs the real files and
  they are absent);
- ``validation``: the 47 random-mixed clips and the star trace it never trained on;
- the star trace (``validation:star``) at μ 0.3, 0.8 and 1.5;
- ``real``: the 15 real clips, each labelled with its split (``real_train`` / ``real_heldout``),
  when the real motion files are present (else the card says they were not evaluated);

:func:`build_card` adds what the spec says about the training (recipe, clips, iteration,
seed, env steps), the training clip set's content hash and the facts only the person who
trained it knows (:class:`TrainingFacts`: the command, wall time, machine). ``card.json``
keeps every figure at full precision; ``MODEL_CARD.md`` is :func:`render_card` of it, so the
test that re-evaluates a few clips against ``card.json`` also holds the page to the file.
"""

from __future__ import annotations

import hashlib
import json
import math
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadmimic.agents.onnx_policy import evaluate_exported
from quadmimic.agents.policy_spec import POLICY_FILE, load_spec
from quadmimic.agents.zoo import working_copy
from quadmimic.assets.policies import CARD_FILE, CARD_MARKDOWN
from quadmimic.assets.storage import write_atomic
from quadmimic.assets.stored import read_json
from quadmimic.assets.validation import ConfigError, require

CARD_FORMAT = "quadmimic-model-card"
CARD_VERSION = 1
VALIDATION = "validation"
STAR = "validation:star"
STAR_FRICTIONS = (0.3, 0.8, 1.5)
REAL = "real"
ROW_FIELDS = (
    *("clip", "motion_type", "survived", "tracked", "end_time_s"),
    *("com_error_mean", "orientation_error_mean", "feet_error_mean"),
)
"""The per-clip figures a card keeps (of the evaluation's per-clip table)."""


@dataclass(frozen=True)
class TrainingFacts:
    """What the files cannot say about how a policy was trained."""

    command: str
    """The command that trained it, as run."""
    wall_s: float
    """Wall time of the training, seconds."""
    machine: str
    """Where it trained (cores, load)."""
    date: str
    """When (YYYY-MM-DD)."""
    notes: str = ""
    """Anything else worth knowing, in words (figures belong to the evaluation)."""

    def __post_init__(self) -> None:
        for name in ("command", "machine", "date"):
            value = getattr(self, name)
            require(isinstance(value, str) and value.strip() != "", f"training.{name}: empty")
        number = isinstance(self.wall_s, (int, float)) and not isinstance(self.wall_s, bool)
        require(
            number and math.isfinite(self.wall_s) and self.wall_s > 0,
            f"training.wall_s must be a positive number of seconds, got {self.wall_s!r}",
        )
        require(isinstance(self.notes, str), "training.notes must be text")

    @classmethod
    def from_dict(cls, data: Any, where: str) -> TrainingFacts:
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: the training facts must be a JSON object")
        unknown = sorted(set(data) - set(cls.__dataclass_fields__))
        if unknown:
            raise ConfigError(f"{where}: unknown training fact(s) {', '.join(unknown)}")
        required = ("command", "wall_s", "machine", "date")
        missing = [name for name in required if name not in data]
        if missing:
            raise ConfigError(f"{where}: missing training fact(s) {', '.join(missing)}")
        try:
            return cls(**data)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None


def clip_row(row) -> dict[str, Any]:
    """A per-clip table row as the card keeps it: plain JSON values, full precision."""
    out: dict[str, Any] = {}
    for field in ROW_FIELDS:
        value = row[field]
        if field in ("survived", "tracked"):
            out[field] = bool(value)
        elif field in ("clip", "motion_type"):
            out[field] = str(value)
        else:
            out[field] = float(value)
    return out


def _rows(per_clip) -> list[dict[str, Any]]:
    return [clip_row(row) for _, row in per_clip.iterrows()]


def _counts(rows: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "clips": len(rows),
        "survived": sum(r["survived"] for r in rows),
        "tracked": sum(r["tracked"] for r in rows),
        "com_error_mean": float(np.mean([r["com_error_mean"] for r in rows])),
    }


def evaluate_card(policy_path: Path | str, real: bool | None = None) -> dict[str, Any]:
    """The card's evaluations of the exported ``policy_path`` (run on a copy in a temporary
    folder, so its own folder gets no tables). ``real``: evaluate the real clips (None: when
    their files are present)."""
    from quadmimic.assets.motions import real as real_motions

    real = real_motions.available() if real is None else real
    with tempfile.TemporaryDirectory(prefix="quadmimic_card_") as tmp:
        policy = working_copy(Path(policy_path).parent, Path(tmp))
        config = load_spec(policy).config
        friction = config.task.sim.friction
        training = None
        if real or not _needs_real(config.clips):
            _, result = evaluate_exported(policy, clips=config.clips, tag="training")
            training = {
                "set": config.clips,
                "friction": friction,
                **_counts(_rows(result.per_clip)),
                "by_type": result.by_type.reset_index().to_dict(orient="records"),
                "per_clip": _rows(result.per_clip),
            }
        _, validation = evaluate_exported(policy, clips=VALIDATION, tag="validation")
        rows = _rows(validation.per_clip)
        star = {}
        for mu in STAR_FRICTIONS:
            _, result = evaluate_exported(policy, clips=STAR, friction=mu, tag=f"star-mu{mu:g}")
            star[f"{mu:g}"] = _rows(result.per_clip)[0]
        evaluations: dict[str, Any] = {
            "training": training,
            "validation": {
                "set": VALIDATION,
                "friction": friction,
                **_counts(rows),
                "by_type": validation.by_type.reset_index().to_dict(orient="records"),
                "per_clip": rows,
            },
            "star": {"set": STAR, "frictions": star},
        }
        if real:
            _, result = evaluate_exported(policy, clips=REAL, tag="real")
            split = {n: s for s, names in real_motions.SPLITS.items() for n in names}
            rows = [{**r, "split": split.get(r["clip"], "")} for r in _rows(result.per_clip)]
            evaluations["real"] = {
                "set": REAL,
                "friction": friction,
                **{s: _counts([r for r in rows if r["split"] == s]) for s in real_motions.SPLITS},
                "per_clip": rows,
            }
        else:
            evaluations["real"] = None
    return evaluations


def _needs_real(spec: str) -> bool:
    """Whether clip set ``spec`` names the real clips (which need their files)."""
    from quadmimic.assets.motions import real as real_motions

    parts = (p.strip().split("*")[0].split(":")[0] for p in spec.split("+"))
    return any(p == real_motions.REAL_DATASET or p in real_motions.SPLITS for p in parts)


def clip_set_sha256(spec: str) -> tuple[int, str]:
    """(clips, SHA-256) of clip set ``spec``'s content: every clip's name, type, rate,
    sampling weight and frames, in order (two builds of the same set hash the same)."""
    from quadmimic.assets.motions.clipsets import load_clip_set

    digest = hashlib.sha256()
    clips = load_clip_set(spec)
    for clip in clips:
        head = [clip.name, clip.motion_type, clip.fps, int(clip.info.get("sampling_weight", 1))]
        digest.update(json.dumps(head).encode())
        for array in (clip.root_pos, clip.root_quat, clip.joint_pos):
            digest.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
    return len(clips), digest.hexdigest()


def build_card(
    name: str, policy_path: Path | str, facts: TrainingFacts, evaluations: dict[str, Any]
) -> dict[str, Any]:
    """The whole card of zoo policy ``name`` (the JSON :func:`render_card` renders)."""
    exported = load_spec(policy_path)
    config, run = exported.config, exported.spec.get("run", {})
    clips, clips_sha = clip_set_sha256(config.clips)
    iteration = int(run.get("iteration", 0))
    return {
        "format": CARD_FORMAT,
        "version": CARD_VERSION,
        "name": name,
        "policy": {
            "onnx_sha256": exported.spec["onnx"]["sha256"],
            "precision": exported.precision,
            "recipe": config.recipe,
            "seed": config.seed,
            "backend": config.backend,
            "config_hash": run.get("config_hash"),
            "run": run.get("path"),
            "iteration": iteration,
            "env_steps": iteration * config.steps_per_iteration,
            "train_clips": config.clips,
            "train_clips_count": clips,
            "train_clips_sha256": clips_sha,
        },
        "training": asdict(facts),
        "evaluations": evaluations,
    }


def write_card(folder: Path | str, card: dict[str, Any]) -> tuple[Path, Path]:
    """``card.json`` and ``MODEL_CARD.md`` (rendered from it) into ``folder``."""
    folder = Path(folder)
    data = write_atomic(folder / CARD_FILE, json.dumps(card, indent=1) + "\n")
    page = write_atomic(folder / CARD_MARKDOWN, render_card(card))
    return data, page


def read_card(folder: Path | str) -> dict[str, Any]:
    """The ``card.json`` of ``folder``, checked to be a card of this version."""
    path = Path(folder) / CARD_FILE
    card = read_json(path, "model card")
    if card.get("format") != CARD_FORMAT or card.get("version") != CARD_VERSION:
        raise ConfigError(f"{path}: not a {CARD_FORMAT} version {CARD_VERSION} file")
    return card


def summary_line(card: dict[str, Any]) -> str:
    """What the policy tracks and what not, in one sentence made from the figures."""
    ev = card["evaluations"]
    v = ev["validation"]
    star = ev["star"]["frictions"]
    tracked_mu = [mu for mu, row in star.items() if row["tracked"]]
    train = ev.get("training")
    parts = [
        f"tracks {train['tracked']} of its {train['clips']} training clips (survives "
        f"{train['survived']})"
        if train
        else "was not evaluated on its training clips (the real motion files were absent)",
        f"{v['tracked']} of {v['clips']} validation clips (survives {v['survived']})",
        "tracks the 40 s star at μ " + ", ".join(tracked_mu)
        if tracked_mu
        else "does not track the 40 s star at any of μ " + ", ".join(star),
    ]
    real = ev.get("real")
    if real is None:
        parts.append("not evaluated on the real clips (their files were absent)")
    else:
        rows = real["per_clip"]
        parts.append(
            f"tracks {sum(r['tracked'] for r in rows)} of {len(rows)} real clips "
            f"(survives {sum(r['survived'] for r in rows)})"
        )
    return "; ".join(parts) + "."


def _yes(value: bool) -> str:
    return "yes" if value else "no"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


def _clip_cells(row: dict[str, Any]) -> list[str]:
    return [
        row["clip"],
        row["motion_type"],
        _yes(row["survived"]),
        _yes(row["tracked"]),
        f"{row['end_time_s']:.2f}",
        f"{row['com_error_mean']:.3f}",
        f"{row['orientation_error_mean']:.3f}",
        f"{row['feet_error_mean']:.3f}",
    ]


CLIP_HEADER = [
    *("clip", "motion type", "survived", "tracked", "ended at (s)"),
    *("CoM error (m)", "orientation error (rad)", "feet error (m)"),
]
BY_TYPE_COLUMNS = (
    *("clips", "survived", "tracked", "survived_rate", "tracked_rate"),
    *("com_error_mean", "orientation_error_mean", "feet_error_mean"),
)


def render_card(card: dict[str, Any]) -> str:
    """``MODEL_CARD.md`` of ``card`` (tables at 3 decimals, as ``bench eval`` prints)."""
    p, t, ev = card["policy"], card["training"], card["evaluations"]
    name = card["name"]
    lines = [
        f"# Model card: `zoo:{name}`",
        "",
        f"Generated by `bench zoo card` from an evaluation of this folder's `{POLICY_FILE}`; "
        "do not edit by hand (a test re-evaluates clips against `card.json`).",
        "",
        f"**In short:** it {summary_line(card)}",
        "",
        "## Training",
        "",
        f"- command: `{t['command']}`",
        f"- recipe: `{p['recipe']}`, seed {p['seed']}, backend {p['backend']}",
        f"- clip set: `{p['train_clips']}` ({p['train_clips_count']} clips, content SHA-256 "
        f"`{p['train_clips_sha256']}`)",
        f"- iterations: {p['iteration']}; env steps: {p['env_steps']:,}",
        f"- wall time: {t['wall_s'] / 60:.1f} min ({t['wall_s']:.0f} s) on {t['machine']}, "
        f"{t['date']}",
        f"- run: `{p['run']}` (config hash `{p['config_hash']}`)",
        f"- policy file: `{POLICY_FILE}`, SHA-256 `{p['onnx_sha256']}`, {p['precision']}",
    ]
    if t.get("notes"):
        lines += ["", t["notes"]]
    train = ev.get("training")
    lines += ["", "## Training clips", ""]
    if train is None:
        lines.append("Not evaluated: the real motion files were absent when this card was made.")
    else:
        lines += [
            f"`bench eval --policy zoo:{name} --clips {train['set']}` (μ {train['friction']:g}): "
            f"{train['tracked']}/{train['clips']} tracked, {train['survived']}/{train['clips']} "
            f"survived, mean CoM error {train['com_error_mean']:.3f} m. Per motion type (per "
            "clip in `card.json`):",
            "",
        ]
        lines += _by_type_table(train["by_type"])
    v = ev["validation"]
    lines += [
        "",
        "## Validation",
        "",
        f"`bench eval --policy zoo:{name} --clips {v['set']}` (μ {v['friction']:g}): "
        f"{v['tracked']}/{v['clips']} tracked, {v['survived']}/{v['clips']} survived, mean CoM "
        f"error {v['com_error_mean']:.3f} m. Per motion type, as that command prints it:",
        "",
    ]
    lines += _by_type_table(v["by_type"])
    lines += ["", "Per clip:", ""]
    lines += _table(CLIP_HEADER, [_clip_cells(r) for r in v["per_clip"]])
    lines += [
        "",
        "## Star trace",
        "",
        f"`bench eval --policy zoo:{name} --clips {ev['star']['set']} --friction MU`:",
        "",
    ]
    star = [[mu, *_clip_cells(row)] for mu, row in ev["star"]["frictions"].items()]
    lines += _table(["μ", *CLIP_HEADER], star)
    lines += ["", "## Real clips", ""]
    real = ev.get("real")
    if real is None:
        lines.append(
            "Not evaluated: the real motion files were not present when this card was made."
        )
    else:
        counts = "; ".join(
            f"{split}: {real[split]['tracked']}/{real[split]['clips']} tracked, "
            f"{real[split]['survived']}/{real[split]['clips']} survived"
            for split in ("real_train", "real_heldout")
        )
        lines += [
            f"`bench eval --policy zoo:{name} --clips {real['set']}` (μ "
            f"{real['friction']:g}; the real motion files are needed): {counts}.",
            "",
        ]
        lines += _table(
            ["split", *CLIP_HEADER], [[r["split"], *_clip_cells(r)] for r in real["per_clip"]]
        )
    return "\n".join(lines) + "\n"


def _by_type_table(rows: list[dict[str, Any]]) -> list[str]:
    cells = [[r["motion_type"], *(_by_type_cell(c, r[c]) for c in BY_TYPE_COLUMNS)] for r in rows]
    return _table(["motion_type", *BY_TYPE_COLUMNS], cells)


def _by_type_cell(column: str, value: Any) -> str:
    return str(int(value)) if column in ("clips", "survived", "tracked") else f"{value:.3f}"
