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

from ers.geometry import GEOMETRY_EPS, FloatArray, point_polygon_distance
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
_CHUNK_POINTS = 2048  # points per vectorised block (keeps temporaries in cache)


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


class _Footprints:
    """All footprints padded to a common vertex count ``K``, laid out ``(K, m, 1)``.

    A polygon with fewer than ``K`` vertices repeats its last vertex; the extra edges have
    zero length, which changes neither the distance, the inside test nor the edge crossings.
    """

    def __init__(self, footprints: list[FloatArray]) -> None:
        k_max = max(p.shape[0] for p in footprints)
        verts = np.empty((k_max, len(footprints), 2), dtype=np.float64)
        for j, poly in enumerate(footprints):
            k = poly.shape[0]
            verts[:k, j] = poly
            verts[k:, j] = poly[-1]
        self.vx = verts[:, :, 0:1]  # (K, m, 1) m
        self.vy = verts[:, :, 1:2]
        self.ex = np.roll(self.vx, -1, axis=0) - self.vx  # edge vectors (m)
        self.ey = np.roll(self.vy, -1, axis=0) - self.vy
        len2 = self.ex * self.ex + self.ey * self.ey
        self.inv_len2 = np.divide(1.0, len2, out=np.zeros_like(len2), where=len2 > 0.0)
        # Only polygons with an interior (>= 3 vertices) contain points.
        self.solid = np.array([p.shape[0] >= 3 for p in footprints])[:, None]  # (m, 1)


def _distances(
    fp: _Footprints, px: FloatArray, py: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Footprint distances and the offset to the closest point of the closest footprint.

    Parameters
    ----------
    fp : _Footprints
        The padded footprints (``m`` of them).
    px, py : ndarray
        ``(n,)`` point coordinates (m).

    Returns
    -------
    dist : ndarray
        ``(m, n)`` distance (m) from each point to each footprint (0 inside or on it).
    off_x, off_y : ndarray
        ``(n,)`` vector (m) from each point to the closest point of its closest footprint
        (first in scene order on ties); 0 inside.
    """
    rx = px - fp.vx  # (K, m, n): point relative to each edge start
    ry = py - fp.vy
    t = rx * fp.ex
    t += ry * fp.ey
    t *= fp.inv_len2
    np.clip(t, 0.0, 1.0, out=t)
    dx = rx - t * fp.ex  # point minus closest point of the edge
    dy = ry - t * fp.ey
    d2 = dx * dx
    d2 += dy * dy
    cross = fp.ex * ry
    cross -= fp.ey * rx
    inside = np.all(cross >= -GEOMETRY_EPS, axis=0) & fp.solid  # (m, n)
    dist: FloatArray = np.where(inside, 0.0, np.sqrt(d2.min(axis=0)))

    cols = np.arange(px.shape[0])
    j_best = np.argmin(dist, axis=0)  # (n,)
    k_best = np.argmin(d2[:, j_best, cols], axis=0)
    on = ~inside[j_best, cols]
    off_x: FloatArray = np.where(on, -dx[k_best, j_best, cols], 0.0)
    off_y: FloatArray = np.where(on, -dy[k_best, j_best, cols], 0.0)
    return dist, off_x, off_y


def _corridor_half_widths(
    fp: _Footprints, ux: FloatArray, uy: FloatArray, length: FloatArray
) -> FloatArray:
    """Largest half-width (m) of the corridor from each point to the target left by each footprint.

    The segment runs from the target (origin) to ``length * (ux, uy)``. In its frame
    (``s = q . u`` along it from the target, ``v = q x u`` perpendicular), the part of a convex
    polygon inside the slab ``0 <= s <= length`` is convex, so its minimum ``|v|`` is attained
    at one of its vertices: the polygon's vertices inside the slab and the crossings of its
    edges with the lines ``s = 0`` and ``s = length``. If those candidates have both signs of
    ``v`` (or a zero), the clipped part meets the segment and the half-width is 0.

    Parameters
    ----------
    fp : _Footprints
        The padded footprints (``m`` of them).
    ux, uy : ndarray
        ``(n,)`` unit vectors from the target towards the points.
    length : ndarray
        ``(n,)`` segment lengths (m).

    Returns
    -------
    ndarray
        ``(m, n)`` half-widths (m): ``>= 0``, ``inf`` where the footprint misses the slab.
    """
    s = fp.vx * ux  # (K, m, n)
    s += fp.vy * uy
    v = fp.vx * uy
    v -= fp.vy * ux
    s_next = np.roll(s, -1, axis=0)
    v_next = np.roll(v, -1, axis=0)
    ds = s_next - s
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = (v_next - v) / ds  # dv/ds along each edge; only used where ds != 0

    in_slab = (s >= 0.0) & (s <= length)
    cand = np.where(in_slab, v, np.nan)
    lo: FloatArray = np.fmin.reduce(cand, axis=0)  # NaN when there is no candidate
    hi: FloatArray = np.fmax.reduce(cand, axis=0)
    for s_rel, s_rel_next in ((s, s_next), (s - length, s_next - length)):
        crosses = s_rel * s_rel_next < 0.0  # strict, so ds != 0
        cand = np.where(crosses, v - s_rel * slope, np.nan)
        lo = np.fmin(lo, np.fmin.reduce(cand, axis=0))
        hi = np.fmax(hi, np.fmax.reduce(cand, axis=0))

    half: FloatArray = np.where(
        lo > 0.0, lo, np.where(hi < 0.0, -hi, np.where(np.isnan(lo), np.inf, 0.0))
    )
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
    n_pts = pts.shape[0]
    out = np.empty((n_pts, _N_FEATURES), dtype=np.float64)
    px = np.ascontiguousarray(pts[:, 0])
    py = np.ascontiguousarray(pts[:, 1])
    l2 = np.hypot(px, py)
    out[:, 1] = l2
    footprints = obstacle_footprints(scene)
    if not footprints or n_pts == 0:
        out[:, 0] = L1_CAP_M
        out[:, 2] = THETA_NO_OBSTACLE
        out[:, 3] = L3_CAP_M
        out[:, 4] = 0.0
        return out

    fp = _Footprints(footprints)
    at_target = l2 == 0.0
    safe_l2 = np.where(at_target, 1.0, l2)
    ux = px / safe_l2  # unit vector from the target towards the point
    uy = py / safe_l2
    m = len(footprints)
    dist = np.empty((m, n_pts), dtype=np.float64)
    off_x = np.empty(n_pts, dtype=np.float64)
    off_y = np.empty(n_pts, dtype=np.float64)
    half = np.empty((m, n_pts), dtype=np.float64)
    for lo in range(0, n_pts, _CHUNK_POINTS):  # chunks keep the (K, m, n) arrays in cache
        sl = slice(lo, lo + _CHUNK_POINTS)
        dist[:, sl], off_x[sl], off_y[sl] = _distances(fp, px[sl], py[sl])
        half[:, sl] = _corridor_half_widths(fp, ux[sl], uy[sl], l2[sl])
    best_d = dist.min(axis=0)

    # L1
    out[:, 0] = np.minimum(best_d, L1_CAP_M)

    # theta = atan2(|a x b|, a . b), a = offset to the closest point, b = -p (to the target)
    theta = np.arctan2(np.abs(off_y * px - off_x * py), -(off_x * px + off_y * py))
    out[:, 2] = np.where((best_d == 0.0) | at_target, 0.0, theta)

    # L3
    out[:, 3] = np.minimum(2.0 * half.min(axis=0), L3_CAP_M)
    if np.any(at_target):
        origin = np.zeros((1, 2))
        clear = min(float(point_polygon_distance(origin, p)[0]) for p in footprints)
        out[at_target, 3] = min(2.0 * clear, L3_CAP_M)

    # FF (eq. 5)
    volumes = np.array([o.volume() for o in scene.obstacles], dtype=np.float64)[:, None]
    weight = volumes / np.maximum(dist, FF_DISTANCE_FLOOR_M) ** 2  # (m, N) m
    if ff_n_closest is not None and ff_n_closest < m:
        order = np.argsort(dist, axis=0, kind="stable")[:ff_n_closest]
        weight = np.take_along_axis(weight, order, axis=0)
    out[:, 4] = weight.sum(axis=0)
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
