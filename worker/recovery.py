"""Requeue jobs whose worker died mid-job (SIGKILL, power loss, a crashed container).

RQ's own clean-up only notices such a job once its entry in the StartedJobRegistry
expires (the worker's heartbeat TTL: at least a minute after the last heartbeat). This
module looks sooner: a started job whose worker

* has no record in Redis any more (it deregistered on a cold shutdown, or its record
  expired), or
* ran on this machine (same host name) under a process id that no longer exists,

is abandoned. Its registry entry is marked expired and RQ's ``StartedJobRegistry.cleanup``
does the rest: the job is retried if it has retries left (chunk and aggregation jobs have
:data:`service.queue.CHUNK_RETRIES`), else it is moved to the failed registry and its
dependents run (so a labelling request ends ``failed`` with the reason, never stuck).

Running a chunk twice is harmless: its result is written with HSETNX under its chunk id
and progress is a SET of chunk ids (see :mod:`worker.jobs`).

Called by every worker at start-up and from its periodic maintenance
(:data:`worker.RECOVERY_INTERVAL_S`).
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Sequence
from typing import Any

from redis import Redis
from rq.registry import StartedJobRegistry
from rq.serializers import JSONSerializer

logger = logging.getLogger("ers.worker")

#: Lifetime of the lock that keeps two workers from recovering one queue at once (s);
#: short, so a worker killed while holding it delays recovery only this long.
RECOVERY_LOCK_TTL_S = 30
#: Score given to an abandoned entry so that ``cleanup(timestamp=...)`` takes only it.
_EXPIRED_SCORE = 1


def _text(value: bytes | str | None) -> str | None:
    return value.decode() if isinstance(value, bytes) else value


def pid_alive(pid: int) -> bool:
    """Whether a process with this id exists on this machine."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # exists, owned by someone else
    return True


def worker_alive(conn: Redis, worker_name: str | None, *, hostname: str | None = None) -> bool:
    """False when the worker is known to be gone (no record, or a dead local process)."""
    if not worker_name:
        return False
    host, pid = (_text(v) for v in conn.hmget(f"rq:worker:{worker_name}", ["hostname", "pid"]))
    if host is None and pid is None:
        return False  # deregistered (cold shutdown) or its record expired
    if host == (hostname or socket.gethostname()) and pid is not None and pid.isdigit():
        return pid_alive(int(pid))
    return True  # another machine: RQ's heartbeat expiry decides


def requeue_abandoned(conn: Redis, queue_names: Sequence[str]) -> list[str]:
    """Retry (or fail, when out of retries) every started job whose worker is gone.

    Returns the ids of the jobs handled.
    """
    handled: list[str] = []
    for name in queue_names:
        lock = f"ers:recovery-lock:{name}"
        if not conn.set(lock, os.getpid(), nx=True, ex=RECOVERY_LOCK_TTL_S):
            continue  # another worker is at it; the next pass will look again
        try:
            handled += _requeue_queue(conn, name)
        finally:
            conn.delete(lock)
    return handled


def _requeue_queue(conn: Redis, name: str) -> list[str]:
    registry = StartedJobRegistry(name, connection=conn, serializer=JSONSerializer)
    abandoned: dict[str, float] = {}
    entries: list[Any] = conn.zrange(registry.key, 0, -1)
    for raw in entries:
        entry = _text(raw) or ""
        job_id = entry.split(":", 1)[0]  # entries are "<job id>:<execution id>"
        status, worker_name = (
            _text(v) for v in conn.hmget(f"rq:job:{job_id}", ["status", "worker_name"])
        )
        if status == "started" and not worker_alive(conn, worker_name):
            abandoned[entry] = _EXPIRED_SCORE
    if not abandoned:
        return []
    conn.zadd(registry.key, abandoned)  # type: ignore[arg-type,type-var]
    registry.cleanup(timestamp=_EXPIRED_SCORE)
    ids = [entry.split(":", 1)[0] for entry in abandoned]
    for job_id in ids:
        logger.warning(
            "job %s was abandoned by a dead worker: retried if it has retries left, "
            "else marked failed",
            job_id,
        )
    return ids


__all__ = ["pid_alive", "requeue_abandoned", "worker_alive"]
