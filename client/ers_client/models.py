"""Typed answers of the ERS service (mirrors ``openapi/openapi.json``; a test checks it).

Units: metres for positions, ERS in [0, 1]. Unknown fields sent by a newer service are
kept, not refused, so an older client keeps working.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict


class _Model(BaseModel):
    model_config = ConfigDict(extra="allow", frozen=True)


class BestPose(_Model):
    x: float  # m
    y: float  # m
    ers: float  # estimated
    verified: bool = False  # planned exactly (estimate(..., verify=K))
    ers_exact: float | None = None
    heading: float | None = None  # rad, the wheelchair's forward direction (with a chair)


class PlannedPath(_Model):
    waypoints: list[list[float]]  # rad, 6 per configuration, start first
    goal_hand_pose: list[list[float]]  # 4 x 4, m, arm link_base frame


class VerifiedCandidate(_Model):
    x: float  # m
    y: float  # m
    row: int
    col: int
    ers_estimate: float
    ers_exact: float
    cdgt: int
    mask: int
    directions_reached: list[int]
    paths: dict[str, PlannedPath] | None = None


class Candidate(_Model):
    x: float  # m
    y: float  # m
    ers: float
    std: float
    score: float
    row: int
    col: int
    heading: float | None = None  # rad, the wheelchair's forward direction (with a chair)


class XY(_Model):
    x: float  # m
    y: float  # m


class Advice(_Model):
    obstacle: int  # index in the scene's obstacles
    max_ers_without: float
    best_without: XY | None


class Estimate(_Model):
    """The estimated ERS grid: ``ers[row][col]`` is the cell at ``(x[col], y[row])``."""

    x: list[float]
    y: list[float]
    ers: list[list[float]]
    std: list[list[float]]
    best: BestPose | None
    candidates: list[Candidate]
    model_version: str | None
    elapsed_ms: float
    warnings: list[str]
    verified: list[VerifiedCandidate] | None = None
    advice: list[Advice] | None = None
    heading: list[list[float | None]] | None = None  # rad per cell, with a wheelchair

    def to_numpy(self) -> dict[str, Any]:
        """``x``, ``y``, ``ers`` and ``std`` as numpy arrays (needs numpy installed)."""
        try:
            import numpy as np
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError("to_numpy needs numpy: pip install 'ers-client[numpy]'") from exc
        return {
            "x": np.asarray(self.x),
            "y": np.asarray(self.y),
            "ers": np.asarray(self.ers),
            "std": np.asarray(self.std),
        }


class Progress(_Model):
    cells_done: int
    cells_total: int
    fraction: float


class Label(_Model):
    """An exact labelling job; ``result`` is the label document once ``finished``."""

    id: str
    status: str  # queued, started, finished, failed, cancelled
    progress: Progress | None = None
    created: str | None = None
    error: str | None = None
    result: dict[str, Any] | None = None

    @property
    def done(self) -> bool:
        return self.status in ("finished", "failed", "cancelled")


class LabelSummary(_Model):
    id: str
    obstacle_count: int
    created: str


class Job(_Model):
    """A retrain or labelling job; ``status`` in the labels' words."""

    id: str
    status: str  # queued, started, finished, failed, cancelled
    kind: str | None = None  # retrain, label_chunk, label_merge
    enqueued_at: str | None = None
    started_at: str | None = None
    ended_at: str | None = None
    progress: str | None = None
    result: Any = None
    error: str | None = None

    @property
    def done(self) -> bool:
        return self.status in ("finished", "failed", "cancelled")


class ModelInfo(_Model):
    version: str
    arm: str
    created: str
    sha256: str
    size_bytes: int
    active: bool
    fields: dict[str, Any]


class ModelList(_Model):
    active: str | None
    models: list[ModelInfo]


class Health(_Model):
    status: str
    checks: dict[str, str] = {}
