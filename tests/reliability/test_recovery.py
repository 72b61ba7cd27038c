"""``worker.recovery.requeue_abandoned`` against a real Redis, with hand-made registry
states (the end-to-end kills are in test_worker_faults.py)."""

from __future__ import annotations

import os
import socket
import time

import pytest
from redis import Redis
from rq import Queue, Retry
from rq.job import Job, JobStatus
from rq.registry import StartedJobRegistry
from rq.serializers import JSONSerializer

from worker.recovery import requeue_abandoned, worker_alive

QUEUE = "ers"


def _started_job(conn: Redis, worker_name: str, retries: int | None) -> Job:
    """A job as a worker leaves it when it dies: STARTED, in the started registry with an
    expiry far away (RQ's own clean-up would not touch it for a long time)."""
    queue = Queue(QUEUE, connection=conn, serializer=JSONSerializer)
    job = queue.enqueue(
        "worker.jobs.label_chunk", args=("x",), retry=Retry(max=retries) if retries else None
    )
    conn.lrem(queue.key, 0, job.id)  # dequeued
    conn.hset(job.key, mapping={"status": JobStatus.STARTED.value, "worker_name": worker_name})
    registry = StartedJobRegistry(QUEUE, connection=conn, serializer=JSONSerializer)
    conn.zadd(registry.key, {f"{job.id}:exec1": time.time() + 3600})
    return job


def _register_worker(conn: Redis, name: str, pid: int, host: str | None = None) -> None:
    conn.hset(f"rq:worker:{name}", mapping={"hostname": host or socket.gethostname(), "pid": pid})


def _status(conn: Redis, job: Job) -> str:
    return Job.fetch(job.id, connection=conn, serializer=JSONSerializer).get_status().value


def test_job_of_a_vanished_worker_is_retried(redis_url: str):
    conn = Redis.from_url(redis_url)
    job = _started_job(conn, "ghost", retries=3)
    assert requeue_abandoned(conn, [QUEUE]) == [job.id]
    assert _status(conn, job) == "queued"
    assert Job.fetch(job.id, connection=conn, serializer=JSONSerializer).retries_left == 2
    assert job.id in Queue(QUEUE, connection=conn).job_ids
    assert requeue_abandoned(conn, [QUEUE]) == []  # idempotent


def test_job_of_a_dead_local_process_is_retried(redis_url: str):
    conn = Redis.from_url(redis_url)
    dead_pid = 2**22 + 12345  # above the usual pid_max
    _register_worker(conn, "dead", dead_pid)
    assert not worker_alive(conn, "dead")
    job = _started_job(conn, "dead", retries=1)
    assert requeue_abandoned(conn, [QUEUE]) == [job.id]
    assert _status(conn, job) == "queued"


def test_out_of_retries_the_job_fails(redis_url: str):
    conn = Redis.from_url(redis_url)
    job = _started_job(conn, "ghost", retries=None)
    assert requeue_abandoned(conn, [QUEUE]) == [job.id]
    assert _status(conn, job) == "failed"
    result = Job.fetch(job.id, connection=conn, serializer=JSONSerializer).latest_result()
    assert result is not None and "AbandonedJobError" in (result.exc_string or "")


@pytest.mark.parametrize("where", ["this host, live pid", "another host"])
def test_live_or_remote_workers_are_left_alone(redis_url: str, where: str):
    conn = Redis.from_url(redis_url)
    if where == "another host":
        _register_worker(conn, "w", 2**22 + 1, host="some-other-machine")
    else:
        _register_worker(conn, "w", os.getpid())
    job = _started_job(conn, "w", retries=3)
    assert requeue_abandoned(conn, [QUEUE]) == []
    assert _status(conn, job) == "started"


def test_one_recovery_at_a_time(redis_url: str):
    conn = Redis.from_url(redis_url)
    job = _started_job(conn, "ghost", retries=3)
    conn.set(f"ers:recovery-lock:{QUEUE}", 1, ex=30)  # another worker is recovering
    assert requeue_abandoned(conn, [QUEUE]) == []
    conn.delete(f"ers:recovery-lock:{QUEUE}")
    assert requeue_abandoned(conn, [QUEUE]) == [job.id]
