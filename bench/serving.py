"""``ers serve`` for the benchmarks: started on a free loopback port, waited for, stopped.

Imported by the bench scripts as ``bench.serving`` (each puts the repository root on
``sys.path``; their own folder is kept off it so that no script shadows a library module).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parent.parent


@contextlib.contextmanager
def serve(
    data_dir: Path,
    *,
    processes: int = 0,
    api_processes: int | None = None,
    env: dict[str, str] | None = None,
    log_path: Path | None = None,
    ready_timeout_s: float = 300.0,
) -> Iterator[str]:
    """A private ``ers serve`` (its own Redis, ``processes`` labelling workers,
    ``api_processes`` API processes or its default) with ``data_dir`` as
    ``ERS_DATA_DIR`` and ``env`` added; its output goes to ``log_path`` (default: ours).
    Yields the URL once ``/readyz`` answers 200 (an empty store first trains a model);
    stops it at the end (SIGTERM, then SIGKILL after 60 s)."""
    from service.embedded_redis import free_port

    port = free_port()
    url = f"http://127.0.0.1:{port}"
    full = dict(os.environ)
    full.pop("ERS_REDIS_URL", None)
    full["ERS_DATA_DIR"] = str(data_dir)
    full.setdefault("ERS_CACHE_DIR", str(REPO / ".cache" / "ers"))
    full.update(env or {})
    cmd = [sys.executable, "-m", "service.cli", "--port", str(port), "--processes", str(processes)]
    if api_processes is not None:
        cmd += ["--api-processes", str(api_processes)]
    with contextlib.ExitStack() as stack:
        log = stack.enter_context(open(log_path, "wb")) if log_path is not None else None
        out = {"stdout": log, "stderr": subprocess.STDOUT} if log is not None else {}
        proc = subprocess.Popen(cmd, cwd=REPO, env=full, **out)  # type: ignore[call-overload]
        try:
            deadline = time.monotonic() + ready_timeout_s
            while True:
                if proc.poll() is not None:
                    where = f"; see {log_path}" if log_path is not None else ""
                    raise SystemExit(f"ers serve exited with {proc.returncode}{where}")
                try:
                    if httpx.get(f"{url}/readyz", timeout=2).status_code == 200:
                        break
                except httpx.TransportError:
                    pass
                if time.monotonic() > deadline:
                    raise SystemExit(
                        f"ers serve did not become ready within {ready_timeout_s:.0f} s"
                    )
                time.sleep(0.5)
            yield url
        finally:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
