"""Enqueueing work on RQ and reading its state back. Jobs are named by dotted path, so the
service never imports the ``worker`` package (nor PyBullet).

Jobs are stored with RQ's JSONSerializer (the workers use it too): arguments and results
are plain JSON, and nothing read back from Redis is unpickled.

A labelling request becomes one chunk job per ``label_chunk_rows`` grid rows on the label
queue (``ers-label``: workers on any machine; the scene goes in and the partial label
comes out through Redis) and one aggregation job on the store queue (``ers-store``: only
workers that see the data dir) that depends on all of them (``allow_failure``: it runs
even when a chunk failed for good, and reports which). Retraining is a store-queue job
too. No job carries a path: a store-side worker uses its own ``ERS_DATA_DIR`` and
``ERS_DATASETS_DIR``. The job paths, Redis keys, job ids and label states both sides
agree on are in :mod:`ers.labeljobs`.
"""

from __future__ import annotations

import hashlib
import json
import re
import uuid
from datetime import UTC, datetime
from typing import Any

from fastapi.exceptions import RequestValidationError
from redis import Redis
from rq import Queue, Retry
from rq.exceptions import NoSuchJobError
from rq.job import Dependency, Job, JobStatus
from rq.serializers import JSONSerializer

from ers.labeljobs import (
    CHUNK_JOB_RE,
    LABEL_AGGREGATE_FUNC,
    LABEL_CHUNK_FUNC,
    LABEL_KEYS_TTL_S,
    RETRAIN_FUNC,
    TERMINAL_STATES,
    LabelState,
    aggregate_job_id,
    chunk_id,
    chunk_job_id,
    label_keys,
)
from ers.scene import Scene
from model_store.labels import LabelNotFound, LabelStore, is_label_id, new_label_id
from service.errors import Conflict, NotFound, TooManyRequests
from service.metrics import ServiceMetrics
from service.schemas import (
    ExactLabel,
    JobInfo,
    JobKind,
    JobState,
    LabelStatus,
    Progress,
    utc_time,
)
from service.settings import Settings

CHUNK_RETRIES = 3
#: Seconds a client refused by backpressure is asked to wait (Retry-After).
BACKPRESSURE_RETRY_S = 30
JOB_ID_RE = re.compile(r"^[A-Za-z0-9_-]{1,128}$")
#: How long an Idempotency-Key of POST /v1/labels is remembered (s).
IDEMPOTENCY_TTL_S = 24 * 3600
#: The extra keys a stored label document has beside ``LabelResult.to_json()``.
_STORE_ONLY_KEYS = ("label_id", "created", "obstacle_count")


def chunk_rows(ny: int, rows_per_chunk: int) -> list[list[int]]:
    return [list(range(r, min(r + rows_per_chunk, ny))) for r in range(0, ny, rows_per_chunk)]


def _text(value: bytes | str) -> str:
    return value.decode() if isinstance(value, bytes) else value


def _last_line(text: str | None) -> str | None:
    if not text:
        return None
    lines = [line for line in text.strip().splitlines() if line.strip()]
    return lines[-1] if lines else None


#: RQ's job statuses in the API's words (JobState, the labels' words). RQ's ``canceled``
#: and ``stopped`` (a running job stopped by a cancel) are both cancelled; every other
#: status (created, queued, deferred, scheduled, ...) is a job still waiting: queued.
_JOB_STATES = {
    JobStatus.STARTED: JobState.STARTED,
    JobStatus.FINISHED: JobState.FINISHED,
    JobStatus.FAILED: JobState.FAILED,
    JobStatus.STOPPED: JobState.CANCELLED,
    JobStatus.CANCELED: JobState.CANCELLED,
}
#: What each job function does, so that its dotted path (a worker internal) stays here.
_JOB_KINDS = {
    RETRAIN_FUNC: JobKind.RETRAIN,
    LABEL_CHUNK_FUNC: JobKind.LABEL_CHUNK,
    LABEL_AGGREGATE_FUNC: JobKind.LABEL_MERGE,
}


def job_state(status: JobStatus | None) -> JobState:
    """The API's state of an RQ job status: queued unless it started or ended."""
    return JobState.QUEUED if status is None else _JOB_STATES.get(status, JobState.QUEUED)


class JobQueue:
    """The service side of the queue: submit labelling and retraining, report status."""

    def __init__(
        self, redis: Redis, settings: Settings, labels: LabelStore, metrics: ServiceMetrics
    ) -> None:
        self.redis = redis
        self.settings = settings
        self.labels = labels
        self.metrics = metrics
        #: chunk jobs (any machine) and store-side jobs (merge, retrain: the data dir's host)
        self.label_queue = Queue(settings.label_queue, connection=redis, serializer=JSONSerializer)
        self.store_queue = Queue(settings.store_queue, connection=redis, serializer=JSONSerializer)

    # ------------------------------------------------------------------ labelling
    def queued_cells(self) -> int:
        """Cells of the chunk jobs waiting in the label queue (not yet started)."""
        by_label: dict[str, list[str]] = {}
        for job_id in self.label_queue.get_job_ids():
            m = CHUNK_JOB_RE.match(job_id)
            if m:
                by_label.setdefault(m.group(1), []).append(m.group(2))
        if not by_label:
            return 0
        pipe = self.redis.pipeline(transaction=False)
        for label_id in by_label:
            pipe.hget(label_keys(label_id)["meta"], "chunk_cells")
        total = 0
        for (_label_id, chunks), raw in zip(by_label.items(), pipe.execute(), strict=True):
            cells: dict[str, int] = json.loads(_text(raw)) if raw else {}
            total += sum(cells.get(cid, 0) for cid in chunks)
        return total

    def submit_label(self, scene: Scene, idempotency_key: str | None = None) -> tuple[str, bool]:
        """Queue ``scene``; (label id, whether it was queued before under
        ``idempotency_key`` with the same scene). The same key with another scene within
        :data:`IDEMPOTENCY_TTL_S` is refused (422) and changes nothing."""
        if idempotency_key is None:
            return self._submit_label(scene, new_label_id()), False
        body = hashlib.sha256(scene.canonical_json().encode()).hexdigest()
        key = "ers:idem:label:" + hashlib.sha256(idempotency_key.encode()).hexdigest()
        label_id = new_label_id()
        record = json.dumps({"body": body, "id": label_id})
        if not self.redis.set(key, record, nx=True, ex=IDEMPOTENCY_TTL_S):
            raw = self.redis.get(key)
            existing = json.loads(_text(raw)) if raw else {}
            if existing.get("body") != body:
                raise RequestValidationError(
                    [
                        {
                            "loc": ("header", "Idempotency-Key"),
                            "msg": "this key was used for another scene within 24 h; use a "
                            "new key for a new scene",
                            "type": "idempotency_key_reused",
                        }
                    ]
                )
            return str(existing["id"]), True
        try:
            return self._submit_label(scene, label_id), False
        except BaseException:
            self.redis.delete(key)  # refused (429) or failed: the key may be used again
            raise

    def _submit_label(self, scene: Scene, label_id: str) -> str:
        s = self.settings
        new_cells = scene.grid.nx * scene.grid.ny
        waiting = self.queued_cells()
        if waiting + new_cells > s.max_queued_cells:
            raise TooManyRequests(
                f"{waiting} cells are already waiting to be labelled and this scene adds "
                f"{new_cells}: more than the limit of {s.max_queued_cells} "
                f"(ERS_MAX_QUEUED_CELLS). Nothing was queued; retry in "
                f"{BACKPRESSURE_RETRY_S} s or when the queue has drained.",
                headers={"Retry-After": str(BACKPRESSURE_RETRY_S)},
            )
        keys = label_keys(label_id)
        scene_json = scene.canonical_json()
        chunks = {chunk_id(rows): rows for rows in chunk_rows(scene.grid.ny, s.label_chunk_rows)}
        chunk_cells = {cid: len(rows) * scene.grid.nx for cid, rows in chunks.items()}
        self.redis.hset(
            keys["meta"],
            mapping={
                "status": LabelState.QUEUED.value,
                "created": datetime.now(UTC).isoformat(timespec="seconds"),
                "cells_total": str(scene.grid.nx * scene.grid.ny),
                "chunk_cells": json.dumps(chunk_cells),
                "aggregate_job": aggregate_job_id(label_id),
            },
        )
        chunk_jobs: dict[str, str] = {}
        for cid, rows in chunks.items():
            job_id = chunk_job_id(label_id, cid)
            self.label_queue.enqueue(
                LABEL_CHUNK_FUNC,
                args=(label_id, scene_json, rows, cid, keys),
                job_id=job_id,
                job_timeout=s.chunk_timeout_s,
                retry=Retry(max=CHUNK_RETRIES),
                result_ttl=s.job_result_ttl_s,
                failure_ttl=s.job_result_ttl_s,
                description=f"label {label_id} rows {rows[0]}..{rows[-1]}",
            )
            chunk_jobs[cid] = job_id
        # no path of ours in any job: the store-side worker writes into its own data dir
        self.store_queue.enqueue(
            LABEL_AGGREGATE_FUNC,
            args=(label_id, scene_json, chunk_jobs, keys),
            job_id=aggregate_job_id(label_id),
            # at the front once its chunks are done: a small label posted after a big one
            # is merged (and finished) as soon as its own chunks are, not after the big one
            depends_on=Dependency(
                jobs=list(chunk_jobs.values()), allow_failure=True, enqueue_at_front=True
            ),
            job_timeout=s.aggregate_timeout_s,
            retry=Retry(max=CHUNK_RETRIES),
            result_ttl=s.job_result_ttl_s,
            failure_ttl=s.job_result_ttl_s,
            description=f"label {label_id}: merge {len(chunk_jobs)} chunks",
        )
        self.metrics.jobs_enqueued.labels("label_chunk").inc(len(chunk_jobs))
        self.metrics.jobs_enqueued.labels("label_aggregate").inc()
        return label_id

    def label_status(self, label_id: str) -> LabelStatus:
        if not is_label_id(label_id):
            raise NotFound(f"no labelling request {label_id!r} (ids are 32 hex digits)")
        keys = label_keys(label_id)
        meta = {_text(k): _text(v) for k, v in self.redis.hgetall(keys["meta"]).items()}
        if not meta:
            return self._stored_status(label_id)
        chunk_cells: dict[str, int] = json.loads(meta.get("chunk_cells", "{}"))
        total = int(meta.get("cells_total", "0"))
        done_ids = {_text(m) for m in self.redis.smembers(keys["done"])}
        done = sum(chunk_cells.get(cid, 0) for cid in done_ids)
        status = meta.get("status", LabelState.QUEUED.value)
        error = meta.get("error") or None
        if status not in TERMINAL_STATES:
            agg_error = self._aggregate_failure(meta.get("aggregate_job", ""))
            if agg_error is not None:
                status, error = LabelState.FAILED.value, agg_error
            elif "started_at" in meta:
                status = LabelState.STARTED.value
        result = None
        if status == LabelState.FINISHED.value:
            try:
                result = self._result(label_id)
            except LabelNotFound:
                status, error = LabelState.FAILED.value, "finished, but the result file is gone"
        return LabelStatus(
            id=label_id,
            status=LabelState(status),
            progress=Progress(
                cells_done=done, cells_total=total, fraction=round(done / total, 4) if total else 0
            ),
            created=utc_time(meta.get("created")),
            error=error,
            result=None if result is None else ExactLabel.model_validate(result),
        )

    def cancel_label(self, label_id: str) -> LabelStatus:
        """Cancel a queued or started label: its waiting jobs leave the queue, a chunk
        being planned is stopped, the merge never runs. 409 when it already ended."""
        current = self.label_status(label_id)  # 404 when unknown
        if current.status == LabelState.CANCELLED:
            return current
        if current.status in (LabelState.FINISHED, LabelState.FAILED):
            raise Conflict(
                f"label {label_id} already {current.status.value}: there is nothing to cancel"
            )
        keys = label_keys(label_id)
        self.redis.hset(
            keys["meta"],
            mapping={
                "status": LabelState.CANCELLED.value,
                "error": "cancelled by a client",
                "finished_at": datetime.now(UTC).isoformat(timespec="seconds"),
            },
        )
        meta = {_text(k): _text(v) for k, v in self.redis.hgetall(keys["meta"]).items()}
        job_ids = [chunk_job_id(label_id, cid) for cid in json.loads(meta.get("chunk_cells", "{}"))]
        job_ids.append(meta.get("aggregate_job") or aggregate_job_id(label_id))
        for job_id in job_ids:
            self._cancel_job(job_id)
        for key in keys.values():
            self.redis.expire(key, LABEL_KEYS_TTL_S)
        self.metrics.jobs_enqueued.labels("label_cancel").inc()
        return self.label_status(label_id)

    def _cancel_job(self, job_id: str) -> None:
        from rq.command import send_stop_job_command
        from rq.exceptions import InvalidJobOperation

        try:
            job = Job.fetch(job_id, connection=self.redis, serializer=JSONSerializer)
        except NoSuchJobError:
            return
        status = job.get_status()
        try:
            if status == JobStatus.STARTED:
                send_stop_job_command(self.redis, job_id, serializer=JSONSerializer)
            elif status in (JobStatus.QUEUED, JobStatus.DEFERRED, JobStatus.SCHEDULED):
                job.cancel()
        except InvalidJobOperation:
            pass  # it ended meanwhile, or was cancelled already

    def _aggregate_failure(self, job_id: str) -> str | None:
        if not job_id:
            return None
        try:
            job = Job.fetch(job_id, connection=self.redis, serializer=JSONSerializer)
        except NoSuchJobError:
            return None
        if job.get_status() != JobStatus.FAILED:
            return None
        result = job.latest_result()
        reason = _last_line(result.exc_string if result else None) or "unknown error"
        return f"merging the chunks failed: {reason}"

    def _result(self, label_id: str) -> dict[str, Any]:
        doc = self.labels.read(label_id)
        return {k: v for k, v in doc.items() if k not in _STORE_ONLY_KEYS}

    def _stored_status(self, label_id: str) -> LabelStatus:
        """A label whose Redis keys expired (or were written by another deployment)."""
        if not self.labels.exists(label_id):
            raise NotFound(f"no labelling request {label_id!r}")
        doc = self.labels.read(label_id)
        cells = sum(len(row) for row in doc.get("ers", []))
        return LabelStatus(
            id=label_id,
            status=LabelState.FINISHED,
            progress=Progress(cells_done=cells, cells_total=cells, fraction=1.0),
            created=utc_time(doc.get("created")),
            result=ExactLabel.model_validate(
                {k: v for k, v in doc.items() if k not in _STORE_ONLY_KEYS}
            ),
        )

    # ------------------------------------------------------------------ retraining
    def submit_retrain(self, activation: str) -> str:
        s = self.settings
        job_id = f"retrain-{uuid.uuid4().hex}"
        self.store_queue.enqueue(
            RETRAIN_FUNC,
            args=(s.retrain_trees, activation),
            job_id=job_id,
            job_timeout=s.retrain_timeout_s,
            result_ttl=s.job_result_ttl_s,
            failure_ttl=s.job_result_ttl_s,
            description=f"retrain ({s.retrain_trees} trees, activation {activation})",
        )
        self.metrics.jobs_enqueued.labels("retrain").inc()
        return job_id

    # ------------------------------------------------------------------ any job
    def job_info(self, job_id: str) -> JobInfo:
        if not JOB_ID_RE.fullmatch(job_id):
            raise NotFound(f"no job {job_id!r}")
        try:
            job = Job.fetch(job_id, connection=self.redis, serializer=JSONSerializer)
        except NoSuchJobError:
            raise NotFound(f"no job {job_id!r}") from None
        status = job.get_status()
        result: Any = None
        error = None
        if status == JobStatus.FINISHED:
            result = job.return_value()
        elif status == JobStatus.FAILED:
            latest = job.latest_result()
            error = _last_line(latest.exc_string if latest else None) or "unknown error"
        if job.func_name == RETRAIN_FUNC and status in (JobStatus.FAILED, JobStatus.STOPPED):
            published = self._published_by(job.id)
            if published is not None:
                # the job's process died (or was stopped) after its version was
                # published: that version is what happened, not the failure
                status, result, error = JobStatus.FINISHED, published, None
        progress = job.meta.get("progress")
        return JobInfo(
            id=job.id,
            kind=_JOB_KINDS.get(job.func_name or ""),
            status=job_state(status),
            enqueued_at=utc_time(job.enqueued_at),
            started_at=utc_time(job.started_at),
            ended_at=utc_time(job.ended_at),
            progress=None if progress is None else str(progress),
            result=result,
            error=error,
        )

    def _published_by(self, job_id: str) -> dict[str, Any] | None:
        """The outcome of retrain job ``job_id`` as recorded in the model store: the
        version whose manifest names the job (written atomically with the publish)."""
        from model_store import ModelStore

        store = ModelStore(self.settings.models_dir)
        for manifest in store.list_versions():
            if manifest.fields.get("retrain_job") == job_id:
                activated = store.was_activated(manifest.version)
                return {
                    "version": manifest.version,
                    "activated": activated,
                    "reason": "recovered from the model store: the job's process ended "
                    "after publishing this version"
                    + ("" if activated else ", before activating it"),
                    "metrics": manifest.fields.get("metrics"),
                    "seconds": None,
                }
        return None

    def job_counts(self) -> dict[str, int]:
        qs = (self.label_queue, self.store_queue)
        return {
            "queued": sum(q.count for q in qs),
            "started": sum(q.started_job_registry.count for q in qs),
            "deferred": sum(q.deferred_job_registry.count for q in qs),
            "finished": sum(q.finished_job_registry.count for q in qs),
            "failed": sum(q.failed_job_registry.count for q in qs),
        }
