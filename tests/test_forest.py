"""The compact compiled forest gives scikit-learn's per-tree outputs exactly."""

from __future__ import annotations

import numpy as np
from sklearn.ensemble import BaggingRegressor
from sklearn.tree import DecisionTreeRegressor

from ers.estimate.forest import CompactForest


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
    np.testing.assert_array_equal(got, want)
    assert forest.predict_all(probe[:0]).shape == (25, 0)
