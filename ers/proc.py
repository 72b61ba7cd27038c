"""Process lifetime helpers (Linux): children that do not outlive their parent."""

from __future__ import annotations

import ctypes
import os
import signal
import sys

_PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGKILL, parent_pid: int | None = None) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent dies (for
    ``preexec_fn`` or the first line of a child). If the parent is already gone
    (``parent_pid`` given and no longer our parent), exit at once. False where the kernel
    cannot do it (not Linux); callers then rely on their own parent-PID watch."""
    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
        return False
    if parent_pid is not None and os.getppid() != parent_pid:
        os._exit(1)
    return True


def exit_when_orphaned(parent_pid: int, interval_s: float = 1.0) -> None:
    """Exit this process (status 0, no clean-up) soon after its parent ``parent_pid`` is
    gone: at once if it already is, then a daemon thread compares the parent PID every
    ``interval_s``. For the initializer of a process pool's workers (pass the pool owner's
    ``os.getpid()`` in ``initargs``: a child that read its parent only after the parent
    died would watch its new one), which otherwise outlive a parent killed without
    closing its pool (``kill -9``, a supervisor's timeout), idle or still planning.
    Unlike the kernel's parent-death signal it follows the parent *process*: a pool's
    processes are started from whichever of its threads submitted first, and threads
    come and go."""
    import threading
    import time

    if os.getppid() != parent_pid:
        os._exit(0)

    def watch() -> None:
        while True:
            time.sleep(interval_s)
            if os.getppid() != parent_pid:
                os._exit(0)

    threading.Thread(target=watch, name="ers-orphan-watch", daemon=True).start()
