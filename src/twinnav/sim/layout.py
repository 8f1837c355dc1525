"""One episode's concrete world: a scenario's obstacles plus its per-episode randomization.

Randomization follows the paper's training arena: random boxes, cylinders and spheres (a sphere
cuts a 2D scan plane as a circle) are re-placed each episode; the robot spawns with at least
``robot_clearance`` to every obstacle and wall, the goal at least ``goal_distance`` away with
``goal_clearance`` to every obstacle. All draws come from the generator handed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twinnav.sim.geometry import clearance
from twinnav.sim.scenario import Box, Circle, MovingCircle, Scenario

RANDOM_CIRCLE_RADIUS = (0.2, 0.6)  # [m] cylinders and spheres of a lab's size
RANDOM_BOX_SIDE = (0.4, 2.0)  # [m] crates to pallets
SPAWN_TRIES = 2000  # rejection-sampling draws per layout before re-placing the obstacles
LAYOUT_TRIES = 50  # obstacle re-placements before giving up


@dataclass(frozen=True, slots=True)
class Layout:
    circles: tuple[Circle, ...]
    boxes: tuple[Box, ...]
    dynamic: tuple[MovingCircle, ...]
    robot: tuple[float, float, float]  # x [m], y [m], yaw [rad]
    goal: tuple[float, float]  # [m]


def random_obstacles(sc: Scenario, count: int, rng: np.random.Generator) -> list[Circle | Box]:
    """``count`` random circles and boxes lying wholly inside the arena."""
    out: list[Circle | Box] = []
    for _ in range(count):
        if rng.random() < 0.5:
            r = rng.uniform(*RANDOM_CIRCLE_RADIUS)
            out.append(Circle(rng.uniform(r, sc.width - r), rng.uniform(r, sc.height - r), r))
        else:
            length, width = rng.uniform(*RANDOM_BOX_SIDE, size=2)
            reach = 0.5 * math.hypot(length, width)
            out.append(
                Box(
                    rng.uniform(reach, sc.width - reach),
                    rng.uniform(reach, sc.height - reach),
                    length,
                    width,
                    rng.uniform(-math.pi, math.pi),
                )
            )
    return out


def _clearance(px, py, sc: Scenario, obstacles) -> float:
    return float(clearance(px, py, sc.width, sc.height, obstacles))


def find_spawn(sc: Scenario, obstacles, rng: np.random.Generator, tries: int = SPAWN_TRIES):
    """A (robot pose, goal) meeting the scenario's random spec, or None if none was found."""
    spec = sc.random
    assert spec is not None
    everything = list(obstacles) + list(sc.dynamic)
    m = spec.robot_clearance
    if 2 * m >= sc.width or 2 * m >= sc.height:
        return None
    robot = None
    for _ in range(tries):
        x, y = rng.uniform(m, sc.width - m), rng.uniform(m, sc.height - m)
        if _clearance(x, y, sc, everything) >= m:
            robot = (float(x), float(y), float(rng.uniform(-math.pi, math.pi)))
            break
    if robot is None:
        return None
    gm = spec.goal_clearance
    if 2 * gm >= sc.width or 2 * gm >= sc.height:
        return None
    for _ in range(tries):
        gx, gy = rng.uniform(gm, sc.width - gm), rng.uniform(gm, sc.height - gm)
        if math.hypot(gx - robot[0], gy - robot[1]) < spec.goal_distance:
            continue
        if _clearance(gx, gy, sc, obstacles) >= gm:
            return robot, (float(gx), float(gy))
    return None


def sample_layout(sc: Scenario, rng: np.random.Generator) -> Layout:
    """The world of one episode of ``sc`` (the file's own layout when it has no ``random``)."""
    if sc.random is None:
        obstacles = list(sc.obstacles)
        robot, goal = sc.robot, sc.goal
    else:
        for _ in range(LAYOUT_TRIES):
            obstacles = list(sc.obstacles) + random_obstacles(sc, sc.random.obstacles, rng)
            found = find_spawn(sc, obstacles, rng)
            if found is not None:
                robot, goal = found
                break
        else:
            raise RuntimeError(f"{sc.source}: could not place a random episode; relax 'random'")
    circles = tuple(o for o in obstacles if isinstance(o, Circle))
    boxes = tuple(o for o in obstacles if isinstance(o, Box))
    return Layout(circles, boxes, sc.dynamic, robot, goal)
