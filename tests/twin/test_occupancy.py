"""The remembered map on exact synthetic scans: what it keeps out of view, what it clears, and
what it never records (walkers)."""

import math

import numpy as np
import pytest
from twinnav_tests_twin_synth import Box, Circle, cast, uniform_angles

from twinnav.planning import GlobalPlanner, PlannerConfig
from twinnav.sim.geometry import surface_distances
from twinnav.twin.occupancy import OccupancyConfig, OccupancyMap, moving_returns

ARENA = (20.0, 15.0)
# A U open towards -x: side walls y = 5 and y = 10 from x = 8 to 12, the closed end at x = 12.
U = [
    Box(10.0, 5.0, 4.0, 0.3, 0.0),
    Box(10.0, 10.0, 4.0, 0.3, 0.0),
    Box(12.0, 7.5, 0.3, 5.3, 0.0),
]


def _sweep(m, pose, boxes=(), circles=(), angles=None, moving=None, rng=None):
    angles = uniform_angles(360) if angles is None else angles
    r = cast(pose, angles, list(circles), list(boxes), ARENA)
    if rng is not None:
        r = r + rng.normal(0.0, 0.01, r.shape)
    r = np.where(r > 10.0, np.inf, r)
    flags = None if moving is None else moving_returns(pose, angles, r, moving)
    return m.update(pose, angles, r, range_max=10.0, moving=flags)


def _occupied_near(m, x, y, tol=0.16):
    xs, ys = m.spec.centres()
    occ = m.occupied()
    near = (np.abs(xs[None, :] - x) <= tol) & (np.abs(ys[:, None] - y) <= tol)
    return bool((occ & near).any())


def test_a_u_seen_from_its_mouth_stays_closed_from_inside():
    m = OccupancyMap(*ARENA)
    rng = np.random.default_rng(1)
    for x in np.arange(3.0, 10.6, 0.25):  # drive in along the axis, full 360 deg lidar
        _sweep(m, (float(x), 7.5, 0.0), U, rng=rng)
    front = uniform_angles(360)
    front = front[np.abs(front) < math.pi / 2]  # facing the closed end: the mouth out of view
    for k in range(20):
        _sweep(m, (10.5, 7.5 + 0.02 * math.sin(k), 0.0), U, angles=front, rng=rng)
    for x in np.arange(8.1, 11.9, 0.2):  # the inner faces of both side walls
        assert _occupied_near(m, x, 5.15) and _occupied_near(m, x, 9.85), x
    for y in np.arange(5.2, 9.9, 0.2):  # and of the closed end
        assert _occupied_near(m, 11.85, y), y
    planner = GlobalPlanner(m.spec, PlannerConfig())
    planner.set_map(m.occupied())
    path = planner.plan((10.5, 7.5), (16.0, 7.5))
    assert path is not None
    assert min(p[0] for p in path) < 8.0  # out through the mouth, not through a wall


def test_a_box_that_moved_away_is_cleared_by_scans_through_its_old_place():
    m = OccupancyMap(*ARENA)
    old, new = Box(6.0, 7.5, 1.0, 1.0, 0.0), Box(6.0, 12.0, 1.0, 1.0, 0.0)
    pose = (2.0, 7.5, 0.0)
    for _ in range(10):
        _sweep(m, pose, [old])
    assert _occupied_near(m, 5.55, 7.5)
    for _ in range(2):  # one or two sweeps do not erase what ten saw
        _sweep(m, pose, [new])
    assert _occupied_near(m, 5.55, 7.5)
    for _ in range(10):
        _sweep(m, pose, [new])
    xs, ys = m.spec.centres()
    inside = surface_distances(old, xs[None, :], ys[:, None]) < 0.1
    assert not (m.occupied() & inside).any()
    assert _occupied_near(m, 6.0, 11.55)  # its new place, seen from below


def test_a_flagged_walker_is_never_remembered():
    flagged, unflagged = OccupancyMap(*ARENA), OccupancyMap(*ARENA)
    pose = (3.0, 7.5, 0.0)
    for k in range(40):  # crossing in front of the robot, then standing in the way
        walker = Circle(7.0, 3.0 + 0.25 * min(k, 18), 0.3)
        movers = [(walker.x, walker.y, walker.radius)]
        _sweep(flagged, pose, circles=[walker], moving=movers)
        _sweep(unflagged, pose, circles=[walker])
    assert not flagged.occupied().any()
    assert unflagged.occupied().any()  # unflagged, the standing walker would become a wall


def test_shapes_cover_every_occupied_cell_within_the_bound():
    m = OccupancyMap(*ARENA, OccupancyConfig(max_shapes=12))
    rng = np.random.default_rng(3)
    circles = [Circle(float(x), float(y), 0.3) for x, y in rng.uniform(4, 11, (15, 2))]
    for pose in ((2.0, 2.0, 0.0), (2.0, 13.0, 0.0), (18.0, 7.5, math.pi)):
        _sweep(m, pose, circles=circles)
    boxes = m.shapes()
    assert 0 < len(boxes) <= 12
    xs, ys = m.spec.centres()
    rr, cc = np.nonzero(m.occupied())
    for r, c in zip(rr, cc, strict=True):
        assert any(surface_distances(b, xs[c], ys[r]) <= 1e-9 for b in boxes)
    exact = m.shapes(max_count=10_000)
    assert len(exact) > 12  # the bound did bite, and coarsening kept the cover


def test_bad_input_is_refused_with_a_clear_message():
    m = OccupancyMap(*ARENA)
    with pytest.raises(ValueError, match="differ"):
        m.update((1.0, 1.0, 0.0), np.zeros(3), np.zeros(4), 10.0)
    with pytest.raises(ValueError, match="max_cells"):
        OccupancyMap(1000.0, 1000.0)
    assert not m.update((1.0, 1.0, 0.0), np.zeros(2), np.array([np.nan, np.nan]), 10.0)


def test_the_u_stays_closed_with_range_noise_and_pose_error_after_long_facing():
    m = OccupancyMap(*ARENA)
    rng = np.random.default_rng(2)
    angles = uniform_angles(180)
    front = angles[np.abs(angles) < math.pi / 2]

    def sweep(pose, a):
        r = cast(pose, a, [], U, ARENA) + rng.normal(0.0, 0.03, a.shape)  # 3 cm range noise
        est = (pose[0] + rng.normal(0, 0.05), pose[1] + rng.normal(0, 0.05),
               pose[2] + rng.normal(0, 0.01))  # fmt: skip  # 5 cm, 0.6 deg pose error
        m.update(est, a, np.where(r > 10.0, np.inf, r), 10.0)

    for x in np.arange(3.0, 10.6, 0.1):
        sweep((float(x), 7.5, 0.0), angles)
    for _ in range(100):  # ten seconds facing the closed end
        sweep((10.5, 7.5, 0.0), front)
    planner = GlobalPlanner(m.spec, PlannerConfig())
    planner.set_map(m.occupied())
    path = planner.plan((10.5, 7.5), (16.0, 7.5))
    assert path is not None and min(p[0] for p in path) < 8.0


def test_a_stray_return_near_the_robot_is_no_wall_but_a_small_box_is():
    """A lidar's speckle (dust, a mixed pixel: one beam reads short) two sweeps in the same cell
    half a metre from the robot would be a phantom wall inside the clearance rule; a real box
    that size shows several returns and is remembered."""
    pose = (5.0, 7.5, 0.0)
    angles = uniform_angles(360)
    m = OccupancyMap(*ARENA, OccupancyConfig(occupied_above=1.2))
    for _ in range(3):
        r = cast(pose, angles, [], [], ARENA)
        r = np.where(r > 10.0, np.inf, r)
        k = int(np.argmin(np.abs(angles - math.radians(-100.0))))  # one beam reads 0.49 m
        r[k] = 0.49
        m.update(pose, angles, r, range_max=10.0)
    stray = (pose[0] + 0.49 * math.cos(angles[k]), pose[1] + 0.49 * math.sin(angles[k]))
    assert not _occupied_near(m, *stray)
    box = Box(5.0, 6.8, 0.15, 0.15, 0.0)  # a real 15 cm box at 0.6 m
    for _ in range(3):
        _sweep(m, pose, [box])
    assert _occupied_near(m, box.x, box.y)
    off = OccupancyMap(*ARENA, OccupancyConfig(occupied_above=1.2, speckle_range=0.0))
    for _ in range(3):
        off.update(pose, angles, r, range_max=10.0)
    assert _occupied_near(off, *stray)  # without the filter it is one
