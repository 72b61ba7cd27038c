"""Context features (ers.estimate.context): what the paper's plan-view features do not see."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ers.estimate.context import CONTEXT_FEATURES, EDGE_CAP_M, context_features
from ers.estimate.freemap import ESTIMATOR_FEATURE_VERSION, feature_set_compatible
from ers.scene import Scene, Table
from ers.scene.wheelchair import Wheelchair

COL = {name: i for i, name in enumerate(CONTEXT_FEATURES)}


def _slab_scene(**extra: object) -> Scene:
    # a 2 x 1 m table whose near edge (y = -0.2) runs along x, 0.2 m from the target
    table = Table(center=(0.0, 0.3), size=(2.0, 1.0), thickness_m=0.04, height_m=0.72)
    return Scene.model_validate(
        {"table": table.model_dump(mode="json"), "base_z": -0.2, **extra}
    )


def test_the_paper_setting_has_support_everywhere_and_no_chair() -> None:
    f = context_features(Scene(), np.array([[-0.4, 0.1], [0.3, -0.5]]))
    assert f.shape == (2, len(CONTEXT_FEATURES))
    assert (f[:, COL["base_z"]] == 0.0).all()
    assert (f[:, COL["edge_d"]] == -EDGE_CAP_M).all()
    assert (f[:, COL["target_edge"]] == EDGE_CAP_M).all()
    assert (f[:, COL["chair"]] == 0.0).all() and (f[:, COL["heading_rel"]] == 0.0).all()
    assert f[0, COL["target_radius"]] == Scene().target.radius


def test_edge_distance_is_signed_beside_and_over_the_slab() -> None:
    scene = _slab_scene()
    f = context_features(scene, np.array([[0.0, -0.5], [0.0, -0.2], [0.0, 0.0], [1.5, -0.5]]))
    d = f[:, COL["edge_d"]]
    assert d[0] == pytest.approx(0.3)  # 0.3 m in front of the near edge
    assert d[1] == pytest.approx(0.0)  # on it
    assert d[2] == pytest.approx(-0.2)  # over the top, 0.2 m in
    assert d[3] == pytest.approx(math.hypot(0.5, 0.3))  # beyond the corner
    assert f[:, COL["target_edge"]] == pytest.approx(0.2)
    assert (f[:, COL["base_z"]] == -0.2).all()


def test_the_heading_is_relative_to_the_target_and_signed_by_its_side() -> None:
    pts = np.array([[0.0, -0.6], [-0.5, -0.3], [0.4, -0.4]])
    face = _slab_scene(wheelchair=Wheelchair(heading="face_target").model_dump(mode="json"))
    assert context_features(face, pts)[:, COL["heading_rel"]] == pytest.approx(0.0, abs=1e-12)
    side = _slab_scene(wheelchair=Wheelchair(heading="side_on").model_dump(mode="json"))
    right = Wheelchair().side == "right"
    want = math.pi / 2 if right else -math.pi / 2
    f = context_features(side, pts)
    assert f[:, COL["heading_rel"]] == pytest.approx(want)
    assert (f[:, COL["chair"]] == 1.0).all()
    # given headings override the policy; the angle wraps into (-pi, pi]
    to_target = np.arctan2(-pts[:, 1], -pts[:, 0])
    g = context_features(side, pts, to_target + 3 * math.pi)[:, COL["heading_rel"]]
    assert g == pytest.approx(math.pi)


def test_models_from_before_the_context_features_still_load() -> None:
    parts = ESTIMATOR_FEATURE_VERSION.split("+")
    assert feature_set_compatible("+".join(p for p in parts if not p.startswith("context")))
    assert feature_set_compatible(ESTIMATOR_FEATURE_VERSION)
    assert not feature_set_compatible("0+free_ers.1")
    assert not feature_set_compatible(ESTIMATOR_FEATURE_VERSION + "+context.99")
    assert not feature_set_compatible(None)
