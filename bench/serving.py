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
#: pid of the ``ers serve`` process behind each URL that :func:`serve` yields
_PIDS: dict[str, int] = {}
_CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def _children() -> dict[int, list[int]]:
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:  # gone meanwhile
            continue
        ppid = int(stat[stat.rindex(")") + 2 :].split()[1])
        kids.setdefault(ppid, []).append(int(d.name))
    return kids


def tree_cpu_s(url: str) -> dict[str, float]:
    """CPU seconds (user + system) used so far by the ``ers serve`` behind ``url`` and
    each of its descendant processes, keyed ``"pid name"`` (Linux ``/proc``; empty
    elsewhere). A process that exited is missing, so compare keys present in both."""
    root = _PIDS.get(url)
    if root is None or not Path("/proc").is_dir():
        return {}
    kids, out, todo = _children(), {}, [root]
    while todo:
        pid = todo.pop()
        todo.extend(kids.get(pid, []))
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        f = stat[stat.rindex(")") + 2 :].split()
        name = " ".join(a.decode(errors="replace") for a in cmd[:3] if a)[-60:]
        out[f"{pid} {name}"] = (int(f[11]) + int(f[12])) / _CLK_TCK
    return out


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
            _PIDS[url] = proc.pid
            yield url
        finally:
            _PIDS.pop(url, None)
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
