"""A ROS map as the known static world: map_server YAML + image, or an occupancy grid's cells.

``load_map(path)`` reads what map_server's map_saver and SLAM Toolbox write: a YAML file (keys
``image``, ``resolution``, ``origin``, ``negate``, ``occupied_thresh``, ``free_thresh``, ``mode``)
next to a PGM (or PNG) image whose top row is the map's far edge. Pixels become ROS occupancy
values as map_server's ``trinary`` mode makes them (``scale`` and ``raw`` are read too): -1
unknown, 0 free, 100 occupied. ``OccupancyMap`` holds the cells with row 0 at the map origin's
side, as ``nav_msgs/OccupancyGrid`` orders them.

``world_from_map`` turns the grid into a ``Scenario`` the twin and the simulator use: the arena is
the bounding rectangle of the known (not unknown) cells, and every occupied cell becomes part of a
static axis-aligned box (cells merged into row runs, then runs of equal extent on successive rows
into rectangles). The arena frame's origin is that rectangle's lower-left corner, ``offset`` in
the map frame: a pose in the map frame is the arena pose plus ``offset``. Maps with a rotated
origin (yaw != 0) are refused; map_saver and SLAM Toolbox write yaw 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from twinnav.errors import ScenarioError
from twinnav.sim.scenario import Box, Scenario
from twinnav.yamlfiles import parse_yaml

UNKNOWN = -1
FREE = 0
OCCUPIED = 100
OCCUPIED_AT = 50  # a cell at or above this (0..100) is an obstacle
MODES = ("trinary", "scale", "raw")
_KEYS = {"image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode"}


@dataclass(frozen=True)
class OccupancyMap:
    """Occupancy cells (int8, (rows, cols)); cell (0, 0)'s corner at ``origin`` (map frame)."""

    resolution: float  # [m] cell side
    origin: tuple[float, float, float]  # x [m], y [m], yaw [rad] of cell (0, 0)'s outer corner
    cells: np.ndarray  # int8 (rows along y, cols along x); -1 unknown, 0..100 occupancy
    source: str = "<memory>"

    @property
    def size(self) -> tuple[float, float]:
        """(width, height) [m] of the whole grid."""
        rows, cols = self.cells.shape
        return cols * self.resolution, rows * self.resolution


@dataclass(frozen=True)
class MapWorld:
    """A map as a scenario: the arena in the arena frame, and that frame's origin in the map."""

    scenario: Scenario
    offset: tuple[float, float]  # [m] the arena's lower-left corner in the map frame

    def to_arena(self, x: float, y: float) -> tuple[float, float]:
        """Map-frame point -> arena frame."""
        return x - self.offset[0], y - self.offset[1]

    def to_map(self, x: float, y: float) -> tuple[float, float]:
        """Arena-frame point -> map frame."""
        return x + self.offset[0], y + self.offset[1]


def load_map(path: str | Path) -> OccupancyMap:
    """A map_server YAML file and its image -> ``OccupancyMap``; ``ScenarioError`` if unusable."""
    source = str(path)
    yaml_path = Path(path)
    try:
        text = yaml_path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(source, "", "map file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(source, "", f"cannot read: {e}") from None
    data = parse_yaml(text, source, ScenarioError)
    if not isinstance(data, dict):
        raise ScenarioError(
            source, "", "expected a map_server YAML mapping (image, resolution, ...)"
        )
    for key in ("image", "resolution", "origin"):
        if key not in data:
            raise ScenarioError(source, key, "missing required key")
    unknown = sorted(set(map(str, data)) - _KEYS)
    if unknown:
        raise ScenarioError(
            source, unknown[0], f"unknown key (allowed: {', '.join(sorted(_KEYS))})"
        )
    resolution = _number(data["resolution"], source, "resolution")
    if resolution <= 0:
        raise ScenarioError(source, "resolution", f"must be positive, got {resolution:g}")
    origin = data["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise ScenarioError(source, "origin", "expected [x, y, yaw]")
    origin = tuple(_number(v, source, f"origin[{i}]") for i, v in enumerate(origin))
    occupied = _number(data.get("occupied_thresh", 0.65), source, "occupied_thresh")
    free = _number(data.get("free_thresh", 0.196), source, "free_thresh")
    if not 0.0 <= free < occupied <= 1.0:
        raise ScenarioError(source, "free_thresh", "need 0 <= free_thresh < occupied_thresh <= 1")
    mode = data.get("mode", "trinary")
    if mode not in MODES:
        raise ScenarioError(source, "mode", f"must be one of {', '.join(MODES)}, got {mode!r}")
    negate = data.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise ScenarioError(source, "negate", f"must be 0 or 1, got {negate!r}")
    image = yaml_path.parent / str(data["image"])
    pixels = _read_image(image, source)
    cells = pixels_to_cells(pixels, mode=mode, negate=bool(negate), occupied=occupied, free=free)
    return OccupancyMap(resolution, origin, cells, source)


def _number(value, source: str, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ScenarioError(source, key, f"expected a finite number, got {value!r}")
    return float(value)


def _read_image(path: Path, source: str) -> np.ndarray:
    """Grey levels (uint8, top row first) of a PGM/PNG map image."""
    try:
        with Image.open(path) as img:
            grey = np.asarray(img.convert("L"), dtype=np.uint8)
    except FileNotFoundError:
        raise ScenarioError(source, "image", f"{path}: image file not found") from None
    except (OSError, UnidentifiedImageError, ValueError) as e:
        raise ScenarioError(source, "image", f"{path}: not a readable image: {e}") from None
    if grey.ndim != 2 or grey.size == 0:
        raise ScenarioError(source, "image", f"{path}: empty image")
    return grey


def pixels_to_cells(
    pixels: np.ndarray, *, mode: str = "trinary", negate: bool = False,
    occupied: float = 0.65, free: float = 0.196,
) -> np.ndarray:  # fmt: skip
    """Grey levels (top row first) -> occupancy cells (row 0 at the bottom), as map_server does.

    ``p = (255 - value) / 255`` (``value / 255`` with ``negate``): dark is occupied. trinary:
    ``p > occupied`` -> 100, ``p < free`` -> 0, else -1; scale: between those, 99 * (p - free) /
    (occupied - free); raw: the value itself where it is 0..100, else -1.
    """
    values = np.asarray(pixels, dtype=np.float64)[::-1]
    if mode == "raw":
        return np.where(values <= 100, values, UNKNOWN).astype(np.int8)
    p = values / 255.0 if negate else (255.0 - values) / 255.0
    cells = np.full(values.shape, UNKNOWN, dtype=np.int8)
    cells[p > occupied] = OCCUPIED
    cells[p < free] = FREE
    if mode == "scale":
        between = (p >= free) & (p <= occupied)
        cells[between] = np.round(99.0 * (p[between] - free) / (occupied - free)).astype(np.int8)
    return cells


def occupied_boxes(cells: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Occupied cells as rectangles ``(row0, col0, rows, cols)``: runs per row, merged downwards."""
    occ = np.asarray(cells) >= OCCUPIED_AT
    open_runs: dict[tuple[int, int], list[int]] = {}  # (col0, cols) -> [row0, rows]
    boxes = []
    for row in range(occ.shape[0]):
        runs = _runs(occ[row])
        for key in list(open_runs):
            if key not in runs:
                row0, rows = open_runs.pop(key)
                boxes.append((row0, key[0], rows, key[1]))
        for key in runs:
            if key in open_runs:
                open_runs[key][1] += 1
            else:
                open_runs[key] = [row, 1]
    boxes.extend((row0, key[0], rows, key[1]) for key, (row0, rows) in open_runs.items())
    return sorted(boxes)


def _runs(row: np.ndarray) -> set[tuple[int, int]]:
    padded = np.concatenate([[False], row, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return {(int(a), int(b - a)) for a, b in zip(edges[::2], edges[1::2], strict=True)}


def world_from_map(
    grid: OccupancyMap,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
    goal: tuple[float, float] | None = None,
    *,
    name: str | None = None,
    max_steps: int = 500,
) -> MapWorld:
    """The map as a ``Scenario`` (see the module doc); ``start``/``goal`` are in the map frame.

    The goal defaults to the start (a mission then waits for one, e.g. from ``goal_pose``).
    ``ScenarioError`` for a rotated origin, a map with no known cell, or a start outside it.
    """
    source = grid.source
    if abs(grid.origin[2]) > 1e-9:
        raise ScenarioError(source, "origin", "a rotated map origin (yaw != 0) is not supported")
    known_rows, known_cols = np.nonzero(grid.cells >= 0)
    if known_rows.size == 0:
        raise ScenarioError(source, "image", "the map has no known (free or occupied) cell")
    res = grid.resolution
    ox, oy = grid.origin[0], grid.origin[1]
    r0, r1 = int(known_rows.min()), int(known_rows.max()) + 1
    c0, c1 = int(known_cols.min()), int(known_cols.max()) + 1
    x0, y0 = ox + c0 * res, oy + r0 * res
    width, height = (c1 - c0) * res, (r1 - r0) * res
    boxes = tuple(
        Box(
            x=ox + (col + cols / 2) * res - x0,
            y=oy + (row + rows / 2) * res - y0,
            length=cols * res,
            width=rows * res,
        )  # fmt: skip
        for row, col, rows, cols in occupied_boxes(grid.cells)
    )
    sx, sy = start[0] - x0, start[1] - y0
    if not (0.0 < sx < width and 0.0 < sy < height):
        raise ScenarioError(
            source, "start",
            f"the start ({start[0]:.2f}, {start[1]:.2f}) m lies outside the map's known area "
            f"x {x0:.2f}..{x0 + width:.2f}, y {y0:.2f}..{y0 + height:.2f} m",
        )  # fmt: skip
    gx, gy = (start[0], start[1]) if goal is None else goal
    scenario = Scenario(
        name=name or Path(source).stem, width=width, height=height,
        robot=(sx, sy, float(start[2])), goal=(gx - x0, gy - y0), obstacles=boxes,
        max_steps=max_steps, description=f"the ROS map {source}", source=source,
    )  # fmt: skip
    return MapWorld(scenario, (x0, y0))
