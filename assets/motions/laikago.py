"""The Laikago as a source robot: forward kinematics of its hips and toes, and its retargeting
config.

Both Laikago formats (motion-imitation's JSON clips and the DeepMimic-style walk shipped with
pybullet) end up as angles of ``pybullet_data/laikago/laikago_toes_limits.urdf``, whose base
frame is not the A1's (upright it is z forward, y up, x left) and whose joint zeros and
directions differ from the A1's. The angles are therefore never copied: the Laikago's own hip
joints and toes are found by forward kinematics (pybullet, DIRECT mode) and retargeted like a
dog's keypoints. ``laikago.urdf`` (the DeepMimic walk's model) has the same joints and links
up to the toes, so one model serves both.
"""

from __future__ import annotations

import atexit
import functools
import os
from pathlib import Path

import numpy as np

from quadmimic.assets.motions.retarget import RetargetConfig

LAIKAGO_URDF = ("laikago", "laikago_toes_limits.urdf")
LAIKAGO_FRAME_WIDTH = 19
"""A motion-imitation frame: root xyz, root quaternion xyzw, 12 URDF joint angles."""
_LAIKAGO_JOINTS = (0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14)  # pybullet joint indices
_LAIKAGO_HIP_LINKS = (0, 4, 8, 12)
_LAIKAGO_TOE_LINKS = (3, 7, 11, 15)
# pybullet's deep_mimic/env/testLaikago.py drives laikago.urdf with URDF angle = direction *
# file angle + offset: the DeepMimic walk stores motor angles (thigh ~0.8, knee ~-1.5 rad).
MOTOR_DIRECTIONS = np.array([-1.0, 1.0, 1.0, 1.0, 1.0, 1.0, -1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
MOTOR_OFFSETS = np.tile([0.0, -0.7, 0.7], 4)


def motor_to_urdf(angles: np.ndarray) -> np.ndarray:
    """URDF joint angles (..., 12) of Laikago motor angles (the DeepMimic walk's)."""
    return MOTOR_DIRECTIONS * angles + MOTOR_OFFSETS


class _Laikago:
    """The Laikago in a private pybullet DIRECT client, loaded once per process (the URDF's
    meshes take ~0.8 s to load, more than the FK of a whole clip). Every query sets the base
    and all joints, so what an earlier query left does not change its answer."""

    def __init__(self) -> None:
        import pybullet_data

        from quadmimic.assets.quiet_import import import_pybullet

        pybullet = import_pybullet()
        self.p = pybullet
        self.client = pybullet.connect(pybullet.DIRECT)
        urdf = Path(pybullet_data.getDataPath()).joinpath(*LAIKAGO_URDF)
        self.body = pybullet.loadURDF(str(urdf), physicsClientId=self.client)
        atexit.register(self.close)

    def close(self) -> None:
        if self.p.isConnected(physicsClientId=self.client):
            self.p.disconnect(physicsClientId=self.client)

    def keypoints(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p, c, body = self.p, self.client, self.body
        p.resetBasePositionAndOrientation(body, frame[:3], frame[3:7], physicsClientId=c)
        for joint, angle in zip(_LAIKAGO_JOINTS, frame[7:], strict=True):
            p.resetJointState(body, joint, float(angle), physicsClientId=c)
        links = _LAIKAGO_HIP_LINKS + _LAIKAGO_TOE_LINKS
        states = p.getLinkStates(body, links, computeForwardKinematics=1, physicsClientId=c)
        world = np.array([s[4] for s in states])  # link frame origins = joint positions
        return world[:4], world[4:]


@functools.lru_cache(maxsize=1)
def _laikago(pid: int) -> _Laikago:
    """The process's Laikago (keyed by process id: a forked child loads its own)."""
    return _Laikago()


def laikago_keypoints(frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Laikago hip joints and toes (T, 4, 3), world, for motion-imitation frames (T, 19)."""
    laikago = _laikago(os.getpid())
    pairs = [laikago.keypoints(frame) for frame in frames]  # pybullet FK: one per frame
    return np.stack([h for h, _ in pairs]), np.stack([t for _, t in pairs])


@functools.lru_cache(maxsize=4)
def _laikago_lateral_offset(scale: float = RetargetConfig.scale) -> float:
    """A1 hip-to-thigh offset minus the Laikago's (scaled) sideways hip-to-toe offset."""
    from quadmimic.assets.robot.model import load_robot

    # Base upright (its frame is z forward, y up, x left): all joints at zero.
    upright = np.array([0.0, 0.0, 1.0, 0.5, 0.5, 0.5, 0.5] + [0.0] * 12)
    hips, toes = laikago_keypoints(upright[None])
    laikago_side = float(np.abs(toes[0, :, 1] - hips[0, :, 1]).mean())
    return float(np.abs(load_robot().joint_origin[:, 1, 1]).mean() - scale * laikago_side)


def laikago_config(scale: float = RetargetConfig.scale) -> RetargetConfig:
    """The retargeting config for Laikago clips: its toes already sit outside its hips, so
    the sideways offset is the A1's hip-to-thigh offset minus the Laikago's (scaled)."""
    return RetargetConfig(scale=scale, lateral_offset=_laikago_lateral_offset(scale))
