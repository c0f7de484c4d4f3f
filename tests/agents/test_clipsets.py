from __future__ import annotations

import pytest

from quadmimic.agents.clipsets import load_clips


def test_builtin_sets_and_selection_by_type_or_name():
    assert load_clips("stand_trot").names == ("stand", "trot_0.5mps")
    assert load_clips("stand_trot:trot").names == ("trot_0.5mps",)
    assert load_clips("stand_trot:stand,trot_0.5mps").motion_types == ("stand", "trot")


def test_a_selection_that_matches_nothing_names_the_types():
    with pytest.raises(ValueError, match=r"types: \['stand', 'trot'\]"):
        load_clips("stand_trot:gallop")


def test_dataset_selection(tmp_path, monkeypatch):
    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path))
    jumps = load_clips("smoke:jump")
    assert set(jumps.motion_types) == {"jump"}
