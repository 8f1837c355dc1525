"""The global planner the twin runs each control cycle: a path on the map, a subgoal along it.

:class:`GlobalPlanner` holds the clearance of the latest occupancy mask (see
:mod:`twinnav.planning.grid`), plans with :func:`twinnav.planning.astar.plan_on_grid` and, each
cycle, :meth:`GlobalPlanner.step` returns the subgoal the policy should drive to:

* the goal itself when it is in line of sight (the straight segment keeps the inflation, or the
  robot's own clearance if that is smaller);
* else the farthest point within ``subgoal_distance`` along the path that is in line of sight.

It replans (reason in :attr:`PlannerStep.replanned`) when there is no path yet or the goal moved
(``"new"``), the rest of the path is no longer clear on the present map (``"blocked"``), the
robot is more than ``off_path_distance`` from the path (``"off-path"``), or the map changed and
``replan_interval`` has passed since the last plan (``"map"``: a shorter way may have opened).
A new map (:meth:`GlobalPlanner.set_map`) is only stored; its clearance (a distance transform,
about 1.5 ms at 30,000 cells) is computed when a replan is due anyway, when there is no path,
or at most every ``map_interval``, so a map that changes every sweep costs one transform every
few cycles. Time is the caller's clock (simulated or ROS time), so seeded runs replan identically.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twinnav.planning.astar import Point, plan_on_grid
from twinnav.planning.grid import GridSpec, clearance_from_mask, segment_min


@dataclass(frozen=True, slots=True)
class PlannerConfig:
    """Distances [m] and times [s] of :class:`GlobalPlanner`."""

    collision_distance: float = 0.7  # the robot's collision distance (the paper's Husky)
    margin: float = 0.1  # inflation = collision distance + margin
    subgoal_distance: float = 3.0  # how far along the path the subgoal lies
    off_path_distance: float = 1.0  # farther than this from the path: replan
    replan_interval: float = 1.0  # [s] least time between replans for a mere map change
    map_interval: float = 0.3  # [s] least time between folding in new maps (blocked checks)

    def __post_init__(self):
        if not (self.collision_distance > 0 and self.margin >= 0 and self.subgoal_distance > 0
                and self.off_path_distance > 0 and self.replan_interval >= 0
                and self.map_interval >= 0):  # fmt: skip
            raise ValueError(f"PlannerConfig: distances must be positive, got {self}")

    @property
    def inflation(self) -> float:
        return self.collision_distance + self.margin


@dataclass(frozen=True, slots=True)
class PlannerStep:
    """One cycle's answer: the subgoal (None: no path, the caller keeps the goal and decides),
    the path [m] from the plan's start to the goal (None when there is none), and why it
    replanned this cycle ("" when it did not)."""

    subgoal: Point | None
    path: tuple[Point, ...] | None
    replanned: str


class GlobalPlanner:
    """Plans on an occupancy mask of ``spec``'s grid and hands out subgoals (module docstring)."""

    def __init__(self, spec: GridSpec, config: PlannerConfig | None = None):
        self.spec = spec
        self.config = config or PlannerConfig()
        self.need = self.config.inflation + 0.5 * math.sqrt(2.0) * spec.resolution
        self.clear = clearance_from_mask(np.zeros(spec.shape, dtype=bool), spec)
        self.path: tuple[Point, ...] | None = None
        self._goal: Point | None = None
        self._map_changed = False
        self._planned_at = -math.inf
        self._pending: np.ndarray | None = None
        self._folded_at = -math.inf

    def set_map(self, occupied: np.ndarray) -> None:
        """Take a new occupancy mask (ny, nx) when it changed; stored, folded in when needed."""
        if occupied.shape != self.spec.shape:
            raise ValueError(
                f"mask shape {occupied.shape} does not match the grid {self.spec.shape}"
            )
        self._pending = np.array(occupied, dtype=bool)

    def clearance(self) -> np.ndarray:
        """The clearance grid [m] of the latest map (folding in a stored one now)."""
        self._fold(self._folded_at)
        return self.clear

    def plan(self, start: Point, goal: Point) -> tuple[Point, ...] | None:
        """Plan from ``start`` to ``goal`` on the latest map and keep the result."""
        self._fold(self._folded_at)
        path = plan_on_grid(self.clear, self.spec, start, goal, self.need)
        self.path = None if path is None else tuple(path)
        self._goal = (float(goal[0]), float(goal[1]))
        self._map_changed = False
        return self.path

    def mark_planned(self, now: float) -> None:
        """A plan made with :meth:`plan` counts as made at ``now`` (for ``replan_interval``)."""
        self._planned_at = now

    def step(self, pos: Point, goal: Point, now: float) -> PlannerStep:
        """Replan if needed, then choose the subgoal for a robot at ``pos`` [m] at time ``now``."""
        due = self._route_reason(pos, goal) or self.path is None
        if self._pending is not None and (due or now - self._folded_at >= self.config.map_interval):
            self._fold(now)
        reason = self.replan_reason(pos, goal, now)
        if reason:
            self._planned_at = now
            self.plan(pos, goal)
        if self.path is None:
            return PlannerStep(None, None, reason)
        return PlannerStep(self.subgoal(pos), self.path, reason)

    def replan_reason(self, pos: Point, goal: Point, now: float) -> str:
        """Why a plan is needed now on the folded-in map ("" when the present path stands)."""
        route = self._route_reason(pos, goal)
        if route:
            return route
        if self.path is None:  # no way last time: try again when the map has changed
            return "map" if self._map_changed else ""
        if self._map_changed:
            i, proj, _ = self._project(pos)
            rest = (proj, *self.path[i + 1 :])
            if not self._clear_between(rest, self._floor(pos)):
                return "blocked"
            if now - self._planned_at >= self.config.replan_interval:
                return "map"
        return ""

    def subgoal(self, pos: Point) -> Point:
        """The goal when in sight, else the farthest visible point within ``subgoal_distance``
        along the path from the robot's projection onto it."""
        assert self.path is not None
        goal = self.path[-1]
        floor = self._floor(pos)
        if self._sees(pos, goal, floor):
            return goal
        i, proj, _ = self._project(pos)
        best = self.path[i + 1]
        step = self.spec.resolution
        travelled, here = 0.0, proj
        for nxt in self.path[i + 1 :]:
            seg = math.dist(here, nxt)
            k = 1
            while k * step <= seg and travelled + k * step <= self.config.subgoal_distance:
                t = k * step / seg
                p = (here[0] + t * (nxt[0] - here[0]), here[1] + t * (nxt[1] - here[1]))
                if self._sees(pos, p, floor):
                    best = p
                k += 1
            travelled += seg
            if travelled > self.config.subgoal_distance:
                break
            if self._sees(pos, nxt, floor):
                best = nxt
            here = nxt
        return (float(best[0]), float(best[1]))

    # ----------------------------------------------------------------------------------------

    def _route_reason(self, pos: Point, goal: Point) -> str:
        """A replan that does not depend on the map: a new goal, or the robot off the path."""
        if self._goal is None or math.dist(self._goal, goal) > 1e-6:
            return "new"
        if self.path is not None and self._project(pos)[2] > self.config.off_path_distance:
            return "off-path"
        return ""

    def _fold(self, now: float) -> None:
        if self._pending is not None:
            self.clear = clearance_from_mask(self._pending, self.spec)
            self._pending = None
            self._map_changed = True
            self._folded_at = now

    def _floor(self, pos: Point) -> float:
        """Clearance a straight segment from the robot must keep: the inflation, or the robot's
        own clearance when it already stands inside the inflation."""
        r, c = self.spec.cell(*pos)
        return min(self.need, float(self.clear[r, c])) - 1e-9

    def _sees(self, a: Point, b: Point, floor: float) -> bool:
        res = self.spec.resolution
        return segment_min(self.clear, a[0] / res, a[1] / res, b[0] / res, b[1] / res) >= floor

    def _clear_between(self, pts, floor: float) -> bool:
        return all(self._sees(a, b, floor) for a, b in zip(pts[:-1], pts[1:], strict=True))

    def _project(self, pos: Point) -> tuple[int, Point, float]:
        """Index of the path segment nearest ``pos``, the nearest point on it, and the distance."""
        p = np.asarray(self.path, dtype=np.float64)
        a, b = p[:-1], p[1:]
        ab = b - a
        denom = np.maximum((ab * ab).sum(1), 1e-12)
        t = np.clip(((np.asarray(pos) - a) * ab).sum(1) / denom, 0.0, 1.0)
        q = a + t[:, None] * ab
        d = np.hypot(q[:, 0] - pos[0], q[:, 1] - pos[1])
        i = int(np.argmin(d))
        return i, (float(q[i, 0]), float(q[i, 1])), float(d[i])
