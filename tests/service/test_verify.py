"""Verified placement: the estimate's candidates planned exactly, in the API's pool."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from ers.exact import ExactLabeller, PlannerConfig, label_cells
from ers.exact.planning import segment_points
from ers.robot.arm import fk
from ers.scene import Scene
from service.app import create_app
from tests.support import ESTIMATE_SCENE, make_settings

pytestmark = pytest.mark.slow


@pytest.fixture
def api(data_dir: Path, datasets_dir: Path) -> TestClient:
    with TestClient(create_app(make_settings(data_dir, datasets_dir))) as client:
        yield client


def test_verified_candidates_are_the_exact_labels_of_their_cells(api: TestClient) -> None:
    r = api.post("/v1/estimate", json={**ESTIMATE_SCENE, "verify": {"top_k": 3}, "top_k": 2})
    assert r.status_code == 200, r.text
    doc = r.json()
    assert len(doc["candidates"]) == 2
    verified = doc["verified"]
    assert 3 <= len(verified) <= 9
    scene = Scene.model_validate(ESTIMATE_SCENE)
    cells = [(v["row"], v["col"]) for v in verified]
    lab = ExactLabeller(processes=1)
    bound = lab.bound(scene.target, scene.base_z, scene.grid, cells)
    exact = label_cells(scene, cells, config=PlannerConfig(), bound=bound)
    assert [v["cdgt"] for v in verified] == exact.cdgt
    assert [v["mask"] for v in verified] == exact.mask
    norm = lab.normaliser(scene.target, scene.base_z)
    for v in verified:
        assert v["ers_exact"] == pytest.approx(v["cdgt"] / norm, abs=1e-6)
        assert v["directions_reached"] == [k for k in range(17) if v["mask"] >> k & 1]
    best = doc["best"]
    if any(v["ers_exact"] > 0 for v in verified):
        top = max(v["ers_exact"] for v in verified)
        assert best["verified"] is True and best["ers_exact"] == top
    else:
        assert best is None and doc["warnings"]


def test_paths_are_collision_free_and_end_at_their_hand_pose(api: TestClient) -> None:
    from ers.robot.world import get_world

    r = api.post("/v1/estimate", json={**ESTIMATE_SCENE, "verify": {"top_k": 2, "paths": True}})
    assert r.status_code == 200, r.text
    doc = r.json()
    scene = Scene.model_validate(ESTIMATE_SCENE)
    world = get_world()
    world.set_scene(scene)
    checked = 0
    for v in doc["verified"]:
        assert set(v["paths"]) == {str(k) for k in v["directions_reached"]}
        world.set_base(v["x"], v["y"], scene.base_z)
        for path in v["paths"].values():
            q = np.asarray(path["waypoints"])
            assert world.is_valid(q[0])
            for a, b in zip(q[:-1], q[1:], strict=True):
                for p in segment_points(a, b, 0.01):
                    assert world.is_valid(p)
            np.testing.assert_allclose(fk(q[-1]), path["goal_hand_pose"], atol=1e-5)
            checked += 1
    assert checked > 0, "no path to check: pick a scene with a reachable candidate"


def test_verify_limits_are_checked(api: TestClient) -> None:
    r = api.post("/v1/estimate", json={**ESTIMATE_SCENE, "verify": {"top_k": 21}})
    assert r.status_code == 422
    assert r.json()["errors"][0]["field"] == "verify.top_k"
    r = api.post("/v1/estimate", json={**ESTIMATE_SCENE, "verify": {"top_k": 2, "path": True}})
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "verify.path"
    plain = api.post("/v1/estimate", json=ESTIMATE_SCENE).json()
    assert "verified" not in plain  # without verify, the answer is as before


def test_advice_ranks_first_the_obstacle_that_blocks_the_target(api: TestClient) -> None:
    # the wall covers every base cell in front of the target and the table the ones
    # behind it: with the wall no cell is left, without it the best is near the target
    # (a decision that does not hang on how well the tiny test model estimates)
    wall = {"center": [0.0, -0.52, 0.15], "size": [1.98, 0.94, 0.3], "yaw": 0.0}
    far = {"center": [0.85, 0.85, 0.05], "size": [0.1, 0.1, 0.1], "yaw": 0.0}
    body = {"obstacles": [far, wall], "table": {"center": [0.0, 0.5], "size": [2.0, 0.8]}}
    r = api.post("/v1/estimate", json={**body, "advice": True})
    assert r.status_code == 200, r.text
    advice = r.json()["advice"]
    assert [a["obstacle"] for a in advice] == [1, 0]
    assert advice[0]["max_ers_without"] > advice[1]["max_ers_without"]
    assert advice[0]["best_without"] is not None
    assert "advice" not in api.post("/v1/estimate", json=body).json()


def test_wheelchair_constraints_over_http(api: TestClient) -> None:
    """keep_out, allowed_region and distance_weight: errors name the field and change
    nothing; a keep-out over the whole grid is allowed and answers best null."""
    square = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]
    r = api.post("/v1/estimate", json={**ESTIMATE_SCENE, "distance_weight": 0.5})
    assert r.status_code == 422
    assert r.json()["errors"][0]["field"] == "distance_weight"
    assert "current_position" in r.json()["errors"][0]["message"]
    r = api.post("/v1/estimate", json={**ESTIMATE_SCENE, "keep_out": [[[0, 0], [1, 0]]]})
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "keep_out.0"
    bad_vertex = [[0, 0], [1, 0], [1, "x"]]
    r = api.post("/v1/estimate", json={**ESTIMATE_SCENE, "allowed_region": bad_vertex})
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "allowed_region.2.1"
    whole = api.post("/v1/estimate", json={**ESTIMATE_SCENE, "keep_out": [square]})
    assert whole.status_code == 200, whole.text
    doc = whole.json()
    assert doc["best"] is None and any("keep-out" in w for w in doc["warnings"])
    verified = api.post(
        "/v1/estimate", json={**ESTIMATE_SCENE, "keep_out": [square], "verify": {"top_k": 2}}
    ).json()
    assert verified["best"] is None and verified["verified"] == []
    region = [[-1.0, -1.0], [0.0, -1.0], [0.0, 0.0], [-1.0, 0.0]]
    body = {**ESTIMATE_SCENE, "allowed_region": region, "current_position": [-0.9, -0.9]}
    near = api.post("/v1/estimate", json={**body, "distance_weight": 2.0}).json()
    assert near["best"] is not None and near["best"]["x"] <= 0 and near["best"]["y"] <= 0
    png = api.post("/v1/estimate/png", json={**body, "keep_out": [region]})
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"


def _labeller_loaded() -> bool:
    from service import verifier

    return verifier._labeller is not None


def test_a_warm_pool_has_loaded_the_planner_before_the_first_verification(
    example_scene: Scene,
) -> None:
    """ers serve starts its verification processes with the API process, and each loads
    the planner in its initializer: the first task a process runs finds it loaded."""
    from service.verifier import Verifier

    warm = Verifier(1, 60.0, warm=True)
    cold = Verifier(1, 60.0, warm=False)
    try:
        assert warm.readiness() is None  # nothing started: /readyz leaves it out
        warm.start()
        # a spawned process takes far longer than this line to import the planner
        assert str(warm.readiness()).startswith("warming up (0 of 1")
        assert warm._pool is not None and warm._pool.submit(_labeller_loaded).result(120)
        assert str(warm.readiness()).startswith("ok (1 verification process(es) warm)")
        cold.start()
        assert cold._pool is not None and not cold._pool.submit(_labeller_loaded).result(120)
        # and the warm process answers like any other
        entries, normaliser = warm(example_scene, [(10, 10)], False)
        assert normaliser > 0 and entries[0]["row"] == 10 and entries[0]["col"] == 10
    finally:
        warm.close()
        cold.close()


def test_a_verification_past_its_deadline_frees_the_pool_for_the_next() -> None:
    """A verification answered 503 at its deadline stops planning there: the next
    request does not queue behind cells no one waits for. (On a new machine every
    verification timed out for 6 minutes, each behind the last one's leftovers.)
    Independent of how warm the goal cache is: CI starts with an empty one."""
    import time

    from ers.scene.generator import random_scene
    from service.errors import Unavailable
    from service.verifier import Verifier

    scene = random_scene(9, 4242)
    cells = [(iy, ix) for iy in range(scene.grid.ny) for ix in range(scene.grid.nx)]
    # in a process: past the deadline no further cell starts; what is done is a prefix
    with ExactLabeller(processes=1) as lab:
        entries, _ = lab.verify(scene, cells, deadline=time.time() + 1.0)
        assert 0 < len(entries) < len(cells)
        assert [(e["row"], e["col"]) for e in entries] == cells[: len(entries)]
        assert lab.verify(scene, cells, deadline=time.time() - 1.0)[0] == []
    # through the pool: a request already late is refused, and its task, when the
    # process gets to it, returns without even loading the planner
    v = Verifier(1, 60.0, warm=False)
    try:
        with pytest.raises(Unavailable, match="did not finish within 60 s"):
            v(scene, cells, True, deadline=time.monotonic())
        assert v._pool is not None and not v._pool.submit(_labeller_loaded).result(120)
    finally:
        v.close()
