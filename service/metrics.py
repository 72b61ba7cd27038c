"""Prometheus metrics of one app, in its own CollectorRegistry (none is global)."""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable

from prometheus_client import CollectorRegistry, Counter, Histogram, generate_latest
from prometheus_client.core import GaugeMetricFamily, Metric
from prometheus_client.registry import Collector

logger = logging.getLogger("ers.service")

#: Latency buckets (s): estimates take milliseconds, PNG pictures and admin calls longer.
LATENCY_BUCKETS_S = (
    0.001,
    0.0025,
    0.005,
    0.01,
    0.02,
    0.03,
    0.05,
    0.1,
    0.15,
    0.25,
    0.5,
    1.0,
    2.5,
    5.0,
    10.0,
)

JobCounts = Callable[[], dict[str, int]]


class _JobCollector(Collector):
    """Job counts per state, read from the queue at scrape time."""

    def __init__(self, counts: JobCounts) -> None:
        self.counts = counts

    def collect(self) -> Iterable[Metric]:
        family = GaugeMetricFamily(
            "ers_jobs", "RQ jobs per state (at scrape time)", labels=["state"]
        )
        try:
            counts = self.counts()
        except Exception as exc:  # noqa: BLE001 - a scrape must not fail when Redis is down
            logger.warning("job counts unavailable for /metrics: %s", exc)
            counts = {}
        for state, count in sorted(counts.items()):
            family.add_metric([state], float(count))
        yield family


class ServiceMetrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        self.request_seconds = Histogram(
            "ers_http_request_duration_seconds",
            "HTTP request latency per route template (s)",
            ["method", "route"],
            buckets=LATENCY_BUCKETS_S,
            registry=self.registry,
        )
        self.requests = Counter(
            "ers_http_requests",
            "HTTP requests per route template and status",
            ["method", "route", "status"],
            registry=self.registry,
        )
        self.jobs_enqueued = Counter(
            "ers_jobs_enqueued", "Jobs enqueued by this process", ["kind"], registry=self.registry
        )
        self.model_reloads = Counter(
            "ers_model_reloads",
            "Model (re)loads after a change of the active version",
            ["result"],
            registry=self.registry,
        )

    def observe_request(self, method: str, route: str, status: int, seconds: float) -> None:
        self.request_seconds.labels(method, route).observe(seconds)
        self.requests.labels(method, route, str(status)).inc()

    def add_job_counts(self, counts: JobCounts) -> None:
        self.registry.register(_JobCollector(counts))

    def render(self) -> bytes:
        return generate_latest(self.registry)
