"""Mirrored obstacles the present scan sees through are not mirrored.

Perception and tracking sometimes build an obstacle that is not there: two objects' faces fitted
as one large box, a wall stub's end grown into a big circle, a track whose geometry blended two
objects. Mirrored, such a phantom can swallow the virtual robot, so the twin halts and has nothing
to learn. The scan itself disproves it: a beam that returned from farther away (or not at all)
passed through the space the phantom claims.

For every track, each beam of the scan is intersected with the track's circle or box (from the
pose the scan was taken at). A beam *contradicts* the track when it enters the shape more than
``tolerance`` before the range it measured; a track is dropped when at least ``min_beams`` beams
and at least ``fraction`` of the beams that cross it contradict it. A real obstacle is hit where
the scan measured it, so its beams do not contradict it (an obstacle behind another is not
crossed by a measured-free beam at all); invalid (NaN) beams say nothing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from twinnav.robots.base import Scan


@dataclass(frozen=True)
class ConsistencyConfig:
    tolerance: float = 0.3  # [m] fit noise, a moving track's offset since the scan, pose error
    min_beams: int = 3
    fraction: float = 0.5


def contradicted(
    tracks: Sequence, scan: Scan, pose: tuple[float, float, float], config=None
) -> list[bool]:
    """For each track (kind, x, y, radius, length, width, yaw): does the scan see through it?"""
    cfg = config or ConsistencyConfig()
    a = np.asarray(scan.angles, dtype=float).ravel()
    r = np.asarray(scan.ranges, dtype=float).ravel()
    n = min(a.size, r.size)
    a, r = a[:n], r[:n]
    valid = np.isfinite(a) & ~np.isnan(r)
    a, r = a[valid], np.where(np.isfinite(r[valid]), r[valid], float(scan.range_max))
    x0, y0, th = pose
    dx, dy = np.cos(th + a), np.sin(th + a)
    out = []
    for t in tracks:
        if getattr(t, "kind", "circle") == "box":
            enter = _enter_box(x0, y0, dx, dy, t)
        else:
            enter = _enter_circle(x0, y0, dx, dy, t.x, t.y, t.radius)
        crossing = np.isfinite(enter) & (enter < r + cfg.tolerance)
        through = crossing & (enter < r - cfg.tolerance)
        k = int(np.count_nonzero(through))
        out.append(k >= cfg.min_beams and k >= cfg.fraction * max(1, np.count_nonzero(crossing)))
    return out


def _enter_circle(x0, y0, dx, dy, cx, cy, radius) -> np.ndarray:
    """Distance along each ray to where it enters the circle (0 inside it, inf if it misses)."""
    ox, oy = x0 - cx, y0 - cy
    c = ox * ox + oy * oy - radius * radius
    if c <= 0.0:
        return np.zeros_like(dx)
    b = ox * dx + oy * dy
    disc = b * b - c
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    return np.where((disc >= 0.0) & (t >= 0.0), t, np.inf)


def _enter_box(x0, y0, dx, dy, t) -> np.ndarray:
    """Distance along each ray to where it enters the box (slabs in the box frame)."""
    c, s = math.cos(t.yaw), math.sin(t.yaw)
    px, py = c * (x0 - t.x) + s * (y0 - t.y), -s * (x0 - t.x) + c * (y0 - t.y)
    ux, uy = c * dx + s * dy, -s * dx + c * dy
    hx, hy = 0.5 * t.length, 0.5 * t.width
    if abs(px) <= hx and abs(py) <= hy:
        return np.zeros_like(dx)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-hx - px) / ux, (hx - px) / ux
        t3, t4 = (-hy - py) / uy, (hy - py) / uy
    lo_x = np.where(ux != 0, np.minimum(t1, t2), np.where(abs(px) <= hx, -np.inf, np.inf))
    hi_x = np.where(ux != 0, np.maximum(t1, t2), np.where(abs(px) <= hx, np.inf, -np.inf))
    lo_y = np.where(uy != 0, np.minimum(t3, t4), np.where(abs(py) <= hy, -np.inf, np.inf))
    hi_y = np.where(uy != 0, np.maximum(t3, t4), np.where(abs(py) <= hy, np.inf, -np.inf))
    near, far = np.maximum(lo_x, lo_y), np.minimum(hi_x, hi_y)
    return np.where((near <= far) & (near >= 0.0), near, np.inf)
