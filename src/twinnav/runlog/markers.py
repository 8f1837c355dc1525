"""Twin data as ROS 2 messages for the run log: obstacle markers, ``/tf``, the look-ahead path.

``obstacle_markers`` turns the twin's circles and boxes into a ``visualization_msgs/MarkerArray``
(a DELETEALL, then one CYLINDER or CUBE each, red within ``NEAR_DISTANCE`` of the robot);
``odom_transform`` gives ``odom -> base_link``; ``lookahead_path`` a ``nav_msgs/Path`` (the
look-ahead or a plan); ``world_markers`` the arena's walls and the goal; ``occupancy_grid`` a
remembered map as ``nav_msgs/OccupancyGrid``; ``retraining_status`` a retraining's progress;
``pose_stamped`` a pose (the virtual robot's during a retraining);
``event_json`` a mode change as JSON; ``stamp_to_nanoseconds`` an MCAP log time.

Every builder is pure (data in, message out) so the live ROS 2 topics publish the same messages.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from twinnav.io import dumps_strict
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
    MARKER_TEXT,
    ColorRGBA,
    MapMetaData,
    Marker,
    MarkerArray,
    OccupancyGrid,
    PoseStamped,
    RetrainingStatus,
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

# The arena's walls and the goal (``world_markers``).
WALLS_NAMESPACE = "walls"
GOAL_NAMESPACE = "goal"
WALL_THICKNESS = 0.05  # [m] display only: the twin's walls are lines
WALL_COLOR = ColorRGBA(r=0.35, g=0.35, b=0.4, a=1.0)
GOAL_COLOR = ColorRGBA(r=0.1, g=0.4, b=1.0, a=0.6)
GOAL_HEIGHT = 0.02  # [m] a disc of the goal radius on the ground
TEXT_HEIGHT = 0.3  # [m] of the goal's label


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


def pose_stamped(pose: Sequence[float], stamp: float, frame_id: str = ODOM_FRAME) -> PoseStamped:
    """(x, y, yaw) [m, m, rad] -> ``geometry_msgs/PoseStamped`` in ``frame_id`` (z = 0).

    ``ValueError`` for a non-finite value."""
    x, y, yaw = (float(v) for v in pose[:3])
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise ValueError(f"pose {tuple(pose)!r} is not finite")
    return PoseStamped(
        header=_header(stamp, frame_id),
        pose=Pose(position=Point(x=x, y=y), orientation=ros.yaw_to_quaternion(yaw)),
    )


def event_json(event: Mapping[str, Any] | Any) -> str:
    """A mode change (a mapping, or a dataclass such as ``twin.modes.Transition``) -> JSON.

    Values JSON cannot hold (enums, paths) are written as ``str(value)``.
    """
    if dataclasses.is_dataclass(event) and not isinstance(event, type):
        event = dataclasses.asdict(event)
    return dumps_strict(dict(event), default=str)


def world_markers(
    width: float,
    height: float,
    goal: Sequence[float],
    stamp: float,
    goal_radius: float = 0.5,
) -> MarkerArray:
    """The arena [0, width] x [0, height] m and the goal, in ``odom``, as a MarkerArray.

    A DELETEALL, four thin CUBEs as walls (namespace ``walls``, ``OBSTACLE_HEIGHT`` tall), a
    disc of ``goal_radius`` [m] at the goal and a "goal" label above it (namespace ``goal``).
    ``ValueError`` for a non-finite or non-positive size.
    """
    w, h = float(width), float(height)
    if not (math.isfinite(w) and math.isfinite(h) and w > 0 and h > 0):
        raise ValueError(f"arena {width!r} x {height!r} m is not a positive finite size")
    header = _header(stamp, ODOM_FRAME)
    markers = [Marker(header=header, ns=WALLS_NAMESPACE, action=MARKER_DELETEALL)]
    sides = [  # centre x, centre y, length along x, along y
        (w / 2, 0.0, w + WALL_THICKNESS, WALL_THICKNESS),
        (w / 2, h, w + WALL_THICKNESS, WALL_THICKNESS),
        (0.0, h / 2, WALL_THICKNESS, h + WALL_THICKNESS),
        (w, h / 2, WALL_THICKNESS, h + WALL_THICKNESS),
    ]
    for index, (x, y, sx, sy) in enumerate(sides):
        markers.append(
            Marker(
                header=header,
                ns=WALLS_NAMESPACE,
                id=index,
                type=MARKER_CUBE,
                pose=Pose(position=Point(x=x, y=y, z=OBSTACLE_HEIGHT / 2)),
                scale=Vector3(x=sx, y=sy, z=OBSTACLE_HEIGHT),
                color=WALL_COLOR,
            )
        )
    gx, gy = float(goal[0]), float(goal[1])
    diameter = 2.0 * float(goal_radius)
    markers.append(
        Marker(
            header=header,
            ns=GOAL_NAMESPACE,
            id=0,
            type=MARKER_CYLINDER,
            pose=Pose(position=Point(x=gx, y=gy, z=GOAL_HEIGHT / 2)),
            scale=Vector3(x=diameter, y=diameter, z=GOAL_HEIGHT),
            color=GOAL_COLOR,
        )
    )
    markers.append(
        Marker(
            header=header,
            ns=GOAL_NAMESPACE,
            id=1,
            type=MARKER_TEXT,
            text="goal",
            pose=Pose(position=Point(x=gx, y=gy, z=OBSTACLE_HEIGHT + TEXT_HEIGHT)),
            scale=Vector3(z=TEXT_HEIGHT),
            color=ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0),
        )
    )
    return MarkerArray(markers=markers)


def occupancy_cells(cells: Any) -> np.ndarray:
    """A grid's cells -> int8 occupancy: bools as 0/100, floats in [0, 1] as 0..100 (NaN -1),
    integers -1..100 as they are. Rows run along y, columns along x. ``ValueError`` otherwise."""
    grid = np.asarray(cells)
    if grid.ndim != 2 or grid.size == 0:
        raise ValueError(f"an occupancy grid needs 2-D cells, got shape {grid.shape}")
    if grid.dtype == bool:
        return np.where(grid, 100, 0).astype(np.int8)
    if np.issubdtype(grid.dtype, np.floating):
        unknown = np.isnan(grid)
        known = grid[~unknown]
        if known.size and (known.min() < 0.0 or known.max() > 1.0):
            raise ValueError("float occupancy must be probabilities in [0, 1] (NaN: unknown)")
        out = np.rint(np.nan_to_num(grid) * 100.0).astype(np.int8)
        out[unknown] = -1
        return out
    if np.issubdtype(grid.dtype, np.integer):
        if grid.min() < -1 or grid.max() > 100:
            raise ValueError("integer occupancy must be in -1..100")
        return grid.astype(np.int8)
    raise ValueError(f"occupancy cells of type {grid.dtype} are not bools, floats or integers")


def occupancy_grid(
    cells: Any,
    resolution: float,
    origin: Sequence[float],
    stamp: float,
    frame_id: str = ODOM_FRAME,
) -> OccupancyGrid:
    """Cells (see ``occupancy_cells``) -> ``nav_msgs/OccupancyGrid``.

    ``resolution`` [m/cell]; ``origin`` (x, y[, yaw]) [m, rad] is cell (0, 0)'s outer corner in
    ``frame_id``. ``ValueError`` for a non-positive resolution or a non-finite origin.
    """
    grid = occupancy_cells(cells)
    res = float(resolution)
    if not (math.isfinite(res) and res > 0):
        raise ValueError(f"grid resolution {resolution!r} m is not positive")
    ox, oy = float(origin[0]), float(origin[1])
    yaw = float(origin[2]) if len(origin) > 2 else 0.0
    if not all(math.isfinite(v) for v in (ox, oy, yaw)):
        raise ValueError(f"grid origin {tuple(origin)!r} is not finite")
    rows, cols = grid.shape
    info = MapMetaData(
        map_load_time=ros.stamp_to_time(stamp),
        resolution=res,
        width=cols,
        height=rows,
        origin=Pose(position=Point(x=ox, y=oy), orientation=ros.yaw_to_quaternion(yaw)),
    )
    return OccupancyGrid(header=_header(stamp, frame_id), info=info, data=grid.ravel().tolist())


def retraining_status(status: Mapping[str, Any], stamp: float) -> RetrainingStatus:
    """A retraining's progress (the twin's status dict: episodes, updates, budget_used, ...)
    -> ``twinnav_msgs/RetrainingStatus``. Missing keys become 0 or empty."""

    def number(key: str) -> float:
        value = status.get(key)
        return float(value) if isinstance(value, int | float) and math.isfinite(value) else 0.0

    return RetrainingStatus(
        header=_header(stamp, ODOM_FRAME),
        driver=str(status.get("driver") or ""),
        episodes=max(0, int(number("episodes"))),
        successes=max(0, int(number("successes"))),
        updates=max(0, int(number("updates"))),
        budget_used=number("budget_used"),
        seconds=number("seconds"),
        last_outcome=str(status.get("last_outcome") or ""),
        last_return=number("last_return"),
    )
