"""Obstacle advice (paper, section III: "some of the obstacles should be moved").

For each obstacle, the scene is estimated again without it: the best estimated ERS and the
recommended base of that scene say how much moving that obstacle would help. One
estimate per obstacle, so a few tens of milliseconds for 9 obstacles.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ers.estimate.estimator import ErsEstimator
from ers.estimate.placement import recommend
from ers.scene import Grid, Scene
from ers.scene.masks import allowed_cells


def obstacle_advice(
    estimator: ErsEstimator, scene: Scene, grid: Grid | None = None
) -> list[dict[str, Any]]:
    """``[{obstacle, max_ers_without, best_without}]``, the most helpful removal first
    (ties: the lower obstacle index). ``best_without`` is ``{x, y}`` (m) or null; both
    count only cells the wheelchair may use (outside keep-out, inside the allowed region)."""
    out: list[dict[str, Any]] = []
    allowed = allowed_cells(scene, (grid or scene.grid).points())
    for i in range(len(scene.obstacles)):
        rest = [ob for j, ob in enumerate(scene.obstacles) if j != i]
        est = estimator.estimate(scene.model_copy(update={"obstacles": rest}), grid)
        cands = recommend(est.x, est.y, est.ers, est.std, top_k=1, allowed=allowed)
        ers = est.ers if allowed is None else np.where(allowed, est.ers, 0.0)
        out.append(
            {
                "obstacle": i,
                "max_ers_without": round(float(np.max(ers)) if ers.size else 0.0, 6),
                "best_without": None if not cands else {"x": cands[0].x, "y": cands[0].y},
            }
        )
    out.sort(key=lambda a: (-a["max_ers_without"], a["obstacle"]))
    return out
