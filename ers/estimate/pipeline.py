"""The estimate flow, once: candidates -> document -> verification -> advice.

``POST /v1/estimate`` (:mod:`service.routes.estimate`) and ``ers estimate``
(:mod:`ers_cli.estimate`) both call :func:`estimate_flow`; each keeps only what is its
own (the service its response caches and PNG negotiation, the command line its files
and messages). The exact verification comes in as a callable (``verify``, see
:func:`ers.estimate.verification.apply_verification`), so this module loads neither
PyBullet nor OMPL.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from ers.estimate.advice import obstacle_advice
from ers.estimate.document import DEFAULT_TOP_K, estimate_document
from ers.estimate.estimator import ErsEstimator, Estimate
from ers.estimate.verification import (
    VERIFY_ROUNDS,
    VerifyFn,
    apply_verification,
    candidates_needed,
)
from ers.robot.home import check_home
from ers.scene import Scene


def estimate_flow(
    estimator: ErsEstimator,
    scene: Scene,
    *,
    model_version: str | None,
    top_k: int = DEFAULT_TOP_K,
    current_xy: Sequence[float] | None = None,
    distance_weight: float = 0.0,
    verify_top_k: int = 0,
    verify: VerifyFn | None = None,
    with_paths: bool = False,
    advice: bool = False,
    precomputed: Estimate | None = None,
    started: float | None = None,
    time_verification: bool = False,
) -> dict[str, Any]:
    """The estimate document of ``scene``: ranked candidates, then (``verify_top_k`` > 0)
    the best ones planned exactly by ``verify`` and ``best`` the best verified one, then
    (``advice``) the obstacles ranked by how much removing each would help.

    ``precomputed`` is the grid's estimate when the caller keeps them by scene;
    ``started`` (a :func:`time.perf_counter` value) makes ``elapsed_ms`` count from then,
    the grid's time included, instead of from the document's own start;
    ``time_verification`` adds ``verify_ms``, the verification's wall time.
    """
    if verify_top_k > 0 and verify is None:
        raise ValueError("verify_top_k > 0 needs a verify callable")
    check_home(scene)
    doc = estimate_document(
        estimator,
        scene,
        precomputed=precomputed,
        top_k=candidates_needed(top_k, verify_top_k),
        current_xy=current_xy,
        model_version=model_version,
        distance_weight=distance_weight,
        explore=VERIFY_ROUNDS * verify_top_k,
    )
    if started is not None:
        doc["elapsed_ms"] = round(1e3 * (time.perf_counter() - started), 3)
    t0 = time.perf_counter()
    apply_verification(
        doc,
        scene,
        verify_top_k,
        verify if verify is not None else _never,
        with_paths=with_paths,
        current_xy=current_xy,
        top_k=top_k,
        distance_weight=distance_weight,
    )
    if time_verification and verify_top_k > 0:
        doc["verify_ms"] = round(1e3 * (time.perf_counter() - t0), 1)
    if advice:
        doc["advice"] = obstacle_advice(estimator, scene)
    return doc


def _never(
    scene: Scene, cells: list[tuple[int, int]], with_paths: bool
) -> tuple[list[dict[str, Any]], int]:
    raise AssertionError("apply_verification plans nothing when verify_top_k is 0")
