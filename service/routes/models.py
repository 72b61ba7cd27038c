"""The model routes: the model store's versions, activation and rollback, retraining
and its job, and the admin token check.
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Body, Request, Response, status

from model_store import Manifest
from service.deps import Admin, JobsDep, StateDep
from service.errors import NotFound
from service.negotiation import etag_json
from service.responses import (
    ADMIN_ERRORS,
    COMMON_ERRORS,
    ETAG_HEADERS,
    LOCATION_HEADER,
    NOT_MODIFIED,
    POST_ERRORS,
    QUEUE_ERRORS,
    error_response,
    invalid,
    not_found,
)
from service.schemas import (
    Health,
    JobAccepted,
    JobInfo,
    JobState,
    ModelFields,
    ModelInfo,
    ModelList,
    RetrainRequest,
    utc_time,
)

#: Shown for a stored timestamp that cannot be read (never expected; not a 500).
EPOCH = datetime(1970, 1, 1, tzinfo=UTC)
DEFAULT_RETRAIN = RetrainRequest()

router = APIRouter(responses=COMMON_ERRORS)


# --- jobs and models --------------------------------------------------------------------
@router.post(
    "/v1/admin/retrain",
    name="retrain",
    tags=["admin"],
    status_code=status.HTTP_202_ACCEPTED,
    dependencies=[Admin],
    response_model=JobAccepted,
    responses={
        202: {"headers": {"Location": LOCATION_HEADER}},
        **POST_ERRORS,
        **invalid(
            "a body that is not a RetrainRequest",
            "activation",
            "String should match pattern '^(if_not_worse|always|never)$'",
        ),
        **ADMIN_ERRORS,
        **QUEUE_ERRORS,
    },
    summary="Queue retraining on the datasets plus the labels store",
)
def retrain(
    jobs: JobsDep,
    response: Response,
    # optional, but not nullable: a RetrainRequest or no body at all (generated clients
    # then omit it instead of sending null)
    body: Annotated[RetrainRequest, Body()] = DEFAULT_RETRAIN,
) -> JobAccepted:
    activation = body.activation
    job_id = jobs.submit_retrain(activation)
    response.headers["Location"] = f"/v1/jobs/{job_id}"
    return JobAccepted(id=job_id, status=JobState.QUEUED)


@router.get(
    "/v1/jobs/{job_id}",
    name="get_job",
    tags=["jobs"],
    response_model=JobInfo,
    responses={**not_found("unknown job id", "no job 'retrain-1'"), **QUEUE_ERRORS},
    summary="Status and result of a queued job",
)
def get_job(jobs: JobsDep, job_id: str) -> JobInfo:
    return jobs.job_info(job_id)


#: Manifest fields whose keys are dataset folders (absolute paths on the training host).
_DATASET_KEYS = ("training_datasets", "evaluation_dataset")


def public_fields(fields: dict[str, Any]) -> dict[str, Any]:
    """A manifest's fields without the training host's absolute paths: dataset folders
    are named by their last two path components (e.g. ``datasets/train``)."""
    out = dict(fields)
    for key in _DATASET_KEYS:
        value = out.get(key)
        if isinstance(value, dict):
            out[key] = {"/".join(Path(k).parts[-2:]): v for k, v in value.items()}
    return out


def _model_info(manifest: Manifest, active: str | None) -> ModelInfo:
    return ModelInfo(
        version=manifest.version,
        arm=manifest.arm,
        created=utc_time(manifest.created) or EPOCH,
        sha256=manifest.sha256,
        size_bytes=manifest.size_bytes,
        active=manifest.version == active,
        fields=ModelFields.model_validate(public_fields(dict(manifest.fields))),
    )


@router.get("/v1/models", name="list_models", tags=["models"], response_model=ModelList)
def list_models(state: StateDep) -> ModelList:
    active = state.store.active_version()
    return ModelList(
        active=active, models=[_model_info(m, active) for m in state.store.list_versions()]
    )


@router.get(
    "/v1/models/active",
    name="get_active_model",
    tags=["models"],
    response_model=ModelInfo,
    responses={
        200: {"headers": ETAG_HEADERS},
        **NOT_MODIFIED,
        **not_found("no active model", "no active model; retrain or activate one"),
    },
)
def get_active_model(request: Request, state: StateDep) -> Response:
    active = state.store.active_version()
    if active is None:
        raise NotFound("no active model; retrain or activate one")
    return etag_json(request, _model_info(state.store.get_manifest(active), active))


@router.get(
    "/v1/models/{version}",
    name="get_model",
    tags=["models"],
    response_model=ModelInfo,
    responses={
        200: {"headers": ETAG_HEADERS},
        **NOT_MODIFIED,
        **not_found("unknown version (or not a version id)", "no such model version (v0009)"),
    },
    summary="One model version's manifest (immutable but for `active`); with an ETag",
)
def get_model(request: Request, state: StateDep, version: str) -> Response:
    manifest = state.store.get_manifest(version)
    return etag_json(request, _model_info(manifest, state.store.active_version()))


@router.post(
    "/v1/admin/models/{version}/activate",
    name="activate_model",
    tags=["admin"],
    dependencies=[Admin],
    response_model=ModelInfo,
    responses={
        **POST_ERRORS,
        **ADMIN_ERRORS,
        **not_found("unknown version (or not a version id)", "no such model version (v0009)"),
        409: error_response(
            "refused: the artifact fails its digest check or is not an ERS model",
            409,
            "conflict",
            "version v0003-20261220T101500Z-3f9a1c2e refused: its artifact does not match "
            "its manifest's sha256; ACTIVE unchanged",
        ),
    },
    summary="Make a version active (activating an older one is a rollback)",
)
def activate_model(state: StateDep, version: str) -> ModelInfo:
    state.models.check_loadable(version)  # digest checked, then parsed; 409 if refused
    manifest = state.store.activate(version)
    state.models.refresh(force=True)
    return _model_info(manifest, manifest.version)


@router.post(
    "/v1/admin/models/rollback",
    name="rollback_model",
    tags=["admin"],
    dependencies=[Admin],
    response_model=ModelInfo,
    responses={
        **POST_ERRORS,
        **ADMIN_ERRORS,
        409: error_response(
            "no earlier version to roll back to",
            409,
            "store_conflict",
            "no earlier version to roll back to",
        ),
    },
    summary="Re-activate the version that was active before the current one",
)
def rollback_model(state: StateDep) -> ModelInfo:
    version = state.store.rollback()
    state.models.refresh(force=True)
    return _model_info(state.store.get_manifest(version), version)


@router.get(
    "/v1/admin/check",
    name="check_admin_token",
    tags=["admin"],
    dependencies=[Admin],
    response_model=Health,
    responses={**ADMIN_ERRORS},
    summary="Check an admin token without changing anything (200 when it is right)",
)
def check_admin_token() -> Health:
    return Health(status="ok")
