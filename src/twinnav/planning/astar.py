"""A* on a clearance grid, with a one-way escape for a start (or goal) inside the inflation.

A cell is *free* when its centre's clearance is at least ``need`` [m] (the caller's inflation
plus half a cell diagonal, so that the whole cell keeps the inflation). A robot that must plan
while it is closer than that to something -- the usual case right after a halt -- stands in
the inflated band. The search may then move through the *start band* (inflated cells whose
clearance is at least the start's own) and out of it into free space, never back; a goal inside
the inflation gets a *goal band* entered once, at the end. So a path leaves the inflation once
and never gets closer to anything than the robot already is, while a gap narrower than the
inflation far from the start stays closed. Band cells cost more the deeper they lie, so the
escape climbs straight out.

The search is 8-connected (octile heuristic, admissible; no corner cutting between two unusable
cells) with ``heapq`` in numba. The cell path is then shortened greedily by line of sight through
cells of the same kind (free middle, band prefix and suffix).
"""

from __future__ import annotations

import heapq
import math

import numba as nb
import numpy as np

from twinnav.planning.grid import GridSpec

FREE = 1
START_BAND = 2
GOAL_BAND = 4
BAND_PENALTY = 5.0  # a metre at the band's inner edge costs (1 + BAND_PENALTY) metres
_SQRT2 = math.sqrt(2.0)
_DR = np.array([-1, -1, -1, 0, 0, 1, 1, 1], dtype=np.int64)
_DC = np.array([-1, 0, 1, -1, 1, -1, 0, 1], dtype=np.int64)
_LOS_STEP = 0.25  # [cells]

Point = tuple[float, float]


def plan_on_grid(
    clear: np.ndarray,
    spec: GridSpec,
    start: Point,
    goal: Point,
    need: float,
    *,
    start_floor: float | None = None,
    goal_floor: float | None = None,
) -> list[Point] | None:
    """A shortened path [m] from ``start`` to ``goal`` keeping cell clearance >= ``need`` [m]
    (except the escape prefix and suffix described above), or None when there is none.

    A start (goal) band keeps the clearance of the start's (goal's) cell; ``start_floor``
    (``goal_floor``) [m], the point's own exact clearance where the caller knows it, lowers
    that to the smaller of the two, so a point nearer than its cell centre can still leave.
    """
    s_rc, g_rc = spec.cell(*start), spec.cell(*goal)
    if s_rc == g_rc:
        return [_pt(start), _pt(goal)]
    free = clear >= need
    label = np.where(free, FREE, 0).astype(np.uint8)
    for rc, flag, floor in ((s_rc, START_BAND, start_floor), (g_rc, GOAL_BAND, goal_floor)):
        if not free[rc]:
            level = float(clear[rc]) if floor is None else min(floor, float(clear[rc]))
            label[(~free) & (clear >= level - 1e-9)] |= flag
    cells = _astar(label, clear, need, s_rc[0], s_rc[1], g_rc[0], g_rc[1])
    if len(cells) == 0:
        return None
    ny, nx = clear.shape
    res = spec.resolution
    pts = cells[:, ::-1] + 0.5  # cell units, x = column, y = row
    pts[0] = np.clip(np.asarray(start, dtype=np.float64) / res, 0.0, (nx, ny))
    pts[-1] = np.clip(np.asarray(goal, dtype=np.float64) / res, 0.0, (nx, ny))
    keep = _shorten(label, cells, pts)
    out = [(float(px) * res, float(py) * res) for px, py in pts[keep]]
    out[0], out[-1] = _pt(start), _pt(goal)
    return out


def _pt(p) -> Point:
    return (float(p[0]), float(p[1]))


@nb.njit(cache=True)
def _may_enter(frm, to):
    if to & GOAL_BAND:
        return True
    if to & START_BAND and frm & START_BAND:
        return True
    return bool(to & FREE) and bool(frm & (FREE | START_BAND))


@nb.njit(cache=True)
def _octile(r, c, gr, gc):
    dr = abs(r - gr)
    dc = abs(c - gc)
    return max(dr, dc) + (_SQRT2 - 1.0) * min(dr, dc)


@nb.njit(cache=True)
def _astar(label, clear, need, sr, sc, gr, gc):
    """Cells (k, 2) of the cheapest path, or (0, 2) when the goal cannot be reached."""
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
            continue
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
            if _DR[k] != 0 and _DC[k] != 0:
                if not (_may_enter(frm, label[rr, c]) and _may_enter(frm, label[r, cc])):
                    continue
                step = _SQRT2
            depth = need - clear[rr, cc]
            if depth > 0.0:
                step *= 1.0 + BAND_PENALTY * min(depth / max(need, 1e-9), 1.0)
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


@nb.njit(cache=True)
def _greedy(label, allowed, pts, lo, hi):
    out = np.empty(hi - lo, dtype=np.int64)
    count = 0
    anchor = lo
    for j in range(lo + 1, hi):
        if not _visible(label, allowed, pts[anchor, 0], pts[anchor, 1], pts[j + 1, 0],
                        pts[j + 1, 1]):  # fmt: skip
            out[count] = j
            count += 1
            anchor = j
    out[count] = hi
    return out[: count + 1]


def _shorten(label: np.ndarray, cells: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Indices of the kept corners: the band prefix, free middle and band suffix are shortened
    each through the cells it may use; the cells where they meet are kept."""
    n = len(cells)
    free = (label[cells[:, 0], cells[:, 1]] & FREE) != 0
    if not free.any():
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
