"""The zoo's model cards cannot drift from their files: each page is the rendering of its
``card.json``, which names the shipped ONNX file and its spec's training facts, and a fresh
evaluation of a few of its clips gives the figures it stores."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import pytest

from quadmimic.agents.onnx_policy import evaluate_exported
from quadmimic.agents.policy_spec import load_spec
from quadmimic.agents.zoo import working_copy
from quadmimic.assets.motions import real
from quadmimic.assets.motions.clip import save_clip
from quadmimic.assets.motions.clipsets import BUILTIN_SETS
from quadmimic.assets.policies import CARD_MARKDOWN, zoo_dir, zoo_names, zoo_root
from quadmimic.reports.demo import generated_clip, real_clip
from quadmimic.reports.model_card import (
    ROW_FIELDS,
    TrainingFacts,
    clip_row,
    read_card,
    render_card,
)

pytest.importorskip("onnxruntime")

ZOO_LIMIT_BYTES = 10 * 2**20
NAMES = zoo_names()


def test_the_zoo_has_a_generalist_and_a_paper_recipe_policy():
    assert {"tracking", "paper"} <= set(NAMES)
    assert read_card(zoo_dir("tracking"))["policy"]["recipe"] == "tracking"
    assert read_card(zoo_dir("paper"))["policy"]["recipe"] == "paper"


def test_the_zoo_stays_small():
    size = sum(p.stat().st_size for p in zoo_root().rglob("*") if p.is_file())
    assert size < ZOO_LIMIT_BYTES, f"the zoo is {size / 2**20:.1f} MB"


@pytest.mark.parametrize("name", NAMES)
def test_the_page_is_the_rendering_of_card_json(name):
    folder = zoo_dir(name)
    assert (folder / CARD_MARKDOWN).read_text() == render_card(read_card(folder))


@pytest.mark.parametrize("name", NAMES)
def test_the_card_names_its_policy_file_and_training(name):
    folder = zoo_dir(name)
    card, exported = read_card(folder), load_spec(folder / "policy.onnx")
    policy, run = card["policy"], exported.spec["run"]
    digest = hashlib.sha256((folder / "policy.onnx").read_bytes()).hexdigest()
    assert policy["onnx_sha256"] == digest
    assert policy["recipe"] == exported.config.recipe == run["recipe"]
    assert policy["train_clips"] == exported.config.clips
    assert policy["iteration"] == run["iteration"]
    assert policy["env_steps"] == run["iteration"] * exported.config.steps_per_iteration
    TrainingFacts.from_dict(card["training"], name)  # every fact there, none empty
    training = card["evaluations"]["training"]
    if training is not None:
        assert training["set"] == exported.config.clips
    validation = card["evaluations"]["validation"]
    assert validation["set"] == "validation" and len(validation["per_clip"]) == 48
    assert validation["tracked"] == sum(r["tracked"] for r in validation["per_clip"])


def cheap_picks(card: dict) -> list[tuple[str, dict, float | None]]:
    """(set, stored row, friction) of the clips the default suite evaluates again: the two
    validation clips that ended first, and the real clip that ended first when the real
    files are here. Short rollouts: a few seconds of simulation, not the card's hours."""
    rows = sorted(card["evaluations"]["validation"]["per_clip"], key=lambda r: r["end_time_s"])
    out = [("validation", row, None) for row in rows[:2]]
    training = card["evaluations"]["training"]
    if training and training["set"] in BUILTIN_SETS:  # the trot of the paper policy: 10 s
        out += [(training["set"], row, None) for row in training["per_clip"]]
    real_rows = (card["evaluations"].get("real") or {}).get("per_clip")
    if real_rows and real.available():
        out.append(("real", min(real_rows, key=lambda r: r["end_time_s"]), None))
    return out


def long_picks(card: dict) -> list[tuple[str, dict, float | None]]:
    """The rows the headline rests on: a tracked validation clip (else the one that lasted
    longest) and the star at the lowest friction."""
    rows = card["evaluations"]["validation"]["per_clip"]
    tracked = [r for r in rows if r["tracked"]]
    row = tracked[0] if tracked else max(rows, key=lambda r: r["end_time_s"])
    mu, star = next(iter(card["evaluations"]["star"]["frictions"].items()))
    return [("validation", row, None), ("validation", star, float(mu))]


def check_again(name: str, chosen, tmp_path: Path) -> None:
    """Evaluate each chosen clip of zoo policy ``name`` afresh; its figures must be the
    card's (floats to 1e-6 relative: the same file on the same backend)."""
    folder = zoo_dir(name)
    policy = working_copy(folder, tmp_path / "policy")
    # One evaluation per clip: a batch steps every env until its longest clip ends.
    for source, stored, friction in chosen:
        clip_name = stored["clip"]
        if source in BUILTIN_SETS:
            (clip,) = [c for c in BUILTIN_SETS[source]() if c.name == clip_name]
        elif source == "real":
            clip = real_clip(clip_name)
        else:
            clip = generated_clip(source, clip_name)
        path = save_clip(clip, tmp_path / f"{clip_name}-{friction}" / f"{clip_name}.npz")
        _, result = evaluate_exported(policy, clips=str(path), friction=friction, tag="check")
        again = clip_row(result.per_clip.iloc[0])
        for field in ROW_FIELDS:
            if isinstance(stored[field], float):
                assert math.isclose(again[field], stored[field], rel_tol=1e-6, abs_tol=1e-9), (
                    f"{name}: {clip_name} (μ {friction}) {field} is {again[field]}, the card "
                    f"says {stored[field]}"
                )
            else:
                assert again[field] == stored[field], (name, clip_name, friction, field)


@pytest.mark.parametrize("name", NAMES)
def test_a_fresh_evaluation_gives_the_cards_figures(name, tmp_path):
    check_again(name, cheap_picks(read_card(zoo_dir(name))), tmp_path)


@pytest.mark.slow  # a 30 s clip and the 40 s star: ~40 s of one core for each policy
@pytest.mark.parametrize("name", NAMES)
def test_a_fresh_evaluation_gives_the_cards_tracked_and_star_figures(name, tmp_path):
    check_again(name, long_picks(read_card(zoo_dir(name))), tmp_path)


def test_bad_training_facts_are_one_line_errors():
    good = {"command": "bench train", "wall_s": 60.0, "machine": "here", "date": "2026-12-20"}
    TrainingFacts.from_dict(good, "facts.json")
    for bad, message in (
        ({**good, "wall_s": -1}, "wall_s"),
        ({**good, "wall_s": float("nan")}, "wall_s"),
        ({**good, "command": " "}, "command"),
        ({**good, "speed": 3}, "unknown"),
        ({k: v for k, v in good.items() if k != "date"}, "date"),
        ([1, 2], "JSON object"),
    ):
        with pytest.raises(ValueError, match=message) as info:
            TrainingFacts.from_dict(bad, "facts.json")
        assert "facts.json" in str(info.value) and "\n" not in str(info.value)


def test_read_card_refuses_another_format(tmp_path):
    (tmp_path / "card.json").write_text(json.dumps({"format": "other", "version": 1}))
    with pytest.raises(ValueError, match="not a quadmimic-model-card"):
        read_card(tmp_path)
    assert Path(tmp_path / "card.json").exists()
