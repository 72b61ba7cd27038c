"""HTTP API through TestClient: estimates, validation, limits, auth, models, health."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from ers.estimate.document import estimate_document
from ers.scene import parse_scene
from model_store import ModelStore
from service.app import create_app
from service.web import STATIC_DIR
from tests.support import ESTIMATE_SCENE, admin, make_settings, served_version


def client(data_dir: Path, datasets_dir: Path, **overrides: Any) -> TestClient:
    app = create_app(make_settings(data_dir, datasets_dir, **overrides))
    return TestClient(app, raise_server_exceptions=False)


@pytest.fixture
def api(data_dir: Path, datasets_dir: Path) -> TestClient:
    return client(data_dir, datasets_dir)


def scene(**changes: Any) -> dict[str, Any]:
    doc = copy.deepcopy(ESTIMATE_SCENE)
    doc.update(changes)
    return doc


# --- estimate ---------------------------------------------------------------------------
def test_estimate_returns_grid_best_pose_and_model_version(api: TestClient, data_dir: Path):
    r = api.post("/v1/estimate", json=scene(current_position=[0.5, -0.5], top_k=3))
    assert r.status_code == 200, r.text
    doc = r.json()
    assert len(doc["x"]) == 20 and len(doc["y"]) == 20
    assert len(doc["ers"]) == 20 and all(len(row) == 20 for row in doc["ers"])
    assert len(doc["std"]) == 20
    assert len(doc["candidates"]) == 3
    assert doc["best"] is not None and set(doc["best"]) == {"x", "y", "ers"}
    assert doc["model_version"] == ModelStore(data_dir / "models").active_version()
    assert doc["elapsed_ms"] > 0


def test_estimate_png(api: TestClient):
    r = api.post("/v1/estimate", json=scene(), headers={"Accept": "image/png"})
    assert r.status_code == 200
    assert r.headers["content-type"] == "image/png"
    assert r.content.startswith(b"\x89PNG\r\n\x1a\n")
    # JSON stays the default, and wins a tie
    r = api.post("/v1/estimate", json=scene(), headers={"Accept": "application/json, image/png"})
    assert r.headers["content-type"].startswith("application/json")


_FAR_OBSTACLE = {"center": [1.5, 1.5, 0.1], "size": [0.1, 0.1, 0.1]}


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ('{"base_z": NaN}', "base_z"),
        (
            '{"obstacles": [{"center": [0.3, 0.2, Infinity], "size": [0.1, 0.1, 0.1]}]}',
            "obstacles.0.center.2",
        ),
        ('{"colour": "red"}', "colour"),
        ('{"grid": {"nx": 201, "ny": 20}}', "grid.nx"),
        ('{"top_k": 0}', "top_k"),
        ('{"top_k": 101}', "top_k"),
        ('{"current_position": [0.1]}', "current_position"),
        ('{"target": {"radius": "0.04"}}', "target.radius"),
        ('{"grid": {"nx": 20, "ny": 201}}', "grid.ny"),
        ('{"grid": {"nx": 20.5}}', "grid.nx"),
        ('{"base_z": "0"}', "base_z"),
        ('{"base_z": -Infinity}', "base_z"),
        ('{"top_k": 2.5}', "top_k"),
        ('{"top_k": true}', "top_k"),
        ('{"obstacles": {"center": [0.3, 0.2, 0.1]}}', "obstacles"),
        (json.dumps({"obstacles": [_FAR_OBSTACLE] * 65}), "obstacles"),
        (json.dumps({"obstacles": [{**_FAR_OBSTACLE, "colour": 1}]}), "obstacles.0.colour"),
        (
            json.dumps({"obstacles": [{**_FAR_OBSTACLE, "quaternion": [1e300, 0, 0, 1]}]}),
            "obstacles.0.quaternion",
        ),
        ('{"current_position": ["0.1", 0.2]}', "current_position"),
    ],
)
def test_estimate_422_names_the_field(api: TestClient, body: str, field: str):
    r = api.post("/v1/estimate", content=body, headers={"Content-Type": "application/json"})
    assert r.status_code == 422, r.text
    doc = r.json()
    assert doc["error"] == "invalid_request"
    assert any(e["field"].startswith(field) for e in doc["errors"]), doc
    assert field in doc["detail"]


def test_estimate_422_obstacle_in_target(api: TestClient):
    bad = scene(obstacles=[{"center": [0.0, 0.0, 0.1], "size": [0.2, 0.2, 0.2]}])
    r = api.post("/v1/estimate", json=bad)
    assert r.status_code == 422
    assert "obstacles.0" in r.json()["detail"]


def test_estimate_malformed_json_is_422(api: TestClient):
    r = api.post("/v1/estimate", content="{", headers={"Content-Type": "application/json"})
    assert r.status_code == 422


def test_body_over_limit_is_413(data_dir: Path, datasets_dir: Path):
    api = client(data_dir, datasets_dir, max_body_bytes=4096)
    big = json.dumps(scene(padding="x" * 5000))
    r = api.post("/v1/estimate", content=big, headers={"Content-Type": "application/json"})
    assert r.status_code == 413
    assert "ERS_MAX_BODY_BYTES" in r.json()["detail"]

    def chunks():  # no Content-Length: the limit applies while streaming
        yield b'{"padding": "'
        for _ in range(10):
            yield b"x" * 1024
        yield b'"}'

    r = api.post("/v1/estimate", content=chunks(), headers={"Content-Type": "application/json"})
    assert r.status_code == 413


@pytest.mark.parametrize("ctype", ["text/plain", "application/x-www-form-urlencoded", None])
def test_wrong_content_type_is_415(api: TestClient, ctype: str | None):
    headers = {} if ctype is None else {"Content-Type": ctype}
    r = api.post("/v1/estimate", content=json.dumps(scene()), headers=headers)
    assert r.status_code == 415
    assert "application/json" in r.json()["detail"]


def test_no_active_model(tmp_path: Path, datasets_dir: Path):
    api = client(tmp_path / "empty-data", datasets_dir)
    r = api.post("/v1/estimate", json=scene())
    assert r.status_code == 503
    assert "no active model; retrain or activate one" in r.json()["detail"]
    r = api.get("/readyz")
    assert r.status_code == 503
    assert "no active model" in r.json()["checks"]["model"]
    assert api.get("/v1/models/active").status_code == 404
    assert api.get("/healthz").status_code == 200


def test_unexpected_error_gives_500_without_trace(api: TestClient, monkeypatch):
    import ers.estimate.pipeline

    def boom(*_a: Any, **_k: Any) -> Any:
        raise RuntimeError("secret internals at /srv/x.py line 3")

    monkeypatch.setattr(ers.estimate.pipeline, "estimate_document", boom)
    r = api.post("/v1/estimate", json=scene())
    assert r.status_code == 500
    assert r.json() == {
        "type": "urn:ers:problem:internal_error",
        "title": "Internal Server Error",
        "status": 500,
        "error": "internal_error",
        "detail": "internal server error; see the service log",
    }
    assert r.headers["content-type"] == "application/problem+json"
    assert "Traceback" not in r.text and "secret" not in r.text


def test_a_body_that_is_not_json_names_the_position_not_a_field(api: TestClient):
    r = api.post(
        "/v1/estimate", content=b'{"obstacles": [}', headers={"content-type": "application/json"}
    )
    assert r.status_code == 422
    assert r.headers["content-type"] == "application/problem+json"
    doc = r.json()
    assert doc["status"] == 422 and doc["type"] == "urn:ers:problem:invalid_request"
    [err] = doc["errors"]
    assert err["field"] == "(body)" and err["position"] == 15
    assert "not valid JSON" in err["message"] and "character 15" in err["message"]


# --- models and hot reload --------------------------------------------------------------
def _publish_copy(store: ModelStore) -> str:
    data, manifest = store.load_artifact()
    return store.publish(data, dict(manifest.fields)).version


def test_models_list_activate_rollback_and_hot_reload(api: TestClient, data_dir: Path):
    store = ModelStore(data_dir / "models")
    first = store.active_version()
    assert api.post("/v1/estimate", json=scene()).json()["model_version"] == first
    second = _publish_copy(store)
    # Another process activates: this API picks it up without restart, loading the new
    # version in the background while the old one keeps answering.
    store.activate(second)
    assert served_version(api, second, scene()) == second
    listed = api.get("/v1/models").json()
    assert listed["active"] == second
    assert {m["version"] for m in listed["models"]} == {first, second}
    assert api.get("/v1/models/active").json()["version"] == second
    # Rollback = activating the older version (admin), or the rollback route.
    r = api.post(f"/v1/admin/models/{first}/activate", headers=admin())
    assert r.status_code == 200 and r.json()["active"] is True
    assert api.post("/v1/estimate", json=scene()).json()["model_version"] == first
    r = api.post("/v1/admin/models/rollback", headers=admin())
    assert r.status_code == 200, r.text
    assert r.json()["version"] == second


def test_broken_new_version_keeps_old_model_serving(api: TestClient, data_dir: Path):
    store = ModelStore(data_dir / "models")
    first = store.active_version()
    assert first is not None
    second = _publish_copy(store)
    artifact = next(
        p for p in (store.root / "j2n6s300" / second).iterdir() if "manifest" not in p.name
    )
    artifact.write_bytes(b"tampered")
    assert api.post("/v1/estimate", json=scene()).json()["model_version"] == first
    (store.root / "j2n6s300" / "ACTIVE").write_text(second + "\n")  # bypass the check
    r = api.post("/v1/estimate", json=scene())
    assert r.status_code == 200
    assert r.json()["model_version"] == first


@pytest.mark.parametrize(
    "path",
    [
        "/v1/admin/models/v9999-20260101T000000Z-deadbeef/activate",
        "/v1/admin/models/not-a-version/activate",
        "/v1/admin/models/..%2F..%2Fetc/activate",
        "/v1/admin/models/%2E%2E/activate",
        "/v1/admin/models/%2e%2e%2f%2e%2e%2fACTIVE/activate",
        "/v1/admin/models/v0001-20260101T000000Z-deadbeef%0A/activate",
    ],
)
def test_unknown_version_is_404(api: TestClient, path: str):
    r = api.post(path, headers=admin())
    assert r.status_code == 404, r.text


# --- admin auth -------------------------------------------------------------------------
ADMIN_ROUTES = [
    ("post", "/v1/admin/retrain"),
    ("post", "/v1/admin/models/rollback"),
    ("post", "/v1/admin/models/v0001-20260101T000000Z-deadbeef/activate"),
    ("get", "/v1/admin/check"),
]


def test_admin_check_answers_ok_for_the_right_token_and_changes_nothing(api: TestClient):
    before = api.get("/v1/models").json()
    r = api.get("/v1/admin/check", headers=admin())
    assert r.status_code == 200 and r.json()["status"] == "ok"
    assert api.get("/v1/models").json() == before


# --- the operator's page ----------------------------------------------------------------
def test_the_page_and_its_files_are_served_with_a_same_origin_policy(api: TestClient):
    r = api.get("/")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert "default-src 'none'" in r.headers["content-security-policy"]
    assert '<script type="module" src="/static/js/app.js">' in r.text
    # every module of the page (app.js imports the others), and its style sheet
    modules = sorted((STATIC_DIR / "js").glob("*.js"))
    assert len(modules) > 3
    for path in [f"/static/js/{m.name}" for m in modules] + ["/static/style.css"]:
        f = api.get(path)
        assert f.status_code == 200, path
        assert "connect-src 'self'" in f.headers["content-security-policy"]
        assert "http://" not in f.text and "https://" not in f.text, path  # no CDN
    assert api.get("/static/../service/app.py").status_code == 404
    assert api.get("/static/nothing.js").status_code == 404
    assert "/" not in api.get("/openapi.json").json()["paths"]


@pytest.mark.parametrize(("method", "path"), ADMIN_ROUTES)
def test_admin_needs_the_token(api: TestClient, method: str, path: str):
    r = getattr(api, method)(path)
    assert r.status_code == 401
    assert "X-Admin-Token" in r.json()["detail"]
    r = getattr(api, method)(path, headers={"X-Admin-Token": "wrong-token-wrong-token"})
    assert r.status_code == 403


@pytest.mark.parametrize(("method", "path"), ADMIN_ROUTES)
def test_admin_routes_off_without_configured_token(
    data_dir: Path, datasets_dir: Path, method: str, path: str
):
    api = client(data_dir, datasets_dir, admin_token=None)
    r = getattr(api, method)(path, headers=admin())
    assert r.status_code == 403
    assert "ERS_ADMIN_TOKEN" in r.json()["detail"]


# --- queue routes without workers -------------------------------------------------------
@pytest.mark.parametrize(
    "label_id", ["0" * 31, "..%2F..", "%2E%2E", "%2e%2e%2f%2e%2e%2f", "0" * 32, "x" * 32]
)
def test_unknown_label_is_404(data_dir: Path, datasets_dir: Path, redis_url: str, label_id: str):
    api = client(data_dir, datasets_dir, redis_url=redis_url)
    assert api.get(f"/v1/labels/{label_id}").status_code == 404


@pytest.mark.parametrize(
    "job_id", ["nope", "..%2F..", "%2e%2e%2f%2e%2e%2f", "a" * 200, "retrain-0", "rq%3Aworkers"]
)
def test_unknown_job_is_404(data_dir: Path, datasets_dir: Path, redis_url: str, job_id: str):
    api = client(data_dir, datasets_dir, redis_url=redis_url)
    assert api.get(f"/v1/jobs/{job_id}").status_code == 404


def test_label_validation_and_empty_list(data_dir: Path, datasets_dir: Path, redis_url: str):
    api = client(data_dir, datasets_dir, redis_url=redis_url)
    r = api.post("/v1/labels", json={"grid": {"nx": 0}})
    assert r.status_code == 422 and "grid.nx" in r.json()["detail"]
    r = api.post("/v1/labels", json={"top_k": 3})  # estimate-only field
    assert r.status_code == 422 and "top_k" in r.json()["detail"]
    assert api.get("/v1/labels").json() == {"labels": [], "next_cursor": None}


def test_queue_routes_without_redis_are_503(api: TestClient):
    r = api.post("/v1/labels", json=scene())
    assert r.status_code == 503
    assert "ERS_REDIS_URL" in r.json()["detail"]


def test_redis_down_is_503(data_dir: Path, datasets_dir: Path):
    from service.embedded_redis import free_port

    api = client(data_dir, datasets_dir, redis_url=f"redis://127.0.0.1:{free_port()}/0")
    r = api.post("/v1/labels", json=scene())
    assert r.status_code == 503
    r = api.get("/readyz")
    assert r.status_code == 503 and "unreachable" in r.json()["checks"]["redis"]


# --- health and metrics -----------------------------------------------------------------
def test_readyz_with_model_and_redis(data_dir: Path, datasets_dir: Path, redis_url: str):
    api = client(data_dir, datasets_dir, redis_url=redis_url)
    r = api.get("/readyz")
    assert r.status_code == 200, r.text
    assert r.json()["status"] == "ready"


def test_metrics_exposes_latency_per_route_and_job_counts(
    data_dir: Path, datasets_dir: Path, redis_url: str
):
    api = client(data_dir, datasets_dir, redis_url=redis_url)
    api.post("/v1/estimate", json=scene())
    api.get("/v1/jobs/nope")
    text = api.get("/metrics").text
    assert (
        'ers_http_request_duration_seconds_bucket{le="0.01",method="POST",route="/v1/estimate"}'
        in text
    )
    assert 'route="/v1/jobs/{job_id}",status="404"' in text
    assert 'ers_jobs{state="queued"} 0.0' in text


def test_admin_token_is_never_logged(data_dir: Path, datasets_dir: Path, caplog):
    api = client(data_dir, datasets_dir)
    with caplog.at_level("DEBUG"):
        api.post("/v1/admin/models/rollback", headers={"X-Admin-Token": "wrong-token-wrong-token"})
        api.post("/v1/admin/models/rollback", headers=admin())
    assert "wrong-token" not in caplog.text
    assert "test-admin-token" not in caplog.text


def test_readyz_503_is_the_problem_document_it_declares(tmp_path: Path, datasets_dir: Path):
    from service.schemas import NotReady

    api = client(tmp_path / "empty-data", datasets_dir)
    r = api.get("/readyz")
    assert r.status_code == 503
    assert r.headers["content-type"] == "application/problem+json"
    assert r.headers["retry-after"] == "2"
    doc = NotReady.model_validate(r.json())
    assert doc.error == "not_ready" and doc.status == 503
    assert "no active model" in doc.checks["model"] and "model: no active model" in doc.detail
    declared = api.get("/openapi.json").json()["paths"]["/readyz"]["get"]["responses"]["503"]
    schema = declared["content"]["application/problem+json"]["schema"]
    assert schema == {"$ref": "#/components/schemas/NotReady"}


def test_a_body_on_a_get_is_never_read_nor_413(data_dir: Path, datasets_dir: Path):
    api = client(data_dir, datasets_dir, max_body_bytes=4096)
    r = api.request("GET", "/healthz", content=b"x" * 10000)
    assert r.status_code == 200, r.text
    r = api.post("/v1/admin/models/rollback", content=b"x" * 10000)
    assert r.status_code == 413  # a POST's body is limited even where none is read


def test_job_states_are_the_labels_words_for_every_rq_status():
    from rq.job import JobStatus

    from ers.labeljobs import LabelState
    from service.queue import job_state
    from service.schemas import JobState

    assert {s.value for s in JobState} == {s.value for s in LabelState}
    got = {status.value: job_state(status).value for status in JobStatus}
    assert got["stopped"] == got["canceled"] == "cancelled"
    assert got["deferred"] == got["scheduled"] == got["created"] == "queued"
    assert got["started"] == "started" and got["finished"] == "finished"
    assert got["failed"] == "failed"
    assert set(got.values()) <= {s.value for s in JobState}


# --- OpenAPI ----------------------------------------------------------------------------
def _operations() -> list[tuple[str, str, dict[str, Any]]]:
    from service.openapi import openapi_document

    return [
        (method, path, op)
        for path, methods in openapi_document()["paths"].items()
        for method, op in methods.items()
    ]


def test_openapi_declares_only_the_errors_that_can_happen():
    for method, path, op in _operations():
        where = f"{method.upper()} {path}"
        responses = op["responses"]
        params = op.get("parameters", [])
        assert "429" in responses and "500" in responses, where  # the per-client limit
        assert all(p["name"].lower() != "accept" for p in params), where
        has_body = "requestBody" in op
        assert ("413" in responses) == (method == "post"), where
        if not has_body:
            assert "415" not in responses, where
        can_422 = has_body or any(p["in"] != "path" for p in params)
        assert ("422" in responses) == can_422, where
        for status, resp in responses.items():
            if status[0] in "45":
                assert list(resp["content"]) == ["application/problem+json"], (where, status)
    doc_schemas = _schemas()
    assert "HTTPValidationError" not in doc_schemas


def _schemas() -> dict[str, Any]:
    from service.openapi import openapi_document

    schemas: dict[str, Any] = openapi_document()["components"]["schemas"]
    return schemas


def test_every_example_in_the_document_is_valid():
    import service.schemas as sch

    schemas = _schemas()
    with_examples = {name for name, s in schemas.items() if s.get("examples")}
    wanted = {"ErrorBody", "NotReady", "LabelAccepted", "LabelStatus", "LabelList"}
    wanted |= {"JobAccepted", "JobInfo", "ModelInfo", "ModelList"}
    assert wanted <= with_examples
    checked = 0
    for name in with_examples:
        for example in schemas[name]["examples"]:
            getattr(sch, name).model_validate(example)
            checked += 1
    for method, path, op in _operations():
        for status, resp in op["responses"].items():
            if status[0] not in "45":
                continue
            media = resp["content"]["application/problem+json"]
            assert "example" in media, (method, path, status)
            model = sch.NotReady if (path, status) == ("/readyz", "503") else sch.ErrorBody
            example = model.model_validate(media["example"])
            assert example.status == int(status), (method, path, status)
            checked += 1
    assert checked > 60


def test_openapi_matches_the_committed_document():
    from service.openapi import openapi_text

    committed = Path(__file__).resolve().parents[2] / "openapi" / "openapi.json"
    assert committed.exists(), "run: .venv/bin/python -m service.openapi > openapi/openapi.json"
    assert openapi_text() == committed.read_text(), (
        "the app's OpenAPI schema drifted from openapi/openapi.json; if the change is "
        "intended, regenerate it: .venv/bin/python -m service.openapi > openapi/openapi.json"
    )


def test_operation_ids_are_stable():
    from service.openapi import openapi_document

    ops = {
        op["operationId"]
        for methods in openapi_document()["paths"].values()
        for op in methods.values()
    }
    assert ops == {
        "estimate",
        "estimate_png",
        "create_label",
        "cancel_label",
        "list_labels",
        "get_label",
        "retrain",
        "get_job",
        "list_models",
        "get_active_model",
        "get_model",
        "activate_model",
        "rollback_model",
        "check_admin_token",
        "healthz",
        "readyz",
        "metrics",
    }


@pytest.mark.slow
def test_serving_estimates_needs_neither_pybullet_nor_worker(data_dir: Path, datasets_dir: Path):
    import subprocess
    import sys

    code = (
        "import sys, json\n"
        "from fastapi.testclient import TestClient\n"
        "from service import create_app, Settings\n"
        f"app = create_app(Settings(data_dir={str(data_dir)!r}, datasets_dir=None))\n"
        f"r = TestClient(app).post('/v1/estimate', json={ESTIMATE_SCENE!r})\n"
        "assert r.status_code == 200, r.text\n"
        "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in "
        "('pybullet', 'worker', 'ompl'))))\n"
    )
    out = subprocess.run(
        [sys.executable, "-W", "ignore", "-c", code], capture_output=True, text=True, check=True
    )
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def test_repeated_estimates_are_answered_from_the_cache(api: TestClient):
    body = scene()
    first = api.post("/v1/estimate", json=body)
    again = api.post(
        "/v1/estimate",
        content=json.dumps(body, indent=3).encode(),
        headers={"content-type": "application/json"},
    )
    assert first.headers["X-ERS-Cache"] == "miss"
    assert again.headers["X-ERS-Cache"] == "hit"  # same scene, other whitespace
    assert again.content == first.content
    other = api.post("/v1/estimate", json={**body, "top_k": 2})
    assert other.headers["X-ERS-Cache"] == "miss" and len(other.json()["candidates"]) == 2
    png = api.post("/v1/estimate", json=body, headers={"accept": "image/png"})
    assert png.headers["X-ERS-Cache"] == "miss" and png.content.startswith(b"\x89PNG")


def test_a_moving_wheelchair_reuses_the_grid_of_an_unchanged_scene(api: TestClient):
    """Only the ranking depends on current_position: the grid is estimated once per scene
    and model, and the answer equals a fresh estimate's."""
    state = api.app.state.ers  # type: ignore[attr-defined]
    calls: list[int] = []
    estimator = state.models.current().estimator
    real = estimator.estimate

    def counting(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        return real(*args, **kwargs)

    estimator.estimate = counting
    try:
        body = scene()
        docs = [
            api.post("/v1/estimate", json={**body, "current_position": [0.5 - 0.1 * i, -0.6]})
            for i in range(4)
        ]
        assert all(r.status_code == 200 for r in docs)
        assert all(r.headers["X-ERS-Cache"] == "miss" for r in docs)
        assert len(calls) == 1
        moved = {**body, "obstacles": [{**body["obstacles"][0], "yaw": 0.1}]}
        api.post("/v1/estimate", json=moved)
        assert len(calls) == 2  # another scene: estimated again
    finally:
        estimator.estimate = real
    fresh = estimate_document(estimator, parse_scene(body), current_xy=(0.2, -0.6))
    assert docs[3].json()["ers"] == fresh["ers"] and docs[3].json()["best"] == fresh["best"]


def test_the_response_cache_is_bounded() -> None:
    from service.response_cache import ResponseCache

    cache = ResponseCache(max_entries=3, max_bytes=400)
    keys = [cache.key("v1", "application/json", str(i)) for i in range(5)]
    for k in keys:
        cache.put(k, b"x" * 90)
    assert len(cache) == 3 and cache.get(keys[0]) is None and cache.get(keys[4]) is not None
    cache.put(keys[0], b"y" * 200)  # over a quarter of the bytes: not kept
    assert cache.get(keys[0]) is None
    off = ResponseCache(max_entries=0, max_bytes=400)
    off.put(keys[1], b"z")
    assert off.get(keys[1]) is None


def test_unacceptable_formats_get_406_and_answers_vary_on_accept(api: TestClient):
    r = api.post("/v1/estimate", json=scene(), headers={"accept": "text/csv"})
    assert r.status_code == 406 and r.json()["error"] == "not_acceptable"
    assert "application/json or image/png" in r.json()["detail"]
    for accept in ("application/json", "image/png", "*/*", "image/webp, image/png;q=0.5"):
        r = api.post("/v1/estimate", json=scene(), headers={"accept": accept})
        assert r.status_code == 200, (accept, r.text)
        assert r.headers["vary"] == "Accept"
    assert r.headers["content-type"] == "image/png"


def test_a_corrupt_stored_label_is_skipped_not_blamed_on_the_client(
    api: TestClient, data_dir: Path, caplog: pytest.LogCaptureFixture
):
    from model_store.labels import new_label_id

    labels = data_dir / "labels"
    labels.mkdir(parents=True, exist_ok=True)
    bad = new_label_id()
    (labels / f"{bad}.json").write_text("{not json")
    r = api.get("/v1/labels")
    assert r.status_code == 200, r.text
    assert bad not in {s["id"] for s in r.json()["labels"]}
    assert any(bad in rec.getMessage() for rec in caplog.records)


def _store_labels(data_dir: Path, n: int) -> list[str]:
    from model_store.labels import LabelStore, new_label_id

    store = LabelStore(data_dir / "labels")
    ids = []
    for i in range(n):
        label_id = new_label_id()
        store.write(label_id, {"scene": {"obstacles": [{}] * (i % 3)}, "ers": [[0.0]]})
        ids.append(label_id)
    return ids


def test_labels_are_listed_a_page_at_a_time_with_signed_cursors(api: TestClient, data_dir: Path):
    ids = _store_labels(data_dir, 7)
    seen: list[str] = []
    r = api.get("/v1/labels", params={"limit": 3})
    pages = 1
    while True:
        assert r.status_code == 200, r.text
        doc = r.json()
        assert len(doc["labels"]) <= 3
        seen += [s["id"] for s in doc["labels"]]
        if doc["next_cursor"] is None:
            break
        r = api.get("/v1/labels", params={"limit": 3, "cursor": doc["next_cursor"]})
        pages += 1
    assert pages == 3 and sorted(seen) == sorted(ids) and len(set(seen)) == 7
    created = [s["created"] for s in api.get("/v1/labels", params={"limit": 500}).json()["labels"]]
    assert created == sorted(created), "oldest first"
    # a cursor that was altered, truncated or made up is refused, not followed
    cursor = api.get("/v1/labels", params={"limit": 3}).json()["next_cursor"]
    flipped = cursor[:-2] + ("A" if cursor[-2] != "A" else "B") + cursor[-1]
    for bad in (flipped, cursor[:-4], "bm90LWEtY3Vyc29y", "%%%"):
        r = api.get("/v1/labels", params={"cursor": bad})
        assert r.status_code == 422, (bad, r.text)
        assert r.json()["errors"][0]["field"] == "query.cursor"
    for limit in (0, 501, "x"):
        assert api.get("/v1/labels", params={"limit": limit}).status_code == 422


def test_the_label_index_is_rebuilt_when_it_disagrees_with_the_files(
    api: TestClient, data_dir: Path
):
    ids = _store_labels(data_dir, 4)
    index = data_dir / "labels" / "index.jsonl"
    listed = lambda: sorted(s["id"] for s in api.get("/v1/labels").json()["labels"])  # noqa: E731
    assert listed() == sorted(ids)
    index.unlink()  # lost
    assert listed() == sorted(ids) and index.exists()
    (data_dir / "labels" / f"{ids[0]}.json").unlink()  # a file removed by hand
    assert listed() == sorted(ids[1:])
    with index.open("a") as f:  # a torn last line (a crash mid-append)
        f.write('{"id": "')
    assert listed() == sorted(ids[1:])
    # an unreadable file is marked skipped in the index: no rebuild at every listing
    (data_dir / "labels" / f"{'f' * 32}.json").write_text("{not json")
    assert listed() == sorted(ids[1:])
    before = index.stat().st_mtime_ns
    assert listed() == sorted(ids[1:])
    assert index.stat().st_mtime_ns == before


def test_finished_labels_and_model_versions_have_strong_etags(api: TestClient, data_dir: Path):
    versions = api.get("/v1/models").json()["models"]
    version = versions[0]["version"]
    r = api.get(f"/v1/models/{version}")
    assert r.status_code == 200 and r.json()["version"] == version
    tag = r.headers["etag"]
    assert tag.startswith('"') and not tag.startswith("W/")
    again = api.get(f"/v1/models/{version}", headers={"If-None-Match": tag})
    assert again.status_code == 304 and again.content == b"" and again.headers["etag"] == tag
    assert api.get(f"/v1/models/{version}", headers={"If-None-Match": '"other"'}).status_code == 200
    assert api.get("/v1/models/v0009-20260101T000000Z-deadbeef").status_code == 404
    active = api.get("/v1/models/active")
    assert (
        api.get("/v1/models/active", headers={"If-None-Match": active.headers["etag"]}).status_code
        == 304
    )


def test_every_setting_is_documented_in_the_service_readme():
    from service.settings import Settings

    text = (Path(__file__).resolve().parents[2] / "service" / "README.md").read_text()
    missing = [f"ERS_{n.upper()}" for n in Settings.model_fields if f"ERS_{n.upper()}" not in text]
    assert missing == [], f"service/README.md does not list {missing}"


def test_the_estimate_examples_are_valid_request_and_response():
    """The OpenAPI document's example pair: a request the service accepts, and the answer
    it gave (scripts/estimate_example.py), valid against the response model."""
    from service.routes.estimate import ESTIMATE_REQUEST_EXAMPLE, ESTIMATE_RESPONSE_EXAMPLE
    from service.schemas import EstimateRequest, EstimateResponse

    req = EstimateRequest.model_validate(ESTIMATE_REQUEST_EXAMPLE)
    assert req.keep_out and req.allowed_region and req.verify and req.advice
    assert req.distance_weight > 0
    resp = EstimateResponse.model_validate(ESTIMATE_RESPONSE_EXAMPLE)
    assert resp.verified and resp.advice and resp.best is not None and resp.best.verified
    assert len(resp.ers) == req.grid.ny and len(resp.ers[0]) == req.grid.nx
