"""Verified placement: the estimate's best candidates labelled exactly, the best
reachable one recommended (issue "verified placement").

The estimator ranks cells in milliseconds; the exact labeller plans one cell in tens of
milliseconds to a second. So the top K candidates are planned exactly and ``best``
becomes the verified candidate with the highest exact ERS (ties: the higher estimate,
then the one nearer the current position; with a distance weight w the exact ERS
counts as ``ers_exact - w * distance``). When all K are exactly 0, the next K are
tried, up to 3 K in all; if every one is 0, ``best`` is null and a warning says so.
When fewer than 3 K cells are estimated reachable, the document's ``explore`` cells
(the highest of the trees' mean under the estimate's ``zero_below`` threshold) follow
the candidates: a scene whose every estimate is 0 can still have a reachable cell.

This module holds the choice only. The planning comes in as ``verify``, a callable
``(scene, cells, with_paths) -> (entries, normaliser)`` such as
:meth:`ers.exact.ExactLabeller.verify`, so the estimate layer never loads PyBullet.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from ers.scene import Scene

Cell = tuple[int, int]
VerifyFn = Callable[[Scene, list[Cell], bool], tuple[list[dict[str, Any]], int]]
#: Most candidates one request may verify (K); 3 K are planned at most.
MAX_VERIFY_TOP_K = 20
#: How many rounds of K candidates are tried when all are exactly 0.
VERIFY_ROUNDS = 3


def candidates_needed(top_k: int, verify_top_k: int) -> int:
    """Candidates the estimate must rank so that verification has enough to try."""
    return max(top_k, VERIFY_ROUNDS * verify_top_k)


def apply_verification(
    doc: dict[str, Any],
    scene: Scene,
    verify_top_k: int,
    verify: VerifyFn,
    *,
    with_paths: bool = False,
    current_xy: Sequence[float] | None = None,
    top_k: int,
    distance_weight: float = 0.0,
) -> None:
    """Verify ``doc``'s candidates (an estimate document) in place: adds ``verified``,
    replaces ``best`` and trims ``candidates`` to ``top_k``."""
    cands = list(doc["candidates"])
    doc["candidates"] = cands[:top_k]
    cands += doc.pop("explore", [])
    if verify_top_k <= 0:
        return
    verified: list[dict[str, Any]] = []
    for start in range(0, min(len(cands), VERIFY_ROUNDS * verify_top_k), verify_top_k):
        batch = cands[start : start + verify_top_k]
        cells = [(int(c["row"]), int(c["col"])) for c in batch]
        entries, normaliser = verify(scene, cells, with_paths)
        for cand, entry in zip(batch, entries, strict=True):
            verified.append(
                {
                    "x": cand["x"],
                    "y": cand["y"],
                    "row": entry["row"],
                    "col": entry["col"],
                    "ers_estimate": cand["ers"],
                    "ers_exact": round(entry["cdgt"] / normaliser, 6),
                    "cdgt": entry["cdgt"],
                    "mask": entry["mask"],
                    "directions_reached": entry["directions_reached"],
                    **({"paths": entry["paths"]} if with_paths else {}),
                }
            )
        if any(v["ers_exact"] > 0 for v in verified):
            break
    doc["verified"] = verified
    reachable = [v for v in verified if v["ers_exact"] > 0]
    if not reachable:
        doc["best"] = None
        doc["warnings"] = [
            *doc.get("warnings", []),
            f"none of the {len(verified)} best candidates can reach the target exactly "
            "(exact ERS 0 at each): no base position is recommended; move an obstacle or "
            "the wheelchair's region"
            if verified
            else "nothing is estimated reachable, so there was nothing to verify",
        ]
        return

    def rank(v: dict[str, Any]) -> tuple[float, float, float]:
        dist = 0.0 if current_xy is None else math.dist((v["x"], v["y"]), current_xy)
        # with a distance weight (1/m), a nearer cell that is almost as good wins
        return (v["ers_exact"] - distance_weight * dist, v["ers_estimate"], -dist)

    top = max(reachable, key=rank)
    doc["best"] = {
        "x": top["x"],
        "y": top["y"],
        "ers": top["ers_estimate"],
        "verified": True,
        "ers_exact": top["ers_exact"],
    }
