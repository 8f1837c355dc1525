"""IR-SIM as the physical world behind the twin: the reality gap over IR-SIM's world, end to end."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("irsim")

from twinnav.envs.config import NavConfig  # noqa: E402
from twinnav.experiments.missions import Pretrained, load_pretrained, run_mission  # noqa: E402
from twinnav.robots.base import Robot  # noqa: E402
from twinnav.robots.gap import RANGE_MIN  # noqa: E402
from twinnav.robots.irsim_robot import IrsimRobot  # noqa: E402
from twinnav.robots.irsim_world import IrsimWorld  # noqa: E402
from twinnav.sim.layout import sample_layout  # noqa: E402
from twinnav.sim.scenario import Circle, Scenario, clearance, load_scenario  # noqa: E402

sys.path.append(str(Path(__file__).parent))  # tests are not a package: gap_helpers sits here
from gap_helpers import DT, drive, odom_pose  # noqa: E402

ODOM_TOL = 1e-9  # [m, rad] odometry integrates as IR-SIM does: equal up to round-off
OUTCOMES = {"success", "collision", "timeout", "operator-needed", "link-lost"}

OPEN = Scenario("open", 30.0, 30.0, (15.0, 15.0, 0.7), (28.0, 28.0))
WALL_AHEAD = Scenario("wall", 10.0, 6.0, (2.0, 3.0, 0.0), (9.0, 5.0), (Circle(5.0, 3.0, 0.5),))


@pytest.fixture
def robot_of():
    made = []

    def make(*args, **kwargs):
        r = IrsimRobot(*args, **kwargs)
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()


# -- the ideal profile is IR-SIM itself --------------------------------------------------------


def test_is_a_robot_with_twinnavs_beams(robot_of):
    robot = robot_of("test-static", "ideal")
    assert isinstance(robot, Robot)
    scan = robot.latest_scan()
    assert np.array_equal(scan.angles, NavConfig().beam_angles()) and scan.ranges.shape == (180,)
    irsim_angles = robot.world.scan()[0]
    assert np.allclose(np.angle(np.exp(1j * (irsim_angles - scan.angles))), 0.0, atol=1e-12)
    assert robot.goal == (17.5, 8.0)
    sc = load_scenario("test-static")
    assert robot.truth()["clearance"] == pytest.approx(clearance(2.5, 7.5, sc)[0], abs=1e-12)


def test_ideal_profile_gives_irsims_own_scan_and_pose(robot_of):
    sc = load_scenario("test-dynamic")  # moving circles, one a wanderer drawn by IR-SIM's rng
    robot = robot_of(sc, "ideal", seed=3)
    with IrsimWorld(sc, seed=robot.world_seed, layout=robot.layout) as ref:
        assert np.array_equal(robot.latest_scan().ranges, ref.scan()[1])
        rng = np.random.default_rng(0)
        for _ in range(60):
            v, omega = rng.uniform(0.0, 0.6), rng.uniform(-0.5, 0.5)
            robot.send_velocity(v, omega)
            robot.advance(DT)
            ref.step(v, omega)
            assert not robot.truth()["collided"]
            assert robot.truth()["pose"] == ref.pose()
            assert np.array_equal(robot.latest_scan().ranges, ref.scan()[1])
            assert np.allclose(odom_pose(robot), ref.pose(), rtol=0, atol=ODOM_TOL)
            assert np.array_equal(robot.world.moving_positions(), ref.moving_positions())
        assert robot.latest_scan().stamp == pytest.approx(robot.now())


def test_a_random_scenario_gets_the_layout_simulated_robot_would(robot_of):
    # SimulatedRobot draws the layout from the first of three spawned seed streams.
    seed = 5
    first = np.random.SeedSequence(seed).spawn(3)[0]
    expected = sample_layout(load_scenario("train"), np.random.default_rng(first))
    robot = robot_of("train", "ideal", seed=seed)
    assert robot.layout == expected
    assert robot.truth()["pose"] == pytest.approx(expected.robot, abs=1e-12)


# -- motion, watchdog, stop ----------------------------------------------------------------------


def test_a_straight_command_moves_the_robot_along_its_heading(robot_of):
    x0, y0, yaw0 = OPEN.robot
    robot = robot_of(OPEN, "ideal")
    drive(robot, 0.5, 0.0, 2.0)
    x, y, yaw = robot.truth()["pose"]
    assert (x - x0, y - y0) == pytest.approx((math.cos(yaw0), math.sin(yaw0)), abs=1e-9)
    assert yaw == pytest.approx(yaw0, abs=1e-12)

    gap = robot_of(OPEN, "default", seed=1)  # latency, ramp, slip, traction noise
    drive(gap, 0.5, 0.0, 2.0)
    x, y, _ = gap.truth()["pose"]
    assert 0.6 < math.hypot(x - x0, y - y0) < 1.0
    assert abs(math.atan2(y - y0, x - x0) - yaw0) < 0.05  # [rad]


def test_the_watchdog_stops_the_robot_half_a_second_after_the_last_command(robot_of):
    robot = robot_of(OPEN, "ideal")
    odoms = drive(robot, 0.5, 0.0, 1.0, resend=False)
    assert [o.v for o in odoms] == [0.5] * 5 + [0.0] * 5
    x, y, _ = robot.truth()["pose"]
    assert math.hypot(x - OPEN.robot[0], y - OPEN.robot[1]) == pytest.approx(0.25, abs=1e-9)
    assert robot.watchdog_trips == 1
    odoms = drive(robot, 0.5, 0.0, 1.0, resend=True)  # a steady stream keeps it going
    assert [o.v for o in odoms] == [0.5] * 10 and robot.watchdog_trips == 1


def test_stop_is_immediate_despite_latency_and_lag(robot_of):
    robot = robot_of(OPEN, "harsh", seed=1)
    drive(robot, 0.8, 0.0, 2.0)
    robot.send_velocity(0.8, 0.0)  # in flight when the stop comes: dropped
    robot.stop()
    robot.advance(DT)
    pose = robot.truth()["pose"]
    assert robot.latest_odometry().v == 0.0
    for _ in range(5):
        robot.advance(DT)
    assert robot.truth()["pose"] == pose


def test_command_latency_and_the_acceleration_limit_apply(robot_of):
    robot = robot_of(OPEN, "default", seed=0)  # 50 ms latency, 1 m/s^2, tau 0.1 s
    odoms = drive(robot, 1.0, 0.0, 0.5)
    v = np.array([o.v for o in odoms])
    assert np.all(np.diff(v) <= 1.0 * DT + 1e-12) and v[0] < 0.1  # at most 0.1 m/s per step
    assert 0.0 < v[-1] <= 0.5


# -- ground truth: collisions and the goal -------------------------------------------------------


def test_a_collision_is_reported_in_truth_and_stops_the_robot(robot_of):
    robot = robot_of(WALL_AHEAD, "default", seed=4)
    for _ in range(60):
        robot.send_velocity(1.0, 0.0)
        robot.advance(DT)
        if robot.truth()["collided"]:
            break
    truth = robot.truth()
    assert truth["collided"] and not truth["reached_goal"]
    assert not truth["contact"]  # twinnav's 0.7 m criterion fires before IR-SIM's 0.35 m overlap
    assert truth["min_clearance_so_far"] < robot.config.collision_distance
    assert 3.6 < truth["pose"][0] < 3.9  # the circle's surface is at 4.5, collision at 0.7
    for _ in range(10):
        robot.send_velocity(1.0, 0.0)
        robot.advance(DT)
    assert robot.truth()["pose"] == truth["pose"] and robot.truth()["collided"]


def test_irsims_contact_counts_under_a_short_collision_distance(robot_of):
    cfg = NavConfig(collision_distance=0.1)  # under IR-SIM's 0.35 m robot radius
    robot = robot_of(WALL_AHEAD, "ideal", config=cfg)
    for _ in range(40):
        robot.send_velocity(1.0, 0.0)
        robot.advance(DT)
        if robot.truth()["collided"]:
            break
    truth = robot.truth()
    assert truth["collided"] and truth["contact"]
    assert 0.1 < truth["clearance"] < 0.36  # IR-SIM's circles overlap: centre 0.35 m off
    assert 4.15 < truth["pose"][0] < 4.25 + 1e-9  # within a 0.1 m step past 4.5 - 0.35


def test_reaching_the_goal_is_reported(robot_of):
    sc = Scenario("short", 10.0, 6.0, (2.0, 3.0, 0.0), (3.0, 3.0))
    robot = robot_of(sc, "ideal")
    drive(robot, 0.5, 0.0, 1.5)
    assert robot.truth()["reached_goal"] and not robot.truth()["collided"]


# -- sensors, determinism ------------------------------------------------------------------------


def test_default_scans_hold_nan_and_inf_and_arrive_late(robot_of):
    robot = robot_of("test-static", "default", seed=2)
    assert robot.latest_scan() is None  # the first sweep is still in flight (30 ms)
    seen = []
    for _ in range(30):
        robot.send_velocity(0.3, 0.2)
        robot.advance(DT)
        scan = robot.latest_scan()
        assert scan.stamp == pytest.approx(robot.now() - DT)  # 30 ms -> one step stale
        seen.append(scan.ranges)
    seen = np.array(seen)
    assert np.isnan(seen).any() and np.isposinf(seen).any()
    finite = seen[np.isfinite(seen)]
    assert finite.min() >= RANGE_MIN and finite.max() < robot.config.lidar_range
    ideal = robot_of("test-static", "ideal", seed=2).latest_scan().ranges
    assert np.isfinite(ideal).all()  # IR-SIM's own scan: a miss reads the range limit


def test_odometry_drifts_from_irsims_pose_under_default(robot_of):
    robot = robot_of(OPEN, "default", seed=3)
    drive(robot, 0.8, 0.4, 5.0)
    err = odom_pose(robot)[:2] - np.array(robot.truth()["pose"][:2])
    assert 0.0 < np.hypot(*err) < 0.15 * 0.8 * 5.0  # within the documented 15 % of travel


def trace(seed, profile="harsh"):
    robot = IrsimRobot("test-dynamic", profile, seed=seed)
    rng = np.random.default_rng(99)
    out = []
    robot.advance(2 * DT)  # harsh: the first scan arrives at 0.15 s
    for _ in range(30):
        robot.send_velocity(*rng.uniform(-1, 1, 2))
        robot.advance(DT)
        positions = robot.world.moving_positions().ravel()
        out.append(np.concatenate([odom_pose(robot), robot.latest_scan().ranges, positions]))
    truth = robot.truth()
    robot.close()
    return np.array(out), truth


def test_same_seed_same_run_and_different_seed_differs():
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    a, ta = trace(7)
    b, tb = trace(7)
    c, _ = trace(8)
    assert np.array_equal(a, b, equal_nan=True) and ta == tb
    assert not np.array_equal(a, c, equal_nan=True)
    assert np.array_equal(np.random.get_state()[1], before)  # the global generator untouched


# -- the twin end to end on IR-SIM ---------------------------------------------------------------


class GoalSeeker:
    """A stand-in policy: heads for the goal at 0.4 m/s, blind to obstacles."""

    def act(self, obs, noise_sigma=0.0, rng=None):
        obs = np.asarray(obs, dtype=np.float32)
        nav = NavConfig()
        a = np.empty(obs.shape[:-1] + (2,), np.float32)
        a[..., 0] = 0.2  # v = -0.5 + 1.2 * 0.75 = 0.4 m/s
        a[..., 1] = np.clip(4.0 * obs[..., nav.n_sectors + 1], -1.0, 1.0)  # heading error / pi
        return a


def test_a_twin_mission_runs_on_irsim_with_a_stand_in_policy():
    pre = Pretrained(GoalSeeker(), NavConfig(), {}, "goal-seeker")
    report = run_mission("test-static", "td3", pre, reality="default", robot="irsim")
    assert report.outcome in OUTCOMES and report.steps > 50
    assert report.physical_collisions == (report.outcome == "collision")
    assert report.trajectory[-1][0] > 5.0  # it drove towards the goal (x 17.5) through IR-SIM


def test_a_twin_mission_with_the_pretrained_model_on_irsim(shipped_model):
    """Skips without the shipped model; the stand-in policy test covers the IR-SIM plumbing."""
    pre = load_pretrained(shipped_model)
    report = run_mission("test-static", "td3", pre, reality="ideal", robot="irsim")
    assert report.outcome in OUTCOMES and report.steps > 0
    assert report.scenario == "test-static" and report.reality == "ideal"
