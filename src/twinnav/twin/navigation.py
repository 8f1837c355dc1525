"""Per-mission navigation of the twin: the remembered map, the global planner, the subgoal.

:class:`Navigator` is called once per control cycle of a twin method with ``planner = "astar"``
(``TwinSettings.planner``). It folds the scan into the :class:`OccupancyMap` from the pose the
scan was taken at (returns on moving tracks are not remembered), hands the changed map to the
:class:`GlobalPlanner`, and returns a :class:`NavStep`: the subgoal the policy drives to (the
real goal when it is in sight, or when there is no path), the path, the map's boxes for the
mirrored world (bounded, nearest first, so a U stays closed when out of view) and the progress
measure for the safety check's no-progress rule (the length of the path to the goal, not the
straight-line distance). docs/PLANNER.md describes the map and the planner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twinnav.planning import GlobalPlanner, PlannerConfig, PlannerStep
from twinnav.robots.base import Scan
from twinnav.sim.scenario import Box
from twinnav.twin.occupancy import OccupancyConfig, OccupancyMap, moving_returns

PLANNERS = ("none", "astar")
MIRROR_BOXES = 120  # at most this many map boxes go into the mirrored world ...
MIRROR_RANGE = 14.0  # [m] ... those whose nearest point lies within this of the robot
# [m/s] a compact track this fast is treated as a mover for the map before it is confirmed
MOVER_SPEED = 0.3
MOVER_RADIUS = 0.6  # [m] the largest track radius counted as a possible mover
# A confirmed mover larger than MOVER_RADIUS (whose returns the map folds in) with a cell the
# map holds occupied this near its centre (a share of its radius) is the map's (Navigator.unmapped)
CORE_SHARE = 0.5
# A real lidar has spurious returns (dust; the ``default`` reality: 0.5 % of the beams) at random
# ranges: one hit must not make a cell occupied. Two sweeps' hits on the same cell do.
MAP_CONFIG = OccupancyConfig(occupied_above=1.2)
# [m] A subgoal nearer than this (line of sight is short inside a dense field) is moved on along
# the path: a policy trained to reach far goals dithers, even reverses, at a goal close by.
MIN_SUBGOAL = 1.5
# [m] The path keeps this beyond the clearance rule of the safety check (1.0 m by default): a
# path that grazes obstacles at the collision distance would halt the robot at every pass.
PATH_MARGIN = 0.05
# A way that keeps the clearance rule but is much longer than the tight planner's (a detour
# round a field whose passages are a little under 2.24 m) is not taken: the tight way is, where
# the clearance-keeping path is longer than DETOUR_RATIO x the tight one plus DETOUR_SLACK. A
# passage at the edge of the wide inflation opens and closes with every sweep's noise, and the
# robot turned back and forth between the two ways (test-dense seed 0). Back to the wide way
# only once it is at most BACK_SLACK longer than the tight one.
DETOUR_RATIO = 1.25
DETOUR_SLACK = 2.0  # [m]
BACK_SLACK = 1.0  # [m]
# The planners' clearance is to an occupied cell's nearest corner (half a cell diagonal nearer
# than its centre), the mirror's (and so the look-ahead's) to the cell's centre, where a return
# lies on average. Where neither planner finds a way, the centred planner's margin is the tight
# one's less this share of a cell: the look-ahead's floor, as the mirror measures it.
CENTRE_SHARE = 0.5 * math.sqrt(2.0)


def is_mover(t) -> bool:
    """A track the map must not remember: moving, or fast and compact before it is confirmed."""
    return bool(t.is_moving or (math.hypot(t.vx, t.vy) > MOVER_SPEED and t.radius < MOVER_RADIUS))


def _return_cells(pose, scan: Scan, flags: np.ndarray, res: float) -> list[Box]:
    """The grid cells (boxes shrunk to their centres, as the map's) holding flagged returns."""
    r = np.asarray(scan.ranges, dtype=np.float64)
    keep = flags & np.isfinite(r)
    if not keep.any():
        return []
    a = np.asarray(scan.angles, dtype=np.float64)[keep] + pose[2]
    px, py = pose[0] + np.cos(a) * r[keep], pose[1] + np.sin(a) * r[keep]
    cells = {(math.floor(x / res), math.floor(y / res)) for x, y in zip(px, py, strict=True)}
    side = 0.02  # [m] one cell shrunk to its centre, as the map's boxes are (Navigator.boxes)
    return [Box((i + 0.5) * res, (j + 0.5) * res, side, side, 0.0) for i, j in sorted(cells)]


def split_method(name: str) -> tuple[str, str]:
    """``"td3dt+astar"`` -> ``("td3dt", "astar")``; a plain name keeps planner ``"none"``."""
    base, _, planner = str(name).partition("+")
    planner = planner or "none"
    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {PLANNERS}, got {planner!r} in {name!r}")
    return base, planner


def method_name(method: str, planner: str) -> str:
    """The report's name of a method run with a planner: ``td3dt`` or ``td3dt+astar``."""
    return method if planner in ("none", "", None) else f"{method}+{planner}"


@dataclass(frozen=True)
class NavStep:
    """One cycle's navigation: where the policy drives, why, and what the mirror adds."""

    subgoal: tuple[float, float]  # the policy's goal this cycle [m]
    path: tuple[tuple[float, float], ...] | None  # the planned path to the real goal
    replanned: str  # the planner's reason ("" when it kept the path)
    progress: float  # [m] remaining path length to the goal (straight line without a path)
    boxes: tuple[Box, ...]  # the remembered map's obstacles near the robot, for the mirror


class Navigator:
    """The remembered map and the planner of one mission in a ``width`` x ``height`` arena; the
    path keeps ``keep_clearance`` (the safety check's clearance rule) plus PATH_MARGIN, at least
    ``collision_distance`` plus 0.1 m; where no such path exists, a second planner (``tight``)
    looks for one that keeps only the collision distance plus 0.1 m, and where that finds none
    either, a third (``centred``) the same to the occupied cells' centres."""

    def __init__(
        self,
        width: float,
        height: float,
        goal: tuple[float, float],
        collision_distance: float,
        keep_clearance: float = 1.0,
        *,
        map_config: OccupancyConfig | None = None,
        planner_config: PlannerConfig | None = None,
        max_boxes: int = MIRROR_BOXES,
        box_range: float = MIRROR_RANGE,
    ):
        self.goal = (float(goal[0]), float(goal[1]))
        self.map = OccupancyMap(width, height, map_config or MAP_CONFIG)
        margin = max(0.1, keep_clearance + PATH_MARGIN - collision_distance)
        cfg = planner_config or PlannerConfig(collision_distance=collision_distance, margin=margin)
        self.planner = GlobalPlanner(self.map.spec, cfg)
        # where no way keeps the clearance rule (a dense field, a narrow door): the planner's own
        # inflation, the collision distance plus 0.1 m; the look-ahead still guards every step
        tight = PlannerConfig(collision_distance=collision_distance, margin=0.1)
        self.tight = GlobalPlanner(self.map.spec, tight) if tight.margin < cfg.margin else None
        # where not even that way exists on the map's cells: the same floor measured as the
        # mirror measures it, to the occupied cells' centres (CENTRE_SHARE); a wall face's
        # returns spill into the cell before it, and a 2 m corridor the robot stands in the
        # middle of read as closed to the tight planner a metre ahead of it
        res = self.map.spec.resolution
        centred = PlannerConfig(collision_distance=collision_distance,
                                margin=max(0.0, tight.margin - CENTRE_SHARE * res))  # fmt: skip
        self.centred = GlobalPlanner(self.map.spec, centred) if self.tight is not None else None
        self._active = self.planner
        self.max_boxes, self.box_range = int(max_boxes), float(box_range)
        self._rects = np.empty((0, 4))  # the map's boxes (x, y, length, width), shrunk
        self._boxes_version = -1
        self.replans = 0
        self.last: NavStep | None = None
        self._transient: list[Box] = []  # this sweep's cells of unconfirmed fast tracks

    def observe(self, scan: Scan, pose: tuple[float, float, float], tracks) -> bool:
        """Fold ``scan`` taken at ``pose`` (map frame) into the map; returns whether it changed.
        Returns on moving tracks (and on fast compact ones not yet confirmed) are not marked."""
        movers = [(t.x, t.y, t.radius) for t in tracks if is_mover(t)]
        flags = moving_returns(pose, scan.angles, scan.ranges, movers) if movers else None
        # returns of fast tracks not confirmed as moving: neither remembered nor fitted (a wall
        # end whose seen part slides looks fast, and its fitted box overshoots the wall); the
        # mirror gets them this cycle as the cells they fell in
        maybe = [(t.x, t.y, t.radius) for t in tracks if is_mover(t) and not t.is_moving]
        self._transient = []
        if maybe:
            seen = moving_returns(pose, scan.angles, scan.ranges, maybe)
            self._transient = _return_cells(pose, scan, seen, self.map.spec.resolution)
        changed = self.map.update(
            pose, scan.angles, scan.ranges, scan.range_max, scan.range_min, flags
        )
        if changed:
            self.planner.set_map(self.map.occupied())
            for fallback in (self.tight, self.centred):
                if fallback is not None:
                    fallback.set_map(self.map.occupied())
        return changed

    def unmapped(self, tracks) -> list:
        """The tracks the mirror takes beside the map's boxes: the confirmed movers. Static
        tracks are left out, the map holds what they saw cell by cell, where a fitted shape can
        be far off; fast tracks not yet confirmed come as the cells of their returns (in
        :attr:`NavStep.boxes`). So is a "mover" larger than ``MOVER_RADIUS``, whose returns
        the map folds in as static, with a cell the map holds occupied within ``CORE_SHARE`` of
        its radius of its centre: the circle fitted to a long wall end whose seen part slides
        sits on the wall (and its motion can pass the free-space test where beams graze the
        corner); the mirror would have it twice, once moving into the free space beside it. A
        person-sized mover is always mirrored: a walker's own returns from before it was
        confirmed can leave cells under it."""
        return [t for t in tracks if t.is_moving and not self._on_the_map(t)]

    def _on_the_map(self, t) -> bool:
        """Is ``t`` larger than ``MOVER_RADIUS`` and does the map hold a cell occupied within
        ``CORE_SHARE`` of its radius of its centre?"""
        if float(t.radius) <= MOVER_RADIUS:
            return False
        reach = CORE_SHARE * float(t.radius)
        spec = self.map.spec
        r0, c0 = spec.cell(t.x - reach, t.y - reach)
        r1, c1 = spec.cell(t.x + reach, t.y + reach)
        window = self.map.occupied()[r0 : r1 + 1, c0 : c1 + 1]
        if not window.any():
            return False
        rows, cols = np.nonzero(window)
        res = spec.resolution
        dx = (c0 + cols + 0.5) * res - t.x
        dy = (r0 + rows + 0.5) * res - t.y
        return bool((np.hypot(dx, dy) <= reach).any())

    def step(self, pos: tuple[float, float], now: float) -> NavStep:
        """The subgoal, path and mirror boxes for a robot at ``pos`` [m] at time ``now`` [s]."""
        here = (float(pos[0]), float(pos[1]))
        ps = self.planner.step(here, self.goal, now)
        if self.tight is None:
            self._active = self.planner
        else:
            ps = self._choose(here, ps, now)
        if ps.replanned:
            self.replans += 1
        if ps.path is None or ps.subgoal is None:
            subgoal, progress = self.goal, math.dist(pos, self.goal)
        else:
            subgoal, progress = self._far_enough(here, ps.subgoal), self.remaining(pos)
        boxes = tuple(self.boxes(pos)) + tuple(self._transient)
        self.last = NavStep(subgoal, ps.path, ps.replanned, progress, boxes)
        return self.last

    def _choose(self, here: tuple[float, float], ps: PlannerStep, now: float) -> PlannerStep:
        """The wide planner's step ``ps``, or the tight one's: where the wide has no path, or
        where its path is a detour against the tight one's (judged whenever either replans;
        DETOUR_RATIO, DETOUR_SLACK, BACK_SLACK). The tight planner runs each cycle only while
        it is the one driven on; else it plans only when the wide one replans. Where neither
        has a way, the centred planner's step (CENTRE_SHARE), until one of them has one."""
        tight = self.tight
        if ps.path is None:
            self._active = tight
            pt = tight.step(here, self.goal, now)
            if pt.path is None and self.centred is not None:
                self._active = self.centred  # no way on the cells' corners: on their centres
                return self.centred.step(here, self.goal, now)
            return pt
        if self._active is not self.planner:  # the wide planner has a way again
            self._active = tight
        if self._active is tight:
            pt = tight.step(here, self.goal, now)
            if pt.path is None:
                self._active = self.planner
                return ps
            if (ps.replanned or pt.replanned) and not self._detour(here, BACK_SLACK, 1.0):
                self._active = self.planner
                return PlannerStep(ps.subgoal, ps.path, ps.replanned or pt.replanned)
            return PlannerStep(pt.subgoal, pt.path, pt.replanned or ps.replanned)
        if not ps.replanned:
            return ps
        if tight.plan(here, self.goal) is None or not self._detour(here, DETOUR_SLACK,
                                                                   DETOUR_RATIO):  # fmt: skip
            return ps
        self._active = tight
        tight.mark_planned(now)
        return PlannerStep(tight.subgoal(here), tight.path, f"{ps.replanned}, detour")

    def _detour(self, here: tuple[float, float], slack: float, ratio: float) -> bool:
        """Is the wide planner's way longer than ``ratio`` x the tight one's plus ``slack``?"""
        wide = self._length(self.planner, here)
        return wide > ratio * self._length(self.tight, here) + slack

    def _far_enough(self, pos: tuple[float, float], subgoal: tuple[float, float]):
        """``subgoal``, or if nearer than MIN_SUBGOAL (and not the goal) the first point along
        the path past the robot's projection that is MIN_SUBGOAL away (the goal at the latest)."""
        if math.dist(pos, subgoal) >= MIN_SUBGOAL or math.dist(subgoal, self.goal) < 1e-6:
            return subgoal
        path = self._active.path
        i, here, _ = self._active._project(pos)
        for nxt in path[i + 1 :]:
            seg = math.dist(here, nxt)
            for k in range(1, int(seg / 0.1) + 1):
                t = k * 0.1 / seg
                p = (here[0] + t * (nxt[0] - here[0]), here[1] + t * (nxt[1] - here[1]))
                if math.dist(pos, p) >= MIN_SUBGOAL:
                    return p
            here = nxt
        return self.goal

    def remaining(self, pos: tuple[float, float]) -> float:
        """[m] from ``pos`` to its projection on the path, then along the path to its end."""
        return self._length(self._active, pos)

    def _length(self, planner: GlobalPlanner, pos: tuple[float, float]) -> float:
        """[m] :meth:`remaining` along ``planner``'s path."""
        path = planner.path
        if not path:
            return math.dist(pos, self.goal)
        i, proj, off = planner._project((float(pos[0]), float(pos[1])))
        rest = (proj, *path[i + 1 :])
        return off + sum(math.dist(a, b) for a, b in zip(rest[:-1], rest[1:], strict=True))

    def boxes(self, pos: tuple[float, float]) -> list[Box]:
        """The map's occupied cells as boxes shrunk to their cells' centres (a return lies
        somewhere in its cell: this halves the quantisation), nearest ``max_boxes`` within
        ``box_range`` of ``pos``."""
        if self._boxes_version != self.map.version:  # arrays, not objects: it changes often
            rects = self.map.rects(10 * self.max_boxes)
            rects[:, 2:] = np.maximum(rects[:, 2:] - self.map.spec.resolution, 0.02)
            self._rects = rects
            self._boxes_version = self.map.version
        rects = self._rects
        if len(rects) == 0:
            return []
        off = np.abs(rects[:, :2] - np.asarray(pos, dtype=np.float64))
        gap = np.maximum(off - rects[:, 2:] / 2, 0.0)
        d = np.hypot(gap[:, 0], gap[:, 1])
        order = np.argsort(d, kind="stable")
        order = order[d[order] <= self.box_range][: self.max_boxes]
        return [Box(*(float(v) for v in rects[k]), 0.0) for k in order]
