"""Perception o_t = f(z_t): obstacles from analytic scans of known worlds (see synth.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import twinnav_tests_twin_synth as synth  # registered by conftest.py
from hypothesis import given, settings
from hypothesis import strategies as st

from twinnav.robots.base import Odometry, Scan
from twinnav.twin.freespace import FREE, free_space_probe
from twinnav.twin.perception import DetectedObstacle, Perception, PerceptionConfig

Box, Circle, make_scan = synth.Box, synth.Circle, synth.make_scan

ARENA = (10.0, 10.0)
CENTRE_TOL = 0.05  # [m] the acceptance bound of the brief
YAW_TOL = math.radians(5.0)


@pytest.fixture()
def perception() -> Perception:
    return Perception(*ARENA)


def yaw_error(a: float, b: float) -> float:
    """[rad] Difference of two box yaws modulo the box symmetry (pi/2, with length/width swap)."""
    d = (a - b) % (0.5 * math.pi)
    return min(d, 0.5 * math.pi - d)


def nearest(dets: list[DetectedObstacle], x: float, y: float) -> DetectedObstacle:
    return min(dets, key=lambda d: math.hypot(d.x - x, d.y - y))


def assert_finite(dets: list[DetectedObstacle]) -> None:
    for d in dets:
        values = (d.x, d.y, d.radius, d.length, d.width, d.yaw, d.residual)
        assert all(math.isfinite(v) for v in values), d
        assert d.kind in ("circle", "box")
        assert d.points >= 1


# ---------------------------------------------------------------------- circles and boxes


@pytest.mark.parametrize(
    "pose, circle",
    [
        ((5.0, 5.0, 0.0), Circle(7.0, 5.0, 0.3)),
        ((5.0, 5.0, 1.2), Circle(3.5, 7.5, 0.15)),
        ((2.0, 2.0, -2.5), Circle(6.0, 3.0, 0.6)),
        ((8.0, 3.0, 3.0), Circle(8.0, 6.5, 0.25)),
    ],
)
def test_circle_found_exactly(perception, pose, circle):
    scan, odom = make_scan(pose, [circle])
    dets = perception.detect(scan, odom)
    assert len(dets) == 1
    d = dets[0]
    assert d.kind == "circle"
    assert math.hypot(d.x - circle.x, d.y - circle.y) < 0.005
    assert d.radius == pytest.approx(circle.radius, abs=0.005)
    assert d.residual < 0.002


def corner_view(box: Box, distance: float, bearing: float, yaw: float) -> tuple[float, ...]:
    """A robot pose ``distance`` [m] from a box's centre at ``bearing`` [rad] in the box frame.

    Bearings in (-pi, -pi/2) face the box's (-x, -y) corner, so both adjacent faces are in view;
    30 deg or more away from both axes, neither face is seen at grazing incidence.
    """
    c, s = math.cos(bearing + box.yaw), math.sin(bearing + box.yaw)
    return box.x + distance * c, box.y + distance * s, yaw


@pytest.mark.parametrize(
    "box",
    [
        Box(7.0, 6.5, 0.8, 0.5, 0.4),
        Box(3.0, 7.0, 1.0, 0.3, -0.9),
        Box(4.0, 6.0, 0.6, 0.6, 0.25),
        Box(6.0, 4.0, 1.2, 0.4, 1.3),
    ],
)
@pytest.mark.parametrize("bearing_deg", [-150.0, -135.0, -120.0])
@pytest.mark.parametrize("sigma", [0.0, 0.01])
def test_box_found_within_tolerance(perception, box, bearing_deg, sigma):
    """Boxes seen on two faces (an L): centre within 5 cm, yaw within 5 deg (mod symmetry).

    Extents within 10 cm: a face's far end lies between its last return and where the next beam
    would have hit it; half that spacing (~5 cm at 30 deg incidence here) is the ambiguity.
    """
    pose = corner_view(box, 2.0, math.radians(bearing_deg), yaw=1.0)
    scan, odom = make_scan(pose, [], [box], sigma=sigma, rng=np.random.default_rng(7))
    dets = perception.detect(scan, odom)
    assert len(dets) == 1
    d = dets[0]
    assert d.kind == "box"
    assert d.faces_seen == 2
    assert math.hypot(d.x - box.x, d.y - box.y) < CENTRE_TOL
    assert yaw_error(d.yaw, box.yaw) < YAW_TOL
    extents = sorted((d.length, d.width))
    assert extents == pytest.approx(sorted((box.length, box.width)), abs=0.1)
    assert d.radius == pytest.approx(0.5 * math.hypot(d.length, d.width))


def test_box_face_seen_at_grazing_incidence_is_short(perception):
    """Known limit: a face seen at ~8 deg incidence gets returns ~0.3 m apart, so its length is
    underestimated by up to about one such spacing (half is added back); the yaw stays good."""
    box = Box(7.0, 6.5, 0.8, 0.5, 0.4)
    scan, odom = make_scan((5.0, 5.0, 0.0), [], [box])
    (d,) = perception.detect(scan, odom)
    assert d.kind == "box"
    assert yaw_error(d.yaw, box.yaw) < YAW_TOL
    assert 0.5 < max(d.length, d.width) <= box.length + 0.05
    assert math.hypot(d.x - box.x, d.y - box.y) < 0.15


def test_box_seen_face_on_keeps_its_face_in_place(perception):
    """One face visible: a box of min_thickness behind the face, the face where it really is."""
    box = Box(5.0, 7.0, 1.0, 0.5, 0.0)
    scan, odom = make_scan((5.0, 5.0, 0.3), [], [box], sigma=0.01)
    (d,) = perception.detect(scan, odom)
    assert d.kind == "box" and d.faces_seen == 1
    assert d.width == pytest.approx(perception.config.min_thickness)
    assert d.length == pytest.approx(box.length, abs=0.06)
    assert yaw_error(d.yaw, 0.0) < YAW_TOL
    near_face = d.y - 0.5 * d.width
    assert near_face == pytest.approx(box.y - 0.5 * box.width, abs=0.02)
    assert d.x == pytest.approx(box.x, abs=0.03)


def test_mixed_scene_with_noise(perception):
    """Four circles and four boxes, 1 cm range noise: each found once, with the right kind."""
    circles = [Circle(3, 3, 0.3), Circle(7, 2.5, 0.2), Circle(2, 7, 0.5), Circle(6.5, 7.5, 0.2)]
    boxes = [
        Box(5, 3, 0.8, 0.4, 0.5),
        Box(3.5, 5.5, 0.6, 0.6, 0.2),
        Box(7.5, 5, 1.0, 0.3, -0.7),
        Box(5, 8, 0.5, 0.5, 0.9),
    ]
    scan, odom = make_scan((5.0, 5.2, 0.3), circles, boxes, sigma=0.01)
    dets = perception.detect(scan, odom)
    assert len(dets) == len(circles) + len(boxes)
    for c in circles:
        d = nearest(dets, c.x, c.y)
        assert d.kind == "circle"
        assert math.hypot(d.x - c.x, d.y - c.y) < CENTRE_TOL
        assert d.radius == pytest.approx(c.radius, abs=0.04)
    for b in boxes:
        d = nearest(dets, b.x, b.y)
        assert d.kind == "box"
        assert math.hypot(d.x - b.x, d.y - b.y) < CENTRE_TOL
        assert yaw_error(d.yaw, b.yaw) < YAW_TOL


def test_circle_noise_statistics(perception):
    """Over many noisy scans (sigma 1 cm) a circle's centre error stays well inside 5 cm."""
    rng = np.random.default_rng(11)
    circle = Circle(6.0, 7.0, 0.25)
    errors = []
    for _ in range(40):
        scan, odom = make_scan((4.0, 4.0, 0.0), [circle], sigma=0.01, rng=rng)
        (d,) = perception.detect(scan, odom)
        assert d.kind == "circle"
        errors.append(math.hypot(d.x - circle.x, d.y - circle.y))
    assert max(errors) < CENTRE_TOL
    assert np.mean(errors) < 0.02


# ---------------------------------------------------------------------- walls


@pytest.mark.parametrize(
    "pose", [(5.0, 5.0, 0.0), (0.5, 0.5, 0.7), (9.7, 9.7, -2.0), (5.0, 0.3, 1.0), (2.0, 8.0, 3.0)]
)
def test_walls_are_not_obstacles(perception, pose):
    scan, odom = make_scan(pose, sigma=0.02, rng=np.random.default_rng(3))
    assert perception.detect(scan, odom) == []


@pytest.mark.parametrize("dx, dyaw", [(0.05, 0.0), (-0.04, 0.005), (0.05, 0.01)])
def test_walls_ignored_under_odometry_drift(perception, dx, dyaw):
    """Odometry a few cm and up to 0.6 deg off: walls still removed."""
    scan, _ = make_scan((5.0, 4.0, 0.4), sigma=0.01)
    drifted = Odometry(stamp=0.0, x=5.0 + dx, y=4.0 - dx, yaw=0.4 + dyaw, v=0.0, omega=0.0)
    assert perception.detect(scan, drifted) == []


def test_obstacle_near_a_wall_is_kept(perception):
    box = Box(5.0, 9.5, 1.0, 0.4, 0.0)  # 0.3 m from the top wall
    scan, odom = make_scan((3.0, 6.0, 0.0), [], [box], sigma=0.01)
    (d,) = perception.detect(scan, odom)
    assert math.hypot(d.x - box.x, d.y - box.y) < CENTRE_TOL


def test_without_walls_config_has_no_effect_on_free_space(perception):
    """An open world (no arena returns at all) gives nothing."""
    scan, odom = make_scan((5.0, 5.0, 0.0), arena=None)
    assert perception.detect(scan, odom) == []


# ---------------------------------------------------------------------- robustness


def test_spurious_single_returns_are_rejected(perception):
    circle = Circle(7.0, 6.0, 0.3)
    scan, odom = make_scan((5.0, 5.0, 0.0), [circle])
    clean = perception.detect(scan, odom)
    rng = np.random.default_rng(5)
    ranges = scan.ranges.copy()
    # Isolated returns in free space: single beams, far from the circle's bearing.
    bearings = np.degrees(np.arctan2(6.0 - 5.0, 7.0 - 5.0))
    candidates = [i for i in range(0, ranges.size, 17) if abs(i - 180 - bearings) > 20]
    for i in candidates:
        ranges[i] = rng.uniform(0.5, 3.5)
    noisy = perception.detect(Scan(0.0, scan.angles, ranges), odom)
    assert len(noisy) == len(clean) == 1
    assert math.hypot(noisy[0].x - circle.x, noisy[0].y - circle.y) < 0.01


@pytest.mark.parametrize("side", [-1, 1])
@pytest.mark.parametrize("shape", ["circle", "box"])
def test_a_stray_return_beside_an_edge_does_not_drag_the_fit(perception, side, shape):
    """A spurious return one beam past an object's edge, 0.3 m nearer: near enough to be joined
    to the object by the breakpoint, it must not turn a walker into a box half a metre wide
    (seen in a twin mission: the phantom box was a static risk, and the robot retrained)."""
    ob = Circle(6.5, 5.0, 0.3) if shape == "circle" else Box(6.8, 5.0, 0.4, 0.8, 0.0)
    circles, boxes = ([ob], []) if shape == "circle" else ([], [ob])
    # the robot's lidar: 180 beams, 2 deg apart
    scan, odom = make_scan((5.0, 5.0, 0.0), circles, boxes, angles=synth.uniform_angles(180))
    clean = perception.detect(scan, odom)
    hit = np.flatnonzero(np.isfinite(scan.ranges) & (scan.ranges < 3.0))
    edge = int(hit.max() if side > 0 else hit.min())
    ranges = scan.ranges.copy()
    ranges[edge + side] = ranges[edge] - 0.3
    (d,) = perception.detect(Scan(0.0, scan.angles, ranges), odom)
    (c,) = clean
    assert d.kind == c.kind == shape
    assert math.hypot(d.x - c.x, d.y - c.y) < 0.01
    assert abs(d.radius - c.radius) < 0.01


def test_dropouts_do_not_split_or_lose_obstacles(perception):
    """10 % of beams nan or inf: every obstacle still comes out once. A box may lose the beam at
    a face's end, which shortens that face by one more beam spacing, hence 8 cm here."""
    circles = [Circle(7.0, 6.0, 0.3), Circle(3.0, 3.0, 0.4)]
    boxes = [Box(3.0, 7.0, 0.8, 0.5, 0.3)]
    for seed in range(5):
        rng = np.random.default_rng(seed)
        scan, odom = make_scan((5.0, 5.0, 0.1), circles, boxes, sigma=0.01, dropout=0.1, rng=rng)
        dets = perception.detect(scan, odom)
        assert len(dets) == 3
        for ob in circles:
            d = nearest(dets, ob.x, ob.y)
            assert d.kind == "circle" and math.hypot(d.x - ob.x, d.y - ob.y) < CENTRE_TOL
        for ob in boxes:
            d = nearest(dets, ob.x, ob.y)
            assert d.kind == "box" and math.hypot(d.x - ob.x, d.y - ob.y) < 0.08


@pytest.mark.parametrize("lost", [1, 4, 14])
def test_circle_cut_by_missing_beams_is_one(perception, lost):
    """Consecutive invalid beams across the middle of a circle (14 beams: wider than the
    breakpoint's angular limit, so segmentation splits it and the merge rejoins it)."""
    circle = Circle(5.0, 6.5, 0.4)
    scan, odom = make_scan((5.0, 5.0, 0.0), [circle])
    ranges = scan.ranges.copy()
    mid = int(np.argmin(np.abs(scan.angles - 0.5 * math.pi)))
    ranges[mid - lost // 2 : mid - lost // 2 + lost] = np.nan
    (d,) = perception.detect(Scan(0.0, scan.angles, ranges), odom)
    assert d.kind == "circle"
    assert math.hypot(d.x - circle.x, d.y - circle.y) < 0.01


def test_box_occluded_by_a_pole_is_one(perception):
    pole = Circle(5.0, 6.0, 0.05)
    box = Box(5.0, 7.5, 1.5, 0.4, 0.0)
    scan, odom = make_scan((5.0, 5.0, 0.0), [pole], [box], sigma=0.01)
    dets = perception.detect(scan, odom)
    assert len(dets) == 2
    d = nearest(dets, box.x, box.y)
    assert d.kind == "box"
    assert d.length == pytest.approx(box.length, abs=0.1)
    assert d.x == pytest.approx(box.x, abs=0.03)


def test_partly_hidden_obstacle_is_flagged_occluded(perception):
    """A box whose right end is hidden behind a nearer circle is flagged; the circle is not."""
    box, front = Box(5.0, 7.5, 1.2, 0.4, 0.0), Circle(5.5, 6.3, 0.2)
    scan, odom = make_scan((5.0, 5.0, 0.0), [front], [box], sigma=0.01)
    dets = perception.detect(scan, odom)
    assert nearest(dets, box.x, box.y).occluded
    assert not nearest(dets, front.x, front.y).occluded
    clear, odom = make_scan((5.0, 5.0, 0.0), [Circle(2.0, 5.0, 0.2)], [box], sigma=0.01)
    assert not any(d.occluded for d in perception.detect(clear, odom))


@pytest.mark.parametrize("gap", [0.6, 0.3, 0.05])
def test_two_boxes_with_free_space_between_stay_two(perception, gap):
    """Collinear boxes with a gap that beams see through are not merged."""
    boxes = [Box(4.7 - gap / 2, 7.0, 0.6, 0.4, 0.0), Box(5.3 + gap / 2, 7.0, 0.6, 0.4, 0.0)]
    scan, odom = make_scan((5.0, 5.0, 0.0), [], boxes, sigma=0.01)
    dets = perception.detect(scan, odom)
    assert len(dets) == 2
    for b in boxes:
        assert abs(nearest(dets, b.x, b.y).x - b.x) < CENTRE_TOL


@pytest.mark.parametrize("gap", [0.3, 0.1, 0.02, 0.0])
@pytest.mark.parametrize("sigma", [0.0, 0.01])
def test_two_close_circles_stay_two(perception, gap, sigma):
    """Side by side 2 m away, down to touching: the seam between them is a range maximum deeper
    than ``split_depth`` (about the radius here), so they are split even with no beam through
    the gap. Resolution limit: objects whose seam is shallower than ``split_depth`` (radius
    below ~0.1 m at this range) merge when no beam passes between them."""
    r = 0.2
    circles = [Circle(5.0 - r - gap / 2, 7.0, r), Circle(5.0 + r + gap / 2, 7.0, r)]
    scan, odom = make_scan((5.0, 5.0, 0.0), circles, sigma=sigma, rng=np.random.default_rng(2))
    dets = perception.detect(scan, odom)
    assert len(dets) == 2
    for c in circles:
        d = nearest(dets, c.x, c.y)
        assert d.kind == "circle"
        assert math.hypot(d.x - c.x, d.y - c.y) < CENTRE_TOL


def test_scan_order_and_spacing_do_not_matter(perception):
    """Jittered (non-uniform) beam angles, and the same beams shuffled, give the same obstacles."""
    rng = np.random.default_rng(9)
    step = 2.0 * math.pi / 360
    angles = synth.uniform_angles(360) + rng.uniform(-0.45, 0.45, 360) * step
    shuffled = rng.permutation(angles.size)
    circle, box = Circle(7.0, 6.0, 0.3), Box(3.0, 3.5, 0.8, 0.5, -0.15)
    scan, odom = make_scan((5.0, 5.0, 0.2), [circle], [box], angles=angles, sigma=0.01, rng=rng)
    mixed = Scan(0.0, scan.angles[shuffled], scan.ranges[shuffled])
    dets = perception.detect(scan, odom)
    dets_mixed = perception.detect(mixed, odom)
    assert len(dets) == len(dets_mixed) == 2
    for ob in (circle, box):
        a, b = nearest(dets, ob.x, ob.y), nearest(dets_mixed, ob.x, ob.y)
        assert math.hypot(a.x - ob.x, a.y - ob.y) < CENTRE_TOL
        assert a.kind == b.kind
        assert a.x == pytest.approx(b.x, abs=1e-9) and a.y == pytest.approx(b.y, abs=1e-9)


def test_obstacle_across_the_scan_seam_is_one(perception):
    """An obstacle behind the robot spans the +-pi ends of the sweep."""
    circle = Circle(3.0, 5.0, 0.3)
    for yaw in (0.0, math.pi, -math.pi + 0.01):
        scan, odom = make_scan((5.0, 5.0, yaw), [circle])
        (d,) = perception.detect(scan, odom)
        assert math.hypot(d.x - circle.x, d.y - circle.y) < 0.01


def test_limited_field_of_view(perception):
    angles = np.linspace(-0.75 * math.pi, 0.75 * math.pi, 271)
    circle = Circle(7.0, 5.5, 0.3)
    scan, odom = make_scan((5.0, 5.0, 0.0), [circle], angles=angles)
    (d,) = perception.detect(scan, odom)
    assert math.hypot(d.x - circle.x, d.y - circle.y) < 0.01


@pytest.mark.parametrize("beams", [0, 1, 2, 3])
def test_empty_and_short_scans(perception, beams):
    odom = Odometry(0.0, 5.0, 5.0, 0.0, 0.0, 0.0)
    angles = np.linspace(-0.1, 0.1, beams)
    ranges = np.full(beams, 1.0)
    assert_finite(perception.detect(Scan(0.0, angles, ranges), odom))


@pytest.mark.parametrize("fill", [np.nan, np.inf, -1.0, 0.0, 1e308])
def test_degenerate_ranges(perception, fill):
    odom = Odometry(0.0, 5.0, 5.0, 0.0, 0.0, 0.0)
    angles = synth.uniform_angles()
    ranges = np.full(angles.size, fill)
    assert perception.detect(Scan(0.0, angles, ranges), odom) == []


def test_bad_pose_and_mismatched_arrays(perception):
    scan, odom = make_scan((5.0, 5.0, 0.0), [Circle(7.0, 5.0, 0.3)])
    for bad in (np.nan, np.inf):
        assert perception.detect(scan, Odometry(0.0, bad, 5.0, 0.0, 0.0, 0.0)) == []
        assert perception.detect(scan, Odometry(0.0, 5.0, 5.0, bad, 0.0, 0.0)) == []
    # Ranges longer than angles: the common prefix is used.
    longer = Scan(0.0, scan.angles[:200], scan.ranges)
    assert_finite(perception.detect(longer, odom))
    # Invalid angles drop their beams.
    angles = scan.angles.copy()
    angles[::3] = np.nan
    dets = perception.detect(Scan(0.0, angles, scan.ranges), odom)
    assert len(dets) == 1


def test_invalid_arena_is_refused():
    for size in ((0.0, 5.0), (5.0, -1.0), (np.nan, 5.0), (np.inf, 5.0)):
        with pytest.raises(ValueError):
            Perception(*size)
    with pytest.raises(ValueError):
        Perception(5.0, 5.0, PerceptionConfig(min_points=0))


finite_or_not = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.floats(min_value=0.0, max_value=12.0),
)


@settings(max_examples=150, deadline=None)
@given(
    ranges=st.lists(finite_or_not, min_size=0, max_size=400),
    yaw=st.floats(min_value=-10.0, max_value=10.0),
    x=st.floats(min_value=-1.0, max_value=11.0),
    y=st.floats(min_value=-1.0, max_value=11.0),
    uniform=st.booleans(),
    seed=st.integers(0, 2**16),
)
def test_random_ranges_never_raise_and_stay_finite(ranges, yaw, x, y, uniform, seed):
    perception = Perception(*ARENA)
    rng = np.random.default_rng(seed)
    n = len(ranges)
    angles = synth.uniform_angles(n) if uniform else rng.uniform(-4.0, 4.0, n)
    scan = Scan(0.0, angles, np.array(ranges, dtype=float))
    assert_finite(perception.detect(scan, Odometry(0.0, x, y, yaw, 0.0, 0.0)))


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**16),
    count=st.integers(0, 6),
    dropout=st.floats(0.0, 0.6),
    sigma=st.floats(0.0, 0.05),
)
def test_random_worlds_never_raise_and_stay_finite(seed, count, dropout, sigma):
    """Random obstacles (overlapping, touching the robot or the walls): finite output."""
    rng = np.random.default_rng(seed)
    circles = [Circle(*rng.uniform(0.0, 10.0, 2), rng.uniform(0.02, 1.5)) for _ in range(count)]
    boxes = [
        Box(*rng.uniform(0.0, 10.0, 2), *rng.uniform(0.02, 2.0, 2), rng.uniform(-4, 4))
        for _ in range(count)
    ]
    pose = (*rng.uniform(0.2, 9.8, 2), rng.uniform(-4, 4))
    scan, odom = make_scan(pose, circles, boxes, sigma=sigma, dropout=dropout, rng=rng)
    assert_finite(Perception(*ARENA).detect(scan, odom))


# ---------------------------------------------------------------------- footprints vs free space


def seen_free_inside(det: DetectedObstacle, scan: Scan, odom: Odometry, inset: float = 0.1):
    """World points on a 5 cm grid inside ``det``'s footprint, ``inset`` [m] in from its outline,
    that the free-space probe of the scan says were seen free; plus whether the sensor is inside
    the footprint. The probe is independent of perception: beams that ran on past the point."""
    probe = free_space_probe(scan, (odom.x, odom.y, odom.yaw))
    half_l, half_w = 0.5 * det.length - inset, 0.5 * det.width - inset
    u = np.arange(-half_l, half_l + 1e-9, 0.05) if half_l > 0.0 else np.zeros(0)
    v = np.arange(-half_w, half_w + 1e-9, 0.05) if half_w > 0.0 else np.zeros(0)
    uu, vv = (a.ravel() for a in np.meshgrid(u, v))
    if det.kind == "circle":
        keep = np.hypot(uu, vv) <= det.radius - inset
        uu, vv = uu[keep], vv[keep]
    c, s = math.cos(det.yaw), math.sin(det.yaw)
    px, py = det.x + c * uu - s * vv, det.y + s * uu + c * vv
    free = probe.seen(px, py) == FREE
    ru, rv = odom.x - det.x, odom.y - det.y
    lu, lv = c * ru + s * rv, -s * ru + c * rv
    if det.kind == "circle":
        robot_inside = math.hypot(ru, rv) < det.radius
    else:
        robot_inside = abs(lu) < 0.5 * det.length and abs(lv) < 0.5 * det.width
    return np.column_stack((px[free], py[free])), robot_inside


def inside_box(point: tuple[float, ...], b: Box, margin: float = 0.0) -> bool:
    c, s = math.cos(b.yaw), math.sin(b.yaw)
    du, dv = point[0] - b.x, point[1] - b.y
    return (
        abs(c * du + s * dv) < 0.5 * b.length + margin
        and abs(-s * du + c * dv) < 0.5 * b.width + margin
    )


SLALOM = (20.0, 15.0)
SLALOM_STUBS = [Box(6.0, 4.5, 0.4, 9.0, 0.0), Box(10.0, 10.5, 0.4, 9.0, 0.0)]


@pytest.mark.parametrize(
    "pose", [(5.43, 11.65, 0.0), (4.66, 11.58, 0.3), (3.5, 10.7, 0.7), (5.2, 12.5, -0.4)]
)
def test_ends_of_obstacles_at_different_depths_are_not_joined(perception, pose):
    """Past a wall stub's end the next beam hits a farther stub: no beam lies between the two
    clusters, their bounding circles overlap, and the two faces fit a perpendicular pair. Joined
    they would be a box over the free corridor between them (the slalom phantom). Every beam
    into that corridor ran on: each stub stays its own obstacle, none covers free space."""
    perception = Perception(*SLALOM)
    scan, odom = make_scan(pose, [], SLALOM_STUBS, arena=SLALOM, sigma=0.01, range_max=12.0)
    dets = perception.detect(scan, odom)
    for d in dets:
        free, robot_inside = seen_free_inside(d, scan, odom)
        assert not robot_inside, d
        assert len(free) == 0, (d, free[:5])
    for d in dets:  # every detection lies on a stub
        assert any(inside_box((d.x, d.y), b, 0.2) for b in SLALOM_STUBS), d
    assert any(inside_box((d.x, d.y), SLALOM_STUBS[0], 0.2) for d in dets)
    face = nearest(dets, 9.8, 10.5)
    assert inside_box((face.x, face.y), SLALOM_STUBS[1], 0.1)
    assert face.length > 4.0 and min(face.length, face.width) < 0.5


@pytest.mark.parametrize("sigma", [0.0, 0.01])
@pytest.mark.parametrize(
    "boxes, pose",
    [
        # An L of two bars, seen from inside its corner.
        ([Box(5.0, 7.0, 3.0, 0.3, 0.0), Box(6.35, 5.6, 0.3, 3.1, 0.0)], (5.0, 5.8, 0.3)),
        # The same turned by 30 deg around the robot.
        (
            [Box(4.75, 6.73, 3.0, 0.3, math.radians(30.0)), Box(6.62, 5.25, 0.3, 3.1, 0.52)],
            (5.0, 5.8, 0.0),
        ),
        # A U (three bars), the robot inside.
        (
            [
                Box(5.0, 7.5, 3.0, 0.3, 0.0),
                Box(3.65, 6.0, 0.3, 3.0, 0.0),
                Box(6.35, 6.0, 0.3, 3.0, 0.0),
            ],
            (5.0, 5.5, 1.0),
        ),
    ],
)
def test_concave_obstacle_seen_from_inside_does_not_cover_the_robot(boxes, pose, sigma):
    """A concave corner seen from inside is a range maximum, so segmentation splits it; the
    merge must not rejoin the faces into one box over the space the robot stands in."""
    perception = Perception(*ARENA)
    scan, odom = make_scan(pose, [], boxes, sigma=sigma, rng=np.random.default_rng(4))
    dets = perception.detect(scan, odom)
    assert dets
    for d in dets:
        free, robot_inside = seen_free_inside(d, scan, odom)
        assert not robot_inside, d
        assert len(free) == 0, (d, free[:5])
    for b in boxes:  # every bar is still reported: near its visible face
        assert min(math.hypot(d.x - b.x, d.y - b.y) for d in dets) < 0.5 * max(b.length, b.width)


def test_random_worlds_detections_do_not_cover_free_space():
    """Random worlds of bars and poles, noisy: no detected footprint covers the sensor, and
    (away from its outline, where a beam's spacing and the probe's disc blur the picture)
    hardly any point in it was seen free. Seen free means every beam at the point ran on."""
    rng = np.random.default_rng(7)
    perception = Perception(*ARENA)
    points = free_points = 0
    for _ in range(150):
        n = int(rng.integers(1, 6))
        circles = [Circle(*rng.uniform(1.0, 9.0, 2), rng.uniform(0.1, 0.6)) for _ in range(n)]
        boxes = [
            Box(
                *rng.uniform(1.0, 9.0, 2),
                rng.uniform(0.2, 4.0),
                rng.uniform(0.1, 0.5),
                rng.uniform(-2, 2),
            )  # fmt: skip
            for _ in range(n)
        ]
        pose = (*rng.uniform(0.5, 9.5, 2), rng.uniform(-3, 3))
        if any(math.hypot(pose[0] - c.x, pose[1] - c.y) < c.radius + 0.2 for c in circles) or any(
            inside_box(pose, b, 0.2) for b in boxes
        ):
            continue  # the sensor must stand in free space
        scan, odom = make_scan(pose, circles, boxes, sigma=0.01, rng=rng)
        for d in perception.detect(scan, odom):
            free, robot_inside = seen_free_inside(d, scan, odom, inset=0.2)
            assert not robot_inside, (pose, d)
            free_points += len(free)
        points += 1
    assert points > 100
    assert free_points == 0
