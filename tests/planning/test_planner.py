"""The global planner on rasterized worlds: ways out of traps, round long walls, clear refusals,
subgoals and replan triggers."""

import math

import numpy as np
import pytest

from twinnav.planning import GlobalPlanner, GridSpec, PlannerConfig, clearance_from_mask
from twinnav.planning.astar import plan_on_grid
from twinnav.planning.grid import _edt_squared
from twinnav.sim.geometry import clearance, surface_distances
from twinnav.sim.scenario import Box

SPEC = GridSpec(20.0, 15.0, 0.1)
CFG = PlannerConfig()


def rasterize(obstacles, spec=SPEC):
    """Cells touched by an obstacle: every surface point lies in a marked cell."""
    xs, ys = spec.centres()
    mask = np.zeros(spec.shape, dtype=bool)
    for ob in obstacles:
        mask |= (
            surface_distances(ob, xs[None, :], ys[:, None]) <= 0.5 * math.sqrt(2) * spec.resolution
        )
    return mask


def planner_for(obstacles, config=CFG):
    p = GlobalPlanner(SPEC, config)
    p.set_map(rasterize(obstacles))
    return p


def true_min_clearance(path, obstacles):
    pts = []
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(2, int(math.dist(a, b) / 0.02))
        t = np.linspace(0.0, 1.0, n)
        pts.append(np.c_[a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])])
    p = np.vstack(pts)
    return float(clearance(p[:, 0], p[:, 1], SPEC.width, SPEC.height, obstacles).min())


U_TRAP = [Box(10.0, 5.0, 4.0, 0.3), Box(10.0, 10.0, 4.0, 0.3), Box(12.0, 7.5, 0.3, 5.3)]


def test_exact_distance_transform_matches_brute_force():
    rng = np.random.default_rng(0)
    for _ in range(10):
        occ = rng.random((31, 47)) < rng.uniform(0.005, 0.2)
        occ[rng.integers(31), rng.integers(47)] = True
        rr, cc = np.nonzero(occ)
        r, c = np.mgrid[0:31, 0:47]
        brute = ((r[..., None] - rr) ** 2 + (c[..., None] - cc) ** 2).min(-1)
        np.testing.assert_allclose(_edt_squared(occ), brute)


def test_clearance_counts_the_arena_walls_and_the_nearest_point_of_a_cell():
    spec = GridSpec(4.0, 3.0, 0.1)
    occ = np.zeros(spec.shape, dtype=bool)
    occ[15, 25] = True  # the cell [2.5, 2.6] x [1.5, 1.6]
    clear = clearance_from_mask(occ, spec)
    assert clear[15, 15] == pytest.approx(1.0 - 0.5 * math.sqrt(2) * 0.1)
    assert clear[0, 0] == pytest.approx(0.05)  # the wall is nearer


def test_a_u_trap_with_the_goal_behind_its_closed_end_gets_a_way_around():
    p = planner_for(U_TRAP)
    path = p.plan((10.5, 7.5), (15.0, 7.5))  # start inside the U
    assert path is not None
    assert min(x for x, _ in path) < 8.0  # out of the mouth first
    assert true_min_clearance(path, U_TRAP) >= CFG.inflation - 1e-6


def test_a_long_wall_gets_a_way_round_its_far_end():
    wall = [Box(10.0, 6.0, 0.3, 12.0)]  # from the bottom wall up to y = 12: 3 m gap at the top
    p = planner_for(wall)
    path = p.plan((5.0, 3.0), (15.0, 3.0))
    assert path is not None
    assert max(y for _, y in path) > 12.0
    assert true_min_clearance(path, wall) >= CFG.inflation - 1e-6


def test_no_way_through_gives_none():
    wall = [Box(10.0, 7.5, 0.3, 15.0)]
    p = planner_for(wall)
    assert p.plan((5.0, 7.5), (15.0, 7.5)) is None
    p = planner_for(wall)
    step = p.step((5.0, 7.5), (15.0, 7.5), now=0.0)
    assert step.subgoal is None and step.path is None and step.replanned == "new"
    assert p.step((5.0, 7.5), (15.0, 7.5), now=0.1).replanned == ""  # no retry on the same map
    p.set_map(rasterize([Box(10.0, 5.0, 0.3, 10.0)]))  # the wall opened at the top
    step = p.step((5.0, 7.5), (15.0, 7.5), now=0.2)
    assert step.replanned == "map" and step.path is not None
    narrow = [Box(10.0, 3.75, 0.3, 7.5 - 0.7), Box(10.0, 11.25, 0.3, 7.5 - 0.7)]  # a 1.4 m gap
    assert planner_for(narrow).plan((5.0, 7.5), (15.0, 7.5)) is None  # narrower than 2 x 0.8


def test_a_start_inside_the_inflation_climbs_out_and_never_gets_closer():
    box = [Box(6.0, 7.5, 1.0, 4.0)]
    p = planner_for(box)
    start = (6.5 + 0.75, 7.5)  # 0.75 m from the box: inside the 0.8 m inflation
    path = p.plan(start, (15.0, 7.5))
    assert path is not None
    assert true_min_clearance(path, box) >= 0.75 - 0.05


def test_the_subgoal_is_the_goal_in_sight_else_a_visible_point_a_few_metres_on():
    p = planner_for(U_TRAP)
    free = planner_for([])
    s = free.step((2.0, 2.0), (18.0, 13.0), now=0.0)
    assert s.subgoal == (18.0, 13.0)  # in sight, however far
    s = p.step((10.5, 7.5), (15.0, 7.5), now=0.0)
    assert s.replanned == "new" and s.subgoal is not None
    d = math.dist((10.5, 7.5), s.subgoal)
    assert 0.5 < d <= CFG.subgoal_distance + 1e-6
    assert s.subgoal[0] < 10.5  # towards the mouth, not the goal through the wall
    near = GlobalPlanner(SPEC, PlannerConfig(subgoal_distance=1.0))
    near.set_map(rasterize(U_TRAP))
    assert math.dist((10.5, 7.5), near.step((10.5, 7.5), (15.0, 7.5), 0.0).subgoal) <= 1.0 + 1e-6


def test_replans_when_blocked_off_path_or_the_map_changed():
    p = planner_for([])
    goal = (15.0, 7.5)
    assert p.step((3.0, 7.5), goal, now=0.0).replanned == "new"
    assert p.step((4.0, 7.5), goal, now=0.1).replanned == ""
    p.set_map(rasterize([Box(3.0, 2.0, 0.5, 0.5)]))  # changed, but away from the path
    assert p.step((4.0, 7.5), goal, now=0.2).replanned == ""
    assert p.step((4.0, 7.5), goal, now=1.3).replanned == "map"  # the interval passed
    p.set_map(rasterize([Box(9.0, 7.5, 0.5, 3.0)]))  # on the path
    assert p.step((4.2, 7.5), goal, now=1.4).replanned == ""  # folded in after map_interval
    s = p.step((4.3, 7.5), goal, now=1.7)
    assert s.replanned == "blocked" and s.path is not None
    assert true_min_clearance(s.path, [Box(9.0, 7.5, 0.5, 3.0)]) >= CFG.inflation - 1e-6
    p.set_map(rasterize([Box(9.0, 7.5, 0.5, 3.5)]))
    s = p.step((4.3, 10.0), goal, now=1.8)
    assert s.replanned == "off-path"  # and the replan folds in the new map at once
    assert true_min_clearance(s.path, [Box(9.0, 7.5, 0.5, 3.5)]) >= CFG.inflation - 1e-6
    assert p.step((4.3, 10.0), (15.0, 9.0), now=1.9).replanned == "new"
    with pytest.raises(ValueError, match="does not match"):
        p.set_map(np.zeros((3, 3), dtype=bool))


def test_plan_on_grid_start_equal_goal_cell():
    clear = clearance_from_mask(np.zeros(SPEC.shape, dtype=bool), SPEC)
    assert plan_on_grid(clear, SPEC, (5.01, 5.01), (5.05, 5.05), 0.87) == [
        (5.01, 5.01),
        (5.05, 5.05),
    ]
