"""The one small protocol every robot backend implements.

The twin sees only what a real robot gives: laser scans and odometry. A simulated backend may keep
its ground truth aside (for metrics), but never hands it to the twin through this interface.

Frames follow ROS REP 103/105: x forward, y left, yaw counter-clockwise positive, poses in the
``odom`` frame, scans in the robot's ``base_link`` (the lidar sits at the robot centre).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True, slots=True)
class Scan:
    """One lidar sweep, as in ``sensor_msgs/LaserScan``.

    ``ranges`` [m] may hold ``inf`` (no return within ``range_max``) and ``nan`` (invalid return).
    ``angles`` [rad] are the beam directions in the robot frame, one per range.
    """

    stamp: float  # [s] time the sweep was taken
    angles: np.ndarray  # [rad] shape (B,)
    ranges: np.ndarray  # [m] shape (B,)
    range_min: float = 0.05  # [m]
    range_max: float = 10.0  # [m]


def scan_arrays(scan: Scan) -> tuple[np.ndarray, np.ndarray, float, float] | None:
    """``(angles, ranges, range_min, range_max)`` of a scan as its readers need them: float
    arrays, flattened and cut to one length; a non-finite ``range_min`` read as 0 m, a NaN
    ``range_max`` as no limit. None if the fields are not numbers at all (a malformed message).
    """
    try:
        angles = np.asarray(scan.angles, dtype=float).ravel()
        ranges = np.asarray(scan.ranges, dtype=float).ravel()
        r_min = float(scan.range_min)
        r_max = float(scan.range_max)
    except (TypeError, ValueError):
        return None
    n = min(angles.size, ranges.size)
    r_min = r_min if math.isfinite(r_min) else 0.0
    r_max = r_max if not math.isnan(r_max) else math.inf
    return angles[:n], ranges[:n], r_min, r_max


@dataclass(frozen=True, slots=True)
class Odometry:
    """Pose and body velocity, as in ``nav_msgs/Odometry`` (``odom`` frame, REP 105)."""

    stamp: float  # [s]
    x: float  # [m]
    y: float  # [m]
    yaw: float  # [rad]
    v: float  # [m/s] forward body velocity
    omega: float  # [rad/s] yaw rate


@runtime_checkable
class Robot(Protocol):
    """What the twin needs from a robot, physical or simulated."""

    def latest_scan(self) -> Scan | None:
        """The newest scan received, or ``None`` before the first one."""

    def latest_odometry(self) -> Odometry | None:
        """The newest odometry received, or ``None`` before the first one."""

    def send_velocity(self, v: float, omega: float) -> None:
        """Command a body velocity [m/s, rad/s]; the backend clamps to the robot's limits."""

    def stop(self) -> None:
        """Command zero velocity at once."""

    def now(self) -> float:
        """The robot's clock [s], the one its stamps use."""


@runtime_checkable
class GroundTruth(Protocol):
    """A simulated robot's truth, kept aside for metrics: the twin never reads it to drive."""

    def truth(self) -> dict:
        """``pose`` (x, y, yaw), ``clearance`` [m], sticky ``collided`` and ``reached_goal``,
        ``min_clearance_so_far`` [m]."""


@runtime_checkable
class KnownDriveTrain(Protocol):
    """A robot that says how its wheels follow a command (a simulated robot: its profile's)."""

    def drive_train(self) -> dict:
        """``actuator_tau`` [s], ``max_linear_accel`` [m/s^2] and ``max_angular_accel``
        [rad/s^2] (None: no ramp), ``command_latency`` [s], as NavConfig has them."""


@runtime_checkable
class Stepped(Protocol):
    """A robot whose world moves only when asked (a simulation run on its own clock)."""

    def advance(self, dt: float | None = None) -> None:
        """Move the robot's clock and world ``dt`` seconds on."""


@runtime_checkable
class SimulatedBackend(Robot, GroundTruth, Stepped, Protocol):
    """What a simulated robot offers beyond :class:`Robot`: its truth and its own clock."""
