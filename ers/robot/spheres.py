"""Which grasp goal configurations stay clear of a scene's obstacles (numpy only).

The capability cache holds, for every default-grid cell and direction, IK goal
configurations that are valid without obstacles. Whether at least one of them is still
collision-free among the obstacles decides most of the exact CDGT (the labeller's first
filter; the straight segment or RRT-Connect rarely fails after it). This module
approximates that test without PyBullet: the arm links 2 to 5 at each goal are covered by
spheres along their URDF collision cylinders, and a sphere hits an obstacle when it comes
closer than its radius to the obstacle's box. The hand is :mod:`ers.robot.hand`'s job.

The sphere centres of the first ``GOALS_KEPT`` goals of every (cell, direction) are
computed once by forward kinematics and stored with the model (``GoalSpheres``), so that a
scene costs only the sphere-box tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numba
import numpy as np
import numpy.typing as npt

from ers.robot import arm
from ers.scene import Grid, Scene
from ers.scene.directions import N_DIRECTIONS

FloatArray = npt.NDArray[np.float64]

#: Goals per (cell, direction) checked (the nearest to the start first).
GOALS_KEPT = 3
#: Links covered by spheres (link_1 stands on the base; the hand is ers.robot.hand's).
SPHERE_LINKS = ("j2n6s300_link_2", "j2n6s300_link_3", "j2n6s300_link_4", "j2n6s300_link_5")
#: Largest gap between sphere centres along a cylinder (m).
SPHERE_SPACING_M = 0.06


@lru_cache(maxsize=1)
def link_spheres() -> tuple[npt.NDArray[np.int64], FloatArray, FloatArray]:
    """(link frame index (S,), centre in that link's frame (S, 3), radius (S,)).

    Spheres of radius sqrt(r^2 + (s/2)^2), spaced at most s apart along each collision
    cylinder of radius r, cover the cylinder."""
    root = arm.urdf_root()
    frame_of = {f"j2n6s300_link_{i}": i - 1 for i in range(1, 7)}
    idx, centres, radii = [], [], []
    for link in root.iter("link"):
        name = str(link.get("name"))
        if name not in SPHERE_LINKS:
            continue
        for col in link.iter("collision"):
            cyl = col.find("geometry/cylinder")
            if cyl is None:
                continue
            r, length = float(str(cyl.get("radius"))), float(str(cyl.get("length")))
            t = arm.origin_transform(col.find("origin"))
            n = max(2, math.ceil(length / SPHERE_SPACING_M) + 1)
            step = length / (n - 1)
            for s in np.linspace(-length / 2, length / 2, n):
                centres.append(t[:3, 3] + s * t[:3, 2])
                idx.append(frame_of[name])
                radii.append(math.sqrt(r * r + (step / 2) ** 2))
    return np.asarray(idx), np.asarray(centres), np.asarray(radii)


@numba.njit(cache=True, nogil=True)  # type: ignore[misc]
def _open_mask_kernel(
    cand: Any,
    centres: Any,
    bound_c: Any,
    bound_r: Any,
    r2: Any,
    ob_c: Any,
    ob_rot: Any,
    ob_half: Any,
    ob_reach: Any,
    out: Any,
) -> None:  # pragma: no cover - compiled
    ny, nx = cand.shape
    n_dir, n_goal, n_sph = centres.shape[2], centres.shape[3], centres.shape[4]
    n_obs = ob_c.shape[0]
    for cell in range(ny * nx):
        iy = cell // nx
        ix = cell % nx
        m = cand[iy, ix]
        res = 0
        for k in range(n_dir):
            if not (m >> k) & 1:
                continue
            for g in range(n_goal):
                if np.isnan(bound_c[iy, ix, k, g, 0]):
                    continue
                clear = True
                for o in range(n_obs):
                    dx = bound_c[iy, ix, k, g, 0] - ob_c[o, 0]
                    dy = bound_c[iy, ix, k, g, 1] - ob_c[o, 1]
                    dz = bound_c[iy, ix, k, g, 2] - ob_c[o, 2]
                    lim = bound_r[iy, ix, k, g] + ob_reach[o]
                    if dx * dx + dy * dy + dz * dz >= lim * lim:
                        continue
                    for sph in range(n_sph):
                        px = centres[iy, ix, k, g, sph, 0] - ob_c[o, 0]
                        py = centres[iy, ix, k, g, sph, 1] - ob_c[o, 1]
                        pz = centres[iy, ix, k, g, sph, 2] - ob_c[o, 2]
                        d2 = 0.0
                        for a in range(3):
                            # coordinate along the box's axis a (a column of its rotation)
                            u = px * ob_rot[o, 0, a] + py * ob_rot[o, 1, a] + pz * ob_rot[o, 2, a]
                            e = abs(u) - ob_half[o, a]
                            if e > 0.0:
                                d2 += e * e
                        if d2 < r2[sph]:
                            clear = False
                            break
                    if not clear:
                        break
                if clear:
                    res |= 1 << k
                    break
        out[iy, ix] = res


@dataclass(frozen=True)
class GoalSpheres:
    """World-frame sphere centres of the arm at the stored goals of a grid.

    centres: (ny, nx, 17, GOALS_KEPT, S, 3) float32, NaN where there is no goal.
    radii: (S,).
    """

    centres: npt.NDArray[np.float32]
    radii: FloatArray
    grid: dict[str, float | int]
    #: bounding sphere of each goal's spheres: centre (ny, nx, 17, G, 3), radius (..., G)
    bound_centres: npt.NDArray[np.float32]
    bound_radii: npt.NDArray[np.float32]

    @classmethod
    def from_goals(cls, goals: FloatArray, grid: Grid, base_z: float) -> GoalSpheres:
        """From the capability cache's goals (ny, nx, 17, K, 6), base yaw 0 at each cell."""
        g = goals[:, :, :, :GOALS_KEPT, :]
        ny, nx = g.shape[:2]
        flat = g.reshape(-1, 6)
        have = ~np.isnan(flat[:, 0])
        idx, local, radii = link_spheres()
        out = np.full((flat.shape[0], len(idx), 3), np.nan)
        if have.any():
            frames = arm.joint_frames(flat[have])[:, idx]  # (M, S, 4, 4)
            rot = frames[..., :3, :3]
            pos = frames[..., :3, 3]
            out[have] = np.einsum("msij,sj->msi", rot, local) + pos
        base = np.concatenate([grid.points(), np.full((ny, nx, 1), base_z)], axis=-1)
        out = (
            out.reshape(ny, nx, N_DIRECTIONS, g.shape[3], len(idx), 3)
            + base[:, :, None, None, None, :]
        )
        # goals either have every sphere or none (NaN), so plain reductions stay NaN-free
        # for the goals that exist and NaN for the others, without warnings
        mid = np.full(out.shape[:-2] + (3,), np.nan)
        rad = np.full(out.shape[:-2], np.nan)
        exists = ~np.isnan(out[..., 0, 0])
        mid[exists] = out[exists].mean(axis=-2)
        rad[exists] = (np.linalg.norm(out[exists] - mid[exists][:, None, :], axis=-1) + radii).max(
            axis=-1
        )
        return cls(
            centres=out.astype(np.float32),
            radii=radii,
            grid=grid.model_dump(),
            bound_centres=mid.astype(np.float32),
            bound_radii=rad.astype(np.float32),
        )

    def warm_up(self) -> None:
        """Compile the test kernel now (once per process) rather than in a request."""
        from ers.scene import Obstacle

        probe = Scene(obstacles=[Obstacle(center=(0.5, 0.5, 0.1), size=(0.1, 0.1, 0.2))])
        ny, nx = self.centres.shape[:2]
        self.open_mask(probe, np.ones((ny, nx), dtype=np.int64))

    def open_mask(self, scene: Scene, candidates: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """(ny, nx) 17-bit masks: directions among ``candidates`` (ny, nx masks) with at
        least one stored goal whose spheres clear every obstacle."""
        ny, nx = candidates.shape
        if not scene.obstacles:
            return candidates.copy()
        obs = scene.obstacles
        centers = np.asarray([ob.center for ob in obs], dtype=np.float32)
        rots = np.asarray([ob.rotation() for ob in obs], dtype=np.float32)
        halves = np.asarray([ob.size for ob in obs], dtype=np.float32) / np.float32(2.0)
        reach = np.linalg.norm(halves, axis=1).astype(np.float32)
        out = np.zeros_like(candidates)
        _open_mask_kernel(
            np.ascontiguousarray(candidates, dtype=np.int64),
            self.centres,
            self.bound_centres,
            self.bound_radii,
            (self.radii * self.radii).astype(np.float32),
            centers,
            rots,
            halves,
            reach,
            out,
        )
        return out
