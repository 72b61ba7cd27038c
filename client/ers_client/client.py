"""``ErsClient`` (blocking) and ``AsyncErsClient`` (asyncio) for the ERS placement service.

from ers_client import ErsClient

with ErsClient("http://127.0.0.1:8000") as ers:
    est = ers.estimate(scene, grid=(40, 40), current_position=(0.1, -0.5))
    if est.best is not None:
        drive_to(est.best.x, est.best.y)  # metres, scene frame (target at the origin)
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable, Iterator, Mapping, Sequence
from typing import Any

import httpx

from ers_client._core import (
    DEFAULT_URL,
    SOCKET_OPTIONS,
    RetryPolicy,
    admin_headers,
    check,
    estimate_body,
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
PNG = "image/png"


class ErsClient:
    """A blocking client; one keep-alive connection pool, closed by ``close()`` or ``with``.

    Parameters
    ----------
    base_url:
        Where ``ers serve`` listens (default ``http://127.0.0.1:8000``).
    admin_token:
        The service's ``ERS_ADMIN_TOKEN``, for ``activate``, ``rollback`` and ``retrain``.
    timeout:
        Seconds for one HTTP request (connect, read, write).
    retry:
        When and how long to retry (:class:`RetryPolicy`).
    """

    def __init__(
        self,
        base_url: str = DEFAULT_URL,
        *,
        admin_token: str | None = None,
        timeout: float = 30.0,
        retry: RetryPolicy | None = None,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        self.admin_token = admin_token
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
    def _request(self, method: str, path: str, *, idempotent: bool = True, **kw: Any) -> Any:
        started = time.monotonic()
        attempt = 0
        while True:
            try:
                return check(self._http.request(method, path, **kw))
            except ErsApiError as err:
                delay = self.retry.delay(attempt, started, error=err, idempotent=idempotent)
                if delay is None:
                    raise
            except httpx.TransportError as exc:
                delay = self.retry.delay(attempt, started, exc=exc, idempotent=idempotent)
                if delay is None:
                    raise ErsConnectionError(
                        f"cannot reach the ERS service at {self._http.base_url}: "
                        f"{type(exc).__name__}: {exc}"
                    ) from exc
            time.sleep(delay)
            attempt += 1

    # ------------------------------------------------------------------ estimates
    def estimate(
        self,
        scene: Any,
        *,
        grid: Grid | None = None,
        current_position: Sequence[float] | None = None,
        top_k: int | None = None,
        verify: int = 0,
        paths: bool = False,
        advice: bool = False,
    ) -> Estimate:
        """The estimated ERS grid and recommended base pose of ``scene`` (a scene JSON
        object like ``examples/scene.json``); ``grid`` as ``(nx, ny)`` or a grid object,
        ``current_position`` the arm base now (m). ``verify=K`` plans the K best
        candidates exactly (about a second) and recommends the best verified one
        (``best.verified``, ``best.ers_exact``, ``verified``); ``paths`` adds their
        joint-space paths; ``advice`` ranks the obstacles by how much removing each helps."""
        body = estimate_body(scene, grid, current_position, top_k, verify, paths, advice)
        return Estimate.model_validate(self._request("POST", "/v1/estimate", json=body).json())

    def estimate_png(
        self,
        scene: Any,
        *,
        grid: Grid | None = None,
        current_position: Sequence[float] | None = None,
        top_k: int | None = None,
    ) -> bytes:
        """The heatmap picture (PNG bytes) of the same estimate."""
        body = estimate_body(scene, grid, current_position, top_k)
        r = self._request("POST", "/v1/estimate", json=body, headers={"Accept": PNG})
        return bytes(r.content)

    # ------------------------------------------------------------------ labels
    def submit_label(self, scene: Any, *, grid: Grid | None = None) -> Label:
        """Queue exact labelling of ``scene``; returns at once (status ``queued``)."""
        body = estimate_body(scene, grid, None, None)
        doc = self._request("POST", "/v1/labels", json=body, idempotent=False).json()
        return Label.model_validate(doc)

    def get_label(self, label_id: str) -> Label:
        return Label.model_validate(self._request("GET", f"/v1/labels/{label_id}").json())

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
        is finished or failed (``progress`` is called with each new state) and returns it;
        ``result`` then holds the label document. ErsTimeout after ``timeout_s``."""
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
        """Readiness (model loaded, Redis reachable); Unavailable when not ready."""
        return Health.model_validate(self._request("GET", "/readyz").json())


class AsyncErsClient:
    """The same calls as :class:`ErsClient`, as coroutines (``async with``)."""

    def __init__(
        self,
        base_url: str = DEFAULT_URL,
        *,
        admin_token: str | None = None,
        timeout: float = 30.0,
        retry: RetryPolicy | None = None,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        self.admin_token = admin_token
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

    async def _request(self, method: str, path: str, *, idempotent: bool = True, **kw: Any) -> Any:
        started = time.monotonic()
        attempt = 0
        while True:
            try:
                return check(await self._http.request(method, path, **kw))
            except ErsApiError as err:
                delay = self.retry.delay(attempt, started, error=err, idempotent=idempotent)
                if delay is None:
                    raise
            except httpx.TransportError as exc:
                delay = self.retry.delay(attempt, started, exc=exc, idempotent=idempotent)
                if delay is None:
                    raise ErsConnectionError(
                        f"cannot reach the ERS service at {self._http.base_url}: "
                        f"{type(exc).__name__}: {exc}"
                    ) from exc
            await asyncio.sleep(delay)
            attempt += 1

    async def estimate(
        self,
        scene: Any,
        *,
        grid: Grid | None = None,
        current_position: Sequence[float] | None = None,
        top_k: int | None = None,
        verify: int = 0,
        paths: bool = False,
        advice: bool = False,
    ) -> Estimate:
        body = estimate_body(scene, grid, current_position, top_k, verify, paths, advice)
        r = await self._request("POST", "/v1/estimate", json=body)
        return Estimate.model_validate(r.json())

    async def estimate_png(
        self,
        scene: Any,
        *,
        grid: Grid | None = None,
        current_position: Sequence[float] | None = None,
        top_k: int | None = None,
    ) -> bytes:
        body = estimate_body(scene, grid, current_position, top_k)
        r = await self._request("POST", "/v1/estimate", json=body, headers={"Accept": PNG})
        return bytes(r.content)

    async def submit_label(self, scene: Any, *, grid: Grid | None = None) -> Label:
        body = estimate_body(scene, grid, None, None)
        r = await self._request("POST", "/v1/labels", json=body, idempotent=False)
        return Label.model_validate(r.json())

    async def get_label(self, label_id: str) -> Label:
        return Label.model_validate((await self._request("GET", f"/v1/labels/{label_id}")).json())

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

    async def models(self) -> ModelList:
        return ModelList.model_validate((await self._request("GET", "/v1/models")).json())

    async def active_model(self) -> ModelInfo:
        return ModelInfo.model_validate((await self._request("GET", "/v1/models/active")).json())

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

    async def get_job(self, job_id: str) -> Job:
        return Job.model_validate((await self._request("GET", f"/v1/jobs/{job_id}")).json())

    async def health(self) -> Health:
        return Health.model_validate((await self._request("GET", "/healthz")).json())


__all__ = ["AsyncErsClient", "ErsClient", "scene_dict"]
