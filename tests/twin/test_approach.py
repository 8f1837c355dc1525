"""The final approach: a policy that circles its goal a metre off, never inside the 0.5 m that
counts as reached, gets there once the twin steers the last metre itself; the approach engages
only after the robot has stopped coming nearer, each of its actions passes the look-ahead,
its steps count as the twin's, and the paper's methods (no planner) never use it."""

import math

import numpy as np

from twinnav.envs.config import NavConfig
from twinnav.envs.core import NavCore
from twinnav.robots.simulated import SimulatedRobot
from twinnav.sim.layout import Layout
from twinnav.sim.scenario import Box, Scenario
from twinnav.twin.approach import Approach, ApproachSettings
from twinnav.twin.runtime import TwinRuntime, TwinSettings
from twinnav.twin.safety import SafetySettings
from twinnav.types import Outcome

# the robot 1 m below its goal, facing +x: full speed at a full left turn circles the goal
ORBIT = Scenario("orbit", 12.0, 8.0, (6.0, 3.0, 0.0), (6.0, 4.0), (), (), max_steps=200)


class Orbiter:
    """Drives at 1 m/s turning left at 1 rad/s whatever it sees: a circle of 1 m radius."""

    action = NavConfig().twist_to_action(1.0, 1.0)

    def act(self, obs, noise_sigma=0.0, rng=None):
        obs = np.asarray(obs)
        return np.broadcast_to(self.action, obs.shape[:-1] + (2,)).copy()


def _mission(sc: Scenario, approach: bool, planner: str = "astar"):
    robot = SimulatedRobot(sc, "ideal", seed=0)
    st = TwinSettings(method="td3dt", planner=planner, approach=approach,
                      max_steps=sc.max_steps, max_retrainings=0)  # fmt: skip
    rt = TwinRuntime(robot, sc.width, sc.height, sc.goal, Orbiter(), st,
                     buffers=(None, None, None), say=None)  # fmt: skip
    return robot, rt.run()


def test_a_policy_circling_its_goal_is_steered_onto_it():
    robot, res = _mission(ORBIT, approach=True)
    assert res.outcome == Outcome.SUCCESS
    assert res.approach_steps > 0
    assert any("steers onto it" in e["message"] for e in res.events)
    assert res.physical_collisions == 0 and not robot.truth()["collided"]
    # without it the same policy circles until the time-out, never within 0.5 m of the goal
    robot, res = _mission(ORBIT, approach=False)
    assert res.outcome == Outcome.TIMEOUT and res.approach_steps == 0
    gx, gy = ORBIT.goal
    assert min(math.hypot(x - gx, y - gy) for x, y, _ in res.trajectory) > 0.5


def test_the_papers_methods_never_steer_for_the_policy():
    robot, res = _mission(ORBIT, approach=True, planner="none")
    assert res.outcome == Outcome.TIMEOUT and res.approach_steps == 0


def test_it_engages_only_once_the_robot_stops_coming_nearer_and_lets_go_when_it_leaves():
    s = ApproachSettings()
    a = Approach((0.0, 0.0), s)
    assert not a.update(0.0, 5.0, 0.0)  # beyond the radius: never
    t = 0.0
    for d in np.linspace(1.9, 0.9, 20):  # coming nearer all the time
        t += 0.1
        assert not a.update(t, float(d), 0.0)
    while t < 2.0 + s.stuck_s:  # then circling at 0.9 m
        t += 0.1
        engaged = a.update(t, 0.9 * math.cos(t), 0.9 * math.sin(t))
    assert engaged and a.engaged
    assert a.update(t + 0.1, s.radius_m + 0.2, 0.0)  # a little out: it holds on
    assert not a.update(t + 0.2, s.radius_m + s.release_m + 0.1, 0.0)  # out: it lets go
    assert not a.engaged


def test_its_action_turns_towards_the_goal_and_slows_as_it_arrives():
    cfg = NavConfig()
    core = NavCore(ORBIT, 1, cfg)
    core.reset(0, Layout((), (), (), (6.0, 3.0, 0.0), ORBIT.goal))
    a = Approach(ORBIT.goal)
    v, omega = cfg.action_to_twist(a.policy(core)(core.obs[0]))
    assert omega > 0.5 and abs(v) < 0.05  # the goal 90 deg to the left: a turn on the spot
    core.set_pose(0, 6.0, 3.0, math.pi / 2)  # facing it, 1 m off
    v, omega = cfg.action_to_twist(a.policy(core)(core.obs[0]))
    assert abs(omega) < 0.05 and 0.4 < v <= a.settings.speed + 1e-6
    core.set_pose(0, 6.0, 3.8, math.pi / 2)  # 0.2 m off: no faster than the goal is near
    v, _ = cfg.action_to_twist(a.policy(core)(core.obs[0]))
    assert 0.0 < v <= 0.2 + 1e-6


def test_its_action_passes_the_look_ahead_a_wall_on_the_way_is_not_driven_into():
    cfg = NavConfig()
    a = Approach(ORBIT.goal, safety=SafetySettings(margin=0.1, escape_band=0.15))
    open_core = NavCore(ORBIT, 1, cfg)
    open_core.reset(0, Layout((), (), (), (6.0, 2.0, math.pi / 2), ORBIT.goal))
    action = a.action(open_core)
    assert action is not None  # 2 m below the goal, facing it, nothing between
    v, _ = cfg.action_to_twist(action)
    assert v > 0.4
    # a wall across the way 0.9 m ahead: driving at the goal would come within the margin
    wall = Box(6.0, 3.0, 3.0, 0.2, 0.0)
    walled = NavCore(ORBIT, 1, cfg)
    walled.reset(0, Layout((), (wall,), (), (6.0, 2.0, math.pi / 2), ORBIT.goal))
    pose = walled.poses[0].copy()
    assert a.action(walled) is None
    assert np.array_equal(walled.poses[0], pose)  # the look-ahead restored the world
