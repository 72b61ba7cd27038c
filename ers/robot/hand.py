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
from typing import Any

import numba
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


@numba.njit(cache=True, nogil=True)  # type: ignore[misc]
def _boxes_overlap(
    ca: Any, ra: Any, ha: Any, cb: Any, rb: Any, hb: Any
) -> bool:  # pragma: no cover - compiled
    """One pair of ``_obb_overlap``, the same arithmetic: True where the boxes overlap."""
    axes = np.empty((15, 3))
    for i in range(3):
        for d in range(3):
            axes[i, d] = ra[d, i]
            axes[3 + i, d] = rb[d, i]
    for i in range(3):
        for j in range(3):
            a0, a1, a2 = ra[0, i], ra[1, i], ra[2, i]
            b0, b1, b2 = rb[0, j], rb[1, j], rb[2, j]
            n = 6 + 3 * i + j
            axes[n, 0] = a1 * b2 - a2 * b1
            axes[n, 1] = a2 * b0 - a0 * b2
            axes[n, 2] = a0 * b1 - a1 * b0
    dx, dy, dz = cb[0] - ca[0], cb[1] - ca[1], cb[2] - ca[2]
    for n in range(15):
        x, y, z = axes[n, 0], axes[n, 1], axes[n, 2]
        norm = math.sqrt(x * x + y * y + z * z)
        if not norm > 1e-9:
            continue
        x, y, z = x / norm, y / norm, z / norm
        dist = abs(x * dx + y * dy + z * dz)
        pa = 0.0
        pb = 0.0
        for j in range(3):
            pa += abs(x * ra[0, j] + y * ra[1, j] + z * ra[2, j]) * ha[j]
            pb += abs(x * rb[0, j] + y * rb[1, j] + z * rb[2, j]) * hb[j]
        if dist > pa + pb - _SAT_EPS:
            return False
    return True


@numba.njit(cache=True, nogil=True)  # type: ignore[misc]
def _hand_clear_kernel(
    box_c: Any, box_rot: Any, halves: Any, below: Any, oc: Any, orot: Any, oh: Any, clear: Any
) -> None:  # pragma: no cover - compiled
    n_dir, n_roll, n_box = box_c.shape[0], box_c.shape[1], box_c.shape[2]
    n_obs = oc.shape[0]
    h_reach = np.empty(n_box)
    for b in range(n_box):
        h_reach[b] = math.sqrt(halves[b, 0] ** 2 + halves[b, 1] ** 2 + halves[b, 2] ** 2)
    o_reach = np.empty(n_obs)
    for o in range(n_obs):
        o_reach[o] = math.sqrt(oh[o, 0] ** 2 + oh[o, 1] ** 2 + oh[o, 2] ** 2)
    for k in range(n_dir):
        clear[k] = False
        for r in range(n_roll):
            if below[k, r]:
                continue
            hit = False
            for b in range(n_box):
                c = box_c[k, r, b]
                for o in range(n_obs):
                    d = math.sqrt(
                        (c[0] - oc[o, 0]) ** 2 + (c[1] - oc[o, 1]) ** 2 + (c[2] - oc[o, 2]) ** 2
                    )
                    # only pairs whose bounding spheres meet need the full test
                    if d < h_reach[b] + o_reach[o] and _boxes_overlap(
                        c, box_rot[k, r, b], halves[b], oc[o], orot[o], oh[o]
                    ):
                        hit = True
                        break
                if hit:
                    break
            if not hit:
                clear[k] = True
                break


def hand_clear_mask(scene: Scene, *, rolls: int = 8, standoff_m: float = 0.0) -> int:
    """17-bit mask of the directions for which some roll keeps the open hand clear of
    every obstacle and above the table top (z >= 0). Compiled; the same answers as
    ``_hand_clear_mask_numpy`` (tests/test_hand.py checks them on the datasets' scenes)."""
    box_c, box_rot, halves, below = _hand_boxes_at_grasp(scene.target.height, rolls, standoff_m)
    obs = scene.obstacles
    oc = np.asarray([ob.center for ob in obs], dtype=np.float64).reshape(-1, 3)
    orot = np.asarray([ob.rotation() for ob in obs], dtype=np.float64).reshape(-1, 3, 3)
    oh = np.asarray([ob.size for ob in obs], dtype=np.float64).reshape(-1, 3) / 2
    clear = np.zeros(N_DIRECTIONS, dtype=np.bool_)
    _hand_clear_kernel(box_c, box_rot, halves, below, oc, orot, oh, clear)
    return int(sum(1 << k for k in range(N_DIRECTIONS) if bool(clear[k])))


def _hand_clear_mask_numpy(scene: Scene, *, rolls: int = 8, standoff_m: float = 0.0) -> int:
    """``hand_clear_mask`` in numpy (the reference its tests compare with)."""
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


# --------------------------------------------------------------------------- goal filter
#: Rolls of the hand-clearance table over 2 pi (0.25 degree bins).
ROLL_BINS = 1440
#: A goal is "precise" when its FK pose is this close to its nominal grasp pose: then the
#: table's verdict at its roll bin holds for it (metres, radians).
PRECISE_POS_M = 0.0005
PRECISE_AXIS_RAD = math.radians(0.2)


@lru_cache(maxsize=1)
def hand_radius_m() -> float:
    """Largest distance of a hand box corner from the end-effector origin (m)."""
    poses, halves = hand_boxes_in_ee()
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    local = signs[None, :, :] * halves[:, None, :]  # (B, 8, 3)
    corners = poses[:, None, :3, 3] + np.einsum("bij,bcj->bci", poses[:, :3, :3], local)
    return float(np.linalg.norm(corners, axis=-1).max())


def shrink_m() -> float:
    """How much the table's boxes are shrunk so that its "blocked" verdict holds for any
    precise goal in the roll bin: position error, plus the largest rotation error (axis
    error and half a bin) times the hand's radius, plus half a millimetre."""
    rot = PRECISE_AXIS_RAD + math.pi / ROLL_BINS
    return PRECISE_POS_M + rot * hand_radius_m() + 0.0005


def goal_roll_bins(
    goals: FloatArray, direction: int, grasp_base: FloatArray
) -> npt.NDArray[np.int64]:
    """Roll bin of each goal configuration (n, 6) of ``direction`` (-1: not precise).

    ``grasp_base`` is the end-effector's nominal grasp position in the base frame (m).
    """
    if len(goals) == 0:
        return np.zeros(0, dtype=np.int64)
    pose = arm.fk(goals)
    d = APPROACH_DIRECTIONS[direction]
    r0 = arm.grasp_rotation(d, 0.0)
    x = pose[:, :3, 0]
    roll = np.arctan2(x @ r0[:, 1], x @ r0[:, 0]) % (2 * math.pi)
    bins = np.rint(roll / (2 * math.pi) * ROLL_BINS).astype(np.int64) % ROLL_BINS
    perr = np.linalg.norm(pose[:, :3, 3] - grasp_base[None, :], axis=1)
    axis = np.arccos(np.clip(pose[:, :3, 2] @ d, -1.0, 1.0))
    precise = (perr <= PRECISE_POS_M) & (axis <= PRECISE_AXIS_RAD)
    return np.where(precise, bins, -1)


class HandTable:
    """Per scene: whether the open hand at the grasp pose of (direction, roll bin) hits an
    obstacle, its boxes shrunk by :func:`shrink_m`. Filled lazily, bin by bin.

    A goal whose bin is blocked collides for certain, so the labeller drops it without
    asking the simulator (``tests/test_hand.py`` checks the verdict against PyBullet).
    """

    def __init__(self, scene: Scene, standoff_m: float = 0.0):
        self.n_obs = len(scene.obstacles)
        self._state = np.zeros((N_DIRECTIONS, ROLL_BINS), dtype=np.int8)  # 0 ?, 1 ok, 2 hit
        self._windows: dict[int, list[tuple[int, int]]] = {}
        if not self.n_obs:
            self._state[:] = 1
            return
        self._oc = np.asarray([ob.center for ob in scene.obstacles], dtype=np.float64)
        self._orot = np.asarray([ob.rotation() for ob in scene.obstacles])
        self._oh = np.asarray([ob.size for ob in scene.obstacles], dtype=np.float64) / 2
        self._grasp = np.array([0.0, 0.0, scene.target.height / 2])
        self._standoff = standoff_m

    def blocked(self, direction: int, bins: npt.NDArray[np.int64]) -> npt.NDArray[np.bool_]:
        """True for each bin (-1: unknown, never blocked) whose hand pose hits an obstacle."""
        out = np.zeros(len(bins), dtype=bool)
        if not self.n_obs or len(bins) == 0:
            return out
        known = bins >= 0
        row = self._state[direction]
        todo = np.unique(bins[known & (row[np.maximum(bins, 0)] == 0)])
        if len(todo):
            row[todo] = np.where(self._hits(direction, todo, shrink_m()), 2, 1)
        out[known] = row[bins[known]] == 2
        return out

    def windows(self, direction: int) -> list[tuple[int, int]]:
        """The windows of roll bins where the open hand (its exact boxes) fits among the
        obstacles, as (first bin, bin count), circular; [] when it fits at no roll and
        [(0, ROLL_BINS)] when it fits at every roll."""
        if not self.n_obs:
            return [(0, ROLL_BINS)]
        found = self._windows.get(direction)
        if found is None:
            clear = ~self._hits(direction, np.arange(ROLL_BINS), 0.0)
            found = _circular_runs(clear)
            self._windows[direction] = found
        return found

    def window_rolls(self, direction: int, per_window: int) -> FloatArray:
        """Rolls (rad) over every window where the hand fits: its two edges (2 bins, half a
        degree, inside) and rolls evenly spread between them, one per 10 bins (2.5 degrees)
        of the window, at most ``per_window`` in all; empty when the hand fits at every
        roll or at none. The edges come first: where the hand only just fits is where the
        rest of the arm often does too (the cached rolls step over such slivers)."""
        wins = self.windows(direction)
        if per_window <= 0 or wins == [(0, ROLL_BINS)]:
            return np.zeros(0)
        out: list[float] = []
        for first, count in wins:
            n = min(per_window, max(1, math.ceil(count / 10)))
            if n == 1 or count < 8:
                picks = [first + (count - 1) / 2]
            else:
                lo, hi = first + 2, first + count - 3
                picks = [lo, hi] + [lo + (hi - lo) * (i + 1) / (n - 1) for i in range(n - 2)]
            out.extend((b % ROLL_BINS) * (2 * math.pi / ROLL_BINS) for b in picks)
        return np.asarray(out, dtype=np.float64)

    def _hits(
        self, direction: int, bins: npt.NDArray[np.int64], shrink: float
    ) -> npt.NDArray[np.bool_]:
        poses, halves = hand_boxes_in_ee()
        h = np.maximum(halves - shrink, 0.0)
        d = APPROACH_DIRECTIONS[direction]
        rolls = np.asarray(bins * (2 * math.pi / ROLL_BINS), dtype=np.float64)
        rot = arm.grasp_rotation(d[None, :], rolls)  # (R, 3, 3)
        ee = self._grasp - self._standoff * d
        box_r = np.einsum("rij,bjk->rbik", rot, poses[:, :3, :3]).reshape(-1, 3, 3)
        box_c = (np.einsum("rij,bj->rbi", rot, poses[:, :3, 3]) + ee).reshape(-1, 3)
        box_h = np.tile(h, (len(bins), 1))
        n, o = len(box_c), self.n_obs
        hit = np.zeros((n, o), dtype=bool)
        reach = np.linalg.norm(box_h, axis=1)[:, None] + np.linalg.norm(self._oh, axis=1)[None]
        near = np.linalg.norm(box_c[:, None, :] - self._oc[None], axis=-1) < reach
        bi, oi = np.nonzero(near & (box_h.min(axis=1) > 0)[:, None])
        if len(bi):
            hit[bi, oi] = _obb_overlap(
                box_c[bi], box_r[bi], box_h[bi], self._oc[oi], self._orot[oi], self._oh[oi]
            )
        per_bin = hit.reshape(len(bins), len(halves), o).any(axis=(1, 2))
        return np.asarray(per_bin, dtype=bool)


def _circular_runs(clear: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Runs of True in a circular array, as (first index, length)."""
    n = len(clear)
    if clear.all():
        return [(0, n)]
    if not clear.any():
        return []
    start = int(np.flatnonzero(~clear)[0])  # rotate so that index 0 of the walk is blocked
    runs: list[tuple[int, int]] = []
    first, length = -1, 0
    for j in range(1, n + 1):
        i = (start + j) % n
        if clear[i]:
            if length == 0:
                first = i
            length += 1
        elif length:
            runs.append((first, length))
            length = 0
    if length:
        runs.append((first, length))
    return runs
