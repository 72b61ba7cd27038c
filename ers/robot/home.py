"""The arm at Home against a wheelchair profile (docs/wheelchair.md, section 7, rule 6).

Every label and every path starts at JACO Home turned with the chair (Home is Home in the
chair's frame, :func:`ers.exact.capability.start_configuration`). A profile whose body or
occupant (grown by its margin) the arm at Home touches would make every cell 0 without
saying why, so such a profile is refused, naming the box.

The arm is covered by spheres: links 2 to 5 by those of :func:`ers.robot.spheres.link_spheres`
(which enclose the URDF collision cylinders, up to about 1 cm more), the hand by spheres of
radius ``HAND_RADIUS_M`` along its axis over the hand body's 121 mm (JACO2_FACTS, hand
body mesh: x +-0.046, y -0.051..0.054), 5 of them, 30 mm apart. The fingers are not
covered (PyBullet checks them in every label). Only a box that the cover enters is
refused: the default profile's tightest pair, the occupant's hands on the thighs against
the upper arm, keeps 0.015 m by the exact primitives and stays clear of the cover too.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import numpy.typing as npt

from ers.errors import SceneError
from ers.robot import arm
from ers.robot.spheres import link_spheres
from ers.scene import Scene
from ers.scene.wheelchair import Wheelchair

FloatArray = npt.NDArray[np.float64]

#: m, radius of the spheres covering the hand body: its cross-section's corner radius,
#: hypot(0.046, 0.054) = 0.071, so that the spheres enclose the body's corners.
HAND_RADIUS_M = 0.071
#: m, the hand body's length along -z of link_6 (JACO2_FACTS, hand body mesh).
HAND_LENGTH_M = 0.121


@lru_cache(maxsize=1)
def home_spheres() -> tuple[FloatArray, FloatArray]:
    """Centres (S, 3) in the arm's base frame and radii (S,) of the cover at Home."""
    frames = arm.joint_frames(np.asarray(arm.HOME, dtype=np.float64))  # (7, 4, 4)
    idx, local, radii = link_spheres()
    centres = np.einsum("sij,sj->si", frames[idx, :3, :3], local) + frames[idx, :3, 3]
    hand = frames[5]
    along = np.linspace(0.0, -HAND_LENGTH_M, 5)
    hand_c = hand[:3, 3][None, :] + along[:, None] * hand[:3, 2][None, :]
    return (
        np.concatenate([centres, hand_c]),
        np.concatenate([radii, np.full(len(hand_c), HAND_RADIUS_M)]),
    )


def home_clearances(chair: Wheelchair) -> list[tuple[str, float]]:
    """(box name, clearance in m) of every collision box of the chair (the occupant's
    grown by its margin) from the arm's cover at Home; negative where it enters."""
    centres, radii = home_spheres()
    out = []
    for name, c, size in chair.collision_boxes():
        gap = np.maximum(np.abs(centres - c[None, :]) - size[None, :] / 2.0, 0.0)
        dist = np.linalg.norm(gap, axis=1) - radii
        out.append((name, float(dist.min())))
    return out


def home_conflict(chair: Wheelchair) -> tuple[tuple[str, int], str] | None:
    """The first box the arm at Home enters, ``((group, index), message)``, or None when
    the arm at Home is clear of the chair."""
    # collision_boxes lists the body's boxes, then the occupant's, each in its order
    index = [("body", j) for j in range(len(chair.body))]
    index += [("occupant", j) for j in range(len(chair.occupant))]
    for (group, i), (name, clearance) in zip(index, home_clearances(chair), strict=True):
        if clearance < 0.0:
            box = name.partition(":")[2]
            margin = " with the occupant margin" if group == "occupant" else ""
            return (group, i), (
                f"wheelchair.{group}.{i} ({box or 'unnamed'}): the arm at Home, where every "
                f"motion starts, enters this box{margin} by {-clearance:.3f} m; move the box "
                "or the mount"
            )
    return None


def check_home(scene: Scene) -> None:
    """Raise SceneError naming the box when the arm at Home enters the scene's chair."""
    if scene.wheelchair is not None:
        found = home_conflict(scene.wheelchair)
        if found is not None:
            raise SceneError(found[1])


__all__ = ["HAND_RADIUS_M", "check_home", "home_clearances", "home_conflict", "home_spheres"]
