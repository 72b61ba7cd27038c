"""A client generated from ``openapi/openapi.json`` by openapi-python-client, as a
controller developer who never read our code would make it, driving a live ``ers serve``
(free port, its own redis-server, real workers): every call returns typed objects."""

from __future__ import annotations

import importlib
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.support import (
    ADMIN_TOKEN,
    ESTIMATE_SCENE,
    REPO,
    SMALL_SCENE,
    running_serve,
)

pytestmark = pytest.mark.slow

PACKAGE = "ers_generated_client"


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """The generated package, imported from a temporary folder."""
    exe = shutil.which("openapi-python-client", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.fail("openapi-python-client is missing: ./scripts/setup.sh installs it")
    root = tmp_path_factory.mktemp("generated")
    out = root / PACKAGE
    r = subprocess.run(
        [
            exe,
            "generate",
            "--path",
            str(REPO / "openapi" / "openapi.json"),
            "--config",
            str(REPO / "openapi" / "openapi-python-client.yaml"),
            "--output-path",
            str(out),
            "--meta",
            "none",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0 and (out / "client.py").exists(), r.stdout + r.stderr
    # every operation and response generated: no warning at all
    assert "warning" not in (r.stdout + r.stderr).lower(), r.stdout + r.stderr
    sys.path.insert(0, str(root))
    try:
        yield importlib.import_module(PACKAGE)
    finally:
        sys.path.remove(str(root))
        for name in [m for m in sys.modules if m == PACKAGE or m.startswith(PACKAGE + ".")]:
            del sys.modules[name]


@pytest.fixture(scope="module")
def served(
    tmp_path_factory: pytest.TempPathFactory, model_template: Path, datasets_dir: Path
) -> Iterator[str]:
    with running_serve(
        model_template,
        tmp_path_factory.mktemp("gen-client"),
        datasets_dir,
        processes=2,
        ERS_ADMIN_TOKEN=ADMIN_TOKEN,
        ERS_RETRAIN_TREES="10",
    ) as (url, _data):
        yield url


def _mod(name: str) -> Any:
    return importlib.import_module(f"{PACKAGE}.{name}")


def _wait_job(client: Any, job_id: str, timeout_s: float = 180) -> Any:
    get_job = _mod("api.jobs.get_job")
    deadline = time.monotonic() + timeout_s
    while True:
        job = get_job.sync(client=client, job_id=job_id)
        if job.status in ("finished", "failed"):
            return job
        assert time.monotonic() < deadline, job
        time.sleep(0.3)


def test_a_generated_client_drives_the_whole_api(generated: Any, served: str) -> None:
    models = _mod("models")
    client = generated.Client(base_url=served, raise_on_unexpected_status=True)
    admin = generated.AuthenticatedClient(
        base_url=served,
        token=ADMIN_TOKEN,
        prefix="",
        auth_header_name="X-Admin-Token",
        raise_on_unexpected_status=True,
    )

    # estimate, JSON and PNG
    estimate = _mod("api.estimate.estimate")
    est = estimate.sync(client=client, body=models.EstimateRequest.from_dict(ESTIMATE_SCENE))
    assert isinstance(est, models.EstimateResponse)
    assert len(est.ers) == 20 and isinstance(est.best, models.BestPose)
    assert isinstance(est.candidates[0], models.Candidate)
    png = _mod("api.estimate.estimate_png").sync(
        client=client, body=models.EstimateRequest.from_dict(ESTIMATE_SCENE)
    )
    assert png.payload.read(8) == b"\x89PNG\r\n\x1a\n"
    # Accept is no declared parameter (OpenAPI ignores one): a header of the client
    bad = estimate.sync_detailed(
        client=client.with_headers({"Accept": "text/csv"}),
        body=models.EstimateRequest.from_dict(ESTIMATE_SCENE),
    )
    assert bad.status_code == 406 and isinstance(bad.parsed, models.ErrorBody)
    assert bad.headers["vary"] == "Accept"

    # a small label job to the end
    accepted = _mod("api.labels.create_label").sync(
        client=client, body=models.Scene.from_dict(SMALL_SCENE)
    )
    assert isinstance(accepted, models.LabelAccepted)
    assert accepted.status == models.LabelState.QUEUED
    get_label = _mod("api.labels.get_label")
    deadline = time.monotonic() + 300
    while (status := get_label.sync(client=client, label_id=accepted.id)).status not in (
        models.LabelState.FINISHED,
        models.LabelState.FAILED,
    ):
        assert time.monotonic() < deadline, status
        time.sleep(0.3)
    assert status.status == models.LabelState.FINISHED, status.error
    label = status.result
    assert isinstance(label, models.ExactLabel)
    assert isinstance(label.scene, models.Scene) and label.scene.grid.nx == 4
    assert isinstance(label.provenance, models.LabelProvenance)
    assert isinstance(label.directions[0], models.ApproachDirection)
    assert len(label.ers) == 4 and label.normaliser > 0
    listed = _mod("api.labels.list_labels").sync(client=client)
    assert accepted.id in [s.id for s in listed.labels]

    # models: list, retrain with and without a body, activate, roll back
    list_models = _mod("api.models.list_models")
    before = list_models.sync(client=client)
    assert isinstance(before, models.ModelList)
    first = before.models[0]
    assert isinstance(first, models.ModelInfo) and isinstance(first.fields, models.ModelFields)
    assert all(not k.startswith("/") for k in first.fields.training_datasets.additional_keys)
    retrain = _mod("api.admin.retrain")
    job_a = retrain.sync(client=admin)  # no body at all
    job_b = retrain.sync(client=admin, body=models.RetrainRequest(activation="never"))
    for job_id in (job_a.id, job_b.id):
        job = _wait_job(client, job_id)
        assert job.status == models.JobState.FINISHED, job.error
        assert job.kind == models.JobKind.RETRAIN and not hasattr(job, "function")
        assert isinstance(job.result, models.RetrainResult)
        assert isinstance(job.result.metrics, models.ModelMetrics)
    after = list_models.sync(client=client)
    assert len(after.models) == len(before.models) + 2
    active = after.active
    never = _wait_job(client, job_b.id).result.version  # activation "never"
    assert never != active
    info = _mod("api.admin.activate_model").sync(client=admin, version=never)
    assert isinstance(info, models.ModelInfo) and info.active and info.version == never
    rolled = _mod("api.admin.rollback_model").sync(client=admin)
    assert isinstance(rolled, models.ModelInfo) and rolled.version == active

    # the admin token is a security scheme: the plain client gets 401, a wrong one 403
    check = _mod("api.admin.check_admin_token")
    assert check.sync_detailed(client=client.with_headers({})).status_code == 401
    wrong = generated.AuthenticatedClient(
        base_url=served, token="not-the-token", prefix="", auth_header_name="X-Admin-Token"
    )
    assert check.sync_detailed(client=wrong).status_code == 403
    assert check.sync(client=admin).status == "ok"
