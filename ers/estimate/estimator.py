"""The learned ERS estimator (DESIGN section 4): bagging of 200 CART regression trees.

Inputs per cell are the paper's plan-view features (:mod:`ers.estimate.features`) plus,
where the ablation shows it helps, the empty-scene map's (:mod:`ers.estimate.freemap`):
``free_ers``, the ERS of the same base position with no obstacle, bilinearly interpolated
from the default grid and stored inside the model, so that estimating needs neither
PyBullet nor the labeller.

Prediction evaluates every tree in a compact compiled form (:mod:`ers.estimate.forest`,
outputs identical to scikit-learn's); the mean is the estimate and the spread across
trees its uncertainty. Output is clipped to [0, 1], values under ``zero_below`` become 0,
then infeasible base cells and the table footprint are set to 0 (:mod:`ers.scene.masks`).
A model is stored as an artifact without pickle (:mod:`ers.estimate.artifact`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ers.errors import ModelError
from ers.estimate.artifact import (
    MIGRATABLE_FORMATS,
    MODEL_FORMAT,
    artifact_format,
    convert_format2,
    read_artifact,
    write_artifact,
)
from ers.estimate.context import CONTEXT_FEATURES, context_features
from ers.estimate.features import BASE_FEATURES, compute_features
from ers.estimate.forest import CompactForest
from ers.estimate.freemap import ESTIMATOR_FEATURE_VERSION, FreeMap
from ers.exact import LabelResult
from ers.robot.hand import hand_clear_mask
from ers.scene import Grid, Scene, Target
from ers.scene.masks import zero_cells

FloatArray = npt.NDArray[np.float64]

#: Every feature the estimator knows; a model uses a subset (its ``feature_names``).
ALL_FEATURES = (*BASE_FEATURES, "free_ers", "open_ers", "goal_ers", *CONTEXT_FEATURES)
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
#: evaluation set (bench.ablation.tune_trees, report/tuning.md): on the labeller-4 training set,
#: of 1, 3, 5, 10, 20, 30, 50 and 80, 20 had the lowest held-out mean ARE, with 8.6 x fewer
#: nodes than 1 (fully grown trees, the default until 2026-12-16) and half those of 10 (the
#: labeller-3 choice, until 2026-12-17).
DEFAULT_MIN_SAMPLES_LEAF = 20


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
    #: the heading (rad) whose estimate each cell's is, (ny, nx), NaN where none: for a
    #: model that sees the heading (``heading_rel``) on a scene with a wheelchair
    heading: FloatArray | None = None
    timings_ms: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def label_headings(label: LabelResult) -> FloatArray | None:
    """The chair's heading (rad) whose directions each cell's label counts, flat (n,):
    for a list of headings the best one per cell (``headed["best_heading"]``), for a
    policy its heading; None without a chair."""
    chair = label.scene.wheelchair
    if chair is None:
        return None
    pts = label.scene.grid.points().reshape(-1, 2)
    heads = chair.policy_headings(pts)  # (H, n)
    best = label.headed.get("best_heading")
    if best is None or heads.shape[0] == 1:
        return np.asarray(heads[0], dtype=np.float64)
    pick = np.asarray(best, dtype=np.int64).reshape(-1)
    return np.asarray(heads[pick, np.arange(len(pick))], dtype=np.float64)


def training_ranges(labels: Sequence[LabelResult]) -> dict[str, tuple[float, float]]:
    """The range over training labels of the mount height and the object's size (m), of
    whether a chair and a slab table appeared (0 or 1) and of the chair's heading
    relative to the target (rad; 0 to 0 without chairs)."""
    scenes = [lab.scene for lab in labels]
    rel: list[float] = [0.0]
    for lab in labels:
        heads = label_headings(lab)
        if heads is not None:
            pts = lab.scene.grid.points().reshape(-1, 2)
            col = context_features(lab.scene, pts, heads)[:, CONTEXT_FEATURES.index("heading_rel")]
            rel += [float(col.min()), float(col.max())]
    vals = {
        "base_z": [s.base_z for s in scenes],
        "target radius": [s.target.radius for s in scenes],
        "target height": [s.target.height for s in scenes],
        "chair": [float(s.wheelchair is not None) for s in scenes],
        "slab": [float(not s.endless_support()) for s in scenes],
        "heading_rel": rel,
    }
    return {k: (float(min(v)), float(max(v))) for k, v in vals.items()}


def _point_ranges(target: dict[str, Any], base_z: float) -> dict[str, tuple[float, float]]:
    """The ranges of a model from before they were recorded: its one target and height."""
    r, h = float(target["radius"]), float(target["height"])
    return {
        "base_z": (base_z, base_z),
        "target radius": (r, r),
        "target height": (h, h),
        "chair": (0.0, 0.0),
        "slab": (0.0, 0.0),
        "heading_rel": (0.0, 0.0),
    }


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
    def _range_warnings(self, scene: Scene) -> list[str]:
        """A warning naming the trained range of each context quantity the scene is
        outside of (m)."""
        now = {
            "base_z": scene.base_z,
            "target radius": scene.target.radius,
            "target height": scene.target.height,
        }
        out = []
        ranges = self.training_ranges_
        for name, value in now.items():
            lo, hi = ranges[name]
            if not lo - 1e-9 <= value <= hi + 1e-9:
                out.append(
                    f"{name} {value:g} m is outside the range the model was trained on "
                    f"({lo:g} to {hi:g} m), so the estimate is an extrapolation"
                )
        if scene.wheelchair is not None and ranges.get("chair", (0.0, 0.0))[1] < 1.0:
            out.append(
                "this model has not learned the wheelchair (it was trained without one): it "
                "does not know the chair's body, the occupant or the heading, so the "
                "estimate is an extrapolation"
            )
        if not scene.endless_support() and ranges.get("slab", (0.0, 0.0))[1] < 1.0:
            out.append(
                "this model has not learned a table with an edge: it was trained with the "
                "endless support plane z = 0, so the estimate is an extrapolation"
            )
        if scene.wheelchair is not None and isinstance(scene.wheelchair.heading, list):
            lo, hi = ranges.get("heading_rel", (0.0, 0.0))
            out.append(
                "with a list of headings the map is the best estimate over them; the model "
                f"was trained on headings {lo:+.2f} to {hi:+.2f} rad from the direction of "
                "the target, so headings outside that range are an extrapolation"
            )
        return out

    def _free_map_bounds(self, scene: Scene) -> bool:
        """Whether the empty-scene map bounds this scene's estimate (cells it reaches
        nothing from are 0): always for a model that does not see the context; for one
        that does, only in the map's own setting (the endless plane, no chair, the
        default target, base_z 0), since a lower mount or a taller object reaches other
        cells."""
        if not self.sees_context():
            return True
        return (
            scene.endless_support()
            and scene.wheelchair is None
            and scene.target == Target()
            and scene.base_z == 0.0
        )

    def sees_context(self) -> bool:
        """Whether the model's features include any context feature (the mount height,
        the object, the table's edge, the chair)."""
        return bool(set(CONTEXT_FEATURES) & set(self.feature_names))

    def sees_heading(self) -> bool:
        """Whether the model's features include the chair's heading."""
        return "heading_rel" in self.feature_names

    def _features(
        self,
        scene: Scene,
        points: FloatArray,
        free: FreeMap | None,
        headings: FloatArray | None = None,
    ) -> FloatArray:
        base = compute_features(scene, points)
        context = (
            context_features(scene, points, headings)
            if set(CONTEXT_FEATURES) & set(self.feature_names)
            else None
        )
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
            elif name in CONTEXT_FEATURES:
                assert context is not None
                cols.append(context[:, CONTEXT_FEATURES.index(name)])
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
            heads = label_headings(lab)
            xs.append(
                self._features(
                    lab.scene, pts[keep], free_map, None if heads is None else heads[keep]
                )
            )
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
        self.training_ranges_ = training_ranges(labels)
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
        self,
        scene: Scene,
        points: FloatArray,
        helper: Executor | None = None,
        headings: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """Clipped mean (before ``zero_below``) and spread across trees at (N, 2) points
        (with the chair's ``headings (N,)``, rad, for a model that sees them)."""
        self._check_fitted()
        x = np.ascontiguousarray(
            self._features(scene, points, self.free_map_, headings), dtype=np.float32
        )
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
        if self.free_map_ is not None and self._free_map_bounds(scene):
            active &= self.free_map_.at(flat) > 0.0
        raw = np.zeros(len(flat))
        std = np.zeros(len(flat))
        heading: FloatArray | None = None
        t2 = time.perf_counter()
        if scene.wheelchair is not None and self.sees_heading():
            heading = self._predict_headings(scene, flat, active, raw, std, helper)
        elif active.any():
            raw[active], std[active] = self._predict_raw(scene, flat[active], helper)
        mean = np.where(raw < self.zero_below, 0.0, raw)
        t3 = time.perf_counter()
        warnings = []
        if self.sees_context():
            warnings.extend(self._range_warnings(scene))
        elif (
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
        if scene.wheelchair is not None and not self.sees_context():
            warnings.append(
                "this model has not learned the wheelchair: the estimate is 0 where the "
                "chair's footprint fits at none of its headings, but elsewhere it does not "
                "see the chair's body, the occupant or the heading"
            )
        if not scene.endless_support() and not self.sees_context():
            warnings.append(
                "this model has not learned a table with an edge: it was trained with the "
                "endless support plane z = 0"
            )
        return Estimate(
            x=[float(v) for v in grid.xs()],
            y=[float(v) for v in grid.ys()],
            ers=mean.reshape(grid.ny, grid.nx),
            std=std.reshape(grid.ny, grid.nx),
            raw=raw.reshape(grid.ny, grid.nx),
            heading=None if heading is None else heading.reshape(grid.ny, grid.nx),
            timings_ms={
                "grid": 1e3 * (t1 - t0),
                "masks": 1e3 * (t2 - t1),
                "features_and_trees": 1e3 * (t3 - t2),
            },
            warnings=warnings,
        )

    def _predict_headings(
        self,
        scene: Scene,
        flat: FloatArray,
        active: npt.NDArray[np.bool_],
        raw: FloatArray,
        std: FloatArray,
        helper: Executor | None,
    ) -> FloatArray:
        """Fill ``raw`` and ``std`` of the ``active`` cells with the best estimate over
        the chair's headings at which its footprint fits (one batch of every (heading,
        cell) row); returns the heading (rad) of each cell's best, NaN where none fits."""
        from ers.scene.masks import chair_blocked

        chair = scene.wheelchair
        assert chair is not None
        heads = chair.policy_headings(flat)  # (H, n)
        fits = ~chair_blocked(scene, flat) & active[None, :]  # (H, n)
        best = np.full(len(flat), np.nan)
        hi, ci = np.nonzero(fits)
        if len(ci) == 0:
            return best
        mean_r, std_r = self._predict_raw(scene, flat[ci], helper, heads[hi, ci])
        top = np.full(heads.shape, -1.0)
        top[hi, ci] = mean_r
        spread = np.zeros(heads.shape)
        spread[hi, ci] = std_r
        pick = np.argmax(top, axis=0)  # the first heading on ties
        cols = np.arange(len(flat))
        any_fit = fits.any(axis=0)
        raw[any_fit] = top[pick, cols][any_fit]
        std[any_fit] = spread[pick, cols][any_fit]
        best[any_fit] = heads[pick, cols][any_fit]
        return best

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
            "training_ranges": self.training_ranges_,
            "fit_seconds": self.fit_seconds_,
            "free_map": None,
        }
        return write_artifact(header, self._forest, self.free_map_)

    @classmethod
    def from_verified_bytes(cls, data: bytes) -> ErsEstimator:
        """Rebuild from :meth:`to_bytes` output (numeric arrays only, never unpickled).

        A format-2 artifact (scikit-learn's tree state) is refused with a message naming
        ``ers models migrate``; anything malformed raises ModelError.
        """
        header, est, forest, free = read_artifact(data, cls)
        est.free_map_ = free
        est.n_training_examples_ = int(header["n_training_examples"])
        est.training_target_ = dict(header["training_target"])
        est.training_base_z_ = float(header["training_base_z"])
        ranges = header.get("training_ranges")
        est.training_ranges_ = (
            {k: (float(v[0]), float(v[1])) for k, v in ranges.items()}
            if isinstance(ranges, dict)
            else _point_ranges(est.training_target_, est.training_base_z_)
        )
        est.fit_seconds_ = float(header["fit_seconds"])
        est._set_forest(forest)
        return est


def migrate_artifact(data: bytes, feature_set_version: str) -> bytes:
    """Convert a format-2 artifact to the current format
    (:func:`ers.estimate.artifact.convert_format2`), checked by loading it: anything
    unloadable is refused with ModelError."""
    out = convert_format2(data, feature_set_version)
    ErsEstimator.from_verified_bytes(out)  # refuse to hand back anything unloadable
    return out


def default_target() -> Target:
    return Target()


__all__ = [
    "ALL_FEATURES",
    "DEFAULT_FEATURES",
    "DEFAULT_MIN_SAMPLES_LEAF",
    "DEFAULT_ZERO_BELOW",
    "ESTIMATOR_FEATURE_VERSION",
    "MAP_FEATURES",
    "MIGRATABLE_FORMATS",
    "MODEL_FORMAT",
    "ErsEstimator",
    "Estimate",
    "FreeMap",
    "ModelError",
    "artifact_format",
    "default_target",
    "migrate_artifact",
]
