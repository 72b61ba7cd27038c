"""One ``ers serve`` per data dir: an exclusive lock, held while serve runs.

Two servers on one data dir would run two redis-servers appending to one AOF and two
worker pools. ``<ERS_DATA_DIR>/serve.lock`` is locked with ``flock`` (released by the
kernel when serve dies, however it dies) and holds the owner's PID for the message.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

from ers.errors import ErsError

LOCK_NAME = "serve.lock"


class DataDirBusy(ErsError):
    """Another process owns the data dir."""


def own_data_dir(data_dir: Path) -> int:
    """Lock ``data_dir`` for this process; returns the lock's file descriptor (keep it
    open). DataDirBusy names the owner's PID when another process holds it."""
    data_dir.mkdir(parents=True, exist_ok=True)
    path = data_dir / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        try:
            owner = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
        finally:
            os.close(fd)
        raise DataDirBusy(
            f"another ers serve (pid {owner}) is running on {data_dir}; stop it, or give "
            "this one another ERS_DATA_DIR"
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return fd
