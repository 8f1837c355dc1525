"""Twin data as ROS 2 messages for the run log: obstacle markers, ``/tf``, the look-ahead path.

``obstacle_markers`` turns the twin's circles and boxes into a ``visualization_msgs/MarkerArray``
(a DELETEALL, then one CYLINDER or CUBE each, red within ``NEAR_DISTANCE`` of the robot);
``odom_transform`` gives ``odom -> base_link``; ``lookahead_path`` a ``nav_msgs/Path``;
``event_json`` a mode change as JSON; ``stamp_to_nanoseconds`` an MCAP log time.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from twinnav.robots.base import Odometry
from twinnav.robots.ros2 import messages as ros
from twinnav.robots.ros2.messages import (
    BASE_FRAME,
    NANOSEC_PER_SEC,
    ODOM_FRAME,
    Header,
    Point,
    Pose,
    Vector3,
)
from twinnav.runlog import schemas
from twinnav.runlog.schemas import (
    MARKER_ADD,
    MARKER_CUBE,
    MARKER_CYLINDER,
    MARKER_DELETEALL,
    ColorRGBA,
    Marker,
    MarkerArray,
    PoseStamped,
    TFMessage,
    Transform,
    TransformStamped,
)
from twinnav.sim.geometry import surface_distance

# An obstacle whose surface is this close to the robot's centre is drawn red, others green.
NEAR_DISTANCE = 1.5  # [m]
# The twin's obstacles are 2D; they are drawn as solids this tall, standing on the ground.
OBSTACLE_HEIGHT = 0.5  # [m] display only
OBSTACLE_NAMESPACE = "obstacles"
# Translucent, so the scan points inside an obstacle's outline stay visible.
NEAR_COLOR = ColorRGBA(r=0.9, g=0.1, b=0.1, a=0.8)
FAR_COLOR = ColorRGBA(r=0.1, g=0.8, b=0.2, a=0.8)
# Before any robot position is known an obstacle's distance is unknown: neither red nor green.
UNKNOWN_COLOR = ColorRGBA(r=0.6, g=0.6, b=0.6, a=0.8)


def stamp_to_nanoseconds(stamp: float) -> int:
    """Stamp [s] -> MCAP log time [ns], rounded as message headers are (``stamp_to_time``).

    ``ValueError`` for a non-finite or negative stamp.
    """
    time = ros.stamp_to_time(stamp)
    if time.sec < 0:
        raise ValueError(f"stamp {stamp!r} s is negative; MCAP log times are unsigned")
    return time.sec * NANOSEC_PER_SEC + time.nanosec


def _header(stamp: float, frame_id: str) -> Header:
    return Header(stamp=ros.stamp_to_time(stamp), frame_id=frame_id)


def obstacle_markers(
    obstacles: Sequence[Any], stamp: float, robot_xy: tuple[float, float] | None
) -> MarkerArray:
    """Obstacles in ``odom`` -> a MarkerArray: a DELETEALL, then marker i for obstacle i.

    The DELETEALL (namespace ``obstacles``) clears the previous cycle's markers, so an obstacle
    that is gone disappears. Circles become CYLINDERs, boxes CUBEs turned by their yaw, all
    ``OBSTACLE_HEIGHT`` tall on the ground; each red if its surface is within ``NEAR_DISTANCE``
    of ``robot_xy`` [m], green if farther, grey when ``robot_xy`` is None.
    """
    header = _header(stamp, ODOM_FRAME)
    markers = [Marker(header=header, ns=OBSTACLE_NAMESPACE, action=MARKER_DELETEALL)]
    for index, obstacle in enumerate(obstacles):
        if hasattr(obstacle, "radius"):
            kind, yaw = MARKER_CYLINDER, 0.0
            diameter = 2.0 * float(obstacle.radius)
            scale = Vector3(x=diameter, y=diameter, z=OBSTACLE_HEIGHT)
        elif hasattr(obstacle, "length") and hasattr(obstacle, "width"):
            kind, yaw = MARKER_CUBE, float(obstacle.yaw)
            scale = Vector3(x=float(obstacle.length), y=float(obstacle.width), z=OBSTACLE_HEIGHT)
        else:
            raise TypeError(f"not a circle or a box: {obstacle!r}")
        if robot_xy is None:
            color = UNKNOWN_COLOR
        else:
            near = surface_distance(obstacle, *robot_xy) <= NEAR_DISTANCE
            color = NEAR_COLOR if near else FAR_COLOR
        position = Point(x=float(obstacle.x), y=float(obstacle.y), z=OBSTACLE_HEIGHT / 2)
        markers.append(
            Marker(
                header=header,
                ns=OBSTACLE_NAMESPACE,
                id=index,
                type=kind,
                action=MARKER_ADD,
                pose=Pose(position=position, orientation=ros.yaw_to_quaternion(yaw)),
                scale=scale,
                color=color,
            )
        )
    return MarkerArray(markers=markers)


def odom_transform(odometry: Odometry) -> TFMessage:
    """Odometry -> ``/tf``'s ``odom -> base_link`` (planar: z = 0, rotation about z only)."""
    return TFMessage(
        transforms=[
            TransformStamped(
                header=_header(odometry.stamp, ODOM_FRAME),
                child_frame_id=BASE_FRAME,
                transform=Transform(
                    translation=Vector3(x=float(odometry.x), y=float(odometry.y)),
                    rotation=ros.yaw_to_quaternion(float(odometry.yaw)),
                ),
            )
        ]
    )


def lookahead_path(points: Iterable[Sequence[float]], stamp: float) -> schemas.Path:
    """(x, y) points [m] in ``odom`` -> ``nav_msgs/Path`` (identity orientations, z = 0)."""
    header = _header(stamp, ODOM_FRAME)
    poses = [
        PoseStamped(header=header, pose=Pose(position=Point(x=float(p[0]), y=float(p[1]))))
        for p in points
    ]
    return schemas.Path(header=header, poses=poses)


def event_json(event: Mapping[str, Any] | Any) -> str:
    """A mode change (a mapping, or a dataclass such as ``twin.modes.Transition``) -> JSON.

    Values JSON cannot hold (enums, paths) are written as ``str(value)``.
    """
    if dataclasses.is_dataclass(event) and not isinstance(event, type):
        event = dataclasses.asdict(event)
    return json.dumps(dict(event), default=str)
