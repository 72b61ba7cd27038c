"""Plan-view features of the paper's ERS estimator (DESIGN §4, paper §IV, eq. 5).

All features are computed in plan view (x, y) with the target at the origin, for many base
positions at once (vectorised over points; the only Python loops are over obstacles and
over a footprint's edges). Obstacles are represented by their plan-view footprints
(``Obstacle.footprint()``: a CCW convex polygon, 0 distance inside, closed-set semantics).

Columns of ``compute_features`` (``BASE_FEATURES`` order), with units:

``L1`` (m)
    distance from the point to the closest obstacle footprint (0 inside or on it), capped
    at ``L1_CAP_M``.
``L2`` (m)
    distance from the point to the target (the origin).
``theta`` (rad, in [0, pi])
    angle at the point between the direction to the closest point of the closest obstacle
    and the direction to the target; 0 when the obstacle lies straight ahead, pi when it
    lies straight behind.
``L3`` (m)
    width of the widest obstacle-free corridor: the largest ``w`` (capped at ``L3_CAP_M``)
    such that the rectangle of width ``w`` centred on the segment from the point to the
    target (not extended beyond its endpoints) overlaps no footprint.
``FF`` (m^3 / m^2 = m)
    force field of eq. 5: sum over the ``n`` closest obstacles of
    ``volume / max(d, FF_DISTANCE_FLOOR_M)^2`` with ``d`` the footprint distance (as for
    L1, but not capped).

Fixed values (documented conventions):

* no obstacles: ``L1 = L1_CAP_M``, ``theta = THETA_NO_OBSTACLE`` ("obstacle behind"),
  ``L3 = L3_CAP_M``, ``FF = 0``;
* point inside (or on) a footprint (``L1 = 0``): ``theta = 0``; L3 is then 0 as well;
* point at the target (``L2 = 0``): ``theta = 0``; the segment degenerates and its
  direction is undefined, so ``L3 = min(L3_CAP_M, 2 * dist(origin, footprints))``: the
  diameter of the largest obstacle-free disc at the target, which is the smallest limit of
  L3 over all directions of approach to the target;
* ties for "closest obstacle" (theta, FF with ``ff_n_closest``) go to the obstacle listed
  first in the scene.

``FEATURE_SET_VERSION`` must be bumped whenever any value computed here changes.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from ers.geometry import FloatArray, closest_point_on_polygon
from ers.scene import Scene

#: Version of the feature definitions below; bump on any change of computed values.
FEATURE_SET_VERSION = "1"

#: Names of the columns returned by ``compute_features`` (in order).
BASE_FEATURES: tuple[str, ...] = ("L1", "L2", "theta", "L3", "FF")

#: m, L1 when there are no obstacles, and the upper cap of L1.
L1_CAP_M = 3.0
#: rad, theta when there are no obstacles ("obstacle behind").
THETA_NO_OBSTACLE = math.pi
#: m, upper cap of L3 (and its value when there are no obstacles).
L3_CAP_M = 1.0
#: m, smallest distance used in the FF denominator (keeps FF finite inside obstacles).
FF_DISTANCE_FLOOR_M = 0.05

_N_FEATURES = len(BASE_FEATURES)


def obstacle_footprints(scene: Scene) -> list[FloatArray]:
    """Plan-view footprints of the scene's obstacles.

    Parameters
    ----------
    scene : Scene
        The scene.

    Returns
    -------
    list of ndarray
        One ``(k, 2)`` CCW convex polygon (m) per obstacle, in scene order.
    """
    return [np.asarray(o.footprint(), dtype=np.float64) for o in scene.obstacles]


def _as_points(points: ArrayLike) -> FloatArray:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must be an (N, 2) array, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("points must be finite")
    return pts


def _corridor_half_width(
    polygon: FloatArray, points: FloatArray, unit: FloatArray, length: FloatArray
) -> FloatArray:
    """Largest half-width (m) of the corridor from each point to the target left by a polygon.

    In the frame of each segment (``t`` along ``unit`` from the point, ``v`` perpendicular),
    the part of the convex polygon inside the slab ``0 <= t <= length`` is convex, so its
    minimum ``|v|`` is attained at one of its vertices: the polygon's vertices inside the
    slab and the crossings of its edges with the lines ``t = 0`` and ``t = length``. If those
    candidates have both signs of ``v`` (or a zero) the clipped part meets the segment and
    the half-width is 0. ``inf`` where the polygon does not meet the slab.

    Parameters
    ----------
    polygon : ndarray
        ``(k, 2)`` convex polygon (m).
    points : ndarray
        ``(N, 2)`` segment start points (m).
    unit : ndarray
        ``(N, 2)`` unit vectors from the points towards the target.
    length : ndarray
        ``(N,)`` segment lengths (m), all > 0.

    Returns
    -------
    ndarray
        ``(N,)`` half-widths (m), ``>= 0`` or ``inf``.
    """
    rel_x = polygon[None, :, 0] - points[:, 0:1]  # (N, k)
    rel_y = polygon[None, :, 1] - points[:, 1:2]
    ux = unit[:, 0:1]
    uy = unit[:, 1:2]
    t = rel_x * ux + rel_y * uy  # along the segment
    v = ux * rel_y - uy * rel_x  # perpendicular (left positive)
    ell = length[:, None]

    inf = np.inf
    in_slab = (t >= 0.0) & (t <= ell)
    v_min = np.where(in_slab, v, inf).min(axis=1)
    v_max = np.where(in_slab, v, -inf).max(axis=1)

    t_next = np.roll(t, -1, axis=1)
    v_next = np.roll(v, -1, axis=1)
    dt = t_next - t
    safe_dt = np.where(dt != 0.0, dt, 1.0)
    for level in (np.zeros_like(ell), ell):
        crosses = (t - level) * (t_next - level) < 0.0  # strict: dt != 0 here
        s = (level - t) / safe_dt
        v_cross = v + s * (v_next - v)
        v_min = np.minimum(v_min, np.where(crosses, v_cross, inf).min(axis=1))
        v_max = np.maximum(v_max, np.where(crosses, v_cross, -inf).max(axis=1))

    half: FloatArray = np.where(
        v_min > 0.0, v_min, np.where(v_max < 0.0, -v_max, 0.0)
    )  # v_min > 0 also covers "no candidate" (v_min = inf)
    return half


def compute_features(
    scene: Scene, points: ArrayLike, *, ff_n_closest: int | None = None
) -> FloatArray:
    """Features ``BASE_FEATURES`` of the given base positions (see the module docstring).

    Parameters
    ----------
    scene : Scene
        Scene providing the obstacles (target at the origin).
    points : array_like
        ``(N, 2)`` plan-view base positions (m).
    ff_n_closest : int or None, optional
        Number ``n >= 1`` of closest obstacles summed in FF (eq. 5); ``None`` (default) or
        ``n`` at least the number of obstacles means all of them.

    Returns
    -------
    ndarray
        ``(N, 5)`` float64, columns L1 (m), L2 (m), theta (rad), L3 (m), FF (m).

    Raises
    ------
    ValueError
        If ``points`` is not a finite ``(N, 2)`` array or ``ff_n_closest < 1``.
    """
    if ff_n_closest is not None and (
        isinstance(ff_n_closest, bool) or not isinstance(ff_n_closest, int) or ff_n_closest < 1
    ):
        raise ValueError(f"ff_n_closest must be a positive int or None, got {ff_n_closest!r}")
    pts = _as_points(points)
    n = pts.shape[0]
    out = np.empty((n, _N_FEATURES), dtype=np.float64)
    l2 = np.hypot(pts[:, 0], pts[:, 1])
    out[:, 1] = l2
    footprints = obstacle_footprints(scene)
    if not footprints or n == 0:
        out[:, 0] = L1_CAP_M
        out[:, 2] = THETA_NO_OBSTACLE
        out[:, 3] = L3_CAP_M
        out[:, 4] = 0.0
        return out

    at_target = l2 == 0.0
    safe_l2 = np.where(at_target, 1.0, l2)
    unit = -pts / safe_l2[:, None]  # direction to the target
    moving = ~at_target

    m = len(footprints)
    dist = np.empty((n, m), dtype=np.float64)
    best_d = np.full(n, np.inf)
    best_c = np.zeros((n, 2))
    half = np.full(n, np.inf)
    origin_clear = np.inf  # m, distance from the target to the closest footprint
    origin = np.zeros((1, 2))
    for j, poly in enumerate(footprints):
        closest = closest_point_on_polygon(pts, poly)
        d = np.hypot(closest[:, 0] - pts[:, 0], closest[:, 1] - pts[:, 1])
        dist[:, j] = d
        better = d < best_d
        best_d = np.where(better, d, best_d)
        best_c = np.where(better[:, None], closest, best_c)
        half = np.minimum(half, _corridor_half_width(poly, pts, unit, safe_l2))
        c0 = closest_point_on_polygon(origin, poly)[0]
        origin_clear = min(origin_clear, math.hypot(float(c0[0]), float(c0[1])))

    # L1
    out[:, 0] = np.minimum(best_d, L1_CAP_M)

    # theta = atan2(|a x b|, a . b) with a = to the closest point, b = to the target
    ax = best_c[:, 0] - pts[:, 0]
    ay = best_c[:, 1] - pts[:, 1]
    bx = -pts[:, 0]
    by = -pts[:, 1]
    theta = np.arctan2(np.abs(ax * by - ay * bx), ax * bx + ay * by)
    out[:, 2] = np.where((best_d == 0.0) | at_target, 0.0, theta)

    # L3
    l3 = np.minimum(2.0 * half, L3_CAP_M)
    out[:, 3] = np.where(moving, l3, min(2.0 * origin_clear, L3_CAP_M))

    # FF (eq. 5)
    volumes = np.array([o.volume() for o in scene.obstacles], dtype=np.float64)
    weight = volumes[None, :] / np.maximum(dist, FF_DISTANCE_FLOOR_M) ** 2  # (N, m)
    if ff_n_closest is not None and ff_n_closest < m:
        order = np.argsort(dist, axis=1, kind="stable")[:, :ff_n_closest]
        weight = np.take_along_axis(weight, order, axis=1)
    out[:, 4] = weight.sum(axis=1)
    return out


def grid_features(scene: Scene, *, ff_n_closest: int | None = None) -> FloatArray:
    """Features of every cell centre of the scene's grid.

    Parameters
    ----------
    scene : Scene
        The scene; its ``grid.points()`` are the base positions.
    ff_n_closest : int or None, optional
        As for ``compute_features``.

    Returns
    -------
    ndarray
        ``(ny, nx, 5)`` float64; ``[j, i]`` holds the features of ``grid.points()[j, i]``.
    """
    grid_pts = scene.grid.points()
    ny, nx = grid_pts.shape[:2]
    feats = compute_features(scene, grid_pts.reshape(-1, 2), ff_n_closest=ff_n_closest)
    out: FloatArray = feats.reshape(ny, nx, _N_FEATURES)
    return out
