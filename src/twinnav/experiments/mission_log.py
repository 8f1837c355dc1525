"""A mission into a run log: what the twin saw and did each cycle, and what happened in between.

``MissionLog`` is fed the runtime's ``on_cycle(runtime, verdict)``. On the first cycle it starts
the mission on the log's timeline (the wall clock now, minus the mission clock) and hooks into
the runtime:

- the mode machine's transitions: ``/twin/mode`` and ``/twin/events`` as each change happens,
  RETRAINING and HUMAN included (nothing else is logged while a retraining runs), DONE too;
- ``on_retrain_status`` (chained, the previous hook still called): ``/twin/retraining`` at each
  episode's end, and the runtime's record of the retraining when it ends;
- the human's ``command``: each command given is logged on ``/twin/teleop``, and the
  operator's plan (a ``path`` attribute, if it has one) on ``/twin/path``; the human's
  ``notify`` and the retraining status: the virtual robot on ``/twin/virtual_pose``.

While a retraining runs the mission clock stands still (the runtime adds the retraining's wall
time when it ends), so messages then are stamped with the clock at the halt plus the wall time
since. Each cycle logs scan and odometry (when new), the command, the mirrored obstacles, the
mode, the twin's clearance, the look-ahead, the runtime's watch events (``rt.events``, if it
keeps them), the walls and goal (``/twin/world``: on the first cycle, when they change and every
``WORLD_PERIOD``), and a remembered map (``/twin/map``) from ``grid(runtime)`` when one is
given, else from the runtime's ``occupancy`` (a ``twin.occupancy.OccupancyMap``) if it has one.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from twinnav.twin.modes import Mode, Transition

log = logging.getLogger(__name__)

RETRAINING_MODES = (Mode.RETRAINING, Mode.HUMAN)
# Walls, goal and map are logged again this often [s, mission clock]: a seek shows them at once.
WORLD_PERIOD = 5.0
# A scan or odometry stamped more than this before the cycle is stamped this old in the log.
MAX_AGE = 1.0  # [s]


class MissionLog:
    """Logs one mission into ``runlog`` (a ``twinnav.runlog.RunLog``); see the module docstring.

    ``grid(runtime)`` may return None or a map: an ``OccupancyMap``, an object with ``cells``,
    ``resolution`` [m] and ``origin`` (x, y[, yaw]), or such a tuple (see
    ``markers.occupancy_grid``); it is logged when its ``version`` changes, and every
    ``WORLD_PERIOD``.
    ``plan(runtime)`` may return None or (x, y) points [m] in ``odom``; default: the human
    operator's ``path`` while a human may steer.
    """

    def __init__(
        self,
        runlog,
        name: str = "",
        grid: Callable[[Any], Any] | None = None,
        plan: Callable[[Any], Any] | None = None,
    ):
        self.runlog = runlog
        self.name = name
        self._grid = grid
        self._plan = plan or _operator_plan
        self._rt = None
        self._retrain_start: tuple[float, float] | None = None  # mission clock, monotonic
        self._scan = self._odom = None  # the last ones logged (logged again only when new)
        self._world: tuple | None = None
        self._world_at = -math.inf
        self._grid_seen: tuple[int, int] | None = None
        self._grid_at = -math.inf
        self._events = 0
        self._retrainings = 0  # finished retrainings logged
        self._plan_last: list | None = None
        self._undo: list[Callable[[], None]] = []
        self.runlog.start_mission()  # the eval command logs the mission's name at time 0

    # -- time ---------------------------------------------------------------------------------

    def now(self, rt) -> float:
        """The mission clock [s]; during a retraining, the halt's time plus the wall time since."""
        start = self._retrain_start
        if start is None:
            return float(rt.clock)
        return max(float(rt.clock), start[0] + time.monotonic() - start[1])

    # -- hooks --------------------------------------------------------------------------------

    def on_cycle(self, rt, verdict) -> None:
        """Log this cycle (and attach to ``rt`` on the first, if ``attach`` was not called)."""
        if self._rt is not rt:
            self.attach(rt)
        t = float(rt.clock)
        rl = self.runlog
        age = _age(rt)
        if rt.last_scan is not None and rt.last_scan is not self._scan:
            self._scan = rt.last_scan
            rl.scan(rt.last_scan, stamp=max(0.0, t + age(rt.last_scan.stamp)))
        if rt.last_odom is not None and rt.last_odom is not self._odom:
            self._odom = rt.last_odom
            rl.odometry(rt.last_odom, stamp=max(0.0, t + age(rt.last_odom.stamp)))
        rl.command(rt.command[0], rt.command[1], t)
        if rt.settings.method != "td3":
            static, boxes, moving = rt.twin.obstacles()
            xy = (rt.last_odom.x, rt.last_odom.y) if rt.last_odom else None
            rl.obstacles(static + boxes + moving, t, robot_xy=xy)
        rl.mode(str(rt.modes.mode), t)
        clearance = getattr(rt.twin, "clearance", None) if rt.settings.method != "td3" else None
        if isinstance(clearance, int | float) and math.isfinite(clearance):
            rl.clearance(clearance, t)  # td3 drives without the twin: no clearance there
        if verdict is not None and verdict.path:
            rl.path(verdict.path, t)
        nav = getattr(getattr(rt, "navigator", None), "last", None)  # the twin's own plan
        if nav is not None and nav.path and list(nav.path) != self._plan_last:
            rl.plan(nav.path, t)
            self._plan_last = list(nav.path)
        events = getattr(rt, "events", None)
        if isinstance(events, list):
            for event in events[self._events :]:
                rl.event(event if isinstance(event, dict) else {"event": str(event)}, t)
            self._events = len(events)
        self._log_world(rt, t)
        self._log_grid(rt, t)

    def attach(self, rt) -> None:
        """Follow ``rt`` from now on: best before its first cycle (an ``on_runtime`` hook),
        else on the first ``on_cycle``, which logs what happened before from the runtime's
        records (mode changes and retraining results, but not the human's commands)."""
        self.detach()
        self._rt = rt
        wall = self.runlog.start_mission(time.time() - float(rt.clock))
        self.runlog.event({"event": "mission start", "mission": self.name, "wall_start": wall}, 0)
        for transition in rt.modes.log:  # any before the first cycle, at their own times
            self._log_transition(transition, float(transition.time))
        self._retrainings = 0
        self._log_retrainings(rt)
        rt.modes.subscribe(self._on_transition)  # no unsubscribe: detach() mutes it
        previous = rt.on_retrain_status

        def on_status(status: dict) -> None:
            if self._rt is rt:
                t = self.now(rt)
                self.runlog.retraining(status, t)
                if status.get("pose") is not None:
                    self.runlog.virtual_pose(status["pose"], t)
            if previous is not None:
                previous(status)

        rt.on_retrain_status = on_status

        def restore_status() -> None:
            if rt.on_retrain_status is on_status:
                rt.on_retrain_status = previous

        self._undo.append(restore_status)
        self._tap_human(rt)

    def _tap_human(self, rt) -> None:
        """Log each command the human gives, and the pose of the virtual robot they see (the
        human object stays the same one: its methods are wrapped on the instance)."""
        human = getattr(rt, "human", None)
        if human is None or not callable(getattr(human, "command", None)):
            return
        command, notify = human.command, getattr(human, "notify", None)
        own = dict(getattr(human, "__dict__", {}))  # wrappers someone set before us

        def notified(status: dict):
            if self._rt is rt and isinstance(status, dict) and status.get("pose") is not None:
                if status.get("driver") == "human":
                    self.runlog.virtual_pose(status["pose"], self.now(rt))
            return notify(status)

        def logged(now: float):
            cmd = command(now)
            if self._rt is rt:
                t = self.now(rt)
                if cmd is not None:
                    self.runlog.teleop(float(cmd[0]), float(cmd[1]), t)
                points = self._plan(rt)
                if points and points != self._plan_last:  # a new plan
                    self.runlog.plan(points, t)
                    self._plan_last = list(points)
            return cmd

        try:
            human.command = logged
            if callable(notify):
                human.notify = notified
        except AttributeError:  # a class with slots: no teleop topic
            log.info("run log: cannot follow the commands of %s", type(human).__name__)
            return

        def untap() -> None:
            for name, ours in (("command", logged), ("notify", notified)):
                if human.__dict__.get(name) is ours:
                    if name in own:
                        setattr(human, name, own[name])
                    else:
                        delattr(human, name)

        self._undo.append(untap)

    def finish(self) -> None:
        """Say in the log that the mission stopped before DONE (Ctrl-C, SIGTERM, an error), if
        it did; then ``detach``."""
        rt = self._rt
        if rt is not None and rt.modes.mode != Mode.DONE:
            t = self.now(rt)
            self.runlog.event({"event": "stopped", "mode": str(rt.modes.mode), "time_s": t}, t)
        self.detach()

    def detach(self) -> None:
        """Stop following the runtime (restores its hooks and the human); idempotent."""
        self._rt = None
        self._retrain_start = None
        while self._undo:
            self._undo.pop()()

    def _on_transition(self, tr: Transition) -> None:
        rt = self._rt
        if rt is None:
            return
        entering = tr.target in RETRAINING_MODES and tr.source not in RETRAINING_MODES
        if entering:
            self._retrain_start = (float(tr.time), time.monotonic())
        t = max(float(tr.time), self.now(rt))
        if tr.target not in RETRAINING_MODES:
            self._retrain_start = None
            self._log_retrainings(rt)  # the result of the one that just ended
        self._log_transition(tr, t)
        if tr.target == Mode.DONE:
            self.detach()

    def _log_retrainings(self, rt) -> None:
        """Each finished retraining's result (the runtime's record) not logged yet, on
        ``/twin/retraining`` at its end (halt time + its seconds)."""
        records = getattr(rt, "retrainings", [])
        for record in records[self._retrainings :]:
            done = float(record.get("time_s", 0.0)) + float(record.get("seconds", 0.0))
            self.runlog.retraining({**record, "last_outcome": record.get("result", "")}, done)
        self._retrainings = len(records)

    def _log_transition(self, tr: Transition, t: float) -> None:
        event = {"time_s": tr.time, "from": str(tr.source), "to": str(tr.target)}
        self.runlog.event({**event, "reason": tr.reason}, t)
        self.runlog.mode(str(tr.target), t)
        self.runlog.flush()  # what led to a long retraining survives a kill during it

    # -- world and map ------------------------------------------------------------------------

    def _log_world(self, rt, t: float) -> None:
        twin = rt.twin
        world = (float(twin.width), float(twin.height), tuple(map(float, rt.goal)))
        if world != self._world or t - self._world_at >= WORLD_PERIOD:
            radius = float(getattr(rt.nav, "goal_radius", 0.5))
            self.runlog.world(world[0], world[1], world[2], t, goal_radius=radius)
            self._world, self._world_at = world, t

    def _log_grid(self, rt, t: float) -> None:
        grid = self._grid(rt) if self._grid is not None else getattr(rt, "occupancy", None)
        if grid is None:
            return
        seen = (id(grid), getattr(grid, "version", 0))
        if seen == self._grid_seen and t - self._grid_at < WORLD_PERIOD:
            return
        if isinstance(grid, tuple):
            cells, resolution, origin = grid
        elif hasattr(grid, "log_odds") and hasattr(grid, "spec"):  # twin.occupancy.OccupancyMap
            cells, resolution, origin = map_cells(grid), grid.spec.resolution, (0.0, 0.0)
        else:
            cells, resolution, origin = grid.cells, grid.resolution, grid.origin
        self.runlog.occupancy(cells, resolution, origin, t)
        self._grid_seen, self._grid_at = seen, t


def map_cells(occupancy) -> np.ndarray:
    """An ``OccupancyMap``'s log-odds -> occupancy 0..100 (its probability), -1 where no beam
    has given evidence; rows run along y from the arena's lower-left corner."""
    log_odds = np.asarray(occupancy.log_odds, dtype=np.float64)
    cells = np.rint(100.0 / (1.0 + np.exp(-log_odds))).astype(np.int8)
    cells[log_odds == 0.0] = -1
    return cells


def _age(rt) -> Callable[[float], float]:
    """stamp -> its age against the robot's clock now, in [-MAX_AGE, 0] [s]."""
    try:
        now = float(rt.robot.now())
    except Exception:
        now = math.nan

    def age(stamp: float) -> float:
        a = float(stamp) - now
        return min(0.0, max(-MAX_AGE, a)) if math.isfinite(a) else 0.0

    return age


def _operator_plan(rt):
    """The human operator's planned way (the scripted operator's ``path``), or None."""
    human = getattr(rt, "human", None)
    operator = getattr(human, "operator", human)
    try:
        return getattr(operator, "path", None)
    except Exception:
        return None
