"""The empty-scene map and the features read from it: ``free_ers``, ``open_ers`` and
``goal_ers`` (the plan-view features of the obstacles are :mod:`ers.estimate.features`).

The map is the exact label of the scene without obstacles on the default grid (what
inverse-reachability tools give), with the goal spheres of the capability cache; a
trained model stores it, so that estimating needs neither PyBullet nor the labeller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ers.errors import ModelError
from ers.estimate.context import CONTEXT_VERSION
from ers.estimate.features import FEATURE_SET_VERSION
from ers.exact import LabelResult
from ers.robot.spheres import GoalSpheres
from ers.scene import Scene
from ers.scene.directions import N_DIRECTIONS

FloatArray = npt.NDArray[np.float64]

#: Version of the estimator's feature pipeline (the plan-view features, the map's and the
#: context's), recorded in every model's manifest: "+"-joined parts, one per group.
ESTIMATOR_FEATURE_VERSION = (
    f"{FEATURE_SET_VERSION}+free_ers.1+open_ers.1+goal_ers.1+context.{CONTEXT_VERSION}"
)


def feature_set_compatible(recorded: object) -> bool:
    """Whether a model trained with the feature-set version ``recorded`` computes its
    features as this code does: each of its parts is one of ours (a model from before a
    group of features was added, which uses none of them, still loads)."""
    if not isinstance(recorded, str) or not recorded:
        return False
    ours = set(ESTIMATOR_FEATURE_VERSION.split("+"))
    return set(recorded.split("+")) <= ours and recorded.split("+")[0] == FEATURE_SET_VERSION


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
