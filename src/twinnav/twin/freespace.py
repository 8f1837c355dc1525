"""Free-space evidence from one lidar sweep: was a world point seen empty?

The classic test for a dynamic object: an obstacle has really moved only if the place where it
was a moment ago is now seen empty. A static object whose *visible part* slides as the robot
drives (a wall end, a box seen from a new side, two clusters merged) has a fitted centre that
moves, but the place it left is still behind or on that object, never seen through.

:func:`free_space_probe` turns one scan and the pose it was taken from into a probe
``free(x, y)`` for a world point [m]:

* ``True`` ("seen free"): every valid beam aimed at a small disc around the point returned
  beyond it (or returned nothing within ``range_max``);
* ``False`` ("occupied"): no beam returned in front of the point, and some returned at it;
* ``None`` ("hidden", no evidence): some beam returned in front of the point, or no valid beam
  looks at it, or it lies out of range (closer than ``range_min``, not closer than
  ``range_max``).

Invalid returns (nan, <= 0, below ``range_min``) are no evidence and are ignored. The probe never
raises: a bad scan or a non-finite pose gives a probe that always answers ``None``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from twinnav.robots.base import Scan

__all__ = ["FreeSpace", "free_space_probe", "never_seen"]

FreeSpace = Callable[[float, float], bool | None]
"""A probe ``free(x [m], y [m]) -> True | False | None`` (seen free, occupied, hidden)."""

_TWO_PI = 2.0 * math.pi


def never_seen(x: float, y: float) -> None:
    """The probe of a scan that shows nothing: every point is hidden."""
    return None


def free_space_probe(
    scan: Scan,
    pose: tuple[float, float, float],
    *,
    disc_radius: float = 0.1,
    range_sigma: float = 0.02,
    margin: float = 0.1,
) -> FreeSpace:
    """The probe of ``scan`` taken from ``pose`` (x [m], y [m], yaw [rad], world frame).

    A point at distance ``d`` [m] from the sensor is looked at by the beams whose direction lies
    within the angular half-width of a disc of ``disc_radius`` [m] around its bearing (at least
    the nearest beam, if it lies within one beam spacing). With ``slack = 3 range_sigma +
    margin`` [m] (noise, plus the size of what is probed), a beam that returned nearer than
    ``d - slack`` hides the point, one that returned beyond ``d + slack`` (``inf``: no return
    within ``range_max``) saw through it, one in between hit it.
    """
    try:
        x0, y0, yaw = (float(v) for v in pose)
        angles = np.asarray(scan.angles, dtype=float).ravel()
        ranges = np.asarray(scan.ranges, dtype=float).ravel()
        r_min = float(scan.range_min)
        r_max = float(scan.range_max)
    except (TypeError, ValueError):
        return never_seen
    if not (math.isfinite(x0) and math.isfinite(y0) and math.isfinite(yaw)):
        return never_seen
    n = min(angles.size, ranges.size)
    angles, ranges = angles[:n], ranges[:n]
    r_min = r_min if math.isfinite(r_min) and r_min > 0.0 else 0.0
    r_max = r_max if not math.isnan(r_max) and r_max > 0.0 else math.inf
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(angles) & ~np.isnan(ranges) & (ranges > 0.0) & (ranges >= r_min)
    if not valid.any():
        return never_seen
    bearing = np.mod(yaw + angles[valid], _TWO_PI)  # [rad] world bearing of each beam
    order = np.argsort(bearing, kind="stable")
    bearing, seen = bearing[order], ranges[valid][order]
    seen = np.where(seen > r_max, np.inf, seen)  # beyond the rated range: no return
    gaps = np.diff(np.append(bearing, bearing[0] + _TWO_PI))
    spacing = float(np.median(gaps)) if bearing.size > 1 else math.pi
    slack = 3.0 * max(float(range_sigma), 0.0) + max(float(margin), 0.0)
    disc = max(float(disc_radius), 0.0)

    def free(x: float, y: float) -> bool | None:
        try:
            dx, dy = float(x) - x0, float(y) - y0
        except (TypeError, ValueError):
            return None
        d = math.hypot(dx, dy)
        if not (math.isfinite(d) and r_min < d < r_max):
            return None
        off = np.abs(np.mod(bearing - math.atan2(dy, dx) + math.pi, _TWO_PI) - math.pi)
        half = math.asin(min(1.0, disc / d))
        look = off <= half
        if not look.any():
            nearest = int(np.argmin(off))
            if off[nearest] > spacing:
                return None
            look[nearest] = True
        r = seen[look]
        if np.any(r < d - slack):
            return None
        return bool(np.all(r > d + slack))

    return free
