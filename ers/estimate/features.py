"""Plan-view features of the paper's ERS estimator (DESIGN §4, paper §IV, eq. 5).

All features are computed in plan view (x, y) with the target at the origin, for many base
positions at once: vectorised over points, with Python loops only over obstacles (setup)
and over blocks of points. Obstacles are represented by their plan-view footprints
(``Obstacle.footprint()``: a CCW convex polygon; closed-set semantics, distance 0 inside or
on the boundary).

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
    such that the closed rectangle of width ``w`` centred on the segment from the point to
    the target (not extended beyond its endpoints) overlaps no footprint (touching counts
    as overlapping, so ``w`` is the supremum of the free widths).
``FF`` (m^3 / m^2 = m)
    force field of eq. 5: sum over the ``n`` closest obstacles of
    ``volume / max(d, FF_DISTANCE_FLOOR_M)^2`` with ``d`` the footprint distance (as for
    L1, but not capped).

Fixed values (documented conventions):

* no obstacles: ``L1 = L1_CAP_M``, ``theta = THETA_NO_OBSTACLE`` ("obstacle behind"),
  ``L3 = L3_CAP_M``, ``FF = 0``;
* point inside (or on) a footprint (``L1 = 0``): ``theta = 0`` (and L3 is 0 there too);
* point at the target (``L2 = 0``): ``theta = 0``; the segment degenerates and its
  direction is undefined, so ``L3 = min(L3_CAP_M, 2 * dist(target, footprints))``: the
  diameter of the largest obstacle-free disc at the target, which is the smallest limit of
  L3 over the directions of approach to the target;
* ties for "closest obstacle" (theta; FF with ``ff_n_closest``) go to the obstacle listed
  first in the scene.

Method notes. L1 and theta use the exact point-rectangle distance in each rectangle's frame
for yaw-only obstacles (the usual case) and an exact vectorised point-convex-polygon
distance (same semantics as ``ers.scene.geometry.point_polygon_distance``) for the others. L3 is
computed exactly with the separating-axis theorem: the corridor rectangle of half-width
``h`` and a footprint are disjoint iff one of the axes {segment direction, segment normal,
footprint edge normals} separates them, and on each axis separation holds for ``h`` below
an explicit threshold, so the largest free half-width is the largest threshold. This gives
the same value as clipping the footprint to the slab ``0 <= t <= L2`` along the segment and
taking its minimum ``|v|`` across the segment (the brute-force test checks it). The
footprint of a box is a zonogon (centre plus the plan-view projections of its three
half-axis vectors), which gives its projection on any axis in closed form.

``FEATURE_SET_VERSION`` must be bumped whenever any value computed here changes.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike

from ers.scene import Obstacle, Scene
from ers.scene.geometry import GEOMETRY_EPS, FloatArray, point_polygon_distance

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
_CHUNK_BYTES = 96 * 1024  # bytes, target size of one (G, m, n) temporary in a block
_MIN_CHUNK_POINTS = 256  # points, smallest block (bounds the per-block Python overhead)
_MIN_GENERATOR_M = 1e-12  # m, shorter projected half-axes are treated as zero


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


# --- distances (L1, theta, FF) ------------------------------------------------------------


class _Rects:
    """Yaw-only footprints as rectangles: centre, orientation, half sides; arrays ``(m, 1)``."""

    def __init__(self, obstacles: list[Obstacle]) -> None:
        yaw = np.array([o.yaw_angle() for o in obstacles], dtype=np.float64)[:, None]
        self.cx = np.array([o.center[0] for o in obstacles], dtype=np.float64)[:, None]
        self.cy = np.array([o.center[1] for o in obstacles], dtype=np.float64)[:, None]
        self.cos = np.cos(yaw)
        self.sin = np.sin(yaw)
        self.hx = np.array([o.size[0] / 2.0 for o in obstacles], dtype=np.float64)[:, None]
        self.hy = np.array([o.size[1] / 2.0 for o in obstacles], dtype=np.float64)[:, None]

    def distances(
        self, px: FloatArray, py: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Distances ``(m, n)`` (m) and offsets ``(m, n)`` (m) from each point to the closest
        point of each rectangle (0 inside or on it)."""
        rx = px - self.cx  # (m, n)
        ry = py - self.cy
        lx = rx * self.cos + ry * self.sin  # rectangle frame
        ly = ry * self.cos - rx * self.sin
        ex = lx - np.clip(lx, -self.hx, self.hx)  # point minus closest point (local)
        ey = ly - np.clip(ly, -self.hy, self.hy)
        dist: FloatArray = np.sqrt(ex * ex + ey * ey)  # (np.hypot is much slower)
        off_x: FloatArray = ey * self.sin - ex * self.cos  # closest point minus point (world)
        off_y: FloatArray = -(ex * self.sin + ey * self.cos)
        return dist, off_x, off_y


class _Polygons:
    """General convex footprints padded to a common vertex count ``K``; arrays ``(K, m, 1)``.

    A polygon with fewer than ``K`` vertices repeats its last vertex; the extra edges have
    zero length, which changes neither the distance nor the inside test.
    """

    def __init__(self, footprints: list[FloatArray]) -> None:
        k_max = max(p.shape[0] for p in footprints)
        verts = np.empty((k_max, len(footprints), 2), dtype=np.float64)
        for j, poly in enumerate(footprints):
            k = poly.shape[0]
            verts[:k, j] = poly
            verts[k:, j] = poly[-1]
        self.vx = verts[:, :, 0:1]
        self.vy = verts[:, :, 1:2]
        self.ex = np.roll(self.vx, -1, axis=0) - self.vx  # edge vectors (m)
        self.ey = np.roll(self.vy, -1, axis=0) - self.vy
        len2 = self.ex * self.ex + self.ey * self.ey
        self.inv_len2 = np.divide(1.0, len2, out=np.zeros_like(len2), where=len2 > 0.0)
        # Only polygons with an interior (>= 3 vertices) contain points.
        self.solid = np.array([p.shape[0] >= 3 for p in footprints])[:, None]  # (m, 1)

    def distances(
        self, px: FloatArray, py: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Distances ``(m, n)`` (m) and offsets ``(m, n)`` (m) from each point to the closest
        point of each polygon (0 inside or on it, as ``point_polygon_distance``)."""
        rx = px - self.vx  # (K, m, n): point relative to each edge start
        ry = py - self.vy
        t = np.clip((rx * self.ex + ry * self.ey) * self.inv_len2, 0.0, 1.0)
        dx = rx - t * self.ex  # point minus the closest point of the edge
        dy = ry - t * self.ey
        d2 = dx * dx + dy * dy
        inside = np.all(self.ex * ry - self.ey * rx >= -GEOMETRY_EPS, axis=0) & self.solid
        k_best = np.argmin(d2, axis=0)[None]  # (1, m, n)
        dist: FloatArray = np.where(inside, 0.0, np.sqrt(np.take_along_axis(d2, k_best, 0)[0]))
        off_x: FloatArray = np.where(inside, 0.0, -np.take_along_axis(dx, k_best, 0)[0])
        off_y: FloatArray = np.where(inside, 0.0, -np.take_along_axis(dy, k_best, 0)[0])
        return dist, off_x, off_y


# --- corridor width (L3) ------------------------------------------------------------------


class _Zonogons:
    """Footprints as zonogons ``c + sum_i [-1, 1] g_i`` (``g_i``: projected half-axes).

    Arrays: centre ``(m, 1)``; generators and per-axis data ``(G, m, 1)`` with ``G`` = 2
    when every obstacle is yaw-only (rectangles), else 3. The normal of each non-zero
    generator is an edge normal of the footprint; zero generators are padding and are
    ignored (their thresholds come out NaN and ``fmax`` skips them).
    """

    def __init__(self, obstacles: list[Obstacle]) -> None:
        gens: list[FloatArray] = []
        for o in obstacles:
            half_axes = o.rotation() * (np.asarray(o.size, dtype=np.float64) / 2.0)  # columns
            g = half_axes[:2].T  # (3, 2) plan-view projections of the half-axis vectors
            if o.is_yaw_only():
                g = g[:2]  # the vertical axis projects to (almost) nothing
            gens.append(g)
        n_gen = max(g.shape[0] for g in gens)
        self.n_gen = n_gen
        gen = np.zeros((n_gen, len(obstacles), 2), dtype=np.float64)
        for j, g in enumerate(gens):
            gen[: g.shape[0], j] = g
        norm = np.hypot(gen[..., 0], gen[..., 1])  # (G, m)
        gen[norm < _MIN_GENERATOR_M] = 0.0
        norm = np.where(norm < _MIN_GENERATOR_M, 0.0, norm)
        centre = np.array([o.center[:2] for o in obstacles], dtype=np.float64)  # (m, 2)
        with np.errstate(divide="ignore", invalid="ignore"):
            unit_normal = np.stack([-gen[..., 1], gen[..., 0]], axis=-1) / norm[..., None]
            # Projection of each footprint on each of its edge normals: centre +- radius.
            mid = np.einsum("gmd,md->gm", unit_normal, centre)
            radius = np.abs(np.einsum("gmd,hmd->ghm", unit_normal, gen)).sum(axis=1)
        self.cx = centre[:, 0:1]
        self.cy = centre[:, 1:2]
        self.gx = gen[..., 0:1]
        self.gy = gen[..., 1:2]
        self.norm = norm[..., None]
        self.neg_inv_norm = np.divide(
            -1.0, self.norm, out=np.zeros_like(self.norm), where=self.norm > 0.0
        )
        self.pmin = np.where(norm > 0.0, mid - radius, -np.inf)[..., None]
        self.pmax = np.where(norm > 0.0, mid + radius, np.inf)[..., None]

    def half_widths(self, ux: FloatArray, uy: FloatArray, length: FloatArray) -> FloatArray:
        """Largest free half-width (m) of the corridor from each point to the target, per
        footprint: ``(m, n)``, ``>= 0``, ``inf`` where the footprint misses the slab.

        The segment runs from the target (origin) to ``length * u``; ``n = (-uy, ux)``.
        """
        gu = self.gx * ux + self.gy * uy  # (G, m, n): g . u
        gn = self.gy * ux - self.gx * uy  # g . n
        agu = np.abs(gu)
        # Axis u (along the segment): separated for every h iff the footprint misses the
        # slab 0 <= s <= length.
        s_mid = self.cx * ux + self.cy * uy  # (m, n)
        s_rad = agu.sum(axis=0)
        miss = (s_mid + s_rad < 0.0) | (s_mid - s_rad > length)
        # Axis n (across the segment): separated iff h < |v_mid| - v_rad.
        v_mid = self.cy * ux - self.cx * uy
        thr = np.abs(v_mid) - np.abs(gn).sum(axis=0)
        # Edge normal e = perp(g)/|g|: the corridor projects to [min(0, a), max(0, a)] +- h c
        # with a = e . p = -length (g . n)/|g| and c = |e . n| = |g . u|/|g|.
        a = gn * (length * self.neg_inv_norm)
        gap = np.maximum(self.pmin - np.maximum(a, 0.0), np.minimum(a, 0.0) - self.pmax)
        with np.errstate(divide="ignore", invalid="ignore"):
            thr_e = gap * self.norm / agu  # +-inf where c = 0, NaN for 0/0 and padding
        thr = np.fmax(thr, np.fmax.reduce(thr_e, axis=0))
        half: FloatArray = np.where(miss, np.inf, np.maximum(thr, 0.0))
        return half


# --- compiled path (yaw-only obstacles) ---------------------------------------------------


@numba.vectorize(["float64(float64, float64)"], cache=True)  # type: ignore[no-untyped-call, untyped-decorator]
def _atan2(y: float, x: float) -> float:  # pragma: no cover - compiled
    """The C library's atan2, which the compiled kernel calls, for the numpy path: numpy
    2.4's own ``arctan2`` differs from it in the last bit for about 7% of inputs, and the
    two paths must give the same features bit for bit."""
    return math.atan2(y, x)


@numba.njit(cache=True, nogil=True, error_model="numpy")  # type: ignore[misc]
def _yaw_only_kernel(
    px: Any,
    py: Any,
    rect: Any,
    zono: Any,
    volumes: Any,
    out: Any,
) -> None:  # pragma: no cover - compiled
    # The numpy path below, point by point and in the same order of operations, so the
    # values are bit for bit the same (tests/test_features.py compares every column):
    # rect[j] = cx, cy, cos, sin, hx, hy of _Rects; zono[g, j] = cx, cy, gx, gy, norm,
    # neg_inv_norm, pmin, pmax of _Zonogons.
    n = px.shape[0]
    m = rect.shape[0]
    n_gen = zono.shape[0]
    for i in range(n):
        x = px[i]
        y = py[i]
        l2 = math.sqrt(x * x + y * y)
        safe = 1.0 if l2 == 0.0 else l2
        ux = x / safe
        uy = y / safe
        best_d = np.inf
        best_ox = 0.0
        best_oy = 0.0
        half = np.inf
        ff = 0.0
        for j in range(m):
            cx, cy, co, si, hx, hy = (
                rect[j, 0],
                rect[j, 1],
                rect[j, 2],
                rect[j, 3],
                rect[j, 4],
                rect[j, 5],
            )
            rx = x - cx
            ry = y - cy
            lx = rx * co + ry * si
            ly = ry * co - rx * si
            ex = lx - min(max(lx, -hx), hx)
            ey = ly - min(max(ly, -hy), hy)
            d = math.sqrt(ex * ex + ey * ey)
            if d < best_d:
                best_d = d
                best_ox = ey * si - ex * co
                best_oy = -(ex * si + ey * co)
            dd = max(d, FF_DISTANCE_FLOOR_M)
            ff += volumes[j] / (dd * dd)
            # L3: the largest free half-width against footprint j (_Zonogons.half_widths)
            zcx = zono[0, j, 0]
            zcy = zono[0, j, 1]
            s_rad = 0.0
            gn_abs = 0.0
            for g in range(n_gen):
                gx = zono[g, j, 2]
                gy = zono[g, j, 3]
                s_rad += abs(gx * ux + gy * uy)
                gn_abs += abs(gy * ux - gx * uy)
            s_mid = zcx * ux + zcy * uy
            v_mid = zcy * ux - zcx * uy
            thr = abs(v_mid) - gn_abs
            thr_e = np.nan
            for g in range(n_gen):
                gx = zono[g, j, 2]
                gy = zono[g, j, 3]
                gu = gx * ux + gy * uy
                gn = gy * ux - gx * uy
                a = gn * (l2 * zono[g, j, 5])
                gap = max(zono[g, j, 6] - max(a, 0.0), min(a, 0.0) - zono[g, j, 7])
                te = gap * zono[g, j, 4] / abs(gu)
                if thr_e != thr_e or te > thr_e:  # np.fmax: NaN loses
                    thr_e = te
            if thr_e == thr_e and thr_e > thr:
                thr = thr_e
            if not ((s_mid + s_rad < 0.0) or (s_mid - s_rad > l2)):
                h = max(thr, 0.0)
                if h < half:
                    half = h
        out[i, 0] = min(best_d, L1_CAP_M)
        out[i, 1] = l2
        if best_d == 0.0 or l2 == 0.0:
            out[i, 2] = 0.0
        else:
            out[i, 2] = math.atan2(abs(best_oy * x - best_ox * y), -(best_ox * x + best_oy * y))
        out[i, 3] = min(2.0 * half, L3_CAP_M)
        out[i, 4] = ff


def _yaw_only_features(obstacles: list[Obstacle], pts: FloatArray, out: FloatArray) -> None:
    """``compute_features`` for yaw-only obstacles and FF over all of them, compiled."""
    rects = _Rects(obstacles)
    rect = np.hstack([rects.cx, rects.cy, rects.cos, rects.sin, rects.hx, rects.hy])
    z = _Zonogons(obstacles)
    n_gen, m = z.gx.shape[0], z.gx.shape[1]
    zono = np.empty((n_gen, m, 8), dtype=np.float64)
    zono[:, :, 0] = z.cx[:, 0]
    zono[:, :, 1] = z.cy[:, 0]
    zono[:, :, 2] = z.gx[..., 0]
    zono[:, :, 3] = z.gy[..., 0]
    zono[:, :, 4] = z.norm[..., 0]
    zono[:, :, 5] = z.neg_inv_norm[..., 0]
    zono[:, :, 6] = z.pmin[..., 0]
    zono[:, :, 7] = z.pmax[..., 0]
    volumes = np.array([o.volume() for o in obstacles], dtype=np.float64)
    _yaw_only_kernel(
        np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]), rect, zono, volumes, out
    )


# --- features -----------------------------------------------------------------------------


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
        If ``points`` is not a finite ``(N, 2)`` array or ``ff_n_closest`` is not a positive
        int.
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
    l2 = np.sqrt(px * px + py * py)
    out[:, 1] = l2
    obstacles = list(scene.obstacles)
    if not obstacles or n_pts == 0:
        out[:, 0] = L1_CAP_M
        out[:, 2] = THETA_NO_OBSTACLE
        out[:, 3] = L3_CAP_M
        out[:, 4] = 0.0
        return out

    m = len(obstacles)
    if (ff_n_closest is None or ff_n_closest >= m) and all(o.is_yaw_only() for o in obstacles):
        _yaw_only_features(obstacles, pts, out)
        if np.any(l2 == 0.0):  # the target's own cell: L3 from the clearance there
            origin = np.zeros((1, 2))
            clear = min(float(point_polygon_distance(origin, o.footprint())[0]) for o in obstacles)
            out[l2 == 0.0, 3] = min(2.0 * clear, L3_CAP_M)
        return out
    return _numpy_features(obstacles, pts, l2, out, ff_n_closest)


def _numpy_features(
    obstacles: list[Obstacle],
    pts: FloatArray,
    l2: FloatArray,
    out: FloatArray,
    ff_n_closest: int | None,
) -> FloatArray:
    """``compute_features`` vectorised with numpy, for any convex footprints."""
    n_pts = pts.shape[0]
    px = np.ascontiguousarray(pts[:, 0])
    py = np.ascontiguousarray(pts[:, 1])
    m = len(obstacles)
    rect_idx = [j for j, o in enumerate(obstacles) if o.is_yaw_only()]
    poly_idx = [j for j, o in enumerate(obstacles) if not o.is_yaw_only()]
    groups: list[tuple[list[int], _Rects | _Polygons]] = []
    if rect_idx:
        groups.append((rect_idx, _Rects([obstacles[j] for j in rect_idx])))
    if poly_idx:
        groups.append((poly_idx, _Polygons([obstacles[j].footprint() for j in poly_idx])))
    zonogons = _Zonogons(obstacles)

    at_target = l2 == 0.0
    safe_l2 = np.where(at_target, 1.0, l2)
    ux = px / safe_l2  # unit vector from the target towards the point
    uy = py / safe_l2
    dist = np.empty((m, n_pts), dtype=np.float64)
    off_x = np.empty((m, n_pts), dtype=np.float64)
    off_y = np.empty((m, n_pts), dtype=np.float64)
    half = np.empty(n_pts, dtype=np.float64)
    # Blocks of points small enough that the temporaries stay in cache and are recycled by
    # the allocator (large arrays are mmap'ed afresh, and their page faults dominate).
    chunk = max(_MIN_CHUNK_POINTS, _CHUNK_BYTES // (8 * zonogons.n_gen * m))
    for start in range(0, n_pts, chunk):
        sl = slice(start, start + chunk)
        for idx, group in groups:
            dist[idx, sl], off_x[idx, sl], off_y[idx, sl] = group.distances(px[sl], py[sl])
        half[sl] = zonogons.half_widths(ux[sl], uy[sl], l2[sl]).min(axis=0)

    # L1 (argmin takes the first of equal distances: scene order)
    cols = np.arange(n_pts)
    best = np.argmin(dist, axis=0)
    best_d = dist[best, cols]
    out[:, 0] = np.minimum(best_d, L1_CAP_M)

    # theta = atan2(|a x b|, a . b), a = offset to the closest point, b = -p (to the target)
    ax = off_x[best, cols]
    ay = off_y[best, cols]
    theta = _atan2(np.abs(ay * px - ax * py), -(ax * px + ay * py))
    out[:, 2] = np.where((best_d == 0.0) | at_target, 0.0, theta)

    # L3
    out[:, 3] = np.minimum(2.0 * half, L3_CAP_M)
    if np.any(at_target):
        origin = np.zeros((1, 2))
        clear = min(float(point_polygon_distance(origin, o.footprint())[0]) for o in obstacles)
        out[at_target, 3] = min(2.0 * clear, L3_CAP_M)

    # FF (eq. 5)
    volumes = np.array([o.volume() for o in obstacles], dtype=np.float64)[:, None]  # m^3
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
