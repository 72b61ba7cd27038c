"""Pure ASGI middleware (cheaper per request than Starlette's BaseHTTPMiddleware).

* :class:`BodyLimitMiddleware`: answers 413 when the body of a POST, PUT or PATCH is
  larger than the limit, from ``Content-Length`` before reading, or while streaming a
  chunked body. No other route reads a body (a GET's or DELETE's is never read), so
  only those can give 413, as the OpenAPI document says.
* :class:`MetricsMiddleware`: records latency and count per route template and status.
"""

from __future__ import annotations

import time
from typing import Any

from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.errors import send_problem
from service.metrics import ServiceMetrics


def too_large_message(limit_bytes: int) -> str:
    return f"request body is larger than the limit of {limit_bytes} bytes (ERS_MAX_BODY_BYTES)"


async def _send_413(send: Send, limit_bytes: int) -> None:
    await send_problem(send, 413, "payload_too_large", too_large_message(limit_bytes))


#: The methods whose routes read a body.
BODY_METHODS = frozenset({"POST", "PUT", "PATCH"})


class BodyLimitMiddleware:
    def __init__(self, app: ASGIApp, *, max_body_bytes: int) -> None:
        self.app = app
        self.max_body_bytes = max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope.get("method") not in BODY_METHODS:
            await self.app(scope, receive, send)
            return
        limit = self.max_body_bytes
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = 0
                if declared > limit:
                    await _send_413(send, limit)
                    return
        received = 0
        started = False

        async def limited_receive() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    # An HTTPException passes through FastAPI's body reading unchanged and
                    # is answered by the app's handler.
                    raise HTTPException(413, too_large_message(limit))
            return message

        async def tracking_send(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, limited_receive, tracking_send)
        except HTTPException as exc:
            if started or exc.status_code != 413:
                raise
            await _send_413(send, limit)


class MetricsMiddleware:
    def __init__(self, app: ASGIApp, *, metrics: ServiceMetrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        status = 500
        t0 = time.perf_counter()

        async def recording_send(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, recording_send)
        finally:
            route: Any = scope.get("route")
            template = getattr(route, "path", None) or "unmatched"
            self.metrics.observe_request(
                str(scope.get("method", "")), str(template), status, time.perf_counter() - t0
            )
