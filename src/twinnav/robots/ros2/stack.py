"""What the twin takes from a robot's own ROS 2 stack besides scans and odometry.

``StackInputs`` adds three readers to a link's ``Node``: ``/tf_static`` (where the lidar sits on
the robot: ``StaticFrames``), ``goal_pose`` (rviz2's "2D Goal Pose": ``Goal``) and ``/map`` (an
occupancy grid, latched, as map_server and SLAM Toolbox publish it: ``OccupancyMap``). Its
``drain`` is called from the link's receive thread.

``CmdTypeProbe`` watches DDS discovery (the builtin DCPSSubscription topic) for the robot's own
subscriber of ``cmd_vel`` and tells which type it takes, ``Twist`` or ``TwistStamped``: the two
never match each other, so picking the wrong one silently sends nothing.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np
from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsSubscription
from cyclonedds.core import ReadCondition

from twinnav.robots.ros2.config import (
    LATCHED_QOS,
    TF_STATIC_QOS,
    QosProfile,
    Ros2Config,
    dds_topic,
)
from twinnav.robots.ros2.messages import (
    Twist,
    TwistStamped,
    check_time,
    quaternion_to_yaw,
    time_to_stamp,
)
from twinnav.robots.ros2.node import NEW_DATA, Node
from twinnav.robots.ros2.stack_messages import OccupancyGrid, PoseStamped, TFMessage
from twinnav.robots.ros2.tf import Frame3D, StaticFrames
from twinnav.sim.rosmap import OccupancyMap

GOAL_QOS = QosProfile(reliable=True, depth=1)  # rviz2 goal tool: reliable, volatile
MAX_MAP_CELLS = 16_000_000  # a 4,000 x 4,000 grid: 200 m square at 5 cm
CMD_TYPES = {Twist.__idl_typename__: False, TwistStamped.__idl_typename__: True}


@dataclass(frozen=True, slots=True)
class Goal:
    """A navigation goal as received: position [m] and heading [rad] in ``frame_id``."""

    stamp: float  # [s]
    frame_id: str
    x: float
    y: float
    yaw: float
    count: int  # goals received so far, this one included


def goal_from_msg(msg: PoseStamped, count: int) -> Goal | None:
    """``PoseStamped`` -> ``Goal``; ``None`` for a bad stamp or a non-finite pose."""
    p, q = msg.pose.position, msg.pose.orientation
    if check_time(msg.header.stamp) or not all(
        math.isfinite(v) for v in (p.x, p.y, q.x, q.y, q.z, q.w)
    ):
        return None
    return Goal(time_to_stamp(msg.header.stamp), msg.header.frame_id.lstrip("/"), float(p.x),
                float(p.y), quaternion_to_yaw(q), count)  # fmt: skip


def grid_from_msg(msg: OccupancyGrid, source: str = "/map") -> OccupancyMap | None:
    """``OccupancyGrid`` -> ``OccupancyMap``; ``None`` when its size and data disagree."""
    info = msg.info
    rows, cols = int(info.height), int(info.width)
    p, q = info.origin.position, info.origin.orientation
    if (
        rows * cols != len(msg.data) or rows * cols == 0 or rows * cols > MAX_MAP_CELLS
        or not (math.isfinite(info.resolution) and info.resolution > 0)
        or not all(math.isfinite(v) for v in (p.x, p.y, q.z, q.w))
    ):  # fmt: skip
        return None
    cells = np.asarray(msg.data, dtype=np.int8).reshape(rows, cols)
    origin = (float(p.x), float(p.y), quaternion_to_yaw(q))
    return OccupancyMap(float(info.resolution), origin, cells, source)


class StackInputs:
    """Readers of ``/tf_static``, ``goal_pose`` and ``/map`` on a link's node; newest of each."""

    def __init__(self, node: Node, config: Ros2Config, cond: threading.Condition) -> None:
        self._node = node
        self._cond = cond  # the link's condition: notified on every new goal or map
        self.frames = StaticFrames()
        self.goal: Goal | None = None
        self.grid: OccupancyMap | None = None
        self._goals = 0
        self._map_source = config.map
        self._tf = node.reader(config.tf_static, TFMessage, TF_STATIC_QOS)
        self._goal = node.reader(config.goal, PoseStamped, GOAL_QOS)
        self._map = node.reader(config.map, OccupancyGrid, LATCHED_QOS)

    def drain(self) -> None:
        self._node.drain(self._tf, "tf_static", self._on_tf)
        self._node.drain(self._goal, "goal", self._on_goal)
        self._node.drain(self._map, "map", self._on_map)

    def _on_tf(self, msg: TFMessage) -> None:
        with self._cond:
            for tr in msg.transforms:
                t, r = tr.transform.translation, tr.transform.rotation
                values = (t.x, t.y, t.z, r.x, r.y, r.z, r.w)
                if not all(math.isfinite(v) for v in values) or not tr.child_frame_id:
                    self._node.drops.drop("tf_static/non_finite", tr.child_frame_id)
                    continue
                frame = Frame3D(tr.header.frame_id, (t.x, t.y, t.z), (r.x, r.y, r.z, r.w))
                self.frames.set(tr.child_frame_id, frame)
            self._cond.notify_all()

    def _on_goal(self, msg: PoseStamped) -> None:
        goal = goal_from_msg(msg, self._goals + 1)
        if goal is None:
            self._node.drops.drop("goal/malformed")
            return
        with self._cond:
            self._goals += 1
            self.goal = goal
            self._cond.notify_all()

    def _on_map(self, msg: OccupancyGrid) -> None:
        grid = grid_from_msg(msg, self._map_source)
        if grid is None:
            self._node.drops.drop("map/malformed", f"{msg.info.width} x {msg.info.height}")
            return
        with self._cond:
            self.grid = grid
            self._cond.notify_all()


class CmdTypeProbe:
    """Which type the robot's ``cmd_vel`` subscriber takes, from DDS discovery."""

    def __init__(self, node: Node, cmd_vel_topic: str) -> None:
        self._topic = dds_topic(cmd_vel_topic)
        self._own = node.participant.guid
        self._reader = BuiltinDataReader(node.participant, BuiltinTopicDcpsSubscription)
        self.condition = ReadCondition(self._reader, NEW_DATA)
        self.seen: dict[str, bool | None] = {}  # DDS type name -> stamped (None: unknown type)

    def poll(self) -> bool | None:
        """``True`` (TwistStamped) or ``False`` (Twist) once a peer's subscriber is seen."""
        for sample in self._reader.take(N=64):
            topic = getattr(sample, "topic_name", None)
            if topic != self._topic or getattr(sample, "participant_key", None) == self._own:
                continue
            self.seen[sample.type_name] = CMD_TYPES.get(sample.type_name)
        known = [v for v in self.seen.values() if v is not None]
        return known[0] if known else None
