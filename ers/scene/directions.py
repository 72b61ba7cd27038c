"""The 17 approach directions of DESIGN section 2.

The 26 unit directions of the 3 x 3 x 3 lattice minus its centre; a direction points from
the hand towards the target. The nine with a positive z component (hand below the target)
are blocked by the table, which leaves 17. Bit ``k`` of a label's direction mask is
``APPROACH_DIRECTIONS[k]``; the order below is part of the label format and must not
change.
"""

from __future__ import annotations

import itertools

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def _lattice_directions() -> FloatArray:
    dirs = [
        (dx, dy, dz)
        for dz, dy, dx in itertools.product((-1, 0), (-1, 0, 1), (-1, 0, 1))
        if (dx, dy, dz) != (0, 0, 0)
    ]
    arr = np.asarray(dirs, dtype=np.float64)
    out: FloatArray = arr / np.linalg.norm(arr, axis=1, keepdims=True)
    return out


#: (17, 3) unit vectors, hand -> target. First the 9 with d_z < 0 (from above), then the 8
#: horizontal ones.
APPROACH_DIRECTIONS: FloatArray = _lattice_directions()
APPROACH_DIRECTIONS.setflags(write=False)
N_DIRECTIONS = int(APPROACH_DIRECTIONS.shape[0])
FULL_MASK = (1 << N_DIRECTIONS) - 1


def direction_label(k: int) -> str:
    """Human-readable name of direction ``k``, e.g. ``"-x-z"`` or ``"+y"``."""
    d = np.sign(APPROACH_DIRECTIONS[k]).astype(int)
    parts = [f"{'+' if v > 0 else '-'}{axis}" for v, axis in zip(d, "xyz", strict=True) if v]
    return "".join(parts)


def mask_to_directions(mask: int) -> list[int]:
    """Indices of the directions set in a 17-bit mask."""
    return [k for k in range(N_DIRECTIONS) if mask >> k & 1]
