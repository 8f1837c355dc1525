"""The planner and the scripted operator that stands in for the human expert (phase 3)."""

from __future__ import annotations

import math
import statistics
import time

import numpy as np
import pytest

from twinnav.envs.core import NavCore
from twinnav.human.keys import KEYMAP
from twinnav.human.planner import path_length, plan_path
from twinnav.human.scripted import ScriptedOperator
from twinnav.human.teleop import TeleopState
from twinnav.sim.geometry import clearance, surface_distance
from twinnav.sim.layout import Layout
from twinnav.sim.scenario import Box, Circle, Scenario, load_scenario

W, H = 20.0, 15.0  # [m] the paper's arena
INFLATION = 0.8  # [m] the planner's default
LOS_TOL = 0.0125  # [m] a shortened segment is checked every quarter of a 0.1 m cell
NINE = set(KEYMAP)
MOVING = NINE - {"s"}


def samples(path, step=0.01):
    """Points every ``step`` metres along a polyline, (n, 2)."""
    out = [np.asarray(path[0], dtype=float)]
    for a, b in zip(path[:-1], path[1:], strict=True):
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        n = max(1, math.ceil(np.hypot(*(b - a)) / step))
        out.extend(a + (b - a) * t for t in np.arange(1, n + 1) / n)
    return np.array(out)


def path_clearance(path, obstacles):
    p = samples(path)
    return clearance(p[:, 0], p[:, 1], W, H, obstacles)


def wall_x(x, gaps, thickness=0.4):
    """A wall across the arena at ``x`` with openings ``gaps`` [(y_lo, y_hi)], as boxes."""
    edges = [0.0] + [v for g in gaps for v in g] + [H]
    out = []
    for lo, hi in zip(edges[::2], edges[1::2], strict=True):
        out.append(Box(x, 0.5 * (lo + hi), thickness, hi - lo))
    return out


# -- the planner ---------------------------------------------------------------------------------


def test_clearance_matches_the_scalar_geometry():
    obstacles = [Circle(4.0, 5.0, 0.7), Box(12.0, 9.0, 3.0, 1.0, 0.7), Box(8.0, 3.0, 1.0, 2.0)]
    rng = np.random.default_rng(1)
    pts = rng.uniform((0.0, 0.0), (W, H), size=(500, 2))
    got = clearance(pts[:, 0], pts[:, 1], W, H, obstacles)
    want = [
        min(x, W - x, y, H - y, *(surface_distance(o, x, y) for o in obstacles)) for x, y in pts
    ]
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_path_goes_around_a_wall():
    wall = [Box(10.0, 7.5, 0.4, 9.0)]  # from y = 3 to 12
    path = plan_path(W, H, wall, (5.0, 7.5), (15.0, 7.5))
    assert path is not None
    assert path[0] == (5.0, 7.5) and path[-1] == (15.0, 7.5)
    assert path_clearance(path, wall).min() >= INFLATION - LOS_TOL
    p = samples(path)
    at_wall = p[np.abs(p[:, 0] - 10.0) < 0.05, 1]
    assert ((at_wall > 12.0 + INFLATION) | (at_wall < 3.0 - INFLATION)).all()
    assert len(path) <= 6  # shortened: a few corners, not a staircase of cells
    # Close to the shortest way: tangent to the inflated top corners, over the top, and down.
    d = math.hypot(10.0 - 0.2 - 5.0, 12.0 - 7.5)  # start to the top-left corner
    turn = 2 * (math.atan2(4.5, 4.8) + math.asin(INFLATION / d))  # [rad] turned at the corners
    best = 2 * math.sqrt(d * d - INFLATION**2) + 0.4 + INFLATION * turn
    assert best <= path_length(path) < 1.03 * best


def test_path_goes_through_a_doorway():
    walls = wall_x(10.0, [(6.4, 8.6)])  # a 2.2 m door
    path = plan_path(W, H, walls, (3.0, 2.0), (17.0, 13.0))
    assert path is not None
    assert path_clearance(path, walls).min() >= INFLATION - LOS_TOL
    p = samples(path)
    crossing = p[np.abs(p[:, 0] - 10.0) < 0.05, 1]
    assert ((crossing > 6.4) & (crossing < 8.6)).all()


def test_a_door_narrower_than_twice_the_inflation_is_closed():
    walls = wall_x(10.0, [(6.9, 8.1)])  # 1.2 m < 2 x 0.8 m
    assert plan_path(W, H, walls, (3.0, 7.5), (17.0, 7.5)) is None
    assert plan_path(W, H, walls, (3.0, 7.5), (17.0, 7.5), inflation=0.4) is not None


def test_no_path_to_a_walled_off_goal():
    ring = [Box(15.0, 10.0, 4.0, 0.3), Box(15.0, 6.0, 4.0, 0.3)]
    ring += [Box(13.0, 8.0, 0.3, 4.3), Box(17.0, 8.0, 0.3, 4.3)]
    assert plan_path(W, H, ring, (3.0, 7.5), (15.0, 8.0)) is None


def test_start_inside_the_inflation_steps_out_then_keeps_clear():
    obstacles = [Circle(4.2, 7.5, 0.6)]
    start = (2.85, 7.5)  # clearance 0.75 m: inside the 0.8 m inflation, not yet colliding
    path = plan_path(W, H, obstacles, start, (17.5, 8.0))
    assert path is not None and path[0] == start
    c = path_clearance(path, obstacles)
    assert c.min() >= 0.75 - LOS_TOL  # never closer than the robot already is
    out = int(np.argmax(c >= INFLATION - LOS_TOL))  # first sample clear of the inflation
    assert out * 0.01 < 0.5  # the escape is short: a prefix of the path
    assert (c[out:] >= INFLATION - LOS_TOL).all()  # and it never comes back


def test_goal_inside_the_inflation_is_reached_by_a_suffix():
    obstacles = [Circle(15.0, 7.5, 0.6)]
    goal = (13.7, 7.5)  # clearance 0.7 m
    path = plan_path(W, H, obstacles, (3.0, 7.5), goal)
    assert path is not None and path[-1] == goal
    c = path_clearance(path, obstacles)
    assert c.min() >= 0.7 - LOS_TOL
    inside = np.flatnonzero(c < INFLATION - LOS_TOL)
    assert inside.size and inside[0] * 0.01 > path_length(path) - 0.5  # only near the goal


def test_starting_inside_opens_no_narrow_gap_elsewhere():
    # The start lies in the inflation of the left wall piece; the only way on is a 1.2 m gap.
    walls = wall_x(10.0, [(6.9, 8.1)])
    start = (10.0 - 0.2 - 0.75, 3.0)  # 0.75 m from the wall, facing nothing in particular
    assert plan_path(W, H, walls, start, (17.0, 7.5)) is None


def test_start_on_the_goal_cell():
    assert plan_path(W, H, [], (5.01, 5.02), (5.05, 5.07)) == [(5.01, 5.02), (5.05, 5.07)]


def test_planner_timing(record_property):
    """Measured, not asserted: the 20 m x 15 m arena at 0.1 m (30,000 cells)."""
    sc = load_scenario("test-close")
    args = (sc.width, sc.height, list(sc.obstacles), sc.robot[:2], sc.goal)
    assert plan_path(*args) is not None  # compiled (or loaded from numba's cache) here
    times = []
    for _ in range(21):
        t0 = time.perf_counter()
        plan_path(*args)
        times.append(time.perf_counter() - t0)
    median_ms = 1000.0 * statistics.median(times)
    record_property("plan_path_median_ms", median_ms)
    print(f"plan_path on test-close, 200 x 150 cells: median {median_ms:.1f} ms of 21")


# -- the scripted operator -----------------------------------------------------------------------


class Recorder:
    """A teleop that records every press (and passes it on to a real TeleopState)."""

    def __init__(self, enabled: bool = True):
        self.state = TeleopState(enabled=enabled, clock=lambda: 0.0)
        self.presses: list[tuple[str, float]] = []

    def press(self, key, now=None):
        self.presses.append((key, now))
        return self.state.press(key, now)

    def keys(self) -> str:
        return "".join(k for k, _ in self.presses)


def test_turns_towards_the_path_and_reacts_late():
    pad = Recorder()
    op = ScriptedOperator(pad, W, H, reaction_delay=0.3, delay_jitter=0.0)
    pose = (10.0, 7.5, 0.0)  # open space, heading +x
    seen = {}
    for k in range(12):
        t = k * 0.1
        goal = (10.0, 12.0) if k < 5 else (10.0, 3.0)  # left until 0.4 s, then right
        pressed = op.observe(t, pose, goal, [])
        seen[round(t, 1)] = pressed
    assert [seen[t] for t in (0.0, 0.1, 0.2)] == [None, None, None]  # still reacting
    assert pad.presses[0] == ("l", pytest.approx(0.3))  # what it saw at 0.0
    assert [seen[t] for t in (0.3, 0.4, 0.5, 0.6, 0.7)] == ["l"] * 5  # seen 0.0 ... 0.4
    assert [seen[t] for t in (0.8, 0.9, 1.0, 1.1)] == ["r"] * 4  # seen from 0.5 on
    assert op.engaged and op.steps_used == 9


def test_first_press_never_before_the_reaction_delay():
    for delay in (0.0, 0.25, 0.3, 0.7):
        pad = Recorder()
        op = ScriptedOperator(pad, W, H, reaction_delay=delay, seed=3)
        for k in range(20):
            op.observe(1.0 + k * 0.05, (10.0, 7.5, math.pi), (16.0, 7.5), [])
        assert pad.presses, delay
        assert pad.presses[0][1] >= 1.0 + delay - 1e-9


def test_hands_back_after_its_assisted_steps():
    pad = Recorder()
    op = ScriptedOperator(pad, W, H, assist_steps=5)
    for k in range(40):  # facing away from the goal: it turns, and runs out of steps first
        op.observe(k * 0.1, (10.0, 7.5, math.pi), (16.0, 7.5), [])
    assert pad.keys() == "lllll" + "s" or pad.keys() == "rrrrr" + "s"
    assert op.steps_used == 5 and op.finished and not op.engaged
    assert not pad.state.engaged and pad.state.command(4.0) is None


def test_hands_back_at_once_when_nothing_is_tight():
    pad = Recorder()
    op = ScriptedOperator(pad, W, H)
    for k in range(10):  # open space, facing the goal
        op.observe(k * 0.1, (5.0, 7.5, 0.0), (16.0, 7.5), [Circle(12.0, 3.0, 0.5)])
    assert pad.keys() == "s" and pad.presses[0][1] >= 0.3 - 1e-9
    assert op.steps_used == 0 and op.finished
    assert "clear" in op.last_reason


def test_backs_out_when_an_obstacle_is_close_in_front():
    pad = Recorder()
    op = ScriptedOperator(pad, W, H)
    obstacles = [Circle(4.2, 7.5, 0.6)]
    for k in range(5):
        op.observe(k * 0.1, (2.85, 7.5, 0.0), (17.5, 8.0), obstacles)  # 0.75 m, dead ahead
    assert pad.presses and pad.presses[0][0] in {"b", "d", "z"}


# A tight spot recorded from a mission (test-static, seed 1, the twin's mirrored obstacles at its
# first halt): 0.98 m from the diamond-shaped box between the robot and the goal.
TIGHT_SPOT = dict(
    pose=(13.862, 8.802, 0.401),
    goal=(17.5, 8.0),
    obstacles=[
        Circle(10.013, 8.489, 0.487), Circle(13.012, 5.483, 0.704), Circle(9.001, 12.517, 0.396),
        Box(15.503, 8.506, 0.995, 1.003, -0.769), Box(8.074, 5.253, 0.994, 0.272, -1.173),
        Box(12.461, 10.995, 2.010, 0.998, -0.298), Box(6.004, 9.637, 0.728, 0.1, -1.373),
    ],
)  # fmt: skip


def test_in_a_tight_spot_it_plans_on_from_where_it_is_not_back_out_of_the_comfort_band():
    """Closer than the comfortable 1.0 m plan would keep, far enough for 0.9 m: the 1.0 m plan
    first climbs out of its inflation -- away from the box, about 2 rad off the heading, which
    takes all 30 assisted steps to turn to at 0.5 rad/s. The operator plans at 0.9 m there,
    turns briefly and drives on."""
    pose, goal, obstacles = TIGHT_SPOT["pose"], TIGHT_SPOT["goal"], TIGHT_SPOT["obstacles"]
    here = clearance(pose[0], pose[1], W, H, obstacles)
    assert 0.95 < here < 1.0
    sc = Scenario("tight", W, H, pose, goal)
    core = NavCore(sc, 1)
    circles = tuple(o for o in obstacles if isinstance(o, Circle))
    boxes = tuple(o for o in obstacles if isinstance(o, Box))
    core.reset(0, Layout(circles, boxes, (), pose, goal))
    pad = Recorder()
    op = ScriptedOperator(pad, W, H, assist_steps=30, delay_jitter=0.0)
    for k in range(40):
        op.observe(k * 0.1, tuple(core.poses[0]), goal, obstacles)
        cmd = pad.state.command(k * 0.1)
        core.step(core.config.twist_to_action(*(cmd or (0.0, 0.0)))[None])
        assert not core.collided[0]
    keys = pad.keys()
    turns = sum(k in "lr" for k in keys)
    assert turns < 10 and sum(k in "faw" for k in keys) > 15  # mostly driving, not turning
    assert path_clearance(op.path, obstacles).min() >= 0.9 - LOS_TOL
    # it got on: nearer the goal than it started
    assert np.hypot(*(core.poses[0, :2] - goal)) < np.hypot(pose[0] - goal[0], pose[1] - goal[1])
    # with room, it keeps the comfortable plan
    op.reset()
    op.observe(0.0, (2.0, 2.0, 0.0), (6.0, 2.0), obstacles)
    assert op.path == plan_path(W, H, obstacles, (2.0, 2.0), (6.0, 2.0), 1.0)


def test_plans_on_the_mirrored_obstacles_only():
    pad = Recorder()
    op = ScriptedOperator(pad, W, H)
    phantom = Box(10.0, 7.5, 0.5, 8.0)  # the twin thinks there is a wall; there may be none
    op.observe(0.0, (5.0, 7.5, 0.0), (15.0, 7.5), [phantom])
    assert op.path is not None
    assert path_clearance(op.path, [phantom]).min() >= INFLATION - LOS_TOL
    op.reset()
    op.observe(0.0, (5.0, 7.5, 0.0), (15.0, 7.5), [])  # the twin sees nothing: straight on
    assert op.path == [(5.0, 7.5), (15.0, 7.5)]


def test_rejected_presses_do_not_count():
    pad = Recorder(enabled=False)  # the twin does not allow a human now
    op = ScriptedOperator(pad, W, H, assist_steps=3)
    for k in range(20):
        op.observe(k * 0.1, (10.0, 7.5, math.pi), (16.0, 7.5), [])
    assert pad.presses and op.steps_used == 0 and not op.engaged and not op.finished


def test_reset_starts_a_new_episode():
    pad = Recorder()
    op = ScriptedOperator(pad, W, H, assist_steps=2)
    for k in range(10):
        op.observe(k * 0.1, (10.0, 7.5, math.pi), (16.0, 7.5), [])
    assert op.finished and op.observe(1.0, (10.0, 7.5, math.pi), (16.0, 7.5), []) is None
    op.reset()
    assert not op.finished and op.steps_used == 0
    pressed = [op.observe(2.0 + k * 0.1, (10.0, 7.5, math.pi), (16.0, 7.5), []) for k in range(5)]
    assert pressed[:3] == [None, None, None] and pressed[4] in MOVING


# -- driving a virtual robot ---------------------------------------------------------------------


def drive_test_close(assist_steps: int, steps: int = 200):
    """The operator drives ``test-close`` through a real TeleopState; returns the record.

    Before the first press and after the hand-back the test holds the robot still (the agent's
    part is not under test). The operator gets the scenario's obstacles as the mirrored ones.
    """
    sc = load_scenario("test-close")
    core = NavCore(sc, 1)
    core.reset(0)
    pad = Recorder()
    op = ScriptedOperator(pad, sc.width, sc.height, assist_steps=assist_steps)
    dt = core.config.dt
    poses, collided, first_past = [], False, None
    for k in range(steps):
        now = k * dt
        op.observe(now, tuple(core.poses[0]), tuple(core.goals[0]), list(sc.obstacles))
        cmd = pad.state.command(now)
        v, omega = (0.0, 0.0) if cmd is None else cmd
        core.step(core.config.twist_to_action(v, omega)[None])
        collided |= bool(core.collided[0])
        poses.append(tuple(core.poses[0]))
        if first_past is None and core.poses[0, 0] > 4.2 + 0.6 + 0.7:
            first_past = op.steps_used
        if op.finished and cmd is None:
            break
    return sc, op, pad, np.array(poses), collided, first_past


def test_operator_turns_the_robot_clear_of_a_close_obstacle_in_40_steps():
    sc, op, pad, poses, collided, _ = drive_test_close(assist_steps=40)
    circle = sc.obstacles[0]
    assert not collided
    assert set(pad.keys()) <= NINE
    assert op.steps_used == 40 and pad.keys().endswith("s") and pad.keys().count("s") == 1
    assert pad.presses[0][1] >= 0.3 - 1e-9
    # At the hand-back the obstacle is abeam or behind (no longer in front), more than 1 m off.
    x, y, yaw = poses[-1]
    bearing = math.atan2(circle.y - y, circle.x - x) - yaw
    assert abs((bearing + math.pi) % (2 * math.pi) - math.pi) > math.radians(90.0)
    assert surface_distance(circle, x, y) > 1.0
    c = clearance(poses[:, 0], poses[:, 1], sc.width, sc.height, sc.obstacles)
    assert c.min() >= 0.7 + 0.04  # it never got close to a collision either


def test_operator_drives_past_a_close_obstacle_without_collision():
    sc, op, pad, poses, collided, first_past = drive_test_close(assist_steps=120)
    assert not collided
    assert set(pad.keys()) <= NINE
    assert first_past is not None and first_past <= 110  # x > 5.5 m: past the obstacle
