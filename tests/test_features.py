"""Plan-view features (L1, L2, theta, L3, FF) against hand-computed cases and brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ers.estimate.features import (
    BASE_FEATURES,
    FEATURE_SET_VERSION,
    FF_DISTANCE_FLOOR_M,
    L1_CAP_M,
    L3_CAP_M,
    THETA_NO_OBSTACLE,
    compute_features,
    grid_features,
    obstacle_footprints,
)
from ers.scene import Grid, Obstacle, Scene, Target
from ers.scene.geometry import (
    closest_point_on_polygon,
    convex_polygons_intersect,
    point_polygon_distance,
)

L1, L2, THETA, L3, FF = range(5)
SQRT2 = math.sqrt(2.0)


def box(cx: float, cy: float, sx: float, sy: float, sz: float = 0.2, yaw: float = 0.0) -> Obstacle:
    return Obstacle(center=(cx, cy, sz / 2.0), size=(sx, sy, sz), yaw=yaw)


def scene_of(*obstacles: Obstacle) -> Scene:
    return Scene(obstacles=list(obstacles))


def feats(scene: Scene, *points: tuple[float, float], **kw: int | None) -> np.ndarray:
    return compute_features(scene, np.array(points, dtype=np.float64), **kw)


def angle_between(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Unsigned angle (rad) between two plan-view directions, from atan2 of each."""
    d = abs(math.atan2(a[1], a[0]) - math.atan2(b[1], b[0]))
    return min(d, 2.0 * math.pi - d)


# One axis-aligned square obstacle: footprint x 0.9..1.1, y -0.1..0.1, volume 0.008 m^3.
SQUARE = box(1.0, 0.0, 0.2, 0.2)
SQUARE_VOLUME = 0.2**3


def test_constants() -> None:
    assert FEATURE_SET_VERSION == "1"
    assert BASE_FEATURES == ("L1", "L2", "theta", "L3", "FF")
    assert L1_CAP_M == 3.0
    assert math.isclose(THETA_NO_OBSTACLE, math.pi)
    assert L3_CAP_M == 1.0
    assert FF_DISTANCE_FLOOR_M == 0.05


def test_obstacle_footprints() -> None:
    fps = obstacle_footprints(scene_of(SQUARE, box(0.0, 1.0, 0.1, 0.3, yaw=0.3)))
    assert len(fps) == 2
    np.testing.assert_allclose(fps[0], [[0.9, -0.1], [1.1, -0.1], [1.1, 0.1], [0.9, 0.1]])
    assert fps[1].shape == (4, 2)
    assert obstacle_footprints(Scene()) == []


def test_square_obstacle_straight_ahead() -> None:
    f = feats(scene_of(SQUARE), (2.0, 0.0))[0]
    assert f.shape == (5,)
    assert f[L1] == pytest.approx(0.9)
    assert f[L2] == pytest.approx(2.0)
    assert f[THETA] == pytest.approx(0.0, abs=1e-12)  # obstacle straight ahead
    assert f[L3] == 0.0  # the segment passes through the obstacle
    assert f[FF] == pytest.approx(SQUARE_VOLUME / 0.9**2)


def test_square_obstacle_beside_the_path() -> None:
    f = feats(scene_of(SQUARE), (0.0, 2.0))[0]
    # closest point of the square to (0, 2) is its corner (0.9, 0.1)
    d = math.hypot(0.9, 2.0 - 0.1)
    assert f[L1] == pytest.approx(d)
    assert f[L2] == pytest.approx(2.0)
    assert f[THETA] == pytest.approx(angle_between((0.9, 0.1 - 2.0), (0.0, -1.0)))
    assert f[THETA] == pytest.approx(math.atan2(0.9, 1.9))
    # the segment is the y axis from 0 to 2; nearest |x| of the square is 0.9 -> w = 1.8
    assert f[L3] == pytest.approx(min(1.8, L3_CAP_M))
    assert f[FF] == pytest.approx(SQUARE_VOLUME / d**2)


def test_l3_uncapped_value() -> None:
    # footprint x 0.2..0.4, y -0.1..0.1; the segment from (0, 2) is the y axis: w = 2 * 0.2
    f = feats(scene_of(box(0.3, 0.0, 0.2, 0.2)), (0.0, 2.0), (0.0, -2.0))
    np.testing.assert_allclose(f[:, L3], [0.4, 0.4])


def test_rotated_obstacle() -> None:
    # 0.2 x 0.2 square at (0.5, 0) yawed 45 deg: a diamond with vertices (0.5 +- 0.1 sqrt2, 0)
    # and (0.5, +-0.1 sqrt2).
    r = 0.1 * SQRT2
    scene = scene_of(box(0.5, 0.0, 0.2, 0.2, yaw=math.pi / 4))
    ahead, diag = feats(scene, (2.0, 0.0), (1.0, 1.0))
    assert ahead[L1] == pytest.approx(2.0 - (0.5 + r))
    assert ahead[THETA] == pytest.approx(0.0, abs=1e-12)
    assert ahead[L3] == 0.0
    # From (1, 1) the closest point is the top vertex (0.5, r) (the foot on the edge line
    # x + y = 0.5 + r falls outside the edge).
    top = (0.5, r)
    assert diag[L1] == pytest.approx(math.hypot(1.0 - top[0], 1.0 - top[1]))
    assert diag[THETA] == pytest.approx(angle_between((top[0] - 1.0, top[1] - 1.0), (-1.0, -1.0)))
    # Segment along y = x: the diamond edge from (0.5 - r, 0) to (0.5, r) is parallel to it,
    # at distance (0.5 - r) / sqrt2, and lies inside the slab -> w = 2 (0.5 - r) / sqrt2.
    assert diag[L3] == pytest.approx(2.0 * (0.5 - r) / SQRT2)


def test_point_inside_obstacle() -> None:
    f = feats(scene_of(SQUARE), (1.0, 0.0), (1.05, 0.1))  # centre, and on the boundary
    np.testing.assert_array_equal(f[:, L1], [0.0, 0.0])
    np.testing.assert_array_equal(f[:, THETA], [0.0, 0.0])
    np.testing.assert_array_equal(f[:, L3], [0.0, 0.0])
    np.testing.assert_allclose(f[:, FF], SQUARE_VOLUME / FF_DISTANCE_FLOOR_M**2)


def test_point_at_target() -> None:
    far, near = (
        feats(scene_of(SQUARE), (0.0, 0.0))[0],
        feats(scene_of(box(0.3, 0.0, 0.2, 0.2)), (0.0, 0.0))[0],
    )
    assert far[L1] == pytest.approx(0.9)
    assert far[L2] == 0.0
    assert far[THETA] == 0.0
    assert far[L3] == L3_CAP_M  # 2 * 0.9 capped
    assert far[FF] == pytest.approx(SQUARE_VOLUME / 0.81)
    assert near[L3] == pytest.approx(0.4)  # diameter of the free disc at the target


def test_no_obstacles() -> None:
    f = feats(Scene(), (0.3, -0.4), (0.0, 0.0), (2.0, 1.0))
    np.testing.assert_array_equal(f[:, L1], L1_CAP_M)
    np.testing.assert_allclose(f[:, L2], [0.5, 0.0, math.sqrt(5.0)])
    np.testing.assert_array_equal(f[:, THETA], THETA_NO_OBSTACLE)
    np.testing.assert_array_equal(f[:, L3], L3_CAP_M)
    np.testing.assert_array_equal(f[:, FF], 0.0)


def test_obstacle_behind() -> None:
    scene = scene_of(box(2.0, 0.0, 0.2, 0.2))  # footprint x 1.9..2.1
    straight, off = feats(scene, (1.0, 0.0), (1.0, 0.05))
    assert straight[THETA] == pytest.approx(math.pi)
    # from (1, 0.05): closest point (1.9, 0.05), direction (1, 0); target direction (-1, -0.05)
    assert off[THETA] == pytest.approx(angle_between((0.9, 0.0), (-1.0, -0.05)))
    assert off[THETA] == pytest.approx(math.pi - math.atan2(0.05, 1.0))
    assert off[THETA] > 3.0
    assert off[L1] == pytest.approx(0.9)
    assert off[L3] == L3_CAP_M  # the obstacle lies behind p: it misses the slab


def test_l1_cap() -> None:
    f = feats(scene_of(SQUARE), (-5.0, 0.0))[0]
    assert f[L1] == L1_CAP_M
    assert f[FF] == pytest.approx(SQUARE_VOLUME / 5.9**2)  # FF uses the uncapped distance


def test_ff_n_closest() -> None:
    near = box(0.5, 0.0, 0.2, 0.2, sz=0.1)  # distances from the target: 0.4, 0.5, ~0.92
    mid = box(0.0, 0.6, 0.2, 0.2, sz=0.3)
    far = box(-0.8, -0.8, 0.3, 0.3, sz=0.3)
    scene = scene_of(far, near, mid)
    p = np.array([[0.0, 0.0]])
    d_near, d_mid, d_far = (
        float(point_polygon_distance(p, o.footprint())[0]) for o in (near, mid, far)
    )
    assert d_near < d_mid < d_far
    terms = {
        "near": near.volume() / d_near**2,
        "mid": mid.volume() / d_mid**2,
        "far": far.volume() / d_far**2,
    }
    full = compute_features(scene, p)[0, FF]
    assert full == pytest.approx(sum(terms.values()))
    assert compute_features(scene, p, ff_n_closest=None)[0, FF] == full
    assert compute_features(scene, p, ff_n_closest=3)[0, FF] == pytest.approx(full)
    assert compute_features(scene, p, ff_n_closest=10)[0, FF] == pytest.approx(full)
    assert compute_features(scene, p, ff_n_closest=1)[0, FF] == pytest.approx(terms["near"])
    assert compute_features(scene, p, ff_n_closest=2)[0, FF] == pytest.approx(
        terms["near"] + terms["mid"]
    )
    for bad in (0, -1, True, 1.5):
        with pytest.raises(ValueError, match="ff_n_closest"):
            compute_features(scene, p, ff_n_closest=bad)  # type: ignore[arg-type]


def test_ff_tie_goes_to_first_obstacle() -> None:
    small = box(0.5, 0.0, 0.2, 0.2, sz=0.1)  # both 0.4 from the target
    big = box(-0.5, 0.0, 0.2, 0.2, sz=0.3)
    p = np.array([[0.0, 0.0]])
    assert compute_features(scene_of(small, big), p, ff_n_closest=1)[0, FF] == pytest.approx(
        small.volume() / 0.4**2
    )
    assert compute_features(scene_of(big, small), p, ff_n_closest=1)[0, FF] == pytest.approx(
        big.volume() / 0.4**2
    )


def test_l3_obstacle_partly_beyond_the_segment_end() -> None:
    # A diamond (0.2 x 0.2 square yawed 45 deg, r = 0.1 sqrt2) centred at (-0.1, 0.2): its
    # bottom vertex (-0.1, 0.2 - r) lies beyond the target end (t > L2) and imposes nothing;
    # inside the slab 0 <= x <= 1 the nearest part is where its lower-right edge
    # y = 0.2 - r + (x + 0.1) crosses x = 0: y = 0.3 - r.
    r = 0.1 * SQRT2
    beyond_target = scene_of(box(-0.1, 0.2, 0.2, 0.2, yaw=math.pi / 4))
    f = feats(beyond_target, (1.0, 0.0))[0]
    assert f[L3] == pytest.approx(2.0 * (0.3 - r))
    # Mirror image behind p = (1, 0): the part with x > 1 is beyond the start of the segment.
    behind_p = scene_of(box(1.1, 0.2, 0.2, 0.2, yaw=math.pi / 4))
    assert feats(behind_p, (1.0, 0.0))[0, L3] == pytest.approx(2.0 * (0.3 - r))
    # Entirely beyond the target end: no constraint at all.
    assert feats(scene_of(box(-0.4, 0.0, 0.2, 0.2)), (1.0, 0.0))[0, L3] == L3_CAP_M


def test_points_validation_and_empty() -> None:
    scene = scene_of(SQUARE)
    assert compute_features(scene, np.zeros((0, 2))).shape == (0, 5)
    assert compute_features(Scene(), np.zeros((0, 2))).shape == (0, 5)
    for bad in (np.zeros(2), np.zeros((3, 3)), np.array([[0.0, math.nan]])):
        with pytest.raises(ValueError, match="points"):
            compute_features(scene, bad)


# --- random scenes: cross-checks ----------------------------------------------------------


def random_obstacles(rng: np.random.Generator, n: int) -> list[Obstacle]:
    """``n`` random boxes near the target, half yaw-only, half with a random quaternion."""
    target = Target()
    out: list[Obstacle] = []
    while len(out) < n:
        dist = rng.uniform(0.15, 1.0)
        bearing = rng.uniform(0.0, 2.0 * math.pi)
        size = tuple(float(s) for s in rng.uniform(0.1, 0.35, 3))
        centre = (dist * math.cos(bearing), dist * math.sin(bearing), size[2] / 2.0)
        if rng.random() < 0.5:
            obs = Obstacle(center=centre, size=size, yaw=float(rng.uniform(0.0, math.pi)))
        else:
            q = tuple(float(c) for c in rng.normal(size=4))
            obs = Obstacle(center=centre, size=size, quaternion=q)
        if not obs.intersects_target(target):
            out.append(obs)
    return out


def random_scenes(seed: int, count: int) -> list[Scene]:
    rng = np.random.default_rng(seed)
    return [Scene(obstacles=random_obstacles(rng, int(rng.integers(1, 10)))) for _ in range(count)]


def corridor_free(p: np.ndarray, half: float, footprints: list[np.ndarray]) -> bool:
    """Whether the rectangle of half-width ``half`` on the segment p -> origin is obstacle-free."""
    u = -p / np.linalg.norm(p)
    n = np.array([-u[1], u[0]]) * half
    rect = np.array([p + n, p - n, -n, n])
    return not any(convex_polygons_intersect(rect, fp) for fp in footprints)


def brute_force_l3(p: np.ndarray, footprints: list[np.ndarray], iters: int = 30) -> float:
    cap_half = L3_CAP_M / 2.0
    if corridor_free(p, cap_half, footprints):
        return L3_CAP_M
    lo, hi = 0.0, cap_half
    for _ in range(iters):
        mid = (lo + hi) / 2.0
        if corridor_free(p, mid, footprints):
            lo = mid
        else:
            hi = mid
    return 2.0 * lo


def clipped_l3(p: np.ndarray, footprints: list[np.ndarray]) -> float:
    """L3 by clipping each footprint to the slab 0 <= t <= L2 (reference, one point)."""
    length = float(np.linalg.norm(p))
    u = -p / length
    half = math.inf
    for fp in footprints:
        rel = fp - p
        t = rel @ u
        v = u[0] * rel[:, 1] - u[1] * rel[:, 0]
        cand = list(v[(t >= 0.0) & (t <= length)])
        for i in range(len(fp)):
            j = (i + 1) % len(fp)
            for level in (0.0, length):
                if (t[i] - level) * (t[j] - level) < 0.0:
                    s = (level - t[i]) / (t[j] - t[i])
                    cand.append(v[i] + s * (v[j] - v[i]))
        if not cand:
            continue
        lo, hi = min(cand), max(cand)
        half = min(half, 0.0 if lo <= 0.0 <= hi else min(abs(lo), abs(hi)))
    return min(2.0 * half, L3_CAP_M)


@pytest.mark.slow
def test_l3_matches_brute_force_on_random_scenes() -> None:
    rng = np.random.default_rng(7)
    scenes = random_scenes(seed=11, count=20)
    n_checked = 0
    for scene in scenes:
        pts = rng.uniform(-1.5, 1.5, size=(10, 2))
        got = compute_features(scene, pts)[:, L3]
        fps = obstacle_footprints(scene)
        for p, w in zip(pts, got, strict=True):
            assert w == pytest.approx(brute_force_l3(p, fps), abs=1e-3)
            assert w == pytest.approx(clipped_l3(p, fps), abs=1e-9)
            n_checked += 1
    assert n_checked == 200


def test_l3_matches_clipping_reference_on_many_points() -> None:
    rng = np.random.default_rng(3)
    for scene in random_scenes(seed=5, count=10):
        pts = rng.uniform(-1.5, 1.5, size=(100, 2))
        pts[:5] = [o.center[:2] for o in scene.obstacles[:1]] * 5  # inside an obstacle
        got = compute_features(scene, pts)[:, L3]
        fps = obstacle_footprints(scene)
        want = [clipped_l3(p, fps) for p in pts]
        np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-9)


def test_l1_theta_ff_match_geometry_on_random_scenes() -> None:
    rng = np.random.default_rng(1)
    for scene in random_scenes(seed=2, count=10):
        pts = rng.uniform(-1.5, 1.5, size=(300, 2))
        pts[0] = scene.obstacles[0].center[:2]  # inside
        f = compute_features(scene, pts)
        fps = obstacle_footprints(scene)
        dist = np.stack([point_polygon_distance(pts, fp) for fp in fps])  # (m, N)
        np.testing.assert_allclose(f[:, L1], np.minimum(dist.min(axis=0), L1_CAP_M), atol=1e-9)
        np.testing.assert_allclose(f[:, L2], np.hypot(pts[:, 0], pts[:, 1]))
        best = np.argmin(dist, axis=0)
        for i, p in enumerate(pts):
            if dist[best[i], i] == 0.0:
                assert f[i, THETA] == 0.0
                continue
            c = closest_point_on_polygon(p[None], fps[best[i]])[0]
            want = angle_between((c[0] - p[0], c[1] - p[1]), (-p[0], -p[1]))
            assert f[i, THETA] == pytest.approx(want, abs=1e-7)
        volumes = np.array([o.volume() for o in scene.obstacles])[:, None]
        ff = (volumes / np.maximum(dist, FF_DISTANCE_FLOOR_M) ** 2).sum(axis=0)
        np.testing.assert_allclose(f[:, FF], ff, rtol=1e-9)
        assert np.all((f[:, THETA] >= 0.0) & (f[:, THETA] <= math.pi))


# --- grid ---------------------------------------------------------------------------------


def test_grid_features_shape_and_dtype() -> None:
    scene = random_scenes(seed=4, count=1)[0]
    g = grid_features(scene)
    assert g.shape == (20, 20, 5)
    assert g.dtype == np.float64
    other = scene.with_grid(Grid(x_min=-0.5, x_max=1.5, y_min=-1.0, y_max=0.0, nx=7, ny=3))
    g2 = grid_features(other)
    assert g2.shape == (3, 7, 5)
    pts = other.grid.points()
    np.testing.assert_array_equal(g2[2, 5], compute_features(other, pts[2, 5][None])[0])
    np.testing.assert_array_equal(g2.reshape(-1, 5), compute_features(other, pts.reshape(-1, 2)))
    empty = grid_features(Scene(grid=Grid(nx=4, ny=2)))
    assert empty.shape == (2, 4, 5)
    assert empty.dtype == np.float64
    np.testing.assert_array_equal(empty[..., L3], L3_CAP_M)


def test_compiled_path_gives_the_numpy_paths_values_bit_for_bit() -> None:
    """Yaw-only scenes take the compiled kernel; a model trained on the numpy path's
    features must see the same values at serving time, so every column is compared
    exactly: on grid cells, random points, points inside and on the edge of footprints,
    ties between two equal boxes, and the target itself."""
    from ers.estimate.features import _numpy_features
    from ers.scene.generator import random_scene

    rng = np.random.default_rng(7)
    scenes = [random_scene(1 + k % 9, 1000 + k) for k in range(40)]
    scenes.append(scene_of(box(0.5, 0.3, 0.2, 0.2), box(0.5, -0.3, 0.2, 0.2)))  # ties
    scenes.append(scene_of(box(1.0, 0.0, 0.2, 0.2, yaw=0.7), SQUARE))
    for scene in scenes:
        corners = np.concatenate([o.footprint() for o in scene.obstacles])
        pts = np.concatenate(
            [
                scene.grid.points().reshape(-1, 2),
                rng.uniform(-1.5, 1.5, (100, 2)),
                [[0.0, 0.0], [0.5, 0.0], [-0.5, 0.0]],
                np.array([o.center[:2] for o in scene.obstacles]),
                corners,
                (corners + np.roll(corners, 1, axis=0)) / 2.0,
            ]
        )
        fast = compute_features(scene, pts)
        l2 = np.sqrt(pts[:, 0] * pts[:, 0] + pts[:, 1] * pts[:, 1])
        out = np.empty_like(fast)
        out[:, 1] = l2
        slow = _numpy_features(list(scene.obstacles), pts, l2, out, None)
        np.testing.assert_array_equal(fast, slow)
