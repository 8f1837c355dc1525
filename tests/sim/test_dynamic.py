"""Moving obstacles: waypoint paths (loop, ping-pong) and bounded wandering."""

import math

import numpy as np

from twinnav.sim.scenario import MovingCircle

from .helpers import world


def positions(w, steps, dt=0.1):
    out = []
    for _ in range(steps):
        w.advance(dt)
        out.append(w.circles[0, w.dyn_first[0], :2].copy())
    return np.array(out)


def test_waypoints_ping_pong_at_speed():
    m = MovingCircle(0.3, 1.0, 5.0, 2.0, ((5.0, 2.0), (5.0, 4.0)), loop=False)
    p = positions(world(dynamic=[m]), 60)
    np.testing.assert_allclose(p[:, 0], 5.0)
    np.testing.assert_allclose(p[9], [5.0, 3.0], atol=1e-9)  # 1 m/s for 1 s
    np.testing.assert_allclose(p[19], [5.0, 4.0], atol=1e-9)  # reached the end ...
    np.testing.assert_allclose(p[29], [5.0, 3.0], atol=1e-9)  # ... and came back
    np.testing.assert_allclose(p[39], [5.0, 2.0], atol=1e-9)
    assert p[:, 1].min() >= 2.0 - 1e-9 and p[:, 1].max() <= 4.0 + 1e-9


def test_waypoints_loop_wraps_to_first():
    square = ((2.0, 2.0), (4.0, 2.0), (4.0, 4.0), (2.0, 4.0))
    m = MovingCircle(0.3, 1.0, 2.0, 2.0, square, loop=True)
    p = positions(world(dynamic=[m]), 90)
    np.testing.assert_allclose(p[19], [4.0, 2.0], atol=1e-9)  # 2 m along the first side
    np.testing.assert_allclose(p[39], [4.0, 4.0], atol=1e-9)
    np.testing.assert_allclose(p[69], [2.0, 3.0], atol=1e-9)  # the last leg returns to the start
    np.testing.assert_allclose(p[79], [2.0, 2.0], atol=1e-9)
    np.testing.assert_allclose(p[89], [3.0, 2.0], atol=1e-9)  # and goes round again


def test_several_waypoints_within_one_step():
    m = MovingCircle(0.3, 10.0, 2.0, 2.0, ((2.0, 2.0), (2.3, 2.0), (2.6, 2.0), (5.0, 2.0)))
    p = positions(world(dynamic=[m]), 1)  # 1 m in one step passes two waypoints
    np.testing.assert_allclose(p[0], [3.0, 2.0], atol=1e-9)


def test_wander_stays_in_bounds_with_bounded_speed_and_is_seeded():
    m = MovingCircle(0.3, 0.5, 5.0, 5.0, wander=(3.0, 7.0, 4.0, 6.0))
    a = positions(world(dynamic=[m], seed=7), 2000)
    b = positions(world(dynamic=[m], seed=7), 2000)
    c = positions(world(dynamic=[m], seed=8), 2000)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    assert a[:, 0].min() >= 3.0 and a[:, 0].max() <= 7.0
    assert a[:, 1].min() >= 4.0 and a[:, 1].max() <= 6.0
    speed = np.linalg.norm(np.diff(a, axis=0), axis=1) / 0.1
    assert speed.max() <= 0.5 + 1e-9
    assert np.ptp(a[:, 0]) > 1.0  # it actually wanders


def test_moving_obstacle_is_seen_by_the_lidar():
    m = MovingCircle(0.5, 1.0, 10.0, 2.0, ((10.0, 2.0), (10.0, 12.0)))
    w = world(dynamic=[m])
    pose = np.array([[5.0, 7.0, 0.0]])
    before = w.cast(pose, np.array([0.0]), 10.0)[0, 0]
    for _ in range(50):
        w.advance(0.1)  # now at (10, 7): straight ahead
    after = w.cast(pose, np.array([0.0]), 10.0)[0, 0]
    assert math.isclose(before, 10.0) and math.isclose(after, 4.5, abs_tol=1e-9)
