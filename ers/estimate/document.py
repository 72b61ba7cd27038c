"""One estimate as a JSON document: the shape shared by ``ers estimate`` and the service.

Keys: ``x`` (nx cell centres, m), ``y`` (ny), ``ers`` and ``std`` (ny rows of nx values),
``best`` ({x, y, ers} of the recommended base position, null when nothing is reachable),
``candidates`` (top-k, best first), ``model_version``, ``elapsed_ms``, ``warnings``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from ers.estimate.estimator import ErsEstimator, Estimate
from ers.estimate.placement import Candidate, recommend
from ers.scene import Grid, Scene
from ers.scene.masks import allowed_cells

DEFAULT_TOP_K = 5


def exploration_candidates(
    est: Estimate, allowed: Any, taken: Sequence[Candidate], n: int
) -> list[dict[str, Any]]:
    """Up to ``n`` cells that are not among ``taken``, by the trees' mean before
    ``zero_below`` (highest first, then row and column): where verification looks when
    fewer cells than it may plan are estimated reachable. A cell the estimate sets to 0
    (under the threshold) may still reach the target in a few directions, and planning
    it is what verification is for. Masked cells (raw 0) and cells outside ``allowed``
    never qualify."""
    raw = est.raw if est.raw is not None else est.ers
    ok = raw > 0.0
    if allowed is not None:
        ok &= np.asarray(allowed, dtype=bool)
    for c in taken:
        ok[c.row, c.col] = False
    rows, cols = np.nonzero(ok)
    order = np.lexsort((cols, rows, -raw[rows, cols]))[:n]
    return [
        {
            "x": float(est.x[cols[i]]),
            "y": float(est.y[rows[i]]),
            "ers": float(est.ers[rows[i], cols[i]]),
            "row": int(rows[i]),
            "col": int(cols[i]),
        }
        for i in order
    ]


def cell_headings(
    scene: Scene, points: npt.NDArray[np.float64], *, fitting_only: bool = False
) -> list[float]:
    """The wheelchair's heading (rad) at each base ``points (n, 2)``: the policy's, or of
    a list of headings the first at which the chair's footprint fits there (NaN where none
    fits, with ``fitting_only``)."""
    from ers.scene.masks import chair_blocked

    chair = scene.wheelchair
    assert chair is not None
    heads = chair.policy_headings(points)  # (H, n)
    blocked = chair_blocked(scene, points)  # (H, n)
    first = np.argmax(~blocked, axis=0)
    fits: npt.NDArray[np.bool_] = np.asarray((~blocked).any(axis=0))
    return [
        round(float(heads[first[i], i]), 6) if fits[i] or not fitting_only else math.nan
        for i in range(points.shape[0])
    ]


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
    explore: int = 0,
) -> dict[str, Any]:
    """The estimate document of ``scene``; ``precomputed`` is the grid's estimate when the
    caller already has it (the service keeps them by scene: only the ranking depends on
    ``current_position`` and ``distance_weight``). ``explore`` > 0 adds ``explore``: up
    to that many more cells for verification (``exploration_candidates``), which
    ``apply_verification`` takes out of the document again."""
    t0 = time.perf_counter()
    est = precomputed if precomputed is not None else estimator.estimate(scene, grid)
    if not (np.isfinite(est.ers).all() and np.isfinite(est.std).all()):
        raise ValueError("the estimate holds a non-finite value: the model or scene is broken")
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
    best: dict[str, Any] | None = (
        None if not cands else {"x": cands[0].x, "y": cands[0].y, "ers": cands[0].ers}
    )
    cand_docs: list[dict[str, Any]] = [c.to_json() for c in cands]
    warnings = list(est.warnings)
    if not cands and (scene.keep_out or scene.allowed_region is not None):
        warnings.append(
            "no cell with a positive estimate is left outside the keep-out regions and "
            "inside the allowed region: nothing is recommended"
        )
    extra: dict[str, Any] = {}
    if scene.wheelchair is not None:
        # the chair's heading at every cell, once; the candidates read theirs from it
        pts = (grid or scene.grid).points()
        if est.heading is not None:  # the model chose each active cell's best heading
            flat = [
                round(float(v), 6) if not math.isnan(v) else math.nan
                for v in est.heading.reshape(-1)
            ]
            # cells the model did not estimate (0 by the map) keep the first that fits
            gaps = [i for i, v in enumerate(flat) if math.isnan(v)]
            if gaps:
                fill = cell_headings(scene, pts.reshape(-1, 2)[gaps], fitting_only=True)
                for i, v in zip(gaps, fill, strict=True):
                    flat[i] = v
        else:
            flat = cell_headings(scene, pts.reshape(-1, 2), fitting_only=True)
        nx = pts.shape[1]
        rows = [flat[r * nx : (r + 1) * nx] for r in range(pts.shape[0])]
        extra["heading"] = [[None if math.isnan(v) else v for v in row] for row in rows]
        for doc, c in zip(cand_docs, cands, strict=True):
            h = rows[c.row][c.col]
            doc["heading"] = (
                h if not math.isnan(h) else cell_headings(scene, np.array([[c.x, c.y]]))[0]
            )
        if best is not None:
            best["heading"] = cand_docs[0]["heading"]
    if explore > 0:
        extra["explore"] = exploration_candidates(est, allowed, cands, explore)
    elapsed = 1e3 * (time.perf_counter() - t0)
    return {
        **extra,
        "x": est.x,
        "y": est.y,
        "ers": np.round(est.ers, 6).tolist(),
        "std": np.round(est.std, 6).tolist(),
        "best": best,
        "candidates": cand_docs,
        "model_version": model_version,
        "elapsed_ms": round(elapsed, 3),
        "warnings": warnings,
    }
