"""An oracle for the exact labeller: a much stronger search on the pairs it calls
unreachable (DESIGN section 3, "truth test").

For every (cell, direction) that a label says is unreachable while the labeller's own
empty-scene bound says it is reachable (or a seeded sample of them), the oracle

* searches goals afresh in the scene: ``rolls`` rolls about the approach axis (offset from
  the labeller's), ``ik_seeds`` other IK seeds, every distinct solution that is
  collision-free *in this scene* (not only in the empty one), up to ``max_goals``;
* plans with long RRT-Connect runs from several seeds (paths repaired like the labeller's),
  then with another planner (BIT*);
* re-checks every path it finds at ``check_step_rad`` (0.005 rad) before counting it.

It also re-checks the labeller's own counted paths of sampled cells at the same step
with PyBullet's pairwise distance queries (false positives). Optionally it tests the
bound itself: pairs the empty scene calls unreachable, searched the same way in the empty
scene.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ers.exact.batch import cell_paths
from ers.exact.bound import empty_scene
from ers.exact.capability import (
    grasp_positions,
    seed_set,
    select_goals,
    solve_directions,
    solve_near_edge,
    solve_tolerance_region,
    start_configuration,
    tolerance_samples,
    tolerance_score,
)
from ers.exact.cell import cell_heading
from ers.exact.config import PlannerConfig
from ers.exact.label import LabelResult
from ers.exact.labeller import ExactLabeller
from ers.exact.planning import CellPlanner, PlanStats, problem_seed, rrt_connect, segment_points
from ers.robot import arm
from ers.scene import Scene
from ers.scene.directions import APPROACH_DIRECTIONS, N_DIRECTIONS
from ers.scene.masks import base_infeasible, zero_cells

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class OracleConfig:
    """The oracle's search (every field with its unit)."""

    rolls: int = 144  # rolls about the approach axis, evenly spaced (2.5 degrees)
    ik_seeds: int = 24  # IK seeds (another random stream than the labeller's)
    max_goals: int = 96  # distinct scene-valid goals kept per pair
    distinct_rad: float = 0.05  # goals closer than this in every joint are one (rad)
    rrt_iterations: int = 5000  # per RRT-Connect run
    rrt_seeds: int = 3  # RRT-Connect runs per pair
    other_planner: str = "bitstar"  # "bitstar", "prm" or "" (none)
    other_iterations: int = 2000  # per run of the other planner
    check_step_rad: float = 0.005  # re-check step of every found path (rad)
    fp_cells: int = 8  # cells whose counted paths are re-checked (false positives)
    seed: int = 4242
    #: IK also aimed inside the tolerance's edge (``capability.solve_near_edge``): the
    #: grasp point pulled these fractions of the position tolerance towards the shoulder,
    #: the approach axis tilted ``edge_tilt`` x the rotation tolerance (() : off)
    edge_pulls: tuple[float, ...] = ()
    edge_tilt: float = 0.8
    #: IK also aimed at this many poses spread through the grasp tolerance
    #: (``capability.solve_tolerance_region``, its own sample stream), from the oracle's
    #: 8 nearest misses of each direction (within 10 tolerances, ``tolerance_score``) and
    #: HOME, VERTICAL and 2 random seeds; directions out of reach are skipped (0: off)
    edge_samples: int = 0


@dataclass
class AuditReport:
    """What the oracle found in one scene."""

    obstacles: int
    scene_digest: str
    labelled_pairs: int  # (cell, direction) pairs the label calls reachable
    candidates: int  # unreachable in the label, reachable in the bound
    checked: int  # candidates the oracle searched (all, or the sample)
    found: int  # of those, reachable for the oracle
    found_by: dict[str, int] = field(default_factory=dict)
    est_missed: float = 0.0  # found scaled to every candidate
    miss_rate: float = 0.0  # est_missed / (labelled + est_missed)
    mean_abs_d_ers: float = 0.0  # over cells with ERS > 0 in label or oracle
    max_abs_d_ers: float = 0.0
    flips: list[tuple[int, int]] = field(default_factory=list)  # cells 0 -> > 0
    fp_paths_checked: int = 0
    false_positives: int = 0
    fp_pairs: list[tuple[int, int, int]] = field(default_factory=list)
    outside_bound: int = 0  # counted paths of directions the bound (and label) lacks
    bound_checked: int = 0
    bound_found: int = 0
    bound_population: int = 0  # pairs the bound sample was drawn from
    #: every pair the oracle reached: (row, col, direction, how, the smallest distance
    #: of a scene-valid goal's grasp point from the exact one in mm)
    found_pairs: list[tuple[int, int, int, str, float]] = field(default_factory=list)
    seconds: float = 0.0

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def covered(world: Any) -> Any:
    """``world.is_valid`` behind the arm's cover (the same answers, fewer simulator calls;
    see ``ers.robot.cover``). Paths the oracle counts are still re-checked with
    ``is_valid_independent``, which never uses the cover."""

    def valid(q: FloatArray) -> bool:
        return bool(world.cover_free(q)[0]) or bool(world.is_valid(q))

    return valid


def _path_valid(valid: Any, path: Sequence[FloatArray], step: float) -> bool:
    if not valid(path[0]):
        return False
    return all(
        all(valid(p) for p in segment_points(a, b, step))
        for a, b in zip(path[:-1], path[1:], strict=True)
    )


class Oracle:
    """A strong search in one process's collision world."""

    def __init__(self, labeller_config: PlannerConfig, config: OracleConfig | None = None):
        self.lab_config = labeller_config
        self.config = config or OracleConfig()
        c = self.config
        self.plan_config = PlannerConfig(
            max_iterations=c.rrt_iterations,
            motion_step_rad=min(0.02, labeller_config.motion_step_rad),
            dense_step_rad=c.check_step_rad,
            path_repairs=5,
            seed=c.seed,
        )

    def search_pair_goals(
        self, scene: Scene, xy: tuple[float, float], dirs: Sequence[int], valid: Any
    ) -> dict[int, FloatArray]:
        """Scene-valid goals of the given directions of one cell (dense rolls, seeds)."""
        c = self.config
        base = np.array([xy[0], xy[1], scene.base_z])
        pos = grasp_positions(scene.target, self.lab_config.standoff_m) - base[None, :]
        only = np.zeros(N_DIRECTIONS, dtype=bool)
        only[list(dirs)] = True
        step = 2.0 * math.pi / c.rolls
        rolls = (np.arange(c.rolls, dtype=np.float64) + 0.25) * step
        q, ok, d, r = solve_directions(
            pos, rolls, seed_set(c.ik_seeds, c.seed), self.lab_config, only=only
        )
        for pull in c.edge_pulls:
            for tilt in (0.0, c.edge_tilt):
                qe, oke, de, re_ = solve_near_edge(
                    pos,
                    list(dirs),
                    rolls,
                    seed_set(8, c.seed + 1),
                    self.lab_config,
                    pull=pull,
                    tilt=tilt,
                )
                q, ok = np.concatenate([q, qe]), np.concatenate([ok, oke])
                d, r = np.concatenate([d, de]), np.concatenate([r, re_])
        if c.edge_samples > 0:
            q, ok, d, r = self._tolerance_region(pos, dirs, q, ok, d, r)
        start = start_configuration(xy, cell_heading(scene, xy))
        out: dict[int, FloatArray] = {}
        for k in dirs:
            sel = (d == k) & ok
            out[k] = select_goals(
                q[sel],
                r[sel],
                start,
                valid,
                c.max_goals,
                np.zeros((0, 6)),
                distinct_rad=c.distinct_rad,
            )
        return out

    def _tolerance_region(
        self,
        pos: FloatArray,
        dirs: Sequence[int],
        q: FloatArray,
        ok: npt.NDArray[np.bool_],
        d: npt.NDArray[np.int64],
        r: npt.NDArray[np.int64],
    ) -> tuple[FloatArray, npt.NDArray[np.bool_], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """The solutions with those of the tolerance region's IK appended (roll index
        ``-1 - sample``, so that they never share a roll bin with the dense rolls)."""
        c = self.config
        samples = tolerance_samples(c.edge_samples, c.seed + 3)
        qs, oks, ds, rs = [q], [ok], [d], [r]
        for k in dirs:
            mine = q[d == k]
            if len(mine) == 0:
                continue  # out of reach: solve_directions solved nothing
            score = tolerance_score(mine, pos[k], APPROACH_DIRECTIONS[k], self.lab_config)
            order = np.argsort(score, kind="stable")[:8]
            seeds = np.concatenate([mine[order[score[order] <= 10.0]], seed_set(4, c.seed + 2)])
            qe, oke, idx = solve_tolerance_region(pos[k], k, seeds, self.lab_config, samples)
            qs.append(qe)
            oks.append(oke)
            ds.append(np.full(len(qe), k, dtype=np.int64))
            rs.append(-1 - idx)
        return np.concatenate(qs), np.concatenate(oks), np.concatenate(ds), np.concatenate(rs)

    def reach(self, valid: Any, start: FloatArray, goals: FloatArray, tag: str) -> str | None:
        """How the pair was reached ("segment", "rrtconnect", the other planner) or None."""
        c = self.config
        if len(goals) == 0:
            return None
        planner = CellPlanner(valid, self.plan_config, PlanStats())
        for t in range(c.rrt_seeds):
            path = planner.plan_path(
                start, goals, problem_seed(self.plan_config, tag, 0, f"oracle{t}"), direct=t == 0
            )
            if path is not None and _path_valid(valid, path, c.check_step_rad):
                return "segment" if len(path) == 2 and t == 0 else "rrtconnect"
        if c.other_planner:
            path = rrt_connect(
                valid,
                start,
                goals,
                self.plan_config,
                problem_seed(self.plan_config, tag, 0, "other"),
                max_iterations=c.other_iterations,
                planner=c.other_planner,
            )
            if path is not None and _path_valid(valid, path, c.check_step_rad):
                return c.other_planner
        return None


def audit(
    scene: Scene,
    label: LabelResult,
    labeller: ExactLabeller,
    *,
    config: OracleConfig | None = None,
    sample: int | None = None,
    bound_sample: int = 0,
) -> AuditReport:
    """Run the oracle on ``label`` (the labeller's label of ``scene``)."""
    from ers.robot.world import get_world

    t0 = time.perf_counter()
    oracle = Oracle(labeller.config, config)
    c = oracle.config
    grid = scene.grid
    pts = grid.points()
    flat = pts.reshape(-1, 2)
    skip = zero_cells(scene, flat).reshape(grid.ny, grid.nx)
    _, bound = labeller.free_label(scene.target, scene.base_z, grid, scene)
    mask = np.asarray(label.mask, dtype=np.int64)
    cand = [
        (iy, ix, k)
        for iy in range(grid.ny)
        for ix in range(grid.nx)
        if not skip[iy, ix]
        for k in range(N_DIRECTIONS)
        if (int(bound[iy, ix]) >> k & 1) and not (int(mask[iy, ix]) >> k & 1)
    ]
    rng = np.random.default_rng(c.seed)
    chosen = cand
    if sample is not None and sample < len(cand):
        chosen = [cand[i] for i in sorted(rng.choice(len(cand), size=sample, replace=False))]
    world = get_world()
    world.set_scene(scene)
    extra = np.zeros((grid.ny, grid.nx), dtype=np.int64)
    report = AuditReport(
        obstacles=len(scene.obstacles),
        scene_digest=scene.digest(),
        labelled_pairs=int(sum(int(m).bit_count() for m in mask.ravel())),
        candidates=len(cand),
        checked=len(chosen),
        found=0,
    )
    by_cell: dict[tuple[int, int], list[int]] = {}
    for iy, ix, k in chosen:
        by_cell.setdefault((iy, ix), []).append(k)
    for (iy, ix), dirs in by_cell.items():
        xy = (float(pts[iy, ix, 0]), float(pts[iy, ix, 1]))
        heading = cell_heading(scene, xy)
        world.set_base(xy[0], xy[1], scene.base_z, heading)
        start = start_configuration(xy, heading)
        if not world.is_valid(start):
            continue
        valid = covered(world)
        goals = oracle.search_pair_goals(scene, xy, dirs, valid)
        for k in dirs:
            how = oracle.reach(valid, start, goals[k], f"{iy}:{ix}:{k}")
            if how is not None:
                report.found += 1
                report.found_by[how] = report.found_by.get(how, 0) + 1
                extra[iy, ix] |= 1 << k
                base = np.array([xy[0], xy[1], scene.base_z])
                grasp = grasp_positions(scene.target, labeller.config.standoff_m)[k] - base
                err = np.linalg.norm(arm.fk(goals[k])[:, :3, 3] - grasp, axis=1)
                report.found_pairs.append((iy, ix, k, how, round(1e3 * float(err.min()), 2)))
    scale = len(cand) / len(chosen) if chosen else 0.0
    report.est_missed = report.found * scale
    best = report.labelled_pairs + report.est_missed
    report.miss_rate = report.est_missed / best if best else 0.0
    norm = max(label.normaliser, 1)
    lab_cdgt = np.asarray(label.cdgt, dtype=np.float64)
    extra_cdgt = np.vectorize(lambda v: int(v).bit_count(), otypes=[np.float64])(extra)
    new = np.minimum((lab_cdgt + extra_cdgt) / norm, 1.0)
    old = np.minimum(lab_cdgt / norm, 1.0)
    relevant = (new > 0) | (old > 0)
    if relevant.any():
        d = np.abs(new - old)[relevant]
        report.mean_abs_d_ers = float(d.mean())
        report.max_abs_d_ers = float(d.max())
    report.flips = [
        (int(iy), int(ix)) for iy, ix in np.argwhere((lab_cdgt == 0) & (extra_cdgt > 0))
    ]
    # false positives: the labeller's counted paths of some cells, re-checked densely
    # with PyBullet's pairwise distance queries
    reached = [(iy, ix) for iy, ix in np.argwhere(lab_cdgt > 0)]
    if reached and c.fp_cells:
        pick = rng.choice(len(reached), size=min(c.fp_cells, len(reached)), replace=False)
        for i in sorted(pick):
            iy, ix = (int(v) for v in reached[i])
            paths = cell_paths(scene, iy, ix, config=labeller.config)
            world.set_scene(scene)
            cxy = (float(pts[iy, ix, 0]), float(pts[iy, ix, 1]))
            world.set_base(cxy[0], cxy[1], scene.base_z, cell_heading(scene, cxy))
            for k, path in paths.items():
                if not int(mask[iy, ix]) >> k & 1:
                    # reachable without the bound: the bound missed it (not a false positive)
                    report.outside_bound += 1
                    continue
                report.fp_paths_checked += 1
                if not _path_valid(world.is_valid_independent, path, c.check_step_rad):
                    report.false_positives += 1
                    report.fp_pairs.append((iy, ix, k))
    if bound_sample:
        report.bound_checked, report.bound_found, report.bound_population = _audit_bound(
            scene, bound, oracle, bound_sample, rng
        )
    report.seconds = round(time.perf_counter() - t0, 2)
    return report


def _audit_bound(
    scene: Scene, bound: npt.NDArray[np.int64], oracle: Oracle, n: int, rng: np.random.Generator
) -> tuple[int, int, int]:
    """Sampled pairs the empty scene calls unreachable, searched in the empty scene:
    (checked, found, the population sampled: feasible cells within 1 m of the target)."""
    from ers.robot.world import get_world

    empty = empty_scene(scene)
    grid = scene.grid
    pts = grid.points()
    flat = pts.reshape(-1, 2)
    skip = base_infeasible(empty, flat).reshape(grid.ny, grid.nx)
    cand = [
        (iy, ix, k)
        for iy in range(grid.ny)
        for ix in range(grid.nx)
        if not skip[iy, ix] and math.hypot(pts[iy, ix, 0], pts[iy, ix, 1]) < 1.0
        for k in range(N_DIRECTIONS)
        if not (int(bound[iy, ix]) >> k & 1)
    ]
    if not cand:
        return 0, 0, 0
    chosen = [cand[i] for i in sorted(rng.choice(len(cand), size=min(n, len(cand)), replace=False))]
    world = get_world()
    world.set_scene(empty)
    found = 0
    for iy, ix, k in chosen:
        xy = (float(pts[iy, ix, 0]), float(pts[iy, ix, 1]))
        heading = cell_heading(scene, xy)
        world.set_base(xy[0], xy[1], scene.base_z, heading)
        start = start_configuration(xy, heading)
        valid = covered(world)
        goals = oracle.search_pair_goals(empty, xy, [k], valid)
        if oracle.reach(valid, start, goals[k], f"bound:{iy}:{ix}:{k}") is not None:
            found += 1
    world.set_scene(scene)
    return len(chosen), found, len(cand)
