"""Planning one cell: goal checks, straight segments, OMPL RRT-Connect, path repair.

The planner takes a validity function and never touches the simulator itself, so the
same code plans in the scene, in the empty scene (the bound) and in the oracle.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import numpy.typing as npt

from ers.exact.capability import planning_bounds
from ers.exact.config import PlannerConfig

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
JointPath = list[FloatArray]


#: States of a segment given to the cover at once, in bisection order: one compiled call
#: for many states, without covering the whole of a segment that fails early.
COVER_BLOCK = 32


@dataclass
class PlanStats:
    """Counters of one labelling run (summed over processes)."""

    cells: int = 0
    cells_planned: int = 0
    goal_checks: int = 0
    goals_hand_rejected: int = 0
    direct_successes: int = 0
    rrt_problems: int = 0
    rrt_successes: int = 0
    rrt_dense_rejects: int = 0
    path_repairs: int = 0
    path_repair_successes: int = 0
    goal_repairs: int = 0
    goal_repair_successes: int = 0
    scene_searches: int = 0
    scene_search_successes: int = 0
    scene_goals: int = 0
    #: directions searched again near the grasp tolerance's edge in the scene (tier 4)
    scene_edge_searches: int = 0
    scene_edge_successes: int = 0
    #: cells that every tier left at 0, searched again (see ``cell.plan_cell``)
    cell_rescues: int = 0
    cell_rescue_successes: int = 0
    validity_checks: int = 0
    #: states of ``validity_checks`` that the arm's cover certified without the simulator
    cover_certified: int = 0

    def add(self, other: PlanStats) -> None:
        for f in dataclasses.fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))


def segment_points(a: FloatArray, b: FloatArray, step: float) -> FloatArray:
    """Points along a to b (b included, a not), at most ``step`` apart (rad)."""
    n = max(1, math.ceil(float(np.linalg.norm(b - a)) / step))
    t = np.arange(1, n + 1, dtype=np.float64) / n
    return a[None, :] + t[:, None] * (b - a)[None, :]


@lru_cache(maxsize=8192)  # one entry per segment length (in steps) met; a miss is costly
def _bisection_order(n: int) -> tuple[int, ...]:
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
    return tuple(order)


def problem_seed(config: PlannerConfig, cell: str, direction: int, tag: str = "") -> int:
    """Seed of one planning problem: a function of the inputs only, never of the worker."""
    text = f"{config.seed}:{cell}:{direction}" + (f":{tag}" if tag else "")
    h = hashlib.blake2b(text.encode(), digest_size=4).digest()
    return int.from_bytes(h, "little") % (2**31 - 2) + 1


class CellPlanner:
    """Plans paths with one validity function (the process's collision world)."""

    def __init__(
        self,
        valid: Callable[[FloatArray], bool],
        config: PlannerConfig,
        stats: PlanStats,
        *,
        direct_first: bool = True,
        cover: Callable[[FloatArray], BoolArray] | None = None,
    ):
        self.valid = valid
        self.config = config
        self.stats = stats
        #: the sound pre-check (``CollisionWorld.cover_free``): states it certifies are
        #: valid for ``valid`` too, so the answers are the same, with fewer simulator calls
        self.cover = cover
        #: try the straight segment to each goal before planning (False: the naive
        #: labeller of bench.performance.label, which plans every problem)
        self.direct_first = direct_first

    def check(self, q: FloatArray) -> bool:
        self.stats.validity_checks += 1
        if self.cover is not None and self.cover(q)[0]:
            self.stats.cover_certified += 1
            return True
        return self.valid(q)

    def segment_valid(self, a: FloatArray, b: FloatArray, step: float) -> bool:
        """The states from a (excluded) to b at ``step``, in bisection order."""
        pts = segment_points(a, b, step)
        order = _bisection_order(len(pts))
        if self.cover is None:
            return all(self.check(pts[i]) for i in order)
        stats = self.stats
        idx = np.asarray(order)
        for lo in range(0, len(idx), COVER_BLOCK):
            block = idx[lo : lo + COVER_BLOCK]
            free = self.cover(pts[block])
            for j in np.flatnonzero(~free):
                if not self.valid(pts[block[j]]):
                    # the states up to this one were checked, as without the cover
                    stats.validity_checks += int(j) + 1
                    stats.cover_certified += int(free[: j + 1].sum())
                    return False
            stats.validity_checks += len(block)
            stats.cover_certified += int(free.sum())
        return True

    def segment_valid_dense(self, a: FloatArray, b: FloatArray) -> bool:
        """The dense re-check of one segment: every state at ``dense_step_rad``."""
        return self.segment_valid(a, b, self.config.dense_step_rad)

    def first_invalid_segment(self, path: JointPath) -> tuple[int, FloatArray] | None:
        """(index i of the first segment path[i] -> path[i+1] that fails the dense check,
        the last valid dense state on it) or None when the whole path is valid."""
        for i, (a, b) in enumerate(zip(path[:-1], path[1:], strict=True)):
            if not self.segment_valid_dense(a, b):
                # walk forward from a to the last valid state before the first collision
                last = a
                for q in segment_points(a, b, self.config.dense_step_rad):
                    if not self.check(q):
                        break
                    last = q
                return i, last
        return None

    def valid_goals(self, goals: FloatArray) -> FloatArray:
        self.stats.goal_checks += len(goals)
        ok = [g for g in goals if self.check(g)]
        return np.asarray(ok) if ok else np.zeros((0, 6))

    def plan_path(
        self,
        start: FloatArray,
        goals: FloatArray,
        seed: int,
        *,
        iterations: int | None = None,
        direct: bool | None = None,
    ) -> JointPath | None:
        """A collision-free path from start to one of ``goals`` (all valid), re-validated
        at the dense step, or None. Tries the straight segment to each goal first, then
        RRT-Connect; a path failing the dense check is repaired by re-planning from its
        last valid state (at most ``config.path_repairs`` times)."""
        cfg = self.config
        if len(goals) == 0:
            return None
        if self.direct_first if direct is None else direct:
            for g in goals:
                # the straight segment is checked once, densely, in bisection order (a
                # blocked one fails after a few checks)
                if self.segment_valid_dense(start, g):
                    self.stats.direct_successes += 1
                    return [start, g]
        iters = cfg.max_iterations if iterations is None else iterations
        self.stats.rrt_problems += 1
        path = rrt_connect(self.check, start, goals, cfg, seed, max_iterations=iters)
        if path is None:
            return None
        for attempt in range(cfg.path_repairs + 1):
            bad = self.first_invalid_segment(path)
            if bad is None:
                self.stats.rrt_successes += 1
                if attempt:
                    self.stats.path_repair_successes += 1
                return path
            if attempt == cfg.path_repairs:
                break
            self.stats.path_repairs += 1
            i, last = bad
            # re-plan from the last valid state, checking motions at the dense step
            sub = rrt_connect(
                self.check,
                last,
                goals,
                cfg,
                (seed + 7_368_787 * (attempt + 1)) % (2**31 - 2) + 1,
                max_iterations=iters,
                motion_step_rad=cfg.dense_step_rad,
                bounds_from=start,
            )
            if sub is not None:
                path = [*path[: i + 1], last, *sub[1:]]
        self.stats.rrt_dense_rejects += 1
        return None


@lru_cache(maxsize=1)
def _quiet_ompl() -> None:
    # OMPL logs every solve at INFO, and an ERROR line whenever the seed is set again
    # (which does reproduce the problem's result, as tests/test_exact.py checks).
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)


def rrt_connect(
    valid: Callable[[FloatArray], bool],
    start: FloatArray,
    goals: FloatArray,
    config: PlannerConfig,
    seed: int,
    *,
    max_iterations: int | None = None,
    motion_step_rad: float | None = None,
    bounds_from: FloatArray | None = None,
    planner: str = "rrtconnect",
) -> JointPath | None:
    """OMPL RRT-Connect (or ``planner="bitstar"`` / ``"prm"`` for the oracle) in joint
    space; the path when the status is EXACT_SOLUTION, else None.

    The budget is an iteration count (termination-condition evaluations), never seconds.
    ``bounds_from`` is the configuration the joint bounds are centred on (default start).
    """
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    _quiet_ompl()
    lo, hi = planning_bounds(start if bounds_from is None else bounds_from)
    step = config.motion_step_rad if motion_step_rad is None else motion_step_rad
    iters = config.max_iterations if max_iterations is None else max_iterations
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
    si.setStateValidityCheckingResolution(step / space.getMaximumExtent())
    si.setup()
    pdef = ob.ProblemDefinition(si)
    s = space.allocState()
    for j in range(6):
        s[j] = float(min(max(start[j], lo[j]), hi[j]))
    pdef.addStartState(s)
    goal = ob.GoalStates(si)
    for g in goals:
        gs = space.allocState()
        for j in range(6):
            gs[j] = float(min(max(g[j], lo[j]), hi[j]))
        goal.addState(gs)
    pdef.setGoal(goal)
    ou.RNG.setSeed(seed)
    if planner == "rrtconnect":
        plan: Any = og.RRTConnect(si)
        plan.setRange(config.range_rad)
    elif planner == "bitstar":
        plan = og.BITstar(si)
    elif planner == "prm":
        plan = og.PRM(si)
    else:
        raise ValueError(f"unknown planner {planner!r}")
    plan.setProblemDefinition(pdef)
    plan.setup()
    count = [0]

    def done() -> bool:
        count[0] += 1
        return count[0] > iters

    status = plan.solve(ob.PlannerTerminationCondition(done))
    if status.getStatus() != ob.PlannerStatus.EXACT_SOLUTION or not pdef.hasExactSolution():
        return None
    sol = pdef.getSolutionPath()
    return [
        np.array([sol.getState(k)[j] for j in range(6)], dtype=np.float64)
        for k in range(sol.getStateCount())
    ]
