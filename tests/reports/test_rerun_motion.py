from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadmimic.assets.motions.builtin import trot_clip
from quadmimic.assets.robot.kinematics import forward_kinematics
from quadmimic.assets.robot.model import load_robot
from quadmimic.assets.robot.rotations import quat_multiply, quat_to_matrix
from quadmimic.envs.motion_library import MotionLibrary
from quadmimic.reports.rerun_motion import robot_transforms, write_motion_recording

RERUN = Path(sys.executable).with_name("rerun")


def _verify(path: Path) -> subprocess.CompletedProcess:
    if not RERUN.is_file():
        pytest.skip(f"no rerun executable beside {sys.executable}")
    return subprocess.run(
        [str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120
    )


@pytest.mark.parametrize("meshes", [True, False])
def test_recording_of_a_clip_verifies(tmp_path, meshes):
    clip = trot_clip(duration=1.0)
    path = write_motion_recording(clip, tmp_path / "out" / "trot.rrd", meshes=meshes)
    assert path.is_file() and path.stat().st_size > 0
    assert not list(path.parent.glob(".*.tmp*"))  # written in place atomically
    done = _verify(path)
    assert done.returncode == 0, done.stdout + done.stderr
    if meshes:  # the A1 meshes make most of the file
        assert (
            path.stat().st_size
            > write_motion_recording(clip, tmp_path / "lines.rrd", meshes=False).stat().st_size
        )


def test_a_library_clip_by_name_records(tmp_path):
    library = MotionLibrary([trot_clip(duration=0.5)])
    path = write_motion_recording((library, library.names[0]), tmp_path / "lib.rrd")
    assert _verify(path).returncode == 0


def test_recorded_link_transforms_compose_to_the_forward_kinematics():
    """Chaining the recorded transforms trunk -> hip -> thigh -> calf -> toe gives FK's feet."""
    clip = trot_clip(duration=0.5)
    transforms = robot_transforms(clip)
    kin = forward_kinematics(load_robot(), clip.root_pos, clip.root_quat, clip.joint_pos)
    for leg, name in enumerate(("FR", "FL", "RR", "RL")):
        chain = [
            "world/a1/trunk",
            f"world/a1/trunk/{name}_hip",
            f"world/a1/trunk/{name}_hip/{name}_upper",
            f"world/a1/trunk/{name}_hip/{name}_upper/{name}_lower",
            f"world/a1/trunk/{name}_hip/{name}_upper/{name}_lower/{name}_toe",
        ]
        pos = np.zeros((clip.num_frames, 3))
        quat = np.tile([1.0, 0.0, 0.0, 0.0], (clip.num_frames, 1))
        for entity in chain:
            translation, xyzw = transforms[entity]
            pos = pos + np.einsum("nij,nj->ni", quat_to_matrix(quat), translation)
            quat = quat_multiply(quat, xyzw[:, [3, 0, 1, 2]])
        np.testing.assert_allclose(pos, kin.feet[:, leg], atol=1e-9)
