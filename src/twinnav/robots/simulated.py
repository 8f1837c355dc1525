"""The simulated physical robot: the true world, seen and driven through a realistic reality gap.

:class:`SimulatedRobot` stands in for the real Husky when there is none. It owns the TRUE world, a
:class:`~twinnav.envs.core.NavCore` with one world (moving obstacles included), and implements the
:class:`~twinnav.robots.base.Robot` protocol over it: the twin gets only stamped scans and odometry
and sends velocity commands, exactly as with the ROS 2 robot. Between the two sits a
:class:`~twinnav.robots.reality.RealityProfile`, applied by :class:`~twinnav.robots.gap.GapRobot`
(the drive train, slip and traction noise, odometry drift, lidar corruption, sensor rates and
latency; its module doc walks through one physics step). What is this backend's own:

- the body's twist steps the true world through ``NavCore.step`` (``twist_to_action``; NavCore
  clips to the Husky's limits, reverse to -1 m/s);
- odometry integrates the wheels' velocity as NavCore integrates: the exact arc at constant twist;
- a scan is NavCore's ranges at the true pose, a miss reading ``lidar_range``.

Frames: the ``odom`` frame is the world frame at the start (odometry starts at the true start
pose), so with the ``ideal`` profile odometry equals the true pose. ``truth()`` and ``goal`` are
for metrics and the scripted set-up only; the twin must not read them.

It is a :class:`~twinnav.robots.base.SimulatedBackend` (``truth()``, ``advance(dt)``).
A collision is NavCore's (the clearance under ``config.collision_distance``); after one the robot
stops for good and ignores commands; ``truth()["collided"]`` stays true.
"""

from __future__ import annotations

import numpy as np

from twinnav.envs.core import NavCore
from twinnav.robots.gap import (
    ACTUATOR_DT,
    CMD_TIMEOUT,
    HUSKY_EFFECTIVE_TRACK,
    HUSKY_OMEGA_MAX,
    HUSKY_V_MAX,
    HUSKY_V_REVERSE,
    RANGE_MIN,
    TIME_EPS,
    GapRobot,
    Pose,
)
from twinnav.sim.kernels import _arc, wrap_angle

# The Husky's constants live in twinnav.robots.gap; they stay importable from here.
__all__ = [
    "ACTUATOR_DT",
    "CMD_TIMEOUT",
    "HUSKY_EFFECTIVE_TRACK",
    "HUSKY_OMEGA_MAX",
    "HUSKY_V_MAX",
    "HUSKY_V_REVERSE",
    "RANGE_MIN",
    "TIME_EPS",
    "SimulatedRobot",
]


class SimulatedRobot(GapRobot):
    """A Husky in a scenario's true world (a NavCore), with the reality gap of ``profile``.

    Parameters are :class:`~twinnav.robots.gap.GapRobot`'s: ``scenario``, ``profile``, ``seed``
    (``world_seed`` drives NavCore's wanderers), ``config`` (the true world runs on
    ``world_config``), ``layout`` and ``cmd_timeout``. ``true_world`` is the NavCore.
    """

    # Odometry integrates as NavCore does: the exact arc at constant twist, yaw wrapped.
    _kinematics = staticmethod(_arc)
    _wrap_yaw = staticmethod(wrap_angle)

    def _build_world(self) -> Pose:
        self.true_world = NavCore(self.scenario, 1, self.world_config)
        self.true_world.seed(0, self.world_seed)
        self.true_world.reset(0, self.layout)
        # Ground truth for metrics.
        self._reached = False
        self._min_clearance = float(self.true_world.clearance[0])
        return tuple(float(a) for a in self.true_world.poses[0])

    def _step_world(self, v: float, omega: float) -> bool:
        w = self.true_world
        w.step(self.world_config.twist_to_action(v, omega)[None])
        self._min_clearance = min(self._min_clearance, float(w.clearance[0]))
        self._reached = self._reached or bool(w.reached[0])
        return bool(w.collided[0])

    def _true_ranges(self) -> np.ndarray:
        return self.true_world.scans[0]

    def truth(self) -> dict:
        """Ground truth, for metrics only: the true pose, clearance and outcome so far."""
        w = self.true_world
        return {
            "pose": tuple(float(a) for a in w.poses[0]),  # (x [m], y [m], yaw [rad])
            "clearance": float(w.clearance[0]),  # [m] to the nearest surface now
            "collided": self._collided,  # sticky: clearance fell under collision_distance
            "reached_goal": self._reached,  # sticky: came within goal_radius of the goal
            "min_clearance_so_far": self._min_clearance,  # [m] lowest at the step ends
        }

    @property
    def goal(self) -> tuple[float, float]:
        """The goal (x, y) [m] in the odom frame (= world frame at the start)."""
        g = self.true_world.goals[0]
        return float(g[0]), float(g[1])
