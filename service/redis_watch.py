"""Keeps the embedded redis-server of ``ers serve`` alive.

If it dies (killed, crashed), it is started again on the same port with the same
password, from its append-only file, after a backoff (0.5 s doubling to 10 s; back to 0.5
s once it has run for a minute). After ``MAX_RESTARTS_PER_MINUTE`` restarts within a
minute serve gives up: it logs why and stops itself with a non-zero exit status, so an
outer supervisor (systemd, Docker) takes over. With an external ``ERS_REDIS_URL``
nothing is watched: the API reports not-ready until that Redis answers again.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from collections.abc import Callable

from service.embedded_redis import EmbeddedRedis, RedisStartError

logger = logging.getLogger("ers.service")

MAX_RESTARTS_PER_MINUTE = 5
BACKOFF_START_S = 0.5
BACKOFF_MAX_S = 10.0
POLL_S = 0.25


class RedisWatch:
    def __init__(
        self,
        server: EmbeddedRedis,
        *,
        say: Callable[[str], None] = print,
        give_up: Callable[[], None] | None = None,
    ) -> None:
        self.server = server
        self.say = say
        self.give_up = give_up or (lambda: os.kill(os.getpid(), signal.SIGTERM))
        self.failed = False  # gave up: serve must exit non-zero
        self.restarts: list[float] = []  # monotonic times
        self._stop = threading.Event()
        # Started from a thread that lives as long as serve: redis-server's parent-death
        # signal is tied to the thread that started it.
        self._thread = threading.Thread(target=self._run, name="ers-redis-watch", daemon=True)

    def start(self) -> RedisWatch:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)

    def _run(self) -> None:
        backoff = BACKOFF_START_S
        up_since = time.monotonic()
        while not self._stop.wait(POLL_S):
            proc = self.server.process
            if proc is None or proc.poll() is None:
                if time.monotonic() - up_since > 60.0:
                    backoff = BACKOFF_START_S
                continue
            now = time.monotonic()
            self.restarts = [t for t in self.restarts if now - t < 60.0]
            if len(self.restarts) >= MAX_RESTARTS_PER_MINUTE:
                self.failed = True
                self.say(
                    f"redis-server died {len(self.restarts) + 1} times within a minute; "
                    "giving up and stopping (exit status 1)"
                )
                self.give_up()
                return
            self.say(
                f"redis-server exited with {proc.returncode}; restarting it in {backoff:.1f} s "
                "(same port and password, from its append-only file)"
            )
            if self._stop.wait(backoff):
                return
            backoff = min(BACKOFF_MAX_S, backoff * 2)
            self.restarts.append(time.monotonic())
            try:
                self.server.start()
            except (RedisStartError, OSError) as exc:
                self.say(f"redis-server did not start again: {exc}")
                continue
            up_since = time.monotonic()
            self.say(f"redis-server is back at {self.server.redacted_url}")
