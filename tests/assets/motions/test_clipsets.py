from __future__ import annotations

import pytest

from quadmimic.assets.motions.clipsets import load_clip_set
from quadmimic.envs.motion_library import MotionLibrary


def _names(spec: str) -> list[str]:
    return [clip.name for clip in load_clip_set(spec)]


def test_builtin_sets_and_selection_by_type_or_name():
    assert _names("stand_trot") == ["stand", "trot_0.5mps"]
    assert _names("stand_trot:trot") == ["trot_0.5mps"]
    chosen = load_clip_set("stand_trot:stand,trot_0.5mps")
    assert [c.motion_type for c in chosen] == ["stand", "trot"]


def test_a_selection_that_matches_nothing_names_the_types():
    with pytest.raises(ValueError, match=r"types: \['stand', 'trot'\]"):
        load_clip_set("stand_trot:gallop")


def test_dataset_selection_as_a_library(tmp_path, monkeypatch):
    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path))
    jumps = MotionLibrary.from_clip_set("smoke:jump")
    assert set(jumps.motion_types) == {"jump"}
