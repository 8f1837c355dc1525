"""The twin live on ROS 2, for rviz2 and Foxglove: markers, mode, look-ahead path and map -> odom.

``LiveTopics`` is a ROS 2 node (``twinnav_live``, under the robot's namespace) fed by the
runtime's hooks, ``on_cycle(runtime, verdict)`` and ``on_retrain_status(status)``. It publishes:

- ``twin/markers`` (``visualization_msgs/MarkerArray``, latched): the mirrored obstacles (red
  near the robot), the known walls, the goal, the look-ahead and the virtual robot; during a
  retraining the virtual robot is the one the operator drives;
- ``twin/mode`` (``std_msgs/String``, latched): AUTONOMOUS, HALTED, RETRAINING, HUMAN, DONE,
  on every change, retraining included;
- ``twin/path`` (``nav_msgs/Path``, latched): the safety check's look-ahead;
- ``/tf`` (``tf2_msgs/TFMessage``): ``map -> odom``, the twin's localisation (the wall
  localiser's correction composed with the robot's start pose and the map's offset), and, for a
  simulated robot that publishes no TF of its own, ``odom -> base_link`` as well.

Everything is in the ``map`` frame: the arena frame shifted by the map's offset (zero for a
scenario), so with a ROS map the markers lie on it. Latched topics keep their last message for a
late subscriber (transient local, depth 1); subscribe with durability transient local to get it.
"""

from __future__ import annotations

import pathlib
import threading
import time
from collections.abc import Sequence

from twinnav.robots.frames import ArenaFrame, compose
from twinnav.robots.ros2.config import LATCHED_QOS, TF_QOS, Ros2Config
from twinnav.robots.ros2.messages import (
    BASE_FRAME,
    ODOM_FRAME,
    Header,
    Point,
    Pose,
    Vector3,
    stamp_to_time,
    yaw_to_quaternion,
)
from twinnav.robots.ros2.node import DropLog, Node, logger, matched_subscriptions
from twinnav.runlog.markers import obstacle_markers
from twinnav.runlog.schemas import (
    MARKER_ADD,
    MARKER_CYLINDER,
    ColorRGBA,
    Marker,
    MarkerArray,
    Path,
    PoseStamped,
    String,
    TFMessage,
    Transform,
    TransformStamped,
)

MAP_FRAME = "map"  # REP 105
# rviz2 -d RVIZ_CONFIG: these topics under /a200_0000, the map, the scan and the goal tool
RVIZ_CONFIG = pathlib.Path(__file__).resolve().parent.parent / "robots" / "ros2" / "twinnav.rviz"
MARKER_LINE_STRIP = 4  # visualization_msgs/Marker.LINE_STRIP
MARKER_SPHERE = 2  # visualization_msgs/Marker.SPHERE
WALL_COLOR = ColorRGBA(r=0.2, g=0.2, b=0.9, a=1.0)
GOAL_COLOR = ColorRGBA(r=1.0, g=0.8, b=0.0, a=1.0)
PATH_COLOR = ColorRGBA(r=0.0, g=0.8, b=0.9, a=1.0)
ROBOT_COLOR = ColorRGBA(r=0.9, g=0.5, b=0.0, a=0.9)
LINE_WIDTH = 0.05  # [m]
GOAL_DIAMETER = 0.3  # [m] display only
ROBOT_DIAMETER = 0.7  # [m] a Husky's footprint, display only
TOPICS = ("twin/markers", "twin/mode", "twin/path")


class LiveTopics:
    """Publishes the twin's state on ROS 2 from the runtime's hooks; ``close()`` leaves DDS."""

    def __init__(
        self,
        config: Ros2Config,
        *,
        offset: tuple[float, float] = (0.0, 0.0),
        odom_tf: bool = False,
        clock=time.time,
    ) -> None:
        """``offset`` [m]: the arena's origin in the map frame; ``odom_tf``: also publish
        ``odom -> base_link`` (a robot without its own TF); ``clock``: stamps [s], the wall
        clock as a ROS 2 robot's (a simulated robot's own clock starts at 0)."""
        self.config = config
        self.offset = (float(offset[0]), float(offset[1]))
        self.odom_tf = odom_tf
        self._clock = clock
        self._node = Node(config, DropLog(logger), name="twinnav_live")
        self.topics = {name: config.topic(name) for name in TOPICS}
        self._markers = self._node.writer(self.topics["twin/markers"], MarkerArray, LATCHED_QOS)
        self._mode = self._node.writer(self.topics["twin/mode"], String, LATCHED_QOS)
        self._path = self._node.writer(self.topics["twin/path"], Path, LATCHED_QOS)
        self._tf = self._node.writer("/tf", TFMessage, TF_QOS)
        self.mode: str | None = None
        self._lock = threading.Lock()
        self.published = 0  # cycles published

    # -- hooks -----------------------------------------------------------------------------------

    def attach(self, runtime) -> None:
        """Chain this publisher into ``runtime``'s ``on_cycle`` and ``on_retrain_status``."""
        cycle, status = runtime.on_cycle, runtime.on_retrain_status

        def on_cycle(rt, verdict) -> None:
            if cycle is not None:
                cycle(rt, verdict)
            self.on_cycle(rt, verdict)

        def on_status(st: dict) -> None:
            if status is not None:
                status(st)
            self.on_retrain_status(runtime, st)

        runtime.on_cycle, runtime.on_retrain_status = on_cycle, on_status
        modes = getattr(runtime, "modes", None)
        if hasattr(modes, "subscribe"):  # every change as it happens, DONE included
            modes.subscribe(lambda t: self.publish_mode(str(getattr(t.target, "value", t.target))))

    def matched(self) -> dict[str, int]:
        """Subscribers matched now, per topic (``/tf`` included)."""
        writers = {**dict(zip(TOPICS, (self._markers, self._mode, self._path), strict=True)),
                   "/tf": self._tf}  # fmt: skip
        return {name: matched_subscriptions(w) for name, w in writers.items()}

    def on_cycle(self, rt, verdict) -> None:
        """One control cycle: mode (on change), markers, the look-ahead path and ``/tf``."""
        stamp = self._now(rt)
        self.publish_mode(str(getattr(rt.modes.mode, "value", rt.modes.mode)))
        odom = rt.last_odom
        path = list(getattr(verdict, "path", None) or [])
        obstacles = _twin_obstacles(rt)
        robot_xy = (odom.x, odom.y) if odom is not None else None
        self._markers.write(self.markers(rt, stamp, obstacles, robot_xy, path))
        self._path.write(self.path(path, stamp))
        self._tf.write(self.transforms(rt, stamp))
        self.published += 1

    def on_retrain_status(self, rt, status: dict) -> None:
        """Progress of a retraining: its mode (HUMAN while an operator may steer) and, when the
        status holds one, the virtual robot's pose in the world the operator drives."""
        if "mode" in status:
            self.publish_mode(str(status["mode"]))
        pose = status.get("pose")
        if pose is not None:
            stamp = self._now(rt)
            obstacles = list(status.get("obstacles") or [])
            self._markers.write(self.markers(rt, stamp, obstacles, pose[:2], [], pose=pose))

    def publish_mode(self, mode: str) -> None:
        """``twin/mode``, when ``mode`` differs from the last one published (any thread)."""
        with self._lock:
            if mode == self.mode:
                return
            self.mode = mode
            self._mode.write(String(data=mode))

    def close(self) -> None:
        del self._markers, self._mode, self._path, self._tf
        self._node.close()

    # -- messages --------------------------------------------------------------------------------

    def _now(self, rt) -> float:
        return float(self._clock())

    def _header(self, stamp: float) -> Header:
        return Header(stamp=stamp_to_time(stamp), frame_id=MAP_FRAME)

    def _point(self, x: float, y: float, z: float = 0.0) -> Point:
        return Point(x=float(x) + self.offset[0], y=float(y) + self.offset[1], z=z)

    def markers(self, rt, stamp: float, obstacles, robot_xy, path, pose=None) -> MarkerArray:
        """Obstacles, walls, goal, look-ahead and the virtual robot, in ``map``."""
        array = obstacle_markers(obstacles, stamp, robot_xy)  # in the arena frame, "odom"
        header = self._header(stamp)
        for marker in array.markers:
            marker.header = header
            p = marker.pose.position
            marker.pose.position = self._point(p.x, p.y, p.z)
        width, height = rt.twin.width, rt.twin.height
        corners = [(0, 0), (width, 0), (width, height), (0, height), (0, 0)]
        gx, gy = rt.goal
        extra = [
            self._line("walls", corners, header, WALL_COLOR),
            Marker(
                header=header,
                ns="goal",
                id=0,
                type=MARKER_SPHERE,
                action=MARKER_ADD,
                pose=Pose(position=self._point(gx, gy, GOAL_DIAMETER / 2)),
                scale=Vector3(x=GOAL_DIAMETER, y=GOAL_DIAMETER, z=GOAL_DIAMETER),
                color=GOAL_COLOR,
            ),  # fmt: skip
            self._line("lookahead", path, header, PATH_COLOR),
        ]
        if pose is None and rt.last_odom is not None:
            pose = (rt.last_odom.x, rt.last_odom.y, rt.last_odom.yaw)
        if pose is not None:
            extra.append(
                Marker(
                    header=header,
                    ns="robot",
                    id=0,
                    type=MARKER_CYLINDER,
                    action=MARKER_ADD,
                    pose=Pose(
                        position=self._point(pose[0], pose[1], 0.1),
                        orientation=yaw_to_quaternion(float(pose[2])),
                    ),
                    scale=Vector3(x=ROBOT_DIAMETER, y=ROBOT_DIAMETER, z=0.2),
                    color=ROBOT_COLOR,
                )  # fmt: skip
            )
        array.markers.extend(extra)
        return array

    def _line(self, ns: str, points: Sequence, header: Header, color: ColorRGBA) -> Marker:
        return Marker(
            header=header, ns=ns, id=0, type=MARKER_LINE_STRIP, action=MARKER_ADD,
            scale=Vector3(x=LINE_WIDTH), color=color,
            points=[self._point(p[0], p[1], 0.02) for p in points],
        )  # fmt: skip

    def path(self, points: Sequence, stamp: float) -> Path:
        """The look-ahead as ``nav_msgs/Path`` in ``map``."""
        header = self._header(stamp)
        poses = [PoseStamped(header=header, pose=Pose(position=self._point(p[0], p[1])))
                 for p in points]  # fmt: skip
        return Path(header=header, poses=poses)

    def transforms(self, rt, stamp: float) -> TFMessage:
        """``map -> odom`` = offset (+) localiser correction (+) the robot's start pose."""
        # the robot's odometry starts at its start pose (ArenaFrame); a simulated one's is the arena
        start = rt.robot.start if isinstance(rt.robot, ArenaFrame) else (0.0, 0.0, 0.0)
        localizer = getattr(rt, "localizer", None)
        correction = tuple(localizer.correction) if localizer is not None else (0.0, 0.0, 0.0)
        x, y, yaw = compose(correction, *start)
        transforms = [self._transform(MAP_FRAME, ODOM_FRAME, stamp, x + self.offset[0],
                                      y + self.offset[1], yaw)]  # fmt: skip
        if self.odom_tf:
            inner = rt.robot.robot if isinstance(rt.robot, ArenaFrame) else rt.robot
            raw = inner.latest_odometry()
            if raw is not None:
                transforms.append(
                    self._transform(ODOM_FRAME, BASE_FRAME, stamp, raw.x, raw.y, raw.yaw)
                )
        return TFMessage(transforms=transforms)

    @staticmethod
    def _transform(parent, child, stamp, x, y, yaw) -> TransformStamped:
        return TransformStamped(
            header=Header(stamp=stamp_to_time(stamp), frame_id=parent),
            child_frame_id=child,
            transform=Transform(translation=Vector3(x=float(x), y=float(y)),
                                rotation=yaw_to_quaternion(float(yaw))),
        )  # fmt: skip


def _twin_obstacles(rt) -> list:
    """The twin's mirrored obstacles (circles, boxes and movers at their present positions)."""
    twin = getattr(rt, "twin", None)
    if twin is None or rt.last_odom is None:
        return []
    circles, boxes, moving = twin.obstacles()
    return [*circles, *boxes, *moving]
