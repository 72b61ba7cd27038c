"""Fixtures of the service and worker tests: a real redis-server of our own (never the
machine's 6379), a tiny dataset, a tiny trained model, and real RQ worker processes."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import pytest
from redis import Redis

from service.embedded_redis import EmbeddedRedis, find_redis_server, free_port
from service.settings import Settings

REPO = Path(__file__).resolve().parents[2]
ADMIN_TOKEN = "test-admin-token-0123456789"
#: A small scene for labelling: 4 x 4 cells over x 0.2..0.8 m, y -0.3..0.3 m.
SMALL_SCENE: dict[str, Any] = {
    "obstacles": [{"center": [0.45, 0.25, 0.1], "size": [0.15, 0.15, 0.2], "yaw": 0.3}],
    "grid": {"x_min": 0.2, "x_max": 0.8, "y_min": -0.3, "y_max": 0.3, "nx": 4, "ny": 4},
}
ESTIMATE_SCENE: dict[str, Any] = {
    "obstacles": [{"center": [0.3, 0.2, 0.1], "size": [0.2, 0.2, 0.2], "yaw": 0.5}],
    "table": {"center": [0.0, 0.45], "size": [2.0, 1.0]},
    "grid": {"nx": 20, "ny": 20},
}


@pytest.fixture(scope="session")
def redis_server() -> Iterator[EmbeddedRedis]:
    """A private redis-server on a free loopback port, nothing persisted."""
    try:
        find_redis_server()
    except RuntimeError as exc:
        pytest.fail(str(exc))
    with EmbeddedRedis(None) as server:
        yield server


@pytest.fixture
def redis_url(redis_server: EmbeddedRedis) -> Iterator[str]:
    """The private Redis, flushed before and after each test."""
    conn = Redis.from_url(redis_server.url)
    conn.flushall()
    try:
        yield redis_server.url
    finally:
        conn.flushall()
        conn.close()


@pytest.fixture(scope="session")
def datasets_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny copy of the committed datasets: 3 training scenes, 2 evaluation scenes, and
    the empty-scene label (the committed one; computed if it is missing)."""
    root = tmp_path_factory.mktemp("datasets")
    src = sorted((REPO / "datasets" / "train").glob("scene-*.json"))
    if len(src) < 5:
        pytest.fail("datasets/train needs at least 5 labelled scenes for these tests")
    (root / "train").mkdir()
    (root / "eval").mkdir()
    for i, path in enumerate(src[:3]):
        shutil.copy(path, root / "train" / f"scene-{i:04d}.json")
    for i, path in enumerate(src[3:5]):
        shutil.copy(path, root / "eval" / f"scene-{i:04d}.json")
    empty = REPO / "datasets" / "empty" / "scene-0000.json"
    if empty.exists():
        (root / "empty").mkdir()
        shutil.copy(empty, root / "empty" / "scene-0000.json")
    else:
        from ers.learn.training import write_empty_label

        write_empty_label(root, processes=1)
    return root


@pytest.fixture(scope="session")
def model_template(tmp_path_factory: pytest.TempPathFactory, datasets_dir: Path) -> Path:
    """A data dir whose model store holds one active 10-tree model."""
    from ers.learn.training import train_and_publish
    from model_store import ModelStore

    data = tmp_path_factory.mktemp("data-with-model")
    train_and_publish(
        ModelStore(data / "models"),
        [datasets_dir / "train"],
        datasets_dir / "eval",
        datasets_root=datasets_dir,
        n_estimators=10,
        activation="always",
    )
    return data


@pytest.fixture
def data_dir(tmp_path: Path, model_template: Path) -> Path:
    """A fresh data dir (own copy) with one active model."""
    dest = tmp_path / "data"
    shutil.copytree(model_template, dest)
    return dest


def make_settings(data_dir: Path, datasets_dir: Path, **overrides: Any) -> Settings:
    values: dict[str, Any] = {
        "data_dir": data_dir,
        "datasets_dir": datasets_dir,
        "admin_token": ADMIN_TOKEN,
        "retrain_trees": 10,
        "model_check_interval_s": 0.0,
    }
    values.update(overrides)
    return Settings(**values)


def store_env(data_dir: Path, datasets_dir: Path | None = None) -> dict[str, str]:
    """The environment of a store-side worker: its own data dir (and datasets)."""
    env = dict(os.environ)
    env.setdefault("ERS_CACHE_DIR", str(REPO / ".cache" / "ers"))
    env["ERS_DATA_DIR"] = str(data_dir)
    if datasets_dir is not None:
        env["ERS_DATASETS_DIR"] = str(datasets_dir)
    return env


def run_workers(
    redis_url: str,
    n: int = 2,
    timeout_s: float = 180.0,
    *,
    data_dir: Path,
    datasets_dir: Path | None = None,
) -> None:
    """Run ``n`` real RQ workers (worker.run_burst: both queues, fork per job) in child
    processes until the queues are empty; store-side jobs write into ``data_dir``."""
    env = store_env(data_dir, datasets_dir)
    code = "import sys; from worker import run_burst; run_burst(sys.argv[1])"
    procs = [
        subprocess.Popen([sys.executable, "-c", code, redis_url], cwd=REPO, env=env)
        for _ in range(n)
    ]
    for proc in procs:
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            pytest.fail(f"burst worker did not finish within {timeout_s} s")
        assert proc.returncode == 0


def start_workers(
    redis_url: str, n: int = 2, *, data_dir: Path, datasets_dir: Path | None = None
) -> list[subprocess.Popen[bytes]]:
    """Like :func:`run_workers` but returns at once (the caller waits)."""
    env = store_env(data_dir, datasets_dir)
    code = "import sys; from worker import run_burst; run_burst(sys.argv[1])"
    return [
        subprocess.Popen([sys.executable, "-c", code, redis_url], cwd=REPO, env=env)
        for _ in range(n)
    ]


def admin() -> dict[str, str]:
    return {"X-Admin-Token": ADMIN_TOKEN}


def served_version(api: Any, version: str, scene: dict[str, Any], timeout_s: float = 30.0) -> str:
    """Estimate until ``version`` answers (the API swaps models in the background, so the
    old one may answer a few more requests first); every answer must be a 200."""
    import time

    deadline = time.monotonic() + timeout_s
    got = ""
    while time.monotonic() < deadline:
        r = api.post("/v1/estimate", json=scene)
        assert r.status_code == 200, r.text
        got = r.json()["model_version"]
        if got == version:
            break
        time.sleep(0.02)
    return got


@contextmanager
def running_serve(
    template: Path, where: Path, datasets_dir: Path, processes: int, **env_extra: str
) -> Iterator[tuple[str, Path]]:
    """``ers serve`` on a copy of the data dir ``template`` under ``where`` (its URL and
    data dir), stopped with its whole process group at the end."""
    data = where / "data"
    shutil.copytree(template, data)
    proc, url = start_serve(data, datasets_dir, processes, **env_extra)
    try:
        yield url, data
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def start_serve(
    data: Path, datasets_dir: Path, processes: int, api_processes: int = 1, **env_extra: str
) -> tuple[subprocess.Popen[str], str]:
    """``ers serve`` on a free port with its own Redis, in its own process group; returns
    the process and its URL once ``/readyz`` answers 200."""
    port = free_port()
    env = dict(os.environ)
    env.pop("ERS_REDIS_URL", None)
    env.update({"ERS_DATA_DIR": str(data), "ERS_DATASETS_DIR": str(datasets_dir)})
    env.setdefault("ERS_CACHE_DIR", str(REPO / ".cache" / "ers"))
    env.update(env_extra)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "service.cli",
            "--port",
            str(port),
            "--processes",
            str(processes),
            "--api-processes",
            str(api_processes),
        ],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    url = f"http://127.0.0.1:{port}"
    wait_ready(url, proc, 120)
    return proc, url


def wait_ready(url: str, proc: subprocess.Popen[str], timeout_s: float) -> None:
    """Until ``/readyz`` answers 200; fails with serve's output if it exits first."""
    deadline = time.monotonic() + timeout_s
    while True:
        assert proc.poll() is None, proc.stdout.read() if proc.stdout else ""
        try:
            if httpx.get(f"{url}/readyz", timeout=2).status_code == 200:
                return
        except httpx.TransportError:
            pass
        assert time.monotonic() < deadline, "serve did not become ready"
        time.sleep(0.2)


def redis_pid(data: Path) -> int | None:
    """The embedded redis-server of the serve on ``data`` (found by its port: redis
    rewrites its environment with its process title)."""
    from urllib.parse import urlparse

    url_file = data / "redis" / "url"
    if not url_file.exists():
        return None
    port = urlparse(url_file.read_text().strip()).port
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ")
            state = (proc / "stat").read_text().split(")")[-1].split()[0]
        except OSError:
            continue
        if b"redis-server" in cmd and f":{port}".encode() in cmd and state != "Z":
            return int(proc.name)
    return None
