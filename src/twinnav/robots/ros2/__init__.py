"""ROS 2 link over Cyclone DDS, without a ROS install (needs the ``ros2`` extra: ``cyclonedds``).

- ``Ros2Robot``: the twin's side, a ``twinnav.robots.base.Robot`` reached over ROS 2 topics.
- ``RobotServer``: the robot's side (publishes scans and odometry, obeys cmd_vel, watchdog).
- ``Ros2Config``: topics (Clearpath Husky defaults), domain, QoS; ``write_dds_config`` writes the
  Cyclone XML (loopback-only by default) that ``CYCLONEDDS_URI`` must name before the first
  participant is created.
- ``messages``: the ROS 2 message structs and their conversions; ``bench``: a latency benchmark.
"""

from twinnav.robots.ros2.client import Ros2Robot
from twinnav.robots.ros2.config import (
    Ros2Config,
    dds_config_xml,
    domain_id_for_process,
    use_dds_config,
    write_dds_config,
)
from twinnav.robots.ros2.server import RobotBody, RobotServer

__all__ = [
    "RobotBody",
    "RobotServer",
    "Ros2Config",
    "Ros2Robot",
    "dds_config_xml",
    "domain_id_for_process",
    "use_dds_config",
    "write_dds_config",
]
