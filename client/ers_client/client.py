"""``ErsClient`` (blocking) and ``AsyncErsClient`` (asyncio) for the ERS placement service.

from ers_client import ErsClient

with ErsClient("http://127.0.0.1:8000") as ers:
    est = ers.estimate(scene, grid=(40, 40), current_position=(0.1, -0.5))
    if est.best is not None:
        drive_to(est.best.x, est.best.y)  # metres, scene frame (target at the origin)

Both clients have the same public methods with the same parameters (a test compares
them); the async ones are coroutines, and ``labels`` an async iterator.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator, Awaitable, Callable, Iterator, Mapping, Sequence
from typing import Any

import httpx

from ers_client._core import (
    DEFAULT_TIMEOUT,
    DEFAULT_URL,
    SOCKET_OPTIONS,
    VERIFY_TIMEOUT_S,
    RetryPolicy,
    admin_headers,
    check,
    estimate_body,
    label_headers,
    new_idempotency_key,
    scene_dict,
)
from ers_client.errors import ErsApiError, ErsConnectionError, ErsTimeout
from ers_client.models import (
    Estimate,
    Health,
    Job,
    Label,
    LabelSummary,
    ModelInfo,
    ModelList,
)

Grid = Mapping[str, Any] | Sequence[int]
LabelProgress = Callable[[Label], None]
JobProgress = Callable[[Job], None]
Timeout = float | httpx.Timeout
PNG = "image/png"
ACTIVATIONS = ("if_not_worse", "always", "never")
NO_RETRY = RetryPolicy(attempts=1)


def _transport_error(base_url: object, exc: httpx.TransportError) -> Exception:
    """What a transport error that is not retried (any more) becomes."""
    if isinstance(exc, httpx.TimeoutException) and not isinstance(exc, httpx.ConnectTimeout):
        return ErsTimeout(
            f"no answer from the ERS service at {base_url} in time ({type(exc).__name__}); "
            "a timeout is not retried: the call's time is up"
        )
    return ErsConnectionError(
        f"cannot reach the ERS service at {base_url}: {type(exc).__name__}: {exc}"
    )


def _check_activation(activation: str) -> None:
    if activation not in ACTIVATIONS:
        raise ValueError(f"activation must be one of {ACTIVATIONS}, not {activation!r}")


def _check_poll(poll_s: float, timeout_s: float) -> None:
    if not (poll_s > 0 and timeout_s > 0):
        raise ValueError(f"poll_s and timeout_s must be > 0 (got {poll_s}, {timeout_s})")


class ErsClient:
    """A blocking client; one keep-alive connection pool, closed by ``close()`` or ``with``.

    Parameters
    ----------
    base_url:
        Where ``ers serve`` listens (default ``http://127.0.0.1:8000``).
    admin_token:
        The service's ``ERS_ADMIN_TOKEN``, for ``activate``, ``rollback`` and ``retrain``.
    label_token:
        The service's ``ERS_LABEL_TOKEN`` when it sets one (``submit_label``, ``label``,
        ``cancel_label``).
    timeout:
        Seconds for one HTTP request (a number, or an ``httpx.Timeout``); the default,
        0.5 s (0.25 s to connect), suits a 10 Hz control loop (``DEFAULT_TIMEOUT``).
    verify_timeout:
        Seconds for an estimate with ``verify`` (planning takes about a second; the
        service gives up after its ERS_VERIFY_TIMEOUT_S, 30 s).
    retry:
        When and how long to retry (:class:`RetryPolicy`; by default at most 2 s).
    """

    def __init__(
        self,
        base_url: str = DEFAULT_URL,
        *,
        admin_token: str | None = None,
        label_token: str | None = None,
        timeout: Timeout = DEFAULT_TIMEOUT,
        verify_timeout: float = VERIFY_TIMEOUT_S,
        retry: RetryPolicy | None = None,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        self.admin_token = admin_token
        self.label_token = label_token
        self.verify_timeout = verify_timeout
        self.retry = retry or RetryPolicy()
        self._http = httpx.Client(
            base_url=base_url,
            timeout=timeout,
            transport=transport or httpx.HTTPTransport(socket_options=SOCKET_OPTIONS),
        )

    def __enter__(self) -> ErsClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    # ------------------------------------------------------------------ plumbing
    def _request(
        self,
        method: str,
        path: str,
        *,
        idempotent: bool = True,
        retry: RetryPolicy | None = None,
        **kw: Any,
    ) -> Any:
        policy = retry or self.retry
        started = time.monotonic()
        attempt = 0
        while True:
            try:
                return check(self._http.request(method, path, **kw))
            except ErsApiError as err:
                delay = policy.delay(attempt, started, error=err, idempotent=idempotent)
                if delay is None:
                    raise
            except httpx.TransportError as exc:
                delay = policy.delay(attempt, started, exc=exc, idempotent=idempotent)
                if delay is None:
                    raise _transport_error(self._http.base_url, exc) from exc
            time.sleep(delay)
            attempt += 1

    # ------------------------------------------------------------------ estimates
    def estimate(
        self,
        scene: Any,
        *,
        grid: Grid | None = None,
        current_position: Sequence[float] | None = None,
        distance_weight: float | None = None,
        top_k: int | None = None,
        verify: int = 0,
        paths: bool = False,
        advice: bool = False,
    ) -> Estimate:
        """The estimated ERS grid and recommended base pose of ``scene`` (a scene JSON
        object like ``examples/scene.json``); ``grid`` as ``(nx, ny)`` or a grid object,
        ``current_position`` the arm base now (m); ``distance_weight`` (1/m, 0..10, needs
        ``current_position``) ranks a nearer cell first when it is almost as good.
        ``verify=K`` plans the K best candidates exactly (about a second; waits up to
        ``verify_timeout``) and recommends the best verified one (``best.verified``,
        ``best.ers_exact``, ``verified``); ``paths`` adds their joint-space paths;
        ``advice`` ranks the obstacles by how much removing each helps."""
        body = estimate_body(
            scene, grid, current_position, top_k, verify, paths, advice, distance_weight
        )
        kw: dict[str, Any] = {"timeout": self.verify_timeout} if verify else {}
        r = self._request("POST", "/v1/estimate", json=body, **kw)
        return Estimate.model_validate(r.json())

    def estimate_png(
        self,
        scene: Any,
        *,
        grid: Grid | None = None,
        current_position: Sequence[float] | None = None,
        distance_weight: float | None = None,
        top_k: int | None = None,
    ) -> bytes:
        """The heatmap picture (PNG bytes) of the same estimate (``Accept: image/png``)."""
        body = estimate_body(scene, grid, current_position, top_k, 0, False, False, distance_weight)
        r = self._request("POST", "/v1/estimate", json=body, headers={"Accept": PNG})
        return bytes(r.content)

    # ------------------------------------------------------------------ labels
    def submit_label(
        self, scene: Any, *, grid: Grid | None = None, idempotency_key: str | None = None
    ) -> Label:
        """Queue exact labelling of ``scene``; returns at once (status ``queued``, or the
        label's state when the service had it already). Sent with an ``Idempotency-Key``
        (a fresh one unless given), so it is retried like a read: however often the
        request reaches the service, it queues the label once."""
        body = estimate_body(scene, grid, None, None)
        headers = {
            **label_headers(self.label_token),
            "Idempotency-Key": idempotency_key or new_idempotency_key(),
        }
        doc = self._request("POST", "/v1/labels", json=body, headers=headers).json()
        return Label.model_validate(doc)

    def get_label(self, label_id: str) -> Label:
        return Label.model_validate(self._request("GET", f"/v1/labels/{label_id}").json())

    def cancel_label(self, label_id: str) -> Label:
        """Cancel a queued or started label (status ``cancelled``; again: a no-op);
        Conflict (409) when it already finished or failed."""
        r = self._request(
            "DELETE", f"/v1/labels/{label_id}", headers=label_headers(self.label_token)
        )
        return Label.model_validate(r.json())

    def label(
        self,
        scene: Any,
        *,
        grid: Grid | None = None,
        wait: bool = True,
        progress: LabelProgress | None = None,
        poll_s: float = 0.5,
        timeout_s: float = 3600.0,
    ) -> Label:
        """Label ``scene`` exactly on the service's workers. With ``wait``, polls until it
        is finished, failed or cancelled (``progress`` is called with each new state) and
        returns it; ``result`` then holds the label document. ErsTimeout after
        ``timeout_s`` (the label goes on: cancel it with ``cancel_label``)."""
        _check_poll(poll_s, timeout_s)
        job = self.submit_label(scene, grid=grid)
        if not wait:
            return job
        deadline = time.monotonic() + timeout_s
        last = None
        while True:
            cur = self.get_label(job.id)
            if progress is not None and cur != last:
                progress(cur)
            last = cur
            if cur.done:
                return cur
            if time.monotonic() > deadline:
                raise ErsTimeout(f"label {job.id} not finished after {timeout_s:.0f} s")
            time.sleep(poll_s)

    def labels(self, page_size: int = 100) -> Iterator[LabelSummary]:
        """The labelled scenes stored by the service (for retraining), oldest first,
        fetched a page at a time (``page_size`` 1..500)."""
        params: dict[str, Any] = {"limit": page_size}
        while True:
            page = self._request("GET", "/v1/labels", params=params).json()
            for doc in page["labels"]:
                yield LabelSummary.model_validate(doc)
            if not page.get("next_cursor"):
                return
            params = {"limit": page_size, "cursor": page["next_cursor"]}

    # ------------------------------------------------------------------ models
    def models(self) -> ModelList:
        return ModelList.model_validate(self._request("GET", "/v1/models").json())

    def active_model(self) -> ModelInfo:
        return ModelInfo.model_validate(self._request("GET", "/v1/models/active").json())

    def get_model(self, version: str) -> ModelInfo:
        """One version's manifest (NotFound for an unknown version)."""
        return ModelInfo.model_validate(self._request("GET", f"/v1/models/{version}").json())

    def activate(self, version: str) -> ModelInfo:
        """Make ``version`` the active model (admin)."""
        r = self._request(
            "POST",
            f"/v1/admin/models/{version}/activate",
            headers=admin_headers(self.admin_token),
        )
        return ModelInfo.model_validate(r.json())

    def rollback(self) -> ModelInfo:
        """Activate the version active before the current one (admin)."""
        r = self._request(
            "POST", "/v1/admin/models/rollback", headers=admin_headers(self.admin_token)
        )
        return ModelInfo.model_validate(r.json())

    def retrain(
        self,
        *,
        activation: str = "if_not_worse",
        wait: bool = True,
        progress: JobProgress | None = None,
        poll_s: float = 1.0,
        timeout_s: float = 3600.0,
    ) -> Job:
        """Retrain on the service's datasets and stored labels (admin); with ``wait``,
        until the job ends. ``activation``: if_not_worse, always or never."""
        _check_activation(activation)
        _check_poll(poll_s, timeout_s)
        r = self._request(
            "POST",
            "/v1/admin/retrain",
            json={"activation": activation},
            headers=admin_headers(self.admin_token),
            idempotent=False,
        )
        job = Job.model_validate(r.json())
        if not wait:
            return job
        deadline = time.monotonic() + timeout_s
        while True:
            cur = self.get_job(job.id)
            if progress is not None:
                progress(cur)
            if cur.done:
                return cur
            if time.monotonic() > deadline:
                raise ErsTimeout(f"retrain job {job.id} not finished after {timeout_s:.0f} s")
            time.sleep(poll_s)

    def get_job(self, job_id: str) -> Job:
        return Job.model_validate(self._request("GET", f"/v1/jobs/{job_id}").json())

    # ------------------------------------------------------------------ operations
    def health(self) -> Health:
        return Health.model_validate(self._request("GET", "/healthz").json())

    def ready(self) -> Health:
        """Readiness (model loaded, Redis reachable); asked once, not retried:
        Unavailable when not ready, its ``problem["checks"]`` saying why."""
        return Health.model_validate(self._request("GET", "/readyz", retry=NO_RETRY).json())


class AsyncErsClient:
    """The same calls as :class:`ErsClient`, as coroutines (``async with``)."""

    def __init__(
        self,
        base_url: str = DEFAULT_URL,
        *,
        admin_token: str | None = None,
        label_token: str | None = None,
        timeout: Timeout = DEFAULT_TIMEOUT,
        verify_timeout: float = VERIFY_TIMEOUT_S,
        retry: RetryPolicy | None = None,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        self.admin_token = admin_token
        self.label_token = label_token
        self.verify_timeout = verify_timeout
        self.retry = retry or RetryPolicy()
        self._http = httpx.AsyncClient(
            base_url=base_url,
            timeout=timeout,
            transport=transport or httpx.AsyncHTTPTransport(socket_options=SOCKET_OPTIONS),
        )

    async def __aenter__(self) -> AsyncErsClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    async def close(self) -> None:
        await self._http.aclose()

    async def _request(
        self,
        method: str,
        path: str,
        *,
        idempotent: bool = True,
        retry: RetryPolicy | None = None,
        **kw: Any,
    ) -> Any:
        policy = retry or self.retry
        started = time.monotonic()
        attempt = 0
        while True:
            try:
                return check(await self._http.request(method, path, **kw))
            except ErsApiError as err:
                delay = policy.delay(attempt, started, error=err, idempotent=idempotent)
                if delay is None:
                    raise
            except httpx.TransportError as exc:
                delay = policy.delay(attempt, started, exc=exc, idempotent=idempotent)
                if delay is None:
                    raise _transport_error(self._http.base_url, exc) from exc
            await asyncio.sleep(delay)
            attempt += 1

    async def estimate(
        self,
        scene: Any,
        *,
        grid: Grid | None = None,
        current_position: Sequence[float] | None = None,
        distance_weight: float | None = None,
        top_k: int | None = None,
        verify: int = 0,
        paths: bool = False,
        advice: bool = False,
    ) -> Estimate:
        body = estimate_body(
            scene, grid, current_position, top_k, verify, paths, advice, distance_weight
        )
        kw: dict[str, Any] = {"timeout": self.verify_timeout} if verify else {}
        r = await self._request("POST", "/v1/estimate", json=body, **kw)
        return Estimate.model_validate(r.json())

    async def estimate_png(
        self,
        scene: Any,
        *,
        grid: Grid | None = None,
        current_position: Sequence[float] | None = None,
        distance_weight: float | None = None,
        top_k: int | None = None,
    ) -> bytes:
        body = estimate_body(scene, grid, current_position, top_k, 0, False, False, distance_weight)
        r = await self._request("POST", "/v1/estimate", json=body, headers={"Accept": PNG})
        return bytes(r.content)

    async def submit_label(
        self, scene: Any, *, grid: Grid | None = None, idempotency_key: str | None = None
    ) -> Label:
        body = estimate_body(scene, grid, None, None)
        headers = {
            **label_headers(self.label_token),
            "Idempotency-Key": idempotency_key or new_idempotency_key(),
        }
        r = await self._request("POST", "/v1/labels", json=body, headers=headers)
        return Label.model_validate(r.json())

    async def get_label(self, label_id: str) -> Label:
        return Label.model_validate((await self._request("GET", f"/v1/labels/{label_id}")).json())

    async def cancel_label(self, label_id: str) -> Label:
        r = await self._request(
            "DELETE", f"/v1/labels/{label_id}", headers=label_headers(self.label_token)
        )
        return Label.model_validate(r.json())

    async def label(
        self,
        scene: Any,
        *,
        grid: Grid | None = None,
        wait: bool = True,
        progress: Callable[[Label], Awaitable[None] | None] | None = None,
        poll_s: float = 0.5,
        timeout_s: float = 3600.0,
    ) -> Label:
        _check_poll(poll_s, timeout_s)
        job = await self.submit_label(scene, grid=grid)
        if not wait:
            return job
        deadline = time.monotonic() + timeout_s
        last = None
        while True:
            cur = await self.get_label(job.id)
            if progress is not None and cur != last:
                out = progress(cur)
                if out is not None:
                    await out
            last = cur
            if cur.done:
                return cur
            if time.monotonic() > deadline:
                raise ErsTimeout(f"label {job.id} not finished after {timeout_s:.0f} s")
            await asyncio.sleep(poll_s)

    async def labels(self, page_size: int = 100) -> AsyncIterator[LabelSummary]:
        """``async for summary in ers.labels(): ...``"""
        params: dict[str, Any] = {"limit": page_size}
        while True:
            page = (await self._request("GET", "/v1/labels", params=params)).json()
            for doc in page["labels"]:
                yield LabelSummary.model_validate(doc)
            if not page.get("next_cursor"):
                return
            params = {"limit": page_size, "cursor": page["next_cursor"]}

    async def models(self) -> ModelList:
        return ModelList.model_validate((await self._request("GET", "/v1/models")).json())

    async def active_model(self) -> ModelInfo:
        return ModelInfo.model_validate((await self._request("GET", "/v1/models/active")).json())

    async def get_model(self, version: str) -> ModelInfo:
        r = await self._request("GET", f"/v1/models/{version}")
        return ModelInfo.model_validate(r.json())

    async def activate(self, version: str) -> ModelInfo:
        r = await self._request(
            "POST",
            f"/v1/admin/models/{version}/activate",
            headers=admin_headers(self.admin_token),
        )
        return ModelInfo.model_validate(r.json())

    async def rollback(self) -> ModelInfo:
        r = await self._request(
            "POST", "/v1/admin/models/rollback", headers=admin_headers(self.admin_token)
        )
        return ModelInfo.model_validate(r.json())

    async def retrain(
        self,
        *,
        activation: str = "if_not_worse",
        wait: bool = True,
        progress: Callable[[Job], Awaitable[None] | None] | None = None,
        poll_s: float = 1.0,
        timeout_s: float = 3600.0,
    ) -> Job:
        _check_activation(activation)
        _check_poll(poll_s, timeout_s)
        r = await self._request(
            "POST",
            "/v1/admin/retrain",
            json={"activation": activation},
            headers=admin_headers(self.admin_token),
            idempotent=False,
        )
        job = Job.model_validate(r.json())
        if not wait:
            return job
        deadline = time.monotonic() + timeout_s
        while True:
            cur = await self.get_job(job.id)
            if progress is not None:
                out = progress(cur)
                if out is not None:
                    await out
            if cur.done:
                return cur
            if time.monotonic() > deadline:
                raise ErsTimeout(f"retrain job {job.id} not finished after {timeout_s:.0f} s")
            await asyncio.sleep(poll_s)

    async def get_job(self, job_id: str) -> Job:
        return Job.model_validate((await self._request("GET", f"/v1/jobs/{job_id}")).json())

    async def health(self) -> Health:
        return Health.model_validate((await self._request("GET", "/healthz")).json())

    async def ready(self) -> Health:
        r = await self._request("GET", "/readyz", retry=NO_RETRY)
        return Health.model_validate(r.json())


__all__ = ["AsyncErsClient", "ErsClient", "scene_dict"]
