"""Request and response models of the HTTP API (the contract, kept apart from storage)."""

from __future__ import annotations

import math
from datetime import UTC, datetime
from enum import StrEnum
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator
from pydantic.config import JsonDict
from pydantic_core import PydanticCustomError

from ers.estimate.document import DEFAULT_TOP_K
from ers.estimate.placement import MAX_TOP_K
from ers.estimate.verification import MAX_VERIFY_TOP_K
from ers.labeljobs import LabelState
from ers.scene import MAX_POSITION_M, Scene, Vec2

#: Largest distance weight (1/m): 10 ERS per metre already ranks by distance alone.
MAX_DISTANCE_WEIGHT = 10.0


def utc_time(value: str | datetime | None) -> datetime | None:
    """A stored timestamp (ISO 8601 text or a datetime; naive means UTC) as an aware UTC
    datetime, serialised as RFC 3339; None when absent or unreadable."""
    if value is None or value == "":
        return None
    if isinstance(value, str):
        try:
            value = datetime.fromisoformat(value)
        except ValueError:
            return None
    return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


# --- estimate ---------------------------------------------------------------------------


class VerifyRequest(BaseModel):
    """Plan the best candidates exactly (same labeller and seeds as ``ers label``)."""

    model_config = ConfigDict(extra="forbid", strict=True)

    top_k: Annotated[int, Field(ge=0, le=MAX_VERIFY_TOP_K)] = Field(
        default=0,
        description="candidates to plan exactly (0: off); up to 3 x this many "
        "when the first ones are all unreachable",
    )
    paths: bool = Field(default=False, description="include the joint-space paths")


class EstimateRequest(Scene):
    """A scene (target, obstacles, table, base_z, grid) plus where the wheelchair is now.

    Strict like :class:`ers.scene.Scene`: unknown fields, NaN and Infinity are refused.
    """

    current_position: Vec2 | None = None  # m, (x, y) of the wheelchair's arm base now
    top_k: Annotated[int, Field(ge=1, le=MAX_TOP_K)] = DEFAULT_TOP_K
    verify: VerifyRequest | None = None
    advice: bool = Field(
        default=False, description="add `advice`: the estimate without each obstacle in turn"
    )
    distance_weight: Annotated[float, Field(ge=0.0, le=MAX_DISTANCE_WEIGHT)] = Field(
        default=0.0,
        description="1/m: rank cells by score - distance_weight x distance to "
        "`current_position` (needs it), so a nearer cell wins when it is almost as good",
    )

    @field_validator("distance_weight")
    @classmethod
    def _weight_needs_position(cls, value: float, info: ValidationInfo) -> float:
        if value > 0 and info.data.get("current_position") is None:
            raise PydanticCustomError(
                "distance_weight_needs_position",
                "distance_weight needs current_position (the wheelchair's x, y now, m): "
                "set it, or set distance_weight to 0",
            )
        return value

    @field_validator("current_position")
    @classmethod
    def _position_in_range(cls, value: tuple[float, float] | None) -> tuple[float, float] | None:
        if value is not None and math.hypot(*value) > MAX_POSITION_M:
            raise PydanticCustomError(
                "position_too_far",
                "position is more than {limit} m from the origin",
                {"limit": MAX_POSITION_M},
            )
        return value

    def to_scene(self) -> Scene:
        """The scene part (already validated by this model's own validators)."""
        # every field of the scene, whatever it gains (a list of them here once dropped
        # the wheelchair)
        return Scene.model_construct(**{name: getattr(self, name) for name in Scene.model_fields})


HEADING_DESCRIPTION = (
    "the wheelchair's heading at this base (rad from +x, its forward direction); only "
    "when the scene has a wheelchair"
)


class BestPose(BaseModel):
    x: float = Field(description="m")
    y: float = Field(description="m")
    ers: float = Field(description="estimated ERS")
    heading: float | None = Field(default=None, description=HEADING_DESCRIPTION)
    verified: bool = Field(default=False, description="planned exactly (verify.top_k > 0)")
    ers_exact: float | None = Field(default=None, description="exact ERS when verified")


class PlannedPath(BaseModel):
    waypoints: list[list[float]] = Field(
        description="joint configurations (rad, 6 each) from the start configuration to "
        "the grasp, collision-free when re-checked at 0.005 rad"
    )
    goal_hand_pose: list[list[float]] = Field(
        description="4 x 4 pose of the end effector at the last waypoint (m), in the arm's "
        "link_base frame (origin at the base cell, height base_z, yaw 0)"
    )


class VerifiedCandidate(BaseModel):
    x: float = Field(description="m")
    y: float = Field(description="m")
    row: int
    col: int
    ers_estimate: float
    ers_exact: float = Field(description="cdgt / normaliser, as ers label gives it")
    cdgt: int = Field(description="approach directions reached, of 17")
    mask: int = Field(description="bit k: direction k reached (see ers label's directions)")
    directions_reached: list[int]
    paths: dict[str, PlannedPath] | None = Field(
        default=None, description="per reached direction (key: its index), with verify.paths"
    )


class Candidate(BaseModel):
    x: float = Field(description="m")
    y: float = Field(description="m")
    ers: float
    std: float
    score: float
    row: int
    col: int
    heading: float | None = Field(default=None, description=HEADING_DESCRIPTION)


class XY(BaseModel):
    x: float = Field(description="m")
    y: float = Field(description="m")


class Advice(BaseModel):
    obstacle: int = Field(description="index in the scene's obstacles")
    max_ers_without: float = Field(description="best estimated ERS with it removed")
    best_without: XY | None = Field(description="recommended base with it removed")


class EstimateResponse(BaseModel):
    x: list[float] = Field(description="cell-centre x coordinates (m), nx values")
    y: list[float] = Field(description="cell-centre y coordinates (m), ny values")
    ers: list[list[float]] = Field(description="estimated ERS, ny rows of nx values")
    std: list[list[float]] = Field(description="spread across trees, ny rows of nx values")
    best: BestPose | None = Field(description="recommended base position; null if none")
    candidates: list[Candidate] = Field(description="top-k base positions, best first")
    model_version: str | None
    elapsed_ms: float = Field(description="estimation time (ms)")
    warnings: list[str]
    verified: list[VerifiedCandidate] | None = Field(
        default=None, description="the candidates planned exactly (with verify.top_k > 0)"
    )
    advice: list[Advice] | None = Field(
        default=None, description="with advice: true, the most helpful obstacle removal first"
    )
    heading: list[list[float | None]] | None = Field(
        default=None,
        description="with a wheelchair: the chair's heading at each cell (rad from +x, ny rows "
        "of nx; of a list of headings the first at which its footprint fits; null where it "
        "fits at none)",
    )


# --- labels -----------------------------------------------------------------------------

LABEL_ID_EXAMPLE = "0123456789abcdef0123456789abcdef"
#: Examples of the label answers (in the OpenAPI document; a test validates each).
LABEL_EXAMPLES: dict[str, JsonDict] = {
    "accepted": {"id": LABEL_ID_EXAMPLE, "status": "queued"},
    "started": {
        "id": LABEL_ID_EXAMPLE,
        "status": "started",
        "progress": {"cells_done": 96, "cells_total": 400, "fraction": 0.24},
        "created": "2026-12-20T10:12:03Z",
    },
    "failed": {
        "id": LABEL_ID_EXAMPLE,
        "status": "failed",
        "progress": {"cells_done": 380, "cells_total": 400, "fraction": 0.95},
        "created": "2026-12-20T10:12:03Z",
        "error": "chunk r004-005 failed after 3 retries: PlanningError: ...",
    },
    "list": {
        "labels": [
            {"id": LABEL_ID_EXAMPLE, "obstacle_count": 3, "created": "2026-12-20T10:12:03Z"}
        ],
        "next_cursor": None,
    },
}
# LabelState (the wire state both the service and the workers use) is ers.labeljobs'.


class LabelAccepted(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [LABEL_EXAMPLES["accepted"]]})

    id: str
    status: LabelState


class Progress(BaseModel):
    cells_done: int
    cells_total: int
    fraction: float


class ApproachDirection(BaseModel):
    bit: int = Field(description="bit of this direction in `mask`")
    name: str = Field(description="e.g. -x-y-z: the components of the approach vector")
    vector: list[float] = Field(description="unit approach vector (x, y, z) in the scene frame")


class LabelProvenance(BaseModel):
    """How the label was made (more keys may appear)."""

    model_config = ConfigDict(extra="allow")

    code_version: str
    labeller_version: str
    arm_model_hash: str | None = Field(default=None, description="sha256 of the arm (URDF)")
    seed: int | None = Field(default=None, description="planner seed")
    scene_digest: str | None = Field(default=None, description="sha256 of the scene JSON")
    budget: dict[str, float] = Field(
        default_factory=dict, description="planner budget (counts, rad)"
    )
    stats: dict[str, int] = Field(
        default_factory=dict, description="counters of the search (cells, checks, ...)"
    )
    seconds: float | None = Field(default=None, description="wall time of the labelling (s)")


class ExactLabel(BaseModel):
    """An exact label, as `ers label` writes it (DESIGN section 3)."""

    model_config = ConfigDict(extra="allow")

    scene: Scene = Field(description="the labelled scene, grid included")
    x: list[float] = Field(description="cell-centre x coordinates (m), nx values")
    y: list[float] = Field(description="cell-centre y coordinates (m), ny values")
    ers: list[list[float]] = Field(description="exact ERS = cdgt / normaliser, clipped to 1")
    cdgt: list[list[int]] = Field(description="approach directions reached per cell, of 17")
    mask: list[list[int]] = Field(description="per cell, bit k set: direction k reached")
    normaliser: int = Field(description="the obstacle-free maximum CDGT")
    directions: list[ApproachDirection]
    provenance: LabelProvenance


class LabelStatus(BaseModel):
    model_config = ConfigDict(
        json_schema_extra={"examples": [LABEL_EXAMPLES["started"], LABEL_EXAMPLES["failed"]]}
    )

    id: str
    status: LabelState
    progress: Progress
    created: datetime | None = Field(default=None, description="UTC (RFC 3339)")
    error: str | None = Field(default=None, description="why it failed (status failed)")
    result: ExactLabel | None = Field(
        default=None, description="the exact label, as `ers label` writes it (status finished)"
    )


class LabelSummary(BaseModel):
    id: str
    obstacle_count: int
    created: datetime = Field(description="UTC (RFC 3339)")


class LabelList(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [LABEL_EXAMPLES["list"]]})

    labels: list[LabelSummary] = Field(description="oldest first")
    next_cursor: str | None = Field(
        default=None, description="pass as `cursor` for the next page; null on the last page"
    )


# --- jobs and models --------------------------------------------------------------------


class RetrainRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    activation: Annotated[
        str,
        Field(
            pattern="^(if_not_worse|always|never)$",
            description="activate the new version: if not worse than the active (default), "
            "always, or never",
        ),
    ] = "if_not_worse"


# A job's state on the wire, in the labels' words (``cancelled``, not RQ's ``canceled``
# or ``stopped``); service.queue maps RQ's statuses to it. No docstring: it would become
# the schema's description.
class JobState(StrEnum):
    QUEUED = "queued"
    STARTED = "started"
    FINISHED = "finished"
    FAILED = "failed"
    CANCELLED = "cancelled"


# What a job does (instead of the function the workers run it with).
class JobKind(StrEnum):
    RETRAIN = "retrain"
    LABEL_CHUNK = "label_chunk"
    LABEL_MERGE = "label_merge"


#: (FastAPI leaves out the nulls of examples: none here stands for a required field.)
METRICS_EXAMPLE: JsonDict = {
    "scenes": 40,
    "mean_are": 0.061,
    "are_by_obstacles": {"1": 0.042, "3": 0.07},
    "scenes_by_obstacles": {"1": 20, "3": 20},
    "type2_rate": 0.012,
    "type3_rate": 0.021,
    "pose_success": 0.975,
    "mean_regret": 0.034,
}
JOB_ID_EXAMPLE = "retrain-5c0b8a4e9f2d4c71a3e6b0d9f1c2a7e4"
MODEL_VERSION_EXAMPLE = "v0002-20261220T101500Z-3f9a1c2e"


class JobAccepted(BaseModel):
    model_config = ConfigDict(
        json_schema_extra={"examples": [{"id": JOB_ID_EXAMPLE, "status": "queued"}]}
    )

    id: str
    status: JobState


class EvaluationMetrics(BaseModel):
    """A model's accuracy on the held-out scenes (DESIGN section 5)."""

    model_config = ConfigDict(extra="allow")

    scenes: int
    mean_are: float = Field(description="mean over scenes of the average relevant error")
    are_by_obstacles: dict[str, float] = Field(description="obstacle count -> mean ARE")
    scenes_by_obstacles: dict[str, int] = Field(description="obstacle count -> scenes")
    type2_rate: float = Field(description="cells act > 0, est = 0, over P")
    type3_rate: float = Field(description="cells act = 0, est > 0, over P")
    pose_success: float = Field(description="scenes whose recommended pose has ERS_act > 0")
    mean_regret: float = Field(description="mean of max ERS_act - ERS_act at the pose")


class ModelMetrics(EvaluationMetrics):
    baseline: EvaluationMetrics | None = Field(
        default=None, description="the same metrics of the obstacle-free baseline"
    )


class ModelFields(BaseModel):
    """What a model version was trained on and how well it did (more keys may appear)."""

    model_config = ConfigDict(extra="allow")

    training_scenes: int | None = None
    training_examples: int | None = None
    training_datasets: dict[str, str] = Field(
        default_factory=dict, description="dataset folder name -> sha256 of its contents"
    )
    evaluation_dataset: dict[str, str] = Field(
        default_factory=dict, description="evaluation folder name -> sha256"
    )
    n_estimators: int | None = None
    feature_set_version: str | None = None
    feature_names: list[str] = Field(default_factory=list)
    labeller_versions: list[str] = Field(default_factory=list)
    metrics: ModelMetrics | None = Field(
        default=None, description="on the evaluation dataset; null when there was none"
    )


class RetrainResult(BaseModel):
    version: str = Field(description="the new model version")
    activated: bool
    reason: str = Field(description="why it was (not) activated")
    metrics: ModelMetrics | None
    seconds: float | None = Field(
        default=None, description="wall time (s); null when recovered from the store"
    )


class LabelJobResult(BaseModel):
    """The result of one labelling job (a chunk of rows, or the merge)."""

    model_config = ConfigDict(extra="allow")

    label_id: str
    chunk: str | None = Field(default=None, description="chunk id (chunk jobs)")
    cells: int | None = None
    seconds: float | None = None
    status: str | None = Field(default=None, description="finished or failed (merge jobs)")
    error: str | None = None


class JobInfo(BaseModel):
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "id": JOB_ID_EXAMPLE,
                    "kind": "retrain",
                    "status": "finished",
                    "enqueued_at": "2026-12-20T10:12:03Z",
                    "started_at": "2026-12-20T10:12:04Z",
                    "ended_at": "2026-12-20T10:13:26Z",
                    "progress": None,
                    "result": {
                        "version": MODEL_VERSION_EXAMPLE,
                        "activated": True,
                        "reason": "not worse than the active version on datasets/eval",
                        "metrics": METRICS_EXAMPLE,
                        "seconds": 81.4,
                    },
                    "error": None,
                },
            ]
        }
    )

    id: str
    kind: JobKind | None = Field(default=None, description="what the job does")
    status: JobState = Field(
        description="queued (waiting, for a worker or for the jobs it depends on), "
        "started, finished, failed or cancelled"
    )
    enqueued_at: datetime | None = Field(description="UTC (RFC 3339)")
    started_at: datetime | None = Field(description="UTC (RFC 3339)")
    ended_at: datetime | None = Field(description="UTC (RFC 3339)")
    progress: str | None = None
    result: RetrainResult | LabelJobResult | None = Field(
        default=None, description="a retrain's outcome, or a labelling job's (status finished)"
    )
    error: str | None = None


MODEL_EXAMPLE: JsonDict = {
    "version": MODEL_VERSION_EXAMPLE,
    "arm": "jaco2",
    "created": "2026-12-20T10:13:25Z",
    "sha256": "9f2c" + "0" * 60,
    "size_bytes": 1843212,
    "active": True,
    "fields": {
        "training_scenes": 120,
        "training_examples": 48000,
        "training_datasets": {"datasets/train": "5d1e" + "0" * 60},
        "evaluation_dataset": {"datasets/eval": "77ab" + "0" * 60},
        "n_estimators": 200,
        "feature_set_version": "5",
        "labeller_versions": ["6"],
        "metrics": METRICS_EXAMPLE,
    },
}


class ModelInfo(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [MODEL_EXAMPLE]})

    version: str
    arm: str
    created: datetime = Field(description="UTC (RFC 3339)")
    sha256: str
    size_bytes: int
    active: bool
    fields: ModelFields = Field(description="training data, features, metrics, ...")


class ModelList(BaseModel):
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [{"active": MODEL_VERSION_EXAMPLE, "models": [MODEL_EXAMPLE]}]
        }
    )

    active: str | None
    models: list[ModelInfo]


# --- errors -----------------------------------------------------------------------------


class FieldError(BaseModel):
    field: str = Field(
        description="dotted path of the offending field, e.g. obstacles.0.size; "
        "(body) when the body as a whole is wrong"
    )
    message: str
    position: int | None = Field(
        default=None, description="a body that is not JSON: the character where it broke"
    )


class ErrorBody(BaseModel):
    """Body of every error response, ``application/problem+json`` (RFC 9457; see
    :mod:`service.errors`)."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "type": "urn:ers:problem:invalid_request",
                    "title": "Unprocessable Content",
                    "status": 422,
                    "error": "invalid_request",
                    "detail": "invalid request: obstacles.0.size.0: Input should be greater than 0",
                    "errors": [
                        {"field": "obstacles.0.size.0", "message": "Input should be greater than 0"}
                    ],
                },
                {
                    "type": "urn:ers:problem:not_found",
                    "title": "Not Found",
                    "status": 404,
                    "error": "not_found",
                    "detail": "no label '0123456789abcdef0123456789abcdef'",
                },
            ]
        }
    )

    type: str = Field(description="urn:ers:problem:<error>, a URI naming the problem type")
    title: str = Field(description="the HTTP status phrase")
    status: int = Field(description="the HTTP status code")
    error: str = Field(description="stable error code, e.g. invalid_request, not_found")
    detail: str = Field(description="what went wrong and what to do")
    errors: list[FieldError] | None = Field(default=None, description="422 only")


class NotReady(ErrorBody):
    """The 503 of ``/readyz``: a problem document (error ``not_ready``) that also names
    every check and its state."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "type": "urn:ers:problem:not_ready",
                    "title": "Service Unavailable",
                    "status": 503,
                    "error": "not_ready",
                    "detail": "not ready: model: no active model; retrain or activate one",
                    "checks": {"model": "no active model; retrain or activate one", "redis": "ok"},
                }
            ]
        }
    )

    checks: dict[str, str] = Field(
        description="check -> 'ok ...' or why not (model, redis, verify)"
    )


class Health(BaseModel):
    status: str
    checks: dict[str, str] = {}
