"""One episode's concrete world: a scenario's obstacles plus its per-episode randomization.

Randomization follows the paper's training arena: random boxes, cylinders and spheres (a sphere
cuts a 2D scan plane as a circle) are re-placed each episode; the robot spawns with at least
``robot_clearance`` to every obstacle and wall, the goal at least ``goal_distance`` away with
``goal_clearance`` to every obstacle. All draws come from the generator handed in.

Spawn candidates are tested in vectorised chunks; the generator is then wound to just past the
accepted draw, so the layouts are those of drawing and testing one candidate at a time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from twinnav.errors import ScenarioError
from twinnav.sim.geometry import clearance
from twinnav.sim.shapes import Box, Circle, MovingCircle, Scenario

RANDOM_CIRCLE_RADIUS = (0.2, 0.6)  # [m] cylinders and spheres of a lab's size
RANDOM_BOX_SIDE = (0.4, 2.0)  # [m] crates to pallets
SPAWN_TRIES = 2000  # rejection-sampling draws per layout before re-placing the obstacles
LAYOUT_TRIES = 50  # obstacle re-placements before giving up
_FIRST_CHUNK, _MAX_CHUNK = 16, 512  # candidates tested per vectorised chunk (doubling)


@dataclass(frozen=True, slots=True)
class Layout:
    circles: tuple[Circle, ...]
    boxes: tuple[Box, ...]
    dynamic: tuple[MovingCircle, ...]
    robot: tuple[float, float, float]  # x [m], y [m], yaw [rad]
    goal: tuple[float, float]  # [m]


def mean_random_area() -> float:
    """The mean floor area [m^2] one random obstacle covers (half circles, half boxes)."""
    r0, r1 = RANDOM_CIRCLE_RADIUS
    s0, s1 = RANDOM_BOX_SIDE
    circle = math.pi * (r1**3 - r0**3) / (3 * (r1 - r0))  # pi E[r^2], r uniform
    box = (0.5 * (s0 + s1)) ** 2  # E[length] E[width], independent
    return 0.5 * (circle + box)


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


def _first_fit(
    rng: np.random.Generator, tries: int, xs: tuple[float, float], ys: tuple[float, float],
    ok: Callable[[np.ndarray, np.ndarray], np.ndarray],
) -> tuple[float, float] | None:  # fmt: skip
    """The first of up to ``tries`` uniform points (x in ``xs``, y in ``ys``) that is ``ok``.

    Draws as ``rng.uniform(*xs), rng.uniform(*ys)`` per try would, and leaves the generator just
    past the accepted point (or past all ``tries`` points when none fits).
    """
    done, chunk = 0, _FIRST_CHUNK
    while done < tries:
        n = min(chunk, tries - done)
        state = rng.bit_generator.state
        u = rng.random(2 * n)
        px = xs[0] + (xs[1] - xs[0]) * u[0::2]  # what Generator.uniform computes
        py = ys[0] + (ys[1] - ys[0]) * u[1::2]
        hits = np.flatnonzero(ok(px, py))
        if hits.size:
            i = int(hits[0])
            rng.bit_generator.state = state
            rng.random(2 * (i + 1))
            return float(px[i]), float(py[i])
        done += n
        chunk = min(2 * chunk, _MAX_CHUNK)
    return None


def find_spawn(sc: Scenario, obstacles, rng: np.random.Generator, tries: int = SPAWN_TRIES):
    """A (robot pose, goal) meeting the scenario's random spec, or None if none was found."""
    spec = sc.random
    assert spec is not None
    everything = list(obstacles) + list(sc.dynamic)
    w, h = sc.width, sc.height
    m = spec.robot_clearance
    if 2 * m >= w or 2 * m >= h:
        return None
    start = _first_fit(
        rng, tries, (m, w - m), (m, h - m), lambda x, y: clearance(x, y, w, h, everything) >= m
    )
    if start is None:
        return None
    robot = (start[0], start[1], float(rng.uniform(-math.pi, math.pi)))
    gm = spec.goal_clearance
    if 2 * gm >= w or 2 * gm >= h:
        return None

    def goal_ok(x, y):
        far = np.hypot(x - robot[0], y - robot[1]) >= spec.goal_distance
        return far & (clearance(x, y, w, h, obstacles) >= gm)

    goal = _first_fit(rng, tries, (gm, w - gm), (gm, h - gm), goal_ok)
    return None if goal is None else (robot, goal)


def sample_layout(sc: Scenario, rng: np.random.Generator, tries: int = LAYOUT_TRIES) -> Layout:
    """The world of one episode of ``sc`` (the file's own layout when it has no ``random``).

    Raises :class:`ScenarioError` when ``tries`` obstacle placements left no valid spawn.
    """
    if sc.random is None:
        obstacles = list(sc.obstacles)
        robot, goal = sc.robot, sc.goal
    else:
        for _ in range(tries):
            obstacles = list(sc.obstacles) + random_obstacles(sc, sc.random.obstacles, rng)
            found = find_spawn(sc, obstacles, rng)
            if found is not None:
                robot, goal = found
                break
        else:
            raise ScenarioError(
                sc.source, "random",
                f"no random episode could be placed in {tries} tries: use fewer obstacles or "
                "smaller clearances",
            )  # fmt: skip
    circles = tuple(o for o in obstacles if isinstance(o, Circle))
    boxes = tuple(o for o in obstacles if isinstance(o, Box))
    return Layout(circles, boxes, sc.dynamic, robot, goal)
