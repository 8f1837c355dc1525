"""The path follower: where a policy that will not hold a line in a 2 m corridor trips the
look-ahead, the twin follows the planned path itself through it instead of halting; every one of
its actions passes the same look-ahead, its steps count as the twin's, it answers a
predicted collision or a stall (a robot dithering on one spot is driven on out of it instead of
halted), and the paper's methods (no planner) never follow."""

import numpy as np
import pytest

from twinnav.envs.config import NavConfig
from twinnav.robots.base import Odometry
from twinnav.robots.simulated import SimulatedRobot
from twinnav.sim.scenario import Box, Scenario, load_scenario
from twinnav.twin.follow import Follower, FollowSettings
from twinnav.twin.mirror import VirtualTwin
from twinnav.twin.runtime import TwinRuntime, TwinSettings
from twinnav.twin.safety import SafetySettings
from twinnav.types import Mode, Risk

# a corridor 2.3 m wide from x = 6 to x = 14: 1.15 m on its centre line, 0.15 m to spare for
# the paper's 1 m clearance rule
WALLS = (Box(10.0, 6.2, 8.0, 0.3), Box(10.0, 8.8, 8.0, 0.3))
CORRIDOR = Scenario("corridor", 20.0, 15.0, (3.0, 7.5, 0.0), (17.5, 7.5), WALLS)
PATH = ((3.0, 7.5), (17.5, 7.5))


class Arc:
    """Always a left-hand arc at 1 m/s (radius 2.9 m): it cannot hold the corridor's line."""

    action = NavConfig().twist_to_action(1.0, 0.35)

    def act(self, obs, noise_sigma=0.0, rng=None):
        obs = np.asarray(obs)
        return np.broadcast_to(self.action, obs.shape[:-1] + (2,)).copy()


def _mission(follow: bool, planner: str = "astar"):
    robot = SimulatedRobot(CORRIDOR, "ideal", seed=0)
    # the clearance rule at 0.9 m (1.15 m on the centre line): what is measured here is what
    # answers the look-ahead's predicted collisions
    st = TwinSettings(method="td3dt", planner=planner, follow=follow, max_steps=250,
                      max_retrainings=0, safety=SafetySettings(retrain_clearance=0.9))  # fmt: skip
    rt = TwinRuntime(robot, CORRIDOR.width, CORRIDOR.height, CORRIDOR.goal, Arc(), st,
                     buffers=(None, None, None), say=None)  # fmt: skip
    return robot, rt.run()


def test_the_twin_follows_the_path_through_a_corridor_the_policy_cannot_hold():
    robot, res = _mission(follow=True)
    truth = robot.truth()
    assert res.physical_collisions == 0 and not truth["collided"]
    assert truth["min_clearance_so_far"] >= 0.7
    # through the corridor with no halt on the way (the arc meets its far end's corner after)
    assert max(p[0] for p in res.trajectory) > 13.0
    assert res.recovery_steps > 30
    assert any("follows the planned path" in e["message"] for e in res.events)


def test_without_the_follower_or_the_planner_the_same_policy_is_halted_before_the_end():
    for follow, planner in ((False, "astar"), (True, "none")):
        robot, res = _mission(follow=follow, planner=planner)
        assert res.outcome == "operator-needed"  # halted; retraining was not allowed here
        assert max(p[0] for p in res.trajectory) < 7.0  # at the corridor's mouth
        assert res.physical_collisions == 0
        assert not any("follows the planned path" in e["message"] for e in res.events)


def _twin_in_the_corridor(y: float = 7.5, yaw: float = 0.0):
    twin = VirtualTwin(CORRIDOR.width, CORRIDOR.height, CORRIDOR.goal, NavConfig())
    twin.mirror([], Odometry(0.0, 8.0, y, yaw, 0.0, 0.0), map_boxes=list(WALLS))
    return twin


def test_it_answers_a_predicted_collision_or_a_stall_with_a_path_within_its_steps():
    twin = _twin_in_the_corridor()
    follower = Follower()
    action = follower.action(twin.core, Risk.PREDICTED_COLLISION, PATH)
    assert action is not None and follower.steps == 1
    v, omega = NavConfig().action_to_twist(action)
    assert v == pytest.approx(1.0, abs=0.05) and abs(omega) < 0.1  # along the corridor
    assert follower.action(twin.core, Risk.NO_PROGRESS, PATH) is not None  # a stall too
    for kind in (Risk.CLEARANCE, Risk.STALE_DATA, None):
        assert follower.action(twin.core, kind, PATH) is None
    assert follower.action(twin.core, Risk.PREDICTED_COLLISION, None) is None
    assert follower.steps == 2
    spent = Follower(FollowSettings(max_steps=1))
    assert spent.action(twin.core, Risk.PREDICTED_COLLISION, PATH) is not None
    assert spent.action(twin.core, Risk.PREDICTED_COLLISION, PATH) is None


def test_a_path_into_a_wall_is_not_followed():
    # the robot faces the corridor's left wall 1.05 m off, the path runs straight into it: at
    # every speed the pursuit's look-ahead comes under the floor
    twin = _twin_in_the_corridor(y=7.6, yaw=np.pi / 2)
    into = ((8.0, 7.6), (8.0, 9.5))
    follower = Follower()
    assert follower.action(twin.core, Risk.PREDICTED_COLLISION, into) is None
    assert follower.steps == 0


class Dither:
    """Forwards after backwards after forwards at 0.3 m/s: a policy dithering on one spot."""

    def __init__(self):
        cfg = NavConfig()
        self.ahead, self.back = cfg.twist_to_action(0.3, 0.0), cfg.twist_to_action(-0.3, 0.0)

    def act(self, obs, noise_sigma=0.0, rng=None):
        obs = np.asarray(obs, dtype=np.float32)
        forward = obs[..., -2] < 0.5 * (self.ahead[0] + self.back[0])  # went back last
        a = np.where(forward[..., None], self.ahead, self.back).astype(np.float32)
        return a.reshape(obs.shape[:-1] + (2,))


@pytest.mark.parametrize("follow", [True, False])
def test_a_robot_dithering_on_one_spot_is_driven_on_along_the_path_not_halted(follow):
    sc = load_scenario("test-static")
    robot = SimulatedRobot(sc, "ideal", seed=0)
    st = TwinSettings(method="td3dt", planner="astar", follow=follow, max_steps=300,
                      max_retrainings=0)  # fmt: skip
    rt = TwinRuntime(robot, sc.width, sc.height, sc.goal, Dither(), st,
                     buffers=(None, None, None), say=None)  # fmt: skip
    res = rt.run()
    stalled = [t for t in res.transitions if t.target == Mode.HALTED and "stalled" in t.reason]
    travelled = max(p[0] for p in res.trajectory) - sc.robot[0]
    if follow:  # each stall is answered by the follower: out of the spot, on along the path
        assert not stalled and res.recovery_steps > 0 and travelled > 1.5
        assert res.physical_collisions == 0
    else:  # halted as stalled on the spot (no retraining allowed here)
        assert stalled and res.outcome == "operator-needed" and travelled < 1.0
