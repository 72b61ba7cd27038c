"""Random scene generator following the paper (DESIGN §2).

Each obstacle is a box with every side uniform in [0.10, 0.35] m, resting on the table
(centre z = dz/2), with yaw uniform in [0, pi) and its centre at a horizontal distance
uniform in [0.10, 1.00] m from the target at a uniform random bearing. Candidates that
intersect the target cylinder or (in plan view, touching included) an already placed
obstacle are rejected and redrawn. Only ``np.random.default_rng(seed)`` is used, so the same
arguments always give the same scene.
"""

from __future__ import annotations

import math

import numpy as np

from ers.errors import SceneError
from ers.scene import MAX_OBSTACLES, Grid, Obstacle, Scene, Table, Target
from ers.scene.geometry import (
    FloatArray,
    box_intersects_vertical_cylinder,
    convex_polygons_intersect,
    rect_corners,
    rotation_z,
)

OBSTACLE_SIDE_MIN_M = 0.10  # m, smallest obstacle side
OBSTACLE_SIDE_MAX_M = 0.35  # m, largest obstacle side
OBSTACLE_DIST_MIN_M = 0.10  # m, smallest horizontal distance of an obstacle centre to the target
OBSTACLE_DIST_MAX_M = 1.00  # m, largest horizontal distance of an obstacle centre to the target
MAX_PLACEMENT_ATTEMPTS = 10_000  # candidate draws per scene before giving up


def _draw(rng: np.random.Generator) -> tuple[float, float, float, float, float, float, float]:
    """One candidate (x, y, z, dx, dy, dz, yaw); the draw order is part of determinism."""
    dx, dy, dz = (float(v) for v in rng.uniform(OBSTACLE_SIDE_MIN_M, OBSTACLE_SIDE_MAX_M, 3))
    yaw = float(rng.uniform(0.0, math.pi))
    dist = float(rng.uniform(OBSTACLE_DIST_MIN_M, OBSTACLE_DIST_MAX_M))
    bearing = float(rng.uniform(0.0, 2.0 * math.pi))
    return dist * math.cos(bearing), dist * math.sin(bearing), dz / 2.0, dx, dy, dz, yaw


def random_obstacle(rng: np.random.Generator) -> Obstacle:
    """Draw one obstacle candidate (not yet checked against the target or other obstacles)."""
    x, y, z, dx, dy, dz, yaw = _draw(rng)
    return Obstacle(center=(x, y, z), size=(dx, dy, dz), yaw=yaw)


def random_scene(
    n_obstacles: int,
    seed: int,
    *,
    target: Target | None = None,
    table: Table | None = None,
    grid: Grid | None = None,
    max_attempts: int = MAX_PLACEMENT_ATTEMPTS,
) -> Scene:
    """A random scene with ``n_obstacles`` (0..64) obstacles; deterministic in its arguments.

    Raises ``SceneError`` for an out-of-range count or seed, or when ``max_attempts``
    candidate draws in total (default ``MAX_PLACEMENT_ATTEMPTS``) did not place every
    obstacle. The table (default none, as the paper trains without it) is only carried into
    the scene; obstacles are not kept off it.
    """
    if isinstance(n_obstacles, bool) or not isinstance(n_obstacles, int):
        raise SceneError(f"n_obstacles must be an int, got {type(n_obstacles).__name__}")
    if not 0 <= n_obstacles <= MAX_OBSTACLES:
        raise SceneError(f"n_obstacles must be in 0..{MAX_OBSTACLES}, got {n_obstacles}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SceneError(f"seed must be a non-negative int, got {seed!r}")
    if max_attempts < 1:
        raise SceneError(f"max_attempts must be at least 1, got {max_attempts}")
    tgt = target if target is not None else Target()
    rng = np.random.default_rng(seed)
    placed: list[Obstacle] = []
    footprints: list[FloatArray] = []
    circles: list[tuple[float, float, float]] = []  # plan-view bounding circles (x, y, r)
    attempts = 0
    while len(placed) < n_obstacles:
        if attempts >= max_attempts:
            raise SceneError(
                f"could not place {n_obstacles} obstacles without overlaps in "
                f"{max_attempts} attempts (placed {len(placed)}; seed {seed})"
            )
        attempts += 1
        x, y, z, dx, dy, dz, yaw = _draw(rng)
        if box_intersects_vertical_cylinder(
            (x, y, z), (dx, dy, dz), rotation_z(yaw), (0.0, 0.0), tgt.radius, 0.0, tgt.height
        ):
            continue
        cr = math.hypot(dx, dy) / 2.0
        fp = rect_corners((x, y), (dx, dy), yaw)
        if any(
            math.hypot(x - ox, y - oy) <= cr + orad and convex_polygons_intersect(fp, other)
            for (ox, oy, orad), other in zip(circles, footprints, strict=True)
        ):
            continue
        placed.append(Obstacle(center=(x, y, z), size=(dx, dy, dz), yaw=yaw))
        footprints.append(fp)
        circles.append((x, y, cr))
    return Scene(
        target=tgt,
        obstacles=placed,
        table=table,
        base_z=0.0,
        grid=grid if grid is not None else Grid(),
    )
