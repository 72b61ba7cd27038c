"""Vectorised plan-view and box geometry used by the scene model, the generator and features.

Conventions: metres and radians, z up. Polygons are ``(k, 2)`` float arrays of vertices in
counter-clockwise (CCW) order without repeating the first vertex. Point sets are ``(N, 2)``
arrays; every function that takes points works on all of them at once.

Closed-set semantics: a point on a polygon's boundary is inside (distance 0), and two convex
polygons that merely touch *do* intersect (``convex_polygons_intersect``). The box vs cylinder
test is the exception: it reports an intersection only when the interiors overlap (see its
docstring), so that an obstacle placed right beside the target is accepted.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: Numerical tolerance (m) for degenerate-geometry decisions (collinear hull points etc.).
GEOMETRY_EPS = 1e-12

# Edges of a box as pairs of corner indices, for corners ordered as in ``box_corners``
# (index bit 0 -> x sign, bit 1 -> y sign, bit 2 -> z sign).
_BOX_EDGES: tuple[tuple[int, int], ...] = tuple(
    (i, i | (1 << axis)) for i in range(8) for axis in range(3) if not i & (1 << axis)
)


def _as_points(points: ArrayLike) -> FloatArray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr.reshape(1, -1)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"expected an (N, 2) array of points, got shape {arr.shape}")
    return arr


def _as_polygon(polygon: ArrayLike) -> FloatArray:
    poly = np.asarray(polygon, dtype=np.float64)
    if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 1:
        raise ValueError(f"expected a (k, 2) polygon with k >= 1, got shape {poly.shape}")
    return poly


def rotation_z(yaw: float) -> FloatArray:
    """3x3 rotation matrix of a rotation by ``yaw`` (rad) about +z."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quat_to_rotation(quat_xyzw: ArrayLike) -> FloatArray:
    """3x3 rotation matrix of a quaternion (x, y, z, w); the quaternion is normalised first."""
    q = np.asarray(quat_xyzw, dtype=np.float64).reshape(4)
    norm = float(np.linalg.norm(q))
    if not norm > GEOMETRY_EPS or not math.isfinite(norm):
        raise ValueError("quaternion must have a finite, non-zero norm")
    x, y, z, w = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rect_corners(center_xy: ArrayLike, size_xy: ArrayLike, yaw: float) -> FloatArray:
    """Corners ``(4, 2)`` (CCW) of a rectangle with full side lengths ``size_xy`` rotated by yaw."""
    c = np.asarray(center_xy, dtype=np.float64).reshape(2)
    hx, hy = (np.asarray(size_xy, dtype=np.float64).reshape(2) / 2.0).tolist()
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    cs, sn = math.cos(yaw), math.sin(yaw)
    rot = np.array([[cs, -sn], [sn, cs]])
    out: FloatArray = local @ rot.T + c
    return out


def box_corners(center: ArrayLike, size: ArrayLike, rotation: ArrayLike) -> FloatArray:
    """Corners ``(8, 3)`` of an oriented box (full side lengths ``size``, 3x3 ``rotation``).

    Corner ``i`` has local coordinates ``(+-dx/2, +-dy/2, +-dz/2)`` with the sign of axis ``a``
    positive when bit ``a`` of ``i`` is set.
    """
    c = np.asarray(center, dtype=np.float64).reshape(3)
    half = np.asarray(size, dtype=np.float64).reshape(3) / 2.0
    rot = np.asarray(rotation, dtype=np.float64).reshape(3, 3)
    signs = np.array([[1.0 if i & (1 << a) else -1.0 for a in range(3)] for i in range(8)])
    out: FloatArray = (signs * half) @ rot.T + c
    return out


def convex_hull(points: ArrayLike) -> FloatArray:
    """2-D convex hull (Andrew's monotone chain), CCW, collinear and duplicate points removed.

    Returns ``(k, 2)`` with ``k`` in 1..N: a single point or a segment (k = 2) when the input
    is degenerate.
    """
    pts = _as_points(points)
    if pts.shape[0] == 0:
        raise ValueError("convex hull of an empty point set")
    uniq = np.unique(pts, axis=0)  # sorted lexicographically by x, then y
    if uniq.shape[0] <= 2:
        return uniq

    def cross(o: FloatArray, a: FloatArray, b: FloatArray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    lower: list[FloatArray] = []
    for p in uniq:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= GEOMETRY_EPS:
            lower.pop()
        lower.append(p)
    upper: list[FloatArray] = []
    for p in uniq[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= GEOMETRY_EPS:
            upper.pop()
        upper.append(p)
    hull = lower[:-1] + upper[:-1]
    return np.array(hull, dtype=np.float64)


def _segment_closest(points: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """Closest points ``(N, k, 2)`` on segments ``a[j]-b[j]`` (``(k, 2)`` each) to ``points``."""
    ab = b - a  # (k, 2)
    denom = np.einsum("kd,kd->k", ab, ab)  # (k,)
    ap = points[:, None, :] - a[None, :, :]  # (N, k, 2)
    safe = np.where(denom > 0.0, denom, 1.0)
    t = np.einsum("nkd,kd->nk", ap, ab) / safe
    t = np.where(denom > 0.0, np.clip(t, 0.0, 1.0), 0.0)
    out: FloatArray = a[None, :, :] + t[:, :, None] * ab[None, :, :]
    return out


def _inside_convex(points: FloatArray, polygon: FloatArray) -> NDArray[np.bool_]:
    """Whether each point lies in (or on) a CCW convex polygon with >= 3 vertices."""
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    edge = b - a  # (k, 2)
    rel = points[:, None, :] - a[None, :, :]  # (N, k, 2)
    cross = edge[None, :, 0] * rel[:, :, 1] - edge[None, :, 1] * rel[:, :, 0]
    inside: NDArray[np.bool_] = np.all(cross >= -GEOMETRY_EPS, axis=1)
    return inside


def closest_point_on_polygon(points: ArrayLike, polygon: ArrayLike) -> FloatArray:
    """Closest point ``(N, 2)`` of a convex CCW polygon (region, not only its boundary).

    Points inside the polygon are returned unchanged. Degenerate polygons (one vertex, or a
    segment given as two vertices) are handled as that point or segment.
    """
    pts = _as_points(points)
    poly = _as_polygon(polygon)
    if pts.shape[0] == 0:
        return np.zeros((0, 2))
    a = poly
    b = np.roll(poly, -1, axis=0)
    cand = _segment_closest(pts, a, b)  # (N, k, 2)
    d2 = np.sum((cand - pts[:, None, :]) ** 2, axis=2)  # (N, k)
    best = np.argmin(d2, axis=1)
    closest: FloatArray = cand[np.arange(pts.shape[0]), best]
    if poly.shape[0] >= 3:
        inside = _inside_convex(pts, poly)
        closest = np.where(inside[:, None], pts, closest)
    return closest


def point_polygon_distance(points: ArrayLike, polygon: ArrayLike) -> FloatArray:
    """Euclidean distance ``(N,)`` from each point to a convex CCW polygon (0 inside)."""
    pts = _as_points(points)
    closest = closest_point_on_polygon(pts, polygon)
    dist: FloatArray = np.sqrt(np.sum((closest - pts) ** 2, axis=1))
    return dist


def _polygon_axes(poly: FloatArray) -> FloatArray:
    edges = np.roll(poly, -1, axis=0) - poly
    normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
    lengths = np.linalg.norm(normals, axis=1)
    keep = lengths > GEOMETRY_EPS
    out: FloatArray = normals[keep] / lengths[keep, None]
    return out


def convex_polygons_intersect(a: ArrayLike, b: ArrayLike) -> bool:
    """Separating-axis test for two convex polygons; touching polygons count as intersecting.

    Vertex order does not matter (only edge normals are used). Degenerate polygons (points,
    segments) are supported.
    """
    pa = _as_polygon(a)
    pb = _as_polygon(b)
    axes = np.concatenate([_polygon_axes(pa), _polygon_axes(pb)], axis=0)
    if pa.shape[0] <= 2 or pb.shape[0] <= 2:
        # A segment/point has a second candidate axis along itself (and the x/y axes cover
        # the point-point case).
        extra = [np.array([[1.0, 0.0], [0.0, 1.0]])]
        for p in (pa, pb):
            if p.shape[0] == 2:
                d = p[1] - p[0]
                n = float(np.linalg.norm(d))
                if n > GEOMETRY_EPS:
                    extra.append((d / n).reshape(1, 2))
        axes = np.concatenate([axes, *extra], axis=0)
    proj_a = pa @ axes.T  # (ka, m)
    proj_b = pb @ axes.T
    separated = (proj_a.max(axis=0) < proj_b.min(axis=0) - GEOMETRY_EPS) | (
        proj_b.max(axis=0) < proj_a.min(axis=0) - GEOMETRY_EPS
    )
    return not bool(np.any(separated))


def box_slab_projection(
    center: ArrayLike, size: ArrayLike, rotation: ArrayLike, z_min: float, z_max: float
) -> FloatArray | None:
    """Plan-view projection of (oriented box) ∩ (slab ``z_min <= z <= z_max``).

    The intersection is a convex polytope whose vertices are the box corners inside the slab
    plus the crossings of the box edges with the two planes; its projection onto z = 0 is the
    convex hull of those vertices' (x, y). Returns that hull (``(k, 2)``, CCW, possibly
    degenerate) or ``None`` when the box and the slab share no point.
    """
    corners = box_corners(center, size, rotation)
    z = corners[:, 2]
    verts: list[FloatArray] = [corners[(z >= z_min) & (z <= z_max), :2]]
    for plane in (z_min, z_max):
        for i, j in _BOX_EDGES:
            zi, zj = z[i], z[j]
            if (zi - plane) * (zj - plane) < 0.0:
                t = (plane - zi) / (zj - zi)
                verts.append((corners[i, :2] + t * (corners[j, :2] - corners[i, :2]))[None])
    pts = np.concatenate(verts, axis=0)
    if pts.shape[0] == 0:
        return None
    return convex_hull(pts)


def box_intersects_vertical_cylinder(
    center: ArrayLike,
    size: ArrayLike,
    rotation: ArrayLike,
    cyl_xy: ArrayLike,
    cyl_radius: float,
    z_min: float,
    z_max: float,
) -> bool:
    """Whether an oriented box and a vertical cylinder (axis at ``cyl_xy``) overlap.

    Exact for any orientation: the box's vertical extent must overlap ``[z_min, z_max]`` with
    positive length, and the plan-view projection of the part of the box inside that slab
    (see ``box_slab_projection``) must come strictly closer than ``cyl_radius`` to the axis.
    Since the minimum horizontal distance from the axis over a convex set equals the distance
    to its projection, this is the exact minimum-distance test, not a sampling of slices. For
    a yaw-only box it reduces to "vertical overlap and distance from the axis to the footprint
    rectangle < radius". Touching (distance == radius, or a face exactly on a cap plane) is
    not an intersection.
    """
    c = np.asarray(center, dtype=np.float64).reshape(3)
    axis = np.asarray(cyl_xy, dtype=np.float64).reshape(1, 2)
    half_diag = float(np.linalg.norm(np.asarray(size, dtype=np.float64))) / 2.0
    if float(np.hypot(*(c[:2] - axis[0]))) >= cyl_radius + half_diag:
        return False  # bounding sphere already clear of the cylinder (quick reject)
    rot = np.asarray(rotation, dtype=np.float64).reshape(3, 3)
    corners = box_corners(c, size, rot)
    box_lo = float(corners[:, 2].min())
    box_hi = float(corners[:, 2].max())
    lo = max(box_lo, z_min)
    hi = min(box_hi, z_max)
    if hi - lo <= GEOMETRY_EPS:
        return False
    proj: FloatArray | None
    if abs(rot[2, 0]) <= GEOMETRY_EPS and abs(rot[2, 1]) <= GEOMETRY_EPS:
        # Yaw-only (or upside-down) box: every horizontal slice is the footprint rectangle.
        proj = convex_hull(corners[:4, :2])
    else:
        proj = box_slab_projection(c, size, rot, lo, hi)
    if proj is None:
        return False
    dist = float(point_polygon_distance(axis, proj)[0])
    return dist < cyl_radius


# --- simple (possibly concave) polygons: keep-out and allowed regions ---------------------
#: Smallest area (m^2) of a keep-out or allowed-region polygon: 1 cm^2.
MIN_POLYGON_AREA_M2 = 1e-4


def polygon_area(polygon: ArrayLike) -> float:
    """Signed area (m^2) of a polygon (shoelace): positive when counter-clockwise."""
    poly = _as_polygon(polygon)
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _segments_cross(p1: FloatArray, p2: FloatArray, q1: FloatArray, q2: FloatArray) -> bool:
    """Whether closed segments p1-p2 and q1-q2 share a point (touching counts)."""

    def orient(a: FloatArray, b: FloatArray, c: FloatArray) -> float:
        v = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        return 0.0 if abs(v) <= 1e-15 else float(v)

    def on_segment(a: FloatArray, b: FloatArray, c: FloatArray) -> bool:
        return bool(
            min(a[0], b[0]) - 1e-12 <= c[0] <= max(a[0], b[0]) + 1e-12
            and min(a[1], b[1]) - 1e-12 <= c[1] <= max(a[1], b[1]) + 1e-12
        )

    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    if ((d1 > 0 > d2) or (d1 < 0 < d2)) and ((d3 > 0 > d4) or (d3 < 0 < d4)):
        return True
    return (
        (d1 == 0 and on_segment(q1, q2, p1))
        or (d2 == 0 and on_segment(q1, q2, p2))
        or (d3 == 0 and on_segment(p1, p2, q1))
        or (d4 == 0 and on_segment(p1, p2, q2))
    )


def polygon_problem(polygon: ArrayLike) -> str | None:
    """Why a polygon (vertices in order, either orientation, first not repeated) cannot
    bound a region, or None when it is simple: at least 3 vertices, no two consecutive
    ones equal, an area of at least :data:`MIN_POLYGON_AREA_M2`, and no two edges that
    meet except neighbours at their shared vertex."""
    poly = _as_polygon(polygon)
    k = poly.shape[0]
    if k < 3:
        return f"a polygon needs at least 3 vertices, got {k}"
    nxt = np.roll(poly, -1, axis=0)
    repeated = np.flatnonzero(np.all(np.abs(nxt - poly) <= 1e-12, axis=1))
    if len(repeated):
        i = int(repeated[0])
        return f"vertices {i} and {(i + 1) % k} are the same point"
    for i in range(k):
        for j in range(i + 1, k):
            if j == i + 1 or (i == 0 and j == k - 1):
                continue  # neighbours share a vertex
            if _segments_cross(poly[i], nxt[i], poly[j], nxt[j]):
                return f"the polygon intersects itself: edges {i} and {j} meet"
    area = abs(polygon_area(poly))
    if area < MIN_POLYGON_AREA_M2:
        return f"the polygon is degenerate: area {area:.2e} m^2 (at least 1e-4 m^2, 1 cm^2)"
    return None


def points_in_polygon(points: ArrayLike, polygon: ArrayLike) -> NDArray[np.bool_]:
    """Whether each point ``(N, 2)`` lies inside a simple polygon (even-odd rule; either
    orientation, concave allowed). Points on the boundary count as inside."""
    pts = _as_points(points)
    poly = _as_polygon(polygon)
    a, b = poly, np.roll(poly, -1, axis=0)
    px, py = pts[:, 0:1], pts[:, 1:2]  # (N, 1)
    ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]  # (k,)
    straddles = (ay > py) != (by > py)  # (N, k)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = ax + (py - ay) * (bx - ax) / (by - ay)
    crossings = np.sum(straddles & (px < x_cross), axis=1)
    inside: NDArray[np.bool_] = (crossings % 2) == 1
    # the boundary itself (within 1e-9 m) is inside: closed-set semantics, as elsewhere
    seg = _segment_closest(pts, a, b)
    on_edge = np.min(np.sum((seg - pts[:, None, :]) ** 2, axis=2), axis=1) <= 1e-18
    out: NDArray[np.bool_] = inside | on_edge
    return out
