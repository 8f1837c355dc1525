"""The human's way: a retraining validated along the operator's way ends there, and the robot
drives that way, checked every cycle, before the policy resumes."""

import numpy as np

from twinnav.envs.config import NavConfig
from twinnav.envs.core import NavCore
from twinnav.experiments.missions import rehearsal_buffers
from twinnav.human.operators import ScriptedHuman
from twinnav.robots.simulated import SimulatedRobot
from twinnav.sim.layout import Layout
from twinnav.sim.scenario import Box, Scenario
from twinnav.sim.shapes import MovingCircle
from twinnav.twin.humanway import HumanWay
from twinnav.twin.retrain import Retrainer, RetrainSettings
from twinnav.twin.runtime import TwinRuntime, TwinSettings
from twinnav.types import RetrainEnd

NAV = NavConfig()


class Fixed:
    """Always one twist (v [m/s], omega [rad/s]); it updates nothing."""

    def __init__(self, v, omega):
        self.action = NAV.twist_to_action(v, omega).astype(np.float32)

    def act(self, obs, noise_sigma=0.0, rng=None):
        obs = np.asarray(obs)
        return np.broadcast_to(self.action, obs.shape[:-1] + (2,)).copy()


class DriveAhead(Fixed):
    """A small TD3 that always drives 0.5 m/s straight ahead (it updates, but drives the same):
    facing the goal it reaches it, from any other pose it does not."""

    def __init__(self):
        from twinnav.agent.config import TD3Config
        from twinnav.agent.td3 import TD3

        super().__init__(0.5, 0.0)
        self.td3 = TD3(24, 2, TD3Config(hidden=(32, 32), replay_size=5000, priority_size=5000,
                                        torch_threads=1))  # fmt: skip
        self.config = self.td3.config

    def update(self, batch):
        return self.td3.update(batch)


def _retrain(resume: bool, movers=()):
    robot, goal = (6.0, 4.0, 0.0), (2.5, 4.0)  # the goal straight behind, open space around
    core = NavCore(Scenario("behind", 10.0, 8.0, robot, goal), 1, NAV)
    core.reset(0, Layout((), (), tuple(movers), robot, goal))
    agent = DriveAhead()
    settings = RetrainSettings(worlds=2, episode_steps=120, max_updates=300, human_episodes=1,
                               resume_along_human=resume)  # fmt: skip
    r = Retrainer(agent, *rehearsal_buffers(agent.td3, NAV, steps=200), settings=settings)
    return r, core, core.snapshot(0), r.run(core, human=ScriptedHuman(10.0, 8.0))


def test_a_retraining_ends_validated_along_the_human_way_that_the_policy_can_finish():
    r, core, snap, res = _retrain(resume=True)
    assert res.success and res.end == RetrainEnd.VALIDATED
    assert res.reason == "validated along the human's way"
    # the way: every step of the human world up to the check (the command given with the
    # check, the last human step, is not part of it)
    assert res.prefix and len(res.prefix) >= res.human_steps - 1 > 0
    assert res.updates < 300  # long before the budget
    # the policy alone never gets there from the halt; the human's way, then the policy, does
    assert not r.validate(core, snap)[0]
    assert r.validate(core, snap, prefix=res.prefix)[0]
    assert not r.validate(core, snap, prefix=res.prefix[:1])[0]


def test_without_the_setting_the_same_retraining_must_validate_from_the_halt():
    _, _, _, res = _retrain(resume=False)
    assert res.prefix is None
    assert not res.success and res.end == RetrainEnd.BUDGET  # the policy never turns round


def test_with_movers_in_the_twin_the_human_way_does_not_end_a_retraining():
    # a walker pacing in a far corner: the way would be driven against its predicted path
    walker = MovingCircle(0.3, 0.5, 9.0, 7.0, waypoints=((9.0, 7.0), (9.0, 6.0)))
    _, _, _, res = _retrain(resume=True, movers=(walker,))
    assert res.prefix is None and not res.success


class LateHuman:
    """A human who needs ``late`` steps to react, then drives forwards at 0.5 m/s."""

    realtime = False

    def __init__(self, late: int):
        self.late, self.calls, self.poses = late, 0, []

    @property
    def engaged(self) -> bool:
        return self.calls > self.late

    def command(self, now):
        self.calls += 1
        return None if self.calls <= self.late else (0.5, 0.0)

    def notify(self, status):
        if status.get("driver") == "human":
            self.poses.append(status["pose"])


def _first_steps(reaction_steps: int, movers=()):
    robot, goal = (6.0, 4.0, 0.0), (2.5, 4.0)  # the goal behind: the policy cannot get there
    core = NavCore(Scenario("behind", 10.0, 8.0, robot, goal), 1, NAV)
    core.reset(0, Layout((), (), tuple(movers), robot, goal))
    agent = DriveAhead()
    agent.action = NAV.twist_to_action(1.0, 0.0).astype(np.float32)  # not the human's 0.5 m/s
    settings = RetrainSettings(worlds=2, episode_steps=60, max_updates=40, human_episodes=1,
                               human_reaction_steps=reaction_steps)  # fmt: skip
    human = LateHuman(late=4)
    r = Retrainer(agent, *rehearsal_buffers(agent.td3, NAV, steps=200), settings=settings)
    r.run(core, human=human)
    return [p[0] for p in human.poses[:6]]


def test_without_movers_the_human_world_waits_at_the_halt_until_the_human_first_steers():
    xs = _first_steps(reaction_steps=10)
    # four steps of reaction: the world waited at the halt, then the human's first command
    # moved the robot
    assert xs[:5] == [6.0] * 5 and xs[5] > 6.02
    moved = _first_steps(reaction_steps=0)  # the old way: the agent drove meanwhile
    assert moved[1] > 6.02
    # with a mover in the twin no human way can end the retraining: the old way there too
    walker = MovingCircle(0.3, 0.5, 9.0, 7.0, waypoints=((9.0, 7.0), (9.0, 6.0)))
    assert _first_steps(reaction_steps=10, movers=(walker,))[1] > 6.02


def test_the_way_gives_its_actions_in_turn_then_the_policy():
    way = HumanWay()
    assert way.load([(0.1, 0.2), (0.3, 0.4)]) == 2 and way.pending == 2
    policy = way.policy(lambda obs: np.array([9.0, 9.0]))
    got = [tuple(policy(None)) for _ in range(3)]
    assert got == [(0.1, 0.2), (0.3, 0.4), (9.0, 9.0)]
    assert tuple(way.pop()) == (0.1, 0.2) and way.pending == 1 and way.driven == 1
    way.drop()
    assert way.pending == 0 and way.load(None) == 0


def _runtime(scenario, policy):
    robot = SimulatedRobot(scenario, "ideal", seed=0)
    st = TwinSettings(method="td3dt", max_steps=30, max_retrainings=0)
    commands = []
    rt = TwinRuntime(robot, scenario.width, scenario.height, scenario.goal, policy, st,
                     buffers=(None, None, None), say=None,
                     on_cycle=lambda rt, v: commands.append(rt.command))  # fmt: skip
    return rt, commands


OPEN = Scenario("open", 20.0, 15.0, (3.0, 7.5, 0.0), (17.5, 7.5))


def test_the_robot_drives_the_way_first_then_the_policy():
    rt, commands = _runtime(OPEN, Fixed(0.5, 0.0))
    turn = tuple(NAV.twist_to_action(0.0, 1.0))
    rt.way.load([turn] * 6)
    rt.run()
    turning = [np.allclose(c, (0.0, 1.0), atol=1e-6) for c in commands[:7]]
    assert turning == [True] * 6 + [False]
    assert np.allclose(commands[6], (0.5, 0.0), atol=1e-6)  # then the policy's own
    assert rt.way.driven == 6 and rt.way.pending == 0


def test_a_way_the_look_ahead_refuses_is_dropped_and_the_policy_drives():
    wall = Scenario("wall", 20.0, 15.0, (3.0, 7.5, 0.0), (17.5, 7.5), (Box(5.2, 7.5, 0.3, 6.0),))
    rt, commands = _runtime(wall, Fixed(0.0, 0.5))  # the policy turns on the spot: safe
    rt.way.load([tuple(NAV.twist_to_action(1.0, 0.0))] * 20)  # the way drives into the wall
    rt.run()
    assert np.allclose(commands[0], (0.0, 0.5), atol=1e-6)
    assert rt.way.driven == 0 and rt.way.pending == 0
    said = [e["message"] for e in rt.events]
    assert any("the operator's way no longer passes the check" in m for m in said)
