"""Scenario files: the YAML a user describes a world in, validated into frozen dataclasses.

The shape (every key documented here; no others are accepted)::

    name: close-start
    arena: {width: 20.0, height: 15.0}       # metres, walls on all four sides, origin lower-left
    robot: {x: 2.0, y: 7.5, yaw: 0.0}         # start pose: m, m, rad (REP 103); yaw optional (0)
    goal: {x: 17.0, y: 7.5}
    obstacles:                                # static; optional
      - {shape: circle, x: 3.1, y: 7.5, radius: 0.5}
      - {shape: box, x: 8.0, y: 5.0, length: 2.0, width: 1.0, yaw: 0.3}   # length along its x
    dynamic:                                  # moving circles; optional
      - {shape: circle, radius: 0.3, speed: 0.6, waypoints: [[5, 2], [5, 13]], loop: true}
      - {shape: circle, radius: 0.3, speed: 0.5, wander: {x: [2, 18], y: [2, 13]}}
    random: {obstacles: 8, robot_clearance: 2.0, goal_distance: 3.0}   # optional: per episode
    max_steps: 500                            # optional (500)

Documented optional extras: ``description`` (text); box ``yaw`` (0); waypoint ``loop`` (false:
ping-pong); a wanderer's start ``x``/``y`` (the centre of its box); ``random.goal_clearance``
(1.5 m: the goal's clearance to every obstacle, so that a robot standing on it is collision-free).

With ``random``, every episode re-places ``random.obstacles`` boxes and circles at random and
re-spawns the robot with at least ``robot_clearance`` to every obstacle and the goal at least
``goal_distance`` from it (the paper's training arena); ``robot`` and ``goal`` are then only used
by callers that ask for the file's fixed start.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from twinnav.errors import ScenarioError
from twinnav.sim.geometry import surface_distance
from twinnav.sim.layout import find_spawn, mean_random_area, sample_layout
from twinnav.sim.shapes import (
    DEFAULT_GOAL_CLEARANCE,
    Box,
    Circle,
    MovingCircle,
    RandomSpec,
    Scenario,
)
from twinnav.yamlfiles import parse_yaml, read_named_yaml

__all__ = [
    "DEFAULT_COLLISION_DISTANCE", "DEFAULT_GOAL_CLEARANCE", "MAX_ARENA_SIDE", "MAX_EPISODE_STEPS",
    "MAX_OBSTACLES", "MAX_OBSTACLE_SPEED", "MAX_RANDOM_COVER", "Box", "Circle", "MovingCircle",
    "RandomSpec", "Scenario", "ScenarioError", "builtin_names", "clearance", "load_scenario",
    "parse_scenario",
]  # fmt: skip

DEFAULT_COLLISION_DISTANCE = 0.7  # [m] the paper's Husky minimum collision distance
# Bounds (docs/LIMITS.md says why each): checked while parsing, before any work.
MAX_ARENA_SIDE = 1000.0  # [m] 50 times the paper's 20 m arena
MAX_OBSTACLES = 1000  # static + moving + random, per episode
MAX_EPISODE_STEPS = 100_000  # control steps of 0.1 s: 2.8 h of robot time
MAX_OBSTACLE_SPEED = 10.0  # [m/s] a sprinter; 10 Hz scans see it move 1 m between two
LOAD_LAYOUT_TRIES = 5  # obstacle placements a random spec must succeed within when loaded
MAX_RANDOM_COVER = 0.5  # the share of the free floor the random obstacles may cover on average


# --------------------------------------------------------------------------------------------
# Parsing helpers. Each takes the key path so that the message can say where the problem is.


class _Reader:
    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, problem: str):
        raise ScenarioError(self.source, key, problem)

    def mapping(self, value: Any, key: str, required: set[str], optional: set[str]) -> dict:
        if not isinstance(value, dict):
            self.fail(key, f"expected a mapping, got {_kind(value)}")
        for k in value:
            if not isinstance(k, str) or k not in required | optional:
                allowed = ", ".join(sorted(required | optional))
                self.fail(_join(key, str(k)), f"unknown key (allowed here: {allowed})")
        for k in sorted(required):
            if k not in value:
                self.fail(_join(key, k), "missing required key")
        return value

    def number(self, value: Any, key: str, *, positive=False, nonneg=False) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.fail(key, f"expected a number, got {_kind(value)}")
        v = float(value)
        if not math.isfinite(v):
            self.fail(key, f"must be finite, got {v}")
        if positive and v <= 0:
            self.fail(key, f"must be positive, got {v:g}")
        if nonneg and v < 0:
            self.fail(key, f"must not be negative, got {v:g}")
        return v

    def integer(self, value: Any, key: str, *, minimum: int, maximum: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"expected a whole number, got {_kind(value)}")
        if value < minimum:
            self.fail(key, f"must be at least {minimum}, got {value}")
        if maximum is not None and value > maximum:
            self.fail(key, f"must be at most {maximum} (docs/LIMITS.md), got {value}")
        return int(value)

    def items(self, value: Any, key: str) -> list:
        """A list of at most MAX_OBSTACLES entries (``None`` is an empty list)."""
        value = [] if value is None else value
        if not isinstance(value, list):
            self.fail(key, f"expected a list, got {_kind(value)}")
        if len(value) > MAX_OBSTACLES:
            self.fail(key, f"{len(value)} entries; at most {MAX_OBSTACLES} (docs/LIMITS.md)")
        return value

    def boolean(self, value: Any, key: str) -> bool:
        if not isinstance(value, bool):
            self.fail(key, f"expected true or false, got {_kind(value)}")
        return value

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str) or not value.strip():
            self.fail(key, f"expected a non-empty string, got {_kind(value)}")
        return value

    def pair(self, value: Any, key: str) -> tuple[float, float]:
        if not isinstance(value, list | tuple) or len(value) != 2:
            self.fail(key, f"expected a pair [a, b], got {_kind(value)}")
        return (self.number(value[0], f"{key}[0]"), self.number(value[1], f"{key}[1]"))


def _kind(value: Any) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return f"a boolean ({value})"
    if isinstance(value, str):
        return f"a string ({value!r})"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a mapping"
    return f"{type(value).__name__} ({value!r})"


def _join(key: str, sub: str) -> str:
    return f"{key}.{sub}" if key else sub


def parse_scenario(data: Any, source: str = "<memory>") -> Scenario:
    """Validate a parsed YAML document into a :class:`Scenario` (raises :class:`ScenarioError`)."""
    r = _Reader(source)
    top = r.mapping(
        data, "", {"name", "arena", "robot", "goal"},
        {"obstacles", "dynamic", "random", "max_steps", "description"},
    )  # fmt: skip
    name = r.string(top["name"], "name")
    arena = r.mapping(top["arena"], "arena", {"width", "height"}, set())
    w = r.number(arena["width"], "arena.width", positive=True)
    h = r.number(arena["height"], "arena.height", positive=True)
    for key, side in (("arena.width", w), ("arena.height", h)):
        if side > MAX_ARENA_SIDE:
            r.fail(key, f"{side:g} m; at most {MAX_ARENA_SIDE:g} m (docs/LIMITS.md)")

    rob = r.mapping(top["robot"], "robot", {"x", "y"}, {"yaw"})
    robot = (
        r.number(rob["x"], "robot.x"),
        r.number(rob["y"], "robot.y"),
        r.number(rob.get("yaw", 0.0), "robot.yaw"),
    )
    g = r.mapping(top["goal"], "goal", {"x", "y"}, set())
    goal = (r.number(g["x"], "goal.x"), r.number(g["y"], "goal.y"))
    for key, (px, py) in (("robot", robot[:2]), ("goal", goal)):
        if not (0 < px < w and 0 < py < h):
            r.fail(key, f"({px:g}, {py:g}) is outside the {w:g} m x {h:g} m arena")

    obstacles = []
    raw_obs = r.items(top.get("obstacles"), "obstacles")
    for i, item in enumerate(raw_obs):
        key = f"obstacles[{i}]"
        if not isinstance(item, dict):
            r.fail(key, f"expected a mapping, got {_kind(item)}")
        shape = item.get("shape")
        if shape == "circle":
            m = r.mapping(item, key, {"shape", "x", "y", "radius"}, set())
            ob = Circle(
                r.number(m["x"], f"{key}.x"),
                r.number(m["y"], f"{key}.y"),
                r.number(m["radius"], f"{key}.radius", positive=True),
            )
            inside = ob.radius <= ob.x <= w - ob.radius and ob.radius <= ob.y <= h - ob.radius
        elif shape == "box":
            m = r.mapping(item, key, {"shape", "x", "y", "length", "width"}, {"yaw"})
            ob = Box(
                r.number(m["x"], f"{key}.x"),
                r.number(m["y"], f"{key}.y"),
                r.number(m["length"], f"{key}.length", positive=True),
                r.number(m["width"], f"{key}.width", positive=True),
                r.number(m.get("yaw", 0.0), f"{key}.yaw"),
            )
            cs = ob.corners()
            eps = 1e-9
            inside = bool(
                (cs[:, 0] >= -eps).all() and (cs[:, 0] <= w + eps).all()
                and (cs[:, 1] >= -eps).all() and (cs[:, 1] <= h + eps).all()
            )  # fmt: skip
        else:
            r.fail(f"{key}.shape", f"expected 'circle' or 'box', got {_kind(shape)}")
        if not inside:
            r.fail(key, f"the obstacle reaches outside the {w:g} m x {h:g} m arena")
        obstacles.append(ob)

    dynamic = []
    raw_dyn = r.items(top.get("dynamic"), "dynamic")
    for i, item in enumerate(raw_dyn):
        dynamic.append(_parse_moving(r, item, f"dynamic[{i}]", w, h))

    random_spec = None
    if top.get("random") is not None:
        m = r.mapping(
            top["random"], "random", {"obstacles", "robot_clearance", "goal_distance"},
            {"goal_clearance"},
        )  # fmt: skip
        random_spec = RandomSpec(
            r.integer(m["obstacles"], "random.obstacles", minimum=0, maximum=MAX_OBSTACLES),
            r.number(m["robot_clearance"], "random.robot_clearance", positive=True),
            r.number(m["goal_distance"], "random.goal_distance", nonneg=True),
            r.number(
                m.get("goal_clearance", DEFAULT_GOAL_CLEARANCE), "random.goal_clearance",
                positive=True,
            ),
        )  # fmt: skip
    total = len(obstacles) + len(dynamic) + (random_spec.obstacles if random_spec else 0)
    if total > MAX_OBSTACLES:
        r.fail("obstacles", f"{total} obstacles in all; at most {MAX_OBSTACLES} (docs/LIMITS.md)")
    max_steps = r.integer(
        top.get("max_steps", 500), "max_steps", minimum=1, maximum=MAX_EPISODE_STEPS
    )
    description = top.get("description", "")
    if not isinstance(description, str):
        r.fail("description", f"expected a string, got {_kind(description)}")

    scenario = Scenario(
        name, w, h, robot, goal, tuple(obstacles), tuple(dynamic), random_spec, max_steps,
        description, source,
    )  # fmt: skip
    _check_placement(r, scenario)
    return scenario


def _parse_moving(r: _Reader, item: Any, key: str, w: float, h: float) -> MovingCircle:
    if not isinstance(item, dict):
        r.fail(key, f"expected a mapping, got {_kind(item)}")
    if item.get("shape") != "circle":
        r.fail(f"{key}.shape", f"moving obstacles are circles, got {_kind(item.get('shape'))}")
    m = r.mapping(
        item, key, {"shape", "radius", "speed"}, {"waypoints", "loop", "wander", "x", "y"}
    )
    radius = r.number(m["radius"], f"{key}.radius", positive=True)
    speed = r.number(m["speed"], f"{key}.speed", nonneg=True)
    if speed > MAX_OBSTACLE_SPEED:
        r.fail(f"{key}.speed", f"{speed:g} m/s; at most {MAX_OBSTACLE_SPEED:g} m/s (LIMITS.md)")
    if ("waypoints" in m) == ("wander" in m):
        r.fail(key, "give exactly one of 'waypoints' or 'wander'")

    def in_arena(px, py, k):
        if not (0 <= px <= w and 0 <= py <= h):
            r.fail(k, f"({px:g}, {py:g}) is outside the {w:g} m x {h:g} m arena")

    if "waypoints" in m:
        if "x" in m or "y" in m:
            r.fail(key, "a waypoint follower starts at its first waypoint: drop 'x'/'y'")
        wps = m["waypoints"]
        if not isinstance(wps, list) or not wps:
            r.fail(f"{key}.waypoints", "expected a non-empty list of [x, y] pairs")
        pts = []
        for j, p in enumerate(wps):
            pt = r.pair(p, f"{key}.waypoints[{j}]")
            in_arena(*pt, f"{key}.waypoints[{j}]")
            pts.append(pt)
        loop = r.boolean(m.get("loop", False), f"{key}.loop")
        return MovingCircle(radius, speed, pts[0][0], pts[0][1], tuple(pts), loop, None)
    if "loop" in m:
        r.fail(f"{key}.loop", "'loop' belongs to 'waypoints'")
    wm = r.mapping(m["wander"], f"{key}.wander", {"x", "y"}, set())
    xr = r.pair(wm["x"], f"{key}.wander.x")
    yr = r.pair(wm["y"], f"{key}.wander.y")
    for k, (lo, hi), size in ((f"{key}.wander.x", xr, w), (f"{key}.wander.y", yr, h)):
        if not lo < hi:
            r.fail(k, f"expected [min, max] with min < max, got [{lo:g}, {hi:g}]")
        if lo < 0 or hi > size:
            r.fail(k, f"[{lo:g}, {hi:g}] reaches outside the arena (0 to {size:g} m)")
    x = r.number(m.get("x", 0.5 * (xr[0] + xr[1])), f"{key}.x")
    y = r.number(m.get("y", 0.5 * (yr[0] + yr[1])), f"{key}.y")
    if not (xr[0] <= x <= xr[1] and yr[0] <= y <= yr[1]):
        r.fail(key, f"start ({x:g}, {y:g}) is outside its wander box")
    return MovingCircle(radius, speed, x, y, (), False, (xr[0], xr[1], yr[0], yr[1]))


def clearance(px: float, py: float, sc: Scenario, obstacles=None) -> tuple[float, str]:
    """Clearance [m] of a point to the walls and static obstacles, and what is nearest."""
    best, what = min(px, sc.width - px, py, sc.height - py), "the arena wall"
    for i, ob in enumerate(sc.obstacles if obstacles is None else obstacles):
        d = surface_distance(ob, px, py)
        if d < best:
            best, what = d, f"obstacles[{i}]"
    return best, what


def _check_placement(r: _Reader, sc: Scenario) -> None:
    limit = DEFAULT_COLLISION_DISTANCE
    for key, (px, py) in (("robot", sc.robot[:2]), ("goal", sc.goal)):
        if sc.random is not None and key == "robot":
            continue  # re-spawned each episode
        d, what = clearance(px, py, sc)
        if d < limit:
            where = "inside" if d <= 0 else "too close to"
            r.fail(
                key,
                f"({px:g}, {py:g}) is {where} {what}: clearance {d:.2f} m, the robot needs "
                f"{limit:g} m (its collision distance)",
            )
    if sc.random is not None:
        _check_random(r, sc)


def _check_random(r: _Reader, sc: Scenario) -> None:
    """Refuse a ``random`` spec that cannot be placed, quickly and before any episode runs."""
    spec = sc.random
    free = sc.width * sc.height - sum(_area(ob) for ob in sc.obstacles)
    cover = spec.obstacles * mean_random_area()
    if spec.obstacles and cover > MAX_RANDOM_COVER * free:
        r.fail(
            "random.obstacles",
            f"{spec.obstacles} random obstacles would cover about {cover:.0f} m^2 of the "
            f"{max(free, 0.0):.0f} m^2 of free floor; at most {MAX_RANDOM_COVER:.0%} "
            f"(about {int(MAX_RANDOM_COVER * max(free, 0.0) / mean_random_area())} obstacles)",
        )
    rng = np.random.default_rng(0)
    if find_spawn(sc, sc.obstacles, rng, tries=4000) is None:
        r.fail(
            "random.robot_clearance",
            f"no start with {spec.robot_clearance:g} m clearance and a goal "
            f"{spec.goal_distance:g} m away (with {spec.goal_clearance:g} m "
            "clearance) fits this arena and its static obstacles",
        )
    if spec.obstacles:
        try:
            sample_layout(sc, np.random.default_rng(0), tries=LOAD_LAYOUT_TRIES)
        except ScenarioError:
            r.fail(
                "random",
                f"no episode with {spec.obstacles} random obstacles and a start with "
                f"{spec.robot_clearance:g} m clearance could be placed in {LOAD_LAYOUT_TRIES} "
                "tries: use fewer obstacles or smaller clearances",
            )


def _area(ob: Circle | Box) -> float:
    if isinstance(ob, Circle):
        return math.pi * ob.radius**2
    return ob.length * ob.width


# --------------------------------------------------------------------------------------------
# Loading


def scenario_name(sc: Scenario | str | Path) -> str:
    """The name a report gives ``sc``: a Scenario's name, else the name or path as given."""
    return sc.name if isinstance(sc, Scenario) else str(sc)


def builtin_names() -> list[str]:
    """Names of the scenarios shipped with twinnav."""
    folder = resources.files("twinnav") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def load_scenario(name_or_path: str | Path, hint: str = "") -> Scenario:
    """A built-in scenario by name, or a YAML file by path (raises :class:`ScenarioError`;
    ``hint``: what else a name may be, for the message on an unknown one). A world of the
    public suite by its name too: :func:`twinnav.sim.worlds.load_scenario`."""
    data, source = read_named_yaml(name_or_path, "scenarios", builtin_names(), "scenario",
                                   ScenarioError, hint)  # fmt: skip
    return parse_scenario(data, source)


def _parse_text(text: str, source: str) -> Scenario:
    return parse_scenario(parse_yaml(text, source, ScenarioError), source)
