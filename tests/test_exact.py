"""Exact labeller: real PyBullet collision checks, real OMPL RRT-Connect."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ers import arm
from ers.errors import PlanningError
from ers.exact import (
    ExactLabeller,
    LabelResult,
    PartialLabel,
    PlannerConfig,
    _rrt_connect,
    cell_paths,
    goals_path,
    merge_partials,
    start_configuration,
)
from ers.generate import random_scene
from ers.scene import Grid, Obstacle, Scene, Table
from ers.world import get_world

#: A 4 x 4 grid over the arm's reach on the +x side of the target (cell centres at
#: x = 0.3 .. 0.75 m, y = -0.225 .. 0.225 m).
SMALL_GRID = Grid(x_min=0.225, x_max=0.825, y_min=-0.3, y_max=0.3, nx=4, ny=4)


@pytest.fixture(scope="module")
def labeller() -> ExactLabeller:
    lab = ExactLabeller(processes=1)
    yield lab  # type: ignore[misc]
    lab.close()


def _scene(obstacles: list[Obstacle], grid: Grid = SMALL_GRID, **kw: object) -> Scene:
    return Scene(obstacles=obstacles, grid=grid, **kw)  # type: ignore[arg-type]


def test_start_configuration_faces_the_target() -> None:
    for xy in [(0.5, 0.0), (0.0, 0.6), (-0.4, -0.3)]:
        q = start_configuration(xy)
        home_bearing = math.atan2(*arm.fk(arm.HOME)[:2, 3][::-1])
        ee = arm.fk(q)[:2, 3]
        bearing = math.atan2(ee[1], ee[0])
        to_target = math.atan2(-xy[1], -xy[0])
        diff = (bearing - to_target - home_bearing + math.pi) % (2 * math.pi) - math.pi
        assert abs(diff) < 1e-9


def test_cells_beyond_reach_are_zero(labeller: ExactLabeller) -> None:
    far = Grid(x_min=1.0, x_max=1.6, y_min=-0.3, y_max=0.3, nx=3, ny=3)
    scene = _scene([], grid=far)
    goals = np.load(goals_path(scene.target, scene.base_z, far, labeller.config))
    assert np.isnan(goals).all()
    part = labeller.label_rows(scene, range(3))
    assert part.cdgt == [[0, 0, 0]] * 3
    assert part.stats["rrt_problems"] == 0


def test_empty_scene_has_reachable_cells(labeller: ExactLabeller) -> None:
    cdgt, mask, _ = labeller.free_label(Scene().target, 0.0, SMALL_GRID)
    assert cdgt.max() >= 5
    assert all(int(m).bit_count() == c for m, c in zip(mask.ravel(), cdgt.ravel(), strict=True))


def test_counted_paths_are_collision_free_by_an_independent_check() -> None:
    ob = Obstacle(center=(0.25, 0.1, 0.1), size=(0.15, 0.15, 0.2), yaw=0.3)
    scene = _scene([ob])
    world = get_world()
    paths = cell_paths(scene, 1, 1)
    assert paths, "the cell should have at least one working direction"
    world.set_scene(scene)
    x, y = scene.grid.points()[1, 1]
    world.set_base(float(x), float(y), scene.base_z)
    for path in paths.values():
        for a, b in zip(path[:-1], path[1:], strict=True):
            n = max(1, math.ceil(float(np.linalg.norm(b - a)) / 0.005))
            for t in np.linspace(0.0, 1.0, n + 1):
                assert world.is_valid_independent(a + t * (b - a))
        # the goal end reaches a grasp pose within tolerance
        ee = arm.fk(path[-1])[:3, 3] + np.array([x, y, scene.base_z])
        assert np.linalg.norm(ee - np.array([0.0, 0.0, scene.target.height / 2])) <= 0.01


def test_obstacle_between_cell_and_target_lowers_or_keeps_cdgt(labeller: ExactLabeller) -> None:
    free = _scene([])
    free_part = labeller.label_rows(free, range(SMALL_GRID.ny))
    pts = SMALL_GRID.points()
    checked = 0
    for iy, ix in [(1, 1), (2, 2), (1, 2)]:
        x, y = pts[iy, ix]
        mid = (0.5 * x, 0.5 * y)
        ob = Obstacle(center=(mid[0], mid[1], 0.1), size=(0.1, 0.1, 0.2), yaw=0.0)
        scene = _scene([ob])
        part = labeller.label_rows(scene, [iy])
        assert part.cdgt[0][ix] <= free_part.cdgt[iy][ix]
        checked += 1
    assert checked == 3


def test_infeasible_base_and_table_cells_are_zero(labeller: ExactLabeller) -> None:
    pts = SMALL_GRID.points()
    x, y = pts[2, 1]
    on_base = Obstacle(center=(x, y, 0.05), size=(0.1, 0.1, 0.1), yaw=0.0)
    table = Table(center=(0.75, 0.0), size=(0.3, 1.0))
    scene = _scene([on_base], table=table)
    part = labeller.label_rows(scene, range(SMALL_GRID.ny))
    cdgt = np.asarray(part.cdgt)
    assert cdgt[2, 1] == 0
    # x = 0.75 cells lie on the table (0.6 .. 0.9 plus 0.05 clearance)
    assert (cdgt[:, 3] == 0).all()
    free = labeller.label_rows(_scene([]), range(SMALL_GRID.ny))
    assert np.asarray(free.cdgt)[:, 3].max() > 0, "the table, not the reach, made them 0"


def test_same_scene_same_seed_gives_identical_labels() -> None:
    scene = random_scene(4, 7).with_grid(SMALL_GRID)
    with ExactLabeller(processes=1) as one, ExactLabeller(processes=2, cells_per_task=1) as two:
        a = one.label(scene)
        b = two.label(scene)
    assert json.dumps(a.ers) == json.dumps(b.ers)
    assert a.cdgt == b.cdgt and a.mask == b.mask


def test_row_subsets_merge_into_the_whole(labeller: ExactLabeller) -> None:
    scene = random_scene(3, 11).with_grid(SMALL_GRID)
    whole = labeller.label(scene)
    parts = [labeller.label_rows(scene, [2, 0]), labeller.label_rows(scene, [3, 1])]
    merged = labeller.merge(scene, parts)
    assert merged.cdgt == whole.cdgt and merged.mask == whole.mask and merged.ers == whole.ers
    # parts survive a JSON round trip (as they will through a queue)
    again = [PartialLabel.from_json(json.loads(json.dumps(p.to_json()))) for p in parts]
    assert labeller.merge(scene, again).ers == whole.ers


def test_merge_refuses_missing_or_repeated_rows(labeller: ExactLabeller) -> None:
    scene = _scene([])
    part = labeller.label_rows(scene, [0, 1])
    with pytest.raises(PlanningError, match="missing"):
        merge_partials(scene, [part], config=labeller.config, normaliser=10)
    with pytest.raises(PlanningError, match="more than one"):
        merge_partials(scene, [part, part], config=labeller.config, normaliser=10)


def test_label_document_round_trip_and_shape(labeller: ExactLabeller) -> None:
    scene = _scene([])
    res = labeller.label(scene)
    doc = json.loads(json.dumps(res.to_json()))
    assert len(doc["x"]) == SMALL_GRID.nx and len(doc["y"]) == SMALL_GRID.ny
    for key in ("ers", "cdgt", "mask"):
        assert len(doc[key]) == SMALL_GRID.ny and all(len(r) == SMALL_GRID.nx for r in doc[key])
    assert doc["normaliser"] >= 1
    prov = doc["provenance"]
    assert prov["arm_model_hash"] == arm.arm_model_hash()
    assert prov["budget"]["max_iterations"] == labeller.config.max_iterations
    assert prov["seconds"] >= 0
    ers = np.asarray(doc["ers"])
    assert ers.min() >= 0 and ers.max() <= 1
    np.testing.assert_allclose(ers, np.minimum(np.asarray(doc["cdgt"]) / doc["normaliser"], 1))
    assert LabelResult.from_json(doc).cdgt == res.cdgt


def test_normaliser_comes_from_the_default_grid(labeller: ExactLabeller) -> None:
    cdgt, _, _ = labeller.free_label(Scene().target, 0.0, Grid())
    assert labeller.normaliser(Scene().target, 0.0) == int(cdgt.max())
    assert 1 <= cdgt.max() <= 17


def test_rrt_connect_reproduces_with_the_same_seed() -> None:
    ob = Obstacle(center=(0.2, 0.0, 0.15), size=(0.1, 0.4, 0.3), yaw=0.0)
    scene = _scene([ob])
    world = get_world()
    world.set_scene(scene)
    x, y = SMALL_GRID.points()[1, 1]
    world.set_base(float(x), float(y), 0.0)
    start = start_configuration((x, y))
    goals = np.load(goals_path(scene.target, 0.0, SMALL_GRID, PlannerConfig()))[1, 1]
    goals = goals[~np.isnan(goals[:, :, 0])]
    goals = goals[[world.is_valid(g) for g in goals]]
    assert len(goals)
    cfg = PlannerConfig(max_iterations=2000)
    p1 = _rrt_connect(world.is_valid, start, goals, cfg, 12345)
    p2 = _rrt_connect(world.is_valid, start, goals, cfg, 12345)
    assert p1 is not None and p2 is not None
    assert len(p1) == len(p2)
    assert all(np.array_equal(a, b) for a, b in zip(p1, p2, strict=True))


@pytest.mark.parametrize(
    "field,value",
    [
        ("max_iterations", 0),
        ("motion_step_rad", 0.0),
        ("rolls", 0),
        ("seed", -1),
        ("dense_step_rad", 0.2),
        ("range_rad", float("nan")),
    ],
)
def test_planner_config_rejects_bad_values(field: str, value: object) -> None:
    with pytest.raises(PlanningError, match=field):
        PlannerConfig(**{field: value})  # type: ignore[arg-type]


def test_labeller_rejects_bad_rows_and_processes(labeller: ExactLabeller) -> None:
    with pytest.raises(ValueError, match="rows"):
        labeller.label_rows(_scene([]), [7])
    with pytest.raises(PlanningError, match="processes"):
        ExactLabeller(processes=0)


@pytest.mark.slow
def test_adding_an_obstacle_never_raises_a_cell_beyond_the_reported_rate() -> None:
    """Monotonicity (DESIGN eq. 1) over 20 random scene pairs on a 10 x 10 grid."""
    grid = Grid(x_min=-0.9, x_max=0.9, y_min=-0.9, y_max=0.9, nx=10, ny=10)
    violations = cells = 0
    with ExactLabeller(processes=2) as lab:
        for seed in range(20):
            n = 1 + seed % 8
            with_extra = random_scene(n + 1, 1000 + seed).with_grid(grid)
            without = with_extra.with_obstacles(with_extra.obstacles[:-1])
            a = np.asarray(lab.label_rows(without, range(grid.ny)).cdgt)
            b = np.asarray(lab.label_rows(with_extra, range(grid.ny)).cdgt)
            violations += int((b > a).sum())
            cells += a.size
    rate = violations / cells
    print(f"monotonicity: {violations} of {cells} cells rose ({100 * rate:.2f} %)")
    assert rate <= 0.01
