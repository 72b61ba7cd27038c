"""What the sync and async clients share: request bodies, the retry plan, error mapping."""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import httpx

from ers_client.errors import ErsApiError, InvalidRequest, RateLimited, Unavailable, error_for

DEFAULT_URL = "http://127.0.0.1:8000"
#: Socket options of every connection: answers come back in one round trip, without
#: waiting for a delayed ACK (Nagle), on keep-alive connections too.
SOCKET_OPTIONS = [(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)]


@dataclass(frozen=True)
class RetryPolicy:
    """When to try again: connection errors, 429 and 503 (honouring ``Retry-After``).

    Delays grow from ``backoff_s`` doubling up to ``max_backoff_s``; no more than
    ``attempts`` tries, and never past ``total_s`` seconds from the first. Requests that
    create work (labels, retrains) are retried only when the service surely did not get
    them: connection refused, 429, 503.
    """

    attempts: int = 5
    backoff_s: float = 0.2
    max_backoff_s: float = 5.0
    total_s: float = 30.0

    def __post_init__(self) -> None:
        if self.attempts < 1 or not all(
            math.isfinite(v) and v >= 0 for v in (self.backoff_s, self.max_backoff_s, self.total_s)
        ):
            raise ValueError("RetryPolicy: attempts >= 1 and finite, non-negative delays")

    def delay(
        self,
        attempt: int,
        started: float,
        *,
        error: ErsApiError | None = None,
        exc: Exception | None = None,
        idempotent: bool = True,
    ) -> float | None:
        """Seconds to wait before try ``attempt + 1``, or None to give up now."""
        if attempt + 1 >= self.attempts:
            return None
        if error is not None:
            if not isinstance(error, RateLimited | Unavailable):
                return None
            wait = error.retry_after
        elif exc is not None:
            sent_nothing = isinstance(exc, httpx.ConnectError | httpx.ConnectTimeout)
            if not (idempotent or sent_nothing):
                return None
            wait = None
        else:
            return None
        if wait is None:
            wait = min(self.max_backoff_s, self.backoff_s * 2**attempt)
        if time.monotonic() - started + wait > self.total_s:
            return None
        return wait


def scene_dict(scene: Any) -> dict[str, Any]:
    """A scene as the JSON object the API takes (dict, pydantic model, or ``to_json_dict``)."""
    if isinstance(scene, Mapping):
        return dict(scene)
    for attr in ("to_json_dict", "model_dump"):
        fn = getattr(scene, attr, None)
        if callable(fn):
            out = fn(mode="json") if attr == "model_dump" else fn()
            if isinstance(out, dict):
                return out
    raise TypeError(f"a scene must be a JSON object (dict), not {type(scene).__name__}")


def estimate_body(
    scene: Any,
    grid: Mapping[str, Any] | Sequence[int] | None,
    current_position: Sequence[float] | None,
    top_k: int | None,
    verify: int = 0,
    paths: bool = False,
    advice: bool = False,
) -> dict[str, Any]:
    """The ``POST /v1/estimate`` body: the scene with the optional grid and extras."""
    body = scene_dict(scene)
    if grid is not None:
        if isinstance(grid, Mapping):
            body["grid"] = {**(body.get("grid") or {}), **grid}
        else:
            nx, ny = grid
            body["grid"] = {**(body.get("grid") or {}), "nx": int(nx), "ny": int(ny)}
    if current_position is not None:
        x, y = current_position
        body["current_position"] = [float(x), float(y)]
    if top_k is not None:
        body["top_k"] = int(top_k)
    if verify:
        body["verify"] = {"top_k": int(verify), "paths": bool(paths)}
    if advice:
        body["advice"] = True
    return body


def check(response: httpx.Response) -> httpx.Response:
    """The response if it is a success, else the matching ErsApiError."""
    if response.status_code < 400:
        return response
    try:
        body = response.json()
    except ValueError:
        body = None
    raise error_for(response.status_code, body, response.headers.get("Retry-After"))


def admin_headers(token: str | None) -> dict[str, str]:
    if not token:
        raise InvalidRequest(
            0, "no_admin_token", "this call needs the admin token: ErsClient(admin_token=...)"
        )
    return {"X-Admin-Token": token}
