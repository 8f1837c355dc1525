"""The virtual twin: the simulator's world rebuilt every control cycle from perception.

The twin knows the arena (its walls are kept as they are) and the goal. Everything else comes
from the physical robot's scans through perception and tracking: static tracks become circles and
boxes; moving tracks become circles that keep moving at their tracked velocity (so the look-ahead
and retraining see where they are going). The virtual robot stands at the odometry pose. The
policy then acts on the twin's own clean scan of that mirrored world, not on the raw scan with its
noise, dropouts and spurious returns. With a planner (:mod:`twinnav.twin.navigation`) the static
obstacles also include the remembered map's boxes, and the twin's goal is the cycle's subgoal.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from twinnav.envs.config import NavConfig
from twinnav.envs.core import NavCore
from twinnav.robots.base import Odometry
from twinnav.sim.layout import Layout
from twinnav.sim.scenario import Box, Circle, MovingCircle, Scenario

PREDICT_HORIZON = 30.0  # [s] a moving track keeps its velocity this long in the twin
# [m] A moving obstacle is mirrored this much larger: its future is a constant-velocity guess
# (a walker turns, slows, starts), and the look-ahead and retraining must leave room for that.
MOVING_MARGIN = 0.15


class VirtualTwin:
    """One mirrored world in a :class:`NavCore` (``core``: used by look-ahead and retraining)."""

    def __init__(
        self,
        width: float,
        height: float,
        goal: tuple[float, float],
        config: NavConfig | None = None,
        max_steps: int = 500,
    ):
        self.config = config or NavConfig()
        self.width, self.height = float(width), float(height)
        self.goal = (float(goal[0]), float(goal[1]))
        self.scenario = Scenario(
            "twin", self.width, self.height, (1.0, 1.0, 0.0), self.goal, max_steps=max_steps
        )
        self.core = NavCore(self.scenario, 1, self.config)
        self.core.reset(0, Layout((), (), (), (1.0, 1.0, 0.0), self.goal))
        self.circles: list[Circle] = []
        self.boxes: list[Box] = []
        self.moving: list[MovingCircle] = []

    def mirror(
        self,
        tracks: Sequence,
        odom: Odometry,
        prev_action: np.ndarray | None = None,
        *,
        goal: tuple[float, float] | None = None,
        map_boxes: Sequence[Box] = (),
    ):
        """Rebuild the world from ``tracks`` (perception's, world frame) at the odometry pose;
        ``map_boxes``: remembered static obstacles added to the tracks' (a planner's map);
        ``goal``: the goal the twin's robot drives to this cycle (default: the mission's)."""
        circles, boxes, moving = [], [], []
        for t in tracks:
            if not (math.isfinite(t.x) and math.isfinite(t.y)):
                continue
            if getattr(t, "is_moving", False):
                moving.append(_moving_circle(t, self.width, self.height))
            elif t.kind == "box":
                boxes.append(Box(t.x, t.y, max(t.length, 0.05), max(t.width, 0.05), t.yaw))
            else:
                circles.append(Circle(t.x, t.y, max(t.radius, 0.05)))
        boxes.extend(map_boxes)
        self.circles, self.boxes, self.moving = circles, boxes, moving
        c = self.core
        c.world.set_static(0, circles, boxes)
        c.world.set_dynamic(0, tuple(moving), seed=0)
        c.set_pose(0, odom.x, odom.y, odom.yaw)
        # the wheels' present speeds: what a drive train (NavConfig.actuator_*) starts from
        v, om = float(getattr(odom, "v", 0.0)), float(getattr(odom, "omega", 0.0))
        c.set_wheels(0, v if math.isfinite(v) else 0.0, om if math.isfinite(om) else 0.0)
        c.set_goal(0, *(self.goal if goal is None else goal))
        if prev_action is not None:
            c.prev_action[0] = prev_action
        c.refresh(0)

    @property
    def obs(self) -> np.ndarray:
        return self.core.obs[0]

    @property
    def clearance(self) -> float:
        """[m] the virtual robot's clearance to the mirrored world."""
        return float(self.core.clearance[0])

    @property
    def goal_distance(self) -> float:
        return float(self.core.goal_distance[0])

    def obstacles(self) -> tuple[list[Circle], list[Box], list[Circle]]:
        """Mirrored static circles, boxes and moving circles (at their present positions)."""
        return self.core.world.obstacles(0)


def _moving_circle(t, width: float, height: float) -> MovingCircle:
    speed = math.hypot(t.vx, t.vy)
    x, y = t.x, t.y
    tx = min(max(x + t.vx * PREDICT_HORIZON, 0.0), width)
    ty = min(max(y + t.vy * PREDICT_HORIZON, 0.0), height)
    radius = max(t.radius, 0.05) + MOVING_MARGIN
    return MovingCircle(radius, speed, x, y, ((x, y), (tx, ty)), loop=False)
