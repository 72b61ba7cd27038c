"""Verified placement's choice of cells (ers.estimate.verification): when fewer cells are
estimated reachable than verification may plan, it goes on with the cells the trees
rated highest under the estimate's zero threshold."""

from __future__ import annotations

from typing import Any

import numpy as np

from ers.estimate.document import estimate_document, exploration_candidates
from ers.estimate.estimator import Estimate
from ers.estimate.verification import apply_verification
from ers.scene import Grid, Scene


def _estimate(raw: np.ndarray, zero_below: float = 0.07) -> Estimate:
    ny, nx = raw.shape
    grid = Grid(nx=nx, ny=ny)
    return Estimate(
        x=[float(v) for v in grid.xs()],
        y=[float(v) for v in grid.ys()],
        ers=np.where(raw < zero_below, 0.0, raw),
        std=np.zeros_like(raw),
        raw=raw,
    )


def _answering(reachable: set[tuple[int, int]]) -> Any:
    """A verify callable that plans nothing: the cells in ``reachable`` reach direction 0."""
    asked: list[list[tuple[int, int]]] = []

    def verify(scene: Scene, cells: list[tuple[int, int]], with_paths: bool) -> Any:
        asked.append(list(cells))
        entries = [
            {
                "row": r,
                "col": c,
                "cdgt": int((r, c) in reachable),
                "mask": int((r, c) in reachable),
                "directions_reached": [0] if (r, c) in reachable else [],
            }
            for r, c in cells
        ]
        return entries, 14

    verify.asked = asked  # type: ignore[attr-defined]
    return verify


def test_a_scene_estimated_all_zero_still_gets_a_verified_reachable_base() -> None:
    raw = np.zeros((6, 6))
    raw[1, 1], raw[4, 4], raw[2, 3] = 0.05, 0.03, 0.01  # all under the threshold
    est = _estimate(raw)
    doc = estimate_document(None, Scene(), precomputed=est, top_k=15, explore=15)  # type: ignore[arg-type]
    assert doc["candidates"] == [] and doc["best"] is None
    assert [(c["row"], c["col"]) for c in doc["explore"]] == [(1, 1), (4, 4), (2, 3)]
    verify = _answering({(4, 4)})
    apply_verification(doc, Scene(), 5, verify, top_k=5)
    assert "explore" not in doc  # never reaches a client
    assert doc["best"] is not None and doc["best"]["verified"] is True
    assert (doc["best"]["x"], doc["best"]["y"]) == (est.x[4], est.y[4])
    assert doc["best"]["ers_exact"] == round(1 / 14, 6)
    assert verify.asked == [[(1, 1), (4, 4), (2, 3)]]


def test_exploration_follows_the_candidates_and_respects_the_allowed_region() -> None:
    raw = np.zeros((5, 5))
    raw[0, 0], raw[0, 1], raw[3, 3], raw[4, 0] = 0.5, 0.02, 0.04, 0.06
    est = _estimate(raw)
    allowed = np.ones((5, 5), dtype=bool)
    allowed[4, 0] = False
    doc = estimate_document(None, Scene(), precomputed=est, top_k=15, explore=15)  # type: ignore[arg-type]
    taken = [(c["row"], c["col"]) for c in doc["candidates"]]
    assert taken == [(0, 0)]
    from ers.estimate.placement import recommend

    cands = recommend(est.x, est.y, est.ers, est.std, top_k=15)
    explored = exploration_candidates(est, allowed, cands, 15)
    assert [(c["row"], c["col"]) for c in explored] == [(3, 3), (0, 1)]
    assert all(c["ers"] == 0.0 for c in explored)  # their estimate stays what it was
    # the first round verifies the candidate and the best explored cells together
    verify = _answering({(3, 3)})
    apply_verification(doc, Scene(), 2, verify, top_k=5)
    assert verify.asked[0] == [(0, 0), (4, 0)]  # the document's own exploration: no region
    assert doc["best"] is not None and doc["best"]["ers_exact"] > 0
