"""One estimate as a JSON document: the shape shared by ``ers estimate`` and the service.

Keys: ``x`` (nx cell centres, m), ``y`` (ny), ``ers`` and ``std`` (ny rows of nx values),
``best`` ({x, y, ers} of the recommended base position, null when nothing is reachable),
``candidates`` (top-k, best first), ``model_version``, ``elapsed_ms``, ``warnings``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ers.estimate.estimator import ErsEstimator, Estimate
from ers.estimate.placement import recommend
from ers.scene import Grid, Scene
from ers.scene.masks import allowed_cells

DEFAULT_TOP_K = 5


def estimate_document(
    estimator: ErsEstimator,
    scene: Scene,
    *,
    grid: Grid | None = None,
    top_k: int = DEFAULT_TOP_K,
    current_xy: Sequence[float] | None = None,
    model_version: str | None = None,
    distance_weight: float = 0.0,
    precomputed: Estimate | None = None,
) -> dict[str, Any]:
    """The estimate document of ``scene``; ``precomputed`` is the grid's estimate when the
    caller already has it (the service keeps them by scene: only the ranking depends on
    ``current_position`` and ``distance_weight``)."""
    t0 = time.perf_counter()
    est = precomputed if precomputed is not None else estimator.estimate(scene, grid)
    allowed = allowed_cells(scene, (grid or scene.grid).points())
    cands = recommend(
        est.x,
        est.y,
        est.ers,
        est.std,
        top_k=top_k,
        current_xy=current_xy,
        allowed=allowed,
        distance_weight=distance_weight,
    )
    best = None if not cands else {"x": cands[0].x, "y": cands[0].y, "ers": cands[0].ers}
    warnings = list(est.warnings)
    if not cands and (scene.keep_out or scene.allowed_region is not None):
        warnings.append(
            "no cell with a positive estimate is left outside the keep-out regions and "
            "inside the allowed region: nothing is recommended"
        )
    elapsed = 1e3 * (time.perf_counter() - t0)
    return {
        "x": est.x,
        "y": est.y,
        "ers": np.round(est.ers, 6).tolist(),
        "std": np.round(est.std, 6).tolist(),
        "best": best,
        "candidates": [c.to_json() for c in cands],
        "model_version": model_version,
        "elapsed_ms": round(elapsed, 3),
        "warnings": warnings,
    }
