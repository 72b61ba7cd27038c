"""Which grasp goal configurations stay clear of a scene's obstacles (numpy only).

The capability cache holds, for every default-grid cell and direction, IK goal
configurations that are valid without obstacles. Whether at least one of them is still
collision-free among the obstacles decides most of the exact CDGT (the labeller's first
filter; the straight segment or RRT-Connect rarely fails after it). This module
approximates that test without PyBullet: the arm links 2 to 5 at each goal are covered by
spheres along their URDF collision cylinders, and a sphere hits an obstacle when it comes
closer than its radius to the obstacle's box. The hand is :mod:`ers.hand`'s job.

The sphere centres of the first ``GOALS_KEPT`` goals of every (cell, direction) are
computed once by forward kinematics and stored with the model (``GoalSpheres``), so that a
scene costs only the sphere-box tests.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import numpy.typing as npt

from ers import arm
from ers.directions import N_DIRECTIONS
from ers.hand import _origin
from ers.scene import Grid, Scene

FloatArray = npt.NDArray[np.float64]

#: Goals per (cell, direction) checked (the nearest to the start first).
GOALS_KEPT = 3
#: Links covered by spheres (link_1 stands on the base; the hand is ers.hand's).
SPHERE_LINKS = ("j2n6s300_link_2", "j2n6s300_link_3", "j2n6s300_link_4", "j2n6s300_link_5")
#: Largest gap between sphere centres along a cylinder (m).
SPHERE_SPACING_M = 0.06


@lru_cache(maxsize=1)
def link_spheres() -> tuple[npt.NDArray[np.int64], FloatArray, FloatArray]:
    """(link frame index (S,), centre in that link's frame (S, 3), radius (S,)).

    Spheres of radius sqrt(r^2 + (s/2)^2), spaced at most s apart along each collision
    cylinder of radius r, cover the cylinder."""
    root = ET.fromstring(arm.urdf_path().read_bytes())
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
            t = _origin(col.find("origin"))
            n = max(2, math.ceil(length / SPHERE_SPACING_M) + 1)
            step = length / (n - 1)
            for s in np.linspace(-length / 2, length / 2, n):
                centres.append(t[:3, 3] + s * t[:3, 2])
                idx.append(frame_of[name])
                radii.append(math.sqrt(r * r + (step / 2) ** 2))
    return np.asarray(idx), np.asarray(centres), np.asarray(radii)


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

    def open_mask(self, scene: Scene, candidates: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """(ny, nx) 17-bit masks: directions among ``candidates`` (ny, nx masks) with at
        least one stored goal whose spheres clear every obstacle."""
        ny, nx = candidates.shape
        bits = ((candidates[:, :, None] >> np.arange(N_DIRECTIONS)) & 1).astype(bool)
        if not scene.obstacles:
            return candidates.copy()
        sel = np.argwhere(bits)  # (M, 3): iy, ix, k
        if len(sel) == 0:
            return np.zeros_like(candidates)
        key = (sel[:, 0], sel[:, 1], sel[:, 2])
        bc = self.bound_centres[key]  # (M, G, 3)
        br = self.bound_radii[key]  # (M, G)
        exists = ~np.isnan(bc[:, :, 0])
        blocked = np.zeros(exists.shape, dtype=bool)
        r2 = (self.radii * self.radii).astype(np.float32)
        for ob in scene.obstacles:
            center = np.asarray(ob.center, dtype=np.float32)
            half = np.asarray(ob.size, dtype=np.float64) / 2
            reach = br + float(np.linalg.norm(half))
            rel = bc - center
            near = (np.einsum("mgi,mgi->mg", rel, rel) < reach * reach) & ~blocked
            if not near.any():
                continue
            m_idx, g_idx = np.nonzero(near)
            pts = self.centres[sel[m_idx, 0], sel[m_idx, 1], sel[m_idx, 2], g_idx]  # (P, S, 3)
            # float32 throughout: centimetre-scale clearances, half the memory traffic
            local = (pts - center) @ ob.rotation().astype(np.float32)
            d = np.maximum(np.abs(local) - half.astype(np.float32), np.float32(0.0))
            hit = (np.einsum("psi,psi->ps", d, d) < r2).any(axis=1)
            blocked[m_idx[hit], g_idx[hit]] = True
        ok = (exists & ~blocked).any(axis=1)
        out = np.zeros_like(candidates)
        np.bitwise_or.at(out, (sel[ok, 0], sel[ok, 1]), (1 << sel[ok, 2]).astype(np.int64))
        return out
