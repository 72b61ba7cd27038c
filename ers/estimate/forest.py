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


@numba.njit(cache=True, nogil=True)  # type: ignore[misc]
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


#: Feature byte of a leaf in the packed node records.
_LEAF = 0xFF


@numba.njit(cache=True, nogil=True)  # type: ignore[misc]
def _predict_packed(
    x: Any, thr: Any, link: Any, value: Any, roots: Any, out: Any
) -> None:  # pragma: no cover - compiled
    # Node i is one 8-byte record: its threshold (float32) and, in one uint32, its right
    # child (low 24 bits) and its feature (high 8 bits; _LEAF at a leaf). Its left child is
    # node i + 1 (scikit-learn builds trees depth first), so a step down the tree reads
    # one record, usually on the cache line just read.
    n_trees = roots.shape[0]
    n = x.shape[0]
    for t in range(n_trees):
        root = roots[t]
        for i in range(n):
            node = root
            f = link[node] >> 24
            while f != _LEAF:
                if x[i, f] <= thr[node]:
                    node += 1
                else:
                    node = link[node] & 0xFFFFFF
                f = link[node] >> 24
            out[t, i] = value[node]


#: The arrays of a forest, their dtypes: what a model artifact stores (format 3).
ARRAYS = {
    "feature": np.int8,
    "threshold": np.float32,
    "left": np.int32,
    "right": np.int32,
    "value": np.float64,
    "roots": np.int32,
}


class ForestError(ValueError):
    """Arrays that do not form a valid forest (wrong dtype, shape or links)."""


class CompactForest:
    """Flat arrays of many trees; ``predict_all`` gives every tree's output.

    Node ``i`` is a leaf when ``left[i] < 0``; otherwise ``x[feature[i]] <= threshold[i]``
    goes to ``left[i]``, else to ``right[i]``. Leaves hold ``value[i]``. Tree ``t``
    starts at node ``roots[t]``. Build one with :meth:`from_sklearn` (training) or
    :meth:`from_arrays` (loading: numpy alone, every link checked).
    """

    def __init__(
        self,
        feature: npt.NDArray[np.int8],
        threshold: npt.NDArray[np.float32],
        left: npt.NDArray[np.int32],
        right: npt.NDArray[np.int32],
        value: FloatArray,
        roots: npt.NDArray[np.int32],
    ) -> None:
        self.feature = feature
        self.threshold = threshold
        self.left = left
        self.right = right
        self.value = value
        self.roots = roots
        self._packed = self._pack()

    def _pack(self) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint32]] | None:
        """The nodes as (n, 2) records of threshold and link, when the layout allows it
        (every left child directly after its parent, fewer than 2**24 nodes, fewer than
        255 features); None otherwise, and ``predict_all`` walks the plain arrays."""
        n = len(self.left)
        internal = self.left >= 0
        idx = np.arange(n)
        if (
            n >= 1 << 24
            or np.any(self.left[internal] != idx[internal] + 1)
            or (len(self.feature) and int(self.feature.max()) >= _LEAF)
        ):
            return None
        rec = np.zeros((n, 2), dtype=np.uint32)
        rec[:, 0] = self.threshold.view(np.uint32)
        feat = np.where(internal, self.feature.astype(np.uint32), np.uint32(_LEAF))
        right = np.where(internal, self.right, 0).astype(np.uint32)
        rec[:, 1] = right | (feat << np.uint32(24))
        return rec.view(np.float32), rec

    @classmethod
    def from_sklearn(cls, trees: list[Any], cols: list[npt.NDArray[np.int64]]) -> CompactForest:
        """From fitted scikit-learn trees (``tree_`` objects) and the columns each sees."""
        nodes_values = []
        for tree in trees:
            state = tree.__getstate__()
            nodes_values.append((state["nodes"], state["values"]))
        return cls.from_node_records(nodes_values, cols)

    @classmethod
    def from_node_records(
        cls, trees: list[tuple[Any, Any]], cols: list[npt.NDArray[np.int64]]
    ) -> CompactForest:
        """From scikit-learn's node records (a structured array with ``left_child``,
        ``right_child``, ``feature``, ``threshold``) and value arrays, one pair per tree.

        Reads only those fields with numpy, so old artifacts can be converted without
        scikit-learn (``ers models migrate``).
        """
        feats, thrs, lefts, rights, values, roots = [], [], [], [], [], []
        offset = 0
        for (nodes, vals), col in zip(trees, cols, strict=True):
            n = len(nodes)
            leaf = nodes["left_child"] < 0
            # map the tree's own feature index to the column of the full feature matrix
            f = np.where(leaf, 0, np.asarray(col)[np.maximum(nodes["feature"], 0)])
            thr64 = np.asarray(nodes["threshold"], dtype=np.float64)
            thr32 = thr64.astype(np.float32)
            over = thr32.astype(np.float64) > thr64
            thr32[over] = np.nextafter(thr32[over], np.float32(-np.inf))
            feats.append(f.astype(np.int8))
            thrs.append(thr32)
            lefts.append(np.where(leaf, -1, nodes["left_child"] + offset).astype(np.int32))
            rights.append(np.where(leaf, -1, nodes["right_child"] + offset).astype(np.int32))
            values.append(np.asarray(vals).reshape(n, -1)[:, 0].astype(np.float64))
            roots.append(offset)
            offset += n
        return cls(
            np.concatenate(feats),
            np.concatenate(thrs),
            np.concatenate(lefts),
            np.concatenate(rights),
            np.concatenate(values),
            np.asarray(roots, dtype=np.int32),
        )

    @classmethod
    def from_arrays(cls, arrays: dict[str, Any], n_features: int) -> CompactForest:
        """From stored arrays (see ``ARRAYS``), refusing anything that is not a forest.

        Checked: dtypes, equal lengths, feature indices within ``n_features``, finite
        thresholds and values, roots increasing from 0, and every child of an internal node
        after it and inside its own tree, so every traversal ends at a leaf.
        """
        got = {}
        for name, dtype in ARRAYS.items():
            a = arrays.get(name)
            if not isinstance(a, np.ndarray) or a.ndim != 1:
                raise ForestError(f"forest array {name!r} is missing or not one-dimensional")
            if a.dtype != np.dtype(dtype):
                raise ForestError(f"forest array {name!r} is {a.dtype}, expected {np.dtype(dtype)}")
            got[name] = np.ascontiguousarray(a)
        n = len(got["left"])
        if n == 0 or any(len(got[k]) != n for k in ("feature", "threshold", "right", "value")):
            raise ForestError("forest node arrays are empty or of different lengths")
        roots = got["roots"]
        if len(roots) == 0 or roots[0] != 0 or np.any(np.diff(roots) <= 0) or roots[-1] >= n:
            raise ForestError("forest roots must increase from 0 and lie inside the nodes")
        left, right = got["left"], got["right"]
        internal = left >= 0
        if np.any(internal != (right >= 0)):
            raise ForestError("a forest node has one child")
        idx = np.arange(n)
        end = np.append(roots[1:], n)[np.searchsorted(roots, idx, side="right") - 1]
        for child in (left, right):
            c = child[internal]
            if np.any(c <= idx[internal]) or np.any(c >= end[internal]):
                raise ForestError("a forest node links outside its tree or backwards")
        f = got["feature"][internal]
        if np.any(f < 0) or np.any(f >= n_features):
            raise ForestError(f"a forest node uses a feature outside 0..{n_features - 1}")
        if not np.all(np.isfinite(got["threshold"][internal])):
            raise ForestError("a forest threshold is not finite")
        if not np.all(np.isfinite(got["value"][~internal])):
            raise ForestError("a forest leaf value is not finite")
        return cls(**got)

    def arrays(self) -> dict[str, Any]:
        """The arrays to store (see ``ARRAYS``)."""
        return {name: getattr(self, name) for name in ARRAYS}

    @property
    def n_trees(self) -> int:
        return int(len(self.roots))

    def predict_all(self, x: npt.NDArray[np.float32]) -> FloatArray:
        """(n_trees, N) outputs for a float32 (N, n_features) matrix."""
        x = np.ascontiguousarray(x, dtype=np.float32)
        out = np.empty((self.n_trees, len(x)), dtype=np.float64)
        if len(x) and self._packed is not None:
            thr, link = self._packed
            _predict_packed(x, thr[:, 0], link[:, 1], self.value, self.roots, out)
        elif len(x):
            _predict(
                x, self.feature, self.threshold, self.left, self.right, self.value, self.roots, out
            )
        return out
