"""The DeepMimic reader (pybullet's Laikago walk) and format detection."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from quadmimic.assets.motions.clip import ClipFormatError
from quadmimic.assets.motions.deepmimic import deepmimic_frames, read_deepmimic
from quadmimic.assets.motions.importers import detect_format, import_motion
from quadmimic.assets.motions.quality import check_clip
from quadmimic.assets.motions.retarget_filters import resample_times


@pytest.fixture(scope="module")
def walk() -> Path:
    pybullet_data = pytest.importorskip("pybullet_data")
    path = Path(pybullet_data.getDataPath()) / "data" / "motions" / "laikago_walk.txt"
    if not path.is_file():
        pytest.skip(f"{path} is not in this pybullet wheel")
    return path


def test_the_laikago_walk_imports_and_loops_past_ten_seconds(walk):
    assert detect_format(walk) == "deepmimic"
    clip = import_motion(walk, duration=10.0)  # no format given: detected
    quality = check_clip(clip)
    assert quality.passed, quality.failures
    assert clip.fps == 60.0 and clip.num_frames == 601
    loop = clip.info["loop"]
    # 21 frames of 0.0625 s: a 1.25 s cycle (the last frame starts the next), 8 for 10 s.
    assert loop["cycle_seconds"] == pytest.approx(1.25) and loop["cycles"] == 8
    assert loop["offset_position"] and not loop["offset_rotation"]
    # It walks: about 0.34 m per cycle along its heading (+x after the canonical turn).
    travel = clip.root_pos[-1, 0] - clip.root_pos[0, 0]
    assert 0.25 * 8 < travel < 0.35 * 8
    assert abs(clip.root_pos[-1, 1] - clip.root_pos[0, 1]) < 0.1 * travel


def test_its_axes_put_the_toes_on_the_ground_and_the_walk_along_plus_y(walk):
    keypoints, info, loop = read_deepmimic(walk)
    assert keypoints.fps == pytest.approx(16.0) and loop.mode == "wrap"
    assert info["source_frame_durations"] == [0.0625, 0.0625]
    toes_low = keypoints.toes[..., 2].min(axis=0)
    assert (toes_low > 0.0).all() and (toes_low < 0.03).all()  # toes touch, never sink
    assert 0.4 < keypoints.hips[..., 2].mean() < 0.5
    forward = keypoints.hips[:, :2].mean(1) - keypoints.hips[:, 2:].mean(1)
    assert (forward[:, 1] > 0.9 * np.linalg.norm(forward, axis=1)).all()  # heads +y
    travel = keypoints.hips[-1].mean(0) - keypoints.hips[0].mean(0)
    assert travel[1] > 0.3 and abs(travel[0]) < 0.05


def _write(tmp_path: Path, data) -> Path:
    path = tmp_path / "walk.txt"
    path.write_text(json.dumps(data))
    return path


def test_unequal_frame_durations_are_resampled_on_their_times(walk, tmp_path):
    data = json.loads(walk.read_text())
    for i, frame in enumerate(data["Frames"]):
        frame[0] = 0.05 if i % 2 else 0.075
    times, _, _ = deepmimic_frames(_write(tmp_path, data))
    np.testing.assert_allclose(np.diff(times), [0.075, 0.05] * 10)
    keypoints, info, _ = read_deepmimic(_write(tmp_path, data), fps=60.0)
    assert keypoints.fps == 60.0
    assert info["source_frame_durations"] == pytest.approx([0.05, 0.075])
    assert len(keypoints.hips) == int(times[-1] * 60 + 1e-9) + 1
    # Linear in time is kept exactly, whatever the spacing.
    ramp = 3.0 * times - 1.0
    expected = 3.0 * np.arange(76) / 60 - 1.0
    np.testing.assert_allclose(resample_times(ramp, times, 60.0), expected, atol=1e-12)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(Loop="sometimes"), "'Loop' must be one of"),
        (lambda d: d["Frames"][0].append(1.0), "frame 0 has 21 values"),
        (lambda d: d["Frames"][3].__setitem__(0, -0.1), r"frame 3 value 0 must be in"),
        (lambda d: d["Frames"][2].__setitem__(0, 0.0), r"frame 2 value 0 must be in"),
        (lambda d: d["Frames"][5].__setitem__(9, "x"), "frame 5 value 9 must be a number"),
        (lambda d: d["Frames"][4].__setitem__(2, 1e6), "frame 4 value 2 must be in"),
        (lambda d: d.update(Frames=d["Frames"][:1]), "2 to"),
        (lambda d: d.update(EnableCycleOffsetRotation="yes"), "must be true or false"),
        (lambda d: [f.__setitem__(slice(4, 8), [0, 0, 0, 0]) for f in d["Frames"]], "zero"),
    ],
)
def test_malformed_deepmimic_files_are_one_clip_error(walk, tmp_path, change, message):
    data = json.loads(walk.read_text())
    change(data)
    with pytest.raises(ClipFormatError, match=message) as caught:
        deepmimic_frames(_write(tmp_path, data))
    assert "\n" not in str(caught.value) and str(tmp_path) in str(caught.value)


def test_the_last_frame_duration_is_unused_and_may_be_zero(walk, tmp_path):
    data = json.loads(walk.read_text())
    data["Frames"][-1][0] = 0.0
    times, frames, _ = deepmimic_frames(_write(tmp_path, data))
    assert times[-1] == pytest.approx(1.25) and frames.shape == (21, 19)


def test_formats_are_detected_from_content(tmp_path, walk):
    (tmp_path / "a.txt").write_text("0," * 80 + "0\n")
    assert detect_format(tmp_path / "a.txt") == "dog-keypoints"
    (tmp_path / "b.txt").write_text(json.dumps({"FrameDuration": 0.1, "Frames": []}))
    assert detect_format(tmp_path / "b.txt") == "motion-imitation"
    for text, message in (("{}", "cannot tell its format"), ("{oops", "does not parse")):
        (tmp_path / "c.txt").write_text(text)
        with pytest.raises(ClipFormatError, match=message):
            detect_format(tmp_path / "c.txt")
    # Named with the wrong format, the walk's error says which one it is.
    with pytest.raises(ClipFormatError, match="use --format deepmimic"):
        import_motion(walk, "motion-imitation")
