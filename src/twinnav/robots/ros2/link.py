"""The ROS 2 link over Cyclone DDS, by its old name: re-exports of ``node``, ``client``, ``server``.

``Ros2Robot`` (the twin's side) lives in ``client``, ``RobotServer`` (the robot's) in ``server``,
the shared DDS participant and drop counting in ``node``. No ROS install is needed: both sides
speak the ROS 2 wire format directly (see ``messages``).
"""

from twinnav.robots.ros2.client import Ros2Robot
from twinnav.robots.ros2.node import (
    DEFAULT_CMD_TIMEOUT,
    DEFAULT_LOG_INTERVAL,
    DEFAULT_MAX_ANGULAR,
    DEFAULT_MAX_LINEAR,
    DropLog,
    Node,
    clamp_velocity,
)
from twinnav.robots.ros2.server import CommandHook, RobotBody, RobotServer

__all__ = [
    "DEFAULT_CMD_TIMEOUT",
    "DEFAULT_LOG_INTERVAL",
    "DEFAULT_MAX_ANGULAR",
    "DEFAULT_MAX_LINEAR",
    "CommandHook",
    "DropLog",
    "Node",
    "RobotBody",
    "RobotServer",
    "Ros2Robot",
    "clamp_velocity",
]
