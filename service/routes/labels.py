"""The label routes: queue a scene for exact labelling on the workers, poll, cancel, list."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated

from fastapi import APIRouter, Body, Header, Query, Request, Response, status
from fastapi.exceptions import RequestValidationError

from ers.labeljobs import LabelState
from ers.scene import Scene
from service.deps import JobsDep, JsonBody, LabelToken, StateDep, require_home_clear
from service.errors import NotFound
from service.negotiation import etag_json
from service.pagination import BadCursor
from service.responses import (
    COMMON_ERRORS,
    ETAG_HEADERS,
    JSON_BODY_ERRORS,
    LABEL_TOKEN_ERRORS,
    LOCATION_HEADER,
    NOT_MODIFIED,
    POST_ERRORS,
    QUEUE_ERRORS,
    SCENE_ERRORS,
    error_response,
    invalid,
    not_found,
)
from service.schemas import LabelAccepted, LabelList, LabelStatus, LabelSummary, utc_time

MAX_PAGE = 500  # labels per page at most
#: Shown for a stored timestamp that cannot be read (never expected; not a 500).
EPOCH = datetime(1970, 1, 1, tzinfo=UTC)

router = APIRouter(responses=COMMON_ERRORS)


@router.post(
    "/v1/labels",
    name="create_label",
    tags=["labels"],
    status_code=status.HTTP_202_ACCEPTED,
    dependencies=[LabelToken, JsonBody],
    response_model=LabelAccepted,
    responses={
        **POST_ERRORS,
        **JSON_BODY_ERRORS,
        **SCENE_ERRORS,
        **QUEUE_ERRORS,
        202: {"headers": {"Location": LOCATION_HEADER}},
        **LABEL_TOKEN_ERRORS,
        429: error_response(
            "more than ERS_MAX_QUEUED_CELLS cells would wait (Retry-After: 30), or more "
            "than ERS_MAX_REQUESTS_PER_CLIENT requests in flight from this client "
            "(Retry-After: 1); nothing was queued and the Idempotency-Key is not used up",
            429,
            "too_many_requests",
            "200400 cells would wait for the labelling workers, more than "
            "ERS_MAX_QUEUED_CELLS (200000); retry later",
            retry_after=True,
        ),
    },
    summary="Queue a scene for exact labelling on the workers",
    # the label token is needed only when the service sets one: no credential also works
    openapi_extra={"security": [{}]},  # appended to FastAPI's [{"LabelToken": []}]
)
def create_label(
    state: StateDep,
    jobs: JobsDep,
    scene: Annotated[Scene, Body()],
    response: Response,
    idempotency_key: Annotated[
        str | None,
        Header(
            min_length=1,
            max_length=255,
            pattern=r"^[\x21-\x7e]+$",
            description="the same key and scene within 24 h give the same label id "
            "(nothing queued twice); the same key with another scene: 422",
        ),
    ] = None,
) -> LabelAccepted:
    cells = scene.grid.nx * scene.grid.ny
    limit = state.settings.max_label_cells
    if cells > limit:
        raise RequestValidationError(
            [
                {
                    "loc": ("body", "grid"),
                    "msg": f"{scene.grid.nx} x {scene.grid.ny} = {cells} cells is more than "
                    f"one label may ask for ({limit}, ERS_MAX_LABEL_CELLS); split the grid",
                    "type": "too_many_cells",
                }
            ]
        )
    require_home_clear(scene)
    label_id, replayed = jobs.submit_label(scene, idempotency_key)
    response.headers["Location"] = f"/v1/labels/{label_id}"
    if replayed:
        response.headers["Idempotent-Replayed"] = "true"
        try:
            current = jobs.label_status(label_id).status
        except NotFound:  # the first request with this key is still queueing it
            current = LabelState.QUEUED
        return LabelAccepted(id=label_id, status=current)
    return LabelAccepted(id=label_id, status=LabelState.QUEUED)


@router.delete(
    "/v1/labels/{label_id}",
    name="cancel_label",
    tags=["labels"],
    dependencies=[LabelToken],
    response_model=LabelStatus,
    responses={
        **QUEUE_ERRORS,
        **LABEL_TOKEN_ERRORS,
        **not_found("unknown label id", "no label '0123456789abcdef0123456789abcdef'"),
        409: error_response(
            "the label already finished or failed",
            409,
            "conflict",
            "label 0123456789abcdef0123456789abcdef already finished; nothing to cancel",
        ),
    },
    summary="Cancel a queued or started label (its chunks leave the queue, a running "
    "one is stopped); cancelling twice is a no-op",
    openapi_extra={"security": [{}]},
)
def cancel_label(jobs: JobsDep, label_id: str) -> LabelStatus:
    return jobs.cancel_label(label_id)


@router.get(
    "/v1/labels",
    name="list_labels",
    tags=["labels"],
    response_model=LabelList,
    responses=invalid(
        "`limit` out of range, or a `cursor` that this service did not make",
        "cursor",
        "the cursor was altered or made by another service",
    ),
    summary="Labelled scenes in the dataset store, oldest first, a page at a time",
)
def list_labels(
    state: StateDep,
    limit: Annotated[int, Query(ge=1, le=MAX_PAGE, description="labels per page")] = 100,
    cursor: Annotated[
        str | None,
        Query(max_length=1000, description="`next_cursor` of the previous page (opaque)"),
    ] = None,
) -> LabelList:
    after = None
    if cursor is not None:
        try:
            after = state.cursors.decode(cursor)
        except BadCursor as exc:
            raise RequestValidationError(
                [{"loc": ("query", "cursor"), "msg": str(exc), "type": "bad_cursor"}]
            ) from None
    page, more = state.labels.page(limit, after)
    return LabelList(
        labels=[
            LabelSummary(
                id=s.id, obstacle_count=s.obstacle_count, created=utc_time(s.created) or EPOCH
            )
            for s in page
        ],
        next_cursor=state.cursors.encode(page[-1].created, page[-1].id) if more else None,
    )


@router.get(
    "/v1/labels/{label_id}",
    name="get_label",
    tags=["labels"],
    response_model=LabelStatus,
    responses={
        200: {"headers": ETAG_HEADERS},
        **NOT_MODIFIED,
        **not_found("unknown label id", "no label '0123456789abcdef0123456789abcdef'"),
        **QUEUE_ERRORS,
    },
    summary="Status, progress and (when finished) the exact label; a finished label never "
    "changes, so its ETag with If-None-Match saves re-reading it",
)
def get_label(request: Request, jobs: JobsDep, label_id: str) -> Response:
    return etag_json(request, jobs.label_status(label_id))
