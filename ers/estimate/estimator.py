"""Learned ERS estimator (DESIGN section 4): bagging of 200 CART regression trees.

Inputs per cell are the paper's plan-view features (:mod:`ers.estimate.features`) plus, where the
ablation shows it helps, ``free_ers``: the ERS of the same base position with no obstacle
(the empty-scene label, what inverse-reachability tools give), bilinearly interpolated
from the default grid and stored inside the model, so that estimating needs neither
PyBullet nor the labeller.

Models are stored without pickle (numeric arrays and a JSON header in an ``.npz``), so
loading a model file can never run code. Prediction evaluates every tree in a compact
compiled form (:mod:`ers.estimate.forest`, outputs identical to scikit-learn's); the mean is the
estimate and the spread across trees its uncertainty. Output is clipped to [0, 1], values
under ``zero_below`` become 0, then infeasible base cells and the table footprint are set
to 0 (:mod:`ers.scene.masks`).
"""

from __future__ import annotations

import io
import json
import time
import zipfile
import zlib
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ers.errors import ErsError
from ers.estimate.features import BASE_FEATURES, FEATURE_SET_VERSION, compute_features
from ers.estimate.forest import CompactForest
from ers.exact import LabelResult
from ers.robot.hand import hand_clear_mask
from ers.robot.spheres import GoalSpheres
from ers.scene import Grid, Scene, Target
from ers.scene.directions import N_DIRECTIONS
from ers.scene.masks import zero_cells

FloatArray = npt.NDArray[np.float64]

#: Every feature the estimator knows; a model uses a subset (its ``feature_names``).
ALL_FEATURES = (*BASE_FEATURES, "free_ers", "open_ers", "goal_ers")
#: Features computed from the empty-scene map (and its goal spheres).
MAP_FEATURES = ("free_ers", "open_ers", "goal_ers")
DEFAULT_FEATURES = ALL_FEATURES
#: Estimates below this are reported as 0 (ERS units). The trees' average is rarely exactly
#: 0, and a cell estimated "a fraction of one direction" is most often unreachable: this
#: keeps Type 3 errors (act = 0, est > 0) rare. 0.07 is 0.98 of one direction's step
#: (1 / 14). Chosen on a split of the training set, never on the evaluation set
#: (report/tuning.md): on the labeller-4 split, 0.07 is the smallest of 0, 0.03, 0.05,
#: 0.07, 0.1, 0.15 with a held-out Type 3 rate under 1 % (0.91 %; 0.05 gave 1.52 %), for
#: 0.0004 more ARE.
DEFAULT_ZERO_BELOW = 0.07
#: Fewest training cells in a leaf. Chosen on a split of the training set, never on the
#: evaluation set (bench/tune_trees.py, report/tuning.md): on the labeller-4 training set,
#: of 1, 3, 5, 10, 20, 30, 50 and 80, 20 had the lowest held-out mean ARE, with 8.6 x fewer
#: nodes than 1 (fully grown trees, the default until 2026-12-16) and half those of 10 (the
#: labeller-3 choice, until 2026-12-17).
DEFAULT_MIN_SAMPLES_LEAF = 20
#: Version of the artifact layout written by ``ErsEstimator.to_bytes``. 3: the compact
#: forest's own arrays (loaded with numpy alone); 2: scikit-learn's private tree state,
#: refused on load, converted by ``ers models migrate`` (:func:`migrate_artifact`).
MODEL_FORMAT = 3
#: Formats :func:`migrate_artifact` converts.
MIGRATABLE_FORMATS = (2,)
#: Version of the estimator's feature pipeline, recorded in every model's manifest.
ESTIMATOR_FEATURE_VERSION = f"{FEATURE_SET_VERSION}+free_ers.1+open_ers.1+goal_ers.1"


class ModelError(ErsError):
    """A model cannot be trained, loaded or used."""


#: What parsing a malformed artifact can raise (turned into ModelError).
_MALFORMED = (KeyError, TypeError, ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error)


@dataclass(frozen=True)
class FreeMap:
    """Empty-scene ERS on a regular grid of cell centres (for the ``free_ers`` feature)."""

    xs: FloatArray  # (nx,) m
    ys: FloatArray  # (ny,) m
    ers: FloatArray  # (ny, nx)
    mask: npt.NDArray[np.int64]  # (ny, nx) 17-bit direction masks
    normaliser: int
    target: dict[str, float]
    base_z: float
    spheres: GoalSpheres | None = None

    def _nearest(self, points: FloatArray) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        fx = np.interp(points[:, 0], self.xs, np.arange(len(self.xs), dtype=np.float64))
        fy = np.interp(points[:, 1], self.ys, np.arange(len(self.ys), dtype=np.float64))
        return np.rint(fy).astype(np.int64), np.rint(fx).astype(np.int64)

    def _outside(self, points: FloatArray) -> npt.NDArray[np.bool_]:
        x, y = points[:, 0], points[:, 1]
        eps = 1e-9
        out: npt.NDArray[np.bool_] = (
            (x < self.xs[0] - eps)
            | (x > self.xs[-1] + eps)
            | (y < self.ys[0] - eps)
            | (y > self.ys[-1] + eps)
        )
        return out

    def goal_fraction(self, scene: Scene, points: FloatArray, clear_mask: int) -> FloatArray:
        """Directions with a stored goal whose arm clears the obstacles (and a clear hand),
        at the nearest default-grid cell, over the normaliser (the ``goal_ers`` feature)."""
        if self.spheres is None:
            raise ModelError("the goal_ers feature needs the goal spheres of the capability cache")
        iy, ix = self._nearest(points)
        wanted = np.zeros_like(self.mask)
        wanted[iy, ix] = self.mask[iy, ix] & clear_mask  # only the cells asked about
        m = self.spheres.open_mask(scene, wanted)[iy, ix]
        bits = (m[:, None] >> np.arange(N_DIRECTIONS)) & 1
        frac = bits.sum(axis=1) / max(self.normaliser, 1)
        return np.where(self._outside(points), 0.0, np.minimum(frac, 1.0))

    def open_fraction(self, points: FloatArray, clear_mask: int) -> FloatArray:
        """Directions that work at the nearest cell of the empty scene AND leave the hand
        clear of this scene's obstacles, over the normaliser (the ``open_ers`` feature)."""
        ix = np.clip(
            np.rint(np.interp(points[:, 0], self.xs, np.arange(len(self.xs)))), 0, len(self.xs) - 1
        )
        iy = np.clip(
            np.rint(np.interp(points[:, 1], self.ys, np.arange(len(self.ys)))), 0, len(self.ys) - 1
        )
        m = self.mask[iy.astype(np.int64), ix.astype(np.int64)] & clear_mask
        bits = (m[:, None] >> np.arange(N_DIRECTIONS)) & 1
        frac = bits.sum(axis=1) / max(self.normaliser, 1)
        outside = (
            (points[:, 0] < self.xs[0] - 1e-9)
            | (points[:, 0] > self.xs[-1] + 1e-9)
            | (points[:, 1] < self.ys[0] - 1e-9)
            | (points[:, 1] > self.ys[-1] + 1e-9)
        )
        return np.where(outside, 0.0, np.minimum(frac, 1.0))

    def at(self, points: FloatArray) -> FloatArray:
        """Bilinear interpolation at (N, 2) points; 0 outside the grid's cell centres."""
        x, y = points[:, 0], points[:, 1]
        fx = np.interp(x, self.xs, np.arange(len(self.xs), dtype=np.float64))
        fy = np.interp(y, self.ys, np.arange(len(self.ys), dtype=np.float64))
        x0 = np.clip(np.floor(fx).astype(np.int64), 0, max(len(self.xs) - 2, 0))
        y0 = np.clip(np.floor(fy).astype(np.int64), 0, max(len(self.ys) - 2, 0))
        x1 = np.minimum(x0 + 1, len(self.xs) - 1)
        y1 = np.minimum(y0 + 1, len(self.ys) - 1)
        tx, ty = fx - x0, fy - y0
        e = self.ers
        val = (
            e[y0, x0] * (1 - tx) * (1 - ty)
            + e[y0, x1] * tx * (1 - ty)
            + e[y1, x0] * (1 - tx) * ty
            + e[y1, x1] * tx * ty
        )
        outside = (x < self.xs[0]) | (x > self.xs[-1]) | (y < self.ys[0]) | (y > self.ys[-1])
        return np.where(outside, 0.0, val)

    @classmethod
    def from_label(cls, label: LabelResult, spheres: GoalSpheres | None = None) -> FreeMap:
        return cls(
            spheres=spheres,
            xs=np.asarray(label.x, dtype=np.float64),
            ys=np.asarray(label.y, dtype=np.float64),
            ers=np.asarray(label.ers, dtype=np.float64),
            mask=np.asarray(label.mask, dtype=np.int64),
            normaliser=int(label.normaliser),
            target=label.scene.target.model_dump(),
            base_z=label.scene.base_z,
        )


@dataclass
class Estimate:
    """An estimated ERS grid: ny rows of nx values, like a label."""

    x: list[float]
    y: list[float]
    ers: FloatArray  # (ny, nx)
    std: FloatArray  # (ny, nx)
    #: the trees' mean before ``zero_below`` (masked cells 0): what verification ranks
    #: when no cell is estimated reachable
    raw: FloatArray | None = None
    timings_ms: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


class ErsEstimator:
    """Bagging of CART regression trees over per-cell features.

    Parameters follow scikit-learn's conventions: ``__init__`` only stores them, fitted
    state ends in ``_``.
    """

    def __init__(
        self,
        *,
        n_estimators: int = 200,
        feature_names: Sequence[str] = DEFAULT_FEATURES,
        min_samples_leaf: int = DEFAULT_MIN_SAMPLES_LEAF,
        random_state: int = 0,
        n_jobs: int | None = None,
        zero_below: float = DEFAULT_ZERO_BELOW,
    ) -> None:
        unknown = [f for f in feature_names if f not in ALL_FEATURES]
        if unknown or not feature_names:
            raise ModelError(f"unknown features {unknown}; choose from {list(ALL_FEATURES)}")
        self.n_estimators = n_estimators
        self.feature_names = tuple(feature_names)
        self.min_samples_leaf = min_samples_leaf
        self.random_state = random_state
        self.n_jobs = n_jobs
        if not 0.0 <= zero_below < 0.5:
            raise ModelError(f"zero_below must be within [0, 0.5), got {zero_below}")
        self.zero_below = zero_below

    # ------------------------------------------------------------------ features
    def _features(self, scene: Scene, points: FloatArray, free: FreeMap | None) -> FloatArray:
        base = compute_features(scene, points)
        cols = []
        clear = hand_clear_mask(scene) if {"open_ers", "goal_ers"} & set(self.feature_names) else 0
        for name in self.feature_names:
            if name in MAP_FEATURES and free is None:
                raise ModelError(f"the {name} feature needs the empty-scene map")
            if name == "free_ers":
                assert free is not None
                cols.append(free.at(points))
            elif name == "open_ers":
                assert free is not None
                cols.append(free.open_fraction(points, clear))
            elif name == "goal_ers":
                assert free is not None
                cols.append(free.goal_fraction(scene, points, clear))
            else:
                cols.append(base[:, BASE_FEATURES.index(name)])
        return np.stack(cols, axis=1)

    # ------------------------------------------------------------------ fit
    def fit(self, labels: Sequence[LabelResult], free_map: FreeMap | None) -> ErsEstimator:
        """Train on exactly labelled scenes (every cell of every grid is one example).

        Cells that are 0 by the masks (infeasible base, table) are left out: the masks,
        not the trees, decide them at prediction time.
        """
        from sklearn.ensemble import BaggingRegressor
        from sklearn.tree import DecisionTreeRegressor

        if not labels:
            raise ModelError("no training scenes")
        t0 = time.perf_counter()
        xs, ys = [], []
        for lab in labels:
            pts = lab.scene.grid.points().reshape(-1, 2)
            keep = ~zero_cells(lab.scene, pts)
            xs.append(self._features(lab.scene, pts[keep], free_map))
            ys.append(np.asarray(lab.ers, dtype=np.float64).reshape(-1)[keep])
        x = np.concatenate(xs).astype(np.float32)
        y = np.concatenate(ys)
        model = BaggingRegressor(
            estimator=DecisionTreeRegressor(min_samples_leaf=self.min_samples_leaf),
            n_estimators=self.n_estimators,
            random_state=self.random_state,
            n_jobs=self.n_jobs,
        )
        model.fit(x, y)
        self.model_ = model
        self.free_map_ = free_map
        self.n_training_examples_ = int(len(y))
        self.training_target_ = labels[0].scene.target.model_dump()
        self.training_base_z_ = float(labels[0].scene.base_z)
        self.fit_seconds_ = time.perf_counter() - t0
        self._prepare()
        return self

    def _prepare(self) -> None:
        """Convert the fitted scikit-learn trees into the compact forest prediction uses."""
        model = self.model_
        self._set_forest(
            CompactForest.from_sklearn(
                [est.tree_ for est in model.estimators_],
                [np.asarray(f, dtype=np.int64) for f in model.estimators_features_],
            )
        )

    def _set_forest(self, forest: CompactForest) -> None:
        self._forest = forest
        # compile (or load from numba's cache) the traversal now, not in the first request
        self._forest.predict_all(np.zeros((1, len(self.feature_names)), dtype=np.float32))
        free = getattr(self, "free_map_", None)
        if free is not None and free.spheres is not None and "goal_ers" in self.feature_names:
            free.spheres.warm_up()

    def _check_fitted(self) -> None:
        if not hasattr(self, "_forest"):
            raise ModelError("the estimator is not trained")

    # ------------------------------------------------------------------ predict
    def predict_points(self, scene: Scene, points: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Raw (unmasked, clipped) mean and spread across trees at (N, 2) points."""
        mean, std = self._predict_raw(scene, points)
        mean[mean < self.zero_below] = 0.0
        return mean, std

    def _predict_raw(
        self, scene: Scene, points: FloatArray, helper: Executor | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Clipped mean (before ``zero_below``) and spread across trees at (N, 2) points."""
        self._check_fitted()
        x = np.ascontiguousarray(self._features(scene, points, self.free_map_), dtype=np.float32)
        per_tree = self._forest.predict_all(x, helper)
        mean = np.clip(per_tree.mean(axis=0), 0.0, 1.0)
        std = per_tree.std(axis=0)
        return mean, std

    def estimate(
        self, scene: Scene, grid: Grid | None = None, helper: Executor | None = None
    ) -> Estimate:
        """The estimated ERS grid of ``scene`` (on ``grid``, default the scene's own).

        ``helper``: an executor that walks half of the trees on its thread meanwhile
        (:meth:`CompactForest.predict_all`), for a caller that knows a core is idle."""
        self._check_fitted()
        t0 = time.perf_counter()
        grid = grid or scene.grid
        pts = grid.points()
        flat = pts.reshape(-1, 2)
        t1 = time.perf_counter()
        # Cells that are 0 whatever the trees say: the base cannot stand there, or the arm
        # reaches nothing from there even without obstacles (DESIGN eq. 1: obstacles only
        # lower ERS). Only the others are featurised and predicted.
        active = ~zero_cells(scene, flat)
        if self.free_map_ is not None:
            active &= self.free_map_.at(flat) > 0.0
        raw = np.zeros(len(flat))
        std = np.zeros(len(flat))
        t2 = time.perf_counter()
        if active.any():
            raw[active], std[active] = self._predict_raw(scene, flat[active], helper)
        mean = np.where(raw < self.zero_below, 0.0, raw)
        t3 = time.perf_counter()
        warnings = []
        if (
            scene.target.model_dump() != self.training_target_
            or scene.base_z != self.training_base_z_
        ):
            warnings.append(
                "the model was trained for target "
                f"{self.training_target_} and base_z {self.training_base_z_} m; this scene "
                "differs, so the estimate is an extrapolation"
            )
        if len(scene.obstacles) > 9:
            warnings.append("the model was trained on scenes with 1 to 9 obstacles")
        return Estimate(
            x=[float(v) for v in grid.xs()],
            y=[float(v) for v in grid.ys()],
            ers=mean.reshape(grid.ny, grid.nx),
            std=std.reshape(grid.ny, grid.nx),
            raw=raw.reshape(grid.ny, grid.nx),
            timings_ms={
                "grid": 1e3 * (t1 - t0),
                "masks": 1e3 * (t2 - t1),
                "features_and_trees": 1e3 * (t3 - t2),
            },
            warnings=warnings,
        )

    # ------------------------------------------------------------------ persistence
    def to_bytes(self) -> bytes:
        """The model as a compressed ``.npz`` of plain numeric arrays and a JSON header.

        Format 3: the compact forest's arrays (``forest_feature``, ``forest_threshold``,
        ``forest_left``, ``forest_right``, ``forest_value``, ``forest_roots``), the
        empty-scene map and its goal spheres, and a header with the parameters and the
        feature-set version. No pickle and no scikit-learn state: loading never executes
        code and needs numpy alone. The store's digest check comes on top of that.
        """
        self._check_fitted()
        header: dict[str, Any] = {
            "format": MODEL_FORMAT,
            "feature_set_version": ESTIMATOR_FEATURE_VERSION,
            "params": {
                "n_estimators": self.n_estimators,
                "feature_names": list(self.feature_names),
                "min_samples_leaf": self.min_samples_leaf,
                "random_state": self.random_state,
                "zero_below": self.zero_below,
            },
            "n_trees": self._forest.n_trees,
            "n_features": len(self.feature_names),
            "n_training_examples": self.n_training_examples_,
            "training_target": self.training_target_,
            "training_base_z": self.training_base_z_,
            "fit_seconds": self.fit_seconds_,
            "free_map": None,
        }
        arrays: dict[str, Any] = {f"forest_{k}": v for k, v in self._forest.arrays().items()}
        arrays.update(_free_map_arrays(self.free_map_, header))
        return _savez(header, arrays)

    @classmethod
    def from_verified_bytes(cls, data: bytes) -> ErsEstimator:
        """Rebuild from :meth:`to_bytes` output (numeric arrays only, never unpickled).

        A format-2 artifact (scikit-learn's tree state) is refused with a message naming
        ``ers models migrate``; anything malformed raises ModelError.
        """
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as z:
                header = json.loads(bytes(z["header"]).decode())
                if not isinstance(header, dict):
                    raise ModelError("model artifact header is not a JSON object")
                fmt = header.get("format")
                if fmt in MIGRATABLE_FORMATS:
                    raise ModelError(
                        f"model artifact format {fmt} (scikit-learn tree state) is no longer "
                        "loaded; convert the store once with `ers models migrate`"
                    )
                if fmt != MODEL_FORMAT:
                    raise ModelError(f"unknown model format {fmt!r}")
                fsv = header.get("feature_set_version")
                if fsv != ESTIMATOR_FEATURE_VERSION:
                    raise ModelError(
                        f"the model was trained with feature set {fsv!r}; this code computes "
                        f"{ESTIMATOR_FEATURE_VERSION!r}: retrain it"
                    )
                est = cls(**header["params"])
                n_features = int(header["n_features"])
                if n_features != len(est.feature_names):
                    raise ModelError("model header: n_features does not match feature_names")
                forest = CompactForest.from_arrays(
                    {k[len("forest_") :]: z[k] for k in z.files if k.startswith("forest_")},
                    n_features,
                )
                if forest.n_trees != int(header["n_trees"]):
                    raise ModelError("model header: n_trees does not match the forest")
                free = _free_map_from(header, z)
        except ModelError:
            raise
        except _MALFORMED as exc:
            raise ModelError(f"model artifact is not an ERS estimator: {exc}") from exc
        est.free_map_ = free
        est.n_training_examples_ = int(header["n_training_examples"])
        est.training_target_ = dict(header["training_target"])
        est.training_base_z_ = float(header["training_base_z"])
        est.fit_seconds_ = float(header["fit_seconds"])
        est._set_forest(forest)
        return est


def _savez(header: dict[str, Any], arrays: dict[str, Any]) -> bytes:
    arrays = {**arrays, "header": np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)}
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def _free_map_arrays(free: FreeMap | None, header: dict[str, Any]) -> dict[str, Any]:
    """The empty-scene map's arrays; its scalars go into ``header["free_map"]``."""
    if free is None:
        header["free_map"] = None
        return {}
    header["free_map"] = {
        "normaliser": free.normaliser,
        "target": free.target,
        "base_z": free.base_z,
        "spheres_grid": None if free.spheres is None else free.spheres.grid,
    }
    arrays: dict[str, Any] = {
        "free_xs": free.xs,
        "free_ys": free.ys,
        "free_ers": free.ers,
        "free_mask": free.mask,
    }
    if free.spheres is not None:
        arrays.update(
            sph_centres=free.spheres.centres,
            sph_radii=free.spheres.radii,
            sph_bound_centres=free.spheres.bound_centres,
            sph_bound_radii=free.spheres.bound_radii,
        )
    return arrays


def _free_map_from(header: dict[str, Any], z: Any) -> FreeMap | None:
    fm = header["free_map"]
    if fm is None:
        return None
    spheres = None
    if fm["spheres_grid"] is not None:
        spheres = GoalSpheres(
            centres=z["sph_centres"],
            radii=z["sph_radii"],
            grid=fm["spheres_grid"],
            bound_centres=z["sph_bound_centres"],
            bound_radii=z["sph_bound_radii"],
        )
    return FreeMap(
        xs=z["free_xs"],
        ys=z["free_ys"],
        ers=z["free_ers"],
        mask=z["free_mask"],
        normaliser=int(fm["normaliser"]),
        target=dict(fm["target"]),
        base_z=float(fm["base_z"]),
        spheres=spheres,
    )


def artifact_format(data: bytes) -> int | None:
    """The ``format`` of a model artifact's header, or None when it has none."""
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            header = json.loads(bytes(z["header"]).decode())
        fmt = header.get("format") if isinstance(header, dict) else None
        return fmt if isinstance(fmt, int) else None
    except _MALFORMED:
        return None


def migrate_artifact(data: bytes, feature_set_version: str) -> bytes:
    """Convert a format-2 artifact (scikit-learn tree records) to the current format.

    ``feature_set_version`` is the one recorded when the model was trained (its
    manifest's field); a model of another feature set than this code's is refused, since
    it would be loaded and then computed wrongly. Reads the records' fields with numpy
    alone; the converted forest gives the same outputs as the old one (the conversion
    training uses). The result is checked by loading it. Raises ModelError otherwise.
    """
    if feature_set_version != ESTIMATOR_FEATURE_VERSION:
        raise ModelError(
            f"the model was trained with feature set {feature_set_version!r}; this code "
            f"computes {ESTIMATOR_FEATURE_VERSION!r}: retrain instead of migrating"
        )
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            header = json.loads(bytes(z["header"]).decode())
            if not isinstance(header, dict) or header.get("format") not in MIGRATABLE_FORMATS:
                fmt = header.get("format") if isinstance(header, dict) else None
                raise ModelError(f"model artifact format {fmt!r} is not one to migrate")
            n_trees = int(header["n_trees"])
            records, cols = [], []
            for i in range(n_trees):
                nodes = z[f"tree{i}_nodes"]
                names = nodes.dtype.names or ()
                if not {"left_child", "right_child", "feature", "threshold"} <= set(names):
                    raise ModelError(f"tree {i} has no node records")
                records.append((nodes, z[f"tree{i}_values"]))
                cols.append(np.asarray(z[f"tree{i}_cols"], dtype=np.int64))
            forest = CompactForest.from_node_records(records, cols)
            rest = {
                k: z[k]
                for k in z.files
                if k != "header" and not (k.startswith("tree") and "_" in k)
            }
    except ModelError:
        raise
    except _MALFORMED as exc:
        raise ModelError(f"model artifact is not an ERS estimator: {exc}") from exc
    new_header = {k: v for k, v in header.items() if k != "max_depth"}
    new_header["format"] = MODEL_FORMAT
    new_header["feature_set_version"] = feature_set_version
    arrays = {f"forest_{k}": v for k, v in forest.arrays().items()}
    arrays.update(rest)
    out = _savez(new_header, arrays)
    ErsEstimator.from_verified_bytes(out)  # refuse to hand back anything unloadable
    return out


def default_target() -> Target:
    return Target()
