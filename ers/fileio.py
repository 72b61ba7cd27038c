"""Atomic file writes: a killed process never leaves a half-written file behind.

The one helper of the project (the model store uses it too): write a temporary file
beside the target, fsync it, rename it over the target, then fsync the directory so that
the rename itself survives a power cut.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any


def fsync_dir(directory: Path) -> None:
    """fsync a directory (makes a rename or a new entry in it durable)."""
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def umasked(mode: int) -> int:
    """``mode`` with the process's umask applied (as ``open`` would): ``ers serve`` sets
    umask 077, so what it writes is 0600; a shell's usual 022 gives 0644."""
    return mode & ~_umask()


def _umask() -> int:
    # Read, not set-and-restore: os.umask(0) would briefly open up every file another
    # thread creates meanwhile.
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o077)  # not Linux: the safe value during the swap
    os.umask(mask)
    return mask


def atomic_write_bytes(
    path: Path, data: bytes, *, mode: int = 0o666, tmp_prefix: str | None = None
) -> None:
    """Replace ``path`` by ``data``: temporary file beside it (``tmp_prefix`` + random,
    default ``.<name>.``), fsync, rename, fsync the directory. The file gets ``mode``
    minus the umask."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    prefix = f".{path.name}." if tmp_prefix is None else tmp_prefix
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=prefix, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, umasked(mode))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def atomic_write_json(path: Path, obj: Any) -> None:
    """Compact JSON (NaN and Infinity refused) written atomically, newline-terminated."""
    text = json.dumps(obj, separators=(",", ":"), allow_nan=False) + "\n"
    atomic_write_bytes(path, text.encode())
