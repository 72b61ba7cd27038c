"""One exception class per kind of HTTP error, each carrying the API's problem details."""

from __future__ import annotations

from typing import Any


class ErsClientError(Exception):
    """Base of every error this client raises."""


class ErsConnectionError(ErsClientError):
    """The service could not be reached (after the retries)."""


class ErsTimeout(ErsClientError):
    """An operation did not finish within its time limit (retries included)."""


class ErsApiError(ErsClientError):
    """The service answered with an error status.

    ``status`` is the HTTP status, ``error`` the API's stable code (``invalid_request``,
    ``not_found``, ...), ``detail`` what went wrong and what to do, ``errors`` the
    offending fields of a 422 (``[{"field": "obstacles.0.size", "message": ...}]``),
    ``retry_after`` the seconds the service asked to wait (429, 503), if it said, and
    ``problem`` the whole problem document (e.g. ``checks`` of a ``/readyz`` 503).
    """

    status: int = 0

    def __init__(
        self,
        status: int,
        error: str,
        detail: str,
        errors: list[dict[str, Any]] | None = None,
        retry_after: float | None = None,
        problem: dict[str, Any] | None = None,
    ) -> None:
        self.status = status
        self.problem = problem or {}
        self.error = error
        self.detail = detail
        self.errors = errors or []
        self.retry_after = retry_after
        fields = "; ".join(f"{e.get('field')}: {e.get('message')}" for e in self.errors)
        super().__init__(f"HTTP {status} {error}: {detail}" + (f" ({fields})" if fields else ""))


class InvalidRequest(ErsApiError):
    """400, 413, 415 or 422: the request was refused; ``errors`` names the fields."""


class Unauthorized(ErsApiError):
    """401: an admin route without the admin token, or a label without the label token
    the service asks for (``ErsClient(admin_token=..., label_token=...)``)."""


class Forbidden(ErsApiError):
    """403: a wrong admin or label token, or admin routes disabled on this service."""


class NotFound(ErsApiError):
    """404: no such label, job or model version."""


class Conflict(ErsApiError):
    """409: the request conflicts with the store (e.g. a model that does not load)."""


class RateLimited(ErsApiError):
    """429: too many requests or too much queued work; retry after ``retry_after``."""


class Unavailable(ErsApiError):
    """503: no active model, not ready, verification unavailable, or the job queue is
    down; retry after ``retry_after``."""


class ServerError(ErsApiError):
    """500 or another unexpected status."""


_BY_STATUS: dict[int, type[ErsApiError]] = {
    400: InvalidRequest,
    401: Unauthorized,
    403: Forbidden,
    404: NotFound,
    409: Conflict,
    413: InvalidRequest,
    415: InvalidRequest,
    422: InvalidRequest,
    429: RateLimited,
    503: Unavailable,
}


def error_for(status: int, body: Any, retry_after: str | None) -> ErsApiError:
    """The exception for an error response (``body``: its parsed JSON, or None)."""
    doc = body if isinstance(body, dict) else {}
    cls = _BY_STATUS.get(status, ServerError)
    after: float | None = None
    if retry_after is not None:
        try:
            after = max(0.0, float(retry_after))
        except ValueError:
            after = None
    errors = doc.get("errors")
    return cls(
        status,
        str(doc.get("error", "http_error")),
        str(doc.get("detail", f"HTTP {status}")),
        errors if isinstance(errors, list) else None,
        after,
        doc,
    )
