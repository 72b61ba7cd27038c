"""What one API app holds (settings, stores, the model holder, metrics, the queue).

Its own module so that ``service.app`` (which builds it) and ``service.routes`` (which
reads it) both import it and not each other.
"""

from __future__ import annotations

from dataclasses import dataclass

from redis import Redis

from ers.estimate.estimator import Estimate
from model_store import ModelStore
from model_store.labels import LabelStore
from service.metrics import ServiceMetrics
from service.model_holder import ModelHolder
from service.pagination import CursorCodec
from service.queue import JobQueue
from service.response_cache import ResponseCache
from service.settings import Settings
from service.spare_core import SpareCore
from service.verifier import Verifier


@dataclass
class ServiceState:
    """Everything one app holds; routes reach it through ``StateDep``."""

    settings: Settings
    store: ModelStore
    labels: LabelStore
    models: ModelHolder
    metrics: ServiceMetrics
    redis: Redis | None
    jobs: JobQueue | None
    responses: ResponseCache[bytes]
    grids: ResponseCache[Estimate]
    verifier: Verifier
    spare: SpareCore
    cursors: CursorCodec
