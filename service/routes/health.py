"""The operations routes: liveness, readiness and Prometheus metrics."""

from __future__ import annotations

from fastapi import APIRouter, Response, status
from fastapi.responses import JSONResponse

from service.deps import StateDep
from service.errors import PROBLEM_JSON, problem
from service.responses import COMMON_ERRORS, RETRY_AFTER_HEADERS
from service.schemas import Health, NotReady

#: Seconds a client is told to wait before asking /readyz again.
NOT_READY_RETRY_AFTER_S = 2

router = APIRouter(responses=COMMON_ERRORS)


@router.get("/healthz", name="healthz", tags=["operations"], response_model=Health)
def healthz() -> Health:
    return Health(status="ok")


@router.get(
    "/readyz",
    name="readyz",
    tags=["operations"],
    response_model=Health,
    responses={
        503: {
            "model": NotReady,
            "description": "not ready: a problem document whose `checks` say why",
            "headers": RETRY_AFTER_HEADERS,
            "content": {
                "application/json": {
                    "example": {
                        **problem(
                            503,
                            "not_ready",
                            "not ready: redis: unreachable: ConnectionError: Connection refused",
                        ),
                        "checks": {
                            "model": "ok (v0002-20261220T101500Z-3f9a1c2e)",
                            "redis": "unreachable: ConnectionError: Connection refused",
                        },
                    }
                }
            },
        }
    },
)
def readyz(state: StateDep) -> Response:
    from redis.exceptions import RedisError

    checks: dict[str, str] = {}
    state.models.refresh()
    loaded = state.models.loaded
    if loaded is None:
        checks["model"] = "no active model; retrain or activate one" + (
            f" ({state.models.last_error})" if state.models.last_error else ""
        )
    else:
        checks["model"] = f"ok ({loaded.manifest.version})"
    if state.redis is None:
        checks["redis"] = "not configured (ERS_REDIS_URL)"
    else:
        try:
            state.redis.ping()
            checks["redis"] = "ok"
        except RedisError as exc:
            checks["redis"] = f"unreachable: {type(exc).__name__}: {exc}"
    verify = state.verifier.readiness()
    if verify is not None:
        checks["verify"] = verify
    failing = {k: v for k, v in checks.items() if not v.startswith("ok")}
    if not failing:
        return JSONResponse(Health(status="ready", checks=checks).model_dump())
    # an error like every other: application/problem+json, with the checks beside it
    detail = "not ready: " + "; ".join(f"{k}: {v}" for k, v in failing.items())
    body = NotReady.model_validate({**problem(503, "not_ready", detail), "checks": checks})
    return JSONResponse(
        body.model_dump(exclude_none=True),
        status_code=status.HTTP_503_SERVICE_UNAVAILABLE,
        media_type=PROBLEM_JSON,
        headers={"Retry-After": str(NOT_READY_RETRY_AFTER_S)},
    )


@router.get(
    "/metrics",
    name="metrics",
    tags=["operations"],
    response_class=Response,
    responses={200: {"content": {"text/plain": {}}, "description": "Prometheus text format"}},
)
def metrics(state: StateDep) -> Response:
    from prometheus_client import CONTENT_TYPE_LATEST

    return Response(state.metrics.render(), media_type=CONTENT_TYPE_LATEST)
