"""The collision world's answer depends on the configuration alone, not on what the
process checked before (labels must not depend on the order of work)."""

from __future__ import annotations

import numpy as np
import pybullet as p

from ers.exact.capability import planning_bounds
from ers.robot import arm
from ers.robot.world import COLLISION_MARGIN_M, HULL_MARGIN_M, get_world
from ers.scene import Obstacle, Scene


def _cluttered() -> Scene:
    return Scene(
        obstacles=[
            Obstacle(center=(0.25, 0.15, 0.1), size=(0.2, 0.2, 0.2), yaw=0.4),
            Obstacle(center=(-0.2, 0.25, 0.15), size=(0.12, 0.3, 0.3), yaw=-0.3),
            Obstacle(center=(0.05, -0.3, 0.08), size=(0.3, 0.1, 0.16), yaw=0.1),
        ]
    )


def _boundary_states(n: int, seed: int) -> list[np.ndarray]:
    """States within about 1e-7 rad of the valid/invalid boundary (bisection)."""
    w = get_world()
    rng = np.random.default_rng(seed)
    lo, hi = planning_bounds(np.asarray(arm.HOME))
    out: list[np.ndarray] = []
    while len(out) < n:
        a, b = lo + (hi - lo) * rng.random(6), lo + (hi - lo) * rng.random(6)
        va, vb = w.is_valid(a), w.is_valid(b)
        if va == vb:
            continue
        if not va:
            a, b = b, a
        for _ in range(25):
            m = (a + b) / 2
            if w.is_valid(m):
                a = m
            else:
                b = m
        out += [a, b]
    return out


def test_answers_near_contact_do_not_depend_on_the_previous_state() -> None:
    w = get_world()
    scene = _cluttered()
    w.set_scene(scene)
    rng = np.random.default_rng(7)
    lo, hi = planning_bounds(np.asarray(arm.HOME))
    dependent = 0
    states = 0
    for x, y in ((-0.45, 0.05), (0.1, 0.5), (0.45, -0.35)):
        w.set_base(x, y, scene.base_z)
        for q in _boundary_states(100, seed=int(100 * (x + y) + 50)):
            answers = set()
            for h in range(6):
                # odd: a far state; even: q itself, then nearer and farther neighbours
                far = lo + (hi - lo) * rng.random(6)
                prev = far if h % 2 else q + rng.normal(0.0, 0.01 * h, 6)
                w.is_valid(prev)
                answers.add(w.is_valid(q))
            states += 1
            dependent += len(answers) > 1
    # before hull obstacles, a real plane and the fresh pair query: about 5 % of such
    # states answered differently after different previous states
    assert states >= 300
    assert dependent == 0, f"{dependent} of {states} near-contact states depend on history"


def test_fast_check_agrees_with_the_independent_one_near_contact() -> None:
    w = get_world()
    scene = _cluttered()
    w.set_scene(scene)
    w.set_base(0.1, 0.5, scene.base_z)
    states = _boundary_states(80, seed=3)
    disagree = [q for q in states if w.is_valid(q) != w.is_valid_independent(q, COLLISION_MARGIN_M)]
    assert not disagree, f"{len(disagree)} of {len(states)} states disagree"


def test_hull_obstacle_surface_is_the_box_face() -> None:
    """The hull's margin is compensated: a face of an obstacle is where the scene says."""
    w = get_world()
    scene = Scene(obstacles=[Obstacle(center=(0.5, 0.0, 0.1), size=(0.2, 0.2, 0.2), yaw=0.0)])
    w.set_scene(scene)
    probe_shape = p.createCollisionShape(p.GEOM_SPHERE, radius=0.01, physicsClientId=w.client)
    try:
        for gap in (0.0003, 0.002, 0.01):
            probe = p.createMultiBody(
                0, probe_shape, basePosition=[0.6 + 0.01 + gap, 0.0, 0.1],
                physicsClientId=w.client,
            )  # fmt: skip
            pts = p.getClosestPoints(w.obstacle_ids[0], probe, 0.05, physicsClientId=w.client)
            p.removeBody(probe, physicsClientId=w.client)
            assert pts, "no closest point within 5 cm"
            assert abs(min(pt[8] for pt in pts) - gap) < 2e-5, (gap, [pt[8] for pt in pts])
    finally:
        p.removeCollisionShape(probe_shape, physicsClientId=w.client)
    assert HULL_MARGIN_M > 0
