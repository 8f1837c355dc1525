"""The world's description as frozen dataclasses: obstacle shapes and the scenario holding them.

``Circle`` and ``Box`` are static obstacles, ``MovingCircle`` a moving one, ``RandomSpec`` a
scenario's per-episode randomization and ``Scenario`` the whole validated file. This module
imports nothing of twinnav's, so the parser (``scenario``) and the episode sampler (``layout``)
both build on it without importing each other in a circle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DEFAULT_GOAL_CLEARANCE = 1.5  # [m] goal radius 0.5 + collision distance 0.7 + 0.3 margin


@dataclass(frozen=True, slots=True)
class Circle:
    x: float  # [m]
    y: float  # [m]
    radius: float  # [m]


@dataclass(frozen=True, slots=True)
class Box:
    x: float  # [m] centre
    y: float  # [m] centre
    length: float  # [m] along the box's own x axis
    width: float  # [m] along the box's own y axis
    yaw: float = 0.0  # [rad]

    def corners(self) -> np.ndarray:
        """The four corners (4, 2) [m] in the world frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        hl, hw = self.length / 2, self.width / 2
        local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
        return local @ np.array([[c, s], [-s, c]]) + (self.x, self.y)


@dataclass(frozen=True, slots=True)
class MovingCircle:
    """A circle that follows ``waypoints`` (looping or ping-pong) or wanders inside ``wander``."""

    radius: float  # [m]
    speed: float  # [m/s] path speed, or the wanderer's maximum speed
    x: float  # [m] start
    y: float  # [m] start
    waypoints: tuple[tuple[float, float], ...] = ()
    loop: bool = False
    wander: tuple[float, float, float, float] | None = None  # xmin, xmax, ymin, ymax [m]


@dataclass(frozen=True, slots=True)
class RandomSpec:
    obstacles: int  # random boxes and circles re-placed each episode
    robot_clearance: float  # [m] spawn clearance to every obstacle and wall
    goal_distance: float  # [m] minimum start-to-goal distance
    goal_clearance: float = DEFAULT_GOAL_CLEARANCE  # [m]


@dataclass(frozen=True, slots=True)
class Scenario:
    name: str
    width: float  # [m]
    height: float  # [m]
    robot: tuple[float, float, float]  # x [m], y [m], yaw [rad]
    goal: tuple[float, float]  # [m]
    obstacles: tuple[Circle | Box, ...] = ()
    dynamic: tuple[MovingCircle, ...] = ()
    random: RandomSpec | None = None
    max_steps: int = 500
    description: str = ""
    source: str = "<memory>"
