"""Odometry drift pulled back by matching scans to the known walls."""

import math

import numpy as np

from twinnav.envs.config import NavConfig
from twinnav.envs.core import NavCore
from twinnav.robots.base import Odometry, Scan
from twinnav.sim.layout import Layout
from twinnav.sim.scenario import Box, Circle, Scenario
from twinnav.twin.localization import WallLocalizer

W, H = 20.0, 15.0


def scan_from(pose, circles=(), boxes=(), noise=0.0, seed=0):
    """A real cast of the simulator's lidar in a W x H arena, from the true pose."""
    cfg = NavConfig()
    sc = Scenario("loc", W, H, pose, (10.0, 7.5))
    core = NavCore(sc, 1, cfg)
    core.reset(0, Layout(tuple(circles), tuple(boxes), (), pose, (10.0, 7.5)))
    r = core.scans[0].astype(float).copy()
    r += np.random.default_rng(seed).normal(0.0, noise, r.shape)
    r[r >= cfg.lidar_range - 1e-6] = np.inf  # no return
    return Scan(0.0, cfg.beam_angles(), r, range_max=cfg.lidar_range)


def run(truth, odom_pose, scans=60, **kw):
    loc = WallLocalizer(W, H)
    odom = Odometry(0.0, *odom_pose, 0.0, 0.0)
    for k in range(scans):
        out = loc.correct(scan_from(truth, seed=k, **kw), odom)
    return loc, out


def test_a_drifted_pose_converges_to_the_truth_near_two_walls():
    truth = (3.0, 4.0, 0.7)
    loc, out = run(truth, (3.3, 3.8, 0.75), noise=0.02)
    assert math.hypot(out.x - truth[0], out.y - truth[1]) < 0.03
    assert abs(out.yaw - truth[2]) < math.radians(0.5)
    assert loc.accepted > 0 and loc.matched >= 12


def test_obstacles_by_the_wall_do_not_drag_the_pose():
    truth = (6.0, 3.0, -0.3)
    boxes = [Box(6.0, 0.9, 3.0, 0.6, 0.0)]  # a long box 0.6 m off the bottom wall
    circles = [Circle(1.0, 5.0, 0.4)]
    loc, out = run(truth, (6.2, 3.15, -0.33), circles=circles, boxes=boxes, noise=0.02)
    assert math.hypot(out.x - truth[0], out.y - truth[1]) < 0.05
    assert abs(out.yaw - truth[2]) < math.radians(1.0)


def test_an_exact_pose_stays_put_and_no_usable_scan_changes_nothing():
    truth = (10.0, 7.5, 1.0)
    _, out = run(truth, truth, scans=10)
    assert math.hypot(out.x - truth[0], out.y - truth[1]) < 0.01
    loc = WallLocalizer(W, H)
    odom = Odometry(0.0, 5.0, 5.0, 0.2, 0.0, 0.0)
    empty = Scan(0.0, np.zeros(0), np.zeros(0))
    dark = Scan(0.0, np.linspace(-3, 3, 180), np.full(180, np.nan))
    for bad in (None, empty, dark):
        out = loc.correct(bad, odom)
        assert np.allclose((out.x, out.y, out.yaw), (5.0, 5.0, 0.2)) and loc.accepted == 0


def test_the_correction_follows_the_odometry_as_the_robot_moves():
    """A constant odometry offset is learnt once, then carried along with the motion."""
    loc = WallLocalizer(W, H)
    offset = np.array([0.25, -0.15, 0.04])  # odometry = truth + offset (a rigid error)
    errs = []
    for k in range(120):
        truth = np.array([3.0 + 0.05 * k, 4.0 + 0.02 * k, 0.3])
        odom = Odometry(0.0, *(truth + offset), 0.5, 0.0)
        out = loc.correct(scan_from(tuple(truth), noise=0.02, seed=k), odom)
        errs.append(math.hypot(out.x - truth[0], out.y - truth[1]))
    assert errs[0] > 0.2 and max(errs[-20:]) < 0.05
