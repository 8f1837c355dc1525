"""Exact ray casts against walls, boxes and circles, checked against closed forms."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from twinnav.sim.geometry import surface_distance
from twinnav.sim.scenario import Box, Circle

from .helpers import cast, world


def test_beam_against_each_wall():
    w = world(20.0, 15.0)
    angles = [0.0, math.pi / 2, -math.pi / 2, math.pi - 1e-12]
    r = cast(w, (5.0, 4.0, 0.0), angles, rmax=100.0)
    np.testing.assert_allclose(r, [15.0, 11.0, 4.0, 5.0], atol=1e-9)


def test_oblique_wall_hit():
    w = world(20.0, 15.0)
    # 45 degrees from (5, 4): reaches y = 15 at x = 16 before x = 20, range 11 * sqrt 2
    r = cast(w, (5.0, 4.0, 0.0), [math.pi / 4], rmax=100.0)
    assert math.isclose(r[0], 11.0 * math.sqrt(2.0), abs_tol=1e-9)


def test_heading_rotates_beams():
    w = world(20.0, 15.0)
    r = cast(w, (5.0, 4.0, math.pi / 2), [0.0, math.pi / 2], rmax=100.0)
    np.testing.assert_allclose(r, [11.0, 5.0], atol=1e-9)  # forward is +y, left is -x


def test_circle_at_known_range():
    w = world(circles=[Circle(8.0, 5.0, 1.0)])
    r = cast(w, (3.0, 5.0, 0.0), [0.0])
    assert math.isclose(r[0], 4.0, abs_tol=1e-9)
    # a beam grazing at offset b from the centre: hit at sqrt(d^2 - ...) closed form
    off = 0.6
    w2 = world(circles=[Circle(8.0, 5.0 + off, 1.0)])
    expected = 5.0 - math.sqrt(1.0 - off * off)
    assert math.isclose(cast(w2, (3.0, 5.0, 0.0), [0.0])[0], expected, abs_tol=1e-9)


def test_box_face_and_rotated_box():
    w = world(boxes=[Box(10.0, 5.0, 2.0, 1.0, 0.0)])
    assert math.isclose(cast(w, (3.0, 5.0, 0.0), [0.0])[0], 6.0, abs_tol=1e-9)
    # a square rotated 45 degrees shows its corner: half diagonal closer than the centre
    w = world(boxes=[Box(10.0, 5.0, 2.0, 2.0, math.pi / 4)])
    assert math.isclose(cast(w, (3.0, 5.0, 0.0), [0.0])[0], 7.0 - math.sqrt(2.0), abs_tol=1e-9)


def test_occlusion_nearest_surface_wins():
    w = world(circles=[Circle(9.0, 5.0, 0.5)], boxes=[Box(6.0, 5.0, 1.0, 1.0, 0.0)])
    assert math.isclose(cast(w, (3.0, 5.0, 0.0), [0.0])[0], 2.5, abs_tol=1e-9)
    w = world(circles=[Circle(5.0, 5.0, 0.5)], boxes=[Box(9.0, 5.0, 1.0, 1.0, 0.0)])
    assert math.isclose(cast(w, (3.0, 5.0, 0.0), [0.0])[0], 1.5, abs_tol=1e-9)


def test_miss_reads_range_limit():
    w = world(100.0, 100.0, circles=[Circle(50.0, 60.0, 1.0)])
    r = cast(w, (50.0, 50.0, 0.0), [0.0, math.pi / 2, math.pi / 4], rmax=10.0)
    np.testing.assert_allclose(r, [10.0, 9.0, 10.0], atol=1e-9)


def test_obstacle_behind_is_not_seen():
    w = world(circles=[Circle(2.0, 5.0, 0.5)])
    assert math.isclose(cast(w, (4.0, 5.0, 0.0), [0.0], rmax=100.0)[0], 16.0, abs_tol=1e-9)


def test_sensor_inside_obstacle_reads_zero():
    w = world(circles=[Circle(5.0, 5.0, 1.0)])
    assert (cast(w, (5.2, 5.0, 0.3), np.linspace(-3, 3, 7)) == 0.0).all()


def test_full_circle_window_wraps_behind():
    # the obstacle sits right behind the robot: its beams straddle the -pi/+pi seam
    angles = -math.pi + np.arange(180) * (2 * math.pi / 180)
    w = world(circles=[Circle(3.0, 5.0, 0.5)])
    r = cast(w, (5.0, 5.0, 0.0), angles)
    assert math.isclose(r[0], 1.5, abs_tol=1e-9)  # beam at -pi points along -x
    assert math.isclose(r[1], r[-1], abs_tol=1e-9)  # symmetric about the seam


@st.composite
def random_world(draw):
    circles = [
        Circle(draw(st.floats(1, 19)), draw(st.floats(1, 14)), draw(st.floats(0.1, 1.5)))
        for _ in range(draw(st.integers(0, 4)))
    ]
    boxes = [
        Box(draw(st.floats(2, 18)), draw(st.floats(2, 13)), draw(st.floats(0.1, 3)),
            draw(st.floats(0.1, 3)), draw(st.floats(-3.2, 3.2)))
        for _ in range(draw(st.integers(0, 4)))
    ]  # fmt: skip
    pose = (draw(st.floats(0.2, 19.8)), draw(st.floats(0.2, 14.8)), draw(st.floats(-3.2, 3.2)))
    return circles, boxes, pose


def _true_clearance(x, y, circles, boxes):
    d = min(x, 20.0 - x, y, 15.0 - y)
    for ob in list(circles) + list(boxes):
        d = min(d, surface_distance(ob, x, y))
    return d


@settings(max_examples=150, deadline=None)
@given(random_world())
def test_no_range_exceeds_the_true_distance_along_its_beam(case):
    circles, boxes, pose = case
    if _true_clearance(pose[0], pose[1], circles, boxes) <= 1e-6:
        return  # sensor inside an obstacle: covered by its own test
    angles = -math.pi + np.arange(72) * (2 * math.pi / 72)
    rmax = 10.0
    r = cast(world(circles=circles, boxes=boxes), pose, angles, rmax)
    for a, rng in zip(angles, r, strict=True):
        dx, dy = math.cos(pose[2] + a), math.sin(pose[2] + a)
        # every point before the hit is free space ...
        for s in np.linspace(0.0, rng, 40)[:-1]:
            assert _true_clearance(pose[0] + s * dx, pose[1] + s * dy, circles, boxes) > -1e-7
        # ... and the hit lies on a surface, unless the beam read its limit
        if rng < rmax - 1e-9:
            end = _true_clearance(pose[0] + rng * dx, pose[1] + rng * dy, circles, boxes)
            assert abs(end) < 1e-6


@settings(max_examples=60, deadline=None)
@given(random_world())
def test_windowed_cast_equals_testing_every_beam(case):
    from twinnav.sim import kernels

    circles, boxes, pose = case
    w = world(circles=circles, boxes=boxes)
    angles = -math.pi + np.arange(180) * (2 * math.pi / 180)
    amin, inc, layout = kernels.beam_layout(angles)
    assert layout == kernels.BEAMS_FULL_CIRCLE
    out = {}
    for mode in (layout, kernels.BEAMS_ANY):
        o = np.empty((1, 180))
        kernels.cast_serial(
            np.array([pose]), np.cos(angles), np.sin(angles), amin, inc, mode, 10.0, w.arena,
            w.circles, w.n_circles, w.boxes, w.n_boxes, o,
        )  # fmt: skip
        out[mode] = o
    np.testing.assert_array_equal(out[layout], out[kernels.BEAMS_ANY])


def test_clearance_to_walls_circles_and_boxes():
    w = world(
        20.0,
        15.0,
        circles=[Circle(10.0, 10.0, 1.0)],
        boxes=[Box(5.0, 5.0, 2.0, 1.0, math.pi / 2)],
    )
    pts = np.array(
        [
            [10.0, 7.5],  # circle surface 1.5 m above
            [5.0, 7.0],  # rotated box: its half length 1 m now runs along y: surface at y = 6
            [5.0, 5.0],  # inside the box: negative, 0.5 m to the nearest face
            [0.3, 12.0],  # wall 0.3 m away
            [6.5, 7.0],  # beyond a corner of the box: corner (5.5, 6) at hypot(1, 1)
        ]
    )
    out = np.array([w.clearance(p[None])[0] for p in pts])
    np.testing.assert_allclose(out, [1.5, 1.0, -0.5, 0.3, math.sqrt(2.0)], atol=1e-9)
