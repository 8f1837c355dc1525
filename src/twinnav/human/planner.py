"""The path a scripted operator means to drive: A* on the twin's map, from exact geometry.

The map is what the twin mirrored -- the arena's four walls (origin lower-left) and the obstacles
it perceived -- never the ground truth. :func:`plan_path` gives every cell centre its exact
clearance to those shapes (:func:`twinnav.sim.geometry.clearance`, negative inside one) and
hands the grid to :func:`twinnav.planning.astar.plan_on_grid`, the one A* of the code (bands
for a start or goal inside the inflation, octile search, line-of-sight shortening: see there).
A cell is free when its centre keeps ``inflation`` (0.8 m: the Husky's collision distance 0.7 m
plus a margin) plus half the cell's diagonal, so the whole cell keeps ``inflation``; a doorway at
0.1 m cells must be 2 x 0.8 + 0.14 m wide. A start or goal band keeps the point's own exact
clearance where that is below its cell centre's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from twinnav.planning.astar import BAND_PENALTY, FREE, GOAL_BAND, START_BAND, plan_on_grid
from twinnav.planning.grid import GridSpec
from twinnav.sim.geometry import clearance
from twinnav.sim.scenario import Box, Circle

__all__ = [
    "BAND_PENALTY",
    "DEFAULT_INFLATION",
    "DEFAULT_RESOLUTION",
    "FREE",
    "GOAL_BAND",
    "START_BAND",
    "Point",
    "clearance_grid",
    "path_length",
    "plan_path",
]

DEFAULT_INFLATION = 0.8  # [m] the Husky's collision distance 0.7 m + 0.1 m margin
DEFAULT_RESOLUTION = 0.1  # [m] cell side: 20 m x 15 m -> 200 x 150 = 30,000 cells

Point = tuple[float, float]


def clearance_grid(
    arena_w: float, arena_h: float, obstacles: Sequence, resolution: float = DEFAULT_RESOLUTION
) -> np.ndarray:
    """Clearance [m] of every cell centre, shape (rows = y, cols = x); cell (r, c) has its centre
    at ((c + 0.5) * resolution, (r + 0.5) * resolution)."""
    xs, ys = GridSpec(arena_w, arena_h, resolution).centres()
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
    spec = GridSpec(arena_w, arena_h, resolution)
    clear = clearance_grid(arena_w, arena_h, obstacles, resolution)
    start_floor, goal_floor = (
        float(clearance(p[0], p[1], arena_w, arena_h, obstacles)) for p in (start, goal)
    )
    need = inflation + 0.5 * math.sqrt(2.0) * resolution  # [m] at the centre: whole cell clear
    return plan_on_grid(
        clear, spec, start, goal, need, start_floor=start_floor, goal_floor=goal_floor
    )


def path_length(path: Sequence[Point]) -> float:
    """Length [m] of a polyline."""
    p = np.asarray(path, dtype=np.float64)
    return float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0
