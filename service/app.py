"""The FastAPI app factory. Nothing is built at import time: ``create_app(settings)``
makes the store, the model holder, the Redis client (which connects lazily) and the
metrics registry of one app."""

from __future__ import annotations

import json
import logging
import os
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.routing import APIRoute
from redis import Redis

from model_store import ModelStore
from model_store.labels import LabelStore
from service.errors import PROBLEM_JSON, install_error_handlers
from service.guard import ClientLimitMiddleware
from service.metrics import ServiceMetrics
from service.middleware import BodyLimitMiddleware, MetricsMiddleware
from service.model_holder import ModelHolder
from service.pagination import CursorCodec
from service.queue import JobQueue
from service.response_cache import ResponseCache
from service.routes import router
from service.settings import Settings
from service.spare_core import SpareCore
from service.state import ServiceState
from service.verifier import Verifier
from service.web import install_web

logger = logging.getLogger("ers.service")

#: Set by ``ers serve`` for its API processes: the PID of serve, which they exit without
#: once it is gone (``kill -9`` of serve alone left them serving on the port).
SERVE_PID_ENV = "ERS_SERVE_PID"


def _exit_with_serve() -> None:
    """In an API process that ``ers serve`` started (its parent is the PID it set):
    exit soon after serve is gone, as its other children do."""
    serve_pid = os.environ.get(SERVE_PID_ENV, "")
    if serve_pid.isdigit() and int(serve_pid) == os.getppid():
        from ers.proc import exit_when_orphaned

        exit_when_orphaned(int(serve_pid))


API_VERSION = "1.0.0"
#: Seconds to wait for Redis to answer before a request gives up.
REDIS_TIMEOUT_S = 5.0


def _operation_id(route: APIRoute) -> str:
    """Stable operation ids: the route's name (set explicitly on every route)."""
    return route.name


#: FastAPI's own 422 schema, which it declares on every route with a parameter unless the
#: route declares a 422 itself; our routes declare 422 (as ErrorBody) where it can happen.
_FASTAPI_422 = "#/components/schemas/HTTPValidationError"


def _problem_openapi(app: FastAPI) -> dict[str, Any]:
    """FastAPI's document, with every 4xx/5xx response declared as
    ``application/problem+json`` (what the error handlers send) instead of JSON, and
    without the 422 FastAPI adds to routes whose parameters cannot fail validation (a
    plain string in the path)."""
    if app.openapi_schema is None:
        from fastapi.openapi.utils import get_openapi

        doc = get_openapi(
            title=app.title,
            version=app.version,
            description=app.description,
            routes=app.routes,
        )
        for methods in doc.get("paths", {}).values():
            for op in methods.values():
                responses = op.get("responses", {})
                auto = responses.get("422", {}).get("content", {}).get("application/json", {})
                if auto.get("schema", {}).get("$ref") == _FASTAPI_422:
                    del responses["422"]
                for status_code, resp in responses.items():
                    content = resp.get("content", {})
                    if str(status_code)[0] in "45" and "application/json" in content:
                        content[PROBLEM_JSON] = content.pop("application/json")
        schemas = doc.get("components", {}).get("schemas", {})
        if _FASTAPI_422 not in json.dumps(doc.get("paths", {})):
            schemas.pop("HTTPValidationError", None)
            schemas.pop("ValidationError", None)
        app.openapi_schema = doc
    return app.openapi_schema


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings if settings is not None else Settings()
    metrics = ServiceMetrics()
    store = ModelStore(settings.models_dir)
    labels = LabelStore(settings.labels_dir)
    url = settings.redis_url_value()
    redis = (
        None
        if url is None
        else Redis.from_url(url, socket_timeout=REDIS_TIMEOUT_S, socket_connect_timeout=2.0)
    )
    jobs = None if redis is None else JobQueue(redis, settings, labels, metrics)
    if jobs is not None:
        metrics.add_job_counts(jobs.job_counts)
    state = ServiceState(
        settings=settings,
        store=store,
        labels=labels,
        models=ModelHolder(
            store, check_interval_s=settings.model_check_interval_s, metrics=metrics
        ),
        metrics=metrics,
        redis=redis,
        jobs=jobs,
        responses=ResponseCache(
            settings.estimate_cache_entries, settings.estimate_cache_mib * 1024 * 1024
        ),
        grids=ResponseCache(
            settings.estimate_cache_entries,
            settings.estimate_cache_mib * 1024 * 1024,
            size=lambda e: int(e.ers.nbytes + e.std.nbytes) + 256,
        ),
        verifier=Verifier(
            settings.verify_processes,
            settings.verify_timeout_s,
            warm=settings.verify_warm,
        ),
        cursors=CursorCodec(settings.data_dir / "cursor.key"),
        spare=SpareCore(settings.spare_core),
    )

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        _exit_with_serve()
        state.models.refresh(force=True)
        if settings.verify_warm:
            state.verifier.start()
        if state.models.loaded is None:
            logger.warning(
                "no model loaded at start-up (%s); estimates answer 503 until one is activated",
                state.models.last_error or "the model store has no active version",
            )
        try:
            yield
        finally:
            state.verifier.close()
            state.spare.close()
            if redis is not None:
                redis.close()

    app = FastAPI(
        title="ERS placement service",
        version=API_VERSION,
        description=(
            "Ease of Reach Score for a wheelchair-mounted Kinova JACO2 arm: fast estimates, "
            "exact labelling on workers, retraining and model versions. Units: metres, "
            "radians. Admin routes need the `X-Admin-Token` header."
        ),
        generate_unique_id_function=_operation_id,
        lifespan=lifespan,
    )
    app.openapi = lambda: _problem_openapi(app)  # type: ignore[method-assign]
    app.state.ers = state
    install_error_handlers(app)
    app.include_router(router)
    install_web(app)
    # Outermost last: metrics see every request, including those refused as too large.
    app.add_middleware(BodyLimitMiddleware, max_body_bytes=settings.max_body_bytes)
    app.add_middleware(ClientLimitMiddleware, limit=settings.max_requests_per_client)
    app.add_middleware(MetricsMiddleware, metrics=metrics)
    return app
