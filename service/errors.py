"""HTTP errors of the service and the one place that maps every error to a response.

Every error response is ``application/problem+json`` (RFC 9457)::

    {"type": "urn:ers:problem:<code>", "title": "Unprocessable Content", "status": 422,
     "detail": "<what went wrong and what to do>",
     "error": "<code>",                                              # the stable code
     "errors": [{"field": "obstacles.0.size.2", "message": "..."}]}   # 422 only

A body that is not valid JSON names where it broke as ``position`` (characters from the
start), not as a field.

No stack trace is ever sent: unexpected exceptions are logged with their traceback and
answered with a plain 500.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from redis.exceptions import RedisError
from starlette.exceptions import HTTPException as StarletteHTTPException

from ers.errors import ErsError, PlanningError, SceneError
from model_store.errors import IntegrityError, InvalidVersionId, StoreError, VersionNotFound
from model_store.labels import LabelNotFound

logger = logging.getLogger("ers.service")


class ServiceError(Exception):
    """An error with an HTTP status, a stable code and a message for the client."""

    status_code = 500
    code = "internal_error"

    def __init__(self, detail: str, *, headers: dict[str, str] | None = None) -> None:
        super().__init__(detail)
        self.detail = detail
        self.headers = headers


class NotFound(ServiceError):
    status_code = 404
    code = "not_found"


class Unauthorized(ServiceError):
    status_code = 401
    code = "unauthorized"


class Forbidden(ServiceError):
    status_code = 403
    code = "forbidden"


class Conflict(ServiceError):
    status_code = 409
    code = "conflict"


class NotAcceptable(ServiceError):
    status_code = 406
    code = "not_acceptable"


class PayloadTooLarge(ServiceError):
    status_code = 413
    code = "payload_too_large"


class UnsupportedMediaType(ServiceError):
    status_code = 415
    code = "unsupported_media_type"


class TooManyRequests(ServiceError):
    status_code = 429
    code = "too_many_requests"


class Unavailable(ServiceError):
    status_code = 503
    code = "unavailable"


_HTTP_CODES = {404: "not_found", 405: "method_not_allowed", 413: "payload_too_large"}
PROBLEM_JSON = "application/problem+json"
PROBLEM_TYPE_PREFIX = "urn:ers:problem:"


def problem(
    status: int, code: str, detail: str, errors: Sequence[dict[str, Any]] | None = None
) -> dict[str, Any]:
    """The RFC 9457 problem document of an error (with our ``error`` code and ``errors``)."""
    try:
        title = HTTPStatus(status).phrase
    except ValueError:
        title = "Error"
    doc: dict[str, Any] = {
        "type": PROBLEM_TYPE_PREFIX + code,
        "title": title,
        "status": status,
        "detail": detail,
        "error": code,
    }
    if errors is not None:
        doc["errors"] = list(errors)
    return doc


def error_body(
    code: str, detail: str, errors: Sequence[dict[str, Any]] | None = None, status: int = 500
) -> bytes:
    import json

    return json.dumps(problem(status, code, detail, errors)).encode()


async def send_problem(
    send: Any,
    status: int,
    code: str,
    detail: str,
    extra_headers: Sequence[tuple[bytes, bytes]] = (),
) -> None:
    """Answer with a problem document straight from raw ASGI middleware (no app)."""
    body = error_body(code, detail, status=status)
    headers = [
        (b"content-type", PROBLEM_JSON.encode()),
        (b"content-length", str(len(body)).encode()),
        *extra_headers,
    ]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


def _response(
    status: int,
    code: str,
    detail: str,
    errors: Sequence[dict[str, Any]] | None = None,
    headers: Mapping[str, str] | None = None,
) -> JSONResponse:
    return JSONResponse(
        problem(status, code, detail, errors),
        status_code=status,
        headers=headers,
        media_type=PROBLEM_JSON,
    )


def _field_name(loc: Sequence[Any]) -> str:
    parts = list(loc)
    if parts and parts[0] in ("body", "query", "path", "header"):
        parts = parts[1:] if parts[0] == "body" else parts
    return ".".join(str(p) for p in parts) if parts else "(body)"


def validation_errors(exc: RequestValidationError) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    for err in exc.errors():
        loc = list(err.get("loc", ()))
        if err.get("type") == "json_invalid":
            # not a field: where the JSON text broke (characters from the start)
            position = loc[-1] if loc and isinstance(loc[-1], int) else None
            reason = (err.get("ctx") or {}).get("error") or "invalid JSON"
            out.append(
                {
                    "field": "(body)",
                    "position": position,
                    "message": f"the body is not valid JSON: {reason}"
                    + (f" at character {position}" if position is not None else ""),
                }
            )
            continue
        out.append({"field": _field_name(loc), "message": str(err.get("msg", "invalid"))})
    return out


def domain_status(exc: ErsError) -> tuple[int, str]:
    """HTTP status and error code of a domain error (``ers`` and ``model_store``)."""
    if isinstance(exc, SceneError):
        return 422, "invalid_scene"
    if isinstance(exc, InvalidVersionId | VersionNotFound | LabelNotFound):
        return 404, "not_found"
    if isinstance(exc, IntegrityError):
        return 500, "model_integrity"
    if isinstance(exc, StoreError):
        return 409, "store_conflict"
    if isinstance(exc, PlanningError):
        return 500, "planning_error"
    return 500, "domain_error"


def install_error_handlers(app: FastAPI) -> None:
    """Register the handlers: service errors, domain errors, validation, HTTP, the rest."""

    async def on_service_error(_request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, ServiceError)
        return _response(exc.status_code, exc.code, exc.detail, headers=exc.headers)

    async def on_domain_error(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, ErsError)
        status, code = domain_status(exc)
        if status >= 500:
            logger.error("%s %s: %s: %s", request.method, request.url.path, code, exc)
        if isinstance(exc, InvalidVersionId):
            return _response(status, code, f"no such model version ({exc})")
        return _response(status, code, str(exc))

    async def on_validation_error(_request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, RequestValidationError)
        errors = validation_errors(exc)
        lines = "; ".join(f"{e['field']}: {e['message']}" for e in errors)
        return _response(422, "invalid_request", f"invalid request: {lines}", errors)

    async def on_http_error(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, StarletteHTTPException)
        code = _HTTP_CODES.get(exc.status_code, "http_error")
        detail = str(exc.detail)
        if exc.status_code in (404, 405) and detail in ("Not Found", "Method Not Allowed"):
            detail = f"{detail.lower()}: {request.method} {request.url.path}"
        return _response(exc.status_code, code, detail, headers=exc.headers)

    async def on_redis_error(request: Request, exc: Exception) -> JSONResponse:
        logger.error("Redis error on %s %s: %s", request.method, request.url.path, exc)
        return _response(
            503,
            "queue_unavailable",
            f"the job queue (Redis) is unreachable ({type(exc).__name__}); labelling and "
            "retraining requests are refused until it is back, estimates still work. "
            "Retry later.",
            headers={"Retry-After": "5"},
        )

    async def on_unexpected(request: Request, exc: Exception) -> JSONResponse:
        logger.exception("unhandled error on %s %s", request.method, request.url.path)
        return _response(500, "internal_error", "internal server error; see the service log")

    app.add_exception_handler(ServiceError, on_service_error)
    app.add_exception_handler(ErsError, on_domain_error)
    app.add_exception_handler(RequestValidationError, on_validation_error)
    app.add_exception_handler(StarletteHTTPException, on_http_error)
    app.add_exception_handler(RedisError, on_redis_error)
    app.add_exception_handler(Exception, on_unexpected)
