"""Cells where the wheelchair cannot put the arm's base (DESIGN section 2).

Shared by the exact labeller and the estimator; numpy only (no PyBullet), so that the
service can apply the same masks without the simulator.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ers import arm
from ers.geometry import box_intersects_vertical_cylinder
from ers.scene import Scene

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: The arm's base cylinder used for the feasibility test (m), from the facts sheet.
BASE_RADIUS_M = arm.BASE_CYLINDER_RADIUS_M
BASE_HEIGHT_M = arm.BASE_CYLINDER_HEIGHT_M


def base_infeasible(scene: Scene, points: FloatArray) -> BoolArray:
    """Cells whose base cylinder overlaps an obstacle or the target. points: (..., 2) m."""
    flat = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    z0, z1 = scene.base_z, scene.base_z + BASE_HEIGHT_M
    bad = np.zeros(len(flat), dtype=bool)
    if z1 >= 0.0 and z0 <= scene.target.height:
        bad |= np.hypot(flat[:, 0], flat[:, 1]) < scene.target.radius + BASE_RADIUS_M
    for ob in scene.obstacles:
        rot = ob.rotation()
        center, size = np.asarray(ob.center), np.asarray(ob.size)
        # cheap reject: farther than the box's circumradius plus the base radius
        reach = float(np.linalg.norm(size)) / 2 + BASE_RADIUS_M
        near = np.hypot(flat[:, 0] - center[0], flat[:, 1] - center[1]) <= reach
        for idx in np.flatnonzero(near & ~bad):
            if box_intersects_vertical_cylinder(
                center, size, rot, flat[idx], BASE_RADIUS_M, z0, z1
            ):
                bad[idx] = True
    return bad.reshape(np.shape(points)[:-1])


def table_masked(scene: Scene, points: FloatArray) -> BoolArray:
    """Cells on the table footprint (expanded by its clearance): ERS 0."""
    pts = np.asarray(points, dtype=np.float64)
    if scene.table is None:
        return np.zeros(pts.shape[:-1], dtype=bool)
    flat = pts.reshape(-1, 2)
    return np.asarray(scene.table.contains(flat), dtype=bool).reshape(pts.shape[:-1])


def zero_cells(scene: Scene, points: FloatArray) -> BoolArray:
    """Cells that are 0 whatever the arm can do: infeasible base or table footprint."""
    return base_infeasible(scene, points) | table_masked(scene, points)
