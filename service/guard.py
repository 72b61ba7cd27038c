"""Guards against hostile or broken clients, in front of the app.

* :class:`GuardedH11Protocol` (and :class:`GuardedHttpToolsProtocol`, the same guards on
  uvicorn's C parser, which ``ers serve`` runs when ``httptools`` is installed):
  uvicorn's h11 protocol with a **header timeout** and a
  **body timeout**. Uvicorn has neither: a connection that sends half its headers (or a
  ``Content-Length`` of 100 and 10 bytes) was held open forever. Here a request whose
  headers are not complete ``ERS_HEADER_TIMEOUT_S`` (10 s) after its first byte (or after
  the connection opened) is closed, and so is one whose body is not complete
  ``ERS_BODY_TIMEOUT_S`` (30 s) after its headers. An idle keep-alive connection is
  closed by uvicorn's own keep-alive timeout; a request being answered is never cut.
* :class:`ClientLimitMiddleware`: at most ``ERS_MAX_REQUESTS_PER_CLIENT`` requests in
  flight per client IP in each API process; more get 429 with ``Retry-After``.
* The global limit on open connections is uvicorn's ``limit_concurrency``
  (``ERS_MAX_CONNECTIONS``): beyond it uvicorn answers 503 itself.
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any

import h11
from starlette.types import ASGIApp, Receive, Scope, Send
from uvicorn.protocols.http.h11_impl import H11Protocol
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from service.errors import send_problem

logger = logging.getLogger("ers.service")

#: (header timeout s, body timeout s), read from the settings once per process.
_TIMEOUTS: tuple[float, float] | None = None


def _timeouts() -> tuple[float, float]:
    global _TIMEOUTS
    if _TIMEOUTS is None:
        from service.settings import Settings

        s = Settings()
        _TIMEOUTS = (s.header_timeout_s, s.body_timeout_s)
    return _TIMEOUTS


class GuardedH11Protocol(H11Protocol):
    """h11 with header and body timeouts (see the module docstring)."""

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._fresh = True  # no request seen on this connection yet
        self._header_timer: asyncio.TimerHandle | None = None
        self._body_timer: asyncio.TimerHandle | None = None
        self._update_guards()

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        self._update_guards()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        self._update_guards()

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_timers()
        super().connection_lost(exc)

    # ------------------------------------------------------------------
    def _cancel_timers(self) -> None:
        for name in ("_header_timer", "_body_timer"):
            timer = getattr(self, name, None)
            if timer is not None:
                timer.cancel()
                setattr(self, name, None)

    def _waiting_for_headers(self) -> bool:
        if self.conn.their_state is not h11.IDLE:
            return False
        # a new connection, or the first bytes of a next request are buffered
        return self._fresh or bool(self.conn.trailing_data[0])

    def _update_guards(self) -> None:
        header_s, body_s = _timeouts()
        state = self.conn.their_state
        if state is not h11.IDLE:
            self._fresh = False
        if self._waiting_for_headers():
            if self._header_timer is None:
                self._header_timer = self.loop.call_later(header_s, self._on_header_timeout)
        elif self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None
        if state is h11.SEND_BODY:
            if self._body_timer is None:
                self._body_timer = self.loop.call_later(body_s, self._on_body_timeout)
        elif self._body_timer is not None:
            self._body_timer.cancel()
            self._body_timer = None

    def _on_header_timeout(self) -> None:
        self._header_timer = None
        if self._waiting_for_headers() and not self.transport.is_closing():
            _close_slow(self.transport, self.client, "no complete request headers", 0)

    def _on_body_timeout(self) -> None:
        self._body_timer = None
        if self.conn.their_state is h11.SEND_BODY and not self.transport.is_closing():
            _close_slow(self.transport, self.client, "request body not complete", 1)


class GuardedHttpToolsProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol (a C parser, used when ``httptools`` is installed)
    with the same header and body timeouts as :class:`GuardedH11Protocol`, driven by the
    parser's callbacks: headers are awaited from the connection's opening or a request's
    first byte until they are complete, a body from then until the request is complete."""

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        self._header_timer: asyncio.TimerHandle | None = None
        self._body_timer: asyncio.TimerHandle | None = None
        self._awaiting = "headers"  # "headers", "body" or "" (a request is complete)
        super().connection_made(transport)
        self._arm_header_timer()

    def on_message_begin(self) -> None:
        super().on_message_begin()
        self._awaiting = "headers"
        self._arm_header_timer()

    def on_headers_complete(self) -> None:
        self._cancel("_header_timer")
        self._awaiting = "body"
        super().on_headers_complete()
        if self._awaiting == "body" and self._body_timer is None:
            self._body_timer = self.loop.call_later(_timeouts()[1], self._on_body_timeout)

    def on_message_complete(self) -> None:
        self._awaiting = ""
        self._cancel("_body_timer")
        super().on_message_complete()

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel("_header_timer")
        self._cancel("_body_timer")
        super().connection_lost(exc)

    # ------------------------------------------------------------------
    def _cancel(self, name: str) -> None:
        timer = getattr(self, name, None)
        if timer is not None:
            timer.cancel()
            setattr(self, name, None)

    def _arm_header_timer(self) -> None:
        if self._header_timer is None:
            self._header_timer = self.loop.call_later(_timeouts()[0], self._on_header_timeout)

    def _on_header_timeout(self) -> None:
        self._header_timer = None
        if self._awaiting == "headers" and not self.transport.is_closing():
            _close_slow(self.transport, self.client, "no complete request headers", 0)

    def _on_body_timeout(self) -> None:
        self._body_timer = None
        if self._awaiting == "body" and not self.transport.is_closing():
            _close_slow(self.transport, self.client, "request body not complete", 1)


def http_protocol(parser: str = "auto") -> type[asyncio.Protocol]:
    """The guarded protocol uvicorn should run (``ERS_HTTP_PARSER``): ``auto`` is
    httptools when it is installed (it parses in C), else h11."""
    if parser == "h11":
        return GuardedH11Protocol
    try:
        import httptools  # noqa: F401
    except ImportError:
        if parser == "httptools":
            raise RuntimeError(
                "ERS_HTTP_PARSER=httptools, but httptools is not installed"
            ) from None
        return GuardedH11Protocol
    return GuardedHttpToolsProtocol


def _close_slow(transport: asyncio.BaseTransport, client: Any, what: str, which: int) -> None:
    """Close a connection that missed a timeout (``which``: 0 headers, 1 body), saying so."""
    logger.warning(
        "closing a connection from %s: %s within %.0f s", _peer(client), what, _timeouts()[which]
    )
    transport.close()


def _peer(client: Any) -> str:
    return f"{client[0]}:{client[1]}" if client else "an unknown client"


class ClientLimitMiddleware:
    """At most ``limit`` requests in flight per client IP (this process); 429 beyond."""

    def __init__(self, app: ASGIApp, *, limit: int) -> None:
        self.app = app
        self.limit = limit
        self.in_flight: dict[str, int] = {}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        client = scope.get("client")
        ip = client[0] if client else "-"
        n = self.in_flight.get(ip, 0)
        if n >= self.limit:
            await send_problem(
                send,
                429,
                "too_many_requests",
                f"more than {self.limit} requests in flight from {ip} "
                "(ERS_MAX_REQUESTS_PER_CLIENT); wait for answers before sending more",
                [(b"retry-after", b"1")],
            )
            return
        self.in_flight[ip] = n + 1
        try:
            await self.app(scope, receive, send)
        finally:
            left = self.in_flight[ip] - 1
            if left:
                self.in_flight[ip] = left
            else:
                del self.in_flight[ip]
