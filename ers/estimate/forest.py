"""Compact, compiled evaluation of a forest of CART regression trees.

scikit-learn keeps 64 bytes per node; an estimate touches every tree, so on a 20 x 20
grid the time goes into streaming ~50 MB of nodes through the cache, not into
arithmetic. Here the 200 trees are packed into flat arrays (feature int8, threshold
float32, children int32: 13 bytes a node) and traversed by a numba-compiled loop, in
one thread: an estimate must stay fast while workers keep every core busy, and a parallel
loop waits for its slowest thread.

Exactness: scikit-learn sends x left when ``x <= threshold`` with float32 x and a float64
threshold. The float32 threshold stored here is the largest float32 not above the float64
one, so for every float32 x the comparison gives the same answer: per-tree outputs are
identical to ``tree_.predict`` (tests/test_forest.py checks this).
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@numba.njit(cache=False, nogil=True)  # type: ignore[misc]
def _predict(
    x: Any, feature: Any, threshold: Any, left: Any, right: Any, value: Any, roots: Any, out: Any
) -> None:  # pragma: no cover - compiled
    n_trees = roots.shape[0]
    n = x.shape[0]
    for t in range(n_trees):
        root = roots[t]
        for i in range(n):
            node = root
            while left[node] >= 0:
                node = left[node] if x[i, feature[node]] <= threshold[node] else right[node]
            out[t, i] = value[node]


class CompactForest:
    """Flat arrays of many trees; ``predict_all`` gives every tree's output."""

    def __init__(self, trees: list[Any], cols: list[npt.NDArray[np.int64]]) -> None:
        feats, thrs, lefts, rights, values, roots = [], [], [], [], [], []
        offset = 0
        for tree, col in zip(trees, cols, strict=True):
            state = tree.__getstate__()
            nodes = state["nodes"]
            n = len(nodes)
            leaf = nodes["left_child"] < 0
            # map the tree's own feature index to the column of the full feature matrix
            f = np.where(leaf, 0, np.asarray(col)[np.maximum(nodes["feature"], 0)])
            thr64 = nodes["threshold"]
            thr32 = thr64.astype(np.float32)
            over = thr32.astype(np.float64) > thr64
            thr32[over] = np.nextafter(thr32[over], np.float32(-np.inf))
            feats.append(f.astype(np.int8))
            thrs.append(thr32)
            lefts.append(np.where(leaf, -1, nodes["left_child"] + offset).astype(np.int32))
            rights.append(np.where(leaf, -1, nodes["right_child"] + offset).astype(np.int32))
            values.append(state["values"].reshape(n, -1)[:, 0].astype(np.float64))
            roots.append(offset)
            offset += n
        self.feature = np.concatenate(feats)
        self.threshold = np.concatenate(thrs)
        self.left = np.concatenate(lefts)
        self.right = np.concatenate(rights)
        self.value = np.concatenate(values)
        self.roots = np.asarray(roots, dtype=np.int32)

    @property
    def n_trees(self) -> int:
        return int(len(self.roots))

    def predict_all(self, x: npt.NDArray[np.float32]) -> FloatArray:
        """(n_trees, N) outputs for a float32 (N, n_features) matrix."""
        x = np.ascontiguousarray(x, dtype=np.float32)
        out = np.empty((self.n_trees, len(x)), dtype=np.float64)
        if len(x):
            _predict(
                x, self.feature, self.threshold, self.left, self.right, self.value, self.roots, out
            )
        return out
