"""The physical robot of a mission: the simulated one, IR-SIM's, or a real robot over ROS 2.

``open_robot`` is a context manager: it builds (or connects to) the robot, yields what the twin
needs (the robot, the goal in the robot's arena frame, whether the loop must keep wall-clock
pace) and closes the link on exit. A ROS 2 robot that does not answer within the timeout is a
``UserError`` naming the namespace, domain and timeout.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass

from twinnav.envs.config import NavConfig
from twinnav.errors import UserError
from twinnav.robots.frames import ArenaFrame
from twinnav.robots.irsim_robot import IrsimRobot
from twinnav.robots.simulated import SimulatedRobot
from twinnav.sim.scenario import Scenario

ROBOTS = ("sim", "irsim", "ros2")
ROS2_CONNECT_TIMEOUT_S = 10.0  # [s] discovery of a robot's scan, odometry and cmd_vel


@dataclass
class PhysicalRobot:
    robot: object  # a twinnav.robots.base.Robot
    goal: tuple[float, float]  # in the robot's (arena) frame
    realtime: bool  # the robot runs on the wall clock: the loop keeps pace


@contextlib.contextmanager
def open_robot(
    kind: str,
    scenario: Scenario,
    *,
    reality="default",
    seed: int = 0,
    nav: NavConfig | None = None,
    ros2_config=None,
    connect_timeout_s: float = ROS2_CONNECT_TIMEOUT_S,
    ros2_link=None,
) -> Iterator[PhysicalRobot]:
    """The robot ``kind`` (sim, irsim, ros2) for a mission on ``scenario``; closed on exit.

    ``ros2_config`` (a ``Ros2Config``) says where a ROS 2 robot is; ``None`` takes the defaults
    and ``ROS_DOMAIN_ID``. ``ros2_link``: an already connected ``Ros2Robot`` to use instead (its
    owner closes it).
    """
    if kind == "sim":
        robot = SimulatedRobot(scenario, reality, seed=seed, config=nav)
        yield PhysicalRobot(robot, getattr(robot, "goal", scenario.goal), realtime=False)
    elif kind == "irsim":
        robot = IrsimRobot(scenario, reality, seed=seed, config=nav)
        yield PhysicalRobot(robot, getattr(robot, "goal", scenario.goal), realtime=False)
    elif kind == "ros2" and ros2_link is not None:
        yield PhysicalRobot(ArenaFrame(ros2_link, scenario.robot), scenario.goal, realtime=True)
    elif kind == "ros2":
        with _ros2_robot(scenario, ros2_config, connect_timeout_s) as robot:
            yield PhysicalRobot(robot, scenario.goal, realtime=True)
    else:
        raise UserError(f"unknown robot {kind!r}; choose one of {', '.join(ROBOTS)}")


@contextlib.contextmanager
def _ros2_robot(scenario: Scenario, config, timeout_s: float):
    try:  # the ros2 extra (cyclonedds)
        from twinnav.robots.ros2.config import Ros2Config
        from twinnav.robots.ros2.link import Ros2Robot
    except ImportError as e:
        extra = "--robot ros2 needs the ros2 extra (pip install 'twinnav[ros2]')"
        raise UserError(f"{extra}: {e}") from None
    config = config if config is not None else Ros2Config.from_env()
    link = Ros2Robot(config)
    try:
        if not link.wait_connected(timeout_s):
            raise UserError(
                f"no robot on ROS 2 (namespace {config.namespace}, domain {config.domain_id}) "
                f"within {timeout_s:g} s: is robot-sim or the robot running on this domain?"
            )
        yield ArenaFrame(link, scenario.robot)  # the robot's odom starts at the scenario's start
    finally:
        link.close()
