"""Regenerate the example response of ``POST /v1/estimate`` in the OpenAPI document.

    ERS_DATA_DIR=DIR .venv/bin/python scripts/estimate_example.py

Posts ``service/examples/estimate-request.json`` to the app (in-process, with the
active model of ``$ERS_DATA_DIR/models``) and writes the answer, as served, to
``service/examples/estimate-response.json``; then regenerate ``openapi/openapi.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings

HERE = Path(__file__).resolve().parents[1] / "service" / "examples"


def main() -> int:
    req = json.loads((HERE / "estimate-request.json").read_text())
    with TestClient(create_app(Settings(model_check_interval_s=0.0))) as client:
        r = client.post("/v1/estimate", json=req)
    if r.status_code != 200:
        print(f"the example request was answered {r.status_code}: {r.text}")
        return 1
    (HERE / "estimate-response.json").write_text(json.dumps(r.json(), indent=1) + "\n")
    print(f"wrote {HERE / 'estimate-response.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
