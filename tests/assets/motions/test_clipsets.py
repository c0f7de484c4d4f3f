from __future__ import annotations

import numpy as np
import pytest

from quadmimic.assets.motions.clip import ClipFormatError
from quadmimic.assets.motions.clipsets import load_clip_set
from quadmimic.envs.motion_library import MotionLibrary


def _names(spec: str) -> list[str]:
    return [clip.name for clip in load_clip_set(spec)]


def test_builtin_sets_and_selection_by_type_or_name():
    assert _names("stand_trot") == ["stand", "trot_0.5mps"]
    assert _names("stand_trot:trot") == ["trot_0.5mps"]
    chosen = load_clip_set("stand_trot:stand,trot_0.5mps")
    assert [c.motion_type for c in chosen] == ["stand", "trot"]


def test_builtin_sets_take_a_length_in_seconds():
    short = load_clip_set("stand_trot_2s")
    assert [c.name for c in short] == ["stand", "trot_0.5mps"]
    assert [c.duration for c in short] == [2.0, 2.0] and short[0].num_frames == 121
    # The same trot, cut short: its first 2 s are the 10 s clip's first 2 s.
    (trot,) = load_clip_set("trot")
    (trot_short,) = load_clip_set("trot_1.5s")
    np.testing.assert_allclose(trot_short.joint_pos, trot.joint_pos[: trot_short.num_frames])
    assert [c.duration for c in load_clip_set("stand_trot_2s:trot*2")] == [2.0]
    for spec in ("trot_0s", "trot_100s", "trot_nans", "trot_-1s"):
        with pytest.raises(ValueError, match=r"a built-in set's length is 0\.5 to 60\.0 s"):
            load_clip_set(spec)


def test_a_selection_that_matches_nothing_names_the_types():
    with pytest.raises(ValueError, match=r"types: \['stand', 'trot'\]"):
        load_clip_set("stand_trot:gallop")


def test_dataset_selection_as_a_library(tmp_path, monkeypatch):
    monkeypatch.setenv("QUADMIMIC_HOME", str(tmp_path))
    jumps = MotionLibrary.from_clip_set("smoke:jump")
    assert set(jumps.motion_types) == {"jump"}


def test_sets_combine_with_plus_and_weigh_with_star():
    mixed = load_clip_set("stand*3+trot")
    assert [c.name for c in mixed] == ["stand", "trot_0.5mps"]
    assert [c.info.get("sampling_weight", 1) for c in mixed] == [3, 1]
    np.testing.assert_array_equal(MotionLibrary(mixed).sampling_weights(), [3, 1])
    assert MotionLibrary(load_clip_set("stand+trot")).sampling_weights() is None
    nested = load_clip_set("stand_trot:stand*2")  # '*' binds looser than ':'
    assert [c.info["sampling_weight"] for c in nested] == [2]


@pytest.mark.parametrize(
    "spec, message",
    [
        ("stand+", "empty part"),
        ("stand*0", "integer in"),
        ("stand*x", "integer in"),
        ("stand*1001", "integer in"),
        ("stand+stand", "two clips are named"),
    ],
)
def test_bad_combinations_are_one_clear_error(spec, message):
    with pytest.raises((ValueError, ClipFormatError), match=message):
        load_clip_set(spec)


def test_the_real_split_is_fixed_and_disjoint():
    from quadmimic.assets.motions import real

    train, held = set(real.TRAIN_SPLIT), set(real.HELDOUT_SPLIT)
    assert len(train) == 11 and len(held) == 4 and not train & held
    assert train | held == {s.name for s in real.SOURCES}
