"""Recommended base pose from an estimated ERS grid (DESIGN section 4, "Best pose").

The paper found the estimator's errors on the boundary of the reachable region, so the
recommendation prefers its interior. Each cell is scored by a lower confidence bound of
its neighbourhood::

    score = mean over the 3 x 3 neighbourhood of max(ers - kappa * std, 0)

where neighbours outside the grid or masked count as 0, and only cells whose own estimate
is positive qualify. The top-k cells by score are the candidates; near-ties (within
``tie_tolerance``) go to the cell closest to the wheelchair's current position when one is
given, else to the higher raw estimate.

Wheelchair constraints: cells outside ``allowed`` never qualify (keep-out cells are
already 0 by the masks), and with ``distance_weight`` w (1/m) the ranking score becomes
``score - w * distance to the current position``, so a nearer cell wins when it is
almost as good: a smaller ERS for easier access.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

#: Weight of the per-cell spread across trees in the lower confidence bound (unitless).
DEFAULT_KAPPA = 1.0
#: Scores closer than this are a tie (ERS units).
DEFAULT_TIE_TOLERANCE = 0.02
MAX_TOP_K = 100


@dataclass(frozen=True)
class Candidate:
    """A recommended base position (m) with its estimate, spread and ranking score."""

    x: float
    y: float
    ers: float
    std: float
    score: float
    row: int
    col: int

    def to_json(self) -> dict[str, float | int]:
        return asdict(self)


def neighbourhood_scores(
    ers: FloatArray, std: FloatArray, kappa: float = DEFAULT_KAPPA
) -> FloatArray:
    """Interior-preferring score of every cell (ny, nx); -1 where the estimate is 0."""
    lcb = np.maximum(ers - kappa * std, 0.0)
    padded = np.pad(lcb, 1, mode="constant", constant_values=0.0)
    ny, nx = ers.shape
    total = np.zeros_like(lcb)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            total += padded[dy : dy + ny, dx : dx + nx]
    score = total / 9.0
    return np.where(ers > 0.0, score, -1.0)


def recommend(
    x: Sequence[float],
    y: Sequence[float],
    ers: FloatArray,
    std: FloatArray,
    *,
    top_k: int = 5,
    current_xy: Sequence[float] | None = None,
    kappa: float = DEFAULT_KAPPA,
    tie_tolerance: float = DEFAULT_TIE_TOLERANCE,
    allowed: npt.NDArray[np.bool_] | None = None,
    distance_weight: float = 0.0,
) -> list[Candidate]:
    """Top-k base positions, best first; empty when no cell has a positive estimate
    (inside ``allowed``, a (ny, nx) mask, when given). ``distance_weight`` (1/m, >= 0)
    needs ``current_xy``; the candidates' ``score`` is the ranking score it ranked."""
    if distance_weight < 0 or not np.isfinite(distance_weight):
        raise ValueError(f"distance_weight must be finite and >= 0, got {distance_weight}")
    if distance_weight > 0 and current_xy is None:
        raise ValueError("distance_weight needs the current position")
    ers = np.asarray(ers, dtype=np.float64)
    std = np.asarray(std, dtype=np.float64)
    score = neighbourhood_scores(ers, std, kappa)
    qualifies = score >= 0.0
    if allowed is not None:
        qualifies &= np.asarray(allowed, dtype=bool)
    valid = np.flatnonzero(qualifies.ravel())
    if len(valid) == 0:
        return []
    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64)
    rows, cols = np.unravel_index(valid, ers.shape)
    s = score.ravel()[valid]
    if distance_weight > 0:
        assert current_xy is not None
        far = np.hypot(xs[cols] - float(current_xy[0]), ys[rows] - float(current_xy[1]))
        s = s - distance_weight * far
    # Quantise scores to the tie tolerance so that near-equal scores sort by the tie-break.
    bucket = -np.floor(s / tie_tolerance)
    if current_xy is not None:
        cx, cy = float(current_xy[0]), float(current_xy[1])
        tie = np.hypot(xs[cols] - cx, ys[rows] - cy)
    else:
        tie = -ers.ravel()[valid]
    order = np.lexsort((valid, tie, bucket))[: max(1, min(top_k, MAX_TOP_K))]
    return [
        Candidate(
            x=float(xs[cols[i]]),
            y=float(ys[rows[i]]),
            ers=float(ers[rows[i], cols[i]]),
            std=float(std[rows[i], cols[i]]),
            score=float(s[i]),
            row=int(rows[i]),
            col=int(cols[i]),
        )
        for i in order
    ]
