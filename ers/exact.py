"""Exact Ease of Reach Score labeller (DESIGN section 3): the slow ground truth.

For every grid cell p (a base position of the arm) and every one of the 17 approach
directions d, the labeller asks: is there a collision-free joint-space path from the start
configuration (JACO Home, turned towards the target) to a configuration that puts the hand
in the grasp pose for d? CDGT(p) counts the directions for which one was found; the 17-bit
mask says which; ERS = CDGT / (max CDGT of the empty scene on the default grid).

How it stays fast without changing what it answers:

* **Capability cache.** The inverse-kinematics goals of every (cell, direction, roll) depend
  only on the arm, target, base height and grid geometry. They are computed once with the
  batched numpy IK of :mod:`ers.arm` and stored on disk (``ERS_CACHE_DIR``).
* **Empty-scene label.** The label of the scene without obstacles is cached too. It gives
  the normaliser, and it bounds every other scene: a direction that fails with no obstacle
  cannot work with more (DESIGN eq. 1), so it is not planned again.
* Goals in collision are dropped before planning; the straight joint-space segment from the
  start to each goal is tried first; OMPL RRT-Connect runs only when every segment is
  blocked. Infeasible base cells and the table footprint are 0 without planning.
* Cells are independent: any subset of rows can be labelled by any process, and
  :func:`merge_partials` joins the pieces. Every planning problem has its own seed derived
  from (config seed, cell, direction), so the result does not depend on who labels what.

Budgets are counts, never wall-clock seconds, so that a loaded machine gives the same
answers as an idle one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import multiprocessing as mp
import os
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ers import arm
from ers.directions import APPROACH_DIRECTIONS, FULL_MASK, N_DIRECTIONS
from ers.errors import PlanningError, SceneError
from ers.fileio import atomic_write_bytes
from ers.masks import base_infeasible, table_masked
from ers.scene import Grid, Scene, Target

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: Bumped whenever a change to this module can change a label; part of every cache key
#: and of the provenance of every label.
LABELLER_VERSION = "1"


@dataclass(frozen=True)
class PlannerConfig:
    """Everything that fixes the exact labeller's answers. Recorded in every label.

    Attributes
    ----------
    max_iterations:
        RRT-Connect iterations per planning problem (a count, so runs are reproducible
        whatever the machine's load).
    range_rad:
        RRT-Connect's maximum extension per step, joint-space distance (rad).
    motion_step_rad:
        Collision-checking step along a motion while planning (joint-space L2, rad).
    dense_step_rad:
        Step of the re-validation of every counted path (rad); smaller than
        ``motion_step_rad``.
    rolls:
        Rolls about the approach axis tried per direction, evenly spaced over 2 pi.
    ik_seeds:
        Seed configurations per IK problem (Home, Vertical, then seeded random ones).
    max_goals:
        Distinct IK solutions kept per (cell, direction), nearest to the start first.
    standoff_m:
        Distance of the end-effector origin from the grasp point along -d (m).
    pos_tol_m, rot_tol_rad:
        Tolerance of a goal configuration's grasp pose (DESIGN: 1 cm, 3 degrees).
    seed:
        Root seed of the IK seeds and of every planning problem.
    """

    max_iterations: int = 300
    range_rad: float = 1.0
    motion_step_rad: float = 0.05
    dense_step_rad: float = 0.02
    rolls: int = 8
    ik_seeds: int = 4
    max_goals: int = 6
    standoff_m: float = 0.0
    pos_tol_m: float = 0.01
    rot_tol_rad: float = math.radians(3.0)
    seed: int = 1

    def __post_init__(self) -> None:
        checks: list[tuple[str, bool]] = [
            ("max_iterations", 1 <= self.max_iterations <= 1_000_000),
            ("range_rad", 0.01 <= self.range_rad <= 10.0),
            ("motion_step_rad", 0.001 <= self.motion_step_rad <= 0.5),
            ("dense_step_rad", 0.001 <= self.dense_step_rad <= self.motion_step_rad),
            ("rolls", 1 <= self.rolls <= 64),
            ("ik_seeds", 1 <= self.ik_seeds <= 64),
            ("max_goals", 1 <= self.max_goals <= 64),
            ("standoff_m", 0.0 <= self.standoff_m <= 0.5),
            ("pos_tol_m", 0.0 < self.pos_tol_m <= 0.05),
            ("rot_tol_rad", 0.0 < self.rot_tol_rad <= 0.2),
            ("seed", 0 <= self.seed < 2**31),
        ]
        for name, ok in checks:
            value = getattr(self, name)
            if not ok or (isinstance(value, float) and not math.isfinite(value)):
                raise PlanningError(f"planner config: {name}={value!r} is out of range")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def digest(self) -> str:
        return _digest(self.to_dict())


def _digest(obj: Any) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def cache_dir() -> Path:
    """Where capability maps and empty-scene labels are cached (``ERS_CACHE_DIR``)."""
    root = os.environ.get("ERS_CACHE_DIR")
    path = Path(root) if root else Path.home() / ".cache" / "ers"
    path.mkdir(parents=True, exist_ok=True)
    return path


# --------------------------------------------------------------------------- geometry
def start_configuration(base_xy: Sequence[float]) -> FloatArray:
    """JACO Home with joint 1 turned so that the arm faces the target (at the origin).

    Joint 1 turns about -z of the base, so turning the arm by +psi (counter-clockwise)
    is q1 - psi.
    """
    psi = math.atan2(-float(base_xy[1]), -float(base_xy[0]))
    q = np.array(arm.HOME, dtype=np.float64)
    q[0] = q[0] - psi
    return q


def planning_bounds(start: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Joint bounds used for planning from ``start`` (rad).

    Revolute joints keep their limits; continuous joints may turn half a turn either way
    from the start, which is as far as any sensible motion goes.
    """
    lo = np.array(arm.LOWER, dtype=np.float64)
    hi = np.array(arm.UPPER, dtype=np.float64)
    cont = np.asarray(arm.CONTINUOUS, dtype=bool)
    lo[cont] = start[cont] - math.pi
    hi[cont] = start[cont] + math.pi
    return lo, hi


# --------------------------------------------------------------------------- capability
#: Two IK solutions closer than this in every joint are the same goal (rad).
_DISTINCT_GOAL_RAD = 0.2


def _ik_seeds(config: PlannerConfig) -> FloatArray:
    rng = np.random.default_rng(config.seed)
    seeds = [np.asarray(arm.HOME, dtype=np.float64), np.asarray(arm.VERTICAL, dtype=np.float64)]
    if config.ik_seeds > 2:
        seeds.extend(arm.random_seeds(config.ik_seeds - 2, rng))
    return np.asarray(seeds[: config.ik_seeds], dtype=np.float64)


def grasp_positions(target: Target, standoff_m: float) -> FloatArray:
    """End-effector origin of each direction's grasp pose, world frame (17, 3), m."""
    grasp = np.array([0.0, 0.0, target.height / 2.0])
    return grasp[None, :] - standoff_m * APPROACH_DIRECTIONS


def compute_goals(target: Target, base_z: float, grid: Grid, config: PlannerConfig) -> FloatArray:
    """IK goals of every (cell, direction), valid in the scene without obstacles.

    Returns
    -------
    (ny, nx, 17, max_goals, 6) joint configurations (rad), NaN where there are fewer
    distinct solutions. Continuous joints are wrapped to the value nearest the cell's
    start configuration; goals are sorted by joint-space distance to the start.
    """
    pts = grid.points()  # (ny, nx, 2)
    ny, nx = pts.shape[:2]
    rolls = np.arange(config.rolls, dtype=np.float64) * (2.0 * math.pi / config.rolls)
    # Rotations (17, R, 3, 3); base yaw 0, so base frame = world frame translated.
    rot = arm.grasp_rotation(APPROACH_DIRECTIONS[:, None, :], rolls[None, :])
    ee_world = grasp_positions(target, config.standoff_m)  # (17, 3)
    base = np.concatenate([pts, np.full((ny, nx, 1), base_z)], axis=-1)  # (ny, nx, 3)
    pos = ee_world[None, None, :, None, :] - base[:, :, None, None, :]  # (ny,nx,17,1,3)
    pos = np.broadcast_to(pos, (ny, nx, N_DIRECTIONS, config.rolls, 3))
    rot_b = np.broadcast_to(rot, (ny, nx, N_DIRECTIONS, config.rolls, 3, 3))
    shoulder = np.array([0.0, 0.0, arm.SHOULDER_HEIGHT_M])
    reach = np.linalg.norm(pos - shoulder, axis=-1) <= arm.REACH_M + config.pos_tol_m
    goals = np.full((ny, nx, N_DIRECTIONS, config.max_goals, 6), np.nan)
    idx = np.argwhere(reach)  # (M, 4)
    if len(idx) == 0:
        return goals
    seeds = _ik_seeds(config)
    flat_pos = pos[reach]
    flat_rot = rot_b[reach]
    q, ok = arm.solve_ik(flat_pos, flat_rot, seeds)
    # Check tolerance ourselves by FK (independent of the solver's own stopping rule).
    pose = arm.fk(q)
    perr = np.linalg.norm(pose[..., :3, 3] - flat_pos[:, None, :], axis=-1)
    zerr = np.arccos(
        np.clip(np.sum(pose[..., :3, 2] * flat_rot[:, None, :, 2], axis=-1), -1.0, 1.0)
    )
    # The solver aims at 0.1 mm; a goal counts when its pose is within the grasp
    # tolerance (DESIGN: 1 cm, 3 degrees of the approach axis; roll is free), so a
    # solver stopped in a local minimum just inside the tolerance still counts.
    in_limits = np.all((q >= arm.LOWER) & (q <= arm.UPPER), axis=-1)
    ok = in_limits & (perr <= config.pos_tol_m) & (zerr <= config.rot_tol_rad)
    # Group the solutions by (cell, direction); keep distinct ones that are valid in the
    # empty world (support plane, target, self-collision), nearest to the start first.
    from ers.world import get_world

    world = get_world()
    world.set_scene(Scene(target=target, obstacles=[], table=None, base_z=base_z, grid=grid))
    group = (idx[:, 0] * nx + idx[:, 1]) * N_DIRECTIONS + idx[:, 2]
    order = np.argsort(group, kind="stable")
    uniq, first = np.unique(group[order], return_index=True)
    ends = [*first[1:], len(order)]
    for g, lo, hi in zip(uniq, first, ends, strict=True):
        sel = order[lo:hi]
        cand = q[sel][ok[sel]]  # (c, 6)
        if len(cand) == 0:
            continue
        cell, k = divmod(int(g), N_DIRECTIONS)
        iy, ix = divmod(cell, nx)
        x, y = float(pts[iy, ix, 0]), float(pts[iy, ix, 1])
        start = start_configuration((x, y))
        cand = arm.wrap_to_nearest(cand, start)
        dist = np.linalg.norm(cand - start, axis=1)
        world.set_base(x, y, base_z)
        kept: list[FloatArray] = []
        for c in cand[np.argsort(dist, kind="stable")]:
            distinct = all(np.max(np.abs(c - other)) > _DISTINCT_GOAL_RAD for other in kept)
            if distinct and world.is_valid(c):
                kept.append(c)
                if len(kept) == config.max_goals:
                    break
        if kept:
            goals[iy, ix, k, : len(kept)] = np.asarray(kept)
    return goals


def _goals_key(target: Target, base_z: float, grid: Grid, config: PlannerConfig) -> str:
    return _digest(
        {
            "kind": "goals",
            "labeller": LABELLER_VERSION,
            "arm": arm.arm_model_hash(),
            "target": target.model_dump(),
            "base_z": base_z,
            "grid": grid.model_dump(),
            "config": config.to_dict(),
        }
    )[:24]


def goals_path(target: Target, base_z: float, grid: Grid, config: PlannerConfig) -> Path:
    """The capability cache file for these inputs, computed and stored if missing."""
    path = cache_dir() / f"goals-{_goals_key(target, base_z, grid, config)}.npy"
    if not path.exists():
        goals = compute_goals(target, base_z, grid, config)
        import io

        buf = io.BytesIO()
        np.save(buf, goals, allow_pickle=False)
        atomic_write_bytes(path, buf.getvalue())
    return path


@lru_cache(maxsize=8)
def _load_goals(path: str) -> FloatArray:
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise PlanningError(f"capability cache {path} is unreadable ({exc}); delete it") from exc
    return np.asarray(arr, dtype=np.float64)


# --------------------------------------------------------------------------- planning
@dataclass
class PlanStats:
    """Counters of one labelling run (summed over processes)."""

    cells: int = 0
    cells_planned: int = 0
    goal_checks: int = 0
    direct_successes: int = 0
    rrt_problems: int = 0
    rrt_successes: int = 0
    rrt_dense_rejects: int = 0
    validity_checks: int = 0

    def add(self, other: PlanStats) -> None:
        for f in dataclasses.fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))


def _segment_points(a: FloatArray, b: FloatArray, step: float) -> FloatArray:
    n = max(1, math.ceil(float(np.linalg.norm(b - a)) / step))
    t = np.arange(1, n + 1, dtype=np.float64) / n
    return a[None, :] + t[:, None] * (b - a)[None, :]


def _bisection_order(n: int) -> list[int]:
    """Indices 0..n-1 in van der Corput order: finds a collision early on average."""
    order: list[int] = []
    seen: set[int] = set()
    denom = 1
    while len(order) < n:
        denom *= 2
        for num in range(1, denom, 2):
            i = min(n - 1, int(num * n / denom))
            if i not in seen:
                seen.add(i)
                order.append(i)
    for i in range(n):
        if i not in seen:
            order.append(i)
    return order


class _CellPlanner:
    """Plans the 17 directions of one cell in the process's collision world."""

    def __init__(
        self,
        valid: Callable[[FloatArray], bool],
        config: PlannerConfig,
        stats: PlanStats,
        *,
        direct_first: bool = True,
    ):
        self.valid = valid
        self.config = config
        self.stats = stats
        #: try the straight segment to each goal before planning (False: the naive
        #: labeller of bench/label.py, which plans every problem)
        self.direct_first = direct_first

    def _check(self, q: FloatArray) -> bool:
        self.stats.validity_checks += 1
        return self.valid(q)

    def segment_valid(self, a: FloatArray, b: FloatArray, step: float) -> bool:
        pts = _segment_points(a, b, step)
        return all(self._check(pts[i]) for i in _bisection_order(len(pts)))

    def path_valid_dense(self, path: list[FloatArray]) -> bool:
        step = self.config.dense_step_rad
        if not self._check(path[0]):
            return False
        return all(self.segment_valid(a, b, step) for a, b in zip(path[:-1], path[1:], strict=True))

    def plan_path(self, start: FloatArray, goals: FloatArray, seed: int) -> list[FloatArray] | None:
        """A collision-free path from start to one of ``goals``, re-validated at the dense
        step, or None. Tries the straight segment to each goal before RRT-Connect."""
        cfg = self.config
        for g in goals if self.direct_first else ():
            if self.segment_valid(start, g, cfg.motion_step_rad) and self.path_valid_dense(
                [start, g]
            ):
                self.stats.direct_successes += 1
                return [start, g]
        self.stats.rrt_problems += 1
        path = _rrt_connect(self._check, start, goals, cfg, seed)
        if path is None:
            return None
        if self.path_valid_dense(path):
            self.stats.rrt_successes += 1
            return path
        self.stats.rrt_dense_rejects += 1
        return None


@lru_cache(maxsize=1)
def _quiet_ompl() -> None:
    # OMPL logs every solve at INFO, and an ERROR line whenever the seed is set again
    # (which does reproduce the problem's result, as tests/test_exact.py checks).
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)


def _rrt_connect(
    valid: Callable[[FloatArray], bool],
    start: FloatArray,
    goals: FloatArray,
    config: PlannerConfig,
    seed: int,
) -> list[FloatArray] | None:
    """OMPL RRT-Connect in joint space; the path when the status is EXACT_SOLUTION."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    _quiet_ompl()
    lo, hi = planning_bounds(start)
    space = ob.RealVectorStateSpace(6)
    bounds = ob.RealVectorBounds(6)
    for j in range(6):
        bounds.setLow(j, float(lo[j]))
        bounds.setHigh(j, float(hi[j]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    buf = np.empty(6, dtype=np.float64)

    def checker(state: Any) -> bool:
        for j in range(6):
            buf[j] = state[j]
        return valid(buf)

    si.setStateValidityChecker(checker)
    si.setStateValidityCheckingResolution(config.motion_step_rad / space.getMaximumExtent())
    si.setup()
    pdef = ob.ProblemDefinition(si)
    s = space.allocState()
    for j in range(6):
        s[j] = float(start[j])
    pdef.addStartState(s)
    goal = ob.GoalStates(si)
    for g in goals:
        gs = space.allocState()
        for j in range(6):
            gs[j] = float(min(max(g[j], lo[j]), hi[j]))
        goal.addState(gs)
    pdef.setGoal(goal)
    ou.RNG.setSeed(seed)
    planner = og.RRTConnect(si)
    planner.setRange(config.range_rad)
    planner.setProblemDefinition(pdef)
    planner.setup()
    count = [0]

    def done() -> bool:
        count[0] += 1
        return count[0] > config.max_iterations

    status = planner.solve(ob.PlannerTerminationCondition(done))
    if status.getStatus() != ob.PlannerStatus.EXACT_SOLUTION or not pdef.hasExactSolution():
        return None
    sol = pdef.getSolutionPath()
    return [
        np.array([sol.getState(k)[j] for j in range(6)], dtype=np.float64)
        for k in range(sol.getStateCount())
    ]


def problem_seed(config: PlannerConfig, cell_index: int, direction: int) -> int:
    """Seed of one planning problem: a function of the inputs only, never of the worker."""
    h = hashlib.blake2b(f"{config.seed}:{cell_index}:{direction}".encode(), digest_size=4).digest()
    return int.from_bytes(h, "little") % (2**31 - 2) + 1


@dataclass
class CellLabels:
    """CDGT and direction masks for a subset of a grid's cells."""

    cells: list[tuple[int, int]]  # (row iy, column ix)
    cdgt: list[int]
    mask: list[int]
    stats: PlanStats = field(default_factory=PlanStats)


def label_cells(
    scene: Scene,
    cells: Iterable[tuple[int, int]],
    *,
    config: PlannerConfig,
    goals: FloatArray,
    bound_mask: IntArray | None,
    direct_first: bool = True,
) -> CellLabels:
    """Label cells of ``scene.grid`` in this process. ``bound_mask`` (ny, nx) limits the
    directions tried per cell (the empty scene's mask), or None to try all 17."""
    from ers.world import get_world

    world = get_world()
    world.set_scene(scene)
    pts = scene.grid.points()
    stats = PlanStats()
    planner = _CellPlanner(world.is_valid, config, stats, direct_first=direct_first)
    out = CellLabels(cells=[], cdgt=[], mask=[], stats=stats)
    cell_list = list(cells)
    infeasible = base_infeasible(
        scene, np.asarray([pts[i, j] for i, j in cell_list]).reshape(-1, 2)
    )
    masked = table_masked(scene, np.asarray([pts[i, j] for i, j in cell_list]).reshape(-1, 2))
    for n, (iy, ix) in enumerate(cell_list):
        stats.cells += 1
        allowed = FULL_MASK if bound_mask is None else int(bound_mask[iy, ix])
        m = 0
        if not (infeasible[n] or masked[n]) and allowed:
            paths = _plan_cell(world, planner, scene, goals, iy, ix, allowed, config)
            m = sum(1 << k for k in paths)
        out.cells.append((iy, ix))
        out.mask.append(m)
        out.cdgt.append(m.bit_count())
    return out


def _plan_cell(
    world: Any,
    planner: _CellPlanner,
    scene: Scene,
    goals: FloatArray,
    iy: int,
    ix: int,
    allowed: int,
    config: PlannerConfig,
) -> dict[int, list[FloatArray]]:
    """The counted path of every working direction of one cell (direction -> path)."""
    pts = scene.grid.points()
    cell_goals = goals[iy, ix]
    has_goal = ~np.isnan(cell_goals[:, 0, 0])
    found: dict[int, list[FloatArray]] = {}
    if not has_goal.any():
        return found
    x, y = float(pts[iy, ix, 0]), float(pts[iy, ix, 1])
    world.set_base(x, y, scene.base_z)
    start = start_configuration((x, y))
    if not planner._check(start):
        return found
    planner.stats.cells_planned += 1
    for k in range(N_DIRECTIONS):
        if not (allowed >> k & 1) or not has_goal[k]:
            continue
        cand = cell_goals[k][~np.isnan(cell_goals[k, :, 0])]
        planner.stats.goal_checks += len(cand)
        ok_goals = [g for g in cand if planner._check(g)]
        if not ok_goals:
            continue
        seed = problem_seed(config, iy * scene.grid.nx + ix, k)
        path = planner.plan_path(start, np.asarray(ok_goals), seed)
        if path is not None:
            found[k] = path
    return found


def cell_paths(
    scene: Scene, iy: int, ix: int, *, config: PlannerConfig | None = None
) -> dict[int, list[FloatArray]]:
    """Counted paths of one cell, all 17 directions tried (for inspection and tests).

    Each path is a list of joint configurations (rad) from the start configuration to a
    goal; the arm base is at the cell, yaw 0. Infeasible and table cells give {}.
    """
    from ers.world import get_world

    config = config or PlannerConfig()
    goals = _load_goals(str(goals_path(scene.target, scene.base_z, scene.grid, config)))
    pt = scene.grid.points()[iy, ix][None, :]
    if base_infeasible(scene, pt)[0] or table_masked(scene, pt)[0]:
        return {}
    world = get_world()
    world.set_scene(scene)
    planner = _CellPlanner(world.is_valid, config, PlanStats())
    return _plan_cell(world, planner, scene, goals, iy, ix, FULL_MASK, config)


# --------------------------------------------------------------------------- processes
def _chunk_worker(
    args: tuple[str, str, str | None, dict[str, Any], list[tuple[int, int]]],
) -> CellLabels:
    scene_json, goals_file, bound_file, config_dict, cells = args
    scene = Scene.model_validate_json(scene_json)
    config = PlannerConfig(**config_dict)
    goals = _load_goals(goals_file)
    bound = None if bound_file is None else _load_bound(bound_file)
    return label_cells(scene, cells, config=config, goals=goals, bound_mask=bound)


@lru_cache(maxsize=8)
def _load_bound(path: str) -> IntArray:
    return np.asarray(np.load(path, allow_pickle=False), dtype=np.int64)


def default_processes() -> int:
    return max(1, os.cpu_count() or 1)


def _extend(total: CellLabels, part: CellLabels) -> None:
    total.cells.extend(part.cells)
    total.cdgt.extend(part.cdgt)
    total.mask.extend(part.mask)
    total.stats.add(part.stats)


# --------------------------------------------------------------------------- public API
#: progress(stage, cells_done, cells_total); stage is "empty scene" or "scene".
ProgressFn = Callable[[str, int, int], None]


@dataclass
class PartialLabel:
    """CDGT and masks of some rows of a scene's grid; see :func:`merge_partials`."""

    rows: list[int]
    cdgt: list[list[int]]  # len(rows) x nx
    mask: list[list[int]]
    stats: dict[str, int]
    seconds: float

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> PartialLabel:
        return cls(
            rows=[int(r) for r in data["rows"]],
            cdgt=[[int(v) for v in row] for row in data["cdgt"]],
            mask=[[int(v) for v in row] for row in data["mask"]],
            stats={str(k): int(v) for k, v in data.get("stats", {}).items()},
            seconds=float(data.get("seconds", 0.0)),
        )


@dataclass
class LabelResult:
    """The exact label of a scene: ny rows of nx values, x/y are cell centres (m)."""

    scene: Scene
    x: list[float]
    y: list[float]
    ers: list[list[float]]
    cdgt: list[list[int]]
    mask: list[list[int]]
    normaliser: int
    provenance: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        from ers.directions import direction_label

        return {
            "scene": self.scene.to_json_dict(),
            "x": self.x,
            "y": self.y,
            "ers": self.ers,
            "cdgt": self.cdgt,
            "mask": self.mask,
            "normaliser": self.normaliser,
            "directions": [
                {"bit": k, "name": direction_label(k), "vector": APPROACH_DIRECTIONS[k].tolist()}
                for k in range(N_DIRECTIONS)
            ],
            "provenance": self.provenance,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> LabelResult:
        try:
            scene = Scene.model_validate(data["scene"])
            return cls(
                scene=scene,
                x=[float(v) for v in data["x"]],
                y=[float(v) for v in data["y"]],
                ers=[[float(v) for v in row] for row in data["ers"]],
                cdgt=[[int(v) for v in row] for row in data["cdgt"]],
                mask=[[int(v) for v in row] for row in data["mask"]],
                normaliser=int(data["normaliser"]),
                provenance=dict(data.get("provenance", {})),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise SceneError(f"not a label document: {exc}") from exc

    def best_cell(self) -> tuple[int, int] | None:
        """(row, column) of the highest ERS (first in row-major order), None if all 0."""
        arr = np.asarray(self.ers)
        if arr.size == 0 or float(arr.max()) <= 0.0:
            return None
        iy, ix = np.unravel_index(int(np.argmax(arr)), arr.shape)
        return int(iy), int(ix)


def code_version() -> str:
    try:
        from importlib.metadata import version

        pkg = version("ers-placement")
    except Exception:  # noqa: BLE001 - metadata missing when run from a bare checkout
        pkg = "unknown"
    return f"ers-placement {pkg}, labeller {LABELLER_VERSION}"


def empty_scene(scene: Scene) -> Scene:
    """The same target, base height and grid with no obstacles and no table."""
    return Scene(
        target=scene.target, obstacles=[], table=None, base_z=scene.base_z, grid=scene.grid
    )


class ExactLabeller:
    """Labels scenes exactly, over ``processes`` local processes (a spawn pool, made lazily).

    Use as a context manager so that the pool is shut down::

        with ExactLabeller(processes=2) as lab:
            result = lab.label(scene)
    """

    def __init__(
        self,
        config: PlannerConfig | None = None,
        *,
        processes: int | None = None,
        progress: ProgressFn | None = None,
        cells_per_task: int = 4,
    ) -> None:
        self.config = config or PlannerConfig()
        self.processes = default_processes() if processes is None else int(processes)
        if not 1 <= self.processes <= 256:
            raise PlanningError(f"processes must be 1..256, got {self.processes}")
        self.progress = progress
        self.cells_per_task = cells_per_task
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> ExactLabeller:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    # ------------------------------------------------------------------ internals
    def _map(
        self, tasks: list[tuple[str, str, str | None, dict[str, Any], list[tuple[int, int]]]]
    ) -> Iterable[CellLabels]:
        if self.processes <= 1 or len(tasks) <= 1:
            return map(_chunk_worker, tasks)
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                max_workers=self.processes, mp_context=mp.get_context("spawn")
            )
        return self._pool.map(_chunk_worker, tasks)

    def _label(
        self,
        scene: Scene,
        cells: list[tuple[int, int]],
        goals_file: Path,
        bound_file: Path | None,
        stage: str,
    ) -> CellLabels:
        scene_json = scene.model_dump_json()
        bound = None if bound_file is None else str(bound_file)
        step = self.cells_per_task
        tasks = [
            (scene_json, str(goals_file), bound, self.config.to_dict(), cells[i : i + step])
            for i in range(0, len(cells), step)
        ]
        total = CellLabels(cells=[], cdgt=[], mask=[])
        if self.progress:
            self.progress(stage, 0, len(cells))
        for part in self._map(tasks):
            _extend(total, part)
            if self.progress:
                self.progress(stage, len(total.cells), len(cells))
        return total

    # ------------------------------------------------------------------ public
    def free_label(
        self, target: Target, base_z: float, grid: Grid
    ) -> tuple[IntArray, IntArray, Path]:
        """CDGT and mask (ny, nx) of the empty scene, cached on disk; and the mask's file."""
        key = _goals_key(target, base_z, grid, self.config)
        mask_file = cache_dir() / f"free-mask-{key}.npy"
        gfile = goals_path(target, base_z, grid, self.config)
        if not mask_file.exists():
            scene = Scene(target=target, obstacles=[], table=None, base_z=base_z, grid=grid)
            cells = [(iy, ix) for iy in range(grid.ny) for ix in range(grid.nx)]
            res = self._label(scene, cells, gfile, None, "empty scene")
            mask = np.zeros((grid.ny, grid.nx), dtype=np.int64)
            for (iy, ix), m in zip(res.cells, res.mask, strict=True):
                mask[iy, ix] = m
            import io

            buf = io.BytesIO()
            np.save(buf, mask, allow_pickle=False)
            atomic_write_bytes(mask_file, buf.getvalue())
        mask = _load_bound(str(mask_file))
        cdgt = np.vectorize(lambda v: int(v).bit_count(), otypes=[np.int64])(mask)
        return cdgt, mask, mask_file

    def normaliser(self, target: Target, base_z: float) -> int:
        """max CDGT of the empty scene over the default grid (DESIGN section 2)."""
        cdgt, _, _ = self.free_label(target, base_z, Grid())
        return int(cdgt.max())

    def label_rows(self, scene: Scene, rows: Sequence[int]) -> PartialLabel:
        """Label the given rows of ``scene.grid`` (any subset, any order)."""
        t0 = time.perf_counter()
        grid = scene.grid
        rows = sorted(set(int(r) for r in rows))
        if any(not 0 <= r < grid.ny for r in rows):
            raise SceneError(f"rows must be within 0..{grid.ny - 1}, got {rows}")
        _, _, bound_file = self.free_label(scene.target, scene.base_z, grid)
        gfile = goals_path(scene.target, scene.base_z, grid, self.config)
        cells = [(iy, ix) for iy in rows for ix in range(grid.nx)]
        res = self._label(scene, cells, gfile, bound_file, "scene")
        cdgt = np.zeros((grid.ny, grid.nx), dtype=np.int64)
        mask = np.zeros((grid.ny, grid.nx), dtype=np.int64)
        for (iy, ix), c, m in zip(res.cells, res.cdgt, res.mask, strict=True):
            cdgt[iy, ix] = c
            mask[iy, ix] = m
        return PartialLabel(
            rows=rows,
            cdgt=[cdgt[r].tolist() for r in rows],
            mask=[mask[r].tolist() for r in rows],
            stats=dataclasses.asdict(res.stats),
            seconds=time.perf_counter() - t0,
        )

    def merge(self, scene: Scene, parts: Sequence[PartialLabel]) -> LabelResult:
        return merge_partials(
            scene, parts, config=self.config, normaliser=self.normaliser(scene.target, scene.base_z)
        )

    def label(self, scene: Scene) -> LabelResult:
        """The whole grid of ``scene``."""
        t0 = time.perf_counter()
        norm = self.normaliser(scene.target, scene.base_z)
        part = self.label_rows(scene, range(scene.grid.ny))
        res = merge_partials(scene, [part], config=self.config, normaliser=norm)
        res.provenance["seconds"] = round(time.perf_counter() - t0, 3)
        res.provenance["processes"] = self.processes
        return res


def merge_partials(
    scene: Scene, parts: Sequence[PartialLabel], *, config: PlannerConfig, normaliser: int
) -> LabelResult:
    """Join row subsets into one label; every row exactly once."""
    grid = scene.grid
    cdgt = np.full((grid.ny, grid.nx), -1, dtype=np.int64)
    mask = np.zeros((grid.ny, grid.nx), dtype=np.int64)
    stats = PlanStats()
    seconds = 0.0
    for part in parts:
        for r, crow, mrow in zip(part.rows, part.cdgt, part.mask, strict=True):
            if not 0 <= r < grid.ny or len(crow) != grid.nx or len(mrow) != grid.nx:
                raise PlanningError(
                    f"partial label row {r} does not fit a {grid.ny}x{grid.nx} grid"
                )
            if cdgt[r, 0] >= 0:
                raise PlanningError(f"row {r} appears in more than one partial label")
            cdgt[r] = crow
            mask[r] = mrow
        stats.add(
            PlanStats(
                **{k: v for k, v in part.stats.items() if k in PlanStats.__dataclass_fields__}
            )
        )
        seconds += part.seconds
    missing = [r for r in range(grid.ny) if cdgt[r, 0] < 0]
    if missing:
        raise PlanningError(f"rows {missing} are missing from the partial labels")
    if normaliser > 0:
        ers = np.minimum(cdgt / float(normaliser), 1.0)
    else:
        ers = np.zeros_like(cdgt, dtype=np.float64)
    provenance = {
        "code_version": code_version(),
        "labeller_version": LABELLER_VERSION,
        "arm_model_hash": arm.arm_model_hash(),
        "budget": config.to_dict(),
        "seed": config.seed,
        "scene_digest": scene.digest(),
        "planning_seconds": round(seconds, 3),
        "stats": dataclasses.asdict(stats),
    }
    return LabelResult(
        scene=scene,
        x=[float(v) for v in grid.xs()],
        y=[float(v) for v in grid.ys()],
        ers=ers.tolist(),
        cdgt=cdgt.tolist(),
        mask=mask.tolist(),
        normaliser=int(normaliser),
        provenance=provenance,
    )
