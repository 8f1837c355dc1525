"""The twin's navigation (remembered map + planner + subgoal) on exact synthetic scans: a U stays
closed while the robot is inside and sees only ahead, a walker is not remembered, the subgoal
leads out of the U, the mirror carries the map's boxes, the method names carry the planner."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from twinnav_tests_twin_synth import make_scan

from twinnav.envs.config import NavConfig
from twinnav.robots.base import Odometry
from twinnav.sim.geometry import clearance
from twinnav.sim.scenario import Box, Circle
from twinnav.twin.mirror import VirtualTwin
from twinnav.twin.navigation import Navigator, method_name, split_method

W, H = 20.0, 15.0
# a U open to the left (towards x = 0): arms along y = 5 and y = 10, closed end at x = 12
U = [Box(10.0, 5.0, 4.0, 0.3), Box(10.0, 10.0, 4.0, 0.3), Box(12.0, 7.5, 0.3, 5.3)]
GOAL = (16.0, 7.5)


def track(x, y, radius=0.3, vx=0.0, vy=0.0, moving=False):
    return SimpleNamespace(x=x, y=y, radius=radius, vx=vx, vy=vy, is_moving=moving)


def see(nav, pose, boxes=(), circles=(), angles=None, tracks=(), times=3):
    for k in range(times):
        scan, _ = make_scan(pose, circles, boxes, (W, H), angles=angles, stamp=0.1 * k)
        nav.observe(scan, pose, tracks)


def near_box(boxes, x, y, tol=0.15):
    return any(abs(b.x - x) <= b.length / 2 + tol and abs(b.y - y) <= b.width / 2 + tol
               for b in boxes)  # fmt: skip


def test_a_u_seen_from_its_mouth_stays_closed_while_the_robot_is_inside():
    nav = Navigator(W, H, GOAL, 0.7)
    see(nav, (5.0, 7.5, 0.0), U)  # from outside the mouth: the whole inside of the U
    inside = (11.0, 7.5, 0.0)
    ahead = np.linspace(-math.pi / 4, math.pi / 4, 90)  # a 90 degree lidar: only the closed end
    see(nav, inside, U, angles=ahead, times=10)
    step = nav.step(inside[:2], now=1.0)
    # both arms, out of view now, are still in the map and in the mirrored world
    for x in (8.5, 9.5, 10.5):
        assert near_box(step.boxes, x, 5.15) and near_box(step.boxes, x, 9.85), x
    # the way to the goal leads out through the mouth, round an arm
    assert step.path is not None and min(p[0] for p in step.path) < 8.0
    assert step.subgoal[0] < inside[0]  # first back out, not into the closed end
    assert step.progress > math.dist(inside[:2], GOAL) + 4.0  # the path, not the straight line


def test_the_map_forgets_what_is_not_there_once_seen_through():
    box = Box(6.0, 7.5, 1.0, 1.0)
    nav = Navigator(W, H, GOAL, 0.7)
    see(nav, (3.0, 7.5, 0.0), [box])
    assert nav.map.occupied().any()
    see(nav, (3.0, 7.5, 0.0), [], times=10)  # it was moved away: the beams see through
    assert not nav.map.occupied().any()


def test_a_moving_walker_is_not_remembered_but_a_still_one_is():
    walker = Circle(6.0, 7.5, 0.3)
    flagged, unflagged = Navigator(W, H, GOAL, 0.7), Navigator(W, H, GOAL, 0.7)
    for k in range(6):  # it walks along y; scans see it at its place of the moment
        c = Circle(6.0, 7.2 + 0.05 * k, 0.3)
        scan, _ = make_scan((3.0, 7.5, 0.0), [c], [], (W, H), stamp=0.1 * k)
        flagged.observe(scan, (3.0, 7.5, 0.0), [track(c.x, c.y, vy=0.5, moving=True)])
        unflagged.observe(scan, (3.0, 7.5, 0.0), [])
    assert not flagged.map.occupied().any()
    assert unflagged.map.occupied().any()  # the same scans without the track: remembered
    # a fast compact track not yet confirmed as moving counts as a mover for the map too
    early = Navigator(W, H, GOAL, 0.7)
    see(early, (3.0, 7.5, 0.0), circles=[walker], tracks=[track(6.0, 7.5, vx=0.5)])
    assert not early.map.occupied().any()


def test_the_goal_in_sight_is_the_subgoal_and_progress_is_the_distance():
    nav = Navigator(W, H, GOAL, 0.7)
    see(nav, (5.0, 7.5, 0.0), [])
    step = nav.step((5.0, 7.5), now=0.0)
    assert step.subgoal == pytest.approx(GOAL)
    assert step.progress == pytest.approx(11.0, abs=0.05)


def test_the_mirror_adds_map_boxes_and_drives_to_the_subgoal():
    twin = VirtualTwin(W, H, GOAL, NavConfig())
    odom = Odometry(0.0, 5.0, 7.5, 0.0, 0.0, 0.0)
    twin.mirror([], odom)
    assert twin.clearance == pytest.approx(5.0)  # only the arena's walls
    wall = Box(6.5, 7.5, 0.2, 2.0)
    twin.mirror([], odom, goal=(5.0, 12.0), map_boxes=[wall])
    assert twin.clearance == pytest.approx(clearance(5.0, 7.5, W, H, [wall]), abs=1e-6)
    assert twin.goal_distance == pytest.approx(4.5)
    assert twin.scenario.goal == GOAL  # the mission's goal is unchanged


def test_map_boxes_are_bounded_and_nearest_first():
    boxes = [Box(2.0 + 1.5 * i, 3.0 + 4.0 * j, 0.4, 0.4) for i in range(11) for j in range(3)]
    nav = Navigator(W, H, GOAL, 0.7, max_boxes=10, box_range=30.0)
    for pose in ((1.0, 1.0, 0.0), (10.0, 1.0, 0.0), (19.0, 1.0, 0.0), (10.0, 14.0, 0.0)):
        see(nav, pose, boxes)
    got = nav.boxes((2.0, 3.0))
    assert len(got) == 10 and len(nav.boxes((2.0, 3.0))) == 10
    d = [math.hypot(b.x - 2.0, b.y - 3.0) for b in got]
    assert d[0] < 0.5 and max(d) < 7.0


def test_method_names_carry_the_planner():
    assert split_method("td3dt+astar") == ("td3dt", "astar")
    assert split_method("hitl") == ("hitl", "none")
    assert method_name("hitl", "astar") == "hitl+astar" and method_name("td3", "none") == "td3"
    with pytest.raises(ValueError, match="planner"):
        split_method("td3dt+rrt")


def test_runtime_rejects_an_unknown_planner():
    from twinnav.twin.runtime import TwinRuntime, TwinSettings

    with pytest.raises(ValueError, match="planner"):
        TwinRuntime(None, W, H, GOAL, None, TwinSettings(method="td3", planner="rrt"))


def test_a_door_too_narrow_for_the_clearance_rule_is_planned_by_the_tight_planner():
    # a wall across the arena at x = 10 with a 2.0 m door (1.74 m <= door < 2.24 m)
    wall = [Box(10.0, 3.25, 0.3, 6.5), Box(10.0, 11.75, 0.3, 6.5)]
    nav = Navigator(W, H, GOAL, 0.7)
    for pose in ((5.0, 7.5, 0.0), (5.0, 3.0, 0.0), (5.0, 12.0, 0.0)):
        see(nav, pose, wall)
    step = nav.step((5.0, 7.5), now=1.0)
    assert nav.planner.path is None  # no way keeps 1.05 m
    assert step.path is not None and any(abs(p[1] - 7.5) < 1.0 for p in step.path)
    assert step.progress == pytest.approx(nav.remaining((5.0, 7.5)))


def _wall_with(gaps):
    """A wall across the arena at x = 10, open over the (y0, y1) ``gaps``."""
    edges = [0.0] + [y for gap in gaps for y in gap] + [H]
    spans = zip(edges[::2], edges[1::2], strict=True)
    return [Box(10.0, (a + b) / 2, 0.3, b - a) for a, b in spans if b > a]


def _plan_through(gaps, start, goal, times=2):
    nav = Navigator(W, H, goal, 0.7)
    wall = _wall_with(gaps)
    for pose in ((5.0, 2.0, 0.0), (5.0, 7.5, 0.0), (5.0, 13.0, 0.0)):
        see(nav, pose, wall)
    steps = [nav.step(start, now=1.0 + k) for k in range(times)]
    return nav, steps


def test_a_long_detour_that_keeps_the_clearance_rule_gives_way_to_the_tight_planners_door():
    # a 2.0 m door at y = 3 beside the start; the only door wide enough for the clearance
    # rule is far off at the top: twice as long a way
    nav, steps = _plan_through([(2.0, 4.0), (12.0, H)], (5.0, 3.0), (16.0, 3.0))
    assert nav.planner.path is not None  # the wide way exists ...
    assert max(p[1] for p in nav.planner.path) > 11.0
    for step in steps:  # ... but the step drives through the door, and stays on it
        assert step.path is not None and max(p[1] for p in step.path) < 5.0
        assert step.progress == pytest.approx(nav.remaining((5.0, 3.0)))
    assert "detour" in steps[0].replanned


def test_a_wide_way_a_little_longer_than_the_tight_one_is_kept():
    # the 2.0 m door at y = 7.5 and a 3 m door just above it: a few metres more, kept
    nav, steps = _plan_through([(6.5, 8.5), (9.5, 12.5)], (5.0, 7.5), (16.0, 7.5))
    for step in steps:
        assert step.path is not None and step.path == nav.planner.path
        assert any(p[1] > 9.5 for p in step.path)


def test_a_subgoal_is_never_nearer_than_min_subgoal_unless_it_is_the_goal():
    from twinnav.twin.navigation import MIN_SUBGOAL

    rng = np.random.default_rng(1)
    circles = [Circle(float(x), float(y), 0.4) for x, y in rng.uniform((6, 2), (14, 13), (25, 2))]
    circles = [c for c in circles if math.dist((c.x, c.y), GOAL) > 1.5]
    nav = Navigator(W, H, GOAL, 0.7)
    pose = (4.0, 7.5, 0.0)
    see(nav, pose, circles=circles)
    checked = 0
    for k in range(40):
        step = nav.step(pose[:2], now=0.1 * k)
        if step.path is None:
            break
        d = math.dist(pose[:2], step.subgoal)
        assert d >= MIN_SUBGOAL - 1e-6 or step.subgoal == pytest.approx(GOAL), d
        checked += 1
        pose = (pose[0] + 0.3 * (step.subgoal[0] - pose[0]) / max(d, 1e-9),
                pose[1] + 0.3 * (step.subgoal[1] - pose[1]) / max(d, 1e-9), 0.0)  # fmt: skip
    assert checked > 5


def test_a_mover_sitting_on_a_mapped_wall_is_the_maps_and_a_walker_beside_it_is_not():
    wall = Box(8.0, 7.0, 1.6, 0.3)  # a short wall piece, seen from above: its surface y = 7.15
    nav = Navigator(W, H, GOAL, 0.7)
    see(nav, (8.0, 10.0, -math.pi / 2), [wall])
    assert nav.map.occupied().any()
    # a circle fitted to the wall's end, its centre just behind the surface, "moving" along it
    wall_end = track(8.6, 7.05, radius=0.67, vx=-0.22, moving=True)
    walker = track(8.6, 7.15 + 0.35, radius=0.3, vx=-0.5, moving=True)  # 5 cm from the wall
    loner = track(4.0, 12.0, radius=0.3, vy=0.5, moving=True)
    assert nav.unmapped([wall_end, walker, loner]) == [walker, loner]
    # the same circle off the map is a mover again: the map decides, not the fit's size alone
    assert nav.unmapped([track(8.6, 3.0, radius=0.67, vx=-0.22, moving=True)]) != []
    # a person-sized mover is never the map's, even on cells its own early returns left
    on_cells = track(8.6, 7.1, radius=0.3, vx=-0.5, moving=True)
    assert nav.unmapped([on_cells]) == [on_cells]


def test_the_mirror_takes_confirmed_movers_and_the_returns_of_unconfirmed_fast_tracks():
    still = track(6.0, 7.5)
    walking = track(8.0, 7.5, vy=0.5, moving=True)
    early = track(6.0, 7.5, vx=0.6)  # fast and compact, not yet confirmed as moving
    assert Navigator(W, H, GOAL, 0.7).unmapped([still, walking, early]) == [walking]
    # the early track's returns are not remembered, but this cycle's mirror has their cells
    nav = Navigator(W, H, GOAL, 0.7)
    see(nav, (3.0, 7.5, 0.0), circles=[Circle(6.0, 7.5, 0.3)], tracks=[early])
    assert not nav.map.occupied().any()
    cells = nav.step((3.0, 7.5), now=0.0).boxes
    assert cells and all(math.hypot(b.x - 6.0, b.y - 7.5) <= 0.3 + 0.1 for b in cells)
    assert min(b.x for b in cells) == pytest.approx(5.75, abs=0.06)  # the near side, seen
    nav.observe(make_scan((3.0, 7.5, 0.0), [], [], (W, H), stamp=1.0)[0], (3.0, 7.5, 0.0), [])
    assert nav.step((3.0, 7.5), now=1.0).boxes == ()  # gone with the next sweep


def test_with_a_planner_the_twin_sees_a_corner_as_the_map_holds_it():
    from twinnav.robots.simulated import SimulatedRobot
    from twinnav.sim.scenario import parse_scenario
    from twinnav.twin.runtime import TwinRuntime, TwinSettings

    sc = parse_scenario({
        "name": "l-corner", "arena": {"width": 12.0, "height": 10.0},
        "robot": {"x": 4.0, "y": 4.0, "yaw": 3.9}, "goal": {"x": 10.0, "y": 8.0},
        "obstacles": [  # an L of two 0.3 m walls, the robot 1.2 m from each, facing the corner
            {"shape": "box", "x": 4.5, "y": 2.65, "length": 4.0, "width": 0.3, "yaw": 0.0},
            {"shape": "box", "x": 2.65, "y": 4.5, "length": 0.3, "width": 4.0, "yaw": 0.0},
        ],
    })  # fmt: skip
    robot = SimulatedRobot(sc, "default", seed=0)
    still = NavConfig().twist_to_action(0.0, 0.0)

    class Still:
        def act(self, obs, noise_sigma=0.0, rng=None):
            return np.broadcast_to(still, np.asarray(obs).shape[:-1] + (2,)).copy()

    st = TwinSettings(method="td3dt", planner="astar", max_steps=5, max_retrainings=0)
    rt = TwinRuntime(robot, sc.width, sc.height, sc.goal, Still(), st,
                     buffers=(None, None, None), say=None)  # fmt: skip
    for _ in range(5):
        rt.cycle()
        robot.advance(0.1)
    assert rt.twin.circles == []  # no fitted shapes: the map's boxes alone
    assert len(rt.twin.boxes) >= 2
    truth = robot.truth()["clearance"]
    # the map's cells: at most a cell closer than the truth, never farther (a safe error)
    assert truth - 0.1 <= rt.twin.clearance <= truth + 0.02


def _dead_end_with_bump(bump: float, width: float = 2.0):
    """A dead end ``width`` wide open to the right, the robot inside facing its closed end, the
    goal beyond that end; ``bump`` [m]: a 0.6 m piece of one wall's face that stands that much
    further in (as a face's returns spill into the cell before it)."""
    lo, hi = 7.5 - width / 2, 7.5 + width / 2
    walls = [Box(9.0, lo - 0.15, 6.0, 0.3), Box(9.0, hi + 0.15, 6.0, 0.3),
             Box(5.85, 7.5, 0.3, width + 0.6)]  # fmt: skip
    if bump > 0:
        walls.append(Box(8.0, hi - bump / 2, 0.6, bump))
    nav = Navigator(W, H, (2.0, 7.5), 0.7)
    see(nav, (7.0, 7.5, math.pi), walls)
    see(nav, (7.0, 7.5, 0.0), walls)
    return nav, walls, nav.step((7.0, 7.5), now=1.0)


def test_a_corridor_whose_wall_bulges_by_a_cell_still_leads_out_of_the_dead_end():
    nav, walls, step = _dead_end_with_bump(0.04)
    # 0.96 m from the bulge, less than the robot's own 1.0 m: neither the wide nor the tight
    # planner may pass it from a start inside their inflation
    assert nav.planner.path is None and nav.tight.path is None
    # the centred planner keeps the look-ahead's floor to the cells' centres: out, then round
    assert step.path is not None and step.path == nav.centred.path
    assert step.subgoal[0] > 7.5 and max(p[0] for p in step.path) > 12.0
    assert step.progress == pytest.approx(nav.remaining((7.0, 7.5)))
    # and the wide planner takes over again once it has a way (the robot is out)
    see(nav, (14.0, 7.5, math.pi), walls)
    out = nav.step((14.0, 7.5), now=3.0)
    assert out.path is not None and out.path == nav.planner.path


def test_a_door_narrower_than_the_look_aheads_floor_stays_closed_to_every_planner():
    wall = _wall_with([(6.75, 8.25)])  # a 1.5 m door: the robot needs 1.6 m
    nav = Navigator(W, H, GOAL, 0.7)
    for pose in ((5.0, 7.5, 0.0), (5.0, 3.0, 0.0), (5.0, 12.0, 0.0)):
        see(nav, pose, wall)
    step = nav.step((5.0, 7.5), now=1.0)
    assert nav.planner.path is None and nav.tight.path is None and nav.centred.path is None
    assert step.path is None and step.subgoal == GOAL
