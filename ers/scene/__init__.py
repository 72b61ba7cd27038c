"""The scene layer: what the task is, in the scene frame (DESIGN section 2).

The scene model (target, cuboid obstacles, table footprint, grid), plan-view geometry,
base and table masks, the 17 approach directions and the paper's random scene generator.
Imports nothing of ours beyond ``ers.errors``: every other layer builds on it.
"""

from ers.scene.model import (
    DEFAULT_TABLE_CLEARANCE_M,
    DEFAULT_TARGET_HEIGHT_M,
    DEFAULT_TARGET_RADIUS_M,
    EXAMPLE_SCENE,
    MAX_GRID_BOUND_M,
    MAX_GRID_CELLS_PER_AXIS,
    MAX_OBSTACLES,
    MAX_POSITION_M,
    MAX_SIZE_M,
    MAX_TABLE_CLEARANCE_M,
    MIN_SIZE_M,
    Grid,
    Obstacle,
    Scene,
    Table,
    Target,
    Vec2,
    Vec3,
    Vec4,
    format_validation_error,
    load_scene,
    parse_scene,
)

__all__ = [
    "DEFAULT_TABLE_CLEARANCE_M",
    "DEFAULT_TARGET_HEIGHT_M",
    "DEFAULT_TARGET_RADIUS_M",
    "EXAMPLE_SCENE",
    "MAX_GRID_BOUND_M",
    "MAX_GRID_CELLS_PER_AXIS",
    "MAX_OBSTACLES",
    "MAX_POSITION_M",
    "MAX_SIZE_M",
    "MAX_TABLE_CLEARANCE_M",
    "MIN_SIZE_M",
    "Grid",
    "Obstacle",
    "Scene",
    "Table",
    "Target",
    "Vec2",
    "Vec3",
    "Vec4",
    "format_validation_error",
    "load_scene",
    "parse_scene",
]
