"""Distance from points to an obstacle's surface: the one implementation every layer calls.

An obstacle is a circle (anything with ``x, y, radius`` [m], a moving circle's present place
included) or an oriented box (``x, y, length, width, yaw`` [m, rad]). Distances are signed:
positive outside, negative inside (the depth to the nearest side).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np


def surface_distance(ob: Any, x: float, y: float) -> float:
    """Signed distance [m] from the point (x, y) [m] to ``ob``'s surface (negative inside)."""
    if hasattr(ob, "radius"):
        return math.hypot(x - ob.x, y - ob.y) - ob.radius
    c, s = math.cos(ob.yaw), math.sin(ob.yaw)
    rx, ry = x - ob.x, y - ob.y
    qx = abs(rx * c + ry * s) - 0.5 * ob.length  # the point in the box's own frame
    qy = abs(ry * c - rx * s) - 0.5 * ob.width
    if qx > 0.0 or qy > 0.0:
        return math.hypot(max(qx, 0.0), max(qy, 0.0))
    return max(qx, qy)


def surface_distances(ob: Any, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """:func:`surface_distance` for arrays of points of any (matching) shape."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if hasattr(ob, "radius"):
        return np.hypot(x - ob.x, y - ob.y) - ob.radius
    c, s = math.cos(ob.yaw), math.sin(ob.yaw)
    rx, ry = x - ob.x, y - ob.y
    qx = np.abs(rx * c + ry * s) - 0.5 * ob.length
    qy = np.abs(ry * c - rx * s) - 0.5 * ob.width
    outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
    return outside + np.minimum(np.maximum(qx, qy), 0.0)


def clearance(
    x: np.ndarray | float, y: np.ndarray | float, width: float, height: float,
    obstacles: Iterable[Any] = (),
) -> np.ndarray:  # fmt: skip
    """Clearance [m] of points to the walls of a ``width`` x ``height`` arena and to obstacles.

    The smallest signed surface distance (negative inside an obstacle or outside the arena).
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    d = np.minimum(np.minimum(x, width - x), np.minimum(y, height - y))
    for ob in obstacles:
        d = np.minimum(d, surface_distances(ob, x, y))
    return d
