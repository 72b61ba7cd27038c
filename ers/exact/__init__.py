"""The exact Ease of Reach Score labeller (DESIGN section 3): the slow ground truth.

For every grid cell (an arm base position) and each of the 17 approach directions it asks
whether a collision-free joint-space path exists from the start configuration to a
configuration grasping the target from that direction (PyBullet collision checks, OMPL
RRT-Connect). Rooms: ``config`` (what fixes the answers), ``capability`` (IK goals, cached
per cell), ``planning`` (one cell's problems), ``labeller`` (processes, the empty-scene
bound, label documents). Imports ``ers.robot``-level modules (arm, world) and the scene
layer only; never the estimator, service, worker or store.
"""

from ers.exact.capability import (
    CellGoals,
    cell_goals,
    compute_cell_goals,
    grasp_positions,
    grid_goals,
    planning_bounds,
    start_configuration,
)
from ers.exact.config import EMPTY_LABEL_NAME, LABELLER_VERSION, PlannerConfig, cache_dir
from ers.exact.labeller import (
    CellLabels,
    ExactLabeller,
    LabelResult,
    PartialLabel,
    ProgressFn,
    cell_paths,
    code_version,
    empty_scene,
    label_cells,
    merge_partials,
    verify_cells,
)
from ers.exact.planning import CellPlanner, PlanStats, problem_seed, rrt_connect

__all__ = [
    "EMPTY_LABEL_NAME",
    "LABELLER_VERSION",
    "CellGoals",
    "CellLabels",
    "CellPlanner",
    "ExactLabeller",
    "LabelResult",
    "PartialLabel",
    "PlanStats",
    "PlannerConfig",
    "ProgressFn",
    "cache_dir",
    "cell_goals",
    "cell_paths",
    "code_version",
    "compute_cell_goals",
    "empty_scene",
    "grasp_positions",
    "grid_goals",
    "label_cells",
    "merge_partials",
    "verify_cells",
    "planning_bounds",
    "problem_seed",
    "rrt_connect",
    "start_configuration",
]
