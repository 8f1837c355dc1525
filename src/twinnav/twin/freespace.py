"""Free-space evidence from one lidar sweep: was a world point seen empty?

The classic test for a dynamic object: an obstacle has really moved only if the place where it
was a moment ago is now seen empty. A static object whose *visible part* slides as the robot
drives (a wall end, a box seen from a new side, two clusters merged) has a fitted centre that
moves, but the place it left is still behind or on that object, never seen through.

:func:`free_space_probe` turns one scan and the pose it was taken from into a probe
``free(x, y)`` for a world point [m]:

* ``True`` ("seen free"): every valid beam aimed at a small disc around the point, and the
  beams either side of its bearing, returned beyond it (or nothing within ``range_max``);
* ``False`` ("occupied"): no beam returned in front of the point, and some returned at it;
* ``None`` ("hidden", no evidence): some beam returned in front of the point, or no valid beam
  looks at it, or it lies out of range (closer than ``range_min``, not closer than
  ``range_max``).

Invalid returns (nan, <= 0, below ``range_min``) are no evidence and are ignored. The probe never
raises: a bad scan or a non-finite pose gives a probe that always answers ``None``. It also
answers for many points at once (:meth:`FreeSpaceProbe.seen`) and gives the scan's returns near
a point (:meth:`FreeSpaceProbe.returns_near`): a return now where an earlier scan saw through
is the other half of the test, something moved in.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from twinnav.robots.base import Scan, scan_arrays

__all__ = [
    "FREE",
    "FreeSpace",
    "FreeSpaceProbe",
    "HIDDEN",
    "OCCUPIED",
    "free_space_probe",
    "never_seen",
]

FreeSpace = Callable[[float, float], bool | None]
"""A probe ``free(x [m], y [m]) -> True | False | None`` (seen free, occupied, hidden)."""

FREE, OCCUPIED, HIDDEN = 1, 0, -1  # codes of FreeSpaceProbe.seen

_TWO_PI = 2.0 * math.pi
_EMPTY = np.zeros(0)


def never_seen(x: float, y: float) -> None:
    """The probe of a scan that shows nothing: every point is hidden."""
    return None


class FreeSpaceProbe:
    """What one scan saw, queried at world points; build it with :func:`free_space_probe`.

    A point at distance ``d`` [m] from the sensor is looked at by the beams whose direction lies
    within the angular half-width of a disc of ``disc_radius`` [m] around its bearing, and at
    least by the two beams either side of its bearing (within 1.5 beam spacings): a surface seen
    at grazing incidence returns from beyond a point on it along a beam that passes just beside
    it, but never along both neighbours. With ``slack = 3 range_sigma + margin`` [m], a beam that
    returned nearer than ``d - slack`` hides the point, one that returned beyond ``d + slack``
    (``inf``: no return within ``range_max``) saw through it, one in between hit it.
    """

    def __init__(
        self,
        sensor: tuple[float, float],
        bearing: np.ndarray,
        ranges: np.ndarray,
        range_min: float,
        range_max: float,
        disc_radius: float,
        slack: float,
    ) -> None:
        self._x0, self._y0 = sensor
        self._bearing = bearing  # [rad] world bearing in [0, 2 pi), sorted, (B,)
        self._ranges = ranges  # [m] inf for no return within range_max, (B,)
        gaps = np.diff(np.append(bearing, bearing[0] + _TWO_PI))
        self._spacing = float(np.median(gaps)) if bearing.size > 1 else math.pi
        self._r_min, self._r_max = range_min, range_max
        self._disc, self._slack = disc_radius, slack
        self._returns: tuple[np.ndarray, np.ndarray] | None = None  # [m] built on first use

    def __call__(self, x: float, y: float) -> bool | None:
        """Seen free (True), occupied (False) or hidden (None) at the world point [m]."""
        try:
            code = int(self.seen(np.array([float(x)]), np.array([float(y)]))[0])
        except (TypeError, ValueError):
            return None
        return None if code == HIDDEN else code == FREE

    def seen(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Per world point [m], ``FREE``, ``OCCUPIED`` or ``HIDDEN`` (int8, shape of ``xs``)."""
        xs = np.asarray(xs, dtype=float).ravel()
        ys = np.asarray(ys, dtype=float).ravel()
        dx, dy = xs - self._x0, ys - self._y0
        d = np.hypot(dx, dy)
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(d) & (d > self._r_min) & (d < self._r_max)
        codes = np.full(xs.shape, HIDDEN, dtype=np.int8)
        if not ok.any():
            return codes
        d, phi = d[ok], np.mod(np.arctan2(dy[ok], dx[ok]), _TWO_PI)
        b = self._bearing
        off = np.abs(np.mod(b - phi[:, None] + math.pi, _TWO_PI) - math.pi)  # (N, B)
        look = off <= np.arcsin(np.minimum(1.0, self._disc / d))[:, None]
        right = np.searchsorted(b, phi) % b.size  # the beams either side of each bearing
        left = (right - 1) % b.size
        rows = np.arange(phi.size)
        for side in (left, right):
            near = off[rows, side] <= 1.5 * self._spacing
            look[rows[near], side[near]] = True
        r = np.where(look, self._ranges, np.nan)
        with np.errstate(invalid="ignore"):
            nearer = np.any(look & (r < (d - self._slack)[:, None]), axis=1)
            beyond = np.all(~look | (r > (d + self._slack)[:, None]), axis=1)
        out = np.where(beyond, FREE, OCCUPIED).astype(np.int8)
        out[nearer | ~look.any(axis=1)] = HIDDEN
        codes[ok] = out
        return codes

    def returns_near(self, x: float, y: float, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """World positions [m] of the scan's returns within ``radius`` [m] of ``(x, y)``."""
        if self._returns is None:
            hit = np.isfinite(self._ranges)
            r, b = self._ranges[hit], self._bearing[hit]
            self._returns = (self._x0 + r * np.cos(b), self._y0 + r * np.sin(b))
        px, py = self._returns
        try:
            near = np.hypot(px - float(x), py - float(y)) <= float(radius)
        except (TypeError, ValueError):
            return _EMPTY, _EMPTY
        return px[near], py[near]


def free_space_probe(
    scan: Scan,
    pose: tuple[float, float, float],
    *,
    disc_radius: float = 0.1,
    range_sigma: float = 0.02,
    margin: float = 0.1,
) -> FreeSpace:
    """The probe of ``scan`` taken from ``pose`` (x [m], y [m], yaw [rad], world frame).

    Returns a :class:`FreeSpaceProbe` (``slack = 3 range_sigma + margin`` [m]: range noise, plus
    room for what is probed), or :func:`never_seen` for a scan or pose it cannot use.
    """
    try:
        x0, y0, yaw = (float(v) for v in pose)
    except (TypeError, ValueError):
        return never_seen
    arrays = scan_arrays(scan)
    if arrays is None or not (math.isfinite(x0) and math.isfinite(y0) and math.isfinite(yaw)):
        return never_seen
    angles, ranges, r_min, r_max = arrays
    r_min, r_max = max(r_min, 0.0), (r_max if r_max > 0.0 else math.inf)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(angles) & ~np.isnan(ranges) & (ranges > 0.0) & (ranges >= r_min)
    if not valid.any():
        return never_seen
    bearing = np.mod(yaw + angles[valid], _TWO_PI)  # [rad] world bearing of each beam
    order = np.argsort(bearing, kind="stable")
    bearing, seen = bearing[order], ranges[valid][order]
    seen = np.where(seen > r_max, np.inf, seen)  # beyond the rated range: no return
    slack = 3.0 * max(float(range_sigma), 0.0) + max(float(margin), 0.0)
    return FreeSpaceProbe(
        (x0, y0), bearing, seen, r_min, r_max, max(float(disc_radius), 0.0), slack
    )
