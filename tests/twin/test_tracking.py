"""Tracking detections across scans: identity, velocity, geometry, life cycle."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import twinnav_tests_twin_synth as synth  # registered by conftest.py
from hypothesis import given, settings
from hypothesis import strategies as st

from twinnav.twin.freespace import free_space_probe, never_seen
from twinnav.twin.perception import DetectedObstacle, Perception
from twinnav.twin.tracking import Tracker, TrackerConfig

Box, Circle, make_scan = synth.Box, synth.Circle, synth.make_scan

RATE = 10.0  # [Hz] control cycle
DT = 1.0 / RATE


def circle_det(x: float, y: float, r: float = 0.25) -> DetectedObstacle:
    return DetectedObstacle("circle", x, y, r, 2 * r, 2 * r, 0.0, 10, 0.01)


def box_det(
    x: float, y: float, length: float, width: float, yaw: float, faces: int = 2, seen_from=(0, 0)
) -> DetectedObstacle:
    radius = 0.5 * math.hypot(length, width)
    return DetectedObstacle(
        "box", x, y, radius, length, width, yaw, 20, 0.01, faces_seen=faces, seen_from=seen_from
    )


def run_pipeline(world, scans: int, sigma: float, seed: int = 0, pose=(5.0, 6.0, 0.2)):
    """Perception + tracking over ``scans`` scans of ``world(t) -> (circles, boxes)``."""
    perception = Perception(10.0, 10.0)
    tracker = Tracker()
    rng = np.random.default_rng(seed)
    history = []
    for i in range(scans):
        t = i * DT
        circles, boxes = world(t)
        scan, odom = make_scan(pose, circles, boxes, sigma=sigma, rng=rng, stamp=t)
        history.append(tracker.update(perception.detect(scan, odom), t))
    return history


# ---------------------------------------------------------------------- velocity


@pytest.mark.parametrize("vx, vy", [(0.4, 0.0), (-0.6, 0.0), (0.0, -0.3), (0.5, 0.5)])
def test_moving_circle_velocity(vx, vy):
    """Right sign and magnitude within 25 % after 3 s, flagged as moving, one track."""

    def world(t):
        return [Circle(3.0 + vx * t, 3.5 + vy * t, 0.25)], []

    history = run_pipeline(world, 30, sigma=0.01)
    ids = {track.id for tracks in history[5:] for track in tracks}
    assert len(ids) == 1
    (track,) = history[-1]
    speed = math.hypot(vx, vy)
    assert math.hypot(track.vx - vx, track.vy - vy) < 0.25 * speed
    for true, est in ((vx, track.vx), (vy, track.vy)):
        if true != 0.0:
            assert math.copysign(1.0, est) == math.copysign(1.0, true)
    assert track.is_moving
    assert math.hypot(track.x - (3.0 + vx * 2.9), track.y - (3.5 + vy * 2.9)) < 0.05


@pytest.mark.parametrize("sigma, seed, bound", [(0.01, 0, 0.1), (0.01, 1, 0.1), (0.02, 2, 0.15)])
def test_static_circle_has_no_phantom_velocity(sigma, seed, bound):
    """50 noisy scans of a static circle: |v| < 0.1 m/s once settled at 1 cm range noise
    (< 0.15 m/s at 2 cm, where 30 seeds peak at 0.11), and never flagged as moving."""
    history = run_pipeline(lambda t: ([Circle(3.0, 4.0, 0.25)], []), 50, sigma=sigma, seed=seed)
    speeds = [max(t.speed for t in tracks) for tracks in history[8:]]
    assert max(speeds) < bound
    assert history[-1][0].speed < 0.1
    assert not any(t.is_moving for tracks in history for t in tracks)
    (track,) = history[-1]
    assert math.hypot(track.x - 3.0, track.y - 4.0) < 0.02
    assert track.radius == pytest.approx(0.25, abs=0.02)


def test_static_box_keeps_pose_and_geometry():
    box = Box(7.0, 3.0, 0.8, 0.4, 1.2)  # seen on two faces from (5, 6)
    history = run_pipeline(lambda t: ([], [box]), 50, sigma=0.01)
    (track,) = history[-1]
    assert track.kind == "box"
    assert track.speed < 0.1
    assert not track.is_moving
    assert math.hypot(track.x - box.x, track.y - box.y) < 0.05
    d = (track.yaw - box.yaw) % (0.5 * math.pi)
    assert min(d, 0.5 * math.pi - d) < math.radians(5.0)
    assert sorted((track.length, track.width)) == pytest.approx([0.4, 0.8], abs=0.1)


def test_two_obstacles_keep_their_ids_while_one_passes_the_other():
    def world(t):
        return [Circle(2.0 + 0.5 * t, 3.0, 0.2)], [Box(4.0, 2.0, 0.6, 0.4, 0.3)]

    history = run_pipeline(world, 60, sigma=0.01, pose=(4.0, 6.0, 0.0))
    moving_ids = {t.id for tracks in history[3:] for t in tracks if t.kind == "circle"}
    box_ids = {t.id for tracks in history[3:] for t in tracks if t.kind == "box"}
    assert len(moving_ids) == 1 and len(box_ids) == 1
    final = {t.kind: t for t in history[-1]}
    assert final["circle"].vx == pytest.approx(0.5, rel=0.25)
    assert final["box"].speed < 0.1


# ---------------------------------------------------------------------- life cycle


def test_one_scan_blip_is_dropped_at_once():
    tracker = Tracker()
    tracks = tracker.update([circle_det(5.0, 5.0)], 0.0)
    assert len(tracks) == 1 and not tracks[0].confirmed
    assert tracker.update([], DT) == []


def test_confirmed_track_coasts_then_is_dropped_after_max_misses():
    cfg = TrackerConfig()
    tracker = Tracker(cfg)
    t = 0.0
    for i in range(10):
        t = i * DT
        tracker.update([circle_det(3.0 + 0.5 * t, 4.0)], t)
    for miss in range(1, cfg.max_misses + 1):
        t += DT
        (track,) = tracker.update([], t)
        assert track.misses == miss
        # Coasting on its velocity.
        assert track.x == pytest.approx(3.0 + 0.5 * t, abs=0.05)
    assert tracker.update([], t + DT) == []


def test_confirmed_track_is_dropped_after_max_coast_time():
    """At a low scan rate the time limit, not the miss count, ends the track."""
    cfg = TrackerConfig(max_misses=100, max_coast_time=1.0)
    tracker = Tracker(cfg)
    for i in range(5):
        tracker.update([circle_det(3.0, 4.0)], i * 0.5)
    assert len(tracker.update([], 2.5)) == 1  # 0.5 s unseen
    assert len(tracker.update([], 3.0)) == 1  # 1.0 s unseen
    assert tracker.update([], 3.5) == []


def test_reacquired_after_short_occlusion_keeps_id():
    tracker = Tracker()
    for i in range(5):
        first = tracker.update([circle_det(3.0, 4.0)], i * DT)
    for i in range(5, 8):
        tracker.update([], i * DT)
    (track,) = tracker.update([circle_det(3.01, 4.0)], 8 * DT)
    assert track.id == first[0].id
    assert track.misses == 0


def test_far_detection_starts_a_new_track():
    tracker = Tracker()
    for i in range(5):
        tracker.update([circle_det(3.0, 4.0)], i * DT)
    tracks = tracker.update([circle_det(3.0, 4.0), circle_det(6.0, 4.0)], 5 * DT)
    assert len(tracks) == 2
    assert len({t.id for t in tracks}) == 2


# ---------------------------------------------------------------------- geometry


def test_box_yaw_symmetry_does_not_disturb_geometry():
    """The same box reported as (l, w, yaw), (w, l, yaw + pi/2) and (l, w, yaw - pi)."""
    tracker = Tracker()
    yaw = 0.7
    variants = [
        (0.8, 0.4, yaw),
        (0.4, 0.8, yaw + 0.5 * math.pi - math.pi),
        (0.8, 0.4, yaw - math.pi),
    ]
    for i in range(30):
        length, width, y = variants[i % 3]
        y = (y + 0.5 * math.pi) % math.pi - 0.5 * math.pi
        (track,) = tracker.update([box_det(5.0, 5.0, length, width, y)], i * DT)
    assert track.kind == "box"
    d = (track.yaw - yaw) % (0.5 * math.pi)
    assert min(d, 0.5 * math.pi - d) < 1e-6
    # Length stays along the track's own yaw axis.
    along = math.cos(track.yaw - yaw) ** 2
    expected_length = 0.8 if along > 0.5 else 0.4
    assert track.length == pytest.approx(expected_length, abs=1e-6)
    assert track.width == pytest.approx(1.2 - expected_length, abs=1e-6)


def test_box_seen_face_on_keeps_depth_and_centre():
    """After an L view, face-on detections (depth unknown) keep the box's depth and centre."""
    tracker = Tracker()
    robot = (5.0, 4.0)
    for i in range(5):
        tracker.update([box_det(5.0, 6.0, 1.0, 0.6, 0.0, faces=2, seen_from=robot)], i * DT)
    # Face-on: the near face (y = 5.7) is seen; the detector reports a 0.1 m box behind it.
    face_on = box_det(5.0, 5.75, 1.0, 0.1, 0.0, faces=1, seen_from=robot)
    for i in range(5, 30):
        (track,) = tracker.update([face_on], i * DT)
    assert track.width == pytest.approx(0.6, abs=1e-6)
    assert track.length == pytest.approx(1.0, abs=1e-6)
    assert track.y == pytest.approx(6.0, abs=0.01)
    assert track.speed < 0.05


def test_circle_and_box_flip_keeps_one_track_and_majority_kind():
    tracker = Tracker()
    for i in range(20):
        det = box_det(5.0, 5.0, 0.3, 0.3, 0.0) if i % 5 == 4 else circle_det(5.0, 5.0, 0.15)
        tracks = tracker.update([det], i * DT)
    assert len(tracks) == 1
    assert tracks[0].kind == "circle"
    assert tracks[0].radius == pytest.approx(0.15, abs=1e-6)


def test_a_walker_whose_fit_flips_kind_keeps_its_velocity_and_stays_a_mover():
    """A walker fitted as a circle, then (seen closer) as a small box: the kind change restarts
    the track's position, not its motion, so it never reads as standing still."""
    tracker = Tracker()
    vx = -0.5
    flipped = []
    for i in range(40):
        x = 9.0 + vx * i * DT
        det = circle_det(x, 5.0, 0.25) if i < 20 else box_det(x, 5.0, 0.35, 0.35, 0.0)
        (track,) = tracker.update([det], i * DT)
        if i >= 20:
            flipped.append(track)
    assert flipped[-1].kind == "box"  # the majority did flip
    assert all(t.is_moving for t in flipped)
    assert all(t.vx == pytest.approx(vx, abs=0.15) for t in flipped)


def test_face_on_box_then_l_view_takes_the_measured_depth():
    tracker = Tracker()
    robot = (5.0, 4.0)
    tracker.update([box_det(5.0, 5.75, 1.0, 0.1, 0.0, faces=1, seen_from=robot)], 0.0)
    (track,) = tracker.update([box_det(5.0, 6.0, 1.0, 0.6, 0.0, faces=2, seen_from=robot)], DT)
    assert track.width == pytest.approx(0.6)


# ---------------------------------------------------------------------- robustness


@pytest.mark.parametrize("probe", [None, never_seen, lambda x, y: True])
def test_non_finite_detections_and_stamps_are_ignored(probe):
    tracker = Tracker()
    good = circle_det(3.0, 4.0)
    bad = [
        DetectedObstacle("circle", math.nan, 4.0, 0.2, 0.4, 0.4, 0.0, 5, 0.0),
        DetectedObstacle("box", 1.0, math.inf, 0.2, 0.4, 0.4, 0.0, 5, 0.0),
    ]
    for i, stamp in enumerate([0.0, 0.1, math.nan, 0.3, math.inf, 0.2, "x", None, 0.5]):
        tracks = tracker.update([good, *bad], stamp, probe)
        assert len(tracks) == 1, i
        t = tracks[0]
        assert all(math.isfinite(v) for v in (t.x, t.y, t.vx, t.vy, t.length, t.width, t.yaw))
    assert tracker.update([], 0.6)[0].confirmed


@settings(max_examples=80, deadline=None)
@given(
    frames=st.lists(
        st.lists(
            st.tuples(
                st.floats(-50, 50),
                st.floats(-50, 50),
                st.booleans(),
                st.floats(0.0, 3.0),
                st.floats(0.0, 3.0),
                st.floats(-10, 10),
                st.integers(0, 2),
            ),
            max_size=8,
        ),
        max_size=15,
    ),
    dts=st.lists(st.floats(-1.0, 5.0), min_size=15, max_size=15),
)
def test_random_detection_streams_stay_finite(frames, dts):
    tracker, probed = Tracker(), Tracker()
    stamp = 0.0
    for frame, dt in zip(frames, dts, strict=False):
        stamp += dt
        dets = [
            box_det(x, y, lo, w, yaw, faces) if is_box else circle_det(x, y, lo)
            for x, y, is_box, lo, w, yaw, faces in frame
        ]
        seen = probed.update(dets, stamp, lambda x, y: bool(int(x * 10) % 2) if x > 0 else None)
        for t in tracker.update(dets, stamp) + seen:
            values = (t.x, t.y, t.vx, t.vy, t.radius, t.length, t.width, t.yaw)
            assert all(math.isfinite(v) for v in values)
            assert t.kind in ("circle", "box")


def test_ids_are_unique_and_increasing():
    tracker = Tracker()
    seen = []
    for i in range(10):
        for t in tracker.update([circle_det(float(i), 0.0)], i * DT):
            seen.append(t.id)
    assert seen == sorted(seen)
    assert len(set(seen)) == 10


def test_a_long_box_whose_seen_part_slides_is_not_a_moving_obstacle():
    """A wall stub coming into view: its detected centre slides along it at walking speed."""
    tracker = Tracker()
    for i in range(30):
        t = i * DT
        seen = 2.0 + 0.05 * i  # [m] of the 8 m stub in view, growing 0.5 m/s
        track = tracker.update([box_det(10.0, 1.0 + seen / 2, 0.4, seen, 0.0, faces=1)], t)
    (track,) = track
    assert track.speed > TrackerConfig().moving_speed  # the filter sees the centre move ...
    assert track.radius > TrackerConfig().moving_max_radius
    assert not track.is_moving  # ... but something that size is not mirrored as moving
    small, person = Tracker(), Tracker()
    for i in range(30):  # the same slide on a compact obstacle is motion
        out = small.update([circle_det(5.0, 1.0 + 0.025 * i, 0.3)], i * DT)
        # a walker whose few returns were fitted as a small box still moves
        seen = person.update([box_det(5.0, 1.0 + 0.025 * i, 0.4, 0.3, 0.0)], i * DT)
    assert out[0].is_moving and seen[0].kind == "box" and seen[0].is_moving


def test_a_static_track_out_of_view_stays_where_it_was_last_measured():
    """The sliding wall stub above goes out of view: its filter's velocity is no motion, and
    coasting on it would carry the wall on into free space (into a doorway)."""
    cfg = TrackerConfig()
    tracker = Tracker(cfg)
    for i in range(30):
        seen = 2.0 + 0.05 * i
        (last,) = tracker.update([box_det(10.0, 1.0 + seen / 2, 0.4, seen, 0.0, faces=1)], i * DT)
    assert last.speed > cfg.moving_speed and not last.is_moving
    for k in range(1, cfg.max_misses + 1):
        (track,) = tracker.update([], (29 + k) * DT)
        assert track.misses == k and not track.is_moving
        assert (track.x, track.y) == pytest.approx((last.x, last.y), abs=1e-9)


# ---------------------------------------------------------------------- free-space evidence


def drive_past(circles, boxes, arena, start, speed, scans, sigma=0.02, seed=0):
    """Perception + two trackers, one without and one with the free-space probe, on exact scans
    (180 beams, as the simulator's lidar) from a robot driving straight from ``start`` (x, y,
    yaw) at ``speed`` [m/s]. Returns the two track histories."""
    perception = Perception(*arena)
    plain, probed = Tracker(), Tracker()
    rng = np.random.default_rng(seed)
    angles = synth.uniform_angles(180)
    out_plain, out_probed = [], []
    x, y, yaw = start
    for i in range(scans):
        t = i * DT
        pose = (x + speed * t * math.cos(yaw), y + speed * t * math.sin(yaw), yaw)
        scan, odom = make_scan(
            pose, circles, boxes, arena=arena, angles=angles, sigma=sigma, rng=rng, stamp=t
        )
        dets = perception.detect(scan, odom)
        out_plain.append(plain.update(dets, t))
        out_probed.append(probed.update(dets, t, free_space_probe(scan, pose)))
    return out_plain, out_probed


def test_a_static_circle_whose_seen_part_slides_behind_a_box_is_no_moving_obstacle():
    """Driving by, a box hides more and more of a pole behind it: the visible arc slides, and
    the tracker alone charges a phantom at the robot at over 1 m/s. The place it 'left' is
    still the pole's, never seen empty, so with the probe nothing moves."""
    pole, box = Circle(3.5, 11.0, 0.6), Box(4.0, 7.0, 1.2, 1.2, 0.3)
    plain, probed = drive_past([pole], [box], (20.0, 15.0), (1.85, 2.25, 0.7), 0.8, 40)
    phantoms = [t for tracks in plain for t in tracks if t.is_moving]
    assert phantoms and max(t.speed for t in phantoms) > 1.0  # the failure being fixed
    assert not any(t.is_moving or t.motion_verified for tracks in probed for t in tracks)
    assert any(t.confirmed for t in probed[-1])  # the pole is still tracked, as static


def test_static_scene_driven_through_by_the_simulated_robot_has_no_mover():
    """The simulated Husky (default reality: noise, dropouts, latency, drift corrected against
    the walls as the runtime does) drives through test-dense: tracks of static obstacles seen
    partly hidden come out moving at walking speed without the probe, never with it."""
    from twinnav.robots.simulated import SimulatedRobot
    from twinnav.sim.scenario import load_scenario
    from twinnav.twin.localization import WallLocalizer, odom_at

    sc = load_scenario("test-dense")
    robot = SimulatedRobot(sc, "default", seed=0)
    perception, localizer = Perception(sc.width, sc.height), WallLocalizer(sc.width, sc.height)
    plain, probed = Tracker(), Tracker()
    phantoms, seen = [], 0
    for _ in range(60):
        robot.send_velocity(0.8, 0.1)
        robot.advance(DT)
        scan, odom = robot.latest_scan(), robot.latest_odometry()
        if scan is None or odom is None:
            continue
        pose = odom_at(localizer.correct(scan, odom), float(scan.stamp))
        dets = perception.detect(scan, pose)
        phantoms += [t for t in plain.update(dets, scan.stamp) if t.is_moving]
        free = free_space_probe(scan, (pose.x, pose.y, pose.yaw))
        tracks = probed.update(dets, scan.stamp, free)
        assert not any(t.is_moving for t in tracks)
        seen = max(seen, sum(t.confirmed for t in tracks))
    assert not robot.truth()["collided"]
    assert phantoms and max(t.speed for t in phantoms) > 0.5
    assert seen >= 3  # the probe did not cost the static obstacles their tracks


def first_moving(world, scans=30, pose=(5.0, 1.5, 0.5 * math.pi), seed=1):
    """[s] After its first detection, when a mover in ``world(t) -> circles`` was first flagged
    moving, without and with the probe (None: never), and the probed tracker's last tracks;
    180 beams, 2 cm range noise."""
    perception, plain, probed = Perception(10.0, 10.0), Tracker(), Tracker()
    rng = np.random.default_rng(seed)
    angles = synth.uniform_angles(180)  # the simulator's lidar
    flagged = {"plain": None, "probed": None}
    for i in range(scans):
        t = i * DT
        scan, odom = make_scan(pose, world(t), angles=angles, sigma=0.02, rng=rng, stamp=t)
        dets = perception.detect(scan, odom)
        for key, tracks in (
            ("plain", plain.update(dets, t)),
            ("probed", probed.update(dets, t, free_space_probe(scan, pose))),
        ):
            moving = [tr for tr in tracks if tr.is_moving]
            if moving and flagged[key] is None:
                flagged[key] = t - moving[0].first_seen
                if key == "probed":
                    assert moving[0].motion_verified
    return flagged["plain"], flagged["probed"], tracks


@pytest.mark.parametrize(
    "start, velocity, within",
    [
        ((2.0, 4.0), (0.5, 0.0), 1.0),  # across the line of sight
        ((5.0, 8.0), (0.0, -0.5), 1.0),  # straight at the sensor: its old place is hidden
        ((7.0, 7.0), (-0.35, -0.35), 1.0),  # diagonally toward it
        ((5.0, 4.0), (0.0, 0.5), 1.5),  # straight away: its old place must clear its footprint
    ],
)
def test_a_compact_mover_is_verified_within_one_and_a_half_seconds(start, velocity, within):
    """A person-sized circle at 0.5 m/s, seen by a sensor at (5, 1.5) facing +y: flagged
    moving with the probe within 0.3 s of the kinematic tests alone (0.7 s) when it passes or
    comes on, within 1.5 s when it walks away."""
    vx, vy = velocity

    def world(t):
        return [Circle(start[0] + vx * t, start[1] + vy * t, 0.3)]

    plain, probed, tracks = first_moving(world, seed=0)
    assert plain is not None and probed is not None
    assert probed <= within and probed <= plain + 0.5
    (track,) = tracks
    assert track.is_moving and math.hypot(track.vx - vx, track.vy - vy) < 0.3


def test_two_walkers_merged_into_one_box_coming_on_are_verified_at_once():
    """Side by side, two walkers come out as one box whose centre moves less than its own
    size in a second; their returns now lie where the last scans saw through, so the track is
    flagged as soon as without the probe (0.7 s; 1.3 s from its centre alone)."""

    def world(t):
        return [Circle(4.75, 6.0 - 0.6 * t, 0.22), Circle(5.22, 6.0 - 0.6 * t, 0.22)]

    plain, probed, tracks = first_moving(world, seed=0)
    (track,) = tracks
    assert track.kind == "box" and track.is_moving
    assert plain is not None and probed is not None and probed <= plain + 0.1 <= 0.8


def test_two_broad_walkers_seen_as_one_box_larger_than_a_person_move_once_verified():
    """Shoulder to shoulder, two walkers of 0.3 m come out (in most scans) as one box of about
    0.6 m circumradius, over the 0.5 m a box may have on its own state. With the free-space
    probe's evidence that box is a mover within 1.2 s; without a probe it stays static."""

    def walkers(t):
        return [Circle(4.7, 6.5 - 0.7 * t, 0.3), Circle(5.3, 6.5 - 0.7 * t, 0.3)]

    perception, tracker, plain = Perception(10.0, 10.0), Tracker(), Tracker()
    rng = np.random.default_rng(0)
    pose, angles = (5.0, 1.5, 0.5 * math.pi), synth.uniform_angles(180)
    limit = TrackerConfig().moving_max_box_radius
    first = None
    for i in range(20):
        t = i * DT
        scan, odom = make_scan(pose, walkers(t), angles=angles, sigma=0.02, rng=rng, stamp=t)
        dets = perception.detect(scan, odom)
        tracks = tracker.update(dets, t, free_space_probe(scan, pose))
        assert not any(tr.is_moving for tr in plain.update(dets, t) if tr.radius > limit)
        big = [tr for tr in tracks if tr.kind == "box" and tr.radius > limit + 0.05]
        if first is None and any(tr.is_moving for tr in big):
            first = t
    assert first is not None and first <= 1.2 + 1e-9


def moving_circle_stream(scans: int):
    """Detections of a circle at 0.6 m/s across y = 3 and a static box (both exact)."""
    return [
        [circle_det(2.0 + 0.6 * i * DT, 3.0, 0.3), box_det(6.0, 6.0, 0.8, 0.4, 0.3)]
        for i in range(scans)
    ]


def test_without_a_probe_the_tracker_behaves_as_before():
    """A probe changes is_moving and motion_verified only: identity, filter and geometry are
    the same, and without one the kinematic tests alone flag the mover (as the tests above
    pin); a probe that never sees anything keeps every track static."""
    plain, blind = Tracker(), Tracker()
    for i, dets in enumerate(moving_circle_stream(30)):
        a = plain.update(dets, i * DT)
        b = blind.update(dets, i * DT, never_seen)
        strip = {"is_moving": False, "motion_verified": False}
        assert [replace(t, **strip) for t in a] == [replace(t, **strip) for t in b]
        assert not any(t.motion_verified for t in a) and not any(t.is_moving for t in b)
    assert [t.is_moving for t in a] == [True, False]


def test_the_verification_needs_fresh_evidence_and_yields_to_occupied():
    """Seen free: moving; then no evidence: moving until the last free view (of the place left
    now, or of the place reached, then) is verify_time old; seen occupied: static after
    verify_clear_scans such looks in a row (one alone, between free views, is not enough)."""
    cfg = TrackerConfig()
    assert cfg.verify_clear_scans == 2
    tracker = Tracker(cfg)
    stream = moving_circle_stream(59)

    def seen_free(x, y):
        return True

    def occupied(x, y):
        return False

    probes = [seen_free] * 20 + [never_seen] * 30 + [seen_free] * 5 + [occupied, seen_free]
    probes += [occupied] * 2
    flags = [
        tracker.update(dets, i * DT, probe)[0].is_moving
        for i, (dets, probe) in enumerate(zip(stream, probes, strict=True))
    ]
    first = flags.index(True)
    assert first * DT <= 1.5 and all(flags[first:26])  # 0.6 s after the last free view
    # the scans of up to 1.9 s saw free the places reached later: evidence until those places
    # are reached (0.5 m on, ~0.9 s later), then verify_time more
    assert not any(flags[20 + round((0.9 + cfg.verify_time) / DT) + 1 : 50])
    assert flags[54] and flags[55] and flags[56] and flags[57]  # one occupied look: moving
    assert not flags[58]  # the second in a row: static
    assert not tracker.tracks[0].motion_verified
