"""The estimator's artifact format: what ``ErsEstimator.to_bytes`` writes and
``from_verified_bytes`` reads, and the conversion of older formats.

An artifact is a compressed ``.npz`` of plain numeric arrays and a JSON header, loaded
with ``allow_pickle=False``, so that loading a model file can never run code. Format 3
holds the compact forest's own arrays (numpy alone loads them); format 2 held
scikit-learn's private tree state and is converted by ``ers models migrate``
(:func:`convert_format2`).
"""

from __future__ import annotations

import io
import json
import zipfile
import zlib
from collections.abc import Callable
from typing import Any, Protocol, TypeVar

import numpy as np

from ers.errors import ModelError
from ers.estimate.forest import CompactForest
from ers.estimate.freemap import ESTIMATOR_FEATURE_VERSION, FreeMap, feature_set_compatible
from ers.robot.spheres import GoalSpheres

#: Version of the artifact layout written by ``ErsEstimator.to_bytes``. 3: the compact
#: forest's own arrays (loaded with numpy alone); 2: scikit-learn's private tree state,
#: refused on load, converted by ``ers models migrate`` (:func:`convert_format2`).
MODEL_FORMAT = 3
#: Formats :func:`convert_format2` converts.
MIGRATABLE_FORMATS = (2,)

#: What parsing a malformed artifact can raise (turned into ModelError).
_MALFORMED = (KeyError, TypeError, ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error)


class HasFeatureNames(Protocol):
    feature_names: tuple[str, ...]


ModelT = TypeVar("ModelT", bound=HasFeatureNames)


def write_artifact(header: dict[str, Any], forest: CompactForest, free: FreeMap | None) -> bytes:
    """The artifact of a model: ``header`` (its ``free_map`` entry filled in here), the
    forest's arrays and the empty-scene map's."""
    arrays: dict[str, Any] = {f"forest_{k}": v for k, v in forest.arrays().items()}
    arrays.update(_free_map_arrays(free, header))
    return write_npz(header, arrays)


def read_artifact(
    data: bytes, make: Callable[..., ModelT]
) -> tuple[dict[str, Any], ModelT, CompactForest, FreeMap | None]:
    """Header, model (``make(**params)``), forest and empty-scene map of an artifact.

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
            if not feature_set_compatible(fsv):
                raise ModelError(
                    f"the model was trained with feature set {fsv!r}; this code computes "
                    f"{ESTIMATOR_FEATURE_VERSION!r}: retrain it"
                )
            model = make(**header["params"])
            n_features = int(header["n_features"])
            if n_features != len(model.feature_names):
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
    return header, model, forest, free


def write_npz(header: dict[str, Any], arrays: dict[str, Any]) -> bytes:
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


def convert_format2(data: bytes, feature_set_version: str) -> bytes:
    """Convert a format-2 artifact (scikit-learn tree records) to the current format.

    ``feature_set_version`` is the one recorded when the model was trained (its
    manifest's field); a model of another feature set than this code's is refused, since
    it would be loaded and then computed wrongly. Reads the records' fields with numpy
    alone; the converted forest gives the same outputs as the old one (the conversion
    training uses). Raises ModelError otherwise; :func:`ers.estimate.estimator.migrate_artifact`
    also checks the result by loading it.
    """
    if not feature_set_compatible(feature_set_version):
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
    return write_npz(new_header, arrays)
