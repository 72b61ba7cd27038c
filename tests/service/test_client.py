"""The Python client (``client/``, ``ers_client``) against a live ``ers serve``."""

from __future__ import annotations

import asyncio
import inspect
import json
import os
import re
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import time
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from ers_client import (
    AsyncErsClient,
    ErsClient,
    ErsConnectionError,
    ErsTimeout,
    Estimate,
    Forbidden,
    InvalidRequest,
    Label,
    NotFound,
    RateLimited,
    RetryPolicy,
    Unauthorized,
    Unavailable,
)
from ers_client import models as cm

from service.embedded_redis import free_port
from tests.support import ADMIN_TOKEN, ESTIMATE_SCENE, REPO, SMALL_SCENE, start_serve

pytestmark = pytest.mark.slow

LABEL_TOKEN = "test-label-token-0123456789"


@pytest.fixture(scope="module")
def live(
    tmp_path_factory: pytest.TempPathFactory, model_template: Path, datasets_dir: Path
) -> Iterator[str]:
    data = tmp_path_factory.mktemp("client") / "data"
    shutil.copytree(model_template, data)
    proc, url = start_serve(
        data,
        datasets_dir,
        processes=1,
        ERS_ADMIN_TOKEN=ADMIN_TOKEN,
        ERS_LABEL_TOKEN=LABEL_TOKEN,
        ERS_RETRAIN_TREES="10",
        ERS_MODEL_CHECK_INTERVAL_S="0",
    )
    try:
        yield url
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=60)


def test_estimate_typed_and_as_a_picture(live: str) -> None:
    with ErsClient(live) as ers:
        est = ers.estimate(ESTIMATE_SCENE, grid=(12, 10), current_position=(0.0, -0.5), top_k=3)
        assert isinstance(est, Estimate)
        assert len(est.x) == 12 and len(est.y) == 10 and len(est.ers) == 10
        assert len(est.candidates) <= 3
        arrays = est.to_numpy()
        assert arrays["ers"].shape == (10, 12)
        if est.best is not None:
            assert est.best.ers == pytest.approx(est.candidates[0].ers)
        ver = ers.estimate(ESTIMATE_SCENE, verify=2, paths=True)
        assert ver.verified is not None and len(ver.verified) >= 2
        if ver.best is not None:
            assert ver.best.verified and ver.best.ers_exact is not None
        png = ers.estimate_png(ESTIMATE_SCENE)
        assert png.startswith(b"\x89PNG")
        assert ers.health().status == "ok"


def test_errors_carry_the_api_problem_details(live: str) -> None:
    bad = json.loads(json.dumps(ESTIMATE_SCENE))
    bad["obstacles"][0]["size"] = [0.0, 0.1, 0.1]
    with ErsClient(live, admin_token="wrong-token-0123456789") as ers:
        with pytest.raises(InvalidRequest) as info:
            ers.estimate(bad)
        assert info.value.status == 422
        assert any(e["field"].startswith("obstacles.0.size") for e in info.value.errors)
        with pytest.raises(NotFound):
            ers.get_label("0123456789abcdef0123456789abcdef")
        with pytest.raises(Forbidden):
            ers.rollback()
    with ErsClient(live) as ers, pytest.raises(InvalidRequest, match="admin token"):
        ers.activate("v0001")


def test_label_waits_with_progress(live: str) -> None:
    seen: list[Label] = []
    with ErsClient(live, label_token=LABEL_TOKEN) as ers:
        lab = ers.label(SMALL_SCENE, progress=seen.append, poll_s=0.2, timeout_s=300)
        assert lab.status == "finished", lab.error
        assert lab.result is not None and "ers" in lab.result
        assert seen[-1] == lab and all(s.id == lab.id for s in seen)
        assert lab.id in {s.id for s in ers.labels()}


def test_models_activate_and_rollback(live: str) -> None:
    with ErsClient(live, admin_token=ADMIN_TOKEN) as ers:
        job = ers.retrain(activation="always", poll_s=0.5, timeout_s=300)
        assert job.status == "finished", job.error
        listed = ers.models()
        assert listed.active == job.result["version"]
        assert ers.active_model().version == listed.active
        back = ers.rollback()
        assert back.active and back.version != job.result["version"]
        again = ers.activate(job.result["version"])
        assert again.active


def test_async_client(live: str) -> None:
    async def run() -> tuple[Estimate, list[str], Any]:
        async with AsyncErsClient(live, label_token=LABEL_TOKEN) as ers:
            ests = await asyncio.gather(*[ers.estimate(ESTIMATE_SCENE) for _ in range(4)])
            ready = await ers.ready()
            active = await ers.active_model()
            same = await ers.get_model(active.version)
            listed = [s async for s in ers.labels(page_size=1)]
            lab = await ers.label(SMALL_SCENE, poll_s=0.2, timeout_s=300)
            versions = [e.model_version or "" for e in ests]
            return ests[0], versions, (ready, active, same, listed, lab)

    est, versions, (ready, active, same, listed, lab) = asyncio.run(run())
    assert len(est.ers) == 20 and len(set(versions)) == 1
    assert ready.status == "ready" and same == active and versions[0] == active.version
    assert lab.status == "finished", lab.error
    assert all(isinstance(s, cm.LabelSummary) for s in listed)


def _public(cls: type) -> dict[str, list[str]]:
    return {
        name: list(inspect.signature(fn).parameters)
        for name, fn in inspect.getmembers(cls, inspect.isfunction)
        if not name.startswith("_")
    }


def test_the_async_client_has_every_method_of_the_sync_client() -> None:
    sync, asyn = _public(ErsClient), _public(AsyncErsClient)
    assert sync == asyn
    assert {"labels", "retrain", "ready", "cancel_label", "get_model"} <= set(asyn)
    for name in asyn:
        fn = getattr(AsyncErsClient, name)
        assert inspect.iscoroutinefunction(fn) or inspect.isasyncgenfunction(fn), name
    init = [inspect.signature(c.__init__).parameters for c in (ErsClient, AsyncErsClient)]
    assert list(init[0]) == list(init[1])


def test_label_token_cancel_and_idempotency_against_the_service(live: str) -> None:
    with ErsClient(live) as anonymous, pytest.raises(Unauthorized, match="X-Label-Token"):
        anonymous.submit_label(SMALL_SCENE)
    with ErsClient(live, label_token="wrong-label-token-0123") as wrong, pytest.raises(Forbidden):
        wrong.submit_label(SMALL_SCENE)
    big = {**SMALL_SCENE, "grid": {**SMALL_SCENE["grid"], "nx": 12, "ny": 12}}
    with ErsClient(live, label_token=LABEL_TOKEN) as ers:
        first = ers.submit_label(big, idempotency_key="client-test-key-1")
        again = ers.submit_label(big, idempotency_key="client-test-key-1")
        assert again.id == first.id  # the service replayed it: queued once
        other = ers.submit_label(big)  # a fresh key each call: a new label
        assert other.id != first.id
        for label_id in (first.id, other.id):
            cancelled = ers.cancel_label(label_id)
            assert cancelled.status == "cancelled" and cancelled.done
            assert ers.cancel_label(label_id).status == "cancelled"  # a no-op
            assert ers.get_label(label_id).status == "cancelled"


def test_get_model_and_distance_weight(live: str) -> None:
    with ErsClient(live) as ers:
        active = ers.active_model()
        assert ers.get_model(active.version) == active
        with pytest.raises(NotFound):
            ers.get_model("v9999-20990101T000000Z-00000000")
        near = ers.estimate(ESTIMATE_SCENE, current_position=(0.0, -0.6), distance_weight=10.0)
        far = ers.estimate(ESTIMATE_SCENE, current_position=(0.0, -0.6))
        assert near.best is not None and far.best is not None
        dist = [abs(b.x) + abs(b.y + 0.6) for b in (near.best, far.best)]
        assert dist[0] <= dist[1]
        with pytest.raises(ValueError, match="current_position"):
            ers.estimate(ESTIMATE_SCENE, distance_weight=1.0)
        with pytest.raises(ValueError, match="activation"):
            ers.retrain(activation="sometimes")


def _readme_example() -> str:
    text = (REPO / "client" / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) == 1, "client/README.md should hold exactly one python example"
    return blocks[0]


def test_the_readme_example_runs_against_a_live_serve(live: str, tmp_path: Path) -> None:
    # run as a controller developer would: a fresh interpreter, only the example's code
    env = {**os.environ, "ERS_URL": live}
    out = subprocess.run(
        [sys.executable, "-c", _readme_example()],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("ready: {") and "'model': 'ok" in lines[0]
    assert any(line.startswith("drive to x=") for line in lines), out.stdout
    assert [line.split()[0] for line in lines if line[:1].isdigit()] == ["0", "1", "2"]
    assert "refused: [{'field': 'obstacles.0.size.0'" in out.stdout


def test_a_timeout_is_raised_at_once_and_not_retried() -> None:
    # a real listener that never answers: the request is sent, the answer never comes
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(8)
        url = f"http://127.0.0.1:{server.getsockname()[1]}"
        t0 = time.monotonic()
        with ErsClient(url, timeout=0.3) as ers, pytest.raises(ErsTimeout, match="in time"):
            ers.health()
        took = time.monotonic() - t0
    assert 0.3 <= took < 0.9  # one timeout, no retry


def test_retry_delays_are_jittered_within_their_bounds() -> None:
    policy = RetryPolicy(backoff_s=0.1, max_backoff_s=1.0, jitter=0.5, total_s=60, seed=7)
    now = time.monotonic()
    conn = httpx.ConnectError("refused")
    first = [policy.delay(0, now, exc=conn) for _ in range(400)]
    assert all(d is not None and 0.05 <= d <= 0.1 for d in first)
    assert statistics.pstdev(d for d in first if d is not None) > 0.01  # spread, not one value
    third = [policy.delay(2, now, exc=conn) for _ in range(400)]
    assert all(d is not None and 0.2 <= d <= 0.4 for d in third)
    busy = RateLimited(429, "too_many_requests", "busy", retry_after=1.0)
    waits = [policy.delay(0, now, error=busy) for _ in range(400)]
    assert all(w is not None and 1.0 <= w <= 1.5 for w in waits)
    assert max(w for w in waits if w is not None) - min(w for w in waits if w is not None) > 0.3
    assert _draws(7, now, conn) == _draws(7, now, conn)  # a seed replays the jitter
    assert _draws(7, now, conn) != _draws(8, now, conn)
    assert policy.delay(0, now, error=RateLimited(429, "x", "y", retry_after=120.0)) is None
    with pytest.raises(ValueError, match="jitter"):
        RetryPolicy(jitter=2.0)
    with pytest.raises(ValueError, match="attempts"):
        RetryPolicy(attempts=0)


def _draws(seed: int, now: float, exc: Exception) -> list[float | None]:
    fresh = RetryPolicy(seed=seed)
    return [fresh.delay(0, now, exc=exc) for _ in range(5)]


def test_submit_label_retries_with_one_idempotency_key() -> None:
    # the client's own logic (the service's replay of a key is tested above, for real):
    # a connection that breaks after the request was sent is retried with the same key
    keys: list[str | None] = []

    def handler(request: httpx.Request) -> httpx.Response:
        keys.append(request.headers.get("Idempotency-Key"))
        if len(keys) < 3:
            raise httpx.ReadError("connection reset by peer", request=request)
        return httpx.Response(202, json={"id": "0" * 32, "status": "queued"})

    policy = RetryPolicy(backoff_s=0.01, seed=1)
    with ErsClient("http://ers.test", transport=httpx.MockTransport(handler), retry=policy) as e:
        assert e.submit_label(SMALL_SCENE).id == "0" * 32
        assert len(keys) == 3 and keys[0] and len(set(keys)) == 1
        keys.clear()
        e.submit_label(SMALL_SCENE)
        assert len(set(keys)) == 1 and keys[0] not in (None, "")


def test_connection_errors_are_retried_then_reported() -> None:
    port = free_port()  # nothing listens there
    policy = RetryPolicy(attempts=3, backoff_s=0.05, max_backoff_s=0.1, total_s=5.0)
    t0 = time.monotonic()
    with (
        ErsClient(f"http://127.0.0.1:{port}", retry=policy) as ers,
        pytest.raises(ErsConnectionError, match="cannot reach"),
    ):
        ers.health()
    assert 0.1 <= time.monotonic() - t0 < 5.0  # two waits of 0.05 and 0.1 s


def test_503_is_retried_honouring_retry_after() -> None:
    calls: list[float] = []

    def handler(request: httpx.Request) -> httpx.Response:
        calls.append(time.monotonic())
        if len(calls) < 3:
            return httpx.Response(
                503,
                json={"error": "queue_unavailable", "detail": "Redis is down"},
                headers={"Retry-After": "0.2"},
            )
        return httpx.Response(200, json={"status": "ok", "checks": {}})

    with ErsClient("http://ers.test", transport=httpx.MockTransport(handler)) as ers:
        assert ers.health().status == "ok"
    assert len(calls) == 3 and calls[2] - calls[0] >= 0.4
    policy = RetryPolicy(attempts=2, backoff_s=0.01)
    with ErsClient("http://ers.test", transport=httpx.MockTransport(handler), retry=policy) as e2:
        calls.clear()
        with pytest.raises(Unavailable) as info:
            e2.health()
    assert info.value.retry_after == pytest.approx(0.2) and len(calls) == 2


PAIRS = {
    "BestPose": cm.BestPose,
    "Candidate": cm.Candidate,
    "EstimateResponse": cm.Estimate,
    "Progress": cm.Progress,
    "LabelStatus": cm.Label,
    "LabelSummary": cm.LabelSummary,
    "JobInfo": cm.Job,
    "ModelInfo": cm.ModelInfo,
    "ModelList": cm.ModelList,
    "Health": cm.Health,
    "VerifiedCandidate": cm.VerifiedCandidate,
    "PlannedPath": cm.PlannedPath,
    "Advice": cm.Advice,
    "XY": cm.XY,
}


@pytest.mark.parametrize("name", sorted(PAIRS))
def test_client_models_match_the_committed_openapi(name: str) -> None:
    spec: dict[str, Any] = json.loads((REPO / "openapi" / "openapi.json").read_text())
    schema = spec["components"]["schemas"][name]
    model = PAIRS[name]
    assert set(model.model_fields) == set(schema["properties"]), name
    required_here = {k for k, f in model.model_fields.items() if f.is_required()}
    assert required_here <= set(schema.get("required", [])), name


def test_the_package_metadata_names_the_python_that_is_tested() -> None:
    meta = tomllib.loads((REPO / "client" / "pyproject.toml").read_text())["project"]
    tested = f"{sys.version_info.major}.{sys.version_info.minor}"
    assert meta["requires-python"] == f">={tested}"
    versions = {
        c.rsplit(" :: ", 1)[1]
        for c in meta["classifiers"]
        if re.fullmatch(r"Programming Language :: Python :: 3\.\d+", c)
    }
    assert versions == {tested}
    assert (REPO / "client" / meta["readme"]).is_file()
    assert "Typing :: Typed" in meta["classifiers"]


def test_the_client_imports_nothing_of_the_service() -> None:
    code = (
        "import sys, ers_client\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in "
        "('ers', 'service', 'worker', 'model_store', 'pybullet', 'ompl', 'sklearn', 'numpy')]\n"
        "print(bad)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
