"""The compact compiled forest gives scikit-learn's per-tree outputs exactly."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
from sklearn.ensemble import BaggingRegressor
from sklearn.tree import DecisionTreeRegressor

from ers.estimate.forest import SPLIT_MIN_ROWS, CompactForest


def test_per_tree_outputs_match_scikit_learn_exactly() -> None:
    rng = np.random.default_rng(0)
    x = rng.random((3000, 6)).astype(np.float32)
    # many ties and thresholds between close float32 values
    x[:, 2] = np.round(x[:, 2], 2)
    y = np.sin(3 * x[:, 0]) + x[:, 1] * x[:, 2] + (x[:, 3] > 0.5)
    model = BaggingRegressor(
        estimator=DecisionTreeRegressor(), n_estimators=25, random_state=1, max_features=0.7
    ).fit(x, y)
    trees = [e.tree_ for e in model.estimators_]
    cols = [np.asarray(f, dtype=np.int64) for f in model.estimators_features_]
    forest = CompactForest.from_sklearn(trees, cols)
    probe = np.concatenate([x[:500], rng.random((500, 6)).astype(np.float32)])
    got = forest.predict_all(probe)
    want = np.stack(
        [
            t.predict(np.ascontiguousarray(probe[:, c])).reshape(-1)
            for t, c in zip(trees, cols, strict=True)
        ]
    )
    assert forest.layout == "ranked"
    np.testing.assert_array_equal(got, want)
    assert forest.predict_all(probe[:0]).shape == (25, 0)
    # half of the trees walked on a helper thread: the same outputs, split or not
    with ThreadPoolExecutor(1) as helper:
        np.testing.assert_array_equal(forest.predict_all(probe, helper), want)
        few = probe[: SPLIT_MIN_ROWS - 1]
        np.testing.assert_array_equal(forest.predict_all(few, helper), want[:, : len(few)])
    # the two fallback layouts walk the same trees to the same leaves
    forest._ranked = None
    assert forest.layout == "packed"
    np.testing.assert_array_equal(forest.predict_all(probe), want)
    forest._packed = None
    assert forest.layout == "plain"
    np.testing.assert_array_equal(forest.predict_all(probe), want)


def test_values_on_a_threshold_and_between_close_thresholds_rank_exactly() -> None:
    """A probe equal to a threshold goes left, the next float32 up goes right, in the
    ranked layout as in scikit-learn, for a forest with 9 features (packed instead: 3
    bits hold at most 8) as for one with 8."""
    rng = np.random.default_rng(3)
    for n_features, layout in ((8, "ranked"), (9, "packed")):
        x = rng.random((800, n_features)).astype(np.float32)
        y = x @ rng.random(n_features)
        model = BaggingRegressor(
            estimator=DecisionTreeRegressor(), n_estimators=5, random_state=0
        ).fit(x, y)
        trees = [e.tree_ for e in model.estimators_]
        cols = [np.asarray(f, dtype=np.int64) for f in model.estimators_features_]
        forest = CompactForest.from_sklearn(trees, cols)
        assert forest.layout == layout
        internal = forest.left >= 0
        thr = forest.threshold[internal][:50]
        feat = forest.feature[internal][:50].astype(np.int64)
        probe = np.repeat(x[:1], 3 * len(thr), axis=0)
        for k, (t, f) in enumerate(zip(thr, feat, strict=True)):
            probe[3 * k, f] = t
            probe[3 * k + 1, f] = np.nextafter(t, np.float32(np.inf))
            probe[3 * k + 2, f] = np.nextafter(t, np.float32(-np.inf))
        want = np.stack(
            [
                t.predict(np.ascontiguousarray(probe[:, c])).reshape(-1)
                for t, c in zip(trees, cols, strict=True)
            ]
        )
        np.testing.assert_array_equal(forest.predict_all(probe), want)


def test_a_forest_whose_left_children_do_not_follow_their_parents_is_walked_plainly() -> None:
    """Stored arrays may link children anywhere after their parent: such a forest is not
    packed (the packed walk assumes left = parent + 1) and gives the same answers."""
    one = {  # root 0 splits on feature 1 at 0.5: left leaf at node 2 (-1.0), right 1 (+1.0)
        "feature": np.array([1, 0, 0], dtype=np.int8),
        "threshold": np.array([0.5, 0.0, 0.0], dtype=np.float32),
        "left": np.array([2, -1, -1], dtype=np.int32),
        "right": np.array([1, -1, -1], dtype=np.int32),
        "value": np.array([0.0, 1.0, -1.0]),
        "roots": np.array([0], dtype=np.int32),
    }
    forest = CompactForest.from_arrays(one, n_features=2)
    assert forest._packed is None
    x = np.array([[9.0, 0.2], [9.0, 0.5], [9.0, 0.7]], dtype=np.float32)
    assert forest.predict_all(x).tolist() == [[-1.0, -1.0, 1.0]]
    ordered = dict(one, left=np.array([1, -1, -1], dtype=np.int32))
    ordered["right"] = np.array([2, -1, -1], dtype=np.int32)
    ordered["value"] = np.array([0.0, -1.0, 1.0])
    packed = CompactForest.from_arrays(ordered, n_features=2)
    assert packed._packed is not None
    assert packed.predict_all(x).tolist() == [[-1.0, -1.0, 1.0]]
