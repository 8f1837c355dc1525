"""The operator drives until the twin's policy can take over: every few human steps the twin
validates from the human's present state, tells the operator, and the operator hands back."""

import numpy as np

from twinnav.agent.config import TD3Config
from twinnav.agent.td3 import TD3
from twinnav.envs.config import NavConfig
from twinnav.envs.core import NavCore
from twinnav.experiments.missions import rehearsal_buffers
from twinnav.human.operators import ScriptedHuman
from twinnav.sim.layout import Layout
from twinnav.sim.scenario import Scenario
from twinnav.twin.retrain import Retrainer, RetrainSettings


class DriveAhead:
    """A small TD3 that always drives 0.5 m/s straight ahead (it updates, but drives the same):
    from a pose facing the goal it reaches it, from any other it does not."""

    def __init__(self):
        self.td3 = TD3(24, 2, TD3Config(hidden=(32, 32), replay_size=5000, priority_size=5000,
                                        torch_threads=1))  # fmt: skip
        self.config = self.td3.config
        self.action = NavConfig().twist_to_action(0.5, 0.0)

    def act(self, obs, noise_sigma=0.0, rng=None):
        obs = np.asarray(obs)
        return np.broadcast_to(self.action, obs.shape[:-1] + (2,)).astype(np.float32)

    def update(self, batch):
        return self.td3.update(batch)


def test_the_operator_is_told_when_the_policy_can_take_over_and_hands_back():
    robot, goal = (6.0, 4.0, 0.0), (2.5, 4.0)  # the goal straight behind, open space around
    core = NavCore(Scenario("behind", 10.0, 8.0, robot, goal), 1, NavConfig())
    core.reset(0, Layout((), (), (), robot, goal))
    agent = DriveAhead()
    # the hand-back itself: with ``resume_along_human`` the retraining would end at the check
    # (tests/twin/test_human_way.py), before the operator reacts to it
    settings = RetrainSettings(worlds=2, episode_steps=120, max_updates=300, human_episodes=1,
                               resume_along_human=False)  # fmt: skip
    r = Retrainer(agent, *rehearsal_buffers(agent.td3, NavConfig(), steps=200), settings=settings)
    human = ScriptedHuman(10.0, 8.0)
    seen = []
    real_notify = human.notify

    def notify(status):
        seen.append((dict(status), human.teleop.engaged))
        real_notify(status)

    human.notify = notify
    result = r.run(core, human=human)
    told = [k for k, (st, _) in enumerate(seen) if st.get("can_hand_back")]
    assert told, "the twin never said the policy could take over"
    assert not any(st.get("can_hand_back") for st, _ in seen[: told[0]])
    # the operator turned the robot round, was told, and handed back long before its cap
    assert human.operator.finished and human.operator.last_reason == "the twin can take over"
    assert 0 < result.human_steps < settings.human_steps
    assert result.human_steps <= told[0] + 10  # within its reaction delay of being told
