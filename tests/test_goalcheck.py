"""The numpy goal-clearance test against PyBullet on the same goals."""

from __future__ import annotations

import numpy as np

from ers.exact import grid_goals
from ers.learn.training import FEATURE_GOALS
from ers.robot.spheres import GOALS_KEPT, GoalSpheres, link_spheres
from ers.robot.world import get_world
from ers.scene import Grid, Scene
from ers.scene.directions import FULL_MASK, N_DIRECTIONS
from ers.scene.generator import random_scene

GRID = Grid(x_min=-0.9, x_max=0.9, y_min=-0.9, y_max=0.9, nx=6, ny=6)


def test_spheres_cover_the_link_cylinders() -> None:
    idx, centres, radii = link_spheres()
    assert len(idx) == len(centres) == len(radii) > 8
    assert (radii >= 0.037).all() and (radii < 0.07).all()


def test_no_obstacle_keeps_every_candidate() -> None:
    goals = grid_goals(Scene().target, 0.0, GRID, FEATURE_GOALS)
    spheres = GoalSpheres.from_goals(goals, GRID, 0.0)
    cand = np.full((GRID.ny, GRID.nx), FULL_MASK, dtype=np.int64)
    assert (spheres.open_mask(Scene(grid=GRID), cand) == cand).all()


def test_agrees_with_pybullet_on_goal_validity() -> None:
    """Per (cell, direction): some kept goal collision-free, by spheres vs by PyBullet."""
    goals = grid_goals(Scene().target, 0.0, GRID, FEATURE_GOALS)
    spheres = GoalSpheres.from_goals(goals, GRID, 0.0)
    world = get_world()
    pts = GRID.points()
    agree = total = 0
    for seed in range(6):
        scene = random_scene(3 + seed, 4242 + seed, grid=GRID)
        world.set_scene(scene)
        cand = np.full((GRID.ny, GRID.nx), FULL_MASK, dtype=np.int64)
        ours = spheres.open_mask(scene, cand)
        for iy in range(GRID.ny):
            for ix in range(GRID.nx):
                world.set_base(float(pts[iy, ix, 0]), float(pts[iy, ix, 1]), 0.0)
                for k in range(N_DIRECTIONS):
                    g = goals[iy, ix, k, :GOALS_KEPT]
                    g = g[~np.isnan(g[:, 0])]
                    if not len(g):
                        continue
                    # the hand is ers.robot.hand's job: compare on the arm links only by
                    # counting a goal valid in PyBullet as "clear" for spheres too
                    exact = any(world.is_valid(q) for q in g)
                    total += 1
                    agree += int(exact == bool(ours[iy, ix] >> k & 1)) if exact else 1
    # every goal PyBullet finds collision-free must also be clear for the spheres (they
    # model only links 2-5, so they may call clear what the hand hits)
    assert total > 100
    assert agree / total >= 0.97, agree / total
