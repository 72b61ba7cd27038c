"""What the sync and async clients share: request bodies, the retry plan, error mapping."""

from __future__ import annotations

import math
import random
import socket
import time
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import httpx

from ers_client.errors import ErsApiError, InvalidRequest, RateLimited, Unavailable, error_for

DEFAULT_URL = "http://127.0.0.1:8000"
#: Socket options of every connection: answers come back in one round trip, without
#: waiting for a delayed ACK (Nagle), on keep-alive connections too.
SOCKET_OPTIONS = [(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)]


#: Default time limits of one HTTP request, chosen for a 10 Hz control loop (100 ms a
#: tick): a plain estimate of a usual grid answers in 10-60 ms even under load (p99), so
#: no answer within 0.5 s (5 ticks) means the service is in trouble and the loop is
#: better off keeping its last pose than waiting longer; 0.25 s to connect on a LAN. The
#: calls that take longer by design have their own limits: an estimate with ``verify``
#: waits up to ``VERIFY_TIMEOUT_S``, and ``label``/``retrain`` only queue work (their
#: waiting is polling, bounded by ``timeout_s``).
DEFAULT_TIMEOUT = httpx.Timeout(0.5, connect=0.25)
#: Seconds an estimate with ``verify`` may take: the service's ERS_VERIFY_TIMEOUT_S (30 s)
#: plus a margin for the answer itself.
VERIFY_TIMEOUT_S = 35.0


@dataclass(frozen=True)
class RetryPolicy:
    """When to try again: connection errors, 429 and 503 (honouring ``Retry-After``).

    Delays grow from ``backoff_s`` doubling up to ``max_backoff_s``, each shortened by a
    random part of up to ``jitter`` of itself (so that clients refused together do not
    come back together); a ``Retry-After`` is waited at least, lengthened by up to
    ``jitter`` of itself. No more than ``attempts`` tries, and never past ``total_s``
    seconds from the first: the defaults suit a control loop, which would rather hear
    "unavailable" within 2 s than wait 30 s for a ``Retry-After``. Requests that create
    work are retried only when the service surely did not get them (connection refused,
    429, 503), or when they carry an ``Idempotency-Key`` (``submit_label`` sends one).
    A timeout is never retried: the time given is up. ``seed`` makes the jitter
    reproducible.
    """

    attempts: int = 4
    backoff_s: float = 0.1
    max_backoff_s: float = 1.0
    total_s: float = 2.0
    jitter: float = 0.5
    seed: int | None = None
    _rng: random.Random = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        delays = (self.backoff_s, self.max_backoff_s, self.total_s, self.jitter)
        if (
            isinstance(self.attempts, bool)
            or not isinstance(self.attempts, int)
            or self.attempts < 1
            or not all(isinstance(v, int | float) and math.isfinite(v) and v >= 0 for v in delays)
            or self.jitter > 1
        ):
            raise ValueError(
                "RetryPolicy: attempts must be an int >= 1, delays finite and >= 0, "
                f"jitter in [0, 1] (got {self!r})"
            )
        object.__setattr__(self, "_rng", random.Random(self.seed))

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
        spread = self._rng.random() * self.jitter
        if error is not None:
            if not isinstance(error, RateLimited | Unavailable):
                return None
            wait = None if error.retry_after is None else error.retry_after * (1 + spread)
        elif exc is not None:
            sent_nothing = isinstance(exc, httpx.ConnectError | httpx.ConnectTimeout)
            if isinstance(exc, httpx.TimeoutException) and not sent_nothing:
                return None
            if not (idempotent or sent_nothing):
                return None
            wait = None
        else:
            return None
        if wait is None:
            wait = min(self.max_backoff_s, self.backoff_s * 2**attempt) * (1 - spread)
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
    distance_weight: float | None = None,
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
    if distance_weight is not None:
        if current_position is None and distance_weight:
            raise ValueError(
                "distance_weight needs current_position (the wheelchair's x, y now, m)"
            )
        body["distance_weight"] = float(distance_weight)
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


def label_headers(token: str | None) -> dict[str, str]:
    """The label token's header, when the client has one (the service may not need it)."""
    return {"X-Label-Token": token} if token else {}


def new_idempotency_key() -> str:
    """A fresh ``Idempotency-Key``: the retries of one submission share it, so the
    service queues the label once however often the request reaches it."""
    return uuid.uuid4().hex


def admin_headers(token: str | None) -> dict[str, str]:
    if not token:
        raise InvalidRequest(
            0, "no_admin_token", "this call needs the admin token: ErsClient(admin_token=...)"
        )
    return {"X-Admin-Token": token}
