"""A helper thread for half of an estimate's trees, offered while a core is idle.

One client waiting for an estimate keeps one core busy and leaves the other idle; the
forest's kernel releases the GIL, so a second thread can walk half of the trees at the
same time (``CompactForest.predict_all(x, helper)``). Under load every core is busy
already and a split would only add a hand-over, so the helper is offered only while the
kernel's count of runnable tasks (``/proc/loadavg``, read at each request, about 5 us) is
below the number of cores. Elsewhere than Linux, or on one core, it is never offered.
"""

from __future__ import annotations

import os
from concurrent.futures import Executor, ThreadPoolExecutor

LOADAVG = "/proc/loadavg"


class SpareCore:
    """``spare()`` returns the helper executor now, or None when no core is idle."""

    def __init__(self, enabled: bool = True) -> None:
        self.cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1
        self._fd: int | None = None
        self._pool: ThreadPoolExecutor | None = None
        if enabled and self.cores >= 2 and os.path.exists(LOADAVG):
            self._fd = os.open(LOADAVG, os.O_RDONLY)
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="ers-trees")

    def running(self) -> int | None:
        """Tasks running or runnable on the whole machine now (the caller included)."""
        if self._fd is None:
            return None
        # "0.52 0.58 0.59 2/345 12345": the fourth field is running/total
        return int(os.pread(self._fd, 128, 0).split()[3].split(b"/")[0])

    def spare(self) -> Executor | None:
        running = self.running()
        if running is None or running >= self.cores:
            return None
        return self._pool

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False)
            self._pool = None
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
