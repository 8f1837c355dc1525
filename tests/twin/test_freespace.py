"""Free-space evidence from one scan: seen free, occupied, hidden."""

from __future__ import annotations

import math

import numpy as np
import pytest
import twinnav_tests_twin_synth as synth  # registered by conftest.py

from twinnav.robots.base import Scan
from twinnav.twin.freespace import FREE, HIDDEN, OCCUPIED, free_space_probe

Box, Circle, make_scan = synth.Box, synth.Circle, synth.make_scan

POSE = (2.0, 5.0, 0.4)  # [m, m, rad] the sensor; yaw is not zero so the frames must be right
POLE = Circle(5.0, 5.0, 0.3)  # 3 m straight ahead in the world's +x
ARENA = (10.0, 10.0)


@pytest.fixture(scope="module")
def free():
    scan, _ = make_scan(POSE, [POLE], arena=ARENA, angles=synth.uniform_angles(180))
    return free_space_probe(scan, POSE)


def test_between_sensor_and_obstacle_is_seen_free(free):
    assert free(3.5, 5.0) is True  # the beams there went on to the pole at 2.7 m
    assert free(2.0, 8.0) is True  # open floor: the beams reached the wall at y = 10
    assert free(4.4, 5.0) is True  # 0.3 m in front of the pole's face: beyond the slack


def test_on_the_obstacle_is_occupied(free):
    assert free(POLE.x - POLE.radius, 5.0) is False  # its face
    assert free(POLE.x - POLE.radius + 0.1, 5.0) is False  # just inside it
    assert free(2.0, 10.0 - 0.05) is False  # on the wall


def test_behind_the_obstacle_is_hidden(free):
    assert free(POLE.x + 0.5, 5.0) is None  # in its shadow
    assert free(8.0, 5.0) is None
    assert free(POLE.x, 5.0) is None  # its centre lies behind its face


def test_out_of_range_and_bad_points_give_no_evidence():
    scan, _ = make_scan(POSE, [], arena=None, range_max=6.0)  # nothing within 6 m: all inf
    free = free_space_probe(scan, POSE)
    assert np.isinf(scan.ranges).all()
    assert free(5.0, 5.0) is True  # inf: no return within range_max, so 3 m is empty
    assert free(POSE[0] + 7.0, 5.0) is None  # beyond range_max: not seen
    assert free(POSE[0] + 0.01, 5.0) is None  # within range_min of the sensor
    for x, y in ((math.nan, 5.0), (math.inf, 5.0), (None, 1.0), ("a", 1.0)):
        assert free(x, y) is None


def test_invalid_beams_are_no_evidence():
    scan, _ = make_scan(POSE, [POLE], arena=ARENA, angles=synth.uniform_angles(180))
    ranges = scan.ranges.copy()
    world = np.mod(POSE[2] + scan.angles + math.pi, 2 * math.pi) - math.pi
    ahead = np.abs(world) < math.radians(10.0)  # every beam toward the pole
    ranges[ahead] = np.nan
    blind = free_space_probe(Scan(0.0, scan.angles, ranges), POSE)
    assert blind(3.5, 5.0) is None  # no valid beam looks there
    assert blind(2.0, 8.0) is True  # elsewhere the scan still counts
    ranges[ahead] = 0.01  # under range_min: invalid too
    assert free_space_probe(Scan(0.0, scan.angles, ranges), POSE)(3.5, 5.0) is None
    one_lost = scan.ranges.copy()
    one_lost[np.argmin(np.abs(world))] = np.nan  # the nearest beam lost, its neighbours seen
    assert free_space_probe(Scan(0.0, scan.angles, one_lost), POSE)(3.5, 5.0) is True


def test_a_limited_field_of_view_does_not_see_behind():
    angles = np.linspace(-0.5 * math.pi, 0.5 * math.pi, 91)
    scan, _ = make_scan(POSE, [POLE], arena=ARENA, angles=angles)
    free = free_space_probe(scan, POSE)
    assert free(3.5, 5.0) is True
    heading = POSE[2] + math.pi  # straight behind the sensor
    assert free(POSE[0] + 1.5 * math.cos(heading), POSE[1] + 1.5 * math.sin(heading)) is None


@pytest.mark.parametrize(
    "pose", [(math.nan, 5.0, 0.0), (2.0, math.inf, 0.0), (2.0, 5.0, math.nan), (None, 0, 0)]
)
def test_a_bad_pose_gives_a_probe_that_never_answers(pose):
    scan, _ = make_scan(POSE, [POLE], arena=ARENA)
    free = free_space_probe(scan, pose)
    assert all(free(x, 5.0) is None for x in (3.5, 4.7, 6.0))


@pytest.mark.parametrize(
    "scan",
    [
        Scan(0.0, np.zeros(0), np.zeros(0)),
        Scan(0.0, np.zeros(3), np.zeros(5)),  # mismatched: the common prefix, all invalid
        Scan(0.0, np.full(4, np.nan), np.ones(4)),
        Scan(0.0, np.linspace(-1, 1, 4), np.ones(4), range_min=math.nan, range_max=math.nan),
        Scan(0.0, "not", "arrays"),
    ],
)
def test_degenerate_scans_never_raise(scan):
    free = free_space_probe(scan, POSE)
    for x, y in ((2.5, 5.0), (4.0, 6.0), (math.nan, 0.0)):
        assert free(x, y) in (True, False, None)


def test_a_surface_at_grazing_incidence_is_not_seen_through():
    """A long wall stub seen along its face: the beam nearest the bearing of a point on it
    passes just beside the point and hits the face a metre farther, but the beam on its other
    side hits the face in front of it: hidden, not free."""
    pose = (1.0, 1.0, 0.0)
    stub = Box(5.5, 1.55, 7.0, 0.1, 0.0)  # its near face runs along y = 1.5
    scan, _ = make_scan(pose, [], [stub], arena=ARENA, angles=synth.uniform_angles(180))
    free = free_space_probe(scan, pose)
    assert free(7.0, 1.5) is not True
    assert free(7.0, 1.2) is True  # 0.3 m in front of the face: open floor


def test_many_points_at_once_and_the_returns_near_a_point(free):
    xs = np.array([3.5, POLE.x - POLE.radius, POLE.x + 0.5, math.nan, 2.0])
    ys = np.array([5.0, 5.0, 5.0, 5.0, 8.0])
    codes = free.seen(xs, ys)
    assert codes.tolist() == [FREE, OCCUPIED, HIDDEN, HIDDEN, FREE]
    assert [free(x, y) for x, y in zip(xs, ys, strict=True)] == [True, False, None, None, True]
    px, py = free.returns_near(POLE.x, POLE.y, POLE.radius + 0.05)
    assert px.size >= 5  # the pole's face, 3 m away at 2 deg per beam
    assert np.allclose(np.hypot(px - POLE.x, py - POLE.y), POLE.radius, atol=1e-6)
    assert free.returns_near(3.0, 5.0, 0.3)[0].size == 0  # nothing there
