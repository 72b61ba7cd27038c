"""Which approach directions leave the open hand clear of the obstacles (numpy only).

The hand's pose at the grasp is fixed by the direction and roll alone, whatever the base
cell, so a direction whose hand pose hits an obstacle at every roll fails for every cell.
This gives the estimator a cheap, exact upper bound: the directions that worked in the
empty scene at a cell and whose hand pose is clear here (feature ``open_ers``).

The hand's boxes (link 6 body and six finger boxes, open hand) are read from the packaged
URDF, so they are the labeller's collision shapes; boxes are tested with the separating
axis theorem (15 axes), all pairs at once.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import numpy.typing as npt

from ers.robot import arm
from ers.scene import Scene
from ers.scene.directions import APPROACH_DIRECTIONS, N_DIRECTIONS

FloatArray = npt.NDArray[np.float64]
_SAT_EPS = 1e-9


@lru_cache(maxsize=1)
def hand_boxes_in_ee() -> tuple[FloatArray, FloatArray]:
    """Poses (B, 4, 4) in the end-effector frame and half extents (B, 3) of the hand boxes."""
    root = arm.urdf_root()
    parent_of: dict[str, tuple[str, FloatArray]] = {}
    for j in root.iter("joint"):
        parent = j.find("parent")
        child = j.find("child")
        if parent is not None and child is not None:
            parent_of[str(child.get("link"))] = (
                str(parent.get("link")),
                arm.origin_transform(j.find("origin")),
            )

    def in_link6(link: str) -> FloatArray:
        t = np.eye(4)
        while link != "j2n6s300_link_6":
            parent, origin = parent_of[link]
            t = origin @ t
            link = parent
        return t

    ee_in_link6 = in_link6(arm.EE_LINK_NAME)
    link6_in_ee = np.linalg.inv(ee_in_link6)
    poses, halves = [], []
    for link in root.iter("link"):
        name = str(link.get("name"))
        if name not in arm.HAND_LINK_NAMES:
            continue
        for col in link.iter("collision"):
            box = col.find("geometry/box")
            if box is None:
                continue
            size = np.array([float(v) for v in str(box.get("size")).split()])
            poses.append(link6_in_ee @ in_link6(name) @ arm.origin_transform(col.find("origin")))
            halves.append(size / 2)
    return np.asarray(poses), np.asarray(halves)


def _obb_overlap(
    ca: FloatArray, ra: FloatArray, ha: FloatArray, cb: FloatArray, rb: FloatArray, hb: FloatArray
) -> npt.NDArray[np.bool_]:
    """Pairwise OBB overlap (separating axis theorem). c (P,3), r (P,3,3) columns = axes,
    h (P,3) half extents. True where the boxes overlap with positive depth."""
    axes_a = np.swapaxes(ra, 1, 2)  # (P, 3, 3): rows are A's axes
    axes_b = np.swapaxes(rb, 1, 2)
    cross = np.cross(axes_a[:, :, None, :], axes_b[:, None, :, :]).reshape(-1, 9, 3)
    axes = np.concatenate([axes_a, axes_b, cross], axis=1)  # (P, 15, 3)
    norms = np.linalg.norm(axes, axis=-1)
    usable = norms > 1e-9
    axes = axes / np.where(usable, norms, 1.0)[..., None]
    dist = np.abs(np.matmul(axes, (cb - ca)[:, :, None])[..., 0])  # (P, 15)
    proj_a = np.matmul(np.abs(np.matmul(axes, ra)), ha[:, :, None])[..., 0]
    proj_b = np.matmul(np.abs(np.matmul(axes, rb)), hb[:, :, None])[..., 0]
    separated = (dist > proj_a + proj_b - _SAT_EPS) & usable
    overlap: npt.NDArray[np.bool_] = ~separated.any(axis=1)
    return overlap


@lru_cache(maxsize=16)
def _hand_boxes_at_grasp(
    target_height: float, rolls: int, standoff_m: float
) -> tuple[FloatArray, FloatArray, FloatArray, npt.NDArray[np.bool_]]:
    """World poses of the hand boxes at every (direction, roll) grasp pose (cached: they
    depend only on the target height, the rolls and the standoff): centres (17, R, B, 3),
    rotations (17, R, B, 3, 3), half extents (B, 3), and which poses dip below z = 0."""
    poses, halves = hand_boxes_in_ee()
    roll_vals = np.arange(rolls, dtype=np.float64) * (2 * math.pi / rolls)
    rot = arm.grasp_rotation(APPROACH_DIRECTIONS[:, None, :], roll_vals[None, :])  # (17,R,3,3)
    grasp = np.array([0.0, 0.0, target_height / 2])
    ee_pos = grasp[None, :] - standoff_m * APPROACH_DIRECTIONS  # (17, 3)
    box_rot = np.einsum("krij,bjl->krbil", rot, poses[:, :3, :3])
    box_c = np.einsum("krij,bj->krbi", rot, poses[:, :3, 3]) + ee_pos[:, None, None, :]
    extent_z = np.einsum("krbj,bj->krb", np.abs(box_rot[..., 2, :]), halves)
    below = ((box_c[..., 2] - extent_z) < -_SAT_EPS).any(axis=-1)
    for arr in (box_c, box_rot, below):
        arr.setflags(write=False)
    return box_c, box_rot, halves, below


def hand_clear_mask(scene: Scene, *, rolls: int = 8, standoff_m: float = 0.0) -> int:
    """17-bit mask of the directions for which some roll keeps the open hand clear of
    every obstacle and above the table top (z >= 0)."""
    box_c, box_rot, halves, below = _hand_boxes_at_grasp(scene.target.height, rolls, standoff_m)
    nb = len(halves)
    blocked: npt.NDArray[np.bool_] = np.array(below, dtype=bool)  # (17, R)
    if scene.obstacles:
        n_obs = len(scene.obstacles)
        flat_c = np.repeat(box_c.reshape(-1, 3), n_obs, axis=0)
        flat_r = np.repeat(box_rot.reshape(-1, 3, 3), n_obs, axis=0)
        flat_h = np.repeat(np.tile(halves, (N_DIRECTIONS * rolls, 1)), n_obs, axis=0)
        n_pairs = len(flat_c)
        reps = n_pairs // n_obs
        oc = np.tile(np.asarray([ob.center for ob in scene.obstacles], dtype=np.float64), (reps, 1))
        orot = np.tile(np.asarray([ob.rotation() for ob in scene.obstacles]), (reps, 1, 1))
        oh = np.tile(
            np.asarray([ob.size for ob in scene.obstacles], dtype=np.float64) / 2, (reps, 1)
        )
        # only pairs whose bounding spheres meet need the full test
        near = np.linalg.norm(flat_c - oc, axis=1) < (
            np.linalg.norm(flat_h, axis=1) + np.linalg.norm(oh, axis=1)
        )
        hit = np.zeros(n_pairs, dtype=bool)
        if near.any():
            idx = np.flatnonzero(near)
            hit[idx] = _obb_overlap(
                flat_c[idx], flat_r[idx], flat_h[idx], oc[idx], orot[idx], oh[idx]
            )
        blocked |= hit.reshape(N_DIRECTIONS, rolls, nb * n_obs).any(axis=-1)
    clear = np.asarray((~blocked).any(axis=1), dtype=bool)
    return int(sum(1 << k for k in range(N_DIRECTIONS) if bool(clear[k])))
