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


def atomic_write_bytes(
    path: Path, data: bytes, *, mode: int = 0o644, tmp_prefix: str | None = None
) -> None:
    """Replace ``path`` by ``data``: temporary file beside it (``tmp_prefix`` + random,
    default ``.<name>.``), fsync, rename, fsync the directory."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    prefix = f".{path.name}." if tmp_prefix is None else tmp_prefix
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=prefix, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def atomic_write_json(path: Path, obj: Any) -> None:
    """Compact JSON (NaN and Infinity refused) written atomically, newline-terminated."""
    text = json.dumps(obj, separators=(",", ":"), allow_nan=False) + "\n"
    atomic_write_bytes(path, text.encode())
