"""Context features: what the paper's plan-view features (:mod:`ers.estimate.features`)
do not see, the geometry of the wheelchair family (issue 26).

Columns of :func:`context_features` (``CONTEXT_FEATURES`` order), with units:

``base_z`` (m)
    the arm's mount height relative to the table top (the scene's ``base_z``).
``target_radius``, ``target_height`` (m)
    the target cylinder's size.
``edge_d`` (m)
    signed plan-view distance from the base to the boundary of the table's top: positive
    beside the table, negative over it. A scene whose support is the endless plane (no
    slab table: the paper's setting) has support everywhere: ``-EDGE_CAP_M``. Clipped to
    ``[-EDGE_CAP_M, EDGE_CAP_M]``.
``target_edge`` (m)
    distance from the target (the origin) to the nearest edge of a slab table's top,
    ``EDGE_CAP_M`` for the endless plane; capped at ``EDGE_CAP_M``.
``heading_rel`` (rad, in (-pi, pi])
    the chair's heading at the base minus the direction from the base to the target: 0
    when the chair faces the target, +pi/2 when the target is on the chair's right. 0
    without a chair (the paper's arm faces the target).
``chair`` (1 or 0)
    whether the scene has a wheelchair (its body and occupant).

Every column but ``edge_d`` and ``heading_rel`` is constant over a scene. ``heading_rel``
depends on the heading, so a scene with a list of headings has one feature row per
(heading, base): :func:`context_features` takes the headings ``(n,)`` of the rows.
"""

from __future__ import annotations

import math

import numpy as np

from ers.scene import Scene
from ers.scene.geometry import FloatArray

#: Version of the definitions below; part of the estimator's feature-set version.
CONTEXT_VERSION = "1"

CONTEXT_FEATURES: tuple[str, ...] = (
    "base_z",
    "target_radius",
    "target_height",
    "edge_d",
    "target_edge",
    "heading_rel",
    "chair",
)

#: m, cap of |edge_d| and of target_edge, and their values for the endless plane.
EDGE_CAP_M = 1.0


def signed_edge_distance(scene: Scene, points: FloatArray) -> FloatArray:
    """``edge_d`` of the base ``points (n, 2)`` (m; see the module docstring)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    table = scene.table
    if table is None or not table.is_slab:
        return np.full(len(pts), -EDGE_CAP_M)
    rel = pts - np.asarray(table.center, dtype=np.float64)
    c, s = math.cos(table.yaw), math.sin(table.yaw)
    u = rel[:, 0] * c + rel[:, 1] * s
    v = -rel[:, 0] * s + rel[:, 1] * c
    dx = np.abs(u) - table.size[0] / 2.0
    dy = np.abs(v) - table.size[1] / 2.0
    outside = np.hypot(np.maximum(dx, 0.0), np.maximum(dy, 0.0))
    signed = np.where((dx > 0.0) | (dy > 0.0), outside, np.maximum(dx, dy))
    out: FloatArray = np.clip(signed, -EDGE_CAP_M, EDGE_CAP_M)
    return out


def context_features(
    scene: Scene, points: FloatArray, headings: FloatArray | None = None
) -> FloatArray:
    """``CONTEXT_FEATURES`` of the base ``points (n, 2)`` (m) of ``scene``, with the
    chair's heading ``headings (n,)`` (rad) at each (default: the policy's heading; for a
    list of headings its first, so pass the heading meant:
    :func:`ers.estimate.estimator.label_headings` for a label); ``(n, 7)`` float64."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    n = len(pts)
    out = np.empty((n, len(CONTEXT_FEATURES)), dtype=np.float64)
    out[:, 0] = scene.base_z
    out[:, 1] = scene.target.radius
    out[:, 2] = scene.target.height
    out[:, 3] = signed_edge_distance(scene, pts)
    edge_of_target = signed_edge_distance(scene, np.zeros((1, 2)))[0]
    out[:, 4] = min(abs(float(edge_of_target)), EDGE_CAP_M)
    chair = scene.wheelchair
    if chair is None:
        out[:, 5] = 0.0
        out[:, 6] = 0.0
        return out
    if headings is None:
        headings = chair.policy_headings(pts)[0]
    to_target = np.arctan2(-pts[:, 1], -pts[:, 0])
    rel = np.asarray(headings, dtype=np.float64) - to_target
    # wrap into (-pi, pi]; the sign follows the scene's counter-clockwise angles: with
    # the chair turned +pi/2 from the target's direction, the target is on its right
    out[:, 5] = -np.remainder(-rel + math.pi, 2.0 * math.pi) + math.pi
    out[:, 6] = 1.0
    return out


__all__ = [
    "CONTEXT_FEATURES",
    "CONTEXT_VERSION",
    "EDGE_CAP_M",
    "context_features",
    "signed_edge_distance",
]
