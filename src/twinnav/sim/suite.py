"""A public suite of unseen worlds: procedural families of seeded scenarios for generalisation.

Each family draws the layouts that trap a reactive policy -- U-traps, narrow cul-de-sacs, long
walls, doorways, corridors, dense fields, walls in front of the start, rooms with one narrow exit,
and walkers that cross or come head-on -- with its sizes (depths, openings, gaps, speeds) drawn per
world. World ``i`` of a family under ``seed`` depends only on (seed, family name, i), never on how
many are asked for or on which other families exist. Arenas measure 16-24 m x 12-18 m (never the
training arena's fixed 20 m x 15 m with its two wall pieces) and every world has fixed obstacles
and no ``random`` block, so none is an episode of the training distribution or a built-in
``test-*`` scene.

Every world is validated as a scenario file would be (:func:`twinnav.sim.scenario.parse_scenario`:
start and goal inside the arena, clear of every obstacle), with the start >= ``START_CLEARANCE``
and the goal >= ``GOAL_CLEARANCE`` from everything static, walkers starting >= ``WALKER_GAP`` from
the start, and a path from start to goal for the global planner (:mod:`twinnav.planning`,
inflation 0.8 m at 0.1 m cells). A draw that fails is redrawn (deterministically).

Moving boxes are not in the suite: the scenario format's moving obstacles are circles only.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from twinnav.errors import ScenarioError, UserError
from twinnav.planning import GlobalPlanner, GridSpec
from twinnav.sim.geometry import clearance, surface_distances
from twinnav.sim.scenario import Box, Circle, MovingCircle, Scenario, parse_scenario

START_CLEARANCE = 0.9  # [m] start to any static obstacle or wall
GOAL_CLEARANCE = 1.0  # [m]
WALKER_GAP = 2.5  # [m] a walker's start to the robot's start
THICK = 0.3  # [m] wall thickness
DRAWS = 200  # redraws per world before giving up (a bug, not bad luck, if it is reached)


@dataclass
class _Draft:
    """A world under construction, in the canonical frame: start left, goal right."""

    w: float
    h: float
    robot: tuple[float, float, float] = (0.0, 0.0, 0.0)
    goal: tuple[float, float] = (0.0, 0.0)
    obstacles: list = field(default_factory=list)
    dynamic: list = field(default_factory=list)
    description: str = ""

    def wall(self, x0: float, y0: float, x1: float, y1: float) -> None:
        """An axis-aligned wall piece covering [x0, x1] x [y0, y1] (degenerate sides get THICK)."""
        if x1 - x0 < THICK:
            x0, x1 = 0.5 * (x0 + x1) - THICK / 2, 0.5 * (x0 + x1) + THICK / 2
        if y1 - y0 < THICK:
            y0, y1 = 0.5 * (y0 + y1) - THICK / 2, 0.5 * (y0 + y1) + THICK / 2
        x0, x1 = max(x0, 0.0), min(x1, self.w)
        y0, y1 = max(y0, 0.0), min(y1, self.h)
        if x1 - x0 > 1e-6 and y1 - y0 > 1e-6:
            self.obstacles.append(Box(0.5 * (x0 + x1), 0.5 * (y0 + y1), x1 - x0, y1 - y0))


def _arena(rng) -> _Draft:
    w = float(rng.choice(np.arange(16.0, 24.01, 0.5)))
    h = float(rng.choice(np.arange(12.0, 18.01, 0.5)))
    if (w, h) == (20.0, 15.0):
        h = 14.5
    return _Draft(w, h)


def _yaw_to(a, b, rng, spread=0.3) -> float:
    return float(math.atan2(b[1] - a[1], b[0] - a[0]) + rng.uniform(-spread, spread))


def _u_trap(rng) -> _Draft:
    return _dead_end(rng, depth=(2.0, 4.5), opening=(2.4, 5.0), inside=bool(rng.random() < 0.5))


def _cul_de_sac(rng) -> _Draft:
    return _dead_end(rng, depth=(4.0, 7.0), opening=(2.0, 2.6), inside=True)


def _dead_end(rng, depth, opening, inside: bool) -> _Draft:
    """Three walls open towards the start, the goal behind the closed end; ``inside``: the robot
    starts in the dead end, facing its closed end."""
    d = _arena(rng)
    depth, opening = rng.uniform(*depth), rng.uniform(*opening)
    cx, cy = rng.uniform(0.45, 0.6) * d.w, rng.uniform(0.4, 0.6) * d.h
    back = cx + depth / 2
    lo, hi = cy - opening / 2 - THICK, cy + opening / 2 + THICK
    d.wall(back - THICK, lo, back, hi)
    d.wall(back - depth, lo, back, lo + THICK)
    d.wall(back - depth, hi - THICK, back, hi)
    if inside:
        d.robot = (back - THICK - rng.uniform(1.0, max(1.05, min(depth - 1.0, 2.5))), cy, 0.0)
    else:
        d.robot = (rng.uniform(1.5, back - depth - 1.5), cy + rng.uniform(-1.0, 1.0), 0.0)
    d.goal = (rng.uniform(back + 1.5, d.w - 1.2), cy + rng.uniform(-1.5, 1.5))
    d.robot = (*d.robot[:2], _yaw_to(d.robot, d.goal, rng))
    d.description = (f"a dead end {depth:.1f} m deep, {opening:.1f} m wide, open towards the start"
                     + (", the robot inside facing its closed end" if inside else ""))  # fmt: skip
    return d


def _long_wall(rng) -> _Draft:
    d = _arena(rng)
    x, gap = rng.uniform(0.4, 0.6) * d.w, rng.uniform(2.4, 4.0)
    d.wall(x - THICK / 2, 0.0, x + THICK / 2, d.h - gap)  # open only at the far (top) end
    y = rng.uniform(1.5, 0.45 * d.h)
    d.robot = (rng.uniform(1.5, x - 2.0), y, 0.0)
    d.goal = (rng.uniform(x + 2.0, d.w - 1.5), rng.uniform(1.5, 0.45 * d.h))
    d.robot = (*d.robot[:2], _yaw_to(d.robot, d.goal, rng))
    d.description = f"a long wall whose only way round is a {gap:.1f} m gap at its far end"
    return d


def _doorway(rng) -> _Draft:
    d = _arena(rng)
    x, door = rng.uniform(0.35, 0.65) * d.w, rng.uniform(2.2, 3.0)
    y0 = rng.uniform(1.0, d.h - 1.0 - door)
    d.wall(x - THICK / 2, 0.0, x + THICK / 2, y0)
    d.wall(x - THICK / 2, y0 + door, x + THICK / 2, d.h)
    d.robot = (rng.uniform(1.5, x - 2.0), rng.uniform(1.5, d.h - 1.5), 0.0)
    d.goal = (rng.uniform(x + 2.0, d.w - 1.5), rng.uniform(1.5, d.h - 1.5))
    d.robot = (*d.robot[:2], _yaw_to(d.robot, d.goal, rng))
    d.description = f"a wall across the arena with one {door:.1f} m doorway"
    return d


def _corridor(rng) -> _Draft:
    d = _arena(rng)
    length, width = rng.uniform(4.0, 8.0), rng.uniform(2.2, 3.2)
    x0 = rng.uniform(3.0, d.w - 3.0 - length)
    cy = rng.uniform(1.5 + width / 2, d.h - 1.5 - width / 2)
    d.wall(x0, 0.0, x0 + length, cy - width / 2)
    d.wall(x0, cy + width / 2, x0 + length, d.h)
    d.robot = (rng.uniform(1.2, x0 - 1.2), rng.uniform(1.5, d.h - 1.5), 0.0)
    d.goal = (rng.uniform(x0 + length + 1.2, d.w - 1.2), rng.uniform(1.5, d.h - 1.5))
    d.robot = (*d.robot[:2], _yaw_to(d.robot, d.goal, rng))
    d.description = f"a {length:.1f} m corridor, {width:.1f} m wide, the only way through"
    return d


def _dense(rng) -> _Draft:
    d = _arena(rng)
    d.robot = (rng.uniform(1.2, 2.5), rng.uniform(1.5, d.h - 1.5), 0.0)
    d.goal = (rng.uniform(d.w - 2.5, d.w - 1.2), rng.uniform(1.5, d.h - 1.5))
    d.robot = (*d.robot[:2], _yaw_to(d.robot, d.goal, rng))
    spacing = rng.uniform(1.8, 2.4)  # [m] surface to surface: the planner needs 1.74 m
    want = int(rng.integers(18, 32))
    placed: list = []
    centres, reaches = np.zeros((0, 2)), np.zeros(0)  # bounding circles: a conservative gap
    for _ in range(1500):
        if len(placed) >= want:
            break
        x, y = rng.uniform(3.5, d.w - 3.5), rng.uniform(0.8, d.h - 0.8)
        if rng.random() < 0.5:
            ob = Circle(x, y, rng.uniform(0.2, 0.5))
        else:
            ob = Box(x, y, *rng.uniform(0.4, 1.2, 2), rng.uniform(-math.pi, math.pi))
        reach = ob.radius if isinstance(ob, Circle) else 0.5 * math.hypot(ob.length, ob.width)
        if not (reach < x < d.w - reach and reach < y < d.h - reach):
            continue
        gaps = np.hypot(*(centres - (x, y)).T) - reaches - reach
        if gaps.size == 0 or gaps.min() >= spacing:
            placed.append(ob)
            centres, reaches = np.vstack([centres, (x, y)]), np.append(reaches, reach)
    d.obstacles = placed
    d.description = f"a dense field of {len(placed)} obstacles about {spacing:.1f} m apart"
    return d


def _facing_wall(rng) -> _Draft:
    d = _arena(rng)
    x, y = rng.uniform(2.0, 0.35 * d.w), rng.uniform(0.35, 0.65) * d.h
    ahead, span = rng.uniform(1.1, 1.6), rng.uniform(4.0, 8.0)
    wx = x + ahead + THICK / 2
    off = rng.uniform(-0.3, 0.3) * span
    d.wall(wx - THICK / 2, y + off - span / 2, wx + THICK / 2, y + off + span / 2)
    d.robot = (x, y, float(rng.uniform(-0.15, 0.15)))
    d.goal = (rng.uniform(wx + 2.0, d.w - 1.5), y + rng.uniform(-2.0, 2.0))
    d.description = f"the start faces a {span:.1f} m wall {ahead:.1f} m ahead, the goal behind it"
    return d


def _room_exit(rng) -> _Draft:
    d = _arena(rng)
    rw, rh = rng.uniform(5.0, 8.0), rng.uniform(5.0, min(8.0, d.h - 3.0))
    x0, y0 = rng.uniform(1.5, 0.3 * d.w), rng.uniform(1.5, d.h - 1.5 - rh)
    x1, y1 = x0 + rw, y0 + rh
    exit_w = rng.uniform(2.0, 2.6)
    side = int(rng.integers(3))  # 0: bottom, 1: top, 2: the side away from the goal
    walls = {"bottom": (x0, y0, x1, y0), "top": (x0, y1, x1, y1), "left": (x0, y0, x0, y1),
             "right": (x1, y0, x1, y1)}  # fmt: skip
    door = ("bottom", "top", "left")[side]
    for name, (a, b, c, e) in walls.items():
        if name != door:
            d.wall(a - THICK / 2, b - THICK / 2, c + THICK / 2, e + THICK / 2)
            continue
        if name in ("bottom", "top"):
            s = rng.uniform(x0 + 0.5, x1 - 0.5 - exit_w)
            d.wall(a - THICK / 2, b - THICK / 2, s, b + THICK / 2)
            d.wall(s + exit_w, b - THICK / 2, c + THICK / 2, b + THICK / 2)
        else:
            s = rng.uniform(y0 + 0.5, y1 - 0.5 - exit_w)
            d.wall(a - THICK / 2, b - THICK / 2, a + THICK / 2, s)
            d.wall(a - THICK / 2, s + exit_w, a + THICK / 2, e + THICK / 2)
    d.robot = (x0 + rw * rng.uniform(0.3, 0.7), y0 + rh * rng.uniform(0.3, 0.7), 0.0)
    d.goal = (rng.uniform(x1 + 2.0, d.w - 1.2), rng.uniform(1.5, d.h - 1.5))
    d.robot = (*d.robot[:2], _yaw_to(d.robot, d.goal, rng, spread=math.pi))
    d.description = f"a {rw:.1f} m x {rh:.1f} m room whose one {exit_w:.1f} m exit is on its {door}"
    return d


def _open_line(rng) -> _Draft:
    d = _arena(rng)
    y = rng.uniform(0.3, 0.7) * d.h
    d.robot = (rng.uniform(1.5, 3.0), y, 0.0)
    d.goal = (rng.uniform(d.w - 3.0, d.w - 1.5), y + rng.uniform(-2.0, 2.0))
    d.robot = (*d.robot[:2], _yaw_to(d.robot, d.goal, rng, spread=0.2))
    for _ in range(int(rng.integers(2, 5))):  # a few static obstacles away from the line
        x, oy = rng.uniform(4.0, d.w - 4.0), y + rng.choice([-1, 1]) * rng.uniform(2.5, 5.0)
        if 1.0 < oy < d.h - 1.0:
            d.obstacles.append(Circle(x, oy, rng.uniform(0.3, 0.6)))
    return d


def _crossing(rng) -> _Draft:
    d = _open_line(rng)
    (rx, ry), (gx, gy) = d.robot[:2], d.goal
    n = int(rng.integers(2, 5))
    for t in np.sort(rng.uniform(0.25, 0.8, n)):
        x, y = rx + t * (gx - rx), ry + t * (gy - ry)
        half = rng.uniform(3.0, 5.0)
        a, b = (x, max(0.6, y - half)), (x + rng.uniform(-1, 1), min(d.h - 0.6, y + half))
        a, b = (b, a) if rng.random() < 0.5 else (a, b)
        d.dynamic.append(MovingCircle(float(rng.uniform(0.25, 0.35)), float(rng.uniform(0.3, 0.8)),
                                      *a, waypoints=(a, b)))  # fmt: skip
    d.description = f"{n} walkers crossing the straight way to the goal"
    return d


def _head_on(rng) -> _Draft:
    d = _open_line(rng)
    (rx, ry), (gx, gy) = d.robot[:2], d.goal
    n = int(rng.integers(1, 3))
    for _ in range(n):
        lat = rng.uniform(-0.6, 0.6)
        a = (gx - 0.5 + rng.uniform(-1, 0), gy + lat)
        b = (rx + WALKER_GAP + 0.5, ry + lat)
        d.dynamic.append(MovingCircle(float(rng.uniform(0.25, 0.35)), float(rng.uniform(0.3, 0.7)),
                                      *a, waypoints=(a, b)))  # fmt: skip
    d.description = f"{n} walker(s) coming head-on along the way to the goal"
    return d


FAMILIES: dict[str, Callable[[np.random.Generator], _Draft]] = {
    "u-trap": _u_trap, "cul-de-sac": _cul_de_sac, "long-wall": _long_wall, "doorway": _doorway,
    "corridor": _corridor, "dense": _dense, "facing-wall": _facing_wall, "room-exit": _room_exit,
    "crossing": _crossing, "head-on": _head_on,
}  # fmt: skip


def family_names() -> list[str]:
    """The suite's families, in a fixed order."""
    return list(FAMILIES)


def suite_worlds(name: str = "all", n: int = 12, seed: int = 0) -> list[Scenario]:
    """``n`` worlds of family ``name`` (``all``: ``n`` of every family), named
    ``suite-FAMILY-SEED-I``. Raises :class:`UserError` for an unknown family or n < 1."""
    if name != "all" and name not in FAMILIES:
        raise UserError(f"unknown suite {name!r} (known: all, {', '.join(FAMILIES)})")
    if n < 1:
        raise UserError(f"the suite needs at least 1 world per family, got {n}")
    names = list(FAMILIES) if name == "all" else [name]
    return [suite_world(f, i, seed) for f in names for i in range(n)]


def suite_world(family: str, index: int, seed: int = 0) -> Scenario:
    """World ``index`` of ``family`` under ``seed`` (module docstring): the first valid draw."""
    if family not in FAMILIES:
        raise UserError(f"unknown suite family {family!r} (known: {', '.join(FAMILIES)})")
    rng = np.random.default_rng([seed, zlib.crc32(family.encode()), index])  # order-free
    name = f"suite-{family}-{seed}-{index:03d}"
    for _ in range(DRAWS):
        draft = _mirror(FAMILIES[family](rng), bool(rng.random() < 0.5), bool(rng.random() < 0.5))
        sc = _validate(draft, name)
        if sc is not None:
            return sc
    raise RuntimeError(f"{name}: no valid draw in {DRAWS} tries")  # a generator bug


def _mirror(d: _Draft, flip_x: bool, flip_y: bool) -> _Draft:
    """The draft mirrored left-right and/or top-bottom (the families draw in one frame)."""

    def pt(x, y):
        return (d.w - x if flip_x else x, d.h - y if flip_y else y)

    def yaw(a):
        a = math.pi - a if flip_x else a
        return math.atan2(math.sin(-a if flip_y else a), math.cos(a))

    def ob(o):
        if isinstance(o, Circle):
            return Circle(*pt(o.x, o.y), o.radius)
        return Box(*pt(o.x, o.y), o.length, o.width, -o.yaw if flip_x != flip_y else o.yaw)

    dyn = [MovingCircle(m.radius, m.speed, *pt(m.x, m.y), tuple(pt(*p) for p in m.waypoints),
                        m.loop) for m in d.dynamic]  # fmt: skip
    return _Draft(d.w, d.h, (*pt(*d.robot[:2]), yaw(d.robot[2])), pt(*d.goal),
                  [ob(o) for o in d.obstacles], dyn, d.description)  # fmt: skip


def _validate(d: _Draft, name: str) -> Scenario | None:
    """The draft as a parsed Scenario, or None if it breaks a rule of the module docstring."""
    obs = d.obstacles
    for (px, py), need in ((d.robot[:2], START_CLEARANCE), (d.goal, GOAL_CLEARANCE)):
        if float(clearance(px, py, d.w, d.h, obs)) < need:
            return None
    if any(math.dist((m.x, m.y), d.robot[:2]) < WALKER_GAP for m in d.dynamic):
        return None
    path = plan_static(d.w, d.h, obs, d.robot[:2], d.goal)
    if path is None:
        return None
    length = float(sum(math.dist(a, b) for a, b in zip(path[:-1], path[1:], strict=True)))
    try:
        return parse_scenario(_as_yaml_data(d, name, length), source=name)
    except ScenarioError:
        return None


def plan_static(width: float, height: float, obstacles, start, goal):
    """The global planner's path [m] through the static obstacles, or None (0.1 m cells)."""
    spec = GridSpec(width, height, 0.1)
    xs, ys = spec.centres()
    mask = np.zeros(spec.shape, dtype=bool)
    for ob in obstacles:  # every cell a surface point lies in
        mask |= surface_distances(ob, xs[None, :], ys[:, None]) <= 0.5 * math.sqrt(2) * 0.1
    planner = GlobalPlanner(spec)
    planner.set_map(mask)
    return planner.plan(tuple(start), tuple(goal))


def _as_yaml_data(d: _Draft, name: str, path_length: float) -> dict:
    """The draft in the scenario file's form (so it is checked exactly as a file is)."""

    def ob(o):
        if isinstance(o, Circle):
            return {"shape": "circle", "x": o.x, "y": o.y, "radius": o.radius}
        return {"shape": "box", "x": o.x, "y": o.y, "length": o.length, "width": o.width,
                "yaw": o.yaw}  # fmt: skip

    dyn = [
        {"shape": "circle", "radius": m.radius, "speed": m.speed, "loop": m.loop,
         "waypoints": [list(p) for p in m.waypoints]}
        for m in d.dynamic
    ]  # fmt: skip
    steps = max(500, int(math.ceil(path_length / 0.1 * 2.5)))  # 2.5x the path at 1 m/s
    return {
        "name": name, "description": d.description, "arena": {"width": d.w, "height": d.h},
        "robot": {"x": d.robot[0], "y": d.robot[1], "yaw": d.robot[2]},
        "goal": {"x": d.goal[0], "y": d.goal[1]}, "obstacles": [ob(o) for o in d.obstacles],
        "dynamic": dyn, "max_steps": steps,
    }  # fmt: skip
