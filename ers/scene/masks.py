"""Cells where the wheelchair cannot put the arm's base (DESIGN section 2).

Shared by the exact labeller and the estimator; numpy only (no PyBullet), so that the
service can apply the same masks without the simulator.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from ers.scene import Scene
from ers.scene.geometry import (
    GEOMETRY_EPS,
    box_corners,
    box_slab_projection,
    convex_hull,
    point_polygon_distance,
    points_in_polygon,
)

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: The arm's base cylinder used for the feasibility test (m): DESIGN section 2 (radius) and
#: the facts sheet (height). tests/test_layers.py checks they equal ``ers.robot.arm``'s.
BASE_RADIUS_M = 0.05
BASE_HEIGHT_M = 0.157


def base_blocking_polygon(
    center: Sequence[float], size: Sequence[float], rotation: FloatArray, z0: float, z1: float
) -> FloatArray | None:
    """Plan-view shape of the part of a box between heights z0 and z1 (None if none).

    A vertical cylinder with its axis at p, spanning z0..z1, overlaps the box exactly when
    p is closer than the radius to this polygon (as
    :func:`ers.scene.geometry.box_intersects_vertical_cylinder` tests one point at a time).
    """
    c = np.asarray(center, dtype=np.float64)
    rot = np.asarray(rotation, dtype=np.float64)
    corners = box_corners(c, size, rot)
    lo, hi = max(float(corners[:, 2].min()), z0), min(float(corners[:, 2].max()), z1)
    if hi - lo <= GEOMETRY_EPS:
        return None
    if abs(rot[2, 0]) <= GEOMETRY_EPS and abs(rot[2, 1]) <= GEOMETRY_EPS:
        return convex_hull(corners[:4, :2])
    return box_slab_projection(c, size, rot, lo, hi)


def base_infeasible(scene: Scene, points: FloatArray) -> BoolArray:
    """Cells whose base cylinder overlaps an obstacle or the target. points: (..., 2) m."""
    flat = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    z0, z1 = scene.base_z, scene.base_z + BASE_HEIGHT_M
    bad = np.zeros(len(flat), dtype=bool)
    if z1 >= 0.0 and z0 <= scene.target.height:
        bad |= np.hypot(flat[:, 0], flat[:, 1]) < scene.target.radius + BASE_RADIUS_M
    for ob in scene.obstacles:
        rot = ob.rotation()
        region = None
        if ob.quaternion is None:
            # yaw only: the box spans exactly centre z +- half its height (what
            # base_blocking_polygon finds from the corners, without building the polygon)
            half_z = ob.size[2] / 2.0
            lo, hi = max(-half_z + ob.center[2], z0), min(half_z + ob.center[2], z1)
            if hi - lo <= GEOMETRY_EPS:
                continue
        else:
            region = base_blocking_polygon(ob.center, ob.size, rot, z0, z1)
            if region is None:
                continue
        if region is None or (abs(rot[2, 0]) <= GEOMETRY_EPS and abs(rot[2, 1]) <= GEOMETRY_EPS):
            # upright box: distance to its footprint rectangle, in the rectangle's frame
            c, s = rot[0, 0], rot[1, 0]
            dx, dy = flat[:, 0] - ob.center[0], flat[:, 1] - ob.center[1]
            u = np.maximum(np.abs(c * dx + s * dy) - ob.size[0] / 2, 0.0)
            v = np.maximum(np.abs(-s * dx + c * dy) - ob.size[1] / 2, 0.0)
            bad |= u * u + v * v < BASE_RADIUS_M * BASE_RADIUS_M
        else:
            bad |= point_polygon_distance(flat, region) < BASE_RADIUS_M
    return bad.reshape(np.shape(points)[:-1])


def table_masked(scene: Scene, points: FloatArray) -> BoolArray:
    """Cells on the table footprint (expanded by its clearance): ERS 0."""
    pts = np.asarray(points, dtype=np.float64)
    if scene.table is None:
        return np.zeros(pts.shape[:-1], dtype=bool)
    flat = pts.reshape(-1, 2)
    return np.asarray(scene.table.contains(flat), dtype=bool).reshape(pts.shape[:-1])


def keep_out_masked(scene: Scene, points: FloatArray) -> BoolArray:
    """Cells whose base lies in one of the scene's keep-out polygons (boundary included):
    the wheelchair must not go there, so their ERS is 0."""
    pts = np.asarray(points, dtype=np.float64)
    out = np.zeros(pts.shape[:-1], dtype=bool)
    if not scene.keep_out:
        return out
    flat = pts.reshape(-1, 2)
    for poly in scene.keep_out:
        out |= points_in_polygon(flat, np.asarray(poly, dtype=np.float64)).reshape(out.shape)
    return out


def outside_allowed(scene: Scene, points: FloatArray) -> BoolArray:
    """Cells outside the scene's allowed region (none when it has no region): they keep
    their ERS but are never recommended."""
    pts = np.asarray(points, dtype=np.float64)
    if scene.allowed_region is None:
        return np.zeros(pts.shape[:-1], dtype=bool)
    region = np.asarray(scene.allowed_region, dtype=np.float64)
    inside = points_in_polygon(pts.reshape(-1, 2), region).reshape(pts.shape[:-1])
    return ~inside


def allowed_cells(scene: Scene, points: FloatArray) -> BoolArray | None:
    """Cells the recommendation may pick by the allowed region (None: no region, all)."""
    return None if scene.allowed_region is None else ~outside_allowed(scene, points)


def zero_cells(scene: Scene, points: FloatArray) -> BoolArray:
    """Cells that are 0 whatever the arm can do: infeasible base, table footprint, or a
    keep-out region."""
    return (
        base_infeasible(scene, points)
        | table_masked(scene, points)
        | keep_out_masked(scene, points)
    )
