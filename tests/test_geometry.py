"""Geometry helpers against hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ers.scene.geometry import (
    box_corners,
    box_intersects_vertical_cylinder,
    box_slab_projection,
    closest_point_on_polygon,
    convex_hull,
    convex_polygons_intersect,
    point_polygon_distance,
    quat_to_rotation,
    rect_corners,
    rotation_z,
)

UNIT_SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def test_rect_corners_axis_aligned() -> None:
    c = rect_corners((1.0, 2.0), (2.0, 1.0), 0.0)
    np.testing.assert_allclose(c, [[0, 1.5], [2, 1.5], [2, 2.5], [0, 2.5]])
    assert signed_area(c) == pytest.approx(2.0)


def test_rect_corners_rotated() -> None:
    c = rect_corners((0.0, 0.0), (2.0, 1.0), math.pi / 2)
    np.testing.assert_allclose(c, [[0.5, -1], [0.5, 1], [-0.5, 1], [-0.5, -1]], atol=1e-12)
    r = math.sqrt(0.5)
    d = rect_corners((0.0, 0.0), (1.0, 1.0), math.pi / 4)
    np.testing.assert_allclose(d, [[0, -r], [r, 0], [0, r], [-r, 0]], atol=1e-12)
    assert signed_area(d) == pytest.approx(1.0)


def test_point_polygon_distance_unit_square() -> None:
    pts = np.array(
        [
            [0.5, 0.5],  # inside
            [0.0, 0.3],  # on edge
            [2.0, 0.5],  # right of it
            [0.5, -3.0],  # below
            [2.0, 2.0],  # beyond a corner
            [-3.0, -4.0],  # beyond the origin corner
        ]
    )
    d = point_polygon_distance(pts, UNIT_SQUARE)
    np.testing.assert_allclose(d, [0.0, 0.0, 1.0, 3.0, math.sqrt(2), 5.0])
    cp = closest_point_on_polygon(pts, UNIT_SQUARE)
    expected = np.array([[0.5, 0.5], [0, 0.3], [1, 0.5], [0.5, 0], [1, 1], [0, 0]], dtype=float)
    np.testing.assert_allclose(cp, expected)


def test_point_polygon_distance_rotated_rect() -> None:
    diamond = rect_corners((0.0, 0.0), (1.0, 1.0), math.pi / 4)  # vertices at +-sqrt(.5)
    pts = np.array([[1.0, 0.0], [0.0, 0.0], [1.0, 1.0], [0.0, -2.0]])
    d = point_polygon_distance(pts, diamond)
    r = math.sqrt(0.5)
    np.testing.assert_allclose(d, [1 - r, 0.0, math.sqrt(2) - 0.5, 2 - r], atol=1e-12)
    cp = closest_point_on_polygon([[1.0, 1.0]], diamond)
    np.testing.assert_allclose(cp, [[r / 2, r / 2]], atol=1e-12)


def test_point_polygon_distance_degenerate_and_shapes() -> None:
    assert point_polygon_distance(np.zeros((0, 2)), UNIT_SQUARE).shape == (0,)
    assert point_polygon_distance([3.0, 4.0], [[0.0, 0.0]])[0] == pytest.approx(5.0)
    seg = np.array([[0.0, 0.0], [2.0, 0.0]])
    np.testing.assert_allclose(point_polygon_distance([[1.0, 1.0], [3.0, 0.0]], seg), [1, 1])
    many = np.random.default_rng(0).uniform(-3, 3, (10_000, 2))
    d = point_polygon_distance(many, UNIT_SQUARE)
    dx = np.maximum(np.maximum(-many[:, 0], many[:, 0] - 1), 0)
    dy = np.maximum(np.maximum(-many[:, 1], many[:, 1] - 1), 0)
    np.testing.assert_allclose(d, np.hypot(dx, dy), atol=1e-12)


def test_sat_separated_overlapping_touching() -> None:
    a = UNIT_SQUARE
    assert convex_polygons_intersect(a, a + [0.5, 0.5])  # overlapping
    assert convex_polygons_intersect(a, a * 0.2 + 0.4)  # contained
    assert not convex_polygons_intersect(a, a + [1.5, 0.0])  # separated along x
    assert convex_polygons_intersect(a, a + [1.0, 0.0])  # touching edge
    assert convex_polygons_intersect(a, a + [1.0, 1.0])  # touching corner
    # diamond near the corner: separated only along the diagonal axis
    r = math.sqrt(0.5)
    diamond = rect_corners((1.0 + r + 0.01, 1.0 + r + 0.01), (1.0, 1.0), math.pi / 4)
    assert not convex_polygons_intersect(a, diamond)
    # same diamond pushed in a little -> overlapping (its left vertex enters the square)
    diamond_in = rect_corners((1.0 + r - 0.05, 0.5), (1.0, 1.0), math.pi / 4)
    assert convex_polygons_intersect(a, diamond_in)
    # rotated rectangles whose bounding boxes overlap but which do not
    thin1 = rect_corners((0.0, 0.0), (3.0, 0.1), math.pi / 4)
    thin2 = rect_corners((0.6, -0.6), (3.0, 0.1), math.pi / 4)
    assert not convex_polygons_intersect(thin1, thin2)
    assert convex_polygons_intersect(thin1, rect_corners((0.0, 0.0), (3.0, 0.1), -math.pi / 4))
    # vertex order does not matter
    assert convex_polygons_intersect(a[::-1], a + [0.5, 0.5])


def test_convex_hull() -> None:
    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [1, 0], [0.5, 0]], dtype=float)
    h = convex_hull(pts)
    assert h.shape == (4, 2)
    assert signed_area(h) == pytest.approx(1.0)
    assert convex_hull([[1.0, 1.0], [1.0, 1.0]]).shape == (1, 2)
    assert convex_hull([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]).shape == (2, 2)


def test_rotations() -> None:
    np.testing.assert_allclose(rotation_z(math.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    s = math.sin(math.pi / 4)
    np.testing.assert_allclose(quat_to_rotation([0, 0, s, s]), rotation_z(math.pi / 2), atol=1e-12)
    np.testing.assert_allclose(quat_to_rotation([0, 0, 0, 5.0]), np.eye(3))
    with pytest.raises(ValueError):
        quat_to_rotation([0, 0, 0, 0])


def test_box_corners() -> None:
    c = box_corners((1.0, 0.0, 0.5), (0.2, 0.4, 1.0), np.eye(3))
    assert c.shape == (8, 3)
    np.testing.assert_allclose(c[0], [0.9, -0.2, 0.0])
    np.testing.assert_allclose(c[7], [1.1, 0.2, 1.0])


def test_cylinder_yaw_only_exact() -> None:
    eye = np.eye(3)
    # face at 0.05 from the axis; radius 0.04 / 0.06
    args = ((0.15, 0.0, 0.1), (0.2, 0.2, 0.2), eye, (0.0, 0.0))
    assert not box_intersects_vertical_cylinder(*args, 0.04, 0.0, 0.12)
    assert box_intersects_vertical_cylinder(*args, 0.06, 0.0, 0.12)
    exact = ((0.75, 0.0, 0.1), (1.0, 0.2, 0.2), eye, (0.0, 0.0))  # face exactly at 0.25
    assert not box_intersects_vertical_cylinder(*exact, 0.25, 0.0, 0.12)  # touching
    assert box_intersects_vertical_cylinder(*exact, 0.2500001, 0.0, 0.12)
    # corner case: box corner at (0.1, 0.1), distance sqrt(0.02) = 0.1414
    corner = ((0.2, 0.2, 0.1), (0.2, 0.2, 0.2), eye, (0.0, 0.0))
    assert not box_intersects_vertical_cylinder(*corner, 0.14, 0.0, 0.12)
    assert box_intersects_vertical_cylinder(*corner, 0.142, 0.0, 0.12)
    # yawed box: 45 deg, centre at 0.2 on x, corner points at the axis at 0.2 - 0.1414
    rot = rotation_z(math.pi / 4)
    yawed = ((0.2, 0.0, 0.1), (0.2, 0.2, 0.2), rot, (0.0, 0.0))
    assert not box_intersects_vertical_cylinder(*yawed, 0.058, 0.0, 0.12)
    assert box_intersects_vertical_cylinder(*yawed, 0.06, 0.0, 0.12)
    # cylinder axis elsewhere
    assert box_intersects_vertical_cylinder(*args[:3], (0.15, 0.0), 0.01, 0.0, 0.12)


def test_cylinder_vertical_overlap() -> None:
    eye = np.eye(3)
    over = ((0.0, 0.0, 0.3), (0.2, 0.2, 0.2), eye, (0.0, 0.0), 0.04)  # z in [0.2, 0.4]
    assert not box_intersects_vertical_cylinder(*over, 0.0, 0.12)
    assert not box_intersects_vertical_cylinder(*over, 0.0, 0.2)  # touching cap
    assert box_intersects_vertical_cylinder(*over, 0.0, 0.21)
    assert box_intersects_vertical_cylinder(*over, 0.39, 1.0)
    assert not box_intersects_vertical_cylinder(*over, 0.41, 1.0)


def test_cylinder_tilted_box() -> None:
    # A 1 m long thin bar tilted 45 deg about y, centred at (0.4, 0, 0.4): its axis runs
    # along z = x (from about (0.046, 0, 0.046) to (0.754, 0, 0.754)).
    s = math.sin(-math.pi / 8)
    c = math.cos(-math.pi / 8)
    rot = quat_to_rotation([0.0, s, 0.0, c])
    np.testing.assert_allclose(rot @ [1, 0, 0], [math.sqrt(0.5), 0, math.sqrt(0.5)], atol=1e-12)
    bar = ((0.4, 0.0, 0.4), (1.0, 0.02, 0.02), rot, (0.0, 0.0), 0.1)
    # within the slab z in [0, 0.12] the bar only reaches x <= 0.12 + tiny -> intersects
    assert box_intersects_vertical_cylinder(*bar, 0.0, 0.12)
    # above z = 0.3 the bar is at x >= 0.28 > radius -> no intersection, although its
    # footprint (x from ~0.04 to ~0.76) covers the disc
    assert not box_intersects_vertical_cylinder(*bar, 0.3, 0.5)
    proj = box_slab_projection(*bar[:3], 0.3, 0.5)
    assert proj is not None
    assert proj[:, 0].min() == pytest.approx(0.3 - 0.01 * math.sqrt(2), abs=1e-9)
    assert box_slab_projection(*bar[:3], 2.0, 3.0) is None
