"""Compact, compiled evaluation of a forest of CART regression trees.

scikit-learn keeps 64 bytes per node; an estimate touches every tree, so on a 20 x 20
grid the time goes into fetching nodes through the cache, not into arithmetic. Here the
200 trees are packed into flat arrays and traversed by a numba-compiled loop, in one
thread: an estimate must stay fast while workers keep every core busy, and a parallel
loop waits for its slowest thread. A caller that knows a core is idle may pass a helper
thread, which then walks half of the trees (``predict_all(x, helper)``).

Three layouts, the most compact one the forest allows (``CompactForest.layout``):

``ranked`` (4 bytes a node, the usual case)
    A threshold is replaced by its rank among the sorted distinct thresholds of its
    feature, and each sample's features by their ranks among the same thresholds (the
    number of thresholds below the value): ``x <= t_j`` exactly when ``rank(x) <= j``,
    so every comparison gives the same answer as on the floats. One uint32 a node holds
    the rank (16 bits), the feature (3 bits) and the offset of the right child (13 bits;
    the left child is the next node, scikit-learn builds depth first); a leaf has offset
    0 and holds the index of its value in a leaves-only array. Half the bytes of the
    ``packed`` layout and a quarter of the value array: on this machine the forest's
    3 MB did not stay in the 512 kB L2 cache, and every node fetched from L3 cost more
    than the arithmetic. Four samples are walked through a tree side by side, so that
    their cache misses overlap.
``packed`` (8 bytes a node)
    threshold (float32) and, in one uint32, right child and feature; for forests with
    more than 8 features, 65,536 distinct thresholds of a feature or 8,192 nodes a tree.
``plain``
    separate arrays, for stored forests whose left children do not follow their parents.

Exactness: scikit-learn sends x left when ``x <= threshold`` with float32 x and a float64
threshold. The float32 threshold stored here is the largest float32 not above the float64
one, so for every float32 x the comparison gives the same answer: per-tree outputs are
identical to ``tree_.predict`` in every layout (tests/test_forest.py checks this).
"""

from __future__ import annotations

from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

#: Samples from which ``predict_all`` splits the trees with a helper thread: a few
#: samples' walk is too short to share (the value is a choice, not a measured optimum).
SPLIT_MIN_ROWS = 64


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


#: Bits of a ranked node word: right-child offset (0 at a leaf), feature, threshold rank.
_REL_BITS = 13
_FEATURE_BITS = 3
_RANK_SHIFT = _REL_BITS + _FEATURE_BITS


@numba.njit(cache=True, nogil=True)  # type: ignore[misc]
def _ranks(x: Any, sorted_thr: Any, starts: Any, out: Any) -> None:  # pragma: no cover
    # out[i, f] = number of distinct thresholds of feature f below x[i, f] (binary search
    # in sorted_thr[starts[f]:starts[f + 1]])
    n = x.shape[0]
    for f in range(starts.shape[0] - 1):
        lo0 = starts[f]
        hi0 = starts[f + 1]
        for i in range(n):
            v = x[i, f]
            lo = lo0
            hi = hi0
            while lo < hi:
                mid = (lo + hi) >> 1
                if sorted_thr[mid] < v:
                    lo = mid + 1
                else:
                    hi = mid
            out[i, f] = lo - lo0


@numba.njit(cache=True, nogil=True)  # type: ignore[misc]
def _predict_ranked(
    xr: Any,
    words: Any,
    leaf_value: Any,
    roots: Any,
    ends: Any,
    leaf_ends: Any,
    leaf_begin: int,
    out: Any,
) -> int:  # pragma: no cover - compiled
    # A node word w: right-child offset r = w & 0x1FFF (0: leaf), feature (w >> 13) & 7,
    # threshold rank w >> 16; at a leaf, w >> 13 indexes leaf_value. A step adds 1 (left),
    # r (right) or 0 (a lane already at its leaf waits for the other three).
    n_trees = roots.shape[0]
    n = xr.shape[0]
    touched = 0
    leaf_start = leaf_begin  # the first tree's first leaf value (trees may be a slice)
    for t in range(n_trees):
        root = roots[t]
        # Read one word of every cache line of the tree and its leaf values in address
        # order first: the hardware prefetcher streams them in, where the walk would wait
        # for each line it misses in turn (-35 % of a cold forest's time here). The sum
        # is returned so that the compiler keeps the reads.
        for j in range(root, ends[t], 16):
            touched += words[j]
        for j in range(leaf_start, leaf_ends[t], 8):
            touched += leaf_value[j] > 0.0
        leaf_start = leaf_ends[t]
        i = 0
        while i + 4 <= n:
            a = root
            b = root
            c = root
            d = root
            wa = words[root]
            wb = wa
            wc = wa
            wd = wa
            ra = wa & 0x1FFF
            rb = ra
            rc = ra
            rd = ra
            while (ra | rb | rc | rd) != 0:
                a += 0 if ra == 0 else (1 if xr[i, (wa >> 13) & 7] <= (wa >> 16) else ra)
                b += 0 if rb == 0 else (1 if xr[i + 1, (wb >> 13) & 7] <= (wb >> 16) else rb)
                c += 0 if rc == 0 else (1 if xr[i + 2, (wc >> 13) & 7] <= (wc >> 16) else rc)
                d += 0 if rd == 0 else (1 if xr[i + 3, (wd >> 13) & 7] <= (wd >> 16) else rd)
                wa = words[a]
                wb = words[b]
                wc = words[c]
                wd = words[d]
                ra = wa & 0x1FFF
                rb = wb & 0x1FFF
                rc = wc & 0x1FFF
                rd = wd & 0x1FFF
            out[t, i] = leaf_value[wa >> 13]
            out[t, i + 1] = leaf_value[wb >> 13]
            out[t, i + 2] = leaf_value[wc >> 13]
            out[t, i + 3] = leaf_value[wd >> 13]
            i += 4
        while i < n:
            node = root
            w = words[node]
            r = w & 0x1FFF
            while r != 0:
                node += 1 if xr[i, (w >> 13) & 7] <= (w >> 16) else r
                w = words[node]
                r = w & 0x1FFF
            out[t, i] = leaf_value[w >> 13]
            i += 1
    return touched


@dataclass(frozen=True)
class _Ranked:
    words: npt.NDArray[np.uint32]
    leaf_value: FloatArray
    sorted_thr: npt.NDArray[np.float32]  # each feature's distinct thresholds, ascending
    starts: npt.NDArray[np.int64]  # feature f's run: sorted_thr[starts[f]:starts[f + 1]]
    ends: npt.NDArray[np.int64]  # one past each tree's last node
    leaf_ends: npt.NDArray[np.int64]  # one past each tree's last leaf value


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
        self._ranked = self._rank() if self._packed is not None else None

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

    def _rank(self) -> _Ranked | None:
        """The ranked layout (module docstring), or None when the forest exceeds it
        (more than 8 features, a right child 8,192 nodes or more after its parent,
        65,536 distinct thresholds of one feature, or 2**19 leaves)."""
        n = len(self.left)
        internal = self.left >= 0
        leaf = ~internal
        n_features = int(self.feature.max()) + 1 if len(self.feature) else 1
        rel = np.where(internal, self.right - np.arange(n), 0)
        if (
            n_features > 1 << _FEATURE_BITS
            or (internal.any() and int(rel.max()) >= 1 << _REL_BITS)
            or int(leaf.sum()) >= 1 << (32 - _REL_BITS)
        ):
            return None
        rank = np.zeros(n, dtype=np.uint32)
        runs = []
        for f in range(n_features):
            sel = internal & (self.feature == f)
            distinct = np.unique(self.threshold[sel])
            if len(distinct) > 1 << (32 - _RANK_SHIFT):
                return None
            rank[sel] = np.searchsorted(distinct, self.threshold[sel])
            runs.append(distinct)
        leaf_index = (np.cumsum(leaf) - 1).astype(np.uint32)
        words = np.where(
            internal,
            (rank << np.uint32(_RANK_SHIFT))
            | (self.feature.astype(np.uint32) << np.uint32(_REL_BITS))
            | rel.astype(np.uint32),
            leaf_index << np.uint32(_REL_BITS),
        ).astype(np.uint32)
        return _Ranked(
            words=words,
            leaf_value=np.ascontiguousarray(self.value[leaf]),
            sorted_thr=np.concatenate(runs).astype(np.float32),
            starts=np.concatenate([[0], np.cumsum([len(r) for r in runs])]).astype(np.int64),
            ends=np.append(self.roots[1:], n).astype(np.int64),
            leaf_ends=np.cumsum(leaf)[np.append(self.roots[1:], n) - 1].astype(np.int64),
        )

    @property
    def layout(self) -> str:
        """``ranked``, ``packed`` or ``plain`` (module docstring)."""
        return "ranked" if self._ranked else "packed" if self._packed else "plain"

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

    def predict_all(self, x: npt.NDArray[np.float32], helper: Executor | None = None) -> FloatArray:
        """(n_trees, N) outputs for a float32 (N, n_features) matrix.

        ``helper``: an executor whose thread walks half of the trees meanwhile (ranked
        layout, at least ``SPLIT_MIN_ROWS`` samples): for a caller that knows a core is
        idle. The outputs are the same."""
        x = np.ascontiguousarray(x, dtype=np.float32)
        out = np.empty((self.n_trees, len(x)), dtype=np.float64)
        if len(x) and self._ranked is not None:
            rk = self._ranked
            if x.shape[1] < len(rk.starts) - 1:
                raise ForestError(
                    f"the forest uses {len(rk.starts) - 1} features, x has {x.shape[1]}"
                )
            xr = np.empty((len(x), len(rk.starts) - 1), dtype=np.int32)
            _ranks(x, rk.sorted_thr, rk.starts, xr)
            h = self.n_trees // 2 if helper is not None and len(x) >= SPLIT_MIN_ROWS else 0
            # the second half of the trees on the helper's thread (the kernel releases the
            # GIL), the first half here; each half reads only its own trees
            other = (
                helper.submit(
                    _predict_ranked,
                    xr,
                    rk.words,
                    rk.leaf_value,
                    self.roots[h:],
                    rk.ends[h:],
                    rk.leaf_ends[h:],
                    int(rk.leaf_ends[h - 1]),
                    out[h:],
                )
                if h and helper is not None
                else None
            )
            n = h or self.n_trees
            _predict_ranked(
                xr, rk.words, rk.leaf_value, self.roots[:n], rk.ends[:n], rk.leaf_ends[:n], 0, out
            )
            if other is not None:
                other.result()
        elif len(x) and self._packed is not None:
            thr, link = self._packed
            _predict_packed(x, thr[:, 0], link[:, 1], self.value, self.roots, out)
        elif len(x):
            _predict(
                x, self.feature, self.threshold, self.left, self.right, self.value, self.roots, out
            )
        return out
