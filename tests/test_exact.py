"""Exact labeller: real PyBullet collision checks, real OMPL RRT-Connect."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ers.errors import PlanningError
from ers.exact import (
    ExactLabeller,
    LabelResult,
    PartialLabel,
    PlannerConfig,
    cell_goals,
    cell_paths,
    grid_goals,
    merge_partials,
    rrt_connect,
    start_configuration,
)
from ers.exact.bound import bound_key
from ers.exact.capability import goals_key
from ers.robot import arm
from ers.robot.world import get_world
from ers.scene import Grid, Obstacle, Scene, Table
from ers.scene.generator import random_scene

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
    goals = grid_goals(scene.target, scene.base_z, far, labeller.config)
    assert np.isnan(goals).all()
    part = labeller.label_rows(scene, range(3))
    assert part.cdgt == [[0, 0, 0]] * 3
    assert part.stats["rrt_problems"] == 0


def test_empty_scene_has_reachable_cells(labeller: ExactLabeller) -> None:
    cdgt, mask = labeller.free_label(Scene().target, 0.0, SMALL_GRID)
    assert cdgt.max() >= 5
    assert all(int(m).bit_count() == c for m, c in zip(mask.ravel(), cdgt.ravel(), strict=True))


@pytest.mark.slow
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


@pytest.mark.slow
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
    cdgt, _ = labeller.free_label(Scene().target, 0.0, Grid())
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
    goals = cell_goals(scene.target, 0.0, (float(x), float(y)), PlannerConfig()).goals
    goals = goals[~np.isnan(goals[:, :, 0])]
    goals = goals[[world.is_valid(g) for g in goals]]
    assert len(goals)
    cfg = PlannerConfig(max_iterations=2000)
    p1 = rrt_connect(world.is_valid, start, goals, cfg, 12345)
    p2 = rrt_connect(world.is_valid, start, goals, cfg, 12345)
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
    """Monotonicity (DESIGN eq. 1) over 12 random scene pairs on a 10 x 10 grid (the bench
    runs 20 on the default grid)."""
    grid = Grid(x_min=-0.9, x_max=0.9, y_min=-0.9, y_max=0.9, nx=10, ny=10)
    violations = cells = 0
    with ExactLabeller(processes=2) as lab:
        for seed in range(12):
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


# --------------------------------------------------------------------------- issue 8
@pytest.mark.parametrize(
    "field,value",
    [
        ("rolls", -4),
        ("ik_seeds", 0),
        ("max_iterations", 10**9),
        ("max_goals", 0),
        ("rescue_rolls", -1),
        ("rescue_seeds", 0),
    ],
)
def test_bad_configurations_are_refused_naming_the_field(field: str, value: int) -> None:
    with pytest.raises(PlanningError, match=f"{field}=.*out of range"):
        PlannerConfig(**{field: value})  # type: ignore[arg-type]


def test_unknown_config_fields_are_refused() -> None:
    with pytest.raises(PlanningError, match="unknown field.*rols"):
        PlannerConfig.from_dict({"rols": 8})


def test_goal_cache_key_holds_only_what_changes_the_goals() -> None:
    from ers.exact.capability import goals_key

    t = Scene().target
    base = goals_key(t, 0.0, PlannerConfig())
    assert goals_key(t, 0.0, PlannerConfig(max_iterations=3000, path_repairs=0)) == base
    assert goals_key(t, 0.0, PlannerConfig(rolls=16)) != base
    assert goals_key(t, 0.05, PlannerConfig()) != base


def test_cached_goals_cover_the_free_roll() -> None:
    """The goals of a cell in reach spread over the roll about the approach axis."""
    from ers.scene.directions import APPROACH_DIRECTIONS

    xy = (float(SMALL_GRID.points()[1, 1, 0]), float(SMALL_GRID.points()[1, 1, 1]))
    goals = cell_goals(Scene().target, 0.0, xy, PlannerConfig())
    k = max(range(17), key=lambda j: len(goals.cached(j)))
    g = goals.cached(k)
    assert len(g) >= 8
    d = APPROACH_DIRECTIONS[k]
    u = np.cross(d, [0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = u - d * (u @ d)
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    x_axis = arm.fk(g)[:, :3, 0]
    roll = np.arctan2(x_axis @ v, x_axis @ u)
    spread = np.unique(np.floor((roll + math.pi) / (math.pi / 8)).astype(int) % 16)
    assert len(spread) >= 5, f"rolls covered (of 16 sectors): {sorted(spread.tolist())}"
    # repair goals are new goals, not copies of cached ones
    rep = goals.repairs(k)
    if len(rep):
        dist = np.max(np.abs(rep[:, None, :] - g[None, :, :]), axis=2).min(axis=1)
        assert (dist > 0.05).all()


def test_the_edge_tier_finds_grasps_only_near_the_tolerance_edge() -> None:
    """A straight-down grasp far from the target (the audit of issue 26's kind of pair):
    the exact pose's IK gives no valid goal, the edge tier's tolerance samples do, each
    within the tolerance of the true grasp pose and nearer its edge than its centre."""
    from ers.exact.capability import (
        compute_cell_goals,
        grasp_positions,
        within_tolerance,
    )
    from ers.scene.directions import APPROACH_DIRECTIONS

    scene = Scene()
    xy = (float(scene.grid.points()[4, 8, 0]), float(scene.grid.points()[4, 8, 1]))
    k = 4  # straight down
    off = compute_cell_goals(scene.target, 0.0, xy, PlannerConfig(edge_samples=0))
    on = compute_cell_goals(scene.target, 0.0, xy, PlannerConfig())
    assert not off.has_any(k) and on.has_any(k)
    goals = on.repairs(k)
    pos = grasp_positions(scene.target, 0.0)[k] - np.array([xy[0], xy[1], 0.0])
    d = APPROACH_DIRECTIONS[k]
    assert within_tolerance(goals, pos, d, PlannerConfig()).all()
    err = np.linalg.norm(arm.fk(goals)[:, :3, 3] - pos, axis=1)
    assert err.min() > 0.002, f"position errors {err.round(4)} m"
    # the edge tier only adds to directions the two tiers left without a goal
    for j in range(17):
        if off.has_any(j):
            assert np.array_equal(off.repair[j], on.repair[j], equal_nan=True)
    # and it is part of the goals' key
    t = scene.target
    assert goals_key(t, 0.0, PlannerConfig(edge_samples=0)) != goals_key(t, 0.0, PlannerConfig())


@pytest.mark.slow
def test_goals_are_computed_only_for_the_cells_labelled(
    tmp_path: object, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("ERS_CACHE_DIR", str(tmp_path))
    grid = Grid(x_min=0.3, x_max=0.5, y_min=-0.1, y_max=0.1, nx=2, ny=1)
    with ExactLabeller(processes=1) as lab:
        lab.label_rows(Scene(grid=grid), [0])
    from pathlib import Path

    files = sorted(p.name for p in Path(str(tmp_path)).glob("goals-*/*.npz"))
    assert len(files) == 2, files


def test_a_corrupt_goal_cache_file_is_rebuilt_not_used(
    tmp_path: object, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pathlib import Path

    from ers.exact import capability

    monkeypatch.setenv("ERS_CACHE_DIR", str(tmp_path))
    xy = (0.4, 0.0)
    cfg = PlannerConfig(rolls=4, ik_seeds=2, max_goals=4, repair_rolls=0)
    good = capability.compute_cell_goals(Scene().target, 0.0, xy, cfg)
    capability._MEMO.clear()
    capability.cell_goals(Scene().target, 0.0, xy, cfg)
    (path,) = Path(str(tmp_path)).glob("goals-*/*.npz")
    raw = bytearray(path.read_bytes())
    raw[-200] ^= 0xFF  # flip bits inside the stored arrays
    path.write_bytes(bytes(raw))
    capability._MEMO.clear()
    again = capability.cell_goals(Scene().target, 0.0, xy, cfg)
    np.testing.assert_array_equal(again.goals, good.goals)
    capability._MEMO.clear()
    path.write_bytes(b"not a numpy file")
    assert np.array_equal(
        capability.cell_goals(Scene().target, 0.0, xy, cfg).goals, good.goals, equal_nan=True
    )
    # and the rebuilt file is whole again
    assert (
        capability._read(
            path, capability.goals_key(Scene().target, 0.0, cfg), capability.cell_tag(*xy), cfg
        )
        is not None
    )


def test_a_path_failing_the_dense_check_is_repaired() -> None:
    """A thin wall in joint space that the planner's 0.05 rad motion checks step over but
    the 0.02 rad re-check catches: the path is re-planned from its last valid state at the
    dense step, not discarded."""
    from ers.exact import CellPlanner, PlanStats

    home = np.asarray(arm.HOME, dtype=np.float64)

    def valid(q: np.ndarray) -> bool:
        # a wall 0.03 rad thick across joint 1 (thinner than the 0.05 rad motion step),
        # with a gap where joint 2 is 0.3 rad up
        dq = q - home
        return not (0.521 <= dq[0] <= 0.551 and dq[1] < 0.3)

    start = home.copy()
    goal = home + np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    cfg = PlannerConfig(max_iterations=3000, path_repairs=3)
    repaired = 0
    for seed in range(1, 9):
        stats = PlanStats()
        planner = CellPlanner(valid, cfg, stats, direct_first=False)
        path = planner.plan_path(start, goal[None, :], seed)
        assert path is not None
        # the returned path passes a re-check at 0.005 rad
        for a, b in zip(path[:-1], path[1:], strict=True):
            for t in np.linspace(0, 1, 1 + math.ceil(np.linalg.norm(b - a) / 0.005)):
                assert valid(a + t * (b - a))
        repaired += stats.path_repair_successes
    assert repaired >= 1, "no path needed repair: the wall is too thick for this test"


def test_repair_never_depends_on_which_goals_collided(labeller: ExactLabeller) -> None:
    """The goal sets are a function of the cell alone: a scene with more obstacles can
    only remove goals, so the repair tier cannot make it rise above the scene with fewer."""
    pts = SMALL_GRID.points()
    xy = (float(pts[2, 1, 0]), float(pts[2, 1, 1]))
    a = cell_goals(Scene().target, 0.0, xy, labeller.config)
    b = cell_goals(Scene().target, 0.0, xy, labeller.config)
    assert a is b or np.array_equal(a.goals, b.goals, equal_nan=True)
    more = random_scene(3, 31).with_grid(SMALL_GRID)
    less = more.with_obstacles(more.obstacles[:-1])
    la = np.asarray(labeller.label_rows(less, range(4)).cdgt)
    lb = np.asarray(labeller.label_rows(more, range(4)).cdgt)
    assert (lb > la).sum() <= 1


def test_computing_goals_mid_label_keeps_the_scene_in_the_world(
    tmp_path: object, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Goals are computed in the empty world; the shared collision world must get the
    scene's obstacles back, or the cells labelled next in the same process would be
    planned without obstacles (found by relabelling a committed scene on a cold cache)."""
    from ers.exact import capability

    monkeypatch.setenv("ERS_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(capability, "_MEMO", type(capability._MEMO)())
    scene = Scene(obstacles=[Obstacle(center=(0.3, -0.3, 0.1), size=(0.2, 0.2, 0.2))])
    world = get_world()
    world.set_scene(scene)
    world.set_base(0.1, -0.5, 0.0)
    before = (world._scene_key, list(world.obstacle_ids), world._base_key)
    capability.compute_cell_goals(
        scene.target,
        0.0,
        (0.55, -0.45),
        PlannerConfig(rolls=4, ik_seeds=2, max_goals=4, repair_rolls=0),
    )
    assert (world._scene_key, world._base_key) == (before[0], before[2])
    assert len(world.obstacle_ids) == 1
    # and the arm placed inside the obstacle is in collision again
    world.set_base(0.3, -0.3, 0.0)
    assert not world.is_valid(np.zeros(6) + np.array([0, math.pi, math.pi, 0, math.pi, 0]))


@pytest.mark.slow
def test_the_scene_search_finds_a_sliver_of_roll_the_cached_goals_step_over() -> None:
    """Truth-test scene 880101: from cell (14, 3) the top-side direction 5 works only in a
    sliver of roll at the edge of the window where the hand fits (about 233 degrees);
    neither goal tier holds a goal there, the scene search does (found by the oracle)."""
    scene = random_scene(3, seed=880101)
    without = cell_paths(scene, 14, 3, config=PlannerConfig(scene_search=0, scene_edge_samples=0))
    with_search = cell_paths(scene, 14, 3, config=PlannerConfig())
    assert 5 not in without
    assert 5 in with_search
    assert set(without) <= set(with_search)
    path = with_search[5]
    world = get_world()
    world.set_scene(scene)
    pts = scene.grid.points()
    world.set_base(float(pts[14, 3, 0]), float(pts[14, 3, 1]), scene.base_z)
    for a, b in zip(path[:-1], path[1:], strict=True):
        for t in np.linspace(0, 1, 1 + math.ceil(np.linalg.norm(b - a) / 0.005)):
            assert world.is_valid_independent(a + t * (b - a))


def test_scene_fields_leave_the_bound_key_alone() -> None:
    """The scene search acts only among obstacles: changing it keeps the empty-scene bound
    (minutes per grid) and the goal cache."""
    target = Scene().target
    a = PlannerConfig()
    b = PlannerConfig(
        scene_search=0, scene_seeds=5, max_scene_goals=7, rescue_rolls=0, rescue_seeds=3
    )
    assert bound_key(target, 0.0, a) == bound_key(target, 0.0, b)
    assert goals_key(target, 0.0, a) == goals_key(target, 0.0, b)
    assert a.digest() != b.digest()


def _independently_valid(scene: Scene, iy: int, ix: int, path: list[np.ndarray]) -> bool:
    world = get_world()
    world.set_scene(scene)
    pts = scene.grid.points()
    world.set_base(float(pts[iy, ix, 0]), float(pts[iy, ix, 1]), scene.base_z)
    return all(
        world.is_valid_independent(a + t * (b - a))
        for a, b in zip(path[:-1], path[1:], strict=True)
        for t in np.linspace(0, 1, 1 + math.ceil(np.linalg.norm(b - a) / 0.005))
    )


@pytest.mark.slow
@pytest.mark.parametrize(
    "obstacles,seed,cell,direction",
    [
        # every cached and repair goal of the top-down direction collides; another IK
        # branch, found from fresh seeds, reaches it by a straight segment
        (3, 880102, (2, 11), 16),
        # valid goals, but 300 RRT-Connect iterations found no path; the bound's budget does
        (6, 880103, (7, 11), 15),
    ],
)
def test_a_cell_every_tier_left_at_0_is_rescued(
    obstacles: int, seed: int, cell: tuple[int, int], direction: int
) -> None:
    """The truth test's two cells labelled 0 that the oracle reached (labeller 4)."""
    scene = random_scene(obstacles, seed=seed)
    iy, ix = cell
    assert cell_paths(scene, iy, ix, config=PlannerConfig(rescue_rolls=0)) == {}
    paths = cell_paths(scene, iy, ix, config=PlannerConfig())
    assert direction in paths
    assert _independently_valid(scene, iy, ix, paths[direction])


@pytest.mark.slow
def test_a_label_without_the_rescue_is_upgraded_to_the_label_with_it() -> None:
    """ExactLabeller.rescue of a label made with the rescue off gives the label made with
    it on (the way labeller-4 datasets are upgraded), and refuses a label it cannot
    upgrade."""
    # a 1 x 3 grid whose middle cell is cell (2, 11) of the default grid: rescued above
    grid = Grid(x_min=0.0, x_max=0.3, y_min=-0.8, y_max=-0.7, nx=3, ny=1)
    scene = random_scene(3, seed=880102, grid=grid)
    with ExactLabeller(PlannerConfig(rescue_rolls=0), processes=1) as lab:
        before = lab.label(scene)
    with ExactLabeller(processes=1) as lab:
        full = lab.label(scene)
        assert lab.rescuable(full) is not None  # the rescue has run already
        assert lab.rescuable(before) is None
        up = lab.rescue(before)
        # a labeller-4 label: the same configuration without the rescue's fields
        v4 = LabelResult.from_json(before.to_json())
        v4.provenance["labeller_version"] = "4"
        for name in ("rescue_rolls", "rescue_seeds"):
            del v4.provenance["budget"][name]
        assert lab.rescuable(v4) is None
        other = LabelResult.from_json(v4.to_json())
        other.provenance["budget"]["max_iterations"] = 600
        assert "another configuration" in str(lab.rescuable(other))
        with pytest.raises(PlanningError, match="another configuration"):
            lab.rescue(other)
    assert before.mask[0][1] == 0 and full.mask[0][1] >> 16 & 1
    assert (up.mask, up.cdgt, up.ers) == (full.mask, full.cdgt, full.ers)
    assert (
        up.provenance["rescued_from"]["labeller_version"] == before.provenance["labeller_version"]
    )
    assert up.provenance["stats"]["cell_rescue_successes"] >= 1


def test_a_new_cache_dir_primes_the_bound_from_the_committed_empty_label(
    tmp_path: object, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """A new ``ERS_CACHE_DIR`` (a new machine, a verification process of ``ers serve``):
    the bound comes from ``datasets/empty``, not from planning 400 cells with the
    strongest search; a labeller without the file plans nothing in ``cached_bound``. By
    default a labeller primes from the label :mod:`ers.settings` names."""
    from pathlib import Path

    from ers.settings import CoreSettings

    monkeypatch.setenv("ERS_CACHE_DIR", str(tmp_path))
    empty = CoreSettings().empty_label_path()
    assert empty is not None and empty.is_file(), empty
    committed = LabelResult.from_json(json.loads(empty.read_text()))
    scene = Scene()
    cells = [(iy, ix) for iy in range(scene.grid.ny) for ix in range(scene.grid.nx)]
    with monkeypatch.context() as m:
        m.setenv("ERS_DATASETS_DIR", str(Path(str(tmp_path)) / "no-datasets"))
        with ExactLabeller(processes=1) as plain:
            assert plain.cached_bound(scene.target, scene.base_z, scene.grid, cells) == {}
    with ExactLabeller(processes=1) as lab:
        assert lab.empty_label_file == empty
        got = lab.cached_bound(scene.target, scene.base_z, scene.grid, cells)
    # every cell a base can stand on, with the committed label's mask
    assert len(got) > 300 and sum(bool(m) for m in got.values()) > 150
    assert all(m == committed.mask[iy][ix] for (iy, ix), m in got.items())
    assert len(list(Path(str(tmp_path)).glob("bound-*/*.json"))) == len(got)
    # a damaged file primes nothing, says so, and is not planned around either
    bad = Path(str(tmp_path)) / "bad.json"
    bad.write_text('{"scene": ')
    monkeypatch.setenv("ERS_CACHE_DIR", str(Path(str(tmp_path)) / "other"))
    with caplog.at_level("WARNING"), ExactLabeller(processes=1, empty_label_file=bad) as lab:
        assert lab.cached_bound(scene.target, scene.base_z, scene.grid, cells) == {}
    assert "not used to prime the bound" in caplog.text
