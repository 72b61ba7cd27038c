"""Small shared scene fixtures."""

from __future__ import annotations

import copy
from typing import Any

import pytest

from ers.scene import Scene, parse_scene

#: The issue's example scene, as parsed JSON.
EXAMPLE_SCENE: dict[str, Any] = {
    "target": {"radius": 0.04, "height": 0.12},
    "obstacles": [{"center": [0.3, 0.2, 0.1], "size": [0.2, 0.2, 0.2], "yaw": 0.5}],
    "table": {"center": [0.0, 0.45], "size": [2.0, 1.0]},
    "base_z": 0.0,
}


@pytest.fixture
def example_scene_dict() -> dict[str, Any]:
    """A fresh deep copy of the issue's example scene (safe to mutate)."""
    return copy.deepcopy(EXAMPLE_SCENE)


@pytest.fixture
def example_scene() -> Scene:
    """The issue's example scene, validated."""
    return parse_scene(copy.deepcopy(EXAMPLE_SCENE))


@pytest.fixture
def empty_scene() -> Scene:
    """Default target, no obstacles, no table, default grid."""
    return Scene()
