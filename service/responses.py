"""The OpenAPI response tables the routes declare: error bodies by status (each with an
example made by :func:`service.errors.problem`, as the handlers send it), and the
Location, ETag and Retry-After headers.

A route lists only the statuses it can give: every route can give 429 (the per-client
limit, :class:`service.guard.ClientLimitMiddleware`) and 500; a POST can give 413 (the
body limit reads the bodies of POSTs only); 415 and 422 only where a body or a
constrained parameter is read.
"""

from __future__ import annotations

from typing import Any

from service.errors import problem
from service.schemas import ErrorBody

LOCATION_HEADER = {
    "description": "where to poll the new job's status",
    "schema": {"type": "string"},
}
RETRY_AFTER_HEADERS = {
    "Retry-After": {
        "description": "seconds to wait before trying again",
        "schema": {"type": "string"},
    }
}

ETAG_HEADERS = {
    "ETag": {
        "description": "strong validator of this answer; send it as If-None-Match",
        "schema": {"type": "string"},
    }
}
NOT_MODIFIED: dict[int | str, dict[str, Any]] = {
    304: {"description": "If-None-Match named the current ETag (no body)"}
}


def error_response(
    description: str,
    status: int,
    code: str,
    detail: str,
    *,
    errors: list[dict[str, Any]] | None = None,
    retry_after: bool = False,
) -> dict[str, Any]:
    """An ErrorBody response with an example of the problem document it carries."""
    out: dict[str, Any] = {
        "model": ErrorBody,
        "description": description,
        "content": {"application/json": {"example": problem(status, code, detail, errors)}},
    }
    if retry_after:
        out["headers"] = RETRY_AFTER_HEADERS
    return out


def not_found(description: str, detail: str) -> dict[int | str, dict[str, Any]]:
    return {404: error_response(description, 404, "not_found", detail)}


TOO_MANY: dict[int | str, dict[str, Any]] = {
    429: error_response(
        "more than ERS_MAX_REQUESTS_PER_CLIENT requests in flight from this client; "
        "see Retry-After",
        429,
        "too_many_requests",
        "more than 64 requests in flight from 192.0.2.7 (ERS_MAX_REQUESTS_PER_CLIENT); "
        "wait for answers before sending more",
        retry_after=True,
    )
}
INTERNAL: dict[int | str, dict[str, Any]] = {
    500: error_response(
        "internal error (no details are sent; see the service log)",
        500,
        "internal_error",
        "internal server error; see the service log",
    )
}
#: Error responses every route may give.
COMMON_ERRORS: dict[int | str, dict[str, Any]] = {**TOO_MANY, **INTERNAL}
#: Every POST: the body limit (even of a POST that takes no body).
POST_ERRORS: dict[int | str, dict[str, Any]] = {
    413: error_response(
        "request body larger than ERS_MAX_BODY_BYTES",
        413,
        "payload_too_large",
        "request body is larger than the limit of 1048576 bytes (ERS_MAX_BODY_BYTES)",
    )
}


def invalid(description: str, field: str, message: str) -> dict[int | str, dict[str, Any]]:
    """422, with an example naming ``field``."""
    return {
        422: error_response(
            description,
            422,
            "invalid_request",
            f"invalid request: {field}: {message}",
            errors=[{"field": field, "message": message}],
        )
    }


SCENE_ERRORS = invalid(
    "invalid scene; `errors` names each field",
    "obstacles.0.size.0",
    "Input should be greater than 0",
)
ADMIN_ERRORS: dict[int | str, dict[str, Any]] = {
    401: error_response(
        "no X-Admin-Token header",
        401,
        "unauthorized",
        "admin route: send the admin token in the X-Admin-Token header",
    ),
    403: error_response(
        "wrong token, or admin routes disabled",
        403,
        "forbidden",
        "the X-Admin-Token header is not the configured token",
    ),
}
QUEUE_ERRORS: dict[int | str, dict[str, Any]] = {
    503: error_response(
        "the job queue (Redis) is not configured or unreachable; see Retry-After",
        503,
        "queue_unavailable",
        "the job queue (Redis) is unreachable (ConnectionError); labelling and retraining "
        "requests are refused until it is back, estimates still work. Retry later.",
        retry_after=True,
    ),
}
NO_MODEL_ERRORS: dict[int | str, dict[str, Any]] = {
    503: error_response(
        "no active model, or verification unavailable or over ERS_VERIFY_TIMEOUT_S",
        503,
        "unavailable",
        "no active model; retrain or activate one",
    ),
}
JSON_BODY_ERRORS: dict[int | str, dict[str, Any]] = {
    415: error_response(
        "body is not JSON",
        415,
        "unsupported_media_type",
        "request body must be JSON: send 'Content-Type: application/json' (got text/plain)",
    )
}
LABEL_TOKEN_ERRORS: dict[int | str, dict[str, Any]] = {
    401: error_response(
        "ERS_LABEL_TOKEN is set and X-Label-Token is missing",
        401,
        "unauthorized",
        "labelling needs the label token in the X-Label-Token header",
    ),
    403: error_response(
        "X-Label-Token is wrong",
        403,
        "forbidden",
        "the X-Label-Token header is not the configured token",
    ),
}
