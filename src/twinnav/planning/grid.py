"""The planning grid: its geometry, clearance from an occupancy mask, and segment checks.

A grid covers the arena ``[0, width] x [0, height]`` (map frame, origin lower-left, REP 103);
cell (row, col) has its centre at ``((col + 0.5) res, (row + 0.5) res)``. Rows are y, columns x.

Clearance of a cell is the distance [m] from its centre to the nearest occupied cell or arena
wall. Occupied cells are squares whose content is unknown within them, so the distance to one is
taken to its nearest possible point: the exact Euclidean distance between cell centres (a
Felzenszwalb-Huttenlocher transform, compiled with numba) minus half a cell's diagonal. Walls are
exact: ``min(x, W - x, y, H - y)``. Unknown cells are not occupied (the planner is optimistic).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

_BIG = 1e12
_LOS_STEP = 0.25  # [cells] sampling step of a segment check


@dataclass(frozen=True, slots=True)
class GridSpec:
    """A ``width`` x ``height`` [m] arena cut into square cells of ``resolution`` [m]."""

    width: float
    height: float
    resolution: float = 0.1

    def __post_init__(self):
        if not (self.width > 0 and self.height > 0 and self.resolution > 0):
            raise ValueError(f"GridSpec needs positive sizes, got {self}")

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) = (ny, nx)."""
        nx = max(1, math.ceil(self.width / self.resolution - 1e-9))
        ny = max(1, math.ceil(self.height / self.resolution - 1e-9))
        return ny, nx

    def cell(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the cell holding (x, y) [m], clamped to the grid."""
        ny, nx = self.shape
        c = min(max(int(math.floor(x / self.resolution)), 0), nx - 1)
        r = min(max(int(math.floor(y / self.resolution)), 0), ny - 1)
        return r, c

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre coordinates: xs (nx,), ys (ny,) [m]."""
        ny, nx = self.shape
        return (np.arange(nx) + 0.5) * self.resolution, (np.arange(ny) + 0.5) * self.resolution


def clearance_from_mask(occupied: np.ndarray, spec: GridSpec) -> np.ndarray:
    """Clearance [m] of every cell centre (ny, nx) to occupied cells and the arena walls.

    Occupied cells themselves get a negative clearance (minus half a diagonal).
    """
    occ = np.ascontiguousarray(occupied, dtype=np.bool_)
    if occ.shape != spec.shape:
        raise ValueError(f"mask shape {occ.shape} does not match the grid {spec.shape}")
    res = spec.resolution
    xs, ys = spec.centres()
    walls = np.minimum(
        np.minimum(xs, spec.width - xs)[None, :], np.minimum(ys, spec.height - ys)[:, None]
    )
    if not occ.any():
        return walls
    d = np.sqrt(_edt_squared(occ)) * res - 0.5 * math.sqrt(2.0) * res
    return np.minimum(d, walls)


@nb.njit(cache=True)
def _edt_1d(f, out, v, z):
    """Squared distance transform of the sampled function ``f`` (the lower envelope of the
    parabolas ``(q - p)^2 + f[p]``). Non-sites hold ``_BIG``, a finite stand-in for infinity."""
    n = f.shape[0]
    k = 0
    v[0] = 0
    z[0] = -_BIG
    z[1] = _BIG
    for q in range(1, n):
        s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * (q - v[k]))
        while s <= z[k]:
            k -= 1
            s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * (q - v[k]))
        k += 1
        v[k] = q
        z[k] = s
        z[k + 1] = _BIG
    k = 0
    for q in range(n):
        while z[k + 1] < q:
            k += 1
        out[q] = (q - v[k]) * (q - v[k]) + f[v[k]]


@nb.njit(cache=True)
def _edt_squared(occ):
    """Squared Euclidean distance [cells^2] from every cell centre to the nearest occupied one."""
    ny, nx = occ.shape
    n = max(ny, nx)
    f = np.empty(n)
    out = np.empty(n)
    v = np.empty(n, dtype=np.int64)
    z = np.empty(n + 1)
    g = np.empty((ny, nx))
    for c in range(nx):
        for r in range(ny):
            f[r] = 0.0 if occ[r, c] else _BIG
        _edt_1d(f[:ny], out[:ny], v, z)
        for r in range(ny):
            g[r, c] = out[r]
    for r in range(ny):
        for c in range(nx):
            f[c] = g[r, c]
        _edt_1d(f[:nx], out[:nx], v, z)
        for c in range(nx):
            g[r, c] = out[c]
    return g


@nb.njit(cache=True)
def segment_min(grid, x0, y0, x1, y1):
    """Smallest value of ``grid`` on the segment between two points given in cell units
    (x = column, y = row), sampled every quarter cell."""
    ny, nx = grid.shape
    dx = x1 - x0
    dy = y1 - y0
    steps = max(1, int(math.ceil(max(abs(dx), abs(dy)) / _LOS_STEP)))
    best = np.inf
    for i in range(steps + 1):
        t = i / steps
        c = min(max(int(math.floor(x0 + t * dx)), 0), nx - 1)
        r = min(max(int(math.floor(y0 + t * dy)), 0), ny - 1)
        if grid[r, c] < best:
            best = grid[r, c]
    return best


def path_clear(clear: np.ndarray, spec: GridSpec, path, need: float) -> bool:
    """Does every segment of the polyline ``path`` [m] keep cell clearance >= ``need`` [m]?"""
    res = spec.resolution
    for (ax, ay), (bx, by) in zip(path[:-1], path[1:], strict=True):
        if segment_min(clear, ax / res, ay / res, bx / res, by / res) < need:
            return False
    return True
