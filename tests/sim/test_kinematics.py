"""Unicycle integration over a step is the exact arc, and collisions are caught."""

import math

import numpy as np
import pytest

from twinnav.envs.config import NavConfig
from twinnav.envs.core import NavCore
from twinnav.sim.layout import Layout
from twinnav.sim.scenario import Circle

from .helpers import scenario


def core_at(pose, circles=(), cfg=None):
    sc = scenario(robot=pose, goal=(19.0, 14.0))
    c = NavCore(sc, 1, cfg or NavConfig())
    c.reset(0, Layout(tuple(circles), (), (), pose, (19.0, 14.0)))
    return c


def act(cfg, v, w):
    return cfg.twist_to_action(v, w)[None]


def test_straight_line():
    c = core_at((5.0, 5.0, math.pi / 6))
    for _ in range(10):
        c.step(act(c.config, 1.0, 0.0))
    np.testing.assert_allclose(c.poses[0], [5 + math.cos(math.pi / 6), 5 + 0.5, math.pi / 6],
                               atol=1e-9)  # fmt: skip


def test_turn_in_place():
    c = core_at((5.0, 5.0, 0.0))
    for _ in range(10):
        c.step(act(c.config, 0.0, 1.0))
    np.testing.assert_allclose(c.poses[0], [5.0, 5.0, 1.0], atol=1e-9)  # CCW positive (REP 103)


def test_arc_matches_closed_form():
    v, w, t = 0.8, 0.5, 3.0  # radius 1.6 m
    c = core_at((5.0, 5.0, 0.0))
    for _ in range(30):
        c.step(act(c.config, v, w))
    r = v / w
    expected = [5.0 + r * math.sin(w * t), 5.0 + r * (1 - math.cos(w * t)), w * t]
    np.testing.assert_allclose(c.poses[0], expected, atol=1e-9)


def test_velocity_limits_and_reverse():
    cfg = NavConfig()
    v, w = cfg.action_to_twist(np.array([[1.0, 1.0], [-1.0, -1.0], [-1 / 3, 0.0], [5.0, -7.0]]))
    np.testing.assert_allclose(v, [1.0, -0.5, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(w, [1.0, -1.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(cfg.action_to_twist(cfg.twist_to_action(-0.5, 0.5)), [-0.5, 0.5])


def test_collision_when_clearance_drops_under_the_distance():
    c = core_at((5.0, 5.0, 0.0), [Circle(7.0, 5.0, 0.5)])  # clearance 1.5 m ahead
    outcomes = []
    for _ in range(20):
        obs, r, term, trunc, coll, reached = c.step(act(c.config, 1.0, 0.0))
        outcomes.append((float(c.clearance[0]), bool(coll[0]), float(r[0])))
        if term[0]:
            break
    clear, hit, reward = outcomes[-1]
    assert hit and reward == -100.0
    assert clear < 0.7
    assert all(cl >= 0.7 and not h for cl, h, _ in outcomes[:-1])
    assert len(outcomes) == 9  # 1.5 - 0.1 k < 0.7 first at k = 9


def test_step_through_thin_gap_is_caught_midway():
    # a robot crossing a region within the collision distance mid-step must not come out free
    cfg = NavConfig(dt=1.0, v_max=2.0)
    c = core_at((5.0, 5.0, 0.0), [Circle(6.0, 5.75, 0.1)], cfg)
    c.step(cfg.twist_to_action(2.0, 0.0)[None])  # mid-point (6, 5) is 0.65 m from the surface
    assert c.collided[0]


def test_goal_reached_reward_and_termination():
    sc = scenario(robot=(5.0, 5.0, 0.0), goal=(5.8, 5.0))
    c = NavCore(sc, 1)
    c.reset(0, Layout((), (), (), (5.0, 5.0, 0.0), (5.8, 5.0)))
    for _ in range(10):
        _, r, term, _, _, reached = c.step(act(c.config, 1.0, 0.0))
        if term[0]:
            break
    assert reached[0] and r[0] == 100.0 and c.goal_distance[0] < 0.5


def test_shaping_reward_formula():
    c = core_at((10.0, 7.5, 0.0))
    _, r, *_ = c.step(act(c.config, 0.6, -0.4))
    # nothing within 1 m, so r3 = 0: v/2 - |w|/2
    assert r[0] == pytest.approx(0.6 / 2 - 0.4 / 2)
    c = core_at((10.0, 0.9, 0.0))  # wall 0.9 m away: r3 = 0.1
    _, r, *_ = c.step(act(c.config, 0.0, 0.0))
    assert r[0] == pytest.approx(-(1.0 - 0.9) / 2, abs=1e-6)  # float32 action: v ~ 1e-8


def test_optional_time_smoothness_and_progress_terms():
    cfg = NavConfig(time_penalty=0.25, smoothness_penalty=0.1, progress_reward=2.0)
    c = core_at((10.0, 7.5, 0.0), cfg=cfg)
    prev = c.prev_action[0].copy()  # the reset's: standing still
    d0 = c.goal_distance[0]
    a = act(cfg, 0.6, -0.4)
    _, r, *_ = c.step(a)
    change = float(((a[0] - prev) ** 2).sum())
    progress = 2.0 * (d0 - c.goal_distance[0])
    assert change > 0.3 and progress > 0.0
    want = 0.6 / 2 - 0.4 / 2 - 0.25 - 0.1 * change + progress
    assert r[0] == pytest.approx(want, abs=1e-5)
    d1 = c.goal_distance[0]
    _, r2, *_ = c.step(a)  # the same action again: no change to pay for
    want2 = 0.6 / 2 - 0.4 / 2 - 0.25 + 2.0 * (d1 - c.goal_distance[0])
    assert r2[0] == pytest.approx(want2, abs=1e-5)
