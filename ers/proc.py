"""Process helpers (Linux): children that do not outlive their parent, and long work
in a session of its own that yields the CPU to the rest."""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")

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


#: CPU priority of :func:`idle_priority` where the idle scheduling class is missing.
IDLE_FALLBACK_NICE = 19


def stop_process(proc: subprocess.Popen[Any], timeout_s: float) -> None:
    """Stop a child we started: SIGTERM, then SIGKILL after ``timeout_s``; reaped."""
    if proc.poll() is not None:
        return
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def idle_priority() -> str:
    """Put this process in the idle scheduling class (``SCHED_IDLE``), which runs only on
    CPU time no normal process of its session wants (a burst of plain estimates preempts
    it at once); at nice 19 where that class does not exist. Children inherit it. Returns
    which one it got ("idle" or "nice N")."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        os.nice(max(0, IDLE_FALLBACK_NICE - os.nice(0)))
        return f"nice {os.nice(0)}"
    return "idle"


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


def lead_background_session(nice: int) -> None:
    """Make this process the leader of a new session whose CPU weight is that of
    ``nice`` under autogroup scheduling (see :func:`call_in_background_session`); where
    there are no autogroups only the session is new. Children inherit both."""
    os.setsid()
    if sys.platform.startswith("linux"):
        try:
            with open("/proc/self/autogroup", "w") as f:
                f.write(str(int(nice)))
        except OSError:
            pass


def call_in_background_session(fn: Callable[[], T], nice: int = 10) -> T:
    """Return ``fn()``, computed in a forked child that leads a session of its own whose
    CPU weight is that of ``nice`` (Linux), for long CPU-bound work that must not slow
    the processes people wait for (a retrain while the API serves).

    Why a session: with autogroup scheduling (``/proc/sys/kernel/sched_autogroup_enabled``
    = 1, the default of many kernels and this machine's) the CPU is shared between
    sessions first and nice values only order the processes inside one, so a job at
    nice 10 still gets as much CPU as the whole API. Writing ``nice`` to
    ``/proc/self/autogroup`` weights the child's new session alone; the rest of the
    caller's session (other labelling processes) keeps its share. Without autogroups the
    child simply runs at nice ``nice``.

    The child exits soon after the caller is gone (``kill -9`` of a work-horse); an
    exception in it is raised here again (as :class:`RuntimeError` if it cannot be
    pickled), and a child that dies without an answer raises :class:`ChildDied`."""
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    receiver, sender = ctx.Pipe(duplex=False)
    parent = os.getpid()

    def child() -> None:  # pragma: no cover - runs in the forked child
        receiver.close()
        lead_background_session(nice)
        current = os.getpriority(os.PRIO_PROCESS, 0)
        if current < nice:
            os.nice(nice - current)
        exit_when_orphaned(parent)
        try:
            answer: tuple[str, Any] = ("ok", fn())
        except BaseException as exc:  # noqa: BLE001 - everything goes back to the caller
            answer = ("error", exc)
        try:
            sender.send(answer)
        except Exception:  # noqa: BLE001 - an unpicklable result or exception
            sender.send(("error", RuntimeError(repr(answer[1]))))
        sender.close()

    process = ctx.Process(target=child, name="ers-background", daemon=False)
    process.start()
    sender.close()
    try:
        try:
            status, value = receiver.recv()
        except EOFError:
            process.join(5)
            raise ChildDied(
                f"the background process died without an answer (exit code {process.exitcode})"
            ) from None
        if status == "error":
            raise value
        return value  # type: ignore[no-any-return]
    finally:
        receiver.close()
        if process.is_alive():  # the caller was interrupted (a job timeout): no orphan
            process.kill()
        process.join(5)


class ChildDied(RuntimeError):
    """A background process ended without sending its answer."""
