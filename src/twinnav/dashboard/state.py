"""What the dashboard shows, as one JSON-ready dict built from the twin's runtime.

:func:`state_from_runtime` reads a :class:`~twinnav.twin.runtime.TwinRuntime` and returns plain
dicts, lists, floats, ints, strings and ``None`` (no numpy, no ``inf`` or ``nan``: the page's
``JSON.parse`` accepts neither). Call it on the twin's own thread (the ``on_cycle`` callback, a
mode listener, a retraining status, the human's ``notify``): it reads the runtime unlocked.

What one instant cannot tell -- the trail, the control steps so far, the lowest clearance, when
the present retraining began -- a :class:`History` keeps, fed once per control cycle.

State (all lengths [m], angles [rad], world = ``odom`` frame, y up)::

    seq, wall_time            counter of states built, time.time() [s]
    arena [w, h], goal [x, y]
    mode, reason, estop       mode name, why, the emergency stop's reason (None: not stopped)
    badge                     the mode the page shows: HUMAN only while a human may and can
                              drive (a person whose keys are on, or an operator steering now),
                              else RETRAINING in its place
    outcome {...}             once the mission is over (mode DONE): result, mission_time,
                              travel_time, retrainings, human_steps, min_clearance; else None
    robot {x, y, yaw}         the physical robot, from odometry (None before the first)
    scan [[x, y], ...]        the raw scan's finite returns in the world frame, at the odometry
    twin {x, y, yaw, episode, retraining}
                              the virtual robot: at the odometry pose, or while retraining the
                              pose in the retraining world 0 (the one a human may drive)
    obstacles [...]           the twin's mirrored obstacles (the retraining world's while
                              retraining): {kind: circle, x, y, r, near, moving} or
                              {kind: box, points [[x, y] x4], near}; near: surface within
                              NEAR_DISTANCE (1.5 m) of the twin robot -> drawn red, else green
    path [[x, y], ...]        the last look-ahead (the predicted rollout the safety check judged)
    trail [[x, y], ...]       odometry trail
    command [v, omega]        the twist last sent to the physical robot [m/s, rad/s]
    retrain {...}             progress: active, episodes, last_return, last_outcome, successes,
                              updates, seconds; or the last retraining's record when none runs
    metrics {clock, travel_steps, travel_time, retrainings, min_clearance}
    driver                    "agent", "human", "agent (retraining)" or "nobody (halted)"
    human {kind, web, enabled, engaged, steps}
                              the operator, when there is one (None otherwise)
"""

from __future__ import annotations

import itertools
import math
import time
from collections import deque

import numpy as np

from twinnav.dashboard.web_human import WebHuman
from twinnav.human.operators import ScriptedHuman
from twinnav.sim.geometry import surface_distance
from twinnav.sim.render import NEAR_DISTANCE, PoseHistory, wall_distances
from twinnav.sim.scenario import Box
from twinnav.twin.modes import Mode, Transition

TRAIL_POINTS = 2000  # odometry points kept for the trail; older ones fall off (no growth)
TRAIL_SPACING = 0.05  # [m] a new trail point once the robot has moved this far
ROUND = 3  # decimals sent: millimetres, plenty for a screen, keeps messages small
RETRAINING_MODES = (Mode.RETRAINING, Mode.HUMAN)

_seq = itertools.count(1)


class History:
    """The trail, control steps and lowest clearance so far; fed by :meth:`record` each cycle."""

    def __init__(self, max_points: int = TRAIL_POINTS, spacing: float = TRAIL_SPACING):
        self.trail: deque[tuple[float, float]] = deque(maxlen=max_points)
        self.spacing = float(spacing)
        self.steps = 0  # control cycles run (what MissionResult.steps counts)
        self.min_clearance = math.inf  # [m] the twin's, or the raw scan's with method td3
        self.retrain_started: float | None = None  # time.perf_counter() at RETRAINING
        self.poses = PoseHistory()  # recent odometry, to place a scan at its own stamp

    def record(self, runtime) -> None:
        """Call once per control cycle (from ``on_cycle``)."""
        self.steps += 1
        o = runtime.last_odom
        if o is None:
            return
        self.poses.add(o.stamp, (o.x, o.y, o.yaw))
        if not self.trail or math.dist(self.trail[-1], (o.x, o.y)) >= self.spacing:
            self.trail.append((float(o.x), float(o.y)))
        self.min_clearance = min(self.min_clearance, runtime.clearance)

    def on_transition(self, t: Transition) -> None:
        """Mode listener: note when a retraining starts."""
        if t.target == Mode.RETRAINING and t.source not in RETRAINING_MODES:
            self.retrain_started = time.perf_counter()
        elif t.target not in RETRAINING_MODES:
            self.retrain_started = None


def state_from_runtime(runtime, history: History | None = None,
                       view: dict | None = None) -> dict:  # fmt: skip
    """The dashboard's state now (see the module doc).

    ``view``: the retraining's newest status with a ``pose`` (from the human's ``notify`` or the
    retraining's progress callback), shown while the mode is RETRAINING or HUMAN.
    """
    mode = runtime.modes.mode
    retraining = mode in RETRAINING_MODES
    odom = runtime.last_odom
    robot = None if odom is None else _pose(odom.x, odom.y, odom.yaw)

    circles, boxes, moving = runtime.twin.obstacles()
    n_moving = len(moving)
    if retraining and view is not None and "pose" in view:
        x, y, yaw = (float(v) for v in view["pose"][:3])
        twin = {**_pose(x, y, yaw), "episode": view.get("episode"), "retraining": True}
        listed = list(view.get("obstacles", ()))
        # the retraining world lists static circles, boxes, then the moving circles, in the
        # snapshot's order: its last n_moving circles are the moving ones
        flags = [False] * (len(listed) - n_moving) + [True] * n_moving
        obstacles = [_obstacle(ob, x, y, m) for ob, m in zip(listed, flags, strict=True)]
    else:
        x, y, yaw = (odom.x, odom.y, odom.yaw) if odom else (math.nan, math.nan, 0.0)
        twin = None if odom is None else {**_pose(x, y, yaw), "episode": None, "retraining": False}
        obstacles = [_obstacle(ob, x, y, False) for ob in list(circles) + list(boxes)]
        obstacles += [_obstacle(ob, x, y, True) for ob in moving]

    verdict = runtime.last_verdict
    path = [] if verdict is None else [_xy(p) for p in verdict.path]
    human = runtime.human
    teleop = getattr(human, "teleop", None)
    engaged = bool(teleop is not None and teleop.engaged)
    dt = runtime.settings.control_dt
    steps = history.steps if history else None
    metrics = {
        "clock": _f(runtime.clock),
        "travel_steps": steps,
        "travel_time": None if steps is None else _f(steps * dt),
        "retrainings": len(runtime.retrainings),
        "min_clearance": _f(history.min_clearance) if history else None,
        "control_dt": _f(dt),
    }
    return {
        "seq": next(_seq),
        "wall_time": time.time(),
        "arena": [_f(runtime.twin.width), _f(runtime.twin.height)],
        "goal": _xy(runtime.goal),
        "mode": str(mode),
        "badge": _badge(mode, human, teleop),
        "reason": runtime.modes.reason,
        "estop": runtime.estopped,
        "method": runtime.settings.method,
        "robot": robot,
        "scan": _scan_points(runtime.last_scan, odom, history, runtime.twin),
        "twin": twin,
        "obstacles": obstacles,
        "path": path,
        "trail": [_xy(p) for p in history.trail] if history else [],
        "command": [_f(runtime.command[0]), _f(runtime.command[1])],
        "retrain": _retrain_block(runtime, history, retraining),
        "metrics": metrics,
        "driver": _driver(mode, engaged),
        "human": _human_block(runtime, human, teleop),
        "outcome": _outcome(runtime, mode, metrics),
    }


def _badge(mode: Mode, human, teleop) -> str:
    """HUMAN only while a human may drive (keys on) and can (a person at the page or terminal),
    or is steering now (a scripted operator's assist); otherwise the retraining it is."""
    if mode != Mode.HUMAN:
        return str(mode)
    if teleop is None:
        return str(Mode.RETRAINING)
    person = not isinstance(human, ScriptedHuman)
    can = teleop.engaged or (person and teleop.enabled)
    return str(Mode.HUMAN if can else Mode.RETRAINING)


def _outcome(runtime, mode: Mode, metrics: dict) -> dict | None:
    """The mission's result and summary, once it is over (None before)."""
    if mode != Mode.DONE:
        return None
    return {
        "result": str(runtime.modes.reason),
        "mission_time": metrics["clock"],
        "travel_time": metrics["travel_time"],
        "retrainings": metrics["retrainings"],
        "human_steps": sum(int(r["human_steps"]) for r in runtime.retrainings),
        "min_clearance": metrics["min_clearance"],
    }


def _driver(mode: Mode, human_engaged: bool) -> str:
    if mode in RETRAINING_MODES:
        return "human" if human_engaged else "agent (retraining)"
    if mode == Mode.AUTONOMOUS:
        return "agent"
    if mode == Mode.WAITING:
        return "agent (waiting for a mover to pass)"
    return "nobody (halted)"


def _retrain_block(runtime, history: History | None, active: bool) -> dict:
    if active:
        st = runtime.retrain_status or {}
        started = history.retrain_started if history else None
        seconds = st.get("seconds")
        if started is not None:
            seconds = time.perf_counter() - started
        return {
            "active": True,
            "number": len(runtime.retrainings) + 1,
            "episodes": int(st.get("episodes", 0)),
            "last_return": _f(st.get("last_return")),
            "last_outcome": st.get("last_outcome"),
            "successes": int(st.get("successes", 0)),
            "updates": int(st.get("updates", 0)),
            "seconds": _f(seconds),
            "max_episodes": runtime.settings.retrain.max_episodes,
            "budget_used": _f(st.get("budget_used")),  # share of the experience budget
            "max_seconds": _f(runtime.settings.retrain.max_seconds),
        }
    if runtime.retrainings:
        r = runtime.retrainings[-1]
        return {
            "active": False, "number": len(runtime.retrainings), "episodes": r["episodes"],
            "updates": r["updates"], "seconds": _f(r["seconds"]), "success": bool(r["success"]),
            "result": r["result"], "reason": r["reason"], "human_steps": r["human_steps"],
        }  # fmt: skip
    return {"active": False, "number": 0}


def _human_block(runtime, human, teleop) -> dict | None:
    if human is None:
        return None
    steps = getattr(human, "human_steps", None)
    if steps is None:
        steps = sum(r["human_steps"] for r in runtime.retrainings)
    return {
        "kind": type(human).__name__,
        "web": isinstance(human, WebHuman),
        "enabled": bool(teleop is not None and teleop.enabled),
        "engaged": bool(teleop is not None and teleop.engaged),
        "steps": int(steps),
        "can_hand_back": bool(teleop is not None and teleop.can_hand_back),
    }


def _scan_points(scan, odom, history, arena) -> list[list[float]]:
    """The scan's returns in the world, from the odometry pose at the scan's stamp (it arrives
    a latency late), none beyond the arena's walls."""
    if scan is None or odom is None:
        return []
    pose = history.poses.at(scan.stamp) if history is not None else None
    x, y, yaw = pose if pose is not None else (odom.x, odom.y, odom.yaw)
    r = np.asarray(scan.ranges, dtype=np.float64)
    a = np.asarray(scan.angles, dtype=np.float64) + yaw
    ok = np.isfinite(r) & (r <= scan.range_max)
    r = np.minimum(r, wall_distances(x, y, a, arena.width, arena.height))
    pts = np.stack([x + r[ok] * np.cos(a[ok]), y + r[ok] * np.sin(a[ok])], axis=1)
    return np.round(pts, ROUND).tolist()


def _obstacle(ob, rx: float, ry: float, moving: bool) -> dict:
    near = math.isfinite(rx) and surface_distance(ob, rx, ry) <= NEAR_DISTANCE
    if isinstance(ob, Box):
        pts = np.round(ob.corners(), ROUND).tolist()
        return {"kind": "box", "points": pts, "near": bool(near)}
    return {"kind": "circle", "x": _f(ob.x), "y": _f(ob.y), "r": _f(ob.radius), "near": bool(near),
            "moving": moving}  # fmt: skip


def _pose(x, y, yaw) -> dict:
    return {"x": _f(x), "y": _f(y), "yaw": _f(yaw)}


def _xy(p) -> list:
    return [_f(p[0]), _f(p[1])]


def _f(v) -> float | None:
    """A finite float rounded for sending; None for None, inf and nan."""
    if v is None:
        return None
    v = float(v)
    return round(v, ROUND) if math.isfinite(v) else None
