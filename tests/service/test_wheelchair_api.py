"""/v1/estimate with a wheelchair (issue 26): the chair's mask, best.heading, warnings,
the kitchen example, and 422s that name the field and store nothing."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from ers.scene import parse_scene
from ers.scene.masks import chair_blocked
from service.app import create_app
from tests.support import make_settings

REPO = Path(__file__).resolve().parents[2]
KITCHEN: dict[str, Any] = json.loads((REPO / "examples" / "kitchen.json").read_text())


@pytest.fixture
def api(data_dir: Path, datasets_dir: Path) -> TestClient:
    return TestClient(
        create_app(make_settings(data_dir, datasets_dir)), raise_server_exceptions=False
    )


def test_the_served_kitchen_example_is_the_committed_one() -> None:
    served = json.loads((REPO / "service" / "examples" / "kitchen.json").read_text())
    assert served == KITCHEN


def test_the_kitchen_estimate_recommends_where_the_chair_fits_with_its_heading(
    api: TestClient,
) -> None:
    r = api.post("/v1/estimate", json={**KITCHEN, "top_k": 4})
    assert r.status_code == 200, r.text
    doc = r.json()
    best = doc["best"]
    assert best is not None and isinstance(best["heading"], float)
    assert all(isinstance(c["heading"], float) for c in doc["candidates"])
    scene = parse_scene(KITCHEN)
    # side-on: the arm's (right) side faces the target, a quarter turn from facing it
    to_target = math.atan2(-best["y"], -best["x"])
    assert math.isclose(best["heading"], to_target + math.pi / 2, abs_tol=1e-5)
    assert not chair_blocked(scene, [[best["x"], best["y"]]])[0, 0]
    # every cell where the chair cannot stand is 0
    blocked = chair_blocked(scene, scene.grid.points())[0]
    assert all(doc["ers"][j][i] == 0.0 for j, i in zip(*blocked.nonzero(), strict=True))
    assert any("has not learned the wheelchair" in w for w in doc["warnings"])
    # the heading of every cell, null where the chair fits at no heading
    grid = doc["heading"]
    assert len(grid) == 20 and all(len(row) == 20 for row in grid)
    assert all((grid[j][i] is None) == bool(blocked[j, i]) for j in range(20) for i in range(20))
    plain = api.post("/v1/estimate", json={k: v for k, v in KITCHEN.items() if k != "wheelchair"})
    assert plain.status_code == 200 and "heading" not in plain.json()
    assert any("table with an edge" in w for w in doc["warnings"])
    png = api.post("/v1/estimate", json=KITCHEN, headers={"accept": "image/png"})
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_list_of_headings_names_the_first_that_fits(api: TestClient) -> None:
    body = {**KITCHEN, "wheelchair": {"heading": [0.0, math.pi / 2, math.pi]}}
    r = api.post("/v1/estimate", json=body)
    assert r.status_code == 200, r.text
    best = r.json()["best"]
    assert best["heading"] in (0.0, round(math.pi / 2, 6), round(math.pi, 6))


@pytest.mark.parametrize(
    ("chair", "field"),
    [
        ({"heading": []}, "wheelchair.heading"),
        ({"heading": ["INF"]}, "wheelchair.heading"),
        ({"occupant_margin_m": -0.05}, "wheelchair.occupant_margin_m"),
        ({"body": [{"center": [0.0, 0.0, 0.1], "size": [0.1, 0.1, 0.1]}]}, "wheelchair"),
        # above the mount's column, where the upper arm is at Home
        ({"body": [{"name": "x", "center": [0.0, 0.05, 0.6], "size": [0.1, 0.1, 0.1]}]}, "Home"),
    ],
)
def test_bad_wheelchair_input_is_a_422_naming_the_field(
    api: TestClient, data_dir: Path, chair: dict[str, Any], field: str
) -> None:
    before = sorted(p.relative_to(data_dir) for p in data_dir.rglob("*"))
    text = json.dumps({**KITCHEN, "wheelchair": chair}).replace('"INF"', "1e400")
    r = api.post("/v1/estimate", content=text, headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    assert field in r.text
    assert sorted(p.relative_to(data_dir) for p in data_dir.rglob("*")) == before


def test_a_target_wider_than_the_hand_is_a_422(api: TestClient) -> None:
    r = api.post("/v1/estimate", json={**KITCHEN, "target": {"radius": 0.12, "height": 0.2}})
    assert r.status_code == 422 and "target.radius" in r.text and "0.085" in r.text
