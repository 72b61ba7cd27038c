"""The exact labeller's configuration: every field with its unit, validated on creation.

The fields split in two groups, and caches are keyed only on the group that changes
what they hold: the **goal fields** fix the inverse-kinematics goals of the capability
cache; the **planning fields** fix what the planner does with them. The empty-scene bound
depends on both.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ers.errors import PlanningError
from ers.settings import core_settings

#: Bumped whenever a change to the labeller can change a label; part of every cache key
#: and of the provenance of every label (what each version changed: report/labeller-versions.md).
LABELLER_VERSION = "8"
#: Versions of what the capability cache (IK goals) and the empty-scene bound hold.
GOALS_VERSION = "4"
BOUND_VERSION = "4"

#: Fields that fix the capability cache (IK goals); the others only change planning.
GOAL_FIELDS = (
    "rolls",
    "ik_seeds",
    "max_goals",
    "repair_rolls",
    "repair_seeds",
    "max_repair_goals",
    "edge_samples",
    "edge_seeds",
    "edge_near",
    "standoff_m",
    "pos_tol_m",
    "rot_tol_rad",
    "seed",
)
#: Fields that only change what happens among obstacles: not part of the bound's key.
SCENE_FIELDS = (
    "scene_search",
    "scene_seeds",
    "max_scene_goals",
    "scene_edge_samples",
    "scene_edge_seeds",
    "rescue_rolls",
    "rescue_seeds",
)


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
        Step of the re-validation of every counted path and straight segment (rad); at
        most ``motion_step_rad``. 0.005 rad: at 0.02 and at 0.01 rad about one
        counted path in a thousand clipped an obstacle corner by up to a millimetre
        between its states, as the oracle's 0.005 rad re-check showed.

    rolls:
        Rolls about the approach axis of the cached goals, evenly spaced over 2 pi.
    ik_seeds:
        Seed configurations per IK problem (Home, Vertical, then seeded random ones).
    max_goals:
        Distinct cached goals kept per (cell, direction): first the nearest to the start
        of each roll (so the set covers the free roll), then the nearest others.
    repair_rolls:
        Rolls of the goal-repair search (offset by half a step from ``rolls``), tried for a
        (cell, direction) whose cached goals gave no path in the scene; 0 turns repair off.
    repair_seeds:
        IK seeds of the goal-repair search (another random stream than ``ik_seeds``).
    max_repair_goals:
        Distinct repair goals kept per (cell, direction), not duplicating cached ones.
    edge_samples, edge_seeds, edge_near:
        The edge tier of the goals, for a direction that neither tier above gave a valid
        goal: IK aimed at ``edge_samples`` fixed poses spread through the grasp tolerance
        (positions within 0.95 x ``pos_tol_m`` of the grasp point, approach axes within
        0.95 x ``rot_tol_rad``, random rolls), from the ``edge_seeds`` configurations of
        the first two tiers nearest to the tolerance, where one came within ``edge_near``
        (position error / ``pos_tol_m`` + axis error / ``rot_tol_rad``; a goal has at
        most 2). Such goals lie near the tolerance's edge, where the arm reaches the
        grasp only at the end of its reach or against a joint limit; the exact pose's IK
        misses them. 0 samples (or ``repair_rolls`` 0: the tier is part of the repair
        tier) turn it off.
    scene_search:
        Rolls per window of the scene goal search (0 turns it off). For a (cell,
        direction) that neither goal tier reached, when the open hand at the grasp is
        blocked at some rolls but fits at others (the hand pose does not depend on the
        cell), IK is solved in the scene at the two edges of each window of rolls where
        the hand fits (half a degree inside) and, above 2, at rolls spread between them
        (one per 2.5 degrees of window), seeded from the pair's cached goals nearest in
        roll. Where the hand only just fits, the rest of the arm often does too, and the
        cached rolls step over such slivers: 2 found all but 2 of the 72 pairs that 8
        found on the truth test's first scene, at a third of the cost.
    scene_seeds:
        Cached goals nearest in roll used as IK seeds per window roll.
    max_scene_goals:
        Scene-valid goals of the scene search kept per (cell, direction), nearest first.
    scene_edge_samples, scene_edge_seeds:
        Tier 4, in a scene with obstacles, for a direction that the tiers above left
        without a path: goals solved in the scene at ``scene_edge_samples`` fixed poses
        spread through the grasp tolerance (as the edge tier's, another sample stream),
        from the ``scene_edge_seeds`` goals of the pair nearest to the start, where the
        exact grasp's hand collides but a grasp up to 1 cm and 3 degrees off fits (0
        samples: off). The oracle found every pair it reached beyond labeller 6 this way.
        The rescue of a cell left at 0 tries 4 x as many poses (another fixed set) for a
        direction whose fresh IK found no valid goal.
    rescue_rolls:
        Rolls (evenly spaced, offset from the cached and repair rolls; only those where the
        open hand fits are solved) of the rescue of a cell that every tier above left with
        no direction (0 turns the rescue off). For each direction it tried, IK is solved
        afresh in the scene from ``rescue_seeds`` seeds of another random stream when none
        of its goals is valid here (the cached goals' IK branches all collide; another
        branch may fit), and the empty-scene bound's budget (``bound_iterations_factor`` x
        ``max_iterations``, ``bound_seeds`` seeds) plans to its valid goals. A 0 claims the
        most (no way at all to reach), so it gets the strongest search: the truth test's
        two remaining cells labelled 0 that the oracle reaches were one of each kind.
    rescue_seeds:
        IK seeds of the rescue (HOME, VERTICAL, then random ones).
    path_repairs:
        Re-plans from the last valid state allowed when a found path fails the dense
        re-check (0: such a path is discarded).
    bound_iterations_factor, bound_seeds:
        The empty-scene bound is planned with every goal (cached and repair), with
        ``max_iterations * bound_iterations_factor`` iterations and up to ``bound_seeds``
        RRT-Connect seeds per problem: the strongest search, since it bounds every scene.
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
    dense_step_rad: float = 0.005
    rolls: int = 32
    ik_seeds: int = 12
    max_goals: int = 32
    repair_rolls: int = 96
    repair_seeds: int = 24
    max_repair_goals: int = 128
    edge_samples: int = 96
    edge_seeds: int = 6
    edge_near: float = 8.0
    scene_search: int = 2
    scene_seeds: int = 2
    max_scene_goals: int = 32
    scene_edge_samples: int = 48
    scene_edge_seeds: int = 4
    rescue_rolls: int = 24
    rescue_seeds: int = 24
    path_repairs: int = 3
    bound_iterations_factor: int = 10
    bound_seeds: int = 3
    standoff_m: float = 0.0
    pos_tol_m: float = 0.01
    rot_tol_rad: float = math.radians(3.0)
    seed: int = 1

    def __post_init__(self) -> None:
        checks: list[tuple[str, bool, str]] = [
            ("max_iterations", 1 <= self.max_iterations <= 100_000, "1..100000"),
            ("range_rad", 0.01 <= self.range_rad <= 10.0, "0.01..10 rad"),
            ("motion_step_rad", 0.001 <= self.motion_step_rad <= 0.5, "0.001..0.5 rad"),
            (
                "dense_step_rad",
                0.001 <= self.dense_step_rad <= self.motion_step_rad,
                "0.001 rad..motion_step_rad",
            ),
            ("rolls", 1 <= self.rolls <= 256, "1..256"),
            ("ik_seeds", 1 <= self.ik_seeds <= 64, "1..64"),
            ("max_goals", 1 <= self.max_goals <= 128, "1..128"),
            ("repair_rolls", 0 <= self.repair_rolls <= 512, "0..512"),
            ("repair_seeds", 1 <= self.repair_seeds <= 64, "1..64"),
            ("max_repair_goals", 1 <= self.max_repair_goals <= 256, "1..256"),
            ("edge_samples", 0 <= self.edge_samples <= 1024, "0..1024"),
            ("edge_seeds", 1 <= self.edge_seeds <= 64, "1..64"),
            ("edge_near", 2.0 <= self.edge_near <= 100.0, "2..100"),
            ("scene_search", 0 <= self.scene_search <= 64, "0..64"),
            ("scene_seeds", 1 <= self.scene_seeds <= 16, "1..16"),
            ("max_scene_goals", 1 <= self.max_scene_goals <= 256, "1..256"),
            ("scene_edge_samples", 0 <= self.scene_edge_samples <= 1024, "0..1024"),
            ("scene_edge_seeds", 1 <= self.scene_edge_seeds <= 64, "1..64"),
            ("rescue_rolls", 0 <= self.rescue_rolls <= 256, "0..256"),
            ("rescue_seeds", 1 <= self.rescue_seeds <= 64, "1..64"),
            ("path_repairs", 0 <= self.path_repairs <= 20, "0..20"),
            ("bound_iterations_factor", 1 <= self.bound_iterations_factor <= 100, "1..100"),
            ("bound_seeds", 1 <= self.bound_seeds <= 10, "1..10"),
            ("standoff_m", 0.0 <= self.standoff_m <= 0.5, "0..0.5 m"),
            ("pos_tol_m", 0.0 < self.pos_tol_m <= 0.05, "(0, 0.05] m"),
            ("rot_tol_rad", 0.0 < self.rot_tol_rad <= 0.2, "(0, 0.2] rad"),
            ("seed", 0 <= self.seed < 2**31, "0..2^31-1"),
        ]
        for name, ok, allowed in checks:
            value = getattr(self, name)
            wrong_type = isinstance(value, bool) or not isinstance(value, (int, float))
            if wrong_type or (isinstance(value, float) and not math.isfinite(value)) or not ok:
                raise PlanningError(
                    f"planner config: {name}={value!r} is out of range (allowed {allowed})"
                )
        ints = [f.name for f in dataclasses.fields(self) if f.type in ("int", int)]
        for name in ints:
            if not isinstance(getattr(self, name), int):
                raise PlanningError(f"planner config: {name} must be an integer")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def goal_dict(self) -> dict[str, Any]:
        """The fields that fix the capability cache."""
        return {k: getattr(self, k) for k in GOAL_FIELDS}

    def bound_dict(self) -> dict[str, Any]:
        """The fields that can change the empty-scene bound (all but :data:`SCENE_FIELDS`)."""
        return {k: v for k, v in self.to_dict().items() if k not in SCENE_FIELDS}

    def digest(self) -> str:
        return digest(self.to_dict())

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PlannerConfig:
        """From a JSON object; unknown fields are refused with their names."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise PlanningError(f"planner config: unknown field(s) {', '.join(unknown)}")
        return cls(**data)


@dataclass(frozen=True)
class LabelOptions:
    """Switches of how fast a label is made, never of what it says: the pool passes them
    to its processes, and no cache key or provenance includes them.

    Attributes
    ----------
    use_cover:
        Certify configurations with the arm's sphere cover before asking the simulator
        (``ers.robot.cover``); off: every check goes to PyBullet (bench.ablation.cover's baseline).
    use_hand_table:
        Drop goals whose open hand the scene's hand table finds blocked without asking the
        simulator (``ers.robot.hand``); off: every goal is checked (bench.ablation.hand_table).
    """

    use_cover: bool = True
    use_hand_table: bool = True

    def to_dict(self) -> dict[str, bool]:
        return dataclasses.asdict(self)


#: The default options (every shortcut on).
DEFAULT_OPTIONS = LabelOptions()


def digest(obj: Any) -> str:
    """sha256 of the canonical JSON of ``obj``."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def cache_dir() -> Path:
    """Where capability maps and empty-scene labels are cached (``ERS_CACHE_DIR``)."""
    path = core_settings().cache_dir
    path.mkdir(parents=True, exist_ok=True)
    return path
