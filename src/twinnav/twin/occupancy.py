"""The twin's remembered map: a log-odds occupancy grid of static obstacles in the map frame.

Every lidar sweep is folded in with :meth:`OccupancyMap.update`: the cell holding each return
gains ``hit`` log-odds, the cells a beam crossed before it lose ``miss`` (ray traversal,
Amanatides-Woo, compiled with numba; a 720-beam sweep costs well under a millisecond). Per sweep
a cell takes one piece of evidence at most, and a hit wins over a miss: the many beams of one
sweep are not independent, and a beam grazing a wall must not erase the cell another beam hit.
Beams give free evidence only up to ``free_stop`` short of their return (a return's cell is
uncertain by the range noise and half a cell). A beam without a return clears up to the range
limit. Returns flagged as belonging to moving tracks (``moving``; :func:`moving_returns` builds
the flags from tracks) clear the way to them but never mark their own cell: a walker is not
remembered as a wall. Nothing decays: a cell is cleared only by beams that see through it, so an
obstacle out of view -- behind the robot, occluded -- stays in the map.

The map exposes the occupied mask (:meth:`occupied`; unknown counts as free, so a planner on it
is optimistic), its :attr:`version` (bumped when the mask changes, for the planner and the
mirror), and :meth:`shapes`: the occupied cells merged into at most ``max_shapes`` axis-aligned
boxes, for the mirrored world. Returns within ``wall_band`` of the arena's edge are not recorded
when the walls are known anyway (``walls_known``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numba as nb
import numpy as np

from twinnav.planning.grid import GridSpec
from twinnav.sim.scenario import Box


@dataclass(frozen=True, slots=True)
class OccupancyConfig:
    """Resolution [m], log-odds increments and limits of :class:`OccupancyMap`."""

    resolution: float = 0.1
    hit: float = 0.85  # log-odds gained by a cell holding a return (p = 0.7)
    miss: float = 0.4  # log-odds lost by a cell a beam crossed (p = 0.4)
    clamp_min: float = -2.0  # bounds of the log-odds: how much evidence one reversal needs
    clamp_max: float = 3.5
    occupied_above: float = 0.5  # log-odds above which a cell is occupied (one hit suffices)
    free_stop: float = 0.15  # [m] beams clear only up to this short of their return
    walls_known: bool = True  # drop returns within wall_band of the arena's edge
    wall_band: float = 0.15  # [m]
    max_cells: int = 4_000_000  # a bound on the map's memory (a 200 m x 200 m arena at 0.1 m)
    max_shapes: int = 200  # bound on the boxes handed to the mirror
    # a return nearer than speckle_range with no neighbour (2 beams either side) within
    # max(speckle_gap, 3 beam spacings at its range) is a speckle (dust, a mixed pixel, as
    # laser_filters' speckle filter removes them): neither marked nor cleared along. Near the
    # robot every real surface shows several returns; one stray there is a phantom wall inside
    # the clearance rule (0 m: off)
    speckle_range: float = 3.0  # [m]
    speckle_gap: float = 0.2  # [m]

    def __post_init__(self):
        if not (self.resolution > 0 and self.hit > 0 and self.miss > 0
                and self.clamp_min < 0 < self.occupied_above < self.clamp_max
                and self.free_stop >= 0 and self.max_shapes >= 1):  # fmt: skip
            raise ValueError(f"OccupancyConfig: inconsistent values {self}")


class OccupancyMap:
    """A bounded log-odds grid over a ``width`` x ``height`` [m] arena (origin lower-left)."""

    def __init__(self, width: float, height: float, config: OccupancyConfig | None = None):
        self.config = config or OccupancyConfig()
        self.spec = GridSpec(width, height, self.config.resolution)
        ny, nx = self.spec.shape
        if ny * nx > self.config.max_cells:
            raise ValueError(
                f"a {width:g} m x {height:g} m map at {self.config.resolution:g} m has "
                f"{ny * nx} cells, more than max_cells = {self.config.max_cells}"
            )
        self.log_odds = np.zeros((ny, nx), dtype=np.float32)
        self._stamp = np.zeros((ny, nx), dtype=np.int32)  # last sweep that touched a cell
        self._sweep = 0
        self._occupied = np.zeros((ny, nx), dtype=bool)
        self.version = 0

    def update(
        self,
        pose: tuple[float, float, float],
        angles: np.ndarray,
        ranges: np.ndarray,
        range_max: float,
        range_min: float = 0.0,
        moving: np.ndarray | None = None,
    ) -> bool:
        """Fold in one sweep taken at ``pose`` (x, y, yaw in the map frame); ``angles`` [rad] in
        the robot frame, ``ranges`` [m] (inf: no return; nan: invalid, skipped), ``moving``: a
        boolean per beam, True for returns on moving tracks. Returns whether the mask changed."""
        angles = np.asarray(angles, dtype=np.float64)
        ranges = np.asarray(ranges, dtype=np.float64)
        if angles.shape != ranges.shape:
            raise ValueError(f"angles {angles.shape} and ranges {ranges.shape} differ")
        flags = np.zeros(ranges.shape, bool) if moving is None else np.asarray(moving, bool)
        if flags.shape != ranges.shape:
            raise ValueError(f"moving {flags.shape} does not match ranges {ranges.shape}")
        c = self.config
        valid = ~np.isnan(ranges) & ~(ranges < range_min)
        if c.speckle_range > 0:
            valid &= ~speckles(angles, ranges, c.speckle_range, c.speckle_gap)
        hit = valid & np.isfinite(ranges) & (ranges < range_max)
        length = np.where(hit, ranges - c.free_stop, range_max)
        x, y, yaw = (float(v) for v in pose)
        ex = x + np.cos(yaw + angles) * np.where(hit, ranges, range_max)
        ey = y + np.sin(yaw + angles) * np.where(hit, ranges, range_max)
        mark = hit & ~flags
        if c.walls_known:
            w, h, b = self.spec.width, self.spec.height, c.wall_band
            mark &= (ex > b) & (ex < w - b) & (ey > b) & (ey < h - b)
        self._sweep += 1
        _integrate(
            self.log_odds, self._stamp, self._sweep, x, y, np.cos(yaw + angles),
            np.sin(yaw + angles), np.where(valid, np.maximum(length, 0.0), 0.0), ex, ey, mark,
            c.resolution, c.hit, c.miss, c.clamp_min, c.clamp_max,
        )  # fmt: skip
        occupied = self.log_odds > c.occupied_above
        changed = not np.array_equal(occupied, self._occupied)
        if changed:
            self._occupied = occupied
            self.version += 1
        return changed

    @property
    def sweeps(self) -> int:
        """Sweeps folded in so far."""
        return self._sweep

    def occupied(self) -> np.ndarray:
        """Occupied cells (ny, nx), rows = y; unknown and free cells are False. Do not modify."""
        return self._occupied

    def known(self) -> np.ndarray:
        """Cells that have taken any evidence."""
        return self.log_odds != 0.0

    def shapes(self, max_count: int | None = None) -> list[Box]:
        """The occupied cells as at most ``max_count`` (default ``max_shapes``) axis-aligned
        boxes covering every occupied cell; past the bound the mask is coarsened 2x at a time
        (boxes then cover a little free space too: conservative)."""
        return [Box(*(float(v) for v in row)) for row in self.rects(max_count)]

    def rects(self, max_count: int | None = None) -> np.ndarray:
        """:meth:`shapes` as an array (k, 4) of (x, y, length, width) [m], no objects made."""
        limit = self.config.max_shapes if max_count is None else max_count
        mask, res = self._occupied, self.spec.resolution
        while True:
            rects = _merge_rects(np.ascontiguousarray(mask))
            if len(rects) <= limit or min(mask.shape) <= 1:
                break
            mask = _coarsen(mask)
            res *= 2.0
        r = rects[:limit].astype(np.float64)
        out = np.empty((len(r), 4))
        out[:, 0] = (r[:, 2] + r[:, 3]) * 0.5 * res
        out[:, 1] = (r[:, 0] + r[:, 1]) * 0.5 * res
        out[:, 2] = (r[:, 3] - r[:, 2]) * res
        out[:, 3] = (r[:, 1] - r[:, 0]) * res
        return out


def speckles(
    angles: np.ndarray, ranges: np.ndarray, within: float, gap: float, window: int = 2
) -> np.ndarray:
    """Flags (B,) of the finite returns nearer than ``within`` [m] with no return among the
    ``window`` beams either side closer to them than max(``gap``, 3 x the beams' spacing at
    that range) [m]."""
    a = np.asarray(angles, dtype=np.float64)
    r = np.asarray(ranges, dtype=np.float64)
    near = np.isfinite(r) & (np.nan_to_num(r, nan=np.inf) < within)
    if not near.any():
        return near
    company = np.zeros(r.shape, dtype=bool)
    n = r.size
    with np.errstate(invalid="ignore"):  # inf and nan ranges: their neighbours keep none
        px, py = np.cos(a) * r, np.sin(a) * r
        for k in range(1, window + 1):
            for lo, hi in ((slice(0, n - k), slice(k, n)), (slice(k, n), slice(0, n - k))):
                d = np.hypot(px[lo] - px[hi], py[lo] - py[hi])
                limit = np.maximum(gap, 3.0 * r[lo] * np.abs(a[lo] - a[hi]))
                company[lo] |= d <= limit
    return near & ~company


def moving_returns(
    pose: tuple[float, float, float],
    angles: np.ndarray,
    ranges: np.ndarray,
    movers: Iterable[tuple[float, float, float]],
    tolerance: float = 0.2,
) -> np.ndarray:
    """Flags (B,) of the returns within ``tolerance`` [m] of a moving track's disc; ``movers``:
    (x, y, radius) [m] in the map frame. Non-finite ranges are never flagged."""
    angles = np.asarray(angles, dtype=np.float64)
    ranges = np.asarray(ranges, dtype=np.float64)
    x, y, yaw = pose
    with np.errstate(invalid="ignore"):
        px = x + np.cos(yaw + angles) * ranges
        py = y + np.sin(yaw + angles) * ranges
    out = np.zeros(ranges.shape, dtype=bool)
    for mx, my, mr in movers:
        out |= np.hypot(px - mx, py - my) <= mr + tolerance
    return out & np.isfinite(ranges)


def _coarsen(mask: np.ndarray) -> np.ndarray:
    ny, nx = mask.shape
    m = np.zeros((math.ceil(ny / 2) * 2, math.ceil(nx / 2) * 2), dtype=bool)
    m[:ny, :nx] = mask
    return m.reshape(m.shape[0] // 2, 2, m.shape[1] // 2, 2).any(axis=(1, 3))


@nb.njit(cache=True)
def _integrate(lo, stamp, sweep, x0, y0, dx, dy, length, ex, ey, mark, res, hit, miss, lmin,
               lmax):  # fmt: skip
    """Hits first (stamped with -sweep so misses skip them), then one miss per crossed cell."""
    ny, nx = lo.shape
    for i in range(ex.shape[0]):
        if mark[i]:
            c = int(math.floor(ex[i] / res))
            r = int(math.floor(ey[i] / res))
            if 0 <= r < ny and 0 <= c < nx and stamp[r, c] != -sweep:
                stamp[r, c] = -sweep
                lo[r, c] = min(lo[r, c] + hit, lmax)
    for i in range(ex.shape[0]):
        if length[i] <= 0.0:
            continue
        # Amanatides-Woo traversal from the sensor, in cell units.
        gx, gy = x0 / res, y0 / res
        ux, uy = dx[i], dy[i]
        c, r = int(math.floor(gx)), int(math.floor(gy))
        sx = 1 if ux > 0 else -1
        sy = 1 if uy > 0 else -1
        tdx = abs(1.0 / ux) if ux != 0.0 else np.inf
        tdy = abs(1.0 / uy) if uy != 0.0 else np.inf
        tx = ((c + 1 - gx) if ux > 0 else (gx - c)) * tdx if ux != 0.0 else np.inf
        ty = ((r + 1 - gy) if uy > 0 else (gy - r)) * tdy if uy != 0.0 else np.inf
        t, tmax = 0.0, length[i] / res
        while t < tmax:
            if not (0 <= r < ny and 0 <= c < nx):
                break
            s = stamp[r, c]
            if s != sweep and s != -sweep:
                stamp[r, c] = sweep
                lo[r, c] = max(lo[r, c] - miss, lmin)
            if tx < ty:
                t = tx
                tx += tdx
                c += sx
            else:
                t = ty
                ty += tdy
                r += sy


@nb.njit(cache=True)
def _merge_rects(mask):
    """Greedy maximal rectangles: horizontal runs per row, a run extended down while the next
    row holds the same run. Returns (k, 4) rows of (r0, r1, c0, c1), half-open."""
    ny, nx = mask.shape
    used = np.zeros((ny, nx), dtype=np.bool_)
    out = np.empty((ny * nx, 4), dtype=np.int64)
    k = 0
    for r in range(ny):
        c = 0
        while c < nx:
            if not mask[r, c] or used[r, c]:
                c += 1
                continue
            c1 = c
            while c1 < nx and mask[r, c1] and not used[r, c1]:
                c1 += 1
            r1 = r + 1
            while r1 < ny:
                ok = True
                for cc in range(c, c1):
                    if not mask[r1, cc] or used[r1, cc]:
                        ok = False
                        break
                if not ok:
                    break
                r1 += 1
            for rr in range(r, r1):
                for cc in range(c, c1):
                    used[rr, cc] = True
            out[k, 0], out[k, 1], out[k, 2], out[k, 3] = r, r1, c, c1
            k += 1
            c = c1
    return out[:k]
