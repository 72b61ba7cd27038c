"""Capability cache: the IK goals of every (cell, direction), valid without obstacles.

Goals depend only on the arm, the target, the base height, the cell's position and the
configuration's goal fields (:data:`ers.exact.config.GOAL_FIELDS`), never on the planning
budget. They are computed **per cell** (a custom grid pays only for its own cells), in
one batch per cell (so any process computes bit-identical goals), and stored as one file
per cell under ``ERS_CACHE_DIR`` shared by every process on the machine. Each file carries
the sha256 of its arrays and of its key: a corrupt or foreign file is rebuilt, never used.

Two tiers per (cell, direction):

* **cached goals**: ``rolls`` rolls about the approach axis x ``ik_seeds`` seeds, up to
  ``max_goals`` distinct ones, first the nearest to the start of each roll (so the set
  covers the free roll), then the nearest others;
* **repair goals**: a denser search (``repair_rolls`` rolls half a step off the first
  ones, ``repair_seeds`` other seeds), up to ``max_repair_goals`` not duplicating cached
  goals, and, for a direction that neither search gave a valid goal, the **edge tier**:
  IK aimed at fixed poses spread through the grasp tolerance, seeded from the searches'
  nearest misses (:func:`solve_tolerance_region`), so that a grasp reachable only near
  the tolerance's edge is found by the bound and the scenes alike. The labeller tries
  them for a direction whose cached goals gave no path in the scene. The set is a
  function of the cell alone, never of which goals collided, so adding an obstacle can
  only remove goals (the labeller stays monotone).
"""

from __future__ import annotations

import hashlib
import io
import math
import zipfile
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import numpy.typing as npt

from ers.exact.config import GOALS_VERSION, PlannerConfig, cache_dir, digest
from ers.fileio import atomic_write_bytes
from ers.robot import arm
from ers.robot.ik import solve_ik
from ers.scene import Grid, Scene, Target
from ers.scene.directions import APPROACH_DIRECTIONS, N_DIRECTIONS

FloatArray = npt.NDArray[np.float64]

#: Two IK solutions closer than this in every joint are the same goal (rad). Below the
#: roll step of 32 rolls (0.196 rad), so neighbouring rolls stay distinct goals.
DISTINCT_GOAL_RAD = 0.1
#: Offset of the repair search's random IK seeds from the cached goals' stream.
_REPAIR_SEED_OFFSET = 7919
#: Offset of the edge tier's fixed tolerance samples from the cached goals' stream.
_EDGE_SAMPLE_OFFSET = 15_485_863


# --------------------------------------------------------------------------- geometry
def start_configuration(base_xy: Sequence[float], heading: float | None = None) -> FloatArray:
    """JACO Home with joint 1 turned so that the arm faces the target (at the origin), or,
    on a wheelchair, along the chair's ``heading`` (rad): the arm's base frame is fixed to
    the chair, so Home is Home in the chair's frame (``face_target`` gives the same).

    Joint 1 turns about -z of the base, so turning the arm by +psi (counter-clockwise)
    is q1 - psi.
    """
    psi = math.atan2(-float(base_xy[1]), -float(base_xy[0])) if heading is None else float(heading)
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


def grasp_positions(target: Target, standoff_m: float) -> FloatArray:
    """End-effector origin of each direction's grasp pose, world frame (17, 3), m."""
    grasp = np.array([0.0, 0.0, target.height / 2.0])
    out: FloatArray = grasp[None, :] - standoff_m * APPROACH_DIRECTIONS
    return out


def seed_set(n: int, rng_seed: int) -> FloatArray:
    rng = np.random.default_rng(rng_seed)
    seeds = [np.asarray(arm.HOME, dtype=np.float64), np.asarray(arm.VERTICAL, dtype=np.float64)]
    if n > 2:
        seeds.extend(arm.random_seeds(n - 2, rng))
    return np.asarray(seeds[:n], dtype=np.float64)


# --------------------------------------------------------------------------- one cell
@dataclass(frozen=True)
class CellGoals:
    """Goals of one cell: ``goals`` (17, max_goals, 6) and ``repair`` (17, max_repair, 6),
    rad, NaN-padded, each row sorted by joint-space distance to the start."""

    goals: FloatArray
    repair: FloatArray
    #: roll bin of every goal (:func:`ers.robot.hand.goal_roll_bins`; -1 for padding and
    #: imprecise goals), (17, max_goals) and (17, max_repair); computed on load, not stored
    goal_bins: npt.NDArray[np.int64] | None = None
    repair_bins: npt.NDArray[np.int64] | None = None

    def cached(self, k: int) -> FloatArray:
        g = self.goals[k]
        return np.asarray(g[~np.isnan(g[:, 0])], dtype=np.float64)

    def repairs(self, k: int) -> FloatArray:
        g = self.repair[k]
        return np.asarray(g[~np.isnan(g[:, 0])], dtype=np.float64)

    def cached_bins(self, k: int) -> npt.NDArray[np.int64]:
        assert self.goal_bins is not None
        return np.asarray(self.goal_bins[k][~np.isnan(self.goals[k, :, 0])])

    def repair_bins_of(self, k: int) -> npt.NDArray[np.int64]:
        assert self.repair_bins is not None
        return np.asarray(self.repair_bins[k][~np.isnan(self.repair[k, :, 0])])

    def with_bins(
        self, target: Target, base_z: float, xy: tuple[float, float], standoff_m: float
    ) -> CellGoals:
        """This cell's goals with the roll bin of every goal (for the hand table)."""
        from ers.robot.hand import goal_roll_bins

        base = np.array([xy[0], xy[1], base_z])
        pos = grasp_positions(target, standoff_m) - base[None, :]
        bins = []
        for arr in (self.goals, self.repair):
            out = np.full(arr.shape[:2], -1, dtype=np.int64)
            for k in range(N_DIRECTIONS):
                ok = ~np.isnan(arr[k, :, 0])
                out[k, ok] = goal_roll_bins(arr[k, ok], k, pos[k])
            bins.append(out)
        return CellGoals(self.goals, self.repair, bins[0], bins[1])

    def has_any(self, k: int) -> bool:
        return bool(~np.isnan(self.goals[k, 0, 0]) or ~np.isnan(self.repair[k, 0, 0]))


def within_tolerance(
    q: FloatArray, position: FloatArray, axis: FloatArray, config: PlannerConfig
) -> npt.NDArray[np.bool_]:
    """Whether each configuration ``q (..., 6)`` is in its joint limits and its grasp pose
    within the tolerance of ``position`` (m, base frame) and approach ``axis`` (unit;
    both broadcast against ``q[..., 0]``); roll is free."""
    pose = arm.fk(q)
    perr = np.linalg.norm(pose[..., :3, 3] - position, axis=-1)
    zerr = np.arccos(np.clip(np.sum(pose[..., :3, 2] * axis, axis=-1), -1.0, 1.0))
    in_limits = np.all((q >= arm.LOWER) & (q <= arm.UPPER), axis=-1)
    ok: npt.NDArray[np.bool_] = (
        in_limits & (perr <= config.pos_tol_m) & (zerr <= config.rot_tol_rad)
    )
    return ok


def solve_directions(
    pos: FloatArray,
    rolls: FloatArray,
    seeds: FloatArray,
    config: PlannerConfig,
    only: npt.NDArray[np.bool_] | None = None,
    *,
    max_iter: int = 100,
) -> tuple[FloatArray, npt.NDArray[np.bool_], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """IK of every (reachable direction, roll) from every seed, checked by FK.

    ``pos`` (17, 3) are the grasp positions in the base frame (m); ``only`` limits the
    directions solved; ``max_iter`` caps the solver's iterations. Returns q (M, 6), ok
    (M,), the direction (M,) and roll index (M,) of each solution.
    """
    shoulder = np.array([0.0, 0.0, arm.SHOULDER_HEIGHT_M])
    reach = np.linalg.norm(pos - shoulder, axis=-1) <= arm.REACH_M + config.pos_tol_m
    if only is not None:
        reach &= only
    dirs = np.flatnonzero(reach)
    if len(dirs) == 0 or len(rolls) == 0:
        empty = np.zeros((0, 6))
        return empty, np.zeros(0, bool), np.zeros(0, np.int64), np.zeros(0, np.int64)
    rot = arm.grasp_rotation(APPROACH_DIRECTIONS[dirs][:, None, :], rolls[None, :])
    n_r = len(rolls)
    flat_rot = rot.reshape(-1, 3, 3)
    flat_pos = np.repeat(pos[dirs], n_r, axis=0)
    q, _ = solve_ik(flat_pos, flat_rot, seeds, max_iter=max_iter)  # (D*R, S, 6)
    # The solver aims at 0.1 mm; a goal counts when its pose is within the grasp
    # tolerance (DESIGN: 1 cm, 3 degrees of the approach axis; roll is free).
    ok = within_tolerance(q, flat_pos[:, None, :], flat_rot[:, None, :, 2], config)
    s = seeds.shape[0]
    direction = np.repeat(np.repeat(dirs, n_r), s)
    roll = np.repeat(np.tile(np.arange(n_r), len(dirs)), s)
    return q.reshape(-1, 6), ok.reshape(-1), direction, roll


def solve_near_edge(
    pos: FloatArray,
    dirs: Sequence[int],
    rolls: FloatArray,
    seeds: FloatArray,
    config: PlannerConfig,
    *,
    pull: float,
    tilt: float,
    max_iter: int = 150,
) -> tuple[FloatArray, npt.NDArray[np.bool_], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """IK aimed inside the grasp tolerance's edge: each grasp position ``pos[k]`` (base
    frame, m) pulled ``pull`` x ``pos_tol_m`` towards the shoulder and the approach axis
    tilted ``tilt`` x ``rot_tol_rad`` towards it, where an arm at the end of its reach or
    against a joint limit still meets the tolerance that the exact pose misses. ``ok`` is
    judged against the true grasp pose, so every goal counts under the tolerance.
    Returns q (M, 6), ok (M,), the direction (M,) and roll index (M,) of each solution."""
    shoulder = np.array([0.0, 0.0, arm.SHOULDER_HEIGHT_M])
    qs, oks, ds, rs = [], [], [], []
    for k in dirs:
        d = APPROACH_DIRECTIONS[k]
        u = shoulder - pos[k]
        u = u / max(float(np.linalg.norm(u)), 1e-12)
        target = pos[k] + pull * config.pos_tol_m * u
        side = u - float(np.dot(u, d)) * d
        axis = d - tilt * config.rot_tol_rad * side
        axis = axis / np.linalg.norm(axis)
        rot = arm.grasp_rotation(np.broadcast_to(axis, (len(rolls), 3)), rolls)
        q, _ = solve_ik(np.broadcast_to(target, (len(rolls), 3)), rot, seeds, max_iter=max_iter)
        q = q.reshape(-1, 6)
        qs.append(q)
        oks.append(within_tolerance(q, pos[k], d, config))
        ds.append(np.full(len(q), k, dtype=np.int64))
        rs.append(np.repeat(np.arange(len(rolls), dtype=np.int64), seeds.shape[0]))
    if not qs:
        empty = np.zeros((0, 6))
        return empty, np.zeros(0, bool), np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(qs), np.concatenate(oks), np.concatenate(ds), np.concatenate(rs)


@lru_cache(maxsize=16)
def tolerance_samples(
    n: int, rng_seed: int
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """``n`` fixed samples of the grasp tolerance region, the same for every cell: unit
    position offsets (n, 3) with radii (n,) uniform in the ball of radius 0.95, unit tilt
    vectors (n, 3) with angles (n,) uniform in the disc of radius 0.95 (fractions of the
    position and rotation tolerances), and rolls (n,) (rad). Drawn once per process (tier
    4 asks for them for every pair it searches) and read-only."""
    out = _draw_tolerance_samples(n, rng_seed)
    for a in out:
        a.flags.writeable = False
    return out


def _draw_tolerance_samples(
    n: int, rng_seed: int
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    rng = np.random.default_rng(rng_seed)
    off = rng.normal(size=(n, 3))
    off /= np.linalg.norm(off, axis=1)[:, None]
    radius = 0.95 * rng.random(n) ** (1.0 / 3.0)
    tilt = rng.normal(size=(n, 3))
    angle = 0.95 * np.sqrt(rng.random(n))
    rolls = rng.random(n) * 2.0 * math.pi
    return off, radius, tilt / np.linalg.norm(tilt, axis=1)[:, None], angle, rolls


def tolerance_score(
    q: FloatArray, position: FloatArray, axis: FloatArray, config: PlannerConfig
) -> FloatArray:
    """How far each grasp pose of ``q (M, 6)`` is from the grasp ``position`` (m, base
    frame) and approach ``axis``, in tolerances: position error / ``pos_tol_m`` + axis
    error / ``rot_tol_rad`` (a goal within the tolerance scores at most 2)."""
    pose = arm.fk(q)
    perr = np.linalg.norm(pose[:, :3, 3] - position, axis=-1)
    zerr = np.arccos(np.clip(pose[:, :3, 2] @ axis, -1.0, 1.0))
    out: FloatArray = perr / config.pos_tol_m + zerr / config.rot_tol_rad
    return out


def solve_tolerance_region(
    position: FloatArray,
    k: int,
    near: FloatArray,
    config: PlannerConfig,
    samples: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    *,
    max_iter: int = 100,
) -> tuple[FloatArray, npt.NDArray[np.bool_], npt.NDArray[np.int64]]:
    """The edge tier's IK of direction ``k``: every pose of ``samples``
    (:func:`tolerance_samples`) inside the tolerance of the grasp at ``position`` (m, base
    frame), solved from the configurations ``near (S, 6)``; ``ok`` is judged against the
    true grasp pose. Returns q (M, 6), ok (M,) and the sample index (M,), whose roll
    stands for the roll bin in :func:`select_goals`."""
    off, radius, tilt, angle, rolls = samples
    d = APPROACH_DIRECTIONS[k]
    side = tilt - (tilt @ d)[:, None] * d
    side /= np.maximum(np.linalg.norm(side, axis=1), 1e-12)[:, None]
    a = angle * config.rot_tol_rad
    axes = np.cos(a)[:, None] * d + np.sin(a)[:, None] * side
    rot = arm.grasp_rotation(axes, rolls)
    targets = position + off * (radius * config.pos_tol_m)[:, None]
    q, _ = solve_ik(targets, rot, near, max_iter=max_iter)
    q = q.reshape(-1, 6)
    ok = within_tolerance(q, position, d, config)
    index = np.repeat(np.arange(len(rolls), dtype=np.int64), near.shape[0])
    return q, ok, index


def select_goals(
    cand: FloatArray,
    roll: npt.NDArray[np.int64],
    start: FloatArray,
    valid: Callable[[FloatArray], bool],
    limit: int,
    exclude: FloatArray,
    *,
    distinct_rad: float = DISTINCT_GOAL_RAD,
) -> FloatArray:
    """Up to ``limit`` distinct valid goals: the nearest of each roll, then the nearest
    others; sorted by distance to ``start``. ``exclude`` are goals already kept."""
    if len(cand) == 0:
        return np.zeros((0, 6))
    cand = arm.wrap_to_nearest(cand, start)
    dist = np.linalg.norm(cand - start, axis=1)
    order = np.argsort(dist, kind="stable")
    kept: list[FloatArray] = []
    others = [e for e in exclude]
    rejected: set[int] = set()
    rolls_done: set[int] = set()

    def distinct(c: FloatArray) -> bool:
        pool = kept + others
        if not pool:
            return True
        return bool(np.min(np.max(np.abs(np.asarray(pool) - c), axis=1)) > distinct_rad)

    for sweep in (0, 1):
        for i in order:
            if len(kept) == limit:
                break
            i = int(i)
            if i in rejected or (sweep == 0 and int(roll[i]) in rolls_done):
                continue
            c = cand[i]
            if not distinct(c) or not valid(c):
                rejected.add(i)
                continue
            kept.append(c)
            rejected.add(i)  # never kept twice
            rolls_done.add(int(roll[i]))
    if not kept:
        return np.zeros((0, 6))
    arr = np.asarray(kept)
    return np.asarray(arr[np.argsort(np.linalg.norm(arr - start, axis=1), kind="stable")])


def compute_cell_goals(
    target: Target,
    base_z: float,
    xy: tuple[float, float],
    config: PlannerConfig,
    support: bool = True,
) -> CellGoals:
    """Both goal tiers of the cell at ``xy`` (m), checked valid in the empty world
    (support plane unless ``support`` is false (a slab table's scenes: the slab and the
    chair are checked in the scene), target, self-collision). The process's collision
    world gets back the scene and base it had: goals are often computed in the middle of
    labelling a scene."""
    from ers.robot.world import get_world

    with get_world().scene_kept():
        return _goals_in_empty_world(target, base_z, xy, config, support)


def _goals_in_empty_world(
    target: Target,
    base_z: float,
    xy: tuple[float, float],
    config: PlannerConfig,
    support: bool,
) -> CellGoals:
    from ers.robot.world import get_world

    x, y = xy
    base = np.array([x, y, base_z])
    pos = grasp_positions(target, config.standoff_m) - base[None, :]  # (17, 3) base frame
    start = start_configuration(xy)
    world = get_world()
    world.set_scene(
        Scene(target=target, obstacles=[], table=None, base_z=base_z), with_support=support
    )
    world.set_base(x, y, base_z)
    goals = np.full((N_DIRECTIONS, config.max_goals, 6), np.nan)
    repair = np.full((N_DIRECTIONS, config.max_repair_goals, 6), np.nan)

    step = 2.0 * math.pi / config.rolls
    q1, ok1, d1, r1 = solve_directions(
        pos,
        np.arange(config.rolls, dtype=np.float64) * step,
        seed_set(config.ik_seeds, config.seed),
        config,
    )
    for k in range(N_DIRECTIONS):
        sel = (d1 == k) & ok1
        kept = select_goals(
            q1[sel], r1[sel], start, world.is_valid, config.max_goals, np.zeros((0, 6))
        )
        goals[k, : len(kept)] = kept
    if config.repair_rolls > 0:
        rstep = 2.0 * math.pi / config.repair_rolls
        rolls2 = (np.arange(config.repair_rolls, dtype=np.float64) + 0.5) * rstep
        seeds2 = seed_set(config.repair_seeds, config.seed + _REPAIR_SEED_OFFSET)
        q2, ok2, d2, r2 = solve_directions(pos, rolls2, seeds2, config)
        for k in range(N_DIRECTIONS):
            sel = (d2 == k) & ok2
            have = goals[k][~np.isnan(goals[k, :, 0])]
            kept = select_goals(
                q2[sel], r2[sel], start, world.is_valid, config.max_repair_goals, have
            )
            repair[k, : len(kept)] = kept
    if config.edge_samples > 0 and config.repair_rolls > 0:  # part of the repair tier
        _edge_tier(pos, start, goals, repair, [(q1, d1), (q2, d2)], world.is_valid, config)
    return CellGoals(goals=goals, repair=repair)


def _edge_tier(
    pos: FloatArray,
    start: FloatArray,
    goals: FloatArray,
    repair: FloatArray,
    tried: list[tuple[FloatArray, npt.NDArray[np.int64]]],
    valid: Callable[[FloatArray], bool],
    config: PlannerConfig,
) -> None:
    """Fill ``repair[k]`` of every direction that neither tier gave a valid goal, from
    the tolerance region near the tiers' nearest misses (:func:`solve_tolerance_region`)."""
    samples = tolerance_samples(config.edge_samples, config.seed + _EDGE_SAMPLE_OFFSET)
    for k in range(N_DIRECTIONS):
        if not (np.isnan(goals[k, 0, 0]) and np.isnan(repair[k, 0, 0])):
            continue
        q = np.concatenate([qq[dd == k] for qq, dd in tried])
        if len(q) == 0:
            continue  # out of reach: never solved
        score = tolerance_score(q, pos[k], APPROACH_DIRECTIONS[k], config)
        order = np.argsort(score, kind="stable")[: config.edge_seeds]
        order = order[score[order] <= config.edge_near]
        if len(order) == 0:
            continue
        qe, oke, idx = solve_tolerance_region(pos[k], k, q[order], config, samples)
        kept = select_goals(
            qe[oke], idx[oke], start, valid, config.max_repair_goals, np.zeros((0, 6))
        )
        repair[k, : len(kept)] = kept


# --------------------------------------------------------------------------- disk cache
def goals_key(target: Target, base_z: float, config: PlannerConfig, support: bool = True) -> str:
    """Key of the capability cache: only what changes the goals (``support``: whether
    they were checked against the endless plane z = 0)."""
    doc = {
        "kind": "goals",
        "labeller": GOALS_VERSION,
        "arm": arm.arm_model_hash(),
        "target": target.model_dump(),
        "base_z": base_z,
        "config": config.goal_dict(),
    }
    if not support:
        doc["support"] = "none"
    return digest(doc)[:24]


def cell_tag(x: float, y: float) -> str:
    """File-name tag of a cell centre (m), exact to 1e-9 m."""
    return f"{round(x, 9):+.9f}_{round(y, 9):+.9f}"


def _check(key: str, tag: str, goals: FloatArray, repair: FloatArray) -> npt.NDArray[np.uint8]:
    h = hashlib.sha256(f"{key}/{tag}".encode())
    h.update(np.ascontiguousarray(goals).tobytes())
    h.update(np.ascontiguousarray(repair).tobytes())
    return np.frombuffer(h.digest(), dtype=np.uint8)


def _read(path: Path, key: str, tag: str, config: PlannerConfig) -> CellGoals | None:
    """The cached goals, or None when the file is missing, corrupt or not ours."""
    try:
        with np.load(path, allow_pickle=False) as data:
            goals = np.asarray(data["goals"], dtype=np.float64)
            repair = np.asarray(data["repair"], dtype=np.float64)
            check = np.asarray(data["check"], dtype=np.uint8)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None
    shapes_ok = goals.shape == (N_DIRECTIONS, config.max_goals, 6) and repair.shape == (
        N_DIRECTIONS,
        config.max_repair_goals,
        6,
    )
    if not shapes_ok or not np.array_equal(check, _check(key, tag, goals, repair)):
        return None
    return CellGoals(goals=goals, repair=repair)


def goals_cached(
    target: Target,
    base_z: float,
    xy: tuple[float, float],
    config: PlannerConfig,
    support: bool = True,
) -> bool:
    """Whether the disk cache holds valid goals of the cell at ``xy`` (m)."""
    key = goals_key(target, base_z, config, support)
    tag = cell_tag(*xy)
    path = cache_dir() / f"goals-{key}" / f"{tag}.npz"
    return path.exists() and _read(path, key, tag, config) is not None


#: Goals already loaded by this process: (key, tag) -> CellGoals (bounded LRU).
_MEMO: OrderedDict[tuple[str, str], CellGoals] = OrderedDict()
_MEMO_CELLS = 2048


def cell_goals(
    target: Target,
    base_z: float,
    xy: tuple[float, float],
    config: PlannerConfig,
    support: bool = True,
) -> CellGoals:
    """The goals of one cell, from this process's memo, the disk cache, or computed
    (and stored atomically). A corrupt cache file is rebuilt. ``support``: checked
    against the endless plane z = 0 (False for the scenes of a slab table)."""
    key = goals_key(target, base_z, config, support)
    tag = cell_tag(*xy)
    hit = _MEMO.get((key, tag))
    if hit is not None:
        _MEMO.move_to_end((key, tag))
        return hit
    path = cache_dir() / f"goals-{key}" / f"{tag}.npz"
    found = _read(path, key, tag, config) if path.exists() else None
    if found is None:
        found = compute_cell_goals(target, base_z, xy, config, support)
        buf = io.BytesIO()
        np.savez(
            buf,
            goals=found.goals,
            repair=found.repair,
            check=_check(key, tag, found.goals, found.repair),
        )
        atomic_write_bytes(path, buf.getvalue())
    found = found.with_bins(target, base_z, xy, config.standoff_m)
    _MEMO[(key, tag)] = found
    if len(_MEMO) > _MEMO_CELLS:
        _MEMO.popitem(last=False)
    return found


def grid_goals(
    target: Target, base_z: float, grid: Grid, config: PlannerConfig | None = None
) -> FloatArray:
    """Cached goals of every cell of ``grid``: (ny, nx, 17, max_goals, 6), rad, NaN-padded."""
    config = config or PlannerConfig()
    pts = grid.points()
    out = np.full((grid.ny, grid.nx, N_DIRECTIONS, config.max_goals, 6), np.nan)
    for iy in range(grid.ny):
        for ix in range(grid.nx):
            xy = (float(pts[iy, ix, 0]), float(pts[iy, ix, 1]))
            out[iy, ix] = cell_goals(target, base_z, xy, config).goals
    return out
