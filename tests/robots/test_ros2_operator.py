"""``--operator ros2``: a Twist on ``twin/teleop`` from another process steers the virtual robot
during a retraining, within the keys' speed limits; no Twist for the key timeout means zero;
``twin/teleop/hand_back`` gives the controls back. The child is a teleop_twist_keyboard stand-in.
"""

import math
import sys
from pathlib import Path

import pytest

pytest.importorskip("cyclonedds")

sys.path.append(str(Path(__file__).parent))  # tests are not a package: ros2_wire sits here
from ros2_wire import Child, wait_for  # noqa: E402

from twinnav.agent.config import TD3Config  # noqa: E402
from twinnav.agent.td3 import TD3  # noqa: E402
from twinnav.envs.config import NavConfig  # noqa: E402
from twinnav.envs.core import NavCore  # noqa: E402
from twinnav.experiments.missions import rehearsal_buffers  # noqa: E402
from twinnav.human.keys import PAPER_LINEAR  # noqa: E402
from twinnav.human.ros2_operator import Ros2Human  # noqa: E402
from twinnav.human.teleop import KEY_TIMEOUT  # noqa: E402
from twinnav.robots.ros2.config import Ros2Config, domain_id_for_process  # noqa: E402
from twinnav.sim.scenario import load_scenario  # noqa: E402
from twinnav.twin.retrain import Retrainer, RetrainSettings  # noqa: E402

DOMAIN = domain_id_for_process(offset=71)
NS = "/t_teleop"

TELEOP = """
import time
from twinnav.robots.ros2 import messages as m
from twinnav.robots.ros2 import stack_messages as sm
from twinnav.robots.ros2.config import DEFAULT_QOS, Ros2Config
from twinnav.robots.ros2.node import DropLog, Node, logger, matched_subscriptions
cfg = Ros2Config(namespace={ns!r}, domain_id={domain})
node = Node(cfg, DropLog(logger), name="teleop_twist_keyboard")
twist = node.writer(cfg.topic("twin/teleop"), m.Twist, DEFAULT_QOS)
back = node.writer(cfg.topic("twin/teleop/hand_back"), sm.Empty, DEFAULT_QOS)
while matched_subscriptions(twist) < 1 or matched_subscriptions(back) < 1:
    time.sleep(0.01)
end = time.monotonic() + {seconds}
while time.monotonic() < end:  # a held key: "forward", faster than the keys allow
    twist.write(m.velocity_to_twist(0.8, 0.0))
    time.sleep(0.1)
time.sleep(1.5)  # the key released: nothing is sent
for _ in range(5):
    back.write(sm.Empty())
    time.sleep(0.1)
"""


def test_a_twist_on_twin_teleop_steers_the_virtual_robot_during_a_retraining(dds_uri):
    agent = TD3(24, 2, TD3Config(hidden=(32, 32), replay_size=5000, priority_size=5000,
                                 torch_threads=1))  # fmt: skip
    sc = load_scenario("test-close")
    core = NavCore(sc, 1)
    core.reset(0)
    settings = RetrainSettings(max_episodes=400, max_seconds=2.0, worlds=2, episode_steps=60,
                               human_episodes=1)  # fmt: skip
    retrainer = Retrainer(agent, *rehearsal_buffers(agent, NavConfig(), steps=200),
                          settings=settings)  # fmt: skip
    human = Ros2Human(Ros2Config(namespace=NS, domain_id=DOMAIN))
    human.notify({"mode": "RETRAINING", "human_enabled": True})  # what the runtime does
    seen = []  # (pose of world 0, the command answered next)
    notify, command = human.notify, human.command

    def record_notify(status):
        seen.append([status["pose"], None])
        notify(status)

    def record_command(now=None):
        cmd = command(now)
        seen[-1][1] = cmd
        return cmd

    human.notify, human.command = record_notify, record_command
    child = Child(TELEOP.format(ns=NS, domain=DOMAIN, seconds=3.5), dds_uri)
    try:
        wait_for(lambda: human.received > 0)  # the stand-in is publishing: the human engaged
        result = retrainer.run(core, human=human)
        assert result.human_steps > 5
        driven = [(pose, cmd) for pose, cmd in seen if cmd is not None]
        assert {cmd for _, cmd in driven} == {(PAPER_LINEAR, 0.0)}  # 0.8 m/s clamped
        # consecutive human steps in one episode move the robot forward at that speed
        steps = [
            (b[0] - a[0]) * math.cos(a[2]) + (b[1] - a[1]) * math.sin(a[2])
            for (a, _), (b, _) in zip(driven, driven[1:], strict=False)
            if math.hypot(b[0] - a[0], b[1] - a[1]) < 0.2  # not a restart
        ]
        assert steps and sum(steps) / len(steps) == pytest.approx(PAPER_LINEAR * 0.1, rel=0.3)
        # the key released: zero once KEY_TIMEOUT has passed, still engaged; then handed back
        human.command = command
        wait_for(lambda: human.command() == (0.0, 0.0), timeout=10.0 + KEY_TIMEOUT)
        assert human.engaged
        wait_for(lambda: not human.engaged, timeout=10.0)
        assert human.command() is None
        assert child.finish() == 0, child.text()
    finally:
        child.kill()
        human.close()


@pytest.mark.parametrize("command", ["twin", "eval", "demo", "reproduce"])
def test_one_operator_option_across_commands_with_teleop_as_its_alias(command):
    from twinnav.cli import build_parser

    parser = build_parser()
    extra = ["--out", "x"] if command == "reproduce" else []
    assert parser.parse_args([command, *extra]).operator == "scripted"  # the default
    for option in ("--operator", "--teleop"):
        assert parser.parse_args([command, *extra, option, "scripted"]).operator == "scripted"
    if command == "twin":
        assert parser.parse_args(["twin", "--teleop", "ros2"]).operator == "ros2"
