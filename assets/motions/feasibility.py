"""Physical feasibility of a reference: where its non-foot collision geometry meets the floor.

The kinematic checks of :mod:`quadmimic.assets.motions.quality` look at feet, knees and the
trunk's corners. A real capture retargeted onto the A1 can pass them and still be
untrackable: a rear calf lying almost flat, 1 cm above the floor, touches it as soon as the
robot's soft PD joints give under its weight, and the paper's termination rule ends the
episode. This module poses the robot on every frame of a clip in the simulator's own MuJoCo
model (:func:`quadmimic.assets.robot.mjcf.robot_spec`, the geoms the env collides) and
measures

- **clearance**: the smallest distance from the floor of any non-foot collision geom (trunk,
  hips, thighs, calves), at the reference pose;
- **clearance under sag**: the same with the trunk sunk by ``sag`` and the stance legs
  re-solved so their feet stay where they are (swing legs move down with the trunk). This is
  the pose the robot is in when it tracks the reference as well as its PD gains allow;
- **self-collision**: robot geoms that interpenetrate (the env's self-contact rule).

Distances come from ``mj_collision`` with a search margin on the floor only (a contact's
``dist`` is the signed distance of the pair; beyond :data:`SEARCH_DISTANCE` a geom counts as
that far), so self pairs report only real overlaps.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from quadmimic.assets.robot.a1 import JOINT_LOWER, JOINT_UPPER, LEGS
from quadmimic.assets.robot.ik import leg_ik
from quadmimic.assets.robot.kinematics import foot_positions
from quadmimic.assets.robot.mjcf import FLOOR, FOOT_GEOMS, robot_spec
from quadmimic.assets.robot.model import RobotDescription, load_robot
from quadmimic.assets.robot.rotations import quat_to_matrix

SEARCH_DISTANCE = 0.1
"""m: clearances are measured up to this; a geom farther from the floor reports it."""
PAIRS = ("front", "rear")
"""The hip pairs the retargeter raises: FR + FL, RR + RL."""


@dataclass(frozen=True)
class CollisionModel:
    """The compiled model and what the check needs to know of its geoms."""

    model: object
    data: object
    floor: int
    checked: np.ndarray
    """Ids of the non-foot robot geoms, in model order."""
    labels: tuple[str, ...]
    """A name per geom id: ``FR_lower box``, ``trunk box 2``, ``RR_foot``."""
    pair_of: np.ndarray
    """(ngeom, 2) bool: geom belongs to the front / rear hip pair (trunk geoms: both)."""


@lru_cache(maxsize=1)
def collision_model() -> CollisionModel:
    """The A1 of the simulator posed kinematically; the floor searches :data:`SEARCH_DISTANCE`."""
    import mujoco

    model = robot_spec().compile()
    floor = model.geom(FLOOR).id
    model.geom_margin[floor] = SEARCH_DISTANCE
    feet = {model.geom(name).id for name in FOOT_GEOMS}
    shapes = {
        int(v): k.removeprefix("mjGEOM_").lower() for k, v in mujoco.mjtGeom.__members__.items()
    }
    labels, counts, pair_of = [], {}, np.zeros((model.ngeom, 2), dtype=bool)
    for g in range(model.ngeom):
        body = model.body(model.geom_bodyid[g]).name
        name = model.geom(g).name or f"{body} {shapes.get(int(model.geom_type[g]), 'geom')}"
        counts[name] = counts.get(name, 0) + 1
        labels.append(name)
        leg = body[:2] if body[:2] in LEGS else None
        if g != floor:
            pair_of[g] = (leg in ("FR", "FL"), leg in ("RR", "RL")) if leg else (True, True)
    seen: dict[str, int] = {}
    for g, name in enumerate(labels):  # number names that repeat in a body: "trunk box 2"
        if counts[name] > 1:
            seen[name] = seen.get(name, 0) + 1
            labels[g] = f"{name} {seen[name]}"
    checked = np.array([g for g in range(model.ngeom) if g != floor and g not in feet])
    return CollisionModel(model, mujoco.MjData(model), floor, checked, tuple(labels), pair_of)


@dataclass(frozen=True, eq=False)
class PoseContacts:
    """Per-frame collision measurements of a sequence of poses."""

    clearance: np.ndarray
    """(F, ngeom) m: each geom's distance from the floor (negative: below it), capped at
    :data:`SEARCH_DISTANCE`; the floor's and the feet's columns are not checked."""
    self_depth: np.ndarray
    """(F,) m: the deepest overlap of two robot geoms (0: none)."""
    self_pair: np.ndarray
    """(F, 2) int: the geoms of that overlap (-1 where none)."""


def pose_contacts(
    root_pos: np.ndarray, root_quat: np.ndarray, joint_pos: np.ndarray
) -> PoseContacts:
    """Floor clearance of every geom and self-overlap, pose by pose (frames (F, ...))."""
    import mujoco

    cm = collision_model()
    model, data = cm.model, cm.data
    frames = len(root_pos)
    clearance = np.full((frames, model.ngeom), SEARCH_DISTANCE)
    self_depth = np.zeros(frames)
    self_pair = np.full((frames, 2), -1)
    qpos = np.concatenate([root_pos, root_quat, joint_pos], axis=1)
    # The loop only collects each frame's contacts; what they say is worked out for all the
    # frames at once below (the per-frame numpy calls cost more than the collision itself).
    counts = np.zeros(frames, dtype=np.int64)
    geom_rows, dist_rows = [], []
    kinematics, collision = mujoco.mj_kinematics, mujoco.mj_collision
    for f in range(frames):
        data.qpos[:] = qpos[f]
        kinematics(model, data)
        collision(model, data)
        if data.ncon:
            contact = data.contact
            counts[f] = data.ncon
            geom_rows.append(contact.geom.copy())
            dist_rows.append(contact.dist.copy())
    if not geom_rows:
        return PoseContacts(clearance, self_depth, self_pair)
    geoms, dist = np.concatenate(geom_rows), np.concatenate(dist_rows)
    frame = np.repeat(np.arange(frames), counts)
    on_floor = (geoms == cm.floor).any(axis=1)
    other = np.where(geoms[:, 0] == cm.floor, geoms[:, 1], geoms[:, 0])
    np.minimum.at(clearance, (frame[on_floor], other[on_floor]), dist[on_floor])
    overlap = np.flatnonzero(~on_floor & (dist < 0))
    if len(overlap):
        # Per frame, its deepest overlap (the first of equals, in contact order).
        overlap = overlap[np.lexsort((overlap, dist[overlap], frame[overlap]))]
        first = np.ones(len(overlap), dtype=bool)
        first[1:] = frame[overlap[1:]] != frame[overlap[:-1]]
        k = overlap[first]
        self_depth[frame[k]], self_pair[frame[k]] = -dist[k], geoms[k]
    return PoseContacts(clearance, self_depth, self_pair)


def sagged_pose(
    robot: RobotDescription,
    root_pos: np.ndarray,
    root_quat: np.ndarray,
    joint_pos: np.ndarray,
    sag: float,
    contact_margin: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(root_pos, joint_pos) with the trunk ``sag`` m lower and each stance foot (its centre
    within ``contact_margin`` of its resting height) held in place by the leg's IK, clipped to
    the paper's joint bounds; swing legs keep their angles."""
    feet = foot_positions(robot, root_pos, root_quat, joint_pos)
    stance = feet[..., 2] < robot.foot_radius + contact_margin  # (F, 4)
    low = root_pos - np.array([0.0, 0.0, sag])
    rot = quat_to_matrix(root_quat)
    feet_base = np.einsum("nji,nlj->nli", rot, feet - low[:, None, :])
    held = np.clip(leg_ik(robot, feet_base), JOINT_LOWER, JOINT_UPPER)
    joints = np.where(np.repeat(stance, 3, axis=1), held, joint_pos)
    return low, joints


@dataclass(frozen=True)
class Feasibility:
    """The feasibility metrics of one clip (lengths in m, frames are clip frames)."""

    clearance: float
    """Smallest floor clearance of a non-foot geom at the reference pose."""
    clearance_geom: str
    clearance_frame: int
    sag_clearance: float
    """The same with the trunk sunk by the sag margin (stance feet held)."""
    sag_geom: str
    sag_frame: int
    self_collision_frames: int
    """Frames where two robot geoms overlap."""
    self_collision_depth: float
    self_collision_pair: str
    """``A / B`` of the deepest overlap ("" when none)."""
    self_collision_frame: int


def pair_sag_clearance(
    robot: RobotDescription,
    root_pos: np.ndarray,
    root_quat: np.ndarray,
    joint_pos: np.ndarray,
    sag: float,
    contact_margin: float,
) -> np.ndarray:
    """(F, 2) m: per frame, the smallest clearance under sag of the front / rear pair's
    non-foot geoms (trunk geoms count for both): what the retargeter raises a hip pair by."""
    low, joints = sagged_pose(robot, root_pos, root_quat, joint_pos, sag, contact_margin)
    cm = collision_model()
    clear = pose_contacts(low, root_quat, joints).clearance[:, cm.checked]  # (F, G)
    pairs = cm.pair_of[cm.checked]  # (G, 2)
    return np.stack([clear[:, pairs[:, k]].min(axis=1) for k in range(2)], axis=1)


def feasibility(
    root_pos: np.ndarray,
    root_quat: np.ndarray,
    joint_pos: np.ndarray,
    sag: float,
    contact_margin: float,
) -> Feasibility:
    """The clearance, clearance under ``sag`` and self-collision of a clip's frames."""
    robot = load_robot()
    cm = collision_model()
    nominal = pose_contacts(root_pos, root_quat, joint_pos)
    low, joints = sagged_pose(robot, root_pos, root_quat, joint_pos, sag, contact_margin)
    sagged = pose_contacts(low, root_quat, joints)

    def lowest(contacts: PoseContacts) -> tuple[float, str, int]:
        clear = contacts.clearance[:, cm.checked]
        frame, column = np.unravel_index(int(np.argmin(clear)), clear.shape)
        return float(clear[frame, column]), cm.labels[cm.checked[column]], int(frame)

    deepest = int(np.argmax(nominal.self_depth))
    overlaps = int((nominal.self_depth > 0).sum())
    pair = nominal.self_pair[deepest]
    pair_name = f"{cm.labels[pair[0]]} / {cm.labels[pair[1]]}" if overlaps else ""
    return Feasibility(
        *lowest(nominal),
        *lowest(sagged),
        overlaps,
        float(nominal.self_depth[deepest]),
        pair_name,
        deepest if overlaps else 0,
    )
