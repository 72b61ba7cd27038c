"""One cell's exact label: the goal tiers tried per direction, and the rescue of a cell
that every tier left at 0.

Per (cell, direction) the bound (the empty scene's mask) says whether the direction can
work at all (DESIGN eq. 1); the cached goals valid in the scene are tried by straight
segment, then RRT-Connect; when they give no path the repair goals, then the scene goal
search (goals solved in the scene where the open hand fits). A cell left with no
direction gets the rescue (fresh IK branches, the bound's budget). Every counted path
passes the dense re-check (repaired when it does not).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from ers.exact.capability import (
    CellGoals,
    cell_goals,
    cell_tag,
    grasp_positions,
    seed_set,
    select_goals,
    solve_directions,
    solve_tolerance_region,
    start_configuration,
    tolerance_samples,
)
from ers.exact.config import DEFAULT_OPTIONS, LabelOptions, PlannerConfig
from ers.exact.planning import CellPlanner, JointPath, PlanStats, problem_seed
from ers.robot import arm
from ers.robot.hand import ROLL_BINS, HandTable, goal_roll_bins
from ers.scene import Grid, Scene
from ers.scene.directions import N_DIRECTIONS

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]
Cell = tuple[int, int]  # (row iy, column ix)

#: Scene-search goals closer than this in every joint to each other or to a cached goal
#: are one (rad): finer than the cache's 0.1, since the search aims at slivers of roll.
SCENE_DISTINCT_RAD = 0.05
#: Iterations of the scene search's IK: it continues known goals a few degrees of roll
#: away, which converges in a handful of steps (a far seed would take the whole budget).
SCENE_IK_ITERATIONS = 25
#: Offset of the rescue search's IK seed stream from the configuration's seed. It equals
#: the repair goals' offset (``capability._REPAIR_SEED_OFFSET``), so the rescue draws the
#: repair's seeds at other rolls (a third of a step off, where the open hand fits). A
#: stream of its own (104729) was tried for labeller 8 and lost the rescue of truth cell
#: 880102 (2, 11), which these seeds reach (tests/test_exact.py): the stream stays.
RESCUE_SEED_OFFSET = 7919
#: Offset of tier 4's tolerance samples (the scene's edge search) from the configuration's
#: seed: another stream than the goals' edge tier.
SCENE_EDGE_SAMPLE_OFFSET = 32_452_843
#: The rescue's edge search, for a direction whose fresh IK found no valid goal: this many
#: times tier 4's tolerance samples, from another fixed set.
RESCUE_EDGE_FACTOR = 4
#: Iterations of the rescue search's IK (from random seeds).
RESCUE_IK_ITERATIONS = 100


def cell_xy(
    grid: Grid, iy: int, ix: int, pts: npt.NDArray[np.float64] | None = None
) -> tuple[float, float]:
    """Centre (m) of cell (iy, ix); pass ``grid.points()`` when looping over cells."""
    pts = grid.points() if pts is None else pts
    return float(pts[iy, ix, 0]), float(pts[iy, ix, 1])


def cell_heading(scene: Scene, xy: tuple[float, float]) -> float | None:
    """The chair's heading (rad) at a cell of a scene labelled at one heading per cell
    (a policy, or a list of one), None without a wheelchair (the paper's start)."""
    chair = scene.wheelchair
    if chair is None:
        return None
    headings = chair.policy_headings(np.asarray(xy, dtype=np.float64))
    if headings.shape[0] != 1:
        raise ValueError("a cell is planned at one heading: label each heading of the list")
    return float(headings[0])


def plan_cell(
    world: Any,
    planner: CellPlanner,
    scene: Scene,
    iy: int,
    ix: int,
    allowed: int,
    *,
    strong: bool = False,
    known_zero: bool = False,
    options: LabelOptions = DEFAULT_OPTIONS,
) -> dict[int, JointPath]:
    """The counted path of every working direction of one cell (direction -> path).

    ``allowed`` is the mask of directions to try; ``strong`` is the empty-scene bound's
    search (every goal, ``bound_iterations_factor`` x the budget, ``bound_seeds`` seeds).
    ``known_zero`` says that tiers 1-3 find nothing here (a label of the same
    configuration without the rescue said 0): their goals are still made, as the rescue
    starts from them, but their planning, which fails, is skipped. ``options`` changes
    how fast the answer comes, never the answer.
    """
    config = planner.config

    def plan(goals_: FloatArray, seed: int) -> JointPath | None:
        return None if known_zero else planner.plan_path(start, goals_, seed)

    xy = cell_xy(scene.grid, iy, ix)
    goals = cell_goals(scene.target, scene.base_z, xy, config, scene.endless_support())
    found: dict[int, JointPath] = {}
    if not any(goals.has_any(k) for k in range(N_DIRECTIONS)):
        return found
    heading = cell_heading(scene, xy)
    world.set_base(xy[0], xy[1], scene.base_z, heading)
    start = start_configuration(xy, heading)
    if not planner.check(start):
        return found
    planner.stats.cells_planned += 1
    tag = cell_tag(*xy)
    table = hand_table(scene, config.standoff_m)
    missed: dict[int, FloatArray] = {}  # direction -> its scene-valid goals, no path found
    for k in range(N_DIRECTIONS):
        if not (allowed >> k & 1) or not goals.has_any(k):
            continue
        ok3 = np.zeros((0, 6))
        ok1 = _scene_goals(planner, table, k, goals.cached(k), goals.cached_bins(k), options)
        path = plan(ok1, problem_seed(config, tag, k))
        ok2 = np.zeros((0, 6))
        if path is None and config.repair_rolls > 0 and len(goals.repairs(k)):
            planner.stats.goal_repairs += 1
            ok2 = _scene_goals(
                planner, table, k, goals.repairs(k), goals.repair_bins_of(k), options
            )
            path = plan(ok2, problem_seed(config, tag, k, "repair"))
            if path is not None:
                planner.stats.goal_repair_successes += 1
        if path is None and config.scene_search > 0 and table.n_obs:
            rolls = table.window_rolls(k, config.scene_search)
            if len(rolls):
                planner.stats.scene_searches += 1
                pool = np.concatenate([goals.cached(k), goals.repairs(k)])
                pool_bins = np.concatenate([goals.cached_bins(k), goals.repair_bins_of(k)])
                ok3 = _scene_search(planner, table, scene, xy, start, k, rolls, pool, pool_bins)
                if len(ok3):
                    path = plan(ok3, problem_seed(config, tag, k, "scene"))
                    if path is not None:
                        planner.stats.scene_search_successes += 1
        ok4 = np.zeros((0, 6))
        if path is None and config.scene_edge_samples > 0 and table.n_obs and not strong:
            pool = np.concatenate([goals.cached(k), goals.repairs(k)])
            planner.stats.scene_edge_searches += 1
            known = np.concatenate([ok1, ok2, ok3])
            ok4 = _scene_edge_goals(
                planner, table, scene, xy, start, k, pool, known, config.scene_edge_samples
            )
            if len(ok4):
                path = plan(ok4, problem_seed(config, tag, k, "edge"))
                if path is not None:
                    planner.stats.scene_edge_successes += 1
        if path is None and strong:
            every = np.concatenate([ok1, ok2]) if len(ok2) else ok1
            path = plan_strong(planner, start, every, tag, k, "bound", direct_first=False)
        if path is not None:
            found[k] = path
        else:
            missed[k] = np.concatenate([ok1, ok2, ok3, ok4])
    if not found and missed and not strong and config.rescue_rolls > 0 and table.n_obs:
        found = _rescue_cell(planner, table, scene, xy, start, goals, missed, tag)
    return found


def _rescue_cell(
    planner: CellPlanner,
    table: HandTable,
    scene: Scene,
    xy: tuple[float, float],
    start: FloatArray,
    goals: CellGoals,
    missed: dict[int, FloatArray],
    tag: str,
) -> dict[int, JointPath]:
    """The rescue of a cell that every tier left at 0 (ERS 0 claims the most, so it gets
    the strongest search): for each direction tried, goals solved afresh in the scene
    from other IK seeds at ``rescue_rolls`` rolls when none of its goals is valid, then the
    empty-scene bound's planning budget (``bound_iterations_factor`` x the iterations,
    ``bound_seeds`` seeds)."""
    planner.stats.cell_rescues += 1
    found: dict[int, JointPath] = {}
    for k, have in missed.items():
        fresh = not len(have)
        if fresh:
            pool = np.concatenate([goals.cached(k), goals.repairs(k)])
            have = _rescue_goals(planner, table, scene, xy, start, k, pool)
            if not len(have):  # near the tolerance's edge, 4 x tier 4's poses
                samples = RESCUE_EDGE_FACTOR * planner.config.scene_edge_samples
                have = _scene_edge_goals(
                    planner, table, scene, xy, start, k, pool, pool, samples, stream=1
                )
        path = plan_strong(planner, start, have, tag, k, "rescue", direct_first=fresh)
        if path is not None:
            planner.stats.cell_rescue_successes += 1
            found[k] = path
    return found


def plan_strong(
    planner: CellPlanner,
    start: FloatArray,
    goals: FloatArray,
    tag: str,
    k: int,
    stream: str,
    *,
    direct_first: bool,
) -> JointPath | None:
    """The strongest search (the empty-scene bound's and the rescue's): up to
    ``bound_seeds`` RRT-Connect runs of ``bound_iterations_factor`` x the iterations, the
    seeds named ``{stream}{t}``; ``direct_first`` tries the straight segment in the first."""
    config = planner.config
    for t in range(config.bound_seeds if len(goals) else 0):
        path = planner.plan_path(
            start,
            goals,
            problem_seed(config, tag, k, f"{stream}{t}"),
            iterations=config.max_iterations * config.bound_iterations_factor,
            direct=direct_first and t == 0,
        )
        if path is not None:
            return path
    return None


def _rescue_goals(
    planner: CellPlanner,
    table: HandTable,
    scene: Scene,
    xy: tuple[float, float],
    start: FloatArray,
    k: int,
    pool: FloatArray,
) -> FloatArray:
    """Scene-valid goals of direction ``k`` from ``rescue_seeds`` IK seeds of their own
    random stream at ``rescue_rolls`` rolls (offset from the cached and repair rolls): the
    IK branches that the cached goals, all colliding here, do not continue."""
    config = planner.config
    step = 2.0 * np.pi / config.rescue_rolls
    rolls = (np.arange(config.rescue_rolls, dtype=np.float64) + 1.0 / 3.0) * step
    # only the rolls where the open hand fits: at the others every goal collides for
    # certain, so their IK would be wasted (none at all when the hand fits nowhere)
    bins = np.floor(rolls / (2.0 * np.pi) * ROLL_BINS).astype(np.int64) % ROLL_BINS
    fits = np.zeros(len(rolls), dtype=bool)
    for first, count in table.windows(k):
        fits |= (bins - first) % ROLL_BINS < count
    rolls = rolls[fits]
    if not len(rolls):
        return np.zeros((0, 6))
    seeds = seed_set(config.rescue_seeds, config.seed + RESCUE_SEED_OFFSET)
    return _scene_ik_goals(
        planner, table, scene, xy, start, k, rolls, seeds, pool, RESCUE_IK_ITERATIONS
    )


def scene_planner(
    world: Any,
    config: PlannerConfig,
    stats: PlanStats,
    *,
    direct_first: bool = True,
    options: LabelOptions = DEFAULT_OPTIONS,
) -> CellPlanner:
    """The planner of the labeller in ``world`` (its scene set): the simulator, behind
    the arm's cover (unless ``options.use_cover`` is off)."""
    return CellPlanner(
        world.is_valid,
        config,
        stats,
        direct_first=direct_first,
        cover=world.cover_free if options.use_cover else None,
    )


_TABLES: dict[tuple[str, float], HandTable] = {}


def hand_table(scene: Scene, standoff_m: float) -> HandTable:
    """The scene's hand table (this process keeps the last few)."""
    key = (scene.digest(), standoff_m)
    table = _TABLES.get(key)
    if table is None:
        if len(_TABLES) >= 4:
            _TABLES.pop(next(iter(_TABLES)))
        table = _TABLES[key] = HandTable(scene, standoff_m)
    return table


def _scene_goals(
    planner: CellPlanner,
    table: HandTable,
    k: int,
    goals: FloatArray,
    bins: IntArray,
    options: LabelOptions,
) -> FloatArray:
    """The goals valid in the scene: those whose hand the table finds blocked are dropped
    without asking the simulator (they collide for certain), the rest are checked."""
    if options.use_hand_table and table.n_obs and len(goals):
        blocked = table.blocked(k, bins)
        planner.stats.goals_hand_rejected += int(blocked.sum())
        goals = goals[~blocked]
    return planner.valid_goals(goals)


def _scene_search(
    planner: CellPlanner,
    table: HandTable,
    scene: Scene,
    xy: tuple[float, float],
    start: FloatArray,
    k: int,
    rolls: FloatArray,
    pool: FloatArray,
    pool_bins: IntArray,
) -> FloatArray:
    """Goals of direction ``k`` solved in the scene at ``rolls`` (rad, the windows where
    the hand fits), seeded from the pair's cached goals nearest in roll: the scene-valid
    ones not already in ``pool``, nearest to the start first."""
    config = planner.config
    seeds: list[FloatArray] = []
    precise = pool_bins >= 0
    if not precise.any():
        return np.zeros((0, 6))  # no known IK branch to continue from
    have, have_bins = pool[precise], pool_bins[precise]
    for r in rolls:
        gap = np.abs(have_bins - r / (2 * np.pi) * ROLL_BINS)
        gap = np.minimum(gap, ROLL_BINS - gap)
        seeds.extend(have[np.argsort(gap, kind="stable")[: config.scene_seeds]])
    seed_arr = np.asarray(np.unique(np.round(np.asarray(seeds), 12), axis=0), dtype=np.float64)
    return _scene_ik_goals(
        planner, table, scene, xy, start, k, rolls, seed_arr, pool, SCENE_IK_ITERATIONS
    )


def _scene_edge_goals(
    planner: CellPlanner,
    table: HandTable,
    scene: Scene,
    xy: tuple[float, float],
    start: FloatArray,
    k: int,
    pool: FloatArray,
    known: FloatArray,
    n_samples: int,
    stream: int = 0,
) -> FloatArray:
    """Tier 4: goals of direction ``k`` solved in the scene at ``n_samples`` fixed poses
    spread through the grasp tolerance (:func:`ers.exact.capability.solve_tolerance_region`;
    ``stream`` picks another fixed set), from the ``scene_edge_seeds`` goals of ``pool``
    nearest to the start; those whose hand fits (the table) and that are valid here,
    distinct from ``known`` and each other."""
    config = planner.config
    if not len(pool) or n_samples <= 0:
        return np.zeros((0, 6))
    near = arm.wrap_to_nearest(pool, start)
    order = np.argsort(np.linalg.norm(near - start, axis=1), kind="stable")
    seeds = near[order[: config.scene_edge_seeds]]
    base = np.array([xy[0], xy[1], scene.base_z])
    pos = grasp_positions(scene.target, config.standoff_m)[k] - base
    samples = tolerance_samples(n_samples, config.seed + SCENE_EDGE_SAMPLE_OFFSET + stream)
    q, ok, idx = solve_tolerance_region(
        pos, k, seeds, config, samples, max_iter=SCENE_IK_ITERATIONS
    )
    return _keep_scene_goals(planner, table, k, pos, q[ok], idx[ok], start, known)


def _scene_ik_goals(
    planner: CellPlanner,
    table: HandTable,
    scene: Scene,
    xy: tuple[float, float],
    start: FloatArray,
    k: int,
    rolls: FloatArray,
    seeds: FloatArray,
    pool: FloatArray,
    max_iter: int,
) -> FloatArray:
    """Goals of direction ``k`` solved in the scene at ``rolls`` (rad) from ``seeds``:
    those whose hand fits (the table) and that are valid here, distinct from each other
    and from ``pool`` (at most ``max_scene_goals``, nearest to the start first)."""
    config = planner.config
    base = np.array([xy[0], xy[1], scene.base_z])
    pos = grasp_positions(scene.target, config.standoff_m) - base[None, :]
    only = np.zeros(N_DIRECTIONS, dtype=bool)
    only[k] = True
    q, ok, _, roll_idx = solve_directions(pos, rolls, seeds, config, only=only, max_iter=max_iter)
    return _keep_scene_goals(planner, table, k, pos[k], q[ok], roll_idx[ok], start, pool)


def _keep_scene_goals(
    planner: CellPlanner,
    table: HandTable,
    k: int,
    position: FloatArray,
    cand: FloatArray,
    cand_roll: IntArray,
    start: FloatArray,
    known: FloatArray,
) -> FloatArray:
    """Of IK solutions ``cand`` of direction ``k`` (grasp at ``position``, base frame; roll
    bins ``cand_roll`` for the selection), those whose hand fits (the table) and that are
    valid in the scene, distinct from each other and from ``known`` (at most
    ``max_scene_goals``, nearest to the start first); counted in the planner's stats."""
    if not len(cand):
        return np.zeros((0, 6))
    blocked = table.blocked(k, goal_roll_bins(cand, k, position))
    planner.stats.goals_hand_rejected += int(blocked.sum())
    cand, cand_roll = cand[~blocked], cand_roll[~blocked]
    checked = [0]

    def valid(c: FloatArray) -> bool:
        checked[0] += 1
        return planner.check(c)

    kept = select_goals(
        cand,
        cand_roll,
        start,
        valid,
        planner.config.max_scene_goals,
        arm.wrap_to_nearest(known, start) if len(known) else known,
        distinct_rad=SCENE_DISTINCT_RAD,
    )
    planner.stats.goal_checks += checked[0]
    planner.stats.scene_goals += len(kept)
    return kept
