"""Grid A* on the twin's map: the path a scripted operator means to drive.

The map is what the twin mirrored -- the arena's four walls (origin lower-left) and the obstacles
it perceived -- never the ground truth. :func:`plan_path` rasterizes it into an occupancy grid,
searches it with A* and shortens the result by line of sight.

Occupancy
---------
Every cell holds its *clearance*: the distance [m] from the cell centre to the nearest wall or
obstacle surface (negative inside an obstacle), computed for all cells at once with numpy. A cell
is *free* when every point in it has a clearance of at least ``inflation`` (the robot's collision
distance, 0.7 m, plus a margin; 0.8 m by default): its centre's clearance is at least
``inflation`` plus half the cell's diagonal (clearance changes by at most 1 m per metre). The
robot is a disc for collision purposes, so a path through free cells keeps the robot's centre
``inflation`` away from everything. (At 0.1 m cells a doorway must be 2 x 0.8 + 0.14 m wide.)

Starting (or ending) inside the inflation
-----------------------------------------
Retraining begins exactly when the robot is in trouble, often closer to an obstacle than the
inflation allows, so the start cell is frequently not free. We let the search *step out*: the
cells of the inflated band whose clearance is at least the start's own clearance form a
*start band*. The search may move within the start band and from it into free space, but never
from free space back into it; so a path leaves the inflation once, as a prefix, and never gets
closer to anything than the robot already is. Band cells cost extra in proportion to how deep
in the band they lie (``BAND_PENALTY``), so the prefix climbs out rather than running along it.
A goal inside the inflation is handled the same way (a *goal band*, entered once, as a suffix).

We chose this over a cost field in which inflated cells are merely expensive: a cost field would
also let the path squeeze through any gap narrower than twice the inflation, far from the start,
whenever the detour is long enough; here only the first and last cells may lie inside.

Search and shortening
---------------------
A* over the 8-connected grid with the octile heuristic (admissible: every step costs at least its
length), ``heapq`` for the open list, no corner cutting between two blocked cells. The cell path
is then shortened greedily: from each kept point, skip ahead while the straight segment stays in
cells the search itself could use there (checked every quarter cell, so a segment through free
cells keeps ``inflation`` to within 1.25 cm at 0.1 m cells). The search and the shortening are
compiled with numba (``cache=True``: compiled once per machine) -- a 20 m x 15 m arena at 0.1 m
is 30,000 cells, planned in a few milliseconds.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

import numba as nb
import numpy as np

from twinnav.sim.geometry import clearance
from twinnav.sim.scenario import Box, Circle

DEFAULT_INFLATION = 0.8  # [m] the Husky's collision distance 0.7 m + 0.1 m margin
DEFAULT_RESOLUTION = 0.1  # [m] cell side: 20 m x 15 m -> 200 x 150 = 30,000 cells

# A metre driven in the band, at the band's inner edge, costs (1 + BAND_PENALTY) metres: enough
# to make the escape climb straight out instead of running along the band.
BAND_PENALTY = 5.0

# Cell labels (bit flags) for the search.
FREE = 1  # clearance >= inflation
START_BAND = 2  # inflated, reachable as a prefix: clearance >= the start's clearance
GOAL_BAND = 4  # inflated, reachable as a suffix: clearance >= the goal's clearance

_LOS_STEP = 0.25  # [cells] sampling step of a line-of-sight check

Point = tuple[float, float]


def clearance_grid(
    arena_w: float, arena_h: float, obstacles: Sequence, resolution: float = DEFAULT_RESOLUTION
) -> np.ndarray:
    """Clearance [m] of every cell centre, shape (rows = y, cols = x); cell (r, c) has its centre
    at ((c + 0.5) * resolution, (r + 0.5) * resolution)."""
    nx = max(1, math.ceil(arena_w / resolution - 1e-9))
    ny = max(1, math.ceil(arena_h / resolution - 1e-9))
    xs = (np.arange(nx) + 0.5) * resolution
    ys = (np.arange(ny) + 0.5) * resolution
    return clearance(xs[None, :], ys[:, None], arena_w, arena_h, obstacles)


def plan_path(
    arena_w: float,
    arena_h: float,
    obstacles: Sequence[Circle | Box],
    start: Point,
    goal: Point,
    inflation: float = DEFAULT_INFLATION,
    resolution: float = DEFAULT_RESOLUTION,
) -> list[Point] | None:
    """A shortened collision-free path [m] from ``start`` to ``goal``, or None if there is none.

    ``obstacles`` are the twin's mirrored ones. The path begins at ``start`` and ends at
    ``goal`` exactly; between them lie the corners of the shortened grid path. It keeps
    ``inflation`` [m] of clearance, except for a prefix (suffix) that leaves the inflation when
    ``start`` (``goal``) lies inside it -- and that never comes closer to anything than the
    start (goal) itself is. Points outside the arena are clamped to its edge cells.
    """
    if not (inflation >= 0.0 and resolution > 0.0):
        raise ValueError(f"need inflation >= 0 and resolution > 0, got {inflation}, {resolution}")
    clear = clearance_grid(arena_w, arena_h, obstacles, resolution)
    ny, nx = clear.shape
    s_rc = _cell(start, resolution, ny, nx)
    g_rc = _cell(goal, resolution, ny, nx)
    if s_rc == g_rc:
        return [_pt(start), _pt(goal)]

    need = inflation + 0.5 * math.sqrt(2.0) * resolution  # [m] at the centre: whole cell clear
    free = clear >= need
    label = np.where(free, FREE, 0).astype(np.uint8)
    for point, rc, flag in ((start, s_rc, START_BAND), (goal, g_rc, GOAL_BAND)):
        if not free[rc]:
            exact = float(clearance(point[0], point[1], arena_w, arena_h, obstacles))
            floor = min(exact, float(clear[rc])) - 1e-9
            label[(~free) & (clear >= floor)] |= flag

    cells = _astar(label, clear, need, s_rc[0], s_rc[1], g_rc[0], g_rc[1])
    if len(cells) == 0:
        return None
    # Points in cell units (x = column, y = row), centres except the exact start and goal.
    pts = cells[:, ::-1] + 0.5
    pts[0] = np.clip(np.asarray(start, dtype=np.float64) / resolution, 0.0, (nx, ny))
    pts[-1] = np.clip(np.asarray(goal, dtype=np.float64) / resolution, 0.0, (nx, ny))
    keep = _shorten(label, cells, pts)
    out = [(float(px) * resolution, float(py) * resolution) for px, py in pts[keep]]
    out[0], out[-1] = _pt(start), _pt(goal)
    return out


def path_length(path: Sequence[Point]) -> float:
    """Length [m] of a polyline."""
    p = np.asarray(path, dtype=np.float64)
    return float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0


def _pt(p: Sequence[float]) -> Point:
    return (float(p[0]), float(p[1]))


def _cell(p: Sequence[float], resolution: float, ny: int, nx: int) -> tuple[int, int]:
    c = min(max(int(math.floor(p[0] / resolution)), 0), nx - 1)
    r = min(max(int(math.floor(p[1] / resolution)), 0), ny - 1)
    return r, c


# --------------------------------------------------------------------------------------------
# Compiled search. Cells are addressed (row, col); the open list holds (f, flat index).

_SQRT2 = math.sqrt(2.0)
_DR = np.array([-1, -1, -1, 0, 0, 1, 1, 1], dtype=np.int64)
_DC = np.array([-1, 0, 1, -1, 1, -1, 0, 1], dtype=np.int64)


@nb.njit(cache=True)
def _may_enter(frm, to):
    """May the search step from a cell labelled ``frm`` into one labelled ``to``?"""
    if to & GOAL_BAND:  # the goal band, once entered, leads only to the goal
        return True
    if to & START_BAND and frm & START_BAND:  # stay in the start band...
        return True
    return bool(to & FREE) and bool(frm & (FREE | START_BAND))  # ...or leave it, for good


@nb.njit(cache=True)
def _octile(r, c, gr, gc):
    dr = abs(r - gr)
    dc = abs(c - gc)
    return max(dr, dc) + (_SQRT2 - 1.0) * min(dr, dc)


@nb.njit(cache=True)
def _astar(label, clear, inflation, sr, sc, gr, gc):
    """Cells (k, 2) of the cheapest path from (sr, sc) to (gr, gc), or (0, 2) if none."""
    ny, nx = label.shape
    n = ny * nx
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    start = sr * nx + sc
    target = gr * nx + gc
    g[start] = 0.0
    heap = [(_octile(sr, sc, gr, gc), start)]
    while heap:
        _, cur = heapq.heappop(heap)
        if closed[cur]:
            continue  # a stale entry: the cell was reached more cheaply before
        closed[cur] = True
        if cur == target:
            break
        r, c = cur // nx, cur % nx
        frm = label[r, c]
        for k in range(8):
            rr, cc = r + _DR[k], c + _DC[k]
            if rr < 0 or rr >= ny or cc < 0 or cc >= nx:
                continue
            nxt = rr * nx + cc
            if closed[nxt] or not _may_enter(frm, label[rr, cc]):
                continue
            step = 1.0
            if _DR[k] != 0 and _DC[k] != 0:  # diagonal: both side cells must be usable
                if not (_may_enter(frm, label[rr, c]) and _may_enter(frm, label[r, cc])):
                    continue
                step = _SQRT2
            depth = inflation - clear[rr, cc]  # > 0 inside the inflation
            if depth > 0.0:
                step *= 1.0 + BAND_PENALTY * min(depth / max(inflation, 1e-9), 1.0)
            cand = g[cur] + step
            if cand < g[nxt]:
                g[nxt] = cand
                parent[nxt] = cur
                heapq.heappush(heap, (cand + _octile(rr, cc, gr, gc), nxt))
    if not closed[target]:
        return np.zeros((0, 2), dtype=np.int64)
    count = 1
    cur = target
    while cur != start:
        cur = parent[cur]
        count += 1
    out = np.empty((count, 2), dtype=np.int64)
    cur = target
    for i in range(count - 1, -1, -1):
        out[i, 0] = cur // nx
        out[i, 1] = cur % nx
        cur = parent[cur]
    return out


@nb.njit(cache=True)
def _visible(label, allowed, x0, y0, x1, y1):
    """Does the segment between two points [cells] cross only cells labelled in ``allowed``?"""
    ny, nx = label.shape
    dx = x1 - x0
    dy = y1 - y0
    steps = max(1, int(math.ceil(max(abs(dx), abs(dy)) / _LOS_STEP)))
    for i in range(steps + 1):
        t = i / steps
        c = min(max(int(math.floor(x0 + t * dx)), 0), nx - 1)
        r = min(max(int(math.floor(y0 + t * dy)), 0), ny - 1)
        if not (label[r, c] & allowed):
            return False
    return True


def _shorten(label: np.ndarray, cells: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Indices into ``cells`` of the corners kept by greedy line-of-sight shortening.

    ``pts`` (k, 2): the path's points in cell units (x, y), ``cells`` (k, 2): their (row, col).

    The path is cut into its start-band prefix, its free middle and its goal-band suffix; each
    part is shortened through the cells it may use (a prefix may also use free cells, a suffix
    free ones), and the cells where the parts meet are kept.
    """
    n = len(cells)
    free = (label[cells[:, 0], cells[:, 1]] & FREE) != 0
    if not free.any():  # no free cell at all: one part, start band to goal band
        parts = [(0, n - 1, FREE | START_BAND | GOAL_BAND)]
    else:
        first, last = int(np.argmax(free)), n - 1 - int(np.argmax(free[::-1]))
        parts = [
            (0, first, FREE | START_BAND),
            (first, last, FREE),
            (last, n - 1, FREE | GOAL_BAND),
        ]
    keep = [np.zeros(1, dtype=np.int64)]
    for lo, hi, allowed in parts:
        if hi > lo:
            keep.append(_greedy(label, allowed, pts, lo, hi))
    return np.concatenate(keep)


@nb.njit(cache=True)
def _greedy(label, allowed, pts, lo, hi):
    """Corners (in ``lo + 1 .. hi``, ``hi`` last) of the greedy shortening of ``pts[lo:hi+1]``:
    from each kept point, go on while the segment to the next point is ``_visible``."""
    out = np.empty(hi - lo, dtype=np.int64)
    count = 0
    anchor = lo
    for j in range(lo + 1, hi):
        if not _visible(
            label, allowed, pts[anchor, 0], pts[anchor, 1], pts[j + 1, 0], pts[j + 1, 1]
        ):
            out[count] = j
            count += 1
            anchor = j
    out[count] = hi
    return out[: count + 1]
