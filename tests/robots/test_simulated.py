"""The simulated physical robot and its reality profiles: each effect measured against its value."""

from __future__ import annotations

import math
import sys
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from twinnav.envs.core import NavCore
from twinnav.robots.base import Robot
from twinnav.robots.reality import (
    DEFAULT,
    IDEAL,
    PROFILES,
    RealityError,
    RealityProfile,
    load_profile,
)
from twinnav.robots.simulated import RANGE_MIN, SimulatedRobot
from twinnav.sim.scenario import Circle, Scenario, load_scenario

sys.path.append(str(Path(__file__).parent))  # tests are not a package: gap_helpers sits here
from gap_helpers import DT, drive, odom_pose  # noqa: E402

FLOAT32_ACTION_TOL = 1e-6  # [m, rad] NavCore's actions are float32: 6e-8 m/s per step at most
# [1] the documented default drift bound: raw wheel odometry after 30 s of curvy driving at
# 0.8 m/s stays within 15 % of the distance travelled (measured mean ~7 %) and 0.5 rad of heading.
DRIFT_FRACTION_BOUND = 0.15
DRIFT_YAW_BOUND = 0.5  # [rad]

OPEN = Scenario("open", 60.0, 60.0, (30.0, 30.0, 0.0), (55.0, 55.0))
WALL_AHEAD = Scenario("wall", 10.0, 6.0, (2.0, 3.0, 0.0), (9.0, 5.0), (Circle(5.0, 3.0, 0.5),))


# -- the ideal profile is the simulator ------------------------------------------------------------


def test_ideal_profile_reproduces_navcore_exactly():
    sc = load_scenario("test-dynamic")  # moving obstacles, one of them a seeded wanderer
    robot = SimulatedRobot(sc, "ideal", seed=3)
    ref = NavCore(sc, 1, robot.world_config)
    ref.seed(0, robot.world_seed)
    ref.reset(0, robot.layout)
    assert isinstance(robot, Robot)
    assert np.array_equal(robot.latest_scan().ranges, ref.scans[0])
    rng = np.random.default_rng(0)
    for _ in range(60):
        v, omega = rng.uniform(-1, 1, 2)
        robot.send_velocity(v, omega)
        robot.advance(DT)
        ref.step(robot.world_config.twist_to_action(v, omega)[None])
        scan, odom = robot.latest_scan(), robot.latest_odometry()
        assert np.array_equal(robot.true_world.poses[0], ref.poses[0])
        assert np.array_equal(scan.ranges, ref.scans[0])
        assert np.array_equal(scan.angles, robot.config.beam_angles())
        assert scan.stamp == odom.stamp == robot.now()
        np.testing.assert_allclose(odom_pose(robot), ref.poses[0], rtol=0, atol=FLOAT32_ACTION_TOL)
        assert (odom.v, odom.omega) == pytest.approx((v, omega), abs=1e-12)
    assert robot.truth()["pose"] == tuple(ref.poses[0])
    assert robot.truth()["clearance"] == ref.clearance[0]


# -- drive train -----------------------------------------------------------------------------------


def test_command_latency_delays_the_response_by_whole_steps():
    robot = SimulatedRobot(OPEN, replace(IDEAL, command_latency=0.3))
    x0 = robot.truth()["pose"][0]
    odoms = drive(robot, 0.5, 0.0, 0.6)
    assert [o.v for o in odoms] == [0.0, 0.0, 0.0, 0.5, 0.5, 0.5]
    assert robot.truth()["pose"][0] - x0 == pytest.approx(3 * 0.05, abs=1e-6)


def test_a_fractional_latency_acts_mid_step():
    robot = SimulatedRobot(OPEN, replace(IDEAL, command_latency=0.25))
    x0 = robot.truth()["pose"][0]
    odoms = drive(robot, 0.5, 0.0, 0.3)
    assert [o.v for o in odoms] == [0.0, 0.0, 0.5]
    assert robot.truth()["pose"][0] - x0 == pytest.approx(0.5 * 0.05, abs=1e-6)


def test_acceleration_limits_bound_every_step():
    a, alpha = 0.5, 0.8  # [m/s^2], [rad/s^2]
    robot = SimulatedRobot(OPEN, replace(IDEAL, max_linear_accel=a, max_angular_accel=alpha))
    odoms = drive(robot, 1.0, 1.0, 2.5) + drive(robot, -1.0, -1.0, 4.5)
    v = np.array([0.0] + [o.v for o in odoms])
    w = np.array([0.0] + [o.omega for o in odoms])
    assert np.abs(np.diff(v)).max() <= a * DT + 1e-12
    assert np.abs(np.diff(w)).max() <= alpha * DT + 1e-12
    assert np.diff(v)[:10] == pytest.approx(np.full(10, a * DT))  # ramping at the limit
    assert v[25] == pytest.approx(1.0) and w[25] == pytest.approx(1.0)
    assert v[-1] == pytest.approx(-1.0) and w[-1] == pytest.approx(-1.0)


def test_actuator_lag_is_first_order_and_converges():
    tau = 0.2  # [s]
    robot = SimulatedRobot(OPEN, replace(IDEAL, actuator_tau=tau))
    odoms = drive(robot, 0.8, -0.6, 2.0)
    t = np.array([o.stamp for o in odoms])
    v = np.array([o.v for o in odoms])
    w = np.array([o.omega for o in odoms])
    np.testing.assert_allclose(v, 0.8 * (1 - np.exp(-t / tau)), atol=1e-9)
    np.testing.assert_allclose(w, -0.6 * (1 - np.exp(-t / tau)), atol=1e-9)
    assert np.all(np.diff(v) > 0)
    assert abs(v[-1] - 0.8) < 1e-3 and abs(w[-1] + 0.6) < 1e-3


def test_short_advances_accumulate_into_physics_steps():
    a = SimulatedRobot(OPEN, "default", seed=6)
    b = SimulatedRobot(OPEN, "default", seed=6)
    for robot in (a, b):
        robot.send_velocity(0.7, 0.2)
    a.advance(0.1)
    b.advance(0.05)
    assert b.latest_odometry().stamp == 0.0  # no physics step due yet
    b.advance(0.05)
    assert a.now() == b.now() == 0.1
    assert a.latest_odometry() == b.latest_odometry() and a.truth() == b.truth()
    with pytest.raises(ValueError, match="dt > 0"):
        a.advance(0.0)


def test_velocity_is_clamped_to_the_husky_limits():
    robot = SimulatedRobot(OPEN, "ideal")
    assert drive(robot, 3.0, -5.0, 0.1)[-1].v == 1.0
    assert robot.latest_odometry().omega == -1.0
    assert drive(robot, -2.0, 0.4, 0.1)[-1].v == -1.0  # reverse at full speed is allowed
    with pytest.raises(ValueError, match="finite"):
        robot.send_velocity(math.nan, 0.0)


def test_slip_makes_the_robot_move_and_turn_less_than_odometry_says():
    robot = SimulatedRobot(OPEN, replace(IDEAL, linear_slip=0.1, yaw_slip=0.2))
    drive(robot, 0.5, 0.0, 2.0)
    travelled = robot.truth()["pose"][0] - 30.0
    assert travelled == pytest.approx(0.9 * 1.0, abs=1e-5)
    assert robot.latest_odometry().x - 30.0 == pytest.approx(1.0, abs=1e-9)
    drive(robot, 0.0, 0.5, 2.0)
    assert robot.truth()["pose"][2] == pytest.approx(0.8 * 1.0, abs=1e-5)
    assert robot.latest_odometry().yaw == pytest.approx(1.0, abs=1e-9)


def test_traction_noise_std_matches_the_profile():
    sv, sw = 0.1, 0.2  # [1]
    profile = replace(IDEAL, velocity_noise=sv, yaw_rate_noise=sw)
    straight = SimulatedRobot(OPEN, profile, seed=2)  # heading stays 0: yaw noise is relative
    turning = SimulatedRobot(OPEN, profile, seed=3)  # turning on the spot: v stays 0
    dx, dyaw = [], []
    for _ in range(400):
        x0, yaw0 = straight.truth()["pose"][0], turning.truth()["pose"][2]
        drive(straight, 0.5, 0.0, DT)
        drive(turning, 0.0, 0.5, DT)
        dx.append(straight.truth()["pose"][0] - x0)
        dyaw.append(math.remainder(turning.truth()["pose"][2] - yaw0, 2 * math.pi))
    ratio_v, ratio_w = np.array(dx) / (0.5 * DT), np.array(dyaw) / (0.5 * DT)
    assert np.std(ratio_v) == pytest.approx(sv, rel=0.2)
    assert np.std(ratio_w) == pytest.approx(sw, rel=0.2)
    assert np.mean(ratio_v) == pytest.approx(1.0, abs=0.03)
    assert np.mean(ratio_w) == pytest.approx(1.0, abs=0.06)
    assert straight.truth()["pose"][2] == 0.0 and turning.truth()["pose"][:2] == (30.0, 30.0)


def test_watchdog_stops_the_robot_half_a_second_after_the_last_command():
    robot = SimulatedRobot(OPEN, "ideal")
    odoms = drive(robot, 0.5, 0.0, 1.0, resend=False)
    assert [o.v for o in odoms] == [0.5] * 5 + [0.0] * 5
    assert robot.truth()["pose"][0] - 30.0 == pytest.approx(0.25, abs=1e-6)
    assert robot.watchdog_trips == 1
    odoms = drive(robot, 0.5, 0.0, 1.0, resend=True)  # a steady stream keeps it going
    assert [o.v for o in odoms] == [0.5] * 10 and robot.watchdog_trips == 1


def test_stop_is_immediate_despite_latency_and_lag():
    robot = SimulatedRobot(OPEN, "harsh", seed=1)
    drive(robot, 0.8, 0.0, 3.0)
    robot.send_velocity(0.8, 0.0)  # in flight when the stop comes: dropped
    robot.stop()
    robot.advance(DT)
    pose = robot.truth()["pose"]
    assert robot.latest_odometry().v == 0.0
    for _ in range(10):
        robot.advance(DT)
    assert robot.truth()["pose"] == pose


# -- odometry -------------------------------------------------------------------------------------


def test_default_odometry_drifts_within_the_documented_bound():
    for seed in range(3):
        robot = SimulatedRobot(OPEN, "default", seed=seed)
        travelled, last = 0.0, np.array(robot.truth()["pose"][:2])
        for _ in range(300):  # 30 s
            robot.send_velocity(0.8, 0.5 * math.sin(robot.now() / 3.0))
            robot.advance(DT)
            here = np.array(robot.truth()["pose"][:2])
            travelled += float(np.linalg.norm(here - last))
            last = here
        true = np.array(robot.truth()["pose"])
        odom = odom_pose(robot)
        error = float(np.linalg.norm(odom[:2] - true[:2]))
        yaw_error = abs(math.remainder(odom[2] - true[2], 2 * math.pi))
        assert 0.05 < error < DRIFT_FRACTION_BOUND * travelled, (seed, error, travelled)
        assert yaw_error < DRIFT_YAW_BOUND


def test_odometry_random_walk_and_bias_grow_with_wheel_travel():
    sigma = 0.02  # [m/sqrt(m)]
    errors = []
    for seed in range(100):
        robot = SimulatedRobot(OPEN, replace(IDEAL, odom_xy_noise=sigma), seed=seed)
        drive(robot, 0.5, 0.0, 10.0)  # 5 m straight
        errors += list(odom_pose(robot)[:2] - robot.truth()["pose"][:2])
    assert np.std(errors) == pytest.approx(sigma * math.sqrt(5.0), rel=0.2)
    bias = 0.01  # [rad/m]
    robot = SimulatedRobot(OPEN, replace(IDEAL, odom_yaw_bias=bias))
    drive(robot, 0.5, 0.0, 10.0)
    assert robot.latest_odometry().yaw == pytest.approx(bias * 5.0, rel=1e-9)
    assert robot.truth()["pose"][2] == 0.0


def test_odometry_does_not_drift_while_standing_still():
    robot = SimulatedRobot(OPEN, "harsh")
    start = odom_pose(robot)
    for _ in range(50):
        robot.advance(DT)
    assert np.array_equal(odom_pose(robot), start)


# -- lidar -----------------------------------------------------------------------------------------


def standing_scans(profile, n, scenario="test-static"):
    """n scans of a robot standing still in a static scene, with the (constant) true ranges."""
    robot = SimulatedRobot(scenario, profile, seed=5)
    true = robot.true_world.scans[0].copy()
    scans = []
    for _ in range(n):
        robot.advance(DT)
        scans.append(robot.latest_scan().ranges)
    assert np.array_equal(robot.true_world.scans[0], true)
    return np.array(scans), true, robot.world_config.lidar_range


def test_range_noise_std_matches_the_profile():
    sigma = 0.03  # [m]
    scans, true, rmax = standing_scans(replace(IDEAL, range_noise=sigma), 100)
    returned = true < rmax - 6 * sigma
    residual = (scans - true)[:, returned]
    assert returned.sum() > 50
    assert np.std(residual) == pytest.approx(sigma, rel=0.2)
    assert abs(np.mean(residual)) < 0.1 * sigma


def test_dropout_and_spurious_rates_match_the_profile():
    p_drop, nan_share, p_spur = 0.05, 0.4, 0.03
    profile = replace(
        IDEAL,
        dropout_prob=p_drop,
        dropout_nan_fraction=nan_share,
        spurious_prob=p_spur,
        max_range_as_inf=True,
    )
    scans, true, rmax = standing_scans(profile, 200)
    returned = np.broadcast_to(true < rmax, scans.shape)
    assert returned.mean() > 0.3 and (~returned).mean() > 0.05  # both kinds of beam present
    nan_rate = np.isnan(scans[returned]).mean()
    inf_rate = np.isinf(scans[returned]).mean()
    assert nan_rate == pytest.approx(p_drop * nan_share, rel=0.15)
    assert inf_rate == pytest.approx(p_drop * (1 - nan_share), rel=0.15)
    with np.errstate(invalid="ignore"):
        short = np.isfinite(scans) & (scans < true - 1e-9)
    assert short.mean() == pytest.approx(p_spur, rel=0.15)
    assert np.all(scans[short] >= RANGE_MIN)
    # Beams with no return read inf, unless a spurious echo hit them.
    no_return = scans[~returned]
    assert np.isinf(no_return).mean() == pytest.approx(1 - p_spur, abs=0.01)
    # Everything else is the exact range.
    exact = np.isfinite(scans) & ~short
    assert np.array_equal(scans[exact], np.broadcast_to(true, scans.shape)[exact])


def test_default_scans_hold_nan_and_inf_and_arrive_late():
    robot = SimulatedRobot("test-static", "default", seed=2)
    assert robot.latest_scan() is None  # the first sweep is still in flight (30 ms)
    seen = []
    for _ in range(30):
        robot.advance(DT)
        scan = robot.latest_scan()
        assert scan.stamp == pytest.approx(robot.now() - DT)  # 30 ms -> one step stale
        seen.append(scan.ranges)
    seen = np.array(seen)
    assert np.isnan(seen).any() and np.isposinf(seen).any()
    finite = seen[np.isfinite(seen)]
    assert finite.min() >= RANGE_MIN and finite.max() < robot.world_config.lidar_range


def test_scan_rate_is_honoured():
    robot = SimulatedRobot("test-static", replace(PROFILES["harsh"], scan_rate=5.0))  # 0.15 s late
    robot.advance(DT)
    assert robot.latest_scan() is None  # the first sweep arrives at 0.15 s
    stamps = set()
    for _ in range(19):
        robot.advance(DT)
        assert robot.now() - robot.latest_scan().stamp in (pytest.approx(0.2), pytest.approx(0.3))
        stamps.add(round(robot.latest_scan().stamp, 6))
    assert sorted(stamps) == pytest.approx(np.arange(0.0, 1.9, 0.2))


# -- ground truth, determinism ---------------------------------------------------------------------


def test_a_collision_in_the_true_world_is_reported_and_stops_the_robot():
    robot = SimulatedRobot(WALL_AHEAD, "default", seed=4)
    assert robot.goal == (9.0, 5.0)
    for _ in range(60):
        robot.send_velocity(1.0, 0.0)
        robot.advance(DT)
        if robot.truth()["collided"]:
            break
    truth = robot.truth()
    assert truth["collided"] and not truth["reached_goal"]
    assert truth["min_clearance_so_far"] < robot.config.collision_distance
    assert 3.6 < truth["pose"][0] < 3.9  # the circle's surface is at 4.5, collision at 0.7
    for _ in range(10):
        robot.send_velocity(1.0, 0.0)
        robot.advance(DT)
    assert robot.truth()["pose"] == truth["pose"] and robot.truth()["collided"]


def test_reaching_the_goal_is_reported():
    sc = Scenario("short", 10.0, 6.0, (2.0, 3.0, 0.0), (3.0, 3.0))
    robot = SimulatedRobot(sc, "ideal")
    drive(robot, 0.5, 0.0, 1.5)
    assert robot.truth()["reached_goal"] and not robot.truth()["collided"]


def trace(seed, profile="harsh"):
    robot = SimulatedRobot("test-dynamic", profile, seed=seed)
    rng = np.random.default_rng(99)
    out = []
    robot.advance(2 * DT)  # harsh: the first scan arrives at 0.15 s
    for _ in range(40):
        robot.send_velocity(*rng.uniform(-1, 1, 2))
        robot.advance(DT)
        out.append(np.concatenate([odom_pose(robot), robot.latest_scan().ranges]))
    return np.array(out), robot.truth()


def test_same_seed_same_run_and_different_seed_differs():
    a, ta = trace(7)
    b, tb = trace(7)
    c, _ = trace(8)
    assert np.array_equal(a, b, equal_nan=True) and ta == tb
    assert not np.array_equal(a, c, equal_nan=True)


def test_the_global_generator_is_not_touched():
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    trace(1)
    assert np.array_equal(np.random.get_state()[1], before)


# -- profiles --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_shipped_yaml_equals_the_python_profile(name):
    from importlib import resources

    text = (resources.files("twinnav") / "reality" / f"{name}.yaml").read_text()
    data = yaml.safe_load(text)
    assert set(data) == {f.name for f in fields(RealityProfile)}  # complete: no base needed
    assert load_profile(name) == PROFILES[name]


def test_harsh_is_two_to_three_times_the_default_gap():
    harsh = PROFILES["harsh"]
    gaps = ["actuator_tau", "command_latency", "velocity_noise", "yaw_rate_noise", "linear_slip"]
    gaps += ["yaw_slip", "odom_xy_noise", "odom_yaw_noise", "odom_yaw_bias", "range_noise"]
    gaps += ["dropout_prob", "spurious_prob"]
    for key in gaps:
        assert 2.0 <= getattr(harsh, key) / getattr(DEFAULT, key) <= 3.4, key
    assert 2.0 <= DEFAULT.max_linear_accel / harsh.max_linear_accel <= 3.0
    # Scan latency ages scans in whole 0.1 s steps: default one step, harsh two.
    assert (math.ceil(DEFAULT.scan_latency / DT), math.ceil(harsh.scan_latency / DT)) == (1, 2)


def test_a_partial_file_overrides_its_base(tmp_path):
    f = tmp_path / "lidar.yaml"
    f.write_text("range_noise: 0.07\nscan_rate: 20\n")
    assert load_profile(f) == replace(DEFAULT, range_noise=0.07, scan_rate=20.0)
    f.write_text("base: ideal\ncommand_latency: 0.2\n")
    assert load_profile(str(f)) == replace(IDEAL, command_latency=0.2)
    f.write_text("")
    assert load_profile(f) == DEFAULT


@pytest.mark.parametrize(
    "text, key, problem",
    [
        ("range_noise: [0.1\n", "line", "invalid YAML"),
        ("- 1\n- 2\n", "", "expected a mapping"),
        ("range_nosie: 0.1\n", "range_nosie", "unknown key"),
        ("range_noise: lots\n", "range_noise", "expected a number"),
        ("max_range_as_inf: 1\n", "max_range_as_inf", "expected true or false"),
        ("actuator_tau: true\n", "actuator_tau", "expected a number"),
        ("command_latency: -0.1\n", "command_latency", "must not be negative"),
        ("dropout_prob: 1.5\n", "dropout_prob", "probability in [0, 1]"),
        ("spurious_prob: -0.2\n", "spurious_prob", "must not be negative"),
        ("linear_slip: 1.0\n", "linear_slip", "fraction in [0, 1)"),
        ("scan_rate: 0\n", "scan_rate", "must be at least 0.1 Hz"),
        ("range_noise: .inf\n", "range_noise", "must be finite"),
        ("dropout_prob: 0.6\nspurious_prob: 0.6\n", "spurious_prob", "must not exceed 1"),
        ("base: nice\n", "base", "expected one of"),
    ],
)
def test_a_bad_file_names_file_key_and_problem(file_error, text, key, problem):
    assert isinstance(file_error(load_profile, RealityError, text, key, problem), ValueError)


def test_missing_files_and_names_and_python_values_are_errors(tmp_path):
    with pytest.raises(RealityError, match="file not found"):
        load_profile(tmp_path / "none.yaml")
    with pytest.raises(RealityError, match="no such built-in profile"):
        load_profile("gentle")
    with pytest.raises(RealityError, match="range_noise: must not be negative"):
        RealityProfile(range_noise=-1.0)
